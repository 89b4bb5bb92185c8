"""Half cycles of the transient: from one motor extremum to the next (eqs. 15-28).

A half cycle starts at an extremum of θm (a velocity zero) and ends at the next one. Its
measured half-period decrement follows eq. (28), with the angles taken about the input θi:

    φ = |θm,start - θi| / α                                  (starting amplitude, eq. 28)
    Δ = (|θm,end - θi| - α) / (|θm,start - θi| - α)           (half-period decrement)
    T/2 = t_end - t_start                                     (half period)

Without backlash (α = 0) the amplitude is |θm,start - θi| in radians and Δ is the plain ratio
|θm,end - θi| / |θm,start - θi|. With a drive offset θ_d (``PlantParams.input_offset``) the
equilibrium is θi + θ_d and every θi above reads θi + θ_d; the extrema and half cycles keep θi
as commanded. A change of input or of parameters restarts the chain: the extremum before it
does not pair with the one after it. ``HalfCycleTracker`` is the online form (one extremum at a
time); ``half_cycles_from_events`` runs it over an exact event log.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
import math

from servo_backlash.core.model.plant import Event, EventKind, EXTREMUM_KINDS, RESTART_KINDS

__all__ = ['Extremum', 'HalfCycle', 'HalfCycleTracker', 'half_cycles_from_events', 'Restart']


@dataclass(frozen=True)
class Extremum:
    """A motor extremum: time [s], θm [rad], θo [rad], θi [rad]; ``final`` if the motor stuck."""

    time: float
    motor_angle: float
    load_angle: float
    input_angle: float
    final: bool = False


@dataclass(frozen=True)
class Restart:
    """A restart of the chain (an input change to θi = ``input_angle`` [rad]), kept at its
    place in a stream of readings or turns."""

    input_angle: float


@dataclass(frozen=True)
class HalfCycle:
    """One half cycle between two motor extrema.

    Attributes:
        t_start, t_end: times of the two extrema [s].
        input_angle: θi during the half cycle [rad].
        motor_start, motor_end: θm at the two extrema [rad].
        load_start, load_end: θo at the two extrema [rad].
        amplitude: φ = |θm,start - θi|/α [-] (|θm,start - θi| [rad] when α = 0).
        decrement: Δ of eq. (28) [-] (plain amplitude ratio when α = 0).
        half_period: T/2 = t_end - t_start [s].
        final: the half cycle ends with the motor stuck.
    """

    t_start: float
    t_end: float
    input_angle: float
    motor_start: float
    motor_end: float
    load_start: float
    load_end: float
    amplitude: float
    decrement: float
    half_period: float
    final: bool

    def as_dict(self) -> dict[str, float | bool]:
        return dict(self.__dict__)


def make_half_cycle(start: Extremum, end: Extremum, backlash_half_width: float,
                    input_offset: float = 0.0) -> HalfCycle:
    """The half cycle from ``start`` to ``end``, both about the equilibrium
    start.input_angle + ``input_offset`` (θi + θ_d [rad])."""
    alpha = backlash_half_width
    equilibrium = start.input_angle + input_offset
    dev_start = abs(start.motor_angle - equilibrium)
    dev_end = abs(end.motor_angle - equilibrium)
    if alpha > 0.0:
        amplitude = dev_start / alpha
        denom = dev_start - alpha
        decrement = (dev_end - alpha) / denom if denom != 0.0 else math.nan
    else:
        amplitude = dev_start
        decrement = dev_end / dev_start if dev_start != 0.0 else math.nan
    return HalfCycle(
        t_start=start.time, t_end=end.time, input_angle=start.input_angle,
        motor_start=start.motor_angle, motor_end=end.motor_angle,
        load_start=start.load_angle, load_end=end.load_angle,
        amplitude=amplitude, decrement=decrement, half_period=end.time - start.time,
        final=end.final)


class HalfCycleTracker:
    """Online pairing of consecutive extrema into half cycles.

    Args:
        backlash_half_width: α [rad] used for φ and Δ.
        input_offset: θ_d [rad]: the amplitudes are taken about θi + θ_d.
    """

    def __init__(self, backlash_half_width: float, input_offset: float = 0.0) -> None:
        self.backlash_half_width = backlash_half_width
        self.input_offset = input_offset
        self._last: Extremum | None = None

    def restart(self, backlash_half_width: float | None = None,
                input_offset: float | None = None) -> None:
        """Break the chain (an input or parameter change); optionally a new α and θ_d."""
        if backlash_half_width is not None:
            self.backlash_half_width = backlash_half_width
        if input_offset is not None:
            self.input_offset = input_offset
        self._last = None

    def feed(self, extremum: Extremum) -> HalfCycle | None:
        """Add the next extremum; returns the half cycle it closes, if any."""
        previous, self._last = self._last, (None if extremum.final else extremum)
        if previous is None or previous.input_angle != extremum.input_angle:
            return None
        return make_half_cycle(previous, extremum, self.backlash_half_width, self.input_offset)


def extremum_from_event(event: Event) -> Extremum:
    state = event.state
    return Extremum(
        event.time, state.motor_angle, state.load_angle, state.input_angle,
        final=event.kind is EventKind.STICK)


def half_cycles_from_events(
        events: Iterable[Event], backlash_half_width: float,
        input_offset: float = 0.0) -> list[HalfCycle]:
    """Every half cycle of an exact event log (restarting at input/parameter changes), the
    amplitudes about θi + ``input_offset``."""
    tracker = HalfCycleTracker(backlash_half_width, input_offset)
    cycles = []
    for event in events:
        if event.kind in RESTART_KINDS:
            tracker.restart()
        elif event.kind in EXTREMUM_KINDS:
            cycle = tracker.feed(extremum_from_event(event))
            if cycle is not None:
                cycles.append(cycle)
    return cycles
