"""One turning point fitted over a window of readings: the window's edges and the fit.

The readings are the detector's lists (times, angles, companion values); a window is given by
list positions. It holds the readings within a band of the extreme's angle: on the left the
band, at most ``CONTACT_SHARE`` of the contact travel (``left_limit``), back to the turning
point before and ``FIT_SECONDS`` (``left_start``); on the right the band, at most ``GAP_SHARE``
of the gap travel (``right_limit``, ``right_end``). ``fit_turn`` refines the extremum with
``peakfit.fit_peak`` at the readings' own times, and after a stop takes the rest level without
the rounding's bias (``noise.rest_level``).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from servo_backlash.core.halfcycles.samples.noise import NoiseEstimate, rest_level
from servo_backlash.core.halfcycles.samples.peakfit import fit_peak, STUCK, TIME_TOLERANCE
from servo_backlash.core.model.params import PlantParams

__all__ = [
    'FIT_MIN_SAMPLES', 'FIT_SECONDS', 'fit_turn', 'left_limit', 'left_start', 'right_end',
    'right_limit', 'Turn',
]

FIT_SECONDS = 2.0
FIT_MIN_SAMPLES = 3
CONTACT_SHARE = 0.9  # of the contact travel before an extremum, at most, in its fit
GAP_SHARE = 0.9  # of the gap travel 2α after a motor extremum, at most, in its fit
FINE_HYSTERESIS = 1e-6  # rad: below this (finer than any encoder) the readings count as exact
FINE_TIME_TOLERANCE = 1e-12  # s: how closely t* is located in exact readings


@dataclass(frozen=True)
class Turn:
    """A turning point of the signal: time [s], angle [rad], ``sign`` +1 at a maximum and -1 at
    a minimum, ``stop`` when the signal stayed there; ``other``, the companion value fed with
    the reading nearest to the time; the fit's accelerations on the two sides [rad/s²] and rms
    residual [rad] (NaN when too few readings were there to fit)."""

    time: float
    angle: float
    sign: int
    stop: bool
    other: float = math.nan
    left_acceleration: float = math.nan
    right_acceleration: float = math.nan
    rms: float = math.nan


def left_limit(band: float, hysteresis: float, alpha: float, angle: float,
               previous: float | None) -> float:
    """How far from the extreme's ``angle`` the readings before it are fitted [rad]: the
    ``band``, at most ``CONTACT_SHARE`` of the contact travel since the ``previous`` extreme
    (its travel less the gap 2α; but never less than 2h)."""
    if previous is None:
        return band
    contact = abs(angle - previous) - 2.0 * alpha
    return min(band, max(CONTACT_SHARE * contact, 2.0 * hysteresis))


def right_limit(band: float, alpha: float) -> float:
    """How far from the extreme's angle the readings after it are fitted [rad]: the ``band``,
    at most ``GAP_SHARE`` of the gap travel 2α."""
    return min(band, GAP_SHARE * 2.0 * alpha) if alpha > 0.0 else band


def right_end(angles: list[float], j: int, stop: int, angle: float, limit: float) -> int:
    """List position where the fit window of an extreme at list position ``j`` ends (one past
    its last reading): readings within ``limit`` of its ``angle``, before list position
    ``stop``; at least FIT_MIN_SAMPLES after it when there are."""
    right = j + 1
    while right < stop and abs(angles[right] - angle) <= limit:
        right += 1
    return max(right, min(j + 1 + FIT_MIN_SAMPLES, stop))


def left_start(times: list[float], angles: list[float], i: int, angle: float, limit: float,
               first: int) -> int:
    """List position where the fit window of an extreme at list position ``i`` begins:
    readings within ``limit`` of its ``angle``, back to list position ``first`` (the turning
    point before) and at most FIT_SECONDS; at least FIT_MIN_SAMPLES before it when there are."""
    centre = i
    t_first = times[i] - FIT_SECONDS
    while i > first and abs(angles[i - 1] - angle) <= limit and times[i - 1] >= t_first:
        i -= 1
    return min(i, max(centre - FIT_MIN_SAMPLES, first))


def fit_turn(params: PlantParams, hysteresis: float, noise: NoiseEstimate | None,
             readings: tuple[list[float], list[float], list[float]], left: int, centre: int,
             right: int, pieces: tuple[str, str], sign: int, stop: bool,
             angle: float | None = None, latest: float = math.inf,
             debias: bool = True) -> Turn:
    """Fit readings [left, right) (list positions of ``readings``: times, angles, companion
    values) around ``centre`` with the shapes ``pieces``; t* is sought among the readings within
    2h of the extreme (and one beyond on each side), no later than ``latest``. Too few readings,
    or a fit that fails, give the centre reading itself."""
    times, angles, others = readings
    t = np.array(times[left:right])
    x = np.array(angles[left:right])
    angle = angles[centre] if angle is None else angle
    if t.size < 3:
        return Turn(times[centre], angle, sign, stop, others[centre])
    inside = np.flatnonzero(np.abs(x - angle) <= 2.0 * hysteresis)
    if not inside.size:
        inside = np.array([centre - left])
    lo_i = max(int(inside[0]) - 1, 0)
    hi_i = min(int(inside[-1]) + 1, t.size - 1)
    bracket = (float(t[lo_i]), max(min(float(t[hi_i]), latest), float(t[lo_i])))
    # readings without noise or counts locate t* far closer than noisy ones can
    tolerance = TIME_TOLERANCE if hysteresis > FINE_HYSTERESIS else FINE_TIME_TOLERANCE
    fitted = fit_peak(params, pieces, t, x, bracket, time_tolerance=tolerance)
    if debias and pieces[1] == STUCK and noise is not None and noise.quantum > 0.0:
        after = x[t > fitted.time]  # at rest: the level without the rounding's bias
        if after.size > FIT_MIN_SAMPLES:
            fitted = fit_peak(params, pieces, t, x, bracket, rest_level(after, noise), tolerance)
    if not (math.isfinite(fitted.time) and math.isfinite(fitted.angle)):
        return Turn(times[centre], angle, sign, stop, others[centre])
    nearest = left + int(np.argmin(np.abs(t - fitted.time)))
    return Turn(fitted.time, fitted.angle, sign, stop, others[nearest],
                fitted.left_acceleration, fitted.right_acceleration, fitted.rms)
