"""``identify --unit m``: a linear axis. The numbers are the record's; every label, table
column, progress line, plot axis and the params file say m and m/s instead of rad and rad/s."""

from __future__ import annotations

import json
from pathlib import Path
import re

from analyze_samples import jittered_times, write_recording
import pytest
import yaml

from servo_backlash.cli.main import main
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.sensor import Encoder
from servo_backlash.core.model.simulate import simulate_at

# A carriage: K = 20 1/s, T_m = 0.05 s, C = 2 mm/s, α = 0.5 mm, a 20 mm move; a 1 µm scale.
TRUTH = PlantParams(20.0, 0.05, 0.002, 0.0005)
MOVE = ((0.2, 0.02),)


@pytest.fixture(scope='module')
def carriage(tmp_path_factory: pytest.TempPathFactory) -> Path:
    times = jittered_times(2.0, 1000.0, seed=4)
    run = simulate_at(TRUTH, [t for t, _ in MOVE], [v for _, v in MOVE], times,
                      encoder=Encoder(1e-6, 2e-7, 4))
    return write_recording(tmp_path_factory.mktemp('units') / 'carriage.mcap', run,
                           inputs=MOVE)


RAD = re.compile(r'(?<![\w/])m?rad\b')  # rad, mrad, rad/s as units (not in a path)


def test_every_label_is_in_m(carriage: Path, tmp_path: Path,
                             capsys: pytest.CaptureFixture[str],
                             monkeypatch: pytest.MonkeyPatch) -> None:
    import matplotlib

    monkeypatch.setitem(matplotlib.rcParams, 'svg.fonttype', 'none')  # text as text
    plot, params_out = tmp_path / 'fit.svg', tmp_path / 'carriage.yaml'
    code = main(['identify', str(carriage), '--unit', 'm', '--plot', str(plot),
                 '--params-out', str(params_out), '--validate', str(carriage)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert not RAD.search(captured.out) and not RAD.search(captured.err), captured
    units = {line.split()[0]: line.split()[-1] for line in captured.out.splitlines()
             if line.split()[:1] and line.split()[0] in (
                 'velocity_constant', 'coulomb_friction', 'backlash_half_width')}
    assert units == {'velocity_constant': '1/s', 'coulomb_friction': 'm/s',
                     'backlash_half_width': 'm'}
    assert re.search(r'residual rms: motor [0-9.e-]+ m, load [0-9.e-]+ m;', captured.out)
    assert re.search(r'rms [0-9.e-]+ m$', captured.err.splitlines()[0])  # a progress line
    validation = [line for line in captured.out.splitlines() if line.startswith(str(carriage))]
    assert len(validation) == 2 and all(line.split()[3] == 'm' for line in validation)
    text = params_out.read_text()
    assert text.startswith('# units: a linear axis: coulomb_friction in m/s, '
                           'backlash_half_width and the angles in m\n')
    values = yaml.safe_load(text)['/**/servo_plant']['ros__parameters']
    assert values['backlash_half_width'] == pytest.approx(TRUTH.backlash_half_width, rel=0.05)
    for path, labels in ((plot, ('position [m]', 'residual [mm]')),
                         (tmp_path / 'fit_validation_carriage.svg',
                          ('position [m]', 'output error [mm]'))):
        svg = path.read_text()
        for label in labels:
            assert f'>{label}<' in svg, (path, label)
        assert not RAD.search(svg), path


def test_the_default_stays_rad_and_json_says_the_unit(
        carriage: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['identify', str(carriage), '--quiet']) == 0
    assert main(['identify', str(carriage)]) == 0
    out = capsys.readouterr().out
    assert re.search(r'coulomb_friction .* rad/s$', out, re.MULTILINE)
    for unit in ('rad', 'm'):
        assert main(['identify', str(carriage), '--json', '--unit', unit]) == 0
        assert json.loads(capsys.readouterr().out)['unit'] == unit


def test_an_error_is_in_m(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A window that begins while the carriage moves (0.1 s after its first move; the file's
    time axis runs 0.5 s ahead): the error says by how many m."""
    times = jittered_times(2.0, 1000.0, seed=4)
    inputs = ((0.0, 0.02), (1.0, 0.0))
    run = simulate_at(TRUTH, [t for t, _ in inputs], [v for _, v in inputs], times,
                      encoder=Encoder(1e-6, 2e-7, 4))
    path = write_recording(tmp_path / 'moving.mcap', run, inputs=inputs)
    code = main(['identify', str(path), '--unit', 'm', '--start', '0.6'])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert re.search(r'the motor angle moves by [0-9.e-]+ m before', err[0]), err
