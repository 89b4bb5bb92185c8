"""The demo's comparison figure: load angle and half-period decrements, case by case."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from servo_backlash.core.model.params import PlantParams

if TYPE_CHECKING:
    from servo_backlash.recording.analyze import RecordingAnalysis

__all__ = ['plot_comparison']


def plot_comparison(
        path: Path, cases: Sequence[tuple[PlantParams, RecordingAnalysis]],
        step: float) -> None:
    """θo(t) of every case (top) and its measured Δ with the eq. (28) value (bottom)."""
    import matplotlib

    matplotlib.use('Agg')
    from matplotlib import pyplot as plt
    from matplotlib.ticker import MaxNLocator

    figure, (top, bottom) = plt.subplots(2, 1, figsize=(9.0, 7.0), dpi=110)
    try:
        after_step = 0.0
        for params, analysis in cases:
            label = f'C/α = {params.friction_ratio:g}'
            rec = analysis.recording
            start = float(rec.input_time[-1]) if rec.input_time.size else 0.0
            if rec.load_angle is not None:
                top.plot(rec.time - start, rec.load_angle, linewidth=1.2,
                         label=f'θo, {label}')
            if rec.time.size:
                after_step = max(after_step, float(rec.time[-1]) - start)
            cycles = analysis.half_cycles
            index = np.arange(1, len(cycles) + 1)
            line = bottom.plot(index, [c.measured.decrement for c in cycles], 'o',
                               label=f'Δ measured, {label}')[0]
            bottom.plot(index, [c.predicted_decrement for c in cycles], 'x',
                        color=line.get_color(), label=f'Δ eq. (28), {label}')
        top.axhline(step, color='0.4', linewidth=0.9, linestyle='--', label='θi (step)')
        params0 = cases[0][0]
        top.set_title(f'Step response, K = {params0.velocity_constant:g}, '
                      f'T_m = {params0.motor_time_constant:g} s, '
                      f'α = {params0.backlash_half_width:g} rad (cf. paper Fig. 12a)')
        if after_step > 0.0:  # from just before the step: the wait for the nodes is flat
            top.set_xlim(-0.05 * after_step, 1.02 * after_step)
        top.set_xlabel('t - t_step [s]')
        top.set_ylabel('load angle θo [rad]')
        top.legend(fontsize=8)
        top.grid(alpha=0.3)
        bottom.axhline(1.0, color='0.6', linewidth=0.8, linestyle=':')
        bottom.set_xlabel('half cycle number')
        bottom.xaxis.set_major_locator(MaxNLocator(integer=True))
        bottom.set_ylabel('half-period decrement Δ')
        bottom.set_title('Friction lowers Δ: measured online/recorded vs closed form',
                         fontsize=9)
        bottom.legend(fontsize=8, ncol=2)
        bottom.grid(alpha=0.3)
        figure.tight_layout()
        figure.savefig(path)
    finally:
        plt.close(figure)
