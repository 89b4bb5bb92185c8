"""Service calls shared by the node tests' helper nodes (conftest.Listener and
analysis_helpers.Watcher): parameter messages, and a service call waited on with a timeout
while a background thread spins the client's node."""

from __future__ import annotations

from collections.abc import Mapping
import threading
from typing import Any

import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rclpy.client import Client
from rclpy.parameter import Parameter
from rclpy.task import Future

__all__ = ['parameter_msgs', 'call_service']


def parameter_msgs(parameters: Mapping[str, Any]) -> list[ParameterMsg]:
    return [Parameter(name, value=value).to_parameter_msg()
            for name, value in parameters.items()]


def call_service(client: Client, request: Any, timeout: float) -> Any:
    """Call a service (its node spun by another thread); the response, or the test fails."""
    if not client.wait_for_service(timeout_sec=timeout):
        pytest.fail(f'service {client.srv_name} not available after {timeout:g} s')
    done = threading.Event()
    future: Future = client.call_async(request)
    future.add_done_callback(lambda _: done.set())
    if not done.wait(timeout):
        pytest.fail(f'no response from {client.srv_name} after {timeout:g} s')
    return future.result()
