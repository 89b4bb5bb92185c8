"""Describing functions (eqs. 5-13): G_B against python-control, the closed-loop peak, and the
DF limit cycles with their stability."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from scipy.optimize import fsolve, minimize_scalar

from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.theory.describing import (
    backlash_describing_function,
    backlash_describing_function_slope,
    closed_loop_magnitude,
    closed_loop_response,
    coulomb_describing_function,
    describing_limit_cycles,
    inverse_motor_response,
    resonance_peak,
)

WORKED = PlantParams(10.0, 1.0, 0.0, 1.0)  # the paper's K = 10, T_m = 1, C = 0, α = 1

# n over (0, 1), with points crowding both ends (where the closed forms cancel).
N_GRID = np.unique(np.concatenate([
    np.linspace(1e-6, 1.0 - 1e-6, 2001), 10.0 ** -np.arange(3.0, 10.0),
    1.0 - 10.0 ** -np.arange(3.0, 10.0)]))


def with_friction(ratio: float, base: PlantParams = WORKED) -> PlantParams:
    return PlantParams(base.velocity_constant, base.motor_time_constant,
                       ratio * base.backlash_half_width, base.backlash_half_width)


@pytest.mark.parametrize('alpha', [1.0, 0.05, 3.0])
def test_backlash_df_matches_python_control(alpha: float) -> None:
    oracle = control.friction_backlash_nonlinearity(2.0 * alpha)  # takes the total width
    worst = max(
        abs(oracle.describing_function(alpha / n) - backlash_describing_function(float(n)))
        for n in N_GRID)
    assert worst <= 1e-12


def test_backlash_df_limits_and_slope() -> None:
    assert backlash_describing_function(0.0) == pytest.approx(1.0, abs=1e-15)
    assert backlash_describing_function(1.0) == 0.0
    for n in (0.02, 0.3, 0.5, 0.77, 0.995, 0.9999):
        h = 1e-6 * min(n, 1.0 - n)
        numeric = (backlash_describing_function(n + h)
                   - backlash_describing_function(n - h)) / (2.0 * h)
        assert abs(backlash_describing_function_slope(n) - numeric) <= 1e-6 * (1 + abs(numeric))


@pytest.mark.parametrize('n', [-0.1, 1.5, math.nan])
def test_backlash_df_rejects_n_outside_0_1(n: float) -> None:
    with pytest.raises(ValueError, match='must be in'):
        backlash_describing_function(n)


@pytest.mark.parametrize('friction, velocity_amplitude', [(1.0, 1.0), (3.0, 0.2), (0.5, 7.0)])
def test_coulomb_df_is_the_fundamental_of_the_relay(
        friction: float, velocity_amplitude: float) -> None:
    # F = C sgn(θm') for θm' = V cos(ωt): fundamental amplitude over V (eq. 5).
    phase = (np.arange(200000) + 0.5) / 200000 * 2.0 * math.pi
    fundamental = 2.0 * np.mean(friction * np.sign(np.cos(phase)) * np.cos(phase))
    assert coulomb_describing_function(velocity_amplitude, friction) == pytest.approx(
        fundamental / velocity_amplitude, rel=1e-8)


@pytest.mark.parametrize('ratio', [0.0, 3.0, 5.0])
@pytest.mark.parametrize('n', [0.1, 0.5, 0.9])
@pytest.mark.parametrize('omega', [0.3, 1.7, 4.0])
def test_motor_df_is_the_motor_with_coulomb_as_viscous_friction(
        ratio: float, n: float, omega: float) -> None:
    p = with_friction(ratio)
    amplitude = p.backlash_half_width / n
    viscous = coulomb_describing_function(amplitude * omega, p.coulomb_friction) if ratio else 0
    # T_m s² + (1 + G_c) s at s = jω, over K  (eq. 9 with eq. 5)
    s = 1j * omega
    expected = (p.motor_time_constant * s * s + (1.0 + viscous) * s) / p.velocity_constant
    assert inverse_motor_response(omega, n, p) == pytest.approx(expected, rel=1e-14)
    if ratio == 0.0:
        plant = control.tf([p.velocity_constant], [p.motor_time_constant, 1.0, 0.0])
        assert 1.0 / inverse_motor_response(omega, n, p) == pytest.approx(plant(s), rel=1e-13)


@pytest.mark.parametrize('n', [0.1, 0.45, 0.9])
def test_closed_loop_is_unity_feedback_of_g_gb(n: float) -> None:
    g_b = backlash_describing_function(n)
    plant = control.tf([10.0], [1.0, 1.0, 0.0])
    for omega in (0.2, 1.0, 2.5, 6.0):
        forward = complex(plant(1j * omega)) * g_b
        assert closed_loop_response(omega, n, WORKED) == pytest.approx(
            forward / (1.0 + forward), rel=1e-12)


def _brute_force_peak(n: float, p: PlantParams) -> tuple[float, float]:
    omegas = np.linspace(0.0, 8.0, 8001)
    mags = np.array([closed_loop_magnitude(float(w), n, p) for w in omegas])
    best = int(np.argmax(mags))
    if best == 0:
        return float(mags[0]), 0.0
    result = minimize_scalar(
        lambda w: -closed_loop_magnitude(w, n, p), bounds=(omegas[best - 1], omegas[best + 1]),
        method='bounded', options={'xatol': 1e-12})
    return -float(result.fun), float(result.x)


@pytest.mark.parametrize('ratio', [0.0, 3.0, 5.0])
@pytest.mark.parametrize('n', [0.05, 0.2, 0.5, 0.75, 0.9, 0.99])
def test_resonance_peak_is_the_maximum_over_omega(ratio: float, n: float) -> None:
    p = with_friction(ratio)
    peak = resonance_peak(n, p)
    magnitude, omega = _brute_force_peak(n, p)
    assert peak.peak_magnitude == pytest.approx(magnitude, rel=1e-11)
    assert peak.peak_frequency == pytest.approx(omega, abs=1e-6)
    assert closed_loop_magnitude(peak.peak_frequency, n, p) == pytest.approx(
        peak.peak_magnitude, rel=1e-14)
    # No ω beats it, not even next to it.
    for delta in (1e-7, 1e-4, 1e-2):
        for w in (peak.peak_frequency + delta, max(peak.peak_frequency - delta, 0.0)):
            assert closed_loop_magnitude(w, n, p) <= peak.peak_magnitude * (1 + 1e-15)


def test_peak_is_unbounded_on_the_df_limit_cycle() -> None:
    cycle = describing_limit_cycles(WORKED).cycles[0]
    assert resonance_peak(cycle.normalised_backlash, WORKED).peak_magnitude > 1e9


def test_fig7_claim_friction_keeps_the_peak_finite_and_flatter() -> None:
    # Fig. 7(a): with C/α = 3 or 5 the peak M stays finite and varies less with n than C = 0.
    cycle_n = [c.normalised_backlash for c in describing_limit_cycles(WORKED).cycles]
    ns = np.union1d(np.linspace(0.02, 0.98, 97), cycle_n)
    spread = {}
    for ratio in (0.0, 3.0, 5.0):
        peaks = [resonance_peak(float(n), with_friction(ratio)).peak_magnitude for n in ns]
        if ratio:
            assert all(math.isfinite(m) for m in peaks)
        spread[ratio] = max(peaks) - min(peaks)
    assert spread[0.0] > 1e6  # unbounded near the DF limit cycle
    assert spread[3.0] < spread[0.0] / 1e4
    assert spread[5.0] < spread[0.0] / 1e4


def _residual(n: float, omega: float, p: PlantParams) -> complex:
    return inverse_motor_response(omega, n, p) + backlash_describing_function(n)


def test_df_limit_cycles_of_the_worked_case() -> None:
    cycles = describing_limit_cycles(WORKED).cycles
    assert len(cycles) == 2
    main, low = cycles
    assert 0.25 < main.normalised_backlash < 0.35  # the paper: "n = .3"
    assert main.stable
    assert 0.98 < low.normalised_backlash < 1.0 and low.frequency < 0.5
    assert not low.stable
    for cycle in cycles:
        assert abs(_residual(cycle.normalised_backlash, cycle.frequency, WORKED)) < 1e-14
        assert cycle.motor_amplitude == pytest.approx(1.0 / cycle.normalised_backlash, rel=1e-15)

        # An independent 2-D solve of the two real equations from a nearby start.
        def equations(x: np.ndarray) -> list[float]:
            r = _residual(float(x[0]), float(x[1]), WORKED)
            return [r.real, r.imag]

        start = [cycle.normalised_backlash * (1 - 1e-3), cycle.frequency * (1 + 1e-3)]
        n_ref, omega_ref = fsolve(equations, start, xtol=1e-13)
        assert abs(cycle.normalised_backlash - n_ref) < 1e-9
        assert abs(cycle.frequency - omega_ref) < 1e-9 * (1 + omega_ref)


def test_df_limit_cycles_agree_with_python_control() -> None:
    plant = control.tf([10.0], [1.0, 1.0, 0.0])
    backlash = control.friction_backlash_nonlinearity(2.0)

    def residual(amplitude: float, omega: float) -> complex:
        return complex(1 + plant(1j * omega) * backlash.describing_function(amplitude))

    amplitudes = np.concatenate([np.linspace(1.0005, 1.05, 100), np.linspace(1.06, 10.0, 100)])
    response = control.describing_function_response(
        plant, backlash, amplitudes, omega=np.geomspace(0.01, 10.0, 1000))
    theirs = sorted(response.intersections, key=lambda x: -x[0])  # by falling amplitude
    ours = describing_limit_cycles(WORKED).cycles
    assert len(theirs) == len(ours) == 2
    for cycle, (amplitude, omega) in zip(ours, theirs, strict=True):
        a0, w0 = cycle.motor_amplitude, cycle.frequency
        their_residual = abs(residual(amplitude, omega))
        assert abs(residual(a0, w0)) < 1e-13 < their_residual
        # Their accuracy: the residual minimize() stopped at, over the smallest singular value
        # of the Jacobian of (Re, Im) of the residual with respect to (A, ω) at the root.
        h = 1e-7
        columns = [(residual(a0 + h * a0, w0) - residual(a0 - h * a0, w0)) / (2 * h * a0),
                   (residual(a0, w0 + h * w0) - residual(a0, w0 - h * w0)) / (2 * h * w0)]
        jacobian = np.array([[c.real for c in columns], [c.imag for c in columns]])
        accuracy = their_residual / np.linalg.svd(jacobian, compute_uv=False)[-1]
        assert math.hypot(amplitude - a0, omega - w0) <= 3.0 * accuracy
        assert amplitude == pytest.approx(a0, rel=1e-3) and omega == pytest.approx(w0, rel=1e-3)


def _dominant_root(n: float, omega: float, p: PlantParams) -> complex:
    """Root near jω of T_m s² + s + K·G_B(n) (the quasi-linear loop at amplitude α/n, C = 0)."""
    g_b = backlash_describing_function(n)
    roots = np.roots([p.motor_time_constant, 1.0, p.velocity_constant * g_b])
    return complex(min(roots, key=lambda r: abs(r - 1j * omega)))


def test_stability_by_perturbing_the_amplitude() -> None:
    # A larger amplitude (smaller n) must move the root left for a stable cycle, right if not.
    for cycle in describing_limit_cycles(WORKED).cycles:
        n = cycle.normalised_backlash
        assert abs(_dominant_root(n, cycle.frequency, WORKED).real) < 1e-12
        larger = _dominant_root(n / (1 + 1e-4), cycle.frequency, WORKED).real
        smaller = _dominant_root(n * (1 + 1e-4), cycle.frequency, WORKED).real
        if cycle.stable:
            assert larger < 0.0 < smaller
        else:
            assert smaller < 0.0 < larger


@pytest.mark.parametrize('ratio', [3.0, 5.0])
def test_friction_removes_the_df_limit_cycle(ratio: float) -> None:
    prediction = describing_limit_cycles(with_friction(ratio))
    assert prediction.none and prediction.cycles == ()


@pytest.mark.parametrize('alpha', [0.01, 1.0, 50.0])
def test_df_prediction_scales_with_alpha(alpha: float) -> None:
    # With C/α fixed, n and ω do not depend on α (B = (C/α)·n).
    base = describing_limit_cycles(with_friction(1.0)).cycles
    scaled = describing_limit_cycles(PlantParams(10.0, 1.0, alpha, alpha)).cycles
    assert len(base) == len(scaled) == 2
    for a, b in zip(base, scaled, strict=True):
        assert b.normalised_backlash == pytest.approx(a.normalised_backlash, rel=1e-12)
        assert b.frequency == pytest.approx(a.frequency, rel=1e-12)
        assert b.motor_amplitude == pytest.approx(alpha * a.motor_amplitude, rel=1e-12)


def test_zero_backlash_is_rejected() -> None:
    p = PlantParams(10.0, 1.0, 1.0, 0.0)
    with pytest.raises(ValueError, match='alpha.*> 0'):
        describing_limit_cycles(p)
    with pytest.raises(ValueError, match='alpha.*> 0'):
        resonance_peak(0.3, p)
