"""Replay fuzz: mutated and truncated bytes of a valid recording never give a traceback.

``analyze`` must end with exit 0 (read), 1 (read, but no half cycle left) or 2 (a damaged or
unreadable file, one line on stderr) whatever the bytes are.
"""

from __future__ import annotations

from pathlib import Path

from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from servo_backlash.cli.main import main
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.simulate import simulate
from servo_backlash.recording.writer import McapRecorder

PARAMS = PlantParams(4.0, 1.0, 2.5, 1.0)


@pytest.fixture(scope='module')
def recording(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    """A small valid recording: 12 s of the exact plant at 50 Hz, a step at t = 0.5 s."""
    result = simulate(PARAMS, [0.5], [10.0], 12.0, 50.0)
    path = tmp_path_factory.mktemp('fuzz') / 'valid.mcap'
    with McapRecorder(path, chunk_size=4096, fsync=False) as recorder:
        recorder.add_channel('/joint_states', 'sensor_msgs/msg/JointState')
        recorder.add_channel('/input_angle', 'std_msgs/msg/Float64')
        recorder.add_metadata('servo_backlash', {k: repr(v) for k, v in
                                                 PARAMS.as_dict().items()})
        base = 1_000_000_000
        recorder.write('/input_angle', serialize_message(Float64(data=10.0)), base + 500_000_000)
        for k in range(result.t.size):
            msg = JointState()
            ns = base + round(float(result.t[k]) * 1e9)
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
            msg.name = ['motor', 'load']
            msg.position = [float(result.motor_angle[k]), float(result.load_angle[k])]
            msg.velocity = [float(result.motor_velocity[k]), 0.0]
            msg.effort = [0.0, 0.0]
            recorder.write('/joint_states', serialize_message(msg), ns)
    return path.read_bytes()


def run_analyze(path: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    code = main(['analyze', str(path), '--json', '--quiet'])
    return code, capsys.readouterr().err


def test_the_valid_recording_is_analysed(
        recording: bytes, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / 'valid.mcap'
    path.write_bytes(recording)
    code, err = run_analyze(path, capsys)
    assert (code, err) == (0, '')


@settings(max_examples=60, deadline=None, suppress_health_check=[
    HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_mutated_bytes_never_give_a_traceback(
        recording: bytes, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        data: st.DataObject) -> None:
    blob = bytearray(recording)
    kind = data.draw(st.sampled_from(['truncate', 'flip', 'splice', 'zero_run']))
    if kind == 'truncate':
        blob = blob[:data.draw(st.integers(0, len(blob) - 1))]
    elif kind == 'flip':
        for _ in range(data.draw(st.integers(1, 16))):
            at = data.draw(st.integers(0, len(blob) - 1))
            blob[at] ^= data.draw(st.integers(1, 255))
    elif kind == 'splice':
        at = data.draw(st.integers(0, len(blob)))
        blob[at:at] = data.draw(st.binary(min_size=1, max_size=64))
    else:
        at = data.draw(st.integers(0, len(blob) - 1))
        blob[at:at + data.draw(st.integers(1, 512))] = b'\0' * 512
    path = tmp_path / f'mutated_{kind}.mcap'
    path.write_bytes(bytes(blob))
    code, err = run_analyze(path, capsys)
    assert code in (0, 1, 2), err
    assert 'Traceback' not in err
    lines = [line for line in err.splitlines() if line]
    # One line per warning (what was assumed or left out), at most one error line.
    assert all(line.startswith(('servo-backlash: warning: ', 'servo-backlash: error: '))
               for line in lines), err
    assert sum(line.startswith('servo-backlash: error: ') for line in lines) <= 1, err
    assert len(lines) == len(set(lines)), err
    if code:
        assert lines, err
