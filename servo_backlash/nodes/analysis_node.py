"""``analysis_node`` (node ``servo_analysis``): online half cycles, recorded to MCAP.

Glue only: messages -> ``HalfCycleAnalyzer`` (servo_backlash/core/online.py, the same code the
analyze command runs) -> result messages; raw CDR of the recorded topics -> ``McapRecorder``.

Model: from the plant's latched ``plant_description`` (so plant and analysis cannot silently
disagree), unless ``model_override`` is true (a foreign plant: this node's own parameters).

Outputs:
* ``half_cycle`` (sensor_msgs/JointState, one message per half cycle, stamped at its end):
  ``name`` lists the quantities and ``position`` holds their values — amplitude (φ),
  decrement, predicted_decrement, decrement_error, half_period [s], predicted_half_period [s],
  half_period_error [s], t_start [s], t_end [s], input_angle [rad]. A typed record whose
  fields Foxglove and PlotJuggler plot by name.
* ``decrement`` and ``half_period`` (std_msgs/Float64): the measured values alone.
* ``predictions`` (diagnostic_msgs/DiagnosticStatus, latched, once per parameter set): the
  describing-function and exact limit cycles for the current model (computed by a worker
  thread: they take up to a second, which the executor must not spend).
* ``/diagnostics`` (1 Hz of wall time, also on sim time; stamped with the node's clock): a
  status named ``<fully qualified node name>: half cycles``: half cycles found, source in use,
  plant restarts, recording state.

QoS: a subscription that meets a publisher it cannot match (a best-effort ``joint_states``
under ``joint_states_qos:=sensor_data``, a volatile writer of a latched topic) is made again
with what that publisher offers, so the analysis and the recording get its messages.

Start-up refuses with one line (and leaves no file): an empty or blank ``motor_joint`` or
``load_joint``, or both naming the same joint (refused at run time too),
a ``file_name`` that is not a plain name inside ``output_dir``, a topic in ``record_topics``
that is not a valid ROS name. The node logs one ``ready:`` line (name, ROS_DOMAIN_ID, topics)
and one line while it waits for /clock.

Shutdown (SIGINT/SIGTERM): the half cycles the sample analysis settles only at the end of the
data (``HalfCycleAnalyzer.flush``) are published and written to the recording, then the file
is finished.
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from datetime import datetime
import functools
import inspect
import math
from pathlib import Path
import sys
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import QoSRequestedIncompatibleQoSInfo, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from servo_backlash import __version__
from servo_backlash.core.online import AnalyzedHalfCycle, HalfCycleAnalyzer
from servo_backlash.core.params import PlantParams
from servo_backlash.core.roots import refine_root
from servo_backlash.nodes import messages
from servo_backlash.nodes.clock_watch import ClockWatch, ready_line
from servo_backlash.nodes.parameters import (
    ANALYSIS_PARAMETERS,
    coerce_integer_overrides,
    declare_all,
    doubles_from_integers,
    PLANT_PHYSICS,
    values_of,
)
from servo_backlash.nodes.predictions import predictions_status
from servo_backlash.nodes.runner import run_node, StartupError
from servo_backlash.nodes.throttle import Throttled
from servo_backlash.recording.errors import RecordingError
from servo_backlash.recording.qos import qos_yaml_from_rclpy
from servo_backlash.recording.writer import McapRecorder

__all__ = ['ServoAnalysisNode', 'main', 'run', 'HALF_CYCLE_FIELDS']

_NS = 1_000_000_000
_SPECS = {spec.name: spec for spec in ANALYSIS_PARAMETERS}
RELIABLE = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
HALF_CYCLE_FIELDS = (
    'amplitude', 'decrement', 'predicted_decrement', 'decrement_error', 'half_period',
    'predicted_half_period', 'half_period_error', 't_start', 't_end', 'input_angle')
# Types of the topics this package knows; others are looked up in the ROS graph.
KNOWN_TYPES = {
    'input_angle': 'std_msgs/msg/Float64', 'joint_states': 'sensor_msgs/msg/JointState',
    'events': 'diagnostic_msgs/msg/DiagnosticStatus',
    'plant_description': 'diagnostic_msgs/msg/DiagnosticStatus',
    'half_cycle': 'sensor_msgs/msg/JointState', 'decrement': 'std_msgs/msg/Float64',
    'half_period': 'std_msgs/msg/Float64', 'predictions': 'diagnostic_msgs/msg/DiagnosticStatus',
    'diagnostics': 'diagnostic_msgs/msg/DiagnosticArray', 'clock': 'rosgraph_msgs/msg/Clock',
}
LATCHED_TOPICS = frozenset({'plant_description', 'predictions'})
# The sample analysis takes the noise level when this core's HalfCycleAnalyzer has it.
_TAKES_NOISE_LEVEL = 'noise_level' in inspect.signature(HalfCycleAnalyzer.__init__).parameters


def check_file_name(name: str) -> str | None:
    """Why ``name`` cannot be a recording's file name inside output_dir, or None: a plain
    name (no directory part, not '.' or '..'), so that nothing is written elsewhere."""
    if name in ('.', '..') or '/' in name or '\\' in name or '\0' in name:
        return (f'file_name must be a plain file name inside output_dir (no directory, '
                f'no "..", no "/"), got {name!r}')
    return None


def check_joint_names(motor_joint: str, load_joint: str) -> str | None:
    """Why ``motor_joint`` and ``load_joint`` cannot name the two angles, or None: they must
    be two different joints (each non-blank: see ParamSpec.non_empty)."""
    if motor_joint == load_joint:
        return (f'motor_joint and load_joint must name two different joints, both are '
                f'{motor_joint!r}')
    return None


def _type_name(msg_class: Any) -> str:
    module = msg_class.__module__.split('.')[0]
    return f'{module}/msg/{msg_class.__name__}'


def _message_class(msgtype: str) -> Any:
    package, _, name = msgtype.split('/')
    module = __import__(f'{package}.msg', fromlist=[name])
    return getattr(module, name)


class ServoAnalysisNode(Node):
    """Online half-cycle analysis and MCAP recording (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('servo_analysis', **kwargs)
        self._warn_event = Throttled(self.get_logger(), 5.0)
        self._warn_joints = Throttled(self.get_logger(), 5.0)
        coerce_integer_overrides(self, ANALYSIS_PARAMETERS)
        try:
            declare_all(self, ANALYSIS_PARAMETERS)
        except Exception as error:
            raise StartupError(str(error)) from None
        values = values_of(self, ANALYSIS_PARAMETERS)
        for name, value in values.items():
            reason = _SPECS[name].check(value) if not isinstance(value, list) else None
            if reason:
                raise StartupError(reason)
        reason = check_file_name(str(values['file_name'])) or check_joint_names(
            str(values['motor_joint']), str(values['load_joint']))
        if reason:
            raise StartupError(reason)
        for name in values['record_topics']:
            try:
                self.resolve_topic_name(str(name))
            except Exception as error:  # noqa: BLE001 - rclpy's RCLError: rcl's reason
                detail = str(error).split(', at ')[0].removeprefix('failed to resolve name: ')
                raise StartupError(
                    f'record_topics: {name!r} is not a valid topic name: {detail}') from None
        self._values = values
        self._fqn = self.get_fully_qualified_name()
        self._override: PlantParams | None = None
        if values['model_override']:
            try:
                self._override = PlantParams(
                    *(float(values[spec.name]) for spec in PLANT_PHYSICS))
            except ValueError as error:
                raise StartupError(str(error)) from None
        self._analyzer: HalfCycleAnalyzer | None = (
            self._new_analyzer(self._override) if self._override else None)
        self._origin_ns: int | None = None
        # plant_description as (params, time_origin_ns, parameter_set): the latest one, and
        # the one whose model is in use (None while model_override rules).
        self._plant_model: tuple[PlantParams, int, int] | None = None
        self._model_in_use: tuple[PlantParams, int, int] | None = None
        self._events_seen = False
        self._mode = 'samples' if values['source'] == 'samples' else 'events'
        self._stats = {'half_cycles': 0, 'plant_restarts': 0, 'recorded': 0}
        self._recording_error = ''
        self._recorder = self._open_recorder() if values['record'] else None
        try:
            self._start_serving()
        except BaseException:
            if self._recorder is not None:  # a failed start-up leaves no file behind
                self._recorder.discard()
            raise

    def _start_serving(self) -> None:
        """Publishers, subscriptions, timers and callbacks (after the recorder opened)."""
        # The predictions take 0.1 s to over 1 s of CPU (the core's root finder imports scipy
        # on first use): a worker thread computes and publishes them, in order, so that the
        # executor goes on taking messages (a stall that long overflowed the subscription
        # queues at 1000 messages/s: samples were lost, from the analysis and the recording).
        self._predictor = ThreadPoolExecutor(max_workers=1, thread_name_prefix='predictions')
        self._predictor.submit(refine_root, lambda x: x, -1.0, 1.0)  # that import, now
        self._raw_topics: dict[str, str] = {}
        self._subscriptions_of: dict[str, Any] = {}  # topic -> its raw subscription
        self._incompatible: set[str] = set()  # topics to subscribe to again, compatibly

        self._half_cycle_pub = self.create_publisher(JointState, 'half_cycle', RELIABLE)
        self._decrement_pub = self.create_publisher(Float64, 'decrement', RELIABLE)
        self._half_period_pub = self.create_publisher(Float64, 'half_period', RELIABLE)
        self._predictions_pub = self.create_publisher(DiagnosticStatus, 'predictions', LATCHED)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE)
        # One raw subscription per topic: recorded as received (no decode/re-encode) and
        # decoded only where the analysis needs it (joint_states only in the samples mode).
        self._handlers = {
            self.resolve_topic_name('plant_description'): (DiagnosticStatus, self._on_description),
            self.resolve_topic_name('events'): (DiagnosticStatus, self._on_event),
            self.resolve_topic_name('joint_states'): (JointState, self._on_joint_state),
            self.resolve_topic_name('input_angle'): (Float64, self._on_input),
        }
        self._recorded: set[str] = set()
        for topic, (msg_class, _) in self._handlers.items():
            self._subscribe(topic, _type_name(msg_class))
        if self._override is not None:
            self._publish_predictions(self._override)
            self._record_model(self._override, {'model_source': 'model_override'})
        # Housekeeping on the steady clock: 1 Hz of wall time also on sim time (whose rate is
        # time_scale, or 0 while /clock pauses).
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if self._recorder is not None:
            self._subscribe_recorded()
            self.create_timer(1.0, self._subscribe_recorded, clock=steady)
            self.create_timer(0.25, self._flush, clock=steady)
        self.add_pre_set_parameters_callback(
            lambda parameters: doubles_from_integers(parameters, ANALYSIS_PARAMETERS))
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._events_publisher = False
        self._refresh_source()
        self.create_timer(1.0, self._refresh_source, clock=steady)
        self.create_timer(1.0, self._on_diagnostics, clock=steady)
        self.create_timer(0.1, self._resubscribe_incompatible, clock=steady)
        self.get_logger().info(ready_line(self, [
            *self._handlers, 'half_cycle', 'decrement', 'half_period', 'predictions',
            '/diagnostics']))
        self._clock_watch = ClockWatch(self)
        self.create_timer(1.0, self._clock_watch.check, clock=steady)
        self._clock_watch.check()

    def _new_analyzer(self, params: PlantParams) -> HalfCycleAnalyzer:
        """The analyzer for ``params``, with noise_level (None: estimated from the data) when
        the core takes it."""
        options: dict[str, Any] = {}
        if _TAKES_NOISE_LEVEL:
            options['noise_level'] = float(self._values['noise_level']) or None
        return HalfCycleAnalyzer(params, **options)

    def _validate_parameters(self, parameters: Sequence[Parameter]) -> SetParametersResult:
        """Veto a bad value with the reason; nothing of the call changes (rclpy: once per
        parameter for SetParameters, once per batch for SetParametersAtomically)."""
        merged = dict(self._values)
        for parameter in parameters:
            spec = _SPECS.get(parameter.name)
            if spec is None:
                continue
            reason = spec.check(parameter.value) if not isinstance(
                parameter.value, list) else None
            if reason:
                return SetParametersResult(successful=False, reason=reason)
            merged[parameter.name] = parameter.value
        reason = check_joint_names(str(merged['motor_joint']), str(merged['load_joint']))
        if reason:
            return SetParametersResult(successful=False, reason=reason)
        try:
            PlantParams(*(float(merged[spec.name]) for spec in PLANT_PHYSICS))
        except (TypeError, ValueError) as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters: Sequence[Parameter]) -> None:
        if any(parameter.name == 'use_sim_time' for parameter in parameters):
            self._clock_watch.check(changed=True)
        for parameter in parameters:
            if parameter.name in _SPECS:
                self._values[parameter.name] = parameter.value
        if self._values['model_override']:
            params = PlantParams(*(float(self._values[spec.name]) for spec in PLANT_PHYSICS))
            if params != self._override:
                self._override = params
                if self._analyzer is None:
                    self._analyzer = self._new_analyzer(params)
                else:
                    self._analyzer.set_params(params)
                self._publish_predictions(params)
                self._record_model(params, {'model_source': 'model_override'})
        elif self._override is not None:
            # Back to the plant's model, at once: its latched description came long ago.
            self._override = None
            if self._plant_model is not None:
                self._use_plant_model(*self._plant_model)

    def _refresh_source(self) -> None:
        """In 'auto', events are used while some node publishes them (checked at 1 Hz)."""
        publisher = self.count_publishers(self.resolve_topic_name('events')) > 0
        if publisher and not self._events_publisher and self._analyzer is not None:
            self._analyzer.break_chain()  # samples -> events: never mix the two in a chain
        self._events_publisher = publisher
        if self._values['source'] == 'auto':
            self._mode = 'events' if publisher or self._events_seen else 'samples'

    # --- recording --------------------------------------------------------------------------
    def _open_recorder(self) -> McapRecorder | None:
        """The recorder; None (the node analyses without recording, the error on /diagnostics)
        when the directory cannot be written. An existing file stops the start-up."""
        directory = Path(str(self._values['output_dir'])).expanduser()
        name = str(self._values['file_name']) or datetime.now().strftime(
            'servo_%Y%m%d_%H%M%S.mcap')
        size = int(self._values['max_file_size'])
        duration = float(self._values['max_file_duration'])
        path = directory / name
        try:
            directory.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            self._cannot_record(path, error)
            return None
        try:
            recorder = McapRecorder(
                path, flush_interval=float(self._values['flush_interval']),
                max_bytes=size or None, max_seconds=duration or None, background_flush=True)
        except FileExistsError:
            raise StartupError(
                f'{path} exists; a recording is never overwritten '
                '(choose another file_name)') from None
        except ValueError as error:
            raise StartupError(f'cannot record to {path}: {error}') from None
        except (OSError, RecordingError) as error:
            self._cannot_record(path, error)
            return None
        self.get_logger().info(f'recording to {path}')
        return recorder

    def _cannot_record(self, path: Path, error: Exception) -> None:
        reason = error.strerror if isinstance(error, OSError) and error.strerror else str(error)
        self._recording_error = f'cannot record to {path}: {reason}'
        self.get_logger().error(f'{self._recording_error} (analysis goes on without recording)')

    def _subscribe(self, topic: str, msgtype: str) -> None:
        if topic in self._raw_topics:
            return
        self._raw_topics[topic] = msgtype
        qos = LATCHED if topic.rsplit('/', 1)[-1] in LATCHED_TOPICS else RELIABLE
        self._create_raw_subscription(topic, msgtype, self._compatible(topic, qos))

    def _create_raw_subscription(self, topic: str, msgtype: str, qos: QoSProfile) -> None:
        callbacks = SubscriptionEventCallbacks(
            incompatible_qos=functools.partial(self._on_incompatible, topic))
        self._subscriptions_of[topic] = self.create_subscription(
            _message_class(msgtype), topic, functools.partial(self._on_raw, topic), qos,
            raw=True, event_callbacks=callbacks)

    def _compatible(self, topic: str, qos: QoSProfile) -> QoSProfile:
        """``qos`` relaxed to what the topic's known publishers offer: best effort if one
        of them is best effort (e.g. joint_states_qos:=sensor_data), volatile if one of them
        is volatile. A best-effort reader matches reliable writers too."""
        offered = self.get_publishers_info_by_topic(topic)
        reliability, durability = qos.reliability, qos.durability
        if any(info.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
               for info in offered):
            reliability = ReliabilityPolicy.BEST_EFFORT
        if any(info.qos_profile.durability == DurabilityPolicy.VOLATILE for info in offered):
            durability = DurabilityPolicy.VOLATILE
        if (reliability, durability) == (qos.reliability, qos.durability):
            return qos
        return QoSProfile(depth=qos.depth, reliability=reliability, durability=durability)

    def _on_incompatible(self, topic: str, info: QoSRequestedIncompatibleQoSInfo) -> None:
        """A publisher our reader cannot match (say, best effort): subscribe again (see
        ``_resubscribe_incompatible``; not from inside the subscription's own callback)."""
        del info
        self._incompatible.add(topic)

    def _resubscribe_incompatible(self) -> None:
        """Replace the subscriptions that met an incompatible publisher by compatible ones
        (``_compatible``), logging the change once per topic."""
        while self._incompatible:
            topic = self._incompatible.pop()
            old = self._subscriptions_of.get(topic)
            if old is None:
                continue
            qos = self._compatible(topic, old.qos_profile)
            if (qos.reliability, qos.durability) == (
                    old.qos_profile.reliability, old.qos_profile.durability):
                continue  # the publisher left again, or a mismatch this node cannot relax
            self.destroy_subscription(old)
            self._create_raw_subscription(topic, self._raw_topics[topic], qos)
            self.get_logger().info(
                f'{topic}: subscribed {qos.reliability.name.lower()}, '
                f'{qos.durability.name.lower()} (what its publisher offers)')

    def _subscribe_recorded(self) -> None:
        """Record the topics of record_topics whose type is known (retried at 1 Hz)."""
        graph = dict(self.get_topic_names_and_types())
        for name in self._values['record_topics']:
            topic = self.resolve_topic_name(name)
            if topic in self._recorded or self._recorder is None:
                continue
            types = graph.get(topic) or []
            msgtype = self._raw_topics.get(topic) or (
                types[0] if types else KNOWN_TYPES.get(topic.rsplit('/', 1)[-1]))
            if msgtype is None:
                continue
            qos = LATCHED if topic.rsplit('/', 1)[-1] in LATCHED_TOPICS else RELIABLE
            self._recorded.add(topic)
            try:
                self._recorder.add_channel(topic, msgtype, qos_yaml_from_rclpy(qos))
            except RecordingError as error:
                self._recording_failed(error)
                return
            except (KeyError, ValueError, OSError) as error:  # no definition for that type
                self.get_logger().warning(f'cannot record {topic} ({msgtype}): {error}')
                continue
            self._subscribe(topic, msgtype)

    def _on_raw(self, topic: str, data: bytes) -> None:
        if self._recorder is not None and topic in self._recorded:
            try:
                self._recorder.write(topic, data, self._log_time_ns())
                self._stats['recorded'] += 1
            except RecordingError as error:
                self._recording_failed(error)
        handler = self._handlers.get(topic)
        if handler is None:
            return
        msg_class, callback = handler
        if callback == self._on_joint_state and (
                self._analyzer is None or not self._use_samples()):
            return
        callback(deserialize_message(data, msg_class))

    def _log_time_ns(self) -> int:
        """The receive time recorded: the node's clock, as rosbag2 records it (with
        use_sim_time: sim time, 0 until the first /clock message; a wall-clock stand-in there
        put the first messages decades after the rest and out of order when the file is read)."""
        return max(0, int(self.get_clock().now().nanoseconds))

    def _flush(self) -> None:
        if self._recorder is not None:
            try:
                self._recorder.flush_if_due()
            except RecordingError as error:
                self._recording_failed(error)

    def _recording_failed(self, error: RecordingError) -> None:
        self._recording_error = str(error)
        self.get_logger().error(f'recording stopped: {error} (analysis goes on)')
        recorder, self._recorder = self._recorder, None
        if recorder is not None:
            try:
                recorder.close()
            except Exception:  # noqa: BLE001 - the recorder already reported its failure
                pass

    def finish_recording(self) -> list[Path]:
        """Finish the MCAP file(s) (summary, index); idempotent. Returns the files."""
        if self._recorder is None:
            return []
        try:
            return self._recorder.finish()
        except RecordingError as error:
            self._recording_failed(error)
            return []

    # --- analysis ---------------------------------------------------------------------------
    def _on_description(self, msg: DiagnosticStatus) -> None:
        try:
            params, origin_ns, parameter_set = messages.description_from_status(msg)
        except (KeyError, ValueError) as error:
            self.get_logger().warning(f'ignored a malformed plant_description: {error}')
            return
        if self._origin_ns is not None and origin_ns != self._origin_ns:
            self._stats['plant_restarts'] += 1
            self.get_logger().warning('the plant restarted: the half-cycle chain restarts')
            if self._analyzer is not None:
                self._analyzer.break_chain()
        self._origin_ns = origin_ns
        self._plant_model = (params, origin_ns, parameter_set)
        # A description is new unless it is the one in use (latched ones come again on
        # rematching); a restarted plant counts its parameter sets from 0 again.
        if self._override is not None or self._plant_model == self._model_in_use:
            return
        self._use_plant_model(params, origin_ns, parameter_set)

    def _use_plant_model(self, params: PlantParams, origin_ns: int, parameter_set: int) -> None:
        self._model_in_use = (params, origin_ns, parameter_set)
        if self._analyzer is None:
            self._analyzer = self._new_analyzer(params)
        else:
            self._analyzer.set_params(params)
        self._publish_predictions(params)
        self._record_model(params, {
            'model_source': 'plant_description', 'parameter_set': str(parameter_set),
            'time_origin_ns': str(origin_ns)})

    def _record_model(self, params: PlantParams, extra: dict[str, str]) -> None:
        """The model in use as the recording's 'servo_backlash' metadata (the analyze command
        reads it), whether it came from plant_description or from model_override."""
        if self._recorder is None:
            return
        try:
            self._recorder.add_metadata('servo_backlash', {
                **{k: repr(v) for k, v in params.as_dict().items()},
                'software_version': __version__, **extra})
        except RecordingError as error:
            self._recording_failed(error)

    def _on_event(self, msg: DiagnosticStatus) -> None:
        if self._values['source'] == 'samples':
            return
        self._events_seen = True
        self._mode = 'events'
        if self._analyzer is None:
            return
        try:
            event = messages.event_from_status(msg)
        except (KeyError, ValueError) as error:
            self._warn_event.warning(f'ignored a malformed event: {error}')
            return
        self._publish(self._analyzer.on_event(event))

    def _use_samples(self) -> bool:
        source = self._values['source']
        if source != 'auto':
            return bool(source == 'samples')
        return not self._events_seen and not self._events_publisher

    def _on_joint_state(self, msg: JointState) -> None:
        if self._analyzer is None:
            return
        self._mode = 'samples'
        names = list(msg.name)
        wanted = (str(self._values['motor_joint']), str(self._values['load_joint']))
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
        velocity = float(msg.velocity[motor]) if len(msg.velocity) > motor else None
        self._publish(self._analyzer.on_sample(
            (ns - self._origin_ns) / _NS, float(msg.position[motor]), float(msg.position[load]),
            velocity))

    def _on_input(self, msg: Float64) -> None:
        if self._analyzer is not None and math.isfinite(msg.data) and self._use_samples():
            self._analyzer.set_input(float(msg.data))

    def _publish(self, analyzed: AnalyzedHalfCycle | None, record_now: bool = False) -> None:
        """The half_cycle, decrement and half_period messages of ``analyzed``; with
        ``record_now`` also written to the recording (those of its topics that are recorded)
        directly, for the end of the data, when no message comes back to be recorded."""
        if analyzed is None:
            return
        self._stats['half_cycles'] += 1
        doc = analyzed.as_dict()
        record = JointState()
        end_ns = (self._origin_ns or 0) + round(analyzed.measured.t_end * _NS)
        record.header.stamp = messages.stamp(end_ns)
        record.name = list(HALF_CYCLE_FIELDS)
        record.position = [float(doc[name]) for name in HALF_CYCLE_FIELDS]  # type: ignore[arg-type]
        scalars = (Float64(data=analyzed.measured.decrement),
                   Float64(data=analyzed.measured.half_period))
        self._half_cycle_pub.publish(record)
        self._decrement_pub.publish(scalars[0])
        self._half_period_pub.publish(scalars[1])
        if not record_now or self._recorder is None:
            return
        outputs = (
            (self._half_cycle_pub.topic_name,
             messages.record_cdr(end_ns, HALF_CYCLE_FIELDS, record.position)),
            (self._decrement_pub.topic_name, serialize_message(scalars[0])),
            (self._half_period_pub.topic_name, serialize_message(scalars[1])))
        for topic, data in outputs:
            if topic in self._recorded and self._recorder is not None:
                try:
                    self._recorder.write(topic, data, self._log_time_ns())
                    self._stats['recorded'] += 1
                except RecordingError as error:
                    self._recording_failed(error)

    def finish_analysis(self) -> None:
        """End of the data (shutdown): the half cycles the analyzer settles only now
        (``HalfCycleAnalyzer.flush``: a last reversal or stop the sample detector has not
        confirmed yet), published and recorded before the file is finished."""
        if self._analyzer is None:
            return
        for analyzed in self._analyzer.flush():
            self._publish(analyzed, record_now=True)

    def _publish_predictions(self, params: PlantParams) -> None:
        self._predictor.submit(self._predict, params)

    def _predict(self, params: PlantParams) -> None:
        """Worker thread: compute and publish the predictions for ``params``."""
        try:
            status = predictions_status(params)
        except Exception as error:  # noqa: BLE001 - the analysis goes on without them
            self.get_logger().error(f'no predictions for {params}: {error}')
            return
        self._predictions_pub.publish(status)

    def destroy_node(self) -> None:
        """Let a prediction being computed finish (drop queued ones), then destroy the node."""
        predictor = getattr(self, '_predictor', None)
        if predictor is not None:
            predictor.shutdown(wait=True, cancel_futures=True)
        super().destroy_node()

    def _on_diagnostics(self) -> None:
        level = DiagnosticStatus.OK
        message = f'{self._stats["half_cycles"]} half cycles from {self._mode}'
        if self._recording_error:
            level, message = DiagnosticStatus.ERROR, f'recording failed: {self._recording_error}'
        elif self._analyzer is None:
            level, message = DiagnosticStatus.WARN, 'waiting for plant_description'
        files = self._recorder.files if self._recorder is not None else []
        status = DiagnosticStatus(
            level=level, name=f'{self._fqn}: half cycles', hardware_id='servo_analysis',
            message=message, values=messages.key_values({
                'half_cycles': str(self._stats['half_cycles']), 'source': self._mode,
                'plant_restarts': str(self._stats['plant_restarts']),
                'recording': str(files[-1]) if files else '',
                'messages_recorded': str(self._stats['recorded']),
                'recording_error': self._recording_error}))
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
