"""``identify FILE FILE ...``: each recording fitted on its own, ``--jobs N`` of them at a time
in a process pool.

Each file runs ``identify``'s own path (``identify_fit``, then ``--validate`` if given) in a
worker process with the same flags; its output (JSON Lines, a summary table, exit status):
docs/cli.md#identify.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator
import os
from pathlib import Path
import sys
from typing import Any

from servo_backlash.cli.common import print_json
from servo_backlash.cli.identify_fit import document, identify_file, source_warnings, SYMBOLS
from servo_backlash.cli.main import CliError
from servo_backlash.cli.units import printed, relabel

__all__ = ['command', 'fit_file']

_BLAS_VARIABLES = ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS')


def _one_thread() -> None:
    """Worker initializer: one BLAS thread (before numpy is imported in the worker)."""
    for name in _BLAS_VARIABLES:
        os.environ[name] = '1'


def fit_file(args: argparse.Namespace, path: Path) -> dict[str, Any]:
    """Identify ``path`` with the flags of ``args`` (quiet): the JSON Lines object of it."""
    from servo_backlash.cli import identify_validate

    mine = argparse.Namespace(**{**vars(args), 'file': path, 'quiet': True, 'json': True})
    joint = getattr(args, 'joint', None)
    try:
        others = identify_validate.load_records(mine)
        recording, result = identify_file(mine)
        validated = identify_validate.validate_all(mine, result, others)
    except CliError as error:
        return {'file': str(path), 'joint': joint, 'error': relabel(str(error), args.unit),
                'parameters': None}
    warnings = list(result.warnings) + source_warnings(recording)
    if recording.truncated:
        from servo_backlash.recording.errors import file_state

        warnings.append(f'{file_state(path, recording.problems)}; identified from what was '
                        'readable')
    return {'file': str(path), **document(mine, recording, result, validated, [
        relabel(line, args.unit) for line in warnings]), 'truncated': recording.truncated}


def _results(args: argparse.Namespace) -> Iterator[dict[str, Any]]:
    """Each file's object, in the order given."""
    files: list[Path] = args.file
    jobs = min(args.jobs, len(files))
    if jobs <= 1:
        for path in files:
            yield fit_file(args, path)
        return
    import concurrent.futures
    import multiprocessing

    context = multiprocessing.get_context('spawn')
    with concurrent.futures.ProcessPoolExecutor(jobs, mp_context=context,
                                                initializer=_one_thread) as pool:
        yield from pool.map(fit_file, [args] * len(files), files)


def command(args: argparse.Namespace) -> int:
    """Several recordings: JSON Lines or a summary table; 2 if any failed."""
    for flag, value in (('--params-out', args.params_out), ('--plot', args.plot)):
        if value is not None:
            message = (f'{flag} names one file: give one recording with it, not '
                       f'{len(args.file)}')
            if args.json:
                print_json({'error': message, 'parameters': None})
            raise CliError(message)
    failed = False
    rows: list[dict[str, Any]] = []
    for item in _results(args):
        failed |= 'error' in item or bool(item.get('truncated'))
        if args.json:
            print_json(item)
            sys.stdout.flush()
        else:
            rows.append(item)
        if 'error' in item:
            print(f'servo-backlash: error: {item["error"]}', file=sys.stderr)
        for line in item.get('warnings', ()):
            print(f'servo-backlash: warning: {item["file"]}: {line}', file=sys.stderr)
    if not args.json and not args.quiet:
        printed(args.unit, lambda: print_summary(rows))
    return 2 if failed else 0


def print_summary(rows: list[dict[str, Any]]) -> None:
    """One row per file: the fitted parameters, the residual rms, how it went."""
    names = next((list(row['parameters']) for row in rows if row.get('parameters')), [])
    symbols = [SYMBOLS.get(name, (name, ''))[0] for name in names]
    width = max([len('file')] + [len(row['file']) for row in rows])
    joints = [row['joint'] for row in rows if row.get('joint')]
    joint_width = max([len('joint')] + [len(joint) for joint in joints])

    def joint_of(row: dict[str, Any]) -> str:
        """The joint column (only when --joint named one)."""
        return f'{row.get("joint") or "-":<{joint_width}} ' if joints else ''

    print(f"{'file':<{width}} " + joint_of({'joint': 'joint'})
          + ' '.join(f'{symbol:>12}' for symbol in symbols)
          + f" {'rms motor':>10} {'rms load':>10}  status")
    for row in rows:
        if row.get('parameters') is None:
            print(f'{row["file"]:<{width}} ' + joint_of(row)
                  + ' '.join(f'{"-":>12}' for _ in symbols) + f' {"-":>10} {"-":>10}  error')
            continue
        values = ' '.join(_value(row['parameters'][name]) for name in names)
        rms = ' '.join('         -' if value is None else f'{value:10.3g}'
                       for value in (row['residual_rms']['motor'], row['residual_rms']['load']))
        status = 'ok' if not row['warnings'] else f'{len(row["warnings"])} warning' + (
            's' if len(row['warnings']) > 1 else '')
        print(f'{row["file"]:<{width}} {joint_of(row)}{values} {rms}  {status}')
    units = ', '.join(f'{symbol} [{SYMBOLS[name][1]}]' for name, symbol in zip(
        names, symbols, strict=True) if name in SYMBOLS)
    print(f'units: {units}; rms [rad]' + ('; * at bound 0 (the value lies in [0, spread])'
                                           if any(row.get('parameters') and any(
                                               item.get('at_bound') for item in
                                               row['parameters'].values()) for row in rows)
                                           else ''))


def _value(item: dict[str, Any]) -> str:
    """A parameter's table cell: its value, marked * when fitted to its bound."""
    return f'{item["value"]:11.6g}*' if item.get('at_bound') else f'{item["value"]:12.6g}'
