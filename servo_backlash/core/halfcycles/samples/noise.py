"""The noise of a position signal, found from the data: white noise σ and the encoder's count.

Readings are modelled as ``q·round((θ + n)/q)`` (``core/model/sensor.py``): n white Gaussian of σ,
q the count (0: not quantised). Both are found from the readings alone:

* q: the largest step of which every step between successive readings is a whole number
  (Euclid's algorithm in floats from the first step on); 0 if that would be more than 64
  times finer than the first step, as for readings that are not quantised;
* σ of readings that are not quantised: every 4th reading against the cubic through its two
  neighbours on each side, at their own times: r = x_k - Σ w_j·x_j with Var r = s²·(1 + Σw²)
  for white errors of variance s²; σ² from the median of r²/(1 + Σw²) (÷ 0.4549, the median of
  χ² with one degree of freedom), so kinks (a contact) and the signal's own fourth derivative
  do not count;
* σ of quantised readings: the rounding error is white only while the signal moves over
  several counts, so blocks of 32 readings spanning 4 counts or more are each fitted by a
  cubic at their times; the median residual variance of those blocks (χ² with 28 degrees of
  freedom) is s² = σ² + q²/12. With fewer than 4 such blocks, σ² is the mean (not the median:
  a resting signal flickers between counts only now and then) of the local r²/(1 + Σw²),
  rounding counted as noise: off either way on a rest (one mid-count rarely flickers, σ comes
  out low; one near a count's edge flickers often, σ comes out high), bounded below by the
  hysteresis floor of 2.5 counts and replaced once the signal has moved over 4 blocks.

``hysteresis`` is the excursion that noise alone never makes: q + 11·σ (the peak-to-peak of the
rounding plus ±5.5σ of the noise, a 4e-8 chance per sample), and at least 2.5 counts: a
signal resting on a count flickers to both neighbours now and then, 2 counts peak to peak,
even when σ, estimated from the few flickers seen so far, is small.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
import numpy.typing as npt

__all__ = ['estimate_noise', 'HYSTERESIS_SIGMAS', 'mad_sigma', 'NoiseEstimate', 'NoiseRenewal',
           'NoiseTracker', 'rest_level', 'rough_noise', 'second_difference', 'warmed_up',
           'WARM_UP']

HYSTERESIS_SIGMAS = 11.0
HYSTERESIS_COUNTS = 2.5
ENOUGH = 1 << 13  # local residuals (and ENOUGH/32 moving blocks) after which the sums stop
_MIN_MOVING = 4
_BLOCK = 32
_BLOCK_TERMS = 4  # a cubic per block
_MOVING_COUNTS = 4.0
_CHI2_1_MEDIAN = 0.454936423119572  # median of χ² with one degree of freedom
_WHOLE = 1e-6  # a step is a whole number of counts within this fraction of a count
_FINEST = 64  # a count found more than 64 times finer than the first step seen: not quantised
_MAD_TO_SIGMA = 0.6744897501960817  # the median absolute deviation of a unit Gaussian
WARM_UP = 256  # readings held back for the first noise estimate
WARM_UP_STEPS = 8  # ... and until this many of them differed from the one before
WARM_UP_LIMIT = 1 << 16  # ... but no more readings than this
RENEWAL_LIMIT = 1 << 16  # readings between two renewals of the estimate, at most


@dataclass(frozen=True)
class NoiseEstimate:
    """The noise of a position signal.

    Attributes:
        sigma: σ of the white noise added before quantisation [rad].
        quantum: the encoder's count q [rad] (0: the readings are not quantised).
    """

    sigma: float
    quantum: float

    @property
    def hysteresis(self) -> float:
        """The smallest excursion taken for motion: q + 11·σ, and at least 2.5·q [rad]."""
        return max(self.quantum + HYSTERESIS_SIGMAS * self.sigma,
                   HYSTERESIS_COUNTS * self.quantum)


class NoiseTracker:
    """The online form of ``estimate_noise``: fed one reading at a time, sums kept."""

    def __init__(self) -> None:
        self._t: list[float] = []
        self._x: list[float] = []
        self._min_step = math.inf
        self._steps: list[float] = []
        self._whole = True
        self._blocks: list[tuple[float, float]] = []  # (residual variance, range) per block
        self._moving: list[float] = []  # residual variance of each block spanning 4 counts
        self._local: list[float] = []  # r²/(1 + Σw²) of every 4th reading
        self._recent: list[tuple[float, float]] = []
        self.count = 0
        self.steps = 0  # readings that differed from the one before
        self.full = False  # enough is known: more readings no longer change the estimate

    def feed(self, time: float, angle: float) -> None:
        """Add a reading [s], [rad] (the sums stop growing once they hold ``ENOUGH`` blocks and
        local residuals: the estimate is then that of the data so far)."""
        self.count += 1
        if self.full:
            return
        if not self.count & 1023 and self._filled():
            self.full = True
        x = self._x
        if x:
            step = abs(angle - x[-1])
            if step > 0.0:
                self._note_step(step)
        self._t.append(time)
        x.append(angle)
        recent = self._recent
        recent.append((time, angle))
        if len(recent) == 5:
            self._local_residual(recent)
            del recent[:4]
        if len(x) >= _BLOCK:
            self._close_block()

    def _local_residual(self, points: list[tuple[float, float]]) -> None:
        """The middle reading against the cubic through the other four, at their times."""
        tk, xk = points[2]
        others = points[:2] + points[3:]
        predicted = gain = 0.0
        for j, (tj, xj) in enumerate(others):
            w = 1.0
            for m, (tm, _) in enumerate(others):
                if m != j:
                    w *= (tk - tm) / (tj - tm)
            predicted += w * xj
            gain += w * w
        if math.isfinite(predicted):
            self._local.append((xk - predicted) ** 2 / (1.0 + gain))

    def _filled(self) -> bool:
        self._fold()
        return len(self._local) >= ENOUGH and (
            len(self._moving) >= ENOUGH // _BLOCK or self.quantum() == 0.0)

    def _close_block(self) -> None:
        values = self._x
        q = self._min_step
        if not (self._whole and max(values) - min(values) >= _MOVING_COUNTS * q):
            self._t.clear()
            self._x.clear()
            return  # not quantised, or not moving over 4 counts: no use for this block
        t = np.array(self._t)
        x = np.array(values)
        self._t.clear()
        self._x.clear()
        span = t[-1] - t[0]
        if not span > 0.0:
            return
        s = (t - t[0]) / span
        basis = np.stack([np.ones_like(s), s, s * s, s * s * s], axis=1)
        _, residual, rank, _ = np.linalg.lstsq(basis, x - x[0], rcond=None)
        if rank < _BLOCK_TERMS:
            return
        ss = float(residual[0]) if residual.size else 0.0
        self._blocks.append((ss / (x.size - _BLOCK_TERMS), float(x.max() - x.min())))

    def _note_step(self, step: float) -> None:
        self.steps += 1
        if not math.isfinite(self._min_step):
            self._min_step = step
        if self._whole:
            self._steps.append(step)
            if len(self._steps) >= 4096:
                self._check_steps()

    def _check_steps(self) -> None:
        q = self._min_step
        for step in self._steps:
            counts = step / q
            if abs(counts - round(counts)) <= _WHOLE + 1e-12 * counts:
                continue
            finer = _common_count(q, step)  # e.g. the first steps were all 2 counts or more
            if finer < q / _FINEST:
                self._whole = False
                break
            q = finer
        self._min_step = q
        self._steps.clear()

    def _fold(self) -> None:
        q = self.quantum()
        for variance, spread in self._blocks:
            if q > 0.0 and spread >= _MOVING_COUNTS * q * (1.0 - _WHOLE):
                self._moving.append(variance)
        self._blocks.clear()

    def quantum(self) -> float:
        """q found so far [rad] (0 until two readings differ, or if not quantised).

        Online and step by step; ``identify.start.quantum_of`` finds q of a whole record at
        once, ``rough_noise`` a first guess that an outlier cannot spoil."""
        if self._steps:
            self._check_steps()
        return self._min_step if self._whole and math.isfinite(self._min_step) else 0.0

    def estimate(self) -> NoiseEstimate:
        """The estimate from every reading so far (σ = 0 before the first block)."""
        self._fold()
        q = self.quantum()
        if q > 0.0 and len(self._moving) >= _MIN_MOVING:
            variance = _median(self._moving) - q * q / 12.0
        elif q > 0.0 and self._local:
            # the rounding not yet seen white: counted as noise (an overestimate); the mean,
            # since a resting signal's rare flicker leaves the median at 0
            variance = float(np.mean(self._local))
        elif self._local:
            variance = float(np.median(self._local)) / _CHI2_1_MEDIAN
        else:
            variance = 0.0
        return NoiseEstimate(math.sqrt(max(variance, 0.0)), q)


def warmed_up(held: int, steps: int) -> bool:
    """Whether ``held`` readings (``steps`` of them differing from the one before) are enough
    for the first estimate: ``WARM_UP``, more while fewer than ``WARM_UP_STEPS`` moved (a
    signal resting at the start), at most ``WARM_UP_LIMIT``."""
    return not (held < WARM_UP or (steps < WARM_UP_STEPS and held < WARM_UP_LIMIT))


class NoiseRenewal:
    """The noise of a stream, renewed as it grows: the estimate of ``tracker`` (σ replaced by
    ``noise_level`` when given) is due again once the readings have doubled since the last one
    (at least ``WARM_UP``, at most ``RENEWAL_LIMIT`` more); due first at ``WARM_UP``.

    Attributes:
        tracker: the readings the estimate is made from (fed by the user).
        due_at: the tracker count at which the next estimate is due (inf: never).
    """

    def __init__(self, noise_level: float | None = None) -> None:
        self.noise_level = noise_level
        self.tracker = NoiseTracker()
        self.due_at: float = WARM_UP

    def due(self) -> bool:
        """Whether the estimate is due (``renew``)."""
        return self.tracker.count >= self.due_at

    def renew(self) -> NoiseEstimate:
        """The estimate from the readings so far; the next one is due after as many again."""
        count = self.tracker.count
        self.due_at = count + min(max(count, WARM_UP), RENEWAL_LIMIT)
        return self.given(self.tracker.estimate())

    def given(self, estimate: NoiseEstimate) -> NoiseEstimate:
        """``estimate`` with σ = ``noise_level`` if that is given."""
        return estimate if self.noise_level is None else NoiseEstimate(
            self.noise_level, estimate.quantum)


def second_difference(t0: float, x0: float, t1: float, x1: float, t2: float,
                      x2: float) -> float:
    """The second difference of three readings at their own times, scaled to their mean
    interval [rad]: the change of slope times (t2 - t0)/2."""
    left, right = t1 - t0, t2 - t1
    return ((x2 - x1) / right - (x1 - x0) / left) * 0.5 * (left + right)


def mad_sigma(values: npt.ArrayLike, gain: float = 1.0) -> float:
    """σ of the white noise behind ``values`` whose own σ is ``gain``·σ, from their median
    absolute deviation (robust to a few outliers)."""
    v = np.asarray(values, dtype=float)
    return float(np.median(np.abs(v - np.median(v)))) / (_MAD_TO_SIGMA * gain)


def rough_noise(time: npt.ArrayLike, angle: npt.ArrayLike) -> NoiseEstimate:
    """A first guess of the noise that a few outliers do not spoil (they inflate the σ of
    ``NoiseTracker`` and can hide the count from its Euclid's algorithm): σ from the median
    absolute deviation of the second differences (each √6·σ for white noise), the smallest
    step between successive readings as the count."""
    t = np.asarray(time, dtype=float)
    x = np.asarray(angle, dtype=float)
    sigma = 0.0
    if t.size >= 3:
        second = [second_difference(*p) for p in zip(
            t[:-2].tolist(), x[:-2].tolist(), t[1:-1].tolist(), x[1:-1].tolist(),
            t[2:].tolist(), x[2:].tolist(), strict=True)]
        sigma = mad_sigma(second, math.sqrt(6.0))
    steps = np.abs(np.diff(x))
    steps = steps[steps > 0.0]
    return NoiseEstimate(sigma, float(steps.min()) if steps.size else 0.0)


def _common_count(a: float, b: float) -> float:
    """The largest q of which both a and b are whole multiples (Euclid in floats, to a
    millionth of the smaller one)."""
    a, b = max(a, b), min(a, b)
    tolerance = _WHOLE * b
    while b > tolerance:
        r = math.fmod(a, b)
        if b - r <= tolerance:
            r = 0.0
        a, b = b, r
    return a


def _median(variances: list[float]) -> float:
    """The variance from the median of block variances (χ² with ν = 28: median/mean from the
    Wilson-Hilferty approximation), robust to the few blocks holding a kink."""
    nu = _BLOCK - _BLOCK_TERMS
    return float(np.median(variances)) / (1.0 - 2.0 / (9.0 * nu)) ** 3


def estimate_noise(
        angle: npt.ArrayLike, time: npt.ArrayLike | None = None) -> NoiseEstimate:
    """σ and q of a sampled angle [rad] (times [s] of the samples; a uniform grid if None)."""
    x = np.asarray(angle, dtype=float).ravel()
    t = np.arange(x.size, dtype=float) if time is None else np.asarray(
        time, dtype=float).ravel()
    if t.size != x.size:
        raise ValueError(f'{x.size} angles but {t.size} times')
    tracker = NoiseTracker()
    for k in range(x.size):
        tracker.feed(float(t[k]), float(x[k]))
    return tracker.estimate()


def rest_level(readings: npt.ArrayLike, noise: NoiseEstimate) -> float:
    """The angle [rad] a resting signal holds, from its quantised noisy readings.

    The mean of the readings is biased towards the nearest count when σ is small beside q;
    the level is the x whose expected reading, Σ_c c·[Φ((c + q/2 - x)/σ) - Φ((c - q/2 - x)/σ)],
    equals that mean (bisection; the mean itself when σ = 0 or q = 0).
    """
    values = np.asarray(readings, dtype=float)
    mean = float(values.mean())
    q, sigma = noise.quantum, noise.sigma
    if q <= 0.0 or sigma <= 0.0 or values.size == 0:
        return mean
    reach = int(math.ceil(6.0 * sigma / q)) + 1

    def expected(x: float) -> float:
        centre = round(x / q)
        total = 0.0
        for c in range(centre - reach, centre + reach + 1):
            upper = math.erf(((c + 0.5) * q - x) / (sigma * math.sqrt(2.0)))
            lower = math.erf(((c - 0.5) * q - x) / (sigma * math.sqrt(2.0)))
            total += c * q * 0.5 * (upper - lower)
        return total

    lo, hi = mean - q, mean + q
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if expected(mid) < mean:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)
