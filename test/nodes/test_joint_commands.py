"""The command side of joints, the way users run it: two arms (plants with joints) in two
namespaces, each commanded by ``step/steps --joint`` and ``trajectory`` (in-process CLI, its
own DDS participant per command), watched by ``watch --joint``; no command reaches the other
arm, and a joint stepped alone leaves every other joint where the plant says it stands.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

from servo_backlash.cli.main import main

if TYPE_CHECKING:
    from conftest import StartNode

from harness import fresh_namespace, own_clock
from test_joints import JointListener, JOINTS, params_file

pytestmark = pytest.mark.ros

TIMEOUT = ['--timeout', '30']


def inputs(listener: JointListener, joint: str) -> list[float]:
    return [e.number('input_angle') for e in listener.joint_events(joint, 'input_change')]


def test_two_arms_are_commanded_apart_joint_by_joint(
        plant_node: StartNode, ros_domain_id: int, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    del ros_domain_id  # requested for its environment (the private ROS_DOMAIN_ID)
    names = fresh_namespace(), fresh_namespace()
    (tmp_path / 'a').mkdir()
    (tmp_path / 'b').mkdir()
    with plant_node(*own_clock(names[0]), '--params-file', str(params_file(tmp_path / 'a'))
                    ) as plant_a, \
            plant_node(*own_clock(names[1]), '--params-file', str(params_file(tmp_path / 'b'))
                       ) as plant_b:
        arms = JointListener(names[0], plant_a), JointListener(names[1], plant_b)
        try:
            for arm in arms:
                arm.wait_for(lambda arm=arm: arm.matched() and len(arm.samples) >= 3,  # type: ignore[misc]
                             'the arm discovered')
            a, b = arms
            assert main(['step', '0.7', '--ns', names[0], '--joint', 'elbow', *TIMEOUT]) == 0
            assert f'sent elbow theta_i = 0.7 rad on {names[0]}/commands: applied by' in (
                capsys.readouterr().out)
            assert main(['steps', '0:-0.4', '--ns', names[1], '--joint', 'wrist',
                         *TIMEOUT]) == 0
            assert main(['trajectory', '0.3: [0.2, 0.9]', '--ns', names[0],
                         '--joints', 'shoulder,elbow', *TIMEOUT]) == 0
            assert 'started by' in capsys.readouterr().out
            # After the trajectory the shoulder and elbow stand at its last point.
            assert main(['step', '1.0', '--ns', names[0], '--joint', 'wrist', *TIMEOUT]) == 0
            capsys.readouterr()
            assert main(['watch', '--ns', names[0], '--joint', 'elbow', '--json',
                         '--count', '3', '--duration', '30']) == 0
            lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
            # Refused before anything is published: a joint the arm does not have, bad points.
            assert main(['step', '1', '--ns', names[0], '--joint', 'hand', *TIMEOUT]) == 2
            assert main(['trajectory', '1: [1, 2]; 0.5: [2, 3]', '--ns', names[0]]) == 2
            errors = capsys.readouterr().err
            a.wait_for(lambda: len(a.joint_events('wrist', 'input_change')) >= 1,
                       "the arm's events")
        finally:
            for arm in arms:
                arm.close()
    assert (f"no joint 'hand' in the plant in {names[0]} (its joints: shoulder, elbow, wrist)"
            in errors)
    assert 'point 1: time_from_start 0.5 s is not after' in errors
    # Each arm got its own commands alone; the held joints made no input_change.
    assert [inputs(a, j) for j in JOINTS] == [[], [0.7], [1.0]]
    assert [inputs(b, j) for j in JOINTS] == [[], [], [-0.4]]
    assert [len(a.joint_events(j, 'trajectory')) for j in JOINTS] == [1, 1, 0]
    assert a.joint_events('elbow', 'trajectory')[0].values['points'] == '300000000:0.9'
    assert not b.events_of('trajectory')
    assert len(lines) == 3 and all(line['joint'] == 'elbow' for line in lines)
    assert {line['kind'] for line in lines} == {'state'}


def test_a_yaml_trajectory_and_watch_of_every_joint(
        plant_node: StartNode, ros_domain_id: int, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    del ros_domain_id  # requested for its environment (the private ROS_DOMAIN_ID)
    name = fresh_namespace()
    wave = tmp_path / 'wave.yaml'
    wave.write_text('joint_names: [wrist, shoulder]\npoints:\n'
                    '  - {time_from_start: 0.4, positions: [0.6, -0.2]}\n')
    with plant_node(*own_clock(name), '--params-file', str(params_file(tmp_path))) as plant:
        arm = JointListener(name, plant)
        try:
            arm.wait_for(lambda: arm.matched() and len(arm.samples) >= 3, 'the arm discovered')
            assert main(['trajectory', str(wave), '--ns', name, *TIMEOUT]) == 0
            sent = capsys.readouterr().out
            # Without --joint: every joint's state, each line naming its joint.
            assert main(['watch', '--ns', name, '--json', '--count', '6',
                         '--duration', '30']) == 0
            lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
            arm.wait_for(lambda: len(arm.events_of('trajectory')) >= 2, 'the trajectory events')
        finally:
            arm.close()
    assert 'sent a trajectory of 1 point(s) for wrist, shoulder' in sent and 'started by' in sent
    assert [len(arm.joint_events(j, 'trajectory')) for j in JOINTS] == [1, 0, 1]
    assert arm.joint_events('wrist', 'trajectory')[0].values['points'] == '400000000:0.6'
    assert arm.joint_events('shoulder', 'trajectory')[0].values['points'] == '400000000:-0.2'
    assert len(lines) == 6 and {line['joint'] for line in lines} == set(JOINTS)
    assert {line['kind'] for line in lines} == {'state'}
