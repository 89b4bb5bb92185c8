"""``analyze --unit m``: a linear axis. The numbers are the record's; the table's θi column,
every text line (rests, dead band, steady-state error, θ_d, the limit cycle), the warnings and
the plot's position axis say m instead of rad; ``--json`` keeps its keys and numbers and
states the unit."""

from __future__ import annotations

import json
from pathlib import Path
import re
from typing import Any

from analyze_samples import model_metadata, STEP, write_recording
import pytest

from servo_backlash.cli.main import main
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.simulate import simulate

RAD = re.compile(r'(?<![\w/])m?rad\b')  # rad, mrad, rad/s as units (not in a path)
NUMBER = re.compile(r'-?\d+(?:\.\d*)?(?:e[-+]?\d+)?')
# Each case: the run (model, s, Hz), whether the file states θi (input and events), the flags;
# together they print every line with a unit: a rest about θi + θ_d inside the dead band, a
# sustained oscillation, θi not known.
CASES = {
    'friction': (PlantParams(4.0, 1.0, 2.5, 1.0), 20.0, 500.0, True, ['--input-offset', '0.1']),
    'limit': (PlantParams(10.0, 1.0, 0.0, 1.0), 150.0, 50.0, True, []),
    'unknown': (PlantParams(4.0, 1.0, 2.5, 1.0), 20.0, 500.0, False, []),
}


@pytest.fixture(scope='module')
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp('analyze_units')
    written = {}
    for name, (params, duration, rate, known, _) in CASES.items():
        result = simulate(params, [0.0], [STEP], duration, rate)
        written[name] = write_recording(
            folder / f'{name}.mcap', result, metadata=model_metadata(params),
            inputs=((0.0, STEP),) if known else (), events=known)
    return written


def run(capsys: pytest.CaptureFixture[str], *argv: object) -> tuple[str, str]:
    capsys.readouterr()
    code = main(['analyze', *map(str, argv)])
    out, err = capsys.readouterr()
    assert code == 0, err
    return out, err


@pytest.mark.parametrize('case', list(CASES))
def test_the_text_is_in_m_with_the_same_numbers(
        files: dict[str, Path], capsys: pytest.CaptureFixture[str], case: str) -> None:
    flags = CASES[case][-1]
    out_rad, err_rad = run(capsys, files[case], *flags)
    out_m, err_m = run(capsys, files[case], *flags, '--unit', 'm')
    assert RAD.search(out_rad)
    assert not RAD.search(out_m) and not RAD.search(err_m), (out_m, err_m)
    assert out_m.splitlines()[0].split()[-2:] == ['θi', '[m]']
    # the header's columns end where the rows' do, in m as in rad
    assert len(out_m.splitlines()[0]) == len(out_rad.splitlines()[0]) == len(
        out_m.splitlines()[1])
    assert NUMBER.findall(out_m) == NUMBER.findall(out_rad)
    assert NUMBER.findall(err_m) == NUMBER.findall(err_rad)
    assert len(out_m.splitlines()) == len(out_rad.splitlines())
    expected = {
        'friction': [r'motor [0-9.]+ m, load [0-9.]+ m; θi 10 m, steady-state error \(about '
                     r'θi \+ θ_d, θ_d = 0\.1 m\) -?[0-9.]+ m, inside the dead band C/K = '
                     r'0\.625000 m$'],
        'limit': [r'^sustained oscillation: amplitude [0-9.]+ m, T/2 [0-9.]+ s; exact limit '
                  r'cycle [0-9.]+ m, [0-9.]+ s; describing function [0-9.]+ m, [0-9.]+ s$'],
        'unknown': [r'^θi not known \(not in the recording\): φ and Δ are taken about θi = 0 '
                    r'm$', r'motor [0-9.]+ m, load [0-9.]+ m; θi not known'],
    }[case]
    for pattern in expected:
        assert re.search(pattern, out_m, re.MULTILINE), (pattern, out_m)
    if case == 'unknown':
        assert 'θi is taken as 0 m (' in err_m, err_m


def without_text(doc: dict[str, Any]) -> dict[str, Any]:
    """``doc`` without its unit and its sentences (the warnings)."""
    summary = {key: value for key, value in doc['summary'].items() if key != 'warnings'}
    return {**{key: value for key, value in doc.items() if key != 'unit'}, 'summary': summary}


@pytest.mark.parametrize('case', list(CASES))
def test_json_keeps_keys_and_numbers_and_states_the_unit(
        files: dict[str, Path], capsys: pytest.CaptureFixture[str], case: str) -> None:
    flags = CASES[case][-1]
    docs = {unit: json.loads(run(capsys, files[case], *flags, '--json', '--unit', unit)[0])
            for unit in ('rad', 'm')}
    default = json.loads(run(capsys, files[case], *flags, '--json')[0])
    assert default['unit'] == docs['rad']['unit'] == 'rad' and docs['m']['unit'] == 'm'
    assert without_text(docs['m']) == without_text(docs['rad']) == without_text(default)
    assert len(docs['m']['summary']['warnings']) == len(docs['rad']['summary']['warnings'])
    assert not any(RAD.search(line) for line in docs['m']['summary']['warnings'])
    assert docs['m']['half_cycles']


def test_the_plot_axis_is_in_m(files: dict[str, Path], tmp_path: Path,
                               capsys: pytest.CaptureFixture[str],
                               monkeypatch: pytest.MonkeyPatch) -> None:
    import matplotlib

    monkeypatch.setitem(matplotlib.rcParams, 'svg.fonttype', 'none')  # text as text
    for unit, label in (('rad', 'angle [rad]'), ('m', 'position [m]')):
        plot = tmp_path / f'{unit}.svg'
        run(capsys, files['friction'], '--plot', plot, '--unit', unit, '--quiet')
        svg = plot.read_text()
        assert f'>{label}<' in svg, unit
        if unit == 'm':
            assert not RAD.search(svg)
