"""Identify K, T_m, C and α of eqs. (1)-(4) from recorded angles: least squares of the exact
simulation (``simulate_at`` at the samples' own times, driven by the recorded input schedule).

The fitted vector holds the free ones of K [1/s] and T_m [s] (as logarithms), C [rad/s], α
[rad], a time shift δ [s] of the input schedule against the sample stamps, and the starting
place: θ0 [rad], the load angle at the window start (the motor angle when only the motor is
observed), and u = (θm - θo)/α in [-1, 1], where the motor rests in the gap. The window must
start at rest (velocity 0 at its start): angles that move before the first input step are
refused (``IdentificationError``).

No guess is asked for: the start comes from the data (``start.py``), candidates of
α and u the data cannot give are scanned by simulation, then the fit runs over a growing
window (continuation): first to one estimated oscillation period after the first input step,
then doubling to the end. A short window has no phase to wrap and few stick-slip kinks. With
quantised readings the least-squares fit is then refined into the likelihood fit of the counts
(``likelihood.py``: Gaussian noise then rounding to the count; least squares of the
angles treats the count error as white noise; docs/performance.md#identify compares the two).

The spread of each parameter is a Monte Carlo over the encoder (``spread.py``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
import math
import time as clock
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares

from servo_backlash.core.identify.blas_threads import single_blas_thread
from servo_backlash.core.identify.jacobian import SecantJacobian
from servo_backlash.core.identify.likelihood import DevianceTable, MIN_NOISE_FRACTION
from servo_backlash.core.identify.misfit import (
    angle_fit,
    AngleFit,
    explains,
    MISFIT_RATIO,
    misfit_warning,
    phase_misfits,
    PhaseMisfit,
    phases,
    record_noise,
)
from servo_backlash.core.identify.problem import (
    bounds,
    candidates,
    Data,
    EVENT_BUDGET,
    FIXABLE,
    period,
    PHYSICAL,
    Problem,
    TIME_SHIFT_LIMIT,
    window_ends,
)
from servo_backlash.core.identify.restart import grid, poor, restart, screen, windows
from servo_backlash.core.identify.spread import (
    at_bound,
    monte_carlo_spread,
    noise_sigma,
    same_grid,
)
from servo_backlash.core.identify.start import (
    count_zero,
    data_start,
    quantum_of,
    tracking_start,
)
from servo_backlash.core.model.params import LIMITS, PlantParams
from servo_backlash.core.model.plant import PlantState
from servo_backlash.core.model.simulate import simulate_at

__all__ = ['IdentifyOptions', 'IdentificationError', 'IdentificationResult', 'Estimate',
           'identify', 'PHYSICAL', 'OBSERVE', 'TIME_SHIFT_LIMIT', 'MIN_SAMPLES']

FloatArray = npt.NDArray[np.float64]
Progress = Callable[[str], None]

OBSERVE = ('auto', 'both', 'motor', 'load')
# Samples needed after the first input step of the window.
MIN_SAMPLES = 50
# least_squares' xtol = ftol = gtol on the intermediate and the final windows.
_STAGE_TOLERANCE = 1e-5
_FINAL_TOLERANCE = 1e-8
# The likelihood fit: runs of at most _LIKELIHOOD_ITERATIONS residual evaluations (least_squares'
# max_nfev, rejected steps included), at most _LIKELIHOOD_RUNS of them,
# each from a fresh trust region, until one ends by ftol or gtol (least_squares' status 1, 2,
# 4) or gains nothing on the one before. Its Gauss-Newton model of the deviance is rough away
# from the optimum: the trust region shrinks and one run can stop (xtol, or its budget) well
# short of it; a restart went on to the optimum (seen on a C = 0 record).
_LIKELIHOOD_ITERATIONS = 15
_LIKELIHOOD_RUNS = 4
_CONVERGED = (1, 2, 4)
# The relative change of σ, from the least-squares fit's trajectory to that of the first
# likelihood run, beyond which the runs left use the new σ (the first of them from a fresh
# trust region, whatever the first run's status).
_NOISE_CHANGE = 0.1
# least_squares' max_nfev per window (its Jacobians cost len(free) more each). A window that
# stops at it hands on to the next, longer one: a cap lower than a full run needs costs no
# accuracy, as the next window goes on from there (how 25 was chosen:
# docs/performance.md#identify).
_STAGE_ITERATIONS = 25
# The fraction of its cost below which z with C = 0 replaces z at a window's start
# (``_friction_start``): a fall from a cliff, not a step a fit would take from there.
_CLIFF = 0.5
# Windows ``_predicted_until`` may put into the continuation.
_INSERTED_WINDOWS = 4
# Motion before the first step below this fraction of the angle's motion in the window, though
# above the record's noise, is a rest that dithers; beyond it the window does not start at rest.
_DITHER_FRACTION = 0.01


class IdentificationError(ValueError):
    """The record cannot be identified (the message is one line for the user)."""


@dataclass(frozen=True)
class IdentifyOptions:
    """What to fit and how.

    Attributes:
        observe: 'both', 'motor', 'load' (the angles the fit compares) or 'auto' (those given).
        fixed: parameter name -> value held fixed (names of ``PHYSICAL`` and 'time_shift').
        start, end: the window [s] on the sample time axis (None: the record's ends).
        fit_time_shift: fit δ (else it is 0 unless fixed).
        noise_level: σ of the encoder noise [rad] (None: estimated from the residuals).
        replicas: Monte Carlo replicas of the spread.
        seed: seed of the Monte Carlo.
        max_evaluations: simulation budget of the fit (the final trajectory, and with the
            likelihood fit the noise estimate and the spread's Jacobian, one simulation per
            free quantity and one more, come on top).
    """

    observe: str = 'auto'
    fixed: Mapping[str, float] = field(default_factory=dict)
    start: float | None = None
    end: float | None = None
    fit_time_shift: bool = True
    noise_level: float | None = None
    replicas: int = 256
    seed: int = 0
    max_evaluations: int = 2000


@dataclass(frozen=True)
class Estimate:
    """One fitted quantity: value, spread (95 % half-width of the linearised Monte Carlo over
    the encoder, ``spread.py``; None: not identifiable from the record) and whether
    it was held fixed. Its coverage of the actual error on the bench records is in
    docs/performance.md. ``at_bound``: fitted to its bound (C = 0, α = 0; value 0): its spread
    is one-sided (the value lies in [0, spread]) and the others' are those with it held there."""

    name: str
    value: float
    spread: float | None
    fixed: bool
    at_bound: bool = False


@dataclass(frozen=True)
class IdentificationResult:
    """What ``identify`` found.

    Attributes:
        params: the fitted model constants.
        estimates: K, T_m, C, α (in that order) with their spreads.
        time_shift: δ [s]: the input schedule applies at its times + δ.
        initial: the fitted state at the window start (at rest).
        input_times, input_values: the schedule as simulated (shifted, within the window).
        window: (first, last) sample time of the fit [s].
        residual_rms_motor, residual_rms_load: rms of measured - fitted [rad] (None: not
            observed).
        noise_level: σ of the sensor noise [rad] found from the readings themselves
            (``misfit.record_noise``; the larger of the angles'), or as given;
            quantum: q [rad per count] (0: none; the coarser angle's when the angles count
            in different sizes).
        evaluations: simulations run; seconds: wall time of ``identify``.
        observed: 'both', 'motor' or 'load'.
        correlations: pairs of fitted names with |correlation| > 0.99 (Monte Carlo).
        warnings: lines for the user.
        fits: per observed angle (motor first) the residual rms against the record's noise
            floor and the fit % (``misfit.AngleFit``).
        misfit: the residual over the phases of the fitted motion (contacts, reversals,
            rests, motion; ``misfit.PhaseMisfit``).
        fit_noise_level: σ [rad] the likelihood fit and the spread used (from the fit's
            residuals where the encoder model reproduces them, or as given).
    """

    params: PlantParams
    estimates: tuple[Estimate, ...]
    time_shift: Estimate
    initial: PlantState
    input_times: tuple[float, ...]
    input_values: tuple[float, ...]
    window: tuple[float, float]
    residual_rms_motor: float | None
    residual_rms_load: float | None
    noise_level: float
    quantum: float
    evaluations: int
    seconds: float
    observed: str
    correlations: tuple[tuple[str, str, float], ...]
    warnings: tuple[str, ...]
    fits: tuple[AngleFit, ...] = ()
    misfit: tuple[PhaseMisfit, ...] = ()
    fit_noise_level: float = math.nan

    def estimate(self, name: str) -> Estimate:
        """The estimate of ``name`` (a ``PHYSICAL`` name or 'time_shift')."""
        if name == 'time_shift':
            return self.time_shift
        return next(item for item in self.estimates if item.name == name)

    def simulate(self, times: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """θm, θo [rad] of the fitted model at ``times`` [s] (>= the window start)."""
        run = simulate_at(self.params, self.input_times, self.input_values, times,
                          initial=self.initial, max_events=EVENT_BUDGET)
        return run.motor_angle, run.load_angle

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: parameters, time_shift, residual_rms, noise_level, ..."""
        return {
            'parameters': {item.name: {'value': item.value, 'spread': item.spread,
                                       'fixed': item.fixed, 'at_bound': item.at_bound}
                           for item in self.estimates},
            'time_shift': {'value': self.time_shift.value, 'spread': self.time_shift.spread,
                           'fixed': self.time_shift.fixed},
            'residual_rms': {'motor': self.residual_rms_motor, 'load': self.residual_rms_load},
            'noise_level': self.noise_level,
            'quantum': self.quantum,
            'evaluations': self.evaluations,
            'seconds': self.seconds,
            'observed': self.observed,
            'window': list(self.window),
            'initial': {'motor_angle': self.initial.motor_angle,
                        'load_angle': self.initial.load_angle,
                        'input_angle': self.initial.input_angle},
            'warnings': list(self.warnings),
            'fit': {fit.angle: fit.as_dict() for fit in self.fits},
            'misfit': {item.phase: {'samples': item.samples, 'residual_rms': item.residual_rms,
                                    'noise_floors': item.ratio} for item in self.misfit},
            'fit_noise_level': self.fit_noise_level,
        }


def _check_inputs(times: npt.ArrayLike, motor: npt.ArrayLike | None,
                  load: npt.ArrayLike | None, options: IdentifyOptions) -> tuple[
                      FloatArray, FloatArray | None, FloatArray | None, str]:
    if options.observe not in OBSERVE:
        raise IdentificationError(f'observe must be one of {", ".join(OBSERVE)}, got '
                                  f'{options.observe!r}')
    t = np.asarray(times, dtype=float).ravel()
    angles: dict[str, FloatArray | None] = {}
    for name, given in (('motor', motor), ('load', load)):
        wanted = options.observe in ('auto', 'both', name)
        if given is None or not wanted:
            if options.observe in ('both', name) and given is None:
                raise IdentificationError(f'observe={options.observe} needs the {name} angle, '
                                          'which the record does not have')
            angles[name] = None
            continue
        array = np.asarray(given, dtype=float).ravel()
        if array.size != t.size:
            raise IdentificationError(f'{t.size} sample times but {array.size} {name} angles')
        angles[name] = array
    if angles['motor'] is None and angles['load'] is None:
        raise IdentificationError('no angle to fit: give the motor angle, the load angle or both')
    if t.size and not np.all(np.isfinite(t)):
        raise IdentificationError('sample times must be finite')
    if t.size > 1 and np.any(np.diff(t) < 0.0):
        raise IdentificationError('sample times must not decrease')
    observed = 'both' if angles['motor'] is not None and angles['load'] is not None else (
        'motor' if angles['motor'] is not None else 'load')
    return t, angles['motor'], angles['load'], observed


def _check_fixed(options: IdentifyOptions) -> dict[str, float]:
    fixed: dict[str, float] = {}
    for name, value in options.fixed.items():
        if name not in FIXABLE:
            raise IdentificationError(f'cannot fix {name!r}: the names are {", ".join(FIXABLE)}')
        number = float(value)
        low, high = LIMITS.get(name, (-TIME_SHIFT_LIMIT, TIME_SHIFT_LIMIT))
        if not (math.isfinite(number) and low <= number <= high) or (
                name in ('velocity_constant', 'motor_time_constant') and number <= 0.0):
            raise IdentificationError(f'{name} fixed at {value!r} is out of range '
                                      f'[{low:g}, {high:g}]')
        fixed[name] = number
    if not options.fit_time_shift:
        fixed.setdefault('time_shift', 0.0)
    return fixed


def _window(t: FloatArray, motor: FloatArray | None, load: FloatArray | None,
            input_times: FloatArray, input_values: FloatArray, initial_input: float,
            options: IdentifyOptions) -> tuple[Data, float]:
    """The samples in the window and the time of its first input step."""
    low = -math.inf if options.start is None else float(options.start)
    high = math.inf if options.end is None else float(options.end)
    finite = np.ones(t.size, dtype=bool)
    for angle in (motor, load):
        if angle is not None:
            finite &= np.isfinite(angle)
    keep = (t >= low) & (t <= high) & finite
    times = t[keep]
    if times.size < MIN_SAMPLES:
        raise IdentificationError(f'record too short: {times.size} samples in the window, '
                                  f'{MIN_SAMPLES} needed')
    t0 = float(times[0])
    order = np.argsort(input_times, kind='stable')
    input_times, input_values = input_times[order], input_values[order]
    before = input_times <= t0
    current = float(input_values[before][-1]) if np.any(before) else initial_input
    steps = [(t_, v) for t_, v in zip(input_times[~before].tolist(),
                                      input_values[~before].tolist(), strict=True)
             if t_ <= float(times[-1])]
    changes = []
    value = current
    for t_, v in steps:
        if v != value:
            changes.append(t_)
        value = v
    if not changes:
        earlier = _last_change(input_times[before], input_values[before], initial_input)
        if earlier is not None:
            cut = options.start is not None and bool(np.any(t[finite] < earlier))
            raise IdentificationError(
                f'the samples begin at t = {t0:.6g} s after the input step at t = '
                f'{earlier:.6g} s; ' + ('start the window before the step' if cut
                                        else 'record from before the step'))
        raise IdentificationError('no input step in the window: the fit needs the servo to '
                                  'respond to a change of the input')
    first = changes[0]
    if np.count_nonzero(times > first) < MIN_SAMPLES:
        raise IdentificationError(f'record too short: fewer than {MIN_SAMPLES} samples after '
                                  f'the first input step at t = {first:.6g} s')
    data = Data(times, None if motor is None else motor[keep],
                 None if load is None else load[keep], input_times, input_values,
                 initial_input)
    return data, first


def _last_change(times: FloatArray, values: FloatArray, initial_input: float) -> float | None:
    """The time [s] of the last change of θi in the schedule (``times`` sorted), starting from
    ``initial_input``; None if θi never changes."""
    last, value = None, initial_input
    for t_, v in zip(times.tolist(), values.tolist(), strict=True):
        if v != value:
            last = t_
        value = v
    return last


def _rest_guess(data: Data, first: float, quantum: float) -> tuple[float | None,
                                                                   float | None, float]:
    """Medians of θm and θo before the first step, and the motion's span [rad]."""
    rest = data.times < first
    guesses: list[float | None] = []
    span = 0.0
    for angle in (data.motor, data.load):
        if angle is None:
            guesses.append(None)
            continue
        before = angle[rest]
        guesses.append(float(np.median(before)) if before.size else float(angle[0]))
        span = max(span, float(np.ptp(angle)))
    return guesses[0], guesses[1], span


def _check_rest(data: Data, first: float, quantum: float,
                sigmas: list[float]) -> list[str]:
    """IdentificationError unless the angles stand still before the first input step (the
    fit starts from rest at the window start). Still is within the record's noise: 4 counts
    plus 12 σ, σ the larger of the angle's noise found from the whole record (``sigmas``,
    one per observed angle, motor first) and the sample-to-sample scatter before the step
    (from the median |difference|, robust to a few moving samples). An angle that moves by
    more, but by less than ``_DITHER_FRACTION`` of its motion in the window, is taken for a
    rest that dithers (a position-controlled axis holding still): a warning, not an error."""
    before = data.times < first
    notes: list[str] = []
    if np.count_nonzero(before) < 3:
        return notes
    seen = [(name, angle) for name, angle in (('motor', data.motor), ('load', data.load))
            if angle is not None]
    for (name, angle), sigma in zip(seen, sigmas, strict=True):
        still = angle[before]
        # Not noise.mad_sigma: the median of |Δ| about 0, not about the median Δ, so a slow
        # drift before the step counts in the scatter (the rest bound is set on this one).
        scatter = 1.4826 * float(np.median(np.abs(np.diff(still)))) / math.sqrt(2.0)
        moved = float(np.ptp(still))
        noise = max(scatter, sigma)
        if moved <= 4.0 * quantum + 12.0 * noise + 1e-12 * max(1.0, float(np.abs(still).max())):
            continue
        if moved <= _DITHER_FRACTION * float(np.ptp(angle)):
            notes.append(f'the {name} angle is not still before the first input step: it moves '
                         f'by {moved:.4g} rad (noise σ {noise:.3g} rad), below '
                         f'{100.0 * _DITHER_FRACTION:g} % of its motion; the fit starts from '
                         'rest at its median')
            continue
        raise IdentificationError(
            f'the window must begin at rest: the {name} angle moves by {moved:.4g} rad '
            f'before the first input step at t = {first:.6g} s (start the window where '
            'the servo stands still)')
    return notes


def _observed(data: Data, motor: FloatArray, load: FloatArray) -> list[FloatArray]:
    """Of (θm, θo), the angles the record observes (motor first)."""
    return [angle for angle, seen in ((motor, data.motor), (load, data.load))
            if seen is not None]


def _tables(quanta: list[float], sigma: float) -> list[DevianceTable]:
    """Each angle's deviance table (its own count, one σ [rad]: floored as the coarsest
    count's table floors it)."""
    floored = max(sigma, MIN_NOISE_FRACTION * max(quanta))
    return [DevianceTable.build(q, floored) for q in quanta]


def _noise(fitted: list[FloatArray], readings: list[FloatArray], zeros: list[float],
           quanta: list[float], options: IdentifyOptions) -> float:
    """σ [rad]: the given noise level, else what the encoder model needs to give the rms of
    the residuals of the ``fitted`` angles (``spread.noise_sigma``)."""
    if options.noise_level is not None:
        return float(options.noise_level)
    return noise_sigma(fitted, zeros, [f - a for f, a in zip(fitted, readings, strict=True)],
                       quanta)


def _check_schedule(input_times: npt.ArrayLike, input_values: npt.ArrayLike,
                    initial_input: float) -> tuple[FloatArray, FloatArray]:
    """The input schedule's times and values as flat arrays, both finite and as many."""
    schedule_t = np.asarray(input_times, dtype=float).ravel()
    schedule_v = np.asarray(input_values, dtype=float).ravel()
    if schedule_t.size != schedule_v.size:
        raise IdentificationError(f'input schedule: {schedule_t.size} times but '
                                  f'{schedule_v.size} values')
    if not (np.all(np.isfinite(schedule_t)) and np.all(np.isfinite(schedule_v))
            and math.isfinite(initial_input)):
        raise IdentificationError('the input schedule must be finite')
    return schedule_t, schedule_v


# A z and the (θm, θo) simulated at it.
_Checked = tuple[FloatArray, tuple[FloatArray, FloatArray]]


@dataclass(frozen=True)
class _Moving:
    """Which entries of z a stage moves (``keep``); the others stay where they are."""

    keep: npt.NDArray[np.bool_]

    def residuals(self, function: Callable[..., FloatArray],
                  z: FloatArray) -> Callable[..., FloatArray]:
        if self.keep.all():
            return function
        return lambda moved, *args: function(self.full(z, moved), *args)

    def full(self, z: FloatArray, moved: FloatArray) -> FloatArray:
        out = np.array(z, dtype=float)
        out[self.keep] = moved
        return out


def _held_offset(problem: Problem, count: int, full_window: bool) -> _Moving:
    """θ_d held in a window whose input moves one way only (before the full window): there
    a constant shift of the input and the friction's dead band move the servo alike, so
    both free is a valley the stage runs along to its iteration cap. A window with a
    reversal of the input, and the full window, move it."""
    keep = np.ones(len(problem.free), dtype=bool)
    if full_window or 'input_offset' not in problem.free:
        return _Moving(keep)
    data = problem.data
    begun = data.input_times <= data.times[0]
    at_start = data.input_values[begun][-1] if np.any(begun) else data.initial_input
    inside = ~begun & (data.input_times < data.times[count - 1])
    steps = np.diff(np.concatenate(([at_start], data.input_values[inside])))
    if not (np.any(steps > 0.0) and np.any(steps < 0.0)):
        keep[problem.free.index('input_offset')] = False
    return _Moving(keep)


def _friction_start(problem: Problem, z: FloatArray, count: int,
                    floors: list[float]) -> FloatArray:
    """z, or z with C at 0 if that cuts the cost on the first ``count`` samples below
    ``_CLIFF`` of z's, where z leaves more than ``MISFIT_RATIO`` noise floors on an observed
    angle (``floors``, motor first; one or two simulations). Without friction a stiff servo
    hunts in its gap while the input holds and the smallest friction stops it: the cost is a
    cliff at C = 0 and flat beyond it, so the differences at a small C see no way down to it
    and the fit leaves along K instead."""
    if 'coulomb_friction' not in problem.free:
        return z
    error = problem.residuals(z, count)
    if explains(error, floors):
        return z
    trial = np.array(z, dtype=float)
    trial[problem.free.index('coulomb_friction')] = 0.0
    if np.array_equal(trial, z):
        return z
    other = problem.residuals(trial, count)
    return trial if float(np.dot(other, other)) < _CLIFF * float(np.dot(error, error)) else z


def _predicted_until(problem: Problem, z: FloatArray, done: int, count: int,
                     floors: list[float]) -> int | None:
    """The end (a sample count) of a window to fit before the one of ``count`` samples, or
    None: z, fitted to the first ``done`` samples, is simulated to ``count`` (one
    simulation; where no window is put in, the next stage's start reuses it). Where a block
    of one oscillation period of z after ``done`` first leaves more than ``MISFIT_RATIO``
    noise floors on an angle, the input has shown something the fit has not seen (a new
    speed or acceleration that rings the servo); a window through the end of that move of
    the input (its next hold of one period or more) and two periods of settling comes
    first. A fit from z over the whole next window would start far off there and can settle
    in a local minimum (a K = 150, K·T_m = 4 servo on moves at several speeds: 9.2 mrad at
    the start, 3.5 mrad after, restarts 977 evaluations)."""
    data = problem.data
    values = problem.values(z)
    spacing = float(np.median(np.diff(data.times[:count]))) if count > 1 else 0.0
    oscillation = period(values['velocity_constant'], values['motor_time_constant'])
    block = max(MIN_SAMPLES, int(oscillation / spacing) if spacing > 0.0 else MIN_SAMPLES)
    parts = np.split(problem.residuals(z, count), len(floors))
    first = None
    for part, floor in zip(parts, floors, strict=True):
        after = part[done:count]
        blocks = after.size // block
        if blocks == 0:
            continue
        rms = np.sqrt(np.mean(after[:blocks * block].reshape(blocks, block) ** 2, axis=1))
        over = np.flatnonzero(rms > MISFIT_RATIO * floor)
        if over.size:
            at = done + int(over[0]) * block
            first = at if first is None else min(first, at)
    if first is None:
        return None
    # The instants the input changes value (a schedule from the input topic repeats a held
    # value at every message).
    moved_at = np.diff(data.input_values, prepend=data.initial_input) != 0.0
    changes = data.input_times[moved_at]
    later = np.flatnonzero(changes >= data.times[first])
    moved = float(data.times[first])
    if later.size:
        gaps = np.diff(changes[later[0]:], append=np.inf)
        moved = max(moved, float(changes[later[0] + int(np.argmax(gaps >= oscillation))]))
    end = max(int(np.searchsorted(data.times, moved + 2.0 * oscillation, side='right')),
              first + 2 * block)
    return end if done + MIN_SAMPLES <= end < count else None


def _fit_stages(problem: Problem, z: FloatArray, limits: tuple[FloatArray, FloatArray],
                counts: list[int], others: list[dict[str, float]], floors: list[float],
                first: float, readings: list[FloatArray], zeros: list[float],
                quanta: list[float], options: IdentifyOptions, progress: Progress | None,
                warnings: list[str]) -> tuple[Any, FloatArray, list[DevianceTable] | None,
                                              float, _Checked | None]:
    """The continuation from ``z``: a least-squares stage per window of ``counts`` (each from
    ``_friction_start``; with the Jacobian of ``jacobian.py`` where a stage follows it),
    restarted from ``others`` after the full window, then (quantised readings) the
    likelihood runs.
    Appends its notes to ``warnings``; returns the last fit, its z, the deviance tables of the
    likelihood fit (None: least squares), σ [rad] and the trajectory simulated for σ."""
    data, free = problem.data, problem.free
    counts = list(counts)
    inserted = 0  # windows put in before one the fit so far does not predict
    low, high = limits
    quantum = max(quanta)
    fit: Any = None
    fit_likely = False  # the last fit that ran was a likelihood run
    # The least-squares stages, then (quantised readings) the likelihood fit on the full
    # window, restarted (a fresh trust region) while it stops short of convergence; σ is
    # taken again after its first run.
    stages: list[tuple[int, bool]] = [(count, False) for count in counts]
    if quantum > 0.0:  # (each angle on counts of its own size; q = 0: least squares)
        stages.extend([(counts[-1], True)] * _LIKELIHOOD_RUNS)
    tables: list[DevianceTable] | None = None
    planned = len(counts) + (len(stages) > len(counts))  # stages the progress lines count
    sigma = math.nan
    previous = math.inf  # the deviance of the likelihood run before
    resample = options.noise_level is None  # σ once more, after the first likelihood run
    checked: _Checked | None = None
    for stage, (count, likely) in enumerate(stages):
        if likely and tables is not None:
            fresh = False
            if resample:
                # σ of the least-squares fit is too large where its error shows in the
                # residuals (a load count 20 σ wide beside a 12-bit motor): σ of the
                # likelihood fit's trajectory, and the runs left with it if it moved by more
                # than _NOISE_CHANGE.
                resample = False
                checked = (z.copy(), problem.simulate(problem.values(z), data.times.size))
                again = _noise(_observed(data, *checked[1]), readings, zeros, quanta, options)
                if abs(again - sigma) > _NOISE_CHANGE * sigma:
                    sigma, tables, fresh, previous = again, _tables(quanta, again), True, \
                        math.inf
            if not fresh:
                if fit.status in _CONVERGED or previous - fit.cost <= 1e-9 * fit.cost:
                    break
                previous = fit.cost
        if (not likely and 0 < stage < len(counts) and inserted < _INSERTED_WINDOWS
                and fit is not None and explains(fit.fun, floors)
                and options.max_evaluations - problem.evaluations > len(free) + 2):
            shorter = _predicted_until(problem, z, counts[stage - 1], count, floors)
            if shorter is not None:
                inserted += 1
                counts.insert(stage, shorter)
                stages.insert(stage, (shorter, False))
                planned += 1
                count = shorter
        if not likely and options.max_evaluations - problem.evaluations > len(free) + 1:
            z = _friction_start(problem, z, count, floors)
        budget = options.max_evaluations - problem.evaluations
        if budget <= len(free) + 1:
            where = 'in the likelihood fit' if likely else 'before the full window'
            warnings.append(f'the fit stopped at its budget of {options.max_evaluations} '
                            f'evaluations {where}')
            break
        final_window = likely or (len(stages) == len(counts) and stage == len(counts) - 1)
        tol = _FINAL_TOLERANCE if final_window else _STAGE_TOLERANCE
        residuals: Callable[..., FloatArray] = problem.residuals
        args: tuple[Any, ...] = (count,)
        if likely:
            if tables is None:  # σ of the least-squares fit
                least = _observed(data, *problem.simulate(problem.values(z), data.times.size))
                sigma = _noise(least, readings, zeros, quanta, options)
                tables = _tables(quanta, sigma)
            residuals, args = problem.likelihood_residuals, (count, tables)
        iterations = _LIKELIHOOD_ITERATIONS if likely else _STAGE_ITERATIONS
        moving = _held_offset(problem, count, stage == len(counts) - 1 or likely)
        function = moving.residuals(residuals, z)
        jac: Any = '2-point'
        if not final_window:
            # A stage that another follows only leads into it: the Jacobian updated along
            # the steps (``jacobian.py``) where it still predicts the residuals.
            secant = SecantJacobian(function, (low[moving.keep], high[moving.keep]))
            function, jac = secant.fun, secant.jac
        try:
            attempt = least_squares(
                function, z[moving.keep], args=args, jac=jac,
                bounds=(low[moving.keep], high[moving.keep]), method='trf',
                tr_solver='exact' if final_window else 'lsmr', xtol=tol, ftol=tol, gtol=tol,
                max_nfev=max(1, min(iterations, budget // (int(moving.keep.sum()) + 1))))
            attempt.x = moving.full(z, attempt.x)
            if not final_window or not moving.keep.all():
                attempt.jac = None  # updated, or over fewer columns: not the spread's
        except ValueError as error:  # residuals not finite where the run starts
            if not likely:
                raise IdentificationError(f'the least-squares fit failed: {error}') from None
            warnings.append('the likelihood fit of the counts could not run (its residuals '
                            'are not finite at the least-squares fit): the least-squares fit '
                            'is kept; give --noise-level if the noise is known')
            if not fit_likely:
                tables = None
            break
        fit, fit_likely = attempt, likely
        z = fit.x
        if progress is not None:
            rms = math.sqrt(2.0 * fit.cost / fit.fun.size)
            number = min(stage + 1, planned)
            what = (f'likelihood fit (run {stage + 2 - planned}), deviance {rms:.3g}' if likely
                    else f'rms {rms:.3g} rad')
            progress(f'identify: stage {number}/{planned}, samples to '
                     f't = {float(data.times[count - 1]):.4g} s, {problem.evaluations} '
                     f'evaluations, {what}')
        if not likely and stage == len(counts) - 1:
            # The least-squares fit of the full window leaves more than the record's noise:
            # the best of it and fits from other starts goes on.
            better = restart(problem, fit, others, (low, high), floors, first,
                             (options.max_evaluations - problem.evaluations) // 2)
            if better is not None:
                fit, z = better, better.x
                if progress is not None:
                    progress(f'identify: restarted from other starts, {problem.evaluations} '
                             f'evaluations, rms {math.sqrt(2.0 * fit.cost / fit.fun.size):.3g} '
                             'rad')
    return fit, z, tables, sigma, checked


def _spread_warnings(estimates: tuple[Estimate, ...],
                     correlations: list[tuple[str, str, float]], span: float,
                     quantum: float) -> list[str]:
    """The notes on free estimates whose spread reaches their value and on strongly
    correlated pairs."""
    notes: list[str] = []
    for item in estimates:
        # θ_d's natural value is 0: its spread is judged against the record's span.
        floor = 0.01 * max(span, quantum) if item.name == 'input_offset' else quantum
        if not item.fixed and not item.at_bound and (item.spread is None or item.spread >= max(
                abs(item.value), floor)):
            notes.append(f'{item.name} is not identifiable from this record (spread '
                         f'{item.spread if item.spread is not None else "unbounded"} vs '
                         f'value {item.value:.4g})')
    for first_name, second_name, rho in correlations:
        notes.append(f'{first_name} and {second_name} are strongly correlated '
                     f'(correlation {rho:+.3f}): the record does not tell them apart well')
    return notes


def identify(times: npt.ArrayLike, motor_angle: npt.ArrayLike | None,
             load_angle: npt.ArrayLike | None, input_times: npt.ArrayLike,
             input_values: npt.ArrayLike, initial_input: float = 0.0,
             options: IdentifyOptions | None = None,
             progress: Progress | None = None) -> IdentificationResult:
    """Fit K, T_m, C, α (and δ, the starting place) to recorded angles.

    Args:
        times: sample times [s] (e.g. header stamps), non-decreasing.
        motor_angle, load_angle: θm, θo [rad] at ``times`` (None: not recorded; NaN samples
            are left out).
        input_times, input_values: the input schedule θi [rad] from input_times[i] [s] on.
        initial_input: θi [rad] before the first scheduled change.
        options: see ``IdentifyOptions``.
        progress: called with one line per continuation stage.

    Raises:
        IdentificationError: bad input (one line: no input step in the window, no motion, a
            record too short, a parameter fixed out of range, ...).

    The fit runs with one OpenBLAS thread (``blas_threads``): less CPU than the default
    threads and no multi-second stalls on a busy machine (docs/performance.md#identify).
    """
    with single_blas_thread():
        return _identify(times, motor_angle, load_angle, input_times, input_values,
                         initial_input, options, progress)


def _identify(times: npt.ArrayLike, motor_angle: npt.ArrayLike | None,
              load_angle: npt.ArrayLike | None, input_times: npt.ArrayLike,
              input_values: npt.ArrayLike, initial_input: float,
              options: IdentifyOptions | None,
              progress: Progress | None) -> IdentificationResult:
    """``identify`` with the BLAS threads set."""
    began = clock.perf_counter()
    options = options or IdentifyOptions()
    t, motor, load, observed = _check_inputs(times, motor_angle, load_angle, options)
    fixed = _check_fixed(options)
    schedule_t, schedule_v = _check_schedule(input_times, input_values, initial_input)
    data, first = _window(t, motor, load, schedule_t, schedule_v, float(initial_input),
                          options)
    quanta = [quantum_of(angle) for angle in (data.motor, data.load) if angle is not None]
    quantum = max(quanta)
    motor0, load0, span = _rest_guess(data, first, quantum)
    if span <= max(4.0 * quantum, 1e-9 * max(1.0, abs(load0 or motor0 or 0.0))):
        raise IdentificationError('no motion: the recorded angles do not change beyond the '
                                  'encoder resolution')
    seen = [(name, angle) for name, angle in (('motor', data.motor), ('load', data.load))
            if angle is not None]
    noises = [record_noise(data.times, angle, q) for (_, angle), q in zip(seen, quanta,
                                                                           strict=True)]
    if options.noise_level is not None:
        noises = [replace(noise, sigma=float(options.noise_level)) for noise in noises]
    warnings: list[str] = _check_rest(data, first, quantum, [n.sigma for n in noises])
    start = data_start(data.times, data.motor, data.load, data.input_times,
                       data.input_values, data.initial_input)
    values: dict[str, float] = {
        'velocity_constant': start.velocity_constant,
        'motor_time_constant': start.motor_time_constant,
        'coulomb_friction': start.coulomb_friction,
        'backlash_half_width': start.backlash_half_width or 0.0,
        'input_offset': 0.0,
        'time_shift': 0.0,
        'initial_angle': load0 if load0 is not None else float(motor0 or 0.0),
        'initial_offset': 0.0,
    }
    values.update(fixed)
    size = max(span, quantum, 1e-12)
    scale = {'coulomb_friction': max(values['coulomb_friction'], 0.01 * size
                                     * values['velocity_constant']),
             'backlash_half_width': max(values['backlash_half_width'], 0.01 * size),
             'input_offset': 0.01 * size,
             'time_shift': 0.01 * period(values['velocity_constant'],
                                          values['motor_time_constant']),
             'initial_angle': max(quantum, 1e-3 * size), 'initial_offset': 1.0}
    free = tuple(name for name in FIXABLE + ('initial_angle', 'initial_offset')
                 if name not in fixed)
    problem = Problem(data, free, fixed, scale)
    oscillation = period(values['velocity_constant'], values['motor_time_constant'])
    ends = window_ends(first, float(data.times[-1]), oscillation) + [float(data.times[-1])]
    counts = [max(int(np.searchsorted(data.times, end, side='right')),
                  int(np.searchsorted(data.times, first)) + MIN_SAMPLES) for end in ends]
    counts = [min(count, data.times.size) for count in counts]
    # Candidates for what the data cannot give: α (load alone) and where the motor rests.
    starts = candidates(values, observed, motor0, load0, span, fixed)
    best = min(starts, key=lambda c: float(np.sum(problem.residuals(
        problem.to_z(c), counts[0]) ** 2)))
    # Starts over the record's time scale (``restart``): for a fit that misses, and
    # where the data's start explains little of the motion, the one of lowest initial cost
    # begins (the continuation's windows from its oscillation period).
    others = grid(best, data, first, fixed)
    # A stiff servo on a trajectory: the start from its following error (a candidate too).
    tracked = tracking_start(data.times, data.motor, data.load, data.input_times,
                             data.input_values, data.initial_input)
    following: list[dict[str, float]] = []
    if tracked is not None:
        following = candidates({**values, **{name: value for name, value in (
            ('velocity_constant', tracked.velocity_constant),
            ('motor_time_constant', tracked.motor_time_constant),
            ('coulomb_friction', tracked.coulomb_friction),
            ('backlash_half_width', tracked.backlash_half_width)) if value is not None},
            **fixed}, observed, motor0, load0, span, fixed)
        others += following
    # The data's start, or where it explains little of the motion the best of all starts;
    # on a trajectory the start from the following error where it explains the first
    # window better (the regression over a record of moves at several speeds can put T_m
    # 100x off while K is close).
    pool = [best, *others] if poor(problem, best, counts[0], first) else [best, *following]
    if len(pool) > 1:
        chosen = dict(screen(problem, pool, counts[0])[0])
        if chosen != best:
            best, counts = chosen, windows(data, first, chosen)
    floors = [math.sqrt(n.sigma ** 2 + n.quantum ** 2 / 12.0) for n in noises]
    z = problem.to_z(best)
    low, high = bounds(free, scale)
    margin = np.where(np.isfinite(high - low), 1e-9 * (high - low), 0.0)
    z = np.clip(z, low + margin, high - margin)
    readings = [a for a in (data.motor, data.load) if a is not None]
    zeros = [count_zero(a, q) for a, q in zip(readings, quanta, strict=True)]
    fit, z, tables, sigma, checked = _fit_stages(
        problem, z, (low, high), counts, others, floors, first, readings, zeros, quanta,
        options, progress, warnings)
    assert fit is not None
    final = problem.values(z)
    model_motor, model_load = checked[1] if checked is not None and np.array_equal(
        checked[0], z) else problem.simulate(final, data.times.size)
    fitted = _observed(data, model_motor, model_load)
    misfits = [f - a for f, a in zip(fitted, readings, strict=True)]
    if tables is None:
        sigma = _noise(fitted, readings, zeros, quanta, options)
    jacobian = fit.jac if tables is None and fit.jac is not None and fit.fun.size == sum(
        m.size for m in misfits) else None
    spreads, correlations, spread_notes = monte_carlo_spread(
        problem, z, jacobian, fitted, sigma, quanta, options.replicas, options.seed,
        shared_zero=same_grid(zeros, quanta), tables=tables)
    warnings.extend(spread_notes)
    held = at_bound(problem, z)
    final.update(dict.fromkeys(held, 0.0))
    params, state, input_t, input_v = problem.model(final)
    estimates = tuple(Estimate(name, final[name], spreads.get(name), name in fixed,
                               name in held) for name in PHYSICAL)
    warnings.extend(_spread_warnings(estimates, correlations, span, quantum))
    rms_values = [float(np.sqrt(np.mean(part ** 2))) for part in misfits]
    rms_motor = rms_values[0] if data.motor is not None else None
    rms_load = rms_values[-1] if data.load is not None else None
    # How well the model explains the record: against the noise the readings show.
    fits = [angle_fit(name, reading, model, noise) for (name, _), reading, model, noise in
            zip(seen, readings, fitted, noises, strict=True)]
    misfit = phase_misfits(
        [-m for m in misfits], fits,
        phases(data.times, model_motor, model_load,
               period(final['velocity_constant'], final['motor_time_constant'])))
    note = misfit_warning(fits, misfit)
    if note is not None:
        warnings.append(note)
    return IdentificationResult(
        params=params, estimates=estimates,
        time_shift=Estimate('time_shift', final['time_shift'], spreads.get('time_shift'),
                            'time_shift' in fixed),
        initial=state, input_times=tuple(input_t), input_values=tuple(input_v),
        window=(float(data.times[0]), float(data.times[-1])),
        residual_rms_motor=rms_motor, residual_rms_load=rms_load,
        noise_level=max(noise.sigma for noise in noises),
        quantum=quantum, evaluations=problem.evaluations,
        seconds=clock.perf_counter() - began, observed=observed,
        correlations=tuple(correlations), warnings=tuple(warnings), fits=tuple(fits),
        misfit=misfit, fit_noise_level=float(sigma))
