"""``servo-backlash simulate``: JSON and table output, CSV samples, argument errors.

The extrema are checked against an independent run of the Plant and against the sign changes of
the sampled velocity; the half cycles against their documented definitions and, where the paper's
half-cycle formulas (eqs. 19-26) are exact, against those formulas coded here to 1e-12.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from servo_backlash.cli.main import CliError, main
from servo_backlash.cli.simulate import command
from servo_backlash.core.model import kernel
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import EventKind, Plant
from servo_backlash.core.model.simulate import step_response

STEP = 10.0
DURATION = 40.0
RATE = 1000.0
EXACT = 1e-12

PARAMS_KEYS = {'velocity_constant', 'motor_time_constant', 'coulomb_friction',
               'backlash_half_width', 'input_offset'}
EXTREMUM_KEYS = {'t', 'motor', 'load'}
FINAL_KEYS = {'t', 'motor', 'load', 'stuck'}
HALF_CYCLE_KEYS = {'t_start', 't_end', 'amplitude', 'decrement', 'half_period'}
CSV_HEADER = ['t_s', 'input_angle_rad', 'motor_angle_rad', 'motor_velocity_rad_per_s',
              'load_angle_rad']

# The paper's Fig. 12 cases and the worked K = 10 case of the describing-function section.
CASES = [
    PlantParams(4.0, 1.0, 0.0, 1.0),
    PlantParams(4.0, 1.0, 2.5, 1.0),
    PlantParams(2.0, 1.0, 4.0, 1.0),
    PlantParams(10.0, 1.0, 0.0, 1.0),
    PlantParams(10.0, 1.0, 3.0, 1.0),
]
CASE_IDS = [f'K{p.velocity_constant:g}-C{p.coulomb_friction:g}' for p in CASES]


def run_json(
        capsys: pytest.CaptureFixture[str], params: PlantParams, *, step: float = STEP,
        duration: float = DURATION, rate: float = RATE, engine: str = 'python',
) -> dict[str, Any]:
    """``command(..., as_json=True)``: exit 0, nothing on stderr, one JSON object on stdout."""
    assert command(params, step=step, duration=duration, rate=rate, as_json=True,
                   engine=engine) == 0
    out, err = capsys.readouterr()
    assert err == ''
    assert out.endswith('\n') and out.count('\n') == 1, out
    doc, end = json.JSONDecoder().raw_decode(out)
    assert out[end:] == '\n'
    assert isinstance(doc, dict)
    return doc


def exit_status(argv: list[str]) -> int:
    """``main(argv)``'s exit status, whether returned or raised by argparse."""
    try:
        return main(argv)
    except SystemExit as error:
        assert isinstance(error.code, int)
        return error.code


def plant_extrema(params: PlantParams, step: float, duration: float) -> list[tuple[Any, ...]]:
    """(t, θm, θo, θm', stick?) of every velocity zero, from a Plant driven by hand."""
    plant = Plant(params)
    plant.set_input(step)
    plant.advance(duration)
    return [(e.time, e.state.motor_angle, e.state.load_angle, e.state.motor_velocity,
             e.kind is EventKind.STICK)
            for e in plant.events if e.kind in (EventKind.REVERSAL, EventKind.STICK)]


def paper_half_cycle(params: PlantParams, deviation: float) -> tuple[float, float] | None:
    """(T/2, θm3) of the paper's half cycle from a motor peak ``deviation`` = θ̂m0 > α above θi.

    Gap crossing, eqs. (19)-(22): k*(t2 - T_m*D) = 2α with D = 1 - exp(-t2/T_m) and
    k = K*(θ̂m0 - α) - C (None if k <= 0: the motor sticks at the peak). Contact, eqs. (23)-(26):
    tan(λ*t3) = (λD/ρ)/(D - 2) with λ*t3 in (π/2, π), and
    θm3 = C/K - α + (θ̂m0 - α - C/K)*(1 - D + K*T_m*D²)/(1 - D/2)*exp(-ρ*t3)*cos(λ*t3).
    """
    gain, tm = params.velocity_constant, params.motor_time_constant
    friction, alpha = params.coulomb_friction, params.backlash_half_width
    k = gain * (deviation - alpha) - friction
    if k <= 0.0:
        return None

    def gap_left(t: float) -> float:
        return 2.0 * alpha - k * (t + tm * math.expm1(-t / tm))

    lo, hi = 0.0, tm
    while gap_left(hi) > 0.0:
        lo, hi = hi, 2.0 * hi
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid <= lo or mid >= hi:
            break
        lo, hi = (mid, hi) if gap_left(mid) > 0.0 else (lo, mid)
    t2 = hi
    d = -math.expm1(-t2 / tm)
    rho = 0.5 / tm
    lam = math.sqrt(gain / tm - rho * rho)
    t3 = (math.pi + math.atan((lam * d / rho) / (d - 2.0))) / lam
    dead = friction / gain
    theta3 = dead - alpha + (deviation - alpha - dead) * (1.0 - d + gain * tm * d * d) / (
        1.0 - 0.5 * d) * math.exp(-rho * t3) * math.cos(lam * t3)
    return t2 + t3, theta3


# --- the JSON document -----------------------------------------------------------------------

@pytest.mark.parametrize('params', CASES, ids=CASE_IDS)
def test_compiled_engine_prints_the_same_document(
        capsys: pytest.CaptureFixture[str], params: PlantParams) -> None:
    python = run_json(capsys, params)
    compiled = run_json(capsys, params, engine='compiled')
    assert compiled['params'] == python['params']
    assert compiled['final']['stuck'] == python['final']['stuck']
    for key in ('extrema', 'half_cycles'):
        assert len(compiled[key]) == len(python[key])
        for a, b in zip(python[key], compiled[key], strict=True):
            assert a.keys() == b.keys()
            assert all(abs(a[k] - b[k]) <= EXACT * (1.0 + abs(a[k])) for k in a)
    assert all(abs(python['final'][k] - compiled['final'][k]) <= EXACT * (
        1.0 + abs(python['final'][k])) for k in ('t', 'motor', 'load'))


@pytest.mark.parametrize('params', CASES, ids=CASE_IDS)
def test_json_has_the_documented_keys_and_fields(
        capsys: pytest.CaptureFixture[str], params: PlantParams) -> None:
    doc = run_json(capsys, params)
    assert set(doc) == {'params', 'extrema', 'final', 'half_cycles'}
    assert set(doc['params']) == PARAMS_KEYS
    assert doc['params'] == {
        'velocity_constant': params.velocity_constant,
        'motor_time_constant': params.motor_time_constant,
        'coulomb_friction': params.coulomb_friction,
        'backlash_half_width': params.backlash_half_width,
        'input_offset': 0.0,
    }
    assert doc['extrema'], 'a step of 10 rad must overshoot at least once'
    for extremum in doc['extrema']:
        assert set(extremum) == EXTREMUM_KEYS
        assert all(isinstance(extremum[key], float) for key in EXTREMUM_KEYS)
    assert set(doc['final']) == FINAL_KEYS
    assert isinstance(doc['final']['stuck'], bool)
    assert doc['final']['t'] == DURATION
    for cycle in doc['half_cycles']:
        assert set(cycle) == HALF_CYCLE_KEYS
        assert all(isinstance(cycle[key], float) for key in HALF_CYCLE_KEYS)


@pytest.mark.parametrize('params', CASES, ids=CASE_IDS)
def test_extrema_are_the_velocity_zeros_of_an_independent_plant_run(
        capsys: pytest.CaptureFixture[str], params: PlantParams) -> None:
    doc = run_json(capsys, params)
    expected = plant_extrema(params, STEP, DURATION)
    assert [(e['t'], e['motor'], e['load']) for e in doc['extrema']] == [
        (t, motor, load) for t, motor, load, _, _ in expected]
    assert all(velocity == 0.0 for _, _, _, velocity, _ in expected)
    # Only the last one may be the final stop, and it is one exactly when the run ends stuck.
    sticks = [stick for *_, stick in expected]
    assert not any(sticks[:-1])
    assert sticks[-1] == doc['final']['stuck']


@pytest.mark.parametrize('params', CASES, ids=CASE_IDS)
def test_extrema_are_every_sign_change_of_the_sampled_velocity(
        capsys: pytest.CaptureFixture[str], params: PlantParams) -> None:
    """Independent of the event log: the 1 kHz velocity changes sign exactly once across each
    reversal, nowhere else, and is exactly 0 after a final stop."""
    doc = run_json(capsys, params)
    samples = step_response(params, STEP, DURATION, RATE)
    velocity = samples.motor_velocity
    moving = np.flatnonzero(velocity != 0.0)
    flips = np.sign(velocity[moving[1:]]) != np.sign(velocity[moving[:-1]])
    before, after = moving[:-1][flips], moving[1:][flips]
    reversals = doc['extrema'][:-1] if doc['final']['stuck'] else doc['extrema']
    assert len(before) == len(reversals)
    for first, second, extremum in zip(before, after, reversals, strict=True):
        assert samples.t[first] < extremum['t'] < samples.t[second]
    if doc['final']['stuck']:
        stop = doc['extrema'][-1]['t']
        assert np.all(velocity[samples.t > stop] == 0.0)
        assert np.all(velocity[(samples.t > 0.0) & (samples.t < stop)] != 0.0)


def test_extrema_do_not_depend_on_the_sample_rate(capsys: pytest.CaptureFixture[str]) -> None:
    params = PlantParams(4.0, 1.0, 0.0, 1.0)
    fine = run_json(capsys, params, rate=1000.0)
    coarse = run_json(capsys, params, rate=3.0)
    assert coarse['extrema'] == fine['extrema']
    assert coarse['half_cycles'] == fine['half_cycles']


# --- half cycles -----------------------------------------------------------------------------

@pytest.mark.parametrize('params', CASES, ids=CASE_IDS)
def test_half_cycles_follow_their_definitions(
        capsys: pytest.CaptureFixture[str], params: PlantParams) -> None:
    """φ = |θm,start - θi|/α, Δ = (|θm,end - θi| - α)/(|θm,start - θi| - α), T/2 = t_end - t_start,
    one per pair of consecutive extrema."""
    doc = run_json(capsys, params)
    alpha = params.backlash_half_width
    extrema, cycles = doc['extrema'], doc['half_cycles']
    assert len(cycles) == len(extrema) - 1
    for start, end, cycle in zip(extrema[:-1], extrema[1:], cycles, strict=True):
        dev_start, dev_end = abs(start['motor'] - STEP), abs(end['motor'] - STEP)
        assert (cycle['t_start'], cycle['t_end']) == (start['t'], end['t'])
        assert cycle['half_period'] == pytest.approx(end['t'] - start['t'], rel=EXACT)
        assert cycle['amplitude'] == pytest.approx(dev_start / alpha, rel=EXACT)
        assert cycle['decrement'] == pytest.approx(
            (dev_end - alpha) / (dev_start - alpha), rel=EXACT, abs=EXACT)


@pytest.mark.parametrize('params', CASES, ids=CASE_IDS)
def test_half_cycles_match_the_papers_closed_form(
        capsys: pytest.CaptureFixture[str], params: PlantParams) -> None:
    """Each half cycle starts at a peak with the load engaged (θo = θm ∓ α) and θm' = 0: exactly
    the start of eqs. (19)-(26), which then give its end angle and T/2."""
    doc = run_json(capsys, params)
    alpha = params.backlash_half_width
    for start, end, cycle in zip(doc['extrema'][:-1], doc['extrema'][1:], doc['half_cycles'],
                                 strict=True):
        assert abs(start['motor'] - start['load']) == pytest.approx(alpha, rel=EXACT)
        sign = math.copysign(1.0, start['motor'] - STEP)
        deviation = sign * (start['motor'] - STEP)
        oracle = paper_half_cycle(params, deviation)
        assert oracle is not None, f'k <= 0 at φ = {deviation / alpha}, yet the motor moved on'
        half_period, theta3 = oracle
        assert cycle['half_period'] == pytest.approx(half_period, abs=EXACT)
        assert sign * (end['motor'] - STEP) == pytest.approx(theta3, abs=EXACT)
    # Eq. (4) at each peak: |K*θe| = K*|θ̂m - α| about θi; the motor sticks iff it is <= C.
    for index, extremum in enumerate(doc['extrema']):
        drive = params.velocity_constant * abs(abs(extremum['motor'] - STEP) - alpha)
        final_stop = doc['final']['stuck'] and index == len(doc['extrema']) - 1
        assert (drive <= params.coulomb_friction) == final_stop


def test_sustained_oscillation_for_k10_without_friction(
        capsys: pytest.CaptureFixture[str]) -> None:
    """K = 10, T_m = 1, C = 0, α = 1: Δ rises to 1 and φ settles at the fixed point Δ(φ) = 1 of
    the paper's closed form: the model's exact limit cycle."""
    params = PlantParams(10.0, 1.0, 0.0, 1.0)
    doc = run_json(capsys, params)
    assert doc['final']['stuck'] is False
    decrements = [cycle['decrement'] for cycle in doc['half_cycles']]
    assert len(decrements) >= 20
    assert all(0.0 < d < 1.0 for d in decrements)
    assert all(b > a for a, b in zip(decrements, decrements[1:], strict=False))
    assert 1.0 - decrements[-1] < 1e-4

    def excess_decrement(phi: float) -> float:
        oracle = paper_half_cycle(params, phi)
        assert oracle is not None
        return (abs(oracle[1]) - 1.0) / (phi - 1.0) - 1.0

    lo, hi = 1.5, 10.0  # Δ > 1 at small amplitude, < 1 at large
    assert excess_decrement(lo) > 0.0 > excess_decrement(hi)
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if excess_decrement(mid) > 0.0 else (lo, mid)
    amplitudes = [cycle['amplitude'] for cycle in doc['half_cycles']]
    assert amplitudes[-1] == pytest.approx(lo, rel=1e-4)
    assert all(a > lo for a in amplitudes)  # approached from above


def test_without_backlash_half_cycles_are_plain_ratios_in_radians(
        capsys: pytest.CaptureFixture[str]) -> None:
    """α = 0, C = 0: a linear second-order loop. Every half cycle takes π/λ and shrinks the
    deviation about θi by exp(-ρπ/λ) (ρ = 1/(2T_m), λ² = K/T_m - ρ²)."""
    params = PlantParams(4.0, 1.0, 0.0, 0.0)
    doc = run_json(capsys, params, duration=10.0)
    rho = 0.5
    lam = math.sqrt(4.0 - rho * rho)
    ratio = math.exp(-rho * math.pi / lam)
    assert len(doc['half_cycles']) == len(doc['extrema']) - 1 >= 4
    for index, cycle in enumerate(doc['half_cycles'], start=1):
        assert cycle['amplitude'] == pytest.approx(STEP * ratio ** index, rel=EXACT)
        assert cycle['decrement'] == pytest.approx(ratio, rel=EXACT)
        assert cycle['half_period'] == pytest.approx(math.pi / lam, rel=EXACT)
        assert cycle['t_start'] == pytest.approx(index * math.pi / lam, rel=EXACT)


def test_without_backlash_with_friction_decrement_is_the_plain_ratio(
        capsys: pytest.CaptureFixture[str]) -> None:
    params = PlantParams(4.0, 1.0, 1.0, 0.0)
    doc = run_json(capsys, params)
    assert doc['half_cycles']
    for start, end, cycle in zip(doc['extrema'][:-1], doc['extrema'][1:], doc['half_cycles'],
                                 strict=True):
        dev_start, dev_end = abs(start['motor'] - STEP), abs(end['motor'] - STEP)
        assert cycle['amplitude'] == pytest.approx(dev_start, rel=EXACT)
        assert cycle['decrement'] == pytest.approx(dev_end / dev_start, rel=EXACT)
        assert start['load'] == start['motor']


# --- the final state -------------------------------------------------------------------------

@pytest.mark.parametrize(('params', 'stuck'), [
    (PlantParams(4.0, 1.0, 2.5, 1.0), True),   # the case named in the brief
    (PlantParams(4.0, 1.0, 0.0, 1.0), False),  # C = 0: a stop needs K*θe = 0 exactly
    (PlantParams(10.0, 1.0, 0.0, 1.0), False),
], ids=['K4-C2.5', 'K4-C0', 'K10-C0'])
def test_final_stuck(
        capsys: pytest.CaptureFixture[str], params: PlantParams, stuck: bool) -> None:
    doc = run_json(capsys, params)
    final = doc['final']
    assert final['stuck'] is stuck
    drive = params.velocity_constant * (STEP - final['load'])
    if stuck:
        # Held by stiction (eq. 4) where the motor last stopped.
        assert abs(drive) <= params.coulomb_friction
        last = doc['extrema'][-1]
        assert (final['motor'], final['load']) == (last['motor'], last['load'])
    assert abs(final['motor'] - final['load']) <= params.backlash_half_width * (1.0 + EXACT)


# --- table output ----------------------------------------------------------------------------

def test_table_output_is_readable(capsys: pytest.CaptureFixture[str]) -> None:
    params = PlantParams(4.0, 1.0, 2.5, 1.0)
    doc = run_json(capsys, params)
    assert command(params, step=STEP, duration=DURATION, rate=RATE) == 0
    out, err = capsys.readouterr()
    assert err == ''
    lines = out.splitlines()
    assert lines[0] == 'K = 4 1/s, T_m = 1 s, C = 2.5 rad/s, alpha = 1 rad'
    assert lines[1].split() == ['t_start', '[s]', 't_end', '[s]', 'phi', 'decrement', 'T/2',
                                '[s]']
    rows = lines[2:-1]
    assert len(rows) == len(doc['half_cycles'])
    for row, cycle in zip(rows, doc['half_cycles'], strict=True):
        values = [float(field) for field in row.split()]
        expected = [cycle[key] for key in ('t_start', 't_end', 'amplitude', 'decrement',
                                           'half_period')]
        assert values == pytest.approx(expected, abs=1e-5)
    assert lines[-1].startswith('final: t = 40.000000 s, motor = ')
    assert lines[-1].endswith('(stuck)')
    assert f"{doc['final']['motor']:.9f} rad" in lines[-1]
    assert '{' not in out


# --- CSV output ------------------------------------------------------------------------------

@pytest.mark.parametrize(('duration', 'rate', 'count'), [
    (2.0, 100.0, 201),
    (1.5, 10.0, 16),
    (0.29, 100.0, 30),  # 0.29*100 = 28.999999999999996 in floating point
    (0.0, 1000.0, 1),
], ids=['2s-100Hz', '1.5s-10Hz', '0.29s-100Hz', '0s'])
def test_output_writes_header_and_samples(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], duration: float, rate: float,
        count: int) -> None:
    path = tmp_path / 'samples.csv'
    argv = ['simulate', '--gain', '4', '--friction', '2.5', '--duration', str(duration),
            '--rate', str(rate), '--output', str(path)]
    assert exit_status(argv) == 0
    _, err = capsys.readouterr()
    assert err == ''
    with path.open(newline='') as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == CSV_HEADER
    data = np.array([[float(value) for value in row] for row in rows[1:]])
    assert data.shape == (count, 5)
    np.testing.assert_array_equal(data[:, 0], np.arange(count) / rate)
    assert np.all(data[:, 1] == STEP)  # the step at t = 0 shows at the first sample
    assert data[0, 2] == 0.0 and data[0, 3] == 0.0 and data[0, 4] == 0.0
    samples = step_response(PlantParams(4.0, 1.0, 2.5, 1.0), STEP, duration, rate)
    for column, values in zip(data.T[2:], (samples.motor_angle, samples.motor_velocity,
                                           samples.load_angle), strict=True):
        np.testing.assert_array_equal(column, values)  # repr() round-trips exactly


def test_output_refuses_to_overwrite(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / 'samples.csv'
    path.write_text('keep me\n')
    assert exit_status(['simulate', '--duration', '1', '--output', str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == ''
    assert err.count('\n') == 1 and err.startswith('servo-backlash: error: ')
    assert str(path) in err and 'Traceback' not in err
    assert path.read_text() == 'keep me\n'
    with pytest.raises(CliError, match='exists; refusing to overwrite'):
        command(PlantParams(), step=STEP, duration=1.0, rate=RATE, output=path)
    assert path.read_text() == 'keep me\n'


def test_output_into_a_missing_directory_is_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / 'missing' / 'samples.csv'
    assert exit_status(['simulate', '--duration', '1', '--output', str(path)]) == 2
    _, err = capsys.readouterr()
    assert err.count('\n') == 1 and 'cannot write' in err and 'Traceback' not in err
    assert not path.parent.exists()


# --- argument errors -------------------------------------------------------------------------

@pytest.mark.parametrize(('flags', 'named'), [
    (['--time-constant', '-1'], '--time-constant'),
    (['--time-constant', '0'], '--time-constant'),
    (['--gain', 'nan'], '--gain'),
    (['--gain', 'inf'], '--gain'),
    (['--friction', '-0.5'], '--friction'),
    (['--backlash', 'x'], '--backlash'),
    (['--step', 'nan'], '--step'),
    (['--duration', '-1'], '--duration'),
    (['--rate', '0'], '--rate'),
    (['--gain'], '--gain'),
    (['--duration', '1', '--rate'], '--rate'),
    (['--bogus'], '--bogus'),
    (['--bogus', '3'], '--bogus'),
    (['--engine', 'numba'], '--engine'),
    (['--gain', '1e20'], '--gain'),  # outside params.LIMITS: ~1e9 events a second
    (['--time-constant', '1e-300'], '--time-constant'),
    (['--backlash', '1e308'], '--backlash'),
    (['--step', '1e308'], '--step'),  # (K·θe would overflow: -inf)
], ids=lambda value: ' '.join(value) if isinstance(value, list) else None)
def test_bad_flags_exit_2_with_one_line(
        capsys: pytest.CaptureFixture[str], flags: list[str], named: str) -> None:
    assert exit_status(['simulate', *flags]) == 2
    out, err = capsys.readouterr()
    assert out == ''
    assert err.endswith('\n') and err.count('\n') == 1, err
    assert named in err
    assert err.startswith('servo-backlash')
    assert 'Traceback' not in err


def test_a_grid_too_large_for_memory_is_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / 'samples.csv'
    assert exit_status(['simulate', '--duration', '1e12', '--output', str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == '' and err.count('\n') == 1 and 'Traceback' not in err
    assert err.startswith('servo-backlash: error: 1e+15 samples (3.73e+07 GiB')
    assert err.rstrip().endswith('lower the duration (1000000000000.0 s) or the rate (1000.0 Hz)')
    assert not path.exists()


def test_over_the_event_budget_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ['simulate', '--gain', '10', '--friction', '0', '--max-events', '10']
    assert exit_status(argv) == 2
    out, err = capsys.readouterr()
    assert out == '' and err.count('\n') == 1
    assert err.startswith('servo-backlash: error: more than 10 events by t = ')


def test_compiled_engine_without_numba_is_one_line(
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    def no_numba() -> None:
        raise RuntimeError("engine='compiled' needs numba, which is not installed")

    monkeypatch.setattr(kernel, '_compile', no_numba)
    assert exit_status(['simulate', '--engine', 'compiled', '--duration', '1']) == 2
    out, err = capsys.readouterr()
    assert out == ''
    assert err.count('\n') == 1 and 'needs numba' in err and 'Traceback' not in err


def test_output_that_is_a_directory_names_it(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert exit_status(['simulate', '--duration', '1', '--output', str(tmp_path)]) == 2
    out, err = capsys.readouterr()
    assert out == '' and err.count('\n') == 1
    assert f'--output {tmp_path} is a directory' in err
    assert list(tmp_path.iterdir()) == []


# --- the encoder (issue 14 §1) -------------------------------------------------------------

def read_samples(path: Path) -> Any:
    with path.open(newline='') as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == CSV_HEADER
    return np.array([[float(value) for value in row] for row in rows[1:]])


@pytest.mark.parametrize(('resolution', 'noise'), [
    (2 * math.pi / 4096, 0.0), (0.0, 3e-4), (2 * math.pi / 4096, 3e-4), (0.01, 0.002),
])
def test_encoder_readings_in_the_csv(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                     resolution: float, noise: float) -> None:
    """Angles: whole counts of ``resolution`` within q/2 + 6σ of the exact angles, the
    noise of σ; velocity column, extrema and half cycles stay exact (the encoder-free run)."""
    params = PlantParams(4.0, 1.0, 2.5, 1.0)
    exact = step_response(params, STEP, 8.0, RATE)
    path = tmp_path / 's.csv'
    argv = ['simulate', '--gain', '4', '--friction', '2.5', '--duration', '8',
            '--encoder-resolution', repr(resolution), '--position-noise', repr(noise),
            '--seed', '11', '--output', str(path), '--json']
    assert exit_status(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    assert exit_status(['simulate', '--gain', '4', '--friction', '2.5', '--duration', '8',
                        '--json']) == 0
    assert doc == json.loads(capsys.readouterr().out)  # the exact summary, unchanged
    data = read_samples(path)
    np.testing.assert_array_equal(data[:, 3], exact.motor_velocity)
    for column, values in ((data[:, 2], exact.motor_angle), (data[:, 4], exact.load_angle)):
        error = column - values
        assert np.max(np.abs(error)) <= resolution / 2 + 6 * noise + EXACT
        if resolution > 0:
            counts = column / resolution
            np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-6)
        if noise > 0 and resolution < noise:
            assert np.std(error) == pytest.approx(math.hypot(noise, resolution / 12**0.5),
                                                  rel=0.1)
        if noise == 0:  # rounding to the nearest count
            np.testing.assert_allclose(column, np.round(values / resolution) * resolution,
                                       rtol=0, atol=EXACT)


def test_encoder_seed_reproduces_the_readings(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    runs = []
    for name, seed in (('a', 1), ('b', 1), ('c', 2)):
        path = tmp_path / f'{name}.csv'
        assert exit_status(['simulate', '--duration', '2', '--position-noise', '1e-3',
                            '--seed', str(seed), '--output', str(path)]) == 0
        runs.append(read_samples(path))
    capsys.readouterr()
    np.testing.assert_array_equal(runs[0], runs[1])
    assert np.any(runs[0][:, 2] != runs[2][:, 2])


@pytest.mark.parametrize(('flags', 'named'), [
    (['--encoder-resolution', '-1'], '--encoder-resolution'),
    (['--position-noise', 'nan'], '--position-noise'),
    (['--seed', '-3'], '--seed'),
    (['--seed', '1.5'], '--seed'),
])
def test_bad_encoder_flags_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                        flags: list[str], named: str) -> None:
    path = tmp_path / 's.csv'
    assert exit_status(['simulate', '--duration', '1', *flags, '--output', str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == '' and err.count('\n') == 1 and named in err
    assert not path.exists()
