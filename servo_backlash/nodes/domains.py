"""Machine-wide ROS_DOMAIN_ID leases, so that two runs of our tools never share a domain.

The demo, the benchmarks and the test suite each pick a ROS_DOMAIN_ID of their own. Picking by
process id alone lets two runs at once on one machine land in the same id and see each other's
nodes. A lease is an exclusive ``flock`` on ``<lock_dir>/servo_backlash-ros-domain-<id>.lock``
(``lock_dir``: the system's temporary directory). An id whose lock another process holds is
skipped. The kernel drops the lock when the holder exits, even on SIGKILL, so a crashed run
never leaves an id blocked. Only our tools take leases: another ROS 2 program that uses the
same id is not seen.

Linux and macOS only (``fcntl``), like the rest of the package's process handling.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
import fcntl
import os
from pathlib import Path
import tempfile
from types import TracebackType

__all__ = ['DOMAIN_COUNT', 'DOMAIN_ID_MAX', 'DOMAIN_ID_MIN', 'DomainLease', 'cycle_from',
           'lease_domain_id']

# 0 is ROS's default (what other programs on the machine use); 101 is the largest id whose DDS
# ports stay below Linux's ephemeral range.
DOMAIN_ID_MIN = 1
DOMAIN_ID_MAX = 101
DOMAIN_COUNT = DOMAIN_ID_MAX - DOMAIN_ID_MIN + 1


class DomainLease:
    """A held ROS_DOMAIN_ID (``domain_id``) until ``release()`` (idempotent) or the end of a
    ``with`` block."""

    def __init__(self, domain_id: int, fd: int) -> None:
        self.domain_id = domain_id
        self._fd: int | None = fd

    @property
    def held(self) -> bool:
        return self._fd is not None

    def release(self) -> None:
        if self._fd is not None:
            fd, self._fd = self._fd, None
            os.close(fd)  # closing the descriptor drops its flock

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.release()

    def __repr__(self) -> str:
        return f'DomainLease({self.domain_id}, held={self.held})'


def cycle_from(first: int) -> Iterator[int]:
    """Every id of DOMAIN_ID_MIN..DOMAIN_ID_MAX once, starting at ``first`` (taken modulo the
    range) and wrapping round."""
    for k in range(DOMAIN_COUNT):
        yield DOMAIN_ID_MIN + (first - DOMAIN_ID_MIN + k) % DOMAIN_COUNT


def lock_path(domain_id: int, lock_dir: Path | None = None) -> Path:
    folder = Path(tempfile.gettempdir()) if lock_dir is None else lock_dir
    return folder / f'servo_backlash-ros-domain-{domain_id}.lock'


def _try_lock(path: Path) -> int | None:
    """A descriptor holding an exclusive flock on ``path``; None if another holds it."""
    try:
        # Read-only is enough for flock, and opens a lock file another user created (0o644).
        fd = os.open(path, os.O_RDONLY | os.O_CREAT, 0o644)
    except OSError:
        return None  # not creatable or not readable here: treated as taken
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


def lease_domain_id(candidates: Iterable[int], lock_dir: Path | None = None) -> DomainLease:
    """A lease on the first of ``candidates`` (ids in DOMAIN_ID_MIN..DOMAIN_ID_MAX) that no
    other lease holds; RuntimeError if none is free.

    A lease held in this process counts as taken too: ask for several and each gets its own.
    """
    tried: list[int] = []
    for domain_id in candidates:
        if not DOMAIN_ID_MIN <= domain_id <= DOMAIN_ID_MAX:
            raise ValueError(f'ROS_DOMAIN_ID must be in {DOMAIN_ID_MIN}..{DOMAIN_ID_MAX}, '
                             f'got {domain_id}')
        tried.append(domain_id)
        fd = _try_lock(lock_path(domain_id, lock_dir))
        if fd is not None:
            return DomainLease(domain_id, fd)
    raise RuntimeError(
        f'no free ROS_DOMAIN_ID among {len(tried)} tried: other runs hold their leases '
        f'({lock_path(tried[0] if tried else DOMAIN_ID_MIN, lock_dir).parent}/'
        'servo_backlash-ros-domain-*.lock)')
