"""Fixtures of the core tests.

``paper_half_cycle``, an oracle: the paper's closed-form half cycle, eqs. (19)-(28), coded directly
from the printed formulas (t2 from eqs. 21-22 by bisection to one ulp, t3 from eq. 25, θm3 from
eq. 26), independent of the simulator's generic piece solutions."""

from __future__ import annotations

from collections.abc import Callable
import math

import pytest


def _paper_half_cycle(
        gain: float, time_constant: float, friction: float, alpha: float,
        phi: float) -> tuple[float, float, float] | None:
    """(t2, t3, θm3) for a start at a motor peak θm = φα, or None if k <= 0 (eq. 20)."""
    peak = phi * alpha
    k = gain * (peak - alpha) - friction
    if k <= 0.0:
        return None

    def gap_residual(t: float) -> float:  # eq. (21): k*(t2 - T_m*D) - 2α
        return k * (t + time_constant * math.expm1(-t / time_constant)) - 2.0 * alpha

    lo, hi = 0.0, time_constant
    while gap_residual(hi) < 0.0:
        lo, hi = hi, 2.0 * hi
    while True:
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if gap_residual(mid) < 0.0:
            lo = mid
        else:
            hi = mid
    t2 = lo if abs(gap_residual(lo)) < abs(gap_residual(hi)) else hi
    d = -math.expm1(-t2 / time_constant)  # eq. (22)
    rho = 1.0 / (2.0 * time_constant)
    lam = math.sqrt(gain / time_constant - rho * rho)  # eq. (24)
    t3 = (math.pi + math.atan((lam * d / rho) / (d - 2.0))) / lam  # eq. (25), λt3 in (π/2, π)
    dead = friction / gain
    theta3 = dead - alpha + (peak - alpha - dead) * (1.0 - d + d * d * gain * time_constant) / (
        1.0 - d / 2.0) * math.exp(-rho * t3) * math.cos(lam * t3)  # eq. (26)
    return t2, t3, theta3


HalfCycleOracle = Callable[
    [float, float, float, float, float], 'tuple[float, float, float] | None']


@pytest.fixture
def paper_half_cycle() -> HalfCycleOracle:
    """The closed-form half cycle of the paper: f(K, T_m, C, α, φ) -> (t2, t3, θm3) or None."""
    return _paper_half_cycle
