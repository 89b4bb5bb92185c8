"""What ``identify`` does with one recording, for one file and for several
(``identify_many``): load it, fit it, and the JSON object of the result.

The CLI's flags name the parameters by their ``ParamSpec`` (``SYMBOLS``).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any, TYPE_CHECKING

from servo_backlash.cli import identify_validate
from servo_backlash.cli.common import finite_float, recording_options
from servo_backlash.cli.main import CliError
from servo_backlash.cli.units import relabel
from servo_backlash.nodes.parameters import PLANT_PHYSICS

if TYPE_CHECKING:
    from servo_backlash.core.identify.identification import IdentificationResult, IdentifyOptions
    from servo_backlash.recording.load import Recording

# Symbol and unit of each fitted parameter: the plant's from its ParamSpec; the time shift
# of the input schedule is the fit's own, no plant parameter.
SYMBOLS = {spec.name: (spec.symbol, spec.unit) for spec in PLANT_PHYSICS} | {
    'time_shift': ('delta', 's')}


def parse_fixed(items: list[str]) -> dict[str, float]:
    """``NAME=VALUE`` strings as a mapping (CliError on a malformed one)."""
    fixed: dict[str, float] = {}
    for item in items:
        name, sep, text = item.partition('=')
        if not sep or name.strip() not in SYMBOLS:
            raise CliError(f'--fix {item}: expected NAME=VALUE with NAME one of '
                           f'{", ".join(SYMBOLS)}')
        try:
            fixed[name.strip()] = finite_float(text)
        except (argparse.ArgumentTypeError, ValueError):
            raise CliError(f'--fix {item}: {text!r} is not a finite number') from None
    return fixed


def _options(args: argparse.Namespace, recording: Recording) -> IdentifyOptions:
    from servo_backlash.core.identify.identification import IdentifyOptions

    return IdentifyOptions(
        observe=args.observe or 'auto', fixed=parse_fixed(args.fix),
        fit_time_shift=recording.input_source != 'events',
        noise_level=args.noise_level)


def _load(args: argparse.Namespace) -> Recording:
    from servo_backlash.recording.errors import RecordingError
    from servo_backlash.recording.load import load_recording

    options = recording_options(args)
    try:
        return load_recording(args.file, options)
    except (RecordingError, ValueError, OSError) as error:
        text = str(error)
        raise CliError(text if text.startswith(str(args.file)) else f'{args.file}: {text}'
                       ) from None


def identify_file(args: argparse.Namespace) -> tuple[Recording, IdentificationResult]:
    from servo_backlash.core.identify.identification import IdentificationError, identify

    recording = _load(args)
    _check_one_model(args, recording)
    options = _options(args, recording)
    show = None if args.quiet or args.json else (
        lambda line: print(relabel(line, args.unit), file=sys.stderr, flush=True))
    try:
        result = identify(recording.time, recording.motor_angle, recording.load_angle,
                          recording.input_time, recording.input_value,
                          recording.initial_input, options, progress=show)
    except IdentificationError as error:
        raise CliError(f'{args.file}: {error}') from None
    return recording, result


def source_warnings(recording: Recording) -> list[str]:
    """What the spread leaves out because of where the input schedule came from."""
    if recording.input_source != 'topic':
        return []
    return ['the input schedule comes from the input topic (the file has no input_change '
            'events): each input change is taken at the time the recorder logged it, not '
            'when the plant applied it, and the spread excludes that delivery latency (the '
            'fitted time shift takes out a constant delay, not its variation from one change '
            "to the next); record the plant's events topic for an exact schedule"]


def _check_one_model(args: argparse.Namespace, recording: Recording) -> None:
    """CliError if the plant was reset, or its model changed, between the window's first and
    last sample: the fit has one model and one start, so it could explain neither."""
    from servo_backlash.core.model.plant import EventKind

    if recording.time.size == 0:
        return
    first, last = float(recording.time[0]), float(recording.time[-1])
    previous = None
    for (offset, event), model in zip(recording.events, recording.event_models, strict=True):
        at = offset + event.time
        params = recording.parameter_sets[model].params if model >= 0 else None
        changed = event.kind is EventKind.PARAMETER_CHANGE and (
            params is None or previous is None or params != previous)
        previous = params
        if not first < at < last or not (event.kind is EventKind.RESET or changed):
            continue
        what = ('the plant was reset' if event.kind is EventKind.RESET
                else "the plant's model changed (a parameter_change)")
        raise CliError(f'{args.file}: {what} at t = {at:.6g} s, inside the window: the fit '
                       'has one model and one start; identify the part before or after it '
                       f'(--end {at:.6g} or --start {at:.6g})')


def document(args: argparse.Namespace, recording: Recording, result: IdentificationResult,
             validated: list[Any], warnings: list[str]) -> dict[str, Any]:
    """The JSON object of one identified recording (``warnings`` in the unit of --unit)."""
    return {'joint': getattr(args, 'joint', None), **result.as_dict(), 'warnings': warnings,
            'unit': args.unit,
            **({'validation': identify_validate.as_json(validated)} if validated else {})}
