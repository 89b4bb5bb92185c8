"""Reliability of the plant under hostile input (issue: faults, hostile inputs, long runs).

Garbage on input_angle never crashes the plant and never makes it publish a non-finite value;
the rejected count in /diagnostics equals what was sent that should be rejected, and a burst of
commands (10 kHz for 10 s) keeps >= 90 % of the ticks.
"""

from __future__ import annotations

import math
import os
import time
from typing import Any

import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64

pytestmark = pytest.mark.ros  # starts ROS participants (make test-fast leaves it out)


BURST_SECONDS = float(os.environ.get('BURST_SECONDS', '2'))  # the soak case: 10 s
RATE = 500.0
LIMIT = 1000.0
BAD = [math.nan, math.inf, -math.inf, 1e308, -1e308, LIMIT * (1 + 1e-15) + 1e-9]
GOOD = [-0.0, 5e-324, 2.2e-308, LIMIT, -LIMIT, 999.0, -999.0, 0.0]


def all_finite(samples: list[Any]) -> bool:
    return all(math.isfinite(v) for s in samples
               for v in (*s.position, *s.velocity, *s.effort))


def test_garbage_inputs_are_rejected_and_counted(
        plant_node: Any, make_listener: Any) -> None:
    with plant_node('-p', f'publish_rate:={RATE!r}', '-p', f'input_limit:={LIMIT!r}') as node:
        listener = make_listener(process=node)
        listener.wait_ready()
        for value in BAD + GOOD + BAD:
            listener.publish_input(value)
        listener.wait_for(lambda: len(listener.events_of('input_change')) >= len(GOOD),
                          'the accepted inputs')
        counted = listener.wait_for_diagnostics(
            lambda d: d.get('inputs_rejected') == str(2 * len(BAD))
            and d.get('inputs_accepted') == str(len(GOOD)), 'the rejection count')
        assert counted['inputs_rejected'] == str(2 * len(BAD))
        changes = listener.events_of('input_change')
        assert [c.number('input_angle') for c in changes] == GOOD
        assert math.copysign(1.0, changes[0].number('input_angle')) == -1.0  # -0.0 kept
        last = listener.samples[-1].stamp_ns
        listener.wait_for_sample_after(last)
        assert all_finite(list(listener.samples))


# Ticks kept during a burst depend on the VM as much as on the plant (fewer while the
# hypervisor steals CPU). The CI cases hold what no steal breaks: every count exact, nothing
# non-finite, publishing never stalled (no tick interval and no sample lag over 0.25 s), the
# queues drained afterwards, and >= 75 % of the ticks with a sample; the soak case asks 90 %.
@pytest.mark.parametrize(('burst_rate', 'seconds', 'least_ticks'), [
    (2000.0, BURST_SECONDS, 0.75),
    (10_000.0, BURST_SECONDS, 0.75),
    pytest.param(10_000.0, 10.0, 0.9, marks=pytest.mark.soak),
])
def test_input_bursts(plant_node: Any, make_listener: Any, burst_rate: float, seconds: float,
                      least_ticks: float) -> None:
    """A burst of commands: exact rejected/accepted counts, finite values, no stall, and at
    least ``least_ticks`` of the ticks while the burst lasts."""
    with plant_node('-p', f'publish_rate:={RATE!r}', '-p', f'input_limit:={LIMIT!r}') as node:
        listener = make_listener(process=node, record_events=False)
        listener.wait_ready()
        # A publisher whose history holds the whole burst: reliable delivery then loses
        # nothing even while the plant's queue is longer than the default depth.
        burst = listener.node.create_publisher(Float64, listener.name('input_angle'), QoSProfile(
            depth=200_000, reliability=ReliabilityPolicy.RELIABLE))
        listener.wait_for(lambda: burst.get_subscription_count() > 0, 'the burst publisher')
        count = int(seconds * burst_rate)
        # Every 10th a NaN, the others alternating huge (accepted) steps; serialised once.
        values = [math.nan if k % 10 == 0 else 900.0 if k % 2 else -900.0 for k in range(20)]
        payloads = [bytes(serialize_message(Float64(data=value))) for value in values]
        sent_bad = sum(1 for k in range(count) if k % 10 == 0)
        listener.wait_for(lambda: bool(listener.diagnostics), 'a first report')
        start_ns = listener.samples[-1].stamp_ns
        t0 = time.perf_counter()
        k = 0
        while k < count:  # on schedule, in the slots of a 0.5 ms sleep (no busy wait)
            due = min(count, int((time.perf_counter() - t0) * burst_rate) + 1)
            while k < due:
                burst.publish(payloads[k % 20])
                k += 1
            time.sleep(0.0005)
        elapsed = time.perf_counter() - t0
        end_ns = start_ns + int(elapsed * 1e9)
        def processed(d: dict[str, str]) -> int:
            return int(d.get('inputs_rejected', '0')) + int(d.get('inputs_accepted', '0'))

        if not listener.wait_until(
                lambda: any(processed(d) >= count for d in listener.diagnostics), 20.0):
            last = listener.diagnostics[-1]
            pytest.fail(f'{count} sent, {last.get("inputs_accepted")} accepted and '
                        f'{last.get("inputs_rejected")} rejected')
        final = next(d for d in list(listener.diagnostics) if processed(d) >= count)
        assert int(final['inputs_rejected']) == sent_bad
        assert int(final['inputs_accepted']) == count - sent_bad
        # Counted by the plant (the listener shares this process with the busy sender, so
        # what it receives is no measure of the plant).
        origin = listener.descriptions[-1].time_origin_ns
        start_s, end_s = (start_ns - origin) * 1e-9, (end_ns - origin) * 1e-9
        before = [d for d in list(listener.diagnostics) if float(d['sim_time']) <= start_s]
        after = listener.wait_for_diagnostics(
            lambda d: float(d['sim_time']) >= end_s, 'a report after the burst')
        first = before[-1] if before else listener.diagnostics[0]
        # Samples the plant published (a tick held back at the same instant publishes none).
        ticks = int(after['samples']) - int(first['samples'])
        expected = (float(after['sim_time']) - float(first['sim_time'])) * RATE
        print(f'burst of {count} inputs at {burst_rate:g} Hz in {elapsed:.2f} s: {ticks} samples '
              f'of {expected:.0f} ({100 * ticks / expected:.1f} %)')
        window = [d for d in list(listener.diagnostics)
                  if start_s <= float(d['sim_time']) <= float(after['sim_time']) + 1.0]
        longest = max(float(d['max_tick_interval_ms']) for d in window)
        lag = max(float(d['max_sample_lag_ms']) for d in window)
        print(f'longest tick interval {longest:.1f} ms, lagging samples '
              f'{int(after["lagging_samples"]) - int(first["lagging_samples"])}, longest lag '
              f'{lag:.1f} ms')
        assert longest < 250.0 and lag < 250.0  # publishing never stalled
        drained = listener.wait_for_diagnostics(  # (the last commands may still be in transit
            # when a report at end_s shows none pending: every command processed, too)
            lambda d: float(d['sim_time']) >= end_s and d['events_pending'] == '0'
            and d['inputs_pending'] == '0' and processed(d) >= count,
            'the queued events published after the burst')
        assert int(drained['inputs_accepted']) == count - sent_bad
        assert ticks >= least_ticks * expected
        assert all_finite(list(listener.samples))


@pytest.mark.parametrize('value', ['nan', 'inf', '-inf'])
def test_bad_initial_values_exit_with_one_line(run_plant_node: Any, value: str) -> None:
    result = run_plant_node('-p', f'velocity_constant:={value}')
    assert result.returncode != 0
    lines = [line for line in result.stderr.splitlines() if 'plant_node: error:' in line]
    assert len(lines) == 1 and 'velocity_constant' in lines[0], result.stderr
    assert 'Traceback' not in result.stderr
