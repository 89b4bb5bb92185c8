"""The ``offered_qos_profiles`` channel metadata, in the YAML form rosbag2 (Jazzy) writes.

``ros2 bag play`` re-publishes a topic with the QoS stored here, so storing the publisher's
offered profile makes playback behave like the live system (best-effort sensor streams stay
best-effort, a transient-local latched topic stays latched).
"""

from __future__ import annotations

from typing import Any

import yaml

__all__ = ['INFINITE_DURATION_NS', 'qos_profile_yaml', 'qos_yaml_from_rclpy', 'parse_qos_yaml']

INFINITE_DURATION_NS = 9223372036854775807
"""RMW_DURATION_INFINITE (``{sec: 9223372036, nsec: 854775807}``), rosbag2's "no limit"."""

_CHOICES = {
    'history': ('keep_last', 'keep_all', 'system_default', 'unknown'),
    'reliability': ('reliable', 'best_effort', 'system_default', 'best_available', 'unknown'),
    'durability': ('volatile', 'transient_local', 'system_default', 'best_available',
                   'unknown'),
    'liveliness': ('automatic', 'manual_by_topic', 'system_default', 'best_available',
                   'unknown'),
}
_REQUIRED = ('history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan',
             'liveliness', 'liveliness_lease_duration', 'avoid_ros_namespace_conventions')


def _duration(nanoseconds: int) -> dict[str, int]:
    if nanoseconds < 0:
        raise ValueError(f'a QoS duration must be >= 0 ns, got {nanoseconds}')
    return {'sec': nanoseconds // 1_000_000_000, 'nsec': nanoseconds % 1_000_000_000}


def _choice(key: str, value: str) -> str:
    value = value.lower()
    if value not in _CHOICES[key]:
        raise ValueError(f'QoS {key} must be one of {", ".join(_CHOICES[key])}, got {value!r}')
    return value


def qos_profile_yaml(
    *,
    reliability: str = 'reliable',
    durability: str = 'volatile',
    history: str = 'keep_last',
    depth: int = 10,
    deadline_ns: int = INFINITE_DURATION_NS,
    lifespan_ns: int = INFINITE_DURATION_NS,
    liveliness: str = 'automatic',
    liveliness_lease_duration_ns: int = INFINITE_DURATION_NS,
    avoid_ros_namespace_conventions: bool = False,
) -> str:
    """One offered profile as the YAML list rosbag2 stores (durations in ns).

    The defaults are rclpy's default profile (reliable, volatile, keep_last 10).
    """
    if depth < 0:
        raise ValueError(f'QoS depth must be >= 0, got {depth}')
    profile: dict[str, Any] = {
        'history': _choice('history', history),
        'depth': int(depth),
        'reliability': _choice('reliability', reliability),
        'durability': _choice('durability', durability),
        'deadline': _duration(deadline_ns),
        'lifespan': _duration(lifespan_ns),
        'liveliness': _choice('liveliness', liveliness),
        'liveliness_lease_duration': _duration(liveliness_lease_duration_ns),
        'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions),
    }
    return yaml.safe_dump([profile], sort_keys=False).rstrip('\n')


def qos_yaml_from_rclpy(*profiles: Any) -> str:
    """The YAML of rclpy ``QoSProfile`` objects (imports nothing: reads their attributes)."""
    def nanoseconds(duration: Any) -> int:
        value = int(duration.nanoseconds)
        return INFINITE_DURATION_NS if value == 0 else value

    documents = [yaml.safe_load(qos_profile_yaml(
        reliability=profile.reliability.name,
        durability=profile.durability.name,
        history=profile.history.name,
        depth=int(profile.depth),
        deadline_ns=nanoseconds(profile.deadline),
        lifespan_ns=nanoseconds(profile.lifespan),
        liveliness=profile.liveliness.name,
        liveliness_lease_duration_ns=nanoseconds(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    ))[0] for profile in profiles]
    return yaml.safe_dump(documents, sort_keys=False).rstrip('\n')


def parse_qos_yaml(text: str) -> list[dict[str, Any]]:
    """Check ``offered_qos_profiles`` text: '' or a YAML list of complete profiles.

    Raises ValueError naming the problem.
    """
    if not text.strip():
        return []
    try:
        profiles = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise ValueError(f'offered_qos_profiles is not YAML: {error}') from None
    if not isinstance(profiles, list) or not all(isinstance(p, dict) for p in profiles):
        raise ValueError('offered_qos_profiles must be a YAML list of mappings')
    for index, profile in enumerate(profiles):
        missing = [key for key in _REQUIRED if key not in profile]
        if missing:
            raise ValueError(f'offered_qos_profiles[{index}] lacks {", ".join(missing)}')
    return profiles
