"""``servo-backlash describe``: DF limit cycles, closed-loop peaks and exact limit cycles."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from servo_backlash.cli.common import (
    add_plant_arguments,
    bounded_float,
    plant_params_from_args,
    print_json,
)
from servo_backlash.cli.main import CliError
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.theory.describing import describing_limit_cycles, resonance_peak
from servo_backlash.core.theory.limit_cycle import exact_limit_cycles

__all__ = ['register', 'command', 'describe', 'DEFAULT_N']

# Default amplitudes n = α/θ̂m for the peaks: 0.05, 0.10, ..., 0.95.
DEFAULT_N = tuple(round(0.05 * k, 2) for k in range(1, 20))


# argparse type: n = α/θ̂m in the open interval (0, 1).
normalised_backlash = bounded_float(
    lambda v: 0.0 < v < 1.0, 'in (0, 1) (n = alpha/amplitude)')


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        'describe', help='describing-function analysis (eqs. 5-13) and the exact limit cycle',
        description='Describing-function limit cycles (1/G + G_B = 0) with their stability, the '
        'closed-loop peak M and its frequency omega_r for each n = alpha/amplitude (eq. 12), '
        'and the exact limit cycles (fixed points of the half-cycle map, eq. 28).')
    add_plant_arguments(parser)
    parser.add_argument('--n', type=normalised_backlash, nargs='+', metavar='N',
                        help='amplitudes n = alpha/amplitude in (0, 1) for the peaks '
                        '(default 0.05 0.10 ... 0.95)')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.set_defaults(handler=lambda args: command(
        plant_params_from_args(args), n_values=args.n, as_json=args.json))


def describe(params: PlantParams, n_values: Sequence[float] = DEFAULT_N) -> dict[str, Any]:
    """The JSON document of ``describe --json`` (ValueError if alpha = 0)."""
    prediction = describing_limit_cycles(params)
    peaks = [resonance_peak(n, params) for n in n_values]
    exact = exact_limit_cycles(params)
    return {
        'limit_cycles': [
            {'n': c.normalised_backlash, 'amplitude': c.motor_amplitude, 'omega': c.frequency,
             'stable': c.stable} for c in prediction.cycles],
        'peaks': [
            {'n': p.normalised_backlash, 'M': p.peak_magnitude, 'omega_r': p.peak_frequency}
            for p in peaks],
        'exact_limit_cycles': [
            {'amplitude': c.motor_amplitude, 'half_period': c.half_period, 'stable': c.stable}
            for c in exact.cycles],
    }


def _print_text(doc: dict[str, Any]) -> None:
    print('describing-function limit cycles (1/G + G_B = 0):')
    for c in doc['limit_cycles']:
        kind = 'stable' if c['stable'] else 'unstable'
        print(f"  n = {c['n']:.9f}  amplitude = {c['amplitude']:.9f} rad  "
              f"omega = {c['omega']:.9f} rad/s  {kind}")
    if not doc['limit_cycles']:
        print('  none')
    print('exact limit cycles (Delta(phi) = 1):')
    for c in doc['exact_limit_cycles']:
        kind = 'stable' if c['stable'] else 'unstable'
        print(f"  amplitude = {c['amplitude']:.9f} rad  T/2 = {c['half_period']:.9f} s  {kind}")
    if not doc['exact_limit_cycles']:
        print('  none')
    print(f"{'n':>19} {'M':>16} {'omega_r [rad/s]':>16}")
    for p in doc['peaks']:  # n exactly as used, M and omega_r to 10 significant digits
        print(f"{repr(p['n']):>19} {p['M']:16.10g} {p['omega_r']:16.10g}")


def command(
        params: PlantParams, *, n_values: Sequence[float] | None = None,
        as_json: bool = False) -> int:
    try:
        doc = describe(params, DEFAULT_N if n_values is None else n_values)
    except ValueError as error:
        raise CliError(str(error)) from None
    if as_json:
        print_json(doc)
    else:
        _print_text(doc)
    return 0
