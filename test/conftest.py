"""Test-wide ROS 2 isolation: localhost-only discovery and a private ROS_DOMAIN_ID per test.

At import (before any test can start rclpy or a node process) discovery is confined to this
machine and the run gets a domain id of its own, so a developer's ROS_DOMAIN_ID (a real robot's)
is never joined. Tests that start ROS participants take ``ros_domain_id`` (or ``ros_env`` for
``subprocess.Popen(env=...)``) to get a further id that the run's recent tests did not use, so
leftovers of one test cannot talk to the next.
"""

from __future__ import annotations

import itertools
import os

import pytest

__all__ = ['DOMAIN_ID_MIN', 'DOMAIN_ID_MAX', 'domain_id_for', 'ros_domain_id', 'ros_env']

# Domain ids 1..101: 0 is ROS's default (what other programs on the machine use) and 101 is the
# largest id whose DDS ports stay below Linux's ephemeral range.
DOMAIN_ID_MIN = 1
DOMAIN_ID_MAX = 101
_DOMAIN_COUNT = DOMAIN_ID_MAX - DOMAIN_ID_MIN + 1

# Offset from the pid, so that two test runs at the same time start far apart.
_RUN_OFFSET = os.getpid() % _DOMAIN_COUNT
_test_counter = itertools.count(1)


def domain_id_for(run_offset: int, index: int) -> int:
    """Domain id number ``index`` (0: the run's default) of the run at ``run_offset``."""
    return DOMAIN_ID_MIN + (run_offset + index) % _DOMAIN_COUNT


os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ['ROS_DOMAIN_ID'] = str(domain_id_for(_RUN_OFFSET, 0))


@pytest.fixture
def ros_domain_id(monkeypatch: pytest.MonkeyPatch) -> int:
    """A ROS_DOMAIN_ID in 1..101, set in os.environ for the test's duration.

    It differs from the run's default and from the ids of the previous 99 tests that took this
    fixture. Child processes inherit it; rclpy.init() in the test process reads it too.
    """
    domain_id = domain_id_for(_RUN_OFFSET, next(_test_counter))
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return domain_id


@pytest.fixture
def ros_env(ros_domain_id: int) -> dict[str, str]:
    """A copy of os.environ with this test's ROS_DOMAIN_ID and localhost discovery, for Popen."""
    env = dict(os.environ)
    assert env['ROS_DOMAIN_ID'] == str(ros_domain_id)
    return env
