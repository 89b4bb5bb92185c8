"""The continuation's windows: which quantities a window moves, and short records at small
budgets.

θ_d (``input_offset``) is held in a window whose input moves one way only, before the full
window (there C and θ_d move the servo alike); a window whose input reverses, and the full
window, move it. A record so short that a window before the full one already holds every
sample, fitted on a budget that ends before the full window, still gives a result.
"""

from __future__ import annotations

import numpy as np
import pytest

from servo_backlash.core.identify.identification import (
    _held_offset,
    IdentificationResult,
    identify,
    IdentifyOptions,
)
from servo_backlash.core.identify.problem import Data, Problem
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT
from servo_backlash.core.model.simulate import simulate_at

FREE = ('velocity_constant', 'motor_time_constant', 'coulomb_friction', 'backlash_half_width',
        'input_offset', 'time_shift', 'initial_angle', 'initial_offset')


def _problem(input_times: list[float], input_values: list[float], initial: float = 0.0,
             free: tuple[str, ...] = FREE) -> Problem:
    times = np.linspace(0.0, 10.0, 1001)
    data = Data(times, np.zeros_like(times), None, np.array(input_times, dtype=float),
                np.array(input_values, dtype=float), initial)
    return Problem(data, free, {}, dict.fromkeys(free, 1.0))


def _moved(problem: Problem, end: float, full_window: bool = False) -> set[str]:
    count = int(np.searchsorted(problem.data.times, end, side='right'))
    keep = _held_offset(problem, count, full_window).keep
    return {name for name, moves in zip(problem.free, keep, strict=True) if moves}


# input schedule, window end [s], whether θ_d moves
CASES = {
    'one step up': (([1.0], [2.0]), 10.0, False),
    'up, then further up': (([1.0, 4.0], [2.0, 3.0]), 10.0, False),
    'down only': (([1.0, 4.0], [-1.0, -2.0]), 10.0, False),
    'up, then down, window before the reversal': (([1.0, 6.0], [2.0, 1.0]), 5.0, False),
    'up, then down, window past the reversal': (([1.0, 6.0], [2.0, 1.0]), 8.0, True),
    'a reversal before the first sample is not in the window': (
        ([-2.0, -1.0, 1.0], [3.0, 1.0, 2.0]), 10.0, False),
}


@pytest.mark.parametrize('case', list(CASES))
def test_the_offset_moves_in_a_window_whose_input_reverses(case: str) -> None:
    (input_times, input_values), end, moves = CASES[case]
    problem = _problem(input_times, input_values)
    moved = _moved(problem, end)
    assert ('input_offset' in moved) is moves
    assert moved | {'input_offset'} == set(FREE)  # nothing else is ever held


@pytest.mark.parametrize('case', list(CASES))
def test_the_full_window_moves_everything(case: str) -> None:
    (input_times, input_values), _, _ = CASES[case]
    assert _moved(_problem(input_times, input_values), 10.0, full_window=True) == set(FREE)


def test_a_fixed_offset_is_not_in_the_window_set() -> None:
    free = tuple(name for name in FREE if name != 'input_offset')
    assert _moved(_problem([1.0], [2.0], free=free), 10.0) == set(free)


@pytest.mark.parametrize('budget', [30, 60])
def test_a_short_record_on_a_small_budget_gives_a_result(budget: int) -> None:
    """50 samples after the step: the windows before the full one hold the whole record,
    and the budget ends before the full window (30) or inside the likelihood fit (60)."""
    truth = PlantParams(100.0, 0.1, 0.5, 0.05)
    times = np.arange(100) * 0.01 + 0.005
    run = simulate_at(truth, [0.5], [1.0], times, encoder=Encoder(TWELVE_BIT, 3e-4, 1))
    result = identify(times, run.motor_angle, run.load_angle, [0.5], [1.0],
                      options=IdentifyOptions(max_evaluations=budget))
    assert isinstance(result, IdentificationResult)
    assert any('budget' in line for line in result.warnings)
    assert all(np.isfinite(item.value) for item in result.estimates)
    assert all(item.spread is None or np.isfinite(item.spread) for item in result.estimates)


def test_a_simulation_repeated_soon_is_kept_not_run_again() -> None:
    """The latest simulations are kept (a stage starts where the one before ended, and
    least_squares evaluates its start first): the same values give the same arrays, read-only,
    without an evaluation; a fifth distinct one pushes out the oldest."""
    problem = _problem([1.0], [2.0])
    base = {'velocity_constant': 4.0, 'motor_time_constant': 1.0, 'coulomb_friction': 0.1,
            'backlash_half_width': 0.05, 'input_offset': 0.0, 'time_shift': 0.0,
            'initial_angle': 0.0, 'initial_offset': 0.0}
    first = problem.simulate(base, 500)
    assert problem.evaluations == 1
    again = problem.simulate(dict(base), 500)
    assert problem.evaluations == 1 and again[0] is first[0] and again[1] is first[1]
    with pytest.raises(ValueError, match='read-only'):
        first[0][0] = 1.0
    assert problem.simulate(base, 400)[0].size == 400 and problem.evaluations == 2
    for gain in (5.0, 6.0, 7.0, 8.0):
        problem.simulate({**base, 'velocity_constant': gain}, 500)
    assert problem.evaluations == 6
    fresh = problem.simulate(base, 500)  # pushed out by then: run again, the same values
    assert problem.evaluations == 7 and fresh[0] is not first[0]
    np.testing.assert_array_equal(fresh[0], first[0])
    np.testing.assert_array_equal(fresh[1], first[1])
