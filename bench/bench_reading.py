"""Replay throughput: servo_backlash's reader and sample path against rosbags, one file.

Writes a JointState recording of a real encoder's kind (``--rate`` Hz, default 1 kHz,
``--hours`` long; 1 h = 3.6 M messages): the K = 10, C = 0 limit cycle of the exact
simulation read through a 12-bit encoder with σ = ``--noise`` rad (default 0.3 mrad),
positions only (velocity and effort empty), with McapRecorder into a temporary directory,
then times

* ``read_series(path)`` (our scan + vectorised CDR decoding),
* ``load_recording(path)`` (the same pass, samples on the stamp axis),
* ``analyze_recording(path, source='samples')``: the whole sample path (detector included),
* mcap's own ``StreamReader`` (every Message record parsed by mcap) feeding the JointState
  data to ``cdr.py``'s vectorised decoder: what the hand-written in-chunk indexing gains,
* mcap's ``StreamReader`` with ``emit_chunks=True``: its framing and Message Index parsing
  alone, no decompression or decoding (what keeping Message Index records as bytes gains),
* rosbags: ``AnyReader([path])``, every message through ``reader.deserialize`` (that is
  ``Typestore.deserialize_cdr``) and its two positions taken,

and prints messages per second of each, their ratio to rosbags, and how the half cycles the
sample path found compare with the run's exact events. Run:
``.venv/bin/python bench/bench_reading.py [--hours 0.1] [--cpu]`` (``--cpu``: CPU seconds,
for a machine whose other load would move the wall-clock ratios).
"""

from __future__ import annotations

import argparse
from pathlib import Path
import struct
import sys
import tempfile
import time

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mcap.records import Channel, Message, MessageIndex  # noqa: E402
from mcap.stream_reader import StreamReader  # noqa: E402
import numpy as np  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.typesys import get_typestore, Stores  # noqa: E402

from servo_backlash.core.halfcycles.halfcycle import half_cycles_from_events, HalfCycle  # noqa: E402
from servo_backlash.core.model.params import PlantParams  # noqa: E402
from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT  # noqa: E402
from servo_backlash.core.model.simulate import simulate  # noqa: E402
from servo_backlash.recording.analyze import analyze_recording, AnalyzeOptions  # noqa: E402
from servo_backlash.recording.cdr import decode_joint_states  # noqa: E402
from servo_backlash.recording.load import load_recording  # noqa: E402
from servo_backlash.recording.reader import read_series  # noqa: E402
from servo_backlash.recording.writer import McapRecorder  # noqa: E402

TOPIC = '/servo/joint_states'
INPUT_TOPIC = '/servo/input_angle'  # θi = STEP from t = 0
START_NS = 1_700_000_000_000_000_000
LIMIT = PlantParams(10.0, 1.0, 0.0, 1.0)  # a sustained oscillation: half cycles all along
STEP = 10.0
_SENTINELS = (1.25e-300, 2.5e-300)
_CLOCK = [time.perf_counter]  # time.process_time with --cpu


def _template() -> tuple[bytes, list[int], int]:
    """A position-only JointState CDR made by rosbags, and where its 2 floats and its stamp
    lie."""
    store = get_typestore(Stores.ROS2_JAZZY)
    joint_state = store.types['sensor_msgs/msg/JointState']
    header = store.types['std_msgs/msg/Header']
    stamp = store.types['builtin_interfaces/msg/Time']
    message = joint_state(
        header=header(stamp=stamp(sec=123456789, nanosec=987654321), frame_id='base'),
        name=['motor', 'load'], position=np.array(_SENTINELS), velocity=np.empty(0),
        effort=np.empty(0))
    data = bytes(store.serialize_cdr(message, 'sensor_msgs/msg/JointState'))
    places = [data.index(struct.pack('<d', value)) for value in _SENTINELS]
    return data, places, data.index(struct.pack('<iI', 123456789, 987654321))


def write_recording(path: Path, hours: float, rate_hz: float = 1000.0,
                    noise: float = 3e-4) -> tuple[int, list[HalfCycle]]:
    """Write the recording; returns (messages, the exact half cycles of the run)."""
    run = simulate(LIMIT, [0.0], [STEP], hours * 3600.0, rate_hz,
                   encoder=Encoder(TWELVE_BIT, noise, 1))
    template, places, stamp_at = _template()
    buffer = bytearray(template)
    stamps = START_NS + (run.t * 1e9).round().astype('int64')
    with McapRecorder(path, fsync=False) as recorder:
        recorder.add_channel(TOPIC, 'sensor_msgs/msg/JointState')
        recorder.add_channel(INPUT_TOPIC, 'std_msgs/msg/Float64')
        recorder.write(INPUT_TOPIC, b'\x00\x01\x00\x00' + struct.pack('<d', STEP), START_NS)
        for t_ns, motor, load in zip(stamps.tolist(), run.motor_angle.tolist(),
                                     run.load_angle.tolist(), strict=True):
            struct.pack_into('<iI', buffer, stamp_at, t_ns // 1_000_000_000,
                             t_ns % 1_000_000_000)
            struct.pack_into('<d', buffer, places[0], motor)
            struct.pack_into('<d', buffer, places[1], load)
            recorder.write(TOPIC, bytes(buffer), t_ns)
    return int(run.t.size), half_cycles_from_events(run.events, LIMIT.backlash_half_width)


def time_ours(path: Path) -> tuple[float, int]:
    began = _CLOCK[0]()
    series = read_series(path)
    return _CLOCK[0]() - began, int(series.motor_angle.size)


def time_load(path: Path) -> tuple[float, int]:
    began = _CLOCK[0]()
    recording = load_recording(path)
    return _CLOCK[0]() - began, recording.sample_count


def time_samples(path: Path) -> tuple[float, int, list[HalfCycle]]:
    options = AnalyzeOptions(
        source='samples', velocity_constant=LIMIT.velocity_constant,
        motor_time_constant=LIMIT.motor_time_constant,
        coulomb_friction=LIMIT.coulomb_friction,
        backlash_half_width=LIMIT.backlash_half_width)
    began = _CLOCK[0]()
    analysis = analyze_recording(path, options)
    found = [c.measured for c in analysis.half_cycles]
    return _CLOCK[0]() - began, analysis.recording.sample_count, found


def accuracy(found: list[HalfCycle], exact: list[HalfCycle]) -> str:
    if len(found) != len(exact):
        return f'{len(found)} half cycles found, {len(exact)} exact: counts differ'
    if not exact:
        return 'no half cycle'
    worst = [max(abs(getattr(f, key) - getattr(e, key)) for f, e in zip(found, exact,
                                                                         strict=True))
             for key in ('t_start', 'decrement', 'half_period')]
    return (f'{len(found)} half cycles, as the exact events; max |error|: t_start '
            f'{worst[0] * 1e3:.3f} ms, Δ {worst[1]:.2e}, T/2 {worst[2] * 1e3:.3f} ms')


def time_mcap_cdr(path: Path) -> tuple[float, int]:
    """mcap's StreamReader yields every Message; their data go to cdr.py in one batch."""
    began = _CLOCK[0]()
    joints: set[int] = set()
    data: list[bytes] = []
    with path.open('rb') as stream:
        for record in StreamReader(stream).records:
            if isinstance(record, Message):
                if record.channel_id in joints:
                    data.append(record.data)
            elif isinstance(record, Channel) and record.topic == TOPIC:
                joints.add(record.id)
    sizes = np.fromiter(map(len, data), dtype=np.int64, count=len(data))
    starts = np.concatenate(([0], np.cumsum(sizes)[:-1])).astype(np.int64)
    buffer = np.frombuffer(b''.join(data), dtype=np.uint8)
    batch = decode_joint_states(buffer, starts, sizes, ('motor', 'load'), TOPIC)
    return _CLOCK[0]() - began, int(batch.position.shape[0])


def time_mcap_framing(path: Path) -> tuple[float, int]:
    """mcap's StreamReader over the records, chunks left compressed: the entries of its
    parsed Message Index records are counted (all channels)."""
    began = _CLOCK[0]()
    count = 0
    with path.open('rb') as stream:
        for record in StreamReader(stream, emit_chunks=True).records:
            if isinstance(record, MessageIndex):
                count += len(record.records)
    return _CLOCK[0]() - began, count - 1  # the one input message


def time_rosbags(path: Path) -> tuple[float, int]:
    began = _CLOCK[0]()
    count = 0
    with AnyReader([path]) as reader:
        joints = [c for c in reader.connections if c.topic == TOPIC]
        for connection, _, raw in reader.messages(connections=joints):
            message = reader.deserialize(raw, connection.msgtype)
            _motor, _load = message.position[0], message.position[1]  # type: ignore[attr-defined]
            count += 1
    return _CLOCK[0]() - began, count


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--hours', type=float, default=1.0, help='recording length (1.0)')
    parser.add_argument('--rate', type=float, default=1000.0, help='samples per s (1000)')
    parser.add_argument('--noise', type=float, default=3e-4,
                        help='σ [rad] of the encoder noise (3e-4); 12-bit counts')
    parser.add_argument('--cpu', action='store_true',
                        help='time CPU seconds of this process instead of wall seconds (a '
                        'shared, loaded machine)')
    args = parser.parse_args(argv)
    _CLOCK[0] = time.process_time if args.cpu else time.perf_counter
    unit = 's CPU' if args.cpu else 's'
    with tempfile.TemporaryDirectory(prefix='bench_replay_') as directory:
        path = Path(directory) / 'bench.mcap'
        began = time.perf_counter()
        count, exact = write_recording(path, args.hours, args.rate, args.noise)
        written = time.perf_counter() - began
        size = path.stat().st_size
        print(f'wrote {count} position-only JointState messages ({size / 1e6:.1f} MB; '
              f'{args.rate:g} Hz, 12-bit, σ = {args.noise:g} rad) in {written:.1f} s')
        ours, ours_count = time_ours(path)
        loaded, loaded_count = time_load(path)
        sampled, sampled_count, found = time_samples(path)
        mcap_cdr, mcap_cdr_count = time_mcap_cdr(path)
        framing, framing_count = time_mcap_framing(path)
        theirs, theirs_count = time_rosbags(path)
    counts = {ours_count, loaded_count, sampled_count, mcap_cdr_count, framing_count,
              theirs_count}
    if counts != {count}:
        print(f'message count mismatch: read_series {ours_count}, load_recording '
              f'{loaded_count}, analyze {sampled_count}, mcap+cdr.py {mcap_cdr_count}, '
              f'mcap framing {framing_count}, rosbags {theirs_count}, written {count}',
              file=sys.stderr)
        return 1
    theirs_rate = count / theirs
    for name, seconds in (('read_series', ours), ('load_recording', loaded),
                          ('analyze_recording (samples)', sampled),
                          ('mcap StreamReader + cdr.py', mcap_cdr),
                          ('mcap framing + index only', framing)):
        rate = count / seconds
        print(f'{name:30} {seconds:7.2f} {unit}  {rate:12,.0f} messages/s  '
              f'{rate / theirs_rate:5.1f}x rosbags')
    print(f'{"rosbags AnyReader+deserialize":30} {theirs:7.2f} {unit}  {theirs_rate:12,.0f} '
          'messages/s')
    print(f'sample path: {accuracy(found, exact)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
