"""The one exception type of the recording library."""

from __future__ import annotations

__all__ = ['RecordingError']


class RecordingError(Exception):
    """Writing or reading an MCAP recording failed.

    Raised for: a message definition that cannot be found or parsed, an output file or
    directory that cannot be created (permission denied, not a directory), a write that
    failed on the device (ENOSPC, EIO: the original OSError is the ``__cause__``), use of a
    recorder after it failed or finished, a file that is not MCAP, and a topic that is
    missing, ambiguous or of the wrong message type. Only never-overwrite is different: an
    existing output file raises ``FileExistsError``, as ``open(path, 'xb')`` does.
    """
