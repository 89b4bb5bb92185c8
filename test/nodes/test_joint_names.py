"""The analysis node refuses blank or equal joint names (motor_joint, load_joint): at start-up
with one error line, and at run time (SetParameters refuses, the old name stays)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from analysis_helpers import StartAnalysis
import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter

from servo_backlash.nodes.parameters import ANALYSIS_PARAMETERS

pytestmark = pytest.mark.ros


def exits_with_one_line(process: Any, word: str) -> str:
    code = process.wait()
    output = process.output()
    errors = [line for line in output.splitlines() if line.startswith('analysis_node: error:')]
    assert code == 2, output
    assert len(errors) == 1 and word in errors[0], output
    assert 'Traceback' not in output
    return str(errors[0])


@pytest.mark.parametrize(('arguments', 'word'), [
    (["load_joint:=' '"], "load_joint must not be empty or blank, got ' '"),
    (['motor_joint:=load'], "both are 'load'"),
    (['motor_joint:=j', 'load_joint:=j'], "both are 'j'"),
])
def test_blank_or_equal_joint_names_are_refused_at_start_up(
        analysis_node: StartAnalysis, tmp_path: Path, arguments: list[str],
        word: str) -> None:
    directory = tmp_path / 'rec'
    given = [part for argument in arguments for part in ('-p', argument)]
    with analysis_node(*given, '-p', f'output_dir:={directory}', clean=False) as process:
        exits_with_one_line(process, word)
    assert not directory.exists()


@pytest.mark.parametrize(('motor', 'load', 'reason'), [
    ('motor', 'load', None), ('a', 'b', None), ('load', 'load', "both are 'load'"),
    ('m', 'm', "both are 'm'")])
def test_check_joint_names(motor: str, load: str, reason: str | None) -> None:
    from servo_backlash.nodes.analysis_node import check_joint_names

    got = check_joint_names(motor, load)
    assert (got is None) if reason is None else (got is not None and reason in got)


@pytest.mark.parametrize('value', ['', ' ', '\t'])
def test_the_joint_specs_refuse_blank_names(value: str) -> None:
    specs = {spec.name: spec for spec in ANALYSIS_PARAMETERS}
    for name in ('motor_joint', 'load_joint'):
        reason = specs[name].check(value)
        assert reason is not None and f'{name} must not be empty or blank' in reason


@pytest.mark.parametrize(('change', 'word'), [
    ({'motor_joint': 'load'}, "both are 'load'"),
    ({'load_joint': 'motor'}, "both are 'motor'"),
    ({'load_joint': '  '}, 'must not be empty or blank'),
])
def test_blank_or_equal_joint_names_are_refused_at_run_time(
        ros_domain_id: int, tmp_path: Path, change: dict[str, str], word: str) -> None:
    """An analysis node in this process (no recording): SetParameters refuses the name and
    the old one stays."""
    del ros_domain_id  # requested for its private ROS_DOMAIN_ID
    from servo_backlash.nodes.analysis_node import ServoAnalysisNode

    context = Context()
    rclpy.init(context=context)
    try:
        node = ServoAnalysisNode(context=context, parameter_overrides=[
            Parameter('record', value=False), Parameter('output_dir', value=str(tmp_path))])
        try:
            (name, value), = change.items()
            (result,) = node.set_parameters([Parameter(name, value=value)])
            kept = node.get_parameter(name).value
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert not result.successful and word in result.reason
    assert kept == {'motor_joint': 'motor', 'load_joint': 'load'}[name]
