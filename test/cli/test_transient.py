"""``servo-backlash transient``: the JSON list and its errors."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from servo_backlash.cli.main import CliError, main
from servo_backlash.cli.transient import command
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.theory.transient import half_cycle

RUN_CLI = 'import sys; from servo_backlash.cli.main import main; sys.exit(main(sys.argv[1:]))'
KEYS = {'phi', 'decrement', 't2', 't3', 'half_period', 'outcome'}


def flags(gain: float, time_constant: float, friction: float, alpha: float) -> list[str]:
    return ['--gain', str(gain), '--time-constant', str(time_constant),
            '--friction', str(friction), '--backlash', str(alpha)]


@pytest.mark.parametrize('gain, time_constant, friction, alpha, phi, outcome', [
    (10.0, 1.0, 0.0, 1.0, 2.0, 'oscillates'),
    (10.0, 1.0, 3.0, 1.0, 1.2, 'sticks'),
    (2.0, 1.0, 4.0, 1.0, 5.0, 'no_overshoot'),
    (0.2, 1.0, 0.0, 1.0, 3.0, 'overdamped'),
])
def test_json_rows(
        capsys: pytest.CaptureFixture[str], gain: float, time_constant: float,
        friction: float, alpha: float, phi: float, outcome: str) -> None:
    argv = ['transient', *flags(gain, time_constant, friction, alpha), '--phi', str(phi),
            '--json']
    assert main(argv) == 0
    out = capsys.readouterr().out
    (row,) = json.loads(out)
    assert set(row) == KEYS and row['outcome'] == outcome and row['phi'] == phi
    s = half_cycle(PlantParams(gain, time_constant, friction, alpha), phi)
    assert (row['decrement'], row['t2'], row['t3'], row['half_period']) == (
        s.decrement, s.gap_time, s.contact_time, s.half_period)
    if outcome == 'sticks':
        assert row['t2'] is None and row['decrement'] is None
    if outcome == 'overdamped':
        assert row['t2'] is not None and row['t3'] is None and row['half_period'] is None
    if outcome in ('oscillates', 'no_overshoot'):
        assert row['half_period'] == pytest.approx(row['t2'] + row['t3'], rel=1e-15)
        assert (row['decrement'] < 0.0) == (outcome == 'no_overshoot')


def test_many_phis_keep_their_order(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['transient', *flags(10, 1, 3, 1), '--phi', '5', '1.1', '2', '--json']) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r['phi'] for r in rows] == [5.0, 1.1, 2.0]
    assert [r['outcome'] for r in rows] == ['oscillates', 'sticks', 'oscillates']


def test_text_output(capsys: pytest.CaptureFixture[str]) -> None:
    assert command(PlantParams(10.0, 1.0, 3.0, 1.0), phis=[1.1, 2.0]) == 0
    out = capsys.readouterr().out
    assert 'sticks' in out and 'oscillates' in out


@pytest.mark.parametrize('phis', [[1e300], [1e20, 1.5], [100000.5, 2.0]])
def test_table_of_extreme_phis_is_sane(capsys: pytest.CaptureFixture[str],
                                       phis: list[float]) -> None:
    """Every cell within its column (no 300-digit number) and equal to the JSON value to
    the digits shown."""
    params = PlantParams(4.0, 1.0, 0.0, 1.0)
    assert command(params, phis=phis, as_json=True) == 0
    rows = json.loads(capsys.readouterr().out)
    assert command(params, phis=phis) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 1 + len(phis)
    assert all(len(line) <= len(lines[0]) + 4 for line in lines[1:]), lines
    for line, row in zip(lines[1:], rows, strict=True):
        cells = line.split()
        assert cells[-1] == row['outcome']
        expected = [row[key] for key in ('phi', 'decrement', 't2', 't3', 'half_period')]
        assert [float(c) for c in cells[:5]] == pytest.approx(expected, rel=1e-6, abs=1e-9)


def test_zero_backlash_is_a_cli_error() -> None:
    with pytest.raises(CliError, match='alpha'):
        command(PlantParams(10.0, 1.0, 0.0, 0.0), phis=[2.0])


@pytest.mark.parametrize('argv, message', [
    (['transient', '--gain', '10', '--phi', '0.5'], '--phi'),
    (['transient', '--gain', '10', '--phi', '1'], '--phi'),
    (['transient', '--gain', '10', '--phi', 'inf'], '--phi'),
    (['transient', '--gain', '10'], '--phi'),
    (['transient', '--gain', '10', '--backlash', '0', '--phi', '2'], 'alpha'),
    (['transient', '--gain', '10', '--time-constant', '0', '--phi', '2'], '--time-constant'),
])
def test_bad_arguments_print_one_line(argv: list[str], message: str) -> None:
    done = subprocess.run([sys.executable, '-c', RUN_CLI, *argv], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 2
    assert done.stdout == ''
    lines = done.stderr.splitlines()
    assert len(lines) == 1 and message in lines[0] and 'Traceback' not in done.stderr
