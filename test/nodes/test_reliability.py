"""Reliability of the plant under hostile input (issue: faults, hostile inputs, long runs).

Garbage on input_angle never crashes the plant and never makes it publish a non-finite value;
the rejected count in /diagnostics equals what was sent that should be rejected. The 10 kHz
burst with >= 90 % of the ticks kept is a known gap (strict xfail).
"""

from __future__ import annotations

import math
import os
import sys
import time
from typing import Any

import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64

HERE = os.path.dirname(os.path.abspath(__file__))
if HERE not in sys.path:
    sys.path.insert(0, HERE)

BURST_SECONDS = float(os.environ.get('BURST_SECONDS', '2'))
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


@pytest.mark.parametrize(('burst_rate', 'keep_ticks'), [
    (2000.0, False),
    pytest.param(10_000.0, True, marks=pytest.mark.xfail(strict=True, reason=(
        'known gap: the plant takes ~2-5 k inputs/s (rclpy callback, core, an exact '
        'input_change event each); at 10 kHz every input is counted but ticks stall until the '
        'backlog clears'))),
])
def test_input_bursts(
        plant_node: Any, make_listener: Any, burst_rate: float, keep_ticks: bool) -> None:
    """Exact rejected/accepted counts, finite values; with keep_ticks also >= 90 % of the
    ticks while the burst lasts."""
    with plant_node('-p', f'publish_rate:={RATE!r}', '-p', f'input_limit:={LIMIT!r}') as node:
        listener = make_listener(process=node)
        listener.wait_ready()
        # A publisher whose history holds the whole burst: reliable delivery then loses
        # nothing even while the plant's queue is longer than the default depth.
        burst = listener.node.create_publisher(Float64, listener.name('input_angle'), QoSProfile(
            depth=200_000, reliability=ReliabilityPolicy.RELIABLE))
        listener.wait_for(lambda: burst.get_subscription_count() > 0, 'the burst publisher')
        sent_bad = 0
        count = int(BURST_SECONDS * burst_rate)
        listener.wait_for(lambda: bool(listener.diagnostics), 'a first report')
        start_ns = listener.samples[-1].stamp_ns
        t0 = time.perf_counter()
        for k in range(count):
            if k % 10 == 0:
                value, sent_bad = math.nan, sent_bad + 1
            else:
                value = 900.0 if k % 2 else -900.0  # alternating huge (accepted) steps
            burst.publish(Float64(data=value))
            target = t0 + (k + 1) / burst_rate
            while time.perf_counter() < target:
                pass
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
        # Ticks from the plant's own counter (the listener shares this process with the
        # busy sender, so what it receives is no measure of the plant).
        origin = listener.descriptions[-1].time_origin_ns
        start_s, end_s = (start_ns - origin) * 1e-9, (end_ns - origin) * 1e-9
        before = [d for d in list(listener.diagnostics) if float(d['sim_time']) <= start_s]
        after = listener.wait_for_diagnostics(
            lambda d: float(d['sim_time']) >= end_s, 'a report after the burst')
        first = before[-1] if before else listener.diagnostics[0]
        ticks = int(after['ticks']) - int(first['ticks'])
        expected = (float(after['sim_time']) - float(first['sim_time'])) * RATE
        print(f'burst of {count} inputs at {burst_rate:g} Hz in {elapsed:.2f} s: {ticks} ticks '
              f'of {expected:.0f} ({100 * ticks / expected:.1f} %)')
        if keep_ticks:
            assert ticks >= 0.9 * expected
        assert all_finite(list(listener.samples))


@pytest.mark.parametrize('value', ['nan', 'inf', '-inf'])
def test_bad_initial_values_exit_with_one_line(run_plant_node: Any, value: str) -> None:
    result = run_plant_node('-p', f'velocity_constant:={value}')
    assert result.returncode != 0
    lines = [line for line in result.stderr.splitlines() if 'plant_node: error:' in line]
    assert len(lines) == 1 and 'velocity_constant' in lines[0], result.stderr
    assert 'Traceback' not in result.stderr
