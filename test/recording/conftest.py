"""Fixtures of the recording tests (recording_samples is on the path: pyproject's pythonpath)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
from recording_samples import (
    float64_cdr,
    INPUT_EVERY,
    input_value,
    joint_state_cdr,
    log_time_ns,
    Standard,
)
from rosbags.typesys import get_typestore, Stores
from rosbags.typesys.store import Typestore

from servo_backlash.recording.writer import McapRecorder


@pytest.fixture(scope='session')
def typestore() -> Typestore:
    return get_typestore(Stores.ROS2_JAZZY)


@pytest.fixture
def write_standard() -> Callable[..., Standard]:
    """Write ``samples`` JointStates (+ an input every 5th) on namespaced topics."""
    def write(path: Path, samples: int = 600, *, namespace: str = '/servo',
              **recorder_options: object) -> Standard:
        inputs = 0
        recorder_options.setdefault('clock', lambda: 0.0)  # chunks by size only: reproducible
        with McapRecorder(path, **recorder_options) as recorder:  # type: ignore[arg-type]
            recorder.add_channel(f'{namespace}/joint_states', 'sensor_msgs/msg/JointState')
            recorder.add_channel(f'{namespace}/input_angle', 'std_msgs/msg/Float64')
            recorder.add_metadata('servo_backlash', {'velocity_constant': '4.0'})
            for index in range(samples):
                recorder.write(f'{namespace}/joint_states', joint_state_cdr(index),
                               log_time_ns(index))
                if index % INPUT_EVERY == 0:
                    recorder.write(f'{namespace}/input_angle', float64_cdr(input_value(index)),
                                   log_time_ns(index) + 1000)
                    inputs += 1
        return Standard(path, samples, inputs)
    return write
