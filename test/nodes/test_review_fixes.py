"""Issue 13 review fixes in the nodes: the plant states its input_limit and θi in
plant_description (and publishes it again when input_limit changes, which the analysis does
not take as a model change), the plant waits for /clock when use_sim_time is set at run time
without one (state kept, no restart), and the analysis refuses blank or equal joint names.

Judges independent of the nodes: the messages are parsed by the test listeners
(test/nodes/conftest.py, analysis_helpers.py), the recording's Metadata records by the mcap
reader.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, TYPE_CHECKING

from analysis_helpers import recording_args, running, StartAnalysis, values, Watcher
from mcap.reader import make_reader
import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter

from servo_backlash.nodes.parameters import ANALYSIS_PARAMETERS

if TYPE_CHECKING:
    from conftest import MakeListener, NodeProcess, StartNode

pytestmark = pytest.mark.ros

LOG_TIMEOUT_S = 20.0
_count = iter(range(1, 1_000_000))


def own_namespace() -> str:
    return f'/review_fixes_{os.getpid()}_{next(_count)}'


def own_clock(namespace: str) -> list[str]:
    return ['-r', f'__ns:={namespace}', '-r', f'/clock:={namespace}/clock']


def log_lines(process: NodeProcess, text: str) -> list[str]:
    return [line for line in process.output().splitlines() if text in line]


# --- 1. plant_description states input_limit and θi -------------------------------------------
@pytest.mark.parametrize(('limit', 'initial', 'command', 'new_limit'), [
    (50.0, 0.5, 3.0, 20.0),
    (1000.0, -2.25, -7.5, 8.0),
])
def test_the_description_states_input_limit_and_input_angle(
        plant_node: StartNode, make_listener: MakeListener, limit: float, initial: float,
        command: float, new_limit: float) -> None:
    namespace = own_namespace()
    with plant_node(*own_clock(namespace), '-p', f'input_limit:={limit!r}',
                    '-p', f'initial_input_angle:={initial!r}',
                    '-p', f'initial_motor_angle:={initial!r}',
                    '-p', f'initial_load_angle:={initial!r}') as process:
        listener = make_listener(namespace, process)
        first = listener.wait_ready()
        listener.publish_input(command)
        listener.wait_for_event('input_change')
        (result,) = listener.set_parameters({'input_limit': new_limit})
        assert result.successful, result.reason
        listener.wait_for(lambda: len(listener.descriptions) >= 2, 'the description again')
        again = listener.descriptions[1]
        (result,) = listener.set_parameters({'coulomb_friction': 1.5})
        assert result.successful, result.reason
        listener.wait_for(lambda: len(listener.descriptions) >= 3, 'the new model')
        changed = listener.descriptions[2]
    assert (first.number('input_limit'), first.number('input_angle')) == (limit, initial)
    assert (again.number('input_limit'), again.number('input_angle')) == (new_limit, command)
    # input_limit is not part of the model: same parameter set, same time origin
    assert (again.parameter_set, again.time_origin_ns) == (
        first.parameter_set, first.time_origin_ns)
    assert again.number('coulomb_friction') == first.number('coulomb_friction')
    assert changed.parameter_set == first.parameter_set + 1
    assert changed.number('coulomb_friction') == 1.5
    assert changed.number('input_limit') == new_limit


def metadata_count(path: Path, name: str) -> int:
    with path.open('rb') as stream:
        return sum(record.name == name for record in make_reader(stream).iter_metadata())


def test_the_analysis_takes_a_new_input_limit_as_no_model_change(
        plant_node: StartNode, analysis_node: StartAnalysis, watcher: Watcher,
        tmp_path: Path) -> None:
    """The description published again for input_limit: no new predictions, no restart, no
    new model in the recording's Metadata; a model change after it is taken."""
    directory = tmp_path / 'rec'
    with running(plant_node, analysis_node, watcher, [],
                 recording_args(directory), 'events'):
        predictions = len(watcher.predictions)
        (result,) = watcher.set_plant_parameters({'input_limit': 20.0})
        assert result.successful, result.reason
        watcher.wait_for(lambda: len(watcher.descriptions) >= 2, 'the description again')
        watcher.analysis_barrier()
        watcher.barrier()
        after_limit = len(watcher.predictions)
        (result,) = watcher.set_plant_parameters({'coulomb_friction': 1.5})
        assert result.successful, result.reason
        watcher.wait_for(lambda: len(watcher.predictions) > after_limit, 'new predictions')
        watcher.analysis_barrier()
        watcher.wait_for(lambda: watcher.analysis_status() is not None, 'diagnostics')
        status = watcher.analysis_status()
    assert values(watcher.descriptions[1])['input_limit'] == '20.0'
    assert after_limit == predictions
    assert status is not None and status['plant_restarts'] == '0'
    assert metadata_count(directory / 'run.mcap', 'servo_backlash') == 2  # start + friction


# --- 6. use_sim_time set at run time without /clock -------------------------------------------
@pytest.mark.parametrize('rate', [500.0, 100.0])  # ticks of 2 ms, and polled between ticks
def test_use_sim_time_without_clock_keeps_the_state_and_never_restarts(
        plant_node: StartNode, make_listener: MakeListener, rate: float) -> None:
    namespace = own_namespace()
    with plant_node(*own_clock(namespace), '-p', f'publish_rate:={rate!r}') as process:
        listener = make_listener(namespace, process)
        first = listener.wait_ready()
        listener.publish_input(3.0)
        listener.wait_for_event('input_change')
        (result,) = listener.set_parameters({'use_sim_time': True})
        assert result.successful, result.reason
        listener.wait_for(lambda: bool(log_lines(process, 'waits for /clock')),
                          'the wait line', LOG_TIMEOUT_S)
        listener.publish_input(5.0)  # cannot be placed in time: rejected, state kept
        listener.wait_for(lambda: bool(log_lines(process, 'the clock is not valid yet')
                                       or log_lines(process, 'clock went back')),
                          'the rejection', LOG_TIMEOUT_S)
        assert log_lines(process, 'clock went back') == []
        (result,) = listener.set_parameters({'use_sim_time': False})
        assert result.successful, result.reason
        listener.publish_input(7.0)
        change = listener.wait_for_event('input_change', 2)
    assert log_lines(process, 'clock went back') == []
    assert listener.events_of('reset') == []
    assert {d.time_origin_ns for d in listener.descriptions} == {first.time_origin_ns}
    assert change.number('input_angle') == 7.0
    assert change.time > 0.0  # the old timeline goes on


# --- 5. joint names -----------------------------------------------------------------------------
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
