"""Soak (``make soak``, not in ``make test``): the plant at 500 Hz in real time with a step every
5 s, the analysis recording, for SOAK_SECONDS (default 600).

Holds: memory growth of each node < 5 MB between the first minute and the end; the plant's
simulated time stays on the clock; every half cycle of the recorded exact events is reported
online (and equals the replay of those events); the recording is complete.
"""

from __future__ import annotations

import os
from pathlib import Path
import time
from typing import Any

import pytest

from servo_backlash.core.halfcycles.run_analysis import analyze_events
from servo_backlash.core.model.params import PlantParams
from servo_backlash.launching.processes import NodeProcess, ros_environment
from servo_backlash.nodes.commander import Commander
from servo_backlash.recording.events import read_events

pytestmark = [pytest.mark.soak, pytest.mark.ros]

SOAK_SECONDS = float(os.environ.get('SOAK_SECONDS', '600'))
STEP_EVERY = 5.0
PARAMS = PlantParams(4.0, 1.0, 2.5, 1.0)


def rss_kib(pid: int) -> int:
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1])
    raise AssertionError(f'no VmRSS for {pid}')


@pytest.mark.timeout(SOAK_SECONDS + 300)
def test_soak(tmp_path: Path, ros_domain_id: int) -> None:
    from rosbags.highlevel import AnyReader

    env = ros_environment(ros_domain_id)
    plant_args = ['-p', 'publish_rate:=500.0'] + [
        item for name, value in PARAMS.as_dict().items()
        for item in ('-p', f'{name}:={value!r}')]
    analysis_args = ['-p', f'output_dir:={tmp_path}', '-p', 'file_name:=soak.mcap']
    with NodeProcess('plant', plant_args, env, str(tmp_path / 'plant.log')) as plant, \
            NodeProcess('analysis', analysis_args, env, str(tmp_path / 'analysis.log')) \
            as analysis, Commander(domain_id=ros_domain_id) as commander:
        commander.wait_for_plant(60.0, also=('servo_analysis',))
        start = time.monotonic()
        memory_start: dict[int, int] = {}
        steps = 0
        while time.monotonic() - start < SOAK_SECONDS:
            commander.send(10.0 if steps % 2 == 0 else 0.0)
            steps += 1
            commander.spin_for(STEP_EVERY)
            if not memory_start and time.monotonic() - start >= min(60.0, SOAK_SECONDS / 4):
                memory_start = {p.process.pid: rss_kib(p.process.pid)
                                for p in (plant, analysis)}
            assert plant.running() and analysis.running()
        memory_end = {pid: rss_kib(pid) for pid in memory_start}
        stop_wall_ns = time.time_ns()
        assert plant.stop() == 0
        assert analysis.stop() == 0
    for pid, before in memory_start.items():
        assert memory_end[pid] - before < 5 * 1024, (pid, before, memory_end[pid])
    path = tmp_path / 'soak.mcap'
    with AnyReader([path]) as reader:
        decoded: list[tuple[str, Any]] = [
            (c.topic, reader.deserialize(raw, c.msgtype)) for c, _, raw in reader.messages()
            if c.topic in ('/half_cycle', '/joint_states')]
    online = [message for topic, message in decoded if topic == '/half_cycle']
    stamps = [message.header.stamp for topic, message in decoded if topic == '/joint_states']
    last_ns = stamps[-1].sec * 1_000_000_000 + stamps[-1].nanosec
    assert abs(stop_wall_ns - last_ns) < 0.5e9  # simulated time stayed on the clock
    recorded = read_events(path, '/events', '/plant_description')
    assert not recorded.truncated
    replayed = analyze_events(PARAMS, [(0.0, event) for _, event in recorded.events])
    assert steps >= 2 and len(replayed) >= steps
    assert len(online) == len(replayed)
    for message, cycle in zip(online, replayed, strict=True):
        values = dict(zip(message.name, message.position, strict=True))
        assert values['decrement'] == cycle.measured.decrement
        assert values['half_period'] == cycle.measured.half_period
