"""The plant's joints: one exact servo per name in ``joints``, each with its own parameters.

No rclpy here. ``joints`` empty is the single servo (``motor``/``load``); with ``joints`` every
parameter of ``JOINT_SPECS`` also exists per joint as ``<joint>.<name>``, defaulting to the
top-level value, and the k-th joint's ``noise_seed`` to ``noise_seed + k``
(docs/ros-interface.md#joints-a-robot-in-one-plant).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
import re
from typing import Any

from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import Plant, PlantState
from servo_backlash.core.model.sensor import Encoder, EncoderReader
from servo_backlash.nodes.parameters import ParamSpec, PLANT_PARAMETERS, PLANT_PHYSICS

__all__ = [
    'JOINT_SPECS', 'PHYSICS_NAMES', 'Joint', 'joint_names_reason', 'joint_specs',
    'joint_values', 'joint_of', 'physics_of', 'joints_reason', 'build_joints',
    'state_names', 'MOTOR_SUFFIX',
]

PHYSICS_NAMES = tuple(spec.name for spec in PLANT_PHYSICS)
JOINT_SPECS: tuple[ParamSpec, ...] = tuple(
    spec for spec in PLANT_PARAMETERS if spec.name in PHYSICS_NAMES or spec.per_joint)
MOTOR_SUFFIX = '_motor'
_NAME = re.compile(r'[A-Za-z][A-Za-z0-9_]*\Z')
_SEED = 'noise_seed'


def joint_names_reason(joints: Sequence[str]) -> str | None:
    """Why ``joints`` is not a usable list of joint names, or None."""
    seen: set[str] = set()
    for name in joints:
        if not _NAME.match(name):
            return (f'joints: {name!r} is not a joint name (a letter, then letters, digits '
                    'or _)')
        if name in seen:
            return f'joints: {name!r} is named twice'
        seen.add(name)
    for name in joints:
        if name + MOTOR_SUFFIX in seen:
            return (f'joints: {name + MOTOR_SUFFIX!r} is the joint_states name of the motor '
                    f'of {name!r}')
    return None


def joint_specs(joints: Sequence[str], values: Mapping[str, Any]) -> tuple[ParamSpec, ...]:
    """``<joint>.<name>`` for every joint and every ``JOINT_SPECS`` entry, defaults from the
    top-level ``values``."""
    out = []
    for index, joint in enumerate(joints):
        for spec in JOINT_SPECS:
            default = values[spec.name]
            if spec.name == _SEED:
                default = int(default) + index
            out.append(replace(
                spec, name=f'{joint}.{spec.name}', default=default,
                description=f'{spec.description[:-1]}, of the joint {joint}.'))
    return tuple(out)


def joint_of(name: str, joints: Sequence[str]) -> tuple[str, str] | None:
    """(joint, parameter) of a ``<joint>.<parameter>`` name, or None."""
    joint, dot, base = name.partition('.')
    return (joint, base) if dot and joint in joints else None


def joint_values(values: Mapping[str, Any], joint: str | None) -> dict[str, Any]:
    """The ``JOINT_SPECS`` values of one joint by their plain names (None: the top level)."""
    prefix = '' if joint is None else joint + '.'
    return {spec.name: values[prefix + spec.name] for spec in JOINT_SPECS}


def physics_of(values: Mapping[str, Any]) -> PlantParams:
    """The model of plain-named physics ``values`` (ValueError naming a bad one)."""
    return PlantParams(**{name: float(values[name]) for name in PHYSICS_NAMES})


def joints_reason(values: Mapping[str, Any], joints: Sequence[str]) -> str | None:
    """Why some joint's physics make no model, or None."""
    for joint in joints:
        try:
            physics_of(joint_values(values, joint))
        except (TypeError, ValueError) as error:
            return f'joint {joint!r}: {error}'
    return None


@dataclass
class Joint:
    """One servo of the plant: its name (None: the single servo), core plant, encoder reader
    (None: exact angles), model counter and since when the model is in force [s]."""

    name: str | None
    plant: Plant
    reader: EncoderReader | None
    parameter_set: int = 0
    parameter_time: float = 0.0


def _joint(name: str | None, values: Mapping[str, Any]) -> Joint:
    """A joint in its initial state from its plain-named values (ValueError with the reason)."""
    label = '' if name is None else f'joint {name!r}: '
    motor, load = values['initial_motor_angle'], values['initial_load_angle']
    try:
        plant = Plant(physics_of(values), PlantState(
            motor_angle=motor, load_angle=load, input_angle=values['initial_input_angle']))
    except ValueError as error:
        raise ValueError(
            f'{label}initial_load_angle = {load!r} rad does not fit initial_motor_angle = '
            f'{motor!r} rad: {error}') from None
    try:
        encoder = Encoder(float(values['encoder_resolution']), float(values['position_noise']),
                          int(values[_SEED]))
    except ValueError as error:
        raise ValueError(f'{label}{error}') from None
    return Joint(name, plant, None if encoder.exact else encoder.reader())


def build_joints(values: Mapping[str, Any], joints: Sequence[str]) -> list[Joint]:
    """The joints in their initial state (ValueError naming the joint and the reason)."""
    return [_joint(joint, joint_values(values, joint)) for joint in joints or (None,)]


def state_names(joints: Sequence[str]) -> tuple[str, ...]:
    """The joint_states names: motor, load (single servo), else every joint's load angle
    under its name, then every motor angle under ``<joint>_motor``."""
    if not joints:
        return ('motor', 'load')
    return (*joints, *(joint + MOTOR_SUFFIX for joint in joints))
