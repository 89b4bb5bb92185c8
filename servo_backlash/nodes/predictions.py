"""The ``predictions`` message: describing-function and exact limit cycles for a model."""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticStatus

from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.theory.describing import describing_limit_cycles
from servo_backlash.core.theory.limit_cycle import exact_limit_cycles
from servo_backlash.nodes.messages import key_values

__all__ = ['predictions_status']


def predictions_status(params: PlantParams) -> DiagnosticStatus:
    """DiagnosticStatus 'servo_analysis: predictions' with, for each limit cycle,
    ``df_<i>_amplitude`` [rad], ``df_<i>_omega`` [rad/s], ``df_<i>_stable`` and
    ``exact_<i>_amplitude`` [rad], ``exact_<i>_half_period`` [s], ``exact_<i>_stable``."""
    values: dict[str, object] = dict(params.as_dict())
    if params.backlash_half_width <= 0.0:
        message = 'no backlash: no limit cycle analysis'
    else:
        df = describing_limit_cycles(params)
        exact = exact_limit_cycles(params)
        for i, cycle in enumerate(df.cycles):
            values[f'df_{i}_amplitude'] = cycle.motor_amplitude
            values[f'df_{i}_omega'] = cycle.frequency
            values[f'df_{i}_stable'] = str(cycle.stable).lower()
        for i, found in enumerate(exact.cycles):
            values[f'exact_{i}_amplitude'] = found.motor_amplitude
            values[f'exact_{i}_half_period'] = found.half_period
            values[f'exact_{i}_stable'] = str(found.stable).lower()
        message = (f'describing function: {len(df.cycles)} limit cycle(s); '
                   f'exact half-cycle map: {len(exact.cycles)}')
    return DiagnosticStatus(
        level=DiagnosticStatus.OK, name='servo_analysis: predictions',
        hardware_id='servo_analysis', message=message, values=key_values(values))
