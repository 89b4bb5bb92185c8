"""Recordings of the core plant driven by a schedule of steps, parameter changes and resets,
laid out as the analysis node writes them (our McapRecorder, the plant's own message builders),
with the plant's history logged as a late-joining recorder gets it."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any

from analyze_samples import TOPIC_TYPES, write_records
import numpy as np

from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import Event, Plant, PlantState

T0_NS = 1_700_000_000_000_000_000  # the plant's time origin (core t = 0)
FRICTION = PlantParams(4.0, 1.0, 2.5, 1.0)
NO_FRICTION = PlantParams(4.0, 1.0, 0.0, 1.0)
RATE = 100.0
LATENCY_S = 3e-4  # every message is logged this long after its stamp


@dataclass(frozen=True)
class Run:
    """A plant run: its events, samples (t [s], θm, θo) and the models with their times."""

    events: tuple[Event, ...]
    samples: tuple[tuple[float, float, float], ...]
    models: tuple[tuple[float, PlantParams], ...]
    finals: tuple[PlantState, ...]  # the state just before each step after the first, and at end


def run_plant(schedule: Sequence[tuple[float, str, Any]], duration: float) -> Run:
    """The core plant driven by ``schedule`` ((time, 'input' | 'params' | 'reset', value), in
    order; a reset's value is unused: the plant returns to its initial state, θi = 0)."""
    plant = Plant(FRICTION, PlantState())
    events: list[Event] = []
    samples: list[tuple[float, float, float]] = []
    models = [(0.0, FRICTION)]
    finals: list[PlantState] = []
    grid = iter(np.arange(0.0, duration, 1.0 / RATE))
    t = next(grid)
    for at, kind, value in [*schedule, (duration, 'end', None)]:
        while t < at:
            plant.run_until(float(t))
            samples.append((float(t), plant.state.motor_angle, plant.state.load_angle))
            t = next(grid, duration)
        plant.run_until(at)
        if kind == 'input':
            if at > 0.0:
                finals.append(plant.state)
            plant.set_input(value)
        elif kind == 'params':
            plant.set_params(value)
            models.append((at, value))
        elif kind == 'reset':
            plant.reset()
        else:
            finals.append(plant.state)
        events.extend(plant.pop_events())
    return Run(tuple(events), tuple(samples), tuple(models), tuple(finals))


def write(path: Path, run: Run, join_s: float | None = None, old_format: bool = False) -> Path:
    """The recording of ``run``: every message logged 0.3 ms after its stamp; with
    ``join_s``, as a recorder that matched the plant at core time ``join_s`` gets it: the
    plant's history (descriptions, events) all logged then, samples only from then on; with
    ``old_format``, descriptions as plants before ``parameter_time`` wrote them."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from servo_backlash.nodes import messages

    def ns(t: float) -> int:
        return T0_NS + round((t + LATENCY_S) * 1e9)

    join = -math.inf if join_s is None else join_s
    records: list[tuple[int, str, bytes]] = []
    for k, (since, params) in enumerate(run.models):
        status = messages.description_status(
            params, T0_NS, k, parameter_time=None if old_format else since,
            input_limit=1000.0, input_angle=0.0)
        records.append((ns(max(since, join)), 'plant_description',
                        bytes(serialize_message(status))))
    for event in run.events:
        records.append((ns(max(event.time, join)), 'events',
                        bytes(serialize_message(messages.event_status(event, T0_NS)))))
    for t, motor, load in run.samples:
        if t >= join:
            message = JointState(name=['motor', 'load'], position=[motor, load])
            message.header.stamp = messages.stamp(T0_NS + round(t * 1e9))
            records.append((ns(t), 'joint_states', bytes(serialize_message(message))))
    write_records(path, '/servo', records, list(TOPIC_TYPES))  # the history keeps its order
    return path
