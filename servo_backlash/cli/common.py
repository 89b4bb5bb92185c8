"""Argument types and output helpers shared by the subcommands."""

from __future__ import annotations

import argparse
from collections.abc import Callable
import json
import math
import sys
from typing import Any

from servo_backlash.core.params import PlantParams

__all__ = [
    'finite_float', 'bounded_float', 'positive_float', 'nonnegative_float', 'positive_int',
    'add_plant_arguments', 'plant_params_from_args', 'print_json',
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


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not an integer: {text!r}') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be >= 1, got {text!r}')
    return value


def add_plant_arguments(parser: argparse.ArgumentParser, *, required: bool = False) -> None:
    """The four model flags, named after the paper's quantities (defaults of PlantParams)."""
    defaults = PlantParams()
    group = parser.add_argument_group('model (eqs. 1-4)')
    group.add_argument(
        '--gain', type=positive_float, required=required,
        default=None if required else defaults.velocity_constant,
        help='velocity constant K [1/s] (default %(default)s)')
    group.add_argument(
        '--time-constant', type=positive_float, default=defaults.motor_time_constant,
        help='motor time constant T_m [s] (default %(default)s)')
    group.add_argument(
        '--friction', type=nonnegative_float, default=defaults.coulomb_friction,
        help='Coulomb friction C [rad/s, normalised torque] (default %(default)s)')
    group.add_argument(
        '--backlash', type=nonnegative_float, default=defaults.backlash_half_width,
        help='backlash half-width alpha [rad] (default %(default)s)')


def plant_params_from_args(args: argparse.Namespace) -> PlantParams:
    return PlantParams(
        velocity_constant=args.gain,
        motor_time_constant=args.time_constant,
        coulomb_friction=args.friction,
        backlash_half_width=args.backlash,
    )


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
