"""A small rclpy client that commands θi on ``input_angle`` (used by ``step``, ``steps``, demo).

``wait_for_plant`` waits until every subscriber that must get the commands has matched (the
plant's latched ``input_subscribers`` list among them: docs/ros-interface.md#plant_node);
``confirm`` and ``confirm_trajectory`` wait for the plant's account of the commands, its
``input_change`` and ``trajectory`` events (docs/cli.md#step-steps). A plant with joints takes
``commands`` and ``joint_trajectory`` (``Commander(topic=...)``); ``send_joint`` holds the other
joints where ``JointInputs`` says they stand.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from contextlib import suppress
from dataclasses import dataclass
import time

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, qos_profile_sensor_data
from rclpy.validate_full_topic_name import validate_full_topic_name
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from servo_backlash.core.model.trajectory import points_from_text, points_text, TRAJECTORY_KIND
from servo_backlash.nodes.client import ClientNode, topic_in
from servo_backlash.nodes.interface import DESCRIPTION_QOS, EVENTS_QOS, LATCHED, NS, RELIABLE_DEEP
from servo_backlash.nodes.joints import MOTOR_SUFFIX

__all__ = ['Commander', 'Delivery', 'JointInputs', 'NoSubscriber', 'PLANT_NODE', 'topic_in',
           'COMMAND_TOPICS']

# The command topics and their types: the single servo's, a plant with joints' two.
COMMAND_TOPICS = {'input_angle': Float64, 'commands': Float64MultiArray,
                  'joint_trajectory': JointTrajectory}
# How long [s] the histories must stay quiet after they matched before they count as read.
HISTORY_QUIET_S = 0.3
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


class JointInputs:
    """Where each joint's θi stands, from the plant's descriptions and events (their key/value
    records, in any order): on the latest description's timeline, the joint's latest event
    (a trajectory: its last point, where it holds; one with no points: its θi), else its
    latest description's ``input_angle``. ``order``: the plant's joints in its order (from
    joint_states; empty for the single servo), None before a joint_states message came."""

    def __init__(self) -> None:
        self._origin_ns: int | None = None
        # (time origin [ns], joint) -> (plant stamp [ns] of the record, θi [rad])
        self._inputs: dict[tuple[int, str], tuple[int, float]] = {}
        self.order: tuple[str, ...] | None = None
        self._commanded: dict[str, float] = {}  # θi sent by this node since

    def commanded(self, joint: str, value: float) -> None:
        """This node sent θi = ``value`` for ``joint``: it stands there from now on."""
        self._commanded[joint] = value

    def _take(self, origin_ns: int, joint: str, stamp_ns: int, value: float) -> None:
        known = self._inputs.get((origin_ns, joint))
        if known is None or stamp_ns >= known[0]:
            self._inputs[origin_ns, joint] = (stamp_ns, value)

    def description(self, values: Mapping[str, str]) -> None:
        joint, angle = values.get('joint'), values.get('input_angle')
        with suppress(KeyError, ValueError):
            origin = int(values['time_origin_ns'])
            since = round(float(values.get('parameter_time', '0')) * NS)
            self._origin_ns = origin
            if joint is not None and angle is not None:
                self._take(origin, joint, origin + since, float(angle))

    def event(self, kind: str, values: Mapping[str, str]) -> None:
        joint = values.get('joint')
        if joint is None:
            return
        try:
            stamp = int(values['stamp_ns'])
            origin = stamp - round(float(values['time']) * NS)
            value = float(values['input_angle'])
            if kind == TRAJECTORY_KIND:
                _, points = points_from_text(values['points'])
                value = points[-1] if points else value
        except (KeyError, ValueError):
            return
        self._take(origin, joint, stamp, value)

    def joint_states(self, names: Sequence[str]) -> None:
        self.order = tuple(name for name in names if name + MOTOR_SUFFIX in names)

    def value(self, joint: str) -> float | None:
        """θi [rad] of ``joint`` now (None: not known)."""
        if joint in self._commanded:
            return self._commanded[joint]
        if self._origin_ns is None:
            return None
        found = self._inputs.get((self._origin_ns, joint))
        return None if found is None else found[1]


class Commander(ClientNode):
    """Publisher of θi in its own rclpy context (``with Commander(...) as c: c.send(1.0)``).

    The node lives in the plant's ``namespace`` ('' for the root; a ``__ns:=`` remap in the ROS
    ``args`` overrides it) beside ``plant_node``, and publishes the relative topic ``topic`` (a
    key of ``COMMAND_TOPICS``), so remaps apply; ``use_sim_time`` times ``steps`` by /clock,
    ``domain_id`` None takes the environment's ROS_DOMAIN_ID."""

    def __init__(self, namespace: str = '', *, use_sim_time: bool = False,
                 args: Sequence[str] | None = None, domain_id: int | None = None,
                 plant_node: str = PLANT_NODE, topic: str = 'input_angle') -> None:
        validate_full_topic_name(topic_in(namespace, 'input_angle'))  # NameValidationException
        self._plant_node = plant_node
        self._msg_class = COMMAND_TOPICS[topic]
        self._topic_name = topic
        # (joint, θi) of each input_change event received, in order (joint None: the single
        # servo's), and (joint, points) of each trajectory event
        self._changes: list[tuple[str | None, float]] = []
        self._trajectories: list[tuple[str | None, str]] = []
        # (joint, θi, len(_changes) when sent, whether an input_change is due) of each
        # command not yet confirmed
        self._sent: list[tuple[str | None, float, int, bool]] = []
        self.inputs = JointInputs()
        # (len(_trajectories) when sent, points text per joint) of the trajectory sent last
        self._trajectory_due: tuple[int, dict[str, str]] = (0, {})
        self._history_at = 0.0  # time.monotonic of the last history message
        # (kind, stamp_ns, joint) of the events that came live and from the history, and
        # whether the history has reached a live one
        self._live: set[tuple[str, str | None, str | None]] = set()
        self._history_keys: set[tuple[str, str | None, str | None]] = set()
        self._caught_up = False
        self.follows_events = False  # the plant's events matched: confirm by input_change
        self._listed: dict[str, int] | None = None  # the plant's latest input_subscribers
        # After wait_for_plant: the nodes the plant listed (None: it publishes no list).
        self.plant_listeners: tuple[str, ...] | None = None
        super().__init__('servo_commander', namespace, args=args, domain_id=domain_id,
                         use_sim_time=use_sim_time)

    def _setup(self) -> None:
        self.namespace = self.node.get_namespace()
        self.events_topic = self.node.resolve_topic_name('events')
        self.plant = _full_name(self.namespace, self._plant_node)
        validate_full_topic_name(self.plant)
        self.topic = self.node.resolve_topic_name(self._topic_name)
        self.publisher = self.node.create_publisher(
            self._msg_class, self._topic_name, RELIABLE_DEEP)
        self._events = self.node.create_subscription(
            DiagnosticStatus, 'events', self._on_event, RELIABLE_DEEP)
        self._histories = []
        if self._topic_name != 'input_angle':  # where the joints stand
            self._histories = [
                self.node.create_subscription(
                    DiagnosticStatus, 'events', self._on_history_event, EVENTS_QOS),
                self.node.create_subscription(
                    DiagnosticStatus, 'plant_description', self._on_description,
                    DESCRIPTION_QOS)]
            self.node.create_subscription(
                JointState, 'joint_states', self._on_joint_states, qos_profile_sensor_data)
        self.listeners_topic = self.node.resolve_topic_name('input_subscribers')
        self.node.create_subscription(
            DiagnosticStatus, 'input_subscribers', self._on_listeners, LATCHED)

    def spin_for(self, seconds: float) -> None:
        """Process callbacks (e.g. /clock, events) for ``seconds`` of wall time."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.05, max(end - time.monotonic(), 0.0)))

    def _on_event(self, msg: DiagnosticStatus) -> None:
        values = {item.key: item.value for item in msg.values}
        if self._histories:
            key = (msg.name, values.get('stamp_ns'), values.get('joint'))
            self._live.add(key)
            self._caught_up = self._caught_up or key in self._history_keys
        if msg.name == TRAJECTORY_KIND:
            self._trajectories.append((values.get('joint'), values.get('points', '')))
        if msg.name != 'input_change':
            return
        with suppress(KeyError, ValueError):
            self._changes.append((values.get('joint'), float(values['input_angle'])))

    def _on_history_event(self, msg: DiagnosticStatus) -> None:
        self._history_at = time.monotonic()
        values = {item.key: item.value for item in msg.values}
        key = (msg.name, values.get('stamp_ns'), values.get('joint'))
        self._history_keys.add(key)
        self._caught_up = self._caught_up or key in self._live
        self.inputs.event(msg.name, values)

    def _on_description(self, msg: DiagnosticStatus) -> None:
        self._history_at = time.monotonic()
        self.inputs.description({item.key: item.value for item in msg.values})

    def _on_joint_states(self, msg: JointState) -> None:
        self.inputs.joint_states(list(msg.name))

    def plant_joints(self, timeout: float) -> tuple[str, ...]:
        """The plant's joints (empty: the single servo), once joint_states named them and,
        for a plant with joints, each joint's θi is known and the histories have been read:
        the events history has reached an event that also came live (DDS delivers a writer's
        history before its live messages), or both histories stayed quiet
        ``HISTORY_QUIET_S`` after they matched; NoSubscriber after ``timeout`` [s]."""
        end = time.monotonic() + timeout
        while True:
            order = self.inputs.order
            now = time.monotonic()
            if order == ():
                return ()
            if (order is not None and all(self.inputs.value(j) is not None for j in order)
                    and all(s.get_publisher_count() > 0 for s in self._histories)
                    and (self._caught_up or now - self._history_at >= HISTORY_QUIET_S)):
                return order
            if now >= end:
                what = ('no joint_states' if order is None else
                        'not where every joint stands (events, plant_description)')
                raise NoSubscriber(
                    f'{what} from the plant in {self.namespace} within {timeout:g} s: is it '
                    'running in this ROS_DOMAIN_ID and namespace?')
            self.spin_for(0.02)

    def _on_listeners(self, msg: DiagnosticStatus) -> None:
        """The plant's input_subscribers (nodes/messages.py); only the plant's own, and only
        for the topic this node publishes (a remapped command topic is another one)."""
        if msg.hardware_id != self.plant or msg.name != self.topic:
            return
        with suppress(ValueError):
            self._listed = {str(item.key): int(item.value) for item in msg.values}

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
        same for ``SETTLE_S``. ``also``: node names (relative: in the namespace), e.g. a
        recorder of a plant that publishes no list. NoSubscriber after ``timeout`` [s of wall
        time], or at once when ``alive()`` turns False. Returns the full node names of the
        subscribers waited for, the plant's first (``plant_listeners`` then holds the plant's
        list, or None)."""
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
        self._sent.append((None, float(value), len(self._changes), True))
        self.publisher.publish(Float64(data=float(value)))

    def send_joint(self, joint: str, value: float) -> None:
        """Publish ``commands`` with θi = ``value`` [rad] for ``joint`` and every other joint
        held where it stands (after ``plant_joints``). A joint whose θi does not change has
        no input_change: that command is confirmed by DDS acknowledgement."""
        order = self.inputs.order or ()
        data = [float(value) if name == joint else float(self.inputs.value(name) or 0.0)
                for name in order]
        changes = self.inputs.value(joint) != float(value)
        self._sent.append((joint, float(value), len(self._changes), changes))
        self.inputs.commanded(joint, float(value))
        self.publisher.publish(Float64MultiArray(data=data))

    def _applied(self) -> list[bool | None]:
        """For each command sent and not yet confirmed: did its input_change come back (None:
        none is due)? (In order: each command takes the next input_change of its joint with
        its value received after it was sent.)"""
        result: list[bool | None] = []
        position = 0
        for joint, value, first, due in self._sent:
            if not due:
                result.append(None)
                continue
            index = next((i for i in range(max(position, first), len(self._changes))
                          if self._changes[i] == (joint, value)), None)
            result.append(index is not None)
            if index is not None:
                position = index + 1
        return result

    def _until_confirmed(self, timeout: float, confirmed: Callable[[bool], bool]) -> bool:
        """Spin until ``confirmed(acknowledged)``, or until every subscriber acknowledged what
        was sent (and, while the plant's events are followed, ``APPLY_GRACE_S`` more), at most
        ``timeout`` [s]; whether every subscriber acknowledged."""
        end = time.monotonic() + timeout
        acked_at: float | None = None
        while not confirmed(acked_at is not None):
            now = time.monotonic()
            if acked_at is None and self.publisher.wait_for_all_acked(
                    Duration(nanoseconds=1_000_000)):
                acked_at = now
            if acked_at is not None and (
                    not self.follows_events or now - acked_at >= APPLY_GRACE_S):
                break
            if now >= end:
                break
            self.spin_for(0.02)
        return acked_at is not None

    def confirm(self, timeout: float) -> list[Delivery]:
        """Wait until the plant's input_change came back for every command sent since the last
        call, or (without the plant's events, or for a command it did not apply) until every
        subscriber acknowledged them; at most ``timeout`` [s]. One Delivery per command."""
        acked = self._until_confirmed(timeout, lambda acked: all(
            done or (done is None and acked) for done in self._applied()))
        applied = self._applied()
        acknowledged = all(done is not False for done in applied) or acked
        deliveries = [Delivery(value, bool(done or (done is None and acknowledged)),
                               bool(done or acknowledged))
                      for (_, value, _, _), done in zip(self._sent, applied, strict=True)]
        self._changes.clear()
        self._sent = []
        return deliveries

    def send_trajectory(self, names: Sequence[str],
                        points: Sequence[tuple[float, Sequence[float]]]) -> None:
        """Publish a JointTrajectory: ``names`` and (time_from_start [s], θi per name) points,
        header.stamp zero (the plant starts it on arrival); see ``confirm_trajectory``."""
        msg = JointTrajectory(joint_names=list(names))
        offsets = []
        for at, positions in points:
            point = JointTrajectoryPoint(positions=[float(v) for v in positions])
            ns = round(at * NS)
            offsets.append(ns)
            point.time_from_start.sec, point.time_from_start.nanosec = divmod(ns, NS)
            msg.points.append(point)
        self._trajectory_due = (len(self._trajectories), {
            name: points_text(offsets, [float(p[i]) for _, p in points])
            for i, name in enumerate(names)})
        self.publisher.publish(msg)

    def confirm_trajectory(self, timeout: float) -> tuple[bool, bool]:
        """(applied, acknowledged) of the trajectory sent last: applied once the plant's
        ``trajectory`` event of every named joint with its points came back; acknowledged by
        DDS (asked only while not applied). At most ``timeout`` [s]."""
        first, due = self._trajectory_due

        def came(_: bool) -> bool:
            return set(due.items()) <= set(self._trajectories[first:])

        acked = self._until_confirmed(timeout, came)
        return (True, True) if came(acked) else (False, acked)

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
