"""``servo-backlash param get|set|list``: VALUE read as ``ros2 param set`` reads it, and the
commands against a real plant node (a child process), judged by the plant's own account of
its model (its latched ``plant_description``) as well as by what the command prints."""

from __future__ import annotations

from pathlib import Path
import time
from typing import Any

from cli_run import run_cli
from diagnostic_msgs.msg import DiagnosticStatus
import harness
from harness import Observer
import pytest
from rcl_interfaces.msg import ParameterType, ParameterValue

from servo_backlash.cli.main import build_parser, CliError, main
from servo_backlash.cli.param import format_value, parse_value
from servo_backlash.launching.processes import ros_environment
from servo_backlash.nodes.interface import LATCHED
from servo_backlash.nodes.messages import plant_description
from servo_backlash.nodes.parameters import PLANT_PARAMETERS

TIMEOUT_S = 30.0


# --- VALUE ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(('text', 'field', 'type_', 'expected'), [
    ('1.5', 'double_value', ParameterType.PARAMETER_DOUBLE, 1.5),
    ('-1e-3', 'double_value', ParameterType.PARAMETER_DOUBLE, -0.001),
    ('3', 'integer_value', ParameterType.PARAMETER_INTEGER, 3),
    ('true', 'bool_value', ParameterType.PARAMETER_BOOL, True),
    ('False', 'bool_value', ParameterType.PARAMETER_BOOL, False),
    ('auto', 'string_value', ParameterType.PARAMETER_STRING, 'auto'),
    ("'1.0'", 'string_value', ParameterType.PARAMETER_STRING, '1.0'),
    ('', 'string_value', ParameterType.PARAMETER_STRING, ''),
    ('a: b: c', 'string_value', ParameterType.PARAMETER_STRING, 'a: b: c'),  # not YAML
    ('{a: 1}', 'string_value', ParameterType.PARAMETER_STRING, '{a: 1}'),
    ('2024-01-01', 'string_value', ParameterType.PARAMETER_STRING, '2024-01-01'),
    ('[a, /b]', 'string_array_value', ParameterType.PARAMETER_STRING_ARRAY, ['a', '/b']),
    ('[1, 2]', 'integer_array_value', ParameterType.PARAMETER_INTEGER_ARRAY, [1, 2]),
    ('[0.5, 2.0]', 'double_array_value', ParameterType.PARAMETER_DOUBLE_ARRAY, [0.5, 2.0]),
    ('[true, false]', 'bool_array_value', ParameterType.PARAMETER_BOOL_ARRAY, [True, False]),
    ('[1, a]', 'string_value', ParameterType.PARAMETER_STRING, '[1, a]'),  # mixed
])
def test_values_are_read_as_ros2_param_set_reads_them(
        text: str, field: str, type_: int, expected: Any) -> None:
    value = parse_value(text)
    assert value.type == type_
    got = getattr(value, field)
    assert (list(got) if isinstance(expected, list) else got) == expected


def test_an_integer_beyond_64_bits_is_refused() -> None:
    with pytest.raises(CliError, match=r"^VALUE '18446744073709551616': beyond the 64-bit"):
        parse_value(str(2**64))


@pytest.mark.parametrize(('value', 'text'), [
    (ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=2.5), '2.5 (double)'),
    (ParameterValue(type=ParameterType.PARAMETER_STRING, string_value='auto'),
     'auto (string)'),
    (ParameterValue(type=ParameterType.PARAMETER_STRING, string_value='true'),
     "'true' (string)"),
    (ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=''), "'' (string)"),
    (ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=True), 'true (bool)'),
    (ParameterValue(type=ParameterType.PARAMETER_STRING_ARRAY, string_array_value=['a', 'b']),
     '[a, b] (string_array)'),
    (ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[1.0]),
     '[1.0] (double_array)'),
])
def test_values_print_as_yaml_that_set_takes_back(value: ParameterValue, text: str) -> None:
    assert format_value(value) == text
    again = parse_value(text.rsplit(' (', 1)[0])
    assert (again.type, format_value(again)) == (value.type, text)


@pytest.mark.parametrize(('argv', 'verb', 'value'), [
    (['param', 'set', '/servo/servo_plant', 'coulomb_friction', '-1'], 'set', '-1'),
    (['param', 'set', 'servo_plant', 'x', '-1e3', '--ns', '/servo'], 'set', '-1e3'),
    (['param', 'get', 'servo_plant', 'x'], 'get', None),
    (['param', 'list', 'servo_plant'], 'list', None),
])
def test_the_verbs_parse(argv: list[str], verb: str, value: str | None) -> None:
    args = build_parser('param').parse_args(argv)
    assert (args.verb, getattr(args, 'value', None)) == (verb, value)


@pytest.mark.parametrize(('argv', 'message'), [
    (['param'], 'the following arguments are required: VERB'),
    (['param', 'get', '/servo/servo_plant'], 'the following arguments are required: NAME'),
    (['param', 'set', '/n', 'x', str(2**64)], "VALUE '18446744073709551616': beyond"),
])
def test_bad_arguments_are_one_line(capsys: pytest.CaptureFixture[str], argv: list[str],
                                    message: str) -> None:
    code, out, err = run_cli(capsys, argv)
    assert (code, out) == (2, '')
    assert err.startswith('servo-backlash') and message in err and err.count('\n') == 1, err


# --- against a running plant ---------------------------------------------------------------------
class Descriptions(Observer):
    """The plant's latched plant_description messages (``PlantDescription``): read
    by the package's parser, not ``record_plant``'s, as this test judges the plant by it."""

    def __init__(self, namespace: str) -> None:
        self.descriptions: list[Any] = []
        super().__init__('param_test_listener', namespace, TIMEOUT_S)

    def _setup(self) -> None:
        super()._setup()
        self.record(DiagnosticStatus, 'plant_description', self.descriptions, LATCHED,
                    plant_description)


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(['param', *argv, '--timeout', str(TIMEOUT_S)])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.ros
def test_param_sets_gets_and_lists_on_a_running_plant(
        capsys: pytest.CaptureFixture[str], ros_domain_id: int, tmp_path: Path) -> None:
    node = '/servo/servo_plant'
    with harness.started('plant', ['-r', '__ns:=/servo'], ros_environment(ros_domain_id),
                         tmp_path) as plant, Descriptions('/servo') as listener:
        listener.watch('the plant', plant)
        listener.wait_for(lambda: bool(listener.descriptions), 'the plant_description')
        first = listener.descriptions[-1]
        assert first.params.coulomb_friction == 2.5 and first.parameter_set == 0

        assert run(capsys, 'set', node, 'coulomb_friction', '1.5') == (
            0, f'coulomb_friction = 1.5 (double) on {node} (was 2.5)\n', '')
        listener.wait_for(lambda: listener.descriptions[-1].parameter_set == 1, 'the new model')
        assert listener.descriptions[-1].params.coulomb_friction == 1.5
        assert run(capsys, 'get', 'servo_plant', 'coulomb_friction', '--ns', '/servo') == (
            0, 'coulomb_friction = 1.5 (double)\n', '')

        # An integer for a double is that double (the node's rule); the node holds 2.0.
        assert run(capsys, 'set', node, 'coulomb_friction', '2') == (
            0, f'coulomb_friction = 2.0 (double) on {node} (was 1.5)\n', '')
        listener.wait_for(lambda: listener.descriptions[-1].parameter_set == 2, 'the second model')

        code, out, err = run(capsys, 'set', node, 'coulomb_friction', '-1.0')
        assert (code, out) == (1, '')
        refused = f'servo-backlash: error: {node} refused coulomb_friction = -1.0 (double): '
        assert err.startswith(refused) and err.count('\n') == 1, err
        assert 'coulomb_friction' in err[len(refused):], err  # the node's reason names it
        assert run(capsys, 'get', node, 'coulomb_friction') == (
            0, 'coulomb_friction = 2.0 (double)\n', '')

        code, out, err = run(capsys, 'get', node, 'coulomb_frction')
        assert (code, out) == (2, '')
        assert err == (f"servo-backlash: error: {node} has no parameter 'coulomb_frction' "
                       "(did you mean 'coulomb_friction'?)\n")

        code, out, err = run(capsys, 'list', node)
        assert (code, err) == (0, '')
        names = out.splitlines()
        assert names == sorted(names)
        assert set(names) >= {spec.name for spec in PLANT_PARAMETERS} | {'use_sim_time'}
        # The refusal changed nothing: no model change came after the second one.
        assert [d.parameter_set for d in listener.descriptions][-1] == 2


@pytest.mark.ros
def test_no_node_is_one_line_after_the_timeout(capsys: pytest.CaptureFixture[str],
                                               ros_domain_id: int) -> None:
    del ros_domain_id  # requested for the private domain: no node answers there
    started = time.monotonic()
    code = main(['param', 'get', '/nobody/servo_plant', 'x', '--timeout', '2'])
    elapsed = time.monotonic() - started
    out, err = capsys.readouterr()
    assert (code, out) == (2, '')
    assert err == ('servo-backlash: error: no node /nobody/servo_plant answering on '
                   '/nobody/servo_plant/get_parameters within 2 s: is it running, in this '
                   'ROS_DOMAIN_ID?\n')
    assert 2.0 <= elapsed < 12.0


@pytest.mark.parametrize(('argv', 'message'), [
    (['param', 'get', 'bad name', 'x'], "servo-backlash: error: NODE 'bad name': "),
    (['param', 'list', 'servo_plant', '--ns', 'a b'], "servo-backlash: error: --ns 'a b': "),
])
@pytest.mark.ros
def test_bad_names_are_one_line(capsys: pytest.CaptureFixture[str], ros_domain_id: int,
                                argv: list[str], message: str) -> None:
    del ros_domain_id  # (the caller node starts before the node name is resolved)
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert out == '' and err.startswith(message) and err.count('\n') == 1, err
