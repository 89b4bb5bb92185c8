"""``analyze`` of what the plant did: each parameter set, each step's rest, late-joined records.

The recordings are laid out as the analysis node writes them (our McapRecorder, the plant's
own message builders), from a run of the core plant with a parameter change and several steps.
The judge of each half cycle is the paper's closed form: from exact events the measured Δ and
T/2 equal eq. (28)'s for the model the half cycle ran under (≤ 1e-9), and differ for any
other model; rests are judged by the plant's own final states.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from plant_runs import FRICTION, LATENCY_S, NO_FRICTION, Run, run_plant, write
import pytest

from servo_backlash.cli.main import main
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.theory.transient import half_cycle


def analyze_json(capsys: pytest.CaptureFixture[str], path: Path, *argv: str) -> dict[str, Any]:
    capsys.readouterr()
    code = main(['analyze', str(path), '--json', *argv])
    out, err = capsys.readouterr()
    assert code == 0, err
    doc: dict[str, Any] = json.loads(out)
    return doc


def model_in_force(run: Run, t: float) -> PlantParams:
    return [params for since, params in run.models if since <= t][-1]


# Step 10, C set to 0 while at rest, then step 0: rings without friction.
CHANGE = ((0.0, 'input', 10.0), (8.0, 'params', NO_FRICTION), (9.0, 'input', 0.0))


@pytest.mark.parametrize(('join_s', 'old_format'), [(None, False), (12.0, False),
                                                    (None, True)])
def test_each_half_cycle_is_judged_with_the_model_in_force(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], join_s: float | None,
        old_format: bool) -> None:
    """A run-time change of C: the half cycles before it match eq. (28) with C = 2.5, those
    after with C = 0; the summary lists both sets with their times. Also when the recorder
    joined after the change (join_s: the history logged at once, after both steps), and for a
    file whose descriptions do not state parameter_time (their log times tell)."""
    run = run_plant(CHANGE, 16.0)
    doc = analyze_json(capsys, write(tmp_path / 'run.mcap', run, join_s, old_format))
    summary, rows = doc['summary'], doc['half_cycles']
    # The axis counts from the first message logged, 0.3 ms after its stamp (at the join).
    first = -LATENCY_S - (join_s or 0.0)
    before = [row for row in rows if row['t_start'] - first < 8.0]
    after = [row for row in rows if row['t_start'] - first > 9.0]
    assert len(before) == 2 and len(after) >= 2 and len(before) + len(after) == len(rows)
    for row in rows:
        params = model_in_force(run, row['t_start'] - first)
        exact = half_cycle(params, row['amplitude'])
        assert row['predicted_half_period'] == pytest.approx(exact.half_period, abs=1e-12)
        assert row['half_period'] == pytest.approx(row['predicted_half_period'], abs=1e-9)
        if not math.isnan(row['predicted_decrement']) and row['outcome'] != 'stuck':
            assert row['decrement'] == pytest.approx(row['predicted_decrement'], abs=1e-9)
    # The other model misjudges the first half cycle (0.621 against 0.387 measured).
    other = half_cycle(NO_FRICTION, before[0]['amplitude'])
    assert abs(other.decrement - before[0]['decrement']) > 0.2
    assert abs(other.half_period - before[0]['half_period']) > 0.03
    sets = summary['parameter_sets']
    late = LATENCY_S if old_format else 0.0  # a description's log time, without its own
    assert [(s['time'] - first, s['params']) for s in sets] == [
        (pytest.approx(late, abs=1e-9), FRICTION.as_dict()),
        (pytest.approx(8.0 + late, abs=1e-9), NO_FRICTION.as_dict())]
    assert summary['params'] == NO_FRICTION.as_dict()
    assert summary['input_source'] == 'events' and summary['final_input'] == 0.0


def test_a_late_recorder_knows_the_input_and_where_its_samples_begin(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The recorder matched the plant 3 s after the step (the race at start-up): the
    plant's history gives θi and the half cycles; the samples begin at the join."""
    run = run_plant(((0.2, 'input', 10.0),), 10.0)
    doc = analyze_json(capsys, write(tmp_path / 'run.mcap', run, 3.0))
    summary = doc['summary']
    assert summary['input_source'] == 'events' and summary['final_input'] == 10.0
    assert len(doc['half_cycles']) == 2
    assert all(row['input_angle'] == 10.0 for row in doc['half_cycles'])
    rest = summary['rest']
    assert rest['input_angle'] == 10.0 and rest['within_dead_band'] is True
    assert (rest['motor_angle'], rest['load_angle']) == (
        run.finals[-1].motor_angle, run.finals[-1].load_angle)
    # The axis zero is the first message logged (at the join): the step lies before it.
    assert summary['first_sample_time'] == pytest.approx(-LATENCY_S, abs=1e-9)
    assert doc['half_cycles'][0]['t_start'] < 0.0


def test_one_rest_per_step_that_came_to_rest(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``steps "0:10, 8:0, 16:5"``: each step comes to rest; one rest each, with its θi, at
    the plant's own state before the next step (by events and by samples alike)."""
    run = run_plant(((0.0, 'input', 10.0), (8.0, 'input', 0.0), (16.0, 'input', 5.0)), 24.0)
    path = write(tmp_path / 'run.mcap', run)
    for source in ('events', 'samples'):
        rests = analyze_json(capsys, path, '--source', source)['summary']['rests']
        assert [rest['input_angle'] for rest in rests] == [10.0, 0.0, 5.0], source
        for rest, final in zip(rests, run.finals, strict=True):
            assert rest['motor_angle'] == pytest.approx(final.motor_angle, abs=1e-9)
            assert rest['steady_state_error'] == pytest.approx(
                rest['input_angle'] - final.load_angle, abs=1e-9)
            assert rest['within_dead_band'] is True
    capsys.readouterr()
    assert main(['analyze', str(path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line for line in lines if line.startswith('at rest')] == [
        line for line in lines[-3:]]
    assert all(f'θi {value:g} rad' in line for value, line in zip((10, 0, 5), lines[-3:],
                                                                      strict=True))


def test_steps_inside_the_dead_band_report_the_rests(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Every step stays inside the dead band C/K = 0.625 rad: the motor never moves; no half
    cycle, a rest per step, exit 0."""
    run = run_plant(((0.0, 'input', 0.3), (2.0, 'input', -0.4), (4.0, 'input', 0.5)), 6.0)
    assert all(state.motor_angle == 0.0 for state in run.finals)
    doc = analyze_json(capsys, write(tmp_path / 'run.mcap', run))
    summary = doc['summary']
    assert doc['half_cycles'] == [] and summary['reason'] is None
    assert [(r['input_angle'], r['motor_angle'], r['within_dead_band'])
            for r in summary['rests']] == [(0.3, 0.0, True), (-0.4, 0.0, True), (0.5, 0.0, True)]


def test_an_unknown_input_makes_no_dead_band_claim(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Samples alone (no events, no input topic, no description): the rest is reported with
    θi unknown and no claim about the dead band, and the text says so."""
    from servo_backlash.cli.analyze import rest_line

    run = run_plant(((0.0, 'input', 10.0),), 8.0)
    path = write(tmp_path / 'run.mcap', Run((), run.samples, (), run.finals))
    code = main(['analyze', str(path), '--json', '--gain', '4', '--time-constant', '1',
                 '--friction', '2.5', '--backlash', '1'])
    out, _ = capsys.readouterr()
    assert code == 0
    summary = json.loads(out)['summary']
    assert summary['input_source'] == 'none' and summary['final_input'] is None
    rest = summary['rest']
    assert rest['input_angle'] is None and rest['within_dead_band'] is None
    assert 'no dead-band check' in rest_line(rest)


def test_the_plot_draws_the_input_only_where_it_is_known(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    """No events, no input topic, no description: no θi trace (not a flat 0); with the
    events, θi from the step on."""
    import servo_backlash.plotting.run_analysis as plotting

    drawn: list[float | None] = []
    real: Any = plotting.plot_run_analysis

    def spy(*args: Any, initial_input: float | None = None, **kwargs: Any) -> None:
        drawn.append(initial_input)
        real(*args, initial_input=initial_input, **kwargs)

    monkeypatch.setattr(plotting, 'plot_run_analysis', spy)
    run = run_plant(((0.0, 'input', 10.0),), 8.0)
    bare = write(tmp_path / 'bare.mcap', Run((), run.samples, (), run.finals))
    assert main(['analyze', str(bare), '--gain', '4', '--time-constant', '1', '--friction',
                 '2.5', '--backlash', '1', '--plot', str(tmp_path / 'bare.png')]) == 0
    full = write(tmp_path / 'full.mcap', run)
    assert main(['analyze', str(full), '--plot', str(tmp_path / 'full.png')]) == 0
    assert drawn == [None, 0.0]
    steps = plotting._input_steps(np.array([0.0, 1.0]), np.empty(0), np.empty(0), None)
    assert steps[0].size == 0


def test_a_window_is_judged_with_the_model_in_force_in_it(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The window ends before C is set to 0: its rest (at 5.7 s, under C = 2.5) is judged by
    C/K = 0.625 and the summary's model is the one in force at the window's end."""
    run = run_plant(CHANGE, 16.0)
    summary = analyze_json(capsys, write(tmp_path / 'run.mcap', run), '--end', '7.5')['summary']
    assert summary['params'] == FRICTION.as_dict()
    rest = summary['rest']
    assert rest['dead_band'] == FRICTION.dead_band and rest['within_dead_band'] is True


def test_a_rest_is_judged_with_the_model_at_the_rest(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The motor sticks at 5.7 s under C = 2.5; C is raised to 5 at 8 s (it stays stuck): the
    rest's dead band is that of C = 2.5, the summary's model the final one."""
    stronger = PlantParams(4.0, 1.0, 5.0, 1.0)
    run = run_plant(((0.0, 'input', 10.0), (8.0, 'params', stronger)), 10.0)
    summary = analyze_json(capsys, write(tmp_path / 'run.mcap', run))['summary']
    assert summary['params'] == stronger.as_dict()
    assert summary['rest']['dead_band'] == FRICTION.dead_band


@pytest.mark.parametrize('source', ['events', 'samples'])
def test_a_run_that_ends_in_motion_makes_no_final_rest(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], source: str) -> None:
    """Two steps; the window ends while the second still moves: one rest, the first step's;
    no final rest (the first step's last half cycle ended in a stick, under another θi)."""
    run = run_plant(((0.0, 'input', 10.0), (8.0, 'input', 0.0)), 14.0)
    summary = analyze_json(capsys, write(tmp_path / 'run.mcap', run), '--source', source,
                           '--end', '10.0')['summary']
    assert summary['rest'] is None
    assert [rest['input_angle'] for rest in summary['rests']] == [10.0]


def test_a_window_after_a_step_keeps_that_steps_rest(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``--start 10`` after the step at 8 s (which rests at 14.3 s) and before the step at
    16 s: that rest is still reported, under θi 0."""
    run = run_plant(((0.0, 'input', 10.0), (8.0, 'input', 0.0), (16.0, 'input', 5.0)), 24.0)
    path = write(tmp_path / 'run.mcap', run)
    rests = analyze_json(capsys, path, '--start', '10')['summary']['rests']
    assert [rest['input_angle'] for rest in rests] == [0.0, 5.0]
    assert rests[0]['motor_angle'] == pytest.approx(run.finals[1].motor_angle, abs=1e-9)


@pytest.mark.parametrize('source', ['events', 'samples'])
def test_each_rest_inside_the_dead_band_starts_at_its_step(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], source: str) -> None:
    """Steps that never move the motor: each step's rest begins at (or, from samples, just
    after) its own step, not at the first one."""
    steps = (0.5, 2.0, 4.0)
    run = run_plant(tuple((t, 'input', v) for t, v in zip(steps, (0.3, -0.4, 0.5),
                                                            strict=True)), 6.0)
    rests = analyze_json(capsys, write(tmp_path / 'run.mcap', run), '--source',
                         source)['summary']['rests']
    assert len(rests) == 3
    for rest, at in zip(rests, steps, strict=True):
        assert at - LATENCY_S - 1e-9 <= rest['time'] <= at + 0.1, (rest, at)


def test_the_text_makes_no_dead_band_claim_without_the_input(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Samples alone: the printed rest line says θi is not known, and the count line says
    what φ and Δ were taken about."""
    run = run_plant(((0.0, 'input', 10.0),), 8.0)
    path = write(tmp_path / 'bare.mcap', Run((), run.samples, (), run.finals))
    capsys.readouterr()
    assert main(['analyze', str(path), '--gain', '4', '--time-constant', '1', '--friction',
                 '2.5', '--backlash', '1']) == 0
    out = capsys.readouterr().out
    rest = [line for line in out.splitlines() if line.startswith('at rest')]
    assert len(rest) == 1 and rest[0].endswith('θi not known (not in the recording): '
                                               'no dead-band check'), out
    assert 'outside' not in out and 'inside' not in out
    assert 'θi not known (not in the recording): φ and Δ are taken about θi = 0 rad' in out
