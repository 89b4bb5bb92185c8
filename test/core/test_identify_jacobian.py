"""The Jacobian of identify's intermediate windows (``identify/jacobian.py``: forward
differences, then rank-one updates along the steps while they predict the residuals) and
the start with C = 0 at a window whose cost falls off a cliff there (``_friction_start``)."""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.optimize import least_squares

from servo_backlash.core.identify.identification import _friction_start
from servo_backlash.core.identify.jacobian import _UPDATES, SecantJacobian
from servo_backlash.core.identify.problem import Data, Problem
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.simulate import simulate_at

TIMES = np.linspace(0.0, 2.0, 60)


class Counted:
    """Residuals of a decaying exponential plus an offset against cos(t/2), counted."""

    def __init__(self) -> None:
        self.calls = 0

    def __call__(self, x: Any, frequency: float) -> Any:
        self.calls += 1
        return x[0] * np.exp(-x[1] * TIMES) + x[2] - np.cos(frequency * TIMES)

    @staticmethod
    def exact(x: Any) -> Any:
        decay = np.exp(-x[1] * TIMES)
        return np.column_stack([decay, -x[0] * TIMES * decay, np.ones(TIMES.size)])


def _bounds() -> tuple[Any, Any]:
    return np.array([0.0, 0.0, -5.0]), np.array([5.0, 5.0, 5.0])


def test_the_first_jacobian_is_forward_differences() -> None:
    function = Counted()
    secant = SecantJacobian(function, _bounds())
    x = np.array([1.0, 1.0, 0.0])
    secant.fun(x, 0.5)
    jacobian = secant.jac(x, 0.5)
    # The base point is the one fun was called at: one evaluation per column.
    assert function.calls == 1 + 3
    assert np.allclose(jacobian, Counted.exact(x), atol=1e-6)


def test_a_step_that_goes_as_predicted_updates_along_it() -> None:
    function = Counted()
    secant = SecantJacobian(function, _bounds())
    x = np.array([1.0, 1.0, 0.0])
    f = secant.fun(x, 0.5)
    first = secant.jac(x, 0.5)
    # A Gauss-Newton step, short enough for the linear model to hold.
    step = 0.1 * np.linalg.lstsq(first, -f, rcond=None)[0]
    calls = function.calls
    moved = x + step
    f_moved = secant.fun(moved, 0.5)
    updated = secant.jac(moved, 0.5)
    assert function.calls == calls + 1  # no differences
    assert np.allclose(updated @ step, f_moved - f, rtol=1e-12, atol=1e-14)  # secant
    # A direction across the step keeps the Jacobian it had.
    across = np.cross(step, [0.0, 0.0, 1.0])
    assert np.allclose(updated @ across, first @ across)


def _short_step(jacobian: Any, x: Any, f: Any) -> Any:
    """x moved by a tenth of the Gauss-Newton step of ``jacobian`` (f at x)."""
    return x + 0.1 * np.linalg.lstsq(jacobian, -f, rcond=None)[0]


def test_differences_again_after_the_updates_or_a_step_that_misses() -> None:
    function = Counted()
    secant = SecantJacobian(function, _bounds())
    x = np.array([1.0, 1.0, 0.0])
    f = secant.fun(x, 0.5)
    jacobian = secant.jac(x, 0.5)
    for _ in range(_UPDATES):
        x = _short_step(jacobian, x, f)
        f = secant.fun(x, 0.5)
        calls = function.calls
        jacobian = secant.jac(x, 0.5)
        assert function.calls == calls
    x = _short_step(jacobian, x, f)
    secant.fun(x, 0.5)
    calls = function.calls
    jacobian = secant.jac(x, 0.5)
    assert function.calls == calls + 3
    assert np.allclose(jacobian, Counted.exact(x), atol=1e-6)
    # A step that raises the cost: differences at once.
    f = secant.fun(x, 0.5)
    far = x + np.array([3.0, -0.9, 2.0])
    f_far = secant.fun(far, 0.5)
    assert np.dot(f_far, f_far) > np.dot(f, f)
    calls = function.calls
    secant.jac(far, 0.5)
    assert function.calls == calls + 3


def test_least_squares_with_it_costs_fewer_evaluations_to_the_same_fit() -> None:
    low, high = _bounds()
    plain = Counted()
    reference = least_squares(plain, [1.0, 1.0, 0.0], args=(0.5,), bounds=(low, high),
                              method='trf', xtol=1e-10, ftol=1e-10, gtol=1e-10)
    counted = Counted()
    secant = SecantJacobian(counted, (low, high))
    fit = least_squares(secant.fun, [1.0, 1.0, 0.0], jac=secant.jac, args=(0.5,),
                        bounds=(low, high), method='trf', xtol=1e-10, ftol=1e-10,
                        gtol=1e-10)
    assert fit.cost <= reference.cost * (1.0 + 1e-6)
    assert counted.calls < plain.calls


def _hunting() -> tuple[Problem, Any]:
    """A stiff servo without friction after a step, the motor angle alone (exact): it hunts
    in its gap; the problem over K, T_m, C, α, θ0, u and z at the truth."""
    truth = PlantParams(150.0, 0.01, 0.0, 0.05)
    times = np.arange(0.0, 2.0, 1e-3)
    run = simulate_at(truth, [0.1], [1.0], times)
    data = Data(times, run.motor_angle, None, np.array([0.1]), np.array([1.0]), 0.0)
    free = ('velocity_constant', 'motor_time_constant', 'coulomb_friction',
            'backlash_half_width', 'initial_angle', 'initial_offset')
    scale = {'coulomb_friction': 1.0, 'backlash_half_width': 0.05, 'initial_angle': 1e-3,
             'initial_offset': 1.0}
    problem = Problem(data, free, {'input_offset': 0.0, 'time_shift': 0.0}, scale)
    values = {'velocity_constant': 150.0, 'motor_time_constant': 0.01,
              'coulomb_friction': 0.0, 'backlash_half_width': 0.05, 'initial_angle': 0.0,
              'initial_offset': 0.0}
    return problem, problem.to_z(values)


def test_a_window_that_falls_off_a_cliff_at_c_0_starts_there() -> None:
    problem, truth = _hunting()
    count = problem.data.times.size
    floors = [1e-4]
    near = truth.copy()
    near[problem.free.index('coulomb_friction')] = 0.03  # the hunting stops
    cost = float(np.sum(problem.residuals(near, count) ** 2))
    assert cost > 1e3 * float(np.sum(problem.residuals(truth, count) ** 2))
    start = _friction_start(problem, near, count, floors)
    assert start[problem.free.index('coulomb_friction')] == 0.0
    assert np.array_equal(np.delete(start, 2), np.delete(near, 2))
    # A start that explains the window (within MISFIT_RATIO floors) is kept as it is.
    assert _friction_start(problem, near, count, [1.0]) is near
    # Where C = 0 gains less than the cliff's fraction, too.
    off = truth.copy()
    off[problem.free.index('velocity_constant')] += 0.5
    off[problem.free.index('coulomb_friction')] = 1e-9
    assert _friction_start(problem, off, count, floors) is off
