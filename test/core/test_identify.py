"""identify(): K, T_m, C, α from sampled angles, judged against the parameters that made them.

The records are ``simulate_at`` runs at 1 kHz stamps jittered by ±0.2 ms, read through the
project's encoder model (12 bit, σ = 0.3 mrad) unless exact data is the point.
"""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np
import pytest
from stamp_jitter import jittered

from servo_backlash.core.identify.identification import (
    IdentificationError,
    IdentificationResult,
    identify,
    IdentifyOptions,
)
from servo_backlash.core.identify.start import data_start, quantum_of
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import PlantState
from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT
from servo_backlash.core.model.simulate import simulate_at

NAMES = ('velocity_constant', 'motor_time_constant', 'coulomb_friction',
         'backlash_half_width')


def stamps(duration: float, seed: int) -> Any:
    rng = np.random.default_rng(seed)
    count = int(duration * 1000.0)
    times = jittered(rng, count)
    return np.sort(np.clip(times, 0.0, None))


def record(params: PlantParams, steps: tuple[tuple[float, float], ...], duration: float,
           seed: int, encoder: bool = True) -> tuple[Any, Any, Any]:
    times = stamps(duration, seed)
    run = simulate_at(params, [t for t, _ in steps], [v for _, v in steps], times,
                      encoder=Encoder(TWELVE_BIT, 3e-4, seed) if encoder else None)
    return times, run.motor_angle, run.load_angle


def errors(result: IdentificationResult, truth: PlantParams) -> dict[str, float]:
    """|error| relative to the value (C: to max(C, α)) of each parameter."""
    out = {}
    for name in NAMES:
        true = getattr(truth, name)
        scale = max(truth.coulomb_friction, truth.backlash_half_width) if (
            name == 'coulomb_friction') else true
        out[name] = abs(result.estimate(name).value - true) / scale
    return out


CASES = [  # K, C/α, α, steps, observe
    (4.0, 1.0, 1.0, ((0.5, 4.0),), 'both'),
    (10.0, 2.5, 0.05, ((0.5, 1.0),), 'both'),
    (10.0, 1.0, 1.0, ((0.5, 4.0), (5.0, -1.0)), 'load'),
    (2.0, 0.0, 0.05, ((0.5, 1.0),), 'load'),
    (10.0, 0.0, 1.0, ((0.5, 4.0),), 'motor'),
]


@pytest.mark.parametrize(('gain', 'ratio', 'alpha', 'steps', 'observe'), CASES)
def test_recovers_the_parameters_within_the_targets(
        gain: float, ratio: float, alpha: float, steps: tuple[tuple[float, float], ...],
        observe: str) -> None:
    truth = PlantParams(gain, 1.0, ratio * alpha, alpha)
    times, motor, load = record(truth, steps, 10.0, seed=3)
    result = identify(times, motor if observe != 'load' else None,
                      load if observe != 'motor' else None,
                      [t for t, _ in steps], [v for _, v in steps],
                      options=IdentifyOptions(fit_time_shift=False))
    error = errors(result, truth)
    assert error['velocity_constant'] < 1e-3
    assert error['motor_time_constant'] < 1e-3
    assert error['backlash_half_width'] < 1e-3
    assert error['coulomb_friction'] < 2e-3
    assert result.observed == observe
    assert result.evaluations < 500
    for name in NAMES:  # the spread is a real bound here, and not a vacuous one
        spread = result.estimate(name).spread
        assert spread is not None
        true = getattr(truth, name)
        assert abs(result.estimate(name).value - true) <= 1.5 * spread
        assert spread < 0.01 * max(true, alpha)
    assert result.noise_level == pytest.approx(3e-4, rel=0.3)
    assert result.quantum == pytest.approx(TWELVE_BIT, rel=1e-9)


@pytest.mark.parametrize('observe', ['both', 'motor', 'load'])
def test_the_data_derived_start_is_close_on_exact_samples(observe: str) -> None:
    truth = PlantParams(10.0, 1.0, 0.05, 0.05)
    times, motor, load = record(truth, ((0.5, 1.0),), 8.0, seed=8, encoder=False)
    start = data_start(times, motor if observe != 'load' else None,
                       load if observe != 'motor' else None, np.array([0.5]),
                       np.array([1.0]), 0.0)
    assert start.velocity_constant == pytest.approx(10.0, rel=1e-2)
    assert start.motor_time_constant == pytest.approx(1.0, rel=1e-2)
    # With the motor alone α comes from a coarse scan of play operators, and C with it.
    loose = observe == 'motor'
    assert start.coulomb_friction == pytest.approx(0.05, rel=0.5 if loose else 2e-2)
    if observe == 'load':
        assert start.backlash_half_width is None  # scanned by simulation in identify
    else:
        assert start.backlash_half_width == pytest.approx(0.05, rel=0.5 if loose else 1e-2)


@pytest.mark.parametrize(('values', 'quantum'), [
    (np.array([0.0, 3.0, -6.0, 9.0]) * TWELVE_BIT, TWELVE_BIT * 3.0),
    (np.array([0.1, 0.27, 0.3]), 0.0),
    (np.array([2.0, 2.0]), 0.0),
])
def test_the_count_size_is_read_from_the_readings(values: Any, quantum: float) -> None:
    assert quantum_of(values) == pytest.approx(quantum, rel=1e-12)


def test_exact_samples_give_the_parameters_to_the_fit_tolerance() -> None:
    truth = PlantParams(4.0, 1.0, 2.5, 1.0)
    times, motor, load = record(truth, ((0.5, 4.0),), 8.0, seed=1, encoder=False)
    result = identify(times, motor, load, [0.5], [4.0])
    for name in NAMES:
        assert result.estimate(name).value == pytest.approx(getattr(truth, name), rel=1e-6)
    assert abs(result.time_shift.value) < 1e-7
    assert result.residual_rms_motor is not None and result.residual_rms_motor < 1e-7
    assert result.quantum == 0.0


@pytest.mark.parametrize('truth', [PlantParams(4.0, 1.0, 2.5, 1.0),
                                   PlantParams(4.0, 1.0, 0.0, 1.0)])
def test_readings_without_an_encoder_are_explained(truth: PlantParams) -> None:
    """Readings without an encoder (a plant run with its encoder off, as the demo records)
    agree with the fit to rounding: no misfit warning, no restarts (the load's readings at
    rest showed no noise at all, a floor of 0: the residual of 1e-15 rad was 'inf noise
    floors', and the restarts took 954 evaluations on the demo's C/α = 2.5 record)."""
    times, motor, load = record(truth, ((0.5, 10.0),), 20.0, seed=1, encoder=False)
    result = identify(times, motor, load, [0.5], [10.0])
    assert not [w for w in result.warnings if 'does not explain' in w], result.warnings
    assert all(fit.ratio < 1.0 for fit in result.fits)
    assert result.evaluations < 200


def test_a_time_shift_of_the_schedule_is_found() -> None:
    truth = PlantParams(4.0, 1.0, 1.0, 1.0)
    times, motor, load = record(truth, ((0.52, 4.0),), 8.0, seed=2)
    result = identify(times, motor, load, [0.5], [4.0])  # the schedule says 0.5 s
    assert result.time_shift.value == pytest.approx(0.02, abs=2e-4)
    assert errors(result, truth)['velocity_constant'] < 1e-3


def test_a_fixed_parameter_is_held_and_the_others_fitted() -> None:
    truth = PlantParams(4.0, 1.0, 1.0, 1.0)
    times, motor, load = record(truth, ((0.5, 4.0),), 8.0, seed=4)
    result = identify(times, motor, load, [0.5], [4.0],
                      options=IdentifyOptions(fixed={'backlash_half_width': 1.0}))
    alpha = result.estimate('backlash_half_width')
    assert alpha.value == 1.0 and alpha.fixed and alpha.spread is None
    assert errors(result, truth)['motor_time_constant'] < 1e-3
    assert result.as_dict()['parameters']['backlash_half_width']['fixed'] is True


def test_the_fitted_model_reproduces_the_record() -> None:
    truth = PlantParams(10.0, 1.0, 0.05, 0.05)
    times, motor, load = record(truth, ((0.5, 1.0),), 6.0, seed=5)
    result = identify(times, motor, load, [0.5], [1.0])
    fitted_motor, fitted_load = result.simulate(times)
    exact = simulate_at(truth, [0.5], [1.0], times)
    # The fitted trajectory is closer to the exact one than the readings are.
    assert np.sqrt(np.mean((fitted_motor - exact.motor_angle) ** 2)) < 3e-4
    assert result.residual_rms_motor is not None
    assert result.residual_rms_motor == pytest.approx(
        float(np.sqrt(np.mean((motor - fitted_motor) ** 2))), rel=1e-9)


def test_backlash_that_never_shows_is_reported_not_identifiable() -> None:
    # One step, friction that stops the motor before it ever reverses: with the load encoder
    # alone the gap shows only as a delay of the load.
    truth = PlantParams(2.0, 1.0, 2.5, 1.0)
    times, _, load = record(truth, ((0.5, 4.0),), 8.0, seed=6)
    result = identify(times, None, load, [0.5], [4.0],
                      options=IdentifyOptions(fit_time_shift=False))
    assert any('backlash_half_width is not identifiable' in line for line in result.warnings)


def _base(step: float = 4.0) -> tuple[Any, Any, Any]:
    return record(PlantParams(4.0, 1.0, 1.0, 1.0), ((0.5, step),), 3.0, seed=7)


@pytest.mark.parametrize(('change', 'message'), [
    ({'input_values': [0.0]}, 'no input step in the window'),
    ({'input_times': [5.0]}, 'no input step in the window'),
    ({'input_values': [0.2]}, 'no motion'),  # inside the dead band C/K = 0.25 rad
    ({'end': 0.54}, 'record too short'),
    ({'fixed': {'coulomb_friction': -1.0}}, r'coulomb_friction fixed at -1\.0 is out of range'),
    ({'fixed': {'velocity_constant': 1e9}}, 'velocity_constant fixed at .* out of range'),
    ({'fixed': {'gain': 1.0}}, "cannot fix 'gain'"),
    ({'observe': 'motor', 'motor': None}, 'needs the motor angle'),
    ({'observe': 'sideways'}, 'observe must be one of'),
    ({'times_cut': 10}, '3000 sample times but 2990 motor angles'),
])
def test_bad_input_is_one_clear_error(change: dict[str, Any], message: str) -> None:
    times, motor, load = _base(change.get('input_values', [4.0])[0])
    if 'times_cut' in change:
        motor = motor[:-change['times_cut']]
    if 'motor' in change:
        motor = change['motor']
    options = IdentifyOptions(
        observe=change.get('observe', 'auto'), fixed=change.get('fixed', {}),
        end=change.get('end'))
    with pytest.raises(IdentificationError, match=message):
        identify(times, motor, load, change.get('input_times', [0.5]),
                 change.get('input_values', [4.0]), options=options)


def test_progress_reports_each_stage() -> None:
    """One line per stage, in order, each with the simulations run so far; the result counts
    those run after the last line too. How many evaluations a stage takes depends on the
    rounding of the BLAS kernels the CPU gets: judged are the order, the stage numbers and
    what comes after the last stage, not the counts."""
    times, motor, load = _base()
    lines: list[str] = []
    result = identify(times, motor, load, [0.5], [4.0], progress=lines.append)
    pattern = re.compile(r'identify: stage (\d+)/(\d+), samples to t = ([0-9.]+) s, (\d+) '
                         r'evaluations, (rms [0-9.e-]+ rad|likelihood fit \(run (\d+)\), '
                         r'deviance [0-9.e-]+)$')
    found = [pattern.match(line) for line in lines]
    assert lines and all(found), lines
    matches = [m for m in found if m is not None]
    planned = int(matches[0].group(2))
    assert all(int(m.group(2)) == planned for m in matches)
    stages = [int(m.group(1)) for m in matches]
    # The least-squares stages 1, 2, ... on growing windows, then the likelihood fit as the
    # last planned stage, its runs numbered from 1.
    squares = [m for m in matches if m.group(6) is None]
    runs = [m for m in matches if m.group(6) is not None]
    assert [int(m.group(1)) for m in squares] == list(range(1, planned))
    assert 1 <= len(runs) <= 4 and all(int(m.group(1)) == planned for m in runs)
    assert [int(m.group(6)) for m in runs] == list(range(1, len(runs) + 1))
    assert stages == sorted(stages) and matches[-1] is runs[-1]
    ends = [float(m.group(3)) for m in squares]
    assert ends == sorted(ends) and len(set(ends)) == len(ends)
    assert all(float(m.group(3)) == pytest.approx(float(times[-1]), abs=1e-3) for m in runs)
    counts = [int(m.group(4)) for m in matches]
    assert all(a < b for a, b in zip(counts, counts[1:], strict=False)), counts
    # After the last line: the spread's forward-difference Jacobian of the likelihood fit's
    # model (the base point and one per free quantity: K, T_m, C, α, θ_d, δ, θ0, u), and the
    # final trajectory unless the last run ended where σ was last checked (its trajectory is
    # kept).
    after = result.evaluations - counts[-1]
    assert 1 + 8 <= after <= 1 + 8 + 1, after
    assert math.isfinite(result.seconds) and result.seconds > 0.0


def read_each(motor: Any, load: Any, quanta: tuple[float, float], seed: int) -> list[Any]:
    """The motor's and the load's readings through an encoder of the project's model each
    (counts of ``quanta`` [rad], 0: not quantised; σ = 0.3 mrad)."""
    return [Encoder(quantum, 3e-4, seed + k).reader().read(motor, load)[k]
            for k, quantum in enumerate(quanta)]


@pytest.mark.parametrize(('motor_counts', 'load_counts', 'widest'), [
    (1.0 / 16.0, 1.0, 0.01),  # a 16-bit motor encoder beside a 12-bit load encoder
    (1.0, 4.0, 0.03),  # a 10-bit load encoder (its spread is wide: docs/limits.md)
    (0.0, 1.0, 0.01),  # motor readings not quantised
])
def test_angles_on_counts_of_different_sizes(motor_counts: float, load_counts: float,
                                             widest: float) -> None:
    """Each angle's readings on counts of their own size (in 12-bit counts): the likelihood
    fit runs with each angle's count, the targets hold, σ comes back, and over records that
    start at random places on the count grid the spread covers the actual error (the judge:
    the parameters that made the records) of at least 90 % of the estimates, and is under
    ``widest`` of the value."""
    truth = PlantParams(4.0, 1.0, 1.0, 1.0)
    rng = np.random.default_rng(7)
    covered, total = 0, 0
    for seed in range(6):
        zero = float(rng.uniform(0.0, TWELVE_BIT))
        times = stamps(6.0, seed)
        run = simulate_at(truth, [0.5], [zero + 4.0], times,
                          initial=PlantState(0.0, zero, 0.0, zero, zero))
        motor, load = read_each(run.motor_angle, run.load_angle, (
            motor_counts * TWELVE_BIT, load_counts * TWELVE_BIT), 100 + 2 * seed)
        lines: list[str] = []
        result = identify(times, motor, load, [0.5], [zero + 4.0], zero,
                          options=IdentifyOptions(fit_time_shift=False), progress=lines.append)
        assert 'likelihood fit' in lines[-1]
        assert re.search(r'stage (\d+)/\1,', lines[-1])  # the last stage is the last planned
        assert result.quantum == pytest.approx(load_counts * TWELVE_BIT, rel=1e-9)
        error = errors(result, truth)
        assert max(error.values()) < 1e-3, error
        assert result.fit_noise_level == pytest.approx(3e-4, rel=0.1)  # σ of the fit
        for fit, counts in zip(result.fits, (motor_counts, load_counts), strict=True):
            # the record's own: the floor √(σ² + q²/12) a perfect fit leaves
            assert fit.noise_floor == pytest.approx(math.sqrt(
                9e-8 + (counts * TWELVE_BIT) ** 2 / 12.0), rel=0.2)
        for name in NAMES:
            item = result.estimate(name)
            assert item.spread is not None and item.spread < widest * getattr(truth, name)
            covered += abs(item.value - getattr(truth, name)) <= item.spread
            total += 1
    assert covered >= 0.9 * total, f'{covered}/{total}'


@pytest.mark.parametrize(('first', 'start', 'advice'), [
    (0.8, None, 'record from before the step'),  # the record itself begins after the step
    (0.0, 0.8, 'start the window before the step'),  # --start cuts it off
])
def test_a_step_before_the_first_sample_is_named(first: float, start: float | None,
                                                 advice: str) -> None:
    """The input steps at 0.5 s; the samples of the window begin at 0.8 s, while the servo
    moves: the error names both times and what to do, not "no input step"."""
    times, motor, load = _base()
    kept = times >= first
    with pytest.raises(IdentificationError) as caught:
        identify(times[kept], motor[kept], load[kept], [0.5], [4.0],
                 options=IdentifyOptions(start=start))
    begin = float(times[times >= 0.8][0])
    assert str(caught.value) == (f'the samples begin at t = {begin:.6g} s after the input '
                                 f'step at t = 0.5 s; {advice}')


def test_a_step_back_to_the_initial_input_before_the_window_is_still_a_step() -> None:
    """θi 0 -> 4 at 0.2 s and back to 0 at 0.5 s, both before the samples (from 0.8 s): the
    last change is named (a schedule whose last value equals θi before it still changed)."""
    times, motor, load = _base()
    kept = times >= 0.8
    with pytest.raises(IdentificationError, match='after the input step at t = 0.5 s; '):
        identify(times[kept], motor[kept], load[kept], [0.2, 0.5], [4.0, 0.0])


# --- the error model of the spread --------------------------------------------------------------
@pytest.mark.parametrize(('zeros', 'shared'), [
    ([0.3e-3, 0.3e-3], True),
    ([0.3e-3, 0.3e-3 + TWELVE_BIT], True),  # one count apart: the same grid
    ([1e-10, TWELVE_BIT - 1e-10], True),  # either side of the zero
    ([0.3e-3, 0.9e-3], False),
    ([0.3e-3], False),
])
def test_same_grid(zeros: list[float], shared: bool) -> None:
    from servo_backlash.core.identify.spread import same_grid

    assert same_grid([z % TWELVE_BIT for z in zeros], [TWELVE_BIT] * len(zeros)) is shared


@pytest.mark.parametrize('quanta', [[TWELVE_BIT, 4.0 * TWELVE_BIT], [0.0, TWELVE_BIT],
                                    [0.0, 0.0]])
def test_counts_of_different_sizes_are_not_one_grid(quanta: list[float]) -> None:
    from servo_backlash.core.identify.spread import same_grid

    assert same_grid([0.0, 0.0], quanta) is False


@pytest.mark.parametrize(('sigma', 'offset'), [(3e-4, 0.0), (3e-4, 0.7e-3), (6e-4, 0.2e-3),
                                               (1e-4, 1.1e-3)])
def test_noise_sigma_from_the_moving_samples(sigma: float, offset: float) -> None:
    """σ of the encoder that read a trajectory comes back from its residuals (the judge: the
    σ the readings were made with), also when the rest stretches sit off the count middle."""
    from servo_backlash.core.identify.spread import noise_sigma
    from servo_backlash.core.identify.start import count_zero

    times = stamps(8.0, 4)
    run = simulate_at(PlantParams(4.0, 1.0, 1.0, 1.0), [0.5], [4.0 + offset], times,
                      initial=PlantState(0.0, offset, 0.0, offset, offset))
    exact = [run.motor_angle, run.load_angle]
    read = simulate_at(PlantParams(4.0, 1.0, 1.0, 1.0), [0.5], [4.0 + offset], times,
                       initial=PlantState(0.0, offset, 0.0, offset, offset),
                       encoder=Encoder(TWELVE_BIT, sigma, 5))
    readings = [read.motor_angle, read.load_angle]
    zeros = [count_zero(a, TWELVE_BIT) for a in readings]
    residuals = [f - a for f, a in zip(exact, readings, strict=True)]
    assert noise_sigma(exact, zeros, residuals, [TWELVE_BIT] * 2) == pytest.approx(sigma,
                                                                              rel=0.05)


@pytest.mark.parametrize('motor_counts', [1.0 / 16.0, 0.0])
def test_noise_sigma_of_angles_on_counts_of_different_sizes(motor_counts: float) -> None:
    """σ comes back when the motor counts finer than the load (or is not quantised): each
    angle's readings are modelled on their own count."""
    from servo_backlash.core.identify.spread import noise_sigma

    times = stamps(8.0, 4)
    run = simulate_at(PlantParams(4.0, 1.0, 1.0, 1.0), [0.5], [4.0], times)
    exact = [run.motor_angle, run.load_angle]
    quanta = [motor_counts * TWELVE_BIT, TWELVE_BIT]
    readings = read_each(exact[0], exact[1], (quanta[0], quanta[1]), 9)
    residuals = [f - a for f, a in zip(exact, readings, strict=True)]
    assert noise_sigma(exact, [0.0, 0.0], residuals, quanta) == pytest.approx(3e-4, rel=0.05)


@pytest.mark.parametrize(('gain', 'ratio', 'alpha', 'observe'), [
    (10.0, 1.0, 0.05, 'both'),
    (4.0, 2.5, 1.0, 'both'),
    (4.0, 1.0, 1.0, 'load'),  # 6 s of the load alone, ending in one rest
])
def test_the_spread_covers_the_error_over_places_on_the_count_grid(
        gain: float, ratio: float, alpha: float, observe: str) -> None:
    """The spread is a 95 % half-width over the encoder's zero and noise: over records that
    start at random places on the count grid (the judge: the true parameters) it covers the
    actual error of at least 90 % of the estimates."""
    truth = PlantParams(gain, 1.0, ratio * alpha, alpha)
    rng = np.random.default_rng(31)
    size = max(1.0, 4.0 * alpha)
    covered, total = 0, 0
    for seed in range(10):
        zero = float(rng.uniform(0.0, TWELVE_BIT))
        times = stamps(6.0, seed)
        run = simulate_at(truth, [0.5], [zero + size], times,
                          initial=PlantState(0.0, zero, 0.0, zero, zero),
                          encoder=Encoder(TWELVE_BIT, 3e-4, 100 + seed))
        result = identify(times, run.motor_angle if observe == 'both' else None,
                          run.load_angle, [0.5], [zero + size], zero,
                          options=IdentifyOptions(fit_time_shift=False))
        for name in NAMES:
            item = result.estimate(name)
            assert item.spread is not None
            covered += abs(item.value - getattr(truth, name)) <= item.spread
            total += 1
    assert covered >= 0.9 * total, f'{covered}/{total}'
