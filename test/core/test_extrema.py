"""Extrema and half cycles from samples alone, against the exact event log.

The tolerances are the ones the README documents for the sample path."""

from __future__ import annotations

import pytest

from servo_backlash.core.extrema import SampleExtremumFinder
from servo_backlash.core.halfcycles import half_cycles_from_events, HalfCycleTracker
from servo_backlash.core.params import PlantParams
from servo_backlash.core.simulate import simulate

CASES = [(4.0, 2.5), (4.0, 4.0), (2.0, 2.5), (4.0, 0.0), (10.0, 0.0), (10.0, 1.0)]
# (rate, with velocity) -> (decrement tolerance, half-period tolerance [s])
TOLERANCE = {
    (500.0, True): (1e-8, 1e-6),
    (100.0, True): (1e-6, 1e-4),
    (500.0, False): (1e-6, 1.0 / 500.0),
    (100.0, False): (5e-5, 1.0 / 100.0),
}


@pytest.mark.parametrize(('gain', 'friction'), CASES)
@pytest.mark.parametrize(('rate', 'with_velocity'), list(TOLERANCE))
def test_sample_half_cycles_match_the_exact_ones(
        gain: float, friction: float, rate: float, with_velocity: bool) -> None:
    params = PlantParams(gain, 1.0, friction, 1.0)
    result = simulate(params, [0.0], [10.0], 40.0, rate)
    finder = SampleExtremumFinder()
    tracker = HalfCycleTracker(1.0)
    found, cycles = [], []
    for k in range(result.t.size):
        velocity = float(result.motor_velocity[k]) if with_velocity else None
        extremum = finder.feed(float(result.t[k]), float(result.motor_angle[k]),
                               float(result.load_angle[k]), 10.0, velocity)
        if extremum is not None:
            found.append(extremum)
            cycle = tracker.feed(extremum)
            if cycle is not None:
                cycles.append(cycle)
    exact = half_cycles_from_events(result.events, 1.0)
    assert len(found) == len(result.extrema)
    assert [e.final for e in found] == [e.kind.value == 'stick' for e in result.extrema]
    assert len(cycles) == len(exact) >= 1
    tol_decrement, tol_period = TOLERANCE[(rate, with_velocity)]
    for sampled, true in zip(cycles, exact, strict=True):
        assert abs(sampled.decrement - true.decrement) <= tol_decrement
        assert abs(sampled.half_period - true.half_period) <= tol_period
        assert abs(sampled.amplitude - true.amplitude) <= tol_decrement * true.amplitude


def test_duplicate_and_out_of_order_samples_are_ignored() -> None:
    finder = SampleExtremumFinder()
    assert finder.feed(0.0, 0.0, 0.0, 1.0, 1.0) is None
    assert finder.feed(0.0, 5.0, 0.0, 1.0, 1.0) is None
    assert finder.feed(-1.0, 5.0, 0.0, 1.0, 1.0) is None
    assert finder.feed(1.0, 1.0, 0.0, 1.0, 0.5) is None
    extremum = finder.feed(2.0, 1.2, 0.0, 1.0, -0.5)
    assert extremum is not None and 1.0 < extremum.time < 2.0


def test_restart_forgets_the_direction() -> None:
    finder = SampleExtremumFinder()
    finder.feed(0.0, 0.0, 0.0, 0.0, 1.0)
    finder.feed(1.0, 1.0, 0.0, 0.0, 1.0)
    finder.restart()
    assert finder.feed(2.0, 0.5, 0.0, 0.0, -1.0) is None
    assert finder.feed(3.0, 0.0, 0.0, 0.0, -1.0) is None
