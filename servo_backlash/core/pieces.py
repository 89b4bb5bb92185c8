"""Closed-form solutions of eq. (1) between events, and their next event.

Between two events every quantity on the right of eq. (1) is constant, so the motor obeys one of
three linear laws, solved here exactly:

* ``StuckPiece``: the motor is held by stiction (eq. 4 with θm' = 0): nothing moves.
* ``GapPiece``: the motor moves inside the play, the load is frozen (eq. 3), so
  ``T_m*ω' + ω = K*(θi - θo) - s*C`` — first order in the velocity ω = θm'.
* ``ContactPiece``: the motor drives the load, θo = θm - s*α, so
  ``T_m*θm'' + θm' + K*θm = K*(θi + s*α) - s*C`` — a damped second-order system
  (under-, critically or over-damped).

``s`` is the direction of motion (+1 forward, -1 backward). Each piece knows the time of its next
event from its own closed form: a velocity zero (closed form in every case) or, in the gap, the
motor reaching the far side (a bracketed Newton iteration refined until the bracket is one ulp).
Evaluation accepts floats or numpy arrays of elapsed time: the scalar formulas are those of
``closed_form.py`` (shared with the compiled ``kernel.py``), the array ones the same written with
numpy.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
import numpy.typing as npt

from servo_backlash.core import closed_form as cf

__all__ = ['Piece', 'StuckPiece', 'GapPiece', 'ContactPiece', 'VELOCITY_ZERO', 'CONTACT']

Times = float | npt.NDArray[np.float64]
FloatArray = npt.NDArray[np.float64]

VELOCITY_ZERO = 'velocity_zero'
CONTACT = 'contact'
_KIND_NAMES = {cf.NO_EVENT: '', cf.VELOCITY_ZERO_CODE: VELOCITY_ZERO, cf.CONTACT_CODE: CONTACT}

_BLOCK = 64  # samples per anchor in ContactPiece._fill_blocks
_PHI2_REVERSED = tuple(reversed(cf.PHI2_COEFFS))


def _phi2_array(
        x: npt.NDArray[np.float64], expm1_minus_x: npt.NDArray[np.float64],
) -> npt.NDArray[np.float64]:
    """``closed_form.phi2`` over an array, given expm1(-x) (the series only where needed)."""
    result = x + expm1_minus_x
    small = np.abs(x) < cf.PHI2_SERIES_LIMIT
    if np.any(small):
        xs = x[small]
        series = np.zeros_like(xs)
        for coeff in _PHI2_REVERSED:
            series = series * xs + coeff
        result[small] = series * xs * xs
    return result


def _is_scalar(tau: Times) -> bool:
    return isinstance(tau, float | int) or np.ndim(tau) == 0


@dataclass(frozen=True)
class Piece:
    """A solution of eq. (1) from ``t0`` with a constant right-hand side.

    Attributes:
        t0: start time [s].
        theta0: motor angle θm at t0 [rad].
        omega0: motor velocity θm' at t0 [rad/s].
        direction: s, +1 or -1 while moving, 0 when stuck.
        event_tau: time from t0 to the next event [s] (inf if none).
        event_kind: VELOCITY_ZERO, CONTACT or '' (none).
    """

    t0: float
    theta0: float
    omega0: float
    direction: int

    @property
    def event_tau(self) -> float:
        return math.inf

    @property
    def event_kind(self) -> str:
        return ''

    @property
    def event_time(self) -> float:
        return self.t0 + self.event_tau

    def has_event_by(self, time: float) -> bool:
        """Whether the next event happens at or before ``time`` [s] (absolute)."""
        return self.event_time <= time

    def evaluate(self, tau: Times) -> tuple[Times, Times]:
        """(θm, θm') after ``tau`` seconds from t0."""
        raise NotImplementedError

    def fill(self, tau: FloatArray, theta: FloatArray, omega: FloatArray,
             uniform: bool = False) -> None:
        """Write θm and θm' at the elapsed times ``tau`` (ascending; ``uniform``: equally
        spaced up to rounding) into ``theta`` and ``omega`` (arrays of the same length): the
        sampling path, without temporaries of the output size where it can."""
        theta[:], omega[:] = self.evaluate(tau)


@dataclass(frozen=True)
class StuckPiece(Piece):
    """Motor at rest, held by stiction: θm = θ0, θm' = 0."""

    def evaluate(self, tau: Times) -> tuple[Times, Times]:
        if _is_scalar(tau):
            return self.theta0, 0.0
        shape = np.shape(tau)
        return np.full(shape, self.theta0), np.zeros(shape)

    def fill(self, tau: FloatArray, theta: FloatArray, omega: FloatArray,
             uniform: bool = False) -> None:
        theta.fill(self.theta0)
        omega.fill(0.0)


@dataclass(frozen=True)
class GapPiece(Piece):
    """Motor inside the play with direction s; the load rests at ``load``.

    Extra attributes:
        time_constant: T_m [s].
        terminal_velocity: w∞ = K*(θi - θo) - s*C [rad/s], the velocity approached as t -> inf.
        contact_distance: |θm| travel to the far side of the gap [rad] (α + s*(θo - θ0) + ... ),
            inf when there is no far side to reach (no backlash).
    """

    time_constant: float = 1.0
    terminal_velocity: float = 0.0
    contact_distance: float = math.inf

    @property
    def event_tau(self) -> float:
        return self._event()[0]

    @property
    def event_kind(self) -> str:
        return self._event()[1]

    def _event(self) -> tuple[float, str]:
        """(tau, kind) of the next event, located on first use and kept."""
        event = self.__dict__.get('_located')
        if event is None:
            tau, code = cf.gap_next_event(
                self.direction, self.omega0, self.time_constant, self.terminal_velocity,
                self.contact_distance)
            event = (tau, _KIND_NAMES[code])
            object.__setattr__(self, '_located', event)
        return event

    def has_event_by(self, time: float) -> bool:
        """Like ``Piece.has_event_by``, but without locating a contact that clearly lies
        beyond ``time``: a plant advanced in many short steps (a burst of commands) then
        pays for the root finding only in the step that holds the contact."""
        if '_located' not in self.__dict__ and 0.0 < self.contact_distance < math.inf:
            # Widened by a few ulp of the absolute times, which round t0 + tau.
            horizon = time - self.t0 + 4.0 * math.ulp(max(abs(time), abs(self.t0)))
            tau_zero = cf.gap_velocity_zero_tau(
                self.direction, self.omega0, self.time_constant, self.terminal_velocity)
            if 0.0 <= horizon < tau_zero and self._clearly_short(horizon):
                return False
        return self.event_time <= time

    def _clearly_short(self, tau: float) -> bool:
        """The travel up to ``tau`` falls short of the far side by far more than its rounding
        error (1e-9 of the terms), so the located contact is certainly later than ``tau``."""
        ahead, braking = cf.gap_travel_terms(
            self.omega0, self.time_constant, self.terminal_velocity, tau)
        travel = self.direction * self.time_constant * (ahead + braking)
        scale = self.time_constant * (abs(ahead) + abs(braking)) + self.contact_distance
        margin = 1e-9 * scale + 1e-290  # (underflow)
        return travel < self.contact_distance - margin

    def evaluate(self, tau: Times) -> tuple[Times, Times]:
        T, w0, w_inf = self.time_constant, self.omega0, self.terminal_velocity
        if _is_scalar(tau):
            return cf.gap_state(self.theta0, w0, T, w_inf, float(tau))
        xa = np.asarray(tau, dtype=float) / T
        m = np.expm1(-xa)  # one transcendental: 1 - φ1 = e^{-x} = 1 + m
        return (self.theta0 + T * (w_inf * _phi2_array(xa, m) - w0 * m),
                w0 + (w0 - w_inf) * m)

    def fill(self, tau: FloatArray, theta: FloatArray, omega: FloatArray,
             uniform: bool = False) -> None:
        """The formulas of ``evaluate``, in place: ``omega`` holds x = τ/T, then e^{-x} - 1,
        ``theta`` φ2(x); the series of φ2 only over the leading small x (tau ascends)."""
        T, w0, w_inf = self.time_constant, self.omega0, self.terminal_velocity
        x, m = theta, omega
        np.divide(tau, T, out=x)
        np.negative(x, out=m)
        np.expm1(m, out=m)
        small = int(np.searchsorted(x, cf.PHI2_SERIES_LIMIT, side='left'))
        head = x[:small].copy() if small else None
        np.add(x, m, out=x)  # φ2 = x + (e^{-x} - 1) where x is not small
        if head is not None:
            x[:small] = _phi2_array(head, np.expm1(-head))
        x *= T * w_inf
        x -= (T * w0) * m
        x += self.theta0
        m *= w0 - w_inf
        m += w0

@dataclass(frozen=True)
class ContactPiece(Piece):
    """Motor driving the load with direction s: a damped oscillator about ``equilibrium``.

    Extra attributes:
        velocity_constant: K [1/s].
        time_constant: T_m [s].
        equilibrium: θ* = θi + s*α - s*C/K [rad], where the drive balances the friction.
    """

    velocity_constant: float = 1.0
    time_constant: float = 1.0
    equilibrium: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, '_event', cf.contact_next_event(
            self.theta0, self.omega0, self.velocity_constant, self.time_constant,
            self.equilibrium))

    @property
    def event_tau(self) -> float:
        return self.__dict__['_event']

    @property
    def event_kind(self) -> str:
        return VELOCITY_ZERO if math.isfinite(self.event_tau) else ''

    @property
    def _terms(self) -> tuple[float, float, float, float, float]:
        """closed_form.contact_terms: (θ0 - θ*, ω0, ρ, ω_n², 4*K*T_m - 1)."""
        return cf.contact_terms(self.theta0, self.omega0, self.velocity_constant,
                                self.time_constant, self.equilibrium)

    def evaluate(self, tau: Times) -> tuple[Times, Times]:
        if _is_scalar(tau):
            return cf.contact_state(self.theta0, self.omega0, self.velocity_constant,
                                    self.time_constant, self.equilibrium, float(tau))
        # closed_form.contact_state over an array.
        x0, v0, rho, wn2, disc = self._terms
        t = np.asarray(tau, dtype=float)
        if disc > 0.0:
            lam = math.sqrt(disc) * rho
            decay = np.exp(-rho * t)
            cos, sin = np.cos(lam * t), np.sin(lam * t)
            x = decay * (x0 * cos + (v0 + rho * x0) / lam * sin)
            v = decay * (v0 * cos - (wn2 * x0 + rho * v0) / lam * sin)
        elif disc == 0.0:
            decay = np.exp(-rho * t)
            x = decay * (x0 + (v0 + rho * x0) * t)
            v = decay * (v0 - rho * (v0 + rho * x0) * t)
        else:
            mu = math.sqrt(-disc) * rho
            slow, fast = np.exp((mu - rho) * t), np.exp(-(mu + rho) * t)
            ch, sh = 0.5 * (slow + fast), 0.5 * (slow - fast)  # e^{-ρt}·cosh, e^{-ρt}·sinh
            near = mu * t < cf.OVERDAMPED_SPLIT  # as closed_form.contact_state
            if np.any(near):
                decay = np.exp(-rho * t[near])
                ch[near] = decay * np.cosh(mu * t[near])
                sh[near] = decay * np.sinh(mu * t[near])
            x = x0 * ch + (v0 + rho * x0) / mu * sh
            v = v0 * ch - (wn2 * x0 + rho * v0) / mu * sh
        return self.equilibrium + x, v

    def fill(self, tau: FloatArray, theta: FloatArray, omega: FloatArray,
             uniform: bool = False) -> None:
        """Underdamped, uniform and long: the sinusoid by blocks (see ``_fill_blocks``); else
        the formulas of ``evaluate``."""
        if uniform and self._terms[4] > 0.0 and tau.size >= 4 * _BLOCK:
            self._fill_blocks(tau, theta, omega)
        else:
            theta[:], omega[:] = self.evaluate(tau)

    def _fill_blocks(self, tau: FloatArray, theta: FloatArray, omega: FloatArray) -> None:
        """e^{-ρτ}·(a·cos λτ + b·sin λτ) at τ = τ_B·i + δ_j (anchors every _BLOCK samples,
        offsets δ_j those of the first block, the grid being uniform) as P_i·U_j + Q_i·V_j:
        transcendentals only at the anchors and offsets, a few products per sample. The
        offsets of later blocks differ from δ_j by the rounding of the grid times (ε, up to
        ulp(t)), so each sample is then stepped to its own time by a second-order Taylor
        step (derivatives from eq. 1), where ε·ω_n <= closed_form.ANCHOR_STEP_LIMIT (else
        ``evaluate``): the samples agree with ``evaluate`` to rounding (kernel.py samples the
        same way)."""
        x0, v0, rho, wn2, disc = self._terms
        lam = math.sqrt(disc) * rho
        n = tau.size
        rows = n // _BLOCK
        body = rows * _BLOCK
        anchors = tau[:body:_BLOCK]
        delta = tau[:_BLOCK] - tau[0]
        eps = tau[:body].reshape(rows, _BLOCK) - anchors[:, np.newaxis]
        eps -= delta
        if float(np.max(np.abs(eps))) * math.sqrt(wn2) > cf.ANCHOR_STEP_LIMIT:
            theta[:], omega[:] = self.evaluate(tau)  # too fast for the grid's rounding
            return
        decay_a = np.exp(-rho * anchors)
        cos_a, sin_a = np.cos(lam * anchors), np.sin(lam * anchors)
        decay_d = np.exp(-rho * delta)
        u, w = decay_d * np.cos(lam * delta), decay_d * np.sin(lam * delta)
        blocks = []
        for out, a, b in ((theta, x0, (v0 + rho * x0) / lam),
                          (omega, v0, -(wn2 * x0 + rho * v0) / lam)):
            p = decay_a * (a * cos_a + b * sin_a)
            q = decay_a * (b * cos_a - a * sin_a)
            block = out[:body].reshape(rows, _BLOCK)
            np.multiply.outer(p, u, out=block)
            block += np.multiply.outer(q, w)
            blocks.append(block)
        x, v = blocks  # θm - θ*, θm' at the block times
        accel = -(wn2 * x + (2.0 * rho) * v)  # θm'' by eq. (1), then θm‴
        jerk = -(wn2 * v + (2.0 * rho) * accel)
        x += eps * (v + 0.5 * eps * accel)
        v += eps * (accel + 0.5 * eps * jerk)
        x += self.equilibrium
        if body < n:
            theta[body:], omega[body:] = self.evaluate(tau[body:])
