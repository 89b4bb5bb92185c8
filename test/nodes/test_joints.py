"""A plant with ``joints``: three servos with their own parameters in one node (a child
process), commanded on ``commands``, observed over DDS.

The reference of every joint's samples and events is the offline core of that joint's model
driven by the inputs the node's own ``input_change`` events of that joint state, at their
instants.
"""

from __future__ import annotations

from collections.abc import Sequence
import functools
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
import yaml

from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import Plant, PlantState
from servo_backlash.core.model.trajectory import applied_inputs
from servo_backlash.nodes.joints import JOINT_SPECS, PHYSICS_NAMES
from servo_backlash.recording.analyze import AnalysisError, analyze_recording, AnalyzeOptions
from servo_backlash.recording.load import RecordingOptions

if TYPE_CHECKING:
    from analysis_helpers import StartAnalysis
    from conftest import RunNode, Sample, StartNode
    from harness import Description, EventRecord

from analysis_helpers import expected_half_cycles
from conftest import Listener, RELIABLE
from harness import fresh_namespace, own_clock

pytestmark = pytest.mark.ros

NS = 1_000_000_000
JOINTS = ('shoulder', 'elbow', 'wrist')
TOP = {'coulomb_friction': 1.0, 'backlash_half_width': 0.5, 'publish_clock': True,
       'time_scale': 10.0, 'publish_rate': 100.0}
OVERRIDES = {
    'shoulder': {'velocity_constant': 10.0, 'coulomb_friction': 0.0},
    'elbow': {'motor_time_constant': 0.5, 'backlash_half_width': 0.2,
              'initial_input_angle': 0.25},
    'wrist': {'coulomb_friction': 2.0, 'initial_motor_angle': 0.3},
}


def params_file(tmp_path: Path, joints: Sequence[str] = JOINTS) -> Path:
    """A params file with the joints' overrides as nested maps under their names."""
    path = tmp_path / 'arm.yaml'
    section = {**TOP, 'joints': list(joints), **{j: OVERRIDES[j] for j in joints}}
    path.write_text(yaml.safe_dump({'/**/servo_plant': {'ros__parameters': section}}))
    return path


def joint_value(joint: str, name: str) -> float:
    """What the node should take: the joint's override, else the top level, else the spec."""
    default = {spec.name: spec.default for spec in JOINT_SPECS}[name]
    return float(OVERRIDES[joint].get(name, TOP.get(name, default)))  # type: ignore[arg-type]


def joint_params(joint: str) -> PlantParams:
    return PlantParams(**{name: joint_value(joint, name) for name in PHYSICS_NAMES})


def params_at(joint: str, time: float) -> PlantParams:
    del time  # one model for the whole run
    return joint_params(joint)


class JointListener(Listener):
    """The plant's Listener with a ``commands`` publisher instead of input_angle's."""

    def _setup(self) -> None:
        super()._setup()
        self.commands_pub = self.node.create_publisher(Float64MultiArray, 'commands', RELIABLE)

    def matched(self, samples: bool = True) -> bool:
        return (self.commands_pub.get_subscription_count() > 0
                and self.streams_matched(samples))

    def command(self, values: Sequence[float]) -> None:
        self.commands_pub.publish(Float64MultiArray(data=list(values)))

    def joint_events(self, joint: str, kind: str | None = None) -> list[EventRecord]:
        return [e for e in list(self.events) if e.values.get('joint') == joint
                and (kind is None or e.kind == kind)]

    def joint_descriptions(self, joint: str) -> list[Description]:
        return [d for d in list(self.descriptions) if d.values.get('joint') == joint]


def replay_joint(joint: str, changes: Sequence[tuple[float, float]],
                 times: Sequence[float]) -> list[tuple[float, float]]:
    """(θm, θo) of the joint's model at ``times`` with the inputs ``changes`` (time, θi)."""
    plant = Plant(joint_params(joint), PlantState(
        motor_angle=joint_value(joint, 'initial_motor_angle'),
        load_angle=joint_value(joint, 'initial_load_angle'),
        input_angle=joint_value(joint, 'initial_input_angle')))
    pending = list(changes)
    out = []
    for t in times:
        while pending and pending[0][0] <= t:
            at, value = pending.pop(0)
            plant.advance(at)
            plant.set_input(value)
        state = plant.advance(t)
        out.append((state.motor_angle, state.load_angle))
    return out


def test_three_joints_follow_their_own_models_and_commands(
        plant_node: StartNode, ros_domain_id: int, tmp_path: Path) -> None:
    namespace = fresh_namespace()
    with plant_node(*own_clock(namespace), '--params-file', str(params_file(tmp_path))
                    ) as process:
        listener = JointListener(namespace, process)
        try:
            listener.wait_for(lambda: all(listener.joint_descriptions(j) for j in JOINTS)
                              and listener.matched() and len(listener.samples) >= 3,
                              'the three joints described and the topics matched')
            for joint in JOINTS:  # each joint's own model, in force since t = 0
                description = listener.joint_descriptions(joint)[0]
                for name in PHYSICS_NAMES:
                    assert description.number(name) == joint_value(joint, name), (joint, name)
                assert description.parameter_set == 0
                assert description.number('input_angle') == joint_value(
                    joint, 'initial_input_angle')
            origin = listener.joint_descriptions(JOINTS[0])[0].time_origin_ns
            listener.command([1.0, 2.0, -1.5])
            listener.wait_for(lambda: all(listener.joint_events(j, 'input_change')
                                          for j in JOINTS), 'an input_change of each joint')
            # Rejected whole, changing nothing: a wrong length, a NaN.
            listener.command([3.0, 3.0])
            listener.command([3.0, math.nan, 3.0])
            listener.wait_for_diagnostics(
                lambda d: d.get('inputs_rejected') == '2' and d.get('inputs_accepted') == '1',
                'two rejected commands and one accepted')
            assert 'rejected a commands message whole: 2 values for 3 joints' in (
                process.output())
            # A joint's parameter at run time: that joint's change alone.
            results = listener.set_parameters({'elbow.coulomb_friction': 0.5})
            assert results[0].successful, results[0].reason
            listener.wait_for(lambda: len(listener.joint_descriptions('elbow')) >= 2,
                              "elbow's new description")
            refused = listener.set_parameters({'velocity_constant': 5.0,
                                               'wrist.velocity_constant': -1.0})
            assert not refused[0].successful
            assert 'set it per joint (shoulder.velocity_constant)' in refused[0].reason
            assert not refused[1].successful and 'wrist.velocity_constant' in refused[1].reason
            change_ns = round(listener.joint_events('elbow', 'parameter_change')[0].time * NS)
            listener.wait_for(lambda: listener.samples[-1].stamp_ns > origin + change_ns
                              + 2 * NS, '2 s of samples after the change')
        finally:
            listener.close()
    assert [e.values['joint'] for e in listener.events if e.kind == 'parameter_change'] == [
        'elbow']
    elbow = listener.joint_descriptions('elbow')[-1]
    assert elbow.parameter_set == 1 and elbow.number('coulomb_friction') == 0.5
    assert [len(listener.joint_descriptions(j)) for j in JOINTS] == [1, 2, 1]
    for joint in JOINTS:
        assert len(listener.joint_events(joint, 'input_change')) == 1  # the bad ones: none
        assert all('joint' in e.values for e in listener.events)
    samples: list[Sample] = list(listener.samples)
    names = (*JOINTS, *(j + '_motor' for j in JOINTS))
    assert all(sample.name == names for sample in samples)
    times = [(s.stamp_ns - origin) / NS for s in samples]
    change_time = listener.joint_events('elbow', 'parameter_change')[0].time
    assert sum(t > change_time for t in times) >= 150  # 2 s at 100 Hz
    for index, joint in enumerate(JOINTS):
        changes = [(e.time, e.number('input_angle'))
                   for e in listener.joint_events(joint, 'input_change')]
        before = [t for t in times if t <= change_time] if joint == 'elbow' else times
        expected = replay_joint(joint, changes, before)
        for sample, (motor, load) in zip(samples, expected, strict=False):
            assert sample.position[index] == pytest.approx(load, abs=1e-9, rel=0.0)
            assert sample.position[index + 3] == pytest.approx(motor, abs=1e-9, rel=0.0)
            assert len(sample.velocity) == len(sample.effort) == 6
    # After its change the elbow follows the new friction: the core with the change applied.
    plant = Plant(joint_params('elbow'), PlantState(
        input_angle=joint_value('elbow', 'initial_input_angle')))
    elbow_change = listener.joint_events('elbow', 'input_change')[0]
    plant.advance(elbow_change.time)
    plant.set_input(elbow_change.number('input_angle'))
    plant.advance(change_time)
    plant.set_params(PlantParams(**{**joint_params('elbow').as_dict(), 'coulomb_friction': 0.5}))
    for sample, t in zip(samples, times, strict=True):
        if t > change_time:
            state = plant.advance(t)
            assert sample.position[1] == pytest.approx(state.load_angle, abs=1e-9, rel=0.0)


@pytest.mark.parametrize(('arguments', 'text'), [
    (['-p', 'joints:=[a, b]', '-p', 'b.coulomb_frction:=1.0'],
     "unknown parameter 'b.coulomb_frction' (did you mean 'b.coulomb_friction'?)"),
    (['-p', 'joints:=[a, a]'], "joints: 'a' is named twice"),
    (['-p', 'joints:=[a, b]', '-p', 'b.velocity_constant:=-2.0'],
     'Parameter b.velocity_constant out of range'),
    (['-p', 'joints:=[a]', '-p', 'a.initial_load_angle:=3.0'],
     "joint 'a': initial_load_angle = 3.0 rad does not fit"),
    (['-p', 'a.velocity_constant:=2.0'], "unknown parameter 'a.velocity_constant'"),
])
def test_bad_joint_parameters_exit_with_one_line(
        run_plant_node: RunNode, arguments: list[str], text: str) -> None:
    completed = run_plant_node(*arguments)
    assert completed.returncode != 0
    assert text in completed.stderr, completed.stderr
    assert 'Traceback' not in completed.stderr


class TrajectoryListener(JointListener):
    """A JointListener that also publishes joint_trajectory."""

    def _setup(self) -> None:
        super()._setup()
        self.trajectory_pub = self.node.create_publisher(
            JointTrajectory, 'joint_trajectory', RELIABLE)

    def matched(self, samples: bool = True) -> bool:
        return (super().matched(samples)
                and self.trajectory_pub.get_subscription_count() > 0)

    def trajectory(self, names: Sequence[str], points: Sequence[tuple[float, Sequence[float]]],
                   velocities: bool = False) -> None:
        msg = JointTrajectory(joint_names=list(names))
        for at, positions in points:
            point = JointTrajectoryPoint(positions=list(positions))
            point.time_from_start.sec, nanosec = divmod(round(at * NS), NS)
            point.time_from_start.nanosec = nanosec
            if velocities:
                point.velocities = [0.0] * len(positions)
            msg.points.append(point)
        self.trajectory_pub.publish(msg)


def expected_samples(event: EventRecord, origin: int, points: Sequence[tuple[float, float]],
                     until: float) -> list[tuple[float, float]]:
    """The inputs a controller applies: every 1/command_rate on the grid from the start, the
    linear interpolation from the start value through ``points`` (time [s], θi), then the last
    point (computed here with numpy, independently of the node's code)."""
    period = int(event.values['period_ns'])
    active = int(event.values['active_ns']) - origin
    start = int(event.values['start_ns']) - origin
    times = [0.0] + [t for t, _ in points]
    values = [event.number('input_angle')] + [v for _, v in points]
    k = -(-active // period)
    out = []
    while k * period / NS <= until:
        rel = (k * period - start) / NS
        out.append((k * period / NS, float(np.interp(rel, times, values))))
        if rel >= times[-1]:
            break
        k += 1
    return out


def test_a_trajectory_is_sampled_on_the_grid_and_bad_ones_change_nothing(
        plant_node: StartNode, ros_domain_id: int, tmp_path: Path) -> None:
    namespace = fresh_namespace()
    with plant_node(*own_clock(namespace), '--params-file', str(params_file(tmp_path)),
                    '-p', 'command_rate:=50.0') as process:
        listener = TrajectoryListener(namespace, process)
        try:
            listener.wait_for(lambda: all(listener.joint_descriptions(j) for j in JOINTS)
                              and listener.matched() and len(listener.samples) >= 3,
                              'the plant to be discovered')
            origin = listener.joint_descriptions(JOINTS[0])[0].time_origin_ns
            listener.trajectory(['elbow', 'shoulder'], [(0.5, [1.0, 2.0]), (1.0, [0.0, 2.0])],
                                velocities=True)
            listener.wait_for(lambda: len(listener.joint_events('shoulder', 'trajectory')) == 1
                              and len(listener.joint_events('elbow', 'trajectory')) == 1,
                              'the trajectory events')
            listener.trajectory(['elbow', 'hand'], [(0.5, [1.0, 2.0])])
            listener.trajectory(['elbow'], [(0.5, [1.0]), (0.5, [2.0])])
            listener.trajectory(['elbow'], [(0.5, [1.0, 2.0])])
            listener.wait_for_diagnostics(
                lambda d: d.get('inputs_rejected') == '3' and d.get('inputs_accepted') == '1',
                'three rejected trajectories')
            start = listener.joint_events('elbow', 'trajectory')[0].time
            listener.wait_for(lambda: listener.samples[-1].stamp_ns > origin + round(
                (start + 2.5) * NS), '1.5 s after the trajectory ended')
        finally:
            listener.close()
    output = process.output()
    assert "rejected a joint_trajectory whole: unknown joint 'hand'" in output
    assert 'velocities are not used (linear interpolation of the positions only)' in output
    assert output.count('are not used') == 1
    assert not listener.events_of('input_change')  # the samples are in the trajectory event
    assert not listener.joint_events('wrist')
    samples: list[Sample] = list(listener.samples)
    times = [(s.stamp_ns - origin) / NS for s in samples]
    for index, joint, points in ((0, 'shoulder', [(0.5, 2.0), (1.0, 2.0)]),
                                 (1, 'elbow', [(0.5, 1.0), (1.0, 0.0)])):
        event = listener.joint_events(joint, 'trajectory')[0]
        assert event.values['period_ns'] == str(NS // 50)
        changes = expected_samples(event, origin, points, times[-1])
        assert changes[-1][1] == points[-1][1] and len(changes) == 51  # 1 s at 50 Hz, + 1
        reconstructed = applied_inputs(
            [(e.kind, e.values) for e in listener.joint_events(joint)], origin)
        assert len(reconstructed) == len(changes)
        assert np.allclose(reconstructed, changes, atol=1e-12, rtol=0.0)
        expected = replay_joint(joint, changes, times)
        for sample, (motor, load) in zip(samples, expected, strict=True):
            assert sample.position[index] == pytest.approx(load, abs=1e-9, rel=0.0)
            assert sample.position[index + 3] == pytest.approx(motor, abs=1e-9, rel=0.0)


def test_analyze_joint_takes_that_joints_angles_events_and_model(
        plant_node: StartNode, analysis_node: StartAnalysis, ros_domain_id: int,
        tmp_path: Path) -> None:
    """The recording of a two-joint run analysed per joint: the half cycles of each joint are
    those of the offline core of that joint's model and input."""
    namespace = fresh_namespace()
    isolation = [*own_clock(namespace), '-r', f'/diagnostics:={namespace}/diagnostics']
    directory = tmp_path / 'rec'
    joints = ('shoulder', 'elbow')
    with plant_node(*isolation, '--params-file', str(params_file(tmp_path, joints))) as plant, \
            analysis_node(*isolation, '-p', 'use_sim_time:=true',
                          '-p', f'output_dir:={directory}', '-p', 'file_name:=run.mcap'):
        listener = JointListener(namespace, plant)
        try:
            listener.wait_for(lambda: all(listener.joint_descriptions(j) for j in joints)
                              and listener.matched() and len(listener.samples) >= 3,
                              'the plant to be discovered')
            listener.wait_for(lambda: listener.node.count_subscribers(
                listener.name('events')) >= 2, 'the recorder')
            listener.command([2.0, 1.0])
            listener.wait_for(lambda: len(listener.joint_events('shoulder', 'reversal')) >= 4
                              and len(listener.joint_events('elbow', 'stick')) >= 1,
                              'half cycles of both joints')
        finally:
            listener.close()
    path = directory / 'run.mcap'
    with pytest.raises(AnalysisError, match='has the joints shoulder, elbow: name one'):
        analyze_recording(path, AnalyzeOptions(recording=RecordingOptions(
            joint_names=('shoulder_motor', 'shoulder'))))
    with pytest.raises(AnalysisError, match="no joint 'hand' in this recording"):
        analyze_recording(path, AnalyzeOptions(recording=RecordingOptions(
            joint='hand', joint_names=('shoulder_motor', 'shoulder'))))
    for joint, value in zip(joints, (2.0, 1.0), strict=True):
        analysis = analyze_recording(path, AnalyzeOptions(recording=RecordingOptions(
            joint=joint, joint_names=(f'{joint}_motor', joint)), source='events'))
        change = listener.joint_events(joint, 'input_change')[0].time
        plant_ = Plant(joint_params(joint), PlantState(
            motor_angle=joint_value(joint, 'initial_motor_angle'),
            input_angle=joint_value(joint, 'initial_input_angle')))
        plant_.run_until(change)
        plant_.set_input(value)
        end = listener.joint_events(joint)[-1].time
        plant_.run_until(end)
        expected = expected_half_cycles(plant_.events, joint_value(joint, 'backlash_half_width'),
                                        functools.partial(params_at, joint))
        found = analysis.half_cycles
        assert analysis.params == joint_params(joint)
        assert len(expected) - 1 <= len(found) <= len(expected), joint
        assert joint != 'shoulder' or len(found) >= 3  # K = 10, C = 0: it rings
        for got, want in zip(found, expected, strict=False):
            doc = got.as_dict()
            for name in ('amplitude', 'decrement', 'half_period'):
                assert float(doc[name]) == pytest.approx(  # type: ignore[arg-type]
                    want[name], abs=1e-9), (joint, name)
