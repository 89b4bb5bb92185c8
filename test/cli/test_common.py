"""Shared CLI helpers: ``write_file`` (never half-written, never overwritten) and the model
flags' ranges."""

from __future__ import annotations

import argparse
from collections.abc import Callable
import errno
import os
from pathlib import Path

import pytest

from servo_backlash.cli import common
from servo_backlash.cli.common import model_float, write_file
from servo_backlash.cli.main import CliError
from servo_backlash.core.model.params import LIMITS


def full_disk_after(text: str) -> Callable[[Path], None]:
    """A ``write`` that writes ``text`` into the file, then fails as a full disk does."""
    def write(target: Path) -> None:
        with target.open('x') as handle:
            handle.write(text)
            handle.flush()
            raise OSError(errno.ENOSPC, 'No space left on device')
    return write


def test_a_finished_file_appears_under_its_name(tmp_path: Path) -> None:
    path = tmp_path / 'out.csv'
    write_file(path, lambda target: target.write_text('a,b\n'))
    assert path.read_text() == 'a,b\n'
    assert [p.name for p in tmp_path.iterdir()] == ['out.csv']


@pytest.mark.parametrize('replace', [False, True])
def test_a_failed_write_leaves_nothing_behind(tmp_path: Path, replace: bool) -> None:
    path = tmp_path / 'out.csv'
    with pytest.raises(CliError, match=r'cannot write .*out\.csv: No space left on device'):
        write_file(path, full_disk_after('half a ro'), replace=replace)
    assert list(tmp_path.iterdir()) == []


def test_a_failed_replacement_keeps_the_old_file(tmp_path: Path) -> None:
    path = tmp_path / 'fig.csv'
    path.write_text('the good one\n')
    with pytest.raises(CliError, match='cannot write'):
        write_file(path, full_disk_after('half'), replace=True)
    assert path.read_text() == 'the good one\n'
    assert [p.name for p in tmp_path.iterdir()] == ['fig.csv']
    write_file(path, lambda target: target.write_text('new\n'), replace=True)
    assert path.read_text() == 'new\n'


@pytest.mark.parametrize('existing', ['file', 'dangling symlink'])
def test_an_existing_name_is_never_overwritten(tmp_path: Path, existing: str) -> None:
    path = tmp_path / 'out.csv'
    if existing == 'file':
        path.write_text('keep me')
    else:
        path.symlink_to(tmp_path / 'nowhere')
    calls: list[Path] = []
    with pytest.raises(CliError, match=r'out\.csv exists; refusing to overwrite it'):
        write_file(path, calls.append)
    assert calls == []
    assert path.is_symlink() or path.read_text() == 'keep me'


def test_a_name_taken_while_writing_is_not_overwritten(tmp_path: Path) -> None:
    path = tmp_path / 'out.csv'

    def write(target: Path) -> None:
        target.write_text('ours')
        path.write_text('theirs')  # another process got there first

    with pytest.raises(CliError, match='exists; refusing to overwrite it'):
        write_file(path, write)
    assert path.read_text() == 'theirs'
    assert [p.name for p in tmp_path.iterdir()] == ['out.csv']


@pytest.mark.parametrize('code', [errno.EPERM, errno.EOPNOTSUPP])
def test_without_hard_links_the_name_is_claimed_then_moved_into(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, code: int) -> None:
    """(vfat, some FUSE and SMB mounts refuse os.link.)"""
    def no_links(source: object, target: object) -> None:
        raise OSError(code, os.strerror(code))

    monkeypatch.setattr(common.os, 'link', no_links)
    path = tmp_path / 'out.csv'
    write_file(path, lambda target: target.write_text('done\n'))
    assert path.read_text() == 'done\n'
    assert [p.name for p in tmp_path.iterdir()] == ['out.csv']

    def someone_else_first(target: Path) -> None:
        target.write_text('ours')
        path.with_name('taken.csv').write_text('theirs')

    with pytest.raises(CliError, match='taken.csv exists; refusing to overwrite it'):
        write_file(tmp_path / 'taken.csv', someone_else_first)
    assert (tmp_path / 'taken.csv').read_text() == 'theirs'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['out.csv', 'taken.csv']


def test_other_errors_pass_through_and_clean_up(tmp_path: Path) -> None:
    def write(target: Path) -> None:
        target.write_text('partial')
        raise ValueError('format not supported')

    with pytest.raises(ValueError, match='format not supported'):
        write_file(tmp_path / 'plot.png', write)
    assert list(tmp_path.iterdir()) == []


def test_the_temporary_file_keeps_the_suffix(tmp_path: Path) -> None:
    """(matplotlib picks the format from it.)"""
    seen: list[Path] = []

    def write(target: Path) -> None:
        seen.append(target)
        target.write_text('<svg/>')

    write_file(tmp_path / 'plot.svg', write)
    assert seen[0].suffix == '.svg' and seen[0].name.startswith('.sb-')
    assert len(seen[0].name) == len('.sb-') + 12 + len('.svg')  # short: long names still fit
    assert seen[0].parent == tmp_path


@pytest.mark.parametrize('name', sorted(LIMITS))
def test_model_flags_take_exactly_the_model_limits(name: str) -> None:
    low, high = LIMITS[name]
    parse = model_float(name)
    assert parse(repr(low)) == low and parse(repr(high)) == high
    below = low * 10.0 if low < 0.0 else low / 10.0 if low > 0.0 else -1e-300
    for outside in (high * 10.0, -1.0 if low >= 0.0 else low - 1.0, below):
        with pytest.raises(argparse.ArgumentTypeError, match=r'must be in \['):
            parse(repr(outside))


def test_gain_zero_is_refused() -> None:
    with pytest.raises(argparse.ArgumentTypeError, match=r"must be in \[1e-06, 1e\+06\], got '0'"):
        model_float('velocity_constant')('0')
