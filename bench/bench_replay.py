"""Replay throughput: servo_backlash's read_series against rosbags on the same MCAP file.

Writes a JointState recording (500 Hz, ``--hours`` long; 1 h = 1.8 M messages) with
McapRecorder into a temporary directory, then times

* ``read_series(path)`` (our scan + vectorised CDR decoding), and
* rosbags: ``AnyReader([path])``, every message through ``reader.deserialize`` (that is
  ``Typestore.deserialize_cdr``) and its two positions taken,

and prints messages per second of each and their ratio. Run:
``.venv/bin/python bench/bench_replay.py [--hours 0.1]``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import struct
import sys
import tempfile
import time

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.typesys import get_typestore, Stores  # noqa: E402

from servo_backlash.recording.reader import read_series  # noqa: E402
from servo_backlash.recording.writer import McapRecorder  # noqa: E402

TOPIC = '/servo/joint_states'
START_NS = 1_700_000_000_000_000_000
_SENTINELS = (1.25e-300, 2.5e-300, 3.75e-300, 5.0e-300)


def _template() -> tuple[bytes, list[int], int]:
    """A JointState CDR made by rosbags, and where its 4 floats and its stamp lie."""
    store = get_typestore(Stores.ROS2_JAZZY)
    joint_state = store.types['sensor_msgs/msg/JointState']
    header = store.types['std_msgs/msg/Header']
    stamp = store.types['builtin_interfaces/msg/Time']
    import numpy as np
    message = joint_state(
        header=header(stamp=stamp(sec=123456789, nanosec=987654321), frame_id='base'),
        name=['motor', 'load'], position=np.array(_SENTINELS[:2]),
        velocity=np.array(_SENTINELS[2:]), effort=np.zeros(2))
    data = bytes(store.serialize_cdr(message, 'sensor_msgs/msg/JointState'))
    places = [data.index(struct.pack('<d', value)) for value in _SENTINELS]
    return data, places, data.index(struct.pack('<iI', 123456789, 987654321))


def write_recording(path: Path, hours: float, rate_hz: float = 500.0) -> int:
    """Write the recording; returns the number of messages."""
    template, places, stamp_at = _template()
    count = int(round(hours * 3600.0 * rate_hz))
    period_ns = int(round(1e9 / rate_hz))
    buffer = bytearray(template)
    with McapRecorder(path, fsync=False) as recorder:
        recorder.add_channel(TOPIC, 'sensor_msgs/msg/JointState')
        for index in range(count):
            t_ns = START_NS + index * period_ns
            phase = index / rate_hz
            struct.pack_into('<iI', buffer, stamp_at, t_ns // 1_000_000_000,
                             t_ns % 1_000_000_000)
            struct.pack_into('<d', buffer, places[0], math.sin(phase))
            struct.pack_into('<d', buffer, places[1], 0.9 * math.sin(phase))
            struct.pack_into('<d', buffer, places[2], math.cos(phase))
            struct.pack_into('<d', buffer, places[3], 0.9 * math.cos(phase))
            recorder.write(TOPIC, bytes(buffer), t_ns)
    return count


def time_ours(path: Path) -> tuple[float, int]:
    began = time.perf_counter()
    series = read_series(path)
    return time.perf_counter() - began, int(series.motor_angle.size)


def time_rosbags(path: Path) -> tuple[float, int]:
    began = time.perf_counter()
    count = 0
    with AnyReader([path]) as reader:
        for connection, _, raw in reader.messages(connections=reader.connections):
            message = reader.deserialize(raw, connection.msgtype)
            _motor, _load = message.position[0], message.position[1]  # type: ignore[attr-defined]
            count += 1
    return time.perf_counter() - began, count


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--hours', type=float, default=1.0, help='recording length (1.0)')
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix='bench_replay_') as directory:
        path = Path(directory) / 'bench.mcap'
        began = time.perf_counter()
        count = write_recording(path, args.hours)
        written = time.perf_counter() - began
        size = path.stat().st_size
        print(f'wrote {count} JointState messages ({size / 1e6:.1f} MB) in {written:.1f} s')
        ours, ours_count = time_ours(path)
        theirs, theirs_count = time_rosbags(path)
    if ours_count != count or theirs_count != count:
        print(f'message count mismatch: ours {ours_count}, rosbags {theirs_count}, '
              f'written {count}', file=sys.stderr)
        return 1
    ours_rate, theirs_rate = count / ours, count / theirs
    print(f'read_series:                 {ours:7.2f} s  {ours_rate:12,.0f} messages/s')
    print(f'rosbags AnyReader+deserialize: {theirs:5.2f} s  {theirs_rate:12,.0f} messages/s')
    print(f'ratio (ours / rosbags): {ours_rate / theirs_rate:.1f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
