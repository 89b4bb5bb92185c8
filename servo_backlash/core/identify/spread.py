"""The spread of ``identify``'s parameters: a Monte Carlo over the encoder, linearised.

The model of the error: each reading is y = q*round((θ + n - z0)/q) + z0
(``core/model/sensor.py``): white Gaussian noise n of σ (one σ for all angles), then counts of q
(each angle's own: a motor encoder may count finer than the load's) from a zero z0 that is unknown
and uniform over one count. The error of the least-squares fit is then Δz = J⁺·(y - f) (J: the
Jacobian of the model at the solution, f the trajectory); that linearisation held to three digits
on the bench records. ``identify`` ends with the likelihood fit of quantised readings
(``likelihood.py``); its response is taken as one Gauss-Newton step of the deviance
residuals r from the least-squares response: Δ = Δ_LS - M⁻¹·Jᵀ(r'·r) at the readings moved by
J·Δ_LS, M = Jᵀ·diag(r'²)·J formed once, from one replica's readings of f
(``_LIKELIHOOD_STEPS``). Jacobian standard errors assume white residuals; quantised readings
are not white (on a slow stretch the error stays on one count for many samples), so they come
out several times too small.

The error depends on where the true trajectory lies on the count grid: on a rest the reading's
bias is a fixed function of the rest's place within a count, and α, a difference of two
angles, is set by where the motor's and the load's rests lie relative to each other. The
truth's place is not known: the fitted trajectory f lies off it by the fit error itself. So
each replica is a short chain: it reads f through the encoder model (a new noise stream of σ,
a new zero of the count grid: one zero for both angles when the readings of both lie on one
grid, as with the project's encoder; one each otherwise) and takes its least-squares response
Δ₀; a truth that f may have come from is then g₁ = f - J·Δ₀ (the least-squares error is the
wider of the two fits': a wider prior of where the truth lies); g₁ is read again (new noise,
new zero), and the replica's Δ is the fit's response to that reading (``_TRUTH_DRAWS`` = 1).
The spread of a parameter is the 95th percentile of |Δ| over the replicas: a 95 % half-width
that carries the correlation of the quantisation error along the record and the uncertainty
of the truth's place on the grid. No simulation is run for it (g is linear in Δ). The figures
of coverage are in docs/performance.md (``bench/bench_identify.py --random-zero``).

σ is what makes the encoder model reproduce the rms of the fit's residuals, taken over the
samples where the fitted angle moves by at least one count per sample. There the quantisation
error does not depend on where exactly f lies on the grid; on a rest it does, and the fit has
moved f to where the rest's readings fit best, which would make σ come out too large and the
spread too small. (With too few moving samples, slower ones are taken, then all.)

The zero is drawn, not taken from the readings: f is fitted to the readings, so the fit's
response to readings of f on their own grid vanishes, and the spread would shrink to the noise
alone.

A parameter fitted to its bound (C = 0 or α = 0, ``at_bound``) is held there: the fit cannot
move it below, so the linearised response of the others is that with its column removed (their
spreads and correlations with it held), and its own spread is one-sided, the 95th percentile of
how far above the bound the unconstrained response would take it (the width of [0, spread]
the record allows).
"""

from __future__ import annotations

from collections.abc import Sequence
import math
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from servo_backlash.core.identify.likelihood import DevianceTable

__all__ = ['monte_carlo_spread', 'noise_sigma', 'encoder_error', 'same_grid', 'at_bound',
           'BOUNDED']

FloatArray = npt.NDArray[np.float64]
_CORRELATED = 0.99
# Samples needed for σ from the moving stretches, and the speeds tried [counts per sample].
_MOVING_SAMPLES = 500
_MOVING_SPEEDS = (1.0, 0.5, 0.25)
# Times a replica's truth is drawn around the trajectory of the draw before (see the docstring).
_TRUTH_DRAWS = 1
# Gauss-Newton steps of the likelihood response from the least-squares response (one covers
# the actual error as well as more: docs/performance.md#identify).
_LIKELIHOOD_STEPS = 1
# The parameters bounded below by 0, and how close to 0 (in units of the parameter's scale, the
# optimizer's variable z) a fitted one is taken as at the bound: the trust-region fit keeps its
# iterates strictly inside the bounds, so a parameter pressed against 0 ends a little above it.
BOUNDED = ('coulomb_friction', 'backlash_half_width')
_AT_BOUND = 1e-6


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


def _moving(fitted: list[FloatArray],
            quanta: Sequence[float]) -> list[npt.NDArray[np.bool_]]:
    """Per angle, the samples at which f moves by at least a count (of its own q) per sample
    (the fastest speed of ``_MOVING_SPEEDS`` with ``_MOVING_SAMPLES`` of them; else all
    samples)."""
    if max(quanta) > 0.0:
        speeds = [np.abs(np.gradient(f)) if f.size > 1 else np.zeros(f.size) for f in fitted]
        for fraction in _MOVING_SPEEDS:
            masks = [speed >= fraction * q for speed, q in zip(speeds, quanta, strict=True)]
            if sum(int(mask.sum()) for mask in masks) >= _MOVING_SAMPLES:
                return masks
    return [np.ones(f.size, dtype=bool) for f in fitted]


def noise_sigma(fitted: list[FloatArray], zeros: list[float], residuals: list[FloatArray],
                quanta: Sequence[float]) -> float:
    """σ [rad] (one for all angles) for which the encoder model on the readings' grids
    (``quanta``: each angle's count q [rad], 0: not quantised; ``zeros``: the zero of each
    angle's counts) has the rms of the fit's ``residuals`` (per angle, f - reading) over the
    samples where f moves (see the module's docstring)."""
    masks = _moving(fitted, quanta)
    moving = [f[mask] for f, mask in zip(fitted, masks, strict=True)]
    target = float(np.sqrt(np.mean(np.concatenate([
        r[mask] for r, mask in zip(residuals, masks, strict=True)]) ** 2)))

    def rms(sigma: float) -> float:
        rng = np.random.Generator(np.random.PCG64(12345))
        errors = [encoder_error(f, sigma, q, rng, zero)
                  for f, q, zero in zip(moving, quanta, zeros, strict=True)]
        return float(np.sqrt(np.mean(np.concatenate(errors) ** 2)))

    if max(quanta) == 0.0:
        return target
    if rms(0.0) >= target:
        return 0.0
    low, high = 0.0, max(target, *quanta)
    for _ in range(25):
        middle = 0.5 * (low + high)
        low, high = (middle, high) if rms(middle) < target else (low, middle)
    return 0.5 * (low + high)


def same_grid(zeros: list[float], quanta: Sequence[float]) -> bool:
    """Whether the readings of all angles lie on one count grid (one count size q > 0 [rad],
    ``quanta``, and their ``zeros`` agree)."""
    quantum = quanta[0] if quanta else 0.0
    if quantum == 0.0 or len(zeros) < 2 or any(
            abs(q - quantum) > 1e-9 * quantum for q in quanta):
        return False
    gaps = [abs(zero - zeros[0]) for zero in zeros[1:]]
    return all(min(gap, quantum - gap) <= 1e-6 * quantum for gap in gaps)


def at_bound(problem: _Problem, z: FloatArray) -> tuple[str, ...]:
    """The free parameters of ``BOUNDED`` the fit at z left at their bound 0 (z <=
    ``_AT_BOUND``)."""
    return tuple(name for name, value in zip(problem.free, z.tolist(), strict=True)
                 if name in BOUNDED and value <= _AT_BOUND)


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


def _replica(fitted: list[FloatArray], sigma: float, quanta: Sequence[float],
             rng: np.random.Generator, shared_zero: bool) -> FloatArray:
    """reading - f of all angles (each on counts of its q [rad]), one replica (one drawn zero
    for all if ``shared_zero``: one count size)."""
    zero = quanta[0] * rng.uniform() if shared_zero and quanta[0] > 0.0 else None
    return np.concatenate([encoder_error(f, sigma, q, rng, zero)
                           for f, q in zip(fitted, quanta, strict=True)])


def _responses(jacobian: FloatArray, fitted: list[FloatArray], sigma: float,
               quanta: Sequence[float], replicas: int, seed: int, shared_zero: bool,
               tables: list[DevianceTable] | None = None) -> FloatArray:
    """Δz of each replica (rows): the fit's response to a reading of g, g a trajectory the
    truth may be: f moved by -J·Δ of an earlier reading, ``_TRUTH_DRAWS`` times (see the
    module's docstring). The least-squares response is J⁺·(reading - g). With ``tables`` (one
    per angle: the likelihood fit, ``likelihood.py``) the last response of the chain
    is the likelihood fit's: ``_LIKELIHOOD_STEPS`` Gauss-Newton steps of the deviance residuals
    from the least-squares response, with one normal matrix M for all replicas. J⁺ and M⁻¹ are
    formed once and applied to one replica at a time (matrix-vector)."""
    q, r = np.linalg.qr(jacobian)
    pseudo_inverse = np.linalg.solve(r, q.T)
    rng = np.random.Generator(np.random.PCG64(seed))
    joined = np.concatenate(fitted)
    splits = np.cumsum([f.size for f in fitted])[:-1]

    def response(truth: FloatArray, last: bool) -> FloatArray:
        error = _replica(np.split(truth, splits), sigma, quanta, rng, shared_zero)
        delta = np.asarray(pseudo_inverse @ error, dtype=float)
        if tables is None or not last:
            return delta
        for _ in range(_LIKELIHOOD_STEPS):
            moved = np.split(jacobian @ delta - error, splits)
            pairs = [t.evaluate(m) for t, m in zip(tables, moved, strict=True)]
            residual = np.concatenate([pair[0] for pair in pairs])
            slope = np.concatenate([pair[1] for pair in pairs])
            delta = delta - inverse @ (jacobian.T @ (slope * residual))
        return delta

    inverse = np.zeros((jacobian.shape[1],) * 2)
    if tables is not None:
        error = _replica(fitted, sigma, quanta, rng, shared_zero)
        slope = np.concatenate([t.evaluate(-e)[1] for t, e in zip(
            tables, np.split(error, splits), strict=True)])
        weighted = jacobian * slope[:, None]
        inverse = np.linalg.pinv(weighted.T @ weighted)

    deltas = []
    for _ in range(replicas):
        delta = response(joined, _TRUTH_DRAWS == 0)
        for draw in range(_TRUTH_DRAWS):
            delta = response(joined - jacobian @ delta, draw == _TRUTH_DRAWS - 1)
        deltas.append(delta)
    return np.vstack(deltas) if deltas else np.zeros((0, jacobian.shape[1]))


def monte_carlo_spread(
        problem: Any, z: FloatArray, jacobian: FloatArray | None, fitted: list[FloatArray],
        sigma: float, quanta: Sequence[float], replicas: int, seed: int,
        shared_zero: bool = False, tables: list[DevianceTable] | None = None,
) -> tuple[dict[str, float | None], list[tuple[str, str, float]], list[str]]:
    """Spreads by parameter name (None: not identifiable), strongly correlated pairs, notes.
    ``quanta``: the count q [rad] of each fitted angle (0: not quantised). Parameters at their
    bound (``at_bound``) are held there for the others' spreads and correlations; their own
    spread is one-sided (see the module's docstring)."""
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
    held = np.array([name in at_bound(problem, z) for name in names])
    live = np.flatnonzero(~dead & ~held)
    dz = _responses(jacobian[:, live], fitted, sigma, quanta, replicas, seed, shared_zero,
                    tables)
    values = problem.values(z)
    bound_spreads: dict[str, float | None] = {}
    if held.any():
        unconstrained = np.flatnonzero(~dead)
        free_dz = _responses(jacobian[:, unconstrained], fitted, sigma, quanta, replicas,
                             seed, shared_zero, tables)
        for k, index in enumerate(unconstrained.tolist()):
            if held[index]:
                above = np.maximum(free_dz[:, k], 0.0) * problem.scale[names[index]]
                spread = float(np.percentile(above, 95.0)) if above.size else 0.0
                bound_spreads[names[index]] = spread if math.isfinite(spread) else None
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
    spreads.update(bound_spreads)
    physical = np.where(np.isfinite(physical), physical, 0.0)
    correlations: list[tuple[str, str, float]] = []
    wanted = [k for k, index in enumerate(live.tolist()) if names[index] in (
        'velocity_constant', 'motor_time_constant', 'coulomb_friction',
        'backlash_half_width', 'input_offset', 'time_shift')]
    if physical.shape[0] > 2 and len(wanted) > 1:
        matrix = np.atleast_2d(np.asarray(np.corrcoef(physical[:, wanted], rowvar=False)))
        for i, a in enumerate(wanted):
            for j in range(i + 1, len(wanted)):
                rho = float(matrix[i, j])
                if math.isfinite(rho) and abs(rho) > _CORRELATED:
                    correlations.append((names[live[a]], names[live[wanted[j]]], rho))
    if sigma == 0.0 and max(quanta) == 0.0:
        notes.append('the residuals are zero: no spread can be estimated (exact data)')
    return spreads, correlations, notes
