"""``identify FILE --validate OTHER.mcap ...``: the identified servo simulated on the input of
other records; its output error is at the encoder's level on a record of the same servo and
large on one of another servo."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from analyze_samples import jittered_times, write_recording
import pytest

from servo_backlash.cli.main import main
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT
from servo_backlash.core.model.simulate import simulate_at

TRUTH = PlantParams(4.0, 1.0, 1.0, 1.0)
OTHER = PlantParams(6.0, 0.7, 0.5, 0.6)
ESTIMATION = ((0.5, 4.0),)
# Another input: down, then up past the start.
VALIDATION = ((0.3, -3.0), (4.0, 2.0))
SIGMA = 3e-4  # [rad] the encoder noise; its count is 1.53 mrad


def record(path: Path, params: PlantParams, inputs: tuple[tuple[float, float], ...],
           seed: int, duration: float = 8.0) -> Path:
    times = jittered_times(duration, 1000.0, seed=seed)
    run = simulate_at(params, [t for t, _ in inputs], [v for _, v in inputs], times,
                      encoder=Encoder(TWELVE_BIT, SIGMA, seed))
    return write_recording(path, run, inputs=inputs)


@pytest.fixture(scope='module')
def records(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp('validate')
    return {'estimation': record(folder / 'estimation.mcap', TRUTH, ESTIMATION, 3),
            'same': record(folder / 'same.mcap', TRUTH, VALIDATION, 9),
            'other': record(folder / 'other.mcap', OTHER, VALIDATION, 9)}


def test_json_scores_each_record(records: dict[str, Path],
                                 capsys: pytest.CaptureFixture[str]) -> None:
    code = main(['identify', str(records['estimation']), '--json', '--validate',
                 str(records['same']), str(records['other'])])
    out = capsys.readouterr().out.splitlines()
    assert code == 0 and len(out) == 1
    doc: dict[str, Any] = json.loads(out[0])
    same, other = doc['validation']
    assert same['file'] == str(records['same']) and other['file'] == str(records['other'])
    for side in ('motor', 'load'):
        # The same servo: the output error is the encoder's (σ = 0.3 mrad, a 1.53 mrad count:
        # sqrt(σ² + q²/12) = 0.54 mrad), not a model error.
        assert SIGMA < same['residual_rms'][side] < 1e-3, same
        assert same['fit_percent'][side] > 99.9
        # Another servo on the same input: errors of a good part of the motion (about 5 rad).
        assert other['residual_rms'][side] > 0.3, other
        assert other['fit_percent'][side] < 80.0
    assert same['time_shift'] == 0.0  # the records hold the plant's exact events
    assert same['samples'] == 8001
    # The record starts at rest at 0: the fitted place is within a few counts of it.
    assert abs(same['initial']['load_angle']) < 5e-3
    assert abs(same['initial']['motor_angle'] - same['initial']['load_angle']) <= 1.0


def test_table_and_one_plot_per_record(records: dict[str, Path], tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    plot = tmp_path / 'fit.png'
    code = main(['identify', str(records['estimation']), '--quiet', '--plot', str(plot),
                 '--validate', str(records['same']), str(records['other'])])
    assert code == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        'fit.png', 'fit_validation_other.png', 'fit_validation_same.png']
    for path in tmp_path.iterdir():
        assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    capsys.readouterr()
    # Not --quiet: the validation table after the estimates.
    assert main(['identify', str(records['estimation']), '--validate',
                 str(records['same'])]) == 0
    out = capsys.readouterr().out
    rows = [line.split() for line in out.splitlines() if line.startswith(str(records['same']))]
    assert [row[1] for row in rows] == ['motor', 'load']
    assert all(float(row[2]) < 1e-3 and row[3] == 'rad' and float(row[4]) > 99.9
               for row in rows)


def test_an_existing_validation_plot_is_never_overwritten(
        records: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / 'fit_validation_same.png').write_text('mine\n')
    code = main(['identify', str(records['estimation']), '--plot', str(tmp_path / 'fit.png'),
                 '--params-out', str(tmp_path / 'servo.yaml'),
                 '--validate', str(records['same'])])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert err == [f'servo-backlash: error: {tmp_path / "fit_validation_same.png"} exists; '
                   'refusing to overwrite it']
    assert sorted(p.name for p in tmp_path.iterdir()) == ['fit_validation_same.png']


def test_a_bad_validation_record_is_one_line_and_writes_nothing(
        records: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / 'none.mcap'
    code = main(['identify', str(records['estimation']), '--json', '--params-out',
                 str(tmp_path / 'servo.yaml'), '--validate', str(missing)])
    captured = capsys.readouterr()
    assert code == 2
    doc = json.loads(captured.out)
    assert doc['parameters'] is None and str(missing) in doc['error']
    assert len(captured.err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []

