"""A small rclpy client that commands θi on ``input_angle`` (used by ``step``, ``steps``, demo).

Before it publishes, ``wait_for_plant`` waits until the plant's own subscription (found by its
node name, ``servo_plant`` by default, in the target namespace, through the ROS graph) has
matched this node's publisher, together with the nodes named in ``also`` and every other
compatible subscriber discovered so far (a recorder such as the analysis node), with no new one
for ``SETTLE_S``: a first match of some other subscriber is not enough. DDS may discover one
participant seconds after another, so a recorder that must not miss the command is named in
``also``. After it publishes, ``confirm`` waits for the plant's account of each command: its
``input_change`` event with that θi. A command the plant received but did not apply (beyond its
``input_limit``, or before its clock is valid) shows as acknowledged but not applied.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
import time

from diagnostic_msgs.msg import DiagnosticStatus
import rclpy
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.validate_full_topic_name import validate_full_topic_name
from std_msgs.msg import Float64

__all__ = ['Commander', 'Delivery', 'NoSubscriber', 'PLANT_NODE', 'topic_in']

COMMAND_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
EVENTS_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
PLANT_NODE = 'servo_plant'
# How long [s] the set of subscribers must stay the same before publishing: the participants
# that answer this node's discovery do so within milliseconds of each other, or a stall later.
SETTLE_S = 0.25
# How long [s] after the plant's subscription matched its events publisher may still be missing
# from the graph (DDS announces a node's endpoints one by one).
EVENTS_GRACE_S = 0.5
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


def topic_in(namespace: str, name: str) -> str:
    """``name`` under ``namespace`` ('' or '/' for the root)."""
    namespace = namespace.strip()
    if not namespace or namespace == '/':
        return f'/{name}'
    return f'/{namespace.strip("/")}/{name}'


def _full_name(namespace: str, name: str) -> str:
    return f'{namespace.rstrip("/")}/{name}'


class Commander:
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
        self.context = Context()
        rclpy.init(context=self.context, args=list(args) if args else None,
                   domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
        try:  # (bad --ros-args fail in init above, a bad plant node name here)
            self.node = Node('servo_commander', context=self.context,
                             namespace=topic_in(namespace, '')[:-1] or '/',
                             parameter_overrides=[rclpy.parameter.Parameter(
                                 'use_sim_time', value=use_sim_time)],
                             start_parameter_services=False)
            self.namespace = self.node.get_namespace()
            self.topic = self.node.resolve_topic_name('input_angle')
            self.events_topic = self.node.resolve_topic_name('events')
            self.plant = _full_name(self.namespace, plant_node)
            validate_full_topic_name(self.plant)
            self.publisher = self.node.create_publisher(Float64, 'input_angle', COMMAND_QOS)
            self._events = self.node.create_subscription(
                DiagnosticStatus, 'events', self._on_event, EVENTS_QOS)
        except BaseException:
            rclpy.try_shutdown(context=self.context)
            raise
        self._changes: list[float] = []  # θi of each input_change event received, in order
        # (θi, len(_changes) when sent) of each command not yet confirmed
        self._sent: list[tuple[float, int]] = []
        self.follows_events = False  # the plant's events matched: confirm by input_change
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def __enter__(self) -> Commander:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self.context.ok():
            self.executor.shutdown()
            self.node.destroy_node()
            rclpy.shutdown(context=self.context)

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

    # --- before publishing ------------------------------------------------------------------
    def _subscribers(self) -> list[str]:
        """Full node names of the compatible subscriptions of the topic in the graph."""
        names = []
        for info in self.node.get_subscriptions_info_by_topic(self.topic):
            # Our reliable, volatile writer matches every reader but a transient-local one.
            # (rclpy's qos_check_compatible misreads the graph's infinite deadline and lease.)
            if info.qos_profile.durability != DurabilityPolicy.TRANSIENT_LOCAL:
                names.append(_full_name(info.node_namespace, info.node_name))
        return names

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
        """Block until the plant's subscription and every other compatible subscription
        discovered so far have matched, none new for ``SETTLE_S``, and the plant's events
        (to confirm commands by) have matched too.

        Args:
            timeout: [s] of wall time; NoSubscriber after it.
            also: node names (relative: in the namespace) whose subscriptions must be there
                too, e.g. a recorder that must not miss the command (the set discovered so far
                need not hold a node that DDS discovers seconds later).
            alive: checked while waiting; NoSubscriber at once when it turns False.

        Returns:
            The full node names of the subscribers waited for, the plant's first.
        """
        start = time.monotonic()
        required = [self.plant, *(name if name.startswith('/') else
                                  _full_name(self.namespace, name) for name in also)]
        seen: list[str] = []
        changed = start  # when the set of subscribers last changed
        ready_at: float | None = None  # since when everything has matched
        while True:
            names = self._subscribers()
            now = time.monotonic()
            if sorted(names) != sorted(seen):
                seen, changed = names, now
            if (all(name in names for name in required)
                    and self.publisher.get_subscription_count() >= len(names)):
                ready_at = now if ready_at is None else ready_at
                events = self._plant_events_matched()
                if (now - changed >= SETTLE_S
                        and (events or (events is None and now - ready_at >= EVENTS_GRACE_S))):
                    self.follows_events = bool(events)
                    return (self.plant, *sorted(set(names) - {self.plant}))
            else:
                ready_at = None
            if alive is not None and not alive():
                raise NoSubscriber(f'a node exited before subscribing to {self.topic}')
            if now - start >= timeout:
                missing = [name for name in required if name not in names]
                what = (f'the plant {self.plant} did not subscribe to {self.topic}'
                        if self.plant in missing else
                        f'{", ".join(missing)} did not subscribe to {self.topic}' if missing
                        else f'the subscribers of {self.topic} did not all match')
                raise NoSubscriber(
                    f'{what} within {timeout:g} s: is the plant running (servo-backlash plant '
                    '/ ros2 run servo_backlash plant_node) in this ROS_DOMAIN_ID and namespace?'
                    + (f' (subscribers seen: {", ".join(names)})' if names else ''))
            self.spin_for(0.02)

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
