"""``servo-backlash analyze FILE.mcap``: half cycles of a recording, measured vs eq. (28).

Parses the options into ``recording.analyze.AnalyzeOptions``, calls ``analyze_recording`` and
prints its report (``--json``: one JSON document in every outcome, an error too; exit status:
docs/cli.md#analyze). ``--unit m`` (a linear axis) relabels what people read; the numbers stay.
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path
import sys
from typing import Any, TYPE_CHECKING

from servo_backlash.cli.common import (
    add_model_flag,
    add_noise_level_flag,
    add_topic_flags,
    add_window_flags,
    MODEL_FLAGS,
    print_json,
    recording_options,
    refuse_existing,
    warn_truncated,
    write_file,
)
from servo_backlash.cli.main import CliError
from servo_backlash.cli.units import add_unit_flag, printed, relabel

if TYPE_CHECKING:
    from servo_backlash.recording.analyze import AnalyzeOptions, RecordingAnalysis

__all__ = ['register', 'command', 'options_from_args', 'analyze_or_fail', 'plot_analysis',
           'print_table']


def register(subparsers: Any) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        'analyze', help='half cycles of an MCAP recording',
        description='Half cycles of a recording (ours, ros2 bag record -s mcap, or any MCAP '
        'with ROS 2 messages): measured Δ and T/2 beside eq. (28); a summary of the ending.')
    parser.add_argument('file', type=Path, help='the .mcap file')
    topics = add_topic_flags(parser)
    topics.add_argument('--source', choices=('auto', 'events', 'samples'), default='auto',
                        help='half cycles from exact events or from samples (default auto: '
                        'events when the file has them)')
    model = parser.add_argument_group(
        'model (default: from the file\'s servo_backlash metadata)')
    for name in ('velocity_constant', 'motor_time_constant', 'coulomb_friction',
                 'backlash_half_width'):
        add_model_flag(model, name)
    add_model_flag(model, 'input_offset', ': the equilibrium is θi + θ_d (default: from the '
                   'file, else 0)', metavar='RAD')
    add_noise_level_flag(parser, 'angle noise for the sample detector (default: estimated '
                         'from the data)')
    add_window_flags(parser)
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--csv', type=Path, metavar='FILE', help='write the half cycles as CSV')
    parser.add_argument('--plot', type=Path, metavar='FILE.png', help='write the analysis plot')
    parser.add_argument('--quiet', action='store_true',
                        help='print neither the table nor the progress bar (errors and '
                        'warnings still go to stderr)')
    add_unit_flag(parser)
    parser.set_defaults(handler=command)
    return parser


def _progress_bar(enabled: bool) -> Any:
    if not enabled:
        return None
    last = [-1]

    def show(done: int, total: int) -> None:
        percent = int(100 * done / total) if total else 100
        if percent != last[0]:
            last[0] = percent
            filled = percent // 4
            sys.stderr.write(f'\rreading [{"#" * filled}{"." * (25 - filled)}] {percent:3d}%')
            if percent >= 100:
                sys.stderr.write('\n')
            sys.stderr.flush()
    return show


def options_from_args(args: argparse.Namespace) -> AnalyzeOptions:
    """The library options of the ``analyze`` parser's arguments."""
    from servo_backlash.recording.analyze import AnalyzeOptions

    recording = recording_options(args)
    return AnalyzeOptions(
        recording=recording, source=args.source, velocity_constant=args.gain,
        motor_time_constant=args.time_constant, coulomb_friction=args.friction,
        backlash_half_width=args.backlash, noise_level=getattr(args, 'noise_level', None),
        input_offset=getattr(args, 'input_offset', None))


def analyze_or_fail(path: Path, options: AnalyzeOptions, progress: Any = None
                    ) -> RecordingAnalysis:
    """``analyze_recording`` with its errors as one-line CliErrors naming the CLI flags."""
    from servo_backlash.recording.analyze import (
        analyze_recording,
        BadStoredModel,
        MissingModel,
    )
    from servo_backlash.recording.errors import RecordingError

    try:
        return analyze_recording(path, options, progress)
    except MissingModel as error:
        text = str(error).rsplit('; give ', 1)[0]
        raise CliError(f'{text}; pass {", ".join(MODEL_FLAGS[n][0] for n in error.missing)}'
                       ) from None
    except BadStoredModel as error:
        raise CliError(f'{error}; pass {MODEL_FLAGS[error.quantity][0]}') from None
    except (RecordingError, ValueError) as error:
        text = str(error)
        raise CliError(text if text.startswith(str(path)) else f'{path}: {text}') from None


def plot_analysis(analysis: RecordingAnalysis, path: Path, unit: str = 'rad') -> None:
    """The analysis plot of ``analysis`` into ``path`` (the format from its suffix); θi is
    drawn only where the recording shows it; ``unit``: 'rad' or 'm' (a linear axis)."""
    from servo_backlash.plotting.run_analysis import plot_run_analysis

    rec, params = analysis.recording, analysis.params
    plot_run_analysis(path, params, rec.time, rec.motor_angle, rec.load_angle, rec.input_time,
                rec.input_value, analysis.half_cycles,
                f'{Path(rec.path).name}: K = {params.velocity_constant:g}, '
                f'C/α = {params.friction_ratio:g}, α = {params.backlash_half_width:g}',
                initial_input=rec.initial_input if rec.input_known else None, unit=unit)


def _check_outputs(args: argparse.Namespace) -> None:
    refuse_existing(args.csv, args.plot)
    if args.plot is not None:
        from servo_backlash.plotting.run_analysis import plot_formats

        formats = plot_formats()
        if args.plot.suffix.lower().lstrip('.') not in formats:
            raise CliError(f'--plot {args.plot}: the file name must end in one of '
                           f'{", ".join("." + f for f in sorted(formats))}')
        if args.csv is not None and args.csv.resolve() == args.plot.resolve():
            raise CliError(f'--csv and --plot name the same file {args.plot}')


def command(args: argparse.Namespace) -> int:
    try:
        _check_outputs(args)
        options = options_from_args(args)
        show = _progress_bar(sys.stderr.isatty() and not args.quiet and not args.json)
        analysis = analyze_or_fail(args.file, options, show)
    except CliError as error:
        error = CliError(relabel(str(error), args.unit))
        if args.json:
            print_json({'error': str(error), 'half_cycles': [], 'summary': None})
        raise error from None
    rec, path = analysis.recording, args.file
    for warning in analysis.warnings:
        print(f'servo-backlash: warning: {path}: {relabel(warning, args.unit)}',
              file=sys.stderr)
    doc = analysis.document()
    if args.json:
        print_json(_json_document(doc, args.unit))
    elif not args.quiet and (analysis.half_cycles or analysis.run.rests):
        printed(args.unit, lambda: print_table(doc, args.unit))
    if args.csv is not None:
        _write_csv(args.csv, analysis.rows())
    if args.plot is not None:
        def plot(target: Path) -> None:
            try:
                plot_analysis(analysis, target, args.unit)
            except (RuntimeError, ValueError) as error:  # a writer matplotlib lacks here
                raise CliError(f'cannot plot {args.plot}: {error}') from None

        write_file(args.plot, plot)
    if analysis.reason is not None:
        print(f'servo-backlash: error: {path}: {relabel(analysis.reason, args.unit)}',
              file=sys.stderr)
        return 2 if rec.truncated else 1
    if rec.truncated:
        return warn_truncated(path, rec.problems, 'analyzed')
    return 0


def _json_document(doc: dict[str, Any], unit: str) -> dict[str, Any]:
    """``doc`` with the unit of its positions stated and its sentences (warnings, reasons)
    in that unit; the numbers and keys as they are."""
    summary = dict(doc['summary'])
    summary['warnings'] = [relabel(line, unit) for line in summary['warnings']]
    if summary.get('reason'):
        summary['reason'] = relabel(summary['reason'], unit)
    left = summary.get('left_out')
    if isinstance(left, dict) and left.get('reason'):
        summary['left_out'] = {**left, 'reason': relabel(left['reason'], unit)}
    return {**doc, 'summary': summary, 'unit': unit}


def print_table(doc: dict[str, Any], unit: str = 'rad') -> None:
    """The half cycles (a row each, with the θi they ran under), then the summary: how many,
    a sustained oscillation or not, and one line per rest (one per step that came to rest).
    ``unit`` heads the θi column (the rest is relabelled by ``units.printed``)."""
    if doc['half_cycles']:
        angle = f'θi [{unit}]'
        print(f"{'t_start [s]':>12} {'phi-1':>9} {'Δ meas':>10} {'Δ eq.28':>10} "
              f"{'T/2 meas':>10} {'T/2 pred':>10} {angle:>12}")
    for c in doc['half_cycles']:
        print(f"{c['t_start']:12.4f} {c['amplitude'] - 1:9.4f} {c['decrement']:10.6f} "
              f"{c['predicted_decrement']:10.6f} {c['half_period']:10.5f} "
              f"{c['predicted_half_period']:10.5f} {c['input_angle']:12.6g}")
    s = doc['summary']
    print(f"{s['half_cycle_count']} half cycles (from {s['source']})")
    final = s['final_input']
    if s['half_cycle_count'] and (final is None or math.isnan(final)):
        print('θi not known (not in the recording): φ and Δ are taken about θi = 0 rad')
    left = s.get('left_out') or {}
    if left.get('reason'):
        count = left['input_moved']
        print(f"{'some' if count is None else count} half cycles left out: {left['reason']}")
    lc = s['limit_cycle']
    if lc:
        print(f"sustained oscillation: amplitude {lc['amplitude']:.5f} rad, T/2 "
              f"{lc['half_period']:.5f} s; exact limit cycle {lc['exact_amplitude']:.5f} rad, "
              f"{lc['exact_half_period']:.5f} s; describing function "
              f"{lc['df_amplitude']:.5f} rad, {lc['df_half_period']:.5f} s")
    else:
        print('no sustained oscillation')
    for rest in s['rests']:
        print(rest_line(rest))


def rest_line(rest: dict[str, Any]) -> str:
    """One rest of the summary (``RestSummary`` as a dict; θi None or NaN: not known) as a
    line: where, under which θi, and the dead-band check (none when θi is not known); with a
    drive offset θ_d [rad] the error is about θi + θ_d."""
    where = (f"at rest from t = {rest['time']:.4f} s: motor {rest['motor_angle']:.6f} rad, "
             f"load {rest['load_angle']:.6f} rad")
    angle = rest['input_angle']
    if angle is None or math.isnan(angle) or rest['within_dead_band'] is None:
        return f'{where}; θi not known (not in the recording): no dead-band check'
    input_offset = rest.get('input_offset') or 0.0
    inside = 'inside' if rest['within_dead_band'] else 'outside'
    about = f' (about θi + θ_d, θ_d = {input_offset:.6g} rad)' if input_offset else ''
    return (f"{where}; θi {rest['input_angle']:.6g} rad, steady-state error{about} "
            f"{rest['steady_state_error']:.6f} rad, {inside} the dead band "
            f"C/K = {rest['dead_band']:.6f} rad")


def _write_csv(path: Path, rows: list[dict[str, object]]) -> None:
    from servo_backlash.recording.analyze import ROW_KEYS

    def write(target: Path) -> None:
        with target.open('x', newline='') as handle:
            writer = csv.DictWriter(handle, fieldnames=list(ROW_KEYS))
            writer.writeheader()
            writer.writerows(rows)

    write_file(path, write)
