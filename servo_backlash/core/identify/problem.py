"""The least-squares problem of ``identify``: the residual function over the free parameters,
their bounds and scaling, and the candidate starting points.

Optimizer variables z: log K, log T_m (K [1/s], T_m [s]), and C [rad/s], α [rad], the drive
offset θ_d [rad], δ [s], θ0 [rad], u (unitless, in [-1, 1]) each divided by a scale of the
record. The model at z is the
exact simulation (``simulate_at``) from rest at the window start: θo = θ0 and θm = θ0 + u*α when
the load is observed (θm = θ0, θo = θ0 - u*α when only the motor is), the input schedule
shifted by δ.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass
import math

import numpy as np
import numpy.typing as npt

from servo_backlash.core.identify.likelihood import DevianceTable
from servo_backlash.core.model import compiled_at
from servo_backlash.core.model.params import LIMITS, PlantParams
from servo_backlash.core.model.plant import PlantState
from servo_backlash.core.model.simulate import simulate_at

__all__ = ['Data', 'Problem', 'bounds', 'candidates', 'period', 'PHYSICAL', 'FIXABLE',
           'TIME_SHIFT_LIMIT', 'EVENT_BUDGET', 'COMPILED_INPUTS', 'window_ends',
           'GROWTH_STAGES']

FloatArray = npt.NDArray[np.float64]

PHYSICAL = ('velocity_constant', 'motor_time_constant', 'coulomb_friction',
            'backlash_half_width', 'input_offset')
FIXABLE = PHYSICAL + ('time_shift',)
# What a simulation depends on (``Problem.model``).
_MODEL_NAMES = FIXABLE + ('initial_angle', 'initial_offset')
# |δ| [s] the fit allows between the input schedule and the sample stamps.
TIME_SHIFT_LIMIT = 0.1
# The event budget of one simulation (a misfit far from the data may oscillate fast).
EVENT_BUDGET = 200_000
_LOG = ('velocity_constant', 'motor_time_constant')
# The continuation windows before the full one on a long record (``window_ends``).
GROWTH_STAGES = 3
# Input changes in the schedule beyond which a simulation runs compiled (``compiled_at``: the
# same state machine; a trajectory's input changes at every sample and the plain-Python run
# loop costs ~7 us per change). Below it, step records keep the plain-Python engine, which
# needs no numba and no kernel load (~1 s the first time in a process).
COMPILED_INPUTS = 64
# The simulations a Problem keeps, the latest ones: a stage often starts at the point the one
# before ended at or a start was judged at (a run of least_squares evaluates its x0 first).
_KEPT_SIMULATIONS = 4


@dataclass(frozen=True)
class Data:
    times: FloatArray
    motor: FloatArray | None
    load: FloatArray | None
    input_times: FloatArray
    input_values: FloatArray
    initial_input: float


class Problem:
    """The residual function over the free parameters (optimizer variables z, scaled)."""

    def __init__(self, data: Data, free: tuple[str, ...], fixed: dict[str, float],
                 scale: dict[str, float]) -> None:
        self.data = data
        self.free = free
        self.fixed = fixed
        self.scale = scale
        self.evaluations = 0
        self.count = data.times.size
        self._kept: OrderedDict[tuple[tuple[float, ...], int],
                                tuple[FloatArray, FloatArray]] = OrderedDict()

    def values(self, z: FloatArray) -> dict[str, float]:
        out = dict(self.fixed)
        for name, value in zip(self.free, z.tolist(), strict=True):
            if name in _LOG:
                out[name] = math.exp(value)
            else:
                out[name] = value * self.scale[name]
        return out

    def to_z(self, values: Mapping[str, float]) -> FloatArray:
        return np.array([math.log(values[name]) if name in _LOG
                         else values[name] / self.scale[name] for name in self.free])

    def model(self, values: Mapping[str, float], count: int | None = None) -> tuple[
            PlantParams, PlantState, list[float], list[float]]:
        d = self.data
        params = PlantParams(*(values[name] for name in PHYSICAL))
        t0 = float(d.times[0])
        alpha = params.backlash_half_width
        base, offset = values['initial_angle'], values['initial_offset'] * alpha
        motor0, load0 = (base + offset, base) if d.load is not None else (base, base - offset)
        shifted = d.input_times + values['time_shift']
        before = shifted <= t0
        initial_input = float(d.input_values[before][-1]) if np.any(before) else (
            d.initial_input)
        state = PlantState(t0, motor0, 0.0, load0, initial_input)
        return params, state, shifted[~before].tolist(), d.input_values[~before].tolist()

    def simulate(self, values: Mapping[str, float], count: int) -> tuple[FloatArray,
                                                                        FloatArray]:
        """θm, θo [rad] at the first ``count`` samples (read-only arrays); one evaluation,
        unless the same values and count were among the last simulated (kept, not run
        again)."""
        key = (tuple(float(values[name]) for name in _MODEL_NAMES), count)
        kept = self._kept.get(key)
        if kept is not None:
            self._kept.move_to_end(key)
            return kept
        params, state, times, inputs = self.model(values)
        self.evaluations += 1
        if len(times) > COMPILED_INPUTS and compiled_at.available():
            motor, load = compiled_at.angles_at(params, times, inputs, self.data.times[:count],
                                                initial=state, max_events=EVENT_BUDGET)
        else:
            run = simulate_at(params, times, inputs, self.data.times[:count], initial=state,
                              max_events=EVENT_BUDGET)
            motor, load = run.motor_angle, run.load_angle
        for angle in (motor, load):
            angle.flags.writeable = False
        self._kept[key] = (motor, load)
        if len(self._kept) > _KEPT_SIMULATIONS:
            self._kept.popitem(last=False)
        return motor, load

    def residuals(self, z: FloatArray, count: int) -> FloatArray:
        d = self.data
        try:
            motor, load = self.simulate(self.values(z), count)
        except (RuntimeError, ValueError):  # an event cascade or budget: a large misfit
            return np.full(count * ((d.motor is not None) + (d.load is not None)), 1e3)
        parts = []
        if d.motor is not None:
            parts.append(motor - d.motor[:count])
        if d.load is not None:
            parts.append(load - d.load[:count])
        return np.concatenate(parts)

    def likelihood_residuals(self, z: FloatArray, count: int,
                             tables: list[DevianceTable]) -> FloatArray:
        """The deviance residuals (``likelihood.py``; one table per observed angle,
        motor first) of the model at z: least squares of them is the likelihood fit."""
        error = self.residuals(z, count)
        parts = np.split(error, len(tables))
        return np.concatenate([table.residuals(part) for table, part in zip(tables, parts,
                                                                            strict=True)])


def period(gain: float, time_constant: float) -> float:
    """One oscillation period 2π/λ of the contact piece [s] (a settling time if overdamped)."""
    rho = 0.5 / time_constant
    disc = gain / time_constant - rho * rho
    if disc > 0.0:
        return 2.0 * math.pi / math.sqrt(disc)
    return 4.0 * max(time_constant, 1.0 / gain)


def window_ends(first: float, last: float, oscillation: float) -> list[float]:
    """Ends [s] of the continuation windows before the full one (``identify``): one period
    ``oscillation`` after the first input step at ``first``, then doubling, or on a record of
    many periods growing by the ratio that reaches ``last`` in ``GROWTH_STAGES`` windows: a
    stage of a fit from a close start costs three iterations or so, and after a few periods
    a longer window adds no phase to wrap."""
    length = last - first
    growth = max(2.0, (length / oscillation) ** (1.0 / GROWTH_STAGES))
    ends = []
    horizon = oscillation
    while horizon < (1.0 - 1e-6) * length:
        ends.append(first + horizon)
        horizon *= growth
    return ends


def candidates(values: dict[str, float], observed: str, motor0: float | None,
                load0: float | None, span: float,
                fixed: Mapping[str, float]) -> list[dict[str, float]]:
    """Starting points to try on the first window."""
    alpha = values['backlash_half_width']
    if observed == 'both' and motor0 is not None and load0 is not None:
        offset = (motor0 - load0) / alpha if alpha > 0.0 else 0.0
        return [{**values, 'initial_offset': min(max(offset, -0.99), 0.99)}]
    alphas = [alpha]
    if observed == 'load' and 'backlash_half_width' not in fixed:
        alphas = list(span * np.geomspace(2e-3, 0.5, 10))
    return [{**values, 'backlash_half_width': a, 'initial_offset': u}
            for a in alphas for u in (-0.99, 0.0, 0.99)]


def bounds(free: tuple[str, ...], scale: Mapping[str, float]) -> tuple[FloatArray,
                                                                       FloatArray]:
    low, high = [], []
    for name in free:
        if name in _LOG:
            a, b = LIMITS[name]
            low.append(math.log(a))
            high.append(math.log(b))
        elif name in ('coulomb_friction', 'backlash_half_width'):
            low.append(0.0)
            high.append(LIMITS[name][1] / scale[name])
        elif name == 'time_shift':
            low.append(-TIME_SHIFT_LIMIT / scale[name])
            high.append(TIME_SHIFT_LIMIT / scale[name])
        elif name == 'initial_offset':
            low.append(-1.0)
            high.append(1.0)
        else:
            low.append(-np.inf)
            high.append(np.inf)
    return np.array(low), np.array(high)
