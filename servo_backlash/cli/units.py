"""The unit of a recording's axis: rad (a rotary axis, the default) or m (a linear axis).

Eqs. (1)-(4) hold for a carriage in m as for a shaft in rad (C in m/s, α and the positions in
m): only what people read changes. ``relabel`` rewrites the units in a line of text,
``params_comment`` states the unit in a params file's header.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
import contextlib
import io
import re
import sys

__all__ = ['UNITS', 'add_unit_flag', 'relabel', 'printed', 'position_label', 'params_comment']

UNITS = ('rad', 'm')
# (pattern, linear replacement): a unit after a number, a space or '[' (not inside a path or
# a word); the longer units first.
_AFTER = r'(?<=[\d\s\[(])'
_RULES = ((re.compile(_AFTER + r'mrad\b'), 'mm'), (re.compile(_AFTER + r'rad/s\b'), 'm/s'),
          (re.compile(_AFTER + r'rad\b'), 'm'))


def add_unit_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--unit', choices=UNITS, default='rad',
                        help='the unit of the positions: rad (a rotary axis, default) or m (a '
                        'linear axis: C in m/s, alpha and positions in m); changes the labels '
                        'only')


def relabel(text: str, unit: str) -> str:
    """``text`` with its rad, rad/s and mrad in ``unit``'s terms (unchanged for rad)."""
    if unit == 'rad':
        return text
    for pattern, replacement in _RULES:
        text = pattern.sub(replacement, text)
    return text


def printed(unit: str, function: Callable[[], object]) -> None:
    """Run ``function``, which prints for people, with what it prints relabelled."""
    if unit == 'rad':
        function()
        return
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        function()
    sys.stdout.write(relabel(buffer.getvalue(), unit))


def position_label(unit: str) -> str:
    """The plot axis label of a position."""
    return 'angle [rad]' if unit == 'rad' else 'position [m]'


def params_comment(text: str, unit: str) -> str:
    """A params file with a header line that states the unit (a linear axis only)."""
    if unit == 'rad':
        return text
    return ('# units: a linear axis: coulomb_friction in m/s, backlash_half_width and the '
            'angles in m\n' + text)
