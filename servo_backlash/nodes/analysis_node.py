"""``analysis_node`` (node ``servo_analysis``): online half cycles, recorded to MCAP.

Glue only: messages -> ``HalfCycleAnalyzer`` (core/halfcycles/analyzer.py, the code the analyze
command runs) -> result messages; raw CDR of the recorded topics -> ``TopicRecorder``
(topic_recorder.py). Topics, parameters, refusals and the model source (the plant's latched
``plant_description`` unless ``model_override``): docs/ros-interface.md#analysis_node. Source:
analysis_source.py; subscriptions: raw_subscriptions.py; ``predictions`` come from a worker
thread (up to a second each, which the executor must not spend). One ``_JointAnalysis`` per
joint; a half cycle over which a trajectory changed the input is counted
(``not_step_responses``), not published. At shutdown the half cycles that only the end of the
data settles (``HalfCycleAnalyzer.flush``) are published and recorded, then the file finished.
"""

from __future__ import annotations

import bisect
from collections import deque
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
import math
from pathlib import Path
import sys
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from servo_backlash import __version__
from servo_backlash.core.halfcycles.analyzer import AnalyzedHalfCycle, HalfCycleAnalyzer
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import Event, EventKind, EXTREMUM_KINDS, RESTART_KINDS
from servo_backlash.core.model.trajectory import points_from_text, samples, TRAJECTORY_KIND
from servo_backlash.core.theory.roots import refine_root
from servo_backlash.nodes import messages
from servo_backlash.nodes.analysis_source import Source, SourceChoice
from servo_backlash.nodes.cdr_encode import JointStateEncoder
from servo_backlash.nodes.clock_watch import ClockWatch, ready_line
from servo_backlash.nodes.interface import (
    EVENTS_HISTORY,
    NS,
    PREDICTIONS_QOS,
    RELIABLE_DEEP,
)
from servo_backlash.nodes.joints import MOTOR_SUFFIX
from servo_backlash.nodes.node_parameters import NodeParameters, physics_from, physics_reason
from servo_backlash.nodes.parameters import ANALYSIS_PARAMETERS
from servo_backlash.nodes.predictions import predictions_status
from servo_backlash.nodes.raw_subscriptions import RawSubscriptions, type_name
from servo_backlash.nodes.runner import run_node
from servo_backlash.nodes.throttle import Throttled
from servo_backlash.nodes.topic_recorder import check_file_name, TopicRecorder
from servo_backlash.recording.events import event_origin_ns

__all__ = ['ServoAnalysisNode', 'main', 'run', 'HALF_CYCLE_FIELDS']

_TRAJECTORIES_KEPT = 100  # per joint: the half cycles judged against them end after them
HALF_CYCLE_FIELDS = (
    'amplitude', 'decrement', 'predicted_decrement', 'decrement_error', 'half_period',
    'predicted_half_period', 'half_period_error', 't_start', 't_end', 'input_angle')


def check_joint_names(motor_joint: str, load_joint: str) -> str | None:
    """Why ``motor_joint`` and ``load_joint`` cannot name the two angles, or None: they must
    be two different joints (each non-blank: see ParamSpec.non_empty)."""
    if motor_joint == load_joint:
        return (f'motor_joint and load_joint must name two different joints, both are '
                f'{motor_joint!r}')
    return None


def _check_values(values: dict[str, Any]) -> str | None:
    """The cross-parameter checks (``NodeParameters``): file name, joint names, model."""
    return (check_file_name(str(values['file_name']))
            or check_joint_names(str(values['motor_joint']), str(values['load_joint']))
            or physics_reason(values))


@dataclass
class _Trajectory:
    """A joint's input under a trajectory (times [s] on the core timeline ``origin_ns``):
    ``changes`` the instants of the samples that change θi, in order, the last at ``end``;
    then ``final`` [rad] held. ``settled``: the chain restarted with ``final`` after ``end``
    (or a later trajectory took over)."""

    origin_ns: int
    changes: list[float]
    end: float
    final: float
    settled: bool = False


class _JointAnalysis:
    """The analysis of one joint (``joint`` None: the single servo): its analyzer and the
    plant's descriptions of it, its early events and its trajectories."""

    def __init__(self, joint: str | None) -> None:
        self.joint = joint
        self.analyzer: HalfCycleAnalyzer | None = None
        # plant_description as (params, time_origin_ns, parameter_set): the latest one, and
        # the one whose model is in use (None while model_override rules).
        self.plant_model: tuple[PlantParams, int, int] | None = None
        self.model_in_use: tuple[PlantParams, int, int] | None = None
        # Every parameter set described, by time origin: (parameter_time [s], parameter_set,
        # model); each event is analysed with the set in force at its time.
        self.models: dict[int, list[tuple[float, int, PlantParams]]] = {}
        # Events that came before any description of the joint (a late join: the plant's
        # history arrives on two topics in no set order), analysed once one is in.
        self.early_events: deque[DiagnosticStatus] = deque(maxlen=EVENTS_HISTORY)
        self.trajectories: deque[_Trajectory] = deque(maxlen=_TRAJECTORIES_KEPT)
        self.commanded: float | None = None  # θi of the last commands message (samples)
        # (time [s], θi) of the last extremum event since the chain restarted
        self.extremum: tuple[float, float] | None = None

    def model_at(self, origin_ns: int | None, time: float) -> PlantParams | None:
        """The model described as in force at ``time`` [s] of the timeline ``origin_ns``
        (None: no description of it states its parameter_time)."""
        current = None
        for since, _, params in self.models.get(origin_ns or -1, ()):
            if since <= time:
                current = params
        return current

    def under_trajectory(self, origin_ns: int | None, t_start: float, t_end: float) -> bool:
        """Whether a trajectory changed the joint's input within (t_start, t_end]."""
        for item in self.trajectories:
            if item.origin_ns == origin_ns:
                at = bisect.bisect_right(item.changes, t_start)
                if at < len(item.changes) and item.changes[at] <= t_end:
                    return True
        return False

    def after_trajectory(self, origin_ns: int | None, time: float) -> float | None:
        """θi left by a trajectory that ended at or before ``time`` and has not been settled
        (the chain then restarts with it), else None."""
        found = None
        for item in self.trajectories:
            if not item.settled and item.origin_ns == origin_ns and time >= item.end:
                item.settled = True
                found = item.final
        return found


class ServoAnalysisNode(Node):
    """Online half-cycle analysis and MCAP recording (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('servo_analysis', **kwargs)
        self._warn_event = Throttled(self.get_logger(), 5.0)
        self._warn_joints = Throttled(self.get_logger(), 5.0)
        self._warn_trajectory = Throttled(self.get_logger(), 5.0)
        self._values = NodeParameters(
            self, ANALYSIS_PARAMETERS, _check_values, self._on_parameters).values
        values = self._values
        self._fqn = self.get_fully_qualified_name()
        self._override = physics_from(values) if values['model_override'] else None
        # The analysis of each joint by name (None: the single servo).
        self._joints: dict[str | None, _JointAnalysis] = {}
        if self._override is not None:
            self._joint(None)
        self._origin_ns: int | None = None
        self._joint_order: tuple[str, ...] = ()  # the plant's joints in order (joint_states)
        self._source = SourceChoice(str(values['source']))
        self._stats = {'half_cycles': 0, 'plant_restarts': 0, 'not_step_responses': 0}
        self._raw = RawSubscriptions(self, self._on_raw)
        self._recording = TopicRecorder(self, values, self._raw)
        try:
            self._start_serving()
        except BaseException:
            self._recording.discard()  # a failed start-up leaves no file behind
            raise

    def _start_serving(self) -> None:
        """Publishers, subscriptions and timers (after the recorder opened)."""
        # The predictions are long root searches (the core's root finder imports scipy on
        # first use): a worker thread computes and publishes them, in order, so that the
        # executor goes on taking messages (a stall that long overflows the subscription
        # queues: samples would be lost, to the analysis and the recording).
        self._predictor = ThreadPoolExecutor(max_workers=1, thread_name_prefix='predictions')
        self._predictor.submit(refine_root, lambda x: x, -1.0, 1.0)  # that import, now
        self._half_cycle_pub = self.create_publisher(JointState, 'half_cycle', RELIABLE_DEEP)
        # By frame_id (the joint): half_cycle serialised for the recording by hand, as the
        # middleware sends it (rclpy's serialize_message appends stray bytes to JointState).
        self._half_cycle_encoders: dict[str, JointStateEncoder] = {}
        self._decrement_pub = self.create_publisher(Float64, 'decrement', RELIABLE_DEEP)
        self._half_period_pub = self.create_publisher(Float64, 'half_period', RELIABLE_DEEP)
        # A history (PREDICTIONS_QOS): a late reader gets every joint's latest.
        self._predictions_pub = self.create_publisher(
            DiagnosticStatus, 'predictions', PREDICTIONS_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE_DEEP)
        # Decoded only where the analysis needs them (joint_states and commands only from
        # samples).
        self._handlers = {
            self.resolve_topic_name('plant_description'): (DiagnosticStatus, self._on_description),
            self.resolve_topic_name('events'): (DiagnosticStatus, self._on_event),
            self.resolve_topic_name('joint_states'): (JointState, self._on_joint_state),
            self.resolve_topic_name('input_angle'): (Float64, self._on_input),
            self.resolve_topic_name('commands'): (Float64MultiArray, self._on_commands),
        }
        self._samples_only = {self._on_joint_state, self._on_commands}
        for topic, (msg_class, _) in self._handlers.items():
            self._raw.subscribe(topic, type_name(msg_class))
        if self._override is not None:
            self._publish_predictions(self._override, None)
            self._record_model(self._override, {'model_source': 'model_override'}, None)
        self._recording.start()
        # Housekeeping on the steady clock: 1 Hz of wall time also on sim time (whose rate is
        # time_scale, or 0 while /clock pauses).
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._refresh_source()
        self.create_timer(1.0, self._refresh_source, clock=steady)
        self.create_timer(1.0, self._on_diagnostics, clock=steady)
        self.get_logger().info(ready_line(self, [
            *self._handlers, 'half_cycle', 'decrement', 'half_period', 'predictions',
            '/diagnostics']))
        self._clock_watch = ClockWatch(self)
        self.create_timer(1.0, self._clock_watch.check, clock=steady)
        self._clock_watch.check()

    def _new_analyzer(self, params: PlantParams) -> HalfCycleAnalyzer:
        """The analyzer for ``params``, with noise_level (None: estimated from the data)."""
        return HalfCycleAnalyzer(params, noise_level=float(self._values['noise_level']) or None)

    def _joint(self, joint: str | None) -> _JointAnalysis:
        """The analysis of ``joint``, made on first use (with the override's analyzer while
        model_override rules)."""
        found = self._joints.get(joint)
        if found is None:
            found = self._joints[joint] = _JointAnalysis(joint)
            if self._override is not None:
                found.analyzer = self._new_analyzer(self._override)
        return found

    def _analyzers(self) -> list[HalfCycleAnalyzer]:
        return [item.analyzer for item in self._joints.values() if item.analyzer is not None]

    def _on_parameters(self, names: set[str]) -> None:
        """After a change (checked by ``NodeParameters``; ``self._values`` has it)."""
        if 'use_sim_time' in names:
            self._clock_watch.check(changed=True)
        self._source.setting = Source(self._values['source'])
        if self._values['model_override']:
            params = physics_from(self._values)
            if params != self._override:
                self._override = params
                if not self._joints:
                    self._joint(None)
                for item in self._joints.values():
                    if item.analyzer is None:
                        item.analyzer = self._new_analyzer(params)
                    else:
                        item.analyzer.set_params(params)
                self._publish_predictions(params, None)
                self._record_model(params, {'model_source': 'model_override'}, None)
        elif self._override is not None:
            # Back to the plant's model, at once: its latched description came long ago.
            self._override = None
            for item in self._joints.values():
                if item.plant_model is not None:
                    self._use_plant_model(item, *item.plant_model)

    def _refresh_source(self) -> None:
        """Whether some node publishes events (checked at 1 Hz: 'auto' takes them then)."""
        publisher = self.count_publishers(self.resolve_topic_name('events')) > 0
        if self._source.publisher(publisher):
            for analyzer in self._analyzers():
                analyzer.break_chain()  # samples -> events: never mix the two in a chain

    def _on_raw(self, topic: str, data: bytes) -> None:
        self._recording.write(topic, data)
        handler = self._handlers.get(topic)
        if handler is None:
            return
        msg_class, callback = handler
        if callback in self._samples_only and (
                not self._analyzers() or self._source.in_use is not Source.SAMPLES):
            return
        callback(deserialize_message(data, msg_class))

    def finish_recording(self) -> list[Path]:
        """Finish the MCAP file(s) (summary, index); idempotent. Returns the files."""
        return self._recording.finish()

    # --- analysis ---------------------------------------------------------------------------
    def _on_description(self, msg: DiagnosticStatus) -> None:
        try:
            description = messages.plant_description(msg)
        except (KeyError, ValueError) as error:
            self.get_logger().warning(f'ignored a malformed plant_description: {error}')
            return
        params, origin_ns = description.params, description.time_origin_ns
        parameter_set = description.parameter_set
        joint = self._joint(description.joint)
        sets = joint.models.setdefault(origin_ns, [])
        since = description.parameter_time
        if since is not None and all(item[1] != parameter_set for item in sets):
            sets.append((since, parameter_set, params))
            sets.sort(key=lambda item: (item[0], item[1]))
        if self._origin_ns is not None and origin_ns != self._origin_ns:
            self._stats['plant_restarts'] += 1
            self.get_logger().warning('the plant restarted: the half-cycle chain restarts')
            for analyzer in self._analyzers():
                analyzer.break_chain()
        self._origin_ns = origin_ns
        joint.plant_model = (params, origin_ns, parameter_set)
        # A description is new unless it is the one in use (latched ones come again on
        # rematching); a restarted plant counts its parameter sets from 0 again.
        if self._override is not None or joint.plant_model == joint.model_in_use:
            return
        self._use_plant_model(joint, params, origin_ns, parameter_set)
        while joint.early_events:
            self._on_event(joint.early_events.popleft())

    def _use_plant_model(self, joint: _JointAnalysis, params: PlantParams, origin_ns: int,
                         parameter_set: int) -> None:
        joint.model_in_use = (params, origin_ns, parameter_set)
        if joint.analyzer is None:
            joint.analyzer = self._new_analyzer(params)
        else:
            joint.analyzer.set_params(params)
        self._publish_predictions(params, joint.joint)
        self._record_model(params, {
            'model_source': 'plant_description', 'parameter_set': str(parameter_set),
            'time_origin_ns': str(origin_ns)}, joint.joint)

    def _record_model(self, params: PlantParams, extra: dict[str, str],
                      joint: str | None) -> None:
        """The model in use as the recording's 'servo_backlash' metadata (the analyze command
        reads it), whether it came from plant_description or from model_override; a joint's
        model as 'servo_backlash.<joint>' (the joints' models are in the descriptions)."""
        name, named = ('servo_backlash', {}) if joint is None else (
            f'servo_backlash.{joint}', {'joint': joint})
        self._recording.add_metadata(name, {
            **{k: repr(v) for k, v in params.as_dict().items()},
            'software_version': __version__, **extra, **named})

    def _on_event(self, msg: DiagnosticStatus) -> None:
        takes = self._source.event()
        values = {item.key: item.value for item in msg.values}
        if msg.name == TRAJECTORY_KIND:  # a plant's record of a trajectory, not a core event
            self._on_trajectory(values)
            return
        if not takes:
            return
        joint = self._joint(values.get('joint'))
        analyzer = joint.analyzer
        if analyzer is None:
            joint.early_events.append(msg)
            return
        try:
            event = messages.event_from_status(msg)
        except (KeyError, ValueError) as error:
            self._warn_event.warning(f'ignored a malformed event: {error}')
            return
        origin_ns = event_origin_ns(event, values)
        if self._override is None:
            model = joint.model_at(origin_ns, event.time)
            if model is not None and model != analyzer.params:
                analyzer.set_params(model)  # an event of the history, or of a change
        final = joint.after_trajectory(origin_ns or self._origin_ns, event.time)
        if final is not None:  # the input is constant again: a new chain from here
            analyzer.on_event(Event(event.time, EventKind.INPUT_CHANGE,
                                    replace(event.state, input_angle=final)))
            joint.extremum = None
        if event.kind in RESTART_KINDS:
            joint.extremum = None
        elif event.kind in EXTREMUM_KINDS:
            # Two extrema with a different θi and no restart between them: a trajectory
            # moved the input (the core pairs no such extrema).
            if joint.extremum is not None and joint.extremum[1] != event.state.input_angle:
                self._not_step_response(joint, joint.extremum[0], event.time)
            joint.extremum = (event.time, event.state.input_angle)
        self._publish(joint, analyzer.on_event(event))

    def _not_step_response(self, joint: _JointAnalysis, t_start: float, t_end: float) -> None:
        """Say that the motion from ``t_start`` to ``t_end`` [s] is no half cycle of a step
        response: a trajectory moved the joint's input within it."""
        self._stats['not_step_responses'] += 1
        self._warn_trajectory.warning(
            f'{joint.joint}: the half cycle {t_start:.3f} -> {t_end:.3f} s is not reported: '
            'a trajectory moved the input within it (not a step response)')

    def _on_trajectory(self, values: dict[str, str]) -> None:
        """A trajectory started for a joint: its input is not constant until the last point
        is applied (on the plant's command grid), and constant again after it."""
        try:
            time = float(values['time'])
            origin_ns = int(values['stamp_ns']) - round(time * NS)
            active_ns = int(values['active_ns']) - origin_ns
            start_ns = int(values['start_ns']) - origin_ns
            period_ns = int(values['period_ns'])
            offsets, points = points_from_text(values['points'])
            held = float(values['input_angle'])
        except (KeyError, ValueError, ZeroDivisionError) as error:
            self._warn_event.warning(f'ignored a malformed trajectory event: {error}')
            return
        joint = self._joint(values.get('joint'))
        active = active_ns / NS
        for item in joint.trajectories:  # replaced from this one's start
            if item.origin_ns == origin_ns and not item.settled:
                item.changes = [at for at in item.changes if at < active]
                item.end, item.settled = min(item.end, active), True
        changes = []
        final = held
        if offsets and period_ns > 0:
            for at, value in samples(start_ns, active_ns, period_ns, offsets, points, held):
                if value != final:
                    changes.append(at / NS)
                final = value
        joint.trajectories.append(_Trajectory(
            origin_ns, changes, changes[-1] if changes else active, final))

    def _on_joint_state(self, msg: JointState) -> None:
        names = list(msg.name)
        joints = [item for item in self._joints.values()
                  if item.joint is not None and item.analyzer is not None]
        if any(item.joint is not None for item in self._joints.values()):
            self._joint_order = tuple(name for name in names if name + MOTOR_SUFFIX in names)
            for item in joints:
                assert item.joint is not None
                self._on_sample(item, msg, names, (item.joint + MOTOR_SUFFIX, item.joint))
            return
        single = self._joints.get(None)
        if single is not None and single.analyzer is not None:
            self._on_sample(single, msg, names, (
                str(self._values['motor_joint']), str(self._values['load_joint'])))

    def _on_sample(self, joint: _JointAnalysis, msg: JointState, names: list[str],
                   wanted: tuple[str, str]) -> None:
        """One joint's sample (``wanted``: the names of its θm and θo) to its analyzer."""
        analyzer = joint.analyzer
        assert analyzer is not None
        missing = [name for name in wanted if name not in names]
        if missing:
            self._warn_joints.warning(
                f'joint_states lacks the joint{"s" if len(missing) > 1 else ""} '
                f'{" and ".join(map(repr, missing))} (it has {", ".join(map(repr, names))})')
            return
        motor, load = names.index(wanted[0]), names.index(wanted[1])
        if len(msg.position) <= max(motor, load):
            self._warn_joints.warning(
                f'joint_states has {len(msg.position)} positions for {len(names)} names')
            return
        ns = messages.stamp_ns(msg.header.stamp)
        if self._origin_ns is None:
            self._origin_ns = ns
        time = (ns - self._origin_ns) / NS
        final = joint.after_trajectory(self._origin_ns, time)
        if final is not None:  # the input is constant again: a new chain from here
            analyzer.set_input(final)
        velocity = float(msg.velocity[motor]) if len(msg.velocity) > motor else None
        self._publish(joint, analyzer.on_sample(
            time, float(msg.position[motor]), float(msg.position[load]), velocity))

    def _on_input(self, msg: Float64) -> None:
        single = self._joints.get(None)
        if (single is not None and single.analyzer is not None and math.isfinite(msg.data)
                and self._source.in_use is Source.SAMPLES):
            single.analyzer.set_input(float(msg.data))

    def _on_commands(self, msg: Float64MultiArray) -> None:
        """The joints' inputs (in the plant's joints order, as joint_states names them); a
        message the plant rejects (a wrong length, a non-finite value) changes nothing."""
        data = [float(value) for value in msg.data]
        if len(data) != len(self._joint_order) or not all(map(math.isfinite, data)):
            return
        for name, value in zip(self._joint_order, data, strict=True):
            joint = self._joints.get(name)
            if joint is not None and joint.analyzer is not None and value != joint.commanded:
                joint.commanded = value
                joint.analyzer.set_input(value)

    def _publish(self, joint: _JointAnalysis, analyzed: AnalyzedHalfCycle | None,
                 record_now: bool = False) -> None:
        """The half_cycle (header.frame_id = the joint's name), decrement and half_period
        messages of ``analyzed``; with ``record_now`` also written to the recording (those of
        its topics that are recorded) directly, for the end of the data, when no message
        comes back to be recorded. A half cycle over which a trajectory moved the joint's
        input is no step response: counted and logged, not published."""
        if analyzed is None:
            return
        measured = analyzed.measured
        if joint.under_trajectory(self._origin_ns, measured.t_start, measured.t_end):
            self._not_step_response(joint, measured.t_start, measured.t_end)
            return
        self._stats['half_cycles'] += 1
        doc = analyzed.as_dict()
        record = JointState()
        end_ns = (self._origin_ns or 0) + round(measured.t_end * NS)
        record.header.stamp = messages.stamp(end_ns)
        record.header.frame_id = joint.joint or ''
        record.name = list(HALF_CYCLE_FIELDS)
        record.position = [float(doc[name]) for name in HALF_CYCLE_FIELDS]  # type: ignore[arg-type]
        scalars = (Float64(data=measured.decrement), Float64(data=measured.half_period))
        self._half_cycle_pub.publish(record)
        self._decrement_pub.publish(scalars[0])
        self._half_period_pub.publish(scalars[1])
        if not record_now or not self._recording.active:
            return
        frame = record.header.frame_id
        encoder = self._half_cycle_encoders.get(frame)
        if encoder is None:
            encoder = self._half_cycle_encoders[frame] = JointStateEncoder(
                HALF_CYCLE_FIELDS, frame, positions_only=True)
        self._recording.write(self._half_cycle_pub.topic_name, encoder.encode(
            *divmod(end_ns, NS), record.position, (), ()))
        self._recording.write(self._decrement_pub.topic_name, serialize_message(scalars[0]))
        self._recording.write(self._half_period_pub.topic_name, serialize_message(scalars[1]))

    def finish_analysis(self) -> None:
        """End of the data (shutdown): the half cycles the analyzers settle only now
        (``HalfCycleAnalyzer.flush``: a last reversal or stop the sample detector has not
        confirmed yet), published and recorded before the file is finished."""
        for joint in self._joints.values():
            if joint.analyzer is not None:
                for analyzed in joint.analyzer.flush():
                    self._publish(joint, analyzed, record_now=True)

    def _publish_predictions(self, params: PlantParams, joint: str | None) -> None:
        self._predictor.submit(self._predict, params, joint)

    def _predict(self, params: PlantParams, joint: str | None) -> None:
        """Worker thread: compute and publish the predictions for ``params`` (of ``joint``:
        its name in the message and a ``joint`` value)."""
        try:
            status = predictions_status(params)
        except Exception as error:  # noqa: BLE001 - the analysis goes on without them
            self.get_logger().error(f'no predictions for {params}: {error}')
            return
        if joint is not None:
            status.message = f'{joint}: {status.message}'
            status.values.extend(messages.key_values({'joint': joint}))
        self._predictions_pub.publish(status)

    def destroy_node(self) -> None:
        """Let a prediction being computed finish (drop queued ones), then destroy the node."""
        predictor = getattr(self, '_predictor', None)
        if predictor is not None:
            predictor.shutdown(wait=True, cancel_futures=True)
        super().destroy_node()

    def _on_diagnostics(self) -> None:
        recording = self._recording
        source = self._source.in_use.value
        level = DiagnosticStatus.OK
        message = f'{self._stats["half_cycles"]} half cycles from {source}'
        if recording.error:
            level, message = DiagnosticStatus.ERROR, f'recording failed: {recording.error}'
        elif not self._analyzers():
            level, message = DiagnosticStatus.WARN, 'waiting for plant_description'
        files = recording.files
        status = DiagnosticStatus(
            level=level, name=f'{self._fqn}: half cycles', hardware_id='servo_analysis',
            message=message, values=messages.key_values({
                'half_cycles': str(self._stats['half_cycles']), 'source': source,
                'plant_restarts': str(self._stats['plant_restarts']),
                'not_step_responses': str(self._stats['not_step_responses']),
                'joints': ', '.join(name for name in self._joints if name is not None),
                'recording': str(files[-1]) if files else '',
                'messages_recorded': str(recording.count),
                'recording_error': recording.error}))
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(array)


def _finish(node: ServoAnalysisNode) -> None:
    node.finish_analysis()
    for path in node.finish_recording():
        print(f'analysis_node: recorded {path}', file=sys.stderr)


def run(args: Sequence[str] | None = None) -> int:
    """Run the node until SIGINT/SIGTERM, then finish the recording; returns the exit status
    (see servo_backlash/nodes/runner.py for the signal handling)."""
    return run_node('analysis_node', ServoAnalysisNode, args, _finish)


def main() -> None:
    sys.exit(run())
