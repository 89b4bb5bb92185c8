"""plant_node in a child process, observed over DDS (each test has its own ROS_DOMAIN_ID).

The reference for every sample and event is the offline core (``Plant`` / ``simulate``) given the
same inputs at the same instants: the instants are the node's own ``input_change`` /
``parameter_change`` event times, and a sample's time is ``(stamp_ns - time_origin_ns) * 1e-9``
with ``time_origin_ns`` from plant_description.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import math
from pathlib import Path
import signal
import statistics
import time
from typing import Any, TYPE_CHECKING

import pytest
import yaml

from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import Event, EventKind, MotorMode, Plant, PlantState
from servo_backlash.core.model.simulate import simulate

if TYPE_CHECKING:
    from conftest import (
        Listener,
        MakeListener,
        NodeProcess,
        RunNode,
        Sample,
        StartNode,
    )
    from harness import Description, EventRecord

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / 'config' / 'servo.yaml'
PHYSICS = ('velocity_constant', 'motor_time_constant', 'coulomb_friction', 'backlash_half_width')
DEFAULTS = PlantParams(4.0, 1.0, 2.5, 1.0)  # the node's documented defaults
STEP = 10.0  # θi [rad]
TOL = 1e-9
NS = 1_000_000_000

Action = tuple[float, Callable[[Plant], None]]


# --- references -------------------------------------------------------------------------------
def params_of(description: Description) -> PlantParams:
    return PlantParams(*(description.number(name) for name in PHYSICS))


def sample_time(sample: Sample, origin_ns: int) -> float:
    return (sample.stamp_ns - origin_ns) * 1e-9


def replay(params: PlantParams, times: Sequence[float],
           actions: Sequence[Action]) -> tuple[Plant, list[tuple[float, ...]]]:
    """The core driven offline: ``actions`` (time, change) applied at their instants, the
    state sampled at ``times`` (increasing). The plant and, per time, (θm, θo, θm', θo',
    drive, friction) as joint_states carries them; actions after the last time are applied
    too."""
    plant = Plant(params)
    pending = sorted(actions, key=lambda action: action[0])
    rows: list[tuple[float, ...]] = []
    for t in times:
        while pending and pending[0][0] <= t:
            at, change = pending.pop(0)
            plant.advance(at)
            change(plant)
        state = plant.advance(t)
        rows.append((state.motor_angle, state.load_angle, state.motor_velocity,
                     state.load_velocity, plant.drive(), plant.friction()))
    for at, change in pending:
        plant.advance(at)
        change(plant)
    return plant, rows


def assert_samples_match(samples: Sequence[Sample], origin_ns: int, params: PlantParams,
                         actions: Sequence[Action]) -> None:
    """Every sample equals the offline core at its time to TOL (names, all six numbers)."""
    times = [sample_time(sample, origin_ns) for sample in samples]
    assert times == sorted(times) and times[0] >= 0.0
    _, rows = replay(params, times, actions)
    worst = 0.0
    for sample, t, row in zip(samples, times, rows, strict=True):
        assert sample.name == ('motor', 'load')
        got = (*sample.position, *sample.velocity, *sample.effort)
        assert len(got) == 6
        error = max(abs(a - b) for a, b in zip(got, row, strict=True))
        assert error <= TOL, f'sample at t = {t!r} s: {got} != core {row}'
        worst = max(worst, error)
    print(f'{len(samples)} samples, largest difference from the core {worst:.3g}')


def assert_event_matches(record: EventRecord, kind: EventKind, time_s: float,
                         state: PlantState) -> None:
    assert record.kind == kind.value
    assert abs(record.time - time_s) <= TOL, (record, time_s)
    for key in ('motor_angle', 'motor_velocity', 'load_angle', 'input_angle'):
        assert abs(record.number(key) - getattr(state, key)) <= TOL, (key, record, state)
    assert record.values['motor_mode'] == state.motor_mode.value
    assert record.values['coupling'] == state.coupling.value


def assert_events_match(records: Sequence[EventRecord], events: Sequence[Event],
                        origin_ns: int) -> None:
    assert [r.kind for r in records] == [e.kind.value for e in events]
    for record, event in zip(records, events, strict=True):
        assert_event_matches(record, event.kind, event.time, event.state)
        assert abs(int(record.values['stamp_ns']) - origin_ns - round(event.time * NS)) <= 1


def config_parameters(path: Path) -> dict[str, Any]:
    """The plant's section of a params file."""
    return dict(yaml.safe_load(path.read_text())['/**/servo_plant']['ros__parameters'])


def running_listener(make_listener: MakeListener, process: NodeProcess,
                     namespace: str = '') -> Listener:
    listener = make_listener(namespace, process)
    listener.wait_ready()
    return listener


# --- a step through the node equals the core --------------------------------------------------
def test_step_from_config_matches_core_and_comes_to_rest(
        plant_node: StartNode, make_listener: MakeListener) -> None:
    values = config_parameters(CONFIG)
    params = PlantParams(*(float(values[name]) for name in PHYSICS))
    assert params.friction_ratio == 2.5 and params.velocity_constant == 4.0
    with plant_node('--params-file', str(CONFIG)) as process:
        listener = running_listener(make_listener, process)
        description = listener.descriptions[-1]
        assert params_of(description) == params
        origin = description.time_origin_ns
        listener.publish_input(STEP)
        change = listener.wait_for_event('input_change')
        core = simulate(params, [change.time], [STEP], duration=change.time + 20.0, rate=10.0)
        stick = core.events[-1]
        assert stick.kind is EventKind.STICK and stick.time < change.time + 10.0
        listener.wait_for(lambda: len(listener.events) >= len(core.events),
                          f'{len(core.events)} events')
        listener.wait_for_sample_after(origin + round((stick.time + 0.2) * NS))
        resting = listener.wait_for_diagnostics(
            lambda d: float(d['sim_time']) > stick.time, 'diagnostics after the stop')
    samples = list(listener.samples)
    assert_samples_match(samples, origin, params, [(change.time, lambda p: p.set_input(STEP))])
    assert_events_match(listener.events, core.events, origin)
    # The rest state: stuck where the core stops, for good.
    last = samples[-1]
    t_last = sample_time(last, origin)
    final = simulate(params, [change.time], [STEP], duration=t_last, rate=10.0).final
    assert final.motor_mode is MotorMode.STUCK and final.time == pytest.approx(t_last)
    assert abs(last.position[0] - final.motor_angle) <= TOL
    assert abs(last.position[1] - final.load_angle) <= TOL
    assert last.velocity == (0.0, 0.0)
    assert abs(last.effort[0] - last.effort[1]) <= TOL  # stuck: friction balances the drive
    assert abs(last.effort[0]) <= params.coulomb_friction
    assert resting['motor_mode'] == 'stuck'


# --- parameters -------------------------------------------------------------------------------
def test_params_file_values_reach_description_and_samples(
        plant_node: StartNode, make_listener: MakeListener, tmp_path: Path) -> None:
    values = {
        'velocity_constant': 2.0, 'motor_time_constant': 0.5, 'coulomb_friction': 1.0,
        'backlash_half_width': 0.25, 'publish_rate': 100.0, 'initial_motor_angle': 0.125,
        'initial_load_angle': -0.0625, 'initial_input_angle': 0.25, 'input_limit': 50.0}
    path = tmp_path / 'other.yaml'
    path.write_text(yaml.safe_dump({'servo_plant': {'ros__parameters': values}}))
    with plant_node('--params-file', str(path)) as process:
        listener = running_listener(make_listener, process)
        listener.wait_for(lambda: len(listener.samples) >= 20, '20 samples')
        got = listener.get_parameters(list(values))
    assert got == values
    description = listener.descriptions[-1]
    assert params_of(description) == PlantParams(2.0, 0.5, 1.0, 0.25)
    assert description.parameter_set == 0
    # Drive K*(θi - θo) = 0.625 <= C: the initial state rests.
    for sample in listener.samples:
        assert sample.position == (0.125, -0.0625) and sample.velocity == (0.0, 0.0)
        assert sample.effort == pytest.approx((0.625, 0.625), abs=1e-15)
    stamps = [sample.stamp_ns for sample in listener.samples]
    intervals = [b - a for a, b in zip(stamps, stamps[1:], strict=False)]
    assert 0.5e7 <= statistics.median(intervals) <= 1.5e7  # 1/publish_rate = 10 ms


# (name, value, a word the reason must contain): rclpy's own type message names no parameter.
BAD_VALUES = [
    ('velocity_constant', -1.0, 'velocity_constant'),
    ('velocity_constant', math.nan, 'velocity_constant'),
    ('velocity_constant', math.inf, 'velocity_constant'),
    ('motor_time_constant', 0.0, 'motor_time_constant'),
    ('coulomb_friction', -0.5, 'coulomb_friction'),
    ('backlash_half_width', -math.inf, 'backlash_half_width'),
    ('velocity_constant', 'abc', 'type'),
    ('coulomb_friction', True, 'type'),  # a bool for a double (an integer is taken)
    ('input_limit', -1.0, 'input_limit'),
    ('publish_rate', 100.0, 'publish_rate'),  # read-only
    ('joint_states_qos', 'sensor_data', 'joint_states_qos'),  # read-only
]
BAD_BATCHES = [
    {'coulomb_friction': 1.0, 'velocity_constant': -1.0},
    {'velocity_constant': 2.0, 'motor_time_constant': 0.0},
    {'backlash_half_width': 0.5, 'coulomb_friction': math.nan},
]


def test_bad_runtime_values_and_batches_are_vetoed(
        plant_node: StartNode, make_listener: MakeListener) -> None:
    with plant_node() as process:
        listener = running_listener(make_listener, process)
        before = listener.get_parameters([*PHYSICS, 'input_limit', 'publish_rate'])
        for name, value, word in BAD_VALUES:
            (result,) = listener.set_parameters({name: value})
            assert not result.successful, (name, value)
            assert word in result.reason, (name, value, result.reason)
        for batch in BAD_BATCHES:
            result = listener.set_parameters_atomically(batch)
            assert not result.successful, batch
            assert result.reason, batch
        assert listener.get_parameters(list(before)) == before
        # A good change after all that: the first change the node ever applied.
        (result,) = listener.set_parameters({'coulomb_friction': 1.5})
        assert result.successful, result.reason
        listener.wait_for(lambda: len(listener.descriptions) >= 2, 'the new description')
        listener.wait_for_event('parameter_change')
        changed = listener.get_parameters(['coulomb_friction'])
    assert changed == {'coulomb_friction': 1.5}
    assert [d.parameter_set for d in listener.descriptions] == [0, 1]
    assert params_of(listener.descriptions[0]) == DEFAULTS
    assert params_of(listener.descriptions[1]) == PlantParams(4.0, 1.0, 1.5, 1.0)
    assert [e.kind for e in listener.events] == ['parameter_change']


def test_good_change_during_motion_keeps_the_state_continuous(
        plant_node: StartNode, make_listener: MakeListener) -> None:
    # (A narrower gap would move θo to the new side by design: Plant.set_params.)
    new = {'velocity_constant': 2.0, 'coulomb_friction': 1.0}
    with plant_node() as process:
        listener = running_listener(make_listener, process)
        origin = listener.descriptions[-1].time_origin_ns
        listener.publish_input(STEP)
        change = listener.wait_for_event('input_change')
        listener.wait_for_sample_after(origin + round((change.time + 0.4) * NS))
        result = listener.set_parameters_atomically(new)
        assert result.successful, result.reason
        switch = listener.wait_for_event('parameter_change')
        listener.wait_for_sample_after(origin + round((switch.time + 0.4) * NS))
        listener.wait_for(lambda: len(listener.descriptions) >= 2, 'the new description')
    new_params = PlantParams(2.0, 1.0, 1.0, 1.0)
    assert params_of(listener.descriptions[-1]) == new_params
    assert listener.descriptions[-1].parameter_set == 1
    actions: list[Action] = [
        (change.time, lambda p: p.set_input(STEP)),
        (switch.time, lambda p: p.set_params(new_params))]
    # No jump: the state just after the change is the state the old constants reached there.
    old_plant, _ = replay(DEFAULTS, [], actions[:1])
    before = old_plant.advance(switch.time)
    assert before.motor_velocity > 1.0  # the change happens in motion
    assert switch.values['coupling'] == before.coupling.value
    for key in ('motor_angle', 'motor_velocity', 'load_angle'):
        assert abs(switch.number(key) - getattr(before, key)) <= TOL, key
    samples = list(listener.samples)
    assert_samples_match(samples, origin, DEFAULTS, actions)
    plant, _ = replay(DEFAULTS, [sample_time(samples[-1], origin)], actions)
    core_events = [e for e in plant.events if e.time <= sample_time(samples[-1], origin)]
    listener_events = listener.events[:len(core_events)]
    assert_events_match(listener_events, core_events, origin)


# --- inputs and reset -------------------------------------------------------------------------
def test_invalid_inputs_are_rejected_and_counted(
        plant_node: StartNode, make_listener: MakeListener) -> None:
    bad = [math.nan, math.inf, -math.inf, 5.5, -6.0]
    with plant_node('-p', 'input_limit:=5.0') as process:
        listener = running_listener(make_listener, process)
        for value in bad:
            listener.publish_input(value)
        listener.publish_input(-5.0)  # |θi| = input_limit: accepted
        change = listener.wait_for_event('input_change')
        counted = listener.wait_for_diagnostics(
            lambda d: d['inputs_accepted'] == '1', 'diagnostics counting the accepted input')
    assert counted['inputs_rejected'] == str(len(bad))
    assert [e.kind for e in listener.events[:2]] == ['input_change', 'breakaway']
    assert change.number('input_angle') == -5.0
    assert (change.number('motor_angle'), change.number('load_angle')) == (0.0, 0.0)
    origin = listener.descriptions[-1].time_origin_ns
    resting = [s for s in listener.samples if sample_time(s, origin) < change.time]
    assert resting
    for sample in resting:
        assert sample.position == (0.0, 0.0) and sample.velocity == (0.0, 0.0)
        assert sample.effort == (0.0, 0.0)


def test_commands_take_effect_on_arrival_between_slow_ticks(
        plant_node: StartNode, make_listener: MakeListener) -> None:
    """At 1 Hz a command must not wait for the next tick: it is effective when it arrives
    (its input_change event is stamped then and published at once), and the next sample
    shows it."""
    with plant_node('-p', 'publish_rate:=1.0') as process:
        listener = running_listener(make_listener, process)
        last = listener.samples[-1].stamp_ns
        listener.wait_for_sample_after(last)  # just after a tick: the next is ~1 s away
        sent_ns = time.time_ns()
        listener.publish_input(2.0)
        change = listener.wait_for_event('input_change')
        seen_ns = time.time_ns()
        sample = listener.wait_for_sample_after(listener.samples[-1].stamp_ns)
    stamp = int(change.values['stamp_ns'])
    assert sent_ns <= stamp <= seen_ns
    assert seen_ns - sent_ns < 500_000_000, 'the event waited for a tick'
    assert sample.stamp_ns > stamp and sample.velocity[0] > 0.0


INITIAL = {'initial_motor_angle': 0.5, 'initial_load_angle': -0.25, 'initial_input_angle': 0.25}


def test_reset_returns_to_the_initial_state(
        plant_node: StartNode, make_listener: MakeListener) -> None:
    args = [item for name, value in INITIAL.items() for item in ('-p', f'{name}:={value!r}')]
    with plant_node(*args) as process:
        listener = running_listener(make_listener, process)
        origin = listener.descriptions[-1].time_origin_ns
        listener.publish_input(STEP)
        change = listener.wait_for_event('input_change')
        moving = listener.wait_for_sample_after(origin + round((change.time + 0.3) * NS))
        assert moving.velocity[0] > 1.0
        response = listener.reset()
        assert response.success, response.message
        reset = listener.wait_for_event('reset')
        after = origin + round((reset.time + 0.1) * NS)
        listener.wait_for_sample_after(after)
    initial = PlantState(time=reset.time, motor_angle=0.5, load_angle=-0.25, input_angle=0.25)
    assert_event_matches(reset, EventKind.RESET, reset.time, initial)
    later = [s for s in listener.samples if s.stamp_ns > after]
    assert later
    # Drive K*(θi - θo) = 2 <= C = 2.5: at rest again, stuck, friction balancing the drive.
    for sample in later:
        assert sample.position == (0.5, -0.25) and sample.velocity == (0.0, 0.0)
        assert sample.effort == pytest.approx((2.0, 2.0), abs=1e-15)
    assert [e.kind for e in listener.events if e.time > reset.time] == []


def test_reset_after_the_gap_narrowed_fits_the_load_into_it(
        plant_node: StartNode, make_listener: MakeListener) -> None:
    """initial θm - θo = 0.75 rad; with α set to 0.5 rad a reset puts θo on the near side (it
    used to raise inside the service callback)."""
    args = [item for name, value in INITIAL.items() for item in ('-p', f'{name}:={value!r}')]
    with plant_node(*args) as process:
        listener = running_listener(make_listener, process)
        [result] = listener.set_parameters({'backlash_half_width': 0.5})
        assert result.successful, result.reason
        response = listener.reset()
        assert response.success, response.message
        reset = listener.wait_for_event('reset')
        assert process.running()
    assert reset.number('motor_angle') == 0.5 and reset.number('load_angle') == 0.0


# --- graph and time ---------------------------------------------------------------------------
def test_namespace_remap_moves_topics_and_services(
        plant_node: StartNode, make_listener: MakeListener) -> None:
    moved = ('joint_states', 'events', 'plant_description', 'input_subscribers')
    with plant_node('-r', '__ns:=/servo') as process:
        listener = running_listener(make_listener, process, '/servo')
        node = listener.node
        listener.wait_for(
            lambda: all(node.count_publishers(f'/servo/{name}') for name in moved)
            and node.count_subscribers('/servo/input_angle') > 0
            and node.count_publishers('/diagnostics') > 0,
            'the plant\'s endpoints under /servo')
        unmoved = {name: node.count_publishers(f'/{name}') for name in moved}
        unmoved['input_angle'] = node.count_subscribers('/input_angle')
        limit = listener.get_parameters(['input_limit'])  # /servo/servo_plant/get_parameters
        response = listener.reset()  # /servo/reset
        listener.wait_for_event('reset')
    assert unmoved == dict.fromkeys([*moved, 'input_angle'], 0)
    assert limit == {'input_limit': 1000.0}
    assert response.success


def test_sensor_data_qos_publishes_best_effort_samples(
        plant_node: StartNode, make_listener: MakeListener) -> None:
    from rclpy.qos import qos_profile_sensor_data, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    with plant_node('-p', 'joint_states_qos:=sensor_data') as process:
        listener = make_listener('', process)
        listener.wait_ready(samples=False)  # its reliable subscription cannot match
        received: list[JointState] = []
        listener.node.create_subscription(
            JointState, '/joint_states', received.append, qos_profile_sensor_data)
        listener.wait_for(lambda: len(received) >= 10, 'best-effort samples')
        infos = listener.node.get_publishers_info_by_topic('/joint_states')
    assert [info.qos_profile.reliability for info in infos] == [ReliabilityPolicy.BEST_EFFORT]
    assert listener.samples == []
    assert all(list(msg.name) == ['motor', 'load'] for msg in received)


def test_use_sim_time_stamps_follow_the_clock(
        plant_node: StartNode, make_listener: MakeListener) -> None:
    base = 1000 * NS  # far from the wall clock's ~1.7e18 ns
    step = 10_000_000  # 10 ms per /clock message, more than the 2 ms tick
    published: list[int] = []
    with plant_node('-p', 'use_sim_time:=true') as process:
        listener = make_listener('', process)
        wait_for_sim_time_plant(listener)
        assert listener.samples == [] and listener.descriptions == []
        start = start_clock(listener, base, step)
        published.extend(range(base, start + 1, step))
        for k in range(1, 40):
            value = start + k * step
            published.append(value)
            publish_until_sampled(listener, value)
            if k == 20:
                listener.publish_input(1.0)
                listener.wait_for_event('input_change')
    stamps = [s.stamp_ns for s in listener.samples]
    assert set(stamps) <= set(published)
    assert stamps == sorted(stamps)
    origin = listener.descriptions[-1].time_origin_ns
    assert origin in published
    change = listener.events_of('input_change')[0]
    assert int(change.values['stamp_ns']) in (start + 20 * step, start + 21 * step)


def test_a_clock_going_back_restarts_the_plant(
        plant_node: StartNode, make_listener: MakeListener) -> None:
    """/clock restarted (a simulation reset): the plant starts again from its initial state
    with the new instant as its time origin, says so in plant_description, events ('reset')
    and /diagnostics, and samples on; it does not wait for the old time to come back."""
    base = 1000 * NS
    step = 10_000_000
    with plant_node('-p', 'use_sim_time:=true', '-p', 'initial_motor_angle:=0.5',
                    '-p', 'initial_load_angle:=0.0') as process:
        listener = make_listener('', process)
        wait_for_sim_time_plant(listener)
        base = start_clock(listener, base, step)
        listener.publish_input(5.0)
        listener.wait_for_event('input_change')
        for k in range(1, 30):
            publish_until_sampled(listener, base + k * step)
        moved = listener.samples[-1]
        assert moved.position[0] != 0.5
        back = base // 2
        for _ in range(40):  # (best effort /clock: published again until it is seen)
            listener.publish_clock(back)
            if listener.wait_until(
                    lambda: listener.descriptions[-1].time_origin_ns == back, 0.5):
                break
        assert listener.descriptions[-1].time_origin_ns == back
        reset = listener.wait_for_event('reset')
        # The tick timer restarts one period after the jump; /diagnostics comes once a second.
        for k in range(1, 12):
            publish_until_sampled(listener, back + k * 10 * step)
        jumps = listener.wait_for_diagnostics(
            lambda d: d.get('clock_jumps_back') == '1', 'clock_jumps_back = 1')
    assert reset.time == 0.0
    after = [s for s in listener.samples if back < s.stamp_ns < base]
    assert after and all(s.position == (0.5, 0.0) for s in after)  # the initial state, exactly
    assert all(s.velocity == (0.0, 0.0) for s in after)
    assert jumps['clock_jumps_back'] == '1'


def wait_for_sim_time_plant(listener: Listener) -> None:
    """Wait until the plant subscribes to /clock and the topics match (``matched``): no
    sample comes before the first /clock message."""
    listener.wait_for(
        lambda: listener.clock_pub.get_subscription_count() > 0 and listener.matched(),
        'the plant to subscribe to /clock and input_angle, and its topics to reach us', 30.0)


def start_clock(listener: Listener, first: int, step: int) -> int:
    """Publish /clock from ``first`` [ns] on, ``step`` [ns] apart, until the plant's first
    sample reaches us; its stamp. The first sample comes with the first /clock message the
    plant takes; should its joint_states writer not have matched us yet, that sample is lost,
    and /clock published again at the same instant makes no new tick: the clock moves on."""
    def sampled() -> bool:
        return any(s.stamp_ns == value for s in listener.samples)

    for k in range(40):
        value = first + k * step
        for _ in range(2):
            listener.publish_clock(value)
            if listener.wait_until(sampled, 0.5):
                return value
    pytest.fail(f'no sample from {first} ns on')


def publish_until_sampled(listener: Listener, value: int) -> None:
    """Publish /clock = ``value`` until a sample stamped ``value`` arrives (the plant's /clock
    subscription is best effort: a lost message is published again)."""
    for _ in range(40):
        listener.publish_clock(value)
        if listener.wait_until(
                lambda: any(s.stamp_ns == value for s in listener.samples[-5:]), 0.5):
            return
    pytest.fail(f'no sample stamped {value} ns')


def test_publish_clock_runs_time_scale_times_faster_on_the_grid(
        plant_node: StartNode, make_listener: MakeListener) -> None:
    period = 20_000_000  # 1/publish_rate = 20 ms
    with plant_node('-p', 'publish_clock:=true', '-p', 'time_scale:=20.0',
                    '-p', 'publish_rate:=50.0') as process:
        listener = make_listener('', process, record_clock=True)
        listener.wait_ready()
        listener.wait_for(lambda: bool(listener.clock), '/clock')
        first = listener.clock[-1]
        listener.wait_for(lambda: listener.clock[-1][1] - first[1] >= 2 * NS,
                          '2 s of /clock')
        last = listener.clock[-1]
    assert listener.descriptions[-1].time_origin_ns == 0
    factor = (last[0] - first[0]) / (last[1] - first[1])
    print(f'/clock advanced {factor:.2f} times faster than the wall clock')
    assert 12.0 <= factor <= 28.0
    stamps = [s.stamp_ns for s in listener.samples]
    assert all(stamp % period == 0 for stamp in stamps)
    assert stamps == sorted(set(stamps))
    spanned = (stamps[-1] - stamps[0]) // period + 1
    assert len(stamps) >= 0.9 * spanned


def test_sigterm_stops_the_node_cleanly(
        plant_node: StartNode, make_listener: MakeListener) -> None:
    with plant_node() as process:
        running_listener(make_listener, process)
        process.send(signal.SIGTERM)
        assert process.wait() == 0, process.output()
    # (leaving the block asserts exit status 0 and no traceback on stderr)


# --- start-up errors --------------------------------------------------------------------------
@pytest.mark.parametrize(('argument', 'name'), [
    ('velocity_constant:=-1.0', 'velocity_constant'),
    ('velocity_constant:=abc', 'velocity_constant'),
    ('motor_time_constant:=0.0', 'motor_time_constant'),
    ('initial_load_angle:=5.0', 'initial_load_angle'),
    ('joint_states_qos:=fast', 'joint_states_qos'),
    ('publish_rate:=0.5', 'publish_rate'),
])
def test_bad_start_up_value_exits_with_one_line(
        run_plant_node: RunNode, argument: str, name: str) -> None:
    completed = run_plant_node('-p', argument)
    assert completed.returncode != 0
    errors = [line for line in completed.stderr.splitlines()
              if line.startswith('plant_node: error:')]
    assert len(errors) == 1, completed.stderr
    assert name in errors[0]
    assert 'Traceback' not in completed.stderr


def test_bad_value_in_params_file_exits_with_one_line(
        run_plant_node: RunNode, tmp_path: Path) -> None:
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(
        {'/**/servo_plant': {'ros__parameters': {'coulomb_friction': -2.0}}}))
    completed = run_plant_node('--params-file', str(path))
    assert completed.returncode != 0
    errors = [line for line in completed.stderr.splitlines()
              if line.startswith('plant_node: error:')]
    assert len(errors) == 1 and 'coulomb_friction' in errors[0], completed.stderr
    assert 'Traceback' not in completed.stderr
