"""``servo-backlash figures``: every PNG and CSV is written, readable and documented."""

from __future__ import annotations

import csv
import math
from pathlib import Path
import subprocess
import sys

import pytest

from servo_backlash.cli.figures import command

RUN_CLI = 'import sys; from servo_backlash.cli.main import main; sys.exit(main(sys.argv[1:]))'

# The columns documented in docs/reproducing.md, per file.
COLUMNS = {
    'fig05_loci': ['curve', 'C/alpha [1/s]', 're [-]', 'im [-]', 'n [-]', 'omega [rad/s]'],
    'fig06a_frequency_response': ['C/alpha [1/s]', 'n [-]', 'omega [rad/s]', 'magnitude [-]'],
    'fig06b_frequency_response': ['C/alpha [1/s]', 'n [-]', 'omega [rad/s]', 'magnitude [-]'],
    'fig06c_frequency_response': ['C/alpha [1/s]', 'n [-]', 'omega [rad/s]', 'magnitude [-]'],
    'fig07a_peak': ['C/alpha [1/s]', 'n [-]', 'M [-]'],
    'fig07b_peak_frequency': ['C/alpha [1/s]', 'n [-]', 'omega_r [rad/s]'],
    'fig10a_decrement': ['C/alpha [1/s]', 'phi-1 [-]', 'decrement [-]'],
    'fig10b_half_period': ['C/alpha [1/s]', 'phi-1 [-]', 'half_period [s]'],
    'fig12a_step_response': ['curve', 'K [1/s]', 'C/alpha [1/s]', 't [s]', 'theta_m [rad]'],
    'fig12b_step_response': ['curve', 'K [1/s]', 'C/alpha [1/s]', 't [s]', 'theta_m [rad]'],
    'limit_cycle_comparison': ['curve', 't [s]', 'theta_m - theta_i [rad]'],
}
PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'


@pytest.fixture(scope='module')
def out_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp('figures') / 'new' / 'dir'
    assert command(out) == 0
    return out


def test_writes_exactly_one_png_and_one_csv_per_figure(out_dir: Path) -> None:
    names = sorted(p.name for p in out_dir.iterdir())
    assert names == sorted([f'{n}.png' for n in COLUMNS] + [f'{n}.csv' for n in COLUMNS])


@pytest.mark.parametrize('name', sorted(COLUMNS))
def test_png_decodes_with_a_sane_size(out_dir: Path, name: str) -> None:
    from matplotlib import image

    path = out_dir / f'{name}.png'
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    assert 10_000 < path.stat().st_size < 300_000
    pixels = image.imread(path)
    height, width = pixels.shape[:2]
    assert 500 <= width <= 1500 and 400 <= height <= 1200
    assert pixels.std() > 0.05  # not a blank canvas


@pytest.mark.parametrize('name', sorted(COLUMNS))
def test_csv_has_the_documented_columns(out_dir: Path, name: str) -> None:
    with (out_dir / f'{name}.csv').open(newline='') as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == COLUMNS[name]
    assert len(rows) > 20
    width = len(COLUMNS[name])
    numeric = [i for i, c in enumerate(COLUMNS[name]) if c != 'curve']
    for row in rows[1:]:
        assert len(row) == width
        for i in numeric:
            assert row[i] == '' or not math.isnan(float(row[i]))


def test_fig12_csv_is_the_step_response(out_dir: Path) -> None:
    with (out_dir / 'fig12a_step_response.csv').open(newline='') as handle:
        rows = list(csv.DictReader(handle))
    motor = [r for r in rows if r['curve'] == 'theta_m']
    assert {r['C/alpha [1/s]'] for r in motor} == {'0', '2.5', '4'}
    assert {r['K [1/s]'] for r in rows} == {'4'}
    starts = [r for r in motor if float(r['t [s]']) == 0.0]
    assert len(starts) == 3 and all(float(r['theta_m [rad]']) == 0.0 for r in starts)


def test_out_that_is_a_file_is_one_line_error(tmp_path: Path) -> None:
    target = tmp_path / 'file'
    target.write_text('')
    done = subprocess.run([sys.executable, '-c', RUN_CLI, 'figures', '--out', str(target)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    lines = done.stderr.splitlines()
    assert len(lines) == 1 and str(target) in lines[0] and 'Traceback' not in done.stderr


@pytest.mark.parametrize(('layout', 'message'), [
    ('file', '--out {out} exists and is not a directory'),
    ('under_file', '--out {out}: {base}/file is a file, not a directory'),
])
def test_out_names_the_real_problem(tmp_path: Path, layout: str, message: str) -> None:
    (tmp_path / 'file').write_text('keep me')
    out = tmp_path / 'file' if layout == 'file' else tmp_path / 'file' / 'figs'
    done = subprocess.run([sys.executable, '-c', RUN_CLI, 'figures', '--out', str(out)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and done.stdout == ''
    assert done.stderr == f'servo-backlash: error: {message.format(out=out, base=tmp_path)}\n'
    assert (tmp_path / 'file').read_text() == 'keep me'
