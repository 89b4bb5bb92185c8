"""Whether a running extreme of the signal is a stop: the wait before the test, and the test.

A signal that stays within h of its running extreme is tested for a stop once it has stayed
there ``STOP_FACTOR`` times as long as it took to climb from 2h to h below it (``climb``), and,
for the load, as long again as the motor may take to cross the gap (``gap_wait``). The test
(``turns_back``) compares a fit that lets the signal turn back with one that rests.
"""

from __future__ import annotations

import math

from servo_backlash.core.halfcycles.samples.noise import NoiseEstimate
from servo_backlash.core.halfcycles.samples.turn_fit import Turn
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.theory.transient import half_cycle

__all__ = ['climb', 'gap_wait', 'STOP_FACTOR', 'STOP_MIN_SAMPLES', 'turns_back']

STOP_FACTOR = 10.0
STOP_MIN_SAMPLES = 3


def climb(times: list[float], angles: list[float], first: int, i: int, extreme: float,
          direction: int, hysteresis: float) -> tuple[int, float]:
    """The rest onset of the running extreme at list position ``i`` (the first reading of the
    run within h of it, back to list position ``first``) and the wait before a stop test:
    ``STOP_FACTOR`` times the climb from the last reading more than 2h below to that onset
    (inf if not seen climbing from 2h below since ``first``)."""
    while i > first and (angles[i - 1] - extreme) * direction >= -hysteresis:
        i -= 1
    onset = i
    while i > first and (angles[i - 1] - extreme) * direction >= -2.0 * hysteresis:
        i -= 1
    # the climb from the last reading more than 2h below: at least one reading interval, also
    # when no reading fell between 2h and h below (a fast approach); not seen climbing from 2h
    # below since the last turning point: no rest yet
    wait = STOP_FACTOR * (times[onset] - times[i - 1]) if i > first else math.inf
    return onset, wait


def gap_wait(params: PlantParams, input_angle: float, extreme: float, direction: int) -> float:
    """How long the load may rest while the motor crosses the gap [s]: 1.5·t2 of eq. (21)
    for the motor's extremum θm = θo ± α at the load's ``extreme`` θo (0 if the closed form
    says the motor sticks)."""
    alpha = params.backlash_half_width
    motor = extreme + direction * alpha
    if alpha <= 0.0:
        return 0.0
    equilibrium = input_angle + params.input_offset
    phi = (motor - equilibrium) * direction / alpha
    if not phi > 1.0:
        return 0.0  # the drive pushes on: the motor sticks there
    solution = half_cycle(params, phi)
    return 0.0 if solution.gap_time is None else 1.5 * solution.gap_time


def turns_back(moving: Turn, resting: Turn, noise: NoiseEstimate | None, count: int,
               direction: int) -> bool:
    """Whether ``count`` readings show motion beyond the noise: the fit that lets the signal
    turn back (``moving``, a_R free) turns back and beats the stop fit (``resting``) by more
    than 25 reading variances (the residual variance of the moving fit, at least σ² + q²/12)."""
    variance = 0.0 if noise is None else noise.sigma ** 2 + noise.quantum ** 2 / 12.0
    # the readings' variance about the better fit, and at least that of the noise: exact
    # readings (σ found ~1e-13 rad) leave the shapes' own misfit as the variance
    variance = max(variance, moving.rms ** 2)
    gain = (resting.rms ** 2 - moving.rms ** 2) * count
    return moving.right_acceleration * direction < 0.0 and gain > 25.0 * variance
