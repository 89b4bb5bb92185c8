"""``servo-backlash identify``: recordings of the exact plant (our recorder's layout) in, the
model that made them out; the params file it writes is taken by the plant node as it is."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
import re
import sys
from typing import Any

from analyze_samples import jittered_times, write_recording
import pytest
import yaml

from servo_backlash.cli.main import main
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT
from servo_backlash.core.model.simulate import simulate_at

NAMES = ('velocity_constant', 'motor_time_constant', 'coulomb_friction',
         'backlash_half_width')
TRUTH = PlantParams(4.0, 1.0, 1.0, 1.0)
STEP_AT, STEP = 0.5, 4.0


def make_recording(path: Path, params: PlantParams = TRUTH,
                   inputs: tuple[tuple[float, float], ...] = ((STEP_AT, STEP),),
                   duration: float = 8.0, seed: int = 3) -> Path:
    times = jittered_times(duration, 1000.0, seed=seed)
    run = simulate_at(params, [t for t, _ in inputs], [v for _, v in inputs], times,
                      encoder=Encoder(TWELVE_BIT, 3e-4, seed))
    return write_recording(path, run, inputs=inputs)


@pytest.fixture(scope='module')
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_recording(tmp_path_factory.mktemp('identify') / 'servo.mcap')


def run_json(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, dict[str, Any],
                                                                       str]:
    code = main(['identify', *args, '--json'])
    captured = capsys.readouterr()
    lines = captured.out.splitlines()
    assert len(lines) == 1, captured.out
    return code, json.loads(lines[0]), captured.err


@pytest.mark.parametrize(('joints', 'observed'), [
    ((), 'both'),
    (('--joint-names', '-', 'load'), 'load'),
    (('--joint-names', 'motor', '-'), 'motor'),
])
def test_json_gives_the_model_of_the_recording(
        recording: Path, capsys: pytest.CaptureFixture[str], joints: tuple[str, ...],
        observed: str) -> None:
    code, doc, _ = run_json(capsys, str(recording), *joints)
    assert code == 0
    assert doc['observed'] == observed
    for name in NAMES:
        entry = doc['parameters'][name]
        true = getattr(TRUTH, name)
        assert abs(entry['value'] - true) <= 1e-3 * true, (name, entry)
        assert entry['spread'] is not None and 0.0 < entry['spread'] < 0.01 * true
    # The schedule comes from the plant's exact input_change events: no shift is fitted.
    assert doc['time_shift'] == {'value': 0.0, 'spread': None, 'fixed': True}
    fitted = {'both': ('motor', 'load'), 'motor': ('motor',), 'load': ('load',)}[observed]
    for side in ('motor', 'load'):
        rms = doc['residual_rms'][side]
        assert (rms is not None) == (side in fitted)
        if rms is not None:
            assert 3e-4 < rms < 1e-3  # σ = 0.3 mrad and the 1.5 mrad count
    assert 2e-4 < doc['noise_level'] < 4e-4
    assert doc['evaluations'] < 500 and doc['seconds'] > 0.0
    assert isinstance(doc['warnings'], list)
    assert not any('input topic' in line for line in doc['warnings'])  # an exact schedule


def test_table_params_file_and_plot(recording: Path, tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    params_out, plot = tmp_path / 'servo.yaml', tmp_path / 'fit.png'
    code = main(['identify', str(recording), '--params-out', str(params_out),
                 '--plot', str(plot)])
    captured = capsys.readouterr()
    assert code == 0
    assert 'velocity_constant' in captured.out and 'spread (95 %)' in captured.out
    assert 'identify: stage 1/' in captured.err  # the progress lines
    document = yaml.safe_load(params_out.read_text())
    values = document['/**/servo_plant']['ros__parameters']
    for name in NAMES:
        assert isinstance(values[name], float)
        assert abs(values[name] - getattr(TRUTH, name)) <= 1e-3 * getattr(TRUTH, name)
    assert abs(values['initial_motor_angle'] - values['initial_load_angle']) <= (
        values['backlash_half_width'])
    assert values['initial_input_angle'] == 0.0
    assert plot.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['fit.png', 'servo.yaml']


def test_an_existing_output_is_never_overwritten(
        recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    params_out = tmp_path / 'servo.yaml'
    params_out.write_text('mine\n')
    code = main(['identify', str(recording), '--params-out', str(params_out),
                 '--plot', str(tmp_path / 'fit.png')])
    err = capsys.readouterr().err
    assert code == 2
    assert err.strip().splitlines() == [
        f'servo-backlash: error: {params_out} exists; refusing to overwrite it']
    assert params_out.read_text() == 'mine\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['servo.yaml']


@pytest.mark.parametrize(('args', 'message'), [
    (('--fix', 'gain=2'), '--fix gain=2: expected NAME=VALUE'),
    (('--fix', 'coulomb_friction=abc'), "--fix coulomb_friction=abc: 'abc' is not a finite"),
    (('--fix', 'coulomb_friction=-1'), 'coulomb_friction fixed at -1.0 is out of range'),
    (('--start', '3', '--end', '2'), r'--start \(3 s\) must be before --end \(2 s\)'),
    (('--start', '0.6', '--end', '1.03'), 'record too short'),
    (('--plot', 'fit.nope'), 'the file name must end in one of'),
])
def test_bad_arguments_are_one_line_and_a_json_error(
        recording: Path, capsys: pytest.CaptureFixture[str], args: tuple[str, ...],
        message: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    code, doc, err = run_json(capsys, str(recording), *args)
    assert code == 2
    assert doc['parameters'] is None
    assert re.search(message, doc['error'])
    assert len(err.strip().splitlines()) == 1 and 'Traceback' not in err
    assert list(tmp_path.iterdir()) == []


def test_a_recording_without_an_input_step_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = make_recording(tmp_path / 'still.mcap', inputs=(), duration=2.0)
    code, doc, _ = run_json(capsys, str(path))
    assert code == 2
    assert 'no input step in the window' in doc['error']


def test_an_input_from_the_topic_says_what_the_spread_leaves_out(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Without the plant's events the schedule is the input topic's log times: the JSON's
    warnings and the warning lines on stderr say that the spread excludes its delivery
    latency."""
    times = jittered_times(8.0, 1000.0, seed=3)
    run = simulate_at(TRUTH, [STEP_AT], [STEP], times, encoder=Encoder(TWELVE_BIT, 3e-4, 3))
    path = write_recording(tmp_path / 'topic.mcap', run, inputs=((STEP_AT, STEP),),
                           events=False)
    code, doc, err = run_json(capsys, str(path))
    assert code == 0, doc
    assert doc['time_shift']['fixed'] is False  # fitted: the schedule is not exact
    notes = [line for line in doc['warnings'] if 'input topic' in line]
    assert len(notes) == 1 and 'spread excludes that delivery latency' in notes[0]
    assert f'servo-backlash: warning: {notes[0]}' in err.splitlines()
    assert main(['identify', str(path), '--quiet']) == 0
    assert f'servo-backlash: warning: {notes[0]}' in capsys.readouterr().err.splitlines()


def test_a_recording_that_begins_after_the_step_says_so(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The plant steps θi at 0.1 s but the samples begin at 0.3 s (the file's axis runs 0.5 s
    ahead of the plant's time): the error names both instants and asks for an earlier
    recording."""
    times = jittered_times(4.0, 1000.0, seed=3)
    times = times[times >= 0.3]
    run = simulate_at(TRUTH, [0.1], [STEP], times, encoder=Encoder(TWELVE_BIT, 3e-4, 3))
    path = write_recording(tmp_path / 'late.mcap', run, inputs=((0.1, STEP),))
    code, doc, err = run_json(capsys, str(path))
    assert code == 2 and doc['parameters'] is None
    assert doc['error'] == (f'{path}: the samples begin at t = {float(times[0]) + 0.5:.6g} s '
                            'after the input step at t = 0.6 s; record from before the step')
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(('start', 'message'), [
    ('1.0', 'the window must begin at rest: the motor angle moves by'),
    # At rest again: it sticks for good 10.5 s after the first step (that step is at 1 s on
    # the file's time axis, which runs 0.5 s ahead: the second, at 11.5 s, shows at 12 s).
    ('11.75', None),
])
def test_a_window_must_begin_at_rest(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                     start: str, message: str | None) -> None:
    path = make_recording(tmp_path / 'two.mcap', inputs=((STEP_AT, STEP), (11.5, 0.0)),
                          duration=16.0)
    code, doc, err = run_json(capsys, str(path), '--start', start)
    if message is None:
        assert code == 0, doc
        for name in NAMES:
            assert abs(doc['parameters'][name]['value'] - getattr(TRUTH, name)) <= (
                1e-2 * getattr(TRUTH, name)), name
        return
    assert code == 2 and doc['parameters'] is None
    assert message in doc['error'], doc['error']
    assert len(err.strip().splitlines()) == 1


def test_a_missing_file_is_one_line(tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    code = main(['identify', str(tmp_path / 'none.mcap')])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert str(tmp_path / 'none.mcap') in err


# --- the params file in a plant node ----------------------------------------------------------
def _node_fixtures() -> Any:
    """test/nodes/conftest.py as a module of its own (its fixtures start and listen to the
    plant node)."""
    path = Path(__file__).resolve().parents[1] / 'nodes' / 'conftest.py'
    spec = importlib.util.spec_from_file_location('identify_node_fixtures', path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # (its dataclasses look their module up)
    spec.loader.exec_module(module)
    return module


_NODES = _node_fixtures()
plant_node = _NODES.plant_node
make_listener = _NODES.make_listener


@pytest.mark.ros
def test_the_plant_node_takes_the_params_file_as_it_is(
        recording: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        plant_node: Any, make_listener: Any) -> None:
    params_out = tmp_path / 'identified.yaml'
    assert main(['identify', str(recording), '--quiet', '--params-out', str(params_out)]) == 0
    capsys.readouterr()
    values = yaml.safe_load(params_out.read_text())['/**/servo_plant']['ros__parameters']
    with plant_node('--params-file', str(params_out)) as process:
        listener = make_listener('', process)
        description = listener.wait_ready()
        got = listener.get_parameters(list(values))
    assert got == values
    for name in NAMES:  # the latched description carries the identified model
        assert description.number(name) == values[name]


# --- round trip: identify, simulate the identified servo the same way, analyze both ----------
def _half_cycles(capsys: pytest.CaptureFixture[str], path: Path) -> list[dict[str, Any]]:
    assert main(['analyze', str(path), '--json']) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc['summary']['source'] == 'events'
    cycles: list[dict[str, Any]] = doc['half_cycles']
    return cycles


@pytest.mark.parametrize('params', [PlantParams(10.0, 1.0, 0.5, 0.5), TRUTH])
def test_the_identified_servo_has_the_half_cycles_of_the_recorded_one(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], params: PlantParams) -> None:
    inputs = ((STEP_AT, 4.0 * params.backlash_half_width + 2.0),)
    recorded = make_recording(tmp_path / 'recorded.mcap', params, inputs, seed=11)
    params_out = tmp_path / 'identified.yaml'
    assert main(['identify', str(recorded), '--quiet', '--params-out', str(params_out)]) == 0
    values = yaml.safe_load(params_out.read_text())['/**/servo_plant']['ros__parameters']
    identified = PlantParams(*(values[name] for name in NAMES))
    replayed = make_recording(tmp_path / 'replayed.mcap', identified, inputs, seed=12)
    capsys.readouterr()
    expected, got = _half_cycles(capsys, recorded), _half_cycles(capsys, replayed)
    assert len(expected) >= 2 and len(got) == len(expected)
    for mine, theirs in zip(got, expected, strict=True):
        assert mine['t_start'] == pytest.approx(theirs['t_start'], abs=2e-3)
        assert mine['amplitude'] == pytest.approx(theirs['amplitude'], rel=2e-3)
        assert mine['decrement'] == pytest.approx(theirs['decrement'], abs=3e-3)
        assert mine['half_period'] == pytest.approx(theirs['half_period'], rel=1e-3)


# --- live round trip: record our plant node, identify it, run the identified plant -----------
LIVE_TRUTH = PlantParams(4.0, 1.0, 1.0, 1.0)
LIVE_STEP = 10.0
# Sim seconds recorded after the step: this servo sticks for good 10.6 s after it.
LIVE_RUN = 13.0
LIVE_SENSOR = ('encoder_resolution:=0.0015339807878856412', 'position_noise:=3e-4',
               'publish_velocity:=false', 'publish_clock:=true', 'time_scale:=10.0')
LIVE_TIMEOUT = 45.0


def _record_live(directory: Path, name: str, model_args: list[str], domain_id: int,
                 noise_seed: int) -> Path:
    """Plant + recording analysis node, ``servo-backlash step`` once the analysis records,
    ``LIVE_RUN`` sim seconds, then SIGINT to the analysis (it closes its MCAP file)."""
    from servo_backlash.cli.demo import _AnalysisWatch
    from servo_backlash.launching.processes import NodeProcess, ros_environment
    from servo_backlash.nodes.commander import Commander

    env = ros_environment(domain_id)
    sensor = [*LIVE_SENSOR, f'noise_seed:={noise_seed}']
    plant_args = [*model_args, *(item for value in sensor for item in ('-p', value))]
    analysis_args = ['-p', 'use_sim_time:=true', '-p', f'output_dir:={directory}',
                     '-p', f'file_name:={name}.mcap']
    logs = f'see {directory}/{name}_*.log'
    with NodeProcess('plant', plant_args, env, str(directory / f'{name}_plant.log')) as plant, \
            NodeProcess('analysis', analysis_args, env,
                        str(directory / f'{name}_analysis.log')) as analysis:
        # One commander at a time in this process: the step command opens its own.
        with Commander(use_sim_time=True, domain_id=domain_id) as commander:
            watch = _AnalysisWatch(commander)
            ready = watch.wait(lambda: watch.ready, LIVE_TIMEOUT)
            watch.close()
        assert ready and plant.running() and analysis.running(), f'not ready; {logs}'
        assert main(['step', str(LIVE_STEP), '--wait-for', 'servo_analysis',
                     '--timeout', str(LIVE_TIMEOUT)]) == 0, logs
        with Commander(use_sim_time=True, domain_id=domain_id) as commander:
            watch = _AnalysisWatch(commander)
            commander.wait_until(1e-6, LIVE_TIMEOUT)  # /clock has come: past the step
            end = commander.now() + LIVE_RUN
            commander.wait_until(end, LIVE_TIMEOUT)
            caught_up = watch.wait(lambda: watch.clock >= end, LIVE_TIMEOUT)
            watch.close()
        assert caught_up, f'the analysis fell behind; {logs}'
        assert analysis.stop() == 0, logs
    return directory / f'{name}.mcap'


def _half_cycles_after_step(capsys: pytest.CaptureFixture[str],
                            path: Path) -> tuple[float, list[dict[str, Any]]]:
    """The recording's step time [s] (its exact input_change event) and analyze's rows."""
    from servo_backlash.recording.load import load_recording

    recording = load_recording(path)
    assert recording.input_value[0] == LIVE_STEP
    capsys.readouterr()
    return float(recording.input_time[0]), _half_cycles(capsys, path)


@pytest.mark.ros
def test_live_round_trip_through_the_plant_node(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], ros_domain_id: int) -> None:
    """Identify a recording of our plant node, start a plant with ``--params-file`` of the
    result, step it the same way: ``analyze`` gives the same half cycles."""
    truth = [item for name, value in LIVE_TRUTH.as_dict().items()
             for item in ('-p', f'{name}:={value!r}')]
    recorded = _record_live(tmp_path, 'recorded', truth, ros_domain_id, noise_seed=1)
    params_out = tmp_path / 'identified.yaml'
    assert main(['identify', str(recorded), '--quiet', '--params-out', str(params_out)]) == 0
    values = yaml.safe_load(params_out.read_text())['/**/servo_plant']['ros__parameters']
    for name in NAMES:
        assert values[name] == pytest.approx(getattr(LIVE_TRUTH, name), rel=2e-3), name
    replayed = _record_live(tmp_path, 'replayed', ['--params-file', str(params_out)],
                            ros_domain_id, noise_seed=2)
    step_expected, expected = _half_cycles_after_step(capsys, recorded)
    step_got, got = _half_cycles_after_step(capsys, replayed)
    assert len(expected) == 4 and len(got) == len(expected)
    for mine, theirs in zip(got, expected, strict=True):
        assert mine['t_start'] - step_got == pytest.approx(theirs['t_start'] - step_expected,
                                                           abs=1e-2)
        assert mine['decrement'] == pytest.approx(theirs['decrement'], abs=5e-3)
        assert mine['half_period'] == pytest.approx(theirs['half_period'], abs=1e-2)
