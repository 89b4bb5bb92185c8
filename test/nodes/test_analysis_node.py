"""analysis_node with plant_node (child processes), observed over DDS; each test has its own
ROS_DOMAIN_ID.

The runs with a step are plant-owns-time: the plant publishes /clock, runs 10 times faster
than real time and samples on its 100 Hz grid; the analysis follows /clock (use_sim_time). The
reference for every half cycle is the offline core (``simulate`` / ``Plant``,
``half_cycles_from_events``, ``analyzer.predict``) given the input at the instant of the plant's
own ``input_change`` event (plant time = sim time: the time origin is 0 in this mode). Each
test's nodes live in a namespace of their own as well (analysis_helpers.isolation_args).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass
import math
import os
from pathlib import Path
import signal
import statistics
from typing import Any, TYPE_CHECKING

from analysis_helpers import (
    expected_half_cycles,
    finite_close,
    HALF_CYCLE_FIELDS,
    isolation_args,
    NS,
    READY_TIMEOUT_S,
    record_of,
    recording_args,
    running,
    stamp_ns,
    StartAnalysis,
    values,
    Watcher,
)
from harness import fresh_namespace, NodeProcess, started
from mcap.reader import make_reader
import numpy as np
import pytest
from recording_samples import mcap_ros2_messages, stream_messages
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState

from servo_backlash import __version__
from servo_backlash.core.halfcycles.analyzer import HalfCycleAnalyzer
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import Event, EventKind, Plant
from servo_backlash.core.model.simulate import simulate
from servo_backlash.recording import read_series, recover_file

if TYPE_CHECKING:
    from conftest import StartNode

pytestmark = pytest.mark.ros

PERIOD_NS = 10_000_000  # 1/publish_rate
DEFAULTS = PlantParams(4.0, 1.0, 2.5, 1.0)  # the plant's defaults: K = 4, C/α = 2.5
PHYSICS = tuple(DEFAULTS.as_dict())  # every model parameter, by its name
STEP = 10.0  # θi [rad]
EXACT = 1e-9
# The sample path at 100 Hz with velocities (test/core/test_extrema.py): Δ and T/2 [s].
SAMPLE_DECREMENT_TOL, SAMPLE_HALF_PERIOD_TOL = 1e-6, 1e-4

# --- references -------------------------------------------------------------------------------
def params_of(v: Mapping[str, str]) -> PlantParams:
    """The model of a description's or a predictions message's key/value pairs."""
    return PlantParams(*(float(v[name]) for name in PHYSICS))


def core_step(params: PlantParams, change_time: float) -> tuple[Event, ...]:
    """The offline core's events for the step at ``change_time`` (from rest at 0), to the stop."""
    events = simulate(params, [change_time], [STEP], change_time + 40.0, 1.0).events
    assert events[-1].kind is EventKind.STICK
    return events


def step_and_predict(watcher: Watcher) -> tuple[float, tuple[Event, ...],
                                                 list[dict[str, float]]]:
    """``step``; its time [s], the core's events for it and the half cycles they give."""
    change_time = watcher.step(STEP)
    events = core_step(DEFAULTS, change_time)
    return change_time, events, expected_half_cycles(events, 1.0, lambda t: DEFAULTS)


def wait_for_events(watcher: Watcher, events: Sequence[Event]) -> None:
    watcher.wait_for(lambda: len(watcher.events) >= len(events), f'{len(events)} events')
    assert [e.kind for e in watcher.events] == [e.kind.value for e in events]
    for got, want in zip(watcher.events, events, strict=True):
        assert abs(got.time - want.time) <= EXACT


def assert_half_cycles(got: Sequence[JointState], expected: Sequence[dict[str, float]],
                       tolerance: dict[str, float]) -> dict[str, float]:
    """Each record equals its reference to ``tolerance[name]``; the largest differences."""
    assert len(got) == len(expected) >= 1
    worst = dict.fromkeys(HALF_CYCLE_FIELDS, 0.0)
    for msg, want in zip(got, expected, strict=True):
        record = record_of(msg)
        for name in HALF_CYCLE_FIELDS:
            assert finite_close(record[name], want[name], tolerance[name]), (
                name, record, want)
            if not math.isnan(want[name]):
                worst[name] = max(worst[name], abs(record[name] - want[name]))
        assert abs(stamp_ns(msg.header.stamp) - round(record['t_end'] * NS)) <= 1
    return worst


def exact_tolerances() -> dict[str, float]:
    return dict.fromkeys(HALF_CYCLE_FIELDS, EXACT)


# --- the exact (event) path -------------------------------------------------------------------
def test_events_half_cycles_equal_the_core(
        plant_node: StartNode, analysis_node: StartAnalysis, watcher: Watcher,
        tmp_path: Path) -> None:
    with running(plant_node, analysis_node, watcher, [], recording_args(tmp_path / 'rec'),
                 'events'):
        assert params_of(watcher.descriptions[-1].values) == DEFAULTS
        assert params_of(values(watcher.predictions[-1])) == DEFAULTS  # the model from the plant
        change_time, events, expected = step_and_predict(watcher)
        wait_for_events(watcher, events)
        watcher.wait_for(lambda: len(watcher.half_cycles) >= len(expected),
                         f'{len(expected)} half cycles')
        watcher.wait_for(lambda: len(watcher.half_periods) >= len(expected),
                         'the decrement and half_period messages')
        status = watcher.analysis_status()
    assert len(expected) >= 2 and all(row['t_start'] > change_time for row in expected)
    assert_half_cycles(watcher.half_cycles, expected, exact_tolerances())
    for msg in watcher.half_cycles:  # measured against predicted on the exact path
        assert msg.header.frame_id == ''  # the single servo: no joint named
        record = record_of(msg)
        assert abs(record['decrement'] - record['predicted_decrement']) <= EXACT
        assert abs(record['half_period'] - record['predicted_half_period']) <= EXACT
        assert abs(record['decrement_error']) <= EXACT
        assert abs(record['half_period_error']) <= EXACT
        assert record['input_angle'] == STEP
    assert watcher.decrements == [record_of(m)['decrement'] for m in watcher.half_cycles]
    assert watcher.half_periods == [record_of(m)['half_period'] for m in watcher.half_cycles]
    assert status is not None and status['source'] == 'events'
    assert len(watcher.predictions) == 1


# --- the sample path --------------------------------------------------------------------------
def sample_replay(samples: Sequence[JointState], params: PlantParams,
                  change_time: float) -> list[dict[str, float]]:
    """The core's sample path (HalfCycleAnalyzer.on_sample) over the samples the watcher got,
    the input set at the first sample at or after the step."""
    analyzer = HalfCycleAnalyzer(params)
    rows = []
    stepped = False
    for msg in samples:
        t = stamp_ns(msg.header.stamp) / NS
        if not stepped and t >= change_time:
            analyzer.set_input(STEP)
            stepped = True
        found = analyzer.on_sample(t, msg.position[0], msg.position[1], msg.velocity[0])
        if found is not None:
            doc = found.as_dict()
            rows.append({name: float(doc[name]) for name in HALF_CYCLE_FIELDS})  # type: ignore[arg-type]
    return rows


def test_samples_half_cycles_match_the_core_within_the_sample_tolerance(
        plant_node: StartNode, analysis_node: StartAnalysis, watcher: Watcher,
        tmp_path: Path) -> None:
    args = recording_args(tmp_path / 'rec', '-p', 'source:=samples')
    with running(plant_node, analysis_node, watcher, [], args, 'samples'):
        change_time, events, expected = step_and_predict(watcher)
        stop_ns = round(events[-1].time * NS)
        watcher.wait_for(lambda: bool(watcher.joint_states) and stamp_ns(
            watcher.joint_states[-1].header.stamp) > stop_ns + 2 * PERIOD_NS,
            'samples after the stop')
        watcher.wait_for(lambda: len(watcher.half_cycles) >= len(expected),
                         f'{len(expected)} half cycles')
        watcher.barrier()
        status = watcher.analysis_status()
    assert status is not None and status['source'] == 'samples'
    samples = list(watcher.joint_states)
    stamps = [stamp_ns(m.header.stamp) for m in samples]
    assert stamps == list(range(stamps[0], stamps[-1] + 1, PERIOD_NS))  # none lost
    # Against the exact half cycles: the documented sample-path accuracy (φ to 1e-6
    # relative, φ < 10 here; the predictions inherit φ's error, the errors both).
    tolerance = dict(
        amplitude=10 * SAMPLE_DECREMENT_TOL, decrement=SAMPLE_DECREMENT_TOL,
        predicted_decrement=SAMPLE_DECREMENT_TOL, decrement_error=2 * SAMPLE_DECREMENT_TOL,
        half_period=SAMPLE_HALF_PERIOD_TOL, predicted_half_period=SAMPLE_HALF_PERIOD_TOL,
        half_period_error=2 * SAMPLE_HALF_PERIOD_TOL, t_start=SAMPLE_HALF_PERIOD_TOL,
        t_end=SAMPLE_HALF_PERIOD_TOL, input_angle=0.0)
    worst = assert_half_cycles(watcher.half_cycles, expected, tolerance)
    print('sample path - exact:', {k: f'{v:.2g}' for k, v in worst.items()})
    intervals = [b - a for a, b in zip(watcher.received_ns, watcher.received_ns[1:],
                                       strict=False)]
    print(f'joint_states receipt intervals: median {statistics.median(intervals) / 1e6:.3f} '
          f'ms, max {max(intervals) / 1e6:.1f} ms')
    # Against the core's own sample path over the same samples: the node adds nothing.
    replayed = sample_replay(samples, DEFAULTS, change_time)
    assert_half_cycles(watcher.half_cycles, replayed, dict.fromkeys(HALF_CYCLE_FIELDS, 0.0))


# --- the recording ----------------------------------------------------------------------------
# The default record_topics (relative to the node's namespace; /diagnostics is remapped there).
RECORDED_TYPES = {
    'input_angle': 'std_msgs/msg/Float64', 'joint_states': 'sensor_msgs/msg/JointState',
    'events': 'diagnostic_msgs/msg/DiagnosticStatus',
    'plant_description': 'diagnostic_msgs/msg/DiagnosticStatus',
    'half_cycle': 'sensor_msgs/msg/JointState', 'decrement': 'std_msgs/msg/Float64',
    'half_period': 'std_msgs/msg/Float64',
    'predictions': 'diagnostic_msgs/msg/DiagnosticStatus',
    'diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}


Decoded = dict[str, list[Any]]


def read_with_rosbags(
        path: Path, namespace: str) -> tuple[dict[str, str], Decoded, dict[str, list[int]]]:
    """rosbags' view of ``path``: {topic: type}, every message decoded (by topic, in log-time
    order) and their log times [ns]; topics relative to ``namespace``."""
    with AnyReader([path]) as reader:
        assert all(c.topic.startswith(namespace + '/') for c in reader.connections)
        types = {c.topic[len(namespace) + 1:]: c.msgtype for c in reader.connections}
        decoded: Decoded = {topic: [] for topic in types}
        times: dict[str, list[int]] = {topic: [] for topic in types}
        for connection, timestamp, raw in reader.messages():
            topic = connection.topic[len(namespace) + 1:]
            decoded[topic].append(reader.deserialize(raw, connection.msgtype))
            times[topic].append(timestamp)
        assert reader.message_count == sum(len(v) for v in decoded.values())
    return types, decoded, times


def pairs(status: Any) -> dict[str, str]:
    """key/value pairs of a DiagnosticStatus from any decoder."""
    return {item.key: item.value for item in status.values}


def metadata_of(path: Path) -> dict[str, list[dict[str, str]]]:
    with path.open('rb') as stream:
        found: dict[str, list[dict[str, str]]] = {}
        for record in make_reader(stream).iter_metadata():
            found.setdefault(record.name, []).append(dict(record.metadata))
    return found


def common_tail(ours: Sequence[int], recorded: Sequence[int]) -> tuple[list[int], list[int]]:
    """Both sequences from the later of their first elements on (they started at different
    moments of discovery)."""
    start = max(ours[0], recorded[0])
    return [x for x in ours if x >= start], [x for x in recorded if x >= start]


@dataclass(frozen=True)
class RecordedRun:
    """One recorded run (a step of θi, both nodes stopped cleanly) that the recording tests
    read: the file, what the watcher got, the analysis's output and rosbags' view.
    ``diagnostics`` is the watcher's /diagnostics when the file was read (the analysis may
    publish one more while it shuts down, after its recorder has closed)."""

    path: Path
    watcher: Watcher
    events: Sequence[Event]
    analysis_output: str
    types: dict[str, str]
    decoded: Decoded
    log_times: dict[str, list[int]]
    diagnostics: tuple[Any, ...]

    @property
    def recorded_stamps(self) -> list[int]:
        """The recorded joint_states stamps [ns]."""
        return [stamp_ns(m.header.stamp) for m in self.decoded['joint_states']]


@pytest.fixture(scope='module')
def recorded_run(module_ros_domain_id: int,
                 tmp_path_factory: pytest.TempPathFactory) -> Iterator[RecordedRun]:
    """The run the recording tests share (one pair of node start-ups for all of them)."""
    del module_ros_domain_id  # requested for its environment (the private ROS_DOMAIN_ID)
    root = tmp_path_factory.mktemp('recorded_run')
    directory = root / 'rec'
    path = directory / 'run.mcap'
    env = dict(os.environ)

    def plant_node(*args: str) -> AbstractContextManager[NodeProcess]:
        return started('plant', args, env, root / 'plant')

    def analysis_node(*args: str, clean: bool = True) -> AbstractContextManager[NodeProcess]:
        return started('analysis', args, env, root / 'analysis', clean)

    watcher = Watcher(fresh_namespace())
    try:
        with running(plant_node, analysis_node, watcher, [], recording_args(directory),
                     'events') as (plant, analysis):
            change_time, events, expected = step_and_predict(watcher)
            wait_for_events(watcher, events)
            watcher.wait_for(lambda: len(watcher.half_periods) >= len(expected),
                             f'{len(expected)} half cycles')
            watcher.wait_for(lambda: {a.status[0].hardware_id for a in watcher.diagnostics} >= {
                'servo_plant', 'servo_analysis'}, 'diagnostics of both nodes')
            # Exact counts: the plant stops first, so nothing more is published to either
            # node, and it exits once both have acknowledged all it published; the barriers
            # return once each node has taken all that reached it.
            watcher.forget('plant_node')
            assert plant.stop() == 0
            watcher.analysis_barrier()
            watcher.barrier()
            assert analysis.stop() == 0
        types, decoded, log_times = read_with_rosbags(path, watcher.namespace)
        yield RecordedRun(path, watcher, events, analysis.output(), types, decoded, log_times,
                          tuple(watcher.diagnostics))
    finally:
        watcher.close()


def test_the_recording_holds_the_record_topics(recorded_run: RecordedRun) -> None:
    assert f'analysis_node: recorded {recorded_run.path}' in recorded_run.analysis_output
    assert recorded_run.types == RECORDED_TYPES


def test_what_the_test_and_the_analysis_published_is_recorded_once(
        recorded_run: RecordedRun) -> None:
    decoded, watcher = recorded_run.decoded, recorded_run.watcher
    assert [m.data for m in decoded['input_angle']] == [STEP]
    assert [list(m.position) for m in decoded['half_cycle']] == [
        list(m.position) for m in watcher.half_cycles]
    assert [m.data for m in decoded['decrement']] == watcher.decrements
    assert [m.data for m in decoded['half_period']] == watcher.half_periods
    assert [pairs(m) for m in decoded['predictions']] == [
        pairs(m) for m in watcher.predictions]
    assert len(watcher.predictions) == 1


def test_the_plant_description_and_events_are_all_recorded(recorded_run: RecordedRun) -> None:
    decoded, watcher = recorded_run.decoded, recorded_run.watcher
    assert [pairs(m) for m in decoded['plant_description']] == [
        d.values for d in watcher.descriptions]
    assert len(watcher.descriptions) == 1
    assert [(m.name, pairs(m)) for m in decoded['events']] == [
        (e.kind, e.values) for e in watcher.events]


def test_joint_states_are_recorded_without_a_gap_as_the_watcher_got_them(
        recorded_run: RecordedRun) -> None:
    """joint_states (1000 messages/s): no gap on the 10 ms grid from the first recorded sample
    (the node subscribed some time after the plant started) to the plant's last one, and the
    same samples as the watcher got."""
    decoded, watcher = recorded_run.decoded, recorded_run.watcher
    recorded = recorded_run.recorded_stamps
    assert recorded == list(range(recorded[0], recorded[-1] + 1, PERIOD_NS))
    # The watcher's barrier covers what had reached it; the plant's last samples may still be
    # on their way to it (the analysis had them: they are in the file).
    watcher.wait_for(lambda: recorded[-1] in watcher.stamps()[-5:],
                     "the plant's last recorded sample to reach the watcher too")
    ours = watcher.stamps()
    assert ours == list(range(ours[0], ours[-1] + 1, PERIOD_NS))
    assert ours[-1] == recorded[-1]
    assert recorded[-1] > round(recorded_run.events[-1].time * NS)  # the run went on past the stop
    mine, theirs = common_tail(ours, recorded)
    assert mine == theirs
    by_stamp = {stamp_ns(m.header.stamp): m for m in watcher.joint_states}
    for msg in decoded['joint_states'][-len(theirs):]:
        assert list(msg.position) == list(by_stamp[stamp_ns(msg.header.stamp)].position)


@pytest.mark.parametrize('hardware_id', ['servo_plant', 'servo_analysis'])
def test_diagnostics_are_not_lost_once_both_subscribers_are_there(
        recorded_run: RecordedRun, hardware_id: str) -> None:
    stamps_recorded = [stamp_ns(a.header.stamp) for a in recorded_run.decoded['diagnostics']
                       if a.status[0].hardware_id == hardware_id]
    stamps_ours = [stamp_ns(a.header.stamp) for a in recorded_run.diagnostics
                   if a.status[0].hardware_id == hardware_id]
    assert stamps_recorded and stamps_ours, hardware_id
    mine, theirs = common_tail(stamps_ours, stamps_recorded)
    assert mine == theirs, hardware_id


def test_log_times_are_the_analysis_sim_time_in_order(recorded_run: RecordedRun) -> None:
    """The analysis's clock, sim time (0 before its first /clock message), so a replay sees
    the samples in order."""
    recorded = recorded_run.recorded_stamps
    for topic, times in recorded_run.log_times.items():
        assert all(0 <= t < recorded[-1] + NS for t in times), (topic, min(times), max(times))
    assert recorded == sorted(recorded)  # rosbags yields log-time order


def test_the_metadata_holds_the_model_and_the_summary_counts_every_message(
        recorded_run: RecordedRun) -> None:
    metadata = metadata_of(recorded_run.path)
    assert metadata['servo_backlash'] == [{
        **{name: repr(getattr(DEFAULTS, name)) for name in PHYSICS},
        'software_version': __version__, 'model_source': 'plant_description',
        'parameter_set': '0', 'time_origin_ns': '0'}]
    counts = {topic: len(messages) for topic, messages in recorded_run.decoded.items()}
    with recorded_run.path.open('rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == sum(counts.values())


def test_mcap_ros2_reads_the_same_file(recorded_run: RecordedRun) -> None:
    watcher = recorded_run.watcher
    counts = {topic: len(messages) for topic, messages in recorded_run.decoded.items()}
    messages, counted = mcap_ros2_messages(recorded_run.path)
    assert counted == {watcher.name(topic): count for topic, count in counts.items()}
    assert [list(m.ros_msg.position) for m in messages
            if m.channel.topic == watcher.name('half_cycle')] == [
        list(m.position) for m in watcher.half_cycles]


# --- stopping the recorder --------------------------------------------------------------------
def test_sigterm_mid_run_leaves_a_finished_file(
        plant_node: StartNode, analysis_node: StartAnalysis, watcher: Watcher,
        tmp_path: Path) -> None:
    directory = tmp_path / 'rec'
    path = directory / 'run.mcap'
    with running(plant_node, analysis_node, watcher, [], recording_args(directory),
                 'events') as (_, analysis):
        watcher.step(STEP)
        watcher.wait_for(lambda: bool(watcher.half_cycles), 'a half cycle')
        watcher.analysis_barrier()  # the node has taken its own half_cycle message too
        watcher.forget('analysis_node')
        analysis.send(signal.SIGTERM)
        assert analysis.wait() == 0
        assert watcher.joint_states  # the plant goes on publishing: this was mid-run
    assert f'analysis_node: recorded {path}' in analysis.output()
    types, decoded, _ = read_with_rosbags(path, watcher.namespace)  # rosbags needs the summary
    assert types == RECORDED_TYPES
    assert all(decoded.values())
    with path.open('rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == sum(len(v) for v in decoded.values())


def test_sigkill_mid_run_leaves_a_prefix_that_recover_completes(
        plant_node: StartNode, analysis_node: StartAnalysis, watcher: Watcher,
        tmp_path: Path) -> None:
    directory = tmp_path / 'rec'
    path = directory / 'run.mcap'
    args = recording_args(directory, '-p', 'flush_interval:=0.25')
    with running(plant_node, analysis_node, watcher, [], args, 'events',
                 clean=False) as (_, analysis):
        size = path.stat().st_size
        watcher.step(STEP)
        watcher.wait_for(lambda: bool(watcher.half_cycles) and path.stat().st_size > size,
                         'a half cycle and a flush')
        watcher.forget('analysis_node')
        analysis.send(signal.SIGKILL)
        assert analysis.wait() == -signal.SIGKILL
    original = path.read_bytes()
    series = read_series(path)
    assert series.truncated
    # Only the footer is missing: the file ends with whole records, at a flush.
    assert len(series.problems) == 1 and 'no footer' in series.problems[0], series.problems
    assert series.message_counts[watcher.name('joint_states')] == series.motor_angle.size >= 1
    # The samples read are contiguous on the grid and equal the ones the watcher got.
    grid = [series.stamp_origin_ns + k * PERIOD_NS for k in range(series.motor_angle.size)]
    np.testing.assert_allclose(series.sample_time, [(g - grid[0]) / NS for g in grid],
                               rtol=0.0, atol=1e-9)
    ours = {stamp_ns(m.header.stamp): m for m in watcher.joint_states}
    shared = [k for k, g in enumerate(grid) if g in ours]
    assert shared and [float(series.motor_angle[k]) for k in shared] == [
        ours[grid[k]].position[0] for k in shared]
    assert max(ours) > grid[-1]  # the plant went on: the kill was mid-run
    total = sum(series.message_counts.values())
    assert len(stream_messages(path)) == total
    report = recover_file(path, directory / 'recovered.mcap')
    assert path.read_bytes() == original
    assert not report.source_complete and report.messages == total
    _, decoded, _ = read_with_rosbags(directory / 'recovered.mcap', watcher.namespace)
    # Every channel of the source is kept, those whose messages were all lost too.
    assert {watcher.name(topic): len(v) for topic, v in decoded.items() if v} == dict(
        series.message_counts)
    metadata = metadata_of(directory / 'recovered.mcap')
    assert 'servo_backlash' in metadata and 'recovered_from' in metadata


def test_an_existing_file_is_never_overwritten(
        analysis_node: StartAnalysis, tmp_path: Path) -> None:
    directory = tmp_path / 'rec'
    directory.mkdir()
    path = directory / 'run.mcap'
    original = b'\x89MCAP0\r\n an earlier recording'
    path.write_bytes(original)
    with analysis_node(*recording_args(directory), clean=False) as process:
        status = process.wait()
    assert status != 0
    errors = [line for line in process.output().splitlines()
              if line.startswith('analysis_node: error:')]
    assert len(errors) == 1, process.output()
    assert str(path) in errors[0] and 'never overwritten' in errors[0]
    assert 'Traceback' not in process.output()
    assert path.read_bytes() == original
    assert list(directory.iterdir()) == [path]


@pytest.mark.parametrize(('argument', 'name'), [
    ('source:=bogus', 'source'), ('flush_interval:=0.0', 'flush_interval')])
def test_bad_start_up_value_exits_with_one_line(
        analysis_node: StartAnalysis, tmp_path: Path, argument: str, name: str) -> None:
    directory = tmp_path / 'rec'
    with analysis_node(*recording_args(directory, '-p', argument), clean=False) as process:
        status = process.wait()
    assert status != 0
    output = process.output()
    errors = [line for line in output.splitlines() if line.startswith('analysis_node: error:')]
    assert len(errors) == 1 and name in errors[0], output
    assert 'Traceback' not in output
    assert not directory.exists() or not list(directory.iterdir())  # no recording started


# --- the model --------------------------------------------------------------------------------
OVERRIDE = PlantParams(2.0, 1.0, 1.0, 0.5)  # not the plant's


def test_model_override_replaces_the_plant_description_until_switched_off(
        plant_node: StartNode, analysis_node: StartAnalysis, watcher: Watcher,
        tmp_path: Path) -> None:
    directory = tmp_path / 'rec'
    args = recording_args(directory, '-p', 'model_override:=true', *(
        item for name in PHYSICS for item in ('-p', f'{name}:={getattr(OVERRIDE, name)!r}')))
    with running(plant_node, analysis_node, watcher, [], args, 'events'):
        assert params_of(values(watcher.predictions[-1])) == OVERRIDE
        assert params_of(watcher.descriptions[-1].values) == DEFAULTS
        change_time = watcher.step(STEP)
        events = core_step(DEFAULTS, change_time)
        # φ and Δ about the override's α, predictions from the override's model.
        expected = expected_half_cycles(events, OVERRIDE.backlash_half_width,
                                        lambda t: OVERRIDE)
        wait_for_events(watcher, events)
        watcher.wait_for(lambda: len(watcher.half_cycles) >= len(expected),
                         f'{len(expected)} half cycles')
        watcher.analysis_barrier()
        assert len(watcher.predictions) == 1  # the plant's description changed nothing
        # Switched off at run time: the plant's (latched, long received) model at once.
        (result,) = watcher.set_analysis_parameters({'model_override': False})
        assert result.successful, result.reason
        watcher.wait_for(lambda: len(watcher.predictions) >= 2, 'the plant model\'s predictions')
        watcher.analysis_barrier()
    assert_half_cycles(watcher.half_cycles, expected, exact_tolerances())
    assert params_of(values(watcher.predictions[1])) == DEFAULTS and len(watcher.predictions) == 2
    _, decoded, _ = read_with_rosbags(directory / 'run.mcap', watcher.namespace)
    assert len(decoded['plant_description']) == 1  # the node had the plant's all along
    models = metadata_of(directory / 'run.mcap')['servo_backlash']
    assert [m['model_source'] for m in models] == ['model_override', 'plant_description']
    for model, params in zip(models, (OVERRIDE, DEFAULTS), strict=True):
        assert {name: float(model[name]) for name in PHYSICS} == {
            name: getattr(params, name) for name in PHYSICS}


LIMIT_CYCLE = PlantParams(4.0, 1.0, 0.0, 1.0)  # C = 0: a stable limit cycle, it never stops
DAMPED = PlantParams(4.0, 1.0, 1.0, 1.0)


def test_a_plant_parameter_change_gives_new_predictions_and_restarts_the_chain(
        plant_node: StartNode, analysis_node: StartAnalysis, watcher: Watcher,
        tmp_path: Path) -> None:
    args = recording_args(tmp_path / 'rec')
    with running(plant_node, analysis_node, watcher, ['-p', 'coulomb_friction:=0.0'], args,
                 'events'):
        assert params_of(values(watcher.predictions[-1])) == LIMIT_CYCLE
        change_time = watcher.step(STEP)
        watcher.wait_for(lambda: len(watcher.half_cycles) >= 2, 'two half cycles')
        (result,) = watcher.set_plant_parameters({'coulomb_friction': 1.0})
        assert result.successful, result.reason
        switch_time = watcher.wait_for_event('parameter_change').time
        watcher.wait_for(lambda: len(watcher.predictions) >= 2, 'new predictions')
        plant = Plant(LIMIT_CYCLE)
        plant.advance(change_time)
        plant.set_input(STEP)
        plant.advance(switch_time)
        plant.set_params(DAMPED)
        plant.advance(switch_time + 40.0)
        events = tuple(plant.events)
        assert events[-1].kind is EventKind.STICK
        expected = expected_half_cycles(
            events, 1.0, lambda t: LIMIT_CYCLE if t < switch_time else DAMPED)
        wait_for_events(watcher, events)
        watcher.wait_for(lambda: len(watcher.half_cycles) >= len(expected),
                         f'{len(expected)} half cycles')
        watcher.analysis_barrier()
    assert params_of(values(watcher.predictions[-1])) == DAMPED
    assert [d.values['parameter_set'] for d in watcher.descriptions] == ['0', '1']
    assert_half_cycles(watcher.half_cycles, expected, exact_tolerances())
    records = [record_of(m) for m in watcher.half_cycles]
    before = [r for r in records if r['t_end'] <= switch_time]
    after = [r for r in records if r['t_start'] >= switch_time]
    assert len(before) >= 2 and len(after) >= 1
    assert len(before) + len(after) == len(records)  # none spans the change
    for record in records:  # each predicted with the model of its own half cycle
        assert abs(record['decrement_error']) <= EXACT
        assert abs(record['half_period_error']) <= EXACT
    assert len(watcher.predictions) == 2


def test_a_restarted_plant_brings_its_own_model(
        plant_node: StartNode, analysis_node: StartAnalysis, watcher: Watcher,
        tmp_path: Path) -> None:
    # Wall-clock time here: each plant's time origin is its start, so the restart shows.
    directory = tmp_path / 'rec'
    isolation = isolation_args(watcher.namespace)
    args = [*isolation, '-p', f'output_dir:={directory}', '-p', 'file_name:=run.mcap']
    with analysis_node(*args) as analysis:
        watcher.watch('analysis_node', analysis)
        with plant_node(*isolation) as first:
            watcher.watch('plant_node', first)
            watcher.wait_for(lambda: bool(watcher.predictions and watcher.descriptions),
                             'the description and the predictions', READY_TIMEOUT_S)
            watcher.forget('plant_node')
        # Parameter set 0 again, another time origin.
        with plant_node(*isolation, '-p', 'coulomb_friction:=1.0') as second:
            watcher.watch('plant_node', second)
            watcher.wait_for(lambda: len(watcher.predictions) >= 2
                             and len(watcher.descriptions) >= 2,
                             'the new description and predictions', READY_TIMEOUT_S)
            watcher.wait_for(lambda: (watcher.analysis_status() or {}).get(
                'plant_restarts') == '1', 'the restart in the diagnostics')
    assert [d.values['parameter_set'] for d in watcher.descriptions] == ['0', '0']
    assert [params_of(values(p)) for p in watcher.predictions] == [DEFAULTS, DAMPED]
    models = metadata_of(directory / 'run.mcap')['servo_backlash']
    assert [m['time_origin_ns'] for m in models] == [
        d.values['time_origin_ns'] for d in watcher.descriptions]
    assert float(models[-1]['coulomb_friction']) == 1.0
