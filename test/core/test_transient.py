"""The half cycle of eqs. (15)-(28) against the exact simulator and the printed formulas."""

from __future__ import annotations

from decimal import Decimal, getcontext
import itertools
import math

import numpy as np
import pytest

from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import EventKind, Plant, PlantState
from servo_backlash.core.theory.transient import (
    gap_crossing_time,
    half_cycle,
    half_cycle_motor_angle,
    NO_OVERSHOOT,
    OSCILLATES,
    OVERDAMPED,
    STICKS,
)

GAINS = (10.0, 4.0, 2.0, 0.6)
FRICTION_RATIOS = (0.0, 1.0, 2.5, 5.0)
PHIS = (1.05, 1.3, 2.0, 5.0, 20.0)
ALPHAS = (1.0, 0.1)
GRID = list(itertools.product(GAINS, FRICTION_RATIOS, PHIS, ALPHAS))


def params_of(gain: float, ratio: float, alpha: float, time_constant: float = 1.0) -> PlantParams:
    return PlantParams(gain, time_constant, ratio * alpha, alpha)


def start_at_peak(p: PlantParams, phi: float) -> Plant:
    """The paper's initial condition: motor peak φα at rest, load at φα - α, θi = 0."""
    alpha = p.backlash_half_width
    return Plant(p, PlantState(0.0, phi * alpha, 0.0, phi * alpha - alpha, 0.0))


def first(plant: Plant, kinds: set[EventKind]) -> list:
    return [e for e in plant.events if e.kind in kinds]


@pytest.mark.parametrize('gain, ratio, phi, alpha', GRID)
def test_half_cycle_matches_the_exact_simulation(
        gain: float, ratio: float, phi: float, alpha: float) -> None:
    p = params_of(gain, ratio, alpha)
    solution = half_cycle(p, phi)
    plant = start_at_peak(p, phi)
    plant.advance(2.0 * (solution.half_period or solution.gap_time or 0.0) + 30.0)
    extrema = first(plant, {EventKind.REVERSAL, EventKind.STICK})
    contacts = first(plant, {EventKind.CONTACT})
    if solution.outcome == STICKS:
        assert solution.gap_time is None and solution.decrement is None
        assert not contacts and plant.state.motor_angle == phi * alpha
        return
    assert solution.gap_time is not None
    assert contacts[0].time == pytest.approx(solution.gap_time, rel=1e-12)
    assert contacts[0].state.motor_velocity == pytest.approx(
        solution.contact_velocity, rel=1e-12)
    if solution.outcome == OVERDAMPED:
        assert solution.decrement is None and not extrema
        return
    assert solution.half_period is not None and solution.next_peak is not None
    assert solution.decrement is not None
    turn = extrema[0]
    assert turn.time == pytest.approx(solution.half_period, rel=1e-12)
    scale = phi * alpha
    assert abs(turn.state.motor_angle - solution.next_peak) <= 1e-12 * scale
    # Δ (eq. 28) is the signed ratio of the load's excursions: -θo3/θo0.
    measured = -turn.state.load_angle / (phi * alpha - alpha)
    assert abs(solution.decrement - measured) <= 1e-12 * phi / (phi - 1.0)
    assert (solution.outcome == NO_OVERSHOOT) == (turn.state.load_angle > 0.0)


def paper_formulas(p: PlantParams, phi: float, t2: float) -> tuple[float, float, float]:
    """(t3, θm3, Δ) from eqs. (25), (26), (28) as printed, given t2."""
    K, T, C, alpha = (p.velocity_constant, p.motor_time_constant, p.coulomb_friction,
                      p.backlash_half_width)
    D = 1.0 - math.exp(-t2 / T)  # eq. (22)
    rho = 1.0 / (2.0 * T)
    lam = math.sqrt(K / T - rho ** 2)  # eq. (24)
    t3 = (math.pi + math.atan((lam * D / rho) / (D - 2.0))) / lam  # eq. (25), in (π/2, π)/λ
    peak = phi * alpha
    theta3 = C / K - alpha + (peak - alpha - C / K) * (1.0 - D + D * D * K * T) / (
        1.0 - D / 2.0) * math.exp(-rho * t3) * math.cos(lam * t3)  # eq. (26)
    H = (1.0 - D + D * D * K * T) / (D / 2.0 - 1.0) * math.exp(-rho * t3) * math.cos(lam * t3)
    share = (C / alpha) / (K * (phi - 1.0))
    return t3, theta3, (1.0 - share) * H - share  # eq. (28)


@pytest.mark.parametrize('gain, ratio, phi, alpha', GRID)
def test_half_cycle_matches_the_printed_equations(
        gain: float, ratio: float, phi: float, alpha: float) -> None:
    p = params_of(gain, ratio, alpha)
    solution = half_cycle(p, phi)
    if solution.decrement is None:
        return
    assert solution.gap_time is not None and solution.next_peak is not None
    t3, theta3, decrement = paper_formulas(p, phi, solution.gap_time)
    assert solution.contact_time == pytest.approx(t3, rel=1e-12)
    assert abs(solution.next_peak - theta3) <= 1e-12 * phi * alpha
    assert abs(solution.decrement - decrement) <= 1e-12 * phi / (phi - 1.0)
    # Eq. 28's middle form (|θm3| - α)/(φα - α) wherever θm3 < 0.
    if theta3 < 0.0:
        assert solution.decrement == pytest.approx(
            (abs(theta3) - alpha) / (phi * alpha - alpha), rel=1e-11, abs=1e-12)


def _decimal_gap_root(k: float, alpha: float, T: float, guess: float) -> Decimal:
    """The root of eq. (21), k(t - T(1 - e^{-t/T})) = 2α, by Newton's method in 50 digits."""
    getcontext().prec = 50
    t, kd, td, two_alpha = Decimal(guess), Decimal(k), Decimal(T), 2 * Decimal(alpha)
    for _ in range(60):
        decay = (-t / td).exp()
        step = (kd * (t - td * (1 - decay)) - two_alpha) / (kd * (1 - decay))
        t -= step
        if abs(step) < Decimal(10) ** -45:
            break
    return t


@pytest.mark.parametrize('k, alpha, T', [(1e-3, 1.0, 1.0), (0.5, 1.0, 1.0), (7.0, 0.1, 0.3),
                                         (1e4, 1.0, 1.0), (90.0, 2.0, 5.0), (1e8, 1.0, 1.0)])
def test_gap_crossing_time_is_the_root_of_eq_21_to_rounding(
        k: float, alpha: float, T: float) -> None:
    t2 = gap_crossing_time(k, alpha, T)
    exact = _decimal_gap_root(k, alpha, T, t2)
    assert abs(Decimal(t2) - exact) <= 2 * Decimal(math.ulp(t2))


@pytest.mark.parametrize('gain, ratio, phi', [(10.0, 0.0, 2.0), (4.0, 2.5, 5.0), (2.0, 4.0, 5.0),
                                              (10.0, 1.0, 1.2)])
def test_traced_half_cycle_is_the_corrected_eq_23(gain: float, ratio: float, phi: float) -> None:
    p = params_of(gain, ratio, 1.0)
    solution = half_cycle(p, phi)
    assert solution.half_period is not None
    times = np.linspace(0.0, solution.half_period, 401)
    traced = half_cycle_motor_angle(solution, times)
    plant = start_at_peak(p, phi)
    simulated = []
    for t in times:
        plant.advance(float(t))
        simulated.append(plant.state.motor_angle)
    assert np.max(np.abs(traced - np.asarray(simulated))) <= 1e-12 * phi


def test_printed_eq_23_misses_the_initial_velocity() -> None:
    # Eq. (23) as printed has the sine coefficient ρ·u0/λ: it starts the contact phase at rest,
    # while the motor arrives with θm'(t2) = -kD. The corrected form starts with that slope.
    p = params_of(10.0, 1.0, 1.0)
    solution = half_cycle(p, 2.0)
    assert solution.contact_velocity is not None and solution.gap_time is not None
    K, C, alpha = p.velocity_constant, p.coulomb_friction, p.backlash_half_width
    rho, lam = 0.5, math.sqrt(K - 0.25)
    t2, u0 = solution.gap_time, solution.drive_excess / K
    t1 = np.linspace(0.0, 0.5, 51)
    printed = C / K - alpha + u0 * np.exp(-rho * t1) * (
        np.cos(lam * t1) + rho / lam * np.sin(lam * t1))
    corrected = half_cycle_motor_angle(solution, t2 + t1)
    plant = start_at_peak(p, 2.0)
    simulated = []
    for t in t2 + t1:
        plant.advance(float(t))
        simulated.append(plant.state.motor_angle)
    assert np.max(np.abs(corrected - simulated)) <= 1e-12 * 2.0
    assert np.max(np.abs(printed - simulated)) > 0.1
    h = 1e-7
    slope = (half_cycle_motor_angle(solution, np.array([t2 + h]))[0]
             - half_cycle_motor_angle(solution, np.array([t2]))[0]) / h
    assert slope == pytest.approx(solution.contact_velocity, rel=1e-5)


@pytest.mark.parametrize('gain, friction, alpha', [(10.0, 3.0, 1.0), (4.0, 2.5, 0.5),
                                                   (2.0, 4.0, 2.0)])
def test_sticks_exactly_when_drive_does_not_exceed_friction(
        gain: float, friction: float, alpha: float) -> None:
    p = PlantParams(gain, 1.0, friction, alpha)
    threshold = 1.0 + friction / (gain * alpha)  # K(φα - α) = C
    assert half_cycle(p, threshold * (1 - 1e-12)).outcome == STICKS
    assert half_cycle(p, threshold * (1 + 1e-9)).outcome != STICKS


@pytest.mark.parametrize('gain, time_constant', [(0.25, 1.0), (0.1, 2.0), (1.0, 0.25)])
def test_overdamped_when_4_k_tm_at_most_one(gain: float, time_constant: float) -> None:
    p = PlantParams(gain, time_constant, 0.0, 1.0)
    solution = half_cycle(p, 3.0)
    assert solution.outcome == OVERDAMPED
    assert solution.gap_time is not None and solution.half_period is None
    plant = start_at_peak(p, 3.0)
    plant.advance(500.0)
    assert first(plant, {EventKind.CONTACT})[0].time == pytest.approx(solution.gap_time, rel=1e-12)
    assert not first(plant, {EventKind.REVERSAL, EventKind.STICK})  # no next extremum


def test_outcomes_for_friction_levels() -> None:
    p = params_of(2.0, 4.0, 1.0)
    assert half_cycle(p, 2.0).outcome == STICKS
    assert half_cycle(p, 5.0).outcome == NO_OVERSHOOT
    assert half_cycle(p, 20.0).outcome == OSCILLATES


@pytest.mark.parametrize('phi, alpha', [(1.0, 1.0), (0.5, 1.0), (math.inf, 1.0), (2.0, 0.0)])
def test_bad_arguments_are_rejected(phi: float, alpha: float) -> None:
    with pytest.raises(ValueError, match='phi|alpha'):
        half_cycle(PlantParams(10.0, 1.0, 0.0, alpha), phi)


def test_fig10_claim_friction_lowers_decrement_and_lengthens_half_period() -> None:
    # Fig. 10: more friction gives smaller Δ (mostly at small amplitude) and a slightly longer
    # T/2. Over amplitudes where every C/α of the figure still gives a next peak.
    excess = np.geomspace(0.8, 20.0, 40)
    ratios = (0.0, 1.0, 3.0, 5.0)
    decrement = np.empty((len(ratios), excess.size))
    half_period = np.empty_like(decrement)
    for i, ratio in enumerate(ratios):
        for j, x in enumerate(excess):
            s = half_cycle(params_of(10.0, ratio, 1.0), 1.0 + float(x))
            assert s.decrement is not None and s.half_period is not None
            decrement[i, j], half_period[i, j] = s.decrement, s.half_period
    assert np.all(np.diff(decrement, axis=0) < 0.0)
    assert np.all(np.diff(half_period, axis=0) > 0.0)
    # The friction effect on Δ fades as the amplitude grows ...
    effect = decrement[0] - decrement[-1]
    assert np.all(np.diff(effect) < 0.0)
    # ... and T/2 grows by a smaller fraction than Δ falls ("slightly").
    assert np.all(half_period[-1] / half_period[0] - 1.0 < effect / decrement[0])
