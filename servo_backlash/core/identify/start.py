"""A starting point for ``identify`` taken from the data alone (no guess from the user).

K, T_m and C come from a regression of eq. (1), ``T_m*θm'' + θm' + C*sgn(θm') = K*θe``, by
modulating functions: over windows of the samples (resampled to a uniform grid) in which the
motor does not stick, eq. (1) times a smooth bump φ integrated by parts is linear in K, T_m, C
and needs no derivative of the noisy samples, only sgn(θm') from a Savitzky-Golay slope. With
the load encoder alone the windows are those in which the load moves: then θm = θo ± α, so the
derivatives are the motor's. α (eq. 3) is the median of |θm - θo| while the load moves when
both angles are recorded; with the motor alone it is the width of the play operator whose load
makes the regression fit best; with the load alone ``identify`` scans it by simulation.

The encoder's quantum q (rad per count) is found from the readings themselves: the smallest
step between distinct values, kept only if all readings are whole numbers of such steps apart;
the grid's zero is where they lie modulo q.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
import numpy.typing as npt
from scipy.signal import savgol_filter

from servo_backlash.core.model.params import LIMITS

__all__ = ['Start', 'quantum_of', 'count_zero', 'data_start', 'play', 'input_at',
           'tracking_start']

FloatArray = npt.NDArray[np.float64]

# Fraction of the largest speed above which the load counts as moving (contact, eq. 3).
_FAST = 0.15
# A step between readings within this many ulps of the largest |reading| is the rounding of
# floats (every float64 in [1, 2) is a whole number of 2^-52), not an encoder's count.
_ROUNDING_ULPS = 1024.0


@dataclass(frozen=True)
class Start:
    """A starting point: K [1/s], T_m [s], C [rad/s], α [rad] (α None: to be scanned)."""

    velocity_constant: float
    motor_time_constant: float
    coulomb_friction: float
    backlash_half_width: float | None


def quantum_of(angle: FloatArray) -> float:
    """q [rad]: the count size of quantised readings, 0 if they are not quantised (or the
    smallest step is a float's rounding, within ``_ROUNDING_ULPS`` ulps)."""
    values = np.unique(angle[np.isfinite(angle)])
    if values.size < 2:
        return 0.0
    steps = np.diff(values)
    step = float(steps.min())
    if step <= _ROUNDING_ULPS * float(np.spacing(np.max(np.abs(values)))):
        return 0.0  # floats that differ by their rounding: no encoder counts so fine
    counts = (values - values[0]) / step
    if np.max(np.abs(counts - np.round(counts))) > 1e-6:
        return 0.0
    return step


def count_zero(angle: FloatArray, quantum: float) -> float:
    """The offset [rad] in [0, q) of the count grid the readings lie on (0 if q = 0)."""
    finite = angle[np.isfinite(angle)]
    if quantum == 0.0 or finite.size == 0:
        return 0.0
    offset = float(np.mod(finite[0], quantum))
    return 0.0 if min(offset, quantum - offset) <= 1e-9 * quantum else offset


def input_at(times: FloatArray, input_times: FloatArray, input_values: FloatArray,
             initial_input: float) -> FloatArray:
    """θi [rad] at ``times`` [s] of the piecewise-constant schedule (a change shows at its
    own instant)."""
    index = np.searchsorted(input_times, times, side='right')
    values = np.concatenate([[initial_input], input_values])
    return np.asarray(values[index], dtype=float)


def play(motor: FloatArray, half_width: float, load0: float) -> FloatArray:
    """θo [rad] of eq. (3): the play (hysteresis) operator of θm with half-width α."""
    load = np.empty_like(motor)
    current = load0
    for i, theta in enumerate(motor.tolist()):
        if theta - current > half_width:
            current = theta - half_width
        elif current - theta > half_width:
            current = theta + half_width
        load[i] = current
    return load


def _uniform(times: FloatArray, angle: FloatArray) -> tuple[FloatArray, FloatArray]:
    dt = float(np.median(np.diff(times)))
    count = int((times[-1] - times[0]) / dt) + 1
    grid = times[0] + dt * np.arange(count)
    return grid, np.interp(grid, times, angle)


def _window(count: int) -> int:
    length = int(min(max(count // 300, 9), 201))
    return length if length % 2 else length + 1


def _bump(length: int, dt: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """φ = (τ(1-τ))^4 on a window of ``length`` samples, and φ', φ'' [1/s, 1/s²]."""
    span = (length - 1) * dt
    tau = np.linspace(0.0, 1.0, length)
    core = tau * (1.0 - tau)
    slope = 1.0 - 2.0 * tau
    phi = core ** 4
    d_phi = 4.0 * core ** 3 * slope / span
    dd_phi = (12.0 * core ** 2 * slope ** 2 - 8.0 * core ** 3) / span ** 2
    return phi, d_phi, dd_phi


def _regress(angle: FloatArray, velocity: FloatArray, error: FloatArray,
             use: npt.NDArray[np.bool_], length: int, dt: float) -> tuple[FloatArray, float]:
    """(K, T_m, C) of eq. (1) by modulating functions, and the rms misfit.

    Over each window of ``length`` samples inside ``use`` (motion, no stick), eq. (1) times
    the bump φ, integrated by parts, is T_m*∫φ''θ - ∫φ'θ + C*∫φ*sgn(θ') = K*∫φ*θe: linear in
    the unknowns, with no derivative of the noisy samples.
    """
    phi, d_phi, dd_phi = _bump(length, dt)
    rows, rhs = [], []
    hop = max(length // 4, 1)
    ok = np.convolve(use.astype(float), np.ones(length), mode='valid') >= length - 0.5
    for begin in np.flatnonzero(ok)[::hop].tolist():
        part = slice(begin, begin + length)
        rows.append([float(np.dot(phi, error[part])), -float(np.dot(dd_phi, angle[part])),
                     -float(np.dot(phi, np.sign(velocity[part])))])
        rhs.append(-float(np.dot(d_phi, angle[part])))
    if len(rows) < 3:
        return np.full(3, np.nan), math.inf
    matrix, target = np.array(rows), np.array(rhs)
    norm = np.linalg.norm(matrix, axis=0)
    norm[norm == 0.0] = 1.0
    solution, *_ = np.linalg.lstsq(matrix / norm, target, rcond=None)
    solution = solution / norm
    rms = float(np.sqrt(np.mean((matrix @ solution - target) ** 2)))
    return solution, rms


def _stuck(speed: FloatArray, threshold: float, run: int) -> npt.NDArray[np.bool_]:
    """Samples in runs of more than ``run`` samples below ``threshold`` (a stick, not a
    reversal)."""
    low = np.concatenate([[False], speed < threshold, [False]])
    edges = np.flatnonzero(np.diff(low.astype(np.int8)))
    stuck = np.zeros(speed.size, dtype=bool)
    for begin, end in zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True):
        if end - begin > run:
            stuck[begin:end] = True
    return stuck


def _fit_windows(angle: FloatArray, velocity: FloatArray, error: FloatArray,
                 use: npt.NDArray[np.bool_], dt: float) -> FloatArray:
    """The regression over the widest windows that give at least 8 of them and a K and T_m
    > 0 (windows of seconds over a stiff servo's small following error can give K < 0: the
    next, shorter ones are tried)."""
    moving = int(np.count_nonzero(use))
    solution = np.full(3, np.nan)
    first = solution
    for parts in (6, 12, 24, 48, 96):
        length = max(moving // parts, 16)
        solution, rms = _regress(angle, velocity, error, use, length, dt)
        windows = np.count_nonzero(np.convolve(
            use.astype(float), np.ones(length), mode='valid') >= length - 0.5)
        if math.isfinite(rms) and windows >= 8 * max(length // 4, 1):
            if solution[0] > 0.0 and solution[1] > 0.0:
                return solution
            if np.isnan(first[0]):
                first = solution
    return first if not np.isnan(first[0]) else solution


def _tracking(grid: FloatArray, inputs: FloatArray, angle: FloatArray,
              started: npt.NDArray[np.bool_]) -> tuple[float, float, float] | None:
    """(K, T_m, b) of a servo that follows a moving input closely (a stiff servo on a
    trajectory, where the modulating-function regression has too small a following error to
    work with): eq. (1) with the motor's velocity and acceleration taken as the input's,
    θi - θ = (T_m*θi'' + θi')/K + b*sgn(θi') (b = C/K, less α when θ is the motor angle), by
    least squares over the samples where the input moves at a steady or falling speed (there
    the motor keeps pushing on the side it moves to; speeding up after a reversal it first
    crosses the gap). None where it moves so on fewer than a tenth of the samples (steps) or
    K comes out <= 0; T_m = 1/K where the lag shows no T_m > 0 (too small to see)."""
    dt = float(grid[1] - grid[0])
    velocity = np.gradient(inputs, dt)
    acceleration = np.gradient(velocity, dt)
    moving = started & (np.abs(velocity) > 0.05 * float(np.max(np.abs(velocity)))) & (
        velocity * acceleration <= 0.0)
    if np.count_nonzero(moving) < 0.1 * grid.size:
        return None
    matrix = np.column_stack([acceleration[moving], velocity[moving],
                              np.sign(velocity[moving])])
    solution, *_ = np.linalg.lstsq(matrix, (inputs - angle)[moving], rcond=None)
    lag_a, lag_v, offset = (float(value) for value in solution)
    if not lag_v > 0.0:
        return None
    return 1.0 / lag_v, lag_a / lag_v if lag_a > 0.0 else lag_v, offset


def tracking_start(times: FloatArray, motor: FloatArray | None, load: FloatArray | None,
                   input_times: FloatArray, input_values: FloatArray,
                   initial_input: float) -> Start | None:
    """The start of a servo that follows a moving input closely (``_tracking``; None: the
    input does not move on a tenth of the record, or no K > 0 comes out): with the load
    angle, C = K*b; with the motor alone b = C/K - α is taken as C (b > 0) or α (b < 0)."""
    observed = load if load is not None else motor
    assert observed is not None
    grid, angle = _uniform(times, observed)
    started = grid >= (float(input_times[0]) if input_times.size else grid[0])
    tracked = _tracking(grid, input_at(grid, input_times, input_values, initial_input),
                        angle, started)
    if tracked is None:
        return None
    gain, time_constant, offset = tracked
    low, high = LIMITS['velocity_constant']
    gain = min(max(gain, low), high)
    low, high = LIMITS['motor_time_constant']
    time_constant = min(max(time_constant, low), high)
    alpha = None if load is not None else max(-offset, 0.0)
    return Start(gain, time_constant, max(offset, 0.0) * gain, alpha)


def data_start(times: FloatArray, motor: FloatArray | None, load: FloatArray | None,
               input_times: FloatArray, input_values: FloatArray,
               initial_input: float) -> Start:
    """The starting point from the samples (``motor`` / ``load`` None: not observed)."""
    observed = motor if motor is not None else load
    assert observed is not None
    grid, angle = _uniform(times, observed)
    dt = float(grid[1] - grid[0])
    length = _window(grid.size)
    smooth = savgol_filter(angle, length, 3)
    velocity = savgol_filter(angle, length, 3, deriv=1, delta=dt)
    inputs = input_at(grid, input_times, input_values, initial_input)
    speed = np.abs(velocity)
    threshold = 0.02 * float(speed.max())
    started = grid >= (float(input_times[0]) if input_times.size else grid[0])
    use = started & ~_stuck(speed, threshold, 2 * length)
    alpha: float | None = None
    if motor is not None and load is not None:
        load_grid = np.interp(grid, times, load)
        load_speed = np.abs(savgol_filter(load_grid, length, 3, deriv=1, delta=dt))
        moving = load_speed > _FAST * float(load_speed.max())
        offset = np.abs(smooth - savgol_filter(load_grid, length, 3))
        alpha = float(np.median(offset[moving])) if np.any(moving) else 0.0
        solution = _fit_windows(angle, velocity, inputs - load_grid, use, dt)
    elif motor is not None:
        span = float(np.ptp(smooth))
        best: tuple[float, FloatArray, float] | None = None
        for candidate in [0.0] + list(span * np.geomspace(1e-3, 0.5, 16)):
            load_guess = play(smooth, candidate, float(smooth[0]))
            coefficients, rms = _regress(angle, velocity, inputs - load_guess, use,
                                         max(int(np.count_nonzero(use)) // 12, 16), dt)
            if best is None or rms < best[2]:
                best = (candidate, coefficients, rms)
        assert best is not None
        alpha = best[0]
        solution = _fit_windows(angle, velocity, inputs - play(smooth, alpha, float(
            smooth[0])), use, dt)
    else:  # the load alone: while it moves it follows the motor
        solution = _fit_windows(angle, velocity, inputs - angle,
                                started & (speed > _FAST * float(speed.max())), dt)
    gain, time_constant, friction = (float(value) for value in solution)
    if not (gain > 0.0 and time_constant > 0.0):  # (NaN too)
        tracked = _tracking(grid, inputs, angle if load is None else np.interp(
            grid, times, load), started)
        if tracked is not None:
            gain, time_constant, offset = tracked
            friction = max(offset, 0.0) * gain
            if load is None:  # the motor alone: the offset is C/K - α
                alpha = max(-offset, 0.0)
    scale = float(times[-1] - times[0])
    if not (math.isfinite(gain) and gain > 0.0):
        gain = 10.0 / scale
    if not (math.isfinite(time_constant) and time_constant > 0.0):
        time_constant = 0.05 * scale
    low, high = LIMITS['velocity_constant']
    gain = min(max(gain, low), high)
    low, high = LIMITS['motor_time_constant']
    time_constant = min(max(time_constant, low), high)
    friction = max(friction, 0.0) if math.isfinite(friction) else 0.0
    return Start(gain, time_constant, friction, alpha)
