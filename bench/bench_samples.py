"""The sample path on noisy recordings: accuracy over many seeds, and throughput.

1. Accuracy: recordings from our sensor model (12-bit encoder, 2π/4096 rad per
   count, σ = 0.3 mrad, 1 kHz with ±0.2 ms uniform stamp jitter, positions only) over the grid
   K ∈ {2, 4, 10}, C/α ∈ {0, 2.5}, α ∈ {1, 0.05}, step 10α, T_m = 1, ``--seeds`` seeds each,
   through ``HalfCycleAnalyzer.on_sample`` (motor, and the load alone), against the exact
   events of the same run: runs whose half cycles differ in number or ending, and the worst
   error of t_start, Δ and T/2.
2. Throughput: a 1 h (``--hours``), 1 kHz noisy recording (a ±10α square wave every 10 s,
   K = 4, C/α = 2.5, α = 0.05) through ``HalfCycleAnalyzer.on_sample`` with the input changes,
   in samples per second, next to rosbags' ``AnyReader`` + ``deserialize`` of JointState
   messages from an MCAP written with the project's writer, in the same run.

Run: ``.venv/bin/python -m bench.bench_samples [--seeds 20] [--hours 1.0]``; the accuracy
also on data as the plant node publishes it: ``--rate 500 --rest 3 --level`` (500 Hz, 3 s of
rest before the step, the rest level anywhere within a count); ``--no-throughput`` for the
table alone, ``--observe motor|load`` for one signal.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys
import tempfile
import time

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test' / 'core'))

import numpy as np  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.typesys import get_typestore, Stores  # noqa: E402
from stamp_jitter import jittered  # noqa: E402
import test_sample_accuracy as grid  # noqa: E402

from servo_backlash.core.halfcycles.analyzer import HalfCycleAnalyzer  # noqa: E402
from servo_backlash.core.halfcycles.halfcycle import HalfCycle  # noqa: E402
from servo_backlash.core.model.params import PlantParams  # noqa: E402
from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT  # noqa: E402
from servo_backlash.core.model.simulate import simulate_at  # noqa: E402
from servo_backlash.recording.writer import McapRecorder  # noqa: E402

TOPIC = '/servo/joint_states'
ROSBAGS_MESSAGES = 200_000


def _errors(found: list[HalfCycle], truth: list[HalfCycle]) -> tuple[float, float, float] | None:
    if len(found) != len(truth) or [c.final for c in found] != [c.final for c in truth]:
        return None
    pairs = list(zip(found, truth, strict=True))
    return (max((abs(a.t_start - b.t_start) for a, b in pairs), default=0.0),
            max((abs(a.decrement - b.decrement) for a, b in pairs), default=0.0),
            max((abs(a.half_period - b.half_period) for a, b in pairs), default=0.0))


def accuracy_row(observe: str, gain: float, ratio: float, alpha: float, seeds: int,
                 rate: float = grid.RATE, rest: float = 0.0, level: bool = False) -> str:
    """One row of the accuracy table: ``seeds`` runs of one case, worst case (target)."""
    targets = grid.MOTOR_TARGET if observe == 'motor' else grid.LOAD_TARGET
    worst = [0.0, 0.0, 0.0]
    off = 0
    counts = set()
    for seed in range(seeds):
        result = grid.recording(gain, ratio, alpha, seed, rate, rest, level)
        truth = grid.exact(result)
        counts.add(len(truth))
        errors = _errors(grid.from_samples(result, observe), truth)
        if errors is None:
            off += 1
            continue
        worst = [max(w, e) for w, e in zip(worst, errors, strict=True)]
    t_tol, d_tol, p_tol = targets[alpha]
    return (f'| {observe} | {alpha:g} | {gain:g} | {ratio:g} | '
            f'{"/".join(str(c) for c in sorted(counts))} | {off} | '
            f'{worst[0] * 1e3:.2f} ({t_tol * 1e3:g}) | {worst[1]:.1e} ({d_tol:g}) | '
            f'{worst[2] * 1e3:.2f} ({p_tol * 1e3:g}) |')


def accuracy(seeds: int, rate: float = grid.RATE, rest: float = 0.0, level: bool = False,
             only: str | None = None) -> None:
    print(f'accuracy over {seeds} seeds at {rate:g} Hz, {rest:g} s of rest before the step'
          f'{", rest level drawn within a count" if level else ""} (worst case; target in '
          'brackets)')
    print('| observed | α [rad] | K | C/α | half cycles | runs off | t_start [ms] | Δ | '
          'T/2 [ms] |')
    print('|---|---|---|---|---|---|---|---|---|')
    for observe in ('motor', 'load'):
        if only is not None and observe != only:
            continue
        for gain, ratio, alpha in grid.GRID:
            print(accuracy_row(observe, gain, ratio, alpha, seeds, rate, rest, level),
                  flush=True)


def throughput(hours: float) -> float:
    """Samples per second through the analyzer (and prints the run)."""
    alpha = 0.05
    params = PlantParams(4.0, 1.0, 2.5 * alpha, alpha)
    count = int(round(hours * 3600.0 * 1000.0))
    rng = np.random.default_rng(1)
    times = np.sort(jittered(rng, count))
    times[0] = 0.0
    switches = np.arange(0.0, times[-1], 10.0)
    inputs = [10.0 * alpha * (1 if k % 2 == 0 else -1) for k in range(switches.size)]
    began = time.perf_counter()
    result = simulate_at(params, switches.tolist(), inputs, times,
                         encoder=Encoder(TWELVE_BIT, 3e-4, 1))
    print(f'simulated {count} noisy samples in {time.perf_counter() - began:.1f} s')
    t, motor, load = result.t.tolist(), result.motor_angle.tolist(), result.load_angle.tolist()
    analyzer = HalfCycleAnalyzer(params, 0.0)
    found = 0
    j = 0
    began = time.perf_counter()
    for k in range(count):
        while j < len(switches) and switches[j] <= t[k]:
            analyzer.set_input(inputs[j])
            j += 1
        if analyzer.on_sample(t[k], motor[k], load[k]) is not None:
            found += 1
    found += len(analyzer.flush())
    elapsed = time.perf_counter() - began
    truth = len(grid.exact(result))
    print(f'HalfCycleAnalyzer.on_sample: {count} samples in {elapsed:.1f} s, '
          f'{count / elapsed:,.0f} samples/s; {found} half cycles (events: {truth})')
    return count / elapsed


def rosbags_rate(directory: Path) -> float:
    """JointState messages per second through rosbags AnyReader + deserialize."""
    store = get_typestore(Stores.ROS2_JAZZY)
    joint_state = store.types['sensor_msgs/msg/JointState']
    header = store.types['std_msgs/msg/Header']
    stamp = store.types['builtin_interfaces/msg/Time']
    directory.mkdir()
    path = directory / 'joint_states.mcap'
    start_ns = 1_700_000_000_000_000_000
    with McapRecorder(path, fsync=False) as recorder:
        recorder.add_channel(TOPIC, 'sensor_msgs/msg/JointState')
        for k in range(ROSBAGS_MESSAGES):
            t_ns = start_ns + k * 1_000_000
            message = joint_state(
                header=header(stamp=stamp(sec=t_ns // 1_000_000_000,
                                          nanosec=t_ns % 1_000_000_000), frame_id=''),
                name=['motor', 'load'], position=np.array([math.sin(k * 1e-3), 0.0]),
                velocity=np.zeros(0), effort=np.zeros(0))
            recorder.write(TOPIC, bytes(store.serialize_cdr(
                message, 'sensor_msgs/msg/JointState')), t_ns)
    began = time.perf_counter()
    read = 0
    with AnyReader([path]) as reader:
        for connection, _, raw in reader.messages(connections=reader.connections):
            decoded = reader.deserialize(raw, connection.msgtype)
            _motor = decoded.position[0]  # type: ignore[attr-defined]
            read += 1
    elapsed = time.perf_counter() - began
    print(f'rosbags AnyReader + deserialize: {read} JointState messages in {elapsed:.2f} s, '
          f'{read / elapsed:,.0f} messages/s')
    return read / elapsed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or '').splitlines()[0])
    parser.add_argument('--seeds', type=int, default=20, help='seeds per case (20)')
    parser.add_argument('--hours', type=float, default=1.0, help='throughput recording (1.0)')
    parser.add_argument('--rate', type=float, default=grid.RATE,
                        help=f'accuracy: samples per second ({grid.RATE:g})')
    parser.add_argument('--rest', type=float, default=0.0,
                        help='accuracy: seconds of rest before the step, as the plant node '
                        'publishes (0)')
    parser.add_argument('--level', action='store_true',
                        help='accuracy: the rest level drawn within a count')
    parser.add_argument('--observe', choices=('motor', 'load'), default=None,
                        help='accuracy: only this signal (both)')
    parser.add_argument('--no-throughput', action='store_true',
                        help='the accuracy table only')
    args = parser.parse_args(argv)
    if args.seeds < 1 or not args.hours > 0.0 or not args.rate > 0.0 or not args.rest >= 0.0:
        print('--seeds must be >= 1, --hours and --rate > 0, --rest >= 0', file=sys.stderr)
        return 2
    accuracy(args.seeds, args.rate, args.rest, args.level, args.observe)
    if args.no_throughput:
        return 0
    with tempfile.TemporaryDirectory(prefix='bench_samples_') as directory:
        theirs = rosbags_rate(Path(directory) / 'before')
        ours = throughput(args.hours)
        theirs_after = rosbags_rate(Path(directory) / 'after')
    print(f'ratio (analyzer / rosbags deserialize): {ours / theirs:.2f} '
          f'(rosbags before and after: {theirs:,.0f}, {theirs_after:,.0f} messages/s)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
