"""File handling of the recorder: never overwrite, names, byte accounting, salvage.

``TrackedFile`` sits between mcap's Writer and the OS file. mcap's Writer hands over whole
records (or the magic) in each ``write`` call, so the offset after the last ``write`` that
completed, ``committed``, is always a record boundary; after a failed write the file is cut
back there (``salvage``).
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import suppress
import errno
import os
from pathlib import Path
import time
from typing import BinaryIO

from mcap.data_stream import RecordBuilder
from mcap.records import DataEnd, Footer

from servo_backlash.recording.errors import RecordingError
from servo_backlash.recording.mcap_scan import MAGIC

__all__ = [
    'TrackedFile', 'open_new_file', 'rotated_path', 'check_no_rotated_siblings',
    'unique_path', 'salvage', 'closing_tail',
]


def closing_tail() -> bytes:
    """DataEnd (no CRC) + Footer without summary + magic: 50 bytes that close a file."""
    builder = RecordBuilder()
    DataEnd(data_section_crc=0).write(builder)
    Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(builder)
    return bytes(builder.end()) + MAGIC


class TrackedFile:
    """A binary file that counts its bytes and writes each buffer completely.

    Attributes:
        path: where it is.
        committed: offset after the last fully written buffer (a record boundary).
        header_end: offset after magic + Header (0 until the Header is written).
        summary_start: offset where ``finish()`` began writing DataEnd + summary, or None.
    """

    def __init__(self, raw: BinaryIO, path: Path) -> None:
        self.raw = raw
        self.path = path
        self.position = 0
        self.committed = 0
        self.header_end = 0
        self.summary_start: int | None = None
        self.closed = False

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data).cast('B')
        done = 0
        while done < len(view):
            count = self.raw.write(view[done:])
            if not count:
                raise OSError(errno.EIO, f'write to {self.path} made no progress')
            done += count
            self.position += count
        self.committed = self.position
        return done

    def tell(self) -> int:
        return self.position

    def flush(self) -> None:
        self.raw.flush()

    def flush_to_disk(self, fsync: bool) -> None:
        """Flush Python's buffers and, if ``fsync``, the OS's (skipped for fileless fakes)."""
        self.raw.flush()
        if not fsync:
            return
        try:
            descriptor = self.raw.fileno()
        except (AttributeError, OSError, ValueError):
            return
        os.fsync(descriptor)

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self.raw.close()


def open_new_file(path: Path, opener: Callable[[Path], BinaryIO] | None) -> BinaryIO:
    """Create ``path`` (and its directory) for writing; never opens an existing file."""
    directory = path.parent
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise RecordingError(f'cannot record into {directory}: not a directory') from None
    except OSError as error:
        raise RecordingError(
            f'cannot create directory {directory}: {error.strerror or error}') from error
    try:
        if opener is not None:
            return opener(path)
        return open(path, 'xb', buffering=0)
    except FileExistsError:
        raise FileExistsError(
            errno.EEXIST, 'recording exists and is never overwritten; choose a new name '
            '(servo_backlash.recording.unique_path)', str(path)) from None
    except PermissionError as error:
        raise RecordingError(
            f'cannot create {path}: permission denied (is {directory} writable?)') from error
    except OSError as error:
        raise RecordingError(f'cannot create {path}: {error.strerror or error}') from error


def rotated_path(base: Path, index: int) -> Path:
    """``run.mcap``, 1 -> ``run_0001.mcap`` (index 0 is ``base`` itself)."""
    return base if index == 0 else base.with_name(f'{base.stem}_{index:04d}{base.suffix}')


def _rotated_siblings(base: Path) -> list[Path]:
    if not base.parent.is_dir():
        return []
    return sorted(base.parent.glob(f'{base.stem}_[0-9][0-9][0-9][0-9]{base.suffix}'))


def check_no_rotated_siblings(base: Path) -> None:
    """FileExistsError if a rotation of ``base`` could land on an existing file."""
    existing = _rotated_siblings(base)
    if existing:
        raise FileExistsError(
            errno.EEXIST, 'rotated recording exists and is never overwritten; choose a new '
            'name (servo_backlash.recording.unique_path)', str(existing[0]))


def unique_path(directory: str | os.PathLike[str], stem: str, suffix: str = '.mcap', *,
                now: float | None = None) -> Path:
    """A path ``directory/<stem>_<YYYYmmdd-HHMMSS>[-N]<suffix>`` that does not exist yet.

    Neither the file nor any of its rotated names (``_0001`` ...) exists; ``-N`` counts up
    from 1 on a clash. The directory is not created. Two processes racing for the same
    name are still safe: the loser's recorder raises FileExistsError.
    """
    if not stem or '/' in stem or os.sep in stem:
        raise ValueError(f'stem must be a plain file name part, got {stem!r}')
    folder = Path(directory)
    stamp = time.strftime('%Y%m%d-%H%M%S', time.localtime(now))
    candidate = folder / f'{stem}_{stamp}{suffix}'
    counter = 1
    while candidate.exists() or _rotated_siblings(candidate):
        candidate = folder / f'{stem}_{stamp}-{counter}{suffix}'
        counter += 1
    return candidate


def salvage(stream: TrackedFile) -> tuple[str, bool]:
    """After a failed write: leave ``stream``'s file readable; returns (what, deleted).

    Cuts the file back to its last record boundary (before the summary if ``finish()``
    had begun), then tries to append ``closing_tail()``. A file without a whole Header is
    deleted instead.
    """
    keep = stream.committed if stream.summary_start is None else stream.summary_start
    raw = stream.raw
    try:
        if stream.header_end == 0 or keep < stream.header_end:
            with suppress(OSError):
                stream.close()
            stream.path.unlink(missing_ok=True)
            return 'the file held no complete record and was deleted', True
        try:
            raw.truncate(keep)
            raw.seek(keep)
        except (OSError, ValueError) as error:
            return (f'cutting it back to {keep} B failed too ({error}); its last chunk may '
                    'be partial: read it with read_series or recover_file', False)
        try:
            stream.write(closing_tail())
            stream.flush_to_disk(True)
            return (f'it was closed without a summary after its last complete record '
                    f'({keep} B); every reader opens it', False)
        except OSError:
            with suppress(OSError, ValueError):
                raw.truncate(keep)
            return (f'it ends after its last complete record ({keep} B) without a footer: '
                    'read it with read_series or rewrite it with recover_file', False)
    finally:
        with suppress(OSError):
            stream.close()
