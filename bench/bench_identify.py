"""``identify`` against the targets of issue 15, beside the fit a user would otherwise write.

Records: ``simulate_at`` over 15 s of 1 kHz stamps jittered by ±0.2 ms, read through the
project's encoder (12 bit, σ = 0.3 mrad, the seed of the case); T_m = 1 s; K ∈ {2, 4, 10},
C/α ∈ {0, 1, 2.5}, α ∈ {1, 0.05}; a step of max(1, 4α) rad at 0.5 s (odd seeds: and a step
back to -half of it at 7.5 s); both encoders and the load encoder alone; with
``--random-zero`` each record starts at a random place on the count grid (the spread is a
spread over encoder zeros: with the grid held, the quantisation error of one trajectory
repeats across noise seeds); ``--motor-bits``/``--load-bits`` give each angle an encoder of
its own resolution (2π/2^bits per count, one encoder of the project's model each; the same
σ). Targets: K, T_m, α
within 0.1 % relative, C within 0.2 % of max(C, α); the spread covering the actual error in
>= 90 % of cases; < 2 s and < 500 evaluations per record.

Baseline (both encoders, the cases of seed 0 with C/α = 1): ``solve_ivp`` (RK45, rtol 1e-8)
of eq. (1) with the friction smoothed, C*tanh(θm'/0.01), and the backlash smoothed, θo' =
θm' * logistic((s*(θm - θo) - α)/1e-3) with s = tanh(θm'/0.01), fitted by ``least_squares``
(at most 20 iterations) from the same data-derived start (``identify.start.data_start``).

``--mismatch``: records of a servo that is not the model (``test/core/identify_mismatch.py``:
the load through a spring, λ ∈ {50, 300, 1000} 1/s; breakaway B ∈ {C, 1.2 C}; a loop delay d ∈
{0, 1 ms}), K ∈ {2, 4, 10}, α ∈ {1, 0.05}, C ∈ {α, 1 rad/s}, T_m = 1 s, 8 s (odd seeds: a step
back at 4.5 s), both encoders, 12 bit, σ = 0.3 mrad; reported: how
often identify's residual rms (both angles) is at most that of the true parameters (the exact
model with them, from the same rest), and whether it warned of the misfit.

``--trajectory``: trajectory-commanded records (``trajectory_record``): 25 s at 1 kHz stamps
jittered by ±0.2 ms, the input a trapezoidal-velocity trajectory held for each 1 ms sample
(ramps and holds in both directions: a new input value at every tick it moves), K ∈ {2, 10,
150}, K·T_m ∈ {0.5, 1.5, 4}, (α, C) ∈ {(0.05, 0), (0.05, 0.05), (0.05, 0.125), (0, 0.05)},
both encoders and the motor encoder alone (12 bit, σ = 0.3 mrad); ``--quick``: 6 of them (one
(α, C) and one observation per (K, K·T_m) of K·T_m ∈ {0.5, 4}). Targets: those of the step
records (α with α = 0: within 0.1 % of C), < 3 s CPU (median < 1.5 s), < 300 evaluations.
The input (``test/core/trapezoid.py``): moves of +1, -2, +1.5, -0.5 rad at 1 rad/s and 4
rad/s², each followed by a hold of 1.5 s; ``--speeds``: the same moves at 1, 2, 0.5 and 0.25
rad/s and 4, 20, 4, 20 rad/s². Each row gives in parentheses the record's Cramér–Rao σ of each
parameter over its target (``information_bound.py``: the least σ any unbiased estimator
reaches on that record; above 1, no estimator meets the target reliably), with C = 0 or α = 0
held at 0, and on such records also with them free ("zeros free"); the summary says how many of
the records off target have a bound above it.
The baseline runs ``solve_ivp`` once over the record with the held input as a function of time
(``max_step`` 1 ms: it steps onto each hold) on the first ``--baseline-cases`` records.

Run: ``.venv/bin/python bench/bench_identify.py [--seeds 3] [--baseline-cases 6]
[--random-zero] [--motor-bits 12] [--load-bits 12] [--mismatch] [--trajectory [--quick]
[--speeds]]``.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import itertools
import math
from pathlib import Path
import sys
import time
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test' / 'core'))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from information_bound import information_bound  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402
from scipy.optimize import least_squares  # noqa: E402
from stamp_jitter import jittered  # noqa: E402
from trapezoid import trapezoid_record  # noqa: E402

from servo_backlash.core.identify.identification import identify, IdentifyOptions  # noqa: E402
from servo_backlash.core.identify.start import data_start  # noqa: E402
from servo_backlash.core.model.params import PlantParams  # noqa: E402
from servo_backlash.core.model.plant import PlantState  # noqa: E402
from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT  # noqa: E402
from servo_backlash.core.model.simulate import simulate_at  # noqa: E402

NAMES = ('velocity_constant', 'motor_time_constant', 'coulomb_friction',
         'backlash_half_width')
SHORT = {'velocity_constant': 'K', 'motor_time_constant': 'T_m', 'coulomb_friction': 'C',
         'backlash_half_width': 'alpha'}
TARGET = {'velocity_constant': 1e-3, 'motor_time_constant': 1e-3, 'coulomb_friction': 2e-3,
          'backlash_half_width': 1e-3}
DURATION = 15.0


@dataclass(frozen=True)
class Case:
    gain: float
    ratio: float
    alpha: float
    seed: int
    observe: str
    zero: float = 0.0  # [rad] where the motion starts on the encoder's count grid
    motor_count: float = TWELVE_BIT  # q [rad] of each angle's encoder
    load_count: float = TWELVE_BIT

    @property
    def params(self) -> PlantParams:
        return PlantParams(self.gain, 1.0, self.ratio * self.alpha, self.alpha)

    @property
    def steps(self) -> tuple[tuple[float, float], ...]:
        size = max(1.0, 4.0 * self.alpha)
        return ((0.5, size),) if self.seed % 2 == 0 else ((0.5, size), (7.5, -0.5 * size))


def make_record(case: Case) -> tuple[Any, Any, Any]:
    rng = np.random.default_rng(1000 + case.seed)
    count = int(DURATION * 1000.0)
    times = np.sort(np.clip(jittered(rng, count), 0.0, None))
    one = case.motor_count == case.load_count
    run = simulate_at(case.params, [t for t, _ in case.steps],
                      [case.zero + v for _, v in case.steps], times,
                      initial=PlantState(0.0, case.zero, 0.0, case.zero, case.zero),
                      encoder=Encoder(case.motor_count, 3e-4, case.seed) if one else None)
    if one:
        return times, run.motor_angle, run.load_angle
    motor, _ = Encoder(case.motor_count, 3e-4, case.seed).reader().read(
        run.motor_angle, run.load_angle)
    _, load = Encoder(case.load_count, 3e-4, 10_000 + case.seed).reader().read(
        run.motor_angle, run.load_angle)
    return times, motor, load


def _scale(name: str, truth: PlantParams) -> float:
    """What ``relative_errors`` divides the error of ``name`` by [its unit]."""
    true = getattr(truth, name)
    if name == 'coulomb_friction' or true == 0.0:
        return max(truth.coulomb_friction, truth.backlash_half_width)
    return float(true)


def relative_errors(values: dict[str, float], truth: PlantParams) -> dict[str, float]:
    return {name: abs(values[name] - getattr(truth, name)) / _scale(name, truth)
            for name in NAMES}


def run_identify(case: Case) -> dict[str, Any]:
    times, motor, load = make_record(case)
    cpu = time.process_time()
    result = identify(times, motor if case.observe == 'both' else None, load,
                      [t for t, _ in case.steps], [case.zero + v for _, v in case.steps],
                      case.zero, options=IdentifyOptions(
                          fit_time_shift=False, fixed={'input_offset': 0.0}))
    values = {item.name: item.value for item in result.estimates}
    errors = relative_errors(values, case.params)
    covered = {}
    for item in result.estimates:
        if item.name not in NAMES:
            continue  # θ_d: held at 0, the records' own (the paper's model, as δ)
        true = getattr(case.params, item.name)
        covered[item.name] = item.spread is not None and abs(item.value - true) <= item.spread
    return {'errors': errors, 'covered': covered, 'seconds': result.seconds,
            'cpu': time.process_time() - cpu, 'evaluations': result.evaluations,
            'warnings': len(result.warnings)}


def _smooth_model(params: np.ndarray, times: Any, steps: tuple[tuple[float, float], ...],
                  initial: tuple[float, float], initial_input: float) -> tuple[Any, Any]:
    gain, time_constant, friction, alpha = (float(v) for v in params)
    velocity_scale, gap_scale = 0.01, 1e-3

    def rhs(_t: float, y: Any, value: float) -> list[float]:
        theta, omega, load = y
        sign = math.tanh(omega / velocity_scale)
        accel = (gain * (value - load) - omega - friction * sign) / time_constant
        push = 0.5 * (1.0 + math.tanh(0.5 * (sign * (theta - load) - alpha) / gap_scale))
        return [omega, accel, omega * push]

    edges = [float(times[0])] + [t for t, _ in steps] + [float(times[-1]) + 1e-9]
    values = [initial_input] + [v for _, v in steps]
    state = [initial[0], 0.0, initial[1]]
    motor, load = np.empty(len(times)), np.empty(len(times))
    for (begin, end), value in zip(itertools.pairwise(edges), values, strict=False):
        inside = (times >= begin) & (times < end)
        if end <= begin:
            continue
        wanted = np.append(times[inside], end)
        solution = solve_ivp(rhs, (begin, end), state, args=(value,), method='RK45',
                             rtol=1e-8, atol=1e-10, t_eval=wanted)
        if solution.y.shape[1] != wanted.size:  # the integrator gave up: a large misfit
            motor[inside], load[inside] = 1e3, 1e3
            return motor, load
        motor[inside], load[inside] = solution.y[0, :-1], solution.y[2, :-1]
        state = list(solution.y[:, -1])
    return motor, load


def run_baseline(case: Case) -> dict[str, Any]:
    times, motor, load = make_record(case)
    steps = case.steps
    start = data_start(times, motor, load, np.array([t for t, _ in steps]),
                       np.array([case.zero + v for _, v in steps]), case.zero)
    x0 = np.array([start.velocity_constant, start.motor_time_constant,
                   max(start.coulomb_friction, 1e-6), max(start.backlash_half_width or 0.0,
                                                         1e-6)])
    before = times < steps[0][0]
    initial = (float(np.median(motor[before])), float(np.median(load[before])))
    steps = tuple((t, case.zero + v) for t, v in steps)
    evaluations = [0]

    def residuals(x: Any) -> Any:
        evaluations[0] += 1
        fitted_motor, fitted_load = _smooth_model(x, times, steps, initial, case.zero)
        return np.concatenate([fitted_motor - motor, fitted_load - load])

    began = time.perf_counter()
    fit = least_squares(residuals, x0, bounds=([1e-6, 1e-6, 0.0, 0.0], np.inf), max_nfev=20,
                        x_scale=np.maximum(x0, 1e-3))
    seconds = time.perf_counter() - began
    values = dict(zip(NAMES, fit.x.tolist(), strict=True))
    return {'errors': relative_errors(values, case.params), 'seconds': seconds,
            'evaluations': evaluations[0]}


TRAJECTORY_DURATION = 25.0


@dataclass(frozen=True)
class TrajectoryCase:
    gain: float
    product: float  # K·T_m
    alpha: float
    friction: float
    observe: str  # 'both' or 'motor'
    seed: int = 0

    @property
    def params(self) -> PlantParams:
        return PlantParams(self.gain, self.product / self.gain, self.friction, self.alpha)

    @property
    def ratio(self) -> float:
        return self.friction / self.alpha if self.alpha > 0.0 else math.inf


def trajectory_record(case: TrajectoryCase, speeds: bool = False) -> tuple[
        Any, Any, Any, Any, Any]:
    """(stamps, θm, θo readings, input times, input values) of a trajectory record."""
    return trapezoid_record(case.params, TRAJECTORY_DURATION, speeds, case.seed)


def trajectory_cases(quick: bool) -> list[TrajectoryCase]:
    pairs = ((0.05, 0.0), (0.05, 0.05), (0.05, 0.125), (0.0, 0.05))
    if quick:
        grid = [(k, kt) for k in (2.0, 10.0, 150.0) for kt in (0.5, 4.0)]
        return [TrajectoryCase(k, kt, *pairs[i % len(pairs)], ('both', 'motor')[i % 2])
                for i, (k, kt) in enumerate(grid)]
    return [TrajectoryCase(k, kt, a, c, observe) for observe in ('both', 'motor')
            for k in (2.0, 10.0, 150.0) for kt in (0.5, 1.5, 4.0) for a, c in pairs]


def run_trajectory(case: TrajectoryCase, speeds: bool = False) -> dict[str, Any]:
    """identify on one trajectory record; its errors, whether the spread covers them, and the
    record's Cramér–Rao σ (``information_bound``) of each parameter over its target."""
    times, motor, load, input_times, input_values = trajectory_record(case, speeds)
    cpu = time.process_time()
    result = identify(times, motor, load if case.observe == 'both' else None, input_times,
                      input_values, options=IdentifyOptions(
                          fit_time_shift=False, fixed={'input_offset': 0.0}))
    cpu = time.process_time() - cpu
    values = {item.name: item.value for item in result.estimates}
    covered = {item.name: item.spread is not None and abs(
        item.value - getattr(case.params, item.name)) <= item.spread
        for item in result.estimates if item.name in NAMES}
    bounds = []
    for free in (False, True) if 0.0 in (case.alpha, case.friction) else (False,):
        sigmas = information_bound(case.params, times, input_times, input_values,
                                   case.observe, TWELVE_BIT, 3e-4, bound_free=free)
        bounds.append({n: sigmas[n] / _scale(n, case.params) / TARGET[n] for n in NAMES})
    bounds.append(bounds[-1])  # no zero truth: the same bound either way
    return {'errors': relative_errors(values, case.params), 'covered': covered,
            'bound': bounds[0], 'bound_free': bounds[1], 'seconds': result.seconds, 'cpu': cpu,
            'evaluations': result.evaluations, 'warnings': len(result.warnings)}


def _held_model(params: Any, times: Any, input_times: Any, input_values: Any,
                initial: tuple[float, float]) -> tuple[Any, Any]:
    """The smoothed model of ``_smooth_model`` in one ``solve_ivp`` run, the input held."""
    gain, time_constant, friction, alpha = (float(v) for v in params)
    velocity_scale, gap_scale = 0.01, 1e-3

    def rhs(t: float, y: Any) -> list[float]:
        theta, omega, load = y
        index = int(np.searchsorted(input_times, t, side='right')) - 1
        value = float(input_values[index]) if index >= 0 else 0.0
        sign = math.tanh(omega / velocity_scale)
        accel = (gain * (value - load) - omega - friction * sign) / time_constant
        push = 0.5 * (1.0 + math.tanh(0.5 * (sign * (theta - load) - alpha) / gap_scale))
        return [omega, accel, omega * push]

    solution = solve_ivp(rhs, (float(times[0]), float(times[-1])),
                         [initial[0], 0.0, initial[1]], method='RK45', rtol=1e-8,
                         atol=1e-10, t_eval=times, max_step=1e-3)
    if solution.y.shape[1] != len(times):
        return np.full(len(times), 1e3), np.full(len(times), 1e3)
    return solution.y[0], solution.y[2]


def run_trajectory_baseline(case: TrajectoryCase, speeds: bool = False) -> dict[str, Any]:
    times, motor, load, input_times, input_values = trajectory_record(case, speeds)
    start = data_start(times, motor, load if case.observe == 'both' else None, input_times,
                       input_values, 0.0)
    x0 = np.array([start.velocity_constant, start.motor_time_constant,
                   max(start.coulomb_friction, 1e-6), max(start.backlash_half_width or 0.0,
                                                         1e-6)])
    before = times < input_times[0]
    initial = (float(np.median(motor[before])), float(np.median(load[before])))
    evaluations = [0]

    def residuals(x: Any) -> Any:
        evaluations[0] += 1
        fitted_motor, fitted_load = _held_model(x, times, input_times, input_values, initial)
        if case.observe == 'both':
            return np.concatenate([fitted_motor - motor, fitted_load - load])
        return fitted_motor - motor

    began, cpu = time.perf_counter(), time.process_time()
    fit = least_squares(residuals, x0, bounds=([1e-6, 1e-6, 0.0, 0.0], np.inf), max_nfev=20,
                        x_scale=np.maximum(x0, 1e-3))
    values = dict(zip(NAMES, fit.x.tolist(), strict=True))
    return {'errors': relative_errors(values, case.params),
            'seconds': time.perf_counter() - began, 'cpu': time.process_time() - cpu,
            'evaluations': evaluations[0]}


def _trajectory_row(case: TrajectoryCase, outcome: dict[str, Any]) -> str:
    covered = outcome.get('covered')
    bound = outcome.get('bound')
    errors = ' '.join(f'{SHORT[n]} {outcome["errors"][n]:8.1e}'
                      + ('' if covered is None else ' +' if covered[n] else ' -')
                      + ('' if bound is None else f' ({bound[n]:5.2g})')
                      for n in NAMES)
    free = ''
    if bound is not None and 0.0 in (case.alpha, case.friction):
        free = '  zeros free: ' + ' '.join(f'{SHORT[n]} {outcome["bound_free"][n]:.2g}'
                                            for n in NAMES)
    return (f'K={case.gain:<4g} KT={case.product:<4g} a={case.alpha:<5g} C={case.friction:<6g}'
            f'{case.observe:<6} {errors}  {outcome["seconds"]:6.2f} s '
            f'{outcome["cpu"]:6.2f} s cpu {outcome["evaluations"]:5d} ev{free}')


def _accuracy_line(observe: str, outcomes: list[dict[str, Any]]) -> str:
    """Per parameter: the records within its target, the worst error and the records whose
    spread covers the error, of ``outcomes`` (one observation's); with the Cramér–Rao bound,
    of the records off target, those whose bound σ is above the target (no unbiased estimator
    meets it there): with a parameter whose truth is 0 held at 0 (what ``--fix`` of it
    reaches), and with it free as well (what a fit that does not know it is 0 faces)."""
    parts = []
    for n in NAMES:
        within = sum(o['errors'][n] <= TARGET[n] for o in outcomes)
        worst = max(o['errors'][n] for o in outcomes)
        cover = sum(o['covered'][n] for o in outcomes)
        part = (f'{SHORT[n]} {within}/{len(outcomes)} (worst {worst:.1e}, covered '
                f'{cover}/{len(outcomes)}')
        if all('bound' in o for o in outcomes) and within < len(outcomes):
            off = [o for o in outcomes if o['errors'][n] > TARGET[n]]
            held = sum(o['bound'][n] > 1.0 for o in off)
            free = sum(max(o['bound'][n], o['bound_free'][n]) > 1.0 for o in off)
            part += (f'; of the {len(off)} off, bound above target on {held} (zeros held), '
                     f'{free} (zeros free)')
        parts.append(part + ')')
    return f'  {observe}: ' + ', '.join(parts)


def trajectory_main(quick: bool, baseline_cases: int, speeds: bool = False) -> int:
    cases = trajectory_cases(quick)
    outcomes = []
    for case in cases:
        outcome = run_trajectory(case, speeds)
        outcomes.append((case, outcome))
        print(_trajectory_row(case, outcome), flush=True)
    print()
    print('identify on trajectory records, per observation: cases within the target / cases')
    for observe in ('both', 'motor'):
        mine = [o for c, o in outcomes if c.observe == observe]
        if not mine:
            continue
        cpu = sorted(o['cpu'] for o in mine)
        print(_accuracy_line(observe, mine))
        print(f'  {observe}: cpu seconds median {cpu[len(cpu) // 2]:.2f}, max {cpu[-1]:.2f}, '
              f'< 3 s: {sum(s < 3.0 for s in cpu)}/{len(cpu)}; evaluations max '
              f'{max(o["evaluations"] for o in mine)}, < 300: '
              f'{sum(o["evaluations"] < 300 for o in mine)}/{len(mine)}')
    if baseline_cases <= 0:
        return 0
    print()
    print('baseline: one solve_ivp run a simulation (tanh friction, smoothed backlash, the '
          'input held), least_squares')
    mine_total, theirs_total = 0.0, 0.0
    for case, ours in outcomes[:baseline_cases]:
        theirs = run_trajectory_baseline(case, speeds)
        mine_total += ours['cpu']
        theirs_total += theirs['cpu']
        print('  ours     ' + _trajectory_row(case, ours))
        print('  baseline ' + _trajectory_row(case, theirs))
    print(f'  cpu: ours {mine_total:.2f} s, baseline {theirs_total:.2f} s, ratio '
          f'{theirs_total / mine_total:.1f}x')
    return 0


def _row(case: Case, outcome: dict[str, Any]) -> str:
    covered = outcome.get('covered')
    errors = ' '.join(f'{SHORT[n]} {outcome["errors"][n]:8.1e}'
                      + ('' if covered is None else ' +' if covered[n] else ' -')
                      for n in NAMES)
    return (f'K={case.gain:<4g} C/a={case.ratio:<4g} a={case.alpha:<5g} seed={case.seed} '
            f'{case.observe:<5} {errors}  {outcome["seconds"]:6.2f} s '
            f'{outcome.get("cpu", math.nan):6.2f} s cpu {outcome["evaluations"]:5d} ev')


def run_mismatch(gain: float, alpha: float, friction: float, stiffness: float,
                 breakaway: float, delay: float, seed: int) -> dict[str, Any]:
    """identify on one record of ``identify_mismatch``; the residual rms of its fit and of the
    true parameters [rad]."""
    from identify_mismatch import Mismatch, mismatch_run

    truth = PlantParams(gain, 1.0, friction, alpha)
    size = max(1.0, 4.0 * alpha)
    steps = [(0.5, size)] if seed % 2 == 0 else [(0.5, size), (4.5, -0.5 * size)]
    rng = np.random.default_rng(2000 + seed)
    count = 8000
    times = np.sort(np.clip(jittered(rng, count), 0.0, None))
    motor, load = mismatch_run(truth, Mismatch(stiffness, breakaway, delay), steps, times,
                               encoder=Encoder(TWELVE_BIT, 3e-4, seed))
    cpu = time.process_time()
    result = identify(times, motor, load, [t for t, _ in steps], [v for _, v in steps],
                      options=IdentifyOptions(fit_time_shift=False))
    cpu = time.process_time() - cpu
    exact = simulate_at(truth, [t for t, _ in steps], [v for _, v in steps], times)

    def rms(model_motor: Any, model_load: Any) -> float:
        return float(np.sqrt(np.mean(np.concatenate([model_motor - motor,
                                                     model_load - load]) ** 2)))

    return {'fit': rms(*result.simulate(times)), 'truth': rms(exact.motor_angle,
                                                               exact.load_angle),
            'warned': any('does not explain' in line for line in result.warnings),
            'cpu': cpu, 'evaluations': result.evaluations,
            'errors': relative_errors({i.name: i.value for i in result.estimates}, truth)}


def mismatch_main(seeds: int) -> int:
    rows = []
    for stiffness in (50.0, 300.0, 1000.0):
        for delay in (0.0, 1e-3):
            for breakaway in (1.0, 1.2):
                for gain in (2.0, 4.0, 10.0):
                    for alpha, friction in ((1.0, 1.0), (0.05, 0.05), (0.05, 1.0)):
                        for seed in range(seeds):
                            out = run_mismatch(gain, alpha, friction, stiffness, breakaway,
                                               delay, seed)
                            rows.append(((stiffness, delay, breakaway, gain, alpha, seed), out))
                            print(f'lambda={stiffness:<5g} d={delay:<6g} B/C={breakaway:<4g} '
                                  f'K={gain:<3g} a={alpha:<5g} C={friction:<4g} seed={seed} '
                                  'rms fit '
                                  f'{out["fit"]:.3e} truth {out["truth"]:.3e} ratio '
                                  f'{out["fit"] / out["truth"]:6.3f} warned {out["warned"]} '
                                  f'{out["cpu"]:6.2f} s cpu {out["evaluations"]:4d} ev',
                                  flush=True)
    print()
    print('mismatch: records where identify\'s rms <= the true parameters\' rms')
    for label, index, values in (('lambda', 0, (50.0, 300.0, 1000.0)), ('delay', 1, (0.0, 1e-3)),
                                 ('B/C', 2, (1.0, 1.2)), ('K', 3, (2.0, 4.0, 10.0)),
                                 ('alpha', 4, (1.0, 0.05))):
        parts = []
        for value in values:
            mine = [o for key, o in rows if key[index] == value]
            parts.append(f'{value:g}: {sum(o["fit"] <= o["truth"] for o in mine)}/{len(mine)}')
        print(f'  {label}: ' + ', '.join(parts))
    ratios = sorted(o['fit'] / o['truth'] for _, o in rows)
    cpu = sorted(o['cpu'] for _, o in rows)
    print(f'  all: {sum(r <= 1.0 for r in ratios)}/{len(ratios)} (within 1 %: '
          f'{sum(r <= 1.01 for r in ratios)}); ratio median {ratios[len(ratios) // 2]:.3f}, '
          f'worst {ratios[-1]:.3f}; misfit warned on {sum(o["warned"] for _, o in rows)}; cpu '
          f'median {cpu[len(cpu) // 2]:.2f} s, max {cpu[-1]:.2f} s')
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, default=3)
    parser.add_argument('--baseline-cases', type=int, default=6)
    parser.add_argument('--random-zero', action='store_true',
                        help='start each record at a random place on the count grid')
    parser.add_argument('--motor-bits', type=int, default=12,
                        help='counts per turn of the motor encoder, 2^bits (default 12)')
    parser.add_argument('--load-bits', type=int, default=12,
                        help='counts per turn of the load encoder, 2^bits (default 12)')
    parser.add_argument('--mismatch', action='store_true',
                        help='records of a servo that is not the model (compliance, '
                        'breakaway, delay): identify\'s residual against the truth\'s')
    parser.add_argument('--trajectory', action='store_true',
                        help='trajectory-commanded records (25 s, the input held per 1 ms '
                        'sample)')
    parser.add_argument('--quick', action='store_true',
                        help='with --trajectory: 6 of its records')
    parser.add_argument('--speeds', action='store_true',
                        help='with --trajectory: each move at a speed and acceleration of its '
                        'own (1, 2, 0.5, 0.25 rad/s; 4, 20, 4, 20 rad/s²)')
    args = parser.parse_args()
    if args.trajectory:
        return trajectory_main(args.quick, args.baseline_cases, args.speeds)
    if args.mismatch:
        return mismatch_main(args.seeds)
    rng = np.random.default_rng(77)
    counts = [2.0 * math.pi / 2.0 ** bits for bits in (args.motor_bits, args.load_bits)]
    cases = [Case(k, r, a, seed, observe,
                  float(rng.uniform(0.0, max(counts))) if args.random_zero else 0.0,
                  *counts)
             for observe in ('both', 'load') for k in (2.0, 4.0, 10.0)
             for r in (0.0, 1.0, 2.5) for a in (1.0, 0.05) for seed in range(args.seeds)]
    outcomes = []
    for case in cases:
        outcome = run_identify(case)
        outcomes.append((case, outcome))
        print(_row(case, outcome), flush=True)
    print()
    print('identify, per observation: cases within the target / cases, spread coverage')
    for observe in ('both', 'load'):
        mine = [o for c, o in outcomes if c.observe == observe]
        seconds = sorted(o['seconds'] for o in mine)
        cpu = sorted(o['cpu'] for o in mine)
        evaluations = max(o['evaluations'] for o in mine)
        print(_accuracy_line(observe, mine))
        print(f'  {observe}: seconds median {seconds[len(seconds) // 2]:.2f}, max '
              f'{seconds[-1]:.2f}; evaluations max {evaluations}; cases < 2 s: '
              f'{sum(s < 2.0 for s in seconds)}/{len(seconds)}; cpu seconds median '
              f'{cpu[len(cpu) // 2]:.2f}, max {cpu[-1]:.2f}, < 2 s: '
              f'{sum(s < 2.0 for s in cpu)}/{len(cpu)}')
    total = sum(sum(o['covered'].values()) for _, o in outcomes)
    print(f'  spread covers the error in {total}/{4 * len(outcomes)} '
          f'({100.0 * total / (4 * len(outcomes)):.1f} %) parameter estimates')
    baseline_cases = [c for c in cases if c.observe == 'both' and c.seed == 0
                      and c.ratio == 1.0][:args.baseline_cases]
    if not baseline_cases:
        return 0
    print()
    print('baseline: solve_ivp with tanh friction and smoothed backlash, least_squares')
    mine_total, theirs_total = 0.0, 0.0
    for case in baseline_cases:
        theirs = run_baseline(case)
        ours = dict(outcomes)[case]
        mine_total += ours['seconds']
        theirs_total += theirs['seconds']
        print('  ours     ' + _row(case, ours))
        print('  baseline ' + _row(case, theirs))
    print(f'  time: ours {mine_total:.2f} s, baseline {theirs_total:.2f} s, ratio '
          f'{theirs_total / mine_total:.1f}x')
    return 0


if __name__ == '__main__':
    sys.exit(main())
