"""Recordings of the exact plant for the ``analyze`` tests, written by three different writers.

Every file holds the samples of a ``servo_backlash.core.model.simulate`` run (the reference the
tests compare against is that run's exact event log, never a value read back from ``analyze``):

* ``write_rosbags``: a rosbag2 directory written by rosbags' ``Writer`` (storage mcap), a
  sensor_msgs/JointState topic with our own topic and joint names (the joints in another order
  and a third joint besides them) and a std_msgs/Float64 input topic;
* ``write_float_topics``: an MCAP written by ``mcap_ros2.writer`` (zstd chunks), the motor and
  load angles on two std_msgs/Float64 topics, optional Metadata records;
* ``write_recording``: a file of our ``McapRecorder`` laid out as the analysis node records it
  (namespaced joint_states, events, plant_description, input_angle; CDR from rclpy's
  serializer; events and description from ``servo_backlash.nodes.messages``).

Imported by name: the test modules put this folder on sys.path.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores
from stamp_jitter import jittered

from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.simulate import SimulationResult

T0_NS = 1_700_000_000_000_000_000  # the first message of every file
STEP = 10.0  # θi [rad] stepped at t = 0
_NS = 1_000_000_000

Inputs = Sequence[tuple[float, float]]


def ns(seconds: float) -> int:
    return round(seconds * _NS)


def log_jitter_ns(count: int, seed: int = 7) -> Any:
    """Receive latencies [ns] in 0.05 .. 0.5 ms: log times that are not the sample times."""
    return np.random.default_rng(seed).integers(50_000, 500_000, count)


def write_rosbags(
        directory: Path, result: SimulationResult, *, inputs: Inputs = ((0.0, STEP),),
        joint_topic: str = '/rig/state', input_topic: str = '/rig/command',
        names: tuple[str, str] = ('motor_joint', 'output_joint'), velocity: bool = True,
) -> Path:
    """A rosbags-written rosbag2 MCAP bag; returns its .mcap file.

    JointState.name is [load, 'spare', motor] (not our order); header stamps are the exact
    sample times on the same clock as the log times, which lag them by ``log_jitter_ns``.
    """
    store = get_typestore(Stores.ROS2_JAZZY)
    joint_state = store.types['sensor_msgs/msg/JointState']
    header = store.types['std_msgs/msg/Header']
    stamp = store.types['builtin_interfaces/msg/Time']
    float64 = store.types['std_msgs/msg/Float64']
    motor_name, load_name = names
    jitter = log_jitter_ns(result.t.size)
    with Writer(directory, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        states = writer.add_connection(joint_topic, joint_state.__msgtype__, typestore=store)
        command = writer.add_connection(input_topic, float64.__msgtype__, typestore=store)
        for at, value in inputs:
            writer.write(command, T0_NS + ns(at), store.serialize_cdr(
                float64(data=value), float64.__msgtype__))
        for k in range(result.t.size):
            sample_ns = T0_NS + ns(float(result.t[k]))
            motor, load = float(result.motor_angle[k]), float(result.load_angle[k])
            message = joint_state(
                header=header(stamp=stamp(sec=sample_ns // _NS, nanosec=sample_ns % _NS),
                              frame_id='rig'),
                name=[load_name, 'spare', motor_name],
                position=np.array([load, -3.0, motor]),
                velocity=np.array([0.0, 0.5, float(result.motor_velocity[k])]) if velocity
                else np.empty(0),
                effort=np.empty(0))
            writer.write(states, sample_ns + int(jitter[k]),
                         store.serialize_cdr(message, joint_state.__msgtype__))
    return next(directory.glob('*.mcap'))


def write_float_topics(
        path: Path, result: SimulationResult, *, inputs: Inputs = ((0.0, STEP),),
        motor_topic: str = '/bench/motor_angle', load_topic: str = '/bench/load_angle',
        input_topic: str = '/bench/setpoint',
        metadata: Mapping[str, Mapping[str, str]] | None = None) -> Path:
    """An mcap_ros2-written MCAP: θm and θo on two Float64 topics, logged at the sample times."""
    from mcap_ros2.writer import Writer as Ros2Writer

    with path.open('xb') as stream:
        writer = Ros2Writer(stream)
        schema = writer.register_msgdef('std_msgs/msg/Float64', 'float64 data')
        for at, value in inputs:
            writer.write_message(input_topic, schema, {'data': value}, log_time=T0_NS + ns(at))
        for k in range(result.t.size):
            log_ns = T0_NS + ns(float(result.t[k]))
            writer.write_message(motor_topic, schema, {'data': float(result.motor_angle[k])},
                                 log_time=log_ns, sequence=k)
            writer.write_message(load_topic, schema, {'data': float(result.load_angle[k])},
                                 log_time=log_ns + 1000, sequence=k)
        for name, values in (metadata or {}).items():
            writer.add_metadata(name, dict(values))
        writer.finish()
    return path


def model_metadata(params: PlantParams) -> dict[str, dict[str, str]]:
    """The 'servo_backlash' Metadata record the analysis node writes (values in repr form)."""
    return {'servo_backlash': {
        **{name: repr(value) for name, value in params.as_dict().items()},
        'software_version': '0.1.0', 'parameter_set': '0'}}


def write_recording(
        path: Path, result: SimulationResult, *, namespace: str = '/servo',
        inputs: Inputs = ((0.0, STEP),), lead_s: float = 0.5, latency_ns: int = 300_000,
        metadata: Mapping[str, Mapping[str, str]] | None = None, events: bool = True,
        chunk_size: int = 1 << 20, stamp_clock_ns: int = 0) -> Path:
    """A file of our McapRecorder holding what the analysis node records.

    The plant's time origin (core t = 0) is T0_NS + ``lead_s``: the plant_description is
    logged first, at T0_NS, so the file's log-time axis is the core's time + ``lead_s``.
    Everything else is logged ``latency_ns`` after its stamp; inputs at their own times.
    ``stamp_clock_ns``: the plant's clock (stamps, its time origin) runs that far ahead of the
    log times, as a sim-time plant's does.
    """
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from servo_backlash.nodes import messages

    log_origin_ns = T0_NS + ns(lead_s)
    origin_ns = log_origin_ns + stamp_clock_ns
    records: list[tuple[int, str, bytes]] = [(T0_NS, 'plant_description', bytes(
        serialize_message(messages.description_status(result.params, origin_ns, 0))))]
    for at, value in inputs:
        records.append((log_origin_ns + ns(at), 'input_angle',
                        bytes(serialize_message(Float64(data=value)))))
    if events:
        for event in result.events:
            records.append((log_origin_ns + ns(event.time) + latency_ns, 'events',
                            bytes(serialize_message(messages.event_status(event, origin_ns)))))
    for k in range(result.t.size):
        sample_ns = origin_ns + ns(float(result.t[k]))
        message = JointState()
        message.header.stamp = messages.stamp(sample_ns)
        message.name = ['motor', 'load']
        message.position = [float(result.motor_angle[k]), float(result.load_angle[k])]
        message.velocity = [float(result.motor_velocity[k]), 0.0]
        records.append((sample_ns - stamp_clock_ns + latency_ns, 'joint_states',
                        bytes(serialize_message(message))))
    write_records(path, namespace, records, [name for name in TOPIC_TYPES
                                             if events or name != 'events'],
                  chunk_size=chunk_size, metadata=metadata)
    return path


# The message type of each topic the analysis node records, by its name under the namespace.
TOPIC_TYPES = {'joint_states': 'sensor_msgs/msg/JointState',
               'events': 'diagnostic_msgs/msg/DiagnosticStatus',
               'plant_description': 'diagnostic_msgs/msg/DiagnosticStatus',
               'input_angle': 'std_msgs/msg/Float64'}


def write_records(path: Path, namespace: str, records: list[tuple[int, str, bytes]],
                  topics: Sequence[str], *, chunk_size: int = 1 << 20,
                  metadata: Mapping[str, Mapping[str, str]] | None = None) -> None:
    """``records`` ((log time [ns], topic name under ``namespace``, CDR)) written in log-time
    order (a stable sort: records of one log time keep their order) by our McapRecorder, a
    channel for each of ``topics`` (names of ``TOPIC_TYPES``) and the ``metadata``."""
    from servo_backlash.recording.writer import McapRecorder

    with McapRecorder(path, chunk_size=chunk_size, fsync=False,
                      clock=lambda: 0.0) as recorder:
        for name in topics:
            recorder.add_channel(f'{namespace}/{name}', TOPIC_TYPES[name])
        for name, values in (metadata or {}).items():
            recorder.add_metadata(name, dict(values))
        for log_ns, name, data in sorted(records, key=lambda record: record[0]):
            recorder.write(f'{namespace}/{name}', data, log_ns)


JOINT_STATE_DEF = """std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""


def jittered_times(duration: float, rate: float, jitter: float = 2e-4, seed: int = 5) -> Any:
    """Nominal instants k/rate [s] each moved by a uniform ±``jitter`` s (sorted, >= 0)."""
    moved = jittered(np.random.default_rng(seed), int(duration * rate) + 1, rate, jitter)
    return np.sort(np.clip(moved, 0.0, None))


def write_foreign_layout(
        path: Path, result: SimulationResult, *, stamp_base_ns: int = T0_NS,
        inputs: Inputs = ((0.0, STEP),), seed: int = 3) -> tuple[Any, Any]:
    """A hardware-like MCAP (mcap_ros2 writer): /rig/joint_states holds [j1, spare, j1_motor]
    positions only (velocity and effort empty), stamped ``stamp_base_ns`` + the sample's own
    instant; logged 2..8 ms later (transport delay), in log order, which is not stamp order;
    the input on the Float64 topic /rig/setpoint. Returns (stamps [ns], log times [ns])."""
    from mcap_ros2.writer import Writer as Ros2Writer

    delay = np.random.default_rng(seed).integers(2_000_000, 8_000_001, result.t.size)
    offsets = np.array([ns(float(t)) for t in result.t], dtype=np.int64)
    stamps = stamp_base_ns + offsets
    logs = T0_NS + offsets + delay
    with path.open('xb') as stream:
        writer = Ros2Writer(stream)
        joint = writer.register_msgdef('sensor_msgs/msg/JointState', JOINT_STATE_DEF)
        floats = writer.register_msgdef('std_msgs/msg/Float64', 'float64 data')
        for at, value in inputs:
            writer.write_message('/rig/setpoint', floats, {'data': value},
                                 log_time=T0_NS + ns(at))
        for k in np.argsort(logs, kind='stable'):
            stamp = int(stamps[k])
            writer.write_message('/rig/joint_states', joint, {
                'header': {'stamp': {'sec': stamp // _NS, 'nanosec': stamp % _NS},
                           'frame_id': ''},
                'name': ['j1', 'spare', 'j1_motor'],
                'position': [float(result.load_angle[k]), 7.0, float(result.motor_angle[k])],
                'velocity': [], 'effort': []}, log_time=int(logs[k]))
        writer.finish()
    return stamps, logs
