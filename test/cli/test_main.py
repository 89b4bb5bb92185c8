"""``servo-backlash``'s entry point: a named subcommand builds only its own module's parser."""

from __future__ import annotations

import argparse
import sys

import pytest

from servo_backlash.cli.main import build_parser, main, MODULE_OF, SUBCOMMANDS


def subcommands(parser: argparse.ArgumentParser) -> set[str]:
    action, = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return set(action.choices)


@pytest.mark.parametrize(('name', 'module'), sorted(MODULE_OF.items()))
def test_each_shortcut_names_the_module_that_registers_it(name: str, module: str) -> None:
    assert module in SUBCOMMANDS
    assert name in subcommands(build_parser(module))


@pytest.mark.parametrize('argv', [
    ['step', '-1e3', '--ns', '/servo', '--wait-for', 'servo_analysis'],
    ['steps', '-1:5', '--use-sim-time', '--plant-node', 'rig'],
    ['watch', '--json', '--duration', '2'],
])
def test_the_shortcut_parses_like_the_whole_parser(argv: list[str]) -> None:
    def parsed(parser: argparse.ArgumentParser) -> dict[str, object]:
        return {k: v for k, v in vars(parser.parse_args(argv)).items() if k != 'handler'}

    assert parsed(build_parser(MODULE_OF.get(argv[0], argv[0]))) == parsed(build_parser())


def test_a_step_does_not_import_the_simulation_core() -> None:
    """(numpy and the core cost ~0.25 s of a step's start-up; ``step`` needs neither.)"""
    import subprocess

    code = ('import sys; from servo_backlash.cli.main import build_parser; '
            'build_parser("step").parse_args(["step", "1"]); '
            'print(sorted(m for m in ("numpy", "servo_backlash.core.model.plant") '
            'if m in sys.modules))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True).stdout
    assert out == '[]\n'


@pytest.mark.parametrize(('argv', 'start'), [
    (['stepz', '1'], "servo-backlash: error: argument SUBCOMMAND: invalid choice: 'stepz'"),
    (['--version'], ''),
])
def test_unknown_names_and_version_use_the_whole_parser(
        capsys: pytest.CaptureFixture[str], argv: list[str], start: str) -> None:
    with pytest.raises(SystemExit):
        main(argv)
    out, err = capsys.readouterr()
    if start:
        assert err.startswith(start) and "'watch'" in err and "'steps'" in err, err
    else:
        assert out.startswith('servo-backlash ')
