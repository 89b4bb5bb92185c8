"""analysis_node as a ROS user meets it: best-effort joint_states, names in /diagnostics, its
diagnostics on wall time, bad names refused with one line, two plants in two namespaces, and a
noisy position-only plant analyzed from its samples, a half cycle settled only at the end of
the data.

References are independent of the node: rosbags reads the recordings, the offline core
(``simulate``, ``half_cycles_from_events``) gives the exact half cycles.
"""

from __future__ import annotations

import inspect
import math
from pathlib import Path
import signal
from typing import Any, TYPE_CHECKING

from analysis_helpers import (
    ANALYSIS_STATUS,
    HALF_CYCLE_FIELDS,
    isolation_args,
    NS,
    PLANT_FAST,
    READY_TIMEOUT_S,
    record_of,
    recording_args,
    running,
    stamp_ns,
    StartAnalysis,
    values,
    Watcher,
)
import numpy as np
import pytest
from rclpy.duration import Duration
from rclpy.publisher import Publisher
from rclpy.qos import ReliabilityPolicy
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from servo_backlash.core.halfcycles.analyzer import HalfCycleAnalyzer
from servo_backlash.core.halfcycles.halfcycle import half_cycles_from_events
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import EventKind
from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT
from servo_backlash.core.model.simulate import simulate, simulate_at
from servo_backlash.nodes.topic_recorder import check_file_name

if TYPE_CHECKING:
    from conftest import StartNode

pytestmark = pytest.mark.ros

DEFAULTS = PlantParams(4.0, 1.0, 2.5, 1.0)
STEP = 10.0


def recorded(path: Path) -> dict[str, int]:
    """rosbags' message count per topic of a recording."""
    counts: dict[str, int] = {}
    with AnyReader([path]) as reader:
        for connection, _, _ in reader.messages():
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
    return counts


def exits_with_one_line(process: object, word: str) -> str:
    """The single 'analysis_node: error:' line of a process that exited 2 by itself."""
    code = process.wait()  # type: ignore[attr-defined]
    output = process.output()  # type: ignore[attr-defined]
    errors = [line for line in output.splitlines() if line.startswith('analysis_node: error:')]
    assert code == 2, output
    assert len(errors) == 1 and word in errors[0], output
    assert 'Traceback' not in output
    return str(errors[0])


# --- QoS --------------------------------------------------------------------------------------
def test_best_effort_joint_states_are_analysed_and_recorded(
        plant_node: StartNode, analysis_node: StartAnalysis, watcher: Watcher,
        tmp_path: Path) -> None:
    """joint_states_qos:=sensor_data: the analysis subscribes best effort (a reliable reader
    would not match), so the samples reach the analysis and the recording."""
    directory = tmp_path / 'rec'
    isolation = isolation_args(watcher.namespace)
    topic = watcher.name('joint_states')
    with plant_node(*isolation, *PLANT_FAST, '-p', 'joint_states_qos:=sensor_data') as plant, \
            analysis_node(*isolation, *recording_args(directory, '-p', 'source:=samples')):
        watcher.watch('plant_node', plant)

        def ready() -> bool:
            readers = watcher.node.get_subscriptions_info_by_topic(topic)
            status = watcher.analysis_status()
            return (watcher.input_pub.get_subscription_count() >= 2 and status is not None
                    and bool(watcher.predictions) and watcher.streams_matched(samples=False)
                    and any(
                        info.node_name == 'servo_analysis'
                        and info.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
                        for info in readers))
        watcher.wait_for(ready, 'a best-effort joint_states reader of the analysis',
                         READY_TIMEOUT_S)
        watcher.step(STEP)
        watcher.wait_for(lambda: len(watcher.half_cycles) >= 2, 'two half cycles')
    counts = recorded(directory / 'run.mcap')
    assert counts.get(topic, 0) > 100, counts
    assert all(record_of(m)['input_angle'] == STEP for m in watcher.half_cycles)


# --- /diagnostics -----------------------------------------------------------------------------
def test_diagnostics_follow_the_wall_clock_under_fast_sim_time(
        plant_node: StartNode, analysis_node: StartAnalysis, watcher: Watcher,
        tmp_path: Path) -> None:
    """time_scale 20: one report a wall second is 20 s of sim time between the stamps (the
    stamps are the node's clock, sim time)."""
    args = recording_args(tmp_path / 'rec')
    with running(plant_node, analysis_node, watcher, ['-p', 'time_scale:=20.0'], args,
                 'events'):
        def reports() -> list[int]:
            return [stamp_ns(a.header.stamp) for a in list(watcher.diagnostics)
                    if any(s.name == watcher.name(ANALYSIS_STATUS) for s in a.status)]
        count = len(reports())
        watcher.wait_for(lambda: len(reports()) >= count + 3, 'three more reports')
        stamps = reports()[count:]
    gaps = [(b - a) / NS for a, b in zip(stamps, stamps[1:], strict=False)]
    assert all(gap > 8.0 for gap in gaps), gaps  # 20 s nominal; 1 s on a sim-time timer


def test_two_plants_in_two_namespaces_are_told_apart(
        plant_node: StartNode, analysis_node: StartAnalysis, watcher: Watcher,
        tmp_path: Path) -> None:
    """Plant and analysis under <ns>/a and under <ns>/b, all reporting on one <ns>/diagnostics:
    the statuses name their nodes, and each analysis reads only its own plant."""
    base = watcher.namespace
    shared = ['-r', f'/diagnostics:={base}/diagnostics']
    a, b = f'{base}/a', f'{base}/b'
    pub_a = watcher.node.create_publisher(Float64, f'{a}/input_angle', 10)

    def status(name: str) -> dict[str, str] | None:
        found = [s for array in list(watcher.diagnostics) for s in array.status
                 if s.name == name]
        return values(found[-1]) if found else None

    with plant_node('-r', f'__ns:={a}', *shared) as plant_a, \
            plant_node('-r', f'__ns:={b}', *shared) as plant_b, \
            analysis_node('-r', f'__ns:={a}', *shared, '-p', 'record:=false'), \
            analysis_node('-r', f'__ns:={b}', *shared, '-p', 'record:=false'):
        watcher.watch('plant a', plant_a)
        watcher.watch('plant b', plant_b)
        names = [f'{ns}/{node}' for ns in (a, b)
                 for node in ('servo_plant: simulation', 'servo_analysis: half cycles')]
        watcher.wait_for(lambda: all(status(name) is not None for name in names)
                         and pub_a.get_subscription_count() >= 2
                         and all(status(name)['source'] == 'events'  # type: ignore[index]
                                 for name in names[1::2]),
                         'four named statuses', READY_TIMEOUT_S)
        pub_a.publish(Float64(data=STEP))
        watcher.wait_for(lambda: int(status(names[1])['half_cycles']) >= 1,  # type: ignore[index]
                         'a half cycle in namespace a')
        watcher.barrier()
        watcher.wait_for(lambda: len([x for x in list(watcher.diagnostics) if any(
            s.name == names[3] for s in x.status)]) >= 2, 'a later report of analysis b')
        final = {name: status(name) for name in names}
    assert final[names[0]]['inputs_accepted'] == '1'  # type: ignore[index]
    assert final[names[2]]['inputs_accepted'] == '0'  # type: ignore[index]
    assert final[names[3]]['half_cycles'] == '0'  # type: ignore[index]
    assert final[names[3]]['plant_restarts'] == '0'  # type: ignore[index]


# --- bad names --------------------------------------------------------------------------------
@pytest.mark.parametrize('topic', ['bad name', '1abc', 'a//b'])
def test_a_bad_record_topic_exits_with_one_line_and_leaves_no_file(
        analysis_node: StartAnalysis, tmp_path: Path, topic: str) -> None:
    directory = tmp_path / 'rec'
    with analysis_node('-p', f'output_dir:={directory}', '-p', 'file_name:=run.mcap',
                       '-p', f'record_topics:=[joint_states, "{topic}"]',
                       clean=False) as process:
        line = exits_with_one_line(process, 'record_topics')
    assert repr(topic) in line
    assert not directory.exists() or list(directory.iterdir()) == []


@pytest.mark.parametrize('name', ['../escape.mcap', 'sub/run.mcap', '..', 'ABSOLUTE'])
def test_a_file_name_outside_output_dir_is_refused(
        analysis_node: StartAnalysis, tmp_path: Path, name: str) -> None:
    directory = tmp_path / 'out' / 'rec'
    if name == 'ABSOLUTE':
        name = str(tmp_path / 'abs.mcap')
    with analysis_node('-p', f'output_dir:={directory}', '-p', f'file_name:={name}',
                       clean=False) as process:
        exits_with_one_line(process, 'file_name')
    assert sorted(p.name for p in tmp_path.rglob('*.mcap')) == []
    assert not directory.exists()


@pytest.mark.parametrize('parameter', ['motor_joint', 'load_joint'])
def test_an_empty_joint_name_is_refused(
        analysis_node: StartAnalysis, tmp_path: Path, parameter: str) -> None:
    with analysis_node('-p', f"{parameter}:=''", '-p', 'record:=false',
                       clean=False) as process:
        exits_with_one_line(process, f'{parameter} must not be empty')


@pytest.mark.parametrize(('name', 'reason'), [
    ('run.mcap', None), ('.hidden.mcap', None), ('../x.mcap', 'file_name'),
    ('a/b.mcap', 'file_name'), ('/abs.mcap', 'file_name'), ('.', 'file_name')])
def test_check_file_name(name: str, reason: str | None) -> None:
    got = check_file_name(name)
    assert (got is None) if reason is None else (got is not None and reason in got)


def test_the_missing_joint_warning_names_only_the_missing_joint(
        plant_node: StartNode, analysis_node: StartAnalysis, watcher: Watcher,
        tmp_path: Path) -> None:
    args = ['-p', 'record:=false', '-p', 'source:=samples', '-p', 'load_joint:=j1',
            '-p', 'use_sim_time:=true']
    with running(plant_node, analysis_node, watcher, [], args, 'samples') as (_, analysis):
        watcher.wait_for(lambda: 'lacks the joint' in analysis.output(), 'the warning')
        line = next(x for x in analysis.output().splitlines() if 'lacks the joint' in x)
    missing = line.split('(it has')[0]
    assert "lacks the joint 'j1'" in missing and "'motor'" not in missing, line


# --- a noisy, position-only plant -------------------------------------------------------------
NOISY = ('-p', f'encoder_resolution:={TWELVE_BIT!r}', '-p', 'position_noise:=0.0003',
         '-p', 'noise_seed:=3', '-p', 'publish_velocity:=false')


@pytest.mark.skipif(
    'noise_level' not in inspect.signature(HalfCycleAnalyzer.__init__).parameters,
    reason='the core HalfCycleAnalyzer has no noise_level yet (the sample detector)')
def test_a_noisy_position_only_plant_gives_the_exact_half_cycles_online(
        plant_node: StartNode, analysis_node: StartAnalysis, watcher: Watcher,
        tmp_path: Path) -> None:
    """12-bit counts, 0.3 mrad noise, no velocity: online from samples, the half cycles of
    the plant's exact events (count equal; t_start within 10 ms, Δ within 5e-3)."""
    args = recording_args(tmp_path / 'rec', '-p', 'source:=samples')
    with running(plant_node, analysis_node, watcher, NOISY, args, 'samples'):
        assert all(len(m.velocity) == 0 for m in watcher.joint_states)
        change_time = watcher.step(STEP)
        events = simulate(DEFAULTS, [change_time], [STEP], change_time + 40.0, 1.0).events
        assert events[-1].kind is EventKind.STICK
        exact = half_cycles_from_events(events, 1.0)
        stop_ns = round(events[-1].time * NS)
        watcher.wait_for(lambda: bool(watcher.joint_states) and stamp_ns(
            watcher.joint_states[-1].header.stamp) > stop_ns + NS, 'samples after the stop')
        watcher.wait_for(lambda: len(watcher.half_cycles) >= len(exact),
                         f'{len(exact)} half cycles')
        watcher.analysis_barrier()
        watcher.barrier()
    got = [record_of(m) for m in watcher.half_cycles]
    assert len(got) == len(exact), ([(r['t_start'], r['t_end'], r['amplitude'], r['input_angle'])
                                     for r in got], change_time, exact)
    for record, cycle in zip(got, exact, strict=True):
        assert abs(record['t_start'] - cycle.t_start) <= 0.010, (record, cycle)
        assert abs(record['decrement'] - cycle.decrement) <= 5e-3 or (
            math.isnan(cycle.decrement) and math.isnan(record['decrement'])), (record, cycle)


# --- the end of the data ---------------------------------------------------------------------
WARM_UP_S = 3.0  # [s] of rest before the step (the detector's noise estimate)
SAMPLE_S = 0.01


def stamped_readings(end: float) -> tuple[list[int], np.ndarray, np.ndarray]:
    """NOISY-like readings of a step at t = WARM_UP_S from rest at 0, every SAMPLE_S until
    ``end`` [s]: stamps [ns], motor and load angles [rad]."""
    steps = range(round(end / SAMPLE_S))
    times = np.array([k * SAMPLE_S for k in steps])
    readings = simulate_at(DEFAULTS, [WARM_UP_S], [STEP], times,
                           encoder=Encoder(TWELVE_BIT, 3e-4, 3))
    return [round(k * SAMPLE_S * NS) for k in steps], readings.motor_angle, readings.load_angle


def ends_before_the_detector_settles(first_end: float) -> tuple[
        float, list[tuple[float, float]]]:
    """An end of the data [s] after ``first_end`` (the end of the first exact half cycle)
    where the core's sample detector, fed ``stamped_readings`` as the node feeds them, has
    settled nothing online but its ``flush`` gives half cycles; with their (t_start, t_end)
    on the node's time axis (from the first sample)."""
    for end in np.arange(first_end + SAMPLE_S, first_end + 1.0, SAMPLE_S):
        analyzer = HalfCycleAnalyzer(DEFAULTS)
        online = [analyzer.on_sample(stamp / NS, float(motor), float(load))
                  for stamp, motor, load in zip(*stamped_readings(float(end)), strict=True)]
        flushed = analyzer.flush()
        if not any(online) and flushed:
            return float(end), [(c.measured.t_start, c.measured.t_end) for c in flushed]
    pytest.fail('the sample detector settles every half cycle online here: no end of data '
                'for this test')


def received_and_taken(publisher: Publisher, watcher: Watcher) -> None:
    """Every reader acknowledged what ``publisher`` sent (the analysis's reader may match
    after our writer did, and then get the samples later), and the analysis took it."""
    assert publisher.wait_for_all_acked(Duration(seconds=READY_TIMEOUT_S))
    watcher.analysis_barrier()


@pytest.mark.parametrize('stop', [signal.SIGINT, signal.SIGTERM])
def test_a_half_cycle_settled_only_at_the_end_is_published_and_recorded(
        analysis_node: StartAnalysis, watcher: Watcher, tmp_path: Path,
        stop: signal.Signals) -> None:
    """The samples end shortly after a reversal (a plant stopped): the half cycle the
    detector closes only at the end of the data is in the recording once the node stops."""
    events = simulate(DEFAULTS, [WARM_UP_S], [STEP], 40.0, 1.0).events
    first = half_cycles_from_events(events, 1.0)[0]
    end, flushed = ends_before_the_detector_settles(first.t_end)
    directory = tmp_path / 'rec'
    with analysis_node(*isolation_args(watcher.namespace), '-p', 'model_override:=true',
                       '-p', 'source:=samples', '-p', f'output_dir:={directory}',
                       '-p', 'file_name:=run.mcap') as analysis:
        watcher.watch('analysis_node', analysis)
        topic = watcher.name('joint_states')
        samples = watcher.joint_states_publisher()
        watcher.wait_for(lambda: watcher.node.count_subscribers(topic) >= 2
                         and samples.get_subscription_count() >= 2,
                         'the analysis to subscribe to joint_states', READY_TIMEOUT_S)
        origin_ns = 1_000 * NS  # (the node's time axis starts at its first sample, t = 0)
        readings = list(zip(*stamped_readings(end), strict=True))
        assert len(readings) < 1000  # the analysis's reader holds 1000 (KEEP_LAST)
        for stamp, motor, load in readings:
            msg = JointState(name=['motor', 'load'], position=[float(motor), float(load)])
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(origin_ns + stamp, NS)
            samples.publish(msg)
        received_and_taken(samples, watcher)
        assert len(watcher.half_cycles) == 0  # nothing settled online
        watcher.forget('analysis_node')
        assert analysis.stop(stop) == 0, analysis.output()
    with AnyReader([directory / 'run.mcap']) as reader:
        connections = [c for c in reader.connections if c.topic == watcher.name('half_cycle')]
        messages: list[Any] = [reader.deserialize(data, c.msgtype)
                               for c, _, data in reader.messages(connections=connections)]
    records = [dict(zip(HALF_CYCLE_FIELDS, m.position, strict=True)) for m in messages]
    got = [(r['t_start'], r['t_end']) for r in records]
    assert len(got) == len(flushed), (got, flushed)  # (the core fed the same samples)
    for pair, expected in zip(got, flushed, strict=True):
        assert pair == pytest.approx(expected, abs=1e-12), (got, flushed)
    # The judge of the half cycle itself: the exact events (10 ms: one sample period).
    assert got[-1] == pytest.approx((first.t_start, first.t_end), abs=0.010), (got, first)


def test_an_integer_for_a_double_is_taken_by_the_analysis_too(
        plant_node: StartNode, analysis_node: StartAnalysis, watcher: Watcher) -> None:
    """``-p velocity_constant:=4`` at start-up and an INTEGER value at run time: taken as the
    double (rclpy alone refuses both as a type change)."""
    args = ['-p', 'record:=false', '-p', 'use_sim_time:=true', '-p', 'model_override:=true',
            '-p', 'velocity_constant:=4', '-p', 'coulomb_friction:=1']
    with running(plant_node, analysis_node, watcher, [], args, 'events'):
        results = watcher.set_analysis_parameters({'coulomb_friction': 2})
        watcher.wait_for(lambda: len(watcher.predictions) >= 2, 'the new predictions')
    assert [r.successful for r in results] == [True], results
    first, second = (values(status) for status in watcher.predictions[-2:])
    assert (first['velocity_constant'], first['coulomb_friction']) == ('4.0', '1.0')
    assert (second['velocity_constant'], second['coulomb_friction']) == ('4.0', '2.0')


def test_the_analysis_says_it_is_ready_and_that_it_waits_for_clock(
        analysis_node: StartAnalysis, watcher: Watcher, ros_domain_id: int) -> None:
    namespace = watcher.namespace
    with analysis_node(*isolation_args(namespace), '-p', 'record:=false',
                       '-p', 'use_sim_time:=true') as process:
        watcher.watch('analysis_node', process)
        watcher.wait_for(lambda: 'waits for /clock' in process.output(), 'the clock line')
        output = process.output()
    ready = [line for line in output.splitlines() if 'ready: ' in line]
    assert len(ready) == 1, output
    assert f'ready: {namespace}/servo_analysis on ROS_DOMAIN_ID {ros_domain_id}' in ready[0]
    assert f'{namespace}/half_cycle' in ready[0] and f'{namespace}/joint_states' in ready[0]
    assert f'{namespace}/servo_analysis waits for /clock' in output
