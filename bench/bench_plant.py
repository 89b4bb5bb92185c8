"""Speed and accuracy of the exact plant against scipy's DOP853 on the paper's Fig. 12 runs.

The six step responses of Fig. 12 (K in {4, 2} x C/α in {0, 2.5, 4}, T_m = 1 s, α = 1 rad,
θi stepped by 10 rad at t = 0, 40 s sampled at 1 kHz) are run twice in this process:

* ours: ``servo_backlash.core.model.simulate.step_response`` (closed-form pieces, exact events)
  with engine='compiled' (kernel.py's state machine and run loop compiled by numba; compiled before
  timing) -- and, for information, with the default engine='python' (the same functions run
  as plain Python, each piece sampled by numpy);
* reference: an independent hybrid-mode driver written here on ``scipy.integrate.solve_ivp``
  (DOP853, rtol 1e-12, atol 1e-12). In each mode it integrates that mode's smooth ODE (eq. 1 with
  the load frozen in the gap, or coupled by θo = θm - s*α, eq. 3, and F = s*C, eq. 4) up to a
  located terminal event: the velocity reaching zero (then the motor sticks if |K*θe| <= C, else
  it reverses, eq. 4) or, in the gap, the motor reaching the far side (contact). Integration
  restarts from the event; samples come from t_eval on the same 1 kHz grid.

Each timing is the best of a few repeats. Printed per case and in total: both times, the ratio
scipy/ours, and the largest difference of the extrema (times and motor angles of the velocity
zeros, the final stop included, matched one to one). Targets: ratio >= 50 and extrema equal to
1e-9; the exit status is 1 if either fails.

Run: ``.venv/bin/python bench/bench_plant.py`` (or ``python -m bench.bench_plant``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import math
from pathlib import Path
import sys
import time

import numpy as np
import numpy.typing as npt
from scipy.integrate import solve_ivp

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from servo_backlash.core.model.kernel import compiled_simulation  # noqa: E402
from servo_backlash.core.model.params import PlantParams  # noqa: E402
from servo_backlash.core.model.plant import EventKind  # noqa: E402
from servo_backlash.core.model.simulate import step_response  # noqa: E402

FloatArray = npt.NDArray[np.float64]

VELOCITY_CONSTANTS = (4.0, 2.0)  # K [1/s], Fig. 12
FRICTION_RATIOS = (0.0, 2.5, 4.0)  # C/α [1/s], Fig. 12
MOTOR_TIME_CONSTANT = 1.0  # T_m [s]
BACKLASH_HALF_WIDTH = 1.0  # α [rad]
STEP = 10.0  # θi [rad]
DURATION = 40.0  # [s]
RATE = 1000.0  # [Hz]

RTOL = 1e-12
ATOL = 1e-12
OUR_REPEATS = 10
SCIPY_REPEATS = 5

SPEEDUP_TARGET = 50.0
EXTREMA_TARGET = 1e-9  # [s] and [rad]


@dataclass(frozen=True)
class Extremum:
    """A velocity zero of the motor: time t [s], motor angle θm [rad]; ``stick`` if it stays."""

    time: float
    motor_angle: float
    stick: bool


@dataclass(frozen=True)
class Run:
    """Samples on the 1 kHz grid and the extrema of one step response."""

    t: FloatArray
    motor_angle: FloatArray
    motor_velocity: FloatArray
    load_angle: FloatArray
    extrema: tuple[Extremum, ...]


# --- ours ----------------------------------------------------------------------------------

def ours(params: PlantParams, engine: str = 'compiled') -> Run:
    """The step response by the exact core."""
    result = step_response(params, STEP, DURATION, RATE, engine=engine)
    extrema = tuple(
        Extremum(e.time, e.state.motor_angle, e.kind is EventKind.STICK) for e in result.extrema)
    return Run(result.t, result.motor_angle, result.motor_velocity, result.load_angle, extrema)


def ours_python(params: PlantParams) -> Run:
    """``ours`` by the Python engine."""
    return ours(params, 'python')


# --- scipy reference: a hybrid-mode driver -------------------------------------------------

class _VelocityZero:
    """Terminal event of solve_ivp: s*θm' falls through zero (the motor stops)."""

    terminal = True
    direction = -1.0

    def __init__(self, motion: int) -> None:
        self.motion = motion

    def __call__(self, t: float, y: FloatArray) -> float:
        return self.motion * float(y[1])


class _FarSide:
    """Terminal event of solve_ivp: in the gap, the motor reaches θo + s*α (contact)."""

    terminal = True
    direction = 1.0

    def __init__(self, motion: int, load: float, alpha: float) -> None:
        self.motion, self.load, self.alpha = motion, load, alpha

    def __call__(self, t: float, y: FloatArray) -> float:
        return self.motion * (float(y[0]) - self.load) - self.alpha


def reference(params: PlantParams) -> Run:
    """The step response by solve_ivp, mode by mode, restarting at every located event.

    Every mode's ODE is ``T_m*ω' = a - b*θm - ω`` with constants: in the gap (θo frozen)
    a = K*(θi - θo) - s*C, b = 0; in contact (θo = θm - s*α) a = K*(θi + s*α) - s*C, b = K.
    """
    big_k = params.velocity_constant
    tm = params.motor_time_constant
    friction = params.coulomb_friction
    alpha = params.backlash_half_width
    count = int(round(DURATION * RATE)) + 1
    grid = np.arange(count, dtype=float) / RATE
    motor, velocity, load_samples = np.empty(count), np.empty(count), np.empty(count)
    extrema: list[Extremum] = []

    t, theta, omega, load = 0.0, 0.0, 0.0, 0.0  # at rest, load in the middle of the gap
    contact = False
    drive = big_k * (STEP - load)
    direction = 0 if abs(drive) <= friction else (1 if drive > 0.0 else -1)
    done = 0
    while direction != 0 and t < DURATION:
        s = direction
        if contact:
            a, b = big_k * (STEP + s * alpha) - s * friction, big_k
            events: list[_VelocityZero | _FarSide] = [_VelocityZero(s)]
        else:
            a, b = big_k * (STEP - load) - s * friction, 0.0
            events = [_VelocityZero(s), _FarSide(s, load, alpha)]

        def rhs(_t: float, y: FloatArray, a: float = a, b: float = b) -> list[float]:
            return [float(y[1]), (a - b * float(y[0]) - float(y[1])) / tm]

        sol = solve_ivp(
            rhs, (t, DURATION), [theta, omega], method='DOP853', rtol=RTOL, atol=ATOL,
            events=events, t_eval=grid[done:])
        if not sol.success:
            raise RuntimeError(f'solve_ivp failed at t = {t!r}: {sol.message}')
        n = sol.t.size
        motor[done:done + n] = sol.y[0]
        velocity[done:done + n] = sol.y[1]
        load_samples[done:done + n] = sol.y[0] - s * alpha if contact else load
        done += n
        if sol.status == 0:  # reached the end of the run
            break
        fired = [k for k, times in enumerate(sol.t_events) if times.size]
        k = fired[0]
        t = float(sol.t_events[k][0])
        theta, omega = (float(v) for v in sol.y_events[k][0])
        if k == 1:  # contact: the motor is exactly at the far side, still moving
            theta, contact = load + s * alpha, True
            continue
        # A velocity zero: stick or reverse by eq. (4).
        omega = 0.0
        if contact:
            load = theta - s * alpha
        drive = big_k * (STEP - load)
        direction = 0 if abs(drive) <= friction else (1 if drive > 0.0 else -1)
        extrema.append(Extremum(t, theta, direction == 0))
        if contact and direction != s:
            contact = False  # separation: the load stays where it is
    # Stuck (or never started): nothing moves any more.
    motor[done:] = theta
    velocity[done:] = 0.0
    load_samples[done:] = load
    return Run(grid, motor, velocity, load_samples, tuple(extrema))


# --- comparison and timing -----------------------------------------------------------------

def extrema_difference(a: Run, b: Run) -> tuple[float, float]:
    """Largest |Δt| [s] and |Δθm| [rad] over the extrema matched one to one."""
    if len(a.extrema) != len(b.extrema):
        raise AssertionError(
            f'extrema counts differ: ours {len(a.extrema)}, scipy {len(b.extrema)}\n'
            f'ours  {[(e.time, e.motor_angle) for e in a.extrema]}\n'
            f'scipy {[(e.time, e.motor_angle) for e in b.extrema]}')
    if [e.stick for e in a.extrema] != [e.stick for e in b.extrema]:
        raise AssertionError('the extrema disagree on which one is the final stop')
    dt = max((abs(x.time - y.time) for x, y in zip(a.extrema, b.extrema, strict=True)),
             default=0.0)
    dtheta = max(
        (abs(x.motor_angle - y.motor_angle) for x, y in zip(a.extrema, b.extrema, strict=True)),
        default=0.0)
    return dt, dtheta


def sample_difference(a: Run, b: Run) -> float:
    """Largest difference of θm, θm' and θo on the grid (for information)."""
    if a.t.shape != b.t.shape or not np.array_equal(a.t, b.t):
        raise AssertionError('the two runs are not sampled on the same grid')
    return max(float(np.max(np.abs(x - y))) for x, y in (
        (a.motor_angle, b.motor_angle), (a.motor_velocity, b.motor_velocity),
        (a.load_angle, b.load_angle)))


def best_time(function: Callable[[PlantParams], Run], params: PlantParams,
              repeats: int) -> tuple[float, Run]:
    """Shortest wall time of ``repeats`` calls [s], and the last result."""
    best = math.inf
    run = function(params)  # warm-up (imports, caches), not timed
    for _ in range(repeats):
        start = time.perf_counter()
        run = function(params)
        best = min(best, time.perf_counter() - start)
    return best, run


def main() -> int:
    start = time.perf_counter()
    compiled_simulation()
    print(f"engine='compiled': kernel ready in {time.perf_counter() - start:.1f} s (compiled, "
          'or loaded from the disk cache; once per process, not timed below)')
    print(f'Fig. 12 step responses: T_m = {MOTOR_TIME_CONSTANT:g} s, alpha = '
          f'{BACKLASH_HALF_WIDTH:g} rad, step {STEP:g} rad, {DURATION:g} s at {RATE:g} Hz; '
          f'scipy DOP853 rtol {RTOL:g} atol {ATOL:g}; best of {OUR_REPEATS} (ours), '
          f'{SCIPY_REPEATS} (scipy)')
    print(f"{'K':>4} {'C/alpha':>7} {'extrema':>7} {'ours [ms]':>10} {'scipy [ms]':>11} "
          f"{'ratio':>7} {'max dt [s]':>11} {'max dth [rad]':>13} {'max dsample':>11} "
          f"{'python [ms]':>11}")
    total_ours = total_scipy = total_python = 0.0
    worst_ratio = math.inf
    worst_dt = worst_dtheta = 0.0
    for big_k in VELOCITY_CONSTANTS:
        for ratio in FRICTION_RATIOS:
            params = PlantParams(
                velocity_constant=big_k, motor_time_constant=MOTOR_TIME_CONSTANT,
                coulomb_friction=ratio * BACKLASH_HALF_WIDTH,
                backlash_half_width=BACKLASH_HALF_WIDTH)
            our_time, our_run = best_time(ours, params, OUR_REPEATS)
            python_time, python_run = best_time(ours_python, params, OUR_REPEATS)
            if extrema_difference(our_run, python_run) != (0.0, 0.0):
                raise AssertionError('the two engines found different extrema')
            total_python += python_time
            scipy_time, scipy_run = best_time(reference, params, SCIPY_REPEATS)
            dt, dtheta = extrema_difference(our_run, scipy_run)
            dsample = sample_difference(our_run, scipy_run)
            total_ours += our_time
            total_scipy += scipy_time
            worst_dt, worst_dtheta = max(worst_dt, dt), max(worst_dtheta, dtheta)
            worst_ratio = min(worst_ratio, scipy_time / our_time)
            print(f'{big_k:4g} {ratio:7g} {len(our_run.extrema):7d} {our_time * 1e3:10.3f} '
                  f'{scipy_time * 1e3:11.3f} {scipy_time / our_time:7.1f} {dt:11.3e} '
                  f'{dtheta:13.3e} {dsample:11.3e} {python_time * 1e3:11.3f}')
    total_ratio = total_scipy / total_ours
    print(f"{'total':>12} {'':>7} {total_ours * 1e3:10.3f} {total_scipy * 1e3:11.3f} "
          f'{total_ratio:7.1f} {worst_dt:11.3e} {worst_dtheta:13.3e} {"":>11} '
          f'{total_python * 1e3:11.3f}')
    print(f"engine='python' for comparison: scipy/python {total_scipy / total_python:.1f}, "
          f'compiled/python speed-up {total_python / total_ours:.1f}')
    speed_ok = total_ratio >= SPEEDUP_TARGET
    accuracy_ok = max(worst_dt, worst_dtheta) <= EXTREMA_TARGET
    print(f"speed: {'PASS' if speed_ok else 'FAIL'} (total ratio {total_ratio:.1f}, "
          f'smallest per case {worst_ratio:.1f}; target >= {SPEEDUP_TARGET:g} in total)')
    print(f"extrema: {'PASS' if accuracy_ok else 'FAIL'} (max |dt| {worst_dt:.3e} s, "
          f'max |dtheta_m| {worst_dtheta:.3e} rad, target <= {EXTREMA_TARGET:g})')
    return 0 if speed_ok and accuracy_ok else 1


if __name__ == '__main__':
    sys.exit(main())
