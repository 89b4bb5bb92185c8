"""``plant_node`` (node ``servo_plant``): the exact plant core paced by a ROS 2 clock.

The node never changes the physics; it only translates: parameters -> ``PlantParams``,
``input_angle`` messages -> ``Plant.set_input`` at the instant they arrive, timer ticks ->
``Plant.run_until(now)`` and one ``joint_states`` sample, core events -> ``events`` messages.

Commands: ``CommandIntake`` (intake.py) keeps the input_angle subscription out of the executor;
each tick takes the messages received so far (up to 4096 at a time) and applies each at its
arrival instant (the middleware's reception time, mapped to the node clock; with use_sim_time
the instant it is taken), before the sample at ``now``. When ticks are further apart than 2 ms,
or follow /clock, a steady 2 ms poll takes them too. A tick spends at most 60 % of its period on
commands: with a backlog left (a burst, a stall) it publishes an exact sample at the instant
just before the first command left (``lagging_samples``, ``max_sample_lag_ms``) rather than
stall. Events are published oldest first, CDR-encoded directly, after the tick's sample, within
half the period (a fifth after the commands when those took more), so during a burst they queue
(``events_pending``) instead of delaying the samples. At shutdown the node applies what has
arrived and publishes every queued event.

Time: the core's time is seconds since a time origin (the first valid clock reading), computed
from integer nanoseconds as ``(now_ns - origin_ns) * 1e-9``, so late ticks lose no accuracy and
the simulation never drifts from the clock. A clock that goes back restarts the plant from its
initial state with a new time origin (``clock_jumps_back`` in /diagnostics). Under
use_sim_time with no /clock message yet (the clock reads 0: at start-up, or use_sim_time set at
run time) the plant stands still with its state kept, rejects commands (the clock cannot place
them) and says it waits for /clock; when /clock comes, a reading behind the last one restarts
the plant as above, a later one continues it. With
``publish_clock`` the plant owns time: it publishes /clock, runs ``time_scale`` times faster
than real time and publishes its samples on a fixed grid of 1/publish_rate simulated seconds.

Sensor: ``joint_states`` positions go through ``core.sensor.Encoder`` (``encoder_resolution``,
``position_noise``, ``noise_seed``; the noise stream of ``simulate(..., encoder=)`` for the same
seed, two draws a sample); ``publish_velocity:=false`` leaves velocity and effort empty. The
``events`` stay exact.

Listeners: every ``LISTENERS_S`` of steady time the node reads, from its view of the ROS graph,
which nodes subscribe to its resolved input_angle topic, and publishes that set (node name ->
number of subscriptions, its own included; an endpoint whose node name the graph does not
know yet is left out until it does) on the latched ``input_subscribers`` whenever it changes
(layout: nodes/messages.py). A commander waits for every node listed there, so a
recorder the plant has long discovered is never missed by a command sent from a new process.

Names and logs: the /diagnostics status is named ``<fully qualified node name>: simulation``;
the node logs one ``ready:`` line (name, ROS_DOMAIN_ID, topics) once its clock is valid, one
line while it waits for /clock (use_sim_time, at start-up or set at run time), and, with
publish_clock, a warning while another node publishes /clock too. An integer given for a
double parameter (``-p velocity_constant:=4``, at start-up or at run time) is that double.

Pacing: one sample per timer tick, stamped with the tick's clock reading (or, with a backlog of
commands, the earlier instant up to which they are applied); a tick delayed by
more than a period (the process not scheduled) is not repeated: rcl timers skip missed periods,
so the next sample simply covers the longer interval (``late_ticks`` in /diagnostics counts
intervals over 1.5 periods). The node spins rclpy's EventsExecutor when the installed rclpy has
it (``SERVO_BACKLASH_EXECUTOR=single`` selects the SingleThreadedExecutor), in a
``spin_once`` loop in the main thread. SIGINT/SIGTERM are handled by the node, not by rclpy:
the first stops the loop and shuts down cleanly (exit status 0), a second one interrupts.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
import math
import struct
import sys
import time as wall
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType, ROSClock
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from servo_backlash.core.params import PlantParams
from servo_backlash.core.plant import Event, Plant, PlantState
from servo_backlash.core.sensor import Encoder
from servo_backlash.nodes import messages
from servo_backlash.nodes.cdr_encode import JointStateEncoder
from servo_backlash.nodes.clock_watch import ClockWatch, ready_line
from servo_backlash.nodes.intake import CommandIntake
from servo_backlash.nodes.parameters import (
    coerce_integer_overrides,
    declare_all,
    doubles_from_integers,
    PLANT_PARAMETERS,
    PLANT_PHYSICS,
    values_of,
)
from servo_backlash.nodes.runner import run_node, StartupError
from servo_backlash.nodes.throttle import Throttled

__all__ = ['ServoPlantNode', 'StartupError', 'main', 'run']

_NS = 1_000_000_000
_LE_DOUBLE, _BE_DOUBLE = struct.Struct('<d'), struct.Struct('>d')
_SPECS = {spec.name: spec for spec in PLANT_PARAMETERS}
# Shares of a tick period: for queued commands, then for queued events (when the commands took
# most of the tick: a fifth after them, up to 80 % of the period in all).
_INPUT_SHARE = 0.6
_EVENT_SHARE = 0.5
_BUSY_EVENT_SHARE = 0.2
_TICK_SHARE = 0.8
_TAKE_LIMIT = 4096  # commands taken into the node at a time (the rest wait in the middleware)
_POLL_S = 0.002  # longest wait [s of wall time] of a command for a tick, else it is polled
_ACK_WAIT_S = 1.0  # longest wait [s of wall time] at shutdown for subscribers to acknowledge
_PHYSICS = tuple(spec.name for spec in PLANT_PHYSICS)
LISTENERS_S = 0.2  # period [s of steady time] of the input_subscribers check
LISTENERS_FULL = 5  # every this many checks the names are read even if the count is the same
# The graph's name of an endpoint whose node is not known yet (rmw: discovered before the
# participant's node information; it gets its name within milliseconds, or never for a
# non-ROS DDS reader): not listed, as nobody can wait for it by name.
_UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
COMMANDS = QoSProfile(depth=100_000, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _float64_from_cdr(data: bytes) -> float | None:
    """The value of a CDR-serialised std_msgs/msg/Float64 (None if malformed)."""
    if len(data) < 12 or data[0] != 0 or data[1] not in (0, 1):
        return None
    return float((_LE_DOUBLE if data[1] else _BE_DOUBLE).unpack_from(data, 4)[0])


def physics_from(values: dict[str, Any]) -> PlantParams:
    return PlantParams(*(float(values[name]) for name in _PHYSICS))


class ServoPlantNode(Node):
    """The servo plant as a ROS 2 node (see the module docstring and the README)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('servo_plant', **kwargs)
        coerce_integer_overrides(self, PLANT_PARAMETERS)
        try:
            declare_all(self, PLANT_PARAMETERS)
        except Exception as error:  # rclpy's InvalidParameter*Exception: name + reason
            raise StartupError(str(error)) from None
        values = values_of(self, PLANT_PARAMETERS)
        for name, value in values.items():
            reason = _SPECS[name].check(value)
            if reason:
                raise StartupError(reason)
        try:
            params = physics_from(values)
        except ValueError as error:  # names the parameter
            raise StartupError(str(error)) from None
        motor, load = values['initial_motor_angle'], values['initial_load_angle']
        try:
            self._plant = Plant(params, PlantState(
                motor_angle=motor, load_angle=load, input_angle=values['initial_input_angle']))
        except ValueError as error:  # the only check left: the load outside the gap
            raise StartupError(
                f'initial_load_angle = {load!r} rad does not fit initial_motor_angle = '
                f'{motor!r} rad: {error}') from None
        self._input_limit = float(values['input_limit'])
        try:
            encoder = Encoder(float(values['encoder_resolution']),
                              float(values['position_noise']), int(values['noise_seed']))
        except ValueError as error:
            raise StartupError(str(error)) from None
        self._reader = None if encoder.exact else encoder.reader()
        self._publish_velocity = bool(values['publish_velocity'])
        self._owns_time = bool(values['publish_clock'])
        self._time_scale = float(values['time_scale'])
        rate = float(values['publish_rate'])
        self._period_ns = max(1, round(_NS / rate))
        self._origin_ns: int | None = None
        self._clock_ns = 0  # the latest reading of the node clock (ns), to see it go back
        self._parameter_set = 0
        self._description_due = False  # a change made while the clock was not valid
        self._next_sample = 0  # grid index (publish_clock mode)
        self._last_sample_ns = -1  # stamp of the last joint_states sample
        self._pending: deque[Event] = deque()  # events not yet published, in order
        self._arrived: deque[tuple[bytes, int]] = deque()  # inputs taken, not yet due (ns)
        self._stats = {
            'ticks': 0, 'late_ticks': 0, 'samples': 0, 'accepted': 0, 'rejected': 0,
            'lagging_samples': 0, 'clock_jumps_back': 0}
        self._max_lag = 0.0  # largest now - sample instant since the last report [s]
        self._last_tick_wall: float | None = None
        self._tick_s = 0.0  # timer period [s of wall time]
        self._deadline = 0.0  # perf_counter until which this tick may publish queued events
        self._max_interval = 0.0
        self._window = (wall.monotonic(), 0.0)  # (wall time, sim time) of the last report
        self._steady_start = wall.monotonic_ns()
        self._fqn = self.get_fully_qualified_name()

        qos = qos_profile_sensor_data if values['joint_states_qos'] == 'sensor_data' else (
            RELIABLE)
        self._joint_pub = self.create_publisher(JointState, 'joint_states', qos)
        self._joint_encoder = JointStateEncoder(
            messages.JOINT_NAMES, positions_only=not self._publish_velocity)
        self._event_pub = self.create_publisher(DiagnosticStatus, 'events', RELIABLE)
        self._description_pub = self.create_publisher(
            DiagnosticStatus, 'plant_description', LATCHED)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE)
        self._clock_pub = (
            self.create_publisher(ClockMsg, '/clock', RELIABLE) if self._owns_time else None)
        self._intake = CommandIntake(self, Float64, 'input_angle', COMMANDS)
        self._input_topic = self._intake.topic
        self._listeners_pub = self.create_publisher(
            DiagnosticStatus, 'input_subscribers', LATCHED)
        self._listeners: dict[str, int] | None = None  # as last published
        self._listener_count = -1  # subscriptions in the graph at the last full read
        self._listener_checks = 0
        self._unnamed = False  # the last full read met an endpoint without a node name
        self._warn_malformed = Throttled(self.get_logger(), 1.0)
        self._warn_input = Throttled(self.get_logger(), 1.0)
        self._warn_clock = Throttled(self.get_logger(), 1.0)
        self.create_service(Trigger, 'reset', self._on_reset)
        self.add_pre_set_parameters_callback(
            lambda parameters: doubles_from_integers(parameters, PLANT_PARAMETERS))
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._clock_watch = ClockWatch(self)
        self._warn_clocks = Throttled(self.get_logger(), 10.0)
        topics = ['joint_states', 'events', 'plant_description', '/diagnostics', 'input_angle',
                  'input_subscribers']
        if self._clock_pub is not None:
            topics.append('/clock')
        self._ready_line = ready_line(self, topics)
        if self._owns_time:
            tick = max(self._period_ns / self._time_scale / _NS, 0.002)
            self._tick_s = tick
            self._origin_ns = 0
            self._publish_description()
            self.create_timer(tick, self._on_tick, clock=steady)
            self.create_timer(1.0, self._on_diagnostics, clock=steady)
            self.get_logger().info(self._ready_line)
        else:
            self._tick_s = self._period_ns / _NS
            self.create_timer(self._tick_s, self._on_tick)
            self.create_timer(1.0, self._on_diagnostics)
            self._clock_watch.check()  # the ready line follows with the first valid reading
        # On the steady clock: says when the node waits for /clock, and counts /clock writers.
        self.create_timer(1.0, self._on_watch, clock=steady)
        self._on_listeners()
        self.create_timer(LISTENERS_S, self._on_listeners, clock=steady)
        self._poll_timer: Any = None
        if self._tick_s > _POLL_S or self.get_parameter('use_sim_time').value:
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
        if self._owns_time:
            elapsed = wall.monotonic_ns() - self._steady_start
            return round(elapsed * self._time_scale)
        now = int(self.get_clock().now().nanoseconds)
        if now <= 0:
            # use_sim_time before the first /clock message (at start-up, or set at run time):
            # the plant stands still, state kept, until /clock comes.
            return None
        if self._origin_ns is None:
            self._origin_ns = now
            self._publish_description()
            self.get_logger().info(self._ready_line)
        elif now < self._clock_ns:
            self._restart_timeline(now)
        elif self._description_due:
            self._publish_description()
        self._clock_ns = now
        return now

    def _restart_timeline(self, now: int) -> None:
        """The clock went back (a restarted simulation's /clock, a step of the system clock):
        the plant restarts from its initial state with ``now`` as the new time origin (a new
        plant_description tells the analysis), as a simulator reset would. The old timeline's
        events are published first; commands taken but not yet due are applied at ``now``."""
        old = self._clock_ns
        self._stats['clock_jumps_back'] += 1
        self.get_logger().warning(
            f'the clock went back from {old} ns to {now} ns: the plant restarts from its '
            'initial state with this instant as its time origin')
        self._publish_events(budgeted=False)
        self._arrived = deque((data, now) for data, _ in self._arrived)
        self._plant.reset(time=0.0)
        self._origin_ns = now
        self._last_sample_ns = -1
        self._window = (wall.monotonic(), 0.0)
        self._publish_description()

    def _seconds(self, ns: int) -> float:
        assert self._origin_ns is not None
        return (ns - self._origin_ns) / _NS

    def _advance(self, ns: int, budgeted: bool = False) -> None:
        """Advance the core to ``ns`` (never backwards) and publish its events, in order: all
        of them, or (``budgeted``, in a tick) until the tick's deadline, keeping the rest queued
        for the next ticks (a burst of commands delays events, never samples)."""
        self._run_to(ns)
        self._publish_events(budgeted)

    def _run_to(self, ns: int) -> None:
        """The core up to ``ns`` (never backwards)."""
        t = self._seconds(ns)
        if t > self._plant.time:
            self._plant.run_until(t)

    def _publish_events(self, budgeted: bool) -> None:
        """The core's events, oldest first: all, or until the deadline (see ``_advance``) but
        at least one a call, so that events never starve behind ticks that overrun their
        budget (a loaded machine catching up many grid samples a tick)."""
        self._pending.extend(self._plant.pop_events())
        pending, publish, origin = self._pending, self._event_pub.publish, self._origin_ns
        assert origin is not None
        if not budgeted:
            while pending:
                publish(messages.event_cdr(pending.popleft(), origin))
            return
        deadline = self._deadline
        if pending:
            publish(messages.event_cdr(pending.popleft(), origin))
        while pending and wall.perf_counter() < deadline:
            publish(messages.event_cdr(pending.popleft(), origin))

    def _publish_sample(self, ns: int) -> None:
        """The sample at ``ns``, then the events up to it (samples first: they are the
        real-time output; a subscriber busy with events would receive them late)."""
        self._run_to(ns)
        plant = self._plant
        if ns <= self._last_sample_ns:  # a tick held back by a backlog at the same instant
            self._publish_events(budgeted=True)
            return
        self._last_sample_ns = ns
        self._stats['samples'] += 1
        state = plant.state
        sec, nanosec = divmod(ns, _NS)
        position = (state.motor_angle, state.load_angle)
        if self._reader is not None:  # the sensor: joint_states only, events stay exact
            position = self._reader.read_one(*position)
        rates = ((state.motor_velocity, state.load_velocity), (plant.drive(), plant.friction())
                 ) if self._publish_velocity else ((), ())
        self._joint_pub.publish(self._joint_encoder.encode(sec, nanosec, position, *rates))
        self._publish_events(budgeted=True)

    def _catch_up_grid(self, now: int) -> None:
        """publish_clock mode: every grid sample up to ``now``."""
        while self._next_sample * self._period_ns <= now:
            self._publish_sample(self._next_sample * self._period_ns)
            self._next_sample += 1

    # --- callbacks --------------------------------------------------------------------------
    def _on_tick(self) -> None:
        tick_wall = wall.monotonic()
        start = wall.perf_counter()
        self._deadline = start + _BUSY_EVENT_SHARE * self._tick_s  # while taking commands
        inputs_deadline = start + _INPUT_SHARE * self._tick_s
        early = self._now_ns() if self._origin_ns is not None else None
        if early is not None:
            # Apply the commands before reading the sample's instant, so that little work is
            # left between that instant and the publication (commands arriving in between wait
            # for the next tick, as they must); a second take after the reading gets the rest.
            self._take_inputs(early, inputs_deadline)
        now = self._now_ns()
        if now is None:
            self._reject_all_inputs()
            return
        if self._last_tick_wall is not None:
            interval = tick_wall - self._last_tick_wall
            self._max_interval = max(self._max_interval, interval)
            expected = self._period_ns / _NS / (self._time_scale if self._owns_time else 1.0)
            if interval > 1.5 * max(expected, 0.002):
                self._stats['late_ticks'] += 1
        self._last_tick_wall = tick_wall
        self._stats['ticks'] += 1
        complete = self._take_inputs(now, inputs_deadline)
        if complete < now:
            self._stats['lagging_samples'] += 1
            self._max_lag = max(self._max_lag, (now - complete) / _NS)
        # Events: half the period when the commands left time, else a fifth after them.
        spent = wall.perf_counter()
        self._deadline = max(start + _EVENT_SHARE * self._tick_s, min(
            spent + _BUSY_EVENT_SHARE * self._tick_s, start + _TICK_SHARE * self._tick_s))
        if self._owns_time:
            self._catch_up_grid(complete)
            self._advance(complete, budgeted=True)
            assert self._clock_pub is not None
            self._clock_pub.publish(ClockMsg(clock=messages.stamp(complete)))
        else:
            self._publish_sample(complete)

    def _on_poll(self) -> None:
        """Commands (and their events) between ticks: see ``_POLL_S``."""
        now = self._now_ns()
        if now is None:
            self._reject_all_inputs()
            return
        start = wall.perf_counter()
        self._deadline = start + _EVENT_SHARE * _POLL_S
        self._take_inputs(now, start + _INPUT_SHARE * _POLL_S)
        self._publish_events(budgeted=True)

    def _take_inputs(self, now: int, deadline: float | None = None) -> int:
        """Apply every input_angle message that arrived up to ``now``, each at the instant it
        arrived, in arrival order; later ones wait for the next call. The middleware stamps
        arrivals on the system clock; they map to the node clock through a reading of both
        (exact with the system clock; with use_sim_time, where wall delays do not map, an
        input counts as arriving at the time it is taken).

        Returns the instant up to which the state is complete: ``now``, or, if the
        ``deadline`` (``time.perf_counter``) passes with due inputs left (a backlog after a
        burst or a stall), the instant just before the first of them: a tick then samples
        there, exact but late, instead of stalling until the backlog is gone."""
        emptied = self._collect_inputs(None if deadline is None else _TAKE_LIMIT)
        arrived = self._arrived
        if not arrived:
            return now
        if not emptied:
            # More wait in the middleware, arrived after the last one taken: the state is
            # complete only up to that one.
            now = min(now, arrived[-1][1])
        assert self._origin_ns is not None
        earliest = self._origin_ns + math.ceil(self._plant.time * _NS)
        while arrived and arrived[0][1] <= now:
            if deadline is not None and wall.perf_counter() > deadline:
                return min(now, max(earliest, arrived[0][1] - 1))
            data, at = arrived.popleft()
            earliest = max(at, earliest)
            self._apply_input(data, earliest)
        return now

    def _collect_inputs(self, limit: int | None = None) -> bool:
        """Take what the middleware holds (``limit``: until ``_arrived`` holds that many) and
        queue it with arrival instants on the node clock (see ``_take_inputs``); True if the
        middleware is left empty."""
        room = None if limit is None else max(limit - len(self._arrived), 0)
        if room == 0:
            return False
        taken = self._intake.take(room)
        if not taken:
            return True
        if self._owns_time:
            scale = self._time_scale
        else:
            clock = self.get_clock()
            simulated = isinstance(clock, ROSClock) and clock.ros_time_is_active
            scale = 0.0 if simulated else 1.0
        reference, wall_now = self._now_ns(), wall.time_ns()
        assert reference is not None  # callers have a valid clock
        self._arrived.extend(
            (data, reference - round(max(wall_now - (
                received if 0 < received <= wall_now else wall_now), 0) * scale))
            for data, received in taken)
        return room is None or len(taken) < room

    def _apply_input(self, data: bytes, ns: int) -> None:
        """One serialised std_msgs/Float64 command, effective at ``ns``; its events are queued
        for the tick to publish."""
        value = _float64_from_cdr(data)
        if value is None:
            self._stats['rejected'] += 1
            self._warn_malformed.warning(
                f'rejected input_angle: {len(data)} bytes are not a serialised '
                'std_msgs/msg/Float64')
            return
        if not math.isfinite(value) or abs(value) > self._input_limit:
            self._stats['rejected'] += 1
            self._warn_input.warning(
                f'rejected input_angle {value!r}: must be finite with |value| <= '
                f'input_limit = {self._input_limit!r} rad')
            return
        if self._owns_time:
            self._catch_up_grid(ns)
        self._run_to(ns)
        plant = self._plant
        plant.set_input(value)
        self._stats['accepted'] += 1
        self._pending.extend(plant.pop_events())

    def _reject_all_inputs(self) -> None:
        """Before the clock is valid (use_sim_time without /clock) inputs cannot be placed."""
        taken = self._intake.take()
        if taken:
            self._stats['rejected'] += len(taken)
            self._warn_clock.warning(
                f'rejected {len(taken)} input_angle message(s): the clock is not valid yet '
                '(use_sim_time without /clock)')

    def _sync(self, now: int) -> None:
        """Everything up to ``now``: received inputs, grid samples, events (all published)."""
        self._take_inputs(now)
        if self._owns_time:
            self._catch_up_grid(now)
        self._advance(now)

    def destroy_node(self) -> None:
        """Apply the inputs received and publish the events queued, wait (at most
        ``_ACK_WAIT_S`` in all) until every reliable subscriber has acknowledged what was
        published, so a recorder beside the plant has the last samples, then destroy."""
        now = self._now_ns()
        if now is not None:
            self._sync(now)
        deadline = wall.monotonic() + _ACK_WAIT_S
        for publisher in self.publishers:
            left = max(0.0, deadline - wall.monotonic())
            publisher.wait_for_all_acked(Duration(nanoseconds=round(left * 1e9)))
        self._intake.destroy()
        super().destroy_node()

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        now = self._now_ns()
        if now is None:
            response.success, response.message = False, 'the clock is not valid yet'
            return response
        self._sync(now)
        self._plant.reset()
        self._advance(now)
        state = self._plant.state
        response.success = True
        response.message = (f'reset at t = {state.time:.9f} s: motor {state.motor_angle!r} rad, '
                            f'load {state.load_angle!r} rad, input {state.input_angle!r} rad')
        return response

    def _validate_parameters(self, parameters: Sequence[Parameter]) -> SetParametersResult:
        """Veto a bad value with the reason; nothing of the call changes. rclpy calls this once
        per parameter for SetParameters (the good ones of a request apply, each alone) and
        once for the whole batch for SetParametersAtomically (one bad value: none apply)."""
        merged = {name: self.get_parameter(name).value for name in _PHYSICS}
        for parameter in parameters:
            spec = _SPECS.get(parameter.name)
            if spec is None:
                continue
            if parameter.type_ == Parameter.Type.NOT_SET:
                return SetParametersResult(
                    successful=False, reason=f'{parameter.name} cannot be undeclared')
            reason = spec.check(parameter.value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
            if parameter.name in merged:
                merged[parameter.name] = parameter.value
        try:
            physics_from(merged)
        except (TypeError, ValueError) as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters: Sequence[Parameter]) -> None:
        names = {parameter.name for parameter in parameters}
        if 'use_sim_time' in names:
            if self.get_parameter('use_sim_time').value:
                self._start_polling()
            self._clock_watch.check(changed=True)
        if not names & {'input_limit', *_PHYSICS}:
            return
        now = self._now_ns()
        if now is not None:
            self._sync(now)  # inputs that arrived before the change, judged by the old limit
        if 'input_limit' in names:
            self._input_limit = float(self.get_parameter('input_limit').value)
        if names & set(_PHYSICS):
            params = physics_from(values_of(self, PLANT_PHYSICS))
            self._plant.set_params(params)
            self._parameter_set += 1
        if now is None:  # published once the clock is valid (again)
            self._description_due = self._origin_ns is not None
            return
        self._advance(now)
        self._publish_description()

    def _on_watch(self) -> None:
        """Steady 1 Hz: a line when the node waits for /clock (use_sim_time without one) and
        when it comes; with publish_clock, a warning while another node publishes /clock."""
        self._clock_watch.check()
        if self._clock_pub is not None:
            topic = self._clock_pub.topic_name
            writers = self.count_publishers(topic)
            if writers > 1:
                self._warn_clocks.warning(
                    f'{writers} nodes publish {topic}: another plant with publish_clock (or '
                    'a simulator) runs in this domain; nodes with use_sim_time see both '
                    'clocks mixed')

    def _on_listeners(self) -> None:
        """Steady ``LISTENERS_S``: the nodes subscribed to input_angle in this node's graph,
        published on input_subscribers when they change (see nodes/messages.py). The names are
        read (~0.3 ms for a few subscribers, their QoS objects built in Python) when the count
        (~15 us) changed, when an endpoint had no name yet, and every ``LISTENERS_FULL``-th
        time (a node replaced by another within one period)."""
        self._listener_checks += 1
        count = self.count_subscribers(self._input_topic)
        if (count == self._listener_count and not self._unnamed
                and self._listener_checks % LISTENERS_FULL):
            return
        self._listener_count = count
        counts: dict[str, int] = {}
        self._unnamed = False
        for info in self.get_subscriptions_info_by_topic(self._input_topic):
            if info.node_name == _UNKNOWN_NODE:  # its participant's node names not yet seen
                self._unnamed = True
                continue
            name = f'{info.node_namespace.rstrip("/")}/{info.node_name}'
            counts[name] = counts.get(name, 0) + 1
        if counts != self._listeners:
            self._listeners = counts
            self._listeners_pub.publish(
                messages.subscribers_status(self._input_topic, self._fqn, counts))

    def _publish_description(self) -> None:
        assert self._origin_ns is not None
        self._description_due = False
        self._description_pub.publish(messages.description_status(
            self._plant.params, self._origin_ns, self._parameter_set,
            input_limit=self._input_limit, input_angle=self._plant.state.input_angle))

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
                'inputs_accepted': str(stats['accepted']),
                'inputs_rejected': str(stats['rejected']),
                'events_pending': str(len(self._pending)),
                'inputs_pending': str(len(self._arrived)),
                'samples': str(stats['samples']),
                'lagging_samples': str(stats['lagging_samples']),
                'clock_jumps_back': str(stats['clock_jumps_back']),
                'max_sample_lag_ms': 1e3 * self._max_lag,  # since the last report
                'real_time_factor': factor, 'motor_mode': state.motor_mode.value,
                'coupling': state.coupling.value, 'parameter_set': str(self._parameter_set)}))
        self._max_interval = self._max_lag = 0.0
        array = DiagnosticArray(status=[status])
        array.header.stamp = messages.stamp(now)
        self._diag_pub.publish(array)


def run(args: Sequence[str] | None = None) -> int:
    """Run the node until SIGINT/SIGTERM (or an rclpy shutdown); returns the exit status (see
    servo_backlash/nodes/runner.py for the signal handling)."""
    return run_node('plant_node', ServoPlantNode, args)


def main() -> None:
    sys.exit(run())
