"""``identify FILE FILE ...``: each recording fitted on its own (``--jobs 2``: in two worker
processes); JSON Lines, one object per file in the order given; a file that fails is a line
with its error and the others go on; the exit status says that one failed."""

from __future__ import annotations

import json
from pathlib import Path

from analyze_samples import jittered_times, write_recording
import pytest

from servo_backlash.cli.main import main
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT
from servo_backlash.core.model.simulate import simulate_at

SERVOS = (PlantParams(4.0, 1.0, 1.0, 1.0), PlantParams(10.0, 1.0, 0.5, 0.5))
NAMES = ('velocity_constant', 'motor_time_constant', 'coulomb_friction',
         'backlash_half_width')


@pytest.fixture(scope='module')
def fleet(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    folder = tmp_path_factory.mktemp('fleet')
    paths = []
    for index, params in enumerate(SERVOS):
        times = jittered_times(6.0, 1000.0, seed=index)
        run = simulate_at(params, [0.5], [4.0], times, encoder=Encoder(TWELVE_BIT, 3e-4, index))
        paths.append(write_recording(folder / f'servo_{index}.mcap', run, inputs=((0.5, 4.0),)))
    return paths


def test_json_lines_in_order_with_a_failed_file(
        fleet: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / 'gone.mcap'
    files = [fleet[0], missing, fleet[1]]
    code = main(['identify', *map(str, files), '--json', '--jobs', '2'])
    captured = capsys.readouterr()
    assert code == 2
    lines = [json.loads(line) for line in captured.out.splitlines()]
    assert [line['file'] for line in lines] == list(map(str, files))
    failed = lines[1]
    assert failed['parameters'] is None and str(missing) in failed['error']
    assert f'servo-backlash: error: {failed["error"]}' in captured.err.splitlines()
    for line, truth in ((lines[0], SERVOS[0]), (lines[2], SERVOS[1])):
        assert 'error' not in line
        for name in NAMES:
            entry = line['parameters'][name]
            assert entry['value'] == pytest.approx(getattr(truth, name), rel=3e-3), name
            assert entry['spread'] is not None
        assert line['residual_rms']['motor'] < 1e-3
        assert isinstance(line['warnings'], list)


def test_a_summary_table_and_exit_0(fleet: list[Path],
                                    capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['identify', *map(str, fleet)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].split()[:5] == ['file', 'K', 'T_m', 'C', 'alpha']
    rows = {line.split()[0]: line.split() for line in out[1:-1]}
    assert list(rows) == list(map(str, fleet))
    for path, truth in zip(fleet, SERVOS, strict=True):
        assert float(rows[str(path)][1]) == pytest.approx(truth.velocity_constant, rel=3e-3)
        assert float(rows[str(path)][4]) == pytest.approx(truth.backlash_half_width, rel=3e-3)
    assert out[-1].startswith('units: K [1/s], T_m [s], C [rad/s], alpha [rad]')


@pytest.mark.parametrize('flag', ['--params-out', '--plot'])
def test_one_output_file_for_several_records_is_refused(
        fleet: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str],
        flag: str) -> None:
    target = tmp_path / ('out.yaml' if flag == '--params-out' else 'out.png')
    code = main(['identify', *map(str, fleet), flag, str(target)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert err == [f'servo-backlash: error: {flag} names one file: give one recording with '
                   'it, not 2']
    assert list(tmp_path.iterdir()) == []
