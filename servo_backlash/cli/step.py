"""``servo-backlash step`` and ``servo-backlash steps``: command θi on ``input_angle``
(what ``ros2 topic pub --once`` would do on a full ROS install); with ``--joint NAME`` one
joint of a plant with joints on ``commands``, the other joints held where they stand."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import re
import sys
import time
from typing import Any

from servo_backlash.cli.common import add_target_flags, finite_float, start_client, step_float
from servo_backlash.cli.main import CliError

PLANT_NODE = 'servo_plant'  # (servo_backlash.nodes.commander.PLANT_NODE, without rclpy)

__all__ = ['add_commander_flags', 'register', 'command_step', 'command_steps', 'open_commander',
           'parse_schedule', 'plant_joints', 'wait_for_plant', 'note']

# Arguments that argparse must take as values, not options: '-1e3', '-.5', '-1:5, 2:0'.
# (argparse's own test is for plain '-1' and '-1.5' only.)
NUMBER_LIKE = re.compile(r'^-\.?\d')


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


def add_commander_flags(parser: Any, wait_for: str, verbose: str) -> None:
    """``--plant-node``, ``--wait-for`` (``wait_for``: what the node must have; repeatable) and
    ``--verbose`` (``verbose``: what it says, on stderr) of a command that publishes to the
    plant."""
    parser.add_argument('--plant-node', default=PLANT_NODE, metavar='NAME',
                        help=f'the plant\'s node name in the namespace (default {PLANT_NODE})')
    parser.add_argument('--wait-for', action='append', default=[], metavar='NODE',
                        help=f'{wait_for}; repeatable')
    parser.add_argument('--verbose', '-v', action='store_true', help=f'{verbose} (on stderr)')


def register(subparsers: Any) -> None:
    common = argparse.ArgumentParser(add_help=False)
    add_target_flags(common, 'the plant to be discovered, and again for it to confirm the '
                     'commands')
    add_commander_flags(common, 'a node (name in the namespace, or /full/name) whose '
                        'input_angle subscription must match too, e.g. servo_analysis',
                        'say which subscribers were waited for and how long each phase took')
    common.add_argument('--joint', default=None, metavar='NAME',
                        help='a plant with joints: step this joint (on commands, the other '
                        'joints held where they stand)')
    parser = subparsers.add_parser(
        'step', parents=[common], help='publish one input angle θi',
        description='Publish θi once on input_angle once the plant (and every other '
        'subscriber already discovered) has matched; confirm that the plant applied it.')
    parser.add_argument('value', type=step_float, help='θi [rad]')
    parser._negative_number_matcher = NUMBER_LIKE
    parser.set_defaults(handler=lambda a: command_step(
        a.value, a.ns, a.timeout, a.ros_args, a.plant_node, a.verbose, a.wait_for, a.joint))
    parser = subparsers.add_parser(
        'steps', parents=[common], help='publish a schedule of input angles',
        description='Publish θi at the given times [s] after discovery, against the node '
        'clock (sim time with --use-sim-time); confirm that the plant applied each.')
    parser.add_argument('schedule', help='"TIME:VALUE, ...", e.g. "0:10, 8:0, 16:5"')
    parser.add_argument('--use-sim-time', action='store_true',
                        help='time the schedule by /clock (the plant\'s publish_clock mode)')
    parser._negative_number_matcher = NUMBER_LIKE
    parser.set_defaults(handler=lambda a: command_steps(
        parse_schedule(a.schedule), a.ns, a.timeout, a.use_sim_time, a.ros_args,
        a.plant_node, a.verbose, a.wait_for, a.joint))


def open_commander(namespace: str, ros_args: Sequence[str], use_sim_time: bool = False,
                   plant_node: str = PLANT_NODE, topic: str = 'input_angle') -> Any:
    """A Commander; CliError for a namespace or node name that is not a ROS name or bad
    --ros-args."""
    from rclpy.exceptions import NameValidationException
    from rclpy.validate_node_name import validate_node_name

    from servo_backlash.nodes.commander import Commander

    try:
        validate_node_name(plant_node)
    except NameValidationException as error:
        raise CliError(f'--plant-node {plant_node!r}: {str(error).splitlines()[0]}') from None
    return start_client(lambda: Commander(
        namespace, use_sim_time=use_sim_time, args=ros_args, plant_node=plant_node,
        topic=topic), namespace, ros_args)


def note(verbose: bool, text: str) -> None:
    if verbose:
        print(text, file=sys.stderr, flush=True)


def plant_joints(commander: Any, timeout: float, wanted: Sequence[str]) -> tuple[str, ...]:
    """The plant's joints, once each joint's θi is known (``Commander.plant_joints``);
    CliError for a plant without joints or without one of ``wanted``."""
    from servo_backlash.nodes.commander import NoSubscriber

    try:
        joints: tuple[str, ...] = commander.plant_joints(timeout)
    except NoSubscriber as error:
        raise CliError(str(error)) from None
    if not joints:
        raise CliError(f'the plant in {commander.namespace} has no joints (its joint_states '
                       'name motor and load): command it without --joint')
    unknown = [name for name in wanted if name not in joints]
    if unknown:
        raise CliError(f'no joint {unknown[0]!r} in the plant in {commander.namespace} (its '
                       f'joints: {", ".join(joints)})')
    return joints


def wait_for_plant(commander: Any, timeout: float, verbose: bool,
                    wait_for: Sequence[str]) -> None:
    """The plant, the ``wait_for`` nodes, every node the plant lists on input_subscribers and
    every subscriber discovered so far matched (CliError if not)."""
    from servo_backlash.nodes.commander import NoSubscriber

    note(verbose, f'waiting up to {timeout:g} s for the plant {commander.plant} on '
          f'{commander.topic}')
    started = time.monotonic()
    try:
        names = commander.wait_for_plant(timeout, also=wait_for)
    except NoSubscriber as error:
        raise CliError(str(error)) from None
    waited = ', '.join(f'{name} (plant)' if name == commander.plant else name for name in names)
    how = ('its input_change events' if commander.follows_events else
           'DDS acknowledgement (the plant publishes no events)')
    listed = commander.plant_listeners
    source = (f'listed by the plant on {commander.listeners_topic}: {", ".join(listed)}'
              if listed is not None else
              f'the plant publishes no {commander.listeners_topic}: the subscribers '
              'discovered here and --wait-for')
    note(verbose, f'matched after {time.monotonic() - started:.2f} s; waited for {len(names)} '
          f'subscriber(s): {waited}; confirming by {how}; {source}')


def _report(commander: Any, deliveries: Sequence[Any], started: float, verbose: bool,
            what: str = 'input_angle') -> int:
    """One error line per command the plant did not apply; the exit status (0: all applied,
    or acknowledged where the plant publishes no events)."""
    applied = sum(delivery.applied for delivery in deliveries)
    note(verbose, f'{applied} of {len(deliveries)} applied by the plant after '
          f'{time.monotonic() - started:.2f} s')
    failed = 0
    for delivery in deliveries:
        if delivery.applied or (delivery.acknowledged and not commander.follows_events):
            continue
        failed += 1
        if delivery.acknowledged:
            reason = (f'reached {commander.plant} but was not applied there: beyond its '
                      'input_limit, or before its clock is valid (use_sim_time without '
                      '/clock); see inputs_rejected in its /diagnostics and its log')
        else:
            reason = f'was not delivered to {commander.plant}'
        print(f'servo-backlash: error: {what} = {delivery.value!r} rad {reason}',
              file=sys.stderr)
    return 1 if failed else 0


def _confirmation(commander: Any) -> str:
    return (f'applied by {commander.plant}' if commander.follows_events else
            'acknowledged (the plant publishes no events to confirm it applied it)')


def _send(commander: Any, joint: str | None, value: float) -> None:
    if joint is None:
        commander.send(value)
    else:
        commander.send_joint(joint, value)


def _what(joint: str | None) -> str:
    return 'input_angle' if joint is None else f'{joint} theta_i'


def command_step(value: float, namespace: str = '', timeout: float = 15.0,
                 ros_args: Sequence[str] = (), plant_node: str = PLANT_NODE,
                 verbose: bool = False, wait_for: Sequence[str] = (),
                 joint: str | None = None) -> int:
    """Publish θi = ``value`` [rad] (of ``joint``: on commands, the others held) once the
    plant has matched; 0 once it applied it."""
    topic = 'input_angle' if joint is None else 'commands'
    with open_commander(namespace, ros_args, plant_node=plant_node, topic=topic) as commander:
        if joint is not None:
            plant_joints(commander, timeout, [joint])
        wait_for_plant(commander, timeout, verbose, wait_for)
        started = time.monotonic()
        _send(commander, joint, value)
        deliveries = commander.confirm(timeout)
        status = _report(commander, deliveries, started, verbose, _what(joint))
        if status == 0:
            print(f'sent {_what(joint)} = {value!r} rad on {commander.topic}: '
                  f'{_confirmation(commander)}')
    return status


def command_steps(schedule: Sequence[tuple[float, float]], namespace: str = '',
                  timeout: float = 15.0, use_sim_time: bool = False,
                  ros_args: Sequence[str] = (), plant_node: str = PLANT_NODE,
                  verbose: bool = False, wait_for: Sequence[str] = (),
                  joint: str | None = None) -> int:
    """Publish each (time [s], θi [rad]) at its time after discovery (the node clock), of
    ``joint`` as ``command_step`` does; 0 once the plant applied every command."""
    topic = 'input_angle' if joint is None else 'commands'
    with open_commander(namespace, ros_args, use_sim_time, plant_node, topic) as commander:
        if joint is not None:
            plant_joints(commander, timeout, [joint])
        wait_for_plant(commander, timeout, verbose, wait_for)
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
            _send(commander, joint, value)
            print(f't = {commander.now() - start:.3f} s: sent {_what(joint)} = {value!r} rad',
                  flush=True)
        started = time.monotonic()
        deliveries = commander.confirm(timeout)
        status = _report(commander, deliveries, started, verbose, _what(joint))
        if status == 0:
            print(f'{len(deliveries)} command(s) on {commander.topic}: '
                  f'{_confirmation(commander)}')
    return status
