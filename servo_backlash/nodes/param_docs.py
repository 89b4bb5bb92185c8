"""The parameter tables of docs/ros-interface.md, rendered from the ParamSpec declarations.

Each table sits between the marker comments ``<!-- param-table: NODE -->`` and
``<!-- /param-table -->``. ``python -m servo_backlash.nodes.param_docs`` prints every table;
``--update FILE`` rewrites FILE's tables in place; ``--check FILE`` exits 1 when they differ
from the rendering. No rclpy: this reads ``servo_backlash/nodes/parameters.py`` only.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import math
from pathlib import Path
import re
import sys

from servo_backlash.nodes.parameters import ANALYSIS_PARAMETERS, ParamSpec, PLANT_PARAMETERS

__all__ = ['TABLES', 'format_number', 'render_table', 'render_document', 'main']

# Node name -> its declarations, in the order of the docs.
TABLES: dict[str, Sequence[ParamSpec]] = {
    'servo_plant': PLANT_PARAMETERS,
    'servo_analysis': ANALYSIS_PARAMETERS,
}

HEADER = ('| name | type | unit | default | range | symbol | start-up only | meaning |\n'
          '|---|---|---|---|---|---|---|---|\n')
_BLOCK = re.compile(
    r'(?P<open><!-- param-table: (?P<node>[a-z_]+) -->\n)(?P<body>.*?)'
    r'(?P<close><!-- /param-table -->)', re.DOTALL)


class DocsError(Exception):
    """A document whose marker comments cannot be rendered into (one line for the user)."""


def format_number(value: float) -> str:
    """A bound as a reader writes it: 0, 1000, 1e-06 -> 1e-6, 1e+09 -> 1e9, 2**62 -> 2^62."""
    if isinstance(value, int) and value >= 2**20 and value & (value - 1) == 0:
        return f'2^{value.bit_length() - 1}'
    if float(value).is_integer() and abs(value) < 1e5:
        return str(int(value))
    text = f'{value:g}'
    mantissa, _, exponent = text.partition('e')
    return f'{mantissa}e{int(exponent)}' if exponent else mantissa


def _default(spec: ParamSpec) -> str:
    value = spec.default
    if isinstance(value, bool):
        return f'`{str(value).lower()}`'
    if isinstance(value, tuple):
        return ', '.join(value) if value else '`[]`'
    if isinstance(value, str):
        return f'`{value}`' if value else "`''`"
    return f'`{value!r}`'


def _range(spec: ParamSpec) -> str:
    if spec.choices:
        return ' \\| '.join(spec.choices)
    low, high = spec.minimum, spec.maximum
    if low is not None and high is not None:
        return f'[{format_number(low)}, {format_number(high)}]'
    if low is not None:
        return f'≥ {format_number(low)}'
    if high is not None:
        return f'≤ {format_number(high)}'
    return '–'


def _cell(text: str) -> str:
    return text.replace('|', '\\|') if text else '–'


def render_table(specs: Sequence[ParamSpec]) -> str:
    """The Markdown table of ``specs``, one row per parameter, ending with a newline."""
    rows = []
    for spec in specs:
        if not all(math.isfinite(bound) for bound in (spec.minimum or 0, spec.maximum or 0)):
            raise DocsError(f'{spec.name}: a range bound is not finite')
        type_name = spec.type_name.replace('_', ' ')
        cells = (f'`{spec.name}`', type_name, _cell(spec.unit), _default(spec), _range(spec),
                 _cell(spec.symbol), 'yes' if spec.read_only else 'no', _cell(spec.description))
        rows.append('| ' + ' | '.join(cells) + ' |\n')
    return HEADER + ''.join(rows)


def render_document(text: str) -> str:
    """``text`` with every marked table replaced by its rendering; DocsError if none is there."""
    found: list[str] = []

    def replace(match: re.Match[str]) -> str:
        node = match['node']
        if node not in TABLES:
            raise DocsError(f'unknown node {node!r} in a param-table marker '
                            f'(known: {", ".join(TABLES)})')
        found.append(node)
        return match['open'] + render_table(TABLES[node]) + match['close']

    result = _BLOCK.sub(replace, text)
    missing = [node for node in TABLES if node not in found]
    if missing:
        raise DocsError(f'no <!-- param-table: {missing[0]} --> ... <!-- /param-table --> block')
    return result


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='python -m servo_backlash.nodes.param_docs',
        description='Render the nodes\' parameter tables from their ParamSpec declarations.')
    group = parser.add_mutually_exclusive_group()
    group.add_argument('--update', metavar='FILE', type=Path, help='rewrite the tables in FILE')
    group.add_argument('--check', metavar='FILE', type=Path,
                       help='exit 1 if the tables in FILE differ from the rendering')
    args = parser.parse_args(argv)
    if args.update is None and args.check is None:
        for node, specs in TABLES.items():
            print(f'<!-- param-table: {node} -->\n{render_table(specs)}<!-- /param-table -->')
        return 0
    path: Path = args.update or args.check
    try:
        text = path.read_text(encoding='utf-8')
        rendered = render_document(text)
    except (OSError, UnicodeDecodeError, DocsError) as error:
        print(f'{parser.prog}: error: {path}: {error}', file=sys.stderr)
        return 2
    if args.check is not None:
        if rendered != text:
            print(f'{path}: parameter tables are out of date; run {parser.prog} --update {path}',
                  file=sys.stderr)
            return 1
        return 0
    if rendered != text:
        path.write_text(rendered, encoding='utf-8')
    return 0


if __name__ == '__main__':
    sys.exit(main())
