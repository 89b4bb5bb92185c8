"""The servo of eqs. (1)-(4) as an exact hybrid system: ``Plant.advance(t)`` and friends.

The plant moves from one closed-form piece (``closed_form.py``) to the next at events located
to rounding error; the transitions are those of ``kernel.py`` (its plain-Python build, listed
there). ``Plant`` holds their state vector, places a user-given state into the gap, and turns
event rows into ``Event``. Every piece keeps its own origin, so the state at a time does not
depend on how the interval up to it was cut into ``advance`` calls.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import Enum
import math

import numpy as np
import numpy.typing as npt

from servo_backlash.core.model import kernel
from servo_backlash.core.model.params import check_finite, PlantParams

__all__ = ['MotorMode', 'Coupling', 'EventKind', 'PlantState', 'Event', 'Plant', 'motor_mode',
           'side_coupling', 'event_from_row', 'EXTREMUM_KINDS', 'RESTART_KINDS']

FloatArray = npt.NDArray[np.float64]
Times = float | FloatArray

# Relative tolerance for "the motor is at the side of the gap" in a user-given state.
_SIDE_RTOL = 64 * 2.0 ** -52


class MotorMode(str, Enum):
    """Motor friction state of eq. (4)."""

    FORWARD = 'forward'
    BACKWARD = 'backward'
    STUCK = 'stuck'


class Coupling(str, Enum):
    """Backlash state of eq. (3).

    PUSHING_UP: engaged on the upper side, θo = θm - α (the load follows a forward motor).
    PUSHING_DOWN: engaged on the lower side, θo = θm + α. A stuck motor keeps its side.
    GAP: |θm - θo| < α (or the motor is moving away from the side it touched); the load rests.
    """

    PUSHING_UP = 'pushing_up'
    PUSHING_DOWN = 'pushing_down'
    GAP = 'gap'


class EventKind(str, Enum):
    REVERSAL = 'reversal'          # velocity zero, the motor turns back (an extremum of θm)
    STICK = 'stick'                # velocity zero, the motor stays (extremum and final stop)
    BREAKAWAY = 'breakaway'        # a stuck motor starts to move
    CONTACT = 'contact'            # the motor reaches the far side of the gap
    SEPARATION = 'separation'      # the motor leaves the side it was pushing
    INPUT_CHANGE = 'input_change'  # θi set
    PARAMETER_CHANGE = 'parameter_change'
    RESET = 'reset'


EXTREMUM_KINDS = frozenset({EventKind.REVERSAL, EventKind.STICK})
# Events after which the motion starts afresh from the state at that instant.
RESTART_KINDS = frozenset({EventKind.INPUT_CHANGE, EventKind.PARAMETER_CHANGE, EventKind.RESET})
# The kinds by their codes in kernel.py's event rows.
_KIND_OF_CODE = tuple(EventKind(name) for name in kernel.EVENT_KIND_NAMES)


@dataclass(frozen=True)
class PlantState:
    """The full state at one instant: t [s], θm [rad], θm' [rad/s], θo [rad], θi [rad], the
    friction state (eq. 4) and the backlash state (eq. 3)."""

    time: float = 0.0
    motor_angle: float = 0.0
    motor_velocity: float = 0.0
    load_angle: float = 0.0
    input_angle: float = 0.0
    motor_mode: MotorMode = MotorMode.STUCK
    coupling: Coupling = Coupling.GAP

    @property
    def load_velocity(self) -> float:
        """θo' [rad/s]: the motor's velocity while pushing, else 0."""
        pushing = (
            (self.coupling is Coupling.PUSHING_UP and self.motor_mode is MotorMode.FORWARD)
            or (self.coupling is Coupling.PUSHING_DOWN and self.motor_mode is MotorMode.BACKWARD))
        return self.motor_velocity if pushing else 0.0

    @property
    def error(self) -> float:
        """θe = θi - θo [rad] (eq. 2)."""
        return self.input_angle - self.load_angle


@dataclass(frozen=True)
class Event:
    """One exact event: its time [s], kind, and the state just after it."""

    time: float
    kind: EventKind
    state: PlantState


def motor_mode(direction: float) -> MotorMode:
    """The friction state of a motor moving in ``direction`` (s: +1, -1, or 0 when stuck)."""
    if direction > 0:
        return MotorMode.FORWARD
    return MotorMode.BACKWARD if direction < 0 else MotorMode.STUCK


def side_coupling(side: float) -> Coupling:
    """The backlash state of a motor touching ``side`` of the gap (+1, -1, or 0 inside)."""
    if side > 0:
        return Coupling.PUSHING_UP
    return Coupling.PUSHING_DOWN if side < 0 else Coupling.GAP


def _into_gap(motor: float, load: float, alpha: float) -> float:
    """θo [rad], moved to the nearest side of the gap if it lies outside (the smallest change
    consistent with eq. 3)."""
    offset = motor - load
    return motor - math.copysign(alpha, offset) if abs(offset) > alpha else load


def event_from_row(row: tuple[float, ...] | list[float]) -> Event:
    """An event row of kernel.py (time, kind code, θm, θm', θo, θi, direction, side) as an
    ``Event``."""
    time, code, theta, omega, load, value, direction, side = row
    return Event(time, _KIND_OF_CODE[int(code)], PlantState(
        time, theta, omega, load, value, motor_mode(direction), side_coupling(side)))


class Plant:
    """The servo of eqs. (1)-(4), integrated exactly.

    Args:
        params: the model constants.
        state: the initial state (default: everything at rest at 0). Its motor_mode and coupling
            are derived from the angles and velocity: a motor at rest sticks or breaks away by
            eq. (4), a moving one pushes the load if it touches the side it moves towards.
    """

    def __init__(self, params: PlantParams, state: PlantState | None = None) -> None:
        self._params = params
        self._p = kernel.param_vector(params)
        self._initial = state if state is not None else PlantState()
        # kernel.py's state vector; its event rows not yet turned into Event; the log.
        self._st = [0.0] * kernel.STATE_SIZE
        self._rows: list[tuple[float, ...]] = []
        self._counts: list[float] = [0, 0, math.inf]
        self._events: list[Event] = []
        self._start(self._initial)

    # --- public interface -------------------------------------------------------------------
    @property
    def params(self) -> PlantParams:
        return self._params

    @property
    def time(self) -> float:
        return self._st[kernel.TIME]

    @property
    def events(self) -> list[Event]:
        """Every event logged (since the last ``pop_events``), in order."""
        if self._rows:
            self._events.extend(event_from_row(row) for row in self._rows)
            self._rows.clear()
        return self._events

    @property
    def next_event_time(self) -> float:
        """Absolute time of the next event of the current piece [s] (inf if none)."""
        return kernel.event_time(self._st)

    @property
    def state(self) -> PlantState:
        return self.state_at(self._st[kernel.TIME])

    def state_at(self, time: float) -> PlantState:
        """State at ``time`` within the current piece (``time`` <= next_event_time)."""
        st = self._st
        theta, omega = kernel.piece_state(st, time - st[kernel.T0])
        side = st[kernel.SIDE]
        load = theta - side * self._p[kernel.P_ALPHA] if side else st[kernel.LOAD]
        return PlantState(time, theta, omega, load, st[kernel.INPUT],
                          motor_mode(st[kernel.DIRECTION]), side_coupling(side))

    def sample(self, times: Times) -> tuple[Times, Times, Times]:
        """(θm, θm', θo) at ``times`` [s] inside the current piece (a float, or an ascending
        array)."""
        if not isinstance(times, np.ndarray):
            state = self.state_at(float(times))
            return state.motor_angle, state.motor_velocity, state.load_angle
        motor, velocity, load = (np.empty(times.size) for _ in range(3))
        self.sample_into(times, motor, velocity, load)
        return motor, velocity, load

    def sample_into(self, times: FloatArray, motor: FloatArray, velocity: FloatArray,
                    load: FloatArray, uniform: bool = False) -> None:
        """(θm, θm', θo) at ``times`` (ascending; ``uniform``: equally spaced up to rounding,
        as a sample grid) inside the current piece, written into the arrays ``motor``,
        ``velocity`` and ``load`` (as long as ``times``)."""
        kernel.sample(self._st, self._p, times, 0, times.size, uniform, np.empty(times.size),
                      motor, velocity, load)

    @property
    def input_angle(self) -> float:
        """θi [rad] now."""
        return self._st[kernel.INPUT]

    def machine_state(self) -> list[float]:
        """A copy of kernel.py's state vector (for ``kernel.run_schedule`` from this state)."""
        return list(self._st)

    def advance(self, to_time: float) -> PlantState:
        """Integrate exactly up to ``to_time`` [s], handling every event on the way; the state
        then."""
        self.run_until(to_time)
        return self.state

    def run_until(self, to_time: float) -> None:
        """``advance`` without building the state (the plant node's hot path)."""
        to_time = check_finite('time', to_time)
        st = self._st
        if to_time < st[kernel.TIME]:
            raise ValueError(
                f'time must not go backwards: {to_time!r} < {st[kernel.TIME]!r}')
        if kernel.run_until(st, self._p, self._rows, self._counts, to_time) != kernel.OK:
            raise RuntimeError(
                f'event cascade at t = {st[kernel.T0] + st[kernel.EVENT_TAU]!r}: state {st!r}')

    def set_input(self, input_angle: float) -> None:
        """Set θi [rad] from the current time on (advance to the instant first)."""
        self._st[kernel.INPUT] = check_finite('input_angle', input_angle)
        kernel.restart(self._st, self._p, self._rows, self._counts, kernel.K_INPUT_CHANGE)

    def set_params(self, params: PlantParams) -> None:
        """Change the constants at the current time. θm and θm' never jump; θo is kept unless
        it lies outside the new gap, then it moves to the nearest side (the smallest change
        consistent with eq. 3)."""
        state = self.state
        load = _into_gap(state.motor_angle, state.load_angle, params.backlash_half_width)
        self._params = params
        self._p = kernel.param_vector(params)
        st = self._st
        st[kernel.LOAD] = load
        st[kernel.SIDE] = self._touching_side(state.motor_angle, load, st[kernel.DIRECTION])
        kernel.restart(st, self._p, self._rows, self._counts, kernel.K_PARAMETER_CHANGE)

    def reset(self, state: PlantState | None = None, time: float | None = None) -> None:
        """Back to ``state``, by default to the initial state at ``time`` [s] (default: the
        current time; may be earlier). The initial state's θo moves to the nearest side of
        the gap if the current α no longer holds it (``set_params``' rule)."""
        if state is None:
            initial = self._initial
            state = replace(initial, time=self.time if time is None else time,
                            load_angle=_into_gap(initial.motor_angle, initial.load_angle,
                                                 self._params.backlash_half_width))
        self._start(state, kernel.K_RESET)

    def pop_events(self) -> list[Event]:
        """The events logged since the last call, removed from the log."""
        events = self.events
        self._events = []
        return events

    def drive(self) -> float:
        """K*(θi + θ_d - θo) [rad/s]: the drive of eq. (1) at the current time (K*θe plus the
        constant drive K*θ_d of ``PlantParams.input_offset``)."""
        st = self._st
        load = st[kernel.LOAD]
        if st[kernel.SIDE]:
            theta, _ = kernel.piece_state(st, st[kernel.TIME] - st[kernel.T0])
            load = theta - st[kernel.SIDE] * self._p[kernel.P_ALPHA]
        return self._params.velocity_constant * (
            st[kernel.INPUT] + self._params.input_offset - load)

    def friction(self) -> float:
        """F of eq. (4) at the current time [rad/s]: ±C while moving, the balancing value
        (= K*θe, |F| <= C) while stuck."""
        direction = self._st[kernel.DIRECTION]
        return direction * self._params.coulomb_friction if direction else self.drive()

    # --- internals --------------------------------------------------------------------------
    def _start(self, state: PlantState, kind: int = kernel.NO_LOG) -> None:
        time = check_finite('time', state.time)
        theta = check_finite('motor_angle', state.motor_angle)
        omega = check_finite('motor_velocity', state.motor_velocity)
        load = check_finite('load_angle', state.load_angle)
        value = check_finite('input_angle', state.input_angle)
        alpha = self._params.backlash_half_width
        if abs(theta - load) > alpha * (1.0 + _SIDE_RTOL) + _SIDE_RTOL * abs(theta):
            raise ValueError(
                f'|motor_angle - load_angle| = {abs(theta - load)!r} exceeds the backlash '
                f'half-width {alpha!r}')
        direction = 0 if omega == 0.0 else (1 if omega > 0.0 else -1)
        side = self._touching_side(theta, load, direction)
        st = self._st
        st[kernel.TIME], st[kernel.INPUT], st[kernel.SIDE] = time, value, side
        st[kernel.LOAD] = theta - side * alpha if side else load
        kernel.stick(st, theta)
        kernel.begin(st, self._p, self._rows, self._counts, theta, omega, kind)

    def _touching_side(self, theta: float, load: float, direction: float) -> int:
        """+1/-1 if the motor touches that side of the gap (and may push it), else 0."""
        alpha = self._params.backlash_half_width
        if alpha == 0.0:
            return int(direction) if direction else 1
        tol = _SIDE_RTOL * max(alpha, abs(theta), abs(load))
        for side in (1, -1):
            if abs(theta - load - side * alpha) <= tol and direction in (0, side):
                return side
        return 0
