"""Extrema and half cycles from samples alone, against the exact event log.

The tolerances are the ones the README documents for the sample path; the noisy recordings
of issue 14 are in test_sample_accuracy.py."""

from __future__ import annotations

import numpy as np
import pytest
from stamp_jitter import jittered

from servo_backlash.core.halfcycles.analyzer import HalfCycleAnalyzer
from servo_backlash.core.halfcycles.halfcycle import half_cycles_from_events, HalfCycleTracker
from servo_backlash.core.halfcycles.samples.extrema import (
    estimate_noise,
    rest_onset,
    SampleExtremumFinder,
)
from servo_backlash.core.halfcycles.samples.noisy_extrema import Turn, TurningDetector
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT
from servo_backlash.core.model.simulate import simulate, simulate_at, SimulationResult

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


# -- the noise-aware path (issue 14): HalfCycleAnalyzer.on_sample, estimate_noise, rest_onset --


@pytest.mark.parametrize(('gain', 'friction'), CASES)
@pytest.mark.parametrize(('rate', 'with_velocity'), list(TOLERANCE))
def test_the_analyzer_keeps_the_clean_accuracy(
        gain: float, friction: float, rate: float, with_velocity: bool) -> None:
    """Exact samples through HalfCycleAnalyzer (the velocity path when velocities come with
    exact positions, else the fit): the README's tolerances still hold."""
    params = PlantParams(gain, 1.0, friction, 1.0)
    result = simulate(params, [0.0], [10.0], 40.0, rate)
    analyzer = HalfCycleAnalyzer(params, 10.0)
    found = []
    for k in range(result.t.size):
        velocity = float(result.motor_velocity[k]) if with_velocity else None
        item = analyzer.on_sample(float(result.t[k]), float(result.motor_angle[k]),
                                  float(result.load_angle[k]), velocity)
        if item is not None:
            found.append(item.measured)
    found += [item.measured for item in analyzer.flush()]
    exact = half_cycles_from_events(result.events, 1.0)
    assert len(found) == len(exact) >= 1
    assert [c.final for c in found] == [c.final for c in exact]
    tol_decrement, tol_period = TOLERANCE[(rate, with_velocity)]
    for sampled, true in zip(found, exact, strict=True):
        assert abs(sampled.decrement - true.decrement) <= tol_decrement
        assert abs(sampled.half_period - true.half_period) <= tol_period


def _noisy_step(gain: float, friction: float, alpha: float, duration: float,
                encoder: Encoder | None, seed: int = 0) -> SimulationResult:
    count = int(duration * 1000.0)
    rng = np.random.default_rng(seed)
    times = np.sort(jittered(rng, count))
    times[0] = 0.0
    return simulate_at(PlantParams(gain, 1.0, friction, alpha), [0.0], [10.0 * alpha],
                       np.sort(times), encoder=encoder)


@pytest.mark.parametrize(('resolution', 'sigma'), [
    (TWELVE_BIT, 3e-4), (TWELVE_BIT, 1e-3), (0.0, 3e-4), (1e-4, 1e-5)])
def test_estimate_noise_finds_sigma_and_the_count(resolution: float, sigma: float) -> None:
    result = _noisy_step(4.0, 2.5, 1.0, 6.0, Encoder(resolution, sigma, 3))
    found = estimate_noise(result.motor_angle, result.t)
    assert found.sigma == pytest.approx(sigma, rel=0.15)
    assert found.quantum == pytest.approx(resolution, rel=1e-9, abs=0.0)


def test_estimate_noise_of_exact_samples_is_zero() -> None:
    result = _noisy_step(4.0, 2.5, 1.0, 6.0, None)
    found = estimate_noise(result.motor_angle, result.t)
    assert found.quantum == 0.0 and found.sigma <= 1e-9


@pytest.mark.parametrize('with_model', [False, True])
@pytest.mark.parametrize(('gain', 'friction', 'alpha', 'tolerance'), [
    (4.0, 2.5, 1.0, 10e-3), (2.0, 2.5, 1.0, 10e-3), (4.0, 0.125, 0.05, 20e-3)])
def test_rest_onset_is_the_exact_stop(
        gain: float, friction: float, alpha: float, tolerance: float, with_model: bool) -> None:
    """Within 10 ms (20 ms at α = 0.05) with a generic deceleration; a third of that with
    the model's shapes."""
    result = _noisy_step(gain, friction, alpha, 12.0, Encoder(TWELVE_BIT, 3e-4, 8))
    stick = [e.time for e in result.events if e.kind.value == 'stick']
    assert len(stick) == 1
    index = rest_onset(result.t, result.motor_angle,
                       params=result.params if with_model else None)
    assert index is not None
    assert abs(result.t[index] - stick[0]) <= tolerance / (3.0 if with_model else 1.0)


def test_no_rest_while_ringing_and_a_still_signal_rests_from_the_start() -> None:
    ringing = _noisy_step(10.0, 0.0, 1.0, 10.0, Encoder(TWELVE_BIT, 3e-4, 2))
    assert rest_onset(ringing.t, ringing.motor_angle) is None
    still = Encoder(TWELVE_BIT, 3e-4, 5).reader().read(np.full(3000, 0.3), np.zeros(3000))[0]
    assert rest_onset(np.arange(3000) * 1e-3, still) == 0
    with pytest.raises(ValueError, match='3 times but 2 angles'):
        rest_onset([0.0, 1.0, 2.0], [0.0, 1.0])


@pytest.mark.parametrize(('level', 'slope'), [(0.0, 0.0), (0.3, 0.0), (0.75 * TWELVE_BIT, 0.0),
                                              (0.0, 0.02), (1.0, -0.05)])
def test_noise_and_repeated_counts_make_no_extremum(level: float, slope: float) -> None:
    """A still or slowly creeping angle (each count held for tens of samples) read by the
    noisy 12-bit encoder: no extremum and no stop, online or at the end."""
    n = 20_000
    t = np.arange(n) * 1e-3
    angle = np.asarray(level + slope * t, dtype=np.float64)
    motor, load = Encoder(TWELVE_BIT, 3e-4, 12).reader().read(angle, np.zeros(n))
    analyzer = HalfCycleAnalyzer(PlantParams(4.0, 1.0, 2.5, 1.0))
    detector = TurningDetector(PlantParams(4.0, 1.0, 2.5, 1.0))
    for k in range(n):
        assert analyzer.on_sample(float(t[k]), float(motor[k]), float(load[k])) is None
        assert not [x for x in detector.feed(float(t[k]), float(motor[k]))
                    if isinstance(x, Turn)]
    assert analyzer.flush() == []
    assert not [x for x in detector.flush() if isinstance(x, Turn) and not x.stop]
