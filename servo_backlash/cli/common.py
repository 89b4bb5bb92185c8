"""Argument types and output helpers shared by the subcommands."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from contextlib import suppress
import errno
import json
import math
import os
from pathlib import Path
import secrets
import sys
from typing import Any, TYPE_CHECKING, TypeVar

from servo_backlash.cli.main import CliError

if TYPE_CHECKING:
    from servo_backlash.recording.load import RecordingOptions
from servo_backlash.core.model.params import INPUT_LIMIT, LIMITS, PlantParams

__all__ = [
    'finite_float', 'bounded_float', 'positive_float', 'nonnegative_float', 'int_at_least',
    'positive_int', 'range_float', 'model_float', 'step_float',
    'MODEL_FLAGS', 'add_model_flag', 'add_plant_arguments', 'add_window_flags',
    'add_noise_level_flag', 'add_target_flags', 'add_topic_flags', 'plant_params_from_args',
    'print_json',
    'recording_options', 'refuse_existing', 'write_file',
]


def finite_float(text: str) -> float:
    """argparse type: a finite real number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}') from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f'must be finite, got {text!r}')
    return value


def bounded_float(test: Callable[[float], bool], what: str) -> Callable[[str], float]:
    """argparse type: a finite number passing ``test``; ``what`` completes "must be ..."."""
    def parse(text: str) -> float:
        value = finite_float(text)
        if not test(value):
            raise argparse.ArgumentTypeError(f'must be {what}, got {text!r}')
        return value
    parse.__name__ = f'number {what}'
    return parse


positive_float = bounded_float(lambda v: v > 0.0, '> 0')
nonnegative_float = bounded_float(lambda v: v >= 0.0, '>= 0')


# |θi| [rad] the step flags take.
step_float = bounded_float(lambda v: abs(v) <= INPUT_LIMIT, f'within ±{INPUT_LIMIT:g}')


def range_float(low: float, high: float) -> Callable[[str], float]:
    """argparse type: a number in [low, high]."""
    return bounded_float(lambda v: low <= v <= high, f'in [{low:g}, {high:g}]')


def model_float(name: str) -> Callable[[str], float]:
    """argparse type for the PlantParams field ``name``: within params.LIMITS (and > 0 for
    K and T_m, whose lower limit is above 0)."""
    return range_float(*LIMITS[name])


def int_at_least(low: int) -> Callable[[str], int]:
    """argparse type: an integer >= ``low``."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'not an integer: {text!r}') from None
        if value < low:
            raise argparse.ArgumentTypeError(f'must be >= {low}, got {text!r}')
        return value
    parse.__name__ = f'integer >= {low}'
    return parse


positive_int = int_at_least(1)


# The model flags: the PlantParams field each sets, its flag and its help (the paper's
# quantity); each subcommand adds them with its own defaults (add_model_flag).
MODEL_FLAGS = {
    'velocity_constant': ('--gain', 'velocity constant K [1/s]'),
    'motor_time_constant': ('--time-constant', 'motor time constant T_m [s]'),
    'coulomb_friction': ('--friction', 'Coulomb friction C [rad/s, normalised torque]'),
    'backlash_half_width': ('--backlash', 'backlash half-width alpha [rad]'),
    'input_offset': ('--input-offset', 'constant drive offset θ_d [rad]'),
}


def add_model_flag(group: Any, name: str, more: str = '', **kwargs: Any) -> None:
    """The flag of the PlantParams field ``name`` (``MODEL_FLAGS``), its help ended by
    ``more``; typed within params.LIMITS unless ``kwargs`` give a type."""
    flag, what = MODEL_FLAGS[name]
    kwargs.setdefault('type', model_float(name))
    group.add_argument(flag, help=what + more, **kwargs)


def add_plant_arguments(parser: argparse.ArgumentParser) -> None:
    """The four model flags, named after the paper's quantities (defaults of PlantParams)."""
    group = parser.add_argument_group('model (eqs. 1-4)')
    for name in ('velocity_constant', 'motor_time_constant', 'coulomb_friction',
                 'backlash_half_width'):
        add_model_flag(group, name, ' (default %(default)s)', default=getattr(PlantParams(), name))


def add_window_flags(parser: argparse.ArgumentParser, more: str = '') -> None:
    """``--start``/``--end`` of the window read (``recording_options``); ``more`` ends the
    help of ``--start``."""
    parser.add_argument('--start', type=finite_float,
                        help=f'window start [s from the file\'s first log time]{more}')
    parser.add_argument('--end', type=finite_float, help='window end [s, same axis]')


def add_noise_level_flag(parser: argparse.ArgumentParser, what: str) -> None:
    """``--noise-level``: σ [rad] of the angle noise, ``what`` completing its help."""
    parser.add_argument('--noise-level', type=nonnegative_float, metavar='SIGMA',
                        help=f'σ [rad] of the {what}')


PLANT_NAMESPACE = ('the plant\'s namespace, e.g. /servo (default: root; a --ros-args -r '
                   '__ns:=NS remap does the same)')


def add_target_flags(parser: Any, waits_for: str, namespace: str = PLANT_NAMESPACE) -> None:
    """``--ns`` and ``--timeout`` (15 s) of a command that talks to a running node:
    ``namespace`` is the help of ``--ns``, ``waits_for`` what the timeout bounds."""
    parser.add_argument('--ns', default='', metavar='NAMESPACE', help=namespace)
    parser.add_argument('--timeout', type=positive_float, default=15.0, metavar='S',
                        help=f'seconds to wait for {waits_for} (default 15)')


def plant_params_from_args(args: argparse.Namespace) -> PlantParams:
    """K, T_m, C and α of the model flags (``add_plant_arguments``)."""
    return PlantParams(args.gain, args.time_constant, args.friction, args.backlash)


def _clean(value: Any) -> Any:
    """Replace non-finite floats by None so the output is strict JSON."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {key: _clean(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(item) for item in value]
    return value


def print_json(value: Any) -> None:
    """Print exactly one strict JSON document on stdout."""
    json.dump(_clean(value), sys.stdout, allow_nan=False)
    sys.stdout.write('\n')


def refuse_existing(*paths: Path | None) -> None:
    """CliError for the first of ``paths`` (None: skipped) that exists, a dangling symlink
    included: outputs are never overwritten (checked before the work, and by ``write_file``)."""
    for path in paths:
        if path is not None and os.path.lexists(path):
            raise CliError(f'{path} exists; refusing to overwrite it')


def _publish_new(temporary: Path, path: Path) -> None:
    """``temporary`` renamed to ``path``, which must not exist (FileExistsError)."""
    try:
        os.link(temporary, path)  # fails if path appeared meanwhile: never overwrites
    except OSError as error:
        if error.errno not in (errno.EPERM, errno.EOPNOTSUPP, errno.ENOSYS):
            raise
        # No hard links here (vfat, some FUSE/SMB mounts): claim the name (an empty file
        # for a moment), then move in.
        os.close(os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644))
        try:
            os.replace(temporary, path)
        except OSError:
            path.unlink()  # the claim goes too: no empty file left behind
            raise


def write_file(path: Path, write: Callable[[Path], object], *, replace: bool = False) -> None:
    """``write(temporary)`` into a hidden sibling of ``path`` with the same suffix, then the
    finished file takes the name ``path``: nobody ever sees it half-written, and a failure
    (a full disk, a write error) leaves no file behind and any earlier one untouched.

    An existing ``path`` is an error unless ``replace`` (then it is replaced atomically).
    Errors: CliError naming ``path`` (``write``'s own exceptions other than OSError pass
    through, the temporary file removed all the same).
    """
    if not replace:
        refuse_existing(path)
    temporary = path.with_name(f'.sb-{secrets.token_hex(6)}{path.suffix}')
    try:
        write(temporary)
        if replace:
            os.replace(temporary, path)  # (a symlink at path is replaced, not followed)
        else:
            _publish_new(temporary, path)
    except FileExistsError:
        raise CliError(f'{path} exists; refusing to overwrite it') from None
    except OSError as error:
        raise CliError(f'cannot write {path}: {error.strerror or error}') from None
    finally:
        with suppress(OSError):
            temporary.unlink()


def add_topic_flags(parser: argparse.ArgumentParser) -> Any:
    """The flags that name a recording's topics and joints (analyze, identify), in a group
    'topics', which is returned."""
    topics = parser.add_argument_group('topics')
    topics.add_argument('--joint-topic', help='sensor_msgs/JointState topic (default '
                        'joint_states, found under a namespace when unambiguous)')
    topics.add_argument('--joint-names', nargs=2, default=('motor', 'load'),
                        metavar=('MOTOR', 'LOAD'), help='JointState names (default motor '
                        'load); - for a joint not recorded (- LOAD: the load encoder only)')
    topics.add_argument('--motor-topic', help='std_msgs/Float64 motor angle topic '
                        '(with --load-topic, instead of a JointState)')
    topics.add_argument('--load-topic', help='std_msgs/Float64 load angle topic')
    topics.add_argument('--input-topic', help='std_msgs/Float64 input topic (default '
                        'input_angle)')
    topics.add_argument('--events-topic', default='events',
                        help='the plant\'s exact events (default events)')
    topics.add_argument('--joint', metavar='NAME',
                        help='a joint of a plant with joints: its NAME_motor and NAME angles '
                        '(unless --joint-names), its events and descriptions')
    return topics


def recording_options(args: argparse.Namespace) -> RecordingOptions:
    """The ``RecordingOptions`` of the ``add_topic_flags`` flags and ``--start``/``--end``
    (CliError for a window that ends before it starts or ``--joint-names - -``)."""
    from servo_backlash.recording.load import RecordingOptions

    if args.start is not None and args.end is not None and not args.start < args.end:
        raise CliError(f'--start ({args.start:g} s) must be before --end ({args.end:g} s)')
    joint = getattr(args, 'joint', None)
    names = args.joint_names
    if joint is not None and tuple(names) == ('motor', 'load'):
        names = (f'{joint}_motor', joint)
    motor, load = (None if name == '-' else name for name in names)
    if motor is None and load is None:
        raise CliError('--joint-names - -: name at least one of the motor and load joints')
    return RecordingOptions(
        joint_topic=args.joint_topic, joint_names=(motor, load), motor_topic=args.motor_topic,
        load_topic=args.load_topic, input_topic=args.input_topic,
        events_topic=args.events_topic, start=args.start, end=args.end, joint=joint)


def warn_truncated(path: object, problems: Sequence[str], done: str) -> int:
    """Warn on stderr that ``path`` is truncated or damaged (``problems``) and what was
    ``done`` with what was readable; the exit status 2 of such a file."""
    from servo_backlash.recording.errors import file_state

    print(f'servo-backlash: warning: {file_state(path, problems)}; {done} what was readable',
          file=sys.stderr)
    return 2


_Client = TypeVar('_Client')


def start_client(make: Callable[[], _Client], namespace: str,
                 ros_args: Sequence[str]) -> _Client:
    """``make()``, a ROS participant of a command in ``namespace``, with its start-up errors
    as one-line CliErrors: a namespace that is not a ROS name, bad ``--ros-args`` (rclpy's
    RCLError or UnknownROSArgsError, without rcl's source location)."""
    from rclpy.exceptions import NameValidationException

    try:
        return make()
    except NameValidationException as error:
        raise CliError(f'--ns {namespace!r}: {str(error).splitlines()[0]}') from None
    except RuntimeError as error:
        unknown = 'unknown ROS arguments ' if type(error).__name__ == 'UnknownROSArgsError' else ''
        where = ' '.join(ros_args) if ros_args else 'cannot start ROS'
        first = str(error).splitlines()[0].split(', at /')[0]
        raise CliError(f'{where}: {unknown}{first}') from None
