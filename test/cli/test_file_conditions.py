"""One wording per condition of a recording, the same in every command that reads one.

An empty file is refused (``is empty (0 bytes)``), a file cut short is *truncated* and a file
with unreadable bytes inside is *damaged*, with the byte offset of the damage; ``analyze``,
``identify`` and ``recover`` say it alike. The damaged files are real recordings with one
byte flipped inside a chunk's compressed records (the first chunk also holds the Schema and
Channel records); where the damage is comes from mcap's own reading of the intact file.
"""

from __future__ import annotations

from pathlib import Path

from analyze_samples import jittered_times, model_metadata, write_recording
from cli_run import run_cli
from mcap.reader import make_reader
import pytest

from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.simulate import simulate_at

COMMANDS = ('analyze', 'identify', 'recover')
DONE = {'analyze': 'analyzed', 'identify': 'identified from'}


@pytest.fixture(scope='module')
def whole(tmp_path_factory: pytest.TempPathFactory) -> Path:
    times = jittered_times(8.0, 1000.0, seed=3)
    params = PlantParams(4.0, 1.0, 1.0, 1.0)
    run = simulate_at(params, [0.5], [4.0], times)
    return write_recording(tmp_path_factory.mktemp('conditions') / 'whole.mcap', run,
                           inputs=((0.5, 4.0),), chunk_size=64 << 10,
                           metadata=model_metadata(params))


def chunk_starts(path: Path) -> list[tuple[int, int]]:
    """(start offset, offset of the compressed records) of each chunk, by mcap's index."""
    with path.open('rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    return sorted((c.chunk_start_offset, c.chunk_start_offset + c.chunk_length
                   - c.compressed_size) for c in summary.chunk_indexes)


def make(condition: str, whole: Path, tmp_path: Path) -> tuple[Path, str]:
    """The file of ``condition`` and the words that must name it."""
    path = tmp_path / f'{condition}.mcap'
    data = bytearray(whole.read_bytes())
    if condition == 'empty':
        path.write_bytes(b'')
        return path, f'{path} is empty (0 bytes): not an MCAP recording'
    if condition == 'truncated':
        cut = int(len(data) * 0.6)
        path.write_bytes(data[:cut])
        return path, f'truncated (cut short at byte {cut}, inside the record at byte '
    chunks = chunk_starts(whole)
    assert len(chunks) >= 3
    start, records = chunks[0 if condition == 'damaged_first' else len(chunks) // 2]
    data[records + 100] ^= 0x5A
    path.write_bytes(data)
    return path, f'damaged (chunk at byte {start} unreadable ('


def run(capsys: pytest.CaptureFixture[str], argv: list[str]) -> tuple[int, str, str]:
    return run_cli(capsys, argv)


def argv(command: str, path: Path, tmp_path: Path) -> list[str]:
    if command == 'recover':
        return ['recover', str(path), str(tmp_path / 'out.mcap')]
    return [command, str(path), '--quiet']


@pytest.mark.parametrize('command', COMMANDS)
def test_an_empty_file_is_one_line(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                   whole: Path, command: str) -> None:
    path, words = make('empty', whole, tmp_path)
    before = sorted(tmp_path.iterdir())
    code, out, err = run(capsys, argv(command, path, tmp_path))
    assert (code, out, err) == (2, '', f'servo-backlash: error: {words}\n')
    assert sorted(tmp_path.iterdir()) == before


@pytest.mark.parametrize('condition', ['truncated', 'damaged', 'damaged_first'])
@pytest.mark.parametrize('command', ['analyze', 'identify'])
def test_a_file_is_called_truncated_or_damaged_alike(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, whole: Path, command: str,
        condition: str) -> None:
    path, words = make(condition, whole, tmp_path)
    code, _, err = run(capsys, argv(command, path, tmp_path))
    other = 'damaged' if condition == 'truncated' else 'truncated'
    assert code == 2 and other not in err, err
    warning = err.splitlines()[-1]
    assert warning.startswith(f'servo-backlash: warning: {path} is {words}'), err
    assert warning.endswith(f'; {DONE[command]} what was readable'), err


@pytest.mark.parametrize('condition', ['truncated', 'damaged', 'damaged_first'])
def test_recover_names_the_condition_alike(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                           whole: Path, condition: str) -> None:
    path, words = make(condition, whole, tmp_path)
    code, out, err = run(capsys, argv('recover', path, tmp_path))
    other = 'damaged' if condition == 'truncated' else 'truncated'
    assert code == 0 and err == '' and other not in out, (out, err)
    state = words.replace(' (', ': ', 1)  # "truncated: cut short ..." in the report's brackets
    assert out.startswith(f'{tmp_path / "out.mcap"}: ') and ' 4 topics copied ' in out, out
    assert f'copied from {path} ({state}' in out, out
