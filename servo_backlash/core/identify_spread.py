"""The spread of ``identify``'s parameters: a Monte Carlo over the encoder, linearised.

Jacobian standard errors assume white residuals; quantised readings are not white (on a slow
stretch the error stays on one count for many samples), so they come out several times too
small. Here each replica reads the fitted trajectory f again through the encoder model of the
record, with a new noise stream (σ) and a new zero of the count grid (uniform over one count
q), and the fit's linearised response Δz = J⁺·(reading - f) to that error is taken (J: the
fit's Jacobian at the solution). The spread of a parameter is the 95th percentile of |Δ| over
the replicas: a 95 % half-width that carries the correlation of the quantisation error along
the record. No simulation is run for it.

The zero is drawn, not taken from the readings: f is the least-squares fit to the readings, so
J^T·(reading - f) vanishes for readings of f on their own grid, and the spread would shrink to
the noise alone. The quantisation error of one trajectory is fixed by where the grid lies, so
over noise streams alone (the grid held) the errors of one record repeat: the spread is the
spread over encoder zeros too.
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

__all__ = ['monte_carlo_spread', 'noise_sigma', 'encoder_error']

FloatArray = npt.NDArray[np.float64]
_CORRELATED = 0.99
_CHUNK = 64


class _Problem(Protocol):
    free: tuple[str, ...]
    scale: dict[str, float]

    def values(self, z: FloatArray) -> dict[str, float]: ...

    def residuals(self, z: FloatArray, count: int) -> FloatArray: ...


def encoder_error(fitted: FloatArray, sigma: float, quantum: float,
                  rng: np.random.Generator, zero: float | None = None) -> FloatArray:
    """reading - f of an encoder (noise σ [rad], counts of q [rad] from ``zero`` [rad], None:
    a zero drawn uniformly over one count) reading f."""
    noisy = fitted + sigma * rng.standard_normal(fitted.size) if sigma > 0.0 else fitted
    if quantum > 0.0:
        offset = quantum * rng.uniform() if zero is None else zero
        noisy = quantum * np.round((noisy - offset) / quantum) + offset
    return np.asarray(noisy - fitted, dtype=float)


def noise_sigma(fitted: list[FloatArray], zeros: list[float], residual: FloatArray,
                quantum: float) -> float:
    """σ [rad] for which the encoder model on the readings' grid (``zeros``: the zero of each
    angle's counts) has the rms error of the fit's residuals."""
    target = float(np.sqrt(np.mean(residual ** 2)))

    def rms(sigma: float) -> float:
        rng = np.random.Generator(np.random.PCG64(12345))
        errors = [encoder_error(f, sigma, quantum, rng, zero)
                  for f, zero in zip(fitted, zeros, strict=True)]
        return float(np.sqrt(np.mean(np.concatenate(errors) ** 2)))

    if quantum == 0.0:
        return target
    if rms(0.0) >= target:
        return 0.0
    low, high = 0.0, max(target, quantum)
    for _ in range(25):
        middle = 0.5 * (low + high)
        low, high = (middle, high) if rms(middle) < target else (low, middle)
    return 0.5 * (low + high)


def _jacobian(problem: _Problem, z: FloatArray, count: int) -> FloatArray:
    """Forward differences of the residuals at z."""
    base = problem.residuals(z, count)
    columns = []
    for i in range(z.size):
        step = 1e-7 * max(1.0, abs(float(z[i])))
        shifted = z.copy()
        shifted[i] += step
        columns.append((problem.residuals(shifted, count) - base) / step)
    return np.column_stack(columns)


def _responses(jacobian: FloatArray, fitted: list[FloatArray], sigma: float, quantum: float,
               replicas: int, seed: int) -> FloatArray:
    """Δz = J⁺·(reading - f) of each replica (rows)."""
    q, r = np.linalg.qr(jacobian)
    rng = np.random.Generator(np.random.PCG64(seed))
    deltas = []
    for begin in range(0, replicas, _CHUNK):
        block = np.column_stack([
            np.concatenate([encoder_error(f, sigma, quantum, rng) for f in fitted])
            for _ in range(min(_CHUNK, replicas - begin))])
        deltas.append(np.linalg.solve(r, q.T @ block).T)
    return np.vstack(deltas) if deltas else np.zeros((0, jacobian.shape[1]))


def monte_carlo_spread(
        problem: Any, z: FloatArray, jacobian: FloatArray | None, fitted: list[FloatArray],
        sigma: float, quantum: float, replicas: int, seed: int,
) -> tuple[dict[str, float | None], list[tuple[str, str, float]], list[str]]:
    """Spreads by parameter name (None: not identifiable), strongly correlated pairs, notes."""
    names: tuple[str, ...] = problem.free
    spreads: dict[str, float | None] = {}
    notes: list[str] = []
    if not names:
        return spreads, [], notes
    count = fitted[0].size
    if jacobian is None:
        jacobian = _jacobian(problem, z, count)
    jacobian = np.asarray(jacobian, dtype=float)
    norms = np.linalg.norm(jacobian, axis=0)
    dead = norms <= 1e-12 * max(float(norms.max()), 1e-300)
    live = np.flatnonzero(~dead)
    dz = _responses(jacobian[:, live], fitted, sigma, quantum, replicas, seed)
    values = problem.values(z)
    physical = np.empty_like(dz)
    with np.errstate(over='ignore', invalid='ignore'):
        for k, index in enumerate(live.tolist()):
            name = names[index]
            if name in ('velocity_constant', 'motor_time_constant'):
                physical[:, k] = values[name] * np.expm1(dz[:, k])
            else:
                physical[:, k] = dz[:, k] * problem.scale[name]
    spreads = dict.fromkeys(names)
    for k, index in enumerate(live.tolist()):
        spread = float(np.percentile(np.abs(physical[:, k]), 95.0)) if (
            physical.shape[0]) else 0.0
        spreads[names[index]] = spread if math.isfinite(spread) else None
    physical = np.where(np.isfinite(physical), physical, 0.0)
    correlations: list[tuple[str, str, float]] = []
    wanted = [k for k, index in enumerate(live.tolist()) if names[index] in (
        'velocity_constant', 'motor_time_constant', 'coulomb_friction',
        'backlash_half_width', 'time_shift')]
    if physical.shape[0] > 2 and len(wanted) > 1:
        matrix = np.atleast_2d(np.asarray(np.corrcoef(physical[:, wanted], rowvar=False)))
        for i, a in enumerate(wanted):
            for j in range(i + 1, len(wanted)):
                rho = float(matrix[i, j])
                if math.isfinite(rho) and abs(rho) > _CORRELATED:
                    correlations.append((names[live[a]], names[live[wanted[j]]], rho))
    if sigma == 0.0 and quantum == 0.0:
        notes.append('the residuals are zero: no spread can be estimated (exact data)')
    return spreads, correlations, notes
