"""``servo-backlash watch``: the plant's state and each half cycle as they are published, for a
namespace (the live view for installs without ros2cli: ``ros2 topic echo`` of joint_states,
throttled, and of half_cycle).

State lines wait up to ``DESCRIPTION_WAIT_S`` of wall time for the latched plant_description
(``time``: s since the plant's t = 0), then go on with the header stamp; a closed stdout ends
the watch with exit status 141; joints, ``--joint`` and ``--json``: docs/cli.md#watch.
"""

from __future__ import annotations

from collections.abc import Sequence
import math
import os
import sys
import time
from typing import Any

from servo_backlash.cli.common import int_at_least, positive_float, print_json, start_client
from servo_backlash.cli.main import CliError

__all__ = ['register', 'command_watch', 'state_line', 'half_cycle_line', 'DESCRIPTION_WAIT_S',
           'CLOSED_STDOUT_STATUS']

DESCRIPTION_WAIT_S = 2.0  # longest wait [s of wall time] of the state lines for the description
CLOSED_STDOUT_STATUS = 141  # 128 + SIGPIPE


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        'watch', help='print the plant\'s state and each half cycle as published',
        description='Follow joint_states (throttled to --rate lines a second) and the '
        'analysis node\'s half_cycle records in a namespace until Ctrl-C or --duration.')
    parser.add_argument('--ns', default='', metavar='NAMESPACE',
                        help='the nodes\' namespace, e.g. /servo (default: root)')
    parser.add_argument('--duration', type=positive_float, default=None, metavar='S',
                        help='stop after S seconds of wall time (default: until Ctrl-C)')
    parser.add_argument('--count', type=int_at_least(1), default=None, metavar='N',
                        help='stop after N state lines (with --duration: whichever comes '
                        'first)')
    parser.add_argument('--rate', type=positive_float, default=4.0, metavar='HZ',
                        help='state lines per second at most (default 4)')
    parser.add_argument('--joint', default=None, metavar='NAME',
                        help='a plant with joints: only this joint (default: every joint, '
                        'each line naming it)')
    parser.add_argument('--json', action='store_true',
                        help='one JSON object per line (JSON Lines), "kind": "state" or '
                        '"half_cycle"')
    parser.set_defaults(handler=lambda a: command_watch(
        a.ns, a.duration, a.rate, a.json, a.ros_args, a.joint, a.count))


def state_line(state: Any) -> str:
    """One readable line of a PlantState; the velocity only where the message had one (a
    plant with ``publish_velocity:=false`` publishes positions alone, NaN here)."""
    when = (f't = {state.time:.3f} s' if state.time is not None
            else f'stamp {state.stamp:.3f} s')
    velocity = ('' if math.isnan(state.motor_velocity)
                else f', motor velocity {state.motor_velocity:.6f} rad/s')
    joint = '' if getattr(state, 'joint', None) is None else f'{state.joint}: '
    return (f'{joint}{when}: motor {state.motor_angle:.6f} rad, load '
            f'{state.load_angle:.6f} rad{velocity}')


def half_cycle_line(record: Any) -> str:
    """One readable line of a HalfCycleRecord (measured vs the paper's eq. 28)."""
    v = record.values

    def number(name: str, form: str) -> str:
        return format(v[name], form) if name in v else '?'

    joint = '' if getattr(record, 'joint', None) is None else f'{record.joint}: '
    return (f'{joint}half cycle {number("t_start", ".6f")} -> {number("t_end", ".6f")} s: '
            f'phi {number("amplitude", ".6g")}, decrement {number("decrement", ".6g")} '
            f'(eq. 28: {number("predicted_decrement", ".6g")}), T/2 '
            f'{number("half_period", ".6f")} s (predicted '
            f'{number("predicted_half_period", ".6f")} s), theta_i '
            f'{number("input_angle", "g")} rad')


class _Printer:
    """Prints states (at most ``rate`` a second of wall time) and every half cycle."""

    def __init__(self, rate: float, as_json: bool) -> None:
        self._period = 1.0 / rate
        self._json = as_json
        self._last: dict[str | None, float] = {}  # per joint
        self._first: float | None = None  # wall time of the first state
        self.states = 0  # state lines printed

    def state(self, state: Any) -> None:
        now = time.monotonic()
        if self._first is None:
            self._first = now
        if state.time is None and now - self._first < DESCRIPTION_WAIT_S:
            return  # the plant_description (the time origin) has not come yet
        name = getattr(state, 'joint', None)
        if now - self._last.get(name, -math.inf) < self._period:
            return
        self._last[name] = now
        joint = {} if name is None else {'joint': name}
        if self._json:
            print_json({'kind': 'state', **joint, 'stamp': state.stamp, 'time': state.time,
                        'motor_angle': state.motor_angle, 'load_angle': state.load_angle,
                        'motor_velocity': state.motor_velocity,
                        'load_velocity': state.load_velocity})
        else:
            print(state_line(state))
        sys.stdout.flush()
        self.states += 1

    def half_cycle(self, record: Any) -> None:
        if self._json:
            joint = {} if getattr(record, 'joint', None) is None else {'joint': record.joint}
            print_json({'kind': 'half_cycle', **joint, 'stamp': record.stamp, **record.values})
        else:
            print(half_cycle_line(record))
        sys.stdout.flush()


def command_watch(namespace: str = '', duration: float | None = None, rate: float = 4.0,
                  as_json: bool = False, ros_args: Sequence[str] = (),
                  joint: str | None = None, count: int | None = None) -> int:
    """Print until ``duration`` [s] of wall time has passed or ``count`` state lines are
    printed, or Ctrl-C or SIGTERM (0 either way), or until stdout is closed
    (``CLOSED_STDOUT_STATUS``); ``joint``: that joint only (CliError once the plant shows it
    has no such joint)."""
    from servo_backlash.nodes.runner import stop_on_signals
    from servo_backlash.nodes.watcher import Watcher

    printer = _Printer(rate, as_json)
    watcher = start_client(lambda: Watcher(
        namespace, printer.state, printer.half_cycle, args=ros_args, joint=joint),
        namespace, ros_args)
    end = None if duration is None else time.monotonic() + duration
    announced: dict[str, int] = {}
    # Ctrl-C (or SIGTERM) only asks the loop to stop, as in the nodes (nodes/runner.py): a
    # KeyboardInterrupt raised anywhere inside the executor's spin may leave it in a state its
    # shutdown waits on.
    with watcher, stop_on_signals() as stop:
        topics = ', '.join(watcher.publishers())
        print(f'watching {topics} (Ctrl-C to stop)', file=sys.stderr, flush=True)
        try:
            while not stop.is_set() and (end is None or time.monotonic() < end) and (
                    count is None or printer.states < count):
                watcher.spin_once(0.05 if end is None else
                                  max(0.0, min(0.05, end - time.monotonic())))
                known = watcher.plant_joints
                if joint is not None and known is not None and joint not in known:
                    raise CliError(
                        f'no joint {joint!r} in the plant in {watcher.node.get_namespace()} '
                        f'(its joints: {", ".join(known)})' if known else
                        f'--joint {joint}: the plant in {watcher.node.get_namespace()} has no '
                        'joints (its joint_states name motor and load)')
                counts = watcher.publishers()
                if counts != announced:
                    announced = counts
                    print('publishers: ' + ', '.join(
                        f'{topic} {count}' for topic, count in counts.items()),
                        file=sys.stderr, flush=True)
        except KeyboardInterrupt:  # a second Ctrl-C
            pass
        except BrokenPipeError:
            _drop_stdout()
            return CLOSED_STDOUT_STATUS
    return 0


def _drop_stdout() -> None:
    """After the reader closed stdout: point it at /dev/null, so that the final flush at exit
    raises nothing (Python's advice for SIGPIPE, "Note on SIGPIPE" in the signal module)."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, sys.stdout.fileno())
    finally:
        os.close(devnull)
