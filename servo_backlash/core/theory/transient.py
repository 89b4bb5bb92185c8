"""The piecewise-linear half cycle of the transient (eqs. 15-28, Fig. 10 of the paper).

A half cycle starts at a motor peak θm = φα > α with θm' = 0, the load left at θm - α and the
input θi = 0. Two linear phases follow:

1. Gap (0 <= t <= t2): the load is frozen, T_m θm'' + θm' = C - K(φα - α) = -k (eq. 17), so
   θm = φα - k(t - T_m D(t)) (eq. 19); the motor reaches the far side when
   2α = k(t2 - T_m D), D = 1 - exp(-t2/T_m) (eqs. 21, 22), with velocity θm'(t2) = -kD.
2. Contact (0 <= t1 <= t3): θo = θm + α, T_m θm'' + θm' + Kθm = C - Kα (eq. 18), ρ = 1/(2T_m),
   λ² = K/T_m - ρ² (eq. 24). Eq. (23) with the initial-velocity term it omits reads

       θm(t1) = θe + e^{-ρt1}[u0 cos λt1 + (θm'(t2) + ρ u0)/λ · sin λt1],
       θe = C/K - α,  u0 = θm(t2) - θe = k/K,

   whose velocity vanishes at tan λt3 = (λD/ρ)/(D - 2), λt3 in (π/2, π) (eq. 25), where
   θm3 = C/K - α - (k/K)·H,  H = (1 - D + D²KT_m)/(1 - D/2) · e^{-ρt3}|cos λt3| (eq. 26).

The load's half-period decrement is eq. (28), Δ = [1 - c]H - c with c = (C/α)/(K(φ - 1)); it
equals (|θm3| - α)/(φα - α) whenever θm3 < 0 (always, when the load overshoots) and is
-(θm3 + α)/(φα - α), the signed ratio of the load's two extreme excursions, in general.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Literal

import numpy as np
import numpy.typing as npt

from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.theory.roots import refine_root

__all__ = [
    'Outcome', 'OSCILLATES', 'STICKS', 'NO_OVERSHOOT', 'OVERDAMPED', 'HalfCycleSolution',
    'gap_crossing_time', 'contact_time', 'half_cycle', 'half_cycle_motor_angle',
]

Outcome = Literal['oscillates', 'sticks', 'no_overshoot', 'overdamped']
OSCILLATES: Outcome = 'oscillates'
STICKS: Outcome = 'sticks'
NO_OVERSHOOT: Outcome = 'no_overshoot'
OVERDAMPED: Outcome = 'overdamped'

FloatArray = npt.NDArray[np.float64]

_SERIES_LIMIT = 1.0
_SERIES_TERMS = 24


def _ramp_excess(x: float) -> float:
    """x - (1 - e^{-x}) [-] (the bracket of eq. 19 over T_m), without cancellation."""
    if x >= _SERIES_LIMIT:
        return x + math.expm1(-x)
    total, term = 0.0, -x
    for k in range(2, _SERIES_TERMS):
        term *= -x / k
        total += term
    return total


@dataclass(frozen=True)
class HalfCycleSolution:
    """One half cycle from a motor peak at φα (eqs. 15-28).

    Attributes:
        params: the model constants.
        normalised_amplitude: φ = θ̂m0/α [-], > 1.
        outcome: 'oscillates' (Δ >= 0: the load overshoots and a next peak follows), 'sticks'
            (k <= 0: stiction holds the motor at the peak), 'no_overshoot' (Δ < 0) or
            'overdamped' (4KT_m <= 1: the contact phase has no velocity zero).
        drive_excess: k = K(φα - α) - C [rad/s] (eq. 20).
        gap_time: t2 [s], the time to cross the gap (eqs. 21, 22); None if the motor sticks.
        contact_velocity: θm'(t2) = -kD [rad/s]; None if the motor sticks.
        contact_time: t3 [s], the contact phase up to the next peak (eq. 25); None if none.
        next_peak: θm3 [rad], the next motor peak (eq. 26); None if none.
        decrement: Δ [-] of the load (eq. 28); None if there is no next peak.
        half_period: T/2 = t2 + t3 [s]; None if there is no next peak.
    """

    params: PlantParams
    normalised_amplitude: float
    outcome: Outcome
    drive_excess: float
    gap_time: float | None
    contact_velocity: float | None
    contact_time: float | None
    next_peak: float | None
    decrement: float | None
    half_period: float | None


def gap_crossing_time(
        drive_excess: float, backlash_half_width: float, motor_time_constant: float) -> float:
    """t2 [s] solving 2α = k(t2 - T_m D), D = 1 - exp(-t2/T_m) (eqs. 21, 22), to rounding.

    With x = t2/T_m: x - (1 - e^{-x}) = 2α/(kT_m) =: c, so √(2c) <= x <= c + 2; the root is
    refined in t2 itself (not in x) so that no rounding follows the root finding.
    """
    if drive_excess <= 0.0 or backlash_half_width <= 0.0:
        raise ValueError('gap crossing needs k > 0 and alpha > 0')
    T = motor_time_constant
    c = 2.0 * backlash_half_width / (drive_excess * T)

    def residual(t: float) -> float:
        return _ramp_excess(t / T) - c

    lo, hi = T * math.sqrt(2.0 * c), T * (c + 2.0)
    while residual(lo) > 0.0:  # rounding at the lower bound
        lo *= 1.0 - 1e-9
    return refine_root(residual, lo, hi)


def _damping(params: PlantParams) -> tuple[float, float]:
    """(ρ, λ) of eq. (24) [1/s]; requires 4KT_m > 1."""
    T = params.motor_time_constant
    rho = 0.5 / T
    lam = math.sqrt(4.0 * params.velocity_constant * T - 1.0) / (2.0 * T)
    return rho, lam


def contact_time(gap_fraction: float, params: PlantParams) -> float:
    """t3 [s] from tan λt3 = (λD/ρ)/(D - 2), λt3 in (π/2, π) (eq. 25); D = gap_fraction."""
    rho, lam = _damping(params)
    return math.atan2(lam * gap_fraction, rho * (gap_fraction - 2.0)) / lam


def half_cycle(params: PlantParams, normalised_amplitude: float) -> HalfCycleSolution:
    """Δ, t2, t3 and T/2 of the half cycle from a motor peak at φ = θ̂m0/α (eqs. 15-28).

    Raises ValueError if α = 0 or φ <= 1 (the load would not be on the far side).
    """
    alpha = params.backlash_half_width
    if alpha <= 0.0:
        raise ValueError('the half-cycle analysis needs backlash_half_width (alpha) > 0')
    phi = float(normalised_amplitude)
    if not (math.isfinite(phi) and phi > 1.0):
        raise ValueError(f'normalised amplitude phi = theta_m0/alpha must be > 1, got {phi!r}')
    K, T, C = params.velocity_constant, params.motor_time_constant, params.coulomb_friction
    excess = phi * alpha - alpha
    k = K * excess - C
    if k <= 0.0:
        return HalfCycleSolution(params, phi, STICKS, k, None, None, None, None, None, None)
    t2 = gap_crossing_time(k, alpha, T)
    D = -math.expm1(-t2 / T)
    velocity = -k * D
    if 4.0 * K * T <= 1.0:
        return HalfCycleSolution(
            params, phi, OVERDAMPED, k, t2, velocity, None, None, None, None)
    rho, lam = _damping(params)
    y, x = lam * D, rho * (D - 2.0)
    t3 = math.atan2(y, x) / lam
    abs_cos = -x / math.hypot(x, y)
    H = (1.0 - D + D * D * K * T) / (1.0 - 0.5 * D) * math.exp(-rho * t3) * abs_cos
    friction_share = C / (K * excess)  # c = (C/α)/(K(φ - 1))
    decrement = (1.0 - friction_share) * H - friction_share
    next_peak = C / K - alpha - (k / K) * H
    outcome = OSCILLATES if decrement >= 0.0 else NO_OVERSHOOT
    return HalfCycleSolution(
        params, phi, outcome, k, t2, velocity, t3, next_peak, decrement, t2 + t3)


def half_cycle_motor_angle(solution: HalfCycleSolution, times: FloatArray) -> FloatArray:
    """θm(t) [rad] over the half cycle, t in [0, T/2] [s] (eqs. 19 and the corrected 23).

    Only for a solution with a next peak (outcome 'oscillates' or 'no_overshoot').
    """
    if solution.gap_time is None or solution.half_period is None:
        raise ValueError(f'no next peak to trace: outcome {solution.outcome!r}')
    p = solution.params
    K, T, C, alpha = (p.velocity_constant, p.motor_time_constant, p.coulomb_friction,
                      p.backlash_half_width)
    t = np.asarray(times, dtype=float)
    k, t2 = solution.drive_excess, solution.gap_time
    start = solution.normalised_amplitude * alpha
    x = np.minimum(t, t2) / T
    gap = start - k * T * (x + np.expm1(-x))
    rho, lam = _damping(p)
    u0 = k / K
    v0 = float(solution.contact_velocity or 0.0)
    t1 = np.maximum(t - t2, 0.0)
    contact = C / K - alpha + np.exp(-rho * t1) * (
        u0 * np.cos(lam * t1) + (v0 + rho * u0) / lam * np.sin(lam * t1))
    return np.where(t <= t2, gap, contact)
