"""NodeParameters (nodes/node_parameters.py): start-up and run-time checks on a node in this
process, with specs of its own."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from servo_backlash.nodes.node_parameters import NodeParameters, physics_reason
from servo_backlash.nodes.parameters import ParamSpec, PLANT_PHYSICS
from servo_backlash.nodes.runner import StartupError

pytestmark = pytest.mark.ros  # starts a ROS participant (make test-fast leaves it out)

SPECS = PLANT_PHYSICS + (
    ParamSpec('label', 'a', '', '', 'A label.', non_empty=True),
    ParamSpec('rate', 10.0, 'Hz', '', 'A start-up rate.', minimum=1.0, read_only=True),
)


def check(values: dict[str, Any]) -> str | None:
    return 'label must not be forbidden' if values['label'] == 'forbidden' else (
        physics_reason(values))


@pytest.fixture
def context(ros_domain_id: int) -> Iterator[Context]:
    del ros_domain_id  # for its private ROS_DOMAIN_ID
    context = Context()
    rclpy.init(context=context)
    yield context
    rclpy.try_shutdown(context=context)


def declared(context: Context, overrides: Sequence[Parameter] = ()
             ) -> tuple[Node, NodeParameters, list[set[str]]]:
    node = rclpy.create_node('node_parameters_test', context=context,
                             parameter_overrides=list(overrides))
    changes: list[set[str]] = []
    try:
        return node, NodeParameters(node, SPECS, check, changes.append), changes
    except BaseException:
        node.destroy_node()
        raise


def test_start_up_values_checked_and_integers_are_doubles(context: Context) -> None:
    node, parameters, _ = declared(context, [Parameter('velocity_constant', value=2)])
    try:
        assert parameters.values['velocity_constant'] == 2.0
        assert isinstance(parameters.values['velocity_constant'], float)
        assert parameters.values['label'] == 'a'
    finally:
        node.destroy_node()


@pytest.mark.parametrize(('override', 'reason'), [
    (Parameter('label', value=' '), 'label must not be empty or blank'),
    (Parameter('label', value='forbidden'), 'label must not be forbidden'),
    (Parameter('rate', value=0.5), 'rate'),
])
def test_a_bad_start_up_value_is_one_line(
        context: Context, override: Parameter, reason: str) -> None:
    with pytest.raises(StartupError, match=reason):
        declared(context, [override])


def test_run_time_changes_are_vetoed_with_the_reason_or_applied(context: Context) -> None:
    node, parameters, changes = declared(context)
    try:
        (result,) = node.set_parameters([Parameter('label', value=' ')])
        assert not result.successful and 'must not be empty' in result.reason
        result = node.set_parameters_atomically([
            Parameter('velocity_constant', value=3), Parameter('label', value='forbidden')])
        assert not result.successful and result.reason == 'label must not be forbidden'
        assert (parameters.values['velocity_constant'], parameters.values['label']) == (
            4.0, 'a')
        (result,) = node.set_parameters([Parameter('rate', value=20.0)])
        assert not result.successful  # read-only: rclpy refuses it
        assert changes == []
        result = node.set_parameters_atomically([
            Parameter('velocity_constant', value=3), Parameter('label', value='b')])
        assert result.successful
        assert parameters.values['velocity_constant'] == 3.0
        assert node.get_parameter('velocity_constant').value == 3.0
        assert parameters.values['label'] == 'b'
        assert changes == [{'velocity_constant', 'label'}]
    finally:
        node.destroy_node()
