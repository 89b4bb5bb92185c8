"""The validation plot: a record's measured angles against the identified servo simulated on
its input, and the output error (measured - simulated). Imports matplotlib lazily ('Agg')."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt

from servo_backlash.core.identify.validation import ValidationResult

__all__ = ['plot_validation']

FloatArray = npt.NDArray[np.float64]


def plot_validation(path: Path, result: ValidationResult, time: FloatArray,
                    motor_angle: FloatArray | None, load_angle: FloatArray | None,
                    title: str, unit: str = 'rad') -> None:
    """Write the plot to ``path`` (the format from its suffix); ``unit``: 'rad' or 'm'."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    low, high = result.window
    keep = (np.asarray(time) >= low) & (np.asarray(time) <= high)
    t = np.asarray(time)[keep]
    simulated_motor, simulated_load = result.simulate(t)
    figure, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(9, 6),
                                         height_ratios=(3, 1))
    for name, measured, simulated, colour in (
            ('motor', motor_angle, simulated_motor, 'C0'),
            ('load', load_angle, simulated_load, 'C1')):
        score = result.score(name)
        if measured is None or score is None:
            continue
        values = np.asarray(measured)[keep]
        fit = '' if score.fit_percent is None else f', fit {score.fit_percent:.1f} %'
        top.plot(t, simulated, color=colour, lw=1.0, label=f'{name} simulated')
        top.plot(t, values, '.', color=colour, ms=1.5, alpha=0.5,
                 label=f'{name} measured (rms {score.rms:.3g} {unit}{fit})')
        bottom.plot(t, 1e3 * (values - simulated), color=colour, lw=0.6, label=name)
    top.set_title(title)
    top.set_ylabel('angle [rad]' if unit == 'rad' else 'position [m]')
    top.legend(loc='best', fontsize='small')
    bottom.set_ylabel('output error [mrad]' if unit == 'rad' else 'output error [mm]')
    bottom.set_xlabel('time [s]')
    bottom.legend(loc='best', fontsize='small')
    figure.tight_layout()
    figure.savefig(path, format=path.suffix.lower().lstrip('.') or None)
    plt.close(figure)
