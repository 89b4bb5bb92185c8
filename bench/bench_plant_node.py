"""Real-time figures of ``plant_node`` (a child process), seen over DDS from this process.

Phase 1, real time (``--duration`` s, default 60, at ``--rate`` Hz, default 500): every
``PROBE_INTERVAL`` s this process publishes a new input_angle (alternately about +10 and -10 rad,
so the servo keeps moving) and measures

* ticks delivered: joint_states samples received / (window x rate), and the node's own tick
  counter (/diagnostics) / (window x rate); late ticks as the node counts them;
* tick interval p50/p99/max: differences of consecutive sample stamps;
* drift: every sample is compared with the offline core (``Plant``) driven by the node's own
  input_change events; the largest |θm error| / |θm'| over the moving samples is the time by
  which the simulation is off its clock (the end of the run included), target < 1 ms;
* CPU: (utime + stime) of the node process from /proc/<pid>/stat over the window, in % of one
  core;
* command -> first reacting sample: from publishing θi (at a random phase of its interval) to
  receiving the first sample whose input reflects it (θi recovered as θo + drive/K from the
  sample's effort), p50/p99; target p50 <= one tick (1/rate). Also command -> applied: the
  node's input_change stamp (system clock) minus the publishing time.

Context lines: the share of the machine's CPU time the hypervisor stole during the window
(/proc/stat) and the load; on a VM both explain lost ticks better than the node does (with
SCHED_FIFO and little steal the node delivers 100 % of its ticks). The number of
joint_states publishers must be 1 (else another run shares the ROS_DOMAIN_ID: pass
--domain-id).

Phase 2, publish_clock (``--clock-duration`` s of wall time, default 10, samples at 200 Hz,
``--time-scale`` default 20): the achieved time scale from /clock and from the samples received
(simulated seconds covered / wall seconds), the share of grid samples received, the node's CPU.
Target: >= 20x real time.

Phase 3, joints (``--joints-duration`` s each, default 20, at ``--rate``): the CPU of three
processes run one after the other in the same run, each publishing on /joint_states to this
process: a bare rclpy timer + JointState publisher (``BASELINE``: 14 names, positions,
velocities, efforts), the plant with one joint and with seven joints (all at rest: no
command). Target: seven joints <= 1.5x one joint.

Phase 4, trajectory (``--trajectory-duration`` s per part, default 20, at ``--rate``): one
plant with seven joints; first a step part, the baseline: every ``PROBE_INTERVAL`` s (at a
random phase) a ``commands`` message (Float64MultiArray, θi of joint k = ±(10 + 1e-3 n) + 0.1 k,
alternating in sign); then a trajectory part: in the same way a ``joint_trajectory`` naming all
seven joints, stamp zero (start on arrival), one point at time_from_start
``TRAJECTORY_SPAN`` s with those θi (the interpolation from the held command, then a hold). Of
each part: late ticks (the node's late_ticks / ticks over the part, from /diagnostics) and
command -> first reacting sample p50/p90: from publishing (time.monotonic_ns) to the receipt of
the first joint_states sample received after it whose θi of the first joint (recovered as
θo + drive/K from its position and effort) shows the command: equal to the commanded θi
(step), or off the θi held before the command by more than 1e-9 rad (trajectory: the first
grid sample after the start is already a fraction of the way). Targets: the trajectory's late
ticks <= the step's (+ 0.5 % of the ticks, the scatter between parts), its p50 <= one tick.

Phase 5, intake (``--intake-duration`` s per window, default 10, at ``--rate``; commands at
``--intake-rate`` per second, default 2000): the CPU of one plant (all its threads, from
/proc/<pid>/stat) at rest, then while this process publishes input_angle commands it accepts
(alternating ±10 rad), then commands it rejects (NaN: counted, one throttled warning a second);
the extra CPU over the rest window per command (an accepted one with its input_change event),
in µs. In this process, the cost of one call of rclpy's ``logger.warning(...,
throttle_duration_sec=...)`` while throttled and of the package's ``Throttled.warning``
(nodes/throttle.py) while throttled, in µs (best of 5 rounds).

Every figure is printed as measured vs target with PASS/FAIL; the exit status is 0 either way
(a report, not a test). The node runs in a private ROS_DOMAIN_ID on localhost discovery.

Run: ``.venv/bin/python -m bench.bench_plant_node [--duration 60]``.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
import math
import os
from pathlib import Path
import random
import sys
import tempfile
import threading
import time

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from builtin_interfaces.msg import Duration  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import Executor, SingleThreadedExecutor  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64, Float64MultiArray  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from servo_backlash.core.model.params import PlantParams  # noqa: E402
from servo_backlash.core.model.plant import Plant  # noqa: E402
from servo_backlash.launching.domains import run_in_domain  # noqa: E402
from servo_backlash.launching.processes import NodeProcess  # noqa: E402
from servo_backlash.nodes.throttle import Throttled  # noqa: E402

NS = 1_000_000_000
PROBE_INTERVAL = 0.25  # [s] between input_angle commands
PROBE_AMPLITUDE = 10.0  # [rad]
CLOCK_RATE = 200.0  # [Hz] samples in the publish_clock phase
READY_TIMEOUT = 30.0  # [s]
MOVING = 0.5  # [rad/s]: samples slower than this do not measure the drift

DRIFT_TARGET = 1e-3  # [s]
TICKS_TARGET = 95.0  # [%]
TIME_SCALE_TARGET = 20.0

RELIABLE = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
PLANT_DIAGNOSTIC = '/servo_plant: simulation'  # the plant's fully qualified name (root)


@dataclass
class Recorder:
    """What the node publishes, with time.monotonic_ns() of receipt; publishes input_angle."""

    samples: list[tuple[int, int, float, float, float, float]] = field(default_factory=list)
    inputs: list[tuple[float, float]] = field(default_factory=list)  # (time [s], θi [rad])
    input_stamps: dict[float, int] = field(default_factory=dict)  # θi -> stamp_ns
    description: dict[str, str] = field(default_factory=dict)
    diagnostics: list[tuple[int, dict[str, str]]] = field(default_factory=list)
    clock: list[tuple[int, int]] = field(default_factory=list)  # (/clock [ns], receipt)

    def start(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        node = self.node = rclpy.create_node('bench_listener', context=self.context)
        node.create_subscription(JointState, '/joint_states', self._on_joint, RELIABLE)
        node.create_subscription(DiagnosticStatus, '/events', self._on_event, RELIABLE)
        node.create_subscription(
            DiagnosticStatus, '/plant_description', self._on_description, LATCHED)
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, RELIABLE)
        node.create_subscription(Clock, '/clock', self._on_clock, RELIABLE)
        self.input_pub = node.create_publisher(Float64, '/input_angle', RELIABLE)
        self.executor = make_executor(self.context)
        self.executor.add_node(node)
        self.stopping = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        # spin_once in a loop: EventsExecutor.spin() keeps the GIL from this process's main
        # thread (rclpy 7.1.6) and cannot be shut down from it.
        try:
            while not self.stopping.is_set():
                self.executor.spin_once(timeout_sec=0.05)
        except Exception:
            if self.context.ok():
                raise

    def stop(self) -> None:
        self.stopping.set()
        self.thread.join(10.0)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def _on_joint(self, msg: JointState) -> None:
        stamp = msg.header.stamp.sec * NS + msg.header.stamp.nanosec
        self.samples.append((stamp, time.monotonic_ns(), msg.position[0], msg.position[1],
                             msg.velocity[0], msg.effort[0]))

    def _on_event(self, msg: DiagnosticStatus) -> None:
        if msg.name == 'input_change':
            values = {item.key: item.value for item in msg.values}
            self.inputs.append((float(values['time']), float(values['input_angle'])))
            self.input_stamps[float(values['input_angle'])] = int(values['stamp_ns'])

    def _on_description(self, msg: DiagnosticStatus) -> None:
        self.description = {item.key: item.value for item in msg.values}

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == PLANT_DIAGNOSTIC:
                stamp = msg.header.stamp.sec * NS + msg.header.stamp.nanosec
                self.diagnostics.append((stamp, {item.key: item.value for item in status.values}))

    def _on_clock(self, msg: Clock) -> None:
        self.clock.append((msg.clock.sec * NS + msg.clock.nanosec, time.monotonic_ns()))

    def wait(self, what: str, predicate: Callable[[], bool],
             timeout: float = READY_TIMEOUT) -> None:
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise SystemExit(f'bench_plant_node: timed out waiting for {what}')
            time.sleep(0.01)


def make_executor(context: Context) -> Executor:
    """rclpy's EventsExecutor where it exists (much less overhead per message), else the
    SingleThreadedExecutor."""
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


def start_node(ros_args: Sequence[str], env: dict[str, str], log: Path) -> NodeProcess:
    """The plant node in a child process (the package's process class), its output to ``log``."""
    return NodeProcess('plant', ros_args, env, log_path=log, cwd=REPO)


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process [s] (fields 14 and 15 of /proc/<pid>/stat)."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def cpu_times() -> tuple[int, int]:
    """(steal, total) jiffies of the machine so far (the first line of /proc/stat)."""
    fields = [int(value) for value in Path('/proc/stat').read_text().split('\n')[0].split()[1:]]
    return fields[7], sum(fields[:8])


def steal_percent(start: tuple[int, int], end: tuple[int, int]) -> float:
    """Share of the machine's CPU time the hypervisor took between two ``cpu_times``."""
    return 100.0 * (end[0] - start[0]) / max(1, end[1] - start[1])


def percentile(values: Sequence[float], q: float) -> float:
    ordered = sorted(values)
    if not ordered:
        return math.nan
    return ordered[min(len(ordered) - 1, max(0, math.ceil(q / 100.0 * len(ordered)) - 1))]


def ready(recorder: Recorder, process: NodeProcess, samples: int = 3) -> bool:
    if not process.running():
        raise SystemExit(f'bench_plant_node: the node exited with status {process.returncode}')
    return (bool(recorder.description) and recorder.input_pub.get_subscription_count() > 0
            and len(recorder.samples) >= samples and bool(recorder.diagnostics))


Row = tuple[str, str, str, bool | None]


def realtime_phase(duration: float, rate: float, env: dict[str, str], log: Path) -> list[Row]:
    recorder = Recorder()
    recorder.start()
    process = start_node(['-p', f'publish_rate:={rate!r}'], env, log)
    try:
        recorder.wait('the plant', lambda: ready(recorder, process))
        diag_start = len(recorder.diagnostics)
        recorder.wait('diagnostics', lambda: len(recorder.diagnostics) > diag_start)
        first_diag = recorder.diagnostics[-1]
        publishers = recorder.node.count_publishers('/joint_states')
        wall0, cpu0, machine0 = time.monotonic_ns(), cpu_seconds(process.pid), cpu_times()
        probes: list[tuple[float, int]] = []
        sent: list[tuple[float, int]] = []  # (θi, time.time_ns() at publishing)
        phases = random.Random(0)
        for index in range(int(duration / PROBE_INTERVAL)):
            value = (-1.0) ** index * (PROBE_AMPLITUDE + 1e-3 * index)
            # A random phase within the interval: a fixed one would lock onto the tick phase.
            due = wall0 + round((index + phases.uniform(0.1, 0.9)) * PROBE_INTERVAL * NS)
            time.sleep(max(0.0, (due - time.monotonic_ns()) / NS))
            probes.append((value, time.monotonic_ns()))
            sent.append((value, time.time_ns()))
            recorder.input_pub.publish(Float64(data=value))
        time.sleep(max(0.0, (wall0 + duration * NS - time.monotonic_ns()) / NS))
        wall1, cpu1, machine1 = time.monotonic_ns(), cpu_seconds(process.pid), cpu_times()
        diag_end = len(recorder.diagnostics)
        recorder.wait('the last diagnostics', lambda: len(recorder.diagnostics) > diag_end)
        recorder.wait('every input_change event',
                      lambda: len(recorder.inputs) >= len(probes), 10.0)
    finally:
        status = process.stop(timeout=15.0)
        recorder.stop()
    last_diag = recorder.diagnostics[-1]
    window = (wall1 - wall0) / NS
    params = PlantParams(*(float(recorder.description[name]) for name in (
        'velocity_constant', 'motor_time_constant', 'coulomb_friction',
        'backlash_half_width')))
    origin = int(recorder.description['time_origin_ns'])
    in_window = [s for s in recorder.samples if wall0 <= s[1] <= wall1]
    delivered = 100.0 * len(in_window) / (window * rate)
    ticks = int(last_diag[1]['ticks']) - int(first_diag[1]['ticks'])
    late = int(last_diag[1]['late_ticks']) - int(first_diag[1]['late_ticks'])
    node_window = (last_diag[0] - first_diag[0]) / NS
    node_ticks = 100.0 * ticks / (node_window * rate)
    stamps = [s[0] for s in recorder.samples]
    intervals = [(b - a) / 1e6 for a, b in zip(stamps, stamps[1:], strict=False)]
    drift, worst_angle = replay_drift(params, origin, recorder)
    latencies = probe_latencies(params, probes, recorder.samples)
    # The node's ROS clock is the system clock: its input_change stamp - the publishing time.
    applied = [(recorder.input_stamps[value] - wall) / 1e6 for value, wall in sent
               if value in recorder.input_stamps]
    tick_ms = 1e3 / rate
    cpu = 100.0 * (cpu1 - cpu0) / window
    lag_ms = 1e3 * float(last_diag[1]['time_since_last_sample'])
    p50 = percentile(latencies, 50)
    return [
        ('node exit status', str(status), '0', status == 0),
        ('joint_states publishers', str(publishers), '1 (this domain is ours)', publishers == 1),
        ('machine: steal, load', f'{steal_percent(machine0, machine1):.1f} % stolen by the '
         f'hypervisor, load {os.getloadavg()[0]:.2f}', 'info', None),
        ('samples received', f'{delivered:.1f} % ({len(in_window)} in {window:.1f} s)',
         f'>= {TICKS_TARGET:g} %', delivered >= TICKS_TARGET),
        ('ticks (node counter)', f'{node_ticks:.1f} %, late {100.0 * late / max(ticks, 1):.1f} %',
         f'>= {TICKS_TARGET:g} %', node_ticks >= TICKS_TARGET),
        ('tick interval p50/p99/max', f'{percentile(intervals, 50):.2f} / '
         f'{percentile(intervals, 99):.2f} / {max(intervals):.1f} ms', f'{tick_ms:g} ms', None),
        ('drift |sim time - clock|', f'{drift:.2e} s (max |dθm| {worst_angle:.1e} rad)',
         f'< {DRIFT_TARGET:g} s', drift < DRIFT_TARGET),
        ('sim lag at the end', f'{lag_ms:.2f} ms (time since the last sample)', 'info', None),
        ('node CPU', f'{cpu:.1f} % of one core', 'info', None),
        ('command -> applied p50/p99', f'{percentile(applied, 50):.2f} / '
         f'{percentile(applied, 99):.2f} ms (input_change stamp)', 'info', None),
        ('command -> sample p50/p99', f'{p50:.2f} / {percentile(latencies, 99):.2f} ms '
         f'({len(latencies)}/{len(probes)} probes)', f'p50 <= {tick_ms:g} ms', p50 <= tick_ms),
    ]


def replay_drift(params: PlantParams, origin: int, recorder: Recorder) -> tuple[float, float]:
    """Largest |θm error| / |θm'| over moving samples vs the core replay, and |θm error|."""
    plant = Plant(params)
    inputs = sorted(recorder.inputs)
    drift = worst = 0.0
    for stamp, _, motor, _, _, _ in sorted(recorder.samples):
        t = (stamp - origin) * 1e-9
        while inputs and inputs[0][0] <= t:
            at, value = inputs.pop(0)
            plant.advance(at)
            plant.set_input(value)
        state = plant.advance(t)
        error = abs(motor - state.motor_angle)
        worst = max(worst, error)
        if abs(state.motor_velocity) >= MOVING:
            drift = max(drift, error / abs(state.motor_velocity))
    return drift, worst


def probe_latencies(params: PlantParams, probes: Sequence[tuple[float, int]],
                    samples: Sequence[tuple[int, int, float, float, float, float]]) -> list[float]:
    """[ms] from each command to the first received sample whose θi = θo + drive/K is it."""
    latencies = []
    start = 0
    for value, published in probes:
        for index in range(start, len(samples)):
            _, received, _, load, _, drive = samples[index]
            if received < published:
                start = index
                continue
            recovered = load + drive / params.velocity_constant
            if abs(recovered - value) <= 1e-9 * max(1.0, abs(value)):
                latencies.append((received - published) / 1e6)
                start = index
                break
    return latencies


def clock_phase(duration: float, time_scale: float, env: dict[str, str],
                log: Path) -> list[Row]:
    recorder = Recorder()
    recorder.start()
    process = start_node(['-p', 'publish_clock:=true', '-p', f'time_scale:={time_scale!r}',
                          '-p', f'publish_rate:={CLOCK_RATE!r}'], env, log)
    try:
        recorder.wait('the plant', lambda: ready(recorder, process) and bool(recorder.clock))
        wall0, cpu0, machine0 = time.monotonic_ns(), cpu_seconds(process.pid), cpu_times()
        time.sleep(duration)
        wall1, cpu1, machine1 = time.monotonic_ns(), cpu_seconds(process.pid), cpu_times()
    finally:
        status = process.stop(timeout=15.0)
        recorder.stop()
    window = (wall1 - wall0) / NS
    clock = [c for c in recorder.clock if wall0 <= c[1] <= wall1]
    samples = [s for s in recorder.samples if wall0 <= s[1] <= wall1]
    by_clock = (clock[-1][0] - clock[0][0]) / (clock[-1][1] - clock[0][1])
    by_samples = (samples[-1][0] - samples[0][0]) / (samples[-1][1] - samples[0][1])
    period = round(NS / CLOCK_RATE)
    spanned = (samples[-1][0] - samples[0][0]) // period + 1
    received = 100.0 * len(samples) / spanned
    lag = (clock[-1][0] - samples[-1][0]) / NS
    cpu = 100.0 * (cpu1 - cpu0) / window
    return [
        ('node exit status', str(status), '0', status == 0),
        ('time scale from /clock', f'{by_clock:.2f} (asked {time_scale:g})',
         f'>= {TIME_SCALE_TARGET:g}', by_clock >= TIME_SCALE_TARGET * 0.99),
        ('time scale from samples', f'{by_samples:.2f}', f'>= {TIME_SCALE_TARGET:g}',
         by_samples >= TIME_SCALE_TARGET * 0.99),
        ('machine: steal, load', f'{steal_percent(machine0, machine1):.1f} % stolen by the '
         f'hypervisor, load {os.getloadavg()[0]:.2f}', 'info', None),
        ('grid samples received', f'{received:.1f} % of {spanned}', '100 %', None),
        ('/clock - last sample at the end', f'{lag:.3f} sim s', 'info', None),
        ('node CPU', f'{cpu:.1f} % of one core', 'info', None),
    ]


BASELINE = """
import sys
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
rate = float(sys.argv[1])
rclpy.init()
node = rclpy.create_node('bench_baseline')
pub = node.create_publisher(JointState, '/joint_states',
                            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
names = [f'j{k}' for k in range(7)] + [f'j{k}_motor' for k in range(7)]
def tick():
    msg = JointState(name=names, position=[0.0] * 14, velocity=[0.0] * 14, effort=[0.0] * 14)
    msg.header.stamp = node.get_clock().now().to_msg()
    pub.publish(msg)
node.create_timer(1.0 / rate, tick)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
    pass
"""
JOINTS_TARGET = 1.5  # seven joints' CPU / one joint's


def joints_phase(duration: float, rate: float, env: dict[str, str], log: Path) -> list[Row]:
    """CPU [% of a core] of the baseline, one joint and seven joints, one after the other."""
    import signal
    import subprocess

    recorder = Recorder()
    recorder.start()
    cpu: dict[str, float] = {}
    loads: list[float] = []
    try:
        for label, joints in (('baseline', 0), ('one joint', 1), ('seven joints', 7)):
            names = ','.join(f'j{k}' for k in range(joints))
            process: NodeProcess | subprocess.Popen[bytes]
            if joints:
                process = start_node(['-p', f'publish_rate:={rate!r}',
                                      '-p', f'joints:=[{names}]'], env, log)
            else:
                process = subprocess.Popen([sys.executable, '-c', BASELINE, repr(rate)],
                                           env=env, stdout=subprocess.DEVNULL,
                                           stderr=subprocess.DEVNULL)
            try:
                count = len(recorder.samples)

                def publishing(first: int = count) -> bool:
                    return len(recorder.samples) >= first + 10

                recorder.wait(label, publishing)
                time.sleep(1.0)  # start-up done
                start, cpu0 = time.monotonic(), cpu_seconds(process.pid)
                time.sleep(duration)
                cpu[label] = 100.0 * (cpu_seconds(process.pid) - cpu0) / (
                    time.monotonic() - start)
                loads.append(os.getloadavg()[0])
            finally:
                if isinstance(process, NodeProcess):
                    process.stop(timeout=15.0)
                else:
                    process.send_signal(signal.SIGINT)
                    process.wait(15.0)
    finally:
        recorder.stop()
    ratio = cpu['seven joints'] / cpu['one joint']
    return [
        ('machine load', ', '.join(f'{load:.2f}' for load in loads), 'info', None),
        ('bare timer + JointState', f'{cpu["baseline"]:.1f} % of one core', 'info', None),
        ('one joint', f'{cpu["one joint"]:.1f} % ({cpu["one joint"] / cpu["baseline"]:.2f}x '
         'the baseline)', 'info', None),
        ('seven joints', f'{cpu["seven joints"]:.1f} % '
         f'({cpu["seven joints"] / cpu["baseline"]:.2f}x the baseline)', 'info', None),
        ('seven / one joint', f'{ratio:.2f}x', f'<= {JOINTS_TARGET:g}x', ratio <= JOINTS_TARGET),
    ]


TRAJECTORY_JOINTS = tuple(f'j{k}' for k in range(7))
TRAJECTORY_SPAN = 0.05  # [s]: time_from_start of the trajectory part's one point
LATE_SCATTER = 0.5  # [% of ticks]: late ticks the trajectory part may have beyond the step's


class JointsRecorder(Recorder):
    """A ``Recorder`` of a plant with ``TRAJECTORY_JOINTS``: its samples are the first joint's
    (stamp, receipt, θm, θo, θm', drive); publishes commands and joint_trajectory."""

    def start(self) -> None:
        super().start()
        self.commands_pub = self.node.create_publisher(Float64MultiArray, '/commands', RELIABLE)
        self.trajectory_pub = self.node.create_publisher(
            JointTrajectory, '/joint_trajectory', RELIABLE)

    def _on_joint(self, msg: JointState) -> None:
        stamp = msg.header.stamp.sec * NS + msg.header.stamp.nanosec
        n = len(TRAJECTORY_JOINTS)  # the joints' (load) angles first, then their motors'
        self.samples.append((stamp, time.monotonic_ns(), msg.position[n], msg.position[0],
                             msg.velocity[n], msg.effort[n]))


def reaction_latencies(params: PlantParams, probes: Sequence[tuple[float, float, int]],
                       samples: Sequence[tuple[int, int, float, float, float, float]],
                       equal: bool) -> list[float]:
    """[ms] from each probe (θi sent, θi held before, published) to the first sample received
    after it whose θi = θo + drive/K is the θi sent (``equal``) or is off the held θi."""
    latencies = []
    start = 0
    for value, held, published in probes:
        for index in range(start, len(samples)):
            _, received, _, load, _, drive = samples[index]
            if received < published:
                start = index
                continue
            recovered = load + drive / params.velocity_constant
            if (abs(recovered - value) <= 1e-9 * max(1.0, abs(value)) if equal
                    else abs(recovered - held) > 1e-9):
                latencies.append((received - published) / 1e6)
                start = index
                break
    return latencies


def trajectory_phase(duration: float, rate: float, env: dict[str, str],
                     log: Path) -> list[Row]:
    """Late ticks and command -> first reacting sample of a step part, then a trajectory part,
    on one plant with seven joints."""
    recorder = JointsRecorder()
    recorder.start()
    names = ','.join(TRAJECTORY_JOINTS)
    process = start_node(['-p', f'publish_rate:={rate!r}', '-p', f'joints:=[{names}]'], env, log)
    parts: dict[str, tuple[int, int, list[tuple[float, float, int]]]] = {}
    try:
        def plant_ready() -> bool:
            if not process.running():
                raise SystemExit(f'bench_plant_node: the node exited with status '
                                 f'{process.returncode}')
            return (bool(recorder.description) and len(recorder.samples) >= 3
                    and recorder.commands_pub.get_subscription_count() > 0
                    and recorder.trajectory_pub.get_subscription_count() > 0
                    and bool(recorder.diagnostics))

        recorder.wait('the plant', plant_ready)

        def next_diagnostics(recorder: Recorder) -> None:
            count = len(recorder.diagnostics)
            recorder.wait('diagnostics', lambda: len(recorder.diagnostics) > count)

        phases = random.Random(1)
        held = 0.0
        for part in ('step', 'trajectory'):
            next_diagnostics(recorder)
            first = recorder.diagnostics[-1][1]
            probes: list[tuple[float, float, int]] = []
            wall0 = time.monotonic_ns()
            for index in range(int(duration / PROBE_INTERVAL)):
                value = (-1.0) ** index * (PROBE_AMPLITUDE + 1e-3 * index)
                values = [value + 0.1 * k for k in range(len(TRAJECTORY_JOINTS))]
                due = wall0 + round((index + phases.uniform(0.1, 0.9)) * PROBE_INTERVAL * NS)
                time.sleep(max(0.0, (due - time.monotonic_ns()) / NS))
                if part == 'step':
                    message = Float64MultiArray(data=values)
                    probes.append((value, held, time.monotonic_ns()))
                    recorder.commands_pub.publish(message)
                else:
                    span = Duration(sec=0, nanosec=round(TRAJECTORY_SPAN * NS))
                    trajectory = JointTrajectory(joint_names=list(TRAJECTORY_JOINTS), points=[
                        JointTrajectoryPoint(positions=values, time_from_start=span)])
                    probes.append((value, held, time.monotonic_ns()))
                    recorder.trajectory_pub.publish(trajectory)
                held = value
            time.sleep(max(0.0, (wall0 + duration * NS - time.monotonic_ns()) / NS))
            next_diagnostics(recorder)
            last = recorder.diagnostics[-1][1]
            parts[part] = (int(last['ticks']) - int(first['ticks']),
                           int(last['late_ticks']) - int(first['late_ticks']), probes)
    finally:
        status = process.stop(timeout=15.0)
        recorder.stop()
    params = PlantParams(*(float(recorder.description[name]) for name in (
        'velocity_constant', 'motor_time_constant', 'coulomb_friction',
        'backlash_half_width')))
    tick_ms = 1e3 / rate
    rows: list[Row] = [
        ('node exit status', str(status), '0', status == 0),
        ('machine load', f'{os.getloadavg()[0]:.2f}', 'info', None),
    ]
    late_percent: dict[str, float] = {}
    for part, (ticks, late, probes) in parts.items():
        latencies = reaction_latencies(params, probes, recorder.samples, part == 'step')
        late_percent[part] = 100.0 * late / max(ticks, 1)
        p50 = percentile(latencies, 50)
        rows.append((f'{part}: late ticks', f'{late} of {ticks} ({late_percent[part]:.2f} %)',
                     'info' if part == 'step' else f'<= step + {LATE_SCATTER:g} %',
                     None if part == 'step' else
                     late_percent[part] <= late_percent['step'] + LATE_SCATTER))
        rows.append((f'{part}: cmd->sample p50/p90', f'{p50:.2f} / '
                     f'{percentile(latencies, 90):.2f} ms ({len(latencies)}/{len(probes)})',
                     f'p50 <= {tick_ms:g} ms', p50 <= tick_ms))
    return rows


def intake_phase(duration: float, rate: float, command_rate: float, env: dict[str, str],
                 log: Path) -> list[Row]:
    """The plant's CPU per command taken (accepted, rejected) over its CPU at rest, and the
    cost of a throttled warning call (rclpy's logger, ``Throttled``)."""
    recorder = Recorder()
    recorder.start()
    process = start_node(['-p', f'publish_rate:={rate!r}'], env, log)
    cpu: dict[str, float] = {}  # [s of CPU per s]
    elapsed: dict[str, float] = {}  # [s]
    sent: dict[str, int] = {}
    try:
        recorder.wait('the plant', lambda: ready(recorder, process))
        time.sleep(1.0)  # start-up done
        for label, value in (('rest', None), ('accepted', PROBE_AMPLITUDE),
                             ('rejected', math.nan)):
            start, cpu0 = time.monotonic(), cpu_seconds(process.pid)
            count = 0
            while (now := time.monotonic()) < start + duration:
                if value is not None and count < (now - start) * command_rate:
                    data = value if math.isnan(value) else (-1.0) ** count * (value + 1e-6 * count)
                    recorder.input_pub.publish(Float64(data=data))
                    count += 1
                else:
                    time.sleep(0.0005)
            time.sleep(0.5)  # what was sent is taken
            elapsed[label] = time.monotonic() - start
            cpu[label] = (cpu_seconds(process.pid) - cpu0) / elapsed[label]
            sent[label] = count
        logger = recorder.node.get_logger()
        logger.warning('bench_plant_node: a throttled warning (printed once)',
                       throttle_duration_sec=3600.0)
        throttled = Throttled(logger, 3600.0)
        throttled.warning('bench_plant_node: a Throttled warning (printed once)')
        calls = 20_000
        rclpy_us, ours_us = math.inf, math.inf
        for _ in range(5):
            begin = time.perf_counter()
            for _ in range(calls):
                logger.warning('bench_plant_node: a throttled warning (printed once)',
                               throttle_duration_sec=3600.0)
            middle = time.perf_counter()
            for _ in range(calls):
                throttled.warning('bench_plant_node: a Throttled warning (printed once)')
            end = time.perf_counter()
            rclpy_us = min(rclpy_us, 1e6 * (middle - begin) / calls)
            ours_us = min(ours_us, 1e6 * (end - middle) / calls)
        load = os.getloadavg()[0]
    finally:
        process.stop(timeout=15.0)
        recorder.stop()

    def per_command(label: str) -> str:
        extra = (cpu[label] - cpu['rest']) * elapsed[label] / max(sent[label], 1)
        return (f'{1e6 * extra:.1f} µs of CPU per command ({sent[label]} in {duration:g} s, '
                f'{100.0 * cpu[label]:.1f} % of one core)')

    return [
        ('machine load', f'{load:.2f}', 'info', None),
        ('plant at rest', f'{100.0 * cpu["rest"]:.1f} % of one core', 'info', None),
        ('accepted (+ input_change event)', per_command('accepted'), 'info', None),
        ('rejected commands (NaN)', per_command('rejected'), 'info', None),
        ('rclpy throttled warning call', f'{rclpy_us:.2f} µs', 'info', None),
        ('Throttled.warning call', f'{ours_us:.3f} µs', 'info', None),
    ]


def print_rows(title: str, rows: Sequence[Row]) -> None:
    print(title)
    for name, measured, target, ok in rows:
        verdict = '' if ok is None else ('PASS' if ok else 'FAIL')
        print(f'  {name:<31} {measured:<44} {target:<16} {verdict}')


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=60.0, help='real-time phase [s]')
    parser.add_argument('--rate', type=float, default=500.0, help='publish_rate [Hz]')
    parser.add_argument('--clock-duration', type=float, default=10.0,
                        help='publish_clock phase, wall time [s] (0: skip)')
    parser.add_argument('--time-scale', type=float, default=20.0, help='publish_clock phase')
    parser.add_argument('--joints-duration', type=float, default=20.0,
                        help='joints phase: seconds per process (0: skip)')
    parser.add_argument('--trajectory-duration', type=float, default=20.0,
                        help='trajectory phase: seconds per part (0: skip)')
    parser.add_argument('--intake-duration', type=float, default=10.0,
                        help='intake phase: seconds per window (0: skip)')
    parser.add_argument('--intake-rate', type=float, default=2000.0,
                        help='intake phase: commands per second')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID (default: one leased machine-wide, see '
                        'servo_backlash.launching.domains)')
    args = parser.parse_args(argv)
    return run_in_domain(lambda domain: run(args, domain), args.domain_id, 'bench_plant_node')


def run(args: argparse.Namespace, domain: int) -> int:
    """The phases in ROS_DOMAIN_ID ``domain``."""
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(REPO), env.get('PYTHONPATH')]))
    with tempfile.TemporaryDirectory(prefix='bench_plant_node_') as folder:
        env['ROS_LOG_DIR'] = folder
        print(f'plant_node bench: ROS_DOMAIN_ID {domain}, {os.cpu_count()} CPUs, load '
              f'{os.getloadavg()[0]:.2f}')
        if args.duration > 0.0:
            rows = realtime_phase(args.duration, args.rate, env,
                                  Path(folder) / 'realtime.log')
            print_rows(f'real time, {args.rate:g} Hz, {args.duration:g} s:', rows)
        if args.clock_duration > 0.0:
            rows = clock_phase(args.clock_duration, args.time_scale, env,
                               Path(folder) / 'clock.log')
            print_rows(f'publish_clock, {CLOCK_RATE:g} Hz samples, time_scale '
                       f'{args.time_scale:g}, {args.clock_duration:g} s:', rows)
        if args.joints_duration > 0.0:
            rows = joints_phase(args.joints_duration, args.rate, env,
                                Path(folder) / 'joints.log')
            print_rows(f'joints, {args.rate:g} Hz, {args.joints_duration:g} s each:', rows)
        if args.trajectory_duration > 0.0:
            rows = trajectory_phase(args.trajectory_duration, args.rate, env,
                                    Path(folder) / 'trajectory.log')
            print_rows(f'seven joints, {args.rate:g} Hz, step then trajectory, '
                       f'{args.trajectory_duration:g} s each:', rows)
        if args.intake_duration > 0.0:
            rows = intake_phase(args.intake_duration, args.rate, args.intake_rate, env,
                                Path(folder) / 'intake.log')
            print_rows(f'intake, {args.rate:g} Hz, commands at {args.intake_rate:g}/s, '
                       f'{args.intake_duration:g} s each:', rows)
    return 0


if __name__ == '__main__':
    sys.exit(main())
