"""The node tests' harness: child nodes (the package's ``NodeProcess``), their environment, the
base of the test's observer nodes and the one stamp conversion.

``node_env`` puts this source tree on the children's PYTHONPATH (a test concern: the package's
``processes.ros_environment`` does not) and their ROS logs under the test's folder.
``started(node, ros_args, env, log_dir)`` runs a node for a ``with`` block and, with ``clean``,
asserts afterwards that it exited 0 without a traceback. ``Observer`` is a node in a private
``rclpy.Context`` spun by a background thread, recording under one lock; its waits are waits for
a condition with a timeout that fail at once when a watched node process has exited
(conftest.Listener and analysis_helpers.Watcher add the topics their tests read).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
import itertools
import os
from pathlib import Path
import threading
import time
from typing import Any, TypeVar

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import Executor, SingleThreadedExecutor

from servo_backlash.cli.processes import NodeProcess

__all__ = ['fresh_namespace', 'NS', 'NodeProcess', 'node_env', 'Observer', 'REPO', 'stamp_ns',
           'started']

REPO = Path(__file__).resolve().parents[2]
NS = 1_000_000_000
_namespaces = itertools.count(1)
T = TypeVar('T')


def fresh_namespace() -> str:
    """A ROS namespace no other test (of this run or of a concurrent one) uses."""
    return f'/analysis_test_{os.getpid()}_{next(_namespaces)}'


def stamp_ns(stamp: Any) -> int:
    """A builtin_interfaces/Time (``sec``, ``nanosec``) in ns."""
    return int(stamp.sec) * NS + int(stamp.nanosec)


def node_env(ros_env: Mapping[str, str], log_dir: Path) -> dict[str, str]:
    """``ros_env`` plus the repo root on PYTHONPATH and ROS logs under ``log_dir``."""
    env = dict(ros_env)
    env['PYTHONPATH'] = os.pathsep.join(
        [str(REPO), *filter(None, [env.get('PYTHONPATH', '')])])
    env['ROS_LOG_DIR'] = str(log_dir / 'ros_log')
    env['PYTHONUNBUFFERED'] = '1'
    return env


@contextmanager
def started(node: str, ros_args: Sequence[str], ros_env: Mapping[str, str], log_dir: Path,
            clean: bool = True) -> Iterator[NodeProcess]:
    """``node`` ('plant' or 'analysis') running with ``ros_args`` in the environment
    ``node_env(ros_env, log_dir)``, its output in ``log_dir/<node>_node.log`` and the repo as
    its working folder; stopped by SIGINT when the block ends. With ``clean`` (and a body
    without error) it asserts exit status 0 and no traceback."""
    log_dir.mkdir(parents=True, exist_ok=True)
    process = NodeProcess(node, ros_args, node_env(ros_env, log_dir),
                          log_dir / f'{node}_node.log', cwd=REPO)
    try:
        yield process
    finally:
        process.stop()
    if clean:
        assert process.returncode == 0, f'{node}_node exited {process.returncode}:\n' + (
            process.output())
        assert 'Traceback' not in process.output(), process.output()


class Observer:
    """A test node ``node_name`` in a private rclpy.Context (ROS_DOMAIN_ID from the
    environment), spun by ``executor_class`` in a background thread once a subclass has made
    its entities and called ``_start()``; ``close()`` ends it. ``wait_timeout`` [s]: the
    default of ``wait_for``."""

    def __init__(self, node_name: str, wait_timeout: float,
                 executor_class: Callable[..., Executor] = SingleThreadedExecutor) -> None:
        self.wait_timeout = wait_timeout
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(node_name, context=self.context)
        self._condition = threading.Condition()
        self._processes: dict[str, NodeProcess] = {}
        self._executor = executor_class(context=self.context)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)

    def _start(self) -> None:
        self._executor.add_node(self.node)
        self._thread.start()

    def _spin(self) -> None:
        try:
            while not self._stop.is_set() and self.context.ok():
                self._executor.spin_once(timeout_sec=0.05)
        except Exception:  # the context was shut down under the wait
            if self.context.ok() and not self._stop.is_set():
                raise

    def close(self) -> None:
        self._stop.set()
        self._thread.join(10.0)
        self._executor.shutdown(timeout_sec=5.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def watch(self, name: str, process: NodeProcess) -> None:
        """Fail waits at once (with its output) if ``process`` exits."""
        self._processes[name] = process

    def forget(self, name: str) -> None:
        """Stop watching the process ``name`` (the test ends it itself)."""
        self._processes.pop(name, None)

    def _record(self, target: list[T], item: T) -> None:
        with self._condition:
            target.append(item)
            self._condition.notify_all()

    def wait_until(self, predicate: Callable[[], bool], timeout: float,
                   what: str = 'a condition') -> bool:
        """Wait until ``predicate()`` (evaluated under the recording lock) holds: True, or
        False after ``timeout`` [s]; fails the test at once if a watched process has exited."""
        deadline = time.monotonic() + timeout
        with self._condition:
            while not predicate():
                for name, process in self._processes.items():
                    if not process.running():
                        pytest.fail(f'{name} exited ({process.returncode}) while waiting for '
                                    f'{what}:\n{process.output()}')
                left = deadline - time.monotonic()
                if left <= 0.0:
                    return False
                self._condition.wait(min(left, 0.1))
        return True

    def wait_for(self, predicate: Callable[[], bool], what: str,
                 timeout: float | None = None) -> None:
        """Wait until ``predicate()`` holds; fail the test after ``timeout`` [s] (default
        ``wait_timeout``)."""
        timeout = self.wait_timeout if timeout is None else timeout
        if not self.wait_until(predicate, timeout, what):
            pytest.fail(f'timed out after {timeout:g} s waiting for {what}')
