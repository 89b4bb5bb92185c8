"""``servo-backlash analyze``: half cycles of MCAP recordings against the exact core.

The files are written here by other writers (rosbags, mcap_ros2) and by our McapRecorder from
runs of ``servo_backlash.core.model.simulate``; the reference is the run's exact event log through
``half_cycles_from_events`` (and, for the summary, the exact limit cycle, the describing
function and eq. 4's dead band). Tolerances: exact events 1e-12; samples at 500 Hz with
velocities Δ 1e-8, T/2 1e-6 s; positions only Δ 1e-6, T/2 one sample.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
import json
import math
import os
from pathlib import Path
import pty
import re
import select
import subprocess
import sys
import time
from typing import Any

from analyze_samples import (
    jittered_times,
    model_metadata,
    STEP,
    write_float_topics,
    write_foreign_layout,
    write_recording,
    write_rosbags,
)
from cli_run import run_cli
import numpy as np
import pytest

from servo_backlash.core.halfcycles.halfcycle import half_cycles_from_events, HalfCycle
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import (
    Coupling,
    Event,
    EventKind,
    MotorMode,
    PlantState,
)
from servo_backlash.core.model.simulate import simulate, simulate_at, SimulationResult
from servo_backlash.core.theory.describing import describing_limit_cycles
from servo_backlash.core.theory.limit_cycle import exact_limit_cycles

REPO = Path(__file__).resolve().parents[2]
EXACT = 1e-12
RATE = 500.0
DURATION = 20.0
LEAD_S = 0.5  # write_recording: the file's log axis is the core's time + 0.5 s
ROW_KEYS = {'t_start', 't_end', 'amplitude', 'decrement', 'half_period', 'predicted_decrement',
            'predicted_half_period', 'input_angle', 'outcome'}
SUMMARY_KEYS = {'source', 'params', 'half_cycle_count', 'sustained_oscillation', 'limit_cycle',
                'rest', 'file', 'truncated', 'reason', 'observe', 'input_source',
                'final_input', 'rejected_inputs', 'time_source', 'sample_count', 'noise',
                'warnings', 'rests', 'parameter_sets', 'first_sample_time', 'left_out'}

RING = PlantParams(4.0, 1.0, 0.0, 1.0)  # Fig. 12a, C/α = 0
FRICTION = PlantParams(4.0, 1.0, 2.5, 1.0)  # Fig. 12a, C/α = 2.5
DAMPED = PlantParams(10.0, 1.0, 3.0, 1.0)  # K = 10, C/α = 3: rings, then sticks
LIMIT = PlantParams(10.0, 1.0, 0.0, 1.0)  # the describing-function section's K = 10 case


@dataclass(frozen=True)
class Outcome:
    code: int
    out: str
    err: str

    def one_error_line(self, code: int = 2) -> str:
        """The run failed with ``code`` and one line on stderr, nothing on stdout."""
        assert self.code == code, (self.code, self.out, self.err)
        assert self.out == ''
        assert self.err.endswith('\n') and self.err.count('\n') == 1, self.err
        assert self.err.startswith('servo-backlash: error: ')
        return self.err

    def json_error(self, code: int = 2) -> str:
        """``--json`` run that failed: one error line on stderr and, on stdout, exactly one
        JSON document whose 'error' is that line's message."""
        assert self.code == code, (self.code, self.out, self.err)
        assert self.err.endswith('\n') and self.err.count('\n') == 1, self.err
        assert self.err.startswith('servo-backlash: error: ')
        assert self.out.endswith('\n') and self.out.count('\n') == 1, self.out
        doc = json.loads(self.out)
        assert doc == {'error': self.err.removeprefix('servo-backlash: error: ').rstrip('\n'),
                       'half_cycles': [], 'summary': None}
        return self.err


def run(capsys: pytest.CaptureFixture[str], *argv: object) -> Outcome:
    """``servo-backlash analyze ARGV`` in this process (argparse's exits included)."""
    return Outcome(*run_cli(capsys, ['analyze', *argv]))


def run_json(capsys: pytest.CaptureFixture[str], *argv: object) -> dict[str, Any]:
    """``analyze ARGV --json``: exit 0, stderr empty, exactly one JSON object on one line."""
    outcome = run(capsys, *argv, '--json')
    assert outcome.code == 0, outcome.err
    assert outcome.err == ''
    assert outcome.out.endswith('\n') and outcome.out.count('\n') == 1
    doc = json.loads(outcome.out)
    assert set(doc) == {'half_cycles', 'summary', 'unit'} and doc['unit'] == 'rad'
    assert set(doc['summary']) == SUMMARY_KEYS
    assert all(set(row) == ROW_KEYS for row in doc['half_cycles'])
    return doc


def model_flags(params: PlantParams) -> list[str]:
    return ['--gain', repr(params.velocity_constant), '--time-constant',
            repr(params.motor_time_constant), '--friction', repr(params.coulomb_friction),
            '--backlash', repr(params.backlash_half_width)]


def step_run(params: PlantParams, duration: float = DURATION, rate: float = RATE
             ) -> SimulationResult:
    return simulate(params, [0.0], [STEP], duration, rate)


def exact_half_cycles(result: SimulationResult) -> list[HalfCycle]:
    return half_cycles_from_events(result.events, result.params.backlash_half_width)


def stick_time(result: SimulationResult) -> float:
    sticks = [event.time for event in result.events if event.kind is EventKind.STICK]
    assert sticks, 'the run never stuck'
    return sticks[-1]


@pytest.fixture(scope='module')
def runs() -> dict[str, SimulationResult]:
    return {name: step_run(params) for name, params in (
        ('ring', RING), ('friction', FRICTION), ('damped', DAMPED))}


@pytest.fixture(scope='module')
def limit_file(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, SimulationResult]:
    """K = 10, C = 0: 150 s at 200 Hz (rosbags, with velocities): a sustained oscillation."""
    result = step_run(LIMIT, 150.0, 200.0)
    return write_rosbags(tmp_path_factory.mktemp('limit') / 'bag', result), result


@pytest.fixture(scope='module')
def ours(tmp_path_factory: pytest.TempPathFactory,
         runs: dict[str, SimulationResult]) -> dict[str, Path]:
    """Our recordings (events + samples, namespaced /servo, model metadata) of each run."""
    folder = tmp_path_factory.mktemp('ours')
    return {name: write_recording(folder / f'{name}.mcap', result, lead_s=LEAD_S,
                                  metadata=model_metadata(result.params), chunk_size=32_768)
            for name, result in runs.items()}


@pytest.fixture(scope='module')
def foreign(tmp_path_factory: pytest.TempPathFactory,
            runs: dict[str, SimulationResult]) -> Path:
    """The friction run written by rosbags with velocities (no metadata)."""
    return write_rosbags(tmp_path_factory.mktemp('foreign') / 'bag', runs['friction'])


ROSBAGS_ARGS = ['--joint-topic', '/rig/state', '--joint-names', 'motor_joint', 'output_joint',
                '--input-topic', '/rig/command']
FLOAT_ARGS = ['--motor-topic', '/bench/motor_angle', '--load-topic', '/bench/load_angle',
              '--input-topic', '/bench/setpoint']


def write_foreign(writer: str, folder: Path, result: SimulationResult) -> tuple[Path, list[str]]:
    if writer == 'rosbags-velocity':
        return write_rosbags(folder / 'bag', result), ROSBAGS_ARGS
    if writer == 'rosbags-positions':
        return write_rosbags(folder / 'bag', result, velocity=False), ROSBAGS_ARGS
    return write_float_topics(folder / 'float.mcap', result), FLOAT_ARGS


def assert_same_half_cycles(rows: list[dict[str, Any]], exact: list[HalfCycle], *,
                            decrement: float, time: float, offset: float = 0.0,
                            amplitude: float | None = None,
                            stop_time: float | None = None) -> None:
    """Row by row within the tolerances; ``amplitude`` (φ) defaults to Δ's tolerance and
    ``stop_time`` (the end of a half cycle that sticks) to the time tolerance."""
    assert len(rows) == len(exact) > 0
    for row, cycle in zip(rows, exact, strict=True):
        end = time if stop_time is None or not cycle.final else stop_time
        assert row['t_start'] == pytest.approx(cycle.t_start + offset, abs=time)
        assert row['t_end'] == pytest.approx(cycle.t_end + offset, abs=end)
        assert row['half_period'] == pytest.approx(cycle.half_period, abs=end)
        assert row['decrement'] == pytest.approx(cycle.decrement, abs=decrement)
        assert row['amplitude'] == pytest.approx(
            cycle.amplitude, abs=decrement if amplitude is None else amplitude)
        assert row['input_angle'] == cycle.input_angle


# --- samples from foreign writers ------------------------------------------------------------

@pytest.mark.parametrize('writer', ['rosbags-velocity', 'rosbags-positions', 'mcap_ros2-float64'])
@pytest.mark.parametrize('case', ['ring', 'friction'])
def test_foreign_samples_give_the_core_half_cycles(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, runs: dict[str, SimulationResult],
        writer: str, case: str) -> None:
    result = runs[case]
    path, topic_args = write_foreign(writer, tmp_path, result)
    doc = run_json(capsys, path, *topic_args, *model_flags(result.params))
    exact = exact_half_cycles(result)
    if writer == 'rosbags-velocity':
        assert_same_half_cycles(doc['half_cycles'], exact, decrement=1e-8, time=1e-6)
    else:
        # φ from the parabola through three samples about a kinked peak: 1e-5
        assert_same_half_cycles(doc['half_cycles'], exact, decrement=1e-6, time=1.0 / RATE,
                                amplitude=1e-5)
    summary = doc['summary']
    assert summary['source'] == 'samples'
    assert summary['params'] == result.params.as_dict()
    assert summary['half_cycle_count'] == len(exact)
    assert summary['truncated'] is False
    # The closed form of eq. (28) is exact for this model: for the measured φ it gives Δ, T/2.
    for row, cycle in zip(doc['half_cycles'], exact, strict=True):
        assert row['outcome'] in {'oscillates', 'sticks', 'no_overshoot'}
        if row['outcome'] == 'oscillates':
            assert row['predicted_decrement'] == pytest.approx(cycle.decrement, abs=1e-5)
            assert row['predicted_half_period'] == pytest.approx(cycle.half_period, abs=1e-4)


def test_sustained_oscillation_matches_the_exact_limit_cycle(
        capsys: pytest.CaptureFixture[str], limit_file: tuple[Path, SimulationResult]) -> None:
    path, result = limit_file
    doc = run_json(capsys, path, *ROSBAGS_ARGS, *model_flags(LIMIT))
    summary = doc['summary']
    assert summary['sustained_oscillation'] is True and summary['rest'] is None
    cycle = summary['limit_cycle']
    exact = next(c for c in exact_limit_cycles(LIMIT).cycles if c.stable)
    df = next(c for c in describing_limit_cycles(LIMIT).cycles if c.stable)
    # The simulation's own last peaks |θm - θi| (independent of the fixed-point solver).
    peaks = [abs(e.state.motor_angle - STEP) for e in result.events
             if e.kind is EventKind.REVERSAL][-4:]
    assert cycle['amplitude'] == pytest.approx(float(np.mean(peaks)), rel=1e-6)
    assert cycle['amplitude'] == pytest.approx(exact.motor_amplitude, rel=1e-6)
    assert cycle['half_period'] == pytest.approx(exact.half_period, abs=1e-5)
    assert cycle['exact_amplitude'] == pytest.approx(exact.motor_amplitude, rel=EXACT)
    assert cycle['exact_half_period'] == pytest.approx(exact.half_period, rel=EXACT)
    assert cycle['df_amplitude'] == pytest.approx(df.motor_amplitude, rel=EXACT)
    assert cycle['df_half_period'] == pytest.approx(math.pi / df.frequency, rel=EXACT)
    assert abs(cycle['df_amplitude'] / cycle['amplitude'] - 1.0) > 0.01  # the DF is approximate
    rows = doc['half_cycles']
    assert len(rows) == len(exact_half_cycles(result))
    assert all(row['decrement'] == pytest.approx(1.0, abs=1e-6) for row in rows[-10:])

    table = run(capsys, path, *ROSBAGS_ARGS, *model_flags(LIMIT))
    assert table.code == 0 and table.err == ''
    assert (f"sustained oscillation: amplitude {cycle['amplitude']:.5f} rad, T/2 "
            f"{cycle['half_period']:.5f} s; exact limit cycle {exact.motor_amplitude:.5f} rad"
            in table.out)


@pytest.mark.parametrize('case', ['friction', 'damped'])
def test_friction_run_rests_inside_the_dead_band(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, runs: dict[str, SimulationResult],
        case: str) -> None:
    result = runs[case]
    params = result.params
    doc = run_json(capsys, write_rosbags(tmp_path / 'bag', result), *ROSBAGS_ARGS,
                   *model_flags(params))
    rest = doc['summary']['rest']
    assert doc['summary']['limit_cycle'] is None
    assert rest['within_dead_band'] is True
    assert rest['dead_band'] == params.coulomb_friction / params.velocity_constant
    assert abs(rest['steady_state_error']) <= params.coulomb_friction / params.velocity_constant
    assert rest['motor_angle'] == result.final.motor_angle
    assert rest['load_angle'] == result.final.load_angle
    assert rest['input_angle'] == STEP
    assert rest['steady_state_error'] == STEP - result.final.load_angle
    assert rest['time'] == pytest.approx(stick_time(result), abs=1.0 / RATE)


@pytest.mark.parametrize('case', [
    'friction',
    'damped',
])
def test_stop_time_from_velocities(
        capsys: pytest.CaptureFixture[str], ours: dict[str, Path],
        runs: dict[str, SimulationResult], case: str) -> None:
    """500 Hz with velocities: the final stop (the end of the last half cycle, the rest time)
    within the T/2 tolerance of 1e-6 s."""
    result = runs[case]
    doc = run_json(capsys, ours[case], '--source', 'samples')
    stop = stick_time(result) + LEAD_S
    assert doc['half_cycles'][-1]['t_end'] == pytest.approx(stop, abs=1e-6)
    assert doc['summary']['rest']['time'] == pytest.approx(stop, abs=1e-6)


# --- our recordings with exact events ----------------------------------------------------------

@pytest.mark.parametrize('case', ['ring', 'friction', 'damped'])
def test_recorded_events_give_the_exact_half_cycles(
        capsys: pytest.CaptureFixture[str], runs: dict[str, SimulationResult],
        ours: dict[str, Path], case: str) -> None:
    result = runs[case]
    doc = run_json(capsys, ours[case])  # namespaced topics and the model found without flags
    summary = doc['summary']
    assert summary['source'] == 'events'
    assert summary['params'] == result.params.as_dict()
    exact = exact_half_cycles(result)
    assert_same_half_cycles(doc['half_cycles'], exact, decrement=EXACT, time=EXACT,
                            offset=LEAD_S)
    for row in doc['half_cycles']:
        if row['outcome'] == 'oscillates':  # eq. (28) and eqs. (21)-(25) are exact
            assert row['predicted_decrement'] == pytest.approx(row['decrement'], abs=EXACT)
            assert row['predicted_half_period'] == pytest.approx(row['half_period'], abs=EXACT)
    if result.params.coulomb_friction > 0.0:
        assert summary['rest']['time'] == pytest.approx(stick_time(result) + LEAD_S, abs=EXACT)
        assert summary['rest']['within_dead_band'] is True

    samples = run_json(capsys, ours[case], '--source', 'samples')
    assert samples['summary']['source'] == 'samples'
    assert_same_half_cycles(samples['half_cycles'], exact, decrement=1e-8, time=1e-6,
                            offset=LEAD_S, stop_time=1.0 / RATE)  # see the stop-time test


def test_window_of_events(capsys: pytest.CaptureFixture[str], runs: dict[str, SimulationResult],
                          ours: dict[str, Path]) -> None:
    start, end = 4.0, 12.0  # log time: core time + LEAD_S
    inside = [c for c in exact_half_cycles(runs['ring'])
              if start <= c.t_start + LEAD_S and c.t_end + LEAD_S < end]
    doc = run_json(capsys, ours['ring'], '--start', start, '--end', end)
    assert 2 <= len(inside) < len(exact_half_cycles(runs['ring']))
    assert_same_half_cycles(doc['half_cycles'], inside, decrement=EXACT, time=EXACT,
                            offset=LEAD_S)


def test_window_of_samples_keeps_the_input_set_before_it(
        capsys: pytest.CaptureFixture[str], limit_file: tuple[Path, SimulationResult]) -> None:
    """The step came at t = 0, long before --start: φ and Δ are still about θi = 10."""
    path, result = limit_file
    start, end, sample = 100.0, 110.0, 1.0 / 200.0
    inside = [c for c in exact_half_cycles(result)
              if start + sample < c.t_start and c.t_end < end - sample]
    doc = run_json(capsys, path, *ROSBAGS_ARGS, *model_flags(LIMIT), '--start', start,
                   '--end', end)
    rows = [row for row in doc['half_cycles']
            if start + sample < row['t_start'] and row['t_end'] < end - sample]
    assert len(inside) >= 6
    assert_same_half_cycles(rows, inside, decrement=1e-7, time=1e-5)
    assert all(start <= row['t_start'] and row['t_end'] < end for row in doc['half_cycles'])


def test_window_after_the_file_is_one_line_exit_1(
        capsys: pytest.CaptureFixture[str], ours: dict[str, Path]) -> None:
    """A window after the last sample: nothing to analyze."""
    err = run(capsys, ours['friction'], '--start', 30, '--end', 31).one_error_line(code=1)
    assert 'no half cycle' in err and '30' in err


def test_window_without_half_cycle_reports_the_rest(
        capsys: pytest.CaptureFixture[str], ours: dict[str, Path],
        runs: dict[str, SimulationResult]) -> None:
    """The friction run stops at 5.7 s: a window after it holds no half cycle but the rest,
    at the run's final angles, inside the dead band: a result, exit 0."""
    summary = run_json(capsys, ours['friction'], '--start', 15)['summary']
    final = runs['friction'].final
    assert summary['half_cycle_count'] == 0 and summary['reason'] is None
    assert [(r['motor_angle'], r['load_angle'], r['within_dead_band'])
            for r in summary['rests']] == [(final.motor_angle, final.load_angle, True)]


def test_window_in_motion_without_half_cycle_is_one_line_exit_1(
        capsys: pytest.CaptureFixture[str], ours: dict[str, Path]) -> None:
    """A window inside the ringing run's first swing: no half cycle, no rest."""
    err = run(capsys, ours['ring'], '--source', 'samples', '--start', 1.6, '--end', 2.4
              ).one_error_line(code=1)
    assert 'no half cycle' in err and '1.6' in err


def test_run_without_half_cycle_reports_its_rest(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """K = 2, C/α = 4 (Fig. 12b): the first overshoot already sticks: no half cycle, and
    the rest is the result (exit 0)."""
    result = step_run(PlantParams(2.0, 1.0, 4.0, 1.0))
    assert not exact_half_cycles(result)
    path = write_rosbags(tmp_path / 'bag', result)
    outcome = run(capsys, path, *ROSBAGS_ARGS, *model_flags(result.params))
    assert outcome.code == 0 and outcome.err == ''
    lines = outcome.out.splitlines()
    assert lines[0] == '0 half cycles (from samples)'
    assert lines[-1].startswith('at rest from t = ') and 'inside the dead band' in lines[-1]


def test_start_after_end_is_refused(capsys: pytest.CaptureFixture[str],
                                    ours: dict[str, Path]) -> None:
    err = run(capsys, ours['ring'], '--start', 5, '--end', 2).one_error_line()
    assert '--start' in err and '--end' in err


# --- the model: metadata or flags --------------------------------------------------------------

def test_model_from_metadata_and_flags_override_it(
        capsys: pytest.CaptureFixture[str], ours: dict[str, Path]) -> None:
    stored = run_json(capsys, ours['friction'])
    assert stored['summary']['params'] == FRICTION.as_dict()
    overridden = run_json(capsys, ours['friction'], '--friction', 1.0)
    assert overridden['summary']['params'] == {**FRICTION.as_dict(), 'coulomb_friction': 1.0}
    assert overridden['summary']['rest']['dead_band'] == 1.0 / FRICTION.velocity_constant
    first = overridden['half_cycles'][0]
    assert first['decrement'] == stored['half_cycles'][0]['decrement']  # measured: unchanged
    assert abs(first['predicted_decrement'] - first['decrement']) > 1e-3  # wrong model now


def test_foreign_file_with_metadata_needs_no_flags(
        capsys: pytest.CaptureFixture[str], tmp_path: Path,
        runs: dict[str, SimulationResult]) -> None:
    path = write_float_topics(tmp_path / 'm.mcap', runs['friction'],
                              metadata=model_metadata(FRICTION))
    doc = run_json(capsys, path, *FLOAT_ARGS)
    assert doc['summary']['params'] == FRICTION.as_dict()
    partial = write_float_topics(tmp_path / 'p.mcap', runs['friction'], metadata={
        'servo_backlash': {'velocity_constant': '4.0', 'coulomb_friction': '2.5'}})
    err = run(capsys, partial, *FLOAT_ARGS).one_error_line()
    assert err.endswith('pass --time-constant, --backlash\n')
    doc = run_json(capsys, partial, *FLOAT_ARGS, '--time-constant', 1, '--backlash', 1)
    assert doc['summary']['params'] == FRICTION.as_dict()


@pytest.mark.parametrize(('given', 'named'), [
    ([], ['--gain', '--time-constant', '--friction', '--backlash']),
    (['--gain', '4'], ['--time-constant', '--friction', '--backlash']),
    (['--friction', '0', '--backlash', '1'], ['--gain', '--time-constant']),
])
def test_missing_model_names_the_flags(capsys: pytest.CaptureFixture[str], foreign: Path,
                                       given: list[str], named: list[str]) -> None:
    err = run(capsys, foreign, *ROSBAGS_ARGS, *given).one_error_line()
    assert 'no servo_backlash metadata' in err
    assert err.endswith(f'pass {", ".join(named)}\n')


@pytest.mark.parametrize(('value', 'match'), [
    ('fast', "velocity_constant = 'fast' is not a number; pass --gain"),
    ('nan', 'must be finite'),
    ('-4', 'must be > 0'),
])
def test_bad_metadata_is_one_line(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                  runs: dict[str, SimulationResult], value: str,
                                  match: str) -> None:
    metadata = model_metadata(FRICTION)
    metadata['servo_backlash']['velocity_constant'] = value
    path = write_float_topics(tmp_path / 'bad.mcap', runs['friction'], metadata=metadata)
    assert match in run(capsys, path, *FLOAT_ARGS).one_error_line()
    assert run_json(capsys, path, *FLOAT_ARGS, '--gain', 4)['summary']['params'] == (
        FRICTION.as_dict())


# --- bad files ---------------------------------------------------------------------------------

def make_bad_file(kind: str, tmp_path: Path) -> Path:
    path = tmp_path / f'{kind}.mcap'
    if kind == 'garbage':
        path.write_bytes(np.random.default_rng(3).bytes(5000))
    elif kind == 'text':
        path.write_text('t,motor,load\n0,0,0\n')
    elif kind == 'empty':
        path.write_bytes(b'')
    elif kind == 'magic_then_garbage':
        path.write_bytes(b'\x89MCAP0\r\n' + np.random.default_rng(4).bytes(3000))
    elif kind == 'directory':
        path.mkdir()
    elif kind == 'device':
        return Path('/dev/null')
    return path


@pytest.mark.parametrize(('kind', 'match'), [
    ('garbage', 'is not an MCAP file'),
    ('text', 'is not an MCAP file'),
    ('empty', 'is empty (0 bytes)'),
    ('magic_then_garbage', 'truncated'),
    ('directory', 'is a directory'),
    ('missing', 'no such file'),
    ('device', 'is a character device, not a regular file'),
])
def test_bad_file_is_one_line(capsys: pytest.CaptureFixture[str], tmp_path: Path, kind: str,
                              match: str) -> None:
    path = make_bad_file(kind, tmp_path)
    err = run(capsys, path, *model_flags(RING)).one_error_line()
    assert match in err and str(path) in err


def cut(source: Path, fraction: float, destination: Path) -> Path:
    data = source.read_bytes()
    destination.write_bytes(data[:int(len(data) * fraction)])
    return destination


@pytest.mark.parametrize('writer', ['ours', 'rosbags'])
def test_truncated_file_is_analysed_as_far_as_readable(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, ours: dict[str, Path],
        limit_file: tuple[Path, SimulationResult], writer: str) -> None:
    source, argv = (ours['ring'], []) if writer == 'ours' else (
        limit_file[0], [*ROSBAGS_ARGS, *model_flags(LIMIT)])
    whole = run_json(capsys, source, *argv)
    outcome = run(capsys, cut(source, 0.6, tmp_path / 'cut.mcap'), *argv, '--json')
    assert outcome.code == 2
    assert outcome.err.count('\n') == 1 and outcome.err.startswith('servo-backlash: warning: ')
    assert 'truncated' in outcome.err
    doc = json.loads(outcome.out)
    assert doc['summary']['truncated'] is True
    rows = doc['half_cycles']
    assert 0 < len(rows) < len(whole['half_cycles'])
    assert rows == whole['half_cycles'][:len(rows)]  # the readable part, unchanged


def test_file_cut_before_any_message_is_one_line(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, ours: dict[str, Path]) -> None:
    err = run(capsys, cut(ours['ring'], 0.001, tmp_path / 'stub.mcap')).one_error_line()
    assert 'truncated' in err


def test_file_cut_before_the_first_half_cycle_is_one_line_exit_2(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, ours: dict[str, Path]) -> None:
    """Samples are readable but end before the first half cycle closes (3.4 s)."""
    err = run(capsys, cut(ours['ring'], 0.08, tmp_path / 'short.mcap')).one_error_line()
    assert 'no half cycle' in err and 'the file is truncated' in err
    read = int(err.split(' samples read')[0].rsplit('(', 1)[1])
    assert 0 < read < 3.4 * RATE


@pytest.mark.parametrize(('args', 'match'), [
    (['--source', 'events'], 'no events topic; topics: /rig/command, /rig/state'),
    (['--source', 'events', '--events-topic', '/rig/command'],
     'topic /rig/command has type std_msgs/msg/Float64, expected '
     'diagnostic_msgs/msg/DiagnosticStatus'),
])
def test_events_source_without_events_is_one_line(
        capsys: pytest.CaptureFixture[str], foreign: Path, args: list[str],
        match: str) -> None:
    err = run(capsys, foreign, *ROSBAGS_ARGS, *model_flags(FRICTION), *args).one_error_line()
    assert match in err


def test_missing_topic_lists_the_topics_there(
        capsys: pytest.CaptureFixture[str], foreign: Path) -> None:
    err = run(capsys, foreign, *model_flags(FRICTION)).one_error_line()
    assert "topic 'joint_states' not found" in err
    assert '/rig/command (std_msgs/msg/Float64), /rig/state (sensor_msgs/msg/JointState)' in err
    err = run(capsys, foreign, *ROSBAGS_ARGS[:5], '--input-topic', '/rig/setpoint',
              *model_flags(FRICTION)).one_error_line()
    assert "topic '/rig/setpoint' not found" in err and '/rig/state' in err


@pytest.mark.parametrize(('args', 'match'), [
    (['--joint-topic', '/rig/command'],
     'topic /rig/command has type std_msgs/msg/Float64, expected sensor_msgs/msg/JointState'),
    (['--joint-topic', '/rig/state', '--input-topic', '/rig/state'],
     'topic /rig/state has type sensor_msgs/msg/JointState, expected std_msgs/msg/Float64'),
    (['--motor-topic', '/rig/state', '--load-topic', '/rig/command'],
     'topic /rig/state has type sensor_msgs/msg/JointState, expected std_msgs/msg/Float64'),
    (['--joint-topic', '/rig/state', '--input-topic', '/rig/command'],
     "no joint 'motor'"),
])
def test_wrong_type_or_joint_is_one_line(capsys: pytest.CaptureFixture[str], foreign: Path,
                                         args: list[str], match: str) -> None:
    assert match in run(capsys, foreign, *args, *model_flags(FRICTION)).one_error_line()


def test_ambiguous_namespaces_are_named(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                        runs: dict[str, SimulationResult]) -> None:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from servo_backlash.recording.writer import McapRecorder

    path = tmp_path / 'two.mcap'
    data = bytes(serialize_message(JointState(name=['motor', 'load'], position=[0.0, 0.0])))
    with McapRecorder(path, fsync=False) as recorder:
        for namespace in ('/left', '/right'):
            recorder.add_channel(f'{namespace}/joint_states', 'sensor_msgs/msg/JointState')
            recorder.write(f'{namespace}/joint_states', data, 1_000_000_000)
    err = run(capsys, path, *model_flags(RING)).one_error_line()
    assert 'ambiguous' in err and '/left/joint_states, /right/joint_states' in err
    chosen = run(capsys, path, '--joint-topic', '/left/joint_states', *model_flags(RING))
    assert chosen.code == 1  # one sample: neither a half cycle nor a rest
    warning, error = chosen.err.splitlines()
    assert 'no half cycle' in error and 'θi is taken as 0 rad' in warning


# --- outputs -----------------------------------------------------------------------------------

@pytest.mark.parametrize('case', ['ring', 'friction'])
def test_table_lists_every_half_cycle(capsys: pytest.CaptureFixture[str],
                                      runs: dict[str, SimulationResult],
                                      ours: dict[str, Path], case: str) -> None:
    doc = run_json(capsys, ours[case])
    table = run(capsys, ours[case])
    assert table.code == 0 and table.err == ''
    lines = table.out.splitlines()
    assert lines[0].split() == ['t_start', '[s]', 'phi-1', 'Δ', 'meas', 'Δ', 'eq.28', 'T/2',
                                'meas', 'T/2', 'pred', 'θi', '[rad]']
    rows = doc['half_cycles']
    for line, row in zip(lines[1:1 + len(rows)], rows, strict=True):
        assert [float(v) for v in line.split()] == pytest.approx([
            row['t_start'], row['amplitude'] - 1.0, row['decrement'],
            row['predicted_decrement'], row['half_period'], row['predicted_half_period'],
            STEP], abs=1e-4)
    assert lines[1 + len(rows)] == f'{len(rows)} half cycles (from events)'
    assert lines[2 + len(rows)] == 'no sustained oscillation'
    final, params = runs[case].final, runs[case].params
    if params.coulomb_friction == 0.0:
        assert len(lines) == 3 + len(rows)
    else:
        assert len(lines) == 4 + len(rows)
        assert lines[-1] == (
            f'at rest from t = {stick_time(runs[case]) + LEAD_S:.4f} s: motor '
            f'{final.motor_angle:.6f} rad, load {final.load_angle:.6f} rad; θi {STEP:.6g} rad, '
            'steady-state error '
            f'{STEP - final.load_angle:.6f} rad, inside the dead band C/K = '
            f'{params.coulomb_friction / params.velocity_constant:.6f} rad')


def test_csv_and_plot_are_written(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                  ours: dict[str, Path]) -> None:
    from PIL import Image

    table_csv, plot = tmp_path / 'cycles.csv', tmp_path / 'replay.png'
    doc = run_json(capsys, ours['friction'])
    outcome = run(capsys, ours['friction'], '--csv', table_csv, '--plot', plot, '--quiet')
    assert (outcome.code, outcome.out, outcome.err) == (0, '', '')
    with table_csv.open(newline='') as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == len(doc['half_cycles']) == 2
    for row, expected in zip(rows, doc['half_cycles'], strict=True):
        assert set(row) == ROW_KEYS
        assert row['outcome'] == expected['outcome']
        for key in ROW_KEYS - {'outcome'}:
            assert float(row[key]) == expected[key]
    with Image.open(plot) as image:
        image.load()
        assert image.format == 'PNG' and image.size == (990, 770)
        pixels = np.asarray(image.convert('L'))
    assert pixels.min() < 100 and pixels.max() > 200  # drawn, not blank
    assert 20_000 < plot.stat().st_size < 2_000_000


@pytest.mark.parametrize('existing', ['csv', 'plot'])
def test_outputs_never_overwrite(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                 ours: dict[str, Path], existing: str) -> None:
    outputs = {'csv': tmp_path / 'cycles.csv', 'plot': tmp_path / 'replay.png'}
    outputs[existing].write_text('keep me')
    err = run(capsys, ours['ring'], '--csv', outputs['csv'], '--plot',
              outputs['plot']).one_error_line()
    assert f'{outputs[existing]} exists' in err
    assert outputs[existing].read_text() == 'keep me'
    other = outputs['plot' if existing == 'csv' else 'csv']
    assert not other.exists()


@pytest.mark.parametrize(('plot', 'csv_name', 'match'), [
    ('replay', None, r'--plot .*replay: the file name must end in one of .*\.pdf.*\.png'),
    ('replay.xyz', None, r'--plot .*replay\.xyz: the file name must end in one of'),
    ('same.png', 'same.png', r'--csv and --plot name the same file .*same\.png'),
])
def test_bad_plot_names_are_refused_before_any_output(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, ours: dict[str, Path],
        plot: str, csv_name: str | None, match: str) -> None:
    """(matplotlib would add .png to a name without a suffix, past the overwrite check.)"""
    (tmp_path / 'replay.png').write_text('keep me')
    extra = ['--csv', tmp_path / csv_name] if csv_name else []
    outcome = run(capsys, ours['ring'], '--plot', tmp_path / plot, *extra, '--json')
    err = outcome.json_error()
    assert re.search(match, err), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ['replay.png']
    assert (tmp_path / 'replay.png').read_text() == 'keep me'


def test_plot_formats_by_suffix(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                ours: dict[str, Path]) -> None:
    """Any suffix matplotlib writes on its own (not pgf: that needs LaTeX)."""
    from servo_backlash.plotting.run_analysis import plot_formats

    assert {'png', 'svg', 'pdf'} <= plot_formats() and 'pgf' not in plot_formats()
    plot = tmp_path / 'replay.svg'
    assert run(capsys, ours['ring'], '--plot', plot, '--quiet').code == 0
    assert plot.read_text().lstrip().startswith('<?xml')
    assert [p.name for p in tmp_path.iterdir()] == ['replay.svg']


def test_unwritable_plot_is_one_line(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                     ours: dict[str, Path]) -> None:
    err = run(capsys, ours['ring'], '--plot', tmp_path / 'no' / 'such' / 'dir.png',
              '--quiet').one_error_line()
    assert 'cannot write' in err


def _cli(argv: list[str], stderr: Any) -> subprocess.Popen[bytes]:
    env = {**os.environ, 'PYTHONPATH': str(REPO)}
    return subprocess.Popen(
        [sys.executable, '-c', 'from servo_backlash.cli.main import entry_point; '
         'entry_point()', 'analyze', *argv], env=env, cwd=REPO, stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE, stderr=stderr)


def _run_on_pty(argv: list[str]) -> tuple[int, bytes]:
    """Run the CLI with stderr on a pseudo-terminal; (exit status, what reached the terminal)."""
    leader, follower = pty.openpty()
    try:
        process = _cli(argv, follower)
        os.close(follower)
        follower = -1
        seen = b''
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:
            ready, _, _ = select.select([leader], [], [], 0.2)
            if ready:
                try:
                    chunk = os.read(leader, 4096)
                except OSError:  # EIO: the child closed the terminal
                    break
                if not chunk:
                    break
                seen += chunk
            elif process.poll() is not None:
                break
        assert process.stdout is not None
        process.stdout.read()
        return process.wait(30), seen
    finally:
        os.close(leader)
        if follower >= 0:
            os.close(follower)


def test_progress_bar_only_on_a_terminal(ours: dict[str, Path]) -> None:
    path = str(ours['ring'])
    code, terminal = _run_on_pty([path])
    assert code == 0
    assert b'reading [' in terminal and b'100%' in terminal
    code, quiet = _run_on_pty([path, '--quiet'])
    assert code == 0 and b'reading [' not in quiet
    process = _cli([path], subprocess.PIPE)
    out, err = process.communicate(timeout=60)
    assert process.returncode == 0
    assert err == b'' and b'half cycles (from events)' in out


def test_model_from_a_recorded_plant_description(
        capsys: pytest.CaptureFixture[str], tmp_path: Path,
        runs: dict[str, SimulationResult]) -> None:
    """A recording without servo_backlash metadata (as `ros2 bag record` of our topics gives)
    takes the model from its plant_description message."""
    result = runs['friction']
    path = write_recording(tmp_path / 'bag.mcap', result, lead_s=LEAD_S)
    doc = run_json(capsys, path)
    assert doc['summary']['params'] == result.params.as_dict()
    other = run_json(capsys, path, '--friction', '0.5')  # a flag still wins
    assert other['summary']['params']['coulomb_friction'] == 0.5


# --- the input history the plant accepted (issue 13 §2) ---------------------------------------

def test_input_from_the_events_when_the_topic_lost_it(
        capsys: pytest.CaptureFixture[str], tmp_path: Path,
        runs: dict[str, SimulationResult]) -> None:
    """The recording missed the input_angle message; the plant's input_change event has it:
    the motor rests inside the dead band (not 'outside, error -10.2 rad')."""
    result = runs['friction']
    path = write_recording(tmp_path / 'r.mcap', result, inputs=(), lead_s=LEAD_S,
                           metadata=model_metadata(result.params))
    for source in ('auto', 'samples'):
        summary = run_json(capsys, path, '--source', source)['summary']
        assert summary['input_source'] == 'events'
        rest = summary['rest']
        assert rest['input_angle'] == STEP
        assert rest['steady_state_error'] == STEP - result.final.load_angle
        assert rest['within_dead_band'] is True


@pytest.mark.parametrize(('rejected', 'limit'), [(5000.0, '1000.0'), (math.nan, None),
                                                 (-math.inf, None)])
def test_a_rejected_topic_value_is_never_the_input(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, runs: dict[str, SimulationResult],
        rejected: float, limit: str | None) -> None:
    """No events: the topic's last value is one the plant refuses (beyond input_limit, NaN)."""
    result = runs['friction']
    metadata = model_metadata(result.params)
    if limit is not None:
        metadata['servo_backlash']['input_limit'] = limit
    path = write_recording(tmp_path / 'r.mcap', result, inputs=((0.0, STEP), (15.0, rejected)),
                           lead_s=LEAD_S, metadata=metadata, events=False)
    summary = run_json(capsys, path)['summary']
    assert summary['input_source'] == 'topic' and summary['rejected_inputs'] == 1
    assert summary['final_input'] == STEP
    assert summary['rest']['input_angle'] == STEP
    assert summary['rest']['within_dead_band'] is True


def with_reset(result: SimulationResult, at: float, rate: float = RATE) -> SimulationResult:
    """``result`` cut at ``at`` s, then a reset to the initial state (θi = 0) held to the
    end: the plant's reset service as the events record it."""
    from dataclasses import replace

    keep = result.t < at
    rest = PlantState(at, 0.0, 0.0, 0.0, 0.0, MotorMode.STUCK, Coupling.GAP)
    events = tuple(e for e in result.events if e.time < at) + (
        Event(at, EventKind.RESET, rest),)
    tail = np.arange(np.ceil(at * rate), result.t[-1] * rate + 1) / rate
    zeros = np.zeros(tail.size)
    return replace(
        result, t=np.concatenate([result.t[keep], tail]),
        motor_angle=np.concatenate([result.motor_angle[keep], zeros]),
        load_angle=np.concatenate([result.load_angle[keep], zeros]),
        motor_velocity=np.concatenate([result.motor_velocity[keep], zeros]), events=events)


def test_after_a_reset_the_summary_shows_the_reset_input(
        capsys: pytest.CaptureFixture[str], tmp_path: Path,
        runs: dict[str, SimulationResult]) -> None:
    from servo_backlash.plotting.run_analysis import _input_steps
    from servo_backlash.recording.analyze import analyze_recording

    result = with_reset(runs['friction'], 12.0)
    path = write_recording(tmp_path / 'r.mcap', result, lead_s=LEAD_S,
                           metadata=model_metadata(result.params))
    rest = run_json(capsys, path)['summary']['rest']
    assert rest['input_angle'] == 0.0 and rest['motor_angle'] == 0.0
    assert rest['time'] == pytest.approx(12.0 + LEAD_S, abs=1e-9)
    assert rest['steady_state_error'] == 0.0 and rest['within_dead_band'] is True
    recording = analyze_recording(path).recording
    steps_t, steps_v = _input_steps(recording.time, recording.input_time,
                                    recording.input_value, recording.initial_input)
    assert steps_v[-1] == 0.0 and steps_t[-2] == pytest.approx(12.0 + LEAD_S, abs=1e-9)
    assert STEP in steps_v  # the step before the reset is drawn too


# --- --json in every outcome -----------------------------------------------------------------

def test_json_without_half_cycle_is_one_document_with_the_rest(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """K = 2, C/α = 4 (Fig. 12b): no half cycle; exit 0 with the rest in the document, and
    the CSV (header only) and the plot are written."""
    result = step_run(PlantParams(2.0, 1.0, 4.0, 1.0))
    path = write_rosbags(tmp_path / 'bag', result)
    table_csv, plot = tmp_path / 'c.csv', tmp_path / 'p.png'
    outcome = run(capsys, path, *ROSBAGS_ARGS, *model_flags(result.params), '--json',
                  '--csv', table_csv, '--plot', plot)
    assert outcome.code == 0 and outcome.err == ''
    assert outcome.out.count('\n') == 1
    doc = json.loads(outcome.out)
    assert doc['half_cycles'] == []
    summary = doc['summary']
    assert summary['reason'] is None
    assert summary['rest']['within_dead_band'] is True
    with table_csv.open(newline='') as handle:
        reader = csv.DictReader(handle)
        assert list(reader) == [] and set(reader.fieldnames or ()) == ROW_KEYS
    assert plot.stat().st_size > 10_000


def test_json_error_is_one_document(capsys: pytest.CaptureFixture[str],
                                    tmp_path: Path) -> None:
    outcome = run(capsys, tmp_path / 'missing.mcap', *model_flags(RING), '--json')
    assert 'no such file' in outcome.json_error()


# --- foreign layouts (issue 14 §4) -------------------------------------------------------------

@pytest.fixture(scope='module')
def jittered_run() -> SimulationResult:
    """The friction case sampled exactly at 1 kHz instants jittered by ±0.2 ms."""
    return simulate_at(FRICTION, [0.0], [STEP], jittered_times(12.0, 1000.0))


def test_hardware_layout_reads_with_the_names_only(
        capsys: pytest.CaptureFixture[str], tmp_path: Path,
        jittered_run: SimulationResult) -> None:
    """Three joints, positions only, stamps with jitter, 2..8 ms transport delay (log order
    is not stamp order), namespaced joint_states, a Float64 input named setpoint."""
    path = tmp_path / 'hw.mcap'
    write_foreign_layout(path, jittered_run)
    doc = run_json(capsys, path, '--joint-names', 'j1_motor', 'j1', '--input-topic',
                   'setpoint', *model_flags(FRICTION))
    assert doc['summary']['time_source'] == 'stamp'
    assert_same_half_cycles(doc['half_cycles'], exact_half_cycles(jittered_run),
                            decrement=1e-5, time=1e-3, amplitude=1e-4)


def test_load_encoder_only(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                           jittered_run: SimulationResult) -> None:
    """``--joint-names - j1``: the half cycles of the load motion."""
    path = tmp_path / 'hw.mcap'
    write_foreign_layout(path, jittered_run)
    argv = [path, '--joint-names', '-', 'j1', '--input-topic', 'setpoint',
            *model_flags(FRICTION)]
    doc = run_json(capsys, *argv)
    assert doc['summary']['observe'] == 'load' and doc['half_cycles']
    assert doc['summary']['rest']['load_angle'] == jittered_run.final.load_angle


def test_no_joint_named_is_refused(capsys: pytest.CaptureFixture[str],
                                   ours: dict[str, Path]) -> None:
    err = run(capsys, ours['ring'], '--joint-names', '-', '-').one_error_line()
    assert 'name at least one' in err


# --- noisy, quantised hardware-like samples (issue 14 §2 through the replay pipeline) ----------

@pytest.mark.parametrize('seed', [0, 1, 2])
@pytest.mark.parametrize('observe', ['motor', 'load'])
def test_noisy_encoder_recording_gives_the_exact_half_cycles(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, seed: int, observe: str) -> None:
    """12-bit encoder, σ = 0.3 mrad, 1 kHz ±0.2 ms stamps, 2..8 ms transport delay, three
    joints, positions only: the half cycles of the same run's exact events (issue 14's
    α = 1 targets: t_start 2 ms, Δ 5e-4, T/2 2 ms; the load alone: the count and Δ), and a
    rest inside the dead band."""
    from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT

    result = simulate_at(FRICTION, [0.0], [STEP], jittered_times(12.0, 1000.0, seed=seed),
                         encoder=Encoder(TWELVE_BIT, 3e-4, seed))
    path = tmp_path / 'noisy.mcap'
    write_foreign_layout(path, result, seed=seed)
    names = ['j1_motor', 'j1'] if observe == 'motor' else ['-', 'j1']
    doc = run_json(capsys, path, '--joint-names', *names, '--input-topic', 'setpoint',
                   *model_flags(FRICTION))
    exact = exact_half_cycles(result)
    rows = doc['half_cycles']
    assert doc['summary']['observe'] == observe
    noise = doc['summary']['noise']
    assert noise['quantum'] == pytest.approx(TWELVE_BIT, rel=1e-6)
    assert noise['sigma'] == pytest.approx(3e-4, rel=0.25)
    if observe == 'motor':
        assert_same_half_cycles(rows, exact, decrement=5e-4, time=2e-3, amplitude=5e-4,
                                stop_time=2e-3)
    else:
        assert len(rows) == len(exact)
        for row, cycle in zip(rows, exact, strict=True):
            assert row['decrement'] == pytest.approx(cycle.decrement, abs=1e-3)
    rest = doc['summary']['rest']
    assert rest is not None and rest['within_dead_band'] is True
    assert rest['load_angle'] == pytest.approx(result.final.load_angle, abs=TWELVE_BIT + 2e-3)
    assert rest['time'] == pytest.approx(stick_time(result), abs=0.05)


def test_noise_level_is_passed_to_the_detector(
        capsys: pytest.CaptureFixture[str], tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    """``--noise-level S`` reaches HalfCycleAnalyzer(noise_level=S); absent, None."""
    from servo_backlash.core.halfcycles import run_analysis

    result = simulate_at(FRICTION, [0.0], [STEP], jittered_times(8.0, 500.0))
    path = tmp_path / 'hw.mcap'
    write_foreign_layout(path, result)
    seen: list[object] = []
    real = run_analysis.HalfCycleAnalyzer

    def spy(*args: Any, **kwargs: Any) -> Any:
        seen.append(kwargs.get('noise_level', 'absent'))
        return real(*args, **kwargs)

    monkeypatch.setattr(run_analysis, 'HalfCycleAnalyzer', spy)
    argv = [path, '--joint-names', 'j1_motor', 'j1', '--input-topic', 'setpoint',
            *model_flags(FRICTION)]
    run_json(capsys, *argv, '--noise-level', '0.002')
    run_json(capsys, *argv)
    assert seen == [0.002, None]


def test_window_after_the_last_event_rests_by_the_samples(
        capsys: pytest.CaptureFixture[str], ours: dict[str, Path],
        runs: dict[str, SimulationResult]) -> None:
    """The friction run sticks at 5.7 s: a window from 10 s holds no event and no half cycle;
    the motor is at rest there, inside the dead band, at the run's final angles."""
    outcome = run(capsys, ours['friction'], '--start', 10, '--json')
    assert outcome.code == 0
    summary = json.loads(outcome.out)['summary']
    assert summary['source'] == 'events' and summary['half_cycle_count'] == 0
    rest = summary['rest']
    final = runs['friction'].final
    assert rest['motor_angle'] == final.motor_angle and rest['load_angle'] == final.load_angle
    assert rest['within_dead_band'] is True and rest['input_angle'] == STEP


def test_gaps_and_glitches_are_reported_and_make_no_half_cycle(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """A hardware-like recording with a 300 ms hole after the first half cycle and one reading
    off by 40 counts: the summary's warnings say so (stderr too), no spurious half cycle, and
    every half cycle reported is one of the exact events'."""
    from dataclasses import replace

    from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT

    result = simulate_at(FRICTION, [0.0], [STEP], jittered_times(12.0, 1000.0, seed=4),
                         encoder=Encoder(TWELVE_BIT, 3e-4, 4))
    keep = (result.t < 4.0) | (result.t > 4.3)
    motor = result.motor_angle[keep].copy()
    motor[6000] += 40 * TWELVE_BIT  # one glitch at ~6.3 s, during the final creep
    damaged = replace(result, t=result.t[keep], motor_angle=motor,
                      load_angle=result.load_angle[keep],
                      motor_velocity=result.motor_velocity[keep],
                      input_angle=result.input_angle[keep])
    path = tmp_path / 'holes.mcap'
    write_foreign_layout(path, damaged)
    outcome = run(capsys, path, '--json', '--joint-names', 'j1_motor', 'j1', '--input-topic',
                  'setpoint', *model_flags(FRICTION))
    doc = json.loads(outcome.out)
    warnings = doc['summary']['warnings']
    assert any(w.startswith('1 gaps in the samples (longest 30') for w in warnings), warnings
    assert '1 samples rejected as outliers (encoder glitches)' in warnings
    assert all(f'warning: {path}: {w}' in outcome.err for w in warnings)
    exact = exact_half_cycles(result)
    assert 1 <= len(doc['half_cycles']) <= len(exact)
    for row in doc['half_cycles']:
        match = min(exact, key=lambda c: abs(c.t_start - row['t_start']))
        assert abs(match.t_start - row['t_start']) <= 2e-3
        assert abs(match.decrement - row['decrement']) <= 5e-4
