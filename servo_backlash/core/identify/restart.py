"""Other starting points for ``identify``, for records its data-derived start misleads.

The start of ``start.data_start`` regresses eq. (1) over the motion it sees; a record
that moves briefly and then sticks for good (C/α = 20, K = 2: one swing and a stop with
|K·θe| ≤ C) leaves it few windows, and K can come out 1000x too small. The fit from there
can end in a local minimum (K ~ 1e4, T_m ~ 1e-3) with a residual hundreds of noise floors
wide, and its simulations there are slow (fast dynamics: many events).

``grid`` gives starts spread over the time scale the record shows: K and T_m around the time
``response_time`` the observed angle takes to make 63 % of its change after the first input
step, C at 0 and around the friction that holds the final rest (|K·θe| ≤ C at a stop, eq. 4).
When the data start explains little of the motion (``poor``), ``screen`` keeps the candidate
(the data start among them) with the lowest initial cost on the first window. ``restart``
fits the best few of them by least squares over a growing window, as ``identify`` does, when
the fit it is given leaves a residual of more than ``MISFIT_RATIO`` noise floors, and returns
the best fit if it is better.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
import itertools
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares

from servo_backlash.core.identify.misfit import explains
from servo_backlash.core.identify.problem import Data, period, Problem, window_ends
from servo_backlash.core.identify.start import input_at
from servo_backlash.core.model.params import LIMITS

__all__ = ['grid', 'poor', 'response_time', 'screen', 'restart', 'windows', 'RESTARTS']

FloatArray = npt.NDArray[np.float64]

# Multiples of 1/response_time for K and of response_time for T_m; of the rest-holding
# friction for C.
_GAINS = (0.5, 2.0, 8.0)
_TIME_CONSTANTS = (0.1, 0.5, 2.0)
_FRICTIONS = (0.0, 1.0, 2.0)
# A start whose cost on the first window is above this fraction of the cost of standing still
# (its rms above half of the motion's) is screened against the grid.
_POOR = 0.25
# The candidates fitted by ``restart`` (the lowest initial costs on the full window).
RESTARTS = 3
# least_squares' max_nfev per window of a restart; its xtol = ftol = gtol on the windows
# before the last and on the last.
_ITERATIONS = 25
_STAGE_TOLERANCE = 1e-5
_FINAL_TOLERANCE = 1e-8
# Samples after the first input step in the first window (identify's MIN_SAMPLES).
_MIN_SAMPLES = 50


def response_time(data: Data, first: float) -> float:
    """The time [s] the observed angle (the load if recorded) takes after the first input
    step at ``first`` [s] to make 63 % of its change from the rest before it to the record's
    end; a tenth of the time after the step when it makes no such change."""
    angle = data.load if data.load is not None else data.motor
    assert angle is not None
    after = data.times >= first
    fallback = 0.1 * max(float(data.times[-1]) - first, 1e-9)
    if np.count_nonzero(after) < 2 or np.all(after):
        return fallback
    rest = float(np.median(angle[~after]))
    change = float(angle[-1]) - rest
    moved = np.abs(angle[after] - rest) >= 0.63 * abs(change)
    if change == 0.0 or not np.any(moved):
        return fallback
    reached = float(data.times[after][int(np.argmax(moved))]) - first
    return max(reached, float(np.median(np.diff(data.times))))


def grid(values: Mapping[str, float], data: Data, first: float,
         fixed: Mapping[str, float]) -> list[dict[str, float]]:
    """Starting points: ``values`` with K, T_m and C (those not ``fixed``) set on a grid
    around the record's time scale (``response_time``) and the friction of its final rest."""
    scale = response_time(data, first)
    angle = data.load if data.load is not None else data.motor
    assert angle is not None
    end = float(input_at(data.times[-1:], data.input_times, data.input_values,
                         data.initial_input)[0])
    error = abs(end + values.get('input_offset', 0.0) - float(angle[-1]))
    gains = [values['velocity_constant']] if 'velocity_constant' in fixed else [
        g / scale for g in _GAINS]
    constants = [values['motor_time_constant']] if 'motor_time_constant' in fixed else [
        c * scale for c in _TIME_CONSTANTS]
    out = []
    for gain, constant, friction in itertools.product(gains, constants, _FRICTIONS):
        low, high = LIMITS['velocity_constant']
        gain = min(max(gain, low), high)
        low, high = LIMITS['motor_time_constant']
        constant = min(max(constant, low), high)
        candidate = {**values, 'velocity_constant': gain, 'motor_time_constant': constant}
        if 'coulomb_friction' not in fixed:
            candidate['coulomb_friction'] = min(friction * gain * error,
                                                LIMITS['coulomb_friction'][1])
        elif friction != _FRICTIONS[0]:
            continue
        out.append(candidate)
    return out


def _cost(problem: Problem, z: FloatArray, count: int) -> float:
    return float(np.sum(problem.residuals(z, count) ** 2))


def _inside(z: FloatArray, low: FloatArray, high: FloatArray) -> FloatArray:
    margin = np.where(np.isfinite(high - low), 1e-9 * (high - low), 0.0)
    return np.asarray(np.clip(z, low + margin, high - margin), dtype=float)


def poor(problem: Problem, start: Mapping[str, float], count: int, first: float) -> bool:
    """Whether ``start`` explains little of the motion of the first ``count`` samples: its
    cost is above ``_POOR`` of that of the servo standing still where it rests before the
    first input step at ``first`` [s]."""
    data = problem.data
    still = 0.0
    for angle in (data.motor, data.load):
        if angle is not None:
            before = angle[:count][data.times[:count] < first]
            rest = float(np.median(before)) if before.size else float(angle[0])
            still += float(np.sum((angle[:count] - rest) ** 2))
    return _cost(problem, problem.to_z(start), count) > _POOR * still


def screen(problem: Problem, starts: Sequence[Mapping[str, float]], count: int,
           keep: int = 1) -> list[Mapping[str, float]]:
    """The ``keep`` starts of lowest initial cost on the first ``count`` samples, best
    first."""
    costs = [_cost(problem, problem.to_z(start), count) for start in starts]
    order = np.argsort(costs, kind='stable')[:keep]
    return [starts[int(i)] for i in order]


def windows(data: Data, first: float, values: Mapping[str, float]) -> list[int]:
    """Sample counts of the growing windows of ``identify``'s continuation
    (``problem.window_ends``; at most 8 before the full one)."""
    ends = window_ends(first, float(data.times[-1]), period(values['velocity_constant'],
                                                             values['motor_time_constant']))[:8]
    counts = [int(np.searchsorted(data.times, end, side='right')) for end in ends]
    least = int(np.searchsorted(data.times, first)) + _MIN_SAMPLES
    return sorted({min(max(c, least), data.times.size) for c in counts} | {data.times.size})


def restart(problem: Problem, fit: Any, starts: Sequence[Mapping[str, float]],
            bounds: tuple[FloatArray, FloatArray], floors: Sequence[float], first: float,
            budget: int) -> Any | None:
    """A better least-squares fit on the full window than ``fit`` (scipy's OptimizeResult on
    it) from the best ``RESTARTS`` of ``starts``, or None.

    Runs only when ``fit`` leaves an observed angle's residual rms above ``MISFIT_RATIO``
    of its noise floor (``floors``, motor first): a fit that explains its record is kept
    as it is. ``budget``: residual evaluations the restarts may use (a Jacobian costing one
    per free quantity)."""
    data = problem.data
    full = data.times.size
    if fit.fun.size != full * len(floors) or explains(fit.fun, floors):
        return None
    low, high = bounds
    width = len(problem.free) + 1
    if budget <= width:
        return None
    best = fit
    for start in screen(problem, starts, full, RESTARTS):
        z = _inside(problem.to_z(start), low, high)
        counts = windows(data, first, start)
        attempt = None
        for index, count in enumerate(counts):
            spent = problem.evaluations
            if budget <= width:
                return None if best is fit else best
            last = index == len(counts) - 1
            tol = _FINAL_TOLERANCE if last else _STAGE_TOLERANCE
            attempt = least_squares(
                problem.residuals, z, bounds=(low, high), args=(count,), method='trf',
                tr_solver='exact' if last else 'lsmr', xtol=tol, ftol=tol, gtol=tol,
                max_nfev=max(1, min(_ITERATIONS, budget // width)))
            budget -= problem.evaluations - spent
            z = attempt.x
        if attempt is not None and attempt.cost < best.cost:
            best = attempt
    return None if best is fit else best
