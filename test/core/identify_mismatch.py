"""A servo that is not the paper's model, for judging ``identify`` on records it cannot fit
exactly (test-side code, used by the tests and by ``bench/bench_identify.py --mismatch``).

Three departures from eqs. (1)-(4), each with the paper's model as its limit:

* compliance: the load follows the play through a spring, θo' = λ·dz(θm - θo; α) [rad/s],
  dz(x; α) = x - α above α, x + α below -α, 0 inside (λ [1/s]; λ = inf: the rigid play of
  eq. 3, θo = θm ∓ α while pushing, frozen in the gap);
* breakaway above the Coulomb level: a motor at rest sticks while |K·θe| <= B (B >= C
  [rad/s]) and moves with F = C·sgn(θm') (B = C: eq. 4);
* a loop delay d [s]: the drive is K·(θi(t - d) - θo_d(t)), θo_d the load angle through a
  first-order Padé delay, θo_d = 2x - θo with x' = (2/d)·(θo - x) (close to θo(t - d) for
  the servo's frequencies << 2/d; d = 0: no delay).

Integrated by ``scipy.integrate.solve_ivp`` (DOP853) piece by piece: a piece ends at an input
change (delayed by d), at the motor's velocity zero (stick or reverse), at breakaway while
stuck, and (rigid) where the motor reaches the far side of the gap. Readings go through the
project's encoder (``core/model/sensor.py``) when one is given.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.integrate import solve_ivp

from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.sensor import Encoder

__all__ = ['Mismatch', 'mismatch_run']

FloatArray = npt.NDArray[np.float64]
_RTOL, _ATOL = 1e-11, 1e-13


@dataclass(frozen=True)
class Mismatch:
    """The departures: ``stiffness`` λ [1/s] (inf: rigid), ``breakaway`` B/C [unitless, >=
    1], ``delay`` d [s]."""

    stiffness: float = math.inf
    breakaway: float = 1.0
    delay: float = 0.0


def _dead_zone(x: float, alpha: float) -> float:
    return x - alpha if x > alpha else (x + alpha if x < -alpha else 0.0)


def mismatch_run(params: PlantParams, mismatch: Mismatch, steps: list[tuple[float, float]],
                 times: FloatArray, initial: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 encoder: Encoder | None = None) -> tuple[FloatArray, FloatArray]:
    """θm, θo [rad] at ``times`` [s] (from ``times[0]``, at rest at ``initial`` = (θm, θo,
    θi)), θi stepping to v at t for each (t, v) of ``steps``; read through ``encoder`` when
    given."""
    gain, tm = params.velocity_constant, params.motor_time_constant
    friction, alpha = params.coulomb_friction, params.backlash_half_width
    hold = mismatch.breakaway * friction
    lam, delay = mismatch.stiffness, mismatch.delay
    rigid = math.isinf(lam)
    t = float(times[0])
    theta, load, theta_i = initial
    y = np.array([theta, 0.0, load, load])  # θm, ω, θo, Padé state x
    changes = sorted((at + delay, value) for at, value in steps)
    motor_out = np.full(times.size, np.nan)
    load_out = np.full(times.size, np.nan)
    stuck, direction, contact = True, 0.0, 0.0
    end = float(times[-1])

    def delayed_load(state: Any) -> float:
        return float(2.0 * state[3] - state[2]) if delay > 0.0 else float(state[2])

    def drive(state: Any, value: float) -> float:
        return gain * (value - delayed_load(state))

    def contact_side(state: Any, s: float) -> float:
        """The side pushed (rigid): s where the motor moving in s sits at the gap's edge."""
        return s if s * (state[0] - state[2]) >= alpha - 1e-12 * max(1.0, alpha) else 0.0

    while t < end:
        value = theta_i
        upcoming = [c for c in changes if c[0] > t]
        stop = min(upcoming[0][0], end) if upcoming else end
        if stuck and abs(drive(y, value)) > hold:
            stuck, direction = False, math.copysign(1.0, drive(y, value))
            contact = contact_side(y, direction) if rigid else 0.0

        def rhs(_t: float, state: Any, s: float = direction, on: bool = stuck,
                c: float = contact, v: float = value) -> list[float]:
            omega = 0.0 if on else float(state[1])
            accel = 0.0 if on else (drive(state, v) - omega - friction * s) / tm
            if rigid:
                d_load = omega if c != 0.0 else 0.0
            else:
                d_load = lam * _dead_zone(float(state[0] - state[2]), alpha)
            d_x = 2.0 / delay * (state[2] - state[3]) if delay > 0.0 else 0.0
            return [omega, accel, d_load, d_x]

        events: list[Any] = []
        if stuck:
            if abs(drive(y, value)) < hold:  # (|K·θe| = B = 0: at rest on the input)
                def breakaway(_t: float, state: Any, v: float = value) -> float:
                    return abs(drive(state, v)) - hold
                breakaway.terminal = True  # type: ignore[attr-defined]
                breakaway.direction = 1.0  # type: ignore[attr-defined]
                events.append(breakaway)
        else:
            def velocity_zero(_t: float, state: Any) -> float:
                return float(state[1])
            velocity_zero.terminal = True  # type: ignore[attr-defined]
            velocity_zero.direction = -direction  # type: ignore[attr-defined]
            events.append(velocity_zero)
            if rigid and contact == 0.0 and alpha > 0.0:
                def reach(_t: float, state: Any, s: float = direction) -> float:
                    return float(s * (state[0] - state[2]) - alpha)
                reach.terminal = True  # type: ignore[attr-defined]
                reach.direction = 1.0  # type: ignore[attr-defined]
                events.append(reach)
        if rigid and not stuck and alpha == 0.0:
            contact = direction
        solution = solve_ivp(rhs, (t, stop), y, method='DOP853', rtol=_RTOL, atol=_ATOL,
                             events=events, dense_output=True)
        t_new = float(solution.t[-1])
        inside = (times >= t) & (times <= t_new) if t_new >= end else (
            (times >= t) & (times < t_new))
        if np.any(inside):
            values = solution.sol(times[inside])
            motor_out[inside], load_out[inside] = values[0], values[2]
        y = solution.y[:, -1].copy()
        hit = solution.status == 1
        t = t_new
        if not hit:
            for at, v in changes:
                if at <= t:
                    theta_i = v
            continue
        if stuck:  # breakaway: |K·θe| reached B
            u = drive(y, value)
            stuck, direction = False, math.copysign(1.0, u)
            contact = contact_side(y, direction) if rigid else 0.0
            continue
        if solution.t_events[0].size:  # the velocity's zero: stick or reverse
            y[1] = 0.0
            contact = 0.0
            u = drive(y, value)
            if abs(u) <= hold:
                stuck = True
            else:
                direction = math.copysign(1.0, u)
                contact = contact_side(y, direction) if rigid else 0.0
        else:  # the far side of the gap reached
            contact = direction
            y[2] = y[0] - direction * alpha
    if encoder is not None:
        motor_out, load_out = encoder.reader().read(motor_out, load_out)
    return motor_out, load_out
