"""Start the package's nodes as child processes (what ``ros2 launch`` would do elsewhere)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
import os
import signal
import subprocess
import sys
from types import TracebackType

from servo_backlash.nodes.domains import held_fds

__all__ = ['NodeProcess', 'ros_environment']

_ENTRY = {
    'plant': 'from servo_backlash.nodes.plant_node import main; main()',
    'analysis': 'from servo_backlash.nodes.analysis_node import main; main()',
}


def ros_environment(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """An environment for private, loopback-only DDS traffic in ``domain_id``."""
    env = dict(os.environ if base is None else base)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    source_root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    env['PYTHONPATH'] = os.pathsep.join(
        p for p in (source_root, env.get('PYTHONPATH', '')) if p)
    return env


class NodeProcess:
    """One node ('plant' or 'analysis') in a child process, stopped by SIGINT on exit.

    Args:
        node: 'plant' or 'analysis'.
        ros_args: arguments after ``--ros-args``.
        env: the child's environment (see ``ros_environment``).
        log_path: where its stdout and stderr go (None: inherited).
    """

    def __init__(self, node: str, ros_args: Sequence[str], env: Mapping[str, str],
                 log_path: str | None = None) -> None:
        self.node = node
        self._log = open(log_path, 'ab') if log_path else None  # noqa: SIM115
        command = [sys.executable, '-c', _ENTRY[node], '--ros-args', *ros_args]
        self.process = subprocess.Popen(  # holding our ROS_DOMAIN_ID leases (domains.py)
            command, env=dict(env), stdin=subprocess.DEVNULL, stdout=self._log,
            stderr=subprocess.STDOUT if self._log else None, pass_fds=held_fds())

    def __enter__(self) -> NodeProcess:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.stop()

    def running(self) -> bool:
        return self.process.poll() is None

    def stop(self, timeout: float = 10.0) -> int:
        """SIGINT (the node finishes its work, e.g. the MCAP summary), then SIGKILL after
        ``timeout`` s; returns the exit status."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        if self._log is not None:
            self._log.close()
            self._log = None
        return int(self.process.returncode)
