"""The analysis node on a plant with ``joints``: half cycles found per joint, each naming its
joint, equal to the offline core of that joint's model and applied input; none reported over a
trajectory (the input is not constant there), and the chain taken up again after it; on the
samples source (``source:=samples``), equal to it to the sample path's tolerances.

Both nodes are child processes; the reference is the core (``Plant`` of each joint's model with
the inputs the plant's own events state, ``half_cycles_from_events``).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from servo_backlash.core.model.plant import Plant, PlantState
from servo_backlash.core.model.trajectory import applied_inputs

if TYPE_CHECKING:
    from analysis_helpers import StartAnalysis
    from conftest import StartNode
    from harness import EventRecord

from analysis_helpers import (
    expected_half_cycles,
    isolation_args,
    NS,
    record_of,
    recording_args,
    RELIABLE,
    Watcher,
)
from test_joints import joint_params, joint_value, JOINTS, params_file

pytestmark = pytest.mark.ros

TOLERANCE = 1e-9  # the exact (event) path
COMMAND = (1.0, 2.0, -1.5)


class JointWatcher(Watcher):
    """The analysis tests' Watcher with publishers of ``commands`` and ``joint_trajectory``."""

    def _setup(self) -> None:
        super()._setup()
        self.commands_pub = self.node.create_publisher(Float64MultiArray, 'commands', RELIABLE)
        self.trajectory_pub = self.node.create_publisher(
            JointTrajectory, 'joint_trajectory', RELIABLE)

    def joint_events(self, joint: str, kind: str | None = None) -> list[EventRecord]:
        return [e for e in list(self.events) if e.values.get('joint') == joint
                and (kind is None or e.kind == kind)]

    def joint_half_cycles(self, joint: str) -> list[JointState]:
        return [m for m in list(self.half_cycles) if m.header.frame_id == joint]

    def described(self) -> set[str]:
        return {d.values.get('joint', '') for d in list(self.descriptions)}


def core_run(joint: str, changes: Sequence[tuple[float, float]], until: float) -> Plant:
    """The joint's model from its initial state, θi set at each (time, value), up to ``until``."""
    plant = Plant(joint_params(joint), PlantState(
        motor_angle=joint_value(joint, 'initial_motor_angle'),
        load_angle=joint_value(joint, 'initial_load_angle'),
        input_angle=joint_value(joint, 'initial_input_angle')))
    for at, value in changes:
        plant.run_until(at)
        plant.set_input(value)
    plant.run_until(until)
    return plant


def assert_equal_rows(got: Sequence[JointState], expected: Sequence[dict[str, float]],
                      joint: str) -> None:
    assert len(got) == len(expected), (joint, len(got), len(expected))
    for msg, want in zip(got, expected, strict=True):
        record = record_of(msg)
        for name in ('amplitude', 'decrement', 'half_period', 't_start', 't_end',
                     'predicted_decrement', 'input_angle'):
            assert record[name] == pytest.approx(want[name], abs=TOLERANCE), (joint, name)


def test_each_joints_half_cycles_equal_the_core_and_none_over_a_trajectory(
        plant_node: StartNode, analysis_node: StartAnalysis, namespace: str,
        ros_domain_id: int, tmp_path: Path) -> None:
    del ros_domain_id  # requested for its environment (the private ROS_DOMAIN_ID)
    watcher = JointWatcher(namespace)
    isolation = isolation_args(namespace)
    try:
        with plant_node(*isolation, '--params-file', str(params_file(tmp_path))) as plant, \
                analysis_node(*isolation, *recording_args(tmp_path / 'rec')) as analysis:
            watcher.watch('plant_node', plant)
            watcher.watch('analysis_node', analysis)

            def ready() -> bool:
                status = watcher.analysis_status()
                return (watcher.commands_pub.get_subscription_count() >= 2
                        and watcher.trajectory_pub.get_subscription_count() >= 1
                        and set(JOINTS) <= watcher.described() and watcher.streams_matched()
                        and len(watcher.joint_states) >= 3 and status is not None
                        and status['source'] == 'events')
            watcher.wait_for(ready, 'plant and analysis ready')
            origin = watcher.descriptions[0].time_origin_ns
            watcher.commands_pub.publish(Float64MultiArray(data=list(COMMAND)))
            watcher.wait_for(lambda: all(watcher.joint_events(j, 'input_change')
                                         for j in JOINTS), 'an input_change of each joint')
            change = {j: watcher.joint_events(j, 'input_change')[0].time
                      for j in JOINTS}
            horizon = max(change.values()) + 6.0
            # The shoulder (K = 10, C = 0) rings on: a trajectory over its half cycles.
            watcher.wait_for(lambda: watcher.stamps()[-1] > origin + round(horizon * NS),
                             'samples past the horizon')
            msg = JointTrajectory(joint_names=['shoulder'])
            for at, position in ((1.0, 0.5), (2.0, 1.5), (3.0, 0.8)):
                point = JointTrajectoryPoint(positions=[position])
                point.time_from_start.sec, point.time_from_start.nanosec = divmod(
                    round(at * NS), NS)
                msg.points.append(point)
            watcher.trajectory_pub.publish(msg)
            watcher.wait_for(lambda: bool(watcher.joint_events('shoulder', 'trajectory')),
                             'the trajectory event')
            trajectory = watcher.joint_events('shoulder', 'trajectory')[0].values
            ends = float(trajectory['time']) + 3.0 + 0.02  # its last point, on the grid
            later = ends + 6.0
            watcher.wait_for(lambda: watcher.stamps()[-1] > origin + round((later + 0.5) * NS),
                             'samples 6 s past the trajectory')
            watcher.analysis_barrier()
            watcher.wait_for(lambda: int((watcher.analysis_status() or {}).get(
                'not_step_responses', '0')) >= 1, 'the half cycles under the trajectory')
            status = watcher.analysis_status()
    finally:
        watcher.close()
    assert status is not None and status['joints'] == ', '.join(JOINTS)
    assert 'a trajectory moved the input within it (not a step response)' in analysis.output()
    assert all(m.header.frame_id in JOINTS for m in watcher.half_cycles)
    for index, joint in enumerate(JOINTS):
        events = watcher.joint_events(joint)
        changes = [(change[joint], COMMAND[index])]
        if joint == 'shoulder':
            changes += applied_inputs([(e.kind, e.values) for e in events], origin)
        plant_ = core_run(joint, changes, later + 0.5)
        expected = expected_half_cycles(
            plant_.events, joint_value(joint, 'backlash_half_width'),
            lambda t, j=joint: joint_params(j))  # type: ignore[misc]
        got = watcher.joint_half_cycles(joint)
        first = [row for row in expected if change[joint] <= row['t_start']
                 and row['t_end'] <= horizon]
        assert_equal_rows([m for m in got if record_of(m)['t_end'] <= horizon], first, joint)
        assert joint == 'wrist' or first  # the wrist (C = 2) may stop without one
        if joint != 'shoulder':
            continue
        # The trajectory's first change of θi: from its activation (its event's time) to
        # there the input still holds, and a half cycle ending then is a step response's.
        held = float(trajectory['input_angle'])
        start = min(at for at, value in changes[1:] if value != held)
        assert start > float(trajectory['time'])
        assert len(first) >= 3  # it rings
        # Nothing over the trajectory; after it, the core's half cycles from its last point.
        assert not [m for m in got if record_of(m)['t_start'] < ends
                    and record_of(m)['t_end'] >= start]
        after = [row for row in expected if row['t_start'] >= ends and row['t_end'] <= later]
        assert_equal_rows([m for m in got if ends <= record_of(m)['t_start']
                           and record_of(m)['t_end'] <= later], after, joint)
        assert len(after) >= 2 and all(row['input_angle'] == 0.8 for row in after)


def test_a_late_reader_gets_every_joints_predictions(
        plant_node: StartNode, analysis_node: StartAnalysis, namespace: str,
        ros_domain_id: int, tmp_path: Path) -> None:
    del ros_domain_id  # requested for its environment (the private ROS_DOMAIN_ID)
    isolation = isolation_args(namespace)
    early = JointWatcher(namespace)
    late: JointWatcher | None = None

    def joints_of(watcher: JointWatcher) -> dict[str, dict[str, str]]:
        found = {}
        for status in list(watcher.predictions):
            pairs = {item.key: item.value for item in status.values}
            found[pairs.get('joint', '')] = pairs
        return found

    try:
        with plant_node(*isolation, '--params-file', str(params_file(tmp_path))) as plant, \
                analysis_node(*isolation, '-p', 'record:=false') as analysis:
            early.watch('plant_node', plant)
            early.watch('analysis_node', analysis)
            early.wait_for(lambda: set(JOINTS) <= set(joints_of(early)),
                           "every joint's predictions")
            # A reader that joins after all of them were published.
            late = JointWatcher(namespace)
            late.watch('analysis_node', analysis)
            late.wait_for(lambda: set(JOINTS) <= set(joints_of(late)),
                          "every joint's predictions, late")
    finally:
        early.close()
        if late is not None:
            late.close()
    assert all(status.message.split(':')[0] in JOINTS for status in late.predictions)
    for joint, pairs in joints_of(late).items():
        assert float(pairs['velocity_constant']) == joint_value(joint, 'velocity_constant')
        assert float(pairs['coulomb_friction']) == joint_value(joint, 'coulomb_friction')


# The sample path's accuracy at 100 Hz with velocities (test_analysis_node.py): Δ, T/2 [s].
SAMPLE_DECREMENT_TOL, SAMPLE_HALF_PERIOD_TOL = 1e-6, 1e-4
SAMPLE_TOLERANCE = dict(
    amplitude=10 * SAMPLE_DECREMENT_TOL, decrement=SAMPLE_DECREMENT_TOL,
    predicted_decrement=SAMPLE_DECREMENT_TOL, half_period=SAMPLE_HALF_PERIOD_TOL,
    t_start=SAMPLE_HALF_PERIOD_TOL, t_end=SAMPLE_HALF_PERIOD_TOL, input_angle=0.0)


def test_each_joints_sample_path_half_cycles_match_the_core(
        plant_node: StartNode, analysis_node: StartAnalysis, namespace: str,
        ros_domain_id: int, tmp_path: Path) -> None:
    del ros_domain_id  # requested for its environment (the private ROS_DOMAIN_ID)
    watcher = JointWatcher(namespace)
    isolation = isolation_args(namespace)
    try:
        with plant_node(*isolation, '--params-file', str(params_file(tmp_path))) as plant, \
                analysis_node(*isolation, '-p', 'source:=samples',
                              '-p', 'record:=false') as analysis:
            watcher.watch('plant_node', plant)
            watcher.watch('analysis_node', analysis)

            def ready() -> bool:
                status = watcher.analysis_status()
                return (watcher.commands_pub.get_subscription_count() >= 2
                        and set(JOINTS) <= watcher.described() and watcher.streams_matched()
                        and len(watcher.joint_states) >= 3 and status is not None
                        and status['source'] == 'samples')
            watcher.wait_for(ready, 'plant and analysis ready')
            origin = watcher.descriptions[0].time_origin_ns
            watcher.commands_pub.publish(Float64MultiArray(data=list(COMMAND)))
            watcher.wait_for(lambda: all(watcher.joint_events(j, 'input_change')
                                         for j in JOINTS), 'an input_change of each joint')
            change = {j: watcher.joint_events(j, 'input_change')[0].time for j in JOINTS}
            horizon = max(change.values()) + 6.0
            watcher.wait_for(lambda: watcher.stamps()[-1] > origin + round((horizon + 0.5) * NS),
                             'samples past the horizon')
            watcher.analysis_barrier()
    finally:
        watcher.close()
    for index, joint in enumerate(JOINTS):
        plant_ = core_run(joint, [(change[joint], COMMAND[index])], horizon + 0.5)
        expected = [row for row in expected_half_cycles(
            plant_.events, joint_value(joint, 'backlash_half_width'),
            lambda t, j=joint: joint_params(j))  # type: ignore[misc]
            if change[joint] <= row['t_start'] and row['t_end'] <= horizon]
        got = [m for m in watcher.joint_half_cycles(joint) if record_of(m)['t_end'] <= horizon]
        assert joint == 'wrist' or expected  # the wrist (C = 2) may stop without one
        assert joint != 'shoulder' or len(expected) >= 3  # K = 10, C = 0: it rings
        assert len(got) == len(expected), (joint, len(got), len(expected))
        for msg, want in zip(got, expected, strict=True):
            record = record_of(msg)
            for name, tolerance in SAMPLE_TOLERANCE.items():
                assert record[name] == pytest.approx(want[name], abs=tolerance), (joint, name)
