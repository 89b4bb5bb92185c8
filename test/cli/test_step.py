"""``servo-backlash step`` / ``steps``: the commands reach a running plant node.

The plant runs as a child process (``harness.started``) in the test's private ROS_DOMAIN_ID; a
listener in this process (a ``harness.Observer``) records the plant's
``events`` and checks that the input changes arrive with the commanded values (and, for
``steps`` against the plant-owns-time mode, at the scheduled sim times). Every wait is for a
condition, with a timeout.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
import functools
from pathlib import Path
import time

from cli_run import run_cli
from diagnostic_msgs.msg import DiagnosticStatus
import harness
from harness import NodeProcess, Observer
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64

from servo_backlash.cli.main import build_parser, CliError, main
from servo_backlash.cli.step import parse_schedule
from servo_backlash.launching.processes import ros_environment
from servo_backlash.nodes.commander import Delivery
from servo_backlash.nodes.interface import LATCHED

pytestmark = pytest.mark.ros

DISCOVERY_TIMEOUT_S = 30.0
RELIABLE = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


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


@pytest.mark.parametrize(('argv', 'attribute', 'expected'), [
    (['step', '-1e3'], 'value', -1000.0),
    (['step', '-.5', '--ns', '/servo'], 'value', -0.5),
    (['step', '--ns', '/servo', '-2.5E-1'], 'value', -0.25),
    (['step', '-7'], 'value', -7.0),
    (['steps', '-1:5'], 'schedule', '-1:5'),
    (['steps', '-0.5:1, 2:3', '--timeout', '3'], 'schedule', '-0.5:1, 2:3'),
])
def test_negative_numbers_are_values_not_options(
        argv: list[str], attribute: str, expected: object) -> None:
    assert getattr(build_parser('step').parse_args(argv), attribute) == expected


@pytest.mark.parametrize(('argv', 'message'), [
    (['steps', '-1:5'], "schedule times must be >= 0 and not decrease: '-1:5'"),
    (['step', '-1e10'], 'argument value: must be within ±1e+09'),
    (['step', '-x'], 'the following arguments are required: value'),
])
def test_negative_arguments_get_their_own_error(
        capsys: pytest.CaptureFixture[str], argv: list[str], message: str) -> None:
    """Rejected before any ROS participant starts, for what is wrong with the value."""
    code, out, err = run_cli(capsys, argv)
    assert (code, out) == (2, '')
    assert err.startswith('servo-backlash') and message in err and err.count('\n') == 1, err


def test_malformed_schedule_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    """Rejected before any ROS participant starts: exit 2, one line."""
    assert main(['steps', '0:10, 8']) == 2
    out, err = capsys.readouterr()
    assert out == ''
    assert err == "servo-backlash: error: schedule item '8' is not TIME:VALUE\n"


# --- against a running plant -------------------------------------------------------------------

class EventListener(Observer):
    """Records the plant's events and description (``record_plant``) and its latched list of
    command subscribers (in ``namespace``)."""

    def __init__(self, namespace: str = '') -> None:
        self.listed: list[set[str]] = []  # the node names of each input_subscribers message
        super().__init__('step_test_listener', namespace, DISCOVERY_TIMEOUT_S)

    def _setup(self) -> None:
        super()._setup()
        self.record_plant()
        self.record(DiagnosticStatus, 'input_subscribers', self.listed, LATCHED,
                    lambda msg: {item.key for item in msg.values})

    def wait_ready(self) -> None:
        """The plant is discovered: its description arrived and events are matched."""
        self.wait_for(lambda: bool(self.descriptions) and self.streams_matched(),
                      'the plant to be discovered')

    def input_changes(self) -> list[tuple[float, float]]:
        """(core time [s], θi [rad]) of every input_change event so far."""
        return [(event.time, event.number('input_angle'))
                for event in self.events_of('input_change')]


@contextmanager
def plant_and_listener(domain_id: int, log_dir: Path, namespace: str,
                       *ros_args: str) -> Iterator[tuple[NodeProcess, EventListener]]:
    """A plant (exit 0, no traceback, checked at the end) and a listener that has found it;
    waits fail at once if the plant exits."""
    args = [*ros_args, *(['-r', f'__ns:={namespace}'] if namespace else [])]
    with harness.started('plant', args, ros_environment(domain_id), log_dir) as plant, \
            EventListener(namespace) as listener:
        listener.watch('the plant', plant)
        listener.wait_ready()
        yield plant, listener


@pytest.mark.parametrize('where', [['--ns', '/servo'], ['--ros-args', '-r', '__ns:=/servo']])
def test_step_reaches_the_plant(capsys: pytest.CaptureFixture[str], ros_domain_id: int,
                                tmp_path: Path, where: list[str]) -> None:
    """``--ns`` and a ``__ns`` remap put the command under the plant's namespace alike."""
    with plant_and_listener(ros_domain_id, tmp_path, '/servo') as (plant, listener):
        assert listener.input_changes() == []
        code = main(['step', '2.0', '--timeout', str(DISCOVERY_TIMEOUT_S), *where])
        out, err = capsys.readouterr()
        assert (code, err) == (0, '')
        assert out == ('sent input_angle = 2.0 rad on /servo/input_angle: applied by '
                       '/servo/servo_plant\n')
        listener.wait_for(lambda: bool(listener.input_changes()), 'the input_change event',
                          15.0)
        (when, value), = listener.input_changes()
        assert value == 2.0 and when >= 0.0
        # K*θe = 4 * 2 > C = 0: the motor breaks away right at the input change.
        listener.wait_for(lambda: bool(listener.events_of('breakaway')),
                          'the breakaway', 15.0)


def test_step_without_subscriber_is_one_line(capsys: pytest.CaptureFixture[str],
                                             ros_domain_id: int) -> None:
    """No plant in this domain: exit 2 with one line once the timeout has passed."""
    del ros_domain_id  # requested for the private domain: nobody subscribes there
    started = time.monotonic()
    code = main(['step', '1.0', '--timeout', '2'])
    elapsed = time.monotonic() - started
    out, err = capsys.readouterr()
    assert (code, out) == (2, '')
    assert err.startswith('servo-backlash: error: the plant /servo_plant did not subscribe to '
                          '/input_angle within 2 s')
    assert err.count('\n') == 1
    assert 2.0 <= elapsed < 12.0


def test_waiting_for_subscribers_stops_when_our_nodes_die(ros_domain_id: int) -> None:
    """The demo's start-up wait: a node it started has exited, so nobody will subscribe."""
    from servo_backlash.nodes.commander import Commander, NoSubscriber

    with Commander(domain_id=ros_domain_id) as commander:
        started = time.monotonic()
        with pytest.raises(NoSubscriber, match='a node exited before subscribing to '
                           '/input_angle'):
            commander.wait_for_plant(30.0, also=('servo_analysis',), alive=lambda: False)
    assert time.monotonic() - started < 5.0


@pytest.mark.parametrize('argv', [['step', '1e308'], ['steps', '0:1, 1:1e10']])
def test_inputs_beyond_the_input_limit_are_refused(
        capsys: pytest.CaptureFixture[str], argv: list[str]) -> None:
    """(|θi| <= params.INPUT_LIMIT = 1e9, which is also the most input_limit may be.)"""
    code, _, err = run_cli(capsys, argv)  # step: argparse's error; steps: the schedule's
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
        *lines, last = out.splitlines()
        assert last == '3 command(s) on /input_angle: applied by /servo_plant'
        assert [line.split(': ', 1)[1] for line in lines] == [
            f'sent input_angle = {value!r} rad' for value in (10.0, 0.0, 5.0)]
        printed = [float(line.split()[2]) for line in lines]  # 't = 8.004 s: ...'
        assert printed == pytest.approx([0.0, 8.0, 16.0], abs=0.5), out
        listener.wait_for(lambda: len(listener.input_changes()) >= 3,
                          'three input_change events', 15.0)
        changes = listener.input_changes()
        assert [value for _, value in changes] == [10.0, 0.0, 5.0]
        first = changes[0][0]
        assert [when - first for when, _ in changes] == pytest.approx(
            [0.0, 8.0, 16.0], abs=0.5), changes


def test_steps_with_sim_time_but_no_clock_is_one_line(
        capsys: pytest.CaptureFixture[str], ros_domain_id: int) -> None:
    """Something subscribes to input_angle but nobody publishes /clock: one line, exit 2."""
    del ros_domain_id  # the private domain: only this test's subscriber is there
    with Subscriber('servo_plant'):  # (no events: acknowledged)
        started = time.monotonic()
        code = main(['steps', '0:1', '--use-sim-time', '--timeout', '3'])
        elapsed = time.monotonic() - started
    out, err = capsys.readouterr()
    assert (code, out) == (2, '')
    assert err == ('servo-backlash: error: no /clock message within 3 s (--use-sim-time): '
                   'is the plant running with publish_clock:=true?\n')
    assert 3.0 <= elapsed < 30.0  # discovery (up to 3 s) and then the 3 s wait for /clock


# --- whom the command waits for, and what it confirms ----------------------------------------

class Subscriber(Observer):
    """A node other than the plant subscribed to ``input_angle`` (a recorder, or a foreign
    plant); the values it received."""

    def __init__(self, node_name: str, namespace: str = '/') -> None:
        self.values: list[float] = []
        super().__init__(node_name, namespace, 15.0)

    def _setup(self) -> None:
        super()._setup()
        self.record(Float64, 'input_angle', self.values, RELIABLE, lambda msg: msg.data)

    def received(self, count: int, timeout: float = 15.0) -> list[float]:
        """The values received once there are ``count`` (or ``timeout`` [s] has passed)."""
        self.wait_until(lambda: len(self.values) >= count, timeout)
        return list(self.values)


@pytest.mark.parametrize(('namespace', 'ros_args', 'topic', 'plant'), [
    ('', [], '/input_angle', '/servo_plant'),
    ('/servo', [], '/servo/input_angle', '/servo/servo_plant'),
    ('servo/', [], '/servo/input_angle', '/servo/servo_plant'),
    ('', ['--ros-args', '-r', '__ns:=/servo'], '/servo/input_angle', '/servo/servo_plant'),
    ('/other', ['--ros-args', '-r', '__ns:=/servo'], '/servo/input_angle',
     '/servo/servo_plant'),
    ('', ['--ros-args', '-r', 'input_angle:=/rig/theta_i'], '/rig/theta_i', '/servo_plant'),
])
def test_the_topic_follows_the_namespace_and_remaps(
        ros_domain_id: int, namespace: str, ros_args: list[str], topic: str,
        plant: str) -> None:
    """(A ``__ns`` remap wins over ``--ns``, as for any ROS node given both.)"""
    from servo_backlash.nodes.commander import Commander

    del ros_domain_id  # (a private domain for the participant)
    with Commander(namespace, args=ros_args) as commander:
        assert (commander.topic, commander.plant) == (topic, plant)


def test_a_recorder_alone_is_not_the_plant(capsys: pytest.CaptureFixture[str],
                                           ros_domain_id: int) -> None:
    """Only a recorder-like subscriber (another node name): nothing is published, exit 2."""
    del ros_domain_id  # the private domain: only this test's subscriber is there
    with Subscriber('recorder') as received:
        code = main(['step', '1.0', '--timeout', '3'])
    out, err = capsys.readouterr()
    assert (code, out, received.values) == (2, '', [])
    assert err == ('servo-backlash: error: the plant /servo_plant did not subscribe to '
                   '/input_angle within 3 s: is the plant running (servo-backlash plant / ros2 '
                   'run servo_backlash plant_node) in this ROS_DOMAIN_ID and namespace? '
                   '(subscribers seen: /recorder)\n')


def test_a_plant_of_another_name_without_events_is_acknowledged(
        capsys: pytest.CaptureFixture[str], ros_domain_id: int) -> None:
    """``--plant-node``: a foreign plant that publishes no events; DDS acknowledgement."""
    del ros_domain_id
    with Subscriber('rig_driver', '/rig') as received:
        code = main(['step', '-1e3', '--ns', '/rig', '--plant-node', 'rig_driver',
                     '--timeout', str(DISCOVERY_TIMEOUT_S)])
        out, err = capsys.readouterr()
        assert (code, err) == (0, '')
        assert out == ('sent input_angle = -1000.0 rad on /rig/input_angle: acknowledged (the '
                       'plant publishes no events to confirm it applied it)\n')
        assert received.received(1) == [-1000.0]


def test_a_value_the_plant_rejects_is_an_error(capsys: pytest.CaptureFixture[str],
                                               ros_domain_id: int, tmp_path: Path) -> None:
    """Beyond the plant's input_limit: delivered, not applied; exit 1 with one line."""
    with plant_and_listener(ros_domain_id, tmp_path, '', '-p', 'input_limit:=5.0') as (
            plant, listener):
        code = main(['step', '7', '--timeout', str(DISCOVERY_TIMEOUT_S)])
        out, err = capsys.readouterr()
        assert (code, out) == (1, '')
        assert err == ('servo-backlash: error: input_angle = 7.0 rad reached /servo_plant but '
                       'was not applied there: beyond its input_limit, or before its clock is '
                       'valid (use_sim_time without /clock); see inputs_rejected in its '
                       '/diagnostics and its log\n')
        assert listener.input_changes() == []


def test_verbose_names_every_subscriber_waited_for(
        capsys: pytest.CaptureFixture[str], ros_domain_id: int, tmp_path: Path) -> None:
    with plant_and_listener(ros_domain_id, tmp_path, '/servo') as (plant, listener), \
            Subscriber('recorder', '/servo') as received:
        # the plant's view of the graph, which the command trusts, not this listener's (DDS
        # shows a new participant to one node up to ~2 s after another here)
        listener.wait_for(
            lambda: bool(listener.listed) and '/servo/recorder' in listener.listed[-1],
            'the plant to list the recorder on input_subscribers')
        code = main(['steps', '0:-1.5', '--ns', '/servo', '--verbose',
                     '--timeout', str(DISCOVERY_TIMEOUT_S)])
        out, err = capsys.readouterr()
        assert code == 0, err
        assert out.splitlines()[-1] == ('1 command(s) on /servo/input_angle: applied by '
                                        '/servo/servo_plant')
        lines = err.splitlines()
        assert lines[0] == (f'waiting up to {DISCOVERY_TIMEOUT_S:g} s for the plant '
                            '/servo/servo_plant on /servo/input_angle')
        assert 'waited for 2 subscriber(s): /servo/servo_plant (plant), /servo/recorder; ' \
            'confirming by its input_change events' in lines[1], err
        assert lines[2].startswith('1 of 1 applied by the plant after ') and len(lines) == 3, err
        assert [value for _, value in listener.input_changes()] == [-1.5]
        assert received.received(1) == [-1.5]


# --- the race of a step and a recording: plant and a recording analysis node, step after step -

def recorded_inputs(path: Path, topic: str) -> list[float]:
    """The θi of every ``topic`` message in the MCAP file (read by mcap_ros2, the judge)."""
    from mcap_ros2.reader import read_ros2_messages

    return [float(message.ros_msg.data)
            for message in read_ros2_messages(str(path), topics=[topic])]


def has_changes(listener: EventListener, count: int) -> bool:
    return len(listener.input_changes()) >= count


def test_every_step_reaches_the_plant_and_the_recording(
        capsys: pytest.CaptureFixture[str], ros_domain_id: int, tmp_path: Path) -> None:
    """Ten default ``step`` runs in a row, a new value each: each is applied by the plant (its
    input_change event) and every one is in the analysis node's recording (the analysis
    node's recording subscription was often matched first, and a step published to it alone;
    DDS shows a new participant one node up to ~2 s after another here: the plant's
    input_subscribers names the recorder it has long discovered)."""
    recording = tmp_path / 'race.mcap'
    values = [0.5 * k - 2.0 for k in range(10)]  # a new value each time, negative ones too
    with harness.started('analysis', ['-r', '__ns:=/servo', '-p', f'output_dir:={tmp_path}',
                                      '-p', f'file_name:={recording.name}'],
                         ros_environment(ros_domain_id), tmp_path / 'analysis') as analysis, \
            plant_and_listener(ros_domain_id, tmp_path, '/servo') as (plant, listener):
        listener.wait_for(  # in the plant's view of the graph, which the command trusts
            lambda: bool(listener.listed) and '/servo/servo_analysis' in listener.listed[-1],
            'the plant to list the analysis node on input_subscribers')
        for count, value in enumerate(values, start=1):
            code = main(['step', repr(value), '--ns', '/servo',
                         '--timeout', str(DISCOVERY_TIMEOUT_S)])
            out, err = capsys.readouterr()
            assert (code, err) == (0, ''), f'step {count}: {err}'
            assert out.endswith(': applied by /servo/servo_plant\n'), out
            listener.wait_for(functools.partial(has_changes, listener, count),
                              f'input_change {count}', 15.0)
            assert listener.input_changes()[-1][1] == value
        assert analysis.running()
        assert analysis.stop() == 0, analysis.output()
    assert recorded_inputs(recording, '/servo/input_angle') == values


# --- the plant's list of subscribers, and --wait-for ------------------------------------------

@contextmanager
def listing_plant(listed: dict[str, int], hardware_id: str) -> Iterator[Subscriber]:
    """A stand-in plant /lst/servo_plant: subscribed to input_angle, publishing no events, and
    a latched input_subscribers built here from the layout nodes/messages.py documents."""
    from diagnostic_msgs.msg import KeyValue

    # (published by another node of the stand-in: the commander reads hardware_id)
    with Subscriber('servo_plant', '/lst') as received, \
            Observer('servo_plant_lister', '/lst') as lister:
        publisher = lister.node.create_publisher(DiagnosticStatus, 'input_subscribers', LATCHED)
        publisher.publish(DiagnosticStatus(
            name='/lst/input_angle', hardware_id=hardware_id, message='listed',
            values=[KeyValue(key=name, value=str(count)) for name, count in listed.items()]))
        yield received


@pytest.mark.parametrize(('hardware_id', 'waits'), [
    ('/lst/servo_plant', True),  # the plant's own list: the late recorder is waited for
    ('/lst/someone_else', False),  # not the plant's: ignored
])
def test_the_commander_waits_for_every_node_the_plant_lists(
        ros_domain_id: int, hardware_id: str, waits: bool) -> None:
    """A node the plant lists but this process has not seen subscribe (a recorder DDS shows
    it seconds later): nothing is published until it matched, NoSubscriber naming it."""
    from servo_backlash.nodes.commander import Commander, NoSubscriber

    del ros_domain_id
    listed = {'/lst/servo_plant': 1, '/lst/late_recorder': 1}
    with listing_plant(listed, hardware_id) as received, Commander('/lst') as commander:
        if waits:
            with pytest.raises(NoSubscriber, match='^/lst/late_recorder did not subscribe to '
                               '/lst/input_angle within 8 s'):
                commander.wait_for_plant(8.0)
        else:
            assert commander.wait_for_plant(DISCOVERY_TIMEOUT_S) == ('/lst/servo_plant',)
            assert commander.plant_listeners is None
    assert received.values == []


def test_a_listed_recorder_is_waited_for_and_gets_the_command(ros_domain_id: int) -> None:
    from servo_backlash.nodes.commander import Commander

    del ros_domain_id
    listed = {'/lst/servo_plant': 1, '/lst/late_recorder': 1}
    with listing_plant(listed, '/lst/servo_plant') as plant, \
            Subscriber('late_recorder', '/lst') as recorder, Commander('/lst') as commander:
        assert commander.wait_for_plant(DISCOVERY_TIMEOUT_S) == (
            '/lst/servo_plant', '/lst/late_recorder')
        assert commander.plant_listeners == ('/lst/late_recorder', '/lst/servo_plant')
        commander.send(-3.25)
        assert commander.confirm(DISCOVERY_TIMEOUT_S) == [Delivery(-3.25, False, True)]
        assert (plant.received(1), recorder.received(1)) == ([-3.25], [-3.25])


@pytest.mark.parametrize(('wait_for', 'code', 'error'), [
    ('logger', 0, ''),
    ('ghost', 2, 'servo-backlash: error: /rig/ghost did not subscribe to /rig/input_angle '
     'within 6 s'),
])
def test_wait_for_names_a_recorder_of_a_plant_without_a_list(
        capsys: pytest.CaptureFixture[str], ros_domain_id: int, wait_for: str, code: int,
        error: str) -> None:
    """``--wait-for`` (a foreign plant publishes no input_subscribers): published once the
    named node matched too, or not at all."""
    del ros_domain_id
    with Subscriber('rig_driver', '/rig') as plant, Subscriber('logger', '/rig') as logger:
        status = main(['step', '1.5', '--ns', '/rig', '--plant-node', 'rig_driver',
                       '--wait-for', wait_for, '--timeout', '6' if code else '30'])
        out, err = capsys.readouterr()
        assert (status, err.startswith(error) if error else err == '') == (code, True), err
        expected = [1.5] if code == 0 else []
        assert (plant.received(len(expected), 5.0), logger.received(len(expected), 5.0)) == (
            expected, expected)
