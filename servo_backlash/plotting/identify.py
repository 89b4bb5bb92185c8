"""The identification plot: measured and fitted angles against time, and the residuals
(measured - fitted). Imports matplotlib lazily ('Agg')."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt

from servo_backlash.core.identify.identification import IdentificationResult

__all__ = ['plot_identification']

FloatArray = npt.NDArray[np.float64]


def plot_identification(path: Path, result: IdentificationResult, time: FloatArray,
                        motor_angle: FloatArray | None, load_angle: FloatArray | None,
                        title: str, unit: str = 'rad') -> None:
    """Write the plot to ``path`` (the format from its suffix); ``unit``: 'rad' or 'm' (a
    linear axis)."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    low, high = result.window
    keep = (time >= low) & (time <= high)
    t = np.asarray(time)[keep]
    fitted_motor, fitted_load = result.simulate(t)
    figure, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(9, 6),
                                         height_ratios=(3, 1))
    for name, measured, fitted, colour in (('motor', motor_angle, fitted_motor, 'C0'),
                                           ('load', load_angle, fitted_load, 'C1')):
        top.plot(t, fitted, color=colour, lw=1.0, label=f'{name} fitted')
        if measured is None:
            continue
        values = np.asarray(measured)[keep]
        top.plot(t, values, '.', color=colour, ms=1.5, alpha=0.5, label=f'{name} measured')
        bottom.plot(t, 1e3 * (values - fitted), color=colour, lw=0.6, label=name)
    p = result.params
    top.set_title(f'{title}: K = {p.velocity_constant:.5g}, T_m = '
                  f'{p.motor_time_constant:.5g}, C = {p.coulomb_friction:.5g}, '
                  f'α = {p.backlash_half_width:.5g}')
    top.set_ylabel('angle [rad]' if unit == 'rad' else 'position [m]')
    top.legend(loc='best', fontsize='small')
    bottom.set_ylabel('residual [mrad]' if unit == 'rad' else 'residual [mm]')
    bottom.set_xlabel('time [s]')
    bottom.legend(loc='best', fontsize='small')
    figure.tight_layout()
    figure.savefig(path, format=path.suffix.lower().lstrip('.') or None)
    plt.close(figure)
