"""QoS of the plant's record topics, for the plant and for whoever records them.

What the plant did since it started must reach a reader that joins late (a recorder that
discovery showed only after the first command): ``events`` and ``plant_description`` are
reliable and transient local with a history deep enough for a run, so a late-joining
transient-local reader gets the last ``EVENTS_HISTORY`` events and the last
``DESCRIPTION_HISTORY`` descriptions (every parameter set) the plant published, in order,
before the live ones. A volatile reader (``watch``, ``step``) matches them as well and gets the
live messages only. Samples (``joint_states``) have no such history: a recorder holds them
from the moment it matched.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ['DESCRIPTION_HISTORY', 'DESCRIPTION_QOS', 'EVENTS_HISTORY', 'EVENTS_QOS',
           'HISTORY_QOS']

EVENTS_HISTORY = 10_000  # events kept for late-joining readers
DESCRIPTION_HISTORY = 100  # plant descriptions (parameter sets, restarts) kept likewise

EVENTS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=EVENTS_HISTORY,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
DESCRIPTION_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=DESCRIPTION_HISTORY,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

# By a topic's last name: the profile a reader takes to receive that topic's history.
HISTORY_QOS = {'events': EVENTS_QOS, 'plant_description': DESCRIPTION_QOS}
