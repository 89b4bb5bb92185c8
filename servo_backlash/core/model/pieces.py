"""Closed-form pieces of eq. (1) sampled by numpy: the sampler of the plain-Python build.

Between two events the motor is stuck (nothing moves), in the gap (first order in the velocity)
or in contact (a damped second-order system); ``closed_form.py`` has their laws and scalar
solutions, written here with numpy. ``kernel.sample`` calls these for a piece of more than a
few samples. Sampling by anchors follows ``closed_form.anchors_hold`` like the compiled
sampler; only the underdamped contact uses it here, since numpy evaluates the gap's one
exponential per sample at the cost of the anchored products.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from servo_backlash.core.model import closed_form as cf

__all__ = ['fill_gap', 'fill_contact', 'contact_arrays']

FloatArray = npt.NDArray[np.float64]

_PHI2_REVERSED = tuple(reversed(cf.PHI2_COEFFS))


def _phi2_array(x: FloatArray, expm1_minus_x: FloatArray) -> FloatArray:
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


def fill_gap(times: FloatArray, t0: float, theta0: float, omega0: float, time_constant: float,
             terminal_velocity: float, theta: FloatArray, omega: FloatArray,
             scratch: FloatArray) -> None:
    """θm [rad], θm' [rad/s] of a gap piece (from θ0, ω0 at t0 [s], T_m [s], w∞ [rad/s]) at the
    ascending ``times`` [s] into ``theta``, ``omega`` (``scratch``: one more array as long):
    ``closed_form.gap_state`` in place, ``omega`` holding x = τ/T, then e^{-x} - 1, ``theta``
    φ2(x); the series of φ2 only over the leading small x."""
    T, w0, w_inf = time_constant, omega0, terminal_velocity
    tau = np.subtract(times, t0, out=scratch)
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
    x += theta0
    m *= w0 - w_inf
    m += w0


def contact_arrays(tau: FloatArray, theta0: float, omega0: float, velocity_constant: float,
                   time_constant: float, equilibrium: float) -> tuple[FloatArray, FloatArray]:
    """``closed_form.contact_state`` over an array of τ [s]: (θm [rad], θm' [rad/s]).

    A second copy of that formula, kept because the scalar one is what numba compiles and the
    plant evaluates per tick, while arrays need numpy and a mask for the overdamped split;
    test_pieces.py holds the two equal to rounding, sample by sample."""
    x0, v0, rho, wn2, disc = cf.contact_terms(
        theta0, omega0, velocity_constant, time_constant, equilibrium)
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
    return equilibrium + x, v


def fill_contact(times: FloatArray, t0: float, theta0: float, omega0: float,
                 velocity_constant: float, time_constant: float, equilibrium: float,
                 uniform: bool, theta: FloatArray, omega: FloatArray) -> None:
    """θm [rad], θm' [rad/s] of a contact piece (from θ0, ω0 at t0 [s], K, T_m, θ*) at the
    ascending ``times`` [s] into ``theta``, ``omega``: by anchors where the piece is underdamped
    and ``anchors_hold`` on a uniform grid, else by ``contact_arrays``."""
    x0, v0, rho, wn2, disc = cf.contact_terms(
        theta0, omega0, velocity_constant, time_constant, equilibrium)
    if not (disc > 0.0 and uniform and cf.anchors_hold(
            times.size, float(times[0]), float(times[-1]), math.sqrt(wn2))):
        theta[:], omega[:] = contact_arrays(times - t0, theta0, omega0, velocity_constant,
                                            time_constant, equilibrium)
        return
    body = _fill_blocks(times, t0, (x0, v0, rho, wn2, disc), equilibrium, theta, omega)
    if body < times.size:  # the last, partial block
        theta[body:], omega[body:] = contact_arrays(
            times[body:] - t0, theta0, omega0, velocity_constant, time_constant, equilibrium)


def _fill_blocks(times: FloatArray, t0: float, terms: tuple[float, float, float, float, float],
                 equilibrium: float, theta: FloatArray, omega: FloatArray) -> int:
    """e^{-ρτ}·(a·cos λτ + b·sin λτ) at anchors every ANCHOR_BLOCK samples (τ_i) plus the
    first block's offsets δ_j as P_i·U_j + Q_i·V_j, each sample then stepped over ε (the
    rounding of its grid time) by a second-order Taylor step, derivatives from eq. 1: the
    compiled sampler's method (kernel.py), written with numpy. Returns the samples filled (whole
    blocks)."""
    x0, v0, rho, wn2, disc = terms
    lam = math.sqrt(disc) * rho
    block = cf.ANCHOR_BLOCK
    n = times.size
    rows = n // block
    body = rows * block
    anchors = times[:body:block]
    delta = times[:block] - times[0]
    eps = times[:body].reshape(rows, block) - anchors[:, np.newaxis]
    eps -= delta
    tau = anchors - t0
    decay_a = np.exp(-rho * tau)
    cos_a, sin_a = np.cos(lam * tau), np.sin(lam * tau)
    decay_d = np.exp(-rho * delta)
    u, w = decay_d * np.cos(lam * delta), decay_d * np.sin(lam * delta)
    blocks = []
    for out, a, b in ((theta, x0, (v0 + rho * x0) / lam),
                      (omega, v0, -(wn2 * x0 + rho * v0) / lam)):
        p = decay_a * (a * cos_a + b * sin_a)
        q = decay_a * (b * cos_a - a * sin_a)
        rows_out = out[:body].reshape(rows, block)
        np.multiply.outer(p, u, out=rows_out)
        rows_out += np.multiply.outer(q, w)
        blocks.append(rows_out)
    x, v = blocks  # θm - θ*, θm' at the block times
    accel = -(wn2 * x + (2.0 * rho) * v)  # θm'' by eq. (1), then θm‴
    jerk = -(wn2 * v + (2.0 * rho) * accel)
    x += eps * (v + 0.5 * eps * accel)
    v += eps * (accel + 0.5 * eps * jerk)
    x += equilibrium
    return body
