"""Validate an identified servo on a record it was not fitted to: the exact simulation
(``simulate_at``) of the identified model, driven by that record's input schedule (shifted by
the identified time shift) and sampled at its sample times, against its recorded angles.

The parameters are held; only where the servo rests at the record's first sample is taken
from the record: θo there (θm when only the motor is observed) and u = (θm - θo)/α in [-1, 1],
where the motor sits in the gap, fitted by least squares of the output error (two numbers; the
record must begin at rest, as an estimation record must). The scores per observed angle are
the output-error rms and the fit % 100·(1 - ‖y - ŷ‖/‖y - mean(y)‖) (100: exact; 0: no better
than the mean; negative: worse).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import time as clock
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares

from servo_backlash.core.identify.blas_threads import single_blas_thread
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import PlantState
from servo_backlash.core.model.simulate import simulate_at

__all__ = ['AngleScore', 'ValidationError', 'ValidationResult', 'validate', 'fit_percent']

FloatArray = npt.NDArray[np.float64]

# The event budget of one simulation (as the fit's: a misfit may oscillate fast).
_EVENT_BUDGET = 200_000
# least_squares' evaluations for the starting place (two unknowns).
_START_EVALUATIONS = 40


class ValidationError(ValueError):
    """The record cannot be validated against (the message is one line for the user)."""


@dataclass(frozen=True)
class AngleScore:
    """The output error on one observed angle.

    Attributes:
        name: 'motor' or 'load'.
        rms: rms of measured - simulated [rad].
        fit_percent: 100·(1 - ‖y - ŷ‖/‖y - mean(y)‖) (None: the angle never moves).
        samples: samples compared.
    """

    name: str
    rms: float
    fit_percent: float | None
    samples: int


@dataclass(frozen=True)
class ValidationResult:
    """What ``validate`` found.

    Attributes:
        params: the model simulated (as given).
        time_shift: δ [s] applied to the record's input schedule.
        initial: the state at the record's first sample (at rest; its place fitted).
        input_times, input_values: the schedule as simulated (shifted, after the first
            sample).
        window: (first, last) sample time [s].
        scores: one per observed angle (motor first).
        evaluations: simulations run; seconds: wall time.
    """

    params: PlantParams
    time_shift: float
    initial: PlantState
    input_times: tuple[float, ...]
    input_values: tuple[float, ...]
    window: tuple[float, float]
    scores: tuple[AngleScore, ...]
    evaluations: int
    seconds: float

    def score(self, name: str) -> AngleScore | None:
        """The score of 'motor' or 'load' (None: not observed)."""
        return next((item for item in self.scores if item.name == name), None)

    def simulate(self, times: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """θm, θo [rad] of the simulated servo at ``times`` [s] (>= the first sample)."""
        run = simulate_at(self.params, self.input_times, self.input_values, times,
                          initial=self.initial, max_events=_EVENT_BUDGET)
        return run.motor_angle, run.load_angle

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: residual_rms and fit_percent per angle (null: not observed), ..."""
        rms: dict[str, float | None] = {'motor': None, 'load': None}
        fit: dict[str, float | None] = {'motor': None, 'load': None}
        for item in self.scores:
            rms[item.name], fit[item.name] = item.rms, item.fit_percent
        return {
            'residual_rms': rms,
            'fit_percent': fit,
            'samples': max(item.samples for item in self.scores),
            'time_shift': self.time_shift,
            'window': list(self.window),
            'initial': {'motor_angle': self.initial.motor_angle,
                        'load_angle': self.initial.load_angle,
                        'input_angle': self.initial.input_angle},
            'evaluations': self.evaluations,
            'seconds': self.seconds,
        }


def fit_percent(measured: FloatArray, simulated: FloatArray) -> float | None:
    """100·(1 - ‖y - ŷ‖/‖y - mean(y)‖); None when y is constant."""
    spread = float(np.linalg.norm(measured - np.mean(measured)))
    if spread == 0.0:
        return None
    return 100.0 * (1.0 - float(np.linalg.norm(measured - simulated)) / spread)


def _arrays(times: npt.ArrayLike, motor: npt.ArrayLike | None,
            load: npt.ArrayLike | None) -> tuple[FloatArray, FloatArray | None,
                                                 FloatArray | None]:
    """The finite samples (every observed angle finite), checked."""
    t = np.asarray(times, dtype=float).ravel()
    angles: list[FloatArray | None] = []
    for name, given in (('motor', motor), ('load', load)):
        if given is None:
            angles.append(None)
            continue
        array = np.asarray(given, dtype=float).ravel()
        if array.size != t.size:
            raise ValidationError(f'{t.size} sample times but {array.size} {name} angles')
        angles.append(array)
    if angles[0] is None and angles[1] is None:
        raise ValidationError('no angle to compare: give the motor angle, the load angle '
                              'or both')
    keep = np.isfinite(t)
    for angle in angles:
        if angle is not None:
            keep &= np.isfinite(angle)
    t = t[keep]
    if t.size < 2:
        raise ValidationError(f'record too short: {t.size} samples with finite angles')
    if np.any(np.diff(t) < 0.0):
        raise ValidationError('sample times must not decrease')
    motor, load = (None if a is None else a[keep] for a in angles)
    return t, motor, load


def validate(params: PlantParams, times: npt.ArrayLike, motor_angle: npt.ArrayLike | None,
             load_angle: npt.ArrayLike | None, input_times: npt.ArrayLike,
             input_values: npt.ArrayLike, initial_input: float = 0.0,
             time_shift: float = 0.0) -> ValidationResult:
    """Simulate ``params`` on a record's input and compare with its angles.

    Args:
        params: the identified model (e.g. ``IdentificationResult.params``).
        times: sample times [s] of the record, non-decreasing.
        motor_angle, load_angle: θm, θo [rad] at ``times`` (None: not recorded; samples
            where an observed angle is NaN are left out).
        input_times, input_values: the record's input schedule θi [rad].
        initial_input: θi [rad] before the first scheduled change.
        time_shift: δ [s]: the schedule applies at its times + δ (the identified shift).

    Raises:
        ValidationError: bad input (one line).
    """
    with single_blas_thread():
        return _validate(params, times, motor_angle, load_angle, input_times, input_values,
                         initial_input, time_shift)


def _validate(params: PlantParams, times: npt.ArrayLike, motor_angle: npt.ArrayLike | None,
              load_angle: npt.ArrayLike | None, input_times: npt.ArrayLike,
              input_values: npt.ArrayLike, initial_input: float,
              time_shift: float) -> ValidationResult:
    began = clock.perf_counter()
    t, motor, load = _arrays(times, motor_angle, load_angle)
    schedule_t = np.asarray(input_times, dtype=float).ravel()
    schedule_v = np.asarray(input_values, dtype=float).ravel()
    if schedule_t.size != schedule_v.size:
        raise ValidationError(f'input schedule: {schedule_t.size} times but '
                              f'{schedule_v.size} values')
    if not (np.all(np.isfinite(schedule_t)) and np.all(np.isfinite(schedule_v))
            and math.isfinite(initial_input) and math.isfinite(time_shift)):
        raise ValidationError('the input schedule and the time shift must be finite')
    order = np.argsort(schedule_t, kind='stable')
    shifted, values = schedule_t[order] + time_shift, schedule_v[order]
    t0 = float(t[0])
    before = shifted <= t0
    current = float(values[before][-1]) if np.any(before) else float(initial_input)
    later_t, later_v = shifted[~before].tolist(), values[~before].tolist()
    observed = [(name, angle) for name, angle in (('motor', motor), ('load', load))
                if angle is not None]
    # The rest before the first change of θi: the starting guess of the place.
    first_change = next((at for at, v in zip(later_t, later_v, strict=True) if v != current),
                        math.inf)
    rest = t < first_change
    rest = rest if np.any(rest) else np.arange(t.size) == 0
    ranges = {name: (float(np.min(angle[rest])), float(np.max(angle[rest])))
              for name, angle in observed}
    medians = {name: float(np.median(angle[rest])) for name, angle in observed}
    alpha = params.backlash_half_width
    reference = 'load' if load is not None else 'motor'
    base = medians[reference]
    # θ0 within the rest readings of its angle; u within [-1, 1] and, with both angles
    # observed, within what their rest readings allow.
    low = [ranges[reference][0], -1.0]
    high = [ranges[reference][1], 1.0]
    offset = 0.0
    if alpha > 0.0 and len(observed) == 2:
        (m_low, m_high), (o_low, o_high) = ranges['motor'], ranges['load']
        low[1] = min(max((m_low - o_high) / alpha, -1.0), 1.0)
        high[1] = min(max((m_high - o_low) / alpha, -1.0), 1.0)
        offset = (medians['motor'] - medians['load']) / alpha
    by_load = load is not None
    count = [0]

    def state_of(z: FloatArray) -> PlantState:
        theta, u = float(z[0]), float(z[1]) if z.size > 1 else 0.0
        motor0, load0 = (theta + u * alpha, theta) if by_load else (theta, theta - u * alpha)
        return PlantState(t0, motor0, 0.0, load0, current)

    def residuals(z: FloatArray) -> FloatArray:
        count[0] += 1
        try:
            run = simulate_at(params, later_t, later_v, t, initial=state_of(z),
                              max_events=_EVENT_BUDGET)
        except (RuntimeError, ValueError):  # an event cascade or budget: a large misfit
            return np.full(t.size * len(observed), 1e3)
        simulated = {'motor': run.motor_angle, 'load': run.load_angle}
        return np.concatenate([simulated[name] - angle for name, angle in observed])

    span = max(float(np.ptp(angle)) for _, angle in observed)
    scale = max(1e-3 * span, 1e-9 * max(1.0, abs(base)), 1e-12)
    size = 1 + (alpha > 0.0)
    lower, upper = np.array(low[:size]), np.array(high[:size])
    # least_squares needs lower < upper: a place the rest pins down exactly gets a hair of room
    # (within [-1, 1] for u).
    widen = 1e-12 * np.maximum(1.0, np.abs(upper))
    pinned = upper - lower < widen
    lower, upper = np.where(pinned, lower - widen, lower), np.where(pinned, upper + widen, upper)
    if size > 1:
        lower[1], upper[1] = max(lower[1], -1.0), min(upper[1], 1.0)
        if upper[1] - lower[1] < widen[1]:
            lower[1], upper[1] = (1.0 - widen[1], 1.0) if upper[1] > 0.0 else (-1.0,
                                                                                -1.0 + widen[1])
    start = np.array([base, offset])[:size]
    start = np.clip(start, lower + 1e-3 * (upper - lower),
                    upper - 1e-3 * (upper - lower))
    fit = least_squares(residuals, start, bounds=(lower, upper),
                        x_scale=np.array([scale, 1.0])[:size],
                        max_nfev=_START_EVALUATIONS, method='trf')
    initial = state_of(fit.x)
    error = residuals(fit.x)
    parts = np.split(error, len(observed))
    scores = tuple(AngleScore(name, float(np.sqrt(np.mean(part ** 2))),
                              fit_percent(angle, angle + part), int(angle.size))
                   for (name, angle), part in zip(observed, parts, strict=True))
    return ValidationResult(
        params=params, time_shift=float(time_shift), initial=initial,
        input_times=tuple(later_t), input_values=tuple(later_v),
        window=(t0, float(t[-1])), scores=scores, evaluations=count[0],
        seconds=clock.perf_counter() - began)
