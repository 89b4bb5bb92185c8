"""``servo-backlash trajectory``: send a plant with joints a trajectory on ``joint_trajectory``
(trajectory_msgs/JointTrajectory), wait for the plant like ``step`` and confirm by its
``trajectory`` events. The points, ``"0.5: [1, 2, 0.3]; 2.0: [0, 0, 0]"`` (time_from_start [s]:
θi [rad] per joint) or a YAML file, are checked before ROS starts (docs/cli.md#trajectory).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import math
from pathlib import Path
import sys
import time
from typing import Any

from servo_backlash.cli.common import add_target_flags
from servo_backlash.cli.main import CliError
from servo_backlash.cli.step import (
    add_commander_flags,
    note,
    NUMBER_LIKE,
    open_commander,
    plant_joints,
    PLANT_NODE,
    wait_for_plant,
)

__all__ = ['register', 'command_trajectory', 'parse_points', 'load_trajectory']

Points = list[tuple[float, list[float]]]


def _number(text: object, what: str) -> float:
    try:
        if isinstance(text, bool):
            raise ValueError
        value = float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise CliError(f'{what}: not a number: {text!r}') from None
    if not math.isfinite(value):
        raise CliError(f'{what}: not finite: {text!r}')
    return value


def _checked(points: Points) -> Points:
    """``points`` if the times increase from >= 0 and every point has as many positions."""
    if not points:
        raise CliError('no points; give "TIME: [θi, ...]; ...", e.g. "0.5: [1, 2]; 2: [0, 0]"')
    for index, (at, positions) in enumerate(points):
        if at < 0.0:
            raise CliError(f'point {index}: time_from_start {at!r} s is negative')
        if index and at <= points[index - 1][0]:
            raise CliError(f'point {index}: time_from_start {at!r} s is not after the '
                           f'previous point\'s ({points[index - 1][0]!r} s): times must increase')
        if not positions:
            raise CliError(f'point {index}: no positions')
        if len(positions) != len(points[0][1]):
            raise CliError(f'point {index} has {len(positions)} positions, point 0 has '
                           f'{len(points[0][1])}')
    return points


def parse_points(text: str) -> Points:
    """'0.5: [1, 2]; 2: [0, 0]' -> [(0.5, [1.0, 2.0]), (2.0, [0.0, 0.0])]."""
    points: Points = []
    for item in text.split(';'):
        if not item.strip():
            continue
        time_text, sep, rest = item.partition(':')
        rest = rest.strip()
        if not sep or not (rest.startswith('[') and rest.endswith(']')):
            raise CliError(f'point {item.strip()!r} is not TIME: [θi, ...]')
        at = _number(time_text.strip(), f'point {item.strip()!r}')
        values = [_number(v.strip(), f'point {item.strip()!r}')
                  for v in rest[1:-1].split(',') if v.strip()]
        points.append((at, values))
    return _checked(points)


def load_trajectory(path: Path) -> tuple[list[str] | None, Points]:
    """(joint_names or None, points) of a YAML file (``joint_names``, ``points`` with
    ``time_from_start`` [s] and ``positions``)."""
    import yaml

    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as error:
        raise CliError(f'{path}: {error.strerror or error}') from None
    except yaml.YAMLError as error:
        raise CliError(f'{path}: not YAML: {str(error).splitlines()[0]}') from None
    if not isinstance(doc, dict) or not isinstance(doc.get('points'), list):
        raise CliError(f'{path}: needs points: a list of {{time_from_start, positions}}')
    names = doc.get('joint_names')
    if names is not None and not (isinstance(names, list)
                                  and all(isinstance(n, str) for n in names)):
        raise CliError(f'{path}: joint_names must be a list of names')
    points: Points = []
    for index, point in enumerate(doc['points']):
        where = f'{path}: points[{index}]'
        if not isinstance(point, dict) or not isinstance(point.get('positions'), list):
            raise CliError(f'{where}: needs time_from_start and positions (a list)')
        points.append((_number(point.get('time_from_start'), f'{where}.time_from_start'),
                       [_number(v, f'{where}.positions') for v in point['positions']]))
    return names, _checked(points)


def _joint_list(text: str) -> list[str]:
    names = [name.strip() for name in text.split(',')]
    if not all(names) or len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f'not a list of distinct joint names: {text!r}')
    return names


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        'trajectory', help='send a plant with joints a trajectory on joint_trajectory',
        description='Publish a trajectory_msgs/JointTrajectory on joint_trajectory once the '
        'plant (and every other subscriber already discovered) has matched; confirm by the '
        'plant\'s trajectory events.')
    parser.add_argument('points', help='"TIME: [θi, ...]; ..." (time_from_start [s], one θi '
                        '[rad] per joint), e.g. "0.5: [1, 2, 0.3]; 2.0: [0, 0, 0]"; or a YAML '
                        'file with joint_names and points (time_from_start, positions)')
    parser.add_argument('--joints', type=_joint_list, default=None, metavar='A,B,...',
                        help='the joints the positions are for (default: the file\'s '
                        'joint_names, else every joint of the plant in its order)')
    add_target_flags(parser, 'the plant, and again for its confirmation')
    add_commander_flags(parser, 'a node whose joint_trajectory subscription must match too',
                        'say what was waited for')
    parser._negative_number_matcher = NUMBER_LIKE
    parser.set_defaults(handler=command)


def command(args: argparse.Namespace) -> int:
    text = str(args.points)
    path = Path(text)
    names: list[str] | None
    if text.endswith(('.yaml', '.yml')) or path.is_file():
        names, points = load_trajectory(path)
    else:
        names, points = None, parse_points(text)
    names = args.joints if args.joints is not None else names
    if names is not None and len(names) != len(points[0][1]):
        raise CliError(f'{len(points[0][1])} positions per point for {len(names)} joints '
                       f'({", ".join(names)})')
    return command_trajectory(points, names, args.ns, args.timeout, args.ros_args,
                              args.plant_node, args.verbose, args.wait_for)


def command_trajectory(points: Points, names: Sequence[str] | None, namespace: str = '',
                       timeout: float = 15.0, ros_args: Sequence[str] = (),
                       plant_node: str = PLANT_NODE, verbose: bool = False,
                       wait_for: Sequence[str] = ()) -> int:
    """Publish the trajectory once the plant has matched; 0 once it confirmed it."""
    with open_commander(namespace, ros_args, plant_node=plant_node,
                        topic='joint_trajectory') as commander:
        joints = plant_joints(commander, timeout, names or ())
        names = list(joints if names is None else names)
        if len(names) != len(points[0][1]):
            raise CliError(f'{len(points[0][1])} positions per point for the plant\'s '
                           f'{len(names)} joints ({", ".join(names)}): name them with --joints')
        wait_for_plant(commander, timeout, verbose, wait_for)
        started = time.monotonic()
        commander.send_trajectory(names, points)
        applied, acknowledged = commander.confirm_trajectory(timeout)
        note(verbose, f'confirmed after {time.monotonic() - started:.2f} s')
        if applied or (acknowledged and not commander.follows_events):
            how = (f'started by {commander.plant}' if applied else
                   'acknowledged (the plant publishes no events to confirm it)')
            print(f'sent a trajectory of {len(points)} point(s) for {", ".join(names)} on '
                  f'{commander.topic}: {how}')
            return 0
        reason = ('reached the plant but it did not start it: see inputs_rejected in its '
                  '/diagnostics and its log' if acknowledged else 'was not delivered')
        print(f'servo-backlash: error: the trajectory {reason} ({commander.plant})',
              file=sys.stderr)
        return 1
