"""``simulate_at``'s angles by the compiled kernel, without the event log.

A fit simulates the same record hundreds of times and reads only θm and θo at the samples. On
a record commanded by a trajectory (a new input value at every 1 ms sample) the plain-Python
run loop spends its time on the tens of thousands of input changes (each a ``restart``) and
``simulate_at`` as much again making ``Event`` objects of them. Here ``kernel.run_schedule``
runs compiled (``kernel.compiled_simulation``) at the given sample times, its event rows
written into a table that is thrown away: the events are the plain-Python build's to the last
bit up to the libm, the samples each piece's scalar closed form where the Python build uses
numpy, equal to rounding (test_compiled_at.py holds them to 1e-12 of simulate_at on
trajectory inputs).
"""

from __future__ import annotations

from collections.abc import Sequence
import functools

import numpy as np
import numpy.typing as npt

from servo_backlash.core.model import kernel
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import Plant, PlantState
from servo_backlash.core.model.simulate import MAX_EVENTS

__all__ = ['angles_at', 'available']

FloatArray = npt.NDArray[np.float64]

# Event rows per input change the first table has room for (a change can bring a breakaway,
# a separation, a contact and a velocity zero); on a full table the run starts again with
# eight times the room, up to the event budget.
_ROOM_PER_INPUT = 4
_ROOM = 256


@functools.cache
def available() -> bool:
    """Whether the compiled kernel runs here (numba imports and the kernel compiles or loads
    from its cache: the first call in a process pays for that)."""
    if not kernel.available():
        return False
    try:
        kernel.compiled_simulation()
    except RuntimeError:  # numba installed but broken
        return False
    return True


def angles_at(params: PlantParams, input_times: Sequence[float] | FloatArray,
              input_values: Sequence[float] | FloatArray, times: npt.ArrayLike,
              initial: PlantState | None = None,
              max_events: int = MAX_EVENTS) -> tuple[FloatArray, FloatArray]:
    """θm, θo [rad] of ``simulate_at(params, input_times, input_values, times, initial,
    max_events)`` by the compiled kernel (the first call in a process compiles it or loads it
    from its disk cache, ``kernel.compiled_simulation``).

    Raises:
        ValueError: a bad argument, as ``simulate_at``.
        RuntimeError: no working numba; more than ``max_events`` events; an event cascade.
    """
    if not isinstance(max_events, int) or max_events < 1:
        raise ValueError(f'max_events must be an integer >= 1, got {max_events!r}')
    grid = np.array(times, dtype=float).ravel()
    step_times = np.array(input_times, dtype=float).ravel()
    step_values = np.array(input_values, dtype=float).ravel()
    if step_times.size != step_values.size:
        raise ValueError(f'input schedule: {step_times.size} times but {step_values.size} '
                         'values')
    for name, array in (('sample times', grid), ('input times', step_times),
                        ('input values', step_values)):
        if not np.all(np.isfinite(array)):
            raise ValueError(f'{name} must be finite')
    for name, array in (('sample times', grid), ('input times', step_times)):
        if array.size > 1 and np.any(np.diff(array) < 0.0):
            raise ValueError(f'{name} must not decrease')
    plant = Plant(params, initial)
    t0 = plant.time
    for name, array in (('sample time', grid), ('input time', step_times)):
        if array.size and array[0] < t0:
            raise ValueError(f'{name} {array[0]!r} is before the start {t0!r}')
    run = kernel.compiled_simulation()
    p = np.array(kernel.param_vector(params))
    start = np.array(plant.machine_state())
    t_end = float(grid[-1]) if grid.size else t0
    budget = max(1, max_events - len(plant.events))
    room = min(_ROOM + _ROOM_PER_INPUT * step_times.size, budget)
    table = np.empty((5, grid.size))
    while True:
        table[0] = grid
        state = start.copy()
        counts = np.array([0, 0, room], dtype=np.int64)
        status = run(p, state, step_times, step_values, t_end, False, 0.0, table,
                     np.empty((room, kernel.EVENT_FIELDS)), counts, np.empty(2))
        if status != kernel.FULL or room >= budget:
            break
        room = min(room * 8, budget)
    if status == kernel.FULL:
        raise RuntimeError(f'more than {max_events} events by t = {state[kernel.TIME]:.6g} s')
    if status == kernel.CASCADE:
        raise RuntimeError(f'event cascade at t = {state[kernel.TIME]!r}')
    return table[2], table[4]
