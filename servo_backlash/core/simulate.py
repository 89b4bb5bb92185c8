"""Offline simulation: a piecewise-constant input schedule in, sampled arrays and events out."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math

import numpy as np
import numpy.typing as npt

from servo_backlash.core import kernel
from servo_backlash.core.params import check_finite, PlantParams
from servo_backlash.core.pieces import ContactPiece, GapPiece, VELOCITY_ZERO
from servo_backlash.core.plant import (
    Event,
    EXTREMUM_KINDS,
    motor_mode,
    Plant,
    PlantState,
    side_coupling,
)
from servo_backlash.core.sensor import Encoder

__all__ = [
    'SimulationResult', 'simulate', 'simulate_at', 'step_response', 'ENGINES', 'MAX_EVENTS',
]

FloatArray = npt.NDArray[np.float64]

ENGINES = ('python', 'compiled')
_KERNEL_EVENT_ROOM = 256


@dataclass(frozen=True)
class SimulationResult:
    """Samples of one simulation and its exact event log.

    Attributes:
        params: the model constants.
        t: sample times [s].
        input_angle: θi at each sample [rad] (a change at a sample time shows at that sample).
        motor_angle, motor_velocity, load_angle: θm [rad], θm' [rad/s], θo [rad].
        events: every event, in order, with exact times.
        final: the state at the end of the run.

    The five sample columns are the rows of one (5, n) array (one allocation per run).
    """

    params: PlantParams
    t: FloatArray
    input_angle: FloatArray
    motor_angle: FloatArray
    motor_velocity: FloatArray
    load_angle: FloatArray
    events: tuple[Event, ...]
    final: PlantState

    @property
    def extrema(self) -> tuple[Event, ...]:
        """Velocity zeros of the motor (reversals and the final stop), from the event log."""
        return tuple(event for event in self.events if event.kind in EXTREMUM_KINDS)


def _schedule(
        times: Sequence[float], values: Sequence[float], start: float,
) -> list[tuple[float, float]]:
    if len(times) != len(values):
        raise ValueError(
            f'input schedule: {len(times)} times but {len(values)} values')
    steps = [(check_finite('input time', t), check_finite('input value', v))
             for t, v in zip(times, values, strict=True)]
    for (t_prev, _), (t_next, _) in zip(steps, steps[1:], strict=False):
        if t_next < t_prev:
            raise ValueError(f'input times must not decrease: {t_next!r} after {t_prev!r}')
    if steps and steps[0][0] < start:
        raise ValueError(f'input time {steps[0][0]!r} is before the start {start!r}')
    return steps


# The default event budget of a run: a fast, lightly damped contact (K = 1e6, T_m = 1e-3 s,
# C = 0: 90 s and 790 MB for 40 s) is refused after this many events, not after minutes and
# gigabytes. The paper's runs have tens; a sustained oscillation at K = 10 about 5 a second.
MAX_EVENTS = 1_000_000


def _too_many_events(plant_time: float, params: PlantParams, max_events: int) -> str:
    rate = math.sqrt(params.velocity_constant / params.motor_time_constant)
    return (f'more than {max_events} events by t = {plant_time:.6g} s (contact oscillates at '
            f'up to sqrt(K/T_m) = {rate:.3g} rad/s): shorten the duration or raise max_events')


# 2**48 samples (10 PiB of columns): far beyond any memory, and exact as a float.
_SAMPLES_LIMIT = float(2**48)


def _too_many(samples: float, duration: float, rate: float) -> str:
    return (f'{samples:.6g} samples ({40.0 * samples / 2**30:.3g} GiB for the five columns) do '
            f'not fit in memory: lower the duration ({duration!r} s) or the rate ({rate!r} Hz)')


def simulate(
        params: PlantParams,
        input_times: Sequence[float],
        input_values: Sequence[float],
        duration: float,
        rate: float,
        initial: PlantState | None = None,
        engine: str = 'python',
        max_events: int = MAX_EVENTS,
        encoder: Encoder | None = None,
) -> SimulationResult:
    """Simulate eqs. (1)-(4) exactly and sample the result.

    Args:
        params: the model constants.
        input_times, input_values: θi takes input_values[i] [rad] from input_times[i] [s] on
            (before the first one it is the initial state's input_angle).
        duration: length of the run [s] after the initial time.
        rate: samples per second [Hz]; samples at t0 + k/rate, k = 0 .. floor(duration*rate).
        initial: the initial state (default at rest at 0, t0 = 0).
        engine: 'python' (the ``Plant``, event by event, numpy per piece) or 'compiled' (the
            same state machine and closed forms compiled by numba, ``kernel.py``: several
            times faster on long runs; the first call on a machine compiles for 5-15 s, later
            processes load the machine code from a disk cache in ~1 s; samples equal to
            rounding, events to the last bit up to the libm; needs numba).
        max_events: the run's event budget (see MAX_EVENTS).
        encoder: the position sensor (``core.sensor``): motor_angle and load_angle are then its
            readings (noise, quantisation); velocities and the event log stay exact.

    Raises:
        ValueError: a bad argument (nothing is simulated).
        MemoryError: the sample grid (duration x rate samples, 40 bytes each) does not fit in
            memory, with the sizes in the message.
        RuntimeError: engine 'compiled' without a working numba; more than ``max_events``
            events.
    """
    if engine not in ENGINES:
        raise ValueError(f'engine must be one of {ENGINES}, got {engine!r}')
    duration = check_finite('duration', duration)
    rate = check_finite('rate', rate)
    if duration < 0.0:
        raise ValueError(f'duration must be >= 0, got {duration!r}')
    if rate <= 0.0:
        raise ValueError(f'rate must be > 0, got {rate!r}')
    if not isinstance(max_events, int) or max_events < 1:
        raise ValueError(f'max_events must be an integer >= 1, got {max_events!r}')
    plant = Plant(params, initial)
    t0 = plant.time
    t_end = t0 + duration
    steps = _schedule(input_times, input_values, t0)
    if not duration * rate < _SAMPLES_LIMIT:  # (also inf: no int of it)
        raise MemoryError(_too_many(duration * rate, duration, rate))
    count = int(math.floor(duration * rate * (1.0 + 1e-12))) + 1
    while count > 1 and t0 + (count - 1) / rate > t_end:
        count -= 1
    # One block for the five columns: a run that replaces an earlier one in a loop then gets
    # memory the allocator has just taken back, not fresh pages to fault in one by one.
    try:
        table = np.empty((5, count))
    except MemoryError:
        raise MemoryError(_too_many(count, duration, rate)) from None
    times = table[0]
    if engine == 'compiled':  # the kernel fills the table, the sample times first
        events, final = _run_compiled(plant, steps, t_end, rate, table, max_events)
        return _result(params, table, events, final, encoder)
    times[:] = np.arange(count, dtype=float)
    times /= rate
    times += t0
    final = _fill(plant, steps, table, t_end, max_events, uniform=True)
    return _result(params, table, tuple(plant.events), final, encoder)


def simulate_at(
        params: PlantParams,
        input_times: Sequence[float],
        input_values: Sequence[float],
        times: npt.ArrayLike,
        initial: PlantState | None = None,
        max_events: int = MAX_EVENTS,
        encoder: Encoder | None = None,
) -> SimulationResult:
    """``simulate`` sampled at given instants (e.g. a recording's jittered stamps).

    Args:
        times: sample times [s], non-decreasing, none before the initial time; the run ends
            at the last one.
        the rest: as ``simulate`` (Python engine).
    """
    if not isinstance(max_events, int) or max_events < 1:
        raise ValueError(f'max_events must be an integer >= 1, got {max_events!r}')
    grid = np.array(times, dtype=float).ravel()
    if grid.size and not np.all(np.isfinite(grid)):
        raise ValueError('sample times must be finite')
    if grid.size > 1 and np.any(np.diff(grid) < 0.0):
        raise ValueError('sample times must not decrease')
    plant = Plant(params, initial)
    t0 = plant.time
    if grid.size and grid[0] < t0:
        raise ValueError(f'sample time {grid[0]!r} is before the start {t0!r}')
    steps = _schedule(input_times, input_values, t0)
    table = np.empty((5, grid.size))
    table[0] = grid
    t_end = float(grid[-1]) if grid.size else t0
    final = _fill(plant, steps, table, t_end, max_events, uniform=False)
    return _result(params, table, tuple(plant.events), final, encoder)


def _fill(plant: Plant, steps: list[tuple[float, float]], table: FloatArray, t_end: float,
          max_events: int, uniform: bool) -> PlantState:
    """Run ``plant`` through the schedule to ``t_end``, filling rows 1-4 (θi, θm, θm', θo) of
    ``table`` at the times of row 0; the final state."""
    times = table[0]
    columns = dict(zip(('input', 'motor', 'velocity', 'load'), table[1:], strict=True))
    done = 0
    index = 0
    while True:
        t_input = steps[index][0] if index < len(steps) else math.inf
        boundary = min(t_input, plant.next_event_time)
        upto = int(np.searchsorted(times, boundary, side='left'))
        if upto > done:
            plant.sample_into(
                times[done:upto], columns['motor'][done:upto], columns['velocity'][done:upto],
                columns['load'][done:upto], uniform=uniform)
            columns['input'][done:upto] = plant.input_angle
            done = upto
        if boundary > t_end:
            break
        if t_input <= plant.next_event_time:
            plant.advance(t_input)
            plant.set_input(steps[index][1])
            index += 1
        else:
            plant.advance(plant.next_event_time)
        if len(plant.events) > max_events:
            raise RuntimeError(_too_many_events(plant.time, plant.params, max_events))
    return plant.advance(t_end)


def _result(params: PlantParams, table: FloatArray, events: tuple[Event, ...],
            final: PlantState, encoder: Encoder | None) -> SimulationResult:
    if encoder is not None and not encoder.exact:
        table[2], table[4] = encoder.reader().read(table[2], table[4])
    return SimulationResult(
        params=params, t=table[0], input_angle=table[1], motor_angle=table[2],
        motor_velocity=table[3], load_angle=table[4], events=events, final=final)


def _run_compiled(
        plant: Plant, steps: list[tuple[float, float]], t_end: float, rate: float,
        table: FloatArray, max_events: int,
) -> tuple[tuple[Event, ...], PlantState]:
    """The loop of ``simulate`` by kernel.py, from the plant's initial state, into ``table``
    (rows t, θi, θm, θm', θo); the events (the plant's own first) and the final state."""
    run = kernel.compiled_simulation()
    p = plant.params
    params = np.array([p.velocity_constant, p.motor_time_constant, p.coulomb_friction,
                       p.backlash_half_width, p.dead_band])
    initial = _kernel_state(plant)
    step_times = np.array([t for t, _ in steps], dtype=float)
    step_values = np.array([v for _, v in steps], dtype=float)
    budget = max(1, max_events - len(plant.events))  # (the table holds the kernel's events)
    room = min(_KERNEL_EVENT_ROOM + 4 * len(steps), budget)
    while True:
        state = initial.copy()
        events = np.empty((room, kernel.EVENT_FIELDS))
        counts = np.zeros(2, dtype=np.int64)
        final = np.empty(2)
        status = run(params, state, step_times, step_values, t_end, rate, table, events,
                     counts, final)
        if status == kernel.FULL:
            if room >= budget:
                raise RuntimeError(_too_many_events(
                    float(state[kernel.TIME]), plant.params, max_events))
            room = min(room * 8, budget)
            continue
        if status == kernel.CASCADE:
            raise RuntimeError(f'event cascade at t = {float(state[kernel.TIME])!r}: kernel '
                               f'state {state.tolist()!r}')
        break
    log = list(plant.events)
    for time, code, theta, omega, load, value, direction, side in (
            events[:int(counts[kernel.N_EVENTS])].tolist()):
        log.append(Event(time, kernel.EVENT_KINDS[int(code)], PlantState(
            time, theta, omega, load, value, motor_mode(direction), side_coupling(side))))
    side = float(state[kernel.SIDE])
    theta, omega = float(final[0]), float(final[1])
    load = theta - side * p.backlash_half_width if side else float(state[kernel.LOAD])
    return tuple(log), PlantState(
        t_end, theta, omega, load, float(state[kernel.INPUT]),
        motor_mode(float(state[kernel.DIRECTION])), side_coupling(side))


def _kernel_state(plant: Plant) -> FloatArray:
    """The plant's hybrid state as kernel.py's state vector."""
    piece, load, side = plant.hybrid_state()
    state = np.zeros(kernel.STATE_SIZE)
    state[kernel.TIME], state[kernel.INPUT] = plant.time, plant.input_angle
    state[kernel.LOAD], state[kernel.SIDE] = load, side
    state[kernel.T0], state[kernel.THETA0] = piece.t0, piece.theta0
    state[kernel.OMEGA0], state[kernel.DIRECTION] = piece.omega0, piece.direction
    state[kernel.KIND] = kernel.STUCK_PIECE
    state[kernel.EVENT_TAU], state[kernel.EVENT_CODE] = math.inf, kernel.NO_EVENT
    if isinstance(piece, GapPiece):
        state[kernel.KIND] = kernel.GAP_PIECE
        state[kernel.COEF_A] = piece.time_constant
        state[kernel.COEF_B] = piece.terminal_velocity
        state[kernel.COEF_C] = piece.contact_distance
    elif isinstance(piece, ContactPiece):
        state[kernel.KIND] = kernel.CONTACT_PIECE
        state[kernel.COEF_A] = piece.velocity_constant
        state[kernel.COEF_B] = piece.time_constant
        state[kernel.COEF_C] = piece.equilibrium
    if piece.event_kind:
        state[kernel.EVENT_TAU] = piece.event_tau
        state[kernel.EVENT_CODE] = (
            kernel.VELOCITY_ZERO_CODE if piece.event_kind == VELOCITY_ZERO
            else kernel.CONTACT_CODE)
    return state


def step_response(
        params: PlantParams, step: float, duration: float, rate: float,
        engine: str = 'python', max_events: int = MAX_EVENTS,
        encoder: Encoder | None = None) -> SimulationResult:
    """θi stepped from 0 to ``step`` [rad] at t = 0, motor and load at rest at 0."""
    return simulate(params, [0.0], [step], duration, rate, engine=engine,
                    max_events=max_events, encoder=encoder)
