"""Translation between core objects and standard ROS 2 messages (imports the message packages).

The layouts are those of docs/ros-interface.md#plant_node: ``joint_states`` (positions
[θm, θo] rad, efforts [K*θe, F] in the paper's normalised torque units) and, as
DiagnosticStatus, ``events``, ``plant_description`` and ``input_subscribers`` (key/value
strings; floats in ``repr`` form, so that they parse back exactly).
"""

from __future__ import annotations

from collections.abc import Mapping

from builtin_interfaces.msg import Duration as DurationMsg
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

from servo_backlash import __version__
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import Event
from servo_backlash.nodes.cdr_encode import encode_diagnostic_status
from servo_backlash.nodes.interface import NS
from servo_backlash.recording.events import (
    description_from_values,
    event_from_values,
    PlantDescription,
)

__all__ = ['stamp', 'stamp_ns', 'event_status', 'event_cdr', 'event_from_status',
           'description_status', 'plant_description', 'key_values', 'subscribers_status']


def stamp(ns: int) -> TimeMsg:
    return TimeMsg(sec=ns // NS, nanosec=ns % NS)


def stamp_ns(msg: TimeMsg | DurationMsg) -> int:
    """The nanoseconds of a ``builtin_interfaces`` Time or Duration."""
    return int(msg.sec) * NS + int(msg.nanosec)


def key_values(pairs: Mapping[str, object]) -> list[KeyValue]:
    return [KeyValue(key=key, value=value if isinstance(value, str) else repr(value))
            for key, value in pairs.items()]


def _values(msg: DiagnosticStatus) -> dict[str, str]:
    return {item.key: item.value for item in msg.values}


def _event_fields(event: Event, origin_ns: int, joint: str | None = None,
                  ) -> tuple[str, list[tuple[str, str]]]:
    """The readable line and the key/value strings of an events message (``joint``: the
    joint's name, None for the single servo)."""
    s = event.state
    ns = origin_ns + round(event.time * NS)
    pairs = [
        ('time', repr(event.time)), ('stamp_ns', str(ns)),
        ('motor_angle', repr(s.motor_angle)), ('motor_velocity', repr(s.motor_velocity)),
        ('load_angle', repr(s.load_angle)), ('input_angle', repr(s.input_angle)),
        ('motor_mode', s.motor_mode.value), ('coupling', s.coupling.value)]
    line = (f'{event.kind.value} at t = {event.time:.9f} s: motor {s.motor_angle:.6f} rad, '
            f'load {s.load_angle:.6f} rad')
    if joint is not None:
        pairs.append(('joint', joint))
        line = f'{joint}: {line}'
    return line, pairs


def event_status(event: Event, origin_ns: int, joint: str | None = None) -> DiagnosticStatus:
    message, pairs = _event_fields(event, origin_ns, joint)
    return DiagnosticStatus(
        level=DiagnosticStatus.OK, name=event.kind.value, hardware_id='servo_plant',
        message=message, values=[KeyValue(key=key, value=value) for key, value in pairs])


def event_cdr(event: Event, origin_ns: int, joint: str | None = None) -> bytes:
    """``event_status`` serialised (what the plant publishes: cheaper than the message)."""
    message, pairs = _event_fields(event, origin_ns, joint)
    return encode_diagnostic_status(0, event.kind.value, message, 'servo_plant', pairs)


def event_from_status(msg: DiagnosticStatus) -> Event:
    """The core Event carried by an events message (raises ValueError/KeyError if malformed)."""
    return event_from_values(msg.name, _values(msg))


def description_status(
        params: PlantParams, origin_ns: int, parameter_set: int, *,
        parameter_time: float | None = None, input_limit: float | None = None,
        input_angle: float | None = None, joint: str | None = None,
) -> DiagnosticStatus:
    """The plant_description message (``parameter_time`` [s since the time origin],
    ``input_limit``, ``input_angle`` [rad]: left out when None; ``joint``: the joint it
    describes, None for the single servo)."""
    extra = {name: value for name, value in (
        ('parameter_time', parameter_time), ('input_limit', input_limit),
        ('input_angle', input_angle)) if value is not None}
    message = (
        f'K = {params.velocity_constant:g} 1/s, T_m = {params.motor_time_constant:g} s, '
        f'C = {params.coulomb_friction:g} rad/s, alpha = {params.backlash_half_width:g} rad')
    return DiagnosticStatus(
        level=DiagnosticStatus.OK, name='servo_plant', hardware_id='servo_plant',
        message=message if joint is None else f'{joint}: {message}',
        values=key_values({
            **params.as_dict(), 'time_origin_ns': str(origin_ns),
            'parameter_set': str(parameter_set), 'software_version': __version__,
            **{name: float(value) for name, value in extra.items()},
            **({} if joint is None else {'joint': joint})}))


def plant_description(msg: DiagnosticStatus) -> PlantDescription:
    """The whole plant_description (raises ValueError/KeyError if malformed)."""
    return description_from_values(_values(msg))


def subscribers_status(topic: str, plant: str, counts: Mapping[str, int]) -> DiagnosticStatus:
    """The input_subscribers message: who subscribes to ``topic`` (node name -> count)."""
    names = sorted(counts)
    return DiagnosticStatus(
        level=DiagnosticStatus.OK, name=topic, hardware_id=plant,
        message=f'{len(names)} node(s) subscribe to {topic}: {", ".join(names)}',
        values=[KeyValue(key=name, value=str(counts[name])) for name in names])

