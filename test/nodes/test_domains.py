"""Machine-wide ROS_DOMAIN_ID leases (servo_backlash.launching.domains), in a private folder."""

from __future__ import annotations

import errno
import os
from pathlib import Path
import stat
import subprocess
import sys
from typing import Any

import pytest

from servo_backlash.launching import domains
from servo_backlash.launching.domains import (
    cycle_from,
    DOMAIN_COUNT,
    DOMAIN_ID_MAX,
    DOMAIN_ID_MIN,
    from_this_process,
    held_fds,
    lease_domain_id,
    LOCK_DIR_VARIABLE,
    lock_path,
    run_in_domain,
)

# A child that leases ids from argv[2] on in the lock folder argv[1], prints each and waits.
HOLDER = """
import sys
from pathlib import Path
from servo_backlash.launching.domains import cycle_from, lease_domain_id
leases = [lease_domain_id(cycle_from(int(sys.argv[2])), Path(sys.argv[1]))
          for _ in range(int(sys.argv[3]))]
print(' '.join(str(lease.domain_id) for lease in leases), flush=True)
sys.stdin.read()
"""


def hold(folder: Path, first: int, count: int = 1) -> tuple[subprocess.Popen[str], list[int]]:
    """A child process holding ``count`` leases from ``first`` on; it and their ids."""
    child = subprocess.Popen([sys.executable, '-c', HOLDER, str(folder), str(first), str(count)],
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert child.stdout is not None
    line = child.stdout.readline()
    assert line, 'the holder exited before leasing'
    return child, [int(word) for word in line.split()]


@pytest.mark.parametrize(('first', 'expected'), [
    (1, [1, 2, 3]), (101, [101, 1, 2]), (0, [101, 1, 2]), (203, [1, 2, 3])])
def test_cycle_from_wraps_round_the_range(first: int, expected: list[int]) -> None:
    ids = list(cycle_from(first))
    assert ids[:3] == expected
    assert sorted(ids) == list(range(DOMAIN_ID_MIN, DOMAIN_ID_MAX + 1))


def test_this_process_starts_where_its_id_falls() -> None:
    ids = list(from_this_process())
    assert ids[0] == DOMAIN_ID_MIN + os.getpid() % DOMAIN_COUNT
    assert sorted(ids) == list(range(DOMAIN_ID_MIN, DOMAIN_ID_MAX + 1))


def test_run_in_domain_runs_in_the_given_id_or_a_leased_one(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(LOCK_DIR_VARIABLE, str(tmp_path))
    seen: list[tuple[int, int]] = []
    before = held_fds()  # (the session's own lease, if any)

    def run(domain_id: int) -> int:
        seen.append((domain_id, len(held_fds()) - len(before)))
        return 7

    assert run_in_domain(run, 42, 'bench') == 7
    assert seen == [(42, 0)]  # the given id: no lease
    assert run_in_domain(run, None, 'bench') == 7
    assert seen[1] == (next(from_this_process()), 1)  # one lease, held while it runs
    assert held_fds() == before


def test_run_in_domain_without_a_free_id_is_one_line_and_2(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setenv(LOCK_DIR_VARIABLE, str(tmp_path))
    child, _ = hold(tmp_path, DOMAIN_ID_MIN, DOMAIN_COUNT)
    try:
        assert run_in_domain(lambda domain_id: 0, None, 'bench_x') == 2
    finally:
        child.kill()
        child.wait()
    err = capsys.readouterr().err
    assert err.startswith('bench_x: no free ROS_DOMAIN_ID') and err.endswith(
        '; pass --domain-id\n') and err.count('\n') == 1, err


def test_leases_in_one_process_get_different_ids(tmp_path: Path) -> None:
    first = lease_domain_id(cycle_from(7), tmp_path)
    second = lease_domain_id(cycle_from(7), tmp_path)
    assert (first.domain_id, second.domain_id) == (7, 8)
    first.release()
    first.release()  # idempotent
    assert not first.held and second.held
    with lease_domain_id(cycle_from(7), tmp_path) as again:
        assert again.domain_id == 7
    assert not again.held
    with pytest.raises(ValueError, match='DomainLease.7, held=False. is released'):
        again.fileno()
    second.release()


def test_another_process_lease_is_skipped_until_it_exits(tmp_path: Path) -> None:
    child, held = hold(tmp_path, 40, 2)
    try:
        assert held == [40, 41]
        with lease_domain_id(cycle_from(40), tmp_path) as lease:
            assert lease.domain_id == 42
    finally:
        child.kill()  # SIGKILL: no cleanup in the child; the kernel drops its locks
        child.wait()
    assert lock_path(40, tmp_path).exists()
    with lease_domain_id(cycle_from(40), tmp_path) as lease:
        assert lease.domain_id == 40


def test_every_id_taken_is_a_clear_error(tmp_path: Path) -> None:
    child, held = hold(tmp_path, DOMAIN_ID_MIN, DOMAIN_COUNT)
    try:
        assert sorted(held) == list(range(DOMAIN_ID_MIN, DOMAIN_ID_MAX + 1))
        with pytest.raises(RuntimeError, match=r'no free ROS_DOMAIN_ID among 101 tried'):
            lease_domain_id(cycle_from(5), tmp_path)
    finally:
        child.kill()
        child.wait()


@pytest.mark.parametrize('domain_id', [0, 102, -1])
def test_ids_outside_the_range_are_refused(tmp_path: Path, domain_id: int) -> None:
    with pytest.raises(ValueError, match=rf'ROS_DOMAIN_ID must be in 1..101, got {domain_id}'):
        lease_domain_id([domain_id], tmp_path)
    assert list(tmp_path.iterdir()) == []  # nothing created


def test_a_missing_lock_folder_is_a_clear_error(tmp_path: Path) -> None:
    missing = tmp_path / 'no_such_folder'
    with pytest.raises(RuntimeError, match='cannot use the ROS_DOMAIN_ID lock file .*'
                       'no_such_folder/servo_backlash-ros-domain-1.lock'):
        lease_domain_id([1, 2, 3], missing)


def test_lock_files_are_readable_by_all_whatever_the_umask(tmp_path: Path) -> None:
    old = os.umask(0o077)
    try:
        with lease_domain_id([5], tmp_path):
            pass
    finally:
        os.umask(old)
    assert stat.S_IMODE(lock_path(5, tmp_path).stat().st_mode) == 0o644


def test_an_unreadable_lock_file_is_skipped_and_named(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """(A file of another user with mode 0600; as root every file is readable, so the
    refusal is simulated.)"""
    lock_path(1, tmp_path).touch()
    real_open = os.open

    def refusing_open(path: Any, flags: int, mode: int = 0o777) -> int:
        if str(path).endswith('-1.lock'):
            raise PermissionError(13, 'Permission denied', str(path))
        return real_open(path, flags, mode)

    monkeypatch.setattr(domains.os, 'open', refusing_open)
    with lease_domain_id([1, 2], tmp_path) as lease:
        assert lease.domain_id == 2
    with pytest.raises(RuntimeError, match=r'among 1 tried.*1 of their lock files not '
                       r'readable, e\.g\. .*-1\.lock'):
        lease_domain_id([1], tmp_path)


def test_a_lock_that_cannot_be_taken_is_a_clear_error(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def no_locks(fd: int, operation: int) -> None:
        raise OSError(errno.ENOLCK, 'No locks available')

    monkeypatch.setattr(domains.fcntl, 'flock', no_locks)
    with pytest.raises(RuntimeError, match=r'cannot lock .*-3\.lock: .*No locks available'):
        lease_domain_id([3, 4], tmp_path)


def test_children_given_the_descriptors_keep_the_lease(tmp_path: Path) -> None:
    """A child started with pass_fds=held_fds() (as processes.NodeProcess starts the nodes)
    holds the id after the parent let go, e.g. when the parent was killed."""
    lease = lease_domain_id([9], tmp_path)
    fd = lease.fileno()
    assert fd in held_fds()
    child = subprocess.Popen([sys.executable, '-c', 'import sys; sys.stdin.read()'],
                             stdin=subprocess.PIPE, pass_fds=held_fds())
    try:
        lease.release()
        assert fd not in held_fds()
        with lease_domain_id([9, 10], tmp_path) as other:
            assert other.domain_id == 10  # 9: still held by the child
    finally:
        child.kill()
        child.wait()
    with lease_domain_id([9], tmp_path) as again:
        assert again.domain_id == 9


@pytest.mark.parametrize(('configured', 'expected'), [
    ('/var/lock/ours', '/var/lock/ours/servo_backlash-ros-domain-7.lock'),
    ('', '/tmp/servo_backlash-ros-domain-7.lock'),
    (None, '/tmp/servo_backlash-ros-domain-7.lock'),
])
def test_the_lock_folder_is_shared_by_every_tmpdir(
        monkeypatch: pytest.MonkeyPatch, configured: str | None, expected: str) -> None:
    monkeypatch.setenv('TMPDIR', '/somewhere/private')  # per-user on macOS: not used
    if configured is None:
        monkeypatch.delenv(LOCK_DIR_VARIABLE, raising=False)
    else:
        monkeypatch.setenv(LOCK_DIR_VARIABLE, configured)
    assert str(lock_path(7)) == expected
