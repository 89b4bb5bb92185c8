"""Motor extrema from samples alone (no event log): for recordings and foreign plants.

Noisy or quantised positions go through ``noisy_extrema.TurningDetector`` (``HalfCycleAnalyzer``
picks the path); here: that path's helpers for whole arrays, ``estimate_noise`` (``noise.py``)
and ``rest_onset``, and the path for exact positions with velocities.

Fed one sample at a time, ``SampleExtremumFinder`` reports each extremum of θm between samples:

* with velocities (JointState.velocity): a sign change of θm' between two samples; the extremum
  is found from both samples' angles and velocities with a model whose acceleration may jump
  at the extremum (``_kinked_extremum``);
* without velocities: a sign change of the differences of θm; the extremum is the vertex of the
  parabola through the three samples around it.

A motor that stops (stiction) holds exactly the same angle from sample to sample: the first
repeated value (or a velocity of exactly 0 after motion) is reported as the final stop, at the
angle held and at the time the velocity extrapolates to zero.

Accuracy: docs/verification.md gives the error against the exact event log.
"""

from __future__ import annotations

from collections import deque

import numpy as np
import numpy.typing as npt

from servo_backlash.core.halfcycles.halfcycle import Extremum
from servo_backlash.core.halfcycles.samples.noise import estimate_noise, NoiseEstimate
from servo_backlash.core.halfcycles.samples.noisy_extrema import Turn, TurningDetector
from servo_backlash.core.model.params import PlantParams

__all__ = ['NoiseEstimate', 'SampleExtremumFinder', 'estimate_noise', 'rest_onset']

# A generic model for a signal whose physics is not given: K/T_m = 1e-6 s^-2 makes the contact
# shape s²/2 (a constant deceleration into the rest) to within 1e-7 relative over a second.
_GENERIC = PlantParams(1.0, 1e6, 0.0, 0.0)
GENERIC_HYSTERESES = 12.0


def rest_onset(
        time: npt.ArrayLike, angle: npt.ArrayLike, noise_level: float | None = None,
        params: PlantParams | None = None) -> int | None:
    """Index of the first sample of the final rest, or None if the signal still moves at the end.

    The samples (times [s], motor angles [rad]) go through ``TurningDetector`` (hysteresis above
    the noise: σ = ``noise_level`` [rad] if given, else estimated; the count always from the
    data), with the shapes of ``params`` if given, else a constant deceleration as the shape of
    the approach (fitted over readings within ``GENERIC_HYSTERESES``·h of the rest). The
    final rest is its last stop, when no motion beyond the noise follows; the index is that of
    the first sample at or after the stop's fitted onset. A signal that never moves beyond the
    noise rests from index 0.
    """
    t = np.asarray(time, dtype=float).ravel()
    x = np.asarray(angle, dtype=float).ravel()
    if t.size != x.size:
        raise ValueError(f'{t.size} times but {x.size} angles')
    if t.size == 0:
        return None
    if params is None:  # the generic shape holds near the rest only: a narrower fit band
        detector = TurningDetector(_GENERIC, noise_level, fit_hystereses=GENERIC_HYSTERESES)
    else:
        detector = TurningDetector(params, noise_level)
    last: Turn | None = None
    found = [item for k in range(t.size) for item in detector.feed(float(t[k]), float(x[k]))]
    for item in found + detector.flush():
        if isinstance(item, Turn):
            last = item
    if not (detector.moving or last is not None):
        return 0
    if last is None or not last.stop or detector.moving:
        return None
    return int(np.searchsorted(t, last.time, side='left'))


def _kinked_extremum(
        t0: float, x0: float, v0: float, t1: float, x1: float, v1: float,
) -> tuple[float, float]:
    """The velocity zero between two samples whose velocities have opposite signs.

    Model: the velocity is linear on each side of the extremum t*, with a different slope on
    each side — at a reversal the acceleration jumps, because the friction of eq. (4) changes
    sign. Matching both positions gives t* - t0 = (2(x1 - x0) - v1 h)/(v0 - v1), exact for
    piecewise-constant acceleration with or without a jump at t*.
    """
    h = t1 - t0
    tau = (2.0 * (x1 - x0) - v1 * h) / (v0 - v1)
    tau = min(max(tau, 0.0), h)
    return t0 + tau, x0 + 0.5 * v0 * tau


def _stop_time(t0: float, x0: float, v0: float, t1: float, x1: float) -> float:
    """When a motor moving at v0 at t0 came to rest at x1 (seen at t1): the velocity falls
    linearly to zero, so x1 - x0 = v0·(t* - t0)/2."""
    if v0 == 0.0:
        return t1
    return min(max(t0 + 2.0 * (x1 - x0) / v0, t0), t1)


def _parabola_vertex(
        ts: tuple[float, float, float], xs: tuple[float, float, float]) -> tuple[float, float]:
    (ta, tb, tc), (xa, xb, xc) = ts, xs
    d1 = (xb - xa) / (tb - ta)
    d2 = (xc - xb) / (tc - tb)
    curvature = (d2 - d1) / (tc - ta)  # half the second derivative
    if curvature == 0.0:
        return tb, xb
    t_star = 0.5 * (ta + tb) - d1 / (2.0 * curvature)
    t_star = min(max(t_star, ta), tc)
    return t_star, xb + d1 * (t_star - tb) + curvature * (t_star - ta) * (t_star - tb)


class SampleExtremumFinder:
    """Online detection of motor extrema in a stream of samples."""

    def __init__(self) -> None:
        self._samples: deque[tuple[float, float, float, float | None]] = deque(maxlen=3)
        self._direction = 0
        self._stopped = False

    def restart(self) -> None:
        """Forget the history (after an input change or a gap in the data)."""
        self._samples.clear()
        self._direction = 0
        self._stopped = False

    def feed(
            self, time: float, motor_angle: float, load_angle: float, input_angle: float,
            motor_velocity: float | None = None) -> Extremum | None:
        """Add a sample; returns the extremum found between the last samples, if any."""
        previous = self._samples[-1] if self._samples else None
        if previous is not None and time <= previous[0]:
            return None  # duplicate or out-of-order sample
        self._samples.append((time, motor_angle, load_angle, motor_velocity))
        if previous is None:
            return None
        t0, x0, _, v0 = previous
        if motor_velocity is not None and v0 is not None:
            return self._with_velocity(
                t0, x0, v0, time, motor_angle, motor_velocity, load_angle, input_angle)
        return self._from_positions(time, motor_angle, load_angle, input_angle, x0)

    def _with_velocity(
            self, t0: float, x0: float, v0: float, t1: float, x1: float, v1: float,
            load: float, input_angle: float) -> Extremum | None:
        if v1 == 0.0:
            stopped, self._stopped = self._stopped, True
            if stopped or self._direction == 0:
                return None
            self._direction = 0
            return Extremum(_stop_time(t0, x0, v0, t1, x1), x1, load, input_angle, final=True)
        self._stopped = False
        direction = 1 if v1 > 0.0 else -1 if v1 < 0.0 else 0
        if direction == 0:
            return None
        turned = self._direction != 0 and direction != self._direction and v0 != 0.0
        self._direction = direction
        if not turned:
            return None
        t_star, x_star = _kinked_extremum(t0, x0, v0, t1, x1, v1)
        return Extremum(t_star, x_star, load, input_angle)

    def _from_positions(
            self, t1: float, x1: float, load: float, input_angle: float,
            x0: float) -> Extremum | None:
        step = x1 - x0
        if step == 0.0:
            stopped, self._stopped = self._stopped, True
            if stopped or self._direction == 0:
                return None
            self._direction = 0
            return Extremum(self._samples[-2][0], x1, load, input_angle, final=True)
        self._stopped = False
        direction = 1 if step > 0.0 else -1
        turned = self._direction != 0 and direction != self._direction
        self._direction = direction
        if not turned or len(self._samples) < 3:
            return None
        (ta, xa, _, _), (tb, xb, _, _), _ = self._samples
        t_star, x_star = _parabola_vertex((ta, tb, t1), (xa, xb, x1))
        return Extremum(t_star, x_star, load, input_angle)
