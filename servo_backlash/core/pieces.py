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
Evaluation accepts floats or numpy arrays of elapsed time and uses the same formulas for both.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = ['Piece', 'StuckPiece', 'GapPiece', 'ContactPiece', 'VELOCITY_ZERO', 'CONTACT']

Times = float | npt.NDArray[np.float64]
FloatArray = npt.NDArray[np.float64]

VELOCITY_ZERO = 'velocity_zero'
CONTACT = 'contact'

# 1/k! for k = 2..12: Taylor coefficients of x - (1 - exp(-x)), alternating in sign. Below
# x = 0.125 the truncation error is under 1e-17 relative; above it the direct formula loses at
# most 2·eps/x = 16 ulp of the (then large) value.
_PHI2_COEFFS = tuple((-1.0) ** k / math.factorial(k) for k in range(2, 13))
_PHI2_SERIES_LIMIT = 0.125
_BLOCK = 64  # samples per anchor in ContactPiece._fill_blocks
_PHI2_REVERSED = tuple(reversed(_PHI2_COEFFS))


def _phi2_scalar(x: float) -> float:
    """x - (1 - exp(-x)) = x²/2 - x³/6 + ..., without cancellation for small x (the series
    by Horner's rule written out: a loop costs several times more in CPython)."""
    if abs(x) >= _PHI2_SERIES_LIMIT:
        return x + math.expm1(-x)
    c = _PHI2_COEFFS
    series = c[0] + x * (c[1] + x * (c[2] + x * (c[3] + x * (c[4] + x * (c[5] + x * (
        c[6] + x * (c[7] + x * (c[8] + x * (c[9] + x * c[10])))))))))
    return series * x * x


def _phi2_array(
        x: npt.NDArray[np.float64], expm1_minus_x: npt.NDArray[np.float64],
) -> npt.NDArray[np.float64]:
    """``_phi2_scalar`` over an array, given expm1(-x) (the series only where needed)."""
    result = x + expm1_minus_x
    small = np.abs(x) < _PHI2_SERIES_LIMIT
    if np.any(small):
        xs = x[small]
        series = np.zeros_like(xs)
        for coeff in _PHI2_REVERSED:
            series = series * xs + coeff
        result[small] = series * xs * xs
    return result


def _is_scalar(tau: Times) -> bool:
    return isinstance(tau, float | int) or np.ndim(tau) == 0


def _ulp_bracket(lo: float, hi: float) -> bool:
    return hi <= lo or math.nextafter(lo, math.inf) >= hi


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
            event = self._next_event()
            object.__setattr__(self, '_located', event)
        return event

    def has_event_by(self, time: float) -> bool:
        """Like ``Piece.has_event_by``, but without locating a contact that clearly lies
        beyond ``time``: a plant advanced in many short steps (a burst of commands) then
        pays for the root finding only in the step that holds the contact."""
        if '_located' not in self.__dict__ and 0.0 < self.contact_distance < math.inf:
            # Widened by a few ulp of the absolute times, which round t0 + tau.
            horizon = time - self.t0 + 4.0 * math.ulp(max(abs(time), abs(self.t0)))
            tau_zero = self._velocity_zero_tau()
            if 0.0 <= horizon < tau_zero and self._clearly_short(horizon):
                return False
        return self.event_time <= time

    def _clearly_short(self, tau: float) -> bool:
        """The travel up to ``tau`` falls short of the far side by far more than its rounding
        error (1e-9 of the terms), so the located contact is certainly later than ``tau``."""
        ahead, braking = self._travel_terms(tau)
        travel = self.direction * self.time_constant * (ahead + braking)
        scale = self.time_constant * (abs(ahead) + abs(braking)) + self.contact_distance
        margin = 1e-9 * scale + 1e-290  # (underflow)
        return travel < self.contact_distance - margin

    def evaluate(self, tau: Times) -> tuple[Times, Times]:
        T, w0, w_inf = self.time_constant, self.omega0, self.terminal_velocity
        if _is_scalar(tau):
            x = float(tau) / T
            phi1 = -math.expm1(-x)
            return (self.theta0 + T * (w0 * phi1 + w_inf * _phi2_scalar(x)),
                    w0 * math.exp(-x) + w_inf * phi1)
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
        small = int(np.searchsorted(x, _PHI2_SERIES_LIMIT, side='left'))
        head = x[:small].copy() if small else None
        np.add(x, m, out=x)  # φ2 = x + (e^{-x} - 1) where x is not small
        if head is not None:
            x[:small] = _phi2_array(head, np.expm1(-head))
        x *= T * w_inf
        x -= (T * w0) * m
        x += self.theta0
        m *= w0 - w_inf
        m += w0

    def _travel_terms(self, tau: float) -> tuple[float, float]:
        """(ω0·φ1, w∞·φ2) at x = τ/T: θm(τ) - θ0 = T·(their sum) [rad/s]."""
        x = tau / self.time_constant
        return self.omega0 * -math.expm1(-x), self.terminal_velocity * _phi2_scalar(x)

    def _travel(self, tau: float) -> float:
        """s*(θm(tau) - θ0): distance moved in the direction of motion [rad]."""
        ahead, braking = self._travel_terms(tau)
        return self.direction * (self.time_constant * (ahead + braking))

    def _velocity_zero_tau(self) -> float:
        s, w_inf, w0 = self.direction, self.terminal_velocity, self.omega0
        if s * w_inf >= 0.0 or w0 == 0.0:
            return math.inf
        # ω(τ) = w∞ + (ω0 - w∞)·exp(-τ/T) = 0.
        return self.time_constant * math.log1p(-w0 / w_inf)

    def _next_event(self) -> tuple[float, str]:
        tau_zero = self._velocity_zero_tau()
        distance = self.contact_distance
        if not math.isfinite(distance):
            return tau_zero, VELOCITY_ZERO if math.isfinite(tau_zero) else ''
        if distance <= 0.0:
            return 0.0, CONTACT
        if math.isfinite(tau_zero):
            if self._travel(tau_zero) < distance:
                return tau_zero, VELOCITY_ZERO
            hi = tau_zero
        else:
            hi = self._grow_bracket(distance)
            if not math.isfinite(hi):
                return math.inf, ''
        return self._solve_contact(distance, hi), CONTACT

    def _grow_bracket(self, distance: float) -> float:
        hi = self.time_constant
        for _ in range(2100):
            if self._travel(hi) >= distance:
                return hi
            hi *= 2.0
            if not math.isfinite(hi):
                break
        return math.inf

    def _solve_contact(self, distance: float, hi: float) -> float:
        """Root of travel(τ) = distance in (0, hi]: safeguarded Newton to one ulp."""
        lo = 0.0
        tau = hi
        for _ in range(400):
            f = self._travel(tau) - distance
            if f == 0.0:
                return tau
            if f < 0.0:
                lo = tau
            else:
                hi = tau
            if _ulp_bracket(lo, hi):
                break
            speed = self.direction * float(self.evaluate(tau)[1])
            step = tau - f / speed if speed > 0.0 else math.nan
            tau = step if lo < step < hi else 0.5 * (lo + hi)
        return hi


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
        object.__setattr__(self, '_event', self._next_event())

    @property
    def event_tau(self) -> float:
        return self.__dict__['_event']

    @property
    def event_kind(self) -> str:
        return VELOCITY_ZERO if math.isfinite(self.event_tau) else ''

    @property
    def _rho(self) -> float:
        return 0.5 / self.time_constant

    @property
    def _natural_sq(self) -> float:
        return self.velocity_constant / self.time_constant

    @property
    def _discriminant(self) -> float:
        """4*K*T_m - 1: > 0 underdamped, 0 critical, < 0 overdamped."""
        return 4.0 * self.velocity_constant * self.time_constant - 1.0

    def evaluate(self, tau: Times) -> tuple[Times, Times]:
        x0 = self.theta0 - self.equilibrium
        v0 = self.omega0
        rho, wn2, disc = self._rho, self._natural_sq, self._discriminant
        lib: Any = math if _is_scalar(tau) else np
        t = float(tau) if lib is math else np.asarray(tau, dtype=float)
        if disc > 0.0:
            lam = math.sqrt(disc) * rho
            decay = lib.exp(-rho * t)
            cos, sin = lib.cos(lam * t), lib.sin(lam * t)
            x = decay * (x0 * cos + (v0 + rho * x0) / lam * sin)
            v = decay * (v0 * cos - (wn2 * x0 + rho * v0) / lam * sin)
        elif disc == 0.0:
            decay = lib.exp(-rho * t)
            x = decay * (x0 + (v0 + rho * x0) * t)
            v = decay * (v0 - rho * (v0 + rho * x0) * t)
        else:
            mu = math.sqrt(-disc) * rho
            slow, fast = lib.exp((mu - rho) * t), lib.exp(-(mu + rho) * t)
            ch, sh = 0.5 * (slow + fast), 0.5 * (slow - fast)  # e^{-ρt}·cosh, e^{-ρt}·sinh
            x = x0 * ch + (v0 + rho * x0) / mu * sh
            v = v0 * ch - (wn2 * x0 + rho * v0) / mu * sh
        return self.equilibrium + x, v

    def fill(self, tau: FloatArray, theta: FloatArray, omega: FloatArray,
             uniform: bool = False) -> None:
        """Underdamped, uniform and long: the sinusoid by blocks (see ``_fill_blocks``); else
        the formulas of ``evaluate``."""
        if uniform and self._discriminant > 0.0 and tau.size >= 4 * _BLOCK:
            self._fill_blocks(tau, theta, omega)
        else:
            theta[:], omega[:] = self.evaluate(tau)

    def _fill_blocks(self, tau: FloatArray, theta: FloatArray, omega: FloatArray) -> None:
        """e^{-ρτ}·(a·cos λτ + b·sin λτ) at τ = τ_B·i + δ_j (anchors every _BLOCK samples,
        offsets δ_j those of the first block, the grid being uniform) as P_i·U_j + Q_i·V_j:
        transcendentals only at the anchors and offsets, two products and a sum per sample.
        The offsets of later blocks differ from δ_j by the rounding of the grid times (about
        ulp(τ)), so the samples agree with ``evaluate`` to within rounding: a few ulp of
        the amplitude near τ = 0, and λ·ulp(τ) relative far from it (2.5e-13 at τ = 1000 s
        with λ = 1.4 rad/s), the same order as ``evaluate``'s own rounding of λτ."""
        x0, v0 = self.theta0 - self.equilibrium, self.omega0
        rho, wn2 = self._rho, self._natural_sq
        lam = math.sqrt(self._discriminant) * rho
        n = tau.size
        rows = n // _BLOCK
        body = rows * _BLOCK
        anchors = tau[:body:_BLOCK]
        delta = tau[:_BLOCK] - tau[0]
        decay_a = np.exp(-rho * anchors)
        cos_a, sin_a = np.cos(lam * anchors), np.sin(lam * anchors)
        decay_d = np.exp(-rho * delta)
        u, w = decay_d * np.cos(lam * delta), decay_d * np.sin(lam * delta)
        for out, a, b, shift in (
                (theta, x0, (v0 + rho * x0) / lam, self.equilibrium),
                (omega, v0, -(wn2 * x0 + rho * v0) / lam, 0.0)):
            p = decay_a * (a * cos_a + b * sin_a)
            q = decay_a * (b * cos_a - a * sin_a)
            block = out[:body].reshape(rows, _BLOCK)
            np.multiply.outer(p, u, out=block)
            block += np.multiply.outer(q, w)
            if shift:
                block += shift
        if body < n:
            theta[body:], omega[body:] = self.evaluate(tau[body:])

    def _next_event(self) -> float:
        x0 = self.theta0 - self.equilibrium
        v0 = self.omega0
        rho, wn2, disc = self._rho, self._natural_sq, self._discriminant
        if disc > 0.0:
            lam = math.sqrt(disc) * rho
            if v0 == 0.0:
                return math.pi / lam if x0 != 0.0 else math.inf
            q = (wn2 * x0 + rho * v0) / lam
            # v ∝ v0·cos(λτ) - q·sin(λτ): first zero with λτ in (0, π).
            return math.atan2(abs(v0), math.copysign(1.0, v0) * q) / lam
        if disc == 0.0:
            b = rho * (v0 + rho * x0)
            tau = v0 / b if b != 0.0 else math.inf
            return tau if tau > 0.0 else math.inf
        mu = math.sqrt(-disc) * rho
        denom = wn2 * x0 + rho * v0
        if v0 == 0.0 or denom == 0.0:
            return math.inf
        ratio = v0 * mu / denom
        return math.atanh(ratio) / mu if 0.0 < ratio < 1.0 else math.inf
