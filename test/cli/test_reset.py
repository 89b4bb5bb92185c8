"""``servo-backlash reset`` against a real plant node (a child process): judged by the plant's
own ``reset`` event and by its joint_states afterwards, not by the command's output alone."""

from __future__ import annotations

from pathlib import Path
import time
from typing import Any

from cli_run import run_cli
import harness
from harness import Observer, stamp_ns
import pytest
import rclpy
from rclpy.context import Context
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from servo_backlash.cli.main import build_parser, main
from servo_backlash.launching.processes import ros_environment

pytestmark = pytest.mark.ros

TIMEOUT_S = 30.0
RELIABLE = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
INITIAL = {'initial_motor_angle': 0.5, 'initial_load_angle': -0.25, 'initial_input_angle': 0.25}


class PlantListener(Observer):
    """The plant's events (``record_plant``) and joint_states (stamp [ns], positions,
    velocities)."""

    def __init__(self, namespace: str) -> None:
        self.samples: list[tuple[int, tuple[float, ...], tuple[float, ...]]] = []
        super().__init__('reset_test_listener', namespace, TIMEOUT_S)

    def _setup(self) -> None:
        super()._setup()
        self._streams = [
            self.record(JointState, 'joint_states', self.samples, RELIABLE,
                        lambda msg: (stamp_ns(msg.header.stamp), tuple(msg.position),
                                     tuple(msg.velocity)))]
        self.record_plant()  # events (volatile, after joint_states) and the description

    def kinds(self) -> list[str]:
        return [event.kind for event in list(self.events)]


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(['reset', *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_reset_returns_the_plant_to_its_initial_state(
        capsys: pytest.CaptureFixture[str], ros_domain_id: int, tmp_path: Path) -> None:
    args = ['-r', '__ns:=/servo',
            *[item for name, value in INITIAL.items() for item in ('-p', f'{name}:={value!r}')]]
    with harness.started('plant', args, ros_environment(ros_domain_id), tmp_path) as plant, \
            PlantListener('/servo') as listener:
        listener.watch('the plant', plant)
        listener.wait_for(lambda: listener.streams_matched() and bool(listener.samples),
                          'the plant\'s joint_states and events')
        assert main(['step', '10', '--ns', '/servo', '--timeout', str(TIMEOUT_S)]) == 0
        capsys.readouterr()
        listener.wait_for(lambda: any(abs(velocity[0]) > 1.0 for _, _, velocity
                                      in list(listener.samples)), 'the motor moving')
        assert 'reset' not in listener.kinds()

        code, out, err = run(capsys, '--ns', '/servo', '--timeout', str(TIMEOUT_S))
        assert (code, err) == (0, ''), err
        assert out.startswith('/servo/reset: reset at t = '), out
        assert out.endswith(': motor 0.5 rad, load -0.25 rad, input 0.25 rad\n'), out
        listener.wait_for(lambda: 'reset' in listener.kinds(), 'the reset event')
        (values,) = [event.values for event in listener.events_of('reset')]
        assert (float(values['motor_angle']), float(values['load_angle']),
                float(values['input_angle'])) == (0.5, -0.25, 0.25)
        reset_ns = int(values['stamp_ns'])
        listener.wait_for(lambda: sum(stamp > reset_ns for stamp, _, _ in list(
            listener.samples)) >= 20, 'samples after the reset')
    # Every sample stamped after the reset: back at the initial angles, at rest (K*θe =
    # 4 * (0.25 + 0.25) = 2 <= C = 2.5: stuck).
    later = [sample for sample in listener.samples if sample[0] > reset_ns]
    before = [sample for sample in listener.samples if sample[0] < reset_ns]
    assert any(position[0] > 1.0 for _, position, _ in before)  # it had moved away
    assert all(position == (0.5, -0.25) and velocity == (0.0, 0.0)
               for _, position, velocity in later), later[:3]


def test_a_refused_reset_is_exit_1_with_the_plant_s_reason(
        capsys: pytest.CaptureFixture[str], ros_domain_id: int, tmp_path: Path) -> None:
    """With use_sim_time and no /clock the plant's clock is not valid: it refuses."""
    with harness.started('plant', ['-p', 'use_sim_time:=true'],
                         ros_environment(ros_domain_id), tmp_path) as plant:
        code, out, err = run(capsys, '--timeout', str(TIMEOUT_S))
        assert plant.running(), plant.output()
    assert (code, out) == (1, '')
    assert err == 'servo-backlash: error: /reset refused: the clock is not valid yet\n'


def test_no_plant_is_one_line_after_the_timeout(
        capsys: pytest.CaptureFixture[str], ros_domain_id: int) -> None:
    del ros_domain_id  # requested for the private domain: no plant there
    started = time.monotonic()
    code, out, err = run(capsys, '--ns', '/nobody', '--timeout', '2')
    elapsed = time.monotonic() - started
    assert (code, out) == (2, '')
    assert err == ('servo-backlash: error: no service /nobody/reset within 2 s: is the plant '
                   'running in this namespace and ROS_DOMAIN_ID?\n')
    assert 2.0 <= elapsed < 12.0


def test_a_plant_that_does_not_answer_is_exit_1(
        capsys: pytest.CaptureFixture[str], ros_domain_id: int) -> None:
    """A reset server whose node nobody spins: the service is there, no answer comes."""
    del ros_domain_id  # requested for its private ROS_DOMAIN_ID
    from std_srvs.srv import Trigger

    context = Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('stuck_plant', namespace='/stuck', context=context)
        node.create_service(Trigger, 'reset', lambda request, response: response)
        started = time.monotonic()
        code, out, err = run(capsys, '--ns', '/stuck', '--timeout', '8')
        elapsed = time.monotonic() - started
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert (code, out) == (1, '')
    assert err == 'servo-backlash: error: /stuck/reset did not answer within 8 s\n'
    assert 8.0 <= elapsed < 30.0  # (found within 8 s, then 8 s for the answer)


@pytest.mark.parametrize(('argv', 'message'), [
    (['reset', '--timeout', '0'], 'argument --timeout: must be > 0'),
    (['reset', '--ns', 'a b'], "servo-backlash: error: --ns 'a b': "),
])
def test_bad_arguments_are_one_line(capsys: pytest.CaptureFixture[str], ros_domain_id: int,
                                    argv: list[str], message: str) -> None:
    del ros_domain_id  # (a bad --ns is found as the caller node starts)
    code, out, err = run_cli(capsys, argv)
    assert (code, out) == (2, '')
    assert message in err and err.count('\n') == 1, err


def test_reset_is_registered() -> None:
    args: Any = build_parser('reset').parse_args(['reset', '--ns', '/servo'])
    assert (args.ns, args.timeout) == ('/servo', 15.0)
