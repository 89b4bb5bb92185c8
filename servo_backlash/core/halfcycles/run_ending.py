"""How a recorded run ended: at rest, still moving, and the rest each earlier step came to.

From the plant's exact events when they are the source (the first of the final run of events with a
stuck motor at one angle), else ``core.halfcycles.samples.extrema.rest_onset`` on the samples; the
rests of the steps before the last likewise. ``recording.analyze`` calls ``run_ending`` with the
window it read (``RunWindow``: arrays and events, no file).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
import math

import numpy as np
import numpy.typing as npt

from servo_backlash.core.halfcycles.analyzer import AnalyzedHalfCycle
from servo_backlash.core.halfcycles.run_analysis import (
    rest_summary,
    RestSummary,
    RunAnalysis,
    summarize,
)
from servo_backlash.core.halfcycles.samples.extrema import rest_onset
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import Event, MotorMode

__all__ = ['RunWindow', 'run_ending', 'model_at']

FloatArray = npt.NDArray[np.float64]
ModelSets = Sequence[tuple[float, PlantParams]]


@dataclass(frozen=True)
class RunWindow:
    """The window of a run the ending is decided from: the sample times [s] (increasing),
    θm and θo [rad] at them (None: not recorded), the plant's (time offset [s], exact event)
    in order, the times [s] of the input changes and of those that are samples of a
    trajectory, whether θi is known at the start, θi [rad] at the end and θi in force at a
    time [s] (``input_at``; NaN: not known)."""

    time: FloatArray
    motor_angle: FloatArray | None
    load_angle: FloatArray | None
    events: Sequence[tuple[float, Event]]
    input_time: FloatArray
    input_known: bool
    trajectory_time: FloatArray
    final_input: float
    input_at: Callable[[float], float]


def model_at(sets: ModelSets, default: PlantParams, time: float) -> PlantParams:
    """The model of ``sets`` ((time [s], model), in order) in force at ``time``: the first
    one before it, ``default`` without sets."""
    current = sets[0][1] if sets else default
    for since, item in sets:
        if since <= time:
            current = item
    return current


def run_ending(run: RunWindow, params: PlantParams, source: str,
               found: list[AnalyzedHalfCycle], observe: str, noise_level: float | None,
               sets: ModelSets, window_start: float | None = None) -> RunAnalysis:
    """The ending: by the exact events in the window when they are the source, else (no
    event in the window) by the samples; and the rests of the steps before the last (with a
    window that starts after a step, that step's from the window's start)."""
    exact = source == 'events' and bool(run.events)

    def in_force(time: float) -> PlantParams:
        return model_at(sets, params, time)

    steps = _steps(run, window_start)
    earlier = (_exact_step_rests(run, steps, in_force) if exact else
               _sample_step_rests(run, steps, observe, noise_level, in_force))
    last_change = float(run.input_time[-1]) if run.input_time.size else -math.inf
    if exact:
        # The final rest is one of the last step: the events from its input change on.
        tail = [(offset, e) for offset, e in run.events if offset + e.time >= last_change]
        stopped = _exact_rest(tail) if tail else None
        if stopped is not None:
            state = run.events[-1][1].state
            return summarize(params, source, found, stopped, state.motor_angle,
                             state.load_angle, run.final_input, True, earlier,
                             rest_params=in_force(stopped))
    if not run.time.size:
        return summarize(params, source, found, math.nan, math.nan, math.nan, run.final_input,
                         False, earlier, moving=exact)
    angle = run.motor_angle if observe == 'motor' else run.load_angle
    assert angle is not None
    # The exact events say the motor still moves at the end; else the samples decide, from
    # the last half cycle's start or the last input change, whichever is later.
    first = max(int(np.searchsorted(run.time, last_change)), 0)
    if found:
        first = max(first, int(np.searchsorted(run.time, found[-1].measured.t_start)) - 1)
    onset = None
    if not exact and run.time.size - first >= 2:  # (one sample shows no rest)
        rest = rest_onset(run.time[first:], angle[first:], noise_level, params=params)
        onset = None if rest is None else first + int(rest)
    motor = math.nan if run.motor_angle is None else float(run.motor_angle[-1])
    load = math.nan if run.load_angle is None else float(run.load_angle[-1])
    stopped = float(run.time[onset]) if onset is not None else float(run.time[-1])
    return summarize(params, source, found, stopped, motor, load, run.final_input,
                     onset is not None, earlier, rest_params=in_force(stopped),
                     moving=exact)


def _exact_rest(events: Sequence[tuple[float, Event]]) -> float | None:
    """When [s] the motor stopped for good by the exact ``events`` (the first of the final
    run of events with a stuck motor at one angle: a stick, or a reset to rest), None if it
    moves at the end."""
    stopped: float | None = None
    angle = math.nan
    for offset, event in events:
        state = event.state
        if state.motor_mode is not MotorMode.STUCK:
            stopped = None
        elif stopped is None or state.motor_angle != angle:
            stopped, angle = offset + event.time, state.motor_angle
    return stopped


def _steps(run: RunWindow, window_start: float | None = None) -> list[tuple[float, float]]:
    """(start, end) [s] of each step but the last: from an input change to the next (and,
    in a window that starts after a step, from ``window_start`` to the first change in it);
    the pieces between two samples of a trajectory are not steps."""
    times = [float(t) for t in run.input_time]
    if window_start is not None and times and window_start < times[0] and run.input_known:
        times.insert(0, window_start)
    moved = set(run.trajectory_time.tolist())
    return [(start, end) for start, end in zip(times[:-1], times[1:], strict=True)
            if not (start in moved and end in moved)]


def _exact_step_rests(run: RunWindow, steps: list[tuple[float, float]],
                      in_force: Callable[[float], PlantParams]) -> list[RestSummary]:
    """By the exact events, the rest each step but the last came to (its last events show a
    stuck motor at one angle before the next input change)."""
    rests = []
    for start, end in steps:
        inside = [(offset, e) for offset, e in run.events if start <= offset + e.time < end]
        stopped = _exact_rest(inside) if inside else None
        if stopped is None:
            continue
        state = inside[-1][1].state
        rests.append(rest_summary(in_force(stopped), stopped, state.motor_angle,
                                  state.load_angle, state.input_angle))
    return rests


def _sample_step_rests(run: RunWindow, steps: list[tuple[float, float]], observe: str,
                       noise_level: float | None,
                       in_force: Callable[[float], PlantParams]) -> list[RestSummary]:
    """By the samples, the rest each step but the last came to
    (``core.halfcycles.samples.extrema.rest_onset`` on its samples)."""
    angle = run.motor_angle if observe == 'motor' else run.load_angle
    if angle is None:
        return []
    rests = []
    for start, end in steps:
        first, stop = (int(np.searchsorted(run.time, t)) for t in (start, end))
        if stop - first < 3:
            continue
        onset = rest_onset(run.time[first:stop], angle[first:stop], noise_level,
                           params=in_force(start))
        if onset is None:
            continue
        last = stop - 1
        motor = math.nan if run.motor_angle is None else float(run.motor_angle[last])
        load = math.nan if run.load_angle is None else float(run.load_angle[last])
        time = float(run.time[first + int(onset)])
        rests.append(rest_summary(in_force(time), time, motor, load, run.input_at(time)))
    return rests
