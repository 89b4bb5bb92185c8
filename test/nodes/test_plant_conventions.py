"""plant_node as a ROS user meets it: its encoder, parameter types and batches, the names in its
/diagnostics and its log, sim time without /clock, two /clock writers, the subscribers of its
commands (input_subscribers).

The encoder's reference is ``simulate_at`` with the same ``Encoder`` (core/model/sensor.py): the
plant owns time here, so its samples lie on the grid k / publish_rate and the k-th sample takes the
k-th draws of the noise stream whichever samples reach the listener.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
import itertools
from typing import TYPE_CHECKING

from harness import fresh_namespace, NS, own_clock
import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64

from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT
from servo_backlash.core.model.simulate import simulate_at

if TYPE_CHECKING:
    from conftest import Listener, MakeListener, NodeProcess, RunNode, StartNode

pytestmark = pytest.mark.ros

DEFAULTS = PlantParams(4.0, 1.0, 2.5, 1.0)
PHYSICS = ('velocity_constant', 'motor_time_constant', 'coulomb_friction', 'backlash_half_width')
STEP = 10.0
PERIOD_NS = 10_000_000  # publish_rate 100 Hz
LOG_TIMEOUT_S = 20.0


def wait_for_log(listener: Listener, process: NodeProcess, text: str) -> None:
    listener.wait_for(lambda: text in process.output(), f'{text!r} in the log', LOG_TIMEOUT_S)


def log_lines(process: NodeProcess, text: str) -> list[str]:
    return [line for line in process.output().splitlines() if text in line]


# --- the encoder ------------------------------------------------------------------------------
@pytest.mark.parametrize(('resolution', 'noise', 'seed', 'velocity'), [
    (TWELVE_BIT, 3e-4, 7, False),  # a 12-bit position-only encoder with 0.3 mrad noise
    (0.01, 0.0, 0, True),  # quantisation alone, velocities published
])
def test_encoder_readings_equal_simulate_at_with_the_same_seed(
        plant_node: StartNode, make_listener: MakeListener, resolution: float, noise: float,
        seed: int, velocity: bool) -> None:
    namespace = fresh_namespace()
    with plant_node(*own_clock(namespace), '-p', 'publish_clock:=true',
                    '-p', 'time_scale:=10.0', '-p', 'publish_rate:=100.0',
                    '-p', f'encoder_resolution:={resolution!r}',
                    '-p', f'position_noise:={noise!r}', '-p', f'noise_seed:={seed}',
                    '-p', f'publish_velocity:={str(velocity).lower()}') as process:
        listener = make_listener(namespace, process)
        listener.wait_ready()
        listener.publish_input(STEP)
        change = listener.wait_for_event('input_change')
        after_ns = round((change.time + 3.0) * NS)  # 300 samples of the motion
        listener.wait_for(lambda: bool(listener.samples)
                          and listener.samples[-1].stamp_ns > after_ns, '3 s of motion')
    samples = list(listener.samples)
    change_time = change.time
    last = samples[-1].stamp_ns // PERIOD_NS
    grid = np.arange(last + 1) * (PERIOD_NS / NS)
    reference = simulate_at(DEFAULTS, [change_time], [STEP], grid,
                            encoder=Encoder(resolution, noise, seed))
    exact = simulate_at(DEFAULTS, [change_time], [STEP], grid)
    noisy = moving = 0
    for sample in samples:
        assert sample.stamp_ns % PERIOD_NS == 0
        k = sample.stamp_ns // PERIOD_NS
        expected = (reference.motor_angle[k], reference.load_angle[k])
        assert sample.position == pytest.approx(expected, abs=1e-12, rel=0.0), k
        if k * PERIOD_NS > change_time * NS:
            moving += 1
            noisy += sample.position != (exact.motor_angle[k], exact.load_angle[k])
        if velocity:  # exact: the encoder reads positions only
            assert sample.velocity[0] == pytest.approx(
                exact.motor_velocity[k], abs=1e-9, rel=0.0)
            assert len(sample.effort) == 2
        else:
            assert sample.velocity == () and sample.effort == ()
    assert moving >= 250 and noisy > moving // 2  # the readings are not the exact angles
    counts = np.array([s.position for s in samples]) / resolution
    assert np.allclose(counts, np.round(counts), atol=1e-6, rtol=0.0)
    # The events stay exact: the input change carries the exact motor angle of the core.
    assert change.number('motor_angle') == pytest.approx(
        float(simulate_at(DEFAULTS, [], [], [change_time]).motor_angle[0]), abs=1e-9)


@pytest.mark.parametrize(('argument', 'word'), [
    ('encoder_resolution:=-0.001', 'encoder_resolution'),
    ('position_noise:=.nan', 'position_noise'),
    ('noise_seed:=-1', 'noise_seed'),
    ('publish_velocity:=maybe', 'publish_velocity'),
])
def test_bad_encoder_values_exit_with_one_line(run_plant_node: RunNode, argument: str,
                                               word: str) -> None:
    completed = run_plant_node('-p', argument)
    errors = [line for line in completed.stderr.splitlines()
              if line.startswith('plant_node: error:')]
    assert completed.returncode != 0
    assert len(errors) == 1 and word in errors[0], completed.stderr
    assert 'Traceback' not in completed.stderr


# --- parameters -------------------------------------------------------------------------------
def test_an_integer_for_a_double_is_taken_as_that_double(
        plant_node: StartNode, make_listener: MakeListener) -> None:
    namespace = fresh_namespace()
    with plant_node(*own_clock(namespace), '-p', 'velocity_constant:=4',
                    '-p', 'coulomb_friction:=2', '-p', 'publish_rate:=250') as process:
        listener = make_listener(namespace, process)
        first = listener.wait_ready()
        started = listener.get_parameters(['velocity_constant', 'coulomb_friction',
                                           'publish_rate'])
        (result,) = listener.set_parameters({'coulomb_friction': 3})
        assert result.successful, result.reason
        listener.wait_for(lambda: len(listener.descriptions) >= 2, 'the new description')
        changed = listener.get_parameters(['coulomb_friction'])
    assert started == {'velocity_constant': 4.0, 'coulomb_friction': 2.0, 'publish_rate': 250.0}
    assert all(type(value) is float for value in started.values())
    assert type(changed['coulomb_friction']) is float and changed['coulomb_friction'] == 3.0
    assert first.number('coulomb_friction') == 2.0
    assert listener.descriptions[-1].number('coulomb_friction') == 3.0


def test_set_parameters_takes_each_parameter_alone_atomically_none(
        plant_node: StartNode, make_listener: MakeListener) -> None:
    """What rclpy does with a batch holding one bad value: SetParameters sets each parameter
    on its own (the good ones change), SetParametersAtomically changes none."""
    namespace = fresh_namespace()
    batch = {'coulomb_friction': 1.5, 'velocity_constant': -1.0, 'motor_time_constant': 2.0}
    with plant_node(*own_clock(namespace)) as process:
        listener = make_listener(namespace, process)
        listener.wait_ready()
        atomic = listener.set_parameters_atomically(batch)
        after_atomic = listener.get_parameters(list(batch))
        results = listener.set_parameters(batch)
        after = listener.get_parameters(list(batch))
    assert not atomic.successful and 'velocity_constant' in atomic.reason
    assert after_atomic == {'coulomb_friction': 2.5, 'velocity_constant': 4.0,
                            'motor_time_constant': 1.0}
    assert [r.successful for r in results] == [True, False, True]
    assert after == {'coulomb_friction': 1.5, 'velocity_constant': 4.0,
                     'motor_time_constant': 2.0}


# --- who listens to the commands --------------------------------------------------------------
@contextmanager
def input_subscriber(name: str, namespace: str, topic: str, count: int) -> Iterator[None]:
    """A node ``namespace/name`` with ``count`` subscriptions on ``topic`` (unspun: its
    endpoints are in the graph all the same), destroyed at the end."""
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node(name, namespace=namespace, context=context)
    try:
        for _ in range(count):
            node.create_subscription(Float64, topic, lambda msg: None, 10)
        yield
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


@pytest.mark.parametrize(('remap', 'plant_name'), [
    ([], 'servo_plant'),
    (['-r', '__node:=rig_plant'], 'rig_plant'),  # listed under the name it runs as
])
def test_the_plant_lists_who_subscribes_to_its_commands(
        plant_node: StartNode, make_listener: MakeListener, remap: list[str],
        plant_name: str) -> None:
    """input_subscribers (latched): the nodes subscribed to the plant's resolved command
    topic with their number of subscriptions, the plant's own included, again when a
    subscriber comes or goes; a subscriber of another topic is not listed."""
    namespace = fresh_namespace()
    relative = 'input_angle'
    topic, plant = f'{namespace}/{relative}', f'{namespace}/{plant_name}'
    with plant_node(*own_clock(namespace), *remap) as process:
        listener = make_listener(namespace, process)
        listener.wait_ready()

        def latest_is(expected: dict[str, str]) -> Callable[[], bool]:
            return lambda: bool(listener.input_subscribers) and (
                listener.input_subscribers[-1] == (topic, plant, expected))

        listener.wait_for(latest_is({plant: '1'}), 'the plant alone')
        with input_subscriber('recorder', namespace, relative, 2), \
                input_subscriber('bystander', namespace, 'elsewhere', 1):
            listener.wait_for(latest_is({plant: '1', f'{namespace}/recorder': '2'}),
                              'the recorder listed with its two subscriptions')
        listener.wait_for(latest_is({plant: '1'}), 'the recorder gone from the list')
    # One message per change, each naming nodes only (the graph may show the recorder's
    # endpoints one at a time, and without a node name at first: those are left out).
    changes = [entry[2] for entry in listener.input_subscribers]
    recorder = f'{namespace}/recorder'
    assert changes[0] == changes[-1] == {plant: '1'}, changes
    assert {plant: '1', recorder: '2'} in changes, changes
    assert all(change.get(plant) == '1' and set(change) <= {plant, recorder}
               for change in changes), changes
    assert all(a != b for a, b in itertools.pairwise(changes)), changes


# --- names, log lines, clocks -----------------------------------------------------------------
def test_two_plants_are_told_apart_by_their_diagnostics_and_ready_lines(
        plant_node: StartNode, make_listener: MakeListener, ros_domain_id: int) -> None:
    first, second = fresh_namespace(), fresh_namespace()
    with plant_node(*own_clock(first)) as one, plant_node(*own_clock(second)) as two:
        listeners = [make_listener(first, one), make_listener(second, two)]
        for listener in listeners:
            listener.wait_ready()
        listeners[0].publish_input(1.0)
        listeners[0].wait_for_event('input_change')
        # Each listener keeps the statuses named after its own plant only.
        listeners[0].wait_for_diagnostics(
            lambda d: d['inputs_accepted'] == '1', 'the first plant to count the input')
        listeners[1].wait_for_diagnostics(
            lambda d: int(d['samples']) > 0, 'the second plant\'s diagnostics')
        seconds = list(listeners[1].diagnostics)
    assert seconds and all(d['inputs_accepted'] == '0' for d in seconds)
    for namespace, process in ((first, one), (second, two)):
        ready = log_lines(process, 'ready: ')
        assert len(ready) == 1, process.output()
        assert f'ready: {namespace}/servo_plant on ROS_DOMAIN_ID {ros_domain_id}' in ready[0]
        assert f'{namespace}/joint_states' in ready[0] and f'{namespace}/events' in ready[0]


def test_sim_time_without_clock_says_the_plant_waits(
        plant_node: StartNode, make_listener: MakeListener) -> None:
    namespace = fresh_namespace()
    with plant_node(*own_clock(namespace), '-p', 'use_sim_time:=true') as process:
        listener = make_listener(namespace, process)
        wait_for_log(listener, process, f'{namespace}/servo_plant waits for /clock')
        assert log_lines(process, 'ready: ') == []
        clock = listener.node.create_publisher(Clock, f'{namespace}/clock', 10)

        def clocked() -> bool:
            msg = Clock()
            msg.clock.sec = 5
            clock.publish(msg)
            return 'ready: ' in process.output()
        listener.wait_for(clocked, 'the ready line after /clock', LOG_TIMEOUT_S)
        wait_for_log(listener, process, 'received /clock')
    assert len(log_lines(process, 'waits for /clock')) == 1


def test_use_sim_time_set_at_run_time_says_the_plant_waits(
        plant_node: StartNode, make_listener: MakeListener) -> None:
    namespace = fresh_namespace()
    with plant_node(*own_clock(namespace)) as process:
        listener = make_listener(namespace, process)
        listener.wait_ready()
        (result,) = listener.set_parameters({'use_sim_time': True})
        assert result.successful, result.reason
        wait_for_log(listener, process, f'{namespace}/servo_plant waits for /clock')
    assert len(log_lines(process, 'waits for /clock')) == 1


@pytest.mark.parametrize('rate', [500.0, 100.0])  # ticks of 2 ms, and polled between ticks
def test_use_sim_time_without_clock_keeps_the_state_and_never_restarts(
        plant_node: StartNode, make_listener: MakeListener, rate: float) -> None:
    namespace = fresh_namespace()
    with plant_node(*own_clock(namespace), '-p', f'publish_rate:={rate!r}') as process:
        listener = make_listener(namespace, process)
        first = listener.wait_ready()
        listener.publish_input(3.0)
        listener.wait_for_event('input_change')
        (result,) = listener.set_parameters({'use_sim_time': True})
        assert result.successful, result.reason
        listener.wait_for(lambda: bool(log_lines(process, 'waits for /clock')),
                          'the wait line', LOG_TIMEOUT_S)
        listener.publish_input(5.0)  # cannot be placed in time: rejected, state kept
        listener.wait_for(lambda: bool(log_lines(process, 'the clock is not valid yet')
                                       or log_lines(process, 'clock went back')),
                          'the rejection', LOG_TIMEOUT_S)
        assert log_lines(process, 'clock went back') == []
        (result,) = listener.set_parameters({'use_sim_time': False})
        assert result.successful, result.reason
        listener.publish_input(7.0)
        change = listener.wait_for_event('input_change', 2)
    assert log_lines(process, 'clock went back') == []
    assert listener.events_of('reset') == []
    assert {d.time_origin_ns for d in listener.descriptions} == {first.time_origin_ns}
    assert change.number('input_angle') == 7.0
    assert change.time > 0.0  # the old timeline goes on


def test_a_second_clock_publisher_is_warned_about(
        plant_node: StartNode, make_listener: MakeListener) -> None:
    namespace = fresh_namespace()
    with plant_node(*own_clock(namespace), '-p', 'publish_clock:=true') as process:
        listener = make_listener(namespace, process)
        listener.wait_ready()
        assert log_lines(process, 'nodes publish') == []
        listener.node.create_publisher(Clock, f'{namespace}/clock', 10)
        wait_for_log(listener, process, f'2 nodes publish {namespace}/clock')


def test_parameter_type_helper_converts_only_integers_of_doubles() -> None:
    from servo_backlash.nodes.parameters import doubles_from_integers, PLANT_PARAMETERS

    given = [Parameter('velocity_constant', Parameter.Type.INTEGER, 4),
             Parameter('noise_seed', Parameter.Type.INTEGER, 4),
             Parameter('coulomb_friction', Parameter.Type.STRING, '4'),
             Parameter('publish_velocity', Parameter.Type.BOOL, True)]
    got = doubles_from_integers(given, PLANT_PARAMETERS)
    assert [(p.name, p.type_, p.value) for p in got] == [
        ('velocity_constant', Parameter.Type.DOUBLE, 4.0),
        ('noise_seed', Parameter.Type.INTEGER, 4),
        ('coulomb_friction', Parameter.Type.STRING, '4'),
        ('publish_velocity', Parameter.Type.BOOL, True)]
