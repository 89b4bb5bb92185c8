"""The validation plot: a record's measured angles against the identified servo simulated on
its input, and the output error (measured - simulated). Imports matplotlib lazily ('Agg')."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from servo_backlash.core.identify.validation import ValidationResult
from servo_backlash.plotting.identify import FloatArray, plot_against, Signal

__all__ = ['plot_validation']


def plot_validation(path: Path, result: ValidationResult, time: FloatArray,
                    motor_angle: FloatArray | None, load_angle: FloatArray | None,
                    title: str, unit: str = 'rad') -> None:
    """Write the plot to ``path`` (the format from its suffix); ``unit``: 'rad' or 'm'."""
    low, high = result.window
    keep = (np.asarray(time) >= low) & (np.asarray(time) <= high)
    t = np.asarray(time)[keep]
    simulated_motor, simulated_load = result.simulate(t)
    signals: list[Signal] = []
    for name, measured, simulated, colour in (
            ('motor', motor_angle, simulated_motor, 'C0'),
            ('load', load_angle, simulated_load, 'C1')):
        score = result.score(name)
        if measured is None or score is None:
            continue
        fit = '' if score.fit_percent is None else f', fit {score.fit_percent:.1f} %'
        signals.append((name, colour, simulated, f'{name} simulated', np.asarray(measured)[keep],
                        f'{name} measured (rms {score.rms:.3g} {unit}{fit})'))
    plot_against(path, t, signals, title, unit, 'output error')
