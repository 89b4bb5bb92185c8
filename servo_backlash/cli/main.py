"""Entry point of ``servo-backlash``: builds the parser, dispatches to a subcommand.

Each subcommand lives in its own module of this package with two functions:
``register(subparsers)`` adds its parser (and sets ``handler`` to a function of the parsed
namespace returning an exit code), and ``command(...) -> int`` does the work and is what tests
call directly.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import importlib
import sys
from typing import NoReturn

from servo_backlash import __version__

__all__ = ['CliError', 'main', 'build_parser', 'SUBCOMMANDS']

# Module names under servo_backlash.cli, in the order of the help text.
SUBCOMMANDS = ('simulate', 'describe', 'transient', 'figures', 'nodes', 'step', 'trajectory',
               'watch', 'reset', 'param', 'analyze', 'recover', 'identify', 'demo')

# Subcommands registered by a module of another name (the others: module name = subcommand).
# Only a shortcut: a subcommand not found here or in SUBCOMMANDS builds the whole parser.
MODULE_OF = {'steps': 'step', 'plant': 'nodes', 'analysis': 'nodes'}

PROG = 'servo-backlash'


class CliError(Exception):
    """A user error: printed as one line ``servo-backlash: error: ...``, exit status 2."""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are a single line (no usage dump), exit status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f'{self.prog}: error: {message}\n')


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser of every subcommand, or (``only``, a module of SUBCOMMANDS) of that module's
    alone: each subcommand module imports what its options need (numpy, the core), which a
    command such as ``step`` need not pay for."""
    parser = _Parser(
        prog=PROG,
        description='Servomechanism with Coulomb friction and backlash: exact simulation, '
        'the paper\'s analyses, ROS 2 nodes and MCAP recording analysis.',
    )
    parser.add_argument('--version', action='version', version=f'%(prog)s {__version__}')
    subparsers = parser.add_subparsers(
        dest='subcommand', metavar='SUBCOMMAND', parser_class=_Parser)
    subparsers.required = True
    for name in SUBCOMMANDS if only is None else (only,):
        importlib.import_module(f'servo_backlash.cli.{name}').register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status (0 success, 1 failure, 2 usage or input error)."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    # ROS-style passthrough: everything from --ros-args on belongs to the node, not to us.
    ros_args: list[str] = []
    if '--ros-args' in args_list:
        cut = args_list.index('--ros-args')
        args_list, ros_args = args_list[:cut], args_list[cut:]
    named = next((arg for arg in args_list if not arg.startswith('-')), '')
    module = MODULE_OF.get(named, named)
    parser = build_parser(module if module in SUBCOMMANDS and '--version' not in args_list
                          else None)
    args = parser.parse_args(args_list)
    args.ros_args = ros_args
    try:
        return int(args.handler(args))
    except CliError as error:
        print(f'{PROG}: error: {error}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


def entry_point() -> NoReturn:
    sys.exit(main())
