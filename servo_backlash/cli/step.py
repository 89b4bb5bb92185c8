"""``servo-backlash step`` and ``servo-backlash steps``: command θi on ``input_angle``
(what ``ros2 topic pub --once`` would do on a full ROS install)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

from servo_backlash.cli.common import finite_float, positive_float, step_float
from servo_backlash.cli.main import CliError

__all__ = ['register', 'command_step', 'command_steps', 'open_commander', 'parse_schedule']


def parse_schedule(text: str) -> list[tuple[float, float]]:
    """'0:10, 8:0, 16:5' -> [(0, 10), (8, 0), (16, 5)]: (time [s], θi [rad]), times rising."""
    steps: list[tuple[float, float]] = []
    for item in text.split(','):
        if not item.strip():
            continue
        time_text, sep, value_text = item.partition(':')
        if not sep:
            raise CliError(f'schedule item {item.strip()!r} is not TIME:VALUE')
        try:
            time, value = finite_float(time_text.strip()), step_float(value_text.strip())
        except argparse.ArgumentTypeError as error:
            raise CliError(f'schedule item {item.strip()!r}: {error}') from None
        if time < 0.0 or (steps and time < steps[-1][0]):
            raise CliError(f'schedule times must be >= 0 and not decrease: {item.strip()!r}')
        steps.append((time, value))
    if not steps:
        raise CliError('the schedule is empty; give TIME:VALUE pairs, e.g. "0:10, 8:0"')
    return steps


def register(subparsers: Any) -> None:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument('--ns', default='', metavar='NAMESPACE',
                        help='the plant\'s namespace, e.g. /servo (default: root)')
    common.add_argument('--timeout', type=positive_float, default=15.0,
                        help='seconds to wait for the plant to be discovered (default 15)')
    parser = subparsers.add_parser(
        'step', parents=[common], help='publish one input angle θi',
        description='Publish θi once on input_angle after the plant is discovered.')
    parser.add_argument('value', type=step_float, help='θi [rad]')
    parser.set_defaults(handler=lambda a: command_step(a.value, a.ns, a.timeout, a.ros_args))
    parser = subparsers.add_parser(
        'steps', parents=[common], help='publish a schedule of input angles',
        description='Publish θi at the given times [s] after discovery, against the node '
        'clock (sim time with --use-sim-time).')
    parser.add_argument('schedule', help='"TIME:VALUE, ...", e.g. "0:10, 8:0, 16:5"')
    parser.add_argument('--use-sim-time', action='store_true',
                        help='time the schedule by /clock (the plant\'s publish_clock mode)')
    parser.set_defaults(handler=lambda a: command_steps(
        parse_schedule(a.schedule), a.ns, a.timeout, a.use_sim_time, a.ros_args))


def open_commander(namespace: str, ros_args: Sequence[str], use_sim_time: bool = False) -> Any:
    """A Commander; CliError for a namespace that is not a ROS name or bad --ros-args."""
    from rclpy.exceptions import NameValidationException

    from servo_backlash.nodes.commander import Commander

    try:
        return Commander(namespace, use_sim_time=use_sim_time, args=ros_args)
    except NameValidationException as error:
        raise CliError(f'--ns {namespace!r}: {str(error).splitlines()[0]}') from None
    except RuntimeError as error:  # rclpy's RCLError, UnknownROSArgsError: the --ros-args
        unknown = 'unknown ROS arguments ' if type(error).__name__ == 'UnknownROSArgsError' else ''
        where = ' '.join(ros_args) if ros_args else 'cannot start ROS'
        first = str(error).splitlines()[0].split(', at /')[0]  # (not rcl's source location)
        raise CliError(f'{where}: {unknown}{first}') from None


def command_step(value: float, namespace: str = '', timeout: float = 15.0,
                 ros_args: Sequence[str] = ()) -> int:
    from servo_backlash.nodes.commander import NoSubscriber

    with open_commander(namespace, ros_args) as commander:
        try:
            commander.wait_for_subscriber(timeout)
        except NoSubscriber as error:
            raise CliError(str(error)) from None
        commander.send(value)
        acked = commander.wait_acknowledged()
        print(f'sent input_angle = {value!r} rad on {commander.topic}'
              f'{"" if acked else " (not acknowledged)"}')
    return 0 if acked else 1


def command_steps(schedule: Sequence[tuple[float, float]], namespace: str = '',
                  timeout: float = 15.0, use_sim_time: bool = False,
                  ros_args: Sequence[str] = ()) -> int:
    from servo_backlash.nodes.commander import NoSubscriber

    with open_commander(namespace, ros_args, use_sim_time) as commander:
        try:
            commander.wait_for_subscriber(timeout)
        except NoSubscriber as error:
            raise CliError(str(error)) from None
        if use_sim_time:
            try:
                commander.wait_until(1e-9, timeout)  # the first /clock message
            except TimeoutError:
                raise CliError(
                    f'no /clock message within {timeout:g} s (--use-sim-time): is the plant '
                    'running with publish_clock:=true?') from None
        start = commander.now()
        for at, value in schedule:
            try:
                commander.wait_until(start + at, timeout + at)
            except TimeoutError as error:
                raise CliError(str(error)) from None
            commander.send(value)
            print(f't = {commander.now() - start:.3f} s: sent input_angle = {value!r} rad')
        acked = commander.wait_acknowledged()
        if not acked:
            print('not every command was acknowledged')
    return 0 if acked else 1
