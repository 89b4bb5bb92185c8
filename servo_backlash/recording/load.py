"""``load_recording``: one MCAP recording as typed arrays on one time axis, in one pass.

The time axis [s] counts from the log time of the file's earliest message; samples sit at their
own ``header.stamp`` when the stamps move (``_sample_axis``), moved by the median lag when they
are on another clock (over ``CLOCK_GAP`` s), and the plant's events by their own stamps, with
them (docs/cli.md#analyze, "Recordings of real servos"). The input schedule is the one the
plant accepted (``_schedule``: its ``input_change`` and ``reset`` events, else the input topic
without the values it rejects), with the samples its trajectories applied
(``core.model.trajectory.applied_inputs``; ``trajectory_time``); each half cycle is judged
with the ``ParameterSet`` it ran under.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
import math
import os
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import Event, EventKind
from servo_backlash.core.model.trajectory import applied_inputs, TRAJECTORY_KIND
from servo_backlash.recording.errors import RecordingError
from servo_backlash.recording.events import (
    events_from_records,
    PlantDescription,
    RecordedEvents,
)
from servo_backlash.recording.mcap_scan import Progress
from servo_backlash.recording.reader import (
    frozen,
    read_series,
    RecordedSeries,
    resolve_topic,
    STATUS,
)

__all__ = ['RecordingOptions', 'Recording', 'ParameterSet', 'load_recording', 'CLOCK_GAP']

FloatArray = NDArray[np.float64]
CLOCK_GAP = 1.0  # [s] a median log - stamp lag beyond this means another clock
_INPUT_KINDS = (EventKind.INPUT_CHANGE, EventKind.RESET)


@dataclass(frozen=True)
class RecordingOptions:
    """Which topics and joints hold the servo, and the window to keep.

    Attributes:
        joint_topic: sensor_msgs/JointState topic (None: ``joint_states``, also found under
            one namespace).
        joint_names: (motor, load) joint names in it; None for a joint not recorded.
        motor_topic, load_topic: std_msgs/Float64 angle topics instead of a JointState.
        input_topic: std_msgs/Float64 input θi topic (None: ``input_angle`` if present).
        events_topic: the plant's DiagnosticStatus events (None: do not read events).
        description_topic: the plant_description (model and time origin of the events).
        start, end: the window [start, end) [s on the time axis]; None: open.
        joint: the joint of a plant with ``joints`` (its events and descriptions; its
            angles are ``joint_names``); None: the single servo.
    """

    joint_topic: str | None = None
    joint_names: tuple[str | None, str | None] = ('motor', 'load')
    motor_topic: str | None = None
    load_topic: str | None = None
    input_topic: str | None = None
    events_topic: str | None = 'events'
    start: float | None = None
    end: float | None = None
    description_topic: str | None = 'plant_description'
    joint: str | None = None


@dataclass(frozen=True)
class ParameterSet:
    """One model the plant ran under, as its plant_description states it.

    Attributes:
        time: [s on the time axis] from when it was in force.
        params: the model.
        parameter_set: the plant's counter of model changes (0 at start-up).
        time_origin_ns: the plant's time origin (a new one after a clock restart).
        parameter_time: [s of core time] the plant's own instant of the change (None when
            the description does not state it; ``time`` is then its log time).
    """

    time: float
    params: PlantParams
    parameter_set: int
    time_origin_ns: int
    parameter_time: float | None

    def as_dict(self) -> dict[str, object]:
        return {'time': self.time, 'parameter_set': self.parameter_set,
                'time_origin_ns': self.time_origin_ns, 'params': self.params.as_dict()}


@dataclass(frozen=True)
class Recording:
    """A recording's samples, accepted inputs and exact events in a window (arrays read-only).

    Attributes:
        path: the file read.
        time: [s] sample instants on the time axis (module docstring), sorted.
        motor_angle: θm [rad], None when not recorded; load_angle: θo [rad], likewise.
        motor_velocity: θm' [rad/s], None when the messages carry no velocity.
        input_time: [s] instants at which θi took a new value, in the window.
        input_value: θi [rad] from then on (only values the plant accepted).
        initial_input: θi [rad] in force at the window's start: the last accepted input
            before it, else the θi the plant stated in its plant_description, else 0 (with a
            warning, and ``input_known`` false).
        events: (offset [s] from the event's core time to the time axis, event) for each
            exact event in the window, in order.
        event_models: for each of ``events``, the index in ``parameter_sets`` of the model
            it ran under (-1: unknown).
        parameter_sets: every model the plant's descriptions state, in order.
        input_known: θi is known from the window's start (else only from ``input_time[0]``
            on).
        first_sample_time: [s] the first sample of the file (NaN: none), whatever the
            window: the recorder's samples begin there.
        trajectory_time: [s] the instants in the window at which a trajectory's sample
            changed θi (also in ``input_time``): the plant states them by its trajectory
            events only, not by an input_change event each.
        stored_model: the model the file states: its 'servo_backlash' metadata, else the
            first plant_description's parameters (repr strings); empty if neither.
        truncated: the file is damaged or unfinished (what was readable is here).
        problems: why it counts as truncated.
        input_source: 'events', 'topic' or 'none': where the input schedule came from.
        rejected_inputs: input topic values left out as the plant rejects them.
        input_limit: [rad] the plant's input_limit if the file states it, else None.
        time_source: 'stamp' or 'log': what the sample instants are.
        clock_offset: [s] added to stamps and event times to bring them to log time.
        events_topic, description_topic, joint_topic, input_topic: the topics used (None:
            absent); joint_topic is 'motor_topic,load_topic' for Float64 sources.
        topics: (topic, message type) of every channel, sorted.
        metadata: the file's Metadata records by name.
        time_origin_ns: the log time [ns since the epoch] of the axis zero.
        events_in_file: exact events with a time origin in the whole file (any window).
        warnings: what the reader had to assume or leave out (one line each): θi unknown
            and taken as 0, duplicate samples dropped.
    """

    path: str
    time: FloatArray
    motor_angle: FloatArray | None
    load_angle: FloatArray | None
    motor_velocity: FloatArray | None
    input_time: FloatArray
    input_value: FloatArray
    initial_input: float
    events: tuple[tuple[float, Event], ...]
    stored_model: Mapping[str, str]
    truncated: bool
    problems: tuple[str, ...]
    input_source: str = 'none'
    rejected_inputs: int = 0
    input_limit: float | None = None
    time_source: str = 'log'
    clock_offset: float = 0.0
    events_topic: str | None = None
    description_topic: str | None = None
    joint_topic: str | None = None
    input_topic: str | None = None
    topics: tuple[tuple[str, str], ...] = ()
    metadata: Mapping[str, Mapping[str, str]] = field(default_factory=dict)
    time_origin_ns: int = 0
    events_in_file: int = 0
    warnings: tuple[str, ...] = ()
    event_models: tuple[int, ...] = ()
    parameter_sets: tuple[ParameterSet, ...] = ()
    input_known: bool = True
    first_sample_time: float = math.nan
    trajectory_time: FloatArray = field(default_factory=lambda: frozen(np.empty(0)))

    @property
    def sample_count(self) -> int:
        return int(self.time.size)

    def final_input(self) -> float:
        """θi [rad] in force at the window's end (NaN when it is not known)."""
        if self.input_value.size:
            return float(self.input_value[-1])
        return self.initial_input if self.input_known else math.nan

    def input_at(self, time: float) -> float:
        """θi [rad] in force at ``time`` [s] in the window (NaN when it is not known)."""
        k = int(np.searchsorted(self.input_time, time, side='right'))
        if k:
            return float(self.input_value[k - 1])
        return self.initial_input if self.input_known else math.nan


def load_recording(path: str | os.PathLike[str], options: RecordingOptions | None = None,
                   progress: Progress | None = None) -> Recording:
    """Read ``path`` once (``progress(done, total)`` in bytes); RecordingError if it is not
    a readable recording of the topics asked for, ValueError for contradictory options."""
    options = options or RecordingOptions()
    if (options.start is not None and options.end is not None
            and not options.start < options.end):
        raise ValueError(f'start ({options.start:g} s) must be before end ({options.end:g} s)')
    series = read_series(
        path, joint_topic=options.joint_topic, joint_names=options.joint_names,
        motor_topic=options.motor_topic, load_topic=options.load_topic,
        input_topic=options.input_topic, progress=progress, statuses=True)
    present = dict(series.topics)
    events_topic = _status_topic(options.events_topic, present)
    description_topic = _status_topic(options.description_topic, present)
    recorded = events_from_records(
        series.status_records.get(events_topic, ()) if events_topic else (),
        series.status_records.get(description_topic, ()) if description_topic else ())
    if options.joint is not None or recorded.joint_names:
        if options.joint not in recorded.joint_names:
            names = ', '.join(recorded.joint_names) or 'none'
            raise RecordingError(
                f'{path}: the plant of this recording has the joints {names}: name one with '
                f'--joint' if options.joint is None else
                f'{path}: no joint {options.joint!r} in this recording (its joints: {names})')
        recorded = recorded.of_joint(options.joint)
    descriptions = sorted(recorded.descriptions, key=lambda item: item[0])
    time, order, time_source, clock_ns = _sample_axis(series)
    order, duplicates = _without_duplicates(series, time, order)
    metadata_model = dict(series.metadata.get('servo_backlash', {}))
    stored = metadata_model or ({k: repr(v) for k, v in descriptions[0][1].params.as_dict(
    ).items()} if descriptions else {})
    limit = _input_limit(metadata_model, [d for _, d in descriptions])
    # Event time + its origin is a plant stamp: onto the axis as the stamps are (+ clock_ns).
    axis_zero_ns = series.time_origin_ns - clock_ns
    timed, origins = _timed_events(recorded, descriptions, axis_zero_ns)
    parameter_sets = _parameter_sets(descriptions, axis_zero_ns, series.time_origin_ns)
    models = _event_models(timed, origins, parameter_sets)
    stated = _initial_input(np.empty(0), descriptions, series.time_origin_ns, -math.inf)
    schedule_time, schedule_value, source, rejected = _schedule(
        series, timed, limit, stated[0] if stated[1] else None)
    schedule_time, schedule_value, moved = _with_trajectories(
        schedule_time, schedule_value, _trajectory_inputs(recorded, axis_zero_ns))
    if moved.size:
        source = 'events'
    low = -math.inf if options.start is None else options.start
    high = math.inf if options.end is None else options.end
    keep = order[(time[order] >= low) & (time[order] < high)]
    used = (schedule_time >= low) & (schedule_time < high)
    before = schedule_value[schedule_time < low]
    floats = options.motor_topic is not None
    motor = floats or options.joint_names[0] is not None
    load = floats or options.joint_names[1] is not None

    def pick(values: FloatArray | None, recorded: bool) -> FloatArray | None:
        return None if values is None or not recorded else frozen(values[keep])

    joint = series.motor_topic if series.motor_topic == series.load_topic else (
        f'{series.motor_topic},{series.load_topic}')
    initial = _initial_input(before, descriptions, series.time_origin_ns, low)
    in_window = [k for k, (offset, e) in enumerate(timed) if low <= e.time + offset < high]
    float_topics = ', '.join(t for t, kind in series.topics if kind == 'std_msgs/msg/Float64')
    warnings = list(() if initial[1] or schedule_time.size or source != 'none' else (
        'the file has neither an input topic nor input events, and the plant stated no '
        'input: θi is taken as 0 rad (name the input with --input-topic'
        + (f'; Float64 topics here: {float_topics})' if float_topics else ')'),))
    if duplicates:
        warnings.append(f'{duplicates} duplicate samples (same stamp, same angles) left out')
    return Recording(
        path=str(Path(path)), time=frozen(time[keep]),
        motor_angle=pick(series.motor_angle, motor), load_angle=pick(series.load_angle, load),
        motor_velocity=pick(series.motor_velocity, motor),
        input_time=frozen(schedule_time[used]), input_value=frozen(schedule_value[used]),
        initial_input=initial[0],
        events=tuple(timed[k] for k in in_window),
        event_models=tuple(models[k] for k in in_window), parameter_sets=parameter_sets,
        input_known=initial[1] or bool(np.any(schedule_time <= low)),
        trajectory_time=frozen(moved[(moved >= low) & (moved < high)]),
        first_sample_time=float(time[order[0]]) if order.size else math.nan,
        stored_model=stored, truncated=series.truncated or recorded.truncated,
        problems=series.problems + (
            ('an events record could not be decoded',) if recorded.truncated else ()),
        input_source=source, rejected_inputs=rejected, input_limit=limit,
        time_source=time_source, clock_offset=clock_ns * 1e-9, events_topic=events_topic,
        description_topic=description_topic, joint_topic=joint,
        input_topic=series.input_topic, topics=series.topics, metadata=series.metadata,
        time_origin_ns=series.time_origin_ns, events_in_file=len(timed),
        warnings=tuple(warnings))


def _initial_input(before: FloatArray, descriptions: list[tuple[int, PlantDescription]],
                   axis_zero_ns: int, start: float) -> tuple[float, bool]:
    """(θi [rad] in force at ``start``, whether it is known): the last accepted input before
    it, else the θi of the last plant_description logged before it (the first one if none
    was), else (0, False)."""
    if before.size:
        return float(before[-1]), True
    stated = [(log_ns, d.input_angle) for log_ns, d in descriptions if d.input_angle is not None]
    if not stated:
        return 0.0, False
    earlier = [angle for log_ns, angle in stated if (log_ns - axis_zero_ns) * 1e-9 <= start]
    return float(earlier[-1] if earlier else stated[0][1]), True


def _without_duplicates(series: RecordedSeries, time: FloatArray, order: NDArray[np.intp]
                        ) -> tuple[NDArray[np.intp], int]:
    """``order`` without the samples that repeat the one before them exactly (same instant,
    same angles: a message recorded twice), and how many were left out."""
    if order.size < 2:
        return order, 0
    same = np.diff(time[order]) == 0.0
    for column in (series.motor_angle, series.load_angle):
        if column is not None:
            values = column[order]
            same &= (values[1:] == values[:-1]) | (np.isnan(values[1:]) & np.isnan(values[:-1]))
    if not same.any():
        return order, 0
    keep = np.concatenate(([True], ~same))
    return order[keep], int(np.count_nonzero(same))


def _status_topic(requested: str | None, present: Mapping[str, str]) -> str | None:
    """The DiagnosticStatus topic ``requested`` names (None if absent or of another type)."""
    if requested is None:
        return None
    topic = resolve_topic(requested, present)  # RecordingError if ambiguous
    return topic if topic is not None and present[topic] == STATUS else None


def _sample_axis(series: RecordedSeries) -> tuple[FloatArray, NDArray[np.intp], str, int]:
    """(instants on the axis, the order that sorts them, 'stamp'/'log', clock lag [ns])."""
    stamps = series.sample_time
    if stamps.size and np.all(np.isfinite(stamps)):
        order = np.argsort(stamps, kind='stable')
        # Stamps are the sample instants unless they hardly move (all equal, e.g. zero, or a
        # clock far coarser than the rate): distinct stamps for at least half of the distinct
        # messages (a message recorded twice counts once).
        columns = [stamps] + [c for c in (series.motor_angle, series.load_angle)
                              if c is not None]
        messages = np.unique(np.column_stack(columns), axis=0).shape[0]
        if stamps.size == 1 or 2 * np.unique(stamps).size >= messages > 1:
            base = series.stamp_origin_ns - series.time_origin_ns
            lag_ns = int(round(float(np.median(series.log_time - stamps)) * 1e9)) - base
            clock_ns = lag_ns if abs(lag_ns) > CLOCK_GAP * 1e9 else 0
            time = stamps + (base + clock_ns) * 1e-9
            return time, order, 'stamp', clock_ns
    log = series.log_time
    return log, np.argsort(log, kind='stable'), 'log', 0


def _input_limit(metadata: Mapping[str, str],
                 descriptions: list[PlantDescription]) -> float | None:
    for description in reversed(descriptions):
        if description.input_limit is not None:
            return description.input_limit
    try:
        return float(metadata['input_limit'])
    except (KeyError, ValueError):
        return None


def _timed_events(recorded: RecordedEvents, descriptions: list[tuple[int, PlantDescription]],
                  axis_zero_ns: int) -> tuple[list[tuple[float, Event]], list[int]]:
    """Each event with its offset, in log order, and its time origin [ns]: the event's own
    (its stamp less its time), else that of the last plant_description logged before it (the
    first one for events logged earlier); an event with neither is left out."""
    logged = [log_ns for log_ns, _ in descriptions]
    origins = recorded.origins or (None,) * len(recorded.events)
    timed, kept = [], []
    order = sorted(range(len(recorded.events)), key=lambda k: recorded.events[k][0])
    for k in order:
        log_ns, event = recorded.events[k]
        origin = origins[k]
        if origin is None:
            if not descriptions:
                continue
            j = max(int(np.searchsorted(logged, log_ns, side='right')) - 1, 0)
            origin = descriptions[j][1].time_origin_ns
        timed.append(((origin - axis_zero_ns) * 1e-9, event))
        kept.append(origin)
    return timed, kept


def _parameter_sets(descriptions: list[tuple[int, PlantDescription]], axis_zero_ns: int,
                    log_zero_ns: int) -> tuple[ParameterSet, ...]:
    """One ``ParameterSet`` per (time origin, parameter_set) of the descriptions (a
    description published again, e.g. for an input_limit change, counts once), ordered by
    the time from which it was in force."""
    seen: dict[tuple[int, int], ParameterSet] = {}
    for log_ns, d in descriptions:
        key = (d.time_origin_ns, d.parameter_set)
        if key in seen:
            continue
        time = ((d.time_origin_ns - axis_zero_ns) * 1e-9 + d.parameter_time
                if d.parameter_time is not None else (log_ns - log_zero_ns) * 1e-9)
        seen[key] = ParameterSet(time, d.params, d.parameter_set, d.time_origin_ns,
                                 d.parameter_time)
    return tuple(sorted(seen.values(), key=lambda item: item.time))


def _event_models(timed: list[tuple[float, Event]], origins: list[int],
                  sets: tuple[ParameterSet, ...]) -> list[int]:
    """For each event, the index in ``sets`` of the model it ran under: of its own time
    origin, the latest set in force at its time (by the plant's parameter_time; for a
    description that does not state it, by the set's time on the axis, its log time); -1 if
    none."""
    models = []
    for (offset, event), origin in zip(timed, origins, strict=True):
        best = -1
        for k, item in enumerate(sets):
            if item.time_origin_ns != origin:
                continue
            in_force = (item.parameter_time <= event.time if item.parameter_time is not None
                        else item.time <= event.time + offset)
            if in_force and (best < 0 or item.parameter_set >= sets[best].parameter_set):
                best = k
        models.append(best)
    return models


def _trajectory_inputs(recorded: RecordedEvents, axis_zero_ns: int
                       ) -> list[tuple[float, float]]:
    """(instant on the axis [s], θi) of every sample the recorded trajectories applied, in
    time order: per time origin (a clock restart drops the trajectory), each trajectory
    sampled until the next one of the joint starts or a reset (which drops it)."""
    groups: dict[int, list[tuple[str, dict[str, str]]]] = {}
    for _, values in sorted(recorded.trajectories, key=lambda item: int(item[1]['active_ns'])):
        origin = int(values['stamp_ns']) - round(float(values['time']) * 1_000_000_000)
        groups.setdefault(origin, []).append((TRAJECTORY_KIND, values))
    resets: dict[int, list[float]] = {}
    for (_, event), own in zip(recorded.events, recorded.origins or (
            (None,) * len(recorded.events)), strict=True):
        if event.kind is EventKind.RESET and own is not None:
            resets.setdefault(own, []).append(event.time)
    out: list[tuple[float, float]] = []
    for origin, items in groups.items():
        offset = (origin - axis_zero_ns) * 1e-9
        cuts = sorted(resets.get(origin, []))
        for low, high in zip([-math.inf, *cuts], [*cuts, math.inf], strict=True):
            inside = [item for item in items if low <= float(item[1]['time']) < high]
            out.extend((t + offset, value) for t, value in applied_inputs(inside, origin)
                       if t < high)
    out.sort(key=lambda item: item[0])
    return out


def _with_trajectories(times: FloatArray, values: FloatArray,
                       samples: list[tuple[float, float]]
                       ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The schedule with the trajectory ``samples`` that change θi (as the plant sets an
    input only when it differs), and those samples' instants."""
    if not samples:
        return times, values, np.empty(0)
    merged = sorted([(float(t), 0, float(v)) for t, v in zip(times, values, strict=True)]
                    + [(t, 1, v) for t, v in samples], key=lambda item: item[0])
    out_t: list[float] = []
    out_v: list[float] = []
    moved: list[float] = []
    for t, from_trajectory, value in merged:
        if from_trajectory and out_v and out_v[-1] == value:
            continue
        out_t.append(t)
        out_v.append(value)
        if from_trajectory:
            moved.append(t)
    return np.array(out_t), np.array(out_v), np.array(moved)


def _schedule(series: RecordedSeries, timed: list[tuple[float, Event]], limit: float | None,
              stated: float | None) -> tuple[FloatArray, FloatArray, str, int]:
    """(instants, values, source, rejected count) of the inputs the plant accepted.

    From the events, every input_change and reset; and when the first event is neither, the
    θi it states from its time on, unless the plant's first description (``stated``) said the
    same (so the input is known even when the event of its change is not in the file)."""
    changes = [(e.time + offset, e.state.input_angle) for offset, e in timed
               if e.kind in _INPUT_KINDS]
    if timed and timed[0][1].kind not in _INPUT_KINDS:
        offset, first = timed[0]
        if stated is None or stated != first.state.input_angle:
            changes.insert(0, (first.time + offset, first.state.input_angle))
    if changes:
        return (np.array([t for t, _ in changes]), np.array([v for _, v in changes]),
                'events', 0)
    values = series.input_value
    accepted = np.isfinite(values)
    if limit is not None:
        accepted &= np.abs(values) <= limit
    order = np.argsort(series.input_time[accepted], kind='stable')
    source = 'topic' if series.input_topic is not None and values.size else 'none'
    return (series.input_time[accepted][order], values[accepted][order], source,
            int(values.size - np.count_nonzero(accepted)))
