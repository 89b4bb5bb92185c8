"""A small rclpy client that follows a plant and its analysis (used by ``servo-backlash watch``).

In its own context it subscribes to the namespace's ``joint_states`` (best effort: it matches a
reliable plant and a ``sensor_data`` one), ``half_cycle`` and the latched
``plant_description`` (the time origin), and hands each message on as plain Python values, one
state per joint of a plant with joints (docs/cli.md#watch).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from contextlib import suppress
from dataclasses import dataclass
import math

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.qos import qos_profile_sensor_data
from rclpy.validate_full_topic_name import validate_full_topic_name
from sensor_msgs.msg import JointState

from servo_backlash.nodes import messages
from servo_backlash.nodes.client import ClientNode, topic_in
from servo_backlash.nodes.interface import LATCHED, NS, RELIABLE
from servo_backlash.nodes.joints import MOTOR_SUFFIX

__all__ = ['HalfCycleRecord', 'PlantState', 'Watcher']


@dataclass(frozen=True)
class PlantState:
    """One joint_states sample: ``stamp`` [s, header stamp]; ``time`` [s since the plant's
    time origin t = 0, None before its plant_description came]; angles θm, θo [rad] and
    velocities θm', θo' [rad/s] (NaN where the message lacks them)."""

    stamp: float
    time: float | None
    motor_angle: float
    load_angle: float
    motor_velocity: float
    load_velocity: float
    joint: str | None = None  # the joint (a plant with joints), None: the single servo


@dataclass(frozen=True)
class HalfCycleRecord:
    """One half_cycle message: ``stamp`` [s] and its named values (amplitude φ, decrement Δ,
    predicted_decrement (eq. 28), half_period T/2 [s], t_start/t_end [s], input_angle θi
    [rad], ...: the analysis node's layout, name[i] -> position[i])."""

    stamp: float
    values: dict[str, float]
    joint: str | None = None  # the joint it is of (a plant with joints)


def _joint(msg: JointState, name: str, field: Sequence[float]) -> float:
    try:
        return float(field[list(msg.name).index(name)])
    except (ValueError, IndexError):
        return math.nan


class Watcher(ClientNode):
    """Subscriptions to a plant's ``joint_states`` (each sample to ``on_state``) and its
    analysis' ``half_cycle`` (each record to ``on_half_cycle``) in ``namespace`` ('' for the
    root; a ``__ns:=`` remap in the ROS ``args`` overrides it). ``motor_joint``,
    ``load_joint``: the JointState names of θm and θo (the single servo); ``joint``: of a
    plant with joints, only this joint (None: every joint)."""

    def __init__(self, namespace: str, on_state: Callable[[PlantState], None],
                 on_half_cycle: Callable[[HalfCycleRecord], None], *,
                 args: Sequence[str] | None = None, motor_joint: str = 'motor',
                 load_joint: str = 'load', joint: str | None = None) -> None:
        self._on_state = on_state
        self._on_half_cycle = on_half_cycle
        self._joints = (motor_joint, load_joint)
        self._only = joint
        # The plant's joints as its latest joint_states names them (None before one came).
        self.plant_joints: tuple[str, ...] | None = None
        self._origin_ns: int | None = None
        validate_full_topic_name(topic_in(namespace, 'joint_states'))  # NameValidationException
        super().__init__('servo_watch', namespace, args=args)

    def _setup(self) -> None:
        self.joint_states = self.node.create_subscription(
            JointState, 'joint_states', self._joint_state, qos_profile_sensor_data)
        self.half_cycle = self.node.create_subscription(
            JointState, 'half_cycle', self._half_cycle, RELIABLE)
        self.node.create_subscription(
            DiagnosticStatus, 'plant_description', self._description, LATCHED)

    def spin_once(self, timeout: float) -> None:
        """Handle the messages that arrive within ``timeout`` [s]."""
        self.executor.spin_once(timeout_sec=timeout)

    def publishers(self) -> dict[str, int]:
        """Matched publishers per subscribed topic (full names)."""
        return {subscription.topic_name: subscription.get_publisher_count()
                for subscription in (self.joint_states, self.half_cycle)}

    def _description(self, msg: DiagnosticStatus) -> None:
        for item in msg.values:
            if item.key == 'time_origin_ns':
                with suppress(ValueError):
                    self._origin_ns = int(item.value)

    def _joint_state(self, msg: JointState) -> None:
        stamp = messages.stamp_ns(msg.header.stamp)
        names = list(msg.name)
        self.plant_joints = tuple(name for name in names if name + MOTOR_SUFFIX in names)
        pairs: list[tuple[str | None, str, str]] = [(None, *self._joints)]
        if self.plant_joints:
            pairs = [(joint, joint + MOTOR_SUFFIX, joint) for joint in self.plant_joints
                     if self._only in (None, joint)]
        for joint, motor, load in pairs:
            self._on_state(PlantState(
                stamp=stamp / NS,
                time=None if self._origin_ns is None else (stamp - self._origin_ns) / NS,
                motor_angle=_joint(msg, motor, msg.position),
                load_angle=_joint(msg, load, msg.position),
                motor_velocity=_joint(msg, motor, msg.velocity),
                load_velocity=_joint(msg, load, msg.velocity), joint=joint))

    def _half_cycle(self, msg: JointState) -> None:
        joint = str(msg.header.frame_id) or None
        if self._only is not None and joint != self._only:
            return
        self._on_half_cycle(HalfCycleRecord(
            stamp=messages.stamp_ns(msg.header.stamp) / NS,
            values={str(name): float(value)
                    for name, value in zip(msg.name, msg.position, strict=False)},
            joint=joint))
