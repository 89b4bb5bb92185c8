"""``servo-backlash step`` / ``steps``: the commands reach a running plant node.

The plant runs as a child process (``NodeProcess``) in the test's private ROS_DOMAIN_ID; a
listener in this process (its own rclpy context, spun by a thread) records the plant's
``events`` and checks that the input changes arrive with the commanded values (and, for
``steps`` against the plant-owns-time mode, at the scheduled sim times). Every wait is for a
condition, with a timeout.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
import threading
import time

from diagnostic_msgs.msg import DiagnosticStatus
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from servo_backlash.cli.main import CliError, main
from servo_backlash.cli.step import parse_schedule
from servo_backlash.nodes.launch import NodeProcess, ros_environment

pytestmark = pytest.mark.ros

DISCOVERY_TIMEOUT_S = 30.0
RELIABLE = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


# --- parse_schedule ------------------------------------------------------------------------------

@pytest.mark.parametrize(('text', 'expected'), [
    ('0:10, 8:0, 16:5', [(0.0, 10.0), (8.0, 0.0), (16.0, 5.0)]),
    ('0:10,8:0,16:5', [(0.0, 10.0), (8.0, 0.0), (16.0, 5.0)]),
    (' 0.5 : -2.25 , ', [(0.5, -2.25)]),
    ('0:1, 0:2, 1e1:3', [(0.0, 1.0), (0.0, 2.0), (10.0, 3.0)]),
])
def test_parse_schedule(text: str, expected: list[tuple[float, float]]) -> None:
    assert parse_schedule(text) == expected


@pytest.mark.parametrize(('text', 'match'), [
    ('', 'the schedule is empty'),
    (' , ,', 'the schedule is empty'),
    ('0:10, 8', "schedule item '8' is not TIME:VALUE"),
    ('0;10', "schedule item '0;10' is not TIME:VALUE"),
    ('0:ten', "schedule item '0:ten': not a number: 'ten'"),
    ('0:1:2', "schedule item '0:1:2': not a number: '1:2'"),
    ('inf:1', "schedule item 'inf:1': must be finite"),
    ('0:nan', "schedule item '0:nan': must be finite"),
    ('-1:2', "schedule times must be >= 0 and not decrease: '-1:2'"),
    ('0:1, 8:0, 4:5', "schedule times must be >= 0 and not decrease: '4:5'"),
])
def test_parse_schedule_rejects(text: str, match: str) -> None:
    with pytest.raises(CliError, match=f'^{match}'):
        parse_schedule(text)


def test_malformed_schedule_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    """Rejected before any ROS participant starts: exit 2, one line."""
    assert main(['steps', '0:10, 8']) == 2
    out, err = capsys.readouterr()
    assert out == ''
    assert err == "servo-backlash: error: schedule item '8' is not TIME:VALUE\n"


# --- against a running plant -------------------------------------------------------------------

class EventListener:
    """Records the plant's events and its latched description (in ``namespace``)."""

    def __init__(self, namespace: str = '') -> None:
        self.context = Context()
        rclpy.init(context=self.context)  # ROS_DOMAIN_ID: the test's (ros_domain_id)
        self.node = rclpy.create_node('step_test_listener', context=self.context)
        self.events: list[tuple[str, dict[str, str]]] = []
        self.descriptions = 0
        self._condition = threading.Condition()
        self.subscription = self.node.create_subscription(
            DiagnosticStatus, f'{namespace}/events', self._on_event, RELIABLE)
        self.node.create_subscription(
            DiagnosticStatus, f'{namespace}/plant_description', self._on_description, LATCHED)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception:  # the context was shut down under the wait
            if self.context.ok():
                raise

    def _on_event(self, msg: DiagnosticStatus) -> None:
        with self._condition:
            self.events.append((msg.name, {item.key: item.value for item in msg.values}))
            self._condition.notify_all()

    def _on_description(self, msg: DiagnosticStatus) -> None:
        with self._condition:
            self.descriptions += 1
            self._condition.notify_all()

    def wait_for(self, predicate: Callable[[], bool], what: str, timeout: float,
                 process: NodeProcess) -> None:
        deadline = time.monotonic() + timeout
        with self._condition:
            while not predicate():
                assert process.running(), f'the plant exited ({process.process.returncode})'
                left = deadline - time.monotonic()
                if left <= 0.0:
                    pytest.fail(f'timed out after {timeout:g} s waiting for {what}')
                self._condition.wait(min(left, 0.1))

    def wait_ready(self, process: NodeProcess) -> None:
        """The plant is discovered: its description arrived and events are matched."""
        self.wait_for(lambda: self.descriptions > 0
                      and self.subscription.get_publisher_count() > 0,
                      'the plant to be discovered', DISCOVERY_TIMEOUT_S, process)

    def input_changes(self) -> list[tuple[float, float]]:
        """(core time [s], θi [rad]) of every input_change event so far."""
        return [(float(values['time']), float(values['input_angle']))
                for kind, values in list(self.events) if kind == 'input_change']

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=5.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self.thread.join(10.0)


@contextmanager
def plant_and_listener(domain_id: int, log_dir: Path, namespace: str,
                       *ros_args: str) -> Iterator[tuple[NodeProcess, EventListener]]:
    env = ros_environment(domain_id)
    env['ROS_LOG_DIR'] = str(log_dir / 'ros_log')
    args = [*ros_args, *(['-r', f'__ns:={namespace}'] if namespace else [])]
    with NodeProcess('plant', args, env, str(log_dir / 'plant.log')) as plant:
        listener = EventListener(namespace)
        try:
            listener.wait_ready(plant)
            yield plant, listener
        finally:
            listener.close()
        assert plant.stop() == 0, (log_dir / 'plant.log').read_text()


def test_step_reaches_the_plant(capsys: pytest.CaptureFixture[str], ros_domain_id: int,
                                tmp_path: Path) -> None:
    with plant_and_listener(ros_domain_id, tmp_path, '/servo') as (plant, listener):
        assert listener.input_changes() == []
        code = main(['step', '2.0', '--ns', '/servo', '--timeout', str(DISCOVERY_TIMEOUT_S)])
        out, err = capsys.readouterr()
        assert (code, err) == (0, '')
        assert out == 'sent input_angle = 2.0 rad on /servo/input_angle\n'
        listener.wait_for(lambda: bool(listener.input_changes()), 'the input_change event',
                          15.0, plant)
        (when, value), = listener.input_changes()
        assert value == 2.0 and when >= 0.0
        # K*θe = 4 * 2 > C = 0: the motor breaks away right at the input change.
        listener.wait_for(lambda: any(kind == 'breakaway' for kind, _ in listener.events),
                          'the breakaway', 15.0, plant)


def test_step_without_subscriber_is_one_line(capsys: pytest.CaptureFixture[str],
                                             ros_domain_id: int) -> None:
    """No plant in this domain: exit 2 with one line once the timeout has passed."""
    del ros_domain_id  # requested for the private domain: nobody subscribes there
    started = time.monotonic()
    code = main(['step', '1.0', '--timeout', '2'])
    elapsed = time.monotonic() - started
    out, err = capsys.readouterr()
    assert (code, out) == (2, '')
    assert err.startswith('servo-backlash: error: no subscriber on /input_angle after 2 s')
    assert err.count('\n') == 1
    assert 2.0 <= elapsed < 12.0


def test_waiting_for_subscribers_stops_when_our_nodes_die(ros_domain_id: int) -> None:
    """The demo's start-up wait: a node it started has exited, so nobody will subscribe."""
    from servo_backlash.nodes.commander import Commander, NoSubscriber

    with Commander(domain_id=ros_domain_id) as commander:
        started = time.monotonic()
        with pytest.raises(NoSubscriber, match='a node exited before subscribing to '
                           '/input_angle'):
            commander.wait_for_subscriber(30.0, count=2, alive=lambda: False)
    assert time.monotonic() - started < 5.0


@pytest.mark.parametrize('argv', [['step', '1e308'], ['steps', '0:1, 1:1e10']])
def test_inputs_beyond_the_input_limit_are_refused(
        capsys: pytest.CaptureFixture[str], argv: list[str]) -> None:
    """(|θi| <= params.INPUT_LIMIT = 1e9, which is also the most input_limit may be.)"""
    try:
        code = main(argv)  # steps: the schedule's error
    except SystemExit as error:  # step: argparse's
        code = int(str(error.code))
    err = capsys.readouterr().err
    assert code == 2 and 'must be within ±1e+09' in err and err.count('\n') == 1, err


@pytest.mark.parametrize(('argv', 'start'), [
    (['step', '1', '--ns', '/a//b'], "--ns '/a//b': Invalid topic name"),
    (['steps', '0:1', '--ns', '1abc'], "--ns '1abc': Invalid topic name"),
    (['step', '1', '--ros-args', '--bogus'], '--ros-args --bogus: unknown ROS arguments'),
    (['step', '1', '--ros-args', '-r'], '--ros-args -r: failed to initialize rcl'),
])
def test_bad_namespace_or_ros_args_is_one_line(
        capfd: pytest.CaptureFixture[str], ros_domain_id: int, argv: list[str],
        start: str) -> None:
    del ros_domain_id  # (a private domain, though nothing gets that far)
    assert main(argv) == 2
    out, err = capfd.readouterr()
    ours = [line for line in err.splitlines() if line.startswith('servo-backlash')]
    assert out == '' and 'Traceback' not in err
    assert len(ours) == 1 and ours[0].startswith(f'servo-backlash: error: {start}'), err


def test_steps_arrive_at_their_sim_times(capsys: pytest.CaptureFixture[str],
                                         ros_domain_id: int, tmp_path: Path) -> None:
    """The plant owns time (publish_clock); the schedule runs on /clock. At 1x real time:
    the ±0.5 s of sim time must hold a stall of the loaded machine (seen: 0.47 s wall)."""
    with plant_and_listener(ros_domain_id, tmp_path, '', '-p', 'publish_clock:=true',
                            '-p', 'time_scale:=1.0') as (plant, listener):
        code = main(['steps', '0:10, 8:0, 16:5', '--use-sim-time',
                     '--timeout', str(DISCOVERY_TIMEOUT_S)])
        out, err = capsys.readouterr()
        assert (code, err) == (0, '')
        lines = out.splitlines()
        assert [line.split(': ', 1)[1] for line in lines] == [
            f'sent input_angle = {value!r} rad' for value in (10.0, 0.0, 5.0)]
        printed = [float(line.split()[2]) for line in lines]  # 't = 8.004 s: ...'
        assert printed == pytest.approx([0.0, 8.0, 16.0], abs=0.5), out
        listener.wait_for(lambda: len(listener.input_changes()) >= 3,
                          'three input_change events', 15.0, plant)
        changes = listener.input_changes()
        assert [value for _, value in changes] == [10.0, 0.0, 5.0]
        first = changes[0][0]
        assert [when - first for when, _ in changes] == pytest.approx(
            [0.0, 8.0, 16.0], abs=0.5), changes


def test_steps_with_sim_time_but_no_clock_is_one_line(
        capsys: pytest.CaptureFixture[str], ros_domain_id: int) -> None:
    """Something subscribes to input_angle but nobody publishes /clock: one line, exit 2."""
    del ros_domain_id  # the private domain: only this test's subscriber is there
    from std_msgs.msg import Float64

    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node('fake_plant', context=context)
    node.create_subscription(Float64, '/input_angle', lambda msg: None, RELIABLE)
    try:
        started = time.monotonic()
        code = main(['steps', '0:1', '--use-sim-time', '--timeout', '3'])
        elapsed = time.monotonic() - started
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    out, err = capsys.readouterr()
    assert (code, out) == (2, '')
    assert err == ('servo-backlash: error: no /clock message within 3 s (--use-sim-time): '
                   'is the plant running with publish_clock:=true?\n')
    assert 3.0 <= elapsed < 30.0  # discovery (up to 3 s) and then the 3 s wait for /clock
