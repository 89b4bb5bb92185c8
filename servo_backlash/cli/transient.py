"""``servo-backlash transient``: the paper's half cycle (eqs. 15-28) for given amplitudes φ."""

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
from servo_backlash.core.theory.transient import half_cycle

__all__ = ['register', 'command', 'transient']


# argparse type: φ = θ̂m0/α, finite and > 1.
normalised_amplitude = bounded_float(lambda v: v > 1.0, '> 1 (phi = peak/alpha)')


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        'transient', help='half-period decrement and half period (eqs. 15-28)',
        description='From a motor peak theta_m = phi*alpha at rest (load at theta_m - alpha, '
        'input 0): the gap time t2 (eqs. 21-22), contact time t3 (eq. 25), half period '
        'T/2 = t2 + t3 and the load decrement Delta (eq. 28), with the outcome.')
    add_plant_arguments(parser)
    parser.add_argument('--phi', type=normalised_amplitude, nargs='+', required=True,
                        metavar='PHI', help='normalised peaks phi = theta_m0/alpha (> 1)')
    parser.add_argument('--json', action='store_true', help='print one JSON list')
    parser.set_defaults(handler=lambda args: command(
        plant_params_from_args(args), phis=args.phi, as_json=args.json))


def transient(params: PlantParams, phis: Sequence[float]) -> list[dict[str, Any]]:
    """The JSON list of ``transient --json`` (ValueError if alpha = 0 or a phi <= 1)."""
    rows = []
    for phi in phis:
        s = half_cycle(params, phi)
        rows.append({
            'phi': s.normalised_amplitude, 'decrement': s.decrement, 't2': s.gap_time,
            't3': s.contact_time, 'half_period': s.half_period, 'outcome': s.outcome})
    return rows


def _cell(value: float | None, width: int = 12, decimals: int = 9) -> str:
    """Fixed point where that fits and shows the value, else ``width - 3`` significant
    digits (1e+300, 1e-150); '-' for None."""
    if value is None:
        return f"{'-':>{width}}"
    if value == 0.0 or 10.0 ** -(decimals - 3) <= abs(value) < 10.0 ** (width - decimals - 2):
        return f'{value:{width}.{decimals}f}'
    return f'{value:{width}.{width - 3}g}'


def command(params: PlantParams, *, phis: Sequence[float], as_json: bool = False) -> int:
    try:
        rows = transient(params, phis)
    except ValueError as error:
        raise CliError(str(error)) from None
    if as_json:
        print_json(rows)
        return 0
    print(f"{'phi':>10} {'Delta':>12} {'t2 [s]':>12} {'t3 [s]':>12} {'T/2 [s]':>12}  outcome")
    for r in rows:
        print(f"{_cell(r['phi'], 10, 5)} {_cell(r['decrement'])} {_cell(r['t2'])} "
              f"{_cell(r['t3'])} {_cell(r['half_period'])}  {r['outcome']}")
    return 0
