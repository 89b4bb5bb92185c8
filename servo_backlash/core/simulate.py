"""Offline simulation: a piecewise-constant input schedule in, sampled arrays and events out."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math

import numpy as np
import numpy.typing as npt

from servo_backlash.core.params import check_finite, PlantParams
from servo_backlash.core.plant import Event, EXTREMUM_KINDS, Plant, PlantState

__all__ = ['SimulationResult', 'simulate', 'step_response']

FloatArray = npt.NDArray[np.float64]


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


def simulate(
        params: PlantParams,
        input_times: Sequence[float],
        input_values: Sequence[float],
        duration: float,
        rate: float,
        initial: PlantState | None = None,
) -> SimulationResult:
    """Simulate eqs. (1)-(4) exactly and sample the result.

    Args:
        params: the model constants.
        input_times, input_values: θi takes input_values[i] [rad] from input_times[i] [s] on
            (before the first one it is the initial state's input_angle).
        duration: length of the run [s] after the initial time.
        rate: samples per second [Hz]; samples at t0 + k/rate, k = 0 .. floor(duration*rate).
        initial: the initial state (default at rest at 0, t0 = 0).
    """
    duration = check_finite('duration', duration)
    rate = check_finite('rate', rate)
    if duration < 0.0:
        raise ValueError(f'duration must be >= 0, got {duration!r}')
    if rate <= 0.0:
        raise ValueError(f'rate must be > 0, got {rate!r}')
    plant = Plant(params, initial)
    t0 = plant.time
    t_end = t0 + duration
    steps = _schedule(input_times, input_values, t0)
    count = int(math.floor(duration * rate * (1.0 + 1e-12))) + 1
    while count > 1 and t0 + (count - 1) / rate > t_end:
        count -= 1
    times = np.arange(count, dtype=float)
    times /= rate
    times += t0
    columns = {name: np.empty(count) for name in ('input', 'motor', 'velocity', 'load')}
    done = 0
    index = 0
    while True:
        t_input = steps[index][0] if index < len(steps) else math.inf
        boundary = min(t_input, plant.next_event_time)
        upto = int(np.searchsorted(times, boundary, side='left'))
        if upto > done:
            plant.sample_into(
                times[done:upto], columns['motor'][done:upto], columns['velocity'][done:upto],
                columns['load'][done:upto], uniform=True)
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
    final = plant.advance(t_end)
    return SimulationResult(
        params=params, t=times, input_angle=columns['input'], motor_angle=columns['motor'],
        motor_velocity=columns['velocity'], load_angle=columns['load'],
        events=tuple(plant.events), final=final)


def step_response(
        params: PlantParams, step: float, duration: float, rate: float) -> SimulationResult:
    """θi stepped from 0 to ``step`` [rad] at t = 0, motor and load at rest at 0."""
    return simulate(params, [0.0], [step], duration, rate)
