"""The identification plot: measured and fitted angles against time, and the residuals
(measured - fitted); ``plot_against``, the figure it shares with the validation plot. Imports
matplotlib lazily ('Agg')."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

from servo_backlash.core.identify.identification import IdentificationResult

__all__ = ['plot_against', 'plot_identification']

FloatArray = npt.NDArray[np.float64]
# (name, colour, model values, their label, the measured values or None, their label)
Signal = tuple[str, str, FloatArray, str, FloatArray | None, str]


def plot_identification(path: Path, result: IdentificationResult, time: FloatArray,
                        motor_angle: FloatArray | None, load_angle: FloatArray | None,
                        title: str, unit: str = 'rad') -> None:
    """Write the plot to ``path`` (the format from its suffix); ``unit``: 'rad' or 'm' (a
    linear axis)."""
    low, high = result.window
    keep = (time >= low) & (time <= high)
    t = np.asarray(time)[keep]
    fitted_motor, fitted_load = result.simulate(t)
    signals: list[Signal] = [
        (name, colour, fitted, f'{name} fitted',
         None if measured is None else np.asarray(measured)[keep], f'{name} measured')
        for name, measured, fitted, colour in (('motor', motor_angle, fitted_motor, 'C0'),
                                               ('load', load_angle, fitted_load, 'C1'))]
    p = result.params
    plot_against(path, t, signals, f'{title}: K = {p.velocity_constant:.5g}, T_m = '
                 f'{p.motor_time_constant:.5g}, C = {p.coulomb_friction:.5g}, '
                 f'α = {p.backlash_half_width:.5g}', unit, 'residual')


def plot_against(path: Path, t: FloatArray, signals: Sequence[Signal], title: str, unit: str,
                 error: str) -> None:
    """Angles against time (top) and measured - model (bottom, ``error`` in mrad or mm),
    written to ``path`` (the format from its suffix); a signal without measured values shows
    its model line alone."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    figure, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(9, 6),
                                         height_ratios=(3, 1))
    for name, colour, model, model_label, values, measured_label in signals:
        top.plot(t, model, color=colour, lw=1.0, label=model_label)
        if values is None:
            continue
        top.plot(t, values, '.', color=colour, ms=1.5, alpha=0.5, label=measured_label)
        bottom.plot(t, 1e3 * (values - model), color=colour, lw=0.6, label=name)
    top.set_title(title)
    top.set_ylabel('angle [rad]' if unit == 'rad' else 'position [m]')
    top.legend(loc='best', fontsize='small')
    bottom.set_ylabel(f'{error} [mrad]' if unit == 'rad' else f'{error} [mm]')
    bottom.set_xlabel('time [s]')
    bottom.legend(loc='best', fontsize='small')
    figure.tight_layout()
    figure.savefig(path, format=path.suffix.lower().lstrip('.') or None)
    plt.close(figure)
