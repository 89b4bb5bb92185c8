"""kernel.py: the lazy contact location; the compiled build against the paper, a 60-digit oracle,
a Plant advanced sample by sample, and the plain-Python build."""

from __future__ import annotations

from collections.abc import Callable
from decimal import Decimal, localcontext
import math
from pathlib import Path
import sys
from typing import Any

from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import numpy as np
import pytest
from strategies import params_strategy, schedule_strategy

from servo_backlash.core.model import kernel
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import Coupling, EventKind, MotorMode, Plant, PlantState
from servo_backlash.core.model.simulate import (
    _KERNEL_EVENT_ROOM,
    simulate,
    SimulationResult,
    step_response,
)

EXTREMA = (EventKind.REVERSAL, EventKind.STICK)
POSITIVE = st.floats(1e-3, 1e3)
STATE_FIELDS = ('time', 'motor_angle', 'motor_velocity', 'load_angle', 'input_angle')
COLUMNS = ('input_angle', 'motor_angle', 'motor_velocity', 'load_angle')


def close(a: float, b: float, rtol: float = 1e-12) -> bool:
    return abs(a - b) <= rtol * (1.0 + abs(a))


def assert_same_state(a: PlantState, b: PlantState) -> None:
    assert (a.motor_mode, a.coupling) == (b.motor_mode, b.coupling), (a, b)
    for name in STATE_FIELDS:
        assert close(getattr(a, name), getattr(b, name)), (name, a, b)


def equilibrium_bound(run: SimulationResult) -> float:
    """A bound on |θ*| [rad], the equilibrium θi + s_side·α - s·C/K about which the contact
    closed form is evaluated (closed_form.contact_state): its angles carry a rounding error of
    a few ulp of |θm - θ*|, which exceeds 1e-12·|θm| where the dead band C/K dwarfs the motion
    (K = 0.004, C = 13: |θ*| = 3300 rad)."""
    p = run.params
    inputs = [abs(e.state.input_angle) for e in run.events] + [abs(run.final.input_angle)]
    inputs.append(float(np.max(np.abs(run.input_angle), initial=0.0)))
    return max(inputs) + p.backlash_half_width + p.coulomb_friction / p.velocity_constant


def assert_same_run(python: SimulationResult, compiled: SimulationResult) -> None:
    """Same events (kinds, modes; values to 1e-12), same grid, samples equal to 1e-12 of
    each column's scale (angles: plus 16 ulp of the equilibrium bound; measured: 3 ulp)."""
    assert [e.kind for e in compiled.events] == [e.kind for e in python.events]
    for a, b in zip(python.events, compiled.events, strict=True):
        assert close(a.time, b.time)
        assert_same_state(a.state, b.state)
    assert_same_state(python.final, compiled.final)
    assert np.array_equal(python.t, compiled.t)
    conditioning = 16.0 * math.ulp(equilibrium_bound(python))
    for name in COLUMNS:
        x, y = getattr(python, name), getattr(compiled, name)
        assert x.shape == y.shape
        if x.size:
            scale = 1.0 + float(np.max(np.abs(x)))
            extra = conditioning if name in ('motor_angle', 'load_angle') else 0.0
            assert float(np.max(np.abs(x - y))) <= 1e-12 * scale + extra, name


def gap_state(t0: float, direction: int, speed: float, time_constant: float, terminal: float,
              distance: float) -> list[float]:
    """A state vector moving in the gap from θm = 0 at t0 with its contact not yet located."""
    state = [0.0] * kernel.STATE_SIZE
    state[kernel.TIME] = state[kernel.T0] = t0
    state[kernel.KIND], state[kernel.DIRECTION] = kernel.GAP_PIECE, direction
    state[kernel.OMEGA0] = direction * speed
    state[kernel.COEF_A], state[kernel.COEF_B] = time_constant, terminal
    state[kernel.COEF_C] = distance
    state[kernel.EVENT_TAU], state[kernel.EVENT_CODE] = math.nan, kernel.UNLOCATED
    return state


@settings(max_examples=400, deadline=None)
@given(direction=st.sampled_from([1, -1]), time_constant=POSITIVE,
       speed=st.floats(0.0, 1e3), terminal=st.floats(-1e3, 1e3),
       distance=st.floats(0.0, 10.0), t0=st.floats(-1e3, 1e3),
       fraction=st.floats(0.0, 3.0))
def test_has_event_by_equals_the_located_event(
        direction: int, time_constant: float, speed: float, terminal: float, distance: float,
        t0: float, fraction: float) -> None:
    def piece() -> list[float]:
        return gap_state(t0, direction, speed, time_constant, terminal, distance)

    located = kernel.event_time(piece())
    scale = located - t0 if math.isfinite(located) and located > t0 else time_constant
    for horizon in (t0 + fraction * scale, located, math.nextafter(located, -math.inf)):
        if not math.isfinite(horizon):
            continue
        assert kernel.has_event_by(piece(), horizon) == (located <= horizon), (
            horizon, located)


def test_a_contact_far_ahead_is_not_located_before_it_is_due() -> None:
    state = gap_state(0.0, 1, 1.0, 1.0, 1.0, 1.5)
    assert not kernel.has_event_by(state, 0.01)
    assert state[kernel.EVENT_CODE] == kernel.UNLOCATED
    assert kernel.has_event_by(state, 10.0)
    assert state[kernel.EVENT_CODE] == kernel.CONTACT_CODE
    assert abs(kernel.event_time(state) - 1.5) < 1e-15  # unit speed from the start: travel = τ


def test_a_burst_of_short_steps_locates_the_contact_once(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A Plant commanded and advanced every 2 ms (a 500 Hz node fed a command a tick) through
    a long gap crossing: each command starts a new gap piece, yet the root finding of the
    contact runs only in the step that holds it."""
    calls = []
    locate = kernel.gap_next_event

    def counted(*args: float) -> tuple[float, int]:
        calls.append(args)
        return locate(*args)

    monkeypatch.setattr(kernel, 'gap_next_event', counted)
    plant = Plant(PlantParams(4.0, 1.0, 0.0, 10.0))
    steps = 0
    while not any(e.kind is EventKind.CONTACT for e in plant.events):
        plant.set_input(1.0)
        steps += 1
        plant.run_until(steps * 0.002)
    assert steps > 100
    assert len(calls) == 1


def peak_start(params: PlantParams, phi: float) -> PlantState:
    """At a motor peak θm = φα at rest, the load at θm - α, θi = 0 (the paper's t = 0)."""
    alpha = params.backlash_half_width
    return PlantState(motor_angle=phi * alpha, load_angle=phi * alpha - alpha)


@pytest.mark.parametrize('gain', [2.0, 4.0, 10.0])
@pytest.mark.parametrize('friction_ratio', [0.0, 1.0, 2.5, 4.0])
def test_half_cycle_equals_paper_closed_form(
        gain: float, friction_ratio: float, paper_half_cycle: Any) -> None:
    for phi in (1.5, 2.0, 3.0, 6.0, 11.0):
        params = PlantParams(gain, 1.0, friction_ratio, 1.0)
        result = simulate(params, [], [], 60.0, 100.0, peak_start(params, phi),
                          engine='compiled')
        expected = paper_half_cycle(gain, 1.0, friction_ratio, 1.0, phi)
        if expected is None:  # k <= 0: the motor sticks at the peak, forever
            assert result.events == ()
            assert np.all(result.motor_angle == phi)
            continue
        t2, t3, theta3 = expected
        contact = next(e for e in result.events if e.kind is EventKind.CONTACT)
        extremum = next(e for e in result.events if e.kind in EXTREMA)
        assert abs(contact.time - t2) <= 1e-12 * t2
        assert abs(extremum.time - (t2 + t3)) <= 1e-12 * (t2 + t3)
        assert abs(extremum.state.motor_angle - theta3) <= 1e-12 * abs(theta3)


def test_friction_only_turning_points_and_true_stiction() -> None:
    # The closed form (α = 0): each half cycle is a damped oscillation about θi - C·sgn(θm')/K
    # (θi = 0) from one extremum at rest to the next, the distance to that centre shrinking by
    # r = exp(-π/(2·T_m·ω)) in π/ω, ω² = K/T_m - 1/(4·T_m²); the motor sticks at the first
    # extremum where K·|θm| <= C.
    omega = math.sqrt(10.0 - 0.25)
    shrink = math.exp(-0.5 * math.pi / omega)
    expected = [1.0]
    while 10.0 * abs(expected[-1]) > 1.0:
        centre = math.copysign(0.1, expected[-1])
        expected.append(centre - (expected[-1] - centre) * shrink)
    expected = expected[1:]
    result = simulate(PlantParams(10.0, 1.0, 1.0, 0.0), [], [], 100.0, 10.0,
                      PlantState(motor_angle=1.0, load_angle=1.0), engine='compiled')
    extrema = result.extrema
    assert [e.kind for e in extrema] == [EventKind.REVERSAL] * 2 + [EventKind.STICK]
    assert [e.state.motor_angle for e in extrema] == pytest.approx(expected, rel=1e-12)
    assert [e.time for e in extrema] == pytest.approx(
        [k * math.pi / omega for k in range(1, len(expected) + 1)], rel=1e-12)
    still = result.t >= extrema[-1].time
    assert np.all(result.motor_angle[still] == extrema[-1].state.motor_angle)
    assert np.all(result.motor_velocity[still] == 0.0)
    assert result.final.motor_angle == extrema[-1].state.motor_angle
    assert result.final.motor_mode is MotorMode.STUCK


initial_strategy = st.tuples(
    st.one_of(st.floats(0.0, 3.0), st.sampled_from([1e6, 1.7e9])),  # t0 [s] (1.7e9: epoch)
    st.floats(-5.0, 5.0),  # θm [rad]
    st.one_of(st.just(0.0), st.floats(-10.0, 10.0)),  # θm' [rad/s]
    st.one_of(st.sampled_from([-1.0, 0.0, 1.0]), st.floats(-1.0, 1.0)),  # (θm - θo)/α
    st.floats(-3.0, 3.0),  # θi [rad]
)


wide_params_strategy = st.builds(
    PlantParams,
    velocity_constant=st.floats(1e-3, 1e3),
    motor_time_constant=st.floats(1e-3, 1e3),
    coulomb_friction=st.one_of(st.just(0.0), st.floats(0.0, 50.0)),
    backlash_half_width=st.one_of(st.just(0.0), st.floats(0.0, 10.0)),
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(params=st.one_of(params_strategy, wide_params_strategy), schedule=schedule_strategy,
       initial=initial_strategy, rate=st.sampled_from([7.0, 50.0, 1000.0, 10_000.0]))
def test_engines_agree_on_random_runs(
        params: PlantParams, schedule: list[tuple[float, float]],
        initial: tuple[float, float, float, float, float], rate: float) -> None:
    t0, theta, omega, side, value = initial
    start = PlantState(time=t0, motor_angle=theta, motor_velocity=omega,
                       load_angle=theta - side * params.backlash_half_width, input_angle=value)
    times = [t0 + t for t, _ in schedule]
    values = [v for _, v in schedule]
    runs = [simulate(params, times, values, 12.0, rate, start, engine=engine)
            for engine in ('python', 'compiled')]
    assert_same_run(*runs)


def plant_samples(params: PlantParams, start: PlantState, times: list[float],
                  values: list[float], grid: np.ndarray) -> np.ndarray:
    """(θm, θm', θo) at every grid time from a Plant advanced sample by sample: each one
    the scalar closed form at its own time."""
    plant = Plant(params, start)
    index = 0
    rows = []
    for t in grid.tolist():
        while index < len(times) and times[index] <= t:
            plant.advance(times[index])
            plant.set_input(values[index])
            index += 1
        state = plant.advance(t)
        rows.append((state.motor_angle, state.motor_velocity, state.load_angle))
    return np.array(rows).T


@pytest.mark.parametrize('engine', ['python', 'compiled'])
@pytest.mark.parametrize(('params', 'start', 'times', 'values', 'duration', 'rate'), [
    # a slow gap piece, sampled by blocks from its start (T_m*|w∞ - ω0| large)
    (PlantParams(1.0, 1e4, 0.0, 1.0), PlantState(motor_velocity=10.0), [], [], 0.2, 1e4),
    # Fig. 12 (a), K = 4, at t = 0 and at an epoch-like time (ulp(t) = 2.4e-7 s)
    (PlantParams(4.0, 1.0, 0.0, 1.0), PlantState(), [0.0], [10.0], 40.0, 1000.0),
    (PlantParams(4.0, 1.0, 0.0, 1.0), PlantState(time=1.7e9), [1.7e9], [10.0], 40.0, 1000.0),
    (PlantParams(310.25, 4.62, 6.0, 6.63), PlantState(8.54, 0.95, -8.93, 0.95, 1.90),
     [8.7, 15.4, 18.5], [13.25, 15.18, -0.73], 10.0, 1e4),
    # a gap piece from rest, all within x = τ/T_m < 0.125 (φ2 by its series)
    (PlantParams(1.0, 1e5, 0.0, 100.0), PlantState(), [0.0], [10.0], 0.05, 1e4),
    # fast pieces at an epoch-like time: the grid's rounding is too coarse for anchors
    (PlantParams(1e4, 1e-4, 0.0, 1.0), PlantState(time=1.7e9), [1.7e9], [10.0], 0.01, 1e6),
    (PlantParams(1.0, 1e-4, 0.0, 1.0), PlantState(time=1.7e9), [1.7e9], [10.0], 0.01, 1e6),
], ids=['slow-gap', 'fig12a', 'fig12a-epoch', 'stiff', 'gap-from-rest', 'fast-contact-epoch',
        'fast-gap-epoch'])
def test_samples_equal_the_plant_state_at_their_times(
        engine: str, params: PlantParams, start: PlantState, times: list[float],
        values: list[float], duration: float, rate: float) -> None:
    """Anchored sampling (both engines) against the closed forms at each sample's own time,
    to 1e-12 of the motion in the run plus a few ulp of the values. The cases catch block
    offsets taken as exact at t = 1.7e9 s (off by ulp(t): 5e-7), cancellations in the slow
    gap (5e-12) and from rest (1e-9), and a Taylor step too long for fast pieces at the epoch
    (2e-9)."""
    result = simulate(params, times, values, duration, rate, start, engine=engine)
    expected = plant_samples(params, start, times, values, result.t)
    for got, want in zip((result.motor_angle, result.motor_velocity, result.load_angle),
                         expected, strict=True):
        motion = float(np.max(np.abs(want - want[0])))
        tolerance = 1e-12 * motion + 8 * 2.0 ** -52 * float(np.max(np.abs(want)))
        assert float(np.max(np.abs(got - want))) <= tolerance


@pytest.mark.parametrize(('gain', 'friction', 'alpha'), [
    (10.0, 0.0, 1.0),   # sustained oscillation: far more events than the first table holds
    (0.2, 0.0, 1.0),    # overdamped contact
    (0.25, 0.1, 0.5),   # critically damped contact
])
def test_engines_agree_on_long_runs(gain: float, friction: float, alpha: float) -> None:
    params = PlantParams(gain, 1.0, friction, alpha)
    times = [0.0, 150.0, 300.0]
    values = [10.0, -4.0, 3.0]
    runs = [simulate(params, times, values, 400.0, 100.0, engine=engine)
            for engine in ('python', 'compiled')]
    assert_same_run(*runs)
    if friction == 0.0 and gain == 10.0:
        assert len(runs[1].events) > _KERNEL_EVENT_ROOM + 4 * len(times)


def coasting_to_a_stop(gain: float, time_constant: float, friction: float,
                       omega0: float) -> tuple[Decimal, Callable[[Decimal], Decimal]]:
    """Exact (60 digits) motion from θm = 0 at θm' = ω0 > 0 with θi = 0 and no backlash, up to
    its velocity zero: T_m·θ'' + θ' + K·θ = -C (eqs. 1, 4). The stop time and θm(t)."""
    with localcontext(prec=60):
        k, t_m, c = Decimal(gain), Decimal(time_constant), Decimal(friction)
        root = (1 - 4 * k * t_m).sqrt()  # overdamped: 4·K·T_m < 1
        s1, s2 = (-1 + root) / (2 * t_m), (-1 - root) / (2 * t_m)
        x0, v0 = c / k, Decimal(omega0)  # about the equilibrium θ* = -C/K
        b = (v0 - s1 * x0) / (s2 - s1)
        a = x0 - b
        stop = ((-s2 * b) / (s1 * a)).ln() / (s1 - s2)

    def angle(t: Decimal) -> Decimal:
        with localcontext(prec=60):
            t = min(t, stop)  # then stuck: |K·θe| <= C
            return -x0 + a * (s1 * t).exp() + b * (s2 * t).exp()

    return stop, angle


@pytest.mark.parametrize('engine', ['python', 'compiled'])
def test_far_from_its_equilibrium_the_error_is_a_few_ulp_of_it(engine: str) -> None:
    """The limit of evaluating contact about θ* (see equilibrium_bound): a dead band C/K of
    3328 rad around a motion of 0.22 rad. Samples and the stop stay within 4 ulp of |θ*|
    (measured: 1.2-2.1 ulp) of a 60-digit evaluation, the stop time within 1e-15 s."""
    gain, time_constant, friction = 1.0 / 256.0, 6.0, 13.0
    start = PlantState(motor_angle=0.0, motor_velocity=1.0, load_angle=0.0, input_angle=0.0)
    run = simulate(PlantParams(gain, time_constant, friction, 0.0), [0.0], [0.0], 12.0, 50.0,
                   start, engine=engine)
    stop, angle = coasting_to_a_stop(gain, time_constant, friction, 1.0)
    ulp = math.ulp(friction / gain)
    [stick] = [e for e in run.events if e.kind is EventKind.STICK]
    assert abs(float(stop - Decimal(stick.time))) <= 1e-15
    assert abs(float(angle(stop) - Decimal(stick.state.motor_angle))) <= 4 * ulp
    errors = [abs(float(angle(Decimal(t)) - Decimal(theta)))
              for t, theta in zip(run.t.tolist(), run.motor_angle.tolist(), strict=True)]
    assert max(errors) <= 4 * ulp
    assert run.final.motor_angle == stick.state.motor_angle  # and stuck there


def test_no_backlash_and_no_friction() -> None:
    params = PlantParams(4.0, 0.5, 0.0, 0.0)
    runs = [step_response(params, 2.0, 30.0, 200.0, engine=engine)
            for engine in ('python', 'compiled')]
    assert_same_run(*runs)
    assert all(e.state.coupling is not Coupling.GAP for e in runs[1].events)
    assert np.array_equal(runs[1].load_angle, runs[1].motor_angle)


def test_compiled_engine_needs_numba(monkeypatch: pytest.MonkeyPatch) -> None:
    assert kernel.available()  # requirements.txt pins it: the suite runs both engines
    monkeypatch.setattr(kernel, 'available', lambda: False)
    with pytest.raises(RuntimeError, match='needs numba, which is not installed'):
        kernel._compile.__wrapped__()


def test_a_numba_that_fails_to_import_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(kernel, 'available', lambda: True)
    monkeypatch.setitem(sys.modules, 'numba', None)  # import numba -> ImportError
    with pytest.raises(RuntimeError, match='needs numba, which fails to import'):
        kernel._compile.__wrapped__()


def test_cache_dir_depends_on_the_sources_and_numba(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv('XDG_CACHE_HOME', str(tmp_path))
    first = kernel._cache_dir('0.68.1')
    assert first is not None and Path(first).is_dir()
    assert Path(first).parent == tmp_path / 'servo_backlash' / 'numba'
    assert kernel._cache_dir('0.68.1') == first
    assert kernel._cache_dir('0.69.0') not in (None, first)
    edited = tmp_path / 'closed_form.py'
    edited.write_bytes(Path(kernel.closed_form.__file__).read_bytes() + b'# edited\n')
    monkeypatch.setattr(kernel.closed_form, '__file__', str(edited))
    assert kernel._cache_dir('0.68.1') not in (None, first)


def test_a_relative_xdg_cache_home_is_ignored(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv('HOME', str(tmp_path))
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv('XDG_CACHE_HOME', 'relative')
    path = kernel._cache_dir('0.68.1')
    assert path is not None
    assert Path(path).parent == tmp_path / '.cache' / 'servo_backlash' / 'numba'
    assert not (tmp_path / 'relative').exists()


def test_no_cache_where_none_can_be_made(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    blocker = tmp_path / 'file'
    blocker.write_text('not a directory')
    monkeypatch.setenv('XDG_CACHE_HOME', str(blocker))
    assert kernel._cache_dir('0.68.1') is None
