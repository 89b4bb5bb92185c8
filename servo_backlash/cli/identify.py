"""``servo-backlash identify FILE.mcap``: K, T_m, C and α of the recorded servo.

Reads the recording (``recording.load.load_recording``), fits the exact model to its angles
(``core.identify.identification.identify``) and prints a table, or with ``--json`` exactly one JSON
document (an error too: ``{"error": ...}``). ``--params-out`` writes a ROS 2 params file for
``servo-backlash plant --ros-args --params-file FILE``; ``--plot`` the measured and fitted angles
with the residuals. Exit status: 0 done, 2 a bad argument, file or record.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
from typing import Any, TYPE_CHECKING

from servo_backlash.cli import identify_validate as validation
from servo_backlash.cli.common import (
    add_noise_level_flag,
    add_topic_flags,
    add_window_flags,
    positive_int,
    print_json,
    refuse_existing,
    warn_truncated,
    write_file,
)
from servo_backlash.cli.identify_fit import (
    document,
    identify_file,
    parse_fixed,
    source_warnings,
    SYMBOLS,
)
from servo_backlash.cli.main import CliError
from servo_backlash.cli.units import add_unit_flag, params_comment, printed, relabel

if TYPE_CHECKING:
    from servo_backlash.core.identify.identification import IdentificationResult

__all__ = ['register', 'command', 'params_yaml', 'parse_fixed', 'print_table']

def register(subparsers: Any) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        'identify', help='fit K, T_m, C and alpha to an MCAP recording',
        description='Fit the exact model (eqs. 1-4) to a recording: K, T_m, C, alpha, with a '
        'time shift of the input and where the motor rests in the gap; no starting guess '
        'needed.')
    parser.add_argument('file', type=Path, nargs='+',
                        help='the .mcap file; several: each fitted on its own (JSON Lines '
                        'with --json)')
    add_topic_flags(parser)
    parser.add_argument('--observe', choices=('both', 'motor', 'load'),
                        help='the angles to fit (default: those recorded)')
    add_window_flags(parser, '; the servo must be at rest there')
    parser.add_argument('--fix', action='append', default=[], metavar='NAME=VALUE',
                        help=f'hold a parameter fixed ({", ".join(SYMBOLS)}); repeatable')
    add_noise_level_flag(parser, 'encoder noise (default: from the residuals)')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--params-out', type=Path, metavar='FILE.yaml',
                        help='write a params file for servo-backlash plant --ros-args '
                        '--params-file FILE')
    parser.add_argument('--plot', type=Path, metavar='FILE.png',
                        help='write measured vs fitted angles and the residuals')
    parser.add_argument('--quiet', action='store_true',
                        help='print neither the table nor the progress lines')
    validation.add_validate_flag(parser)
    add_unit_flag(parser)
    parser.add_argument('--jobs', type=positive_int, default=1, metavar='N',
                        help='with several files: fit N at a time in worker processes '
                        '(default 1)')
    parser.set_defaults(handler=command)
    return parser


def params_values(result: IdentificationResult) -> list[tuple[str, float]]:
    """The plant's parameters of the identified model and the fitted starting state."""
    p, state = result.params, result.initial
    return [('velocity_constant', p.velocity_constant),
            ('motor_time_constant', p.motor_time_constant),
            ('coulomb_friction', p.coulomb_friction),
            ('backlash_half_width', p.backlash_half_width),
            ('input_offset', p.input_offset),
            ('initial_motor_angle', state.motor_angle),
            ('initial_load_angle', state.load_angle),
            ('initial_input_angle', state.input_angle)]


def params_yaml(result: IdentificationResult) -> str:
    """A ROS 2 params file for the plant node ``servo_plant`` with the identified model and
    the fitted starting state."""
    lines = ['# servo-backlash identify: the identified servo, for',
             '#   servo-backlash plant --ros-args --params-file THIS_FILE',
             '/**/servo_plant:', '  ros__parameters:']
    lines += [f'    {name}: {float(value)!r}' for name, value in params_values(result)]
    return '\n'.join(lines) + '\n'


def _check_outputs(args: argparse.Namespace) -> None:
    joint = getattr(args, 'joint', None)
    refuse_existing(None if joint is not None else args.params_out, args.plot)
    if joint is not None and args.params_out is not None:
        from servo_backlash.cli.params_file import check_target

        check_target(args.params_out, joint)  # a joint's block is merged into a params file
    if args.params_out is not None and args.plot is not None and (
            args.params_out.resolve() == args.plot.resolve()):
        raise CliError(f'--params-out and --plot name the same file {args.plot}')
    if args.plot is not None:
        from servo_backlash.plotting.run_analysis import plot_formats

        formats = plot_formats()
        if args.plot.suffix.lower().lstrip('.') not in formats:
            raise CliError(f'--plot {args.plot}: the file name must end in one of '
                           f'{", ".join("." + f for f in sorted(formats))}')


def command(args: argparse.Namespace) -> int:
    if isinstance(args.file, list):
        if len(args.file) > 1:
            from servo_backlash.cli import identify_many

            return identify_many.command(args)
        args.file = args.file[0]
    try:
        parse_fixed(args.fix)
        _check_outputs(args)
        validation.check_outputs(args)
        others = validation.load_records(args)
        recording, result = identify_file(args)
        validated = validation.validate_all(args, result, others)
    except CliError as error:
        error = CliError(relabel(str(error), args.unit))
        if args.json:
            print_json({'error': str(error), 'parameters': None})
        raise error from None
    warnings = [relabel(line, args.unit)
                for line in list(result.warnings) + source_warnings(recording)]
    if args.json:
        print_json(document(args, recording, result, validated, warnings))
    elif not args.quiet:
        printed(args.unit, lambda: print_table(result))
        printed(args.unit, lambda: validation.print_scores(validated))
    for line in warnings:
        print(f'servo-backlash: warning: {line}', file=sys.stderr)
    if args.params_out is not None and getattr(args, 'joint', None) is not None:
        from servo_backlash.cli.params_file import write_joint

        write_joint(args.params_out, args.joint, params_values(result),
                    lambda text: params_comment(text, args.unit))
    elif args.params_out is not None:
        text = params_comment(params_yaml(result), args.unit)
        write_file(args.params_out, lambda target: target.write_text(text))
    if args.plot is not None:
        from servo_backlash.plotting.identify import plot_identification

        def plot(target: Path) -> None:
            try:
                plot_identification(target, result, recording.time, recording.motor_angle,
                                    recording.load_angle, f'{args.file.name}: identified',
                                    unit=args.unit)
            except (RuntimeError, ValueError) as error:
                raise CliError(f'cannot plot {args.plot}: {error}') from None

        write_file(args.plot, plot)
    validation.write_plots(args, validated, args.unit)
    if recording.truncated:
        return warn_truncated(args.file, recording.problems, 'identified from')
    return 0


def print_table(result: IdentificationResult) -> None:
    """The estimates for people: value, 95 % spread, unit; a parameter fitted to its bound
    (C or α at 0) says so after its unit, its spread being one-sided."""
    print(f"{'parameter':<22} {'symbol':<6} {'value':>14} {'spread (95 %)':>14}  unit")
    for item in result.estimates + (result.time_shift,):
        symbol, unit = SYMBOLS[item.name]
        spread = 'fixed' if item.fixed else (
            'unbounded' if item.spread is None else f'{item.spread:.3g}')
        note = '  (at bound 0: the value lies in [0, spread])' if item.at_bound else ''
        print(f'{item.name:<22} {symbol:<6} {item.value:14.8g} {spread:>14}  {unit}{note}')
    rms = ', '.join(f'{name} {value:.3g} rad' for name, value in (
        ('motor', result.residual_rms_motor), ('load', result.residual_rms_load))
        if value is not None)
    print(f'observed: {result.observed}; residual rms: {rms}; noise σ '
          f'{result.noise_level:.3g} rad (from the record), count {result.quantum:.3g} rad')
    if result.fits:
        print('fit (100·(1 - |y - ŷ|/|y - mean y|)): ' + ', '.join(
            f'{fit.angle} {fit.fit_percent:.4g} %, residual {fit.ratio:.3g}x the noise floor '
            f'{fit.noise_floor:.3g} rad' for fit in result.fits))
    print(f'{result.evaluations} simulations in {result.seconds:.2f} s; spread: 95 % of a '
          'linearised Monte Carlo over the encoder (noise, count zero)')
