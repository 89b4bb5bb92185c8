"""``plant_node`` (node ``servo_plant``): the exact plant core paced by a ROS 2 clock.

The node never changes the physics; it only translates: parameters -> ``PlantParams``,
``input_angle`` messages -> ``Plant.set_input`` at the instant they arrive, timer ticks ->
``Plant.advance(now)`` and one ``joint_states`` sample, core events -> ``events`` messages.

Time: the core's time is seconds since a time origin (the first valid clock reading), computed
from integer nanoseconds as ``(now_ns - origin_ns) * 1e-9``, so late ticks lose no accuracy and
the simulation never drifts from the clock. With ``publish_clock`` the plant owns time: it
publishes /clock, runs ``time_scale`` times faster than real time and publishes its samples on a
fixed grid of 1/publish_rate simulated seconds.

Pacing: one sample per timer tick, stamped with the tick's clock reading; a tick delayed by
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
import sys
import time as wall
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, qos_profile_sensor_data, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from servo_backlash.core.params import PlantParams
from servo_backlash.core.plant import Event, Plant, PlantState
from servo_backlash.nodes import messages
from servo_backlash.nodes.parameters import declare_all, PLANT_PARAMETERS, PLANT_PHYSICS, values_of
from servo_backlash.nodes.runner import run_node, StartupError

__all__ = ['ServoPlantNode', 'StartupError', 'main', 'run']

_NS = 1_000_000_000
_SPECS = {spec.name: spec for spec in PLANT_PARAMETERS}
_EVENT_BUDGET_S = 0.0008  # per tick, for events queued by a burst of commands
_EVENT_BACKLOG = 8  # queued events beyond which a command leaves publishing to the ticks
_PHYSICS = tuple(spec.name for spec in PLANT_PHYSICS)
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
COMMANDS = QoSProfile(depth=100_000, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL)


def physics_from(values: dict[str, Any]) -> PlantParams:
    return PlantParams(*(float(values[name]) for name in _PHYSICS))


class ServoPlantNode(Node):
    """The servo plant as a ROS 2 node (see the module docstring and the README)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('servo_plant', **kwargs)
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
        self._owns_time = bool(values['publish_clock'])
        self._time_scale = float(values['time_scale'])
        rate = float(values['publish_rate'])
        self._period_ns = max(1, round(_NS / rate))
        self._origin_ns: int | None = None
        self._parameter_set = 0
        self._next_sample = 0  # grid index (publish_clock mode)
        self._pending: deque[Event] = deque()  # events not yet published, in order
        self._stats = {'ticks': 0, 'late_ticks': 0, 'accepted': 0, 'rejected': 0}
        self._last_tick_wall: float | None = None
        self._max_interval = 0.0
        self._window = (wall.monotonic(), 0.0)  # (wall time, sim time) of the last report
        self._steady_start = wall.monotonic_ns()

        qos = qos_profile_sensor_data if values['joint_states_qos'] == 'sensor_data' else (
            RELIABLE)
        self._joint_pub = self.create_publisher(JointState, 'joint_states', qos)
        self._joint_msg = messages.joint_state(self._plant.state, 0, 0.0, 0.0)
        self._event_pub = self.create_publisher(DiagnosticStatus, 'events', RELIABLE)
        self._description_pub = self.create_publisher(
            DiagnosticStatus, 'plant_description', LATCHED)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE)
        self._clock_pub = (
            self.create_publisher(ClockMsg, '/clock', RELIABLE) if self._owns_time else None)
        self.create_subscription(Float64, 'input_angle', self._on_input, COMMANDS)
        self.create_service(Trigger, 'reset', self._on_reset)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        if self._owns_time:
            steady = Clock(clock_type=ClockType.STEADY_TIME)
            tick = max(self._period_ns / self._time_scale / _NS, 0.002)
            self._origin_ns = 0
            self._publish_description()
            self.create_timer(tick, self._on_tick, clock=steady)
            self.create_timer(1.0, self._on_diagnostics, clock=steady)
        else:
            self.create_timer(self._period_ns / _NS, self._on_tick)
            self.create_timer(1.0, self._on_diagnostics)

    # --- time -------------------------------------------------------------------------------
    def _now_ns(self) -> int | None:
        """The current time in ns (None until the clock is valid)."""
        if self._owns_time:
            elapsed = wall.monotonic_ns() - self._steady_start
            return round(elapsed * self._time_scale)
        now = self.get_clock().now().nanoseconds
        if self._origin_ns is None:
            if now <= 0:
                return None  # use_sim_time before the first /clock message
            self._origin_ns = now
            self._publish_description()
        return int(now)

    def _seconds(self, ns: int) -> float:
        assert self._origin_ns is not None
        return (ns - self._origin_ns) / _NS

    def _advance(self, ns: int, budget: float | None = None) -> None:
        """Advance the core to ``ns`` (never backwards) and publish its events, in order:
        all of them, or (``budget`` [s]) for at most that long, keeping the rest queued."""
        t = self._seconds(ns)
        if t > self._plant.time:
            self._plant.advance(t)
        self._pending.extend(self._plant.pop_events())
        assert self._origin_ns is not None
        deadline = None if budget is None else wall.perf_counter() + budget
        while self._pending:
            self._event_pub.publish(messages.event_status(self._pending[0], self._origin_ns))
            self._pending.popleft()
            if deadline is not None and wall.perf_counter() > deadline:
                break

    def _publish_sample(self, ns: int) -> None:
        self._advance(ns, _EVENT_BUDGET_S)
        plant = self._plant
        state = plant.state
        self._joint_pub.publish(messages.fill_joint_state(
            self._joint_msg, state, ns, plant.drive(), plant.friction()))

    def _catch_up_grid(self, now: int) -> None:
        """publish_clock mode: every grid sample up to ``now``."""
        while self._next_sample * self._period_ns <= now:
            self._publish_sample(self._next_sample * self._period_ns)
            self._next_sample += 1

    # --- callbacks --------------------------------------------------------------------------
    def _on_tick(self) -> None:
        now = self._now_ns()
        if now is None:
            return
        tick_wall = wall.monotonic()
        if self._last_tick_wall is not None:
            interval = tick_wall - self._last_tick_wall
            self._max_interval = max(self._max_interval, interval)
            expected = self._period_ns / _NS / (self._time_scale if self._owns_time else 1.0)
            if interval > 1.5 * max(expected, 0.002):
                self._stats['late_ticks'] += 1
        self._last_tick_wall = tick_wall
        self._stats['ticks'] += 1
        if self._owns_time:
            self._catch_up_grid(now)
            self._advance(now, _EVENT_BUDGET_S)
            assert self._clock_pub is not None
            self._clock_pub.publish(ClockMsg(clock=messages.stamp(now)))
        else:
            self._publish_sample(now)

    def _on_input(self, msg: Float64) -> None:
        value = float(msg.data)
        if not math.isfinite(value) or abs(value) > self._input_limit:
            self._stats['rejected'] += 1
            self.get_logger().warning(
                f'rejected input_angle {value!r}: must be finite with |value| <= '
                f'input_limit = {self._input_limit!r} rad', throttle_duration_sec=1.0)
            return
        now = self._now_ns()
        if now is None:
            self._stats['rejected'] += 1
            self.get_logger().warning(
                'rejected input_angle: the clock is not valid yet (use_sim_time without '
                '/clock)', throttle_duration_sec=1.0)
            return
        if self._owns_time:
            self._catch_up_grid(now)
        # During a burst of commands the events queue up and the ticks publish them within a
        # time budget, so the samples keep their rate; normally they go out at once.
        budget = 0.0 if len(self._pending) >= _EVENT_BACKLOG else None
        self._advance(now, budget)
        self._plant.set_input(value)
        self._stats['accepted'] += 1
        self._advance(now, budget)

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        now = self._now_ns()
        if now is None:
            response.success, response.message = False, 'the clock is not valid yet'
            return response
        if self._owns_time:
            self._catch_up_grid(now)
        self._advance(now)
        self._plant.reset()
        self._advance(now)
        state = self._plant.state
        response.success = True
        response.message = (f'reset at t = {state.time:.9f} s: motor {state.motor_angle!r} rad, '
                            f'load {state.load_angle!r} rad, input {state.input_angle!r} rad')
        return response

    def _validate_parameters(self, parameters: Sequence[Parameter]) -> SetParametersResult:
        """Veto a bad value or a bad batch as a whole, with the reason (nothing changes)."""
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
        if 'input_limit' in names:
            self._input_limit = float(self.get_parameter('input_limit').value)
        if not names & set(_PHYSICS):
            return
        params = physics_from(values_of(self, PLANT_PHYSICS))
        now = self._now_ns()
        if now is not None:
            if self._owns_time:
                self._catch_up_grid(now)
            self._advance(now)
        self._plant.set_params(params)
        self._parameter_set += 1
        if now is not None:
            self._advance(now)
            self._publish_description()

    def _publish_description(self) -> None:
        assert self._origin_ns is not None
        self._description_pub.publish(messages.description_status(
            self._plant.params, self._origin_ns, self._parameter_set))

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
            level=level, name='servo_plant: simulation', hardware_id='servo_plant',
            message=message, values=messages.key_values({
                'sim_time': state.time, 'time_since_last_sample': sim_now - state.time,
                'ticks': str(stats['ticks']), 'late_ticks': str(stats['late_ticks']),
                'max_tick_interval_ms': 1e3 * self._max_interval,
                'inputs_accepted': str(stats['accepted']),
                'inputs_rejected': str(stats['rejected']),
                'events_pending': str(len(self._pending)),
                'real_time_factor': factor, 'motor_mode': state.motor_mode.value,
                'coupling': state.coupling.value, 'parameter_set': str(self._parameter_set)}))
        array = DiagnosticArray(status=[status])
        array.header.stamp = messages.stamp(now)
        self._diag_pub.publish(array)


def run(args: Sequence[str] | None = None) -> int:
    """Run the node until SIGINT/SIGTERM (or an rclpy shutdown); returns the exit status (see
    servo_backlash/nodes/runner.py for the signal handling)."""
    return run_node('plant_node', ServoPlantNode, args)


def main() -> None:
    sys.exit(run())
