"""Translation between core objects and standard ROS 2 messages (imports the message packages).

* joint_states: ``sensor_msgs/JointState``, name ['motor', 'load'], position [θm, θo] rad,
  velocity [θm', θo'] rad/s, effort [K*θe, F] rad/s (drive and friction of eq. 1, in the paper's
  normalised torque units), header.stamp = the time of the sample.
* events: ``diagnostic_msgs/DiagnosticStatus``, name = the event kind, message = a readable
  line, values = key/value strings (floats in ``repr`` form, so they parse back exactly):
  time (s since the time origin), stamp_ns, motor_angle, motor_velocity, load_angle,
  input_angle, motor_mode, coupling; with ``joints`` also joint (the joint's name).
* plant_description (latched, with a history: ``interface``):
  ``diagnostic_msgs/DiagnosticStatus`` named 'servo_plant', values = the four model
  parameters (velocity_constant K [1/s], motor_time_constant T_m [s], coulomb_friction C
  [rad/s], backlash_half_width α [rad]), time_origin_ns (the stamp of t = 0
  of the core), parameter_set (a counter of model changes, 0 at start-up), parameter_time
  (the core time [s] since which this parameter set is in force), software_version,
  input_limit [rad] (the largest |θi| the plant accepts on input_angle; larger or non-finite
  commands are rejected) and input_angle [rad] (θi in force when the description is
  published: the initial input at start-up and after a clock restart, else the current one).
  The plant publishes it at start-up (once its clock is valid), after a clock restart (new
  time_origin_ns), when the model changes (parameter_set + 1) and when input_limit changes
  (the same parameter_set and time_origin_ns: not a model change). With ``joints`` there is
  one description per joint (values also hold joint = its name; parameter_set, parameter_time
  and input_angle are that joint's), all of them at start-up and after a clock restart, the
  changed joint's alone when its model changes.
* input_subscribers (latched, published whenever the set changes; the count is checked every
  0.2 s of steady time, the names when it changes and once a second):
  ``diagnostic_msgs/DiagnosticStatus`` named after the plant's resolved command
  topic (e.g. '/servo/input_angle'), hardware_id = the plant's fully qualified node name,
  message = a readable line, values = one key/value per node that subscribes to that topic in
  the plant's view of the ROS graph: key = the fully qualified node name, value = the number of
  its subscriptions there (decimal; the plant's own included). ``servo-backlash step`` waits
  until its publisher has matched every node listed: the plant has long discovered a recorder
  that a new participant may discover seconds later.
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

__all__ = [
    'stamp', 'stamp_ns', 'event_status', 'event_cdr',
    'event_from_status',
    'description_status', 'description_from_status', 'plant_description', 'key_values',
    'subscribers_status',
]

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


def description_from_status(msg: DiagnosticStatus) -> tuple[PlantParams, int, int]:
    """(params, time_origin_ns, parameter_set) from a plant_description message."""
    description = description_from_values(_values(msg))
    return description.params, description.time_origin_ns, description.parameter_set


def subscribers_status(topic: str, plant: str, counts: Mapping[str, int]) -> DiagnosticStatus:
    """The input_subscribers message: who subscribes to ``topic`` (node name -> count)."""
    names = sorted(counts)
    return DiagnosticStatus(
        level=DiagnosticStatus.OK, name=topic, hardware_id=plant,
        message=f'{len(names)} node(s) subscribe to {topic}: {", ".join(names)}',
        values=[KeyValue(key=name, value=str(counts[name])) for name in names])

