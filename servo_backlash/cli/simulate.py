"""``servo-backlash simulate``: the exact step response, its extrema and half cycles; with
``--encoder-resolution`` / ``--position-noise`` / ``--seed`` the CSV's angle columns are readings
of ``core.model.sensor.Encoder``, the rest stays exact (docs/cli.md#simulate).
"""

from __future__ import annotations

import csv
from dataclasses import replace
from pathlib import Path
from typing import Any

from servo_backlash.cli.common import (
    add_model_flag,
    add_plant_arguments,
    int_at_least,
    nonnegative_float,
    plant_params_from_args,
    positive_float,
    positive_int,
    print_json,
    refuse_existing,
    step_float,
    write_file,
)
from servo_backlash.cli.main import CliError
from servo_backlash.core.halfcycles.halfcycle import half_cycles_from_events
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import MotorMode
from servo_backlash.core.model.sensor import Encoder
from servo_backlash.core.model.simulate import ENGINES, MAX_EVENTS, SimulationResult, step_response

__all__ = ['register', 'command', 'summary']


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        'simulate', help='exact step response (offline)',
        description='Step θi at t = 0 with motor and load at rest at 0; print the motor extrema '
        '(exact velocity zeros) and the half cycles (eq. 28 decrement, half period).')
    add_plant_arguments(parser)
    add_model_flag(parser, 'input_offset', ': eq. (1) with K*(θi + θ_d - θo), a constant '
                   'torque K*θ_d on the motor; the motor settles about θi + θ_d (default '
                   '%(default)s)', default=0.0, metavar='RAD')
    parser.add_argument('--step', type=step_float, default=10.0,
                        help='input step θi [rad] (default %(default)s)')
    parser.add_argument('--duration', type=nonnegative_float, default=40.0,
                        help='simulated time [s] (default %(default)s)')
    parser.add_argument('--rate', type=positive_float, default=1000.0,
                        help='samples per second for --output [Hz] (default %(default)s)')
    parser.add_argument('--output', type=Path, metavar='FILE.csv',
                        help='write the samples t, θi, θm, θm\', θo as CSV (never overwrites)')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    sensor = parser.add_argument_group(
        'encoder (the --output angle columns; default exact)')
    sensor.add_argument('--encoder-resolution', type=nonnegative_float, default=0.0,
                        metavar='RAD', help='rad per count (0: not quantised; a 12-bit '
                        'encoder: 0.00153398)')
    sensor.add_argument('--position-noise', type=nonnegative_float, default=0.0,
                        metavar='SIGMA', help='σ [rad] of white Gaussian noise, added before '
                        'the quantisation')
    sensor.add_argument('--seed', type=int_at_least(0), default=0,
                        help='noise seed (the same seed gives the same readings; default 0)')
    parser.add_argument(
        '--engine', choices=ENGINES, default='python',
        help="'compiled': the numba kernel, faster on long runs; its first use compiles for "
        '5-15 s and caches the result in $XDG_CACHE_HOME or ~/.cache (default %(default)s)')
    parser.add_argument(
        '--max-events', type=positive_int, default=MAX_EVENTS,
        help='event budget: a run with more stops with an error (default %(default)s)')
    parser.set_defaults(handler=lambda args: command(
        replace(plant_params_from_args(args), input_offset=args.input_offset),
        step=args.step, duration=args.duration, rate=args.rate, output=args.output,
        as_json=args.json, engine=args.engine,
        max_events=args.max_events, encoder=Encoder(
            args.encoder_resolution, args.position_noise, args.seed)))


def summary(result: SimulationResult) -> dict[str, Any]:
    """The JSON document of ``simulate --json``."""
    alpha = result.params.backlash_half_width
    final = result.final
    return {
        'params': result.params.as_dict(),
        'extrema': [
            {'t': e.time, 'motor': e.state.motor_angle, 'load': e.state.load_angle}
            for e in result.extrema],
        'final': {'t': final.time, 'motor': final.motor_angle, 'load': final.load_angle,
                  'stuck': final.motor_mode is MotorMode.STUCK},
        'half_cycles': [
            {'t_start': c.t_start, 't_end': c.t_end, 'amplitude': c.amplitude,
             'decrement': c.decrement, 'half_period': c.half_period}
            for c in half_cycles_from_events(result.events, alpha, result.params.input_offset)],
    }


def write_csv(result: SimulationResult, path: Path) -> None:
    """Samples as CSV; refuses to overwrite an existing file, never leaves a partial one."""
    def write(target: Path) -> None:
        with target.open('x', newline='') as handle:
            writer = csv.writer(handle)
            writer.writerow(['t_s', 'input_angle_rad', 'motor_angle_rad',
                             'motor_velocity_rad_per_s', 'load_angle_rad'])
            for row in zip(result.t, result.input_angle, result.motor_angle,
                           result.motor_velocity, result.load_angle, strict=True):
                writer.writerow([repr(float(value)) for value in row])

    write_file(path, write)


def _print_table(doc: dict[str, Any]) -> None:
    p = doc['params']
    print(f"K = {p['velocity_constant']:g} 1/s, T_m = {p['motor_time_constant']:g} s, "
          f"C = {p['coulomb_friction']:g} rad/s, alpha = {p['backlash_half_width']:g} rad"
          + (f", theta_d = {p['input_offset']:g} rad" if p['input_offset'] else ''))
    print(f"{'t_start [s]':>12} {'t_end [s]':>12} {'phi':>10} {'decrement':>11} "
          f"{'T/2 [s]':>10}")
    for c in doc['half_cycles']:
        print(f"{c['t_start']:12.6f} {c['t_end']:12.6f} {c['amplitude']:10.5f} "
              f"{c['decrement']:11.6f} {c['half_period']:10.6f}")
    f = doc['final']
    state = 'stuck' if f['stuck'] else 'moving'
    print(f"final: t = {f['t']:.6f} s, motor = {f['motor']:.9f} rad, "
          f"load = {f['load']:.9f} rad ({state})")


def command(
        params: PlantParams, *, step: float, duration: float, rate: float,
        output: Path | None = None, as_json: bool = False, engine: str = 'python',
        max_events: int = MAX_EVENTS, encoder: Encoder | None = None) -> int:
    if output is not None and output.is_dir():
        raise CliError(f'--output {output} is a directory; give a file name, e.g. '
                       f'{output / "samples.csv"}')
    refuse_existing(output)
    try:
        result = step_response(params, step, duration, rate, engine=engine,
                               max_events=max_events,
                               encoder=None if encoder is None or encoder.exact else encoder)
    except (RuntimeError, MemoryError) as error:  # no working numba for --engine compiled;
        # an event cascade; over the event budget; a grid too large for memory
        raise CliError(str(error)) from None
    if output is not None:
        write_csv(result, output)
    doc = summary(result)
    if as_json:
        print_json(doc)
    else:
        _print_table(doc)
    return 0
