"""Test-wide ROS 2 isolation: localhost-only discovery and a private ROS_DOMAIN_ID per test.

At import (before any test can start rclpy or a node process) discovery is confined to this
machine and the run leases a domain id of its own (servo_backlash.nodes.domains: held
machine-wide, so another test run, demo or benchmark at the same time never gets it), so a
developer's ROS_DOMAIN_ID (a real robot's) is never joined. Tests that start ROS participants
take ``ros_domain_id`` (or ``ros_env`` for ``subprocess.Popen(env=...)``) to lease a further id
that the run's recent tests did not use, so leftovers of one test cannot talk to the next.
"""

from __future__ import annotations

from collections.abc import Iterator
import itertools
import os

import pytest

from servo_backlash.nodes.domains import DOMAIN_COUNT, DOMAIN_ID_MIN, lease_domain_id

__all__ = ['ros_domain_id', 'ros_env']

# Offset from the pid, so that two test runs at the same time start far apart.
_RUN_OFFSET = os.getpid() % DOMAIN_COUNT
_counter = itertools.count()


def _next_ids() -> Iterator[int]:
    """The run's ids in turn: each call of next() moves on, skipped ids included."""
    for index in _counter:
        yield DOMAIN_ID_MIN + (_RUN_OFFSET + index) % DOMAIN_COUNT


_ids = _next_ids()
_RUN_LEASE = lease_domain_id(itertools.islice(_ids, DOMAIN_COUNT))  # held until the run exits
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ['ROS_DOMAIN_ID'] = str(_RUN_LEASE.domain_id)


@pytest.fixture
def ros_domain_id(monkeypatch: pytest.MonkeyPatch) -> Iterator[int]:
    """A ROS_DOMAIN_ID in 1..101 leased for the test's duration, set in os.environ.

    It is the run's next id that no other lease holds: it differs from the run's default and
    from the ids of this run's recent tests (at least the previous 99 when no other run holds
    any). Child processes inherit it; rclpy.init() in the test process reads it too.
    """
    with lease_domain_id(itertools.islice(_ids, DOMAIN_COUNT)) as lease:
        monkeypatch.setenv('ROS_DOMAIN_ID', str(lease.domain_id))
        monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        yield lease.domain_id


@pytest.fixture
def ros_env(ros_domain_id: int) -> dict[str, str]:
    """A copy of os.environ with this test's ROS_DOMAIN_ID and localhost discovery, for Popen."""
    env = dict(os.environ)
    assert env['ROS_DOMAIN_ID'] == str(ros_domain_id)
    return env
