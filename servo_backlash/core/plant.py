"""The servo of eqs. (1)-(4) as an exact hybrid system: ``Plant.advance(t)`` and friends.

The plant moves from one closed-form piece (``pieces.py``) to the next at events located to
rounding error: a velocity zero (the motor stops: it sticks if |K*θe| <= C, eq. 4, else it
reverses), the motor reaching the far side of the gap (contact, eq. 3), contact lost when the
velocity reverses (separation), and input or parameter changes (breakaway when |K*θe| > C).

Every piece keeps its own origin, so the state at a time does not depend on how the interval up
to it was cut into ``advance`` calls.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import Enum
import math

import numpy as np

from servo_backlash.core.params import check_finite, PlantParams
from servo_backlash.core.pieces import (
    CONTACT,
    ContactPiece,
    GapPiece,
    Piece,
    StuckPiece,
    Times,
    VELOCITY_ZERO,
)

__all__ = ['MotorMode', 'Coupling', 'EventKind', 'PlantState', 'Event', 'Plant', 'motor_mode',
           'side_coupling']

# Relative tolerance for "the motor is at the side of the gap" in a user-given state.
_SIDE_RTOL = 64 * 2.0 ** -52
_MAX_EVENTS_AT_ONE_INSTANT = 64
_SCALAR_SAMPLES = 16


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


@dataclass(frozen=True)
class PlantState:
    """The full state at one instant.

    Attributes:
        time: t [s].
        motor_angle: θm [rad].
        motor_velocity: θm' [rad/s].
        load_angle: θo [rad].
        input_angle: θi [rad].
        motor_mode: friction state (eq. 4).
        coupling: backlash state (eq. 3).
    """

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


def _side(coupling: Coupling) -> int:
    return {Coupling.PUSHING_UP: 1, Coupling.PUSHING_DOWN: -1, Coupling.GAP: 0}[coupling]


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
        self._initial = state if state is not None else PlantState()
        self.events: list[Event] = []
        self._time = 0.0
        self._input = 0.0
        self._load = 0.0  # θo while in the gap (in contact it follows θm)
        self._side = 0  # +1/-1: the side of the gap the motor touches, 0: inside the gap
        self._piece: Piece = StuckPiece(0.0, 0.0, 0.0, 0)
        self._start(self._initial)

    # --- public interface -------------------------------------------------------------------
    @property
    def params(self) -> PlantParams:
        return self._params

    @property
    def time(self) -> float:
        return self._time

    @property
    def next_event_time(self) -> float:
        """Absolute time of the next event of the current piece [s] (inf if none)."""
        return self._piece.event_time

    @property
    def state(self) -> PlantState:
        return self.state_at(self._time)

    def state_at(self, time: float) -> PlantState:
        """State at ``time`` within the current piece (``time`` <= next_event_time)."""
        theta, omega = self._piece.evaluate(time - self._piece.t0)
        return self._make_state(time, float(theta), float(omega))

    def sample(self, times: Times) -> tuple[Times, Times, Times]:
        """(θm, θm', θo) at ``times`` inside the current piece, vectorised over an array."""
        piece = self._piece
        offset = self._side * self._params.backlash_half_width
        theta: Times
        omega: Times
        if isinstance(times, np.ndarray) and times.size <= _SCALAR_SAMPLES:
            # numpy's per-call overhead dominates for a few samples: evaluate one by one.
            pairs = [piece.evaluate(float(t) - piece.t0) for t in times]
            theta = np.array([p[0] for p in pairs], dtype=float)
            omega = np.array([p[1] for p in pairs], dtype=float)
        else:
            theta, omega = piece.evaluate(times - piece.t0)
        load = theta - offset if self._side else theta * 0.0 + self._load
        return theta, omega, load

    def sample_into(self, times: Times, motor: Times, velocity: Times, load: Times,
                    uniform: bool = False) -> None:
        """``sample`` written into the arrays ``motor``, ``velocity`` and ``load`` (as long as
        ``times``, ascending; ``uniform``: equally spaced up to rounding, as a sample grid)."""
        assert isinstance(times, np.ndarray)
        assert isinstance(motor, np.ndarray) and isinstance(velocity, np.ndarray)
        assert isinstance(load, np.ndarray)
        piece = self._piece
        if times.size <= _SCALAR_SAMPLES:
            for k, t in enumerate(times.tolist()):
                motor[k], velocity[k] = piece.evaluate(t - piece.t0)
        else:
            np.subtract(times, piece.t0, out=load)  # τ, before load is due
            piece.fill(load, motor, velocity, uniform)
        if self._side:
            np.subtract(motor, self._side * self._params.backlash_half_width, out=load)
        else:
            load.fill(self._load)

    @property
    def input_angle(self) -> float:
        """θi [rad] now."""
        return self._input

    def hybrid_state(self) -> tuple[Piece, float, int]:
        """What the plant holds beyond ``state``, for the compiled engine (kernel.py): the
        current closed-form piece, θo [rad] as kept while in the gap, and the side of the gap
        the motor touches (+1 upper, -1 lower, 0 inside)."""
        return self._piece, self._load, self._side

    def advance(self, to_time: float) -> PlantState:
        """Integrate exactly up to ``to_time`` [s], handling every event on the way; the state
        then."""
        self.run_until(to_time)
        return self.state

    def run_until(self, to_time: float) -> None:
        """``advance`` without building the state (the plant node's hot path)."""
        to_time = check_finite('time', to_time)
        if to_time < self._time:
            raise ValueError(f'time must not go backwards: {to_time!r} < {self._time!r}')
        same_instant = 0
        while self._piece.has_event_by(to_time):
            event_time = self._piece.event_time
            same_instant = same_instant + 1 if event_time == self._time else 0
            if same_instant > _MAX_EVENTS_AT_ONE_INSTANT:
                raise RuntimeError(f'event cascade at t = {event_time!r}: {self._piece!r}')
            self._time = event_time
            self._handle_event()
        self._time = to_time

    def set_input(self, input_angle: float) -> None:
        """Set θi [rad] from the current time on (advance to the instant first)."""
        value = check_finite('input_angle', input_angle)
        self._input = value
        self._restart(EventKind.INPUT_CHANGE)

    def set_params(self, params: PlantParams) -> None:
        """Change the constants at the current time. θm and θm' never jump; θo is kept unless
        it lies outside the new gap, then it moves to the nearest side (the smallest change
        consistent with eq. 3)."""
        state = self.state
        alpha = params.backlash_half_width
        load = state.load_angle
        offset = state.motor_angle - load
        if abs(offset) > alpha:
            load = state.motor_angle - math.copysign(alpha, offset)
        self._params = params
        self._load = load
        self._side = self._touching_side(state.motor_angle, load, self._piece.direction)
        self._restart(EventKind.PARAMETER_CHANGE)

    def reset(self, state: PlantState | None = None, time: float | None = None) -> None:
        """Back to ``state``, by default to the initial state at ``time`` [s] (default: the
        current time; may be earlier). The initial state's θo moves to the nearest side of
        the gap if the current α no longer holds it (``set_params``' rule)."""
        if state is None:
            target = replace(self._initial, time=self._time if time is None else time)
            alpha = self._params.backlash_half_width
            offset = target.motor_angle - target.load_angle
            if abs(offset) > alpha:
                target = replace(
                    target, load_angle=target.motor_angle - math.copysign(alpha, offset))
        else:
            target = state
        self._start(target, EventKind.RESET)

    def pop_events(self) -> list[Event]:
        """The events logged since the last call, removed from the log."""
        events, self.events = self.events, []
        return events

    def drive(self) -> float:
        """K*θe [rad/s]: the drive of eq. (1) at the current time."""
        return self._params.velocity_constant * (self._input - self._current_load())

    def friction(self) -> float:
        """F of eq. (4) at the current time [rad/s]: ±C while moving, the balancing value
        (= K*θe, |F| <= C) while stuck."""
        if self._piece.direction:
            return self._piece.direction * self._params.coulomb_friction
        return self.drive()

    # --- internals --------------------------------------------------------------------------
    def _start(self, state: PlantState, kind: EventKind | None = None) -> None:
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
        self._time, self._input, self._load = time, value, load
        direction = 0 if omega == 0.0 else (1 if omega > 0.0 else -1)
        self._side = self._touching_side(theta, load, direction)
        if self._side:
            self._load = theta - self._side * alpha
        self._piece = StuckPiece(time, theta, 0.0, 0)
        self._begin(theta, omega, kind)

    def _touching_side(self, theta: float, load: float, direction: int) -> int:
        """+1/-1 if the motor touches that side of the gap (and may push it), else 0."""
        alpha = self._params.backlash_half_width
        if alpha == 0.0:
            return direction if direction else 1
        tol = _SIDE_RTOL * max(alpha, abs(theta), abs(load))
        for side in (1, -1):
            if abs(theta - load - side * alpha) <= tol and direction in (0, side):
                return side
        return 0

    def _current_load(self) -> float:
        if self._side:
            theta, _ = self._piece.evaluate(self._time - self._piece.t0)
            return float(theta) - self._side * self._params.backlash_half_width
        return self._load

    def _restart(self, kind: EventKind) -> None:
        """Start a new piece from the current state (after an input or parameter change)."""
        theta, omega = self._piece.evaluate(self._time - self._piece.t0)
        if self._side:
            self._load = float(theta) - self._side * self._params.backlash_half_width
        self._begin(float(theta), float(omega), kind)

    def _begin(self, theta: float, omega: float, kind: EventKind | None) -> None:
        was_stuck = self._piece.direction == 0
        if kind is not None:
            self._log(kind, theta, omega)
        if omega != 0.0:
            self._move(theta, omega, 1 if omega > 0.0 else -1)
            return
        direction = self._rest_direction(theta)
        if direction == 0:
            self._piece = StuckPiece(self._time, theta, 0.0, 0)
        else:
            first = EventKind.BREAKAWAY if was_stuck else None
            self._move(theta, 0.0, direction, first)

    def _rest_direction(self, theta: float) -> int:
        """At rest at θ: 0 if the motor sticks (|K*θe| <= C, eq. 4), else the drive's sign."""
        p = self._params
        load = theta - self._side * p.backlash_half_width if self._side else self._load
        drive = p.velocity_constant * (self._input - load)
        if abs(drive) <= p.coulomb_friction:
            return 0
        return 1 if drive > 0.0 else -1

    def _move(
            self, theta: float, omega: float, direction: int,
            first: EventKind | None = None) -> None:
        """Start moving in ``direction``; log ``first`` then, if it happens, the separation."""
        p = self._params
        alpha = p.backlash_half_width
        separated = False
        if self._side and self._side != direction:
            if alpha == 0.0:
                self._side = direction
            else:
                self._load = theta - self._side * alpha
                self._side = 0
                separated = True
        if self._side:
            self._piece = ContactPiece(
                self._time, theta, omega, direction,
                velocity_constant=p.velocity_constant, time_constant=p.motor_time_constant,
                equilibrium=self._input + direction * (alpha - p.dead_band))
        else:
            terminal = p.velocity_constant * (self._input - self._load) - (
                direction * p.coulomb_friction)
            far_side = self._load + direction * alpha
            self._piece = GapPiece(
                self._time, theta, omega, direction,
                time_constant=p.motor_time_constant, terminal_velocity=terminal,
                contact_distance=max(direction * (far_side - theta), 0.0))
        if first is not None:
            self._log(first, theta, omega)
        if separated:
            self._log(EventKind.SEPARATION, theta, omega)

    def _handle_event(self) -> None:
        piece = self._piece
        theta_value, omega_value = piece.evaluate(piece.event_tau)
        theta, omega = float(theta_value), float(omega_value)
        direction = piece.direction
        if piece.event_kind == CONTACT:
            theta = self._load + direction * self._params.backlash_half_width
            self._side = direction
            if omega * direction > 0.0:
                self._move(theta, omega, direction)
                self._log(EventKind.CONTACT, theta, omega)
                return
            self._log(EventKind.CONTACT, theta, 0.0)
        assert piece.event_kind in (CONTACT, VELOCITY_ZERO), piece
        # A velocity zero: an extremum of θm, then a stick or a reversal.
        direction = self._rest_direction(theta)
        if direction == 0:
            self._piece = StuckPiece(self._time, theta, 0.0, 0)
            self._log(EventKind.STICK, theta, 0.0)
        else:
            self._move(theta, 0.0, direction, EventKind.REVERSAL)

    def _log(self, kind: EventKind, theta: float, omega: float) -> None:
        """Record an event with the state just after it (mode from the current piece)."""
        self.events.append(Event(self._time, kind, self._make_state(self._time, theta, omega)))

    def _make_state(self, time: float, theta: float, omega: float) -> PlantState:
        d = self._piece.direction
        load = theta - self._side * self._params.backlash_half_width if self._side else (
            self._load)
        return PlantState(time, theta, omega, load, self._input, motor_mode(d),
                          side_coupling(self._side))
