"""The per-joint parameter model (nodes/joints.py) and the commands decoder, without ROS nodes."""

from __future__ import annotations

import math

import pytest
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from servo_backlash.nodes.joint_commands import ArrayCommandQueue, float64_array_from_cdr
from servo_backlash.nodes.joints import (
    build_joints,
    joint_names_reason,
    JOINT_SPECS,
    joint_specs,
    joints_reason,
    state_names,
)
from servo_backlash.nodes.parameters import PLANT_PARAMETERS, PLANT_PHYSICS

TOP = {spec.name: spec.default for spec in PLANT_PARAMETERS}


def test_every_physics_parameter_is_per_joint() -> None:
    names = {spec.name for spec in JOINT_SPECS}
    assert {spec.name for spec in PLANT_PHYSICS} <= names
    assert {'initial_motor_angle', 'initial_load_angle', 'initial_input_angle',
            'encoder_resolution', 'position_noise', 'noise_seed'} <= names
    assert 'publish_rate' not in names and 'joints' not in names


def test_joint_specs_default_to_the_top_level_and_seeds_differ() -> None:
    top = {**TOP, 'coulomb_friction': 0.7, 'noise_seed': 5}
    specs = {spec.name: spec for spec in joint_specs(('a', 'b'), top)}
    assert len(specs) == 2 * len(JOINT_SPECS)
    assert specs['a.coulomb_friction'].default == 0.7 == specs['b.coulomb_friction'].default
    assert (specs['a.noise_seed'].default, specs['b.noise_seed'].default) == (5, 6)
    assert specs['a.velocity_constant'].read_only is False
    assert specs['b.initial_load_angle'].read_only is True


@pytest.mark.parametrize(('joints', 'text'), [
    (('a', 'a'), "'a' is named twice"),
    (('a b',), "'a b' is not a joint name"),
    (('', ), "'' is not a joint name"),
    (('x', 'x_motor'), "'x_motor' is the joint_states name of the motor of 'x'"),
])
def test_bad_joint_names_are_refused(joints: tuple[str, ...], text: str) -> None:
    reason = joint_names_reason(joints)
    assert reason is not None and text in reason


def test_each_joint_is_checked_and_built_with_its_own_values() -> None:
    values = {**TOP}
    for spec in joint_specs(('a', 'b'), TOP):
        values[spec.name] = spec.default
    values['b.velocity_constant'] = 9.0
    joints = build_joints(values, ('a', 'b'))
    assert [j.plant.params.velocity_constant for j in joints] == [4.0, 9.0]
    assert joints_reason(values, ('a', 'b')) is None
    values['a.backlash_half_width'] = math.inf
    reason = joints_reason(values, ('a', 'b'))
    assert reason is not None and reason.startswith("joint 'a': backlash_half_width")
    assert state_names(('a', 'b')) == ('a', 'b', 'a_motor', 'b_motor')
    assert state_names(()) == ('motor', 'load')


def test_commands_data_is_read_whatever_the_layout() -> None:
    msg = Float64MultiArray(data=[1.0, -2.5, 3.25])
    assert float64_array_from_cdr(serialize_message(msg)) == (1.0, -2.5, 3.25)
    msg.layout.dim = [MultiArrayDimension(label='joints', size=3, stride=3),
                      MultiArrayDimension(label='x', size=1, stride=1)]
    msg.layout.data_offset = 7
    assert float64_array_from_cdr(serialize_message(msg)) == (1.0, -2.5, 3.25)
    assert float64_array_from_cdr(serialize_message(Float64MultiArray())) == ()
    data = serialize_message(msg)
    assert float64_array_from_cdr(data[:-3]) is None
    assert float64_array_from_cdr(b'\x07\x01\x00\x00') is None


class _Intake:
    def __init__(self, messages: list[bytes]) -> None:
        self.messages = messages

    def take(self, max_count: int | None = None) -> list[tuple[bytes, int]]:
        out, self.messages = self.messages, []
        return [(data, 0) for data in out]


class _Logger:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def warning(self, text: str) -> None:
        self.lines.append(text)


def test_bad_commands_are_rejected_whole() -> None:
    cdr = [serialize_message(Float64MultiArray(data=values)) for values in (
        [1.0, 2.0], [1.0, math.nan, 2.0], [1.0, 2.0, 2e3], [1.0, 2.0, 3.0])]
    applied: list[tuple[tuple[float, ...], int]] = []
    logger = _Logger()
    queue = ArrayCommandQueue(
        _Intake([*cdr, b'\x00\x01\x00\x00\x01']), logger, lambda: 1000, lambda: 1.0,
        lambda: 0, lambda values, ns: applied.append((tuple(values), ns)), 1000.0, 3)
    queue.take(1000)
    assert [values for values, _ in applied] == [(1.0, 2.0, 3.0)]
    assert (queue.accepted, queue.rejected) == (1, 4)
    assert logger.lines[0] == 'rejected a commands message whole: 2 values for 3 joints'
    assert len(logger.lines) == 1  # at most once a second


def test_recorded_events_and_descriptions_name_their_joint() -> None:
    from servo_backlash.core.model.params import PlantParams
    from servo_backlash.core.model.plant import Plant
    from servo_backlash.nodes.messages import description_status, event_cdr
    from servo_backlash.recording.events import events_from_records

    plant = Plant(PlantParams(4.0, 1.0, 2.5, 1.0))
    plant.set_input(1.0)
    event = plant.pop_events()[0]
    origin = 10 * 1_000_000_000
    events = [(1, event_cdr(event, origin, 'a')), (2, event_cdr(event, origin, 'b')),
              (3, event_cdr(event, origin))]
    descriptions = [
        (0, serialize_message(description_status(plant.params, origin, 0, joint=name)))
        for name in ('a', 'b', None)]
    recorded = events_from_records(events, descriptions)
    assert recorded.joints == ('a', 'b', None)
    assert recorded.joint_names == ('a', 'b')
    b = recorded.of_joint('b')
    assert [log for log, _ in b.events] == [2] and b.origins == (origin,)
    assert [d.joint for _, d in b.descriptions] == ['b']
    single = recorded.of_joint(None)
    assert [log for log, _ in single.events] == [3]
    assert [d.joint for _, d in single.descriptions] == [None]
