"""Start the package's nodes as child processes (what ``ros2 launch`` would do elsewhere).

Its users are the demo (``cli/demo.py``), the benchmarks and the tests; the nodes never
start each other. Putting a source tree on the children's PYTHONPATH is
a test and development concern: the test harness (test/nodes/harness.py) does it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
import os
from pathlib import Path
import signal
import subprocess
import sys
from types import TracebackType

from servo_backlash.launching.domains import held_fds

__all__ = ['NodeProcess', 'ros_environment', 'STOP_TIMEOUT_S']

_ENTRY = {
    'plant': 'from servo_backlash.nodes.plant_node import main; main()',
    'analysis': 'from servo_backlash.nodes.analysis_node import main; main()',
}
STOP_TIMEOUT_S = 20.0  # SIGINT to exit: the analysis node closes its MCAP summary meanwhile


def ros_environment(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """A copy of ``base`` (default os.environ) for private, loopback-only DDS traffic in
    ``domain_id``."""
    env = dict(os.environ if base is None else base)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    return env


class NodeProcess:
    """One node ('plant' or 'analysis') in a child process, stopped by SIGINT on exit.

    The child, with the arguments ``ros_args`` after ``--ros-args``, the environment ``env``
    (``ros_environment``) and the working folder ``cwd`` (None: this process's), holds this
    process's ROS_DOMAIN_ID leases (``domains.held_fds``); its stdout and stderr are appended
    to ``log_path`` (None: inherited).
    """

    def __init__(self, node: str, ros_args: Sequence[str], env: Mapping[str, str],
                 log_path: str | Path | None = None, cwd: str | Path | None = None) -> None:
        self.node = node
        self.log_path = Path(log_path) if log_path is not None else None
        self._log = open(log_path, 'ab') if log_path else None  # noqa: SIM115
        command = [sys.executable, '-c', _ENTRY[node], '--ros-args', *ros_args]
        self.process = subprocess.Popen(
            command, env=dict(env), cwd=cwd, stdin=subprocess.DEVNULL, stdout=self._log,
            stderr=subprocess.STDOUT if self._log else None, pass_fds=held_fds())

    def __enter__(self) -> NodeProcess:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.stop()

    @property
    def pid(self) -> int:
        return self.process.pid

    @property
    def returncode(self) -> int | None:
        """The exit status (negative: the signal that ended it); None while it runs."""
        return self.process.poll()

    def running(self) -> bool:
        return self.process.poll() is None

    def output(self) -> str:
        """What the child wrote to ``log_path`` so far ('' without a log file)."""
        if self.log_path is None:
            return ''
        return self.log_path.read_text(errors='replace')

    def send(self, number: signal.Signals) -> None:
        """Send the signal ``number`` if the child still runs."""
        if self.process.poll() is None:
            self.process.send_signal(number)

    def wait(self, timeout: float = STOP_TIMEOUT_S) -> int:
        """Wait ``timeout`` s for the child to exit by itself; its exit status. On timeout it
        is killed and subprocess.TimeoutExpired raised."""
        try:
            return int(self.process.wait(timeout))
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
            raise

    def stop(self, number: signal.Signals = signal.SIGINT,
             timeout: float = STOP_TIMEOUT_S) -> int:
        """Send ``number`` (SIGINT: the node finishes its work, e.g. the MCAP summary), then
        SIGKILL after ``timeout`` s; returns the exit status."""
        self.send(number)
        try:
            self.process.wait(timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        if self._log is not None:
            self._log.close()
            self._log = None
        return int(self.process.returncode)
