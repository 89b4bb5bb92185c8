"""``analyze --joint`` of a plant with joints driven by a trajectory.

The recording is laid out as the analysis node writes it (our McapRecorder, the plant's own
message builders): two joints of a core run, a ``commands`` step, then a trajectory that moves
both inputs and brings them back. As the plant does, the trajectory's samples make no
input_change events: the record states them by one ``trajectory`` event per joint.

The judge: the core plant of each joint driven by the same applied inputs (the trajectory's
linear interpolation sampled on the 2 ms grid, computed here with ``np.interp``) with all its
events kept, analysed by the core's ``HalfCycleAnalyzer``: the half cycles ``analyze`` reports
are those, none spans a trajectory sample, and the count it left out is the core's count of
half cycles during which an input sample changed θi.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from analyze_samples import write_records
import numpy as np
import pytest

from servo_backlash.cli.main import main
from servo_backlash.core.halfcycles.analyzer import HalfCycleAnalyzer
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import Event, EventKind, EXTREMUM_KINDS, Plant, PlantState

T0_NS = 1_700_000_000_000_000_000  # the plant's time origin (core t = 0)
JOINTS = {'shoulder': PlantParams(10.0, 1.0, 0.0, 0.1),  # K = 10, C = 0: it rings
          'elbow': PlantParams(6.0, 0.5, 0.3, 0.1)}
STEP = (0.1, {'shoulder': 2.0, 'elbow': 1.0})  # a commands message at 0.1 s
START_S = 2.3  # the trajectory's start [s of core time]
POINTS_NS = (200_000_000, 400_000_000)
POINTS = {'shoulder': (2.5, 2.0), 'elbow': (1.5, 1.0)}  # out and back to the step's value
PERIOD_NS = 2_000_000  # command_rate 500 Hz
SAMPLE_NS = 10_000_000  # publish_rate 100 Hz
END_NS = 8_000_000_000
LATENCY_NS = 300_000  # every message is logged this long after its stamp


def applied(joint: str) -> list[tuple[int, float]]:
    """(grid instant [ns of core time], θi) of the trajectory's samples, by ``np.interp``."""
    at = np.arange(START_S * 1e9, START_S * 1e9 + POINTS_NS[-1] + 1, PERIOD_NS)
    values = np.interp(at - START_S * 1e9, (0.0, *POINTS_NS), (STEP[1][joint], *POINTS[joint]))
    return [(int(t), float(v)) for t, v in zip(at, values, strict=True)]


def run_joint(joint: str) -> tuple[list[Event], list[tuple[int, float, float]], set[int]]:
    """The core plant of ``joint``: all its events, its samples (ns, θm, θo) and the instants
    [ns] of the trajectory's input changes."""
    plant = Plant(JOINTS[joint], PlantState())
    actions: list[tuple[int, int, float]] = [(round(STEP[0] * 1e9), 1, STEP[1][joint])]
    actions += [(t, 2, value) for t, value in applied(joint)]
    actions += [(t, 0, 0.0) for t in range(0, END_NS, SAMPLE_NS)]
    samples, moved = [], set()
    for ns, kind, value in sorted(actions):
        plant.run_until(ns / 1e9)
        if kind == 0:
            samples.append((ns, plant.state.motor_angle, plant.state.load_angle))
        elif value != plant.state.input_angle:
            plant.set_input(value)
            if kind == 2:
                moved.add(ns)
    plant.run_until(END_NS / 1e9)
    return list(plant.pop_events()), samples, moved


def write(path: Path, encoder: Any = None) -> dict[str, tuple[list[Event], set[int]]]:
    """The recording; returns each joint's complete events and trajectory change instants.
    ``encoder`` (a ``core.model.sensor.Encoder``): joint_states as its readings, an encoder of
    that model per joint (seeds from its own), else the exact angles."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from servo_backlash.core.model.trajectory import event_values, points_text, TRAJECTORY_KIND
    from servo_backlash.nodes import messages
    from servo_backlash.nodes.cdr_encode import encode_diagnostic_status

    records: list[tuple[int, str, bytes]] = []
    runs: dict[str, tuple[list[Event], set[int]]] = {}
    columns = []
    for k, (joint, params) in enumerate(JOINTS.items()):
        events, samples, moved = run_joint(joint)
        runs[joint] = (events, moved)
        if encoder is not None:
            from dataclasses import replace

            reader = replace(encoder, seed=encoder.seed + k).reader()
            motor, load = reader.read(np.array([m for _, m, _ in samples]),
                                      np.array([o for _, _, o in samples]))
            samples = [(ns, float(m), float(o))
                       for (ns, _, _), m, o in zip(samples, motor, load, strict=True)]
        columns.append(samples)
        status = messages.description_status(params, T0_NS, 0, parameter_time=0.0,
                                              input_limit=10.0, input_angle=0.0, joint=joint)
        records.append((T0_NS + LATENCY_NS, 'plant_description', bytes(serialize_message(
            status))))
        start_ns = T0_NS + round(START_S * 1e9)
        records.append((start_ns + LATENCY_NS, 'events', encode_diagnostic_status(
            0, TRAJECTORY_KIND, f'{joint}: trajectory', 'servo_plant', event_values(
                START_S, start_ns, joint, STEP[1][joint], start_ns, PERIOD_NS,
                points_text(POINTS_NS, POINTS[joint])))))
        for event in events:
            if event.kind is EventKind.INPUT_CHANGE and round(event.time * 1e9) in moved:
                continue  # the plant states a trajectory's samples by its trajectory event
            records.append((T0_NS + round(event.time * 1e9) + LATENCY_NS, 'events', bytes(
                serialize_message(messages.event_status(event, T0_NS, joint)))))
    names = [*JOINTS, *(f'{joint}_motor' for joint in JOINTS)]
    for row in zip(*columns, strict=True):
        message = JointState(name=names, position=[
            *(load for _, _, load in row), *(motor for _, motor, _ in row)])
        message.header.stamp = messages.stamp(T0_NS + row[0][0])
        records.append((T0_NS + row[0][0] + LATENCY_NS, 'joint_states',
                        bytes(serialize_message(message))))
    write_records(path, '/arm', records, ['joint_states', 'events', 'plant_description'])
    return runs


def core_half_cycles(params: PlantParams, events: list[Event]) -> list[dict[str, Any]]:
    analyzer = HalfCycleAnalyzer(params)
    found = [analyzer.on_event(event) for event in events]
    return [item.as_dict() for item in found if item is not None]


def moved_count(events: list[Event], moved: set[int]) -> int:
    """Successive extrema of one chain with a trajectory's input change between them."""
    count, last, crossed = 0, None, False
    for event in events:
        if event.kind is EventKind.INPUT_CHANGE and round(event.time * 1e9) in moved:
            crossed = True
        elif event.kind in (EventKind.INPUT_CHANGE, EventKind.RESET,
                            EventKind.PARAMETER_CHANGE):
            last = None
        elif event.kind in EXTREMUM_KINDS:
            count += last is not None and crossed
            last, crossed = (None if event.kind is EventKind.STICK else event.time), False
    return count


def analyze_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict[str, Any]:
    capsys.readouterr()
    code = main(['analyze', '--json', *argv])
    out, err = capsys.readouterr()
    assert code == 0, err
    doc: dict[str, Any] = json.loads(out)
    return doc


@pytest.mark.parametrize('joint', list(JOINTS))
def test_a_trajectory_leaves_out_the_half_cycles_it_moved(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], joint: str) -> None:
    runs = write(tmp_path / 'arm.mcap')
    events, moved = runs[joint]
    doc = analyze_json(capsys, str(tmp_path / 'arm.mcap'), '--joint', joint)
    summary, rows = doc['summary'], doc['half_cycles']
    expected = core_half_cycles(JOINTS[joint], events)
    assert summary['source'] == 'events'
    assert summary['params'] == JOINTS[joint].as_dict()
    assert len(rows) == len(expected) > 0
    # The axis counts from the first message logged, LATENCY after core t = 0.
    shift = -LATENCY_NS * 1e-9
    for row, want in zip(rows, expected, strict=True):
        for name in ('amplitude', 'decrement', 'half_period', 'input_angle'):
            assert row[name] == pytest.approx(want[name], abs=1e-9), name
        assert row['t_start'] == pytest.approx(want['t_start'] + shift, abs=1e-9)
        start, end = (row[key] - shift for key in ('t_start', 't_end'))
        assert not any(start <= ns / 1e9 < end for ns in moved)
    left = summary['left_out']
    assert left['trajectory_samples'] == len(moved) > 100
    assert left['input_moved'] == moved_count(events, moved) > 0
    assert 'constant input' in left['reason']
    # The final input is the trajectory's last point; the rest (elbow) is judged against it.
    assert summary['final_input'] == POINTS[joint][-1]


def test_the_trajectory_spans_a_half_cycle_whose_ends_share_the_input(tmp_path: Path) -> None:
    """The case only the trajectory events reveal: the shoulder's input leaves 2.0 and comes
    back between two extrema, so both ends state θi = 2.0."""
    events, moved = run_joint('shoulder')[0], run_joint('shoulder')[2]
    extrema = [e for e in events if e.kind in EXTREMUM_KINDS]
    spans = [(a, b) for a, b in zip(extrema, extrema[1:], strict=False)
             if a.time * 1e9 < min(moved) and b.time * 1e9 > max(moved)]
    assert spans and spans[0][0].state.input_angle == spans[0][1].state.input_angle == 2.0
