"""Test-wide ROS 2 isolation: localhost-only discovery and a private ROS_DOMAIN_ID per test.

At import (before any test can start rclpy or a node process) discovery is confined to this
machine and the run leases a domain id of its own (servo_backlash.launching.domains: held
machine-wide, so another test run, demo or benchmark at the same time never gets it), so a
developer's ROS_DOMAIN_ID (a real robot's) is never joined. Tests that start ROS participants
take ``ros_domain_id`` (``module_ros_domain_id`` for a module-scoped run; ``ros_env`` for
``subprocess.Popen(env=...)``) to lease a further id that the run's recent tests did not use,
so leftovers of one test cannot talk to the next. Fast DDS takes the tests' profile
(test/fastdds_profile.xml: heartbeats every 100 ms) unless one is set already.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
import itertools
import os
from pathlib import Path

import pytest

from servo_backlash.launching.domains import DOMAIN_COUNT, DOMAIN_ID_MIN, lease_domain_id

__all__ = ['leased_ros_domain_id', 'module_ros_domain_id', 'ros_domain_id', 'ros_env']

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
# DDS writers' heartbeats every 100 ms, for this process and the nodes it starts (see the file).
os.environ.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE',
                      str(Path(__file__).with_name('fastdds_profile.xml')))


@contextmanager
def leased_ros_domain_id() -> Iterator[int]:
    """The run's next ROS_DOMAIN_ID (in 1..101) that no other lease holds, leased and set in
    os.environ (with localhost discovery) for the ``with`` block; both restored afterwards.

    It differs from the run's default and from the ids of this run's recent leases (at least
    the previous 99 when no other run holds any). Child processes inherit it; rclpy.init() in
    this process reads it too.
    """
    with lease_domain_id(itertools.islice(_ids, DOMAIN_COUNT)) as lease, \
            pytest.MonkeyPatch.context() as patch:
        patch.setenv('ROS_DOMAIN_ID', str(lease.domain_id))
        patch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        yield lease.domain_id


@pytest.fixture
def ros_domain_id() -> Iterator[int]:
    """A ROS_DOMAIN_ID leased for the test's duration (``leased_ros_domain_id``)."""
    with leased_ros_domain_id() as domain_id:
        yield domain_id


@pytest.fixture(scope='module')
def module_ros_domain_id() -> Iterator[int]:
    """A ROS_DOMAIN_ID leased for a test module's duration, for a module-scoped run that
    several tests read (``leased_ros_domain_id``)."""
    with leased_ros_domain_id() as domain_id:
        yield domain_id


@pytest.fixture
def ros_env(ros_domain_id: int) -> dict[str, str]:
    """A copy of os.environ with this test's ROS_DOMAIN_ID and localhost discovery, for Popen."""
    env = dict(os.environ)
    assert env['ROS_DOMAIN_ID'] == str(ros_domain_id)
    return env
