"""ROS parameters of the nodes, declared once: name, type, default, unit, range, paper symbol.

This module does not import rclpy, so the README tables, the config file check and the CLI can
use it; ``declare_all`` turns the specs into ``ParameterDescriptor`` declarations on a node.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math
from typing import Any

__all__ = ['ParamSpec', 'PLANT_PHYSICS', 'PLANT_PARAMETERS', 'declare_all', 'values_of']

Value = float | int | bool | str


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

    @property
    def type_name(self) -> str:
        return {bool: 'bool', int: 'integer', float: 'double', str: 'string'}[
            type(self.default)]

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
        if self.choices and value not in self.choices:
            return f'{self.name} must be one of {", ".join(self.choices)}; got {value!r}'
        return None


PLANT_PHYSICS = (
    ParamSpec('velocity_constant', 4.0, '1/s', 'K',
              'Velocity constant of the loop, eq. (1); must be > 0.', minimum=0.0),
    ParamSpec('motor_time_constant', 1.0, 's', 'T_m',
              'Motor time constant, eq. (1); must be > 0.', minimum=0.0),
    ParamSpec('coulomb_friction', 2.5, 'rad/s', 'C',
              'Coulomb friction level of eq. (4), in normalised torque units (viscous = 1).',
              minimum=0.0),
    ParamSpec('backlash_half_width', 1.0, 'rad', 'alpha',
              'Half-width of the backlash, eq. (3).', minimum=0.0),
)

PLANT_PARAMETERS = PLANT_PHYSICS + (
    ParamSpec('publish_rate', 500.0, 'Hz', '',
              'joint_states samples per second (one per timer tick).',
              minimum=1.0, maximum=10000.0, read_only=True),
    ParamSpec('initial_motor_angle', 0.0, 'rad', 'theta_m(0)',
              'Motor angle at start-up and after reset.', read_only=True),
    ParamSpec('initial_load_angle', 0.0, 'rad', 'theta_o(0)',
              'Load angle at start-up and after reset; |theta_m - theta_o| <= alpha.',
              read_only=True),
    ParamSpec('initial_input_angle', 0.0, 'rad', 'theta_i(0)',
              'Input angle at start-up and after reset.', read_only=True),
    ParamSpec('input_limit', 1000.0, 'rad', '',
              'Largest |theta_i| accepted on input_angle; larger commands are rejected.',
              minimum=0.0),
    ParamSpec('publish_clock', False, '', '',
              'The plant owns time: publish /clock and run time_scale times faster than '
              'real time (other nodes set use_sim_time).', read_only=True),
    ParamSpec('time_scale', 1.0, '', '',
              'Simulated seconds per wall-clock second when publish_clock is true.',
              minimum=0.01, maximum=1000.0, read_only=True),
    ParamSpec('joint_states_qos', 'reliable', '', '',
              'QoS of joint_states: reliable (depth 100) or sensor_data (best effort).',
              read_only=True, choices=('reliable', 'sensor_data')),
)


def declare_all(node: Any, specs: Sequence[ParamSpec]) -> None:
    """Declare ``specs`` on an rclpy node with full descriptors (ranges, read-only)."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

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
                from_value=int(spec.minimum or 0), to_value=int(spec.maximum or 2**31), step=1)]
        if spec.choices:
            descriptor.additional_constraints = 'one of: ' + ', '.join(spec.choices)
        declarations.append((spec.name, spec.default, descriptor))
    node.declare_parameters('', declarations)


def values_of(node: Any, specs: Sequence[ParamSpec]) -> dict[str, Any]:
    """Current values of ``specs`` on a node, by name."""
    return {spec.name: node.get_parameter(spec.name).value for spec in specs}
