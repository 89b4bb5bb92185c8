"""``servo-backlash analyze FILE.mcap``: half cycles of a recording, measured vs eq. (28).

Exit status: 0 done; 1 no half cycle in the window; 2 a bad argument or file, or a damaged
file (what was readable is analysed and printed, with a warning).
"""

from __future__ import annotations

import argparse
import csv
from dataclasses import dataclass
import math
from pathlib import Path
import sys
from typing import Any

import numpy as np

from servo_backlash.cli.common import (
    backlash_float,
    finite_float,
    friction_float,
    gain_float,
    print_json,
    refuse_existing,
    time_constant_float,
    write_file,
)
from servo_backlash.cli.main import CliError
from servo_backlash.core.params import PlantParams

__all__ = ['register', 'command', 'analyze_file', 'plot_report', 'print_table', 'ReplayReport']

_STATUS = 'diagnostic_msgs/msg/DiagnosticStatus'
_MODEL_FLAGS = (('velocity_constant', 'gain'), ('motor_time_constant', 'time_constant'),
                ('coulomb_friction', 'friction'), ('backlash_half_width', 'backlash'))


def register(subparsers: Any) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        'analyze', help='half cycles of an MCAP recording',
        description='Half cycles of a recording (ours, ros2 bag record -s mcap, or any MCAP '
        'with ROS 2 messages): measured Δ and T/2 beside eq. (28); a summary of the ending.')
    parser.add_argument('file', type=Path, help='the .mcap file')
    topics = parser.add_argument_group('topics')
    topics.add_argument('--joint-topic', help='sensor_msgs/JointState topic (default '
                        'joint_states, found under a namespace when unambiguous)')
    topics.add_argument('--joint-names', nargs=2, default=('motor', 'load'),
                        metavar=('MOTOR', 'LOAD'), help='JointState names (default motor load)')
    topics.add_argument('--motor-topic', help='std_msgs/Float64 motor angle topic '
                        '(with --load-topic, instead of a JointState)')
    topics.add_argument('--load-topic', help='std_msgs/Float64 load angle topic')
    topics.add_argument('--input-topic', help='std_msgs/Float64 input topic (default '
                        'input_angle)')
    topics.add_argument('--events-topic', default='events',
                        help='the plant\'s exact events (default events)')
    topics.add_argument('--source', choices=('auto', 'events', 'samples'), default='auto',
                        help='half cycles from exact events or from samples (default auto: '
                        'events when the file has them)')
    model = parser.add_argument_group(
        'model (default: from the file\'s servo_backlash metadata)')
    model.add_argument('--gain', type=gain_float, help='velocity constant K [1/s]')
    model.add_argument('--time-constant', type=time_constant_float,
                       help='motor time constant T_m [s]')
    model.add_argument('--friction', type=friction_float, help='Coulomb friction C [rad/s]')
    model.add_argument('--backlash', type=backlash_float,
                       help='backlash half-width alpha [rad]')
    parser.add_argument('--start', type=finite_float, help='window start [s of log time]')
    parser.add_argument('--end', type=finite_float, help='window end [s of log time]')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--csv', type=Path, metavar='FILE', help='write the half cycles as CSV')
    parser.add_argument('--plot', type=Path, metavar='FILE.png', help='write the replay plot')
    parser.add_argument('--quiet', action='store_true',
                        help='print neither the table nor the progress bar (errors and '
                        'warnings still go to stderr)')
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


def _stored_model(path: Path, series: Any) -> dict[str, str]:
    """The model the file holds: its servo_backlash metadata, else (e.g. a ``ros2 bag
    record`` of our topics) the first recorded plant_description."""
    stored = dict(series.metadata.get('servo_backlash', {}))
    if stored:
        return stored
    from servo_backlash.recording.events import read_events
    from servo_backlash.recording.reader import resolve_topic

    try:
        topic = resolve_topic('plant_description', dict(series.topics))
    except Exception:  # noqa: BLE001 - ambiguous: leave the model to the flags
        return {}
    if topic is None:
        return {}
    descriptions = read_events(path, None, topic).descriptions
    if not descriptions:
        return {}
    return {k: repr(v) for k, v in descriptions[0][1].params.as_dict().items()}


def _model(args: argparse.Namespace, stored: dict[str, str]) -> PlantParams:
    values: dict[str, float] = {}
    for name, flag in _MODEL_FLAGS:
        given = getattr(args, flag)
        if given is not None:
            values[name] = given
        elif name in stored:
            try:
                values[name] = float(stored[name])
            except ValueError:
                raise CliError(
                    f'{args.file}: servo_backlash metadata {name} = {stored[name]!r} is not a '
                    f'number; pass --{flag.replace("_", "-")}') from None
    missing = [f'--{flag.replace("_", "-")}' for name, flag in _MODEL_FLAGS
               if name not in values]
    if missing:
        raise CliError(
            f'{args.file} has no servo_backlash metadata nor plant_description with the '
            'model; pass '
            f'{", ".join(missing)}')
    try:
        return PlantParams(**values)
    except ValueError as error:
        raise CliError(str(error)) from None


@dataclass(frozen=True)
class ReplayReport:
    """What ``analyze`` found in one file: the JSON document and the objects behind it."""

    doc: dict[str, Any]
    analysis: Any  # core.replay.ReplayAnalysis
    series: Any  # recording.reader.ReplaySeries
    time: Any  # sample times on the log-time axis [s]
    params: PlantParams
    input_time: Any  # θi changes [s], same axis (exact, from events, when the file has them)
    input_value: Any


def analyze_file(args: argparse.Namespace) -> ReplayReport:
    """Read and analyse ``args.file`` with the options of the ``analyze`` parser."""
    from servo_backlash.recording.errors import RecordingError
    from servo_backlash.recording.reader import read_series

    path: Path = args.file
    if path.is_dir():
        inside = ', '.join(sorted(p.name for p in path.glob('*.mcap'))) or 'none'
        raise CliError(f'{path} is a directory; give an .mcap file (.mcap files in it: '
                       f'{inside})')
    if not path.is_file():
        raise CliError(f'{path}: no such file')
    if path.stat().st_size == 0:
        raise CliError(f'{path} is empty (0 bytes): not an MCAP recording')
    if args.start is not None and args.end is not None and not args.start < args.end:
        raise CliError(f'--start ({args.start:g} s) must be before --end ({args.end:g} s)')
    show = _progress_bar(sys.stderr.isatty() and not args.quiet and not args.json)
    try:
        # The whole file, windowed here: the input in force at --start is needed.
        series = read_series(
            path, joint_topic=args.joint_topic, joint_names=tuple(args.joint_names),
            motor_topic=args.motor_topic, load_topic=args.load_topic,
            input_topic=args.input_topic, progress=show)
    except (RecordingError, ValueError) as error:
        text = str(error)
        raise CliError(text if text.startswith(str(path)) else f'{path}: {text}') from None
    params = _model(args, _stored_model(path, series))
    series, initial_input = _window(series, args.start, args.end)
    analysis, time, inputs = _analyse(args, path, series, params, initial_input)
    doc = {'half_cycles': [_row(c) for c in analysis.half_cycles],
           'summary': {**analysis.summary_dict(), 'file': str(path),
                       'truncated': series.truncated}}
    return ReplayReport(doc, analysis, series, time, params, *inputs)


def plot_report(report: ReplayReport, path: Path) -> None:
    from servo_backlash.plotting.replay import plot_replay

    series, params = report.series, report.params
    plot_replay(path, params, report.time, series.motor_angle, series.load_angle,
                report.input_time, report.input_value, report.analysis.half_cycles,
                f'{Path(series.path).name}: K = {params.velocity_constant:g}, '
                f'C/α = {params.friction_ratio:g}, α = {params.backlash_half_width:g}')


def command(args: argparse.Namespace) -> int:
    refuse_existing(args.csv, args.plot)
    if args.plot is not None:
        from servo_backlash.plotting.replay import plot_formats

        formats = plot_formats()
        if args.plot.suffix.lower().lstrip('.') not in formats:
            raise CliError(f'--plot {args.plot}: the file name must end in one of '
                           f'{", ".join("." + f for f in sorted(formats))}')
        if args.csv is not None and args.csv.resolve() == args.plot.resolve():
            raise CliError(f'--csv and --plot name the same file {args.plot}')
    report = analyze_file(args)
    series, path = report.series, args.file
    if not report.analysis.half_cycles:
        window = '' if args.start is None and args.end is None else (
            f' between {args.start} s and {args.end} s')
        damage = f'; the file is truncated: {"; ".join(series.problems)}' if (
            series.truncated) else ''
        print(f'servo-backlash: error: {path}: no half cycle{window} '
              f'({series.motor_angle.size} samples read{damage})', file=sys.stderr)
        return 2 if series.truncated else 1
    if args.json:
        print_json(report.doc)
    elif not args.quiet:
        print_table(report.doc)
    if args.csv is not None:
        _write_csv(args.csv, report.doc['half_cycles'])
    if args.plot is not None:
        def plot(target: Path) -> None:
            try:
                plot_report(report, target)
            except (RuntimeError, ValueError) as error:  # a writer matplotlib lacks here
                raise CliError(f'cannot plot {args.plot}: {error}') from None

        write_file(args.plot, plot)
    if series.truncated:
        problems = '; '.join(series.problems) or 'damaged'
        print(f'servo-backlash: warning: {path} is truncated ({problems}); analysed what '
              'was readable', file=sys.stderr)
        return 2
    return 0


def _sample_times(series: Any) -> Any:
    """Header stamps on the log-time axis when they rise strictly, else log times."""
    stamps = series.sample_time
    if stamps.size > 1 and np.all(np.isfinite(stamps)) and np.all(np.diff(stamps) > 0):
        return stamps + (series.stamp_origin_ns - series.time_origin_ns) * 1e-9
    return series.log_time


def _window(series: Any, start: float | None, end: float | None) -> tuple[Any, float]:
    """The samples and inputs logged in [start, end) [s], and θi in force at ``start`` (the
    last finite input logged before it; 0 if none)."""
    from dataclasses import replace

    if start is None and end is None:
        return series, 0.0
    low = -math.inf if start is None else start
    high = math.inf if end is None else end
    keep = (series.log_time >= low) & (series.log_time < high)
    used = (series.input_time >= low) & (series.input_time < high)
    before = series.input_value[(series.input_time < low) & np.isfinite(series.input_value)]
    initial = float(before[-1]) if before.size else 0.0

    def cut(values: Any) -> Any:
        return None if values is None else values[keep]

    windowed = replace(
        series, log_time=series.log_time[keep], sample_time=series.sample_time[keep],
        motor_angle=series.motor_angle[keep], load_angle=series.load_angle[keep],
        motor_velocity=cut(series.motor_velocity), load_velocity=cut(series.load_velocity),
        input_time=series.input_time[used], input_value=series.input_value[used])
    return windowed, initial


def _rest_onset(time: Any, motor: Any) -> float:
    """The time of the first sample of the run of equal motor angles that ends the series."""
    moved = np.flatnonzero(motor != motor[-1])
    return float(time[moved[-1] + 1] if moved.size else time[0])


def _analyse(args: argparse.Namespace, path: Path, series: Any, params: PlantParams,
             initial_input: float = 0.0) -> Any:
    from servo_backlash.core.plant import EventKind
    from servo_backlash.core.replay import analyze_events, analyze_samples, summarize
    from servo_backlash.recording.events import read_events
    from servo_backlash.recording.reader import resolve_topic

    time = _sample_times(series)
    present = dict(series.topics)
    events_topic = None
    if args.source != 'samples':
        try:
            events_topic = resolve_topic(args.events_topic, present)
        except Exception as error:  # an ambiguous name
            raise CliError(f'{path}: {error}') from None
        if events_topic is None and args.source == 'events':
            raise CliError(f'{path}: no {args.events_topic} topic; topics: '
                           f'{", ".join(sorted(present))}')
        if events_topic is not None and present[events_topic] != _STATUS:
            if args.source == 'events':
                raise CliError(f'{path}: topic {events_topic} has type '
                               f'{present[events_topic]}, expected {_STATUS}')
            events_topic = None
    found: list[Any] = []
    source = 'samples'
    inputs = (series.input_time, series.input_value)
    if events_topic is not None:
        description = resolve_topic('plant_description', present)
        recorded = read_events(path, events_topic, description)
        origin = recorded.descriptions[0][1].time_origin_ns if recorded.descriptions else None
        if recorded.events and origin is not None:
            offset = (origin - series.time_origin_ns) * 1e-9
            lo = -math.inf if args.start is None else args.start
            hi = math.inf if args.end is None else args.end
            timed = [(offset, e) for _, e in recorded.events if lo <= e.time + offset < hi]
            found = analyze_events(params, timed)
            source = 'events'
            changes = [(e.time + offset, e.state.input_angle) for _, e in recorded.events
                       if e.kind is EventKind.INPUT_CHANGE and lo <= e.time + offset < hi]
            if changes:
                inputs = (np.array([t for t, _ in changes]), np.array([v for _, v in changes]))
    if args.source == 'events' and source != 'events':
        raise CliError(f'{path}: no usable events on {events_topic} (they need the '
                       'plant_description for their time origin); try --source samples')
    if source == 'samples':
        found = analyze_samples(
            params, time, series.motor_angle, series.load_angle, series.motor_velocity,
            series.input_time, series.input_value, initial_input)
    finite_inputs = series.input_value[np.isfinite(series.input_value)]
    final_input = float(finite_inputs[-1]) if finite_inputs.size else initial_input
    if series.motor_angle.size:
        motor = series.motor_angle
        at_rest = bool(motor.size >= 2 and motor[-1] == motor[-2] and (
            series.motor_velocity is None or series.motor_velocity[-1] == 0.0))
        stopped = _rest_onset(time, motor) if at_rest else float(time[-1])
        analysis = summarize(params, source, found, stopped, float(motor[-1]),
                             float(series.load_angle[-1]), final_input, at_rest)
    else:
        analysis = summarize(params, source, found, math.nan, math.nan, math.nan,
                             final_input, False)
    return analysis, time, inputs


def _row(cycle: Any) -> dict[str, Any]:
    doc = cycle.as_dict()
    return {key: doc[key] for key in (
        't_start', 't_end', 'amplitude', 'decrement', 'half_period', 'predicted_decrement',
        'predicted_half_period', 'input_angle', 'outcome')}


def print_table(doc: dict[str, Any]) -> None:
    print(f"{'t_start [s]':>12} {'phi-1':>9} {'Δ meas':>10} {'Δ eq.28':>10} "
          f"{'T/2 meas':>10} {'T/2 pred':>10}")
    for c in doc['half_cycles']:
        print(f"{c['t_start']:12.4f} {c['amplitude'] - 1:9.4f} {c['decrement']:10.6f} "
              f"{c['predicted_decrement']:10.6f} {c['half_period']:10.5f} "
              f"{c['predicted_half_period']:10.5f}")
    s = doc['summary']
    print(f"{s['half_cycle_count']} half cycles (from {s['source']})")
    lc = s['limit_cycle']
    if lc:
        print(f"sustained oscillation: amplitude {lc['amplitude']:.5f} rad, T/2 "
              f"{lc['half_period']:.5f} s; exact limit cycle {lc['exact_amplitude']:.5f} rad, "
              f"{lc['exact_half_period']:.5f} s; describing function "
              f"{lc['df_amplitude']:.5f} rad, {lc['df_half_period']:.5f} s")
    else:
        print('no sustained oscillation')
    rest = s['rest']
    if rest:
        inside = 'inside' if rest['within_dead_band'] else 'outside'
        print(f"at rest from t = {rest['time']:.4f} s: motor {rest['motor_angle']:.6f} rad, "
              f"load {rest['load_angle']:.6f} rad; steady-state error "
              f"{rest['steady_state_error']:.6f} rad, {inside} the dead band "
              f"C/K = {rest['dead_band']:.6f} rad")


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    def write(target: Path) -> None:
        with target.open('x', newline='') as handle:
            writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)

    write_file(path, write)
