"""``servo-backlash demo`` on a short setting: its files, its printed table against ``analyze``
on the same recordings, and the physics it is meant to show.

Two cases (K = 4, α = 1, C/α = 0 and 2.5; 10 simulated seconds at 10x real time) run the plant
and analysis nodes as child processes in the test's private ROS_DOMAIN_ID. The references:
``analyze --json`` of each recording for the printed numbers, and the offline core
(``step_response``) for the half cycles themselves (the step is taken from rest at 0, so the
half cycles do not depend on when it came).
"""

from __future__ import annotations

from dataclasses import dataclass
import json
from pathlib import Path
import re
from typing import Any

import numpy as np
import pytest

from servo_backlash.cli import demo
from servo_backlash.cli.main import build_parser, main
from servo_backlash.core.halfcycles.halfcycle import half_cycles_from_events
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.simulate import step_response
from servo_backlash.launching.domains import cycle_from, DOMAIN_ID_MIN, lease_domain_id

pytestmark = pytest.mark.ros

RATIOS = (0.0, 2.5)
STEP = 10.0
# Offline, the third half cycle of C/α = 0 ends 7.1 s after the step and the C/α = 2.5 run
# sticks at 5.7 s. The run is timed from when the demo sent the step: 10 s leaves 2.9 s of sim
# time (0.29 s wall at 10x) for its delivery to the plant on a loaded machine.
DURATION = 10.0
# Half a unit in the last digit printed: t_start, φ - 1 (4 decimals), Δ meas, Δ eq.28 (6),
# T/2 meas, T/2 pred (5), θi (6 significant digits: 10 rad here).
TABLE_TOLERANCE = (5e-5, 5e-5, 5e-7, 5e-7, 5e-6, 5e-6, 5e-6)
HEADER = re.compile(r'^=== K = (\S+), C/alpha = (\S+) \(recording (.+)\)$')
REST = re.compile(r'^at rest from t = (\S+) s: motor (\S+) rad, load (\S+) rad; '
                  r'θi \S+ rad, steady-state error (\S+) rad, (inside|outside) the dead band '
                  r'C/K = (\S+) rad$')


@dataclass
class PrintedCase:
    """One case's table as the demo printed it."""

    ratio: float
    recording: Path
    rows: list[list[float]]
    count_line: str
    ending: list[str]


def parse_demo_output(out: str) -> list[PrintedCase]:
    cases: list[PrintedCase] = []
    lines = out.splitlines()
    for index, line in enumerate(lines):
        match = HEADER.match(line)
        if not match:
            continue
        assert float(match.group(1)) == 4.0
        body = lines[index + 2:lines.index('', index)]  # up to the blank line after it
        assert lines[index + 1].split()[:2] == ['t_start', '[s]']
        rows = [[float(v) for v in row.split()] for row in body
                if re.fullmatch(r'[\s\d.eE+-]+', row)]
        rest = body[len(rows):]
        cases.append(PrintedCase(float(match.group(2)), Path(match.group(3)), rows, rest[0],
                                 rest[1:]))
    return cases


def analyze_json(capsys: pytest.CaptureFixture[str], path: Path,
                 context: str) -> dict[str, Any]:
    """``analyze PATH --json`` (``context``: the demo's output, shown if it fails)."""
    code = main(['analyze', str(path), '--json'])
    out, err = capsys.readouterr()
    assert code == 0, f'{err}\n--- the demo printed:\n{context}'
    assert err == ''
    doc: dict[str, Any] = json.loads(out)
    return doc


def check_files(run_dir: Path, cases: list[PrintedCase]) -> None:
    """2 MCAPs, a PNG per case and comparison.png, each PNG decodable and drawn."""
    from PIL import Image

    names = {f'K4_C{ratio:g}' for ratio in RATIOS}
    assert {p.name for p in run_dir.glob('*.mcap')} == {f'{n}.mcap' for n in names}
    assert {p.name for p in run_dir.glob('*.png')} == {f'{n}.png' for n in names} | {
        'comparison.png'}
    assert [case.recording for case in cases] == [
        run_dir / f'K4_C{ratio:g}.mcap' for ratio in RATIOS]
    for png in run_dir.glob('*.png'):
        with Image.open(png) as image:
            image.load()
            assert image.format == 'PNG' and image.size == (990, 770), png
            pixels = np.asarray(image.convert('L'))
        assert pixels.min() < 100 and pixels.max() > 200, f'{png} is blank'


def check_table(case: PrintedCase, doc: dict[str, Any]) -> None:
    """The printed rows and summary are analyze's values, to the digits printed."""
    rows = doc['half_cycles']
    assert len(case.rows) == len(rows) > 0
    for printed, row in zip(case.rows, rows, strict=True):
        expected = [row['t_start'], row['amplitude'] - 1.0, row['decrement'],
                    row['predicted_decrement'], row['half_period'],
                    row['predicted_half_period'], row['input_angle']]
        for got, value, tolerance in zip(printed, expected, TABLE_TOLERANCE, strict=True):
            assert abs(got - value) <= tolerance * (1 + 1e-9), (printed, expected)
    summary = doc['summary']
    assert summary['source'] == 'events'
    assert case.count_line == f"{summary['half_cycle_count']} half cycles (from events)"
    if summary['limit_cycle'] is None:
        assert case.ending[0] == 'no sustained oscillation'
    else:
        assert case.ending[0].startswith('sustained oscillation: amplitude ')
    rest = summary['rest']
    if rest is None:
        assert len(case.ending) == 1
        return
    match = REST.match(case.ending[1])
    assert match, case.ending
    values = [float(match.group(i)) for i in (1, 2, 3, 4, 6)]
    expected = [rest['time'], rest['motor_angle'], rest['load_angle'],
                rest['steady_state_error'], rest['dead_band']]
    tolerances = [5e-5, 5e-7, 5e-7, 5e-7, 5e-7]
    for got, value, tolerance in zip(values, expected, tolerances, strict=True):
        assert abs(got - value) <= tolerance * (1 + 1e-9)
    assert match.group(5) == ('inside' if rest['within_dead_band'] else 'outside')


def check_against_core(params: PlantParams, doc: dict[str, Any]) -> None:
    """The recorded half cycles are the offline core's for the same step from rest."""
    offline = half_cycles_from_events(step_response(params, STEP, 30.0, 10.0).events,
                                      params.backlash_half_width)
    rows = doc['half_cycles']
    assert len(rows) <= len(offline)
    shift = rows[0]['t_start'] - offline[0].t_start
    for row, cycle in zip(rows, offline, strict=False):
        assert row['amplitude'] == pytest.approx(cycle.amplitude, abs=1e-9)
        assert row['decrement'] == pytest.approx(cycle.decrement, abs=1e-9)
        assert row['half_period'] == pytest.approx(cycle.half_period, abs=1e-9)
        assert row['t_start'] == pytest.approx(cycle.t_start + shift, abs=1e-9)


def test_demo_short_run(capsys: pytest.CaptureFixture[str], ros_domain_id: int,
                        tmp_path: Path) -> None:
    code = main(['demo', '--duration', str(DURATION), '--friction-ratios', *map(str, RATIOS),
                 '--time-scale', '10', '--out', str(tmp_path), '--domain-id',
                 str(ros_domain_id), '--timeout', '45'])
    out, err = capsys.readouterr()
    assert code == 0, out + err
    assert 'warning' not in err, out + err  # e.g. the analysis node fell behind the plant
    run_dirs = [p for p in tmp_path.iterdir() if p.is_dir()]
    assert len(run_dirs) == 1 and run_dirs[0].name.startswith('run_')
    run_dir = run_dirs[0]
    cases = parse_demo_output(out)
    assert [case.ratio for case in cases] == list(RATIOS)
    check_files(run_dir, cases)

    docs = [analyze_json(capsys, case.recording, out + err) for case in cases]
    for case, doc in zip(cases, docs, strict=True):
        check_table(case, doc)
        params = PlantParams(4.0, 1.0, case.ratio * 1.0, 1.0)
        assert doc['summary']['params'] == params.as_dict()
        check_against_core(params, doc)

    ringing, damped = (doc['summary'] for doc in docs)
    offline = step_response(PlantParams(4.0, 1.0, 2.5, 1.0), STEP, 30.0, 10.0)
    # The whole damped transient (it sticks 5.7 s after the step) is in the recording.
    assert damped['half_cycle_count'] == len(half_cycles_from_events(offline.events, 1.0))
    assert ringing['half_cycle_count'] >= 3
    assert ringing['half_cycle_count'] > damped['half_cycle_count']
    rest = damped['rest']
    assert rest is not None and rest['within_dead_band'] is True
    assert rest['input_angle'] == STEP
    assert abs(rest['steady_state_error']) <= 2.5 / 4.0
    assert rest['motor_angle'] == pytest.approx(offline.final.motor_angle, abs=1e-9)


def test_demo_leases_its_domain_id_while_it_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without --domain-id or an exported ROS_DOMAIN_ID the demo runs in an id it holds
    machine-wide (another lease of that id fails meanwhile) and gives it back afterwards."""
    monkeypatch.delenv('ROS_DOMAIN_ID')
    seen: list[int] = []

    def fake_run(args: Any, domain_id: int) -> int:
        seen.append(domain_id)
        with pytest.raises(RuntimeError, match='no free ROS_DOMAIN_ID among 1 tried'):
            lease_domain_id([domain_id])
        return 0

    monkeypatch.setattr(demo, 'run_demo', fake_run)
    assert main(['demo']) == 0
    with lease_domain_id(seen) as lease:  # free again
        assert lease.domain_id == seen[0]


@pytest.mark.parametrize('domain_id', ['-1', '233'])
def test_bad_domain_id_is_one_line(capsys: pytest.CaptureFixture[str], domain_id: str,
                                   tmp_path: Path) -> None:
    assert main(['demo', '--domain-id', domain_id, '--out', str(tmp_path)]) == 2
    out, err = capsys.readouterr()
    assert err == f'servo-backlash: error: --domain-id must be in 0..232, got {domain_id}\n'
    assert out == '' and list(tmp_path.iterdir()) == []


def test_no_free_domain_id_is_one_line(capsys: pytest.CaptureFixture[str],
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    def taken(candidates: Any) -> Any:
        raise RuntimeError('no free ROS_DOMAIN_ID among 101 tried: other runs hold their leases')

    monkeypatch.setattr(demo, 'lease_domain_id', taken)
    monkeypatch.delenv('ROS_DOMAIN_ID')
    assert main(['demo']) == 2
    err = capsys.readouterr().err
    assert err.endswith('other runs hold their leases; pass --domain-id\n')
    assert err.count('\n') == 1


def free_domain_id() -> int:
    """An id in our lease range that no lease holds now (released again)."""
    with lease_domain_id(cycle_from(DOMAIN_ID_MIN)) as lease:
        return lease.domain_id


def demo_domains(monkeypatch: pytest.MonkeyPatch, argv: list[str]) -> tuple[int, list[str]]:
    """``demo ARGV`` with run_demo replaced: the exit status and the starting line of each
    run, `` held`` added when a lease of its id fails meanwhile (an id beyond our lease range
    gets none)."""
    lines: list[str] = []

    def fake_run(args: Any, domain_id: int) -> int:
        held = ''
        try:
            with lease_domain_id([domain_id]):
                pass
        except RuntimeError:
            held = ' held'
        except ValueError:  # not an id our runs lease
            pass
        lines.append(demo.starting_line(args, 0.0, domain_id) + held)
        return 0

    monkeypatch.setattr(demo, 'run_demo', fake_run)
    return main(['demo', *argv]), lines


def test_an_exported_domain_id_is_used_leased_and_named(monkeypatch: pytest.MonkeyPatch) -> None:
    domain_id = free_domain_id()
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
    assert demo_domains(monkeypatch, []) == (0, [
        f'--- K = 4, C/alpha = 0: starting plant and analysis (ROS_DOMAIN_ID {domain_id}, '
        'the exported one) held'])
    with lease_domain_id([domain_id]):  # free again
        pass


@pytest.mark.parametrize('domain_id', [0, 150, 232])
def test_an_exported_domain_id_beyond_our_leases_is_used_as_it_is(
        monkeypatch: pytest.MonkeyPatch, domain_id: int) -> None:
    monkeypatch.setenv('ROS_DOMAIN_ID', f' {domain_id}')
    code, lines = demo_domains(monkeypatch, [])
    assert code == 0 and len(lines) == 1
    assert lines[0].endswith(f'(ROS_DOMAIN_ID {domain_id}, the exported one)')


def test_domain_id_beats_the_exported_one_and_empty_is_unset(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv('ROS_DOMAIN_ID', '7')
    code, lines = demo_domains(monkeypatch, ['--domain-id', '150'])
    assert code == 0 and lines[0].endswith('(ROS_DOMAIN_ID 150, from --domain-id)')
    monkeypatch.setenv('ROS_DOMAIN_ID', '')
    code, lines = demo_domains(monkeypatch, [])
    assert code == 0 and len(lines) == 1
    assert re.search(r'\(ROS_DOMAIN_ID (\d+), a private one leased for the demo\) held$',
                     lines[0]), lines


@pytest.mark.parametrize(('value', 'message'), [
    ('abc', "the exported ROS_DOMAIN_ID 'abc' is not an id in 0..232; unset it, or pass "
     '--domain-id'),
    ('233', "the exported ROS_DOMAIN_ID '233' is not an id in 0..232; unset it, or pass "
     '--domain-id'),
    ('held', 'the exported ROS_DOMAIN_ID {id} is held by another demo, test run or benchmark '
     'of ours; unset ROS_DOMAIN_ID for a free one, or pass --domain-id'),
])
def test_an_exported_domain_id_the_demo_cannot_take_is_one_line(
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
        value: str, message: str) -> None:
    with lease_domain_id(cycle_from(DOMAIN_ID_MIN)) as other_run:
        if value == 'held':
            value = str(other_run.domain_id)
            message = message.format(id=value)
        monkeypatch.setenv('ROS_DOMAIN_ID', value)
        code, lines = demo_domains(monkeypatch, ['--out', str(tmp_path / 'out')])
    out, err = capsys.readouterr()
    assert (code, lines, out) == (2, [], '')
    assert err == f'servo-backlash: error: {message}\n'
    assert not (tmp_path / 'out').exists()


@pytest.mark.parametrize(('argv', 'message'), [
    (['--friction-ratios', '0', '1e308'],
     'servo-backlash: error: --friction-ratios 1e+308: coulomb_friction (C) must be in '),
    (['--out', 'a_file'], 'servo-backlash: error: --out a_file exists and is not a directory'),
])
def test_bad_cases_are_refused_before_anything_starts(
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
        argv: list[str], message: str) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / 'a_file').write_text('keep me')
    started: list[int] = []
    monkeypatch.setattr(demo, 'run_demo', lambda args, domain_id: started.append(domain_id))
    assert main(['demo', *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith(message) and err.count('\n') == 1, err
    assert started == [] and sorted(p.name for p in tmp_path.iterdir()) == ['a_file']


@pytest.mark.parametrize(('flag', 'value', 'range_text'), [
    ('--publish-rate', '1e308', 'in [1, 10000]'),
    ('--time-scale', '1e4', 'in [0.01, 1000]'),
    ('--gain', '1e20', 'in [1e-06, 1e+06]'),
    ('--backlash', '0', 'in (0, 1e+06]'),
])
def test_node_ranges_are_checked_by_the_parser(
        capsys: pytest.CaptureFixture[str], flag: str, value: str, range_text: str) -> None:
    """(The plant would refuse them at start-up, and the demo would wait out its timeout.)"""
    with pytest.raises(SystemExit) as exited:
        main(['demo', flag, value])
    assert exited.value.code == 2
    assert f'argument {flag}: must be {range_text}, got {value!r}' in capsys.readouterr().err


def test_the_plant_takes_any_step_the_demo_commands() -> None:
    """--step beyond the plant's default input_limit (1000 rad) raises the limit to it."""
    for argv, limit in ((['--step', '2000'], 2000.0), (['--step=-1e4'], 1e4), ([], 1000.0)):
        args = build_parser().parse_args(['demo', *argv])
        plant, _ = demo._node_args(args, PlantParams())
        assert f'input_limit:={limit!r}' in plant
