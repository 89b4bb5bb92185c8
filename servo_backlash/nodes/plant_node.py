"""``plant_node`` (node ``servo_plant``): the exact plant core paced by a ROS 2 clock.

The node never changes the physics; it only translates: parameters -> ``PlantParams``,
commands -> ``Plant.set_input`` at their arrival instants, timer ticks -> ``Plant.run_until(now)``
and one ``joint_states`` sample, core events -> ``events`` messages (topics, parameters, time,
pacing and diagnostics: docs/ros-interface.md#plant_node and #time). The parts: commands.py,
joint_commands.py and intake.py (commands taken by each tick, and by a 2 ms steady poll, before
the sample; events after it), time_source.py (integer ns since a time origin: no drift; a clock
that goes back restarts the plant), listeners.py (``input_subscribers``), runner.py (executor
and SIGINT/SIGTERM), ``core.model.sensor.Encoder`` (``joint_states`` only; events stay exact).
"""

from __future__ import annotations

from collections.abc import Sequence
import math
import sys
import time as wall
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from servo_backlash.core.model.trajectory import (
    event_values,
    points_text,
    Running,
    Trajectory,
    TRAJECTORY_KIND,
)
from servo_backlash.nodes import messages
from servo_backlash.nodes.cdr_encode import encode_diagnostic_status, JointStateEncoder
from servo_backlash.nodes.clock_watch import ClockWatch, ready_line
from servo_backlash.nodes.commands import CommandQueue, EventQueue
from servo_backlash.nodes.intake import CommandIntake
from servo_backlash.nodes.interface import (
    COMMANDS_QOS,
    DESCRIPTION_QOS,
    EVENTS_QOS,
    LATCHED,
    NS,
    RELIABLE,
)
from servo_backlash.nodes.joint_commands import ArrayCommandQueue, CommandQueues, TrajectoryQueue
from servo_backlash.nodes.joints import (
    build_joints,
    Joint,
    joint_names_reason,
    joint_of,
    joint_specs,
    joint_values,
    joints_reason,
    PHYSICS_NAMES,
    physics_of,
    state_names,
)
from servo_backlash.nodes.listeners import Listeners
from servo_backlash.nodes.node_parameters import NodeParameters, physics_reason
from servo_backlash.nodes.parameters import ParamSpec, PLANT_PARAMETERS, PLANT_PHYSICS
from servo_backlash.nodes.runner import run_node, StartupError
from servo_backlash.nodes.time_source import time_source

__all__ = ['ServoPlantNode', 'StartupError', 'main', 'run']

_POLL_S = 0.002  # longest wait [s of wall time] of a command for a tick, else it is polled
_ACK_WAIT_S = 0.5  # longest wait [s of wall time] at shutdown for subscribers to acknowledge
_PHYSICS = frozenset(spec.name for spec in PLANT_PHYSICS)


def _joint_specs(values: dict[str, Any]) -> Sequence[ParamSpec]:
    """The ``<joint>.<name>`` parameters the start-up ``joints`` call for (joints.py)."""
    joints = tuple(values['joints'])
    reason = joint_names_reason(joints)
    if reason:
        raise StartupError(reason)
    return joint_specs(joints, values)


class ServoPlantNode(Node):
    """The servo plant as a ROS 2 node (see the module docstring and the README)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('servo_plant', **kwargs)
        self._values: dict[str, Any] = {}  # until NodeParameters has the start-up values
        self._values = NodeParameters(
            self, PLANT_PARAMETERS, self._check, self._on_parameters, _joint_specs).values
        values = self._values
        self._joint_names: tuple[str, ...] = tuple(values['joints'])
        try:
            self._joints: list[Joint] = build_joints(values, self._joint_names)
        except ValueError as error:
            raise StartupError(str(error)) from None
        # Every joint runs to the same instants: the first one's plant keeps the time.
        self._plant = self._joints[0].plant
        self._publish_velocity = bool(values['publish_velocity'])
        self._origin_ns: int | None = None
        self._clock_ns = 0  # the latest reading of the node clock (ns), to see it go back
        self._description_due = False  # a change made while the clock is not valid
        self._last_sample_ns = -1  # stamp of the last joint_states sample
        self._stats = dict.fromkeys(
            ('ticks', 'late_ticks', 'samples', 'lagging_samples', 'clock_jumps_back'), 0)
        self._max_lag = 0.0  # largest now - sample instant since the last report [s]
        self._max_interval = 0.0  # largest tick interval since the last report [s]
        self._last_tick_wall: float | None = None
        self._window = (wall.monotonic(), 0.0)  # (wall time, sim time) of the last report
        self._fqn = self.get_fully_qualified_name()

        qos = qos_profile_sensor_data if values['joint_states_qos'] == 'sensor_data' else (
            RELIABLE)
        self._joint_pub = self.create_publisher(JointState, 'joint_states', qos)
        self._joint_encoder = JointStateEncoder(
            state_names(self._joint_names), positions_only=not self._publish_velocity)
        self._events = EventQueue(
            self.create_publisher(DiagnosticStatus, 'events', EVENTS_QOS).publish)
        self._description_pub = self.create_publisher(
            DiagnosticStatus, 'plant_description', DESCRIPTION_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE)
        time = self._time = time_source(
            self, max(1, round(NS / float(values['publish_rate']))),
            bool(values['publish_clock']), float(values['time_scale']))
        limit = float(values['input_limit'])
        clocks = (self.get_logger(), self._now_ns, time.arrival_scale, self._core_ns)
        self._commands: CommandQueue | CommandQueues
        rate = float(values['command_rate']) or float(values['publish_rate'])
        self._command_period_ns = max(1, round(NS / rate))
        self._pending: tuple[Trajectory, int] | None = None  # (trajectory, start [ns])
        self._running: Running | None = None
        if self._joint_names:  # a robot: ros2_control's commands and joint_trajectory
            self._intake = CommandIntake(self, Float64MultiArray, 'commands', COMMANDS_QOS)
            trajectories = CommandIntake(self, JointTrajectory, 'joint_trajectory', COMMANDS_QOS)
            self._intakes = [self._intake, trajectories]
            self._commands = CommandQueues([
                ArrayCommandQueue(self._intake, *clocks, self._apply_inputs, limit,
                                  len(self._joints)),
                TrajectoryQueue(trajectories, *clocks, self._accept_trajectory, limit,
                                self._joint_names)])
            command_topics = ['commands', 'joint_trajectory']
        else:
            self._intake = CommandIntake(self, Float64, 'input_angle', COMMANDS_QOS)
            self._intakes = [self._intake]
            self._commands = CommandQueue(self._intake, *clocks, self._apply_input, limit)
            command_topics = ['input_angle']
        self._listeners = Listeners(self, self._intake.topic, LATCHED)
        self.create_service(Trigger, 'reset', self._on_reset)
        self._clock_watch = ClockWatch(self)
        self._ready_line = ready_line(self, [
            'joint_states', 'events', 'plant_description', '/diagnostics', *command_topics,
            'input_subscribers', *time.topics])
        self.create_timer(time.tick_s, self._on_tick, clock=time.timer_clock)
        self.create_timer(1.0, self._on_diagnostics, clock=time.timer_clock)
        if time.start_ns is not None:
            self._start(time.start_ns)
        else:
            self._clock_watch.check()  # the ready line follows with the first valid reading
        # On the steady clock: says when the node waits for /clock, and counts /clock writers.
        self.create_timer(1.0, self._on_watch, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._poll_timer: Any = None
        if time.tick_s > _POLL_S or self.get_parameter('use_sim_time').value:
            self._start_polling()

    def _start_polling(self) -> None:
        """Ticks further apart than the poll period, or paced by /clock (which may pause, or
        not have come yet): commands are also taken on the steady clock, so they never wait
        for a tick (and are rejected at once while the clock is not valid)."""
        if self._poll_timer is None:
            self._poll_timer = self.create_timer(
                _POLL_S, self._on_poll, clock=Clock(clock_type=ClockType.STEADY_TIME))

    # --- time -------------------------------------------------------------------------------
    def _now_ns(self) -> int | None:
        """The current time in ns (None until the clock is valid)."""
        now = self._time.now_ns()
        if now is None:
            return None
        if self._origin_ns is None:
            self._start(now)
        elif now < self._clock_ns:
            self._restart_timeline(now)
        elif self._description_due:
            self._publish_description()
        self._clock_ns = now
        return now

    def _start(self, origin_ns: int) -> None:
        """The first valid reading of the clock: the time origin; the node is ready."""
        self._origin_ns = origin_ns
        self._publish_description()
        self.get_logger().info(self._ready_line)

    def _restart_timeline(self, now: int) -> None:
        """The clock went back (a restarted simulation's /clock, a step of the system clock):
        the plant restarts from its initial state with ``now`` as the new time origin (a new
        plant_description tells the analysis), as a simulator reset would. The old timeline's
        events are published first; commands taken but not yet due are applied at ``now``."""
        self._stats['clock_jumps_back'] += 1
        self.get_logger().warning(
            f'the clock went back from {self._clock_ns} ns to {now} ns: the plant restarts '
            'from its initial state with this instant as its time origin')
        self._flush_events()
        self._commands.restart(now)
        self._pending = self._running = None  # a trajectory is of the old timeline
        for joint in self._joints:
            joint.plant.reset(time=0.0)
            joint.parameter_time = 0.0
        self._origin_ns = now
        self._last_sample_ns = -1
        self._window = (wall.monotonic(), 0.0)
        self._publish_description()

    def _seconds(self, ns: int) -> float:
        assert self._origin_ns is not None
        return (ns - self._origin_ns) / NS

    def _core_ns(self) -> int:
        """The instant [ns] up to which the core has run."""
        assert self._origin_ns is not None
        return self._origin_ns + math.ceil(self._plant.time * NS)

    def _run_to(self, ns: int) -> None:
        """The core up to ``ns`` (never backwards)."""
        if self._pending is not None or self._running is not None:
            self._follow_trajectory(ns)
        self._run_plants_to(ns)

    # --- trajectories -----------------------------------------------------------------------
    def _accept_trajectory(self, trajectory: Trajectory, ns: int) -> None:
        """A valid trajectory that arrived at ``ns``: it starts at its start (not before its
        arrival) and replaces one that has not started yet."""
        self._pending = (trajectory, max(trajectory.start_ns, ns))

    def _follow_trajectory(self, ns: int) -> None:
        """The trajectory's starts and samples up to ``ns``, each at its instant (a start
        before a sample at the same instant)."""
        assert self._origin_ns is not None
        origin = self._origin_ns
        while True:
            pending, running = self._pending, self._running
            start = None if pending is None else pending[1]
            sample = None if running is None or running.next_ns is None else (
                origin + running.next_ns)
            if start is not None and start <= ns and (sample is None or start <= sample):
                self._run_plants_to(start)
                self._start_trajectory(start)
            elif sample is not None and sample <= ns:
                assert running is not None
                self._run_plants_to(sample)
                _, values = running.take()
                for index, value in zip(running.trajectory.joints, values, strict=True):
                    plant = self._joints[index].plant
                    if value != plant.state.input_angle:
                        self._events.extend(plant.pop_events(), self._joints[index].name)
                        plant.set_input(value)
                        plant.pop_events()  # the trajectory event states the samples
                if running.next_ns is None:
                    self._running = None
            else:
                return

    def _run_plants_to(self, ns: int) -> None:
        t = self._seconds(ns)
        if t > self._plant.time:
            for joint in self._joints:
                joint.plant.run_until(t)

    def _start_trajectory(self, ns: int) -> None:
        """The pending trajectory starts at ``ns``: one trajectory event per joint it names,
        one without points for each joint of the replaced one it leaves out."""
        assert self._pending is not None and self._origin_ns is not None
        trajectory, _ = self._pending
        self._pending = None
        origin = self._origin_ns
        starts = [self._joints[i].plant.state.input_angle for i in trajectory.joints]
        replaced = self._running
        self._running = Running(trajectory, trajectory.start_ns - origin, ns - origin,
                                self._command_period_ns, starts)
        self._queue_events()
        for column, index in enumerate(trajectory.joints):
            self._trajectory_event(ns, index, trajectory, starts[column], (
                trajectory.offsets_ns, [point[column] for point in trajectory.positions]))
        if replaced is not None and replaced.next_ns is not None:
            for index in sorted(set(replaced.trajectory.joints) - set(trajectory.joints)):
                self._trajectory_event(
                    ns, index, trajectory, self._joints[index].plant.state.input_angle, ((), ()))

    def _trajectory_event(self, ns: int, index: int, trajectory: Trajectory, start: float,
                          points: tuple[Sequence[int], Sequence[float]]) -> None:
        """The trajectory event of joint ``index`` at ``ns`` (see trajectory.py), serialised
        when its turn comes to be published: after the tick's sample, which it would delay."""
        joint = self._joints[index]
        name = str(joint.name)
        t = self._seconds(ns)
        period_ns = self._command_period_ns

        def encode() -> bytes:
            return encode_diagnostic_status(
                0, TRAJECTORY_KIND, f'{name}: trajectory at t = {t:.9f} s from {start!r} rad',
                'servo_plant', event_values(t, ns, name, start, trajectory.start_ns,
                                            period_ns, points_text(*points)))
        self._events.append_cdr(encode)

    def _queue_events(self) -> None:
        """The core's events into the queue, each joint's oldest first."""
        for joint in self._joints:
            self._events.extend(joint.plant.pop_events(), joint.name)

    def _publish_events(self) -> None:
        """The core's events, oldest first, until the tick's deadline (``EventQueue``)."""
        assert self._origin_ns is not None
        self._queue_events()
        self._events.publish_some(self._origin_ns)

    def _flush_events(self) -> None:
        """Every event of the core, oldest first."""
        assert self._origin_ns is not None
        self._queue_events()
        self._events.publish_all(self._origin_ns)

    def _publish_sample(self, ns: int) -> None:
        """The sample at ``ns``, then the events up to it (samples first: they are the
        real-time output; a subscriber busy with events would receive them late)."""
        self._run_to(ns)
        if ns <= self._last_sample_ns:  # a tick held back by a backlog at the same instant
            self._publish_events()
            return
        self._last_sample_ns = ns
        self._stats['samples'] += 1
        sec, nanosec = divmod(ns, NS)
        motors: list[float] = []
        loads: list[float] = []
        velocities: tuple[list[float], list[float]] = ([], [])  # motors, loads
        efforts: tuple[list[float], list[float]] = ([], [])  # drives, frictions
        for joint in self._joints:
            plant = joint.plant
            state = plant.state
            angles = (state.motor_angle, state.load_angle)
            if joint.reader is not None:  # the sensor: joint_states only, events stay exact
                angles = joint.reader.read_one(*angles)
            motors.append(angles[0])
            loads.append(angles[1])
            if self._publish_velocity:
                velocities[0].append(state.motor_velocity)
                velocities[1].append(state.load_velocity)
                efforts[0].append(plant.drive())
                efforts[1].append(plant.friction())
        if self._joint_names:  # the joints' (load) angles first, then their motors'
            arrays = [loads + motors, velocities[1] + velocities[0], efforts[1] + efforts[0]]
        else:  # motor, load
            arrays = [motors + loads, velocities[0] + velocities[1], efforts[0] + efforts[1]]
        self._joint_pub.publish(self._joint_encoder.encode(sec, nanosec, *arrays))
        self._publish_events()

    def _catch_up_grid(self, now: int) -> None:
        """On a grid of samples (the plant owns time): every grid sample up to ``now``."""
        for ns in self._time.grid_until(now):
            self._publish_sample(ns)

    # --- callbacks --------------------------------------------------------------------------
    def _on_tick(self) -> None:
        tick_wall = wall.monotonic()
        start = wall.perf_counter()
        tick_s = self._time.tick_s
        commands_deadline = self._events.start_tick(start, tick_s)
        early = self._now_ns() if self._origin_ns is not None else None
        if early is not None:
            # Apply the commands before reading the sample's instant, so that little work is
            # left between that instant and the publication (commands arriving in between wait
            # for the next tick, as they must); a second take after the reading gets the rest.
            self._commands.take(early, commands_deadline)
        now = self._now_ns()
        if now is None:
            self._commands.reject_all()
            return
        if self._last_tick_wall is not None:
            interval = tick_wall - self._last_tick_wall
            self._max_interval = max(self._max_interval, interval)
            if interval > self._time.late_s:
                self._stats['late_ticks'] += 1
        self._last_tick_wall = tick_wall
        self._stats['ticks'] += 1
        complete = self._commands.take(now, commands_deadline)
        if complete < now:
            self._stats['lagging_samples'] += 1
            self._max_lag = max(self._max_lag, (now - complete) / NS)
        self._events.after_commands(start, tick_s)
        if self._time.grid:
            self._catch_up_grid(complete)
            self._run_to(complete)
            self._publish_events()
            self._time.publish(complete)
        else:
            self._publish_sample(complete)

    def _on_poll(self) -> None:
        """Commands (and their events) between ticks: see ``_POLL_S``."""
        now = self._now_ns()
        if now is None:
            self._commands.reject_all()
            return
        self._commands.take(now, self._events.start_poll(wall.perf_counter(), _POLL_S))
        self._publish_events()

    def _apply_input(self, value: float, ns: int) -> None:
        """A valid command [rad], effective at ``ns``; its events are queued."""
        self._catch_up_grid(ns)
        self._run_to(ns)
        self._plant.set_input(value)
        self._events.extend(self._plant.pop_events())

    def _apply_inputs(self, values: Sequence[float], ns: int) -> None:
        """Valid inputs [rad] of every joint, in ``joints`` order, effective at ``ns``; a
        joint whose input does not change has no event."""
        self._catch_up_grid(ns)
        self._run_to(ns)
        for joint, value in zip(self._joints, values, strict=True):
            if value != joint.plant.state.input_angle:
                joint.plant.set_input(value)
                self._events.extend(joint.plant.pop_events(), joint.name)

    def _sync(self, now: int) -> None:
        """Everything up to ``now``: received inputs, grid samples, events (all published)."""
        self._commands.take(now)
        self._catch_up_grid(now)
        self._run_to(now)
        self._flush_events()

    def destroy_node(self) -> None:
        """Apply the inputs received and publish the events queued, wait (at most
        ``_ACK_WAIT_S`` in all) until every reliable subscriber has acknowledged what is
        published, so a recorder beside the plant has the last samples, then destroy."""
        now = self._now_ns()
        if now is not None:
            self._sync(now)
        deadline = wall.monotonic() + _ACK_WAIT_S
        for publisher in self.publishers:
            left = max(0.0, deadline - wall.monotonic())
            publisher.wait_for_all_acked(Duration(nanoseconds=round(left * 1e9)))
        for intake in self._intakes:
            intake.destroy()
        super().destroy_node()

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        now = self._now_ns()
        if now is None:
            response.success, response.message = False, 'the clock is not valid yet'
            return response
        self._sync(now)
        self._pending = self._running = None  # back to the initial state: no trajectory
        for joint in self._joints:
            joint.plant.reset()
        self._run_to(now)
        self._flush_events()
        lines = []
        for joint in self._joints:
            state = joint.plant.state
            lines.append(
                f'{"" if joint.name is None else joint.name + ": "}motor '
                f'{state.motor_angle!r} rad, load {state.load_angle!r} rad, input '
                f'{state.input_angle!r} rad')
        response.success = True
        response.message = f'reset at t = {self._plant.time:.9f} s: ' + '; '.join(lines)
        return response

    def _check(self, values: dict[str, Any]) -> str | None:
        """The cross-parameter checks (``NodeParameters``): the model of the top level and of
        every joint; with joints, the top-level model is the start-up default only."""
        reason = physics_reason(values)
        joints = tuple(values['joints'])
        if reason or not joints:
            return reason
        reason = joints_reason(values, joints)
        if reason:
            return reason
        for name in PHYSICS_NAMES:
            if self._values and values[name] != self._values[name]:
                return (f'{name} is the joints\' start-up default: set it per joint '
                        f'({joints[0]}.{name})')
        return None

    def _on_parameters(self, names: set[str]) -> None:
        """After a change (checked by ``NodeParameters``; ``self._values`` has it)."""
        if 'use_sim_time' in names:
            if self.get_parameter('use_sim_time').value:
                self._start_polling()
            self._clock_watch.check(changed=True)
        changed = self._changed_joints(names)
        if 'input_limit' not in names and not changed:
            return
        now = self._now_ns()
        if now is not None:
            self._sync(now)  # inputs that arrived before the change, judged by the old limit
        described = changed
        if 'input_limit' in names:
            self._commands.input_limit = float(self._values['input_limit'])
            described = self._joints  # every description states the limit
        for joint in changed:
            joint.plant.set_params(physics_of(joint_values(self._values, joint.name)))
            joint.parameter_set += 1
            joint.parameter_time = joint.plant.time
        if now is None:  # published once the clock is valid (again)
            self._description_due = self._origin_ns is not None
            return
        self._run_to(now)
        self._flush_events()
        self._publish_description(described)

    def _changed_joints(self, names: set[str]) -> list[Joint]:
        """The joints whose physics ``names`` set (the single servo: the top-level ones)."""
        if not self._joint_names:
            return list(self._joints) if names & _PHYSICS else []
        touched = {found[0] for found in (joint_of(name, self._joint_names) for name in names)
                   if found is not None and found[1] in _PHYSICS}
        return [joint for joint in self._joints if joint.name in touched]

    def _on_watch(self) -> None:
        """Steady 1 Hz: a line when the node waits for /clock (use_sim_time without one) and
        when it comes; with publish_clock, a warning while another node publishes /clock."""
        self._clock_watch.check()
        self._time.check()

    def _publish_description(self, joints: Sequence[Joint] | None = None) -> None:
        """The description of each of ``joints`` (None: every joint)."""
        assert self._origin_ns is not None
        self._description_due = False
        for joint in self._joints if joints is None else joints:
            self._description_pub.publish(messages.description_status(
                joint.plant.params, self._origin_ns, joint.parameter_set,
                parameter_time=joint.parameter_time, input_limit=self._commands.input_limit,
                input_angle=joint.plant.state.input_angle, joint=joint.name))

    def _on_diagnostics(self) -> None:
        now = self._now_ns()
        if now is None:
            return
        wall_now = wall.monotonic()
        sim_now = self._seconds(now)
        wall_then, sim_then = self._window
        factor = (sim_now - sim_then) / (wall_now - wall_then) if wall_now > wall_then else 0.0
        self._window = (wall_now, sim_now)
        state = self._plant.state
        stats = self._stats
        level = DiagnosticStatus.OK
        message = 'running'
        if stats['ticks'] and stats['late_ticks'] > 0.05 * stats['ticks']:
            level, message = DiagnosticStatus.WARN, 'more than 5% of ticks late'
        status = DiagnosticStatus(
            level=level, name=f'{self._fqn}: simulation', hardware_id='servo_plant',
            message=message, values=messages.key_values({
                'sim_time': state.time, 'time_since_last_sample': sim_now - state.time,
                'ticks': str(stats['ticks']), 'late_ticks': str(stats['late_ticks']),
                'max_tick_interval_ms': 1e3 * self._max_interval,  # since the last report
                'inputs_accepted': str(self._commands.accepted),
                'inputs_rejected': str(self._commands.rejected),
                'events_pending': str(len(self._events)),
                'inputs_pending': str(len(self._commands)),
                'samples': str(stats['samples']),
                'lagging_samples': str(stats['lagging_samples']),
                'clock_jumps_back': str(stats['clock_jumps_back']),
                'max_sample_lag_ms': 1e3 * self._max_lag,  # since the last report
                'real_time_factor': factor, 'motor_mode': state.motor_mode.value,
                'coupling': state.coupling.value,
                'parameter_set': str(self._joints[0].parameter_set), **self._joint_diagnostics()}))
        self._max_interval = self._max_lag = 0.0
        array = DiagnosticArray(status=[status])
        array.header.stamp = messages.stamp(now)
        self._diag_pub.publish(array)

    def _joint_diagnostics(self) -> dict[str, str]:
        """With joints: each joint's motor mode, coupling and parameter set."""
        out = {}
        for joint in self._joints:
            if joint.name is not None:
                state = joint.plant.state
                out[f'{joint.name}.motor_mode'] = state.motor_mode.value
                out[f'{joint.name}.coupling'] = state.coupling.value
                out[f'{joint.name}.parameter_set'] = str(joint.parameter_set)
        return out


def run(args: Sequence[str] | None = None) -> int:
    """Run the node until SIGINT/SIGTERM (or an rclpy shutdown); returns the exit status (see
    servo_backlash/nodes/runner.py for the signal handling)."""
    return run_node('plant_node', ServoPlantNode, args)


def main() -> None:
    sys.exit(run())
