"""Online half-cycle analysis: measured Δ and T/2 beside the paper's prediction (eq. 28).

``HalfCycleAnalyzer`` is fed either exact plant events (``on_event``) or samples
(``on_sample``, extrema found by ``SampleExtremumFinder``), plus input and parameter changes.
Each closed half cycle comes back as an ``AnalysedHalfCycle``: the measured half cycle and, for
its starting amplitude φ and the current parameters, the closed-form decrement and half period
of eqs. (21)-(28). The analysis node and the replay command both use this class unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from servo_backlash.core.extrema import SampleExtremumFinder
from servo_backlash.core.halfcycles import (
    extremum_from_event,
    HalfCycle,
    HalfCycleTracker,
)
from servo_backlash.core.params import PlantParams
from servo_backlash.core.plant import Event, EventKind, EXTREMUM_KINDS
from servo_backlash.core.transient import half_cycle

__all__ = ['AnalysedHalfCycle', 'HalfCycleAnalyzer', 'predict']

_RESTARTS = frozenset({EventKind.INPUT_CHANGE, EventKind.PARAMETER_CHANGE, EventKind.RESET})


@dataclass(frozen=True)
class AnalysedHalfCycle:
    """A measured half cycle with the closed-form prediction for its starting amplitude.

    Attributes:
        measured: the half cycle (times, angles, φ, Δ, T/2).
        predicted_decrement: Δ of eq. (28) for φ = measured.amplitude [-] (NaN if none).
        predicted_half_period: T/2 = t2 + t3 of eqs. (21)-(25) [s] (NaN if none).
        outcome: the closed form's outcome ('oscillates', 'sticks', 'no_overshoot',
            'overdamped') or 'not_applicable' (no backlash, or φ <= 1).
    """

    measured: HalfCycle
    predicted_decrement: float
    predicted_half_period: float
    outcome: str

    @property
    def decrement_error(self) -> float:
        """Measured minus predicted Δ [-]."""
        return self.measured.decrement - self.predicted_decrement

    @property
    def half_period_error(self) -> float:
        """Measured minus predicted T/2 [s]."""
        return self.measured.half_period - self.predicted_half_period

    def as_dict(self) -> dict[str, object]:
        m = self.measured
        return {
            't_start': m.t_start, 't_end': m.t_end, 'input_angle': m.input_angle,
            'amplitude': m.amplitude, 'decrement': m.decrement, 'half_period': m.half_period,
            'predicted_decrement': self.predicted_decrement,
            'predicted_half_period': self.predicted_half_period,
            'decrement_error': self.decrement_error,
            'half_period_error': self.half_period_error,
            'outcome': self.outcome, 'final': m.final,
        }


def predict(params: PlantParams, measured: HalfCycle) -> AnalysedHalfCycle:
    """Attach the eq. (28) prediction for the half cycle's starting amplitude."""
    nan = math.nan
    if params.backlash_half_width <= 0.0 or not measured.amplitude > 1.0:
        return AnalysedHalfCycle(measured, nan, nan, 'not_applicable')
    solution = half_cycle(params, measured.amplitude)
    alpha = params.backlash_half_width
    # The measured definition, (|θm3| - α)/(φα - α); it equals eq. (28)'s right-hand side
    # whenever θm3 < 0, i.e. whenever the load overshoots (transient.py documents the rest).
    decrement = nan if solution.next_peak is None else (
        (abs(solution.next_peak) - alpha) / (measured.amplitude * alpha - alpha))
    period = nan if solution.half_period is None else solution.half_period
    return AnalysedHalfCycle(measured, decrement, period, solution.outcome)


class HalfCycleAnalyzer:
    """Half cycles from events or samples, each with its prediction.

    Args:
        params: the model (needed for α and for the prediction).
        input_angle: θi at the start [rad].
    """

    def __init__(self, params: PlantParams, input_angle: float = 0.0) -> None:
        self.params = params
        self.input_angle = input_angle
        self._tracker = HalfCycleTracker(params.backlash_half_width)
        self._finder = SampleExtremumFinder()

    def set_params(self, params: PlantParams) -> None:
        """New parameters: the chain restarts (a half cycle never spans two models)."""
        self.params = params
        self._restart()

    def set_input(self, input_angle: float) -> None:
        """An input change: the chain restarts."""
        self.input_angle = input_angle
        self._restart()

    def break_chain(self) -> None:
        """A gap in the data (e.g. the plant restarted): the chain restarts."""
        self._restart()

    def _restart(self) -> None:
        self._tracker.restart(self.params.backlash_half_width)
        self._finder.restart()

    def on_event(self, event: Event) -> AnalysedHalfCycle | None:
        """An exact plant event; returns the half cycle it closes, if any."""
        if event.kind in _RESTARTS:
            self.input_angle = event.state.input_angle
            self._restart()
            return None
        if event.kind not in EXTREMUM_KINDS:
            return None
        return self._close(self._tracker.feed(extremum_from_event(event)))

    def on_sample(
            self, time: float, motor_angle: float, load_angle: float,
            motor_velocity: float | None = None) -> AnalysedHalfCycle | None:
        """A sample (θi is the last input set); returns the half cycle it closes, if any."""
        extremum = self._finder.feed(
            time, motor_angle, load_angle, self.input_angle, motor_velocity)
        if extremum is None:
            return None
        return self._close(self._tracker.feed(extremum))

    def _close(self, measured: HalfCycle | None) -> AnalysedHalfCycle | None:
        return None if measured is None else predict(self.params, measured)
