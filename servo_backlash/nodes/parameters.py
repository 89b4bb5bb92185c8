"""ROS parameters of the nodes, declared once: name, type, default, unit, range, paper symbol.

This module does not import rclpy, so the README tables, the config file check and the CLI can
use it; ``declare_all`` turns the specs into ``ParameterDescriptor`` declarations on a node.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math
from typing import Any

from servo_backlash.core.model.params import INPUT_LIMIT, LIMITS

__all__ = [
    'ParamSpec', 'PLANT_PHYSICS', 'PLANT_PARAMETERS', 'ANALYSIS_PARAMETERS', 'RECORDED_TOPICS',
    'declare_all', 'values_of', 'doubles_from_integers', 'coerce_integer_overrides',
]

Value = float | int | bool | str | tuple[str, ...]


@dataclass(frozen=True)
class ParamSpec:
    """One ROS parameter.

    Attributes:
        name: the parameter name.
        default: typed default (its Python type fixes the ROS type).
        unit: unit for the docs ('' if none).
        symbol: the paper's symbol ('' if none).
        description: one line for ParameterDescriptor.description.
        minimum, maximum: inclusive range for numbers (None: unbounded).
        read_only: only settable at start-up.
        choices: allowed values for strings.
        non_empty: a string that must not be empty or only white space.
        per_joint: with ``joints``, each joint has its own ``<joint>.<name>`` (this one is
            every joint's default); the physics (``PLANT_PHYSICS``) always are.
    """

    name: str
    default: Value
    unit: str
    symbol: str
    description: str
    minimum: float | None = None
    maximum: float | None = None
    read_only: bool = False
    choices: tuple[str, ...] = ()
    non_empty: bool = False
    per_joint: bool = False

    @property
    def type_name(self) -> str:
        return {bool: 'bool', int: 'integer', float: 'double', str: 'string',
                tuple: 'string_array'}[type(self.default)]

    def full_description(self) -> str:
        parts = [self.description]
        if self.symbol:
            parts.append(f'symbol {self.symbol}')
        if self.unit:
            parts.append(f'[{self.unit}]')
        return ' '.join(parts)

    def check(self, value: Any) -> str | None:
        """The reason ``value`` is not acceptable, or None (type checked by ROS itself)."""
        if isinstance(self.default, float | int) and not isinstance(self.default, bool):
            number = float(value)
            if not math.isfinite(number):
                return f'{self.name} must be finite, got {value!r}'
            if self.minimum is not None and number < self.minimum:
                return f'{self.name} must be >= {self.minimum:g}, got {value!r}'
            if self.maximum is not None and number > self.maximum:
                return f'{self.name} must be <= {self.maximum:g}, got {value!r}'
        if self.non_empty and isinstance(value, str) and not value.strip():
            return f'{self.name} must not be empty or blank, got {value!r}'
        if self.choices and value not in self.choices:
            return f'{self.name} must be one of {", ".join(self.choices)}; got {value!r}'
        return None


PLANT_PHYSICS = (
    ParamSpec('velocity_constant', 4.0, '1/s', 'K',
              'Velocity constant of the loop, eq. (1).', *LIMITS['velocity_constant']),
    ParamSpec('motor_time_constant', 1.0, 's', 'T_m',
              'Motor time constant, eq. (1).', *LIMITS['motor_time_constant']),
    ParamSpec('coulomb_friction', 2.5, 'rad/s', 'C',
              'Coulomb friction level of eq. (4), in normalised torque units (viscous = 1).',
              *LIMITS['coulomb_friction']),
    ParamSpec('backlash_half_width', 1.0, 'rad', 'alpha',
              'Half-width of the backlash, eq. (3).', *LIMITS['backlash_half_width']),
    ParamSpec('input_offset', 0.0, 'rad', 'theta_d',
              'Constant drive offset: a constant torque D on the motor as the input shift '
              'D/K, eq. (1) with K*(theta_i + theta_d - theta_o); 0: the model of the paper.',
              *LIMITS['input_offset']),
)

PLANT_PARAMETERS = PLANT_PHYSICS + (
    ParamSpec('publish_rate', 500.0, 'Hz', '',
              'joint_states samples per second (one per timer tick).',
              minimum=1.0, maximum=10000.0, read_only=True),
    ParamSpec('initial_motor_angle', 0.0, 'rad', 'theta_m(0)',
              'Motor angle at start-up and after reset.', read_only=True, per_joint=True),
    ParamSpec('initial_load_angle', 0.0, 'rad', 'theta_o(0)',
              'Load angle at start-up and after reset; |theta_m - theta_o| <= alpha.',
              read_only=True, per_joint=True),
    ParamSpec('initial_input_angle', 0.0, 'rad', 'theta_i(0)',
              'Input angle at start-up and after reset.', read_only=True, per_joint=True),
    ParamSpec('input_limit', 1000.0, 'rad', '',
              'Largest |theta_i| accepted on input_angle; larger commands are rejected.',
              minimum=0.0, maximum=INPUT_LIMIT),
    ParamSpec('publish_clock', False, '', '',
              'The plant owns time: publish /clock and run time_scale times faster than '
              'real time (other nodes set use_sim_time).', read_only=True),
    ParamSpec('time_scale', 1.0, '', '',
              'Simulated seconds per wall-clock second when publish_clock is true.',
              minimum=0.01, maximum=1000.0, read_only=True),
    ParamSpec('joint_states_qos', 'reliable', '', '',
              'QoS of joint_states: reliable (depth 100) or sensor_data (best effort).',
              read_only=True, choices=('reliable', 'sensor_data')),
    ParamSpec('encoder_resolution', 0.0, 'rad', 'q',
              'Encoder counts of joint_states: readings rounded to the nearest multiple of q '
              '(a fixed zero at 0 rad), motor and load alike; 0: exact.',
              minimum=0.0, maximum=1.0, read_only=True, per_joint=True),
    ParamSpec('position_noise', 0.0, 'rad', 'sigma',
              'Standard deviation of white Gaussian noise added to each joint_states angle '
              'before the quantisation; 0: none.', minimum=0.0, maximum=1.0, read_only=True,
              per_joint=True),
    ParamSpec('noise_seed', 0, '', '',
              'Seed of the noise (the same seed gives the noise of simulate --seed); the k-th '
              'joint\'s default is noise_seed + k.',
              minimum=0, maximum=2**62, read_only=True, per_joint=True),
    ParamSpec('publish_velocity', True, '', '',
              'Fill joint_states velocity and effort; false: positions only, as from a '
              'position encoder.', read_only=True),
    ParamSpec('joints', (), '', '',
              'Joint names, one servo each (<joint>.<parameter> overrides a model, initial or '
              'sensor parameter for one joint); empty: the single servo motor/load.',
              read_only=True),
    ParamSpec('command_rate', 0.0, 'Hz', '',
              'Samples per second of a joint_trajectory, on the plant\'s time grid; 0: '
              'publish_rate.', minimum=0.0, maximum=10000.0, read_only=True),
)


RECORDED_TOPICS = (
    'input_angle', 'joint_states', 'events', 'plant_description', 'half_cycle', 'decrement',
    'half_period', 'predictions', '/diagnostics',
)

ANALYSIS_PARAMETERS = (
    ParamSpec('source', 'auto', '', '',
              'Where half cycles come from: events (exact), samples (joint_states alone) or '
              'auto (events while the plant publishes them).',
              choices=('auto', 'events', 'samples')),
    ParamSpec('model_override', False, '', '',
              'Use this node\'s model parameters instead of the plant\'s plant_description '
              '(for a foreign plant).'),
) + PLANT_PHYSICS + (
    ParamSpec('motor_joint', 'motor', '', '', 'JointState name of the motor angle.',
              non_empty=True),
    ParamSpec('load_joint', 'load', '', '', 'JointState name of the load angle.',
              non_empty=True),
    ParamSpec('noise_level', 0.0, 'rad', 'sigma',
              'Noise of the joint_states angles for the sample analysis; 0: estimated from '
              'the data.', minimum=0.0, maximum=1.0, read_only=True),
    ParamSpec('record', True, '', '', 'Record the topics in record_topics to MCAP.',
              read_only=True),
    ParamSpec('output_dir', 'recordings', '', '',
              'Directory of the recordings (created if missing).', read_only=True),
    ParamSpec('file_name', '', '', '',
              'File name of the recording; empty: servo_<date>_<time>.mcap. An existing file '
              'is never overwritten (start-up fails).', read_only=True),
    ParamSpec('flush_interval', 1.0, 's', '',
              'Recorded data older than this is on disk (a SIGKILL loses at most this).',
              minimum=0.05, maximum=60.0, read_only=True),
    ParamSpec('max_file_size', 0, 'byte', '',
              'Rotate to a new file past this size; 0: never.', minimum=0,
              maximum=2**62, read_only=True),
    ParamSpec('max_file_duration', 0.0, 's', '',
              'Rotate to a new file after this long; 0: never.', minimum=0.0, read_only=True),
    ParamSpec('record_topics', RECORDED_TOPICS, '', '',
              'Topics recorded (relative names resolve in the node namespace).',
              read_only=True),
)


def declare_all(node: Any, specs: Sequence[ParamSpec]) -> None:
    """Declare ``specs`` on an rclpy node with full descriptors (ranges, read-only)."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
    from rclpy.parameter import Parameter

    declarations = []
    for spec in specs:
        descriptor = ParameterDescriptor(
            description=spec.full_description(), read_only=spec.read_only)
        if isinstance(spec.default, float):
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=-math.inf if spec.minimum is None else spec.minimum,
                to_value=math.inf if spec.maximum is None else spec.maximum, step=0.0)]
        elif isinstance(spec.default, int) and not isinstance(spec.default, bool):
            descriptor.integer_range = [IntegerRange(
                from_value=int(spec.minimum or 0), to_value=int(spec.maximum or 2**62), step=1)]
        if spec.choices:
            descriptor.additional_constraints = 'one of: ' + ', '.join(spec.choices)
        default: Any = list(spec.default) if isinstance(spec.default, tuple) else spec.default
        if default == []:  # an empty list has no ROS type: declared by type, read as ()
            default = Parameter.Type.STRING_ARRAY
        declarations.append((spec.name, default, descriptor))
    node.declare_parameters('', declarations)


def values_of(node: Any, specs: Sequence[ParamSpec]) -> dict[str, Any]:
    """Current values of ``specs`` on a node, by name (an empty string array: ``()``)."""
    from rclpy.exceptions import ParameterUninitializedException

    values: dict[str, Any] = {}
    for spec in specs:
        try:
            values[spec.name] = node.get_parameter(spec.name).value
        except ParameterUninitializedException:
            values[spec.name] = spec.default
    return values


def doubles_from_integers(parameters: Sequence[Any], specs: Sequence[ParamSpec]) -> list[Any]:
    """``parameters`` (rclpy ``Parameter``s) with an INTEGER value of a double spec as the
    DOUBLE of that value (``-p velocity_constant:=4`` means 4.0); the others unchanged.

    A pre-set-parameters callback (rclpy calls it before the type check) and the start-up
    overrides use it: a double parameter then takes an integer like a float, never a type
    change."""
    from rclpy.parameter import Parameter

    doubles = {spec.name for spec in specs if isinstance(spec.default, float)}
    return [Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
            if p.name in doubles and p.type_ == Parameter.Type.INTEGER else p
            for p in parameters]


def coerce_integer_overrides(node: Any, specs: Sequence[ParamSpec]) -> None:
    """Before ``declare_all``: integer start-up values (``-p``, a params file) of double specs
    become doubles. rclpy keeps the start-up values in ``Node._parameter_overrides`` (a dict
    name -> Parameter, the same attribute since Foxy) and declares with them unchanged."""
    overrides = getattr(node, '_parameter_overrides', None)
    if not isinstance(overrides, dict):
        return
    for parameter in doubles_from_integers(list(overrides.values()), specs):
        overrides[parameter.name] = parameter
