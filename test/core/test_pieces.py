"""The numpy sampler (pieces.py) against the scalar closed forms at each sample's own time."""

from __future__ import annotations

import math

import numpy as np
import pytest

from servo_backlash.core.model import closed_form as cf
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.pieces import contact_arrays, fill_contact, fill_gap
from servo_backlash.core.model.plant import Plant, PlantState

Arrays = tuple[np.ndarray, np.ndarray]
# contact: θ0, ω0, K, T_m, θ*; gap: θ0, ω0, T_m, w∞
CONTACTS = {
    'under': (3.0, 0.5, 4.0, 1.0, 10.0),
    'fast': (3.0, -0.5, 100.0, 0.3, -1.0),
    'over': (3.0, 0.5, 0.2, 1.0, 1.0),
    'critical': (3.0, 0.5, 0.25, 1.0, 1.0),
}
GAPS = {'gap': (1.0, 0.3, 1.0, 5.0), 'gap-braking': (1.0, -3.0, 0.5, 5.0)}


def fill(name: str, times: np.ndarray, t0: float, uniform: bool) -> Arrays:
    theta, omega = np.empty(times.size), np.empty(times.size)
    if name in GAPS:
        theta0, omega0, time_constant, terminal = GAPS[name]
        fill_gap(times, t0, theta0, omega0, time_constant, terminal, theta, omega,
                 np.empty(times.size))
    else:
        theta0, omega0, gain, time_constant, equilibrium = CONTACTS[name]
        fill_contact(times, t0, theta0, omega0, gain, time_constant, equilibrium, uniform,
                     theta, omega)
    return theta, omega


def scalar_contact(tau: np.ndarray, theta0: float, omega0: float, gain: float,
                   time_constant: float, equilibrium: float) -> Arrays:
    pairs = [cf.contact_state(theta0, omega0, gain, time_constant, equilibrium, t)
             for t in tau.tolist()]
    return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])


def scalar(name: str, times: np.ndarray, t0: float) -> Arrays:
    """The judge: closed_form's scalar solution at each sample's own time."""
    if name in CONTACTS:
        return scalar_contact(times - t0, *CONTACTS[name])
    pairs = [cf.gap_state(*GAPS[name], t - t0) for t in times.tolist()]
    return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])


@pytest.mark.parametrize('name', [*CONTACTS, *GAPS])
@pytest.mark.parametrize('uniform', [True, False])
@pytest.mark.parametrize(('first', 'last', 't0'), [
    (1234, 39000, 1.2), (10, 300, 0.0095), (5, 40001, 0.0), (0, 100, 0.0), (0, 130, 0.0)])
def test_fill_equals_the_scalar_closed_form(
        name: str, uniform: bool, first: int, last: int, t0: float) -> None:
    """By anchors (a uniform grid of two blocks or more, underdamped contact) or array by
    array, the samples agree with the scalar formulas to rounding: 1e-14 of the amplitude."""
    times = np.arange(40_001, dtype=float)[first:last] / 1000.0
    got, want = fill(name, times, t0, uniform), scalar(name, times, t0)
    centre = CONTACTS[name][4] if name in CONTACTS else GAPS[name][0]
    for g, w, about in ((got[0], want[0], centre), (got[1], want[1], 0.0)):
        amplitude = float(np.max(np.abs(w - about))) + 1e-300
        assert float(np.max(np.abs(g - w))) <= 1e-14 * amplitude + 1e-15 * abs(about)


def test_fill_far_from_the_piece_start_keeps_to_the_rounding_of_the_grid(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A lightly damped piece sampled 1000 s after its start: the scalar form itself rounds
    λτ to λ·ulp(τ), which bounds the difference (each sample is stepped to its own time)."""
    monkeypatch.setitem(CONTACTS, 'slow', (3.0, 0.5, 100.0, 50.0, 1.0))
    times = np.arange(1_000_000, 1_040_001, dtype=float) / 1000.0
    got, want = fill('slow', times, 0.0, True), scalar('slow', times, 0.0)
    lam = math.sqrt(4.0 * 100.0 * 50.0 - 1.0) / (2.0 * 50.0)
    bound = 8.0 * lam * math.ulp(float(times[-1]))
    for g, w, about in ((got[0], want[0], 1.0), (got[1], want[1], 0.0)):
        amplitude = float(np.max(np.abs(w - about)))
        assert float(np.max(np.abs(g - w))) <= bound * amplitude + 1e-15 * abs(about)


@pytest.mark.parametrize('uniform', [True, False])
def test_sample_into_equals_the_state_at_each_time(uniform: bool) -> None:
    plant = Plant(PlantParams(4.0, 1.0, 0.0, 1.0), PlantState())
    plant.set_input(10.0)
    plant.advance(1.3)
    times = np.arange(1300, 1300 + int(1000 * (plant.next_event_time - 1.3)), dtype=float)
    times /= 1000.0
    columns = motor, velocity, load = [np.empty(times.size) for _ in range(3)]
    plant.sample_into(times, motor, velocity, load, uniform=uniform)
    states = [plant.state_at(t) for t in times.tolist()]
    for got, name in zip(columns, ('motor_angle', 'motor_velocity', 'load_angle'), strict=True):
        want = np.array([getattr(s, name) for s in states])
        assert np.max(np.abs(got - want)) <= 1e-13


@pytest.mark.parametrize('time_constant', [
    math.nextafter(5.0, 0.0), 5.0 * (1 - 1e-15), 5.0 * (1 - 1e-14),  # barely overdamped
    math.nextafter(5.0, 10.0), 5.0 * (1 + 1e-14),                     # barely underdamped
])
def test_contact_near_critical_damping_equals_the_critical_solution(
        time_constant: float) -> None:
    """K*T_m = 1/4 (1 ± δ) differs from critical damping by O(δ·(ρτ)²) only; the difference
    of the overdamped exponentials alone would lose log10(1/(μτ)) digits there (5e-9 at
    δ = 1 ulp)."""
    gain = 0.05  # 4*K*T = 1 at T = 5 s
    assert cf.contact_terms(1.0, -0.3, gain, 5.0, 0.25)[4] == 0.0  # exactly critical
    tau = np.linspace(0.0, 40.0, 401)
    for judge in (False, True):
        (theta, omega), (theta_c, omega_c) = (
            scalar_contact(tau, 1.0, -0.3, gain, tc, 0.25) if judge
            else contact_arrays(tau, 1.0, -0.3, gain, tc, 0.25)
            for tc in (time_constant, 5.0))
        assert float(np.max(np.abs(theta - theta_c))) <= 1e-12
        assert float(np.max(np.abs(omega - omega_c))) <= 1e-12
