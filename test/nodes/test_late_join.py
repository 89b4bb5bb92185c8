"""The start-up race as users meet it: plant and analysis started, ``step`` at once.

A launch file (or a script, or CI) starts the plant and the recording analysis node and runs
``servo-backlash step 10`` straight away. ``step`` can wait only for the nodes the plant's
graph shows; the recorder may match the plant's topics after the command was applied. The
plant's ``events`` and ``plant_description`` keep a history for late-joining readers, so every
recording must hold the applied input and the analysis of the file must state it: θi from the
plant's input_change event, every half cycle judged with θi = 10, the rest inside the dead
band. Judged with rosbags (an independent reader) and by the plant's own closed form (the core
simulation of the same model: its half cycles and rest).
"""

from __future__ import annotations

from collections.abc import Iterator
import json
from pathlib import Path
import subprocess
import sys
from typing import Any, TYPE_CHECKING

from analysis_helpers import (
    isolation_args,
    recording_args,
    running,
    StartAnalysis,
    values,
    Watcher,
)
from harness import node_env
import pytest
from rosbags.highlevel import AnyReader
from std_msgs.msg import Float64

from servo_backlash.cli.main import main
from servo_backlash.core.halfcycles.run_analysis import analyze_events
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.simulate import simulate
from servo_backlash.core.theory.transient import half_cycle

if TYPE_CHECKING:
    from conftest import StartNode

pytestmark = pytest.mark.ros

MODEL = PlantParams(4.0, 0.25, 2.5, 1.0)  # sticks 2.9 s after the step: a short run
MODEL_ARGS = ('-p', 'motor_time_constant:=0.25')
STEP = 10.0
STEP_TIMEOUT_S = 60.0


def half_cycles_analysed(watcher: Watcher) -> int:
    """The analysis node's count of half cycles, by its latest /diagnostics report."""
    name = f'{watcher.namespace}/servo_analysis: half cycles'
    counts = [int(values(status)['half_cycles']) for array in watcher.diagnostics
              for status in array.status if status.name == name]
    return max(counts, default=0)


def startup_then_step(plant_node: StartNode, analysis_node: StartAnalysis, watcher: Watcher,
                      ros_env: dict[str, str], tmp_path: Path) -> Path:
    """Plant and analysis started, ``servo-backlash step 10`` run as their processes start
    (no wait for either), then the run until the analysis has seen every half cycle of the
    step; returns the recording (finished: the analysis node stopped by SIGINT)."""
    directory = tmp_path / 'rec'
    isolation = isolation_args(watcher.namespace)
    # The plant's exact half cycles of the step: how many the analysis must get to.
    run = simulate(MODEL, [0.0], [STEP], 6.0, 100.0)
    expected = len(analyze_events(MODEL, [(0.0, event) for event in run.events]))
    assert expected >= 1
    with plant_node(*isolation, *MODEL_ARGS) as plant, analysis_node(
            *isolation, '-p', f'output_dir:={directory}', '-p', 'file_name:=run.mcap') as analysis:
        watcher.watch('plant_node', plant)
        watcher.watch('analysis_node', analysis)
        step = subprocess.run(
            [sys.executable, '-c', 'import sys; from servo_backlash.cli.main import main; '
             'sys.exit(main())', 'step', str(STEP), '--ns', watcher.namespace],
            env=node_env(ros_env, tmp_path), capture_output=True, text=True,
            timeout=STEP_TIMEOUT_S)
        assert step.returncode == 0, step.stderr
        watcher.wait_for(lambda: half_cycles_analysed(watcher) >= expected,
                         f'the analysis node to analyse {expected} half cycles')
        watcher.forget('analysis_node')
    return directory / 'run.mcap'


def check_recording(path: Path, namespace: str, capsys: pytest.CaptureFixture[str]) -> None:
    """The file holds the plant's input_change to θi = 10 and its description (rosbags), and
    ``analyze`` states θi from the events, judges every half cycle with θi = 10 and finds
    the rest inside the dead band, at the core's rest angles."""
    with AnyReader([path]) as reader:
        kinds = {c.topic: c for c in reader.connections}
        events: list[Any] = [reader.deserialize(raw, c.msgtype) for c, _, raw in
                             reader.messages(connections=[kinds[f'{namespace}/events']])]
        described = list(reader.messages(connections=[kinds[f'{namespace}/plant_description']]))
    changes = [values(e) for e in events if e.name == 'input_change']
    assert [float(change['input_angle']) for change in changes] == [STEP], [e.name for e in events]
    assert described
    assert main(['analyze', str(path), '--json']) == 0
    doc = json.loads(capsys.readouterr().out)
    summary, doc_rows = doc['summary'], doc['half_cycles']
    assert summary['input_source'] == 'events' and summary['final_input'] == STEP, summary
    assert doc_rows and all(row['input_angle'] == STEP for row in doc_rows)
    rest = summary['rest']
    final = simulate(MODEL, [0.0], [STEP], 6.0, 100.0).final
    assert rest['input_angle'] == STEP and rest['within_dead_band'] is True, rest
    assert rest['motor_angle'] == pytest.approx(final.motor_angle, abs=1e-9)
    assert rest['load_angle'] == pytest.approx(final.load_angle, abs=1e-9)
    assert summary['parameter_sets'][0]['params'] == MODEL.as_dict()


@pytest.mark.parametrize('attempt', range(5))
def test_a_step_right_after_start_up_is_in_the_recording(
        plant_node: StartNode, analysis_node: StartAnalysis, watcher: Watcher,
        ros_env: dict[str, str], tmp_path: Path, capsys: pytest.CaptureFixture[str],
        attempt: int) -> None:
    del attempt  # the race is rare: five tries in every run
    path = startup_then_step(plant_node, analysis_node, watcher, ros_env, tmp_path)
    check_recording(path, watcher.namespace, capsys)


@pytest.fixture
def cpu_burner() -> Iterator[None]:
    """One process spinning on a core for the test's duration (discovery slows down)."""
    process = subprocess.Popen([sys.executable, '-c', 'while True: pass'])
    try:
        yield
    finally:
        process.kill()
        process.wait()


@pytest.mark.soak
@pytest.mark.parametrize('attempt', range(20))
def test_a_step_right_after_start_up_under_load(
        cpu_burner: None, plant_node: StartNode, analysis_node: StartAnalysis,
        watcher: Watcher, ros_env: dict[str, str], tmp_path: Path,
        capsys: pytest.CaptureFixture[str], attempt: int) -> None:
    del cpu_burner, attempt
    path = startup_then_step(plant_node, analysis_node, watcher, ros_env, tmp_path)
    check_recording(path, watcher.namespace, capsys)


def test_a_run_time_parameter_change_is_judged_per_parameter_set(
        plant_node: StartNode, analysis_node: StartAnalysis, watcher: Watcher,
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Record; step 10; set coulomb_friction to 0 at run time; step 0; ``analyze``: every
    half cycle is judged by eq. (28) with the model it ran under (its measured T/2 equals that
    model's closed form), and the summary lists both parameter sets with their times."""
    directory = tmp_path / 'rec'
    with running(plant_node, analysis_node, watcher, [], recording_args(directory),
                 'events'):
        watcher.input_pub.publish(Float64(data=STEP))
        watcher.wait_for_event('stick')
        assert watcher.set_plant_parameters({'coulomb_friction': 0.0})[0].successful
        watcher.wait_for_event('parameter_change')
        watcher.input_pub.publish(Float64(data=0.0))
        watcher.wait_for(lambda: len(watcher.half_cycles) >= 4, 'two half cycles after C = 0')
        watcher.analysis_barrier()
    assert main(['analyze', str(directory / 'run.mcap'), '--json']) == 0
    doc = json.loads(capsys.readouterr().out)
    sets = doc['summary']['parameter_sets']
    friction = PlantParams(4.0, 1.0, 2.5, 1.0)
    free = PlantParams(4.0, 1.0, 0.0, 1.0)
    assert [s['params']['coulomb_friction'] for s in sets] == [2.5, 0.0]
    rows = doc['half_cycles']
    judged = {2.5: 0, 0.0: 0}
    for row in rows:
        in_force = [s for s in sets if s['time'] <= row['t_start']][-1]
        params = friction if in_force['params']['coulomb_friction'] else free
        assert row['predicted_half_period'] == pytest.approx(
            half_cycle(params, row['amplitude']).half_period, abs=1e-12)
        assert row['half_period'] == pytest.approx(row['predicted_half_period'], abs=1e-9)
        judged[params.coulomb_friction] += 1
    assert judged[2.5] == 2 and judged[0.0] >= 2, judged
