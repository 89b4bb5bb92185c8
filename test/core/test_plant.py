from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import Coupling, EventKind, MotorMode, Plant, PlantState

EXTREMA = (EventKind.REVERSAL, EventKind.STICK)


def peak_start(params: PlantParams, phi: float) -> Plant:
    """At a motor peak θm = φα at rest, the load at θm - α, θi = 0 (the paper's t = 0)."""
    alpha = params.backlash_half_width
    return Plant(params, PlantState(motor_angle=phi * alpha, load_angle=phi * alpha - alpha))


def rel(a: float, b: float) -> float:
    return abs(a - b) / abs(b)


PHI_MINUS_ONE = (0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 5.0, 7.5, 10.0)


@pytest.mark.parametrize('gain', [2.0, 4.0, 10.0])
@pytest.mark.parametrize('friction_ratio', [0.0, 1.0, 2.5, 4.0])
@pytest.mark.parametrize('alpha', [1.0, 0.25])  # exact in binary: k = 0 stays 0
def test_half_cycle_equals_paper_closed_form(
        gain: float, friction_ratio: float, alpha: float, paper_half_cycle: Any) -> None:
    for phi_minus_one in PHI_MINUS_ONE:
        params = PlantParams(gain, 1.0, friction_ratio * alpha, alpha)
        plant = peak_start(params, phi_minus_one + 1.0)
        plant.advance(60.0)
        expected = paper_half_cycle(gain, 1.0, friction_ratio * alpha, alpha,
                                    phi_minus_one + 1.0)
        if expected is None:  # k <= 0: the motor sticks at the peak, forever
            assert plant.events == []
            assert plant.state.motor_mode is MotorMode.STUCK
            assert plant.state.motor_angle == (phi_minus_one + 1.0) * alpha
            continue
        t2, t3, theta3 = expected
        contact = next(e for e in plant.events if e.kind is EventKind.CONTACT)
        extremum = next(e for e in plant.events if e.kind in EXTREMA)
        assert [e.kind for e in plant.events[:2]] == [EventKind.BREAKAWAY, EventKind.SEPARATION]
        assert rel(contact.time, t2) <= 1e-12
        assert rel(extremum.time, t2 + t3) <= 1e-12
        assert rel(extremum.state.motor_angle, theta3) <= 1e-12
        assert contact.state.coupling is Coupling.PUSHING_DOWN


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
    plant = Plant(PlantParams(10.0, 1.0, 1.0, 0.0),
                  PlantState(motor_angle=1.0, load_angle=1.0))
    plant.advance(100.0)
    extrema = [e for e in plant.events if e.kind in EXTREMA]
    assert [e.kind for e in extrema] == [EventKind.REVERSAL] * 2 + [EventKind.STICK]
    assert [e.state.motor_angle for e in extrema] == pytest.approx(expected, rel=1e-12)
    assert [e.time for e in extrema] == pytest.approx(
        [k * math.pi / omega for k in range(1, len(expected) + 1)], rel=1e-12)
    final = plant.state
    assert final.time == 100.0
    assert final.motor_angle == extrema[-1].state.motor_angle  # exactly still
    assert final.motor_velocity == 0.0
    assert final.motor_mode is MotorMode.STUCK
    assert abs(10.0 * final.error) <= 1.0


def test_cutting_independence() -> None:
    params = PlantParams(10.0, 1.0, 0.5, 1.0)
    start = PlantState(motor_angle=0.0, load_angle=0.0, input_angle=10.0)
    whole = Plant(params, start)
    whole.advance(10.0)
    cut = Plant(params, start)
    for t in np.linspace(0.0, 10.0, 10_001)[1:]:
        cut.advance(float(t))
    a, b = whole.state, cut.state
    assert b.time == 10.0
    for name in ('motor_angle', 'motor_velocity', 'load_angle'):
        assert abs(getattr(a, name) - getattr(b, name)) <= 1e-12
    assert [(e.time, e.kind) for e in whole.events] == [(e.time, e.kind) for e in cut.events]


def test_sustained_oscillation_without_friction() -> None:
    """K = 10, T_m = 1, C = 0, α = 1: the half cycles settle on a limit cycle."""
    plant = Plant(PlantParams(10.0, 1.0, 0.0, 1.0))
    plant.set_input(10.0)
    plant.advance(400.0)
    extrema = [e for e in plant.events if e.kind in EXTREMA]
    assert all(e.kind is EventKind.REVERSAL for e in extrema)
    amplitude = [abs(e.state.motor_angle - 10.0) for e in extrema]
    half_period = np.diff([e.time for e in extrema])
    early = abs(amplitude[11] - amplitude[10])
    late = [abs(a - b) for a, b in zip(amplitude[-6:-1], amplitude[-5:], strict=True)]
    assert early > 1e-6  # it was still settling early on ...
    assert max(late) <= 1e-9  # ... and has settled
    assert max(abs(np.diff(half_period[-5:]))) <= 1e-9
    assert amplitude[-1] > 2.0  # a true oscillation, not a decay to rest


@pytest.mark.parametrize('gain', [0.1, 0.2, 0.25])  # over- and critically damped
def test_contact_pieces_reach_the_equilibrium(gain: float) -> None:
    """Without friction the motor ends at θi + α (pushing up), at any damping."""
    params = PlantParams(gain, 1.0, 0.0, 1.0)
    plant = Plant(params)
    plant.set_input(1.0)
    state = plant.advance(300.0)
    assert abs(state.load_angle - 1.0) <= 1e-9
    assert abs(state.motor_angle - 2.0) <= 1e-9


def test_critical_damping_matches_a_neighbour() -> None:
    near = Plant(PlantParams(0.25 * (1 + 1e-9), 1.0, 0.1, 0.2))
    exact = Plant(PlantParams(0.25, 1.0, 0.1, 0.2))
    for plant in (near, exact):
        plant.set_input(3.0)
        plant.advance(7.0)
    assert abs(near.state.motor_angle - exact.state.motor_angle) <= 1e-7
    assert abs(near.state.motor_velocity - exact.state.motor_velocity) <= 1e-7


def test_breakaway_needs_more_than_the_dead_band() -> None:
    plant = Plant(PlantParams(4.0, 1.0, 2.0, 0.0))  # dead band C/K = 0.5 rad
    plant.set_input(0.5)
    assert plant.state.motor_mode is MotorMode.STUCK
    assert [e.kind for e in plant.events] == [EventKind.INPUT_CHANGE]
    plant.advance(1.0)
    plant.set_input(0.5000001)
    moving = plant.state  # (a new state: the stuck one above is not narrowed into it)
    assert moving.motor_mode is MotorMode.FORWARD
    assert [e.kind for e in plant.events[1:]] == [EventKind.INPUT_CHANGE, EventKind.BREAKAWAY]
    assert plant.events[-1].time == 1.0


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_bad_calls_leave_the_state_unchanged(bad: float) -> None:
    plant = Plant(PlantParams(4.0, 1.0, 0.5, 1.0))
    plant.set_input(5.0)
    plant.advance(1.0)
    before, events = plant.state, list(plant.events)
    with pytest.raises(ValueError, match='time must be finite'):
        plant.advance(bad)
    with pytest.raises(ValueError, match='input_angle must be finite'):
        plant.set_input(bad)
    with pytest.raises(ValueError, match='time must not go backwards'):
        plant.advance(0.5)
    assert plant.state == before
    assert plant.events == events


def test_initial_state_outside_the_gap_is_rejected() -> None:
    with pytest.raises(ValueError, match='exceeds the backlash half-width'):
        Plant(PlantParams(4.0, 1.0, 0.0, 1.0), PlantState(motor_angle=2.5, load_angle=0.0))


def test_reset_returns_to_the_initial_state() -> None:
    start = PlantState(motor_angle=3.0, load_angle=2.0)
    plant = Plant(PlantParams(4.0, 1.0, 0.5, 1.0), start)
    plant.advance(2.0)
    plant.reset()
    state = plant.state
    assert (state.time, state.motor_angle, state.load_angle) == (2.0, 3.0, 2.0)
    kinds = [e.kind for e in plant.events if e.time == 2.0]
    assert kinds == [EventKind.RESET, EventKind.BREAKAWAY, EventKind.SEPARATION]


def test_reset_fits_the_initial_state_into_a_narrowed_gap() -> None:
    plant = Plant(PlantParams(4.0, 1.0, 0.5, 1.0), PlantState(motor_angle=3.0, load_angle=2.2))
    plant.advance(1.0)
    plant.set_params(PlantParams(4.0, 1.0, 0.5, 0.25))
    plant.reset()  # θm - θo = 0.8 no longer fits: θo moves to the nearest side
    state = plant.state
    assert (state.time, state.motor_angle, state.load_angle) == (1.0, 3.0, 2.75)
    plant.reset(time=0.5)  # back to an earlier instant (a clock that went back)
    assert plant.time == 0.5 and plant.state.load_angle == 2.75


def test_parameter_change_keeps_the_state_continuous() -> None:
    plant = Plant(PlantParams(4.0, 1.0, 0.5, 1.0))
    plant.set_input(10.0)
    before = plant.advance(1.0)
    plant.set_params(PlantParams(8.0, 0.5, 1.0, 1.0))
    after = plant.state
    assert (after.motor_angle, after.motor_velocity, after.load_angle) == (
        before.motor_angle, before.motor_velocity, before.load_angle)
    plant.set_params(PlantParams(8.0, 0.5, 1.0, 0.25))  # a narrower gap moves the load
    narrowed = plant.state
    assert narrowed.motor_angle == before.motor_angle
    assert abs(narrowed.motor_angle - narrowed.load_angle) <= 0.25
    assert plant.events[-1].kind is EventKind.PARAMETER_CHANGE


def test_pop_events_drains_the_log() -> None:
    plant = Plant(PlantParams(4.0, 1.0, 2.5, 1.0))
    plant.set_input(10.0)
    plant.advance(40.0)
    events = plant.pop_events()
    assert events and plant.events == []
    assert all(a.time <= b.time for a, b in zip(events, events[1:], strict=False))
