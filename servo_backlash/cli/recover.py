"""``servo-backlash recover IN.mcap OUT.mcap``: a killed or damaged recording made whole.

Copies every readable message of IN into the new complete file OUT
(``recording.recover_file``); IN is never modified and an existing OUT never touched. Exit
status 0 copied, 2 a bad argument or no readable message (no OUT written); ``--json`` prints
one object in every outcome (docs/cli.md#recover).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from servo_backlash.cli.common import print_json
from servo_backlash.cli.main import CliError

__all__ = ['register', 'command']


def register(subparsers: Any) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        'recover', help='rewrite a killed or damaged MCAP recording as a complete file',
        description='Copy what is readable of a recording cut by a kill (no summary or '
        'footer) or damaged into a new complete MCAP file; the source is not modified and '
        'an existing output is never overwritten.')
    parser.add_argument('source', type=Path, help='the recording to recover')
    parser.add_argument('destination', type=Path, help='the new file (must not exist)')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.set_defaults(handler=command)
    return parser


def command(args: argparse.Namespace) -> int:
    """Recover; with ``--json`` every outcome prints one JSON object (an error as
    ``{"error": ...}`` besides the one line on stderr)."""
    try:
        doc = _recover(args.source, args.destination)
    except CliError as error:
        if args.json:
            print_json({'error': str(error), 'source': str(args.source),
                        'destination': str(args.destination)})
        raise
    if args.json:
        print_json(doc)
    else:
        state = doc['source_condition']
        if not doc['source_complete']:
            state += f': {"; ".join(doc["problems"]) or "unfinished"}'
        print(f'{doc["destination"]}: {doc["messages"]} messages on {len(doc["topics"])} '
              f'topics copied from {doc["source"]} ({state})')
    return 0


def _recover(source: Path, destination: Path) -> dict[str, Any]:
    """Copy ``source`` into the new ``destination``; the report as a JSON-ready dict
    (CliError: one line, nothing written)."""
    from servo_backlash.recording.analyze import check_file
    from servo_backlash.recording.errors import RecordingError
    from servo_backlash.recording.recover import recover_file

    try:
        check_file(source)
    except RecordingError as error:
        raise CliError(str(error)) from None
    if destination.exists() or destination.is_symlink():
        raise CliError(f'{destination} exists; refusing to overwrite it')
    parent = destination.parent
    if not parent.is_dir():
        raise CliError(f'cannot write {destination}: {parent} is not a directory')
    try:
        report = recover_file(source, destination)
    except FileExistsError:
        raise CliError(f'{destination} exists; refusing to overwrite it') from None
    except (RecordingError, OSError) as error:
        text = str(error)
        raise CliError(text if str(source) in text else f'{source}: {text}') from None
    return {'source': str(source), 'destination': str(report.destination),
            'messages': report.messages, 'topics': list(report.topics),
            'source_complete': report.source_complete,
            'source_condition': report.source_condition, 'problems': list(report.problems)}
