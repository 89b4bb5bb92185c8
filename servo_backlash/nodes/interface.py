"""The names and QoS of the nodes' interface: every node and client takes its profiles here.

``events``, ``plant_description`` and ``predictions`` are reliable and transient local with a
history (``EVENTS_HISTORY``, ``DESCRIPTION_HISTORY``, ``PREDICTIONS_HISTORY``) for late joiners;
``input_subscribers`` is latched; the other topics are reliable and volatile. A profile's depth
is only how many messages its writer or reader queues. Why, and the limits:
docs/ros-interface.md#late-joiners.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ['COMMANDS_QOS', 'DESCRIPTION_HISTORY', 'DESCRIPTION_QOS', 'EVENTS_HISTORY',
           'EVENTS_QOS', 'HISTORY_QOS', 'LATCHED', 'NS', 'PREDICTIONS_HISTORY',
           'PREDICTIONS_QOS', 'RELIABLE', 'RELIABLE_DEEP']

NS = 1_000_000_000  # nanoseconds per second (header stamps, stamp_ns, time_origin_ns)

EVENTS_HISTORY = 10_000  # events kept for late-joining readers
DESCRIPTION_HISTORY = 100  # plant descriptions (parameter sets, restarts) kept likewise
PREDICTIONS_HISTORY = 100  # the analysis node's predictions (per joint and parameter set)

EVENTS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=EVENTS_HISTORY,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
DESCRIPTION_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=DESCRIPTION_HISTORY,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
PREDICTIONS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=PREDICTIONS_HISTORY,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

# By a topic's last name: the profile a reader takes to receive that topic's history.
HISTORY_QOS = {'events': EVENTS_QOS, 'plant_description': DESCRIPTION_QOS,
               'predictions': PREDICTIONS_QOS}

# The last message only, for a late reader: input_subscribers; watch's reader of
# plant_description (which needs the latest only).
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)

# The plant's reliable joint_states and /diagnostics, /clock, watch's reader of half_cycle.
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
# The analysis node's outputs and recorder, step's commands and its reader of live events.
RELIABLE_DEEP = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
# The plant's command subscriptions (input_angle, commands, joint_trajectory): a burst of
# commands waits in the queue for the ticks that apply it.
COMMANDS_QOS = QoSProfile(depth=100_000, reliability=ReliabilityPolicy.RELIABLE)
