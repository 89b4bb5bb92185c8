"""The drive offset θ_d (``PlantParams.input_offset``): eq. (1) with K*(θi + θ_d - θo).

A constant torque on the motor is the input shifted by θ_d, so a run with an offset must equal
the run of the paper's model (θ_d = 0) with every input shifted by θ_d, to rounding error, in
both engines; only the commanded θi that the events and samples report differs by θ_d. The
half cycles and rests are taken about the equilibrium θi + θ_d.
"""

from __future__ import annotations

from dataclasses import replace
import math

import numpy as np
import pytest

from servo_backlash.core.halfcycles.analyzer import HalfCycleAnalyzer
from servo_backlash.core.halfcycles.halfcycle import half_cycles_from_events
from servo_backlash.core.halfcycles.run_analysis import analyze_events, rest_summary
from servo_backlash.core.model import kernel
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import Plant, PlantState
from servo_backlash.core.model.simulate import simulate, SimulationResult

EXACT = 1e-12
OFFSET = 0.37
STEPS = ([0.5, 9.0, 17.0], [10.0, -4.0, 3.0])


def _pair(params: PlantParams, engine: str) -> tuple[SimulationResult, SimulationResult]:
    """The run with θ_d = OFFSET, and the run without it whose inputs are shifted by it."""
    times, values = STEPS
    offset = replace(params, input_offset=OFFSET)
    start = PlantState(input_angle=0.2)
    with_offset = simulate(offset, times, values, 25.0, 50.0, initial=start, engine=engine)
    shifted = simulate(params, times, [v + OFFSET for v in values], 25.0, 50.0,
                       initial=replace(start, input_angle=0.2 + OFFSET), engine=engine)
    return with_offset, shifted


ENGINES = ['python', pytest.param('compiled', marks=pytest.mark.skipif(
    not kernel.available(), reason='numba not installed'))]
MODELS = [PlantParams(4.0, 1.0, 2.5, 1.0), PlantParams(2.0, 1.0, 0.0, 1.0),
          PlantParams(10.0, 0.5, 1.0, 0.0), PlantParams(4.0, 0.05, 1.0, 0.5)]


@pytest.mark.parametrize('engine', ENGINES)
@pytest.mark.parametrize('params', MODELS)
def test_offset_run_is_the_run_with_the_input_shifted(params: PlantParams, engine: str) -> None:
    with_offset, shifted = _pair(params, engine)
    for name in ('motor_angle', 'motor_velocity', 'load_angle'):
        np.testing.assert_allclose(getattr(with_offset, name), getattr(shifted, name),
                                   rtol=0.0, atol=EXACT, err_msg=name)
    # The samples and events report θi as commanded.
    np.testing.assert_allclose(with_offset.input_angle + OFFSET, shifted.input_angle,
                               rtol=0.0, atol=EXACT)
    assert len(with_offset.events) == len(shifted.events) > 10
    for mine, theirs in zip(with_offset.events, shifted.events, strict=True):
        assert mine.kind is theirs.kind
        assert abs(mine.time - theirs.time) <= EXACT * max(1.0, abs(theirs.time))
        assert abs(mine.state.motor_angle - theirs.state.motor_angle) <= EXACT
        assert abs(mine.state.input_angle + OFFSET - theirs.state.input_angle) <= EXACT


@pytest.mark.parametrize('params', MODELS[:2])
def test_half_cycles_are_taken_about_the_equilibrium(params: PlantParams) -> None:
    with_offset, shifted = _pair(params, 'python')
    alpha = params.backlash_half_width
    mine = half_cycles_from_events(with_offset.events, alpha, OFFSET)
    theirs = half_cycles_from_events(shifted.events, alpha)
    assert len(mine) == len(theirs) >= 3
    for a, b in zip(mine, theirs, strict=True):
        assert abs(a.input_angle + OFFSET - b.input_angle) <= EXACT
        assert abs(a.amplitude - b.amplitude) <= EXACT
        assert abs(a.decrement - b.decrement) <= EXACT
        assert abs(a.half_period - b.half_period) <= EXACT
    # The online analyzer (the node's and analyze's) and its eq. (28) predictions too.
    offset_model = replace(params, input_offset=OFFSET)
    online = analyze_events(offset_model, [(0.0, e) for e in with_offset.events])
    reference = analyze_events(params, [(0.0, e) for e in shifted.events])
    assert [c.measured.decrement for c in online] == pytest.approx(
        [c.measured.decrement for c in reference], abs=EXACT)
    assert [c.predicted_decrement for c in online] == pytest.approx(
        [c.predicted_decrement for c in reference], abs=EXACT, nan_ok=True)
    # Without the offset the same events are judged about θi: other amplitudes.
    wrong = half_cycles_from_events(with_offset.events, alpha)
    assert abs(wrong[0].amplitude - mine[0].amplitude) > 0.1


def test_stiction_holds_while_the_offset_drive_is_inside_the_dead_band() -> None:
    # K*θ_d = 2.0 <= C = 2.5: a motor at rest at θi = 0 stays stuck; K*θ_d = 3.0 > C: it moves.
    inside = Plant(PlantParams(4.0, 1.0, 2.5, 1.0, input_offset=0.5))
    assert inside.advance(5.0).motor_angle == 0.0
    assert inside.friction() == pytest.approx(2.0, abs=EXACT)
    outside = Plant(PlantParams(4.0, 1.0, 2.5, 1.0, input_offset=0.75))
    assert outside.advance(5.0).motor_angle > 0.0


def test_rest_is_judged_about_the_equilibrium() -> None:
    params = PlantParams(4.0, 1.0, 2.5, 1.0, input_offset=-2.0)
    run = simulate(params, [0.0], [10.0], 30.0, 20.0)
    final = run.final
    assert final.motor_velocity == 0.0
    rest = rest_summary(params, final.time, final.motor_angle, final.load_angle, 10.0)
    assert rest.input_angle == 10.0
    assert rest.steady_state_error == pytest.approx(8.0 - final.load_angle, abs=EXACT)
    assert rest.within_dead_band is True
    # About θi alone the load is ~2 rad off, far outside C/K = 0.625.
    assert abs(10.0 - final.load_angle) > 1.0


def test_analyzer_restarts_with_a_new_offset() -> None:
    # set_params with another θ_d: the half cycles after it are taken about the new one.
    base = PlantParams(4.0, 1.0, 0.0, 1.0)
    run = simulate(replace(base, input_offset=1.0), [0.0], [10.0], 20.0, 20.0)
    analyzer = HalfCycleAnalyzer(base)
    analyzer.set_params(replace(base, input_offset=1.0))
    found = [c for e in run.events if (c := analyzer.on_event(e)) is not None]
    assert [c.measured.amplitude for c in found] == pytest.approx(
        [c.amplitude for c in half_cycles_from_events(run.events, 1.0, 1.0)], abs=EXACT)


def test_positional_construction_and_default() -> None:
    params = PlantParams(4.0, 1.0, 2.5, 1.0)
    assert params.input_offset == 0.0
    assert params.as_dict()['input_offset'] == 0.0
    assert PlantParams(4.0, 1.0, 2.5, 1.0, -3.0).input_offset == -3.0


@pytest.mark.parametrize(('value', 'match'), [
    (math.nan, r'input_offset must be finite, got nan'),
    (math.inf, r'input_offset must be finite'),
    ('x', r"input_offset must be a real number, got 'x'"),
    (2e9, r'input_offset must be in \[-1e\+09, 1e\+09\], got 2000000000\.0'),
])
def test_bad_offset_is_refused(value: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        PlantParams(input_offset=value)  # type: ignore[arg-type]
