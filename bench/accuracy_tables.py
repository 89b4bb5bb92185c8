"""The accuracy tables of docs/verification.md, rendered from bench_samples' stored output.

``python -m bench.bench_samples ... --no-throughput`` prints one Markdown table per case; its
output is kept in ``bench/results/`` (one file per case of ``CASES``) and each table of the
document sits between two marker comments naming its case::

    <!-- accuracy-table: 1khz -->
    | observed | ... |
    <!-- /accuracy-table -->

``python -m bench.accuracy_tables --run`` reruns bench_samples for every case and stores its
output (about 1 min a case on 2 cores); ``--update FILE`` rewrites FILE's tables from the stored
output; ``--check FILE`` exits 1 when they differ. ``test/test_accuracy_tables.py`` checks the
document against the stored output and reruns rows of it.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import contextlib
from dataclasses import dataclass
import importlib
import io
from pathlib import Path
import re
import sys

__all__ = ['CASES', 'Case', 'bench_rows', 'render_block', 'render_document', 'run', 'main']

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / 'bench' / 'results'


@dataclass(frozen=True)
class Case:
    """One run of bench_samples' accuracy table: its arguments and where its output is kept."""

    name: str
    seeds: int
    rate: float
    rest: float
    level: bool

    @property
    def arguments(self) -> list[str]:
        words = ['--seeds', str(self.seeds), '--rate', f'{self.rate:g}']
        if self.rest:
            words += ['--rest', f'{self.rest:g}']
        if self.level:
            words.append('--level')
        return [*words, '--no-throughput']

    @property
    def command(self) -> str:
        return ' '.join(['python -m bench.bench_samples', *self.arguments])

    @property
    def output(self) -> Path:
        return RESULTS / f'samples_accuracy_{self.name}.md'


CASES = {case.name: case for case in (
    Case('1khz', 20, 1000.0, 0.0, False),
    Case('500hz', 20, 500.0, 3.0, True),
)}

_BLOCK = re.compile(
    r'(?P<open><!-- accuracy-table: (?P<case>[a-z0-9_]+) -->\n)(?P<body>.*?)'
    r'(?P<close><!-- /accuracy-table -->)', re.DOTALL)
_ROW = re.compile(r'^\| (motor|load) \|.*\|$', re.MULTILINE)


class DocsError(Exception):
    """Stored output or a document that cannot be rendered (one line for the user)."""


def bench_rows(text: str) -> list[list[str]]:
    """The cells of each data row of bench_samples' accuracy output."""
    return [[cell.strip() for cell in match.group(0).strip('|').split('|')]
            for match in _ROW.finditer(text)]


def _short(number: str) -> str:
    """bench_samples' ``1.4e-04 (0.0005)`` as the docs write it: ``1.4e-4 (5e-4)``."""
    value, _, bracket = number.partition(' (')
    mantissa, _, exponent = value.partition('e')
    value = f'{mantissa}e{int(exponent)}' if exponent else value
    if not bracket:
        return value
    base, _, power = f'{float(bracket.rstrip(")")):.6e}'.partition('e')
    return f'{value} ({base.rstrip("0").rstrip(".")}e{int(power)})'


def render_block(case: Case, text: str) -> str:
    """The Markdown of ``case`` from its stored bench output ``text`` (ends with a newline)."""
    rows = bench_rows(text)
    if not rows:
        raise DocsError(f'{case.output.name}: no table rows (rerun: python -m '
                        'bench.accuracy_tables --run)')
    lines = ['| observed | α [rad] | K | C/α | half cycles | runs off | t_start [ms] | Δ | '
             'T/2 [ms] |', '|---|---|---|---|---|---|---|---|---|']
    off = 0
    for observe, alpha, gain, ratio, counts, runs_off, t_start, decrement, period in rows:
        off += int(runs_off)
        name = 'load only' if observe == 'load' else observe
        lines.append(f'| {name} | {alpha} | {gain} | {ratio} | {counts} | {runs_off} | '
                     f'{t_start} | {_short(decrement)} | {period} |')
    runs = len(rows) * case.seeds
    lines += ['', f'`{case.command}`: {runs - off} of {runs} runs gave exactly the half cycles '
              'of the exact events (same number, same final stop); worst case over the '
              f'{case.seeds} seeds, target in brackets.']
    return '\n'.join(lines) + '\n'


def render_document(text: str, outputs: dict[str, str] | None = None) -> str:
    """``text`` with every marked table rendered from the stored outputs (or ``outputs``)."""
    def replace(match: re.Match[str]) -> str:
        name = match['case']
        if name not in CASES:
            raise DocsError(f'unknown case {name!r} in an accuracy-table marker '
                            f'(known: {", ".join(CASES)})')
        case = CASES[name]
        stored = outputs[name] if outputs is not None else case.output.read_text()
        return match['open'] + render_block(case, stored) + match['close']

    result = _BLOCK.sub(replace, text)
    if result == text and not _BLOCK.search(text):
        raise DocsError('no <!-- accuracy-table: CASE --> ... <!-- /accuracy-table --> block')
    return result


def run(case: Case) -> str:
    """bench_samples' accuracy output for ``case``, as it prints it."""
    # imported by name: mypy checks bench/ as top-level modules, pytest imports this as bench.*
    bench_samples = importlib.import_module('bench.bench_samples')
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        status = bench_samples.main(case.arguments)
    if status != 0:
        raise DocsError(f'{case.command} exited {status}')
    return buffer.getvalue()


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='python -m bench.accuracy_tables',
        description='Render the accuracy tables of the docs from bench_samples\' output.')
    parser.add_argument('--run', action='store_true',
                        help='rerun bench_samples for every case and store its output first')
    group = parser.add_mutually_exclusive_group()
    group.add_argument('--update', metavar='FILE', type=Path, help='rewrite the tables in FILE')
    group.add_argument('--check', metavar='FILE', type=Path,
                       help='exit 1 if the tables in FILE are out of date')
    args = parser.parse_args(argv)
    try:
        if args.run:
            RESULTS.mkdir(exist_ok=True)
            for case in CASES.values():
                print(f'== {case.command}', file=sys.stderr)
                case.output.write_text(run(case))
        if args.update is None and args.check is None:
            for case in CASES.values():
                print(render_block(case, case.output.read_text()))
            return 0
        path = args.update or args.check
        text = path.read_text()
        rendered = render_document(text)
    except (DocsError, OSError) as error:
        print(f'accuracy_tables: {error}', file=sys.stderr)
        return 2
    if args.check is not None:
        if rendered != text:
            print(f'{path}: accuracy tables out of date (run: python -m bench.accuracy_tables '
                  f'--update {path})', file=sys.stderr)
            return 1
        return 0
    if rendered != text:
        path.write_text(rendered)
    return 0


if __name__ == '__main__':
    sys.exit(main())
