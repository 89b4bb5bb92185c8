"""Fixtures of the node tests: the plant node as a child process, and a listener in this process.

``plant_node(*ros_args)`` (fixture ``plant_node``; ``analysis_node`` likewise) starts the node
in a child process (``harness.started``) with the test's ROS_DOMAIN_ID (``ros_env``), stops it
with SIGINT when the ``with`` block ends and checks that it exited 0 without a traceback.

``make_listener(namespace)`` (fixture) returns a ``Listener`` (a ``harness.Observer``), which
records joint_states, events, plant_description, /diagnostics and /clock as they arrive (with
the monotonic receipt time), publishes input_angle (and /clock), and calls the reset and
parameter services. Messages are parsed here and in the harness (events and descriptions),
independently of servo_backlash.nodes.messages (but for its ``stamp_ns``).

Every wait is a wait for a condition, with a timeout; none is a fixed sleep.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import AbstractContextManager, contextmanager
from dataclasses import dataclass
import os
from pathlib import Path
import subprocess
import time
from typing import Any

from analysis_helpers import StartAnalysis, Watcher
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from harness import (
    Description,
    fresh_namespace,
    NodeProcess,
    NS,
    Observer,
    parameter_msgs,
    stamp_ns,
    started,
    values,
)
import pytest
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
from rclpy.parameter import parameter_value_to_python
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

NODE_NAME = 'servo_plant'
READY_TIMEOUT_S = 30.0  # start-up, DDS discovery and the latched description
WAIT_TIMEOUT_S = 20.0  # any other condition
PLANT_DIAGNOSTIC = 'servo_plant: simulation'  # after the node's namespace and a '/'

RELIABLE = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(
    depth=10, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL)


@dataclass(frozen=True)
class Sample:
    """One joint_states message: stamp [ns], receipt [time.monotonic_ns], the three arrays."""

    stamp_ns: int
    received_ns: int
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


StartNode = Callable[..., AbstractContextManager[NodeProcess]]


@pytest.fixture
def plant_node(ros_env: dict[str, str], tmp_path: Path) -> StartNode:
    """``with plant_node('-p', 'x:=1') as process:`` runs the node with those ROS arguments.

    On leaving the block (body without error) it asserts exit status 0 and no traceback."""
    count = 0

    @contextmanager
    def start(*ros_args: str) -> Iterator[NodeProcess]:
        nonlocal count
        count += 1
        with started('plant', ros_args, ros_env, tmp_path / f'node{count}') as process:
            yield process

    return start


def _sample(msg: JointState) -> Sample:
    return Sample(stamp_ns(msg.header.stamp), time.monotonic_ns(), tuple(msg.name),
                  tuple(msg.position), tuple(msg.velocity), tuple(msg.effort))


class Listener(Observer):
    """Records what the plant publishes; publishes input_angle; calls its services.

    Args:
        namespace: the plant's namespace ('' or e.g. '/servo').
        process: the plant process; waits fail at once (with its stderr) if it has exited.
        record_clock: subscribe to /clock too (else this node only publishes it, so that a
            /clock subscription count is the plant's).
        record_events: subscribe to events (a Python subscriber cannot take the ~20 000
            events/s of a 10 kHz command burst: leave them out there).
    """

    def __init__(self, namespace: str = '', process: NodeProcess | None = None,
                 record_clock: bool = False, record_events: bool = True) -> None:
        self.samples: list[Sample] = []
        self.diagnostics: list[dict[str, str]] = []
        self.clock: list[tuple[int, int]] = []  # (/clock [ns], receipt [time.monotonic_ns])
        # (topic, hardware_id, {node name: count}) of each input_subscribers message
        self.input_subscribers: list[tuple[str, str, dict[str, str]]] = []
        self._record_clock, self._record_events = record_clock, record_events
        super().__init__('plant_test_listener', namespace, WAIT_TIMEOUT_S)
        self.process = process
        if process is not None:
            self.watch('plant_node', process)

    def _setup(self) -> None:
        super()._setup()
        node, record = self.node, self.record
        self.joint_sub = record(JointState, 'joint_states', self.samples, RELIABLE, _sample)
        self._streams = [self.joint_sub]  # volatile: what they publish before a match is lost
        self.record_plant(self._record_events)
        record(DiagnosticStatus, 'input_subscribers', self.input_subscribers, LATCHED,
               lambda msg: (msg.name, msg.hardware_id, values(msg)))
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, RELIABLE)
        if self._record_clock:
            record(Clock, '/clock', self.clock, RELIABLE,
                   lambda msg: (stamp_ns(msg.clock), time.monotonic_ns()))
        self.input_pub = node.create_publisher(Float64, 'input_angle', RELIABLE)
        self.clock_pub = node.create_publisher(Clock, '/clock', RELIABLE)
        self._reset = node.create_client(Trigger, 'reset')
        self._set = node.create_client(SetParameters, f'{NODE_NAME}/set_parameters')
        self._set_atomically = node.create_client(
            SetParametersAtomically, f'{NODE_NAME}/set_parameters_atomically')
        self._get = node.create_client(GetParameters, f'{NODE_NAME}/get_parameters')

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == self.name(PLANT_DIAGNOSTIC):
                self._record(self.diagnostics, values(status))

    # --- waiting ----------------------------------------------------------------------------
    def matched(self, samples: bool = True) -> bool:
        """input_angle has matched the plant, and our joint_states (if ``samples``) and events
        (if recorded) readers have matched its writers (volatile: what is published before a
        match is lost). Reader-side counts: the writer's side matches in the same discovery
        exchange, usually within milliseconds but not provably first; tests that need the
        first message move on until it comes (``start_clock``)."""
        return (self.input_pub.get_subscription_count() > 0
                and self.streams_matched(samples))

    def wait_ready(self, samples: bool = True, timeout: float = READY_TIMEOUT_S) -> Description:
        """Wait for the latched description, the topics matched (see ``matched``) and (if
        ``samples``; False where our reliable joint_states cannot match) three samples; the
        latest description."""
        self.wait_for(
            lambda: bool(self.descriptions) and self.matched(samples)
            and (not samples or len(self.samples) >= 3),
            'the plant to be discovered', timeout)
        publishers = self.node.count_publishers(self.name('plant_description'))
        if publishers != 1:  # a foreign plant would mix its messages into ours
            pytest.fail(f'{publishers} plant_description publishers in ROS_DOMAIN_ID '
                        f'{os.environ.get("ROS_DOMAIN_ID")}: the domain is not private')
        return self.descriptions[-1]

    def wait_for_sample_after(self, stamp: int) -> Sample:
        """Wait for a joint_states sample stamped after ``stamp`` [ns]; the first such."""
        self.wait_for(lambda: bool(self.samples) and self.samples[-1].stamp_ns > stamp,
                      f'a sample stamped after {stamp} ns')
        return next(sample for sample in list(self.samples) if sample.stamp_ns > stamp)

    def wait_for_diagnostics(self, predicate: Callable[[dict[str, str]], bool],
                             what: str) -> dict[str, str]:
        self.wait_for(lambda: any(predicate(d) for d in self.diagnostics), what, 15.0)
        return next(d for d in list(self.diagnostics) if predicate(d))

    # --- commands ---------------------------------------------------------------------------
    def publish_input(self, value: float) -> None:
        self.input_pub.publish(Float64(data=value))

    def publish_clock(self, ns: int) -> None:
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(ns, NS)
        self.clock_pub.publish(msg)

    def reset(self) -> Any:
        return self.call(self._reset, Trigger.Request())

    def set_parameters(self, parameters: dict[str, Any]) -> list[SetParametersResult]:
        return self.set_parameters_with(self._set, parameters)

    def set_parameters_atomically(self, parameters: dict[str, Any]) -> SetParametersResult:
        request = SetParametersAtomically.Request(parameters=parameter_msgs(parameters))
        return self.call(self._set_atomically, request).result

    def get_parameters(self, names: Sequence[str]) -> dict[str, Any]:
        response = self.call(self._get, GetParameters.Request(names=list(names)))
        return {name: parameter_value_to_python(value)
                for name, value in zip(names, response.values, strict=True)}


MakeListener = Callable[..., Listener]


@pytest.fixture
def make_listener(ros_domain_id: int) -> Iterator[MakeListener]:
    """``make_listener(namespace='', process=None, record_clock=False, record_events=True)``:
    a Listener, closed at teardown."""
    del ros_domain_id  # requested for its environment (the private ROS_DOMAIN_ID)
    listeners: list[Listener] = []

    def make(namespace: str = '', process: NodeProcess | None = None,
             record_clock: bool = False, record_events: bool = True) -> Listener:
        listener = Listener(namespace, process, record_clock, record_events)
        listeners.append(listener)
        return listener

    yield make
    for listener in listeners:
        listener.close()


RunNode = Callable[..., subprocess.CompletedProcess[str]]


@pytest.fixture
def run_plant_node(ros_env: dict[str, str], tmp_path: Path) -> RunNode:
    """``run_plant_node(*ros_args)``: run the node to its exit (for start-up errors); the
    completed process, its ``stderr`` all it wrote (stdout and stderr)."""
    count = 0

    def run(*ros_args: str) -> subprocess.CompletedProcess[str]:
        nonlocal count
        count += 1
        with started('plant', ros_args, ros_env, tmp_path / f'run{count}', False) as process:
            code = process.wait(60.0)
        return subprocess.CompletedProcess(process.process.args, code, '', process.output())

    return run


# --- fixtures ---------------------------------------------------------------------------------
@pytest.fixture
def analysis_node(ros_env: dict[str, str], tmp_path: Path) -> StartAnalysis:
    """``with analysis_node('-p', 'x:=1') as process:`` runs the node with those ROS arguments
    (stopped by SIGINT at the end of the block). With ``clean=True`` (default) it asserts
    exit status 0 and no traceback afterwards."""
    count = 0

    @contextmanager
    def start(*ros_args: str, clean: bool = True) -> Iterator[NodeProcess]:
        nonlocal count
        count += 1
        with started('analysis', ros_args, ros_env, tmp_path / f'analysis{count}',
                     clean) as process:
            yield process

    return start


@pytest.fixture
def namespace() -> str:
    """A namespace no other test (of this run or of a concurrent one) uses."""
    return fresh_namespace()


@pytest.fixture
def watcher(ros_domain_id: int, namespace: str) -> Iterator[Watcher]:
    del ros_domain_id  # requested for its environment (the private ROS_DOMAIN_ID)
    node = Watcher(namespace)
    yield node
    node.close()
