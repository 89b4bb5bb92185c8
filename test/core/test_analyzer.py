from __future__ import annotations

import math

import numpy as np
import pytest
from stamp_jitter import jittered

from servo_backlash.core.halfcycles.analyzer import HalfCycleAnalyzer
from servo_backlash.core.halfcycles.halfcycle import half_cycles_from_events, HalfCycle
from servo_backlash.core.halfcycles.samples.noisy_extrema import FIT_SECONDS
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT
from servo_backlash.core.model.simulate import simulate, simulate_at, SimulationResult


@pytest.mark.parametrize(('gain', 'friction'), [(4.0, 2.5), (4.0, 0.0), (10.0, 0.0), (2.0, 1.0)])
def test_measured_and_predicted_agree_on_the_exact_path(gain: float, friction: float) -> None:
    params = PlantParams(gain, 1.0, friction, 1.0)
    result = simulate(params, [0.0], [10.0], 40.0, 10.0)
    analyzer = HalfCycleAnalyzer(params)
    analyzed = [a for a in map(analyzer.on_event, result.events) if a is not None]
    assert [a.measured for a in analyzed] == half_cycles_from_events(result.events, 1.0)
    assert analyzed
    for item in analyzed:
        assert item.outcome in ('oscillates', 'no_overshoot')
        assert abs(item.decrement_error) <= 1e-9
        assert abs(item.half_period_error) <= 1e-9


def test_chain_restarts_at_an_input_change() -> None:
    params = PlantParams(4.0, 1.0, 0.0, 1.0)
    result = simulate(params, [0.0, 8.0], [10.0, 0.0], 20.0, 10.0)
    analyzer = HalfCycleAnalyzer(params)
    analyzed = [a for a in map(analyzer.on_event, result.events) if a is not None]
    assert all(not (a.measured.t_start < 8.0 < a.measured.t_end) for a in analyzed)
    assert {a.measured.input_angle for a in analyzed} == {10.0, 0.0}


def test_sample_path_uses_the_last_input() -> None:
    params = PlantParams(4.0, 1.0, 2.5, 1.0)
    result = simulate(params, [0.0], [10.0], 40.0, 500.0)
    analyzer = HalfCycleAnalyzer(params)
    analyzer.set_input(10.0)
    analyzed = [a for k in range(result.t.size) if (a := analyzer.on_sample(
        float(result.t[k]), float(result.motor_angle[k]), float(result.load_angle[k]),
        float(result.motor_velocity[k]))) is not None]
    exact = half_cycles_from_events(result.events, 1.0)
    assert len(analyzed) == len(exact) == 2
    for item, true in zip(analyzed, exact, strict=True):
        assert abs(item.measured.decrement - true.decrement) <= 1e-8
        assert abs(item.decrement_error) <= 1e-8


def test_no_prediction_without_backlash() -> None:
    params = PlantParams(10.0, 1.0, 1.0, 0.0)
    result = simulate(params, [0.0], [1.0], 10.0, 10.0)
    analyzed = [a for a in map(HalfCycleAnalyzer(params).on_event, result.events) if a]
    assert analyzed and all(a.outcome == 'not_applicable' for a in analyzed)
    assert all(math.isnan(a.predicted_decrement) for a in analyzed)


# -- the sample path on noisy recordings (issue 14) -------------------------------------------


def _noisy(params: PlantParams, input_times: list[float], inputs: list[float],
           duration: float, seed: int) -> SimulationResult:
    count = int(duration * 1000.0)
    rng = np.random.default_rng(seed)
    times = np.sort(jittered(rng, count))
    times[0] = 0.0
    return simulate_at(params, input_times, inputs, times,
                       encoder=Encoder(TWELVE_BIT, 3e-4, seed))


def _feed(analyzer: HalfCycleAnalyzer, result: SimulationResult,
          input_times: list[float], inputs: list[float]) -> list[tuple[float, HalfCycle]]:
    """(time of the sample that returned it, half cycle), input changes at their times."""
    found = []
    j = 0
    for k in range(result.t.size):
        t = float(result.t[k])
        while j < len(input_times) and input_times[j] <= t:
            analyzer.set_input(inputs[j])
            j += 1
        item = analyzer.on_sample(t, float(result.motor_angle[k]), float(result.load_angle[k]))
        if item is not None:
            found.append((t, item.measured))
    return found + [(math.inf, item.measured) for item in analyzer.flush()]


@pytest.mark.parametrize('noise_level', [None, 3e-4])
@pytest.mark.parametrize(('gain', 'friction'), [(4.0, 0.0), (10.0, 2.5), (2.0, 2.5)])
def test_noisy_half_cycles_come_a_bounded_time_late(
        gain: float, friction: float, noise_level: float | None) -> None:
    """Each half cycle comes back at most FIT_SECONDS after the extreme reading of the reversal
    that ends it (so up to FIT_SECONDS + 0.1 s after the fitted time; measured 2.06 s at most
    on the grid of test_sample_accuracy), 3 s after a stop (measured 1.7 s at most); given or
    estimated noise, the same half cycles as the events."""
    params = PlantParams(gain, 1.0, friction, 1.0)
    result = _noisy(params, [0.0], [10.0], 20.0, 4)
    found = _feed(HalfCycleAnalyzer(params, 0.0, noise_level=noise_level), result, [0.0],
                  [10.0])
    exact = half_cycles_from_events(result.events, 1.0)
    assert [c.final for _, c in found] == [c.final for c in exact] and exact
    for (returned, cycle), true in zip(found, exact, strict=True):
        assert abs(cycle.t_end - true.t_end) <= 2e-3
        if returned < math.inf:
            assert returned - cycle.t_end <= (3.0 if cycle.final else FIT_SECONDS + 0.1)


def test_an_input_change_in_noisy_samples_restarts_the_chain() -> None:
    params = PlantParams(4.0, 1.0, 0.0, 1.0)
    times, inputs = [0.0, 8.0], [10.0, 0.0]
    result = _noisy(params, times, inputs, 16.0, 6)
    found = [c for _, c in _feed(HalfCycleAnalyzer(params), result, times, inputs)]
    exact = half_cycles_from_events(result.events, 1.0)
    assert len(found) == len(exact) >= 6
    assert all(not (c.t_start < 8.0 < c.t_end) for c in found)
    assert [c.input_angle for c in found] == [c.input_angle for c in exact]
    for sampled, true in zip(found, exact, strict=True):
        assert abs(sampled.decrement - true.decrement) <= 5e-4


@pytest.mark.parametrize(('options', 'match'), [
    ({'observe': 'side'}, 'observe must be one of motor, load'),
    ({'noise_level': -1e-3}, 'noise_level must be finite and >= 0'),
    ({'noise_level': math.nan}, 'noise_level must be finite and >= 0'),
    ({'noise_level': True}, 'noise_level must be finite and >= 0'),
])
def test_bad_options_are_refused(options: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        HalfCycleAnalyzer(PlantParams(4.0, 1.0, 0.0, 1.0), **options)  # type: ignore[arg-type]


def test_load_only_reports_the_motor_extrema_from_the_load_rests() -> None:
    """θo freezes at θm,peak ∓ α the instant the motor turns: the load-only half cycle has the
    motor's times and angles (θm = θo ± α), and its load angles are the readings."""
    params = PlantParams(4.0, 1.0, 2.5, 1.0)
    result = _noisy(params, [0.0], [10.0], 12.0, 9)
    analyzer = HalfCycleAnalyzer(params, 10.0, observe='load')
    found = []
    for k in range(result.t.size):
        item = analyzer.on_sample(float(result.t[k]), math.nan, float(result.load_angle[k]))
        if item is not None:
            found.append(item.measured)
    found += [item.measured for item in analyzer.flush()]
    exact = half_cycles_from_events(result.events, 1.0)
    assert len(found) == len(exact) == 2
    for sampled, true in zip(found, exact, strict=True):
        assert abs(sampled.t_start - true.t_start) <= 5e-3
        assert abs(sampled.motor_start - true.motor_start) <= 1e-3
        assert abs(sampled.load_start - true.load_start) <= 1e-3


def test_missing_and_out_of_order_samples_change_nothing() -> None:
    """NaN angles (a dropped reading), repeated and earlier stamps are skipped: the half
    cycles are those of the clean stream."""
    params = PlantParams(4.0, 1.0, 2.5, 1.0)
    result = _noisy(params, [0.0], [10.0], 10.0, 2)
    clean = [c for _, c in _feed(HalfCycleAnalyzer(params), result, [0.0], [10.0])]
    analyzer = HalfCycleAnalyzer(params)
    analyzer.set_input(10.0)
    found = []
    for k in range(result.t.size):
        t, motor, load = float(result.t[k]), float(result.motor_angle[k]), float(
            result.load_angle[k])
        for args in ((t, motor, load), (t, motor + 1.0, load), (t - 0.5, motor, load),
                     (t + 1e-5, math.nan, load)) if k % 7 == 3 else ((t, motor, load),):
            item = analyzer.on_sample(*args)
            if item is not None:
                found.append(item.measured)
    found += [item.measured for item in analyzer.flush()]
    assert len(clean) == 2 and found == clean


def test_exact_positions_alone_give_every_stop_before_the_next_input() -> None:
    """Exact samples without velocities (σ found ~1e-13 rad, below the shapes' own misfit):
    each stick before the next input change of a square wave is a stop, none is lost."""
    params = PlantParams(4.0, 1.0, 0.125, 0.05)
    changes = [10.0 * k for k in range(16)]
    values = [0.5 if k % 2 == 0 else -0.5 for k in range(16)]
    result = simulate(params, changes, values, 160.0, 1000.0)
    judge = HalfCycleAnalyzer(params)
    truth = [item.measured for item in map(judge.on_event, result.events) if item]
    analyzer = HalfCycleAnalyzer(params, float(result.input_angle[0]))
    found = []
    for k in range(result.t.size):
        if k and result.input_angle[k] != result.input_angle[k - 1]:
            analyzer.set_input(float(result.input_angle[k]))
        item = analyzer.on_sample(
            float(result.t[k]), float(result.motor_angle[k]), float(result.load_angle[k]))
        if item is not None:
            found.append(item.measured)
    found += [item.measured for item in analyzer.flush()]
    assert sum(c.final for c in truth) == 16
    assert [c.final for c in found] == [c.final for c in truth]
    for got, true in zip(found, truth, strict=True):
        assert abs(got.t_start - true.t_start) <= 1e-6
        assert abs(got.decrement - true.decrement) <= 1e-6
