"""Running one of the package's nodes until SIGINT/SIGTERM (shared by both executables).

The signals are handled here, not by rclpy's handlers (``SignalHandlerOptions.NO``), and the
executor is spun in steps of at most 0.1 s. A signal only asks the loop to stop (a second one
interrupts), so the context is never shut down under the executor's wait. With rclpy's handlers
that races (RCLError and a traceback, or a late KeyboardInterrupt); under
``EventsExecutor.spin()`` a signal never ended the process, and with use_sim_time ``spin()``
stopped dispatching after a second or two.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
import os
import signal
import sys
import threading
from typing import Any, TypeVar

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

__all__ = ['StartupError', 'default_executor', 'run_node', 'stop_on_signals']

N = TypeVar('N', bound=Node)


class StartupError(Exception):
    """A bad parameter (or an unusable output) at start-up: one line naming it."""


def default_executor() -> Executor:
    """rclpy's EventsExecutor (C++: less CPU per tick and fewer late ticks than the
    SingleThreadedExecutor, which rebuilds its wait set in Python on every wake-up), unless
    SERVO_BACKLASH_EXECUTOR=single or this rclpy has none."""
    if os.environ.get('SERVO_BACKLASH_EXECUTOR', 'events') != 'single':
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:  # rclpy before 7.1.x (Jazzy without the backport)
            pass
        else:
            return EventsExecutor()
    return SingleThreadedExecutor()


@contextmanager
def stop_on_signals() -> Iterator[threading.Event]:
    """An event the first SIGINT or SIGTERM sets (a second one raises KeyboardInterrupt), for
    a loop that spins in short steps and checks it; the previous handlers are back on exit.
    Outside the main thread (no handlers can be set there) nothing sets it."""
    stop = threading.Event()

    def request_stop(signum: int, frame: object) -> None:
        if stop.is_set():
            raise KeyboardInterrupt
        stop.set()

    previous = {}
    if threading.current_thread() is threading.main_thread():
        previous = {number: signal.signal(number, request_stop)
                    for number in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)


def run_node(program: str, factory: Callable[[], N], args: Sequence[str] | None,
             finish: Callable[[N], Any] | None = None) -> int:
    """Init rclpy, build the node, spin until a signal; ``finish(node)`` runs before the node
    is destroyed. Returns the exit status (2 for a start-up error, printed as one line)."""
    with stop_on_signals() as stop:
        return _spin(program, factory, args, stop, finish)


def _spin(program: str, factory: Callable[[], N], args: Sequence[str] | None,
          stop: threading.Event, finish: Callable[[N], Any] | None) -> int:
    try:
        rclpy.init(args=list(args) if args is not None else None,
                   signal_handler_options=SignalHandlerOptions.NO)
    except Exception as error:  # a malformed --ros-args or params file
        print(f'{program}: error: {error}'.splitlines()[0], file=sys.stderr)
        return 2
    try:
        node = factory()
    except StartupError as error:
        print(f'{program}: error: {error}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = default_executor()
    executor.add_node(node)
    try:
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if finish is not None:
            finish(node)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
