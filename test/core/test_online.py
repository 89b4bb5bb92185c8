from __future__ import annotations

import math

import pytest

from servo_backlash.core.halfcycles import half_cycles_from_events
from servo_backlash.core.online import HalfCycleAnalyzer
from servo_backlash.core.params import PlantParams
from servo_backlash.core.simulate import simulate


@pytest.mark.parametrize(('gain', 'friction'), [(4.0, 2.5), (4.0, 0.0), (10.0, 0.0), (2.0, 1.0)])
def test_measured_and_predicted_agree_on_the_exact_path(gain: float, friction: float) -> None:
    params = PlantParams(gain, 1.0, friction, 1.0)
    result = simulate(params, [0.0], [10.0], 40.0, 10.0)
    analyzer = HalfCycleAnalyzer(params)
    analysed = [a for a in map(analyzer.on_event, result.events) if a is not None]
    assert [a.measured for a in analysed] == half_cycles_from_events(result.events, 1.0)
    assert analysed
    for item in analysed:
        assert item.outcome in ('oscillates', 'no_overshoot')
        assert abs(item.decrement_error) <= 1e-9
        assert abs(item.half_period_error) <= 1e-9


def test_chain_restarts_at_an_input_change() -> None:
    params = PlantParams(4.0, 1.0, 0.0, 1.0)
    result = simulate(params, [0.0, 8.0], [10.0, 0.0], 20.0, 10.0)
    analyzer = HalfCycleAnalyzer(params)
    analysed = [a for a in map(analyzer.on_event, result.events) if a is not None]
    assert all(not (a.measured.t_start < 8.0 < a.measured.t_end) for a in analysed)
    assert {a.measured.input_angle for a in analysed} == {10.0, 0.0}


def test_sample_path_uses_the_last_input() -> None:
    params = PlantParams(4.0, 1.0, 2.5, 1.0)
    result = simulate(params, [0.0], [10.0], 40.0, 500.0)
    analyzer = HalfCycleAnalyzer(params)
    analyzer.set_input(10.0)
    analysed = [a for k in range(result.t.size) if (a := analyzer.on_sample(
        float(result.t[k]), float(result.motor_angle[k]), float(result.load_angle[k]),
        float(result.motor_velocity[k]))) is not None]
    exact = half_cycles_from_events(result.events, 1.0)
    assert len(analysed) == len(exact) == 2
    for item, true in zip(analysed, exact, strict=True):
        assert abs(item.measured.decrement - true.decrement) <= 1e-8
        assert abs(item.decrement_error) <= 1e-8


def test_no_prediction_without_backlash() -> None:
    params = PlantParams(10.0, 1.0, 1.0, 0.0)
    result = simulate(params, [0.0], [1.0], 10.0, 10.0)
    analysed = [a for a in map(HalfCycleAnalyzer(params).on_event, result.events) if a]
    assert analysed and all(a.outcome == 'not_applicable' for a in analysed)
    assert all(math.isnan(a.predicted_decrement) for a in analysed)
