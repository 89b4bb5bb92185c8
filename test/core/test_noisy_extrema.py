"""The sample detector on data as the plant node publishes it: a rest before the step.

The node samples the plant at its publish rate from before the first command, so the detector
estimates the noise on a rest (a signal sitting on a count flickers rarely: σ comes out low,
the hysteresis h is its floor of 2.5 counts) and then meets the first swing, whose reversal is
fast: at 100 Hz the motor may climb from 2h to h below the extremum between two readings.
Such a reversal must stay a reversal (no stop declared after a climb of zero time). The cases
are noise realisations of our sensor model found to drop the first half cycle that way; the
judge is the exact event log of the same run.
"""

from __future__ import annotations

import numpy as np
import pytest
from stamp_jitter import jittered

from servo_backlash.core.halfcycles.analyzer import HalfCycleAnalyzer
from servo_backlash.core.halfcycles.halfcycle import HalfCycle
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT
from servo_backlash.core.model.simulate import simulate_at

PARAMS = PlantParams(4.0, 1.0, 2.5, 1.0)
STEP = 10.0  # [rad], 10α
SIGMA = 3e-4  # [rad]
JITTER = 2e-4  # [s], uniform ± on each stamp
DURATION = 30.0  # [s] after the step: the motor has stuck by then


def node_like(rate: float, rest: float, seed: int, offset: bool) -> tuple[
        float, np.ndarray, np.ndarray, np.ndarray, list[HalfCycle]]:
    """Readings of a step after ``rest`` [s] at rest (plus up to one reading interval, drawn),
    at ``rate`` [Hz] with jittered stamps; the rest level drawn within a count if ``offset``.
    Returns the step time [s], stamps [s], motor and load readings [rad], exact half cycles."""
    count = int((rest + DURATION) * rate)
    rng = np.random.default_rng(seed)
    times = jittered(rng, count, rate, JITTER)
    times[0] = 0.0
    times = np.sort(times)
    step_at = rest + rng.uniform(0.0, 1.0 / rate)
    result = simulate_at(PARAMS, [step_at], [STEP], times)
    level = rng.uniform(0.0, TWELVE_BIT) if offset else 0.0
    motor, load = Encoder(TWELVE_BIT, SIGMA, seed).reader().read(
        result.motor_angle + level, result.load_angle + level)
    judge = HalfCycleAnalyzer(PARAMS)
    exact = [item.measured for item in map(judge.on_event, result.events) if item]
    return step_at, times, motor - level, load - level, exact


def online(step_at: float, times: np.ndarray, motor: np.ndarray,
           load: np.ndarray) -> list[HalfCycle]:
    """The readings one at a time, the step given when its instant has come (as the node)."""
    analyzer = HalfCycleAnalyzer(PARAMS)
    found: list[HalfCycle] = []
    stepped = False
    for k in range(times.size):
        if not stepped and times[k] >= step_at:
            analyzer.set_input(STEP)
            stepped = True
        item = analyzer.on_sample(float(times[k]), float(motor[k]), float(load[k]))
        if item is not None:
            found.append(item.measured)
    return found + [item.measured for item in analyzer.flush()]


# (rate [Hz], rest [s], seed, rest level within a count): realisations that dropped the first
# reversal (a stop declared after a climb from 2h to h that fell between two readings)
DROPPED = [(100.0, 0.5, 13, False), (100.0, 3.0, 5, False), (100.0, 3.0, 17, False),
           (100.0, 3.0, 25, True)]


@pytest.mark.parametrize(('rate', 'rest', 'seed', 'offset'), DROPPED)
def test_a_fast_first_reversal_after_a_rest_is_no_stop(
        rate: float, rest: float, seed: int, offset: bool) -> None:
    step_at, times, motor, load, exact = node_like(rate, rest, seed, offset)
    found = online(step_at, times, motor, load)
    assert len(exact) == 2 and exact[-1].final
    assert [(c.final, round(c.t_start)) for c in found] == [
        (c.final, round(c.t_start)) for c in exact], (found, exact)
    for got, true in zip(found, exact, strict=True):
        assert abs(got.t_start - true.t_start) <= 10e-3
        assert abs(got.t_end - true.t_end) <= 10e-3
        assert abs(got.decrement - true.decrement) <= 5e-3
