"""load_recording: the samples, accepted inputs and exact events of a recording in one pass.

References are the simulation that produced each file (its samples and exact event log) and
the values written, never a value read back through servo_backlash.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from analyze_samples import (
    jittered_times,
    model_metadata,
    STEP,
    write_foreign_layout,
    write_recording,
)
import numpy as np
import pytest

from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import EventKind
from servo_backlash.core.model.simulate import simulate, simulate_at, SimulationResult
from servo_backlash.recording import reader
from servo_backlash.recording.errors import RecordingError
from servo_backlash.recording.load import load_recording, RecordingOptions

FRICTION = PlantParams(4.0, 1.0, 2.5, 1.0)
LEAD_S = 0.5
STAMP_TOL = 1e-9  # stamps are whole nanoseconds


@pytest.fixture(scope='module')
def run() -> SimulationResult:
    return simulate(FRICTION, [0.0], [STEP], 8.0, 200.0)


@pytest.fixture(scope='module')
def ours(tmp_path_factory: pytest.TempPathFactory, run: SimulationResult) -> Path:
    return write_recording(tmp_path_factory.mktemp('ours') / 'r.mcap', run, lead_s=LEAD_S,
                           metadata=model_metadata(FRICTION))


def test_our_recording_on_the_stamp_axis(ours: Path, run: SimulationResult) -> None:
    recording = load_recording(ours)
    assert recording.time_source == 'stamp' and recording.clock_offset == 0.0
    np.testing.assert_allclose(recording.time, run.t + LEAD_S, rtol=0, atol=STAMP_TOL)
    assert recording.motor_angle is not None and recording.load_angle is not None
    np.testing.assert_array_equal(recording.motor_angle, run.motor_angle)
    np.testing.assert_array_equal(recording.load_angle, run.load_angle)
    assert recording.motor_velocity is not None
    np.testing.assert_array_equal(recording.motor_velocity, run.motor_velocity)
    assert len(recording.events) == len(run.events)
    for (offset, event), exact in zip(recording.events, run.events, strict=True):
        assert event.kind is exact.kind
        assert event.time + offset == pytest.approx(exact.time + LEAD_S, abs=STAMP_TOL)
    assert recording.input_source == 'events'
    changes = [e for e in run.events if e.kind is EventKind.INPUT_CHANGE]
    np.testing.assert_allclose(recording.input_time, [e.time + LEAD_S for e in changes],
                               atol=STAMP_TOL, rtol=0)
    assert list(recording.input_value) == [STEP] * len(changes)
    assert float(recording.stored_model['coulomb_friction']) == 2.5
    assert recording.events_topic == '/servo/events' and not recording.truncated
    assert not recording.time.flags.writeable


def test_the_file_is_scanned_once(ours: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[object] = []
    real = reader.scan

    def counting(*args: Any, **kwargs: Any) -> Any:
        calls.append(args[0])
        return real(*args, **kwargs)

    monkeypatch.setattr(reader, 'scan', counting)
    assert len(load_recording(ours).events) > 0
    assert len(calls) == 1


@pytest.mark.parametrize(('inputs', 'limit', 'expected', 'rejected'), [
    (((0.0, STEP), (2.0, math.nan), (3.0, -4.0)), None, [STEP, -4.0], 1),
    (((0.0, STEP), (2.0, 5000.0), (3.0, math.inf)), '1000.0', [STEP], 2),
    (((0.0, STEP), (2.0, 5000.0)), None, [STEP, 5000.0], 0),
])
def test_topic_inputs_without_the_rejected_values(
        tmp_path: Path, run: SimulationResult, inputs: tuple[tuple[float, float], ...],
        limit: str | None, expected: list[float], rejected: int) -> None:
    metadata = model_metadata(FRICTION)
    if limit is not None:
        metadata['servo_backlash']['input_limit'] = limit
    path = write_recording(tmp_path / 'r.mcap', run, inputs=inputs, events=False,
                           lead_s=LEAD_S, metadata=metadata)
    recording = load_recording(path)
    assert recording.input_source == 'topic' and recording.events == ()
    assert list(recording.input_value) == expected
    assert recording.rejected_inputs == rejected


def test_events_are_the_input_history_over_the_topic(tmp_path: Path,
                                                     run: SimulationResult) -> None:
    """The topic holds a value the plant never took (5000 rad): the events say so."""
    path = write_recording(tmp_path / 'r.mcap', run, inputs=((0.0, STEP), (1.0, 5000.0)),
                           lead_s=LEAD_S)
    recording = load_recording(path)
    assert recording.input_source == 'events'
    assert set(recording.input_value.tolist()) == {STEP}


@pytest.mark.parametrize(('start', 'end'), [(1.0, 3.0), (None, 2.0), (2.5, None)])
def test_window_on_the_time_axis(ours: Path, run: SimulationResult, start: float | None,
                                 end: float | None) -> None:
    recording = load_recording(ours, RecordingOptions(start=start, end=end))
    axis = run.t + LEAD_S
    low, high = start if start is not None else -np.inf, end if end is not None else np.inf
    inside = (axis >= low + STAMP_TOL) & (axis < high - STAMP_TOL)
    near = (axis >= low - STAMP_TOL) & (axis < high + STAMP_TOL)
    assert np.count_nonzero(inside) <= recording.sample_count <= np.count_nonzero(near)
    assert np.all(recording.time >= low) and np.all(recording.time < high)
    for offset, event in recording.events:
        assert low <= event.time + offset < high
    step_at = LEAD_S  # the step of the run, on the axis
    assert recording.initial_input == (STEP if start is not None and start > step_at else 0.0)


@pytest.mark.parametrize(('options', 'error', 'match'), [
    (RecordingOptions(start=2.0, end=1.0), ValueError, 'must be before'),
    (RecordingOptions(joint_names=(None, None)), ValueError, 'at least one named'),
    (RecordingOptions(joint_topic='nothing'), RecordingError, "'nothing' not found"),
    (RecordingOptions(joint_names=('motor', 'arm')), RecordingError, "no joint 'arm'"),
])
def test_bad_options_raise(ours: Path, options: RecordingOptions, error: type[Exception],
                           match: str) -> None:
    with pytest.raises(error, match=match):
        load_recording(ours, options)


# --- a foreign layout, written by mcap_ros2 ---------------------------------------------------

@pytest.fixture(scope='module')
def jittered() -> SimulationResult:
    """Exact samples at 1 kHz instants jittered by ±0.2 ms."""
    return simulate_at(FRICTION, [0.0], [STEP], jittered_times(3.0, 1000.0))


@pytest.mark.parametrize('names', [('j1_motor', 'j1'), (None, 'j1'), ('j1_motor', None)])
def test_foreign_layout_at_its_own_stamps(tmp_path: Path, jittered: SimulationResult,
                                          names: tuple[str | None, str | None]) -> None:
    run = jittered
    stamps, logs = write_foreign_layout(tmp_path / 'f.mcap', run)
    assert np.any(np.diff(stamps[np.argsort(logs, kind='stable')]) < 0)  # log order differs
    recording = load_recording(tmp_path / 'f.mcap', RecordingOptions(
        joint_names=names, input_topic='setpoint'))
    order = np.argsort(stamps, kind='stable')
    assert recording.time_source == 'stamp'
    np.testing.assert_allclose(recording.time, run.t[order], rtol=0, atol=STAMP_TOL)
    np.testing.assert_array_equal(order, np.arange(order.size))  # the run's own order
    assert recording.motor_velocity is None
    for got, values, name in ((recording.motor_angle, run.motor_angle, names[0]),
                              (recording.load_angle, run.load_angle, names[1])):
        if name is None:
            assert got is None
        else:
            assert got is not None
            np.testing.assert_array_equal(got, values[order])
    assert recording.input_source == 'topic' and list(recording.input_value) == [STEP]
    assert recording.joint_topic == '/rig/joint_states'


def test_stamps_on_another_clock_join_the_log_axis(tmp_path: Path,
                                                   jittered: SimulationResult) -> None:
    """Stamps from a sim clock near 0 while the log times are wall time."""
    stamps, logs = write_foreign_layout(tmp_path / 'f.mcap', jittered,
                                        stamp_base_ns=5 * 10**9)
    recording = load_recording(tmp_path / 'f.mcap', RecordingOptions(
        joint_names=('j1_motor', 'j1')))
    lag_ns = np.median(logs - stamps)
    assert recording.clock_offset == pytest.approx(lag_ns * 1e-9, abs=1e-9)
    order = np.argsort(stamps, kind='stable')
    np.testing.assert_allclose(np.diff(recording.time), np.diff(stamps[order]) * 1e-9,
                               rtol=0, atol=STAMP_TOL)
    assert 0.0 <= recording.time[0] < 0.02


def _write_twice(path: Path, result: SimulationResult, every: int) -> int:
    """Our samples on /hw/joint_states (positions only, logged 1 ms after their stamps), every
    ``every``-th message recorded twice; the input on /hw/setpoint. Returns the repeats."""
    from analyze_samples import JOINT_STATE_DEF, ns, T0_NS
    from mcap_ros2.writer import Writer as Ros2Writer

    repeats = 0
    with path.open('xb') as stream:
        writer = Ros2Writer(stream)
        joint = writer.register_msgdef('sensor_msgs/msg/JointState', JOINT_STATE_DEF)
        floats = writer.register_msgdef('std_msgs/msg/Float64', 'float64 data')
        writer.write_message('/hw/setpoint', floats, {'data': STEP}, log_time=T0_NS)
        for k in range(result.t.size):
            stamp = T0_NS + ns(float(result.t[k]))
            message = {'header': {'stamp': {'sec': stamp // 10**9, 'nanosec': stamp % 10**9},
                                  'frame_id': ''},
                       'name': ['motor', 'load'], 'velocity': [], 'effort': [],
                       'position': [float(result.motor_angle[k]), float(result.load_angle[k])]}
            for _ in range(2 if k % every == 0 else 1):
                writer.write_message('/hw/joint_states', joint, message,
                                     log_time=stamp + 1_000_000)
            repeats += k % every == 0
        writer.finish()
    return repeats


@pytest.mark.parametrize('every', [1, 7])
def test_a_sample_recorded_twice_is_left_out_and_the_stamps_kept(
        tmp_path: Path, jittered: SimulationResult, every: int) -> None:
    """A message recorded twice (same stamp, same angles) does not send the whole file to
    log times: the repeat is dropped, the stamps stay the axis, and a warning says so."""
    path = tmp_path / 'twice.mcap'
    repeats = _write_twice(path, jittered, every)
    recording = load_recording(path, RecordingOptions(input_topic='/hw/setpoint'))
    assert recording.time_source == 'stamp'
    np.testing.assert_allclose(recording.time, jittered.t, rtol=0, atol=STAMP_TOL)
    assert recording.motor_angle is not None
    np.testing.assert_array_equal(recording.motor_angle, jittered.motor_angle)
    assert recording.warnings == (
        f'{repeats} duplicate samples (same stamp, same angles) left out',)


def test_no_input_anywhere_is_a_warning_naming_the_float64_topics(
        tmp_path: Path, jittered: SimulationResult) -> None:
    path = tmp_path / 'hw.mcap'
    write_foreign_layout(path, jittered)
    names = ('j1_motor', 'j1')
    unnamed = load_recording(path, RecordingOptions(joint_names=names))
    assert unnamed.input_source == 'none' and unnamed.initial_input == 0.0
    assert len(unnamed.warnings) == 1
    assert 'θi is taken as 0 rad' in unnamed.warnings[0]
    assert 'Float64 topics here: /rig/setpoint' in unnamed.warnings[0]
    named = load_recording(path, RecordingOptions(joint_names=names, input_topic='/rig/setpoint'))
    assert named.input_source == 'topic' and named.warnings == ()


@pytest.mark.parametrize('stamp_clock_s', [-1_700_000_000.0, 30.0])
def test_samples_and_events_of_a_plant_on_another_clock_share_the_axis(
        tmp_path: Path, run: SimulationResult, stamp_clock_s: float) -> None:
    """A sim-time plant: its stamps and its events' time origin on its own clock, far from
    the log times. Samples and events move onto the log axis by the same offset."""
    path = write_recording(tmp_path / 'sim.mcap', run, lead_s=LEAD_S,
                           stamp_clock_ns=int(stamp_clock_s * 1e9))
    recording = load_recording(path)
    assert recording.time_source == 'stamp'
    assert recording.clock_offset == pytest.approx(-stamp_clock_s, abs=1e-3)
    lag = recording.time[0] - run.t[0]  # the axis puts the first sample here
    for offset, event in recording.events:
        exact = next(e for e in run.events if e.time == event.time)
        assert event.time + offset == pytest.approx(exact.time + lag, abs=1e-6)
    changes = [e.time for e in run.events if e.kind is EventKind.INPUT_CHANGE]
    np.testing.assert_allclose(recording.input_time, np.array(changes) + lag, atol=1e-6)
