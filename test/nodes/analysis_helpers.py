"""Helpers of the analysis-node tests: the node in a child process, a watcher node, references.

The nodes run as child processes (``harness.started``, the fixture ``analysis_node``).
``Watcher`` (a ``harness.Observer``) records what the plant and the analysis publish,
publishes input_angle and calls the plant's and the analysis's parameter services; every wait
is a wait for a condition with a timeout. Each test puts its nodes and the watcher in a
namespace of its own (``isolation_args``).

Messages are parsed here (the plant's events and description in the harness) from the
message fields the nodes' docstrings document, independently of servo_backlash.nodes.messages.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import AbstractContextManager, contextmanager
import math
from pathlib import Path
import time
from typing import Any, TYPE_CHECKING

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from harness import NodeProcess, NS, Observer, stamp_ns, values
import pytest
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from servo_backlash.core.halfcycles.analyzer import predict
from servo_backlash.core.halfcycles.halfcycle import half_cycles_from_events
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import Event

if TYPE_CHECKING:
    from conftest import StartNode

__all__ = [
    'Watcher', 'isolation_args', 'stamp_ns', 'values',
    'record_of', 'expected_half_cycles', 'finite_close', 'HALF_CYCLE_FIELDS', 'NS',
    'READY_TIMEOUT_S', 'PLANT_FAST', 'StartAnalysis', 'recording_args', 'running',
]

# The plant owning time: /clock, 10x real time, a 100 Hz grid of samples.
PLANT_FAST = ('-p', 'publish_clock:=true', '-p', 'time_scale:=10.0', '-p', 'publish_rate:=100.0')
READY_TIMEOUT_S = 40.0  # two node start-ups, DDS discovery, the latched messages
WAIT_TIMEOUT_S = 30.0
ANALYSIS_STATUS = 'servo_analysis: half cycles'  # after the node's namespace and a '/'
# The half_cycle record as the analysis node's docstring lists it (name[i] -> position[i]).
HALF_CYCLE_FIELDS = (
    'amplitude', 'decrement', 'predicted_decrement', 'decrement_error', 'half_period',
    'predicted_half_period', 'half_period_error', 't_start', 't_end', 'input_angle')

RELIABLE = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(
    depth=10, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL)  # predictions


def _data(msg: Float64) -> float:
    return float(msg.data)


def record_of(msg: JointState) -> dict[str, float]:
    """A half_cycle message as {quantity: value}; its names must be HALF_CYCLE_FIELDS."""
    assert tuple(msg.name) == HALF_CYCLE_FIELDS, msg.name
    assert len(msg.position) == len(HALF_CYCLE_FIELDS)
    return dict(zip(HALF_CYCLE_FIELDS, (float(v) for v in msg.position), strict=True))


def expected_half_cycles(
        events: Sequence[Event], backlash_half_width: float,
        params_at: Callable[[float], PlantParams]) -> list[dict[str, float]]:
    """The offline core's half cycles of an exact event log, each predicted with the model in
    force at its start (``params_at(t_start)``), as {quantity: value} like ``record_of``."""
    rows = []
    for cycle in half_cycles_from_events(events, backlash_half_width):
        doc = predict(params_at(cycle.t_start), cycle).as_dict()
        rows.append({name: float(doc[name]) for name in HALF_CYCLE_FIELDS})  # type: ignore[arg-type]
    return rows


def isolation_args(namespace: str) -> list[str]:
    """ROS arguments putting a node and its absolute /clock and /diagnostics under
    ``namespace``: test runs of other engineers on this machine may share the ROS_DOMAIN_ID
    (test/conftest.py picks ids per run, not per machine), but not the namespace."""
    return ['-r', f'__ns:={namespace}', '-r', f'/clock:={namespace}/clock',
            '-r', f'/diagnostics:={namespace}/diagnostics']


class Watcher(Observer):
    """Records joint_states, events, plant_description, half_cycle, decrement, half_period,
    predictions and diagnostics under ``namespace`` (see isolation_args); publishes
    input_angle; calls the parameter services."""

    def __init__(self, namespace: str) -> None:
        self.joint_states: list[JointState] = []
        self.received_ns: list[int] = []  # time.monotonic_ns of each joint_states receipt
        self.half_cycles: list[JointState] = []
        self.decrements: list[float] = []
        self.half_periods: list[float] = []
        self.predictions: list[DiagnosticStatus] = []
        self.diagnostics: list[DiagnosticArray] = []
        super().__init__('analysis_test_watcher', namespace, WAIT_TIMEOUT_S)

    def _setup(self) -> None:
        super()._setup()
        node, record = self.node, self.record
        # Volatile streams: what is published on them before they match is lost (their
        # readers' match counts are waited for; see conftest.Listener.matched).
        self._streams = [
            node.create_subscription(JointState, 'joint_states', self._on_joint, RELIABLE),
            record(JointState, 'half_cycle', self.half_cycles, RELIABLE),
            record(Float64, 'decrement', self.decrements, RELIABLE, _data),
            record(Float64, 'half_period', self.half_periods, RELIABLE, _data)]
        self.record_plant()  # events (another volatile stream) and plant_description
        record(DiagnosticStatus, 'predictions', self.predictions, LATCHED)
        record(DiagnosticArray, 'diagnostics', self.diagnostics, RELIABLE)
        self.input_pub = node.create_publisher(Float64, 'input_angle', RELIABLE)
        self._plant_set = node.create_client(SetParameters, 'servo_plant/set_parameters')
        self._analysis_get = node.create_client(GetParameters, 'servo_analysis/get_parameters')
        self._analysis_set = node.create_client(SetParameters, 'servo_analysis/set_parameters')

    def _on_joint(self, msg: JointState) -> None:
        with self._condition:
            self.joint_states.append(msg)
            self.received_ns.append(time.monotonic_ns())
            self._condition.notify_all()

    # --- queries ----------------------------------------------------------------------------
    def analysis_status(self) -> dict[str, str] | None:
        """The values of the latest analysis diagnostics status (None before the first)."""
        found = [s for array in list(self.diagnostics) for s in array.status
                 if s.name == self.name(ANALYSIS_STATUS)]
        return values(found[-1]) if found else None

    def stamps(self) -> list[int]:
        return [stamp_ns(msg.header.stamp) for msg in list(self.joint_states)]

    # --- waiting ----------------------------------------------------------------------------
    def wait_ready(self, source: str) -> None:
        """Wait until the plant and the analysis subscribe to input_angle, the plant's
        description and the analysis's predictions have arrived and the analysis reports
        ``source`` in its diagnostics."""
        def ready() -> bool:
            status = self.analysis_status()
            return (self.input_pub.get_subscription_count() >= 2 and bool(self.descriptions)
                    and self.streams_matched()
                    and bool(self.predictions) and len(self.joint_states) >= 3
                    and status is not None and status['source'] == source)
        self.wait_for(ready, f'plant and analysis to be ready (source {source})',
                      READY_TIMEOUT_S)
        crowd = {topic: self.node.count_publishers(topic)
                 for topic in (self.name('joint_states'), self.name('half_cycle'))}
        if any(count > 1 for count in crowd.values()):
            pytest.fail(f'publishers: {crowd}: another node in this namespace?')

    def step(self, value: float) -> float:
        """Publish θi = ``value``; the time [s] of the plant's input_change event."""
        self.input_pub.publish(Float64(data=value))
        return self.wait_for_event('input_change').time

    def joint_states_publisher(self) -> Publisher:
        """A publisher of joint_states in the namespace: a stand-in plant's samples, for a
        test that runs the analysis without a plant (made on demand: a second joint_states
        publisher would look like another plant to ``wait_ready``)."""
        return self.node.create_publisher(JointState, self.name('joint_states'), RELIABLE)

    # --- services ---------------------------------------------------------------------------
    def set_plant_parameters(self, parameters: Mapping[str, Any]) -> list[SetParametersResult]:
        return self.set_parameters_with(self._plant_set, parameters)

    def set_analysis_parameters(
            self, parameters: Mapping[str, Any]) -> list[SetParametersResult]:
        return self.set_parameters_with(self._analysis_set, parameters)

    def analysis_barrier(self) -> None:
        """Return once the analysis (an EventsExecutor: one FIFO queue) has handled every
        message that reached it before this service request did."""
        self.call(self._analysis_get, GetParameters.Request(names=['source']))


def finite_close(a: float, b: float, tolerance: float) -> bool:
    """|a - b| <= tolerance, or both NaN."""
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= tolerance



StartAnalysis = Callable[..., AbstractContextManager[NodeProcess]]


def recording_args(directory: Path, *extra: str) -> list[str]:
    return ['-p', 'use_sim_time:=true', '-p', f'output_dir:={directory}',
            '-p', 'file_name:=run.mcap', *extra]


@contextmanager
def running(plant_node: StartNode, analysis_node: StartAnalysis, watcher: Watcher,
            plant_args: Sequence[str], analysis_args: Sequence[str], source: str,
            clean: bool = True) -> Iterator[tuple[NodeProcess, NodeProcess]]:
    """Plant and analysis started together in the watcher's namespace, ready (see
    Watcher.wait_ready)."""
    isolation = isolation_args(watcher.namespace)
    with plant_node(*isolation, *PLANT_FAST, *plant_args) as plant, \
            analysis_node(*isolation, *analysis_args, clean=clean) as analysis:
        watcher.watch('plant_node', plant)
        watcher.watch('analysis_node', analysis)
        watcher.wait_ready(source)
        yield plant, analysis
