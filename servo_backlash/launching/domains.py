"""Machine-wide ROS_DOMAIN_ID leases, so that two runs of our tools never share a domain.

Picking an id by process id alone lets two runs at once land in the same one. A lease is an
exclusive ``flock`` on ``<lock_dir>/servo_backlash-ros-domain-<id>.lock`` (``lock_dir``:
$SERVO_BACKLASH_LOCK_DIR, else /tmp, which every user and $TMPDIR shares); an id whose lock
another process holds is skipped. The kernel drops the lock with the last descriptor, even on
SIGKILL, and child nodes inherit the descriptors (``held_fds``, passed by
``processes.NodeProcess``), so an id stays leased while a node of a killed run lives. Only our
tools take leases (docs/limits.md#ros-domains-and-tools). Linux and macOS only (``fcntl``); the
demo, the benchmarks and the tests use it, no node imports it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
import fcntl
import os
from pathlib import Path
import sys
import tempfile
from types import TracebackType

__all__ = ['DOMAIN_COUNT', 'DOMAIN_ID_MAX', 'DOMAIN_ID_MIN', 'DomainLease', 'cycle_from',
           'from_this_process', 'held_fds', 'lease_domain_id', 'LOCK_DIR_VARIABLE',
           'lock_path', 'ROS_DOMAIN_ID_MAX', 'run_in_domain']

# 0 is ROS's default (what other programs on the machine use); 101 is the largest id whose DDS
# ports stay below Linux's ephemeral range.
DOMAIN_ID_MIN = 1
DOMAIN_ID_MAX = 101
DOMAIN_COUNT = DOMAIN_ID_MAX - DOMAIN_ID_MIN + 1

# The largest ROS_DOMAIN_ID the nodes take on Linux: rmw_fastrtps computes the DDS ports as
# 7400 + 250 * id + offsets and refuses an id above 232 ("port number is too high"); ids in
# 102..232 work but their ports may meet the kernel's ephemeral range (ROS 2 docs, "The
# ROS_DOMAIN_ID").
ROS_DOMAIN_ID_MAX = 232

LOCK_DIR_VARIABLE = 'SERVO_BACKLASH_LOCK_DIR'

_held: set[int] = set()  # the descriptors of this process's live leases


class DomainLease:
    """A held ROS_DOMAIN_ID (``domain_id``) until ``release()`` (idempotent) or the end of a
    ``with`` block."""

    def __init__(self, domain_id: int, fd: int) -> None:
        self.domain_id = domain_id
        self._fd: int | None = fd
        _held.add(fd)

    @property
    def held(self) -> bool:
        return self._fd is not None

    def fileno(self) -> int:
        """The descriptor that holds the lock (ValueError once released)."""
        if self._fd is None:
            raise ValueError(f'{self!r} is released')
        return self._fd

    def release(self) -> None:
        if self._fd is not None:
            fd, self._fd = self._fd, None
            _held.discard(fd)
            os.close(fd)  # the flock goes with the last descriptor (children may hold it too)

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


def from_this_process() -> Iterator[int]:
    """``cycle_from`` where this process's id falls: runs started together try other ids
    first."""
    return cycle_from(1 + os.getpid() % DOMAIN_COUNT)


def held_fds() -> tuple[int, ...]:
    """The descriptors of this process's live leases: pass them to child processes
    (``subprocess.Popen(pass_fds=...)``) so that their ids stay leased while the children
    live."""
    return tuple(sorted(_held))


def lock_path(domain_id: int, lock_dir: Path | None = None) -> Path:
    """The lock file of ``domain_id`` in ``lock_dir`` (default: see the module docstring)."""
    if lock_dir is None:
        configured = os.environ.get(LOCK_DIR_VARIABLE)
        if configured:
            lock_dir = Path(configured)
        else:
            lock_dir = Path('/tmp') if os.path.isdir('/tmp') else Path(tempfile.gettempdir())
    return lock_dir / f'servo_backlash-ros-domain-{domain_id}.lock'


def _open_lock_file(path: Path) -> int:
    """A read-only descriptor of ``path``, created 0o644 whatever the umask (read-only is
    enough for flock; a file of another user opens without O_CREAT, which
    fs.protected_regular would refuse in a sticky folder)."""
    while True:
        try:
            return os.open(path, os.O_RDONLY)
        except FileNotFoundError:
            pass
        try:
            fd = os.open(path, os.O_RDONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            continue  # another process created it meanwhile: open that one
        os.fchmod(fd, 0o644)
        return fd


def _try_lock(path: Path) -> int | None:
    """A descriptor holding an exclusive flock on ``path``; None if another process holds it.
    PermissionError if the file cannot be read; RuntimeError if it cannot be locked."""
    try:
        fd = _open_lock_file(path)
    except PermissionError:
        raise
    except OSError as error:
        raise RuntimeError(f'cannot use the ROS_DOMAIN_ID lock file {path}: {error}') from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    except OSError as error:  # e.g. EBADF where flock is emulated (NFS), ENOLCK
        os.close(fd)
        raise RuntimeError(f'cannot lock {path}: {error}') from None
    return fd


def lease_domain_id(candidates: Iterable[int], lock_dir: Path | None = None) -> DomainLease:
    """A lease on the first of ``candidates`` (ids in DOMAIN_ID_MIN..DOMAIN_ID_MAX) that no
    other lease holds; RuntimeError if none is free.

    A lease held in this process counts as taken too: ask for several and each gets its own.
    """
    tried: list[int] = []
    unreadable: list[Path] = []
    for domain_id in candidates:
        if not DOMAIN_ID_MIN <= domain_id <= DOMAIN_ID_MAX:
            raise ValueError(f'ROS_DOMAIN_ID must be in {DOMAIN_ID_MIN}..{DOMAIN_ID_MAX}, '
                             f'got {domain_id}')
        tried.append(domain_id)
        path = lock_path(domain_id, lock_dir)
        try:
            fd = _try_lock(path)
        except PermissionError:
            unreadable.append(path)  # (not ours to lock: skipped like a held one)
            continue
        if fd is not None:
            return DomainLease(domain_id, fd)
    folder = lock_path(DOMAIN_ID_MIN, lock_dir).parent
    why = f'; {len(unreadable)} of their lock files not readable, e.g. {unreadable[0]}' if (
        unreadable) else ''
    raise RuntimeError(f'no free ROS_DOMAIN_ID among {len(tried)} tried: other runs hold their '
                       f'leases ({folder}/servo_backlash-ros-domain-*.lock){why}')


def run_in_domain(run: Callable[[int], int], domain_id: int | None, name: str) -> int:
    """``run(domain_id)``, or without an id ``run`` in one leased for it
    (``from_this_process``); if none is free, ``name: why; pass --domain-id`` on stderr and 2.
    For the benchmarks' ``--domain-id``."""
    if domain_id is not None:
        return run(domain_id)
    try:
        lease = lease_domain_id(from_this_process())
    except RuntimeError as error:
        print(f'{name}: {error}; pass --domain-id', file=sys.stderr)
        return 2
    with lease:
        return run(lease.domain_id)
