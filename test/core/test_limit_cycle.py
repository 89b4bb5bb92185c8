"""The exact limit cycle (fixed points of Δ(φ) = 1) against long exact simulations, and beside
the describing-function prediction."""

from __future__ import annotations

import pytest

from servo_backlash.core.halfcycles.halfcycle import half_cycles_from_events
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import EventKind, Plant, PlantState
from servo_backlash.core.model.simulate import step_response
from servo_backlash.core.theory.describing import describing_limit_cycles
from servo_backlash.core.theory.limit_cycle import (
    compare_limit_cycles,
    exact_limit_cycles,
    half_cycle_map,
)
from servo_backlash.core.theory.transient import half_cycle

WORKED = PlantParams(10.0, 1.0, 0.0, 1.0)


def peaks_from(p: PlantParams, phi: float, count: int) -> list[tuple[float, float]]:
    """(time, |θm|/α) of the first ``count`` motor extrema after a start at rest at φα."""
    alpha = p.backlash_half_width
    plant = Plant(p, PlantState(0.0, phi * alpha, 0.0, phi * alpha - alpha, 0.0))
    extrema: list[tuple[float, float]] = []
    horizon = 0.0
    while len(extrema) < count:
        horizon += 20.0
        plant.advance(horizon)
        extrema = [(e.time, abs(e.state.motor_angle) / alpha) for e in plant.events
                   if e.kind in (EventKind.REVERSAL, EventKind.STICK)]
        if any(e.kind is EventKind.STICK for e in plant.events):
            break
    return extrema[:count]


@pytest.mark.parametrize('gain', [10.0, 4.0, 20.0])
def test_exact_cycle_is_a_fixed_point_of_the_half_cycle(gain: float) -> None:
    p = PlantParams(gain, 1.0, 0.0, 1.0)
    search = exact_limit_cycles(p)
    assert len(search.cycles) == 1
    cycle = search.cycles[0]
    assert cycle.stable and 0.0 < cycle.map_slope < 1.0
    solution = half_cycle(p, cycle.normalised_amplitude)
    assert solution.decrement == pytest.approx(1.0, abs=1e-13)
    assert solution.half_period == cycle.half_period


def test_exact_cycle_persists_in_the_simulation() -> None:
    # Started exactly on the cycle, the simulated peaks and half periods stay on it.
    cycle = exact_limit_cycles(WORKED).cycles[0]
    extrema = peaks_from(WORKED, cycle.normalised_amplitude, 30)
    times = [0.0] + [t for t, _ in extrema]
    for (t, phi), t_prev in zip(extrema, times[:-1], strict=True):
        assert abs(phi - cycle.normalised_amplitude) <= 1e-9
        assert abs(t - t_prev - cycle.half_period) <= 1e-9


def test_long_step_response_converges_to_the_exact_cycle() -> None:
    # Step 10α from rest, 200 s (about 170 half cycles): the last half cycles are the cycle.
    cycle = exact_limit_cycles(WORKED).cycles[0]
    run = step_response(WORKED, 10.0, duration=200.0, rate=1.0)
    halves = half_cycles_from_events(run.events, WORKED.backlash_half_width)
    assert len(halves) > 150
    for half in halves[-5:]:
        assert abs(half.amplitude - cycle.normalised_amplitude) <= 1e-9
        assert abs(half.half_period - cycle.half_period) <= 1e-9
        assert abs(half.decrement - 1.0) <= 1e-9


def test_map_slope_is_the_simulated_contraction() -> None:
    cycle = exact_limit_cycles(WORKED).cycles[0]
    start = cycle.normalised_amplitude + 1e-4
    extrema = peaks_from(WORKED, start, 4)
    deviations = [start - cycle.normalised_amplitude] + [
        phi - cycle.normalised_amplitude for _, phi in extrema]
    ratios = [b / a for a, b in zip(deviations[:-1], deviations[1:], strict=True)]
    for ratio in ratios:
        assert ratio == pytest.approx(cycle.map_slope, rel=1e-3)
    assert half_cycle_map(WORKED, start) == pytest.approx(extrema[0][1], rel=1e-12)


def test_small_friction_gives_an_unstable_inner_and_stable_outer_cycle() -> None:
    p = PlantParams(10.0, 1.0, 1.0, 1.0)
    inner, outer = exact_limit_cycles(p).cycles
    assert not inner.stable and inner.map_slope > 1.0
    assert outer.stable and abs(outer.map_slope) < 1.0
    # Just outside the inner cycle the oscillation grows to the outer one; just inside it dies.
    grows = peaks_from(p, inner.normalised_amplitude + 1e-3, 120)
    assert len(grows) == 120
    assert abs(grows[-1][1] - outer.normalised_amplitude) < 1e-6
    alpha = p.backlash_half_width
    plant = Plant(p, PlantState(0.0, (inner.normalised_amplitude - 1e-3) * alpha, 0.0,
                                (inner.normalised_amplitude - 1e-3 - 1.0) * alpha, 0.0))
    plant.advance(200.0)
    assert plant.events[-1].kind is EventKind.STICK


@pytest.mark.parametrize('ratio', [3.0, 5.0])
def test_paper_friction_levels_have_no_exact_cycle(ratio: float) -> None:
    p = PlantParams(10.0, 1.0, ratio, 1.0)
    search = exact_limit_cycles(p)
    assert search.none and search.max_decrement < 1.0
    assert search.excess_range[0] == pytest.approx(ratio / 10.0, rel=1e-6)
    # The long simulation agrees: the step response comes to rest.
    assert step_response(p, 10.0, duration=100.0, rate=1.0).events[-1].kind is EventKind.STICK


def test_low_gain_has_no_cycle_either_way() -> None:
    p = PlantParams(2.0, 1.0, 0.0, 1.0)
    assert exact_limit_cycles(p).none
    assert describing_limit_cycles(p).none


def test_overdamped_plant_has_no_cycle() -> None:
    search = exact_limit_cycles(PlantParams(0.2, 1.0, 0.0, 1.0))
    assert search.none


def test_df_prediction_is_close_to_the_exact_cycle() -> None:
    (pair,) = compare_limit_cycles(WORKED)
    exact, predicted = pair.exact, pair.describing
    assert predicted.stable and exact.stable
    assert pair.amplitude_relative_error == pytest.approx(
        predicted.motor_amplitude / exact.motor_amplitude - 1.0, rel=1e-12)
    assert pair.frequency_relative_error == pytest.approx(
        predicted.frequency * exact.half_period / 3.141592653589793 - 1.0, rel=1e-12)
    # An approximation, not the answer: off, but by less than 10 %.
    assert 0.0 < abs(pair.amplitude_relative_error) < 0.1
    assert 0.0 < abs(pair.frequency_relative_error) < 0.1


def test_zero_backlash_is_rejected() -> None:
    with pytest.raises(ValueError, match='alpha.*> 0'):
        exact_limit_cycles(PlantParams(10.0, 1.0, 0.0, 0.0))
