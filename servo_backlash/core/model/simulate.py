"""Offline simulation: a piecewise-constant input schedule in, sampled arrays and events out."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math
from typing import Any

import numpy as np
import numpy.typing as npt

from servo_backlash.core.model import kernel
from servo_backlash.core.model.params import check_finite, PlantParams
from servo_backlash.core.model.plant import (
    Event,
    event_from_row,
    EXTREMUM_KINDS,
    motor_mode,
    Plant,
    PlantState,
    side_coupling,
)
from servo_backlash.core.model.sensor import Encoder

__all__ = [
    'SimulationResult', 'simulate', 'simulate_at', 'step_response', 'ENGINES', 'MAX_EVENTS',
]

FloatArray = npt.NDArray[np.float64]

ENGINES = ('python', 'compiled')
_KERNEL_EVENT_ROOM = 256


@dataclass(frozen=True)
class SimulationResult:
    """Samples of one simulation and its exact event log: the sample times ``t`` [s]; at each,
    θi [rad] (a change at a sample time shows at that sample), θm [rad], θm' [rad/s] and θo
    [rad], the rows of one (5, n) array (one allocation per run); ``events``, every event in
    order with exact times; ``final``, the state at the end of the run."""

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
        engine: 'python' (``kernel.py`` as plain Python, numpy per piece) or 'compiled' (the
            same compiled by numba, ``kernel.py``: several times faster on long runs; samples
            equal to rounding, events to the last bit up to the libm; needs numba).
        max_events: the run's event budget (see MAX_EVENTS).
        encoder: the position sensor (``core.model.sensor``): motor_angle and load_angle are
            then its readings (noise, quantisation); velocities and the event log stay exact.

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
    if engine == 'compiled':  # the kernel sets the sample times too
        events, final = _run_compiled(plant, steps, t_end, rate, table, max_events)
    else:
        times = table[0]
        times[:] = np.arange(count, dtype=float)
        times /= rate
        times += t0
        events, final = _run(plant, steps, t_end, table, max_events, uniform=True)
    return _result(params, table, events, final, encoder)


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
    events, final = _run(plant, steps, t_end, table, max_events, uniform=False)
    return _result(params, table, events, final, encoder)


def _run(plant: Plant, steps: list[tuple[float, float]], t_end: float, table: FloatArray,
         max_events: int, uniform: bool) -> tuple[tuple[Event, ...], PlantState]:
    """``kernel.run_schedule`` as plain Python from the plant's state through the schedule to
    ``t_end``, filling rows 1-4 (θi, θm, θm', θo) of ``table`` at the times of row 0; the
    events (the plant's own first) and the final state."""
    state = plant.machine_state()
    rows: list[tuple[float, ...]] = []
    counts: list[float] = [0, 0, max(1, max_events - len(plant.events))]
    final = [0.0, 0.0]
    status = kernel.run_schedule(
        kernel.param_vector(plant.params), state, [t for t, _ in steps],
        [v for _, v in steps], t_end, uniform, 0.0, table, rows, counts, final)
    return _finish(plant, status, state, rows, final, t_end, max_events)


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
    """``_run`` by the compiled ``kernel.run_schedule`` on the grid of ``rate`` [Hz], which it
    writes into row 0; its event table grows by re-running from the start when it fills up, up
    to the event budget."""
    run = kernel.compiled_simulation()
    params = np.array(kernel.param_vector(plant.params))
    initial = np.array(plant.machine_state())
    step_times = np.array([t for t, _ in steps], dtype=float)
    step_values = np.array([v for _, v in steps], dtype=float)
    budget = max(1, max_events - len(plant.events))
    room = min(_KERNEL_EVENT_ROOM + 4 * len(steps), budget)
    while True:
        state = initial.copy()
        events = np.empty((room, kernel.EVENT_FIELDS))
        counts = np.array([0, 0, room], dtype=np.int64)
        final = np.empty(2)
        status = run(params, state, step_times, step_values, t_end, True, rate, table,
                     events, counts, final)
        if status != kernel.FULL or room >= budget:
            break
        room = min(room * 8, budget)
    rows = events[:int(counts[kernel.N_EVENTS])].tolist()
    return _finish(plant, status, state.tolist(), rows, final.tolist(), t_end, max_events)


def _finish(plant: Plant, status: int, state: list[float], rows: list[Any], final: list[float],
            t_end: float, max_events: int) -> tuple[tuple[Event, ...], PlantState]:
    """The events and final state of a run of ``kernel.run_schedule`` (RuntimeError if it
    stopped: over the event budget, or a cascade)."""
    if status == kernel.FULL:
        rate = math.sqrt(plant.params.velocity_constant / plant.params.motor_time_constant)
        raise RuntimeError(
            f'more than {max_events} events by t = {state[kernel.TIME]:.6g} s (contact '
            f'oscillates at up to sqrt(K/T_m) = {rate:.3g} rad/s): shorten the duration or '
            'raise max_events')
    if status == kernel.CASCADE:
        raise RuntimeError(f'event cascade at t = {state[kernel.TIME]!r}: kernel state '
                           f'{state!r}')
    side = state[kernel.SIDE]
    theta, omega = final
    load = theta - side * plant.params.backlash_half_width if side else state[kernel.LOAD]
    return tuple(plant.events) + tuple(event_from_row(row) for row in rows), PlantState(
        t_end, theta, omega, load, state[kernel.INPUT], motor_mode(state[kernel.DIRECTION]),
        side_coupling(side))


def step_response(
        params: PlantParams, step: float, duration: float, rate: float,
        engine: str = 'python', max_events: int = MAX_EVENTS,
        encoder: Encoder | None = None) -> SimulationResult:
    """θi stepped from 0 to ``step`` [rad] at t = 0, motor and load at rest at 0."""
    return simulate(params, [0.0], [step], duration, rate, engine=engine,
                    max_events=max_events, encoder=encoder)
