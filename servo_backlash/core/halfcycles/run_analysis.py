"""Half-cycle analysis of a recorded run (the ``analyze`` command's core, no I/O).

The recorded samples (or the plant's exact events, when the recording has them) go through
the same ``HalfCycleAnalyzer`` as the analysis node. The summary says whether the run ends in
a sustained oscillation (a limit cycle: the last half cycles repeat with Δ ≈ 1) and compares it
with the exact limit cycle of the half-cycle map and with the describing-function prediction,
or else where the motor came to rest and how its steady-state error compares with the
stiction dead band |θe| <= C/K of eq. (4).
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence
from dataclasses import dataclass, replace
import math

import numpy as np
import numpy.typing as npt

from servo_backlash.core.halfcycles.analyzer import AnalyzedHalfCycle, HalfCycleAnalyzer
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import Event, EventKind, EXTREMUM_KINDS, RESTART_KINDS

__all__ = [
    'RunAnalysis', 'LimitCycleSummary', 'RestSummary', 'rest_summary', 'analyze_samples',
    'analyze_events', 'moved_half_cycles',
    'summarize', 'sample_analysis', 'SampleAnalysis',
]

FloatArray = npt.NDArray[np.float64]
SUSTAINED_TOLERANCE = 1e-2  # |Δ - 1| of the last half cycles for "sustained"
SUSTAINED_COUNT = 4


@dataclass(frozen=True)
class LimitCycleSummary:
    """A sustained oscillation at the end of the run.

    Attributes:
        amplitude: mean |θm - (θi + θ_d)| at the last extrema [rad] (θ_d: the model's
            input_offset).
        half_period: mean T/2 of the last half cycles [s].
        exact_amplitude, exact_half_period: the stable fixed point of the half-cycle map
            (eqs. 21-28) [rad], [s]; NaN if there is none.
        df_amplitude, df_half_period: the stable describing-function limit cycle
            (θ̂m = α/n, π/ω) [rad], [s]; NaN if there is none.
    """

    amplitude: float
    half_period: float
    exact_amplitude: float
    exact_half_period: float
    df_amplitude: float
    df_half_period: float


@dataclass(frozen=True)
class RestSummary:
    """Where the motor stopped.

    Attributes:
        time: when it stopped [s]; motor_angle, load_angle: θm, θo at rest [rad];
        input_angle: θi [rad] as commanded (NaN: not known); steady_state_error:
        θi + θ_d - θo [rad], the error about the equilibrium θi + θ_d of the model's
        input_offset θ_d (θe = θi - θo of eq. 2 when θ_d = 0; NaN when θi is not known);
        dead_band: C/K [rad] of the model in force; within_dead_band:
        |θi + θ_d - θo| <= C/K (eq. 4 holds it still); None when θi is not known;
        input_offset: θ_d [rad] of that model.
    """

    time: float
    motor_angle: float
    load_angle: float
    input_angle: float
    steady_state_error: float
    dead_band: float
    within_dead_band: bool | None
    input_offset: float = 0.0  # θ_d [rad] of the model the error is taken with


def rest_summary(params: PlantParams, time: float, motor_angle: float, load_angle: float,
                 input_angle: float) -> RestSummary:
    """The rest at ``time`` [s] of the motor at ``motor_angle`` (load at ``load_angle``)
    under θi = ``input_angle`` [rad] (NaN: not known, and no dead-band claim); the error is
    taken about θi + θ_d (``params.input_offset``)."""
    error = input_angle + params.input_offset - load_angle
    dead_band = params.dead_band
    within = None if math.isnan(error) else bool(
        abs(error) <= dead_band * (1.0 + 1e-9) + 1e-12)
    return RestSummary(time, motor_angle, load_angle, input_angle, error, dead_band, within,
                       params.input_offset)


@dataclass(frozen=True)
class RunAnalysis:
    """Half cycles of a recording and what the run ended in.

    ``params``: the model in force at the end; ``rest``: the final rest; ``rests``: every rest
    after an input change (one per step that came to rest), the final one last.
    """

    params: PlantParams
    source: str
    half_cycles: tuple[AnalyzedHalfCycle, ...]
    limit_cycle: LimitCycleSummary | None
    rest: RestSummary | None
    rests: tuple[RestSummary, ...] = ()

    def summary_dict(self) -> dict[str, object]:
        lc, rest = self.limit_cycle, self.rest
        return {
            'source': self.source, 'params': self.params.as_dict(),
            'half_cycle_count': len(self.half_cycles),
            'sustained_oscillation': lc is not None,
            'limit_cycle': None if lc is None else dict(lc.__dict__),
            'rest': None if rest is None else dict(rest.__dict__),
            'rests': [dict(item.__dict__) for item in self.rests],
        }


def analyze_events(
        params: PlantParams, events: Sequence[tuple[float, Event]],
        models: Sequence[PlantParams] | None = None,
        moves: Sequence[tuple[float, float]] = ()) -> list[AnalyzedHalfCycle]:
    """Half cycles from exact events, each given with the offset [s] that moves its (core)
    time onto the reported time axis; ``models``: the model each event ran under (None:
    ``params`` for all), so each half cycle is judged with the model in force; ``moves``:
    (instant [s on the axis], θi) of input changes that have no event of their own (a
    trajectory's samples), in order: the chain restarts at each, as at an input_change, so
    no half cycle spans one (``moved_half_cycles`` counts those left out)."""
    analyzer = HalfCycleAnalyzer(params)
    found = []
    pending = iter(moves)
    move = next(pending, None)
    for k, (offset, event) in enumerate(events):
        while move is not None and move[0] < offset + event.time:
            # The event the plant left out (an input_change), at its core time.
            at = move[0] - offset
            analyzer.on_event(Event(at, EventKind.INPUT_CHANGE, replace(
                event.state, time=at, input_angle=move[1])))
            move = next(pending, None)
        if models is not None and models[k] != analyzer.params:
            analyzer.set_params(models[k])
        analyzed = analyzer.on_event(event)
        if analyzed is not None:
            found.append(_shift(analyzed, offset))
    return found


def moved_half_cycles(events: Sequence[tuple[float, Event]], moves: Sequence[float]) -> int:
    """How many half cycles the input moves at ``moves`` [s on the axis, sorted] left out:
    successive extrema of one chain (no restart event between them, the first not a stick)
    with a move at or after the first and before the second (as ``analyze_events`` applies
    a move before the events after its instant)."""
    count, last = 0, None
    for offset, event in events:
        at = offset + event.time
        if event.kind in RESTART_KINDS:
            last = None
        elif event.kind in EXTREMUM_KINDS:
            if last is not None and bisect.bisect_left(moves, at) > bisect.bisect_left(
                    moves, last):
                count += 1
            last = None if event.kind is EventKind.STICK else at
    return count


def _shift(analyzed: AnalyzedHalfCycle, offset: float) -> AnalyzedHalfCycle:
    if offset == 0.0:
        return analyzed
    m = analyzed.measured
    return replace(analyzed, measured=replace(
        m, t_start=m.t_start + offset, t_end=m.t_end + offset))


@dataclass(frozen=True)
class SampleAnalysis:
    """Half cycles from samples and the noise the detector worked with.

    Attributes:
        half_cycles: in order.
        noise_sigma: σ [rad] of the position noise (given or estimated); NaN if unknown.
        noise_quantum: the count q [rad] found in the data (0: not quantised); NaN if unknown.
        gaps: intervals with no sample beyond 5x the median interval; longest_gap [s].
        rejected_samples: readings rejected as outliers (encoder glitches).
        unresolved_turns: extrema or stops next to a gap, not reported (their half cycles
            neither).
    """

    half_cycles: tuple[AnalyzedHalfCycle, ...]
    noise_sigma: float
    noise_quantum: float
    gaps: int = 0
    longest_gap: float = 0.0
    rejected_samples: int = 0
    unresolved_turns: int = 0

    def warnings(self) -> tuple[str, ...]:
        """One line for each thing the detector left out."""
        lines = []
        if self.gaps:
            lines.append(f'{self.gaps} gaps in the samples (longest '
                         f'{self.longest_gap * 1e3:.0f} ms); {self.unresolved_turns} extrema '
                         'next to a gap not reported')
        if self.rejected_samples:
            lines.append(f'{self.rejected_samples} samples rejected as outliers (encoder '
                         'glitches)')
        return tuple(lines)


def analyze_samples(
        params: PlantParams, time: FloatArray, motor_angle: FloatArray, load_angle: FloatArray,
        motor_velocity: FloatArray | None, input_time: FloatArray, input_value: FloatArray,
        initial_input: float = 0.0, noise_level: float | None = None,
        observe: str = 'motor') -> list[AnalyzedHalfCycle]:
    """Half cycles from samples (``sample_analysis``'s, as a list)."""
    return list(sample_analysis(
        params, time, motor_angle, load_angle, motor_velocity, input_time, input_value,
        initial_input, noise_level, observe).half_cycles)


def sample_analysis(
        params: PlantParams, time: FloatArray, motor_angle: FloatArray, load_angle: FloatArray,
        motor_velocity: FloatArray | None, input_time: FloatArray, input_value: FloatArray,
        initial_input: float = 0.0, noise_level: float | None = None,
        observe: str = 'motor',
        model_changes: Sequence[tuple[float, PlantParams]] = ()) -> SampleAnalysis:
    """Half cycles from samples; input changes take effect at their times [s], and so do
    ``model_changes`` ((time [s], model in force from then on), in order).

    ``noise_level`` [rad] (None: estimated by the detector) and ``observe`` ('motor', or
    'load' when only θo is valid) go to the sample detector (``HalfCycleAnalyzer``).
    """
    analyzer = HalfCycleAnalyzer(params, initial_input, noise_level=noise_level,
                                 observe=observe)
    found = []
    k_input = 0
    velocity = motor_velocity if motor_velocity is not None and not np.all(
        np.isnan(motor_velocity)) else None
    k_model = 0
    for k in range(time.size):
        t = float(time[k])
        while k_model < len(model_changes) and model_changes[k_model][0] <= t:
            if model_changes[k_model][1] != analyzer.params:
                analyzer.set_params(model_changes[k_model][1])
            k_model += 1
        while k_input < input_time.size and input_time[k_input] <= t:
            value = float(input_value[k_input])
            if math.isfinite(value):
                analyzer.set_input(value)
            k_input += 1
        v = None if velocity is None else float(velocity[k])
        analyzed = analyzer.on_sample(
            t, float(motor_angle[k]), float(load_angle[k]),
            v if v is not None and math.isfinite(v) else None)
        if analyzed is not None:
            found.append(analyzed)
    found.extend(analyzer.flush())
    noise = analyzer.noise
    return SampleAnalysis(
        tuple(found), math.nan if noise is None else float(noise.sigma),
        math.nan if noise is None else float(noise.quantum), analyzer.gaps,
        analyzer.longest_gap, analyzer.rejected_samples, analyzer.unresolved_turns)


def summarize(
        params: PlantParams, source: str, half_cycles: Sequence[AnalyzedHalfCycle],
        final_time: float, final_motor: float, final_load: float, final_input: float,
        at_rest: bool, earlier_rests: Sequence[RestSummary] = (), *,
        rest_params: PlantParams | None = None, moving: bool = False) -> RunAnalysis:
    """The run's ending: a sustained oscillation, a rest position, or neither.

    ``final_time`` [s]: when the motor came to rest if ``at_rest`` (e.g. the first sample of
    the constant tail), else the last sample's time. The rest time reported is the end of the
    final half cycle instead when that half cycle ended in this stop (same θm and θi).
    ``final_input`` NaN: θi is not known (no dead-band claim). ``earlier_rests``: the rests
    of the steps before the last, listed before the final rest in ``rests``.
    ``rest_params``: the model in force at the rest (its dead band; default ``params``).
    Without ``at_rest``, a final half cycle that ended in a stick under the final θi still
    makes a rest, unless ``moving`` (the exact events say the motor moves at the end).
    """
    cycles = tuple(half_cycles)
    limit = _sustained(params, cycles) if not at_rest else None
    rest = None
    last = cycles[-1].measured if cycles else None
    settled = (last is not None and last.final and not moving
               and last.input_angle == final_input)
    if at_rest or settled:
        stopped = last.t_end if (
            last is not None and last.final and last.motor_end == final_motor
            and last.input_angle == final_input) else final_time
        rest = rest_summary(rest_params or params, stopped, final_motor, final_load,
                            final_input)
    rests = (*earlier_rests, *(() if rest is None else (rest,)))
    return RunAnalysis(params, source, cycles, limit, rest, rests)


def _sustained(
        params: PlantParams, cycles: tuple[AnalyzedHalfCycle, ...]) -> LimitCycleSummary | None:
    last = [c.measured for c in cycles[-SUSTAINED_COUNT:]]
    if len(last) < SUSTAINED_COUNT or any(
            c.final or abs(c.decrement - 1.0) > SUSTAINED_TOLERANCE for c in last):
        return None
    offset = params.input_offset
    amplitude = float(np.mean([abs(c.motor_end - (c.input_angle + offset)) for c in last]))
    half_period = float(np.mean([c.half_period for c in last]))
    exact_a = exact_t = df_a = df_t = math.nan
    if params.backlash_half_width > 0.0:
        from servo_backlash.core.theory.describing import describing_limit_cycles
        from servo_backlash.core.theory.limit_cycle import exact_limit_cycles

        stable = [c for c in exact_limit_cycles(params).cycles if c.stable]
        if stable:
            exact_a, exact_t = stable[0].motor_amplitude, stable[0].half_period
        df = [c for c in describing_limit_cycles(params).cycles if c.stable]
        if df:
            df_a, df_t = df[0].motor_amplitude, math.pi / df[0].frequency
    return LimitCycleSummary(amplitude, half_period, exact_a, exact_t, df_a, df_t)
