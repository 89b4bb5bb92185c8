"""A node of its own in a private rclpy context, for the CLI's clients (``step``, ``watch``,
``reset``, ``param``).

``ClientNode`` starts the context (no signal handlers: the CLI handles Ctrl-C) and the node, lets
the subclass create its endpoints in ``_setup`` and adds an executor; ``with`` closes it all.
``ServiceCaller`` calls services, waiting for each and its response with a timeout.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import time
from typing import Any, Self

import rclpy
from rclpy.client import Client
from rclpy.context import Context
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

__all__ = ['ClientNode', 'NoResponse', 'ServiceCaller', 'ServiceUnavailable', 'topic_in']


def topic_in(namespace: str, name: str) -> str:
    """``name`` under ``namespace`` ('' or '/' for the root)."""
    namespace = namespace.strip()
    if not namespace or namespace == '/':
        return f'/{name}'
    return f'/{namespace.strip("/")}/{name}'


class ClientNode:
    """Node ``name`` in ``namespace`` ('' for the root; a ``__ns:=`` remap in the ROS
    ``args`` overrides it) in a context of its own, on ``domain_id`` (None: the environment's
    ROS_DOMAIN_ID); ``use_sim_time`` is set as its parameter when given, and
    ``executor_class(context=...)`` makes the executor."""

    def __init__(self, name: str, namespace: str, *, args: Sequence[str] | None = None,
                 domain_id: int | None = None, use_sim_time: bool | None = None,
                 executor_class: Callable[..., Executor] = SingleThreadedExecutor) -> None:
        self.context = Context()
        rclpy.init(context=self.context, args=list(args) if args else None,
                   domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
        try:  # (bad --ros-args fail in init above, bad names from here on)
            overrides = [] if use_sim_time is None else [
                Parameter('use_sim_time', value=use_sim_time)]
            self.node = Node(name, context=self.context,
                             namespace=topic_in(namespace, '')[:-1] or '/',
                             parameter_overrides=overrides, start_parameter_services=False)
            self._setup()
        except BaseException:
            rclpy.try_shutdown(context=self.context)
            raise
        self.executor = executor_class(context=self.context)
        self.executor.add_node(self.node)

    def _setup(self) -> None:
        """Create the node's publishers and subscriptions (subclasses)."""

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self.context.ok():
            self.executor.shutdown()
            self.node.destroy_node()
            rclpy.try_shutdown(context=self.context)


class ServiceUnavailable(Exception):
    """No server of the service (its full name: ``args[0]``) appeared within the timeout."""


class NoResponse(Exception):
    """The server of the service (its full name: ``args[0]``) did not answer in time."""


class ServiceCaller(ClientNode):
    """A ClientNode that calls services (``call``); its executor is spun by ``call``, so no
    other thread may spin it. Its clients are kept for further calls."""

    def _setup(self) -> None:
        self._clients: dict[tuple[Any, str], Client] = {}

    def call(self, srv_type: Any, name: str, request: Any, timeout: float) -> Any:
        """The response of service ``name`` (relative: under the namespace; remaps apply) to
        ``request``, waiting up to ``timeout`` s for a server (``ServiceUnavailable``) and up
        to ``timeout`` s more for its response (``NoResponse``)."""
        client = self._clients.get((srv_type, name))
        if client is None:
            client = self._clients[srv_type, name] = self.node.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            raise ServiceUnavailable(client.srv_name)
        future = client.call_async(request)
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.1, max(0.0, deadline - time.monotonic())))
        if not future.done():
            client.remove_pending_request(future)
            raise NoResponse(client.srv_name)
        return future.result()
