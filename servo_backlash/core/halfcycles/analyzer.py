"""Online half-cycle analysis: measured Δ and T/2 beside the paper's prediction (eq. 28).

``HalfCycleAnalyzer`` is fed either exact plant events (``on_event``) or samples
(``on_sample``), plus input and parameter changes. Each closed half cycle comes back as an
``AnalyzedHalfCycle``: the measured half cycle and, for its starting amplitude φ and the current
parameters, the closed-form decrement and half period of eqs. (21)-(28). The analysis node and
the analyze command both use this class unchanged.

Samples go through ``guard.SampleGuard`` (outliers, gaps), then one detector for every
recording (``noisy_extrema.TurningDetector``), or, for exact positions that come with
velocities, the velocity path of ``extrema.SampleExtremumFinder``. What a gap, an extremum
within ``RESOLVED_READINGS`` median intervals of one, a half cycle out of time order and the
load-only path (``observe='load'``: each rest of θo starts at a motor extremum, θm = θo ± α)
mean: docs/verification.md, "Half cycles from noisy samples" and "Outliers and gaps in the
samples".
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math

from servo_backlash.core.halfcycles.halfcycle import (
    Extremum,
    extremum_from_event,
    HalfCycle,
    HalfCycleTracker,
    Restart,
)
from servo_backlash.core.halfcycles.samples.extrema import SampleExtremumFinder
from servo_backlash.core.halfcycles.samples.guard import Gap, Item, Passed, SampleGuard
from servo_backlash.core.halfcycles.samples.noise import NoiseEstimate
from servo_backlash.core.halfcycles.samples.noisy_extrema import Found, TurningDetector
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import Event, EXTREMUM_KINDS, RESTART_KINDS
from servo_backlash.core.theory.transient import half_cycle

__all__ = ['AnalyzedHalfCycle', 'EXACT_SIGMA', 'HalfCycleAnalyzer', 'OBSERVED', 'predict',
           'RESOLVED_READINGS']

OBSERVED = ('motor', 'load')
EXACT_SIGMA = 1e-7  # rad: positions whose noise is found below this count as exact
RESOLVED_READINGS = 2.0  # median sample intervals between an extremum and a gap, at least
_GAPS_KEPT = 1024

Reading = tuple[float, float, float | None]  # θm [rad], θo [rad], θm' [rad/s] of a sample


@dataclass(frozen=True)
class AnalyzedHalfCycle:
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


def predict(params: PlantParams, measured: HalfCycle) -> AnalyzedHalfCycle:
    """Attach the eq. (28) prediction for the half cycle's starting amplitude."""
    nan = math.nan
    if params.backlash_half_width <= 0.0 or not measured.amplitude > 1.0:
        return AnalyzedHalfCycle(measured, nan, nan, 'not_applicable')
    solution = half_cycle(params, measured.amplitude)
    alpha = params.backlash_half_width
    # The measured definition, (|θm3| - α)/(φα - α); it equals eq. (28)'s right-hand side
    # whenever θm3 < 0, i.e. whenever the load overshoots (transient.py documents the rest).
    decrement = nan if solution.next_peak is None else (
        (abs(solution.next_peak) - alpha) / (measured.amplitude * alpha - alpha))
    period = nan if solution.half_period is None else solution.half_period
    return AnalyzedHalfCycle(measured, decrement, period, solution.outcome)


class HalfCycleAnalyzer:
    """Half cycles from events or samples, each with its prediction.

    Args:
        params: the model (needed for α, for the prediction and for the shapes of the fit).
        input_angle: θi at the start [rad].
        noise_level: σ of the position noise [rad]; None: estimated from the data (the count
            of a quantised encoder is always found from the data).
        observe: 'motor' (θm valid) or 'load' (only θo valid: the motor angle may be NaN; each
            half cycle is that of the motor, found from the load's rests; docs/verification.md).

    Samples are used at their own times. Nothing is reported while the first ones are held
    back for the noise estimate (``noise.warmed_up``), then each half cycle a bounded time
    after its end (``noisy_extrema.FIT_SECONDS`` after a reversal, when a stop is declared);
    ``flush`` gives what the end of the data settles. When one sample settles more than one
    half cycle, ``on_sample`` returns the first and the next samples the others. A sample off
    the local motion waits, with those after it, for ``guard.LOOKAHEAD`` more; input changes
    keep their place among the samples.

    Attributes:
        unresolved_turns: extrema dropped next to a gap; ``disordered_turns``: half cycles
            dropped for ending before they start.
    """

    def __init__(self, params: PlantParams, input_angle: float = 0.0,
                 noise_level: float | None = None, observe: str = 'motor') -> None:
        if observe not in OBSERVED:
            raise ValueError(f'observe must be one of {", ".join(OBSERVED)}, got {observe!r}')
        if noise_level is not None and not (
                isinstance(noise_level, (int, float)) and not isinstance(noise_level, bool)
                and math.isfinite(noise_level) and noise_level >= 0.0):
            raise ValueError(f'noise_level must be finite and >= 0 rad, got {noise_level!r}')
        self.params = params
        self.input_angle = input_angle
        self.noise_level = None if noise_level is None else float(noise_level)
        self.observe = observe
        self._tracker = HalfCycleTracker(params.backlash_half_width, params.input_offset)
        self._queue: deque[AnalyzedHalfCycle] = deque()
        self._guard: SampleGuard[Reading] = SampleGuard(self.noise_level)
        self._gap_list: deque[Gap] = deque(maxlen=_GAPS_KEPT)
        self._shared_noise: NoiseEstimate | None = None
        self._latest_input = input_angle  # θi of the last set_input, the guard may hold it
        self.unresolved_turns = 0
        self.disordered_turns = 0
        self._new_detectors()

    def _new_detectors(self) -> None:
        self._finder = SampleExtremumFinder()
        self._detector = TurningDetector(
            self.params, self.noise_level, self.observe == 'load', self.input_angle)
        self._emit_input = self.input_angle  # θi of the turns the detector is settling
        self._held: list[tuple[float, float, float, float | None] | Restart] | None = []
        self._with_velocity = False

    @property
    def noise(self) -> NoiseEstimate | None:
        """The noise the sample path uses (None before it is known)."""
        return self._detector.noise

    @property
    def gaps(self) -> int:
        """Gaps found in the samples (intervals over 5 running median intervals)."""
        return self._guard.gaps

    @property
    def longest_gap(self) -> float:
        """The longest gap [s] (0 if none)."""
        return self._guard.longest_gap

    @property
    def rejected_samples(self) -> int:
        """Samples rejected as outliers (encoder glitches)."""
        return self._guard.rejected

    def set_params(self, params: PlantParams) -> None:
        """New parameters: the chain restarts (a half cycle never spans two models)."""
        self._take(self._guard.flush())
        self._queue.extend(self._settle(self._flush_samples()))
        self.params = params
        self._tracker.restart(params.backlash_half_width, params.input_offset)
        self._new_detectors()

    def set_input(self, input_angle: float) -> None:
        """An input change: the chain restarts (after the samples given so far)."""
        self._latest_input = input_angle
        self._take(self._guard.mark(input_angle))

    def break_chain(self) -> None:
        """A gap in the data (e.g. the plant restarted): the chain restarts."""
        self._take(self._guard.mark(self._latest_input))

    def _take(self, items: list[Item[Reading]]) -> None:
        """What the guard lets through: samples, gaps and restarts, in order."""
        for item in items:
            if isinstance(item, Passed):
                motor, load, velocity = item.payload
                self._on_reading(item.time, motor, load, velocity)
                self._share_noise()
            elif isinstance(item, Gap):
                self._gap_list.append(item)
                self._detector.resume(item.end)
            else:
                self.input_angle = item.input_angle
                self._restart()

    def _restart(self) -> None:
        if self._held is not None:
            self._held.append(Restart(self.input_angle))
        if self._with_velocity:
            self._finder.restart()
            self._tracker.restart(self.params.backlash_half_width)
        else:
            self._queue.extend(self._settle(self._detector.restart(self.input_angle)))

    def _share_noise(self) -> None:
        noise = self._detector.noise
        if noise is not self._shared_noise and noise is not None:
            self._shared_noise = noise  # the detector's, from the accepted samples
            self._guard.use_noise(noise)

    def on_event(self, event: Event) -> AnalyzedHalfCycle | None:
        """An exact plant event; returns the half cycle it closes, if any."""
        if event.kind in RESTART_KINDS:
            self.input_angle = event.state.input_angle
            self._tracker.restart(self.params.backlash_half_width)
            self._finder.restart()
            return None
        if event.kind not in EXTREMUM_KINDS:
            return None
        return self._close(self._tracker.feed(extremum_from_event(event)))

    def on_sample(
            self, time: float, motor_angle: float, load_angle: float,
            motor_velocity: float | None = None) -> AnalyzedHalfCycle | None:
        """A sample (θi is the last input set); returns a half cycle it settles, if any.

        Velocities are used only with exact positions (a noise level of 0, given or found:
        no count and σ <= ``EXACT_SIGMA``) and the motor observed; else positions alone.
        """
        angle = load_angle if self.observe == 'load' else motor_angle
        if self._guard.take(time, angle):
            self._on_reading(time, motor_angle, load_angle, motor_velocity)
            self._share_noise()
        else:
            self._take(self._guard.hold(
                time, angle, (motor_angle, load_angle, motor_velocity)))
        return self._queue.popleft() if self._queue else None

    def _on_reading(self, time: float, motor_angle: float, load_angle: float,
                    motor_velocity: float | None) -> None:
        if self._with_velocity:
            extremum = self._finder.feed(
                time, motor_angle, load_angle, self.input_angle, motor_velocity)
            if extremum is not None:
                self._queue.extend(self._pair(extremum))
            return
        pair = (load_angle, motor_angle) if self.observe == 'load' else (motor_angle, load_angle)
        found = self._detector.feed(time, *pair)
        if self._held is not None:
            self._held.append((time, motor_angle, load_angle, motor_velocity))
            if self._detector.noise is not None:
                self._decide()
                if self._with_velocity:
                    return
        if found:
            self._queue.extend(self._settle(found))

    def flush(self) -> list[AnalyzedHalfCycle]:
        """End of the data: every half cycle still waiting (a last reversal, a final stop)."""
        self._take(self._guard.flush())
        found = list(self._queue)
        self._queue.clear()
        return found + self._settle(self._flush_samples())

    def _flush_samples(self) -> Found:
        if self._with_velocity:
            return []
        found = self._detector.flush()
        if self._held is not None:
            self._decide()
        return [] if self._with_velocity else found

    def _decide(self) -> None:
        """The noise is known: keep the position path, or run the held samples again through
        the velocity path (exact positions with velocities)."""
        held, self._held = self._held, None
        noise = self._detector.noise
        assert held is not None and noise is not None
        samples = [item for item in held if not isinstance(item, Restart)]
        if not (self.observe == 'motor' and noise.quantum == 0.0
                and noise.sigma <= EXACT_SIGMA and samples
                and all(v is not None and math.isfinite(v) for *_, v in samples)):
            return
        self._with_velocity = True
        self._tracker.restart(self.params.backlash_half_width)
        self._queue.clear()
        input_angle = self._emit_input
        for item in held:
            if isinstance(item, Restart):
                input_angle = item.input_angle
                self._finder.restart()
                self._tracker.restart(self.params.backlash_half_width)
                continue
            time, motor, load, velocity = item
            extremum = self._finder.feed(time, motor, load, input_angle, velocity)
            if extremum is not None:
                self._queue.extend(self._pair(extremum))

    def _settle(self, found: Found) -> list[AnalyzedHalfCycle]:
        out: list[AnalyzedHalfCycle] = []
        alpha = self.params.backlash_half_width
        for item in found:
            if isinstance(item, Restart):
                self._emit_input = item.input_angle
                self._tracker.restart(alpha)
                continue
            # the load's rest starts at the motor's extremum, θm = θo ± α (eq. 3)
            angles = ((item.angle + item.sign * alpha, item.angle) if self.observe == 'load'
                      else (item.angle, item.other))
            out += self._pair(Extremum(item.time, *angles, self._emit_input, final=item.stop))
        return out

    def _pair(self, extremum: Extremum) -> list[AnalyzedHalfCycle]:
        alpha = self.params.backlash_half_width
        if self._near_gap(extremum.time):
            self.unresolved_turns += 1
            self._tracker.restart(alpha)
            return []
        closed = self._close(self._tracker.feed(extremum))
        if closed is not None and not closed.measured.t_end > closed.measured.t_start:
            self.disordered_turns += 1
            self._tracker.restart(alpha)
            return []
        return [] if closed is None else [closed]

    def _near_gap(self, time: float) -> bool:
        """Whether a gap comes within ``RESOLVED_READINGS`` median intervals of ``time`` [s]."""
        interval = self._guard.median_interval
        reach = RESOLVED_READINGS * interval if math.isfinite(interval) else 0.0
        for gap in reversed(self._gap_list):
            if gap.end <= time - reach:
                return False  # the gaps are in time order
            if gap.start < time + reach:
                return True
        return False

    def _close(self, measured: HalfCycle | None) -> AnalyzedHalfCycle | None:
        return None if measured is None else predict(self.params, measured)
