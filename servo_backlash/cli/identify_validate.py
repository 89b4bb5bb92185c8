"""``identify FILE --validate OTHER.mcap [...]``: the identified servo simulated on other
records of it (``core.identify.validation.validate``), their output-error rms and fit % per
angle; with ``--plot FIT.png`` one plot per record beside it (``FIT_validation_OTHER.png``).

Each record is read with the same topic flags as FILE but whole (``--start/--end`` select the
estimation window only); it is compared on the angles the fit observed that it has. The
identified time shift is applied to its input schedule unless that comes from the plant's exact
events (then it is 0, as in the fit of such a record).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any, TYPE_CHECKING

from servo_backlash.cli.common import recording_options, refuse_existing, write_file
from servo_backlash.cli.main import CliError

if TYPE_CHECKING:
    from servo_backlash.core.identify.identification import IdentificationResult
    from servo_backlash.core.identify.validation import ValidationResult
    from servo_backlash.recording.load import Recording

__all__ = ['add_validate_flag', 'plot_paths', 'check_outputs', 'load_records', 'validate_all',
           'as_json', 'print_scores', 'write_plots', 'Validated']

Validated = tuple[Path, 'Recording', 'ValidationResult']


def add_validate_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--validate', nargs='+', action='extend', default=[], type=Path,
                        metavar='OTHER.mcap',
                        help='simulate the identified servo on the input of each of these '
                        'records and report its output error (rms, fit %%); give it after '
                        'the recordings')


def plot_paths(args: argparse.Namespace) -> list[Path]:
    """The validation plot of each ``--validate`` record (none without ``--plot``)."""
    if args.plot is None or not args.validate:
        return []
    stems = [path.stem for path in args.validate]
    plot: Path = args.plot
    return [plot.with_name(f'{plot.stem}_validation_{stem}{plot.suffix}'
                           if stems.count(stem) == 1 else
                           f'{plot.stem}_validation_{index}_{stem}{plot.suffix}')
            for index, stem in enumerate(stems, start=1)]


def check_outputs(args: argparse.Namespace) -> None:
    """CliError for a validation plot that exists (checked before any work)."""
    refuse_existing(*plot_paths(args))


def load_records(args: argparse.Namespace) -> list[Recording]:
    """The ``--validate`` records, read whole with the topic flags (CliError: one line)."""
    from servo_backlash.recording.errors import RecordingError
    from servo_backlash.recording.load import load_recording

    options = dataclasses.replace(recording_options(args), start=None, end=None)
    records = []
    for path in args.validate:
        try:
            records.append(load_recording(path, options))
        except (RecordingError, ValueError, OSError) as error:
            text = str(error)
            raise CliError(text if text.startswith(str(path)) else f'{path}: {text}'
                           ) from None
    return records


def validate_all(args: argparse.Namespace, result: IdentificationResult,
                 records: list[Recording]) -> list[Validated]:
    """``validate`` on each record (CliError naming the record: one line)."""
    from servo_backlash.core.identify.validation import validate, ValidationError

    done: list[Validated] = []
    for path, recording in zip(args.validate, records, strict=True):
        wanted = ('motor', 'load') if result.observed == 'both' else (result.observed,)
        motor = recording.motor_angle if 'motor' in wanted else None
        load = recording.load_angle if 'load' in wanted else None
        if motor is None and load is None:
            raise CliError(f'--validate {path}: the fit observed the {" and ".join(wanted)} '
                           'angle, which this record does not have')
        shift = 0.0 if recording.input_source == 'events' else result.time_shift.value
        try:
            scores = validate(result.params, recording.time, motor, load,
                              recording.input_time, recording.input_value,
                              recording.initial_input, time_shift=shift)
        except (ValidationError, RuntimeError) as error:
            raise CliError(f'--validate {path}: {error}') from None
        done.append((path, recording, scores))
    return done


def as_json(items: list[Validated]) -> list[dict[str, Any]]:
    """The ``validation`` list of ``--json``: one object per record."""
    return [{'file': str(path), **scores.as_dict()} for path, _, scores in items]


def print_scores(items: list[Validated]) -> None:
    """The validation table for people."""
    if not items:
        return
    print(f"{'validation record':<32} {'angle':<6} {'rms':>12} {'fit %':>8} {'samples':>8}")
    for path, _, scores in items:
        for score in scores.scores:
            fit = '-' if score.fit_percent is None else f'{score.fit_percent:.2f}'
            print(f'{str(path):<32} {score.name:<6} {score.rms:10.3g} rad {fit:>8} '
                  f'{score.samples:>8}')


def write_plots(args: argparse.Namespace, items: list[Validated], unit: str = 'rad') -> None:
    """With ``--plot``: measured vs simulated of each record, beside the fit's plot."""
    if args.plot is None:
        return
    from servo_backlash.plotting.validation import plot_validation

    for target_path, (path, recording, scores) in zip(plot_paths(args), items, strict=True):
        def plot(target: Path, recording: Recording = recording,
                 scores: ValidationResult = scores, path: Path = path,
                 target_path: Path = target_path) -> None:
            try:
                plot_validation(target, scores, recording.time, recording.motor_angle,
                                recording.load_angle, f'{path.name}: the identified servo '
                                'on this record', unit)
            except (RuntimeError, ValueError) as error:
                raise CliError(f'cannot plot {target_path}: {error}') from None

        write_file(target_path, plot)
