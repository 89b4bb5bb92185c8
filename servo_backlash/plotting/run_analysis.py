"""The analysis plot: angles against time with the half cycles marked, and Δ, T/2 against φ - 1
over the eq. (28) curves (as in the paper's Fig. 10). Imports matplotlib lazily ('Agg')."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

from servo_backlash.core.halfcycles.analyzer import AnalyzedHalfCycle
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.theory.transient import half_cycle

__all__ = ['plot_run_analysis', 'eq28_curves', 'plot_formats']

FloatArray = npt.NDArray[np.float64]


def eq28_curves(params: PlantParams, phi_minus_one: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(Δ, T/2) of eqs. (21)-(28) over φ - 1 (NaN where there is no next peak)."""
    decrement, period = [], []
    for excess in phi_minus_one:
        solution = half_cycle(params, 1.0 + float(excess))
        decrement.append(np.nan if solution.decrement is None else solution.decrement)
        period.append(np.nan if solution.half_period is None else solution.half_period)
    return np.array(decrement), np.array(period)


def plot_formats() -> frozenset[str]:
    """The file name suffixes (without the dot) matplotlib writes with the Agg backend on its
    own (pgf needs a LaTeX installation: left out)."""
    import matplotlib

    matplotlib.use('Agg')
    from matplotlib.backend_bases import FigureCanvasBase

    return frozenset(FigureCanvasBase.get_supported_filetypes()) - {'pgf'}


def plot_run_analysis(
        path: Path, params: PlantParams, time: FloatArray, motor_angle: FloatArray | None,
        load_angle: FloatArray | None, input_time: FloatArray, input_value: FloatArray,
        half_cycles: Sequence[AnalyzedHalfCycle], title: str,
        initial_input: float | None = None, unit: str = 'rad') -> None:
    """Write the analysis figure to ``path`` (110 dpi; the format from its suffix, see
    ``plot_formats``). θi is drawn as steps: ``initial_input`` (if given) from the first
    sample, then each ``input_value`` from its ``input_time``; an angle given as None (not
    recorded) is left out. ``unit``: 'rad' or 'm' (a linear axis: the position axis in m)."""
    import matplotlib

    matplotlib.use('Agg')
    from matplotlib import pyplot as plt

    figure = plt.figure(figsize=(9.0, 7.0), dpi=110)
    grid = figure.add_gridspec(2, 2, height_ratios=(1.2, 1.0))
    angles = figure.add_subplot(grid[0, :])
    dec_axes = figure.add_subplot(grid[1, 0])
    per_axes = figure.add_subplot(grid[1, 1])
    try:
        steps_t, steps_v = _input_steps(time, input_time, input_value, initial_input)
        if steps_t.size:
            angles.step(steps_t, steps_v, where='post', color='0.4', linewidth=1.0,
                        label='θi (input)')
        for angle, label, color in ((motor_angle, 'θm (motor)', 'C0'),
                                    (load_angle, 'θo (load)', 'C1')):
            if angle is not None:
                angles.plot(time, angle, linewidth=1.2, label=label, color=color)
        for cycle in half_cycles:
            angles.axvline(cycle.measured.t_start, color='0.75', linewidth=0.7, linestyle=':')
        angles.set_xlabel('t [s]')
        angles.set_ylabel('angle [rad]' if unit == 'rad' else 'position [m]')
        angles.set_title(title)
        angles.legend(loc='best', fontsize=8)
        angles.grid(alpha=0.3)

        if params.backlash_half_width > 0.0 and half_cycles:
            measured = np.array([c.measured.amplitude - 1.0 for c in half_cycles])
            top = max(float(np.max(measured)) * 1.3, 1.0)
            grid_x = np.linspace(max(params.dead_band / params.backlash_half_width, 0.0) + 1e-3,
                                 top, 200)
            curve_d, curve_t = eq28_curves(params, grid_x)
            dec_axes.plot(grid_x, curve_d, '-', label='eq. (28)')
            per_axes.plot(grid_x, curve_t, '-', label='eqs. (21)-(25)')
        for axes, values, label in (
                (dec_axes, [c.measured.decrement for c in half_cycles], 'Δ measured'),
                (per_axes, [c.measured.half_period for c in half_cycles], 'T/2 measured')):
            x = [c.measured.amplitude - 1.0 for c in half_cycles]
            axes.plot(x, values, 'o', markersize=5, label=label)
            axes.set_xlabel('φ - 1 = (θ̂m0 - α)/α')
            axes.grid(alpha=0.3)
            axes.legend(loc='best', fontsize=8)
        periods = [c.measured.half_period for c in half_cycles]
        if periods:  # T/2 of eq. (21) grows without bound at the sticking amplitude
            per_axes.set_ylim(0.0, 2.0 * max(periods))
        dec_axes.set_ylabel('half-period decrement Δ')
        per_axes.set_ylabel('half period T/2 [s]')
        dec_axes.set_title('Δ against φ - 1 (Fig. 10a style)', fontsize=9)
        per_axes.set_title('T/2 against φ - 1 (Fig. 10b style)', fontsize=9)
        figure.tight_layout()
        figure.savefig(path)
    finally:
        plt.close(figure)


def _input_steps(time: FloatArray, input_time: FloatArray, input_value: FloatArray,
                 initial_input: float | None) -> tuple[FloatArray, FloatArray]:
    """The θi step trace (instants, values), held to the last sample."""
    steps_t, steps_v = list(input_time.tolist()), list(input_value.tolist())
    if initial_input is not None and time.size and (
            not steps_t or float(time[0]) < steps_t[0]):
        steps_t.insert(0, float(time[0]))
        steps_v.insert(0, initial_input)
    if not steps_t:
        return np.empty(0), np.empty(0)
    end = max(float(time[-1]) if time.size else steps_t[-1], steps_t[-1])
    return np.array([*steps_t, end]), np.array([*steps_v, steps_v[-1]])
