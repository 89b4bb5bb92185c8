"""NodeParameters (nodes/node_parameters.py): start-up and run-time checks on a node in this
process, with specs of its own; and an unknown start-up parameter stopping each real node (a
child process)."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from harness import started
import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
import yaml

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


# --- unknown parameters ------------------------------------------------------------------------
@pytest.mark.parametrize(('overrides', 'reason'), [
    ([Parameter('coulomb_frction', value=0.5)],
     "unknown parameter 'coulomb_frction' (did you mean 'coulomb_friction'?)"),
    ([Parameter('zzz', value=1), Parameter('use_sim_tme', value=True)],
     "unknown parameters 'use_sim_tme' (did you mean 'use_sim_time'?), 'zzz'"),
])
def test_an_unknown_start_up_parameter_is_refused_by_name(
        context: Context, overrides: list[Parameter], reason: str) -> None:
    with pytest.raises(StartupError) as refused:
        declared(context, overrides)
    assert str(refused.value) == reason


def test_the_parameters_rclpy_owns_stay_accepted(context: Context) -> None:
    node, parameters, _ = declared(context, [
        Parameter('use_sim_time', value=False),
        Parameter('start_type_description_service', value=False),
        Parameter('qos_overrides./joint_states.publisher.depth', value=10),
        Parameter('coulomb_friction', value=0.5)])
    try:
        assert parameters.values['coulomb_friction'] == 0.5
    finally:
        node.destroy_node()


NODE_PARAMETER = {'plant': 'coulomb_friction', 'analysis': 'noise_level'}
TYPO = {'plant': 'coulomb_frction', 'analysis': 'noise_levle'}
# (Should the node start after all, the analysis node must not leave a recording in the repo.)
NO_RECORDING = {'plant': [], 'analysis': ['-p', 'record:=false']}


def exits_with(node: str, ros_args: Sequence[str], ros_env: dict[str, str],
               log_dir: Path) -> tuple[int, list[str], str]:
    """Run ``node`` to its exit: its status, its error lines and all it wrote."""
    with started(node, ros_args, ros_env, log_dir, clean=False) as process:
        code = process.wait(60.0)
    output = process.output()
    return code, [line for line in output.splitlines()
                  if line.startswith(f'{node}_node: error:')], output


@pytest.mark.parametrize('node', ['plant', 'analysis'])
def test_a_typo_in_a_params_file_stops_the_node_with_one_line(
        node: str, ros_env: dict[str, str], tmp_path: Path) -> None:
    path = tmp_path / 'typo.yaml'
    name = NODE_PARAMETER[node]
    path.write_text(yaml.safe_dump({f'/**/servo_{node}': {'ros__parameters': {
        'use_sim_time': False, TYPO[node]: 0.5}}}))
    code, errors, output = exits_with(
        node, ['--params-file', str(path), *NO_RECORDING[node]], ros_env, tmp_path)
    assert code == 2, output
    assert errors == [f"{node}_node: error: unknown parameter '{TYPO[node]}' "
                      f"(did you mean '{name}'?)"], output
    assert 'Traceback' not in output


@pytest.mark.parametrize('node', ['plant', 'analysis'])
def test_an_unknown_dash_p_parameter_stops_the_node_with_one_line(
        node: str, ros_env: dict[str, str], tmp_path: Path) -> None:
    code, errors, output = exits_with(
        node, ['-p', 'use_sim_time:=false', '-p', 'no_such_parameter:=1', *NO_RECORDING[node]],
        ros_env, tmp_path)
    assert code == 2, output
    assert errors == [f"{node}_node: error: unknown parameter 'no_such_parameter'"], output
    assert 'Traceback' not in output
