"""``servo-backlash describe``: the JSON document and its errors."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from servo_backlash.cli.describe import command, DEFAULT_N
from servo_backlash.cli.main import CliError, main
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.theory.describing import describing_limit_cycles, resonance_peak
from servo_backlash.core.theory.limit_cycle import exact_limit_cycles

FLAGS = ['--gain', '10', '--time-constant', '1', '--friction', '0', '--backlash', '1']
RUN_CLI = 'import sys; from servo_backlash.cli.main import main; sys.exit(main(sys.argv[1:]))'


def run_json(capsys: pytest.CaptureFixture[str], argv: list[str]) -> object:
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert out.count('\n') == 1
    return json.loads(out)


def test_json_document_of_the_worked_case(capsys: pytest.CaptureFixture[str]) -> None:
    doc = run_json(capsys, ['describe', *FLAGS, '--n', '0.1', '0.3', '0.5', '--json'])
    assert isinstance(doc, dict)
    assert set(doc) == {'limit_cycles', 'peaks', 'exact_limit_cycles'}
    p = PlantParams(10.0, 1.0, 0.0, 1.0)
    cycles = describing_limit_cycles(p).cycles
    assert [set(c) for c in doc['limit_cycles']] == [{'n', 'amplitude', 'omega', 'stable'}] * 2
    for entry, cycle in zip(doc['limit_cycles'], cycles, strict=True):
        assert entry['n'] == cycle.normalised_backlash
        assert entry['amplitude'] == pytest.approx(1.0 / entry['n'], rel=1e-15)  # α/n
        assert entry['omega'] == cycle.frequency
    assert [c['stable'] for c in doc['limit_cycles']] == [True, False]
    assert [q['n'] for q in doc['peaks']] == [0.1, 0.3, 0.5]
    for q in doc['peaks']:
        peak = resonance_peak(q['n'], p)
        assert (q['M'], q['omega_r']) == (peak.peak_magnitude, peak.peak_frequency)
    (exact,) = doc['exact_limit_cycles']
    assert exact == {'amplitude': exact_limit_cycles(p).cycles[0].motor_amplitude,
                     'half_period': exact_limit_cycles(p).cycles[0].half_period,
                     'stable': True}


@pytest.mark.parametrize('friction', ['3', '5'])
def test_paper_friction_levels_predict_no_limit_cycle(
        capsys: pytest.CaptureFixture[str], friction: str) -> None:
    argv = ['describe', '--gain', '10', '--time-constant', '1', '--friction', friction,
            '--backlash', '1', '--json']
    doc = run_json(capsys, argv)
    assert isinstance(doc, dict)
    assert doc['limit_cycles'] == [] and doc['exact_limit_cycles'] == []
    assert [q['n'] for q in doc['peaks']] == list(DEFAULT_N)
    assert all(isinstance(q['M'], float) for q in doc['peaks'])


def test_text_output(capsys: pytest.CaptureFixture[str]) -> None:
    assert command(PlantParams(10.0, 1.0, 0.0, 1.0), n_values=[0.3]) == 0
    out = capsys.readouterr().out
    assert 'stable' in out and 'unstable' in out and '0.3 ' in out


@pytest.mark.parametrize('n_values', [
    ['0.6000314093151563', '0.60003'],  # two peaks 4e-6 apart: two different rows
    ['0.05', '0.5', '0.95'],
    ['0.123456789012'],
])
def test_table_holds_what_the_json_has(capsys: pytest.CaptureFixture[str],
                                       n_values: list[str]) -> None:
    doc = run_json(capsys, ['describe', *FLAGS, '--n', *n_values, '--json'])
    assert isinstance(doc, dict)
    assert main(['describe', *FLAGS, '--n', *n_values]) == 0
    lines = capsys.readouterr().out.splitlines()
    header = next(k for k, line in enumerate(lines) if line.split()[:2] == ['n', 'M'])
    rows = [[float(v) for v in line.split()] for line in lines[header + 1:]]
    assert len(rows) == len(doc['peaks'])
    for row, peak in zip(rows, doc['peaks'], strict=True):
        assert row == pytest.approx([peak['n'], peak['M'], peak['omega_r']], rel=1e-9)
    assert [row[0] for row in rows] == [float(v) for v in n_values]


def test_zero_backlash_is_a_cli_error() -> None:
    with pytest.raises(CliError, match='alpha'):
        command(PlantParams(10.0, 1.0, 0.0, 0.0), as_json=True)


@pytest.mark.parametrize('argv, message', [
    (['describe', '--gain', '10', '--backlash', '0'], 'alpha'),
    (['describe', '--gain', '10', '--n', '1.5'], '--n'),
    (['describe', '--gain', '10', '--n', '0'], '--n'),
    (['describe', '--gain', '-1'], '--gain'),
    (['describe', '--gain', '10', '--n'], '--n'),
])
def test_bad_arguments_print_one_line(argv: list[str], message: str) -> None:
    done = subprocess.run([sys.executable, '-c', RUN_CLI, *argv], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 2
    assert done.stdout == ''
    lines = done.stderr.splitlines()
    assert len(lines) == 1 and message in lines[0] and 'Traceback' not in done.stderr
