"""The node tests' harness: child nodes (the package's ``NodeProcess``), their environment,
the one base of the tests' observer nodes and their service calls.

``node_env`` puts this source tree on the children's PYTHONPATH (a test concern: the package's
``processes.ros_environment`` does not) and their ROS logs under the test's folder.
``started(node, ros_args, env, log_dir)`` runs a node for a ``with`` block and, with ``clean``,
asserts afterwards that it exited 0 without a traceback. ``Observer`` is the package's
``ClientNode`` (a node in a private ``rclpy.Context``) spun by a background thread: it records
what it subscribes under one lock, waits for a condition with a timeout (failing at once when
a watched node process has exited), has a barrier and calls services with a timeout;
``record_plant`` subscribes the plant's events and plant_description, parsed here into
``EventRecord`` and ``Description`` independently of servo_backlash.nodes.messages
(conftest.Listener, analysis_helpers.Watcher and the CLI tests' listeners add their topics).
Stamps are converted by the package's ``messages.stamp_ns``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
import contextlib
from contextlib import contextmanager
from dataclasses import dataclass
import itertools
import os
from pathlib import Path
import sys
import threading
import time
from typing import Any, TypeVar

from diagnostic_msgs.msg import DiagnosticStatus
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import SetParameters
from rclpy.client import Client
from rclpy.context import Context
from rclpy.executors import Executor
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rclpy.task import Future
from std_msgs.msg import String

from servo_backlash.launching.processes import NodeProcess
from servo_backlash.nodes.client import ClientNode, topic_in
from servo_backlash.nodes.interface import DESCRIPTION_QOS, EVENTS_HISTORY
from servo_backlash.nodes.messages import stamp_ns

__all__ = ['all_matched', 'call_service', 'Description', 'EventRecord', 'EVENTS_LIVE',
           'fresh_namespace', 'NS', 'NodeProcess', 'node_env', 'own_clock', 'Observer',
           'parameter_msgs', 'REPO', 'stamp_ns', 'started', 'values']

REPO = Path(__file__).resolve().parents[2]
NS = 1_000_000_000
_namespaces = itertools.count(1)
T = TypeVar('T')
# The observers' reader of events: reliable and volatile (the live events only; what the
# plant published before the match is not replayed), as deep as the plant's history.
EVENTS_LIVE = QoSProfile(depth=EVENTS_HISTORY, reliability=ReliabilityPolicy.RELIABLE)


def values(status: DiagnosticStatus) -> dict[str, str]:
    """The key/value pairs of a DiagnosticStatus."""
    return {item.key: item.value for item in status.values}


@dataclass(frozen=True)
class EventRecord:
    """One events message: kind (status name) and its key/value pairs."""

    kind: str
    values: dict[str, str]

    @property
    def time(self) -> float:
        return float(self.values['time'])

    def number(self, key: str) -> float:
        return float(self.values[key])


@dataclass(frozen=True)
class Description:
    """One plant_description message: the key/value pairs and the readable message."""

    values: dict[str, str]
    message: str

    @property
    def time_origin_ns(self) -> int:
        return int(self.values['time_origin_ns'])

    @property
    def parameter_set(self) -> int:
        return int(self.values['parameter_set'])

    def number(self, key: str) -> float:
        return float(self.values[key])


def fresh_namespace() -> str:
    """A ROS namespace no other test (of this run or of a concurrent one) uses."""
    return f'/analysis_test_{os.getpid()}_{next(_namespaces)}'


def own_clock(namespace: str) -> list[str]:
    """A node's ROS arguments: in ``namespace``, its /clock remapped there (no other test's
    clock reaches it)."""
    return ['-r', f'__ns:={namespace}', '-r', f'/clock:={namespace}/clock']


def node_env(ros_env: Mapping[str, str], log_dir: Path) -> dict[str, str]:
    """``ros_env`` plus the repo root on PYTHONPATH and ROS logs under ``log_dir``."""
    env = dict(ros_env)
    env['PYTHONPATH'] = os.pathsep.join(
        [str(REPO), *filter(None, [env.get('PYTHONPATH', '')])])
    env['ROS_LOG_DIR'] = str(log_dir / 'ros_log')
    env['PYTHONUNBUFFERED'] = '1'
    return env


@contextmanager
def started(node: str, ros_args: Sequence[str], ros_env: Mapping[str, str], log_dir: Path,
            clean: bool = True) -> Iterator[NodeProcess]:
    """``node`` ('plant' or 'analysis') running with ``ros_args`` in the environment
    ``node_env(ros_env, log_dir)``, its output in ``log_dir/<node>_node.log`` and the repo as
    its working folder; stopped by SIGINT when the block ends. With ``clean`` (and a body
    without error) it asserts exit status 0 and no traceback."""
    log_dir.mkdir(parents=True, exist_ok=True)
    process = NodeProcess(node, ros_args, node_env(ros_env, log_dir),
                          log_dir / f'{node}_node.log', cwd=REPO)
    try:
        yield process
    finally:
        process.stop()
    if clean:
        assert process.returncode == 0, f'{node}_node exited {process.returncode}:\n' + (
            process.output())
        assert 'Traceback' not in process.output(), process.output()


def parameter_msgs(parameters: Mapping[str, Any]) -> list[ParameterMsg]:
    return [Parameter(name, value=value).to_parameter_msg()
            for name, value in parameters.items()]


def call_service(client: Client, request: Any, timeout: float) -> Any:
    """Call a service (its node spun by another thread); the response, or the test fails."""
    if not client.wait_for_service(timeout_sec=timeout):
        pytest.fail(f'service {client.srv_name} not available after {timeout:g} s')
    done = threading.Event()
    future: Future = client.call_async(request)
    future.add_done_callback(lambda _: done.set())
    if not done.wait(timeout):
        pytest.fail(f'no response from {client.srv_name} after {timeout:g} s')
    return future.result()


def events_executor(context: Context | None = None) -> Executor:
    """rclpy's EventsExecutor; it calls faulthandler.enable() on sys.stderr, which has no file
    descriptor while pytest's capsys holds it: it is given the process's own."""
    with contextlib.redirect_stderr(sys.__stderr__):
        return EventsExecutor(context=context)


def all_matched(subscriptions: Sequence[Subscription]) -> bool:
    """Every one of ``subscriptions`` has matched a publisher (reader-side counts: the
    writer's side matches in the same discovery exchange, usually within milliseconds)."""
    return all(sub.get_publisher_count() > 0 for sub in subscriptions)


class Observer(ClientNode):
    """A test node ``node_name`` in ``namespace`` (ROS_DOMAIN_ID from the environment), spun
    by ``executor_class`` in a background thread from the end of ``__init__``; a subclass
    makes its entities in ``_setup`` (after ``super()._setup()``), ``close()`` ends it.
    ``wait_timeout`` [s]: the default of ``wait_for`` and ``call``. The default
    EventsExecutor takes every event from one FIFO queue, which ``barrier`` relies on."""

    def __init__(self, node_name: str, namespace: str = '', wait_timeout: float = 20.0,
                 executor_class: Callable[..., Executor] = events_executor) -> None:
        self.namespace = namespace
        self.wait_timeout = wait_timeout
        self.events: list[EventRecord] = []  # filled once ``record_plant`` subscribed them
        self.descriptions: list[Description] = []
        self._condition = threading.Condition()
        self._processes: dict[str, NodeProcess] = {}
        self._tokens: list[str] = []
        self._stop = threading.Event()
        super().__init__(node_name, namespace, executor_class=executor_class)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _setup(self) -> None:
        # The volatile streams a subclass subscribes (what is published on them before a
        # match is lost), its joint_states reader first if it has one: ``streams_matched``.
        self._streams: list[Subscription] = []
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.record(String, 'test_barrier', self._tokens, reliable, lambda msg: str(msg.data))
        self._barrier_pub = self.node.create_publisher(String, 'test_barrier', reliable)

    def name(self, relative: str) -> str:
        """``relative`` under the namespace (a full name)."""
        return topic_in(self.namespace, relative)

    def _spin(self) -> None:
        try:
            while not self._stop.is_set() and self.context.ok():
                self.executor.spin_once(timeout_sec=0.05)
        except Exception:  # the context was shut down under the wait
            if self.context.ok() and not self._stop.is_set():
                raise

    def close(self) -> None:
        self._stop.set()
        self._thread.join(10.0)
        super().close()

    def watch(self, name: str, process: NodeProcess) -> None:
        """Fail waits at once (with its output) if ``process`` exits."""
        self._processes[name] = process

    def forget(self, name: str) -> None:
        """Stop watching the process ``name`` (the test ends it itself)."""
        self._processes.pop(name, None)

    # --- recording --------------------------------------------------------------------------
    def _record(self, target: list[T], item: T) -> None:
        with self._condition:
            target.append(item)
            self._condition.notify_all()

    def record(self, msg_class: Any, topic: str, target: list[Any], qos: QoSProfile,
               convert: Callable[[Any], Any] | None = None) -> Subscription:
        """Subscribe ``topic`` (relative: under the namespace) and append each message, or
        ``convert(message)``, to ``target``."""
        def on_message(msg: Any) -> None:
            self._record(target, msg if convert is None else convert(msg))
        return self.node.create_subscription(msg_class, topic, on_message, qos)

    def record_plant(self, events: bool = True) -> None:
        """Subscribe the plant's plant_description (the interface's profile: its history
        since start reaches a late reader) into ``descriptions`` and, with ``events``, its
        events (``EVENTS_LIVE``, a volatile stream appended to ``_streams``) into ``events``."""
        if events:
            self._streams.append(self.record(DiagnosticStatus, 'events', self.events,
                                             EVENTS_LIVE,
                                             lambda msg: EventRecord(msg.name, values(msg))))
        self.record(DiagnosticStatus, 'plant_description', self.descriptions, DESCRIPTION_QOS,
                    lambda msg: Description(values(msg), msg.message))

    def events_of(self, kind: str) -> list[EventRecord]:
        """The events of ``kind`` so far."""
        return [event for event in list(self.events) if event.kind == kind]

    # --- waiting ----------------------------------------------------------------------------
    def streams_matched(self, samples: bool = True) -> bool:
        """Our readers of the volatile streams (``_streams``; the first, joint_states, only if
        ``samples``: False where our reliable reader cannot match a best-effort writer) have
        matched their writers."""
        return all_matched(self._streams if samples else self._streams[1:])

    def wait_until(self, predicate: Callable[[], bool], timeout: float,
                   what: str = 'a condition') -> bool:
        """Wait until ``predicate()`` (evaluated under the recording lock) holds: True, or
        False after ``timeout`` [s]; fails the test at once if a watched process has exited."""
        deadline = time.monotonic() + timeout
        with self._condition:
            while not predicate():
                for name, process in self._processes.items():
                    if not process.running():
                        pytest.fail(f'{name} exited ({process.returncode}) while waiting for '
                                    f'{what}:\n{process.output()}')
                left = deadline - time.monotonic()
                if left <= 0.0:
                    return False
                self._condition.wait(min(left, 0.1))
        return True

    def wait_for(self, predicate: Callable[[], bool], what: str,
                 timeout: float | None = None) -> None:
        """Wait until ``predicate()`` holds; fail the test after ``timeout`` [s] (default
        ``wait_timeout``)."""
        timeout = self.wait_timeout if timeout is None else timeout
        if not self.wait_until(predicate, timeout, what):
            pytest.fail(f'timed out after {timeout:g} s waiting for {what}')

    def wait_for_event(self, kind: str, count: int = 1) -> EventRecord:
        """Wait for the ``count``-th event of ``kind``; that event."""
        self.wait_for(lambda: len(self.events_of(kind)) >= count, f'{count} {kind} event(s)')
        return self.events_of(kind)[count - 1]

    def barrier(self) -> None:
        """Return once this node has taken every message that arrived before the call (an
        EventsExecutor: one FIFO queue)."""
        self.wait_for(lambda: self._barrier_pub.get_subscription_count() > 0,
                      'the barrier topic to match')
        token = f'{time.monotonic_ns()}'
        self._barrier_pub.publish(String(data=token))
        self.wait_for(lambda: token in self._tokens, 'the barrier')

    def call(self, client: Client, request: Any, timeout: float | None = None) -> Any:
        """Call a service (spun by the background thread); its response."""
        return call_service(client, request, self.wait_timeout if timeout is None else timeout)

    def set_parameters_with(self, client: Client,
                            parameters: Mapping[str, Any]) -> list[SetParametersResult]:
        """A SetParameters call through ``client``: its results."""
        request = SetParameters.Request(parameters=parameter_msgs(parameters))
        return list(self.call(client, request).results)
