"""The time and angle of one extremum or stop, fitted to the samples around it (eqs. 1-4).

At an extremum t* the velocity is zero and, between events, each side is a piece with constant
input, so each side is a known shape scaled by its acceleration at t*:

    θ(t) = θ* + a_L·f_L(t - t*)   for t < t*,     θ(t) = θ* + a_R·f_R(t - t*)   for t >= t*

* contact (the motor pushing the load, or no backlash): T_m·θ'' + θ' + K·θ = const, so
  f(s) = -(T_m/K)·(y(s) - 1) with y the free response of T_m·y'' + y' + K·y = 0, y(0) = 1,
  y'(0) = 0 (under-, critically or over-damped);
* gap (the load frozen, eq. 3): T_m·θ'' + θ' = const, so f(s) = T_m²·(exp(-s/T_m) - 1 + s/T_m);
* stuck (stiction, eq. 4), or a frozen load: f = 0.

Each f(s) = s²/2 + O(s³): θ'(t*) = 0 holds by construction, and a_L and a_R are fitted
separately because the acceleration jumps at t* when the friction C reverses. For a fixed t* the
fit is linear in (θ*, a_L, a_R); t* is the minimum of the residual over a bracket (bounded
Brent to 1e-7 s by default, or to 1e-7 of the bracket if that is finer). The fit uses each
sample at its own time.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
import numpy.typing as npt

from servo_backlash.core.model.params import PlantParams

__all__ = ['CONTACT', 'GAP', 'STUCK', 'PeakFit', 'fit_peak', 'shape']

FloatArray = npt.NDArray[np.float64]

CONTACT, GAP, STUCK = 'contact', 'gap', 'stuck'
TIME_TOLERANCE = 1e-7  # s: t* is located to this (or to 1e-7 of the bracket if finer)


@dataclass(frozen=True)
class PeakFit:
    """A fitted extremum: time t* [s], angle θ* [rad], accelerations a_L, a_R [rad/s²] on the
    two sides, and the rms residual [rad]."""

    time: float
    angle: float
    left_acceleration: float
    right_acceleration: float
    rms: float


def shape(params: PlantParams, piece: str, s: FloatArray) -> FloatArray:
    """f(s) of the piece (s = t - t* [s]), with f(s) = s²/2 + O(s³)."""
    tm = params.motor_time_constant
    if piece == STUCK:
        return np.zeros_like(s)
    if piece == GAP:
        return tm * tm * (np.expm1(-s / tm) + s / tm)
    gain = params.velocity_constant
    rho = 1.0 / (2.0 * tm)
    disc = rho * rho - gain / tm
    decay = np.exp(-rho * s)
    if disc < 0.0:
        lam = math.sqrt(-disc)
        y = decay * (np.cos(lam * s) + (rho / lam) * np.sin(lam * s))
    elif disc > 0.0:
        mu = math.sqrt(disc)
        y = decay * (np.cosh(mu * s) + (rho / mu) * np.sinh(mu * s))
    else:
        y = decay * (1.0 + rho * s)
    return -(tm / gain) * (y - 1.0)


def _solve(
        params: PlantParams, pieces: tuple[str, str], t: FloatArray, x: FloatArray,
        t_star: float, level: float | None = None) -> tuple[float, FloatArray]:
    """Residual sum of squares and (θ*, a_L, a_R) for one t* (θ* = ``level`` if given)."""
    s = t - t_star
    left = s < 0.0
    if level is not None:
        x = x - level
    columns = [] if level is not None else [np.ones_like(s)]
    for piece, side in zip(pieces, (left, ~left), strict=True):
        if piece != STUCK:
            columns.append(np.where(side, shape(params, piece, s), 0.0))
    basis = np.stack(columns, axis=1)
    normal = basis.T @ basis
    try:
        coef = np.linalg.solve(normal, basis.T @ x)
        rank = len(columns)
    except np.linalg.LinAlgError:
        coef = np.zeros(len(columns))
        rank = 0
    residual = x - basis @ coef
    full = np.zeros(3)
    k = 0
    if level is None:
        full[0] = coef[0]
        k = 1
    else:
        full[0] = level
    for j, piece in enumerate(pieces):
        if piece != STUCK:
            full[1 + j] = coef[k] if rank == len(columns) else math.nan
            k += 1
    return float(residual @ residual), full


def fit_peak(
        params: PlantParams, pieces: tuple[str, str], t: FloatArray, x: FloatArray,
        bracket: tuple[float, float], level: float | None = None,
        time_tolerance: float = TIME_TOLERANCE) -> PeakFit:
    """Fit the extremum of samples (t [s], x [rad]) with t* in ``bracket`` [s].

    Args:
        pieces: the shapes before and after t* (CONTACT, GAP or STUCK).
        level: θ* when it is known (a rest level), else None (fitted).
        time_tolerance: how closely t* is located [s] (or to 1e-7 of the bracket if finer).
    """
    lo, hi = bracket
    tolerance = max(min((hi - lo) * 1e-7, time_tolerance), 1e-15)

    def cost(t_star: float) -> float:
        return _solve(params, pieces, t, x, t_star, level)[0]

    if hi - lo <= tolerance:
        t_star = 0.5 * (lo + hi)
    else:
        # bounded Brent (parabolic steps): the residual is smooth in t*, since both sides
        # meet at t* with the same angle and zero slope (scipy imported here: slow to load)
        from scipy.optimize import minimize_scalar

        found = minimize_scalar(cost, bounds=(lo, hi), method='bounded',
                                options={'xatol': tolerance})
        t_star = float(found.x)
    sse, coef = _solve(params, pieces, t, x, t_star, level)
    return PeakFit(t_star, float(coef[0]), float(coef[1]), float(coef[2]),
                   math.sqrt(sse / max(t.size, 1)))
