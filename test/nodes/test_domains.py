"""Machine-wide ROS_DOMAIN_ID leases (servo_backlash.nodes.domains), in a private lock folder."""

from __future__ import annotations

from pathlib import Path
import subprocess
import sys

import pytest

from servo_backlash.nodes.domains import (
    cycle_from,
    DOMAIN_COUNT,
    DOMAIN_ID_MAX,
    DOMAIN_ID_MIN,
    lease_domain_id,
    lock_path,
)

# A child that leases ids from argv[2] on in the lock folder argv[1], prints each and waits.
HOLDER = """
import sys
from pathlib import Path
from servo_backlash.nodes.domains import cycle_from, lease_domain_id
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


def test_an_unusable_lock_folder_counts_as_taken(tmp_path: Path) -> None:
    missing = tmp_path / 'no_such_folder'
    with pytest.raises(RuntimeError, match='no free ROS_DOMAIN_ID among 3 tried'):
        lease_domain_id([1, 2, 3], missing)
