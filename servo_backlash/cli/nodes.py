"""``servo-backlash plant`` and ``servo-backlash analysis``: run a node, ROS arguments after
``--ros-args`` (as with ``ros2 run``)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

__all__ = ['register', 'command']


def register(subparsers: Any) -> None:
    for name, text in (('plant', 'run the plant node (servo_plant)'),
                       ('analysis', 'run the analysis node (servo_analysis)')):
        parser = subparsers.add_parser(
            name, help=text, description=f'{text[0].upper()}{text[1:]}; everything from '
            '--ros-args on goes to the node, e.g. --ros-args --params-file config/servo.yaml '
            '-r __ns:=/servo -p use_sim_time:=true.')
        parser.set_defaults(handler=lambda args, node=name: command(node, args.ros_args))


def command(node: str, ros_args: Sequence[str]) -> int:
    """Run ``node`` ('plant' or 'analysis') until SIGINT/SIGTERM; returns its exit status."""
    argv = [f'servo-backlash {node}', *ros_args]
    if node == 'plant':
        from servo_backlash.nodes.plant_node import run
    elif node == 'analysis':
        from servo_backlash.nodes.analysis_node import run
    else:
        raise argparse.ArgumentTypeError(f'unknown node {node!r}')
    return run(argv)
