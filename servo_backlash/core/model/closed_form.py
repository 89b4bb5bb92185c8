"""The closed forms of eq. (1) between events, as plain scalar functions.

One source for the formulas of the state machine (``kernel.py``, compiled by numba or run as
plain Python) and of the samplers (``kernel.py``, ``pieces.py``). Everything here takes and returns
floats and uses only ``math``, so numba can compile it unchanged; ``direction`` (s) is +1 or -1
and may come as an int or a float.

* In the gap (load frozen): ``T_m*ω' + ω = w∞`` with ``w∞ = K*(θi - θo) - s*C``, so with
  x = τ/T_m: ``ω = ω0*e^{-x} + w∞*φ1(x)``, ``θm = θ0 + T_m*(ω0*φ1(x) + w∞*φ2(x))``,
  φ1 = 1 - e^{-x}, φ2 = x - φ1.
* In contact (θo = θm - s*α): ``T_m*θm'' + θm' + K*θm = K*θ*`` about the equilibrium θ*,
  ρ = 1/(2*T_m), ω_n² = K/T_m; under-, critically or over-damped by the sign of 4*K*T_m - 1.
"""

from __future__ import annotations

import math

__all__ = [
    'NO_EVENT', 'VELOCITY_ZERO_CODE', 'CONTACT_CODE', 'phi2', 'ulp_bracket', 'gap_state',
    'gap_velocity', 'gap_travel_terms', 'gap_travel', 'gap_velocity_zero_tau', 'gap_next_event',
    'contact_terms', 'contact_state', 'contact_next_event', 'PHI2_SERIES_LIMIT',
    'OVERDAMPED_SPLIT', 'ANCHOR_STEP_LIMIT', 'ANCHOR_BLOCK', 'anchors_hold']

NO_EVENT = 0
VELOCITY_ZERO_CODE = 1
CONTACT_CODE = 2

# 1/k! for k = 2..12: Taylor coefficients of x - (1 - exp(-x)), alternating in sign. Below
# x = 0.125 the truncation error is under 1e-17 relative; above it the direct formula loses at
# most 2·eps/x = 16 ulp of the (then large) value.
PHI2_COEFFS = tuple((-1.0) ** k / math.factorial(k) for k in range(2, 13))
PHI2_SERIES_LIMIT = 0.125
# Overdamped contact: below μτ = 1, e^{-ρτ}·sinh(μτ) as such (the difference of the two
# exponentials would lose log10(1/(μτ)) digits near critical damping, where μ -> 0); above it
# that difference, which cannot overflow and loses at most coth(1) = 1.3 ulp.
OVERDAMPED_SPLIT = 1.0
# Sampling by anchors (kernel.py, pieces.py) steps each sample over the rounding ε <= ulp(t) of
# its grid time by a second-order Taylor step; it is used only where ε/(the piece's time scale)
# <= this, which leaves (1e-6)³/6 of the amplitude. Elsewhere samples are evaluated one by one.
ANCHOR_STEP_LIMIT = 1e-6
# Samples per block of anchored sampling: transcendentals at one anchor per block.
ANCHOR_BLOCK = 64


def anchors_hold(count: int, first: float, last: float, rate: float) -> bool:
    """Whether ``count`` samples of a uniform grid from ``first`` to ``last`` [s] may be
    sampled by anchors: two blocks at least, and the rounding of the grid times
    (<= 2.3e-16*|t|) short against the time scale 1/rate [s] of the piece."""
    if count < 2 * ANCHOR_BLOCK:
        return False
    return max(abs(first), abs(last)) * 2.3e-16 * rate <= ANCHOR_STEP_LIMIT


def phi2(x: float) -> float:
    """x - (1 - exp(-x)) = x²/2 - x³/6 + ..., without cancellation for small x (the series
    by Horner's rule written out: a loop costs several times more in CPython)."""
    if abs(x) >= PHI2_SERIES_LIMIT:
        return x + math.expm1(-x)
    c = PHI2_COEFFS
    series = c[0] + x * (c[1] + x * (c[2] + x * (c[3] + x * (c[4] + x * (c[5] + x * (
        c[6] + x * (c[7] + x * (c[8] + x * (c[9] + x * c[10])))))))))
    return series * x * x


def ulp_bracket(lo: float, hi: float) -> bool:
    """The bracket [lo, hi] is empty or one ulp wide."""
    return hi <= lo or math.nextafter(lo, math.inf) >= hi


# --- in the gap -----------------------------------------------------------------------------

def gap_state(theta0: float, omega0: float, time_constant: float, terminal_velocity: float,
              tau: float) -> tuple[float, float]:
    """(θm [rad], θm' [rad/s]) after τ [s] in the gap, from θ0, ω0; w∞ = terminal_velocity."""
    x = tau / time_constant
    phi1 = -math.expm1(-x)
    return (theta0 + time_constant * (omega0 * phi1 + terminal_velocity * phi2(x)),
            omega0 * math.exp(-x) + terminal_velocity * phi1)


def gap_velocity(omega0: float, time_constant: float, terminal_velocity: float,
                 tau: float) -> float:
    """θm' [rad/s] after τ [s] in the gap (the second value of ``gap_state``)."""
    x = tau / time_constant
    return omega0 * math.exp(-x) + terminal_velocity * -math.expm1(-x)


def gap_travel_terms(omega0: float, time_constant: float, terminal_velocity: float,
                     tau: float) -> tuple[float, float]:
    """(ω0·φ1, w∞·φ2) at x = τ/T: θm(τ) - θ0 = T·(their sum) [rad/s]."""
    x = tau / time_constant
    return omega0 * -math.expm1(-x), terminal_velocity * phi2(x)


def gap_travel(direction: float, omega0: float, time_constant: float,
               terminal_velocity: float, tau: float) -> float:
    """s*(θm(τ) - θ0): distance moved in the direction of motion [rad]."""
    ahead, braking = gap_travel_terms(omega0, time_constant, terminal_velocity, tau)
    return direction * (time_constant * (ahead + braking))


def gap_velocity_zero_tau(direction: float, omega0: float, time_constant: float,
                          terminal_velocity: float) -> float:
    """τ [s] at which ω(τ) = w∞ + (ω0 - w∞)·e^{-τ/T} = 0 (inf if it never happens)."""
    if direction * terminal_velocity >= 0.0 or omega0 == 0.0:
        return math.inf
    return time_constant * math.log1p(-omega0 / terminal_velocity)


def gap_next_event(direction: float, omega0: float, time_constant: float,
                   terminal_velocity: float, distance: float) -> tuple[float, int]:
    """(τ [s], code) of the first of: the velocity zero, the motor travelling ``distance``
    [rad] (contact with the far side; inf: no far side). Code NO_EVENT when neither happens."""
    tau_zero = gap_velocity_zero_tau(direction, omega0, time_constant, terminal_velocity)
    if not math.isfinite(distance):
        return tau_zero, VELOCITY_ZERO_CODE if math.isfinite(tau_zero) else NO_EVENT
    if distance <= 0.0:
        return 0.0, CONTACT_CODE
    if math.isfinite(tau_zero):
        if gap_travel(direction, omega0, time_constant, terminal_velocity, tau_zero) < distance:
            return tau_zero, VELOCITY_ZERO_CODE
        hi = tau_zero
    else:
        hi = _gap_grow_bracket(direction, omega0, time_constant, terminal_velocity, distance)
        if not math.isfinite(hi):
            return math.inf, NO_EVENT
    return (_gap_solve_contact(direction, omega0, time_constant, terminal_velocity, distance,
                               hi), CONTACT_CODE)


def _gap_grow_bracket(direction: float, omega0: float, time_constant: float,
                      terminal_velocity: float, distance: float) -> float:
    hi = time_constant
    for _ in range(2100):
        if gap_travel(direction, omega0, time_constant, terminal_velocity, hi) >= distance:
            return hi
        hi *= 2.0
        if not math.isfinite(hi):
            break
    return math.inf


def _gap_solve_contact(direction: float, omega0: float, time_constant: float,
                       terminal_velocity: float, distance: float, hi: float) -> float:
    """Root of travel(τ) = distance in (0, hi]: safeguarded Newton to one ulp."""
    lo = 0.0
    tau = hi
    for _ in range(400):
        f = gap_travel(direction, omega0, time_constant, terminal_velocity, tau) - distance
        if f == 0.0:
            return tau
        if f < 0.0:
            lo = tau
        else:
            hi = tau
        if ulp_bracket(lo, hi):
            break
        speed = direction * gap_velocity(omega0, time_constant, terminal_velocity, tau)
        step = tau - f / speed if speed > 0.0 else math.nan
        tau = step if lo < step < hi else 0.5 * (lo + hi)
    return hi


# --- in contact -----------------------------------------------------------------------------

def contact_terms(theta0: float, omega0: float, velocity_constant: float, time_constant: float,
                   equilibrium: float) -> tuple[float, float, float, float, float]:
    """(x0 = θ0 - θ*, v0 = ω0, ρ, ω_n², 4*K*T_m - 1): > 0 underdamped, 0 critical, < 0 over."""
    return (theta0 - equilibrium, omega0, 0.5 / time_constant, velocity_constant / time_constant,
            4.0 * velocity_constant * time_constant - 1.0)


def contact_state(theta0: float, omega0: float, velocity_constant: float,
                  time_constant: float, equilibrium: float, tau: float) -> tuple[float, float]:
    """(θm [rad], θm' [rad/s]) after τ [s] in contact, about the equilibrium θ* [rad]."""
    x0, v0, rho, wn2, disc = contact_terms(
        theta0, omega0, velocity_constant, time_constant, equilibrium)
    if disc > 0.0:
        lam = math.sqrt(disc) * rho
        decay = math.exp(-rho * tau)
        cos, sin = math.cos(lam * tau), math.sin(lam * tau)
        x = decay * (x0 * cos + (v0 + rho * x0) / lam * sin)
        v = decay * (v0 * cos - (wn2 * x0 + rho * v0) / lam * sin)
    elif disc == 0.0:
        decay = math.exp(-rho * tau)
        x = decay * (x0 + (v0 + rho * x0) * tau)
        v = decay * (v0 - rho * (v0 + rho * x0) * tau)
    else:
        mu = math.sqrt(-disc) * rho
        if mu * tau < OVERDAMPED_SPLIT:  # near critical damping: no cancellation in sinh
            decay = math.exp(-rho * tau)
            ch, sh = decay * math.cosh(mu * tau), decay * math.sinh(mu * tau)
        else:  # e^{-ρt}·cosh, e^{-ρt}·sinh without overflow for large t
            slow, fast = math.exp((mu - rho) * tau), math.exp(-(mu + rho) * tau)
            ch, sh = 0.5 * (slow + fast), 0.5 * (slow - fast)
        x = x0 * ch + (v0 + rho * x0) / mu * sh
        v = v0 * ch - (wn2 * x0 + rho * v0) / mu * sh
    return equilibrium + x, v


def contact_next_event(theta0: float, omega0: float, velocity_constant: float,
                       time_constant: float, equilibrium: float) -> float:
    """τ [s] of the first velocity zero in contact (inf if none)."""
    x0, v0, rho, wn2, disc = contact_terms(
        theta0, omega0, velocity_constant, time_constant, equilibrium)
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
