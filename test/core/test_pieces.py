"""Pieces: the lazy contact location never lies; the in-place sampling equals the formulas."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from servo_backlash.core.params import PlantParams
from servo_backlash.core.pieces import CONTACT, ContactPiece, GapPiece, Piece, StuckPiece
from servo_backlash.core.plant import Plant, PlantState

POSITIVE = st.floats(1e-3, 1e3)


@settings(max_examples=400, deadline=None)
@given(direction=st.sampled_from([1, -1]), time_constant=POSITIVE,
       speed=st.floats(0.0, 1e3), terminal=st.floats(-1e3, 1e3),
       distance=st.floats(0.0, 10.0), t0=st.floats(-1e3, 1e3),
       fraction=st.floats(0.0, 3.0))
def test_has_event_by_equals_the_located_event(
        direction: int, time_constant: float, speed: float, terminal: float, distance: float,
        t0: float, fraction: float) -> None:
    def piece() -> GapPiece:
        return GapPiece(t0, 0.0, direction * speed, direction, time_constant=time_constant,
                        terminal_velocity=terminal, contact_distance=distance)

    located = piece().event_time
    scale = located - t0 if math.isfinite(located) and located > t0 else time_constant
    for horizon in (t0 + fraction * scale, located, math.nextafter(located, -math.inf)):
        if not math.isfinite(horizon):
            continue
        assert piece().has_event_by(horizon) == (located <= horizon), (horizon, located)


def test_a_contact_far_ahead_is_not_located_before_it_is_due() -> None:
    piece = GapPiece(0.0, 0.0, 1.0, 1, time_constant=1.0, terminal_velocity=1.0,
                     contact_distance=1.5)
    assert not piece.has_event_by(0.01)
    assert '_located' not in piece.__dict__
    assert piece.has_event_by(10.0) and piece.event_kind == CONTACT
    assert abs(piece.event_time - 1.5) < 1e-15  # unit speed from the start: travel = τ


@pytest.mark.parametrize('piece', [
    ContactPiece(0.2, 3.0, 0.5, 1, velocity_constant=4.0, time_constant=1.0, equilibrium=10.0),
    ContactPiece(0.2, 3.0, -0.5, -1, velocity_constant=100.0, time_constant=0.3,
                 equilibrium=-1.0),
    ContactPiece(0.2, 3.0, 0.5, 1, velocity_constant=0.2, time_constant=1.0, equilibrium=1.0),
    GapPiece(0.0, 1.0, 0.3, 1, time_constant=1.0, terminal_velocity=5.0, contact_distance=2.0),
    GapPiece(0.0, 1.0, -3.0, -1, time_constant=0.5, terminal_velocity=5.0,
             contact_distance=2.0),
    StuckPiece(0.0, 2.0, 0.0, 0),
], ids=['under', 'fast', 'over', 'gap', 'gap-braking', 'stuck'])
@pytest.mark.parametrize(('first', 'last', 'origin'), [
    (1234, 39000, 1.2), (10, 300, 0.0095), (5, 40001, 0.0), (0, 100, 0.0)])
def test_fill_on_a_grid_equals_evaluate(
        piece: Piece, first: int, last: int, origin: float) -> None:
    """The in-place sampling (sinusoids by blocks on a uniform grid) agrees with the direct
    formulas to rounding: 1e-14 of the amplitude."""
    tau = np.arange(40_001, dtype=float)[first:last] / 1000.0 - origin
    theta, omega = np.empty(tau.size), np.empty(tau.size)
    piece.fill(tau, theta, omega, uniform=True)
    expected_theta, expected_omega = piece.evaluate(tau)
    centre = getattr(piece, 'equilibrium', piece.theta0)
    for got, want, about in ((theta, expected_theta, centre), (omega, expected_omega, 0.0)):
        amplitude = float(np.max(np.abs(np.asarray(want) - about))) + 1e-300
        assert float(np.max(np.abs(got - want))) <= 1e-14 * amplitude + 1e-15 * abs(about)


def test_sample_into_equals_sample() -> None:
    plant = Plant(PlantParams(4.0, 1.0, 0.0, 1.0), PlantState())
    plant.set_input(10.0)
    plant.advance(1.3)
    times = np.arange(1300, 1300 + int(1000 * (plant.next_event_time - 1.3)), dtype=float)
    times /= 1000.0
    columns = motor, velocity, load = [np.empty(times.size) for _ in range(3)]
    plant.sample_into(times, motor, velocity, load, uniform=True)
    for got, want in zip(columns, plant.sample(times), strict=True):
        assert np.max(np.abs(got - want)) <= 1e-13


def test_fill_far_from_the_piece_start_keeps_to_the_rounding_of_the_grid() -> None:
    """A lightly damped piece sampled 1000 s after its start: ``evaluate`` itself rounds λτ
    to λ·ulp(τ), which bounds the difference (fill steps each sample to its own time)."""
    piece = ContactPiece(0.0, 3.0, 0.5, 1, velocity_constant=100.0, time_constant=50.0,
                         equilibrium=1.0)
    tau = np.arange(1_000_000, 1_040_001, dtype=float) / 1000.0
    theta, omega = np.empty(tau.size), np.empty(tau.size)
    piece.fill(tau, theta, omega, uniform=True)
    expected_theta, expected_omega = piece.evaluate(tau)
    lam = math.sqrt(4.0 * 100.0 * 50.0 - 1.0) / (2.0 * 50.0)
    bound = 8.0 * lam * math.ulp(float(tau[-1]))
    for got, want, about in ((theta, expected_theta, 1.0), (omega, expected_omega, 0.0)):
        amplitude = float(np.max(np.abs(np.asarray(want) - about)))
        assert float(np.max(np.abs(got - want))) <= bound * amplitude + 1e-15 * abs(about)


@pytest.mark.parametrize('time_constant', [
    math.nextafter(5.0, 0.0), 5.0 * (1 - 1e-15), 5.0 * (1 - 1e-14),  # barely overdamped
    math.nextafter(5.0, 10.0), 5.0 * (1 + 1e-14),                     # barely underdamped
])
def test_contact_near_critical_damping_equals_the_critical_solution(
        time_constant: float) -> None:
    """K*T_m = 1/4 (1 ± δ) differs from critical damping by O(δ·(ρτ)²) only; the overdamped
    formula once lost log10(1/(μτ)) digits there (5e-9 at δ = 1 ulp)."""
    gain = 0.05  # 4*K*T = 1 at T = 5 s
    pieces = [ContactPiece(0.0, 1.0, -0.3, -1, velocity_constant=gain, time_constant=tc,
                           equilibrium=0.25) for tc in (time_constant, 5.0)]
    assert pieces[1]._terms[4] == 0.0  # 4*K*T_m - 1: exactly critical
    tau = np.linspace(0.0, 40.0, 401)
    for evaluate in (lambda p: p.evaluate(tau),
                     lambda p: tuple(np.array([p.evaluate(float(t))[k] for t in tau])
                                     for k in (0, 1))):
        (theta, omega), (theta_c, omega_c) = (evaluate(p) for p in pieces)
        assert float(np.max(np.abs(theta - theta_c))) <= 1e-12
        assert float(np.max(np.abs(omega - omega_c))) <= 1e-12
