"""The one exception type of the recording library, and the wording of a file's condition.

A recording that cannot be read completely is *truncated* (cut short: a killed recorder, a copy
that stopped) or *damaged* (bytes inside it that cannot be read; the byte offset is in the
problem), worded the same by ``analyze``, ``identify`` and ``recover`` (docs/cli.md#recover). An
empty file is neither: it holds no recording and is refused (``empty_file``).
"""

from __future__ import annotations

from collections.abc import Sequence
import os

__all__ = ['RecordingError', 'Truncation', 'condition', 'condition_note', 'empty_file',
           'file_state', 'TRUNCATED', 'DAMAGED']

TRUNCATED = 'truncated'
DAMAGED = 'damaged'


class RecordingError(Exception):
    """Writing or reading an MCAP recording failed.

    Raised for: a message definition that cannot be found or parsed, an output file or
    directory that cannot be created (permission denied, not a directory), a write that
    failed on the device (ENOSPC, EIO: the original OSError is the ``__cause__``), use of a
    recorder after it failed or finished, a file that is empty or not MCAP, and a topic that
    is missing, ambiguous or of the wrong message type. Only never-overwrite is different: an
    existing output file raises ``FileExistsError``, as ``open(path, 'xb')`` does.
    """


class Truncation(str):
    """A problem of a file that was cut short; every other problem is damage inside it."""

    __slots__ = ()


def empty_file(path: str | os.PathLike[str]) -> str:
    """The one line for a file of 0 bytes."""
    return f'{path} is empty (0 bytes): not an MCAP recording'


def condition(problems: Sequence[str]) -> str:
    """``'truncated'`` if every problem is a ``Truncation`` (or none is named), else
    ``'damaged'``."""
    return TRUNCATED if all(isinstance(p, Truncation) for p in problems) else DAMAGED


def condition_note(problems: Sequence[str]) -> str:
    """``the file is truncated: <problems>`` (or ``damaged``), for the end of a message."""
    return f'the file is {condition(problems)}: {"; ".join(problems) or "unfinished"}'


def file_state(path: object, problems: Sequence[str]) -> str:
    """``PATH is truncated (<problems>)`` (or ``damaged``), the start of a warning."""
    return f'{path} is {condition(problems)} ({"; ".join(problems) or "unfinished"})'
