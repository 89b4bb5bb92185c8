"""Draw the ``Panel``s of ``figure_data`` as PNG files (the paper's figures; matplotlib here only).

matplotlib is imported lazily, inside ``plot_panel``, with the non-interactive 'Agg' backend.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from servo_backlash.plotting.figure_data import Panel

__all__ = ['plot_panel', 'DPI', 'SIZE_INCHES']

DPI = 110
SIZE_INCHES = (7.6, 5.2)


def plot_panel(panel: Panel, path: Path) -> None:
    """Write ``panel`` as a PNG at ``path`` (DPI dots per inch, SIZE_INCHES)."""
    import matplotlib

    matplotlib.use('Agg')
    from matplotlib import pyplot as plt

    figure, axes = plt.subplots(figsize=SIZE_INCHES, dpi=DPI)
    try:
        for value in panel.hlines:
            axes.axhline(value, color='0.6', linewidth=0.8, linestyle=':')
        for value in panel.vlines:
            axes.axvline(value, color='0.6', linewidth=0.8, linestyle=':')
        for line in panel.lines:
            x, y = line.x, np.where(np.isfinite(line.y), line.y, np.nan)
            marker = line.style.strip('-:.') in ('o', 'ko', 's', 'x')
            axes.plot(x, y, line.style, label=line.label or None,
                      markersize=5 if marker else None, linewidth=1.3)
        if panel.log_x:
            axes.set_xscale('log')
        if panel.log_y:
            axes.set_yscale('log')
        if panel.x_limits is not None:
            axes.set_xlim(*panel.x_limits)
        if panel.y_limits is not None:
            axes.set_ylim(*panel.y_limits)
        axes.set_xlabel(panel.x_label)
        axes.set_ylabel(panel.y_label)
        axes.set_title(panel.title, fontsize=10)
        axes.grid(True, which='major', alpha=0.3)
        axes.legend(fontsize=8, loc=panel.legend_loc)
        figure.tight_layout()
        figure.savefig(path, dpi=DPI)
    finally:
        plt.close(figure)
