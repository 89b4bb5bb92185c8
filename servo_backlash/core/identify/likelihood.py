"""The likelihood of quantised readings, as residuals ``least_squares`` can minimise.

An encoder reading is y = q*round((θ + n)/q) on its count grid (``core/model/sensor.py``): Gaussian
noise n of σ, then the nearest count of q. Given the model angle x, the reading falls on y with
probability P(y | x) = Φ((y + q/2 - x)/σ) - Φ((y - q/2 - x)/σ), a function of u = (x - y)/σ
alone (for a given h = q/σ). The deviance residual

    r(u) = sign(u) * sqrt(2 * (log P(0) - log P(u)))

is smooth through u = 0 and its square sums to twice the negative log likelihood (up to a
constant), so least squares of r is the maximum-likelihood fit. Least squares of x - y treats
the count error as white noise; it is not (on a slow stretch the reading stays on one count
for many samples, and the times it changes count pin the trajectory to the count's edge;
docs/performance.md#identify has the errors of both on the bench records). With q = 0
(readings not quantised) r = u: plain least squares.

r is tabulated on a uniform grid of u and interpolated linearly (``DevianceTable``): far
cheaper than four ``log_ndtr`` per sample, and the spread's Monte Carlo evaluates r and r' for
every replica.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
import numpy.typing as npt
from scipy.special import log_ndtr, ndtr

__all__ = ['DevianceTable', 'log_count_probability', 'MIN_NOISE_FRACTION']

FloatArray = npt.NDArray[np.float64]
# σ is taken at least this fraction of q (σ = 0 would make the likelihood an indicator).
MIN_NOISE_FRACTION = 0.05
# The table's step in u and its reach beyond the count's edge (r is linear beyond it).
_STEP = 2e-3
_REACH = 40.0
# The largest |u| / step evaluated (further errors count as this far).
_FAR = 1e12
# h = q/σ below which the count's mass is taken by the midpoint rule (its error, of order
# h⁴*u⁴/1920, is below 1e-13 over the table's reach; the cdf difference loses 1e-16/(h*φ)).
_FINE = 1e-4


def log_count_probability(u: FloatArray, h: float) -> FloatArray:
    """log P(y | x) [unitless] for u = (x - y)/σ and h = q/σ (> 0): the log of the Gaussian
    mass over the count [-h/2 - u, h/2 - u], computed without cancellation.

    For a count far finer than the noise (h < ``_FINE``) the mass is the midpoint rule with
    its first correction, h*φ(u)*(1 + h²*(u² - 1)/24): the difference of two cdfs would
    round to 0 there (a log of 0) while the mass is h*φ(u), small but not 0.
    """
    u = np.asarray(u, dtype=float)
    if h < _FINE:
        return (math.log(h) - 0.5 * math.log(2.0 * math.pi) - 0.5 * u * u
                + np.log1p(h * h * (u * u - 1.0) / 24.0))
    a, b = -u - 0.5 * h, -u + 0.5 * h
    out = np.empty_like(u)
    above, below = a > 0.0, b < 0.0
    middle = ~(above | below)
    upper, lower = log_ndtr(-a[above]), log_ndtr(-b[above])
    out[above] = upper + np.log1p(-np.exp(lower - upper))
    upper, lower = log_ndtr(b[below]), log_ndtr(a[below])
    out[below] = upper + np.log1p(-np.exp(lower - upper))
    out[middle] = np.log1p(-(ndtr(a[middle]) + ndtr(-b[middle])))
    return out


@dataclass(frozen=True)
class DevianceTable:
    """r(u) of one angle's readings (count q [rad], noise σ [rad]), tabulated for u >= 0 (r is
    odd) and interpolated linearly; the slope of each piece is r' there, so r and r' agree
    as Gauss-Newton needs. Beyond the table r goes on along its last piece.

    Attributes:
        quantum: q [rad] (0: not quantised, r = u).
        sigma: σ [rad] used (at least ``MIN_NOISE_FRACTION`` * q).
        step: the grid step in u; values: r at u = 0, step, 2*step, ...
        rises: r[i + 1] - r[i] of each piece.
    """

    quantum: float
    sigma: float
    step: float
    values: FloatArray
    rises: FloatArray

    @classmethod
    def build(cls, quantum: float, sigma: float) -> DevianceTable:
        """The table for counts of ``quantum`` [rad] and noise ``sigma`` [rad]."""
        if quantum < 0.0 or sigma < 0.0 or not (quantum > 0.0 or sigma > 0.0):
            raise ValueError(f'need q >= 0, σ >= 0 and not both 0, got q = {quantum!r}, '
                             f'σ = {sigma!r}')
        sigma = max(sigma, MIN_NOISE_FRACTION * quantum)
        if quantum == 0.0:
            return cls(0.0, sigma, 1.0, np.array([0.0, 1.0]), np.array([1.0]))
        h = quantum / sigma
        grid = np.arange(0.0, 0.5 * h + _REACH + _STEP, _STEP)
        deviance = 2.0 * (log_count_probability(np.zeros(1), h)[0]
                          - log_count_probability(grid, h))
        values = np.sqrt(np.maximum(deviance, 0.0))
        return cls(quantum, sigma, _STEP, values, np.diff(values))

    @property
    def reach(self) -> float:
        """The table's last u [unitless]."""
        return self.step * (self.values.size - 1)

    def residuals(self, error: FloatArray) -> FloatArray:
        """r of ``error`` = model - reading [rad]."""
        return self.evaluate(error)[0]

    def slope(self, error: FloatArray) -> FloatArray:
        """dr/d(error) [1/rad] at ``error`` = model - reading [rad]."""
        return self.evaluate(error)[1]

    def evaluate(self, error: FloatArray) -> tuple[FloatArray, FloatArray]:
        """r and dr/d(error) [1/rad] at ``error`` = model - reading [rad]."""
        u = np.asarray(error, dtype=float) * (1.0 / self.sigma)
        # Non-finite or huge errors (a simulation gone astray) become a large finite misfit.
        position = np.nan_to_num(np.abs(u) * (1.0 / self.step), nan=_FAR, posinf=_FAR)
        position = np.minimum(position, _FAR)
        index = np.minimum(position.astype(np.intp), self.rises.size - 1)
        rise = self.rises[index]
        r = self.values[index] + (position - index) * rise
        return np.copysign(r, u), rise * (1.0 / (self.step * self.sigma))
