"""CommandIntake: messages taken in order with their arrival instants, outside the executor."""

from __future__ import annotations

from collections.abc import Iterator
import time

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64

from servo_backlash.nodes import intake as intake_module
from servo_backlash.nodes.intake import CommandIntake
from servo_backlash.nodes.interface import COMMANDS_QOS

pytestmark = pytest.mark.ros  # starts ROS participants (make test-fast leaves it out)

TIMEOUT_S = 30.0


@pytest.fixture
def nodes(ros_domain_id: int) -> Iterator[tuple[Node, Node]]:
    del ros_domain_id  # for its private ROS_DOMAIN_ID
    context = Context()
    rclpy.init(context=context)
    receiver = rclpy.create_node('intake_receiver', namespace='/servo', context=context)
    sender = rclpy.create_node('intake_sender', context=context)
    yield receiver, sender
    receiver.destroy_node()
    sender.destroy_node()
    rclpy.try_shutdown(context=context)


def take_all(intake: CommandIntake, count: int, spin: SingleThreadedExecutor | None = None,
             ) -> list[tuple[bytes, int]]:
    taken: list[tuple[bytes, int]] = []
    deadline = time.monotonic() + TIMEOUT_S
    while len(taken) < count and time.monotonic() < deadline:
        if spin is not None:
            spin.spin_once(timeout_sec=0.01)
        else:
            time.sleep(0.01)
        taken += intake.take()
    return taken


@pytest.mark.parametrize('batched', [True, False])
def test_messages_come_in_order_with_their_arrival_instants(
        nodes: tuple[Node, Node], monkeypatch: pytest.MonkeyPatch, batched: bool) -> None:
    receiver, sender = nodes
    if not batched:  # as if rclpy's binding had changed: the ordinary subscription path
        def missing(*args: object) -> None:
            raise AttributeError("module 'rclpy' has no attribute 'Subscription'")

        monkeypatch.setattr(intake_module, '_bind_subscription', missing)
    intake = CommandIntake(receiver, Float64, 'input_angle', COMMANDS_QOS)
    assert intake.batched is batched
    assert intake.topic == '/servo/input_angle'
    executor = None
    if not batched:
        executor = SingleThreadedExecutor(context=receiver.context)
        executor.add_node(receiver)
    publisher = sender.create_publisher(Float64, '/servo/input_angle', COMMANDS_QOS)
    deadline = time.monotonic() + TIMEOUT_S
    while intake.publisher_count() == 0 or publisher.get_subscription_count() == 0:
        assert time.monotonic() < deadline, 'no match'
        time.sleep(0.01)
    values = [0.5 * k - 3.0 for k in range(200)]
    before = time.time_ns()
    for value in values:
        publisher.publish(Float64(data=value))
    taken = take_all(intake, len(values), executor)
    after = time.time_ns()
    assert [deserialize_message(data, Float64).data for data, _ in taken] == values
    instants = [instant for _, instant in taken]
    assert instants == sorted(instants)
    assert before <= instants[0] and instants[-1] <= after
    assert intake.take() == []
    intake.destroy()
    if executor is not None:
        executor.shutdown()
