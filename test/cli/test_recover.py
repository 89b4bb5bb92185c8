"""``servo-backlash recover IN OUT``: a cut recording made whole, judged by rosbags and mcap."""

from __future__ import annotations

import io
import json
from pathlib import Path
import struct

from analyze_samples import write_recording
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader
import pytest
from rosbags.highlevel import AnyReader

from servo_backlash.cli.main import main
from servo_backlash.core.params import PlantParams
from servo_backlash.core.simulate import simulate


def run(capsys: pytest.CaptureFixture[str], *argv: object) -> tuple[int, str, str]:
    capsys.readouterr()
    try:
        code = main(['recover', *map(str, argv)])
    except SystemExit as error:
        assert isinstance(error.code, int)
        code = error.code
    out, err = capsys.readouterr()
    assert 'Traceback' not in err
    return code, out, err


def one_error_line(outcome: tuple[int, str, str]) -> str:
    code, out, err = outcome
    assert code == 2 and out == '' and err.count('\n') == 1, outcome
    assert err.startswith('servo-backlash: error: ')
    return err


def streamed_count(data: bytes) -> int:
    """Messages mcap's streaming reader gets from ``data`` before any damage."""
    count = 0
    try:
        for _ in NonSeekingReader(io.BytesIO(data)).iter_messages(log_time_order=False):
            count += 1
    except (McapError, EOFError, ValueError, struct.error):  # the cut tail
        pass
    return count


@pytest.fixture(scope='module')
def whole(tmp_path_factory: pytest.TempPathFactory) -> Path:
    result = simulate(PlantParams(4.0, 1.0, 2.5, 1.0), [0.0], [10.0], 6.0, 200.0)
    return write_recording(tmp_path_factory.mktemp('whole') / 'r.mcap', result,
                           chunk_size=4096)


@pytest.mark.parametrize('fraction', [0.5, 0.9, 1.0])
def test_recovered_file_reads_in_rosbags(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                         whole: Path, fraction: float) -> None:
    data = whole.read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:int(len(data) * fraction)])
    expected = streamed_count(cut.read_bytes())
    assert expected > 0
    code, out, err = run(capsys, cut, tmp_path / 'out.mcap', '--json')
    assert code == 0 and err == ''
    doc = json.loads(out)
    assert doc['messages'] == expected
    assert doc['source_complete'] is (fraction == 1.0)
    with AnyReader([tmp_path / 'out.mcap']) as reader:
        assert reader.message_count == expected
    assert cut.read_bytes() == data[:int(len(data) * fraction)]  # the source untouched
    code, out, _ = run(capsys, cut, tmp_path / 'again.mcap')
    assert code == 0 and out.startswith(f'{tmp_path / "again.mcap"}: {expected} messages')


def test_existing_output_is_one_line_and_untouched(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, whole: Path) -> None:
    target = tmp_path / 'out.mcap'
    target.write_bytes(b'keep me')
    err = one_error_line(run(capsys, whole, target))
    assert f'{target} exists; refusing to overwrite it' in err
    assert target.read_bytes() == b'keep me'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['out.mcap']


@pytest.mark.parametrize(('kind', 'match'), [
    ('text', 'is not an MCAP file'),
    ('empty', 'is empty (0 bytes)'),
    ('missing', 'no such file'),
    ('directory', 'is a directory'),
    ('device', 'is a character device, not a regular file'),
])
def test_bad_source_is_one_line_and_leaves_nothing(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, kind: str, match: str) -> None:
    source = {'device': Path('/dev/null')}.get(kind, tmp_path / 'in.mcap')
    if kind == 'text':
        source.write_text('t,motor\n0,0\n')
    elif kind == 'empty':
        source.write_bytes(b'')
    elif kind == 'directory':
        source.mkdir()
    before = sorted(p.name for p in tmp_path.iterdir())
    err = one_error_line(run(capsys, source, tmp_path / 'out.mcap'))
    assert match in err and str(source) in err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_output_in_a_missing_directory_is_one_line(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, whole: Path) -> None:
    err = one_error_line(run(capsys, whole, tmp_path / 'no' / 'out.mcap'))
    assert 'is not a directory' in err and not (tmp_path / 'no').exists()


# --- with --json, every outcome is one JSON document ------------------------------------------
@pytest.mark.parametrize('case', ['existing', 'bad_source', 'missing_directory'])
def test_json_errors_print_one_json_document(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, whole: Path, case: str) -> None:
    source, target = whole, tmp_path / 'out.mcap'
    if case == 'existing':
        target.write_bytes(b'keep me')
    elif case == 'bad_source':
        source = tmp_path / 'in.mcap'
        source.write_text('t,motor\n0,0\n')
    else:
        target = tmp_path / 'no' / 'out.mcap'
    before = sorted(p.name for p in tmp_path.iterdir())
    code, out, err = run(capsys, source, target, '--json')
    assert code == 2 and err.count('\n') == 1 and err.startswith('servo-backlash: error: ')
    doc = json.loads(out)  # exactly one document
    assert doc == {'error': err.removeprefix('servo-backlash: error: ').rstrip('\n'),
                   'source': str(source), 'destination': str(target)}
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    if case == 'existing':
        assert target.read_bytes() == b'keep me'


def test_json_success_prints_one_json_document(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, whole: Path) -> None:
    target = tmp_path / 'out.mcap'
    code, out, err = run(capsys, whole, target, '--json')
    doc = json.loads(out)
    assert code == 0 and err == ''
    assert doc['destination'] == str(target) and doc['source_complete'] is True
    with AnyReader([target]) as reader:  # rosbags, the independent reader
        assert doc['messages'] == reader.message_count > 0
