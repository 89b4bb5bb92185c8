"""A small rclpy client that commands θi on ``input_angle`` (used by ``step``, ``steps``, demo).

Before it publishes, ``wait_for_plant`` waits until the plant's own subscription (found by its
node name, ``servo_plant`` by default, in the target namespace, through the ROS graph) has
matched this node's publisher, together with every node the plant lists on its latched
``input_subscribers`` (the subscribers of its command topic in the plant's view of the graph:
a recorder the plant has long discovered, which DDS may show this new participant seconds
later; layout in nodes/messages.py), every other compatible subscriber discovered so far, and
the nodes named in ``also``. A plant that publishes no ``input_subscribers`` (a foreign plant)
gives no list: then the set discovered so far must stay the same for ``SETTLE_S``, and a
recorder that must not miss the command is named in ``also``. After it publishes, ``confirm``
waits for the plant's account of each command: its ``input_change`` event with that θi. A
command the plant received but did not apply (beyond its ``input_limit``, or before its clock
is valid) shows as acknowledged but not applied.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
import time

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.validate_full_topic_name import validate_full_topic_name
from std_msgs.msg import Float64

from servo_backlash.nodes.client import ClientNode, topic_in

__all__ = ['Commander', 'Delivery', 'NoSubscriber', 'PLANT_NODE', 'topic_in']

COMMAND_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
EVENTS_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
PLANT_NODE = 'servo_plant'
# How long [s] the set of subscribers must stay the same before publishing: the participants
# that answer this node's discovery do so within milliseconds of each other, or a stall later.
SETTLE_S = 0.25
# How long [s] after the plant's subscription matched its events (or input_subscribers)
# publisher may still be missing from the graph (DDS announces a node's endpoints one by one).
EVENTS_GRACE_S = 0.5
# How long [s] after the plant matched its latched input_subscribers may take to arrive once
# the graph shows its publisher (then the set discovered so far is used, as without a list).
LIST_GRACE_S = 2.0
# How long [s] after every subscriber acknowledged a command its input_change may still come.
APPLY_GRACE_S = 1.0


class NoSubscriber(Exception):
    """The plant did not subscribe to the input topic within the timeout."""


@dataclass(frozen=True)
class Delivery:
    """What became of one command θi = ``value`` [rad].

    ``applied``: the plant's input_change event with this θi came back. ``acknowledged``: every
    matched subscriber acknowledged the commands (DDS; only asked when not applied).
    """

    value: float
    applied: bool
    acknowledged: bool


# The graph's name of an endpoint whose node name is not known yet (rmw's placeholder).
_UNKNOWN = '_NODE_NAMESPACE_UNKNOWN_/_NODE_NAME_UNKNOWN_'


def _full_name(namespace: str, name: str) -> str:
    return f'{namespace.rstrip("/")}/{name}'


class Commander(ClientNode):
    """Publisher of θi in its own rclpy context (``with Commander(...) as c: c.send(1.0)``).

    The node lives in ``namespace`` (a ``__ns:=`` remap in ``args`` overrides it, as for any
    ROS node) and publishes the relative topic ``input_angle``, so remaps apply.

    Args:
        namespace: the plant's namespace ('' for the root).
        use_sim_time: follow /clock for ``steps`` timing.
        args: ROS arguments for the context (``--ros-args ...``).
        domain_id: ROS_DOMAIN_ID (None: the environment's).
        plant_node: the plant's node name (in the node's namespace).
    """

    def __init__(self, namespace: str = '', *, use_sim_time: bool = False,
                 args: Sequence[str] | None = None, domain_id: int | None = None,
                 plant_node: str = PLANT_NODE) -> None:
        validate_full_topic_name(topic_in(namespace, 'input_angle'))  # NameValidationException
        self._plant_node = plant_node
        self._changes: list[float] = []  # θi of each input_change event received, in order
        # (θi, len(_changes) when sent) of each command not yet confirmed
        self._sent: list[tuple[float, int]] = []
        self.follows_events = False  # the plant's events matched: confirm by input_change
        self._listed: dict[str, int] | None = None  # the plant's latest input_subscribers
        # After wait_for_plant: the nodes the plant listed (None: it publishes no list).
        self.plant_listeners: tuple[str, ...] | None = None
        super().__init__('servo_commander', namespace, args=args, domain_id=domain_id,
                         use_sim_time=use_sim_time)

    def _setup(self) -> None:
        self.namespace = self.node.get_namespace()
        self.topic = self.node.resolve_topic_name('input_angle')
        self.events_topic = self.node.resolve_topic_name('events')
        self.plant = _full_name(self.namespace, self._plant_node)
        validate_full_topic_name(self.plant)
        self.publisher = self.node.create_publisher(Float64, 'input_angle', COMMAND_QOS)
        self._events = self.node.create_subscription(
            DiagnosticStatus, 'events', self._on_event, EVENTS_QOS)
        self.listeners_topic = self.node.resolve_topic_name('input_subscribers')
        self.node.create_subscription(
            DiagnosticStatus, 'input_subscribers', self._on_listeners, LATCHED)

    def spin_for(self, seconds: float) -> None:
        """Process callbacks (e.g. /clock, events) for ``seconds`` of wall time."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.05, max(end - time.monotonic(), 0.0)))

    def _on_event(self, msg: DiagnosticStatus) -> None:
        if msg.name != 'input_change':
            return
        for item in msg.values:
            if item.key == 'input_angle':
                try:
                    self._changes.append(float(item.value))
                except ValueError:
                    pass
                return

    def _on_listeners(self, msg: DiagnosticStatus) -> None:
        """The plant's input_subscribers (nodes/messages.py); only the plant's own, and only
        for the topic this node publishes (a remapped command topic is another one)."""
        if msg.hardware_id != self.plant or msg.name != self.topic:
            return
        try:
            self._listed = {str(item.key): int(item.value) for item in msg.values}
        except ValueError:
            pass

    # --- before publishing ------------------------------------------------------------------
    def _subscribers(self) -> tuple[list[str], dict[str, int]]:
        """Full node names of the compatible subscriptions of the topic in the graph (one per
        subscription), and the number of subscriptions of each node there, of any QoS."""
        names = []
        counts: dict[str, int] = {}
        for info in self.node.get_subscriptions_info_by_topic(self.topic):
            name = _full_name(info.node_namespace, info.node_name)
            counts[name] = counts.get(name, 0) + 1
            # Our reliable, volatile writer matches every reader but a transient-local one.
            # (rclpy's qos_check_compatible misreads the graph's infinite deadline and lease.)
            if info.qos_profile.durability != DurabilityPolicy.TRANSIENT_LOCAL:
                names.append(name)
        return names, counts

    def _plant_lists(self) -> bool:
        """True when the graph shows the plant's input_subscribers publisher."""
        return self.plant in (
            _full_name(info.node_namespace, info.node_name)
            for info in self.node.get_publishers_info_by_topic(self.listeners_topic))

    def _plant_events_matched(self) -> bool | None:
        """True when our events reader matched every events publisher of the graph, the
        plant's among them; None when the graph shows no events publisher of the plant."""
        publishers = [_full_name(info.node_namespace, info.node_name)
                      for info in self.node.get_publishers_info_by_topic(self.events_topic)]
        if self.plant not in publishers:
            return None
        return self._events.get_publisher_count() >= len(publishers)

    def wait_for_plant(self, timeout: float, also: Sequence[str] = (),
                       alive: Callable[[], bool] | None = None) -> tuple[str, ...]:
        """Block until this node's publisher has matched the plant's subscription, every node
        the plant lists on input_subscribers (as many subscriptions as listed), every other
        compatible subscription discovered so far and the ``also`` nodes, and the plant's
        events (to confirm commands by) have matched too. Without the plant's list (no
        publisher of it in the graph ``EVENTS_GRACE_S`` after the plant matched, or no list
        received ``LIST_GRACE_S`` after), the subscribers discovered so far must stay the
        same for ``SETTLE_S``.

        Args:
            timeout: [s] of wall time; NoSubscriber after it.
            also: node names (relative: in the namespace) whose subscriptions must be there
                too, e.g. a recorder of a plant that publishes no list.
            alive: checked while waiting; NoSubscriber at once when it turns False.

        Returns:
            The full node names of the subscribers waited for, the plant's first
            (``plant_listeners`` then holds the plant's list, or None).
        """
        start = time.monotonic()
        named = [self.plant, *(name if name.startswith('/') else
                               _full_name(self.namespace, name) for name in also)]
        seen: list[str] = []
        changed = start  # when the set of subscribers last changed
        ready_at: float | None = None  # since when everything has matched
        while True:
            names, counts = self._subscribers()
            now = time.monotonic()
            if sorted(names) != sorted(seen):
                seen, changed = names, now
            listed = self._listed or {}
            required = {**dict.fromkeys(named, 1), **listed}
            present = all(counts.get(name, 0) >= count for name, count in required.items())
            if present and self.publisher.get_subscription_count() >= len(names):
                ready_at = now if ready_at is None else ready_at
                if self._listed is not None:
                    settled = True  # the plant's list: no need to wait for more
                else:
                    waited = now - ready_at
                    lists = waited < EVENTS_GRACE_S or (
                        waited < LIST_GRACE_S and self._plant_lists())
                    settled = not lists and now - changed >= SETTLE_S
                events = self._plant_events_matched()
                if settled and (
                        events or (events is None and now - ready_at >= EVENTS_GRACE_S)):
                    self.follows_events = bool(events)
                    self.plant_listeners = (
                        None if self._listed is None else tuple(sorted(self._listed)))
                    return (self.plant, *sorted(set(names) - {self.plant, _UNKNOWN}))
            else:
                ready_at = None
            if alive is not None and not alive():
                raise NoSubscriber(f'a node exited before subscribing to {self.topic}')
            if now - start >= timeout:
                raise NoSubscriber(self._timeout_message(timeout, required, counts, names))
            self.spin_for(0.02)

    def _timeout_message(self, timeout: float, required: dict[str, int],
                         counts: dict[str, int], names: list[str]) -> str:
        missing = [name for name, count in required.items() if counts.get(name, 0) < count]
        what = (f'the plant {self.plant} did not subscribe to {self.topic}'
                if self.plant in missing else
                f'{", ".join(missing)} did not subscribe to {self.topic}' if missing
                else f'the subscribers of {self.topic} did not all match')
        return (f'{what} within {timeout:g} s: is the plant running (servo-backlash plant '
                '/ ros2 run servo_backlash plant_node) in this ROS_DOMAIN_ID and namespace?'
                + (f' (subscribers seen: {", ".join(names)})' if names else ''))

    # --- publishing -------------------------------------------------------------------------
    def send(self, value: float) -> None:
        """Publish θi = ``value`` [rad] (reliable; see ``confirm``)."""
        self._sent.append((float(value), len(self._changes)))
        self.publisher.publish(Float64(data=float(value)))

    def _applied(self) -> list[bool]:
        """For each command sent and not yet confirmed: did its input_change come back? (In
        order: each command takes the next input_change with its value received after it was
        sent.)"""
        result = []
        position = 0
        for value, first in self._sent:
            index = next((i for i in range(max(position, first), len(self._changes))
                          if self._changes[i] == value), None)
            result.append(index is not None)
            if index is not None:
                position = index + 1
        return result

    def confirm(self, timeout: float) -> list[Delivery]:
        """Wait until the plant's input_change came back for every command sent since the last
        call, or (without the plant's events, or for a command it did not apply) until every
        subscriber acknowledged them; at most ``timeout`` [s]. One Delivery per command."""
        end = time.monotonic() + timeout
        acked_at: float | None = None
        while True:
            applied = self._applied()
            now = time.monotonic()
            if all(applied):
                break
            if acked_at is None and self.publisher.wait_for_all_acked(
                    Duration(nanoseconds=1_000_000)):
                acked_at = now
            if acked_at is not None and (
                    not self.follows_events or now - acked_at >= APPLY_GRACE_S):
                break
            if now >= end:
                break
            self.spin_for(0.02)
        acknowledged = all(applied) or acked_at is not None
        deliveries = [Delivery(value, done, done or acknowledged)
                      for (value, _), done in zip(self._sent, applied, strict=True)]
        self._changes.clear()
        self._sent = []
        return deliveries

    def wait_acknowledged(self, timeout: float = 5.0) -> bool:
        """True once every subscriber acknowledged everything sent (DDS heartbeats make this
        take up to a few seconds)."""
        return bool(self.publisher.wait_for_all_acked(Duration(seconds=timeout)))

    # --- time -------------------------------------------------------------------------------
    def now(self) -> float:
        """The node clock's time [s] (sim time with use_sim_time)."""
        return float(self.node.get_clock().now().nanoseconds) * 1e-9

    def wait_until(self, clock_time: float, timeout: float) -> None:
        """Spin until the node clock reaches ``clock_time`` [s]; TimeoutError after
        ``timeout`` s of wall time."""
        end = time.monotonic() + timeout
        while self.now() < clock_time:
            if time.monotonic() >= end:
                raise TimeoutError(
                    f'the clock did not reach {clock_time:.3f} s within {timeout:g} s')
            self.spin_for(0.01)
