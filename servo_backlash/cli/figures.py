"""``servo-backlash figures``: the paper's Figs. 5, 6a-c, 7a-b, 10a-b, 12a-b and a limit cycle."""

from __future__ import annotations

from functools import partial
from pathlib import Path
from typing import Any

from servo_backlash.cli.common import write_file
from servo_backlash.cli.main import CliError
from servo_backlash.plotting.figure_data import all_figures, write_csv

__all__ = ['register', 'command']


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        'figures', help="write the paper's figures (PNG) and their data (CSV)",
        description='Compute and draw Figs. 5, 6a-c, 7a-b, 10a-b, 12a-b of the paper and a '
        'comparison of the describing-function, exact and simulated limit cycle; each as '
        'NAME.png and NAME.csv (the plotted points, header with units) in DIR.')
    parser.add_argument('--out', type=Path, required=True, metavar='DIR',
                        help='output directory (created if missing; files are overwritten)')
    parser.set_defaults(handler=lambda args: command(args.out))


def _blocker(out: Path) -> Path | None:
    """The first of ``out`` and its parents that exists and is not a directory."""
    for candidate in (out, *out.parents):
        if candidate.exists() or candidate.is_symlink():
            return None if candidate.is_dir() else candidate
    return None


def command(out: Path) -> int:
    blocker = _blocker(out)
    if blocker == out:
        raise CliError(f'--out {out} exists and is not a directory')
    if blocker is not None:
        raise CliError(f'--out {out}: {blocker} is a file, not a directory')
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise CliError(f'cannot create {out}: {error.strerror}') from None
    from servo_backlash.plotting.paper_figures import plot_panel

    for panel in all_figures():
        png, csv_path = out / f'{panel.name}.png', out / f'{panel.name}.csv'
        # Each file replaced whole (or left as it was if writing fails).
        write_file(csv_path, partial(write_csv, panel), replace=True)
        write_file(png, partial(plot_panel, panel), replace=True)
        print(png)
        print(csv_path)
    return 0
