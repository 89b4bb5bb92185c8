"""Describing-function analysis of the servo (eqs. 5-13, Figs. 5-7 of the paper).

The motor angle is assumed sinusoidal, θm = θ̂m·sin(ωt). Backlash is replaced by its describing
function G_B(n), n = α/θ̂m (eqs. 6-8, Nichols), Coulomb friction by an amplitude-dependent viscous
term (eq. 5), which turns the motor into G(jω, θ̂m) (eq. 9, B = C/θ̂m = (C/α)·n). The closed loop
is eq. (12); its peak M(n) over ω, the frequency ω_r(n) of that peak, and the describing-function
limit cycles (1/G + G_B = 0) are computed here.

All frequencies are in rad/s, angles in rad, and the loop is normalised as in the paper: every
torque in velocity units (viscous friction = 1).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.theory.roots import refine_root, sign_change_brackets

__all__ = [
    'backlash_describing_function', 'backlash_describing_function_slope',
    'coulomb_describing_function', 'inverse_motor_response',
    'closed_loop_response', 'closed_loop_magnitude', 'ResonancePeak', 'resonance_peak',
    'DescribingLimitCycle', 'DescribingPrediction', 'describing_limit_cycles',
    'require_backlash',
]

# Near n = 1 the closed form of β cancels; there β = (8/π)∫_0^ε √(u(1-u)) du, ε = 1 - n,
# is summed from the binomial series of √(1-u) (coefficients c_k, integrated term by term).
_BETA_SERIES_LIMIT = 0.01
_SQRT_BINOMIAL = (1.0, -0.5, -0.125, -0.0625, -0.0390625, -0.02734375, -0.0205078125)


def require_backlash(params: PlantParams) -> float:
    """α [rad] of ``params``; ValueError if it is 0 (the DF analyses need n = α/θ̂m)."""
    alpha = params.backlash_half_width
    if alpha <= 0.0:
        raise ValueError(
            'the describing-function analysis needs backlash_half_width (alpha) > 0: '
            'with alpha = 0 the normalised amplitude n = alpha/amplitude is degenerate')
    return alpha


def _check_n(n: float) -> float:
    if not 0.0 <= n <= 1.0:
        raise ValueError(f'normalised backlash n = alpha/amplitude must be in [0, 1], got {n!r}')
    return float(n)


def _beta(n: float) -> float:
    """β(n) of eq. (7), the in-phase part of G_B."""
    if n >= 1.0:
        return 0.0
    epsilon = 1.0 - n
    if epsilon < _BETA_SERIES_LIMIT:
        total = sum(c * epsilon ** k / (k + 1.5) for k, c in enumerate(_SQRT_BINOMIAL))
        return 8.0 / math.pi * epsilon ** 1.5 * total
    root = math.sqrt(n * epsilon)
    return (math.acos(2.0 * n - 1.0) + 2.0 * (1.0 - 2.0 * n) * root) / math.pi


def _gamma(n: float) -> float:
    """γ(n) of eq. (8), minus the quadrature part of G_B."""
    return 4.0 * n * (1.0 - n) / math.pi


def backlash_describing_function(n: float) -> complex:
    """G_B(n) = β - jγ (eqs. 6-8) [-] of friction-dominated backlash, n = α/θ̂m in [0, 1].

    G_B(0) = 1 (no backlash felt), G_B(1) = 0 (the motor never leaves the gap).
    """
    n = _check_n(n)
    return complex(_beta(n), -_gamma(n))


def backlash_describing_function_slope(n: float) -> complex:
    """dG_B/dn = β'(n) - jγ'(n) [-], with β' = -8√(n(1-n))/π and γ' = 4(1 - 2n)/π."""
    n = _check_n(n)
    return complex(-8.0 * math.sqrt(n * (1.0 - n)) / math.pi, -4.0 * (1.0 - 2.0 * n) / math.pi)


def coulomb_describing_function(velocity_amplitude: float, coulomb_friction: float) -> float:
    """G_c = 4C/(π·|θ̂m'|) (eq. 5) [-]: Coulomb friction seen as a viscous gain on the velocity.

    Args:
        velocity_amplitude: amplitude of θm' [rad/s], > 0.
        coulomb_friction: C [rad/s].
    """
    if not velocity_amplitude > 0.0:
        raise ValueError(f'velocity amplitude must be > 0, got {velocity_amplitude!r}')
    return 4.0 * coulomb_friction / (math.pi * velocity_amplitude)


def inverse_motor_response(omega: float, n: float, params: PlantParams) -> complex:
    """1/G(jω, θ̂m) of eq. (9) [-]: (jω(jωT_m + 1) + j·4B/π)/K with B = C/θ̂m = (C/α)·n.

    Args:
        omega: ω [rad/s], >= 0.
        n: α/θ̂m [-]; with C = 0 the result does not depend on it (and α may be 0).
    """
    bias = 0.0
    if params.coulomb_friction > 0.0:
        require_backlash(params)
        bias = 4.0 * params.friction_ratio * n / math.pi
    real = -params.motor_time_constant * omega * omega
    return complex(real, omega + bias) / params.velocity_constant


def closed_loop_response(omega: float, n: float, params: PlantParams) -> complex:
    """θo/θi (jω, θ̂m) = G_B / (1/G + G_B) (eq. 12) [-]; complex inf on a limit cycle."""
    require_backlash(params)
    g_b = backlash_describing_function(n)
    denominator = inverse_motor_response(omega, n, params) + g_b
    if denominator == 0.0:
        return complex(math.inf, 0.0)
    return g_b / denominator


def closed_loop_magnitude(omega: float, n: float, params: PlantParams) -> float:
    """|θo/θi| (eq. 13: OP/PQ of Fig. 5) [-]."""
    return abs(closed_loop_response(omega, n, params))


@dataclass(frozen=True)
class ResonancePeak:
    """Peak of the closed-loop |θo/θi| over ω for one amplitude (Fig. 7).

    Attributes:
        normalised_backlash: n = α/θ̂m [-].
        peak_magnitude: M(n) = max over ω >= 0 of |θo/θi| [-] (inf on a DF limit cycle).
        peak_frequency: ω_r(n) [rad/s], where the peak is (0 if |θo/θi| only falls with ω).
    """

    normalised_backlash: float
    peak_magnitude: float
    peak_frequency: float


def resonance_peak(n: float, params: PlantParams) -> ResonancePeak:
    """M(n) and ω_r(n): the maximum over ω of |θo/θi| (eq. 12), located to rounding.

    With a = Kβ, q = 4(C/α)n/π - Kγ, |θo/θi| = K|G_B|/√d(ω), d = (a - T_m ω²)² + (ω + q)². The
    stationary points of d are the roots of the cubic p(ω) = 2T_m²ω³ + (1 - 2T_m a)ω + q, whose
    monotone branches are bracketed exactly; the peak is the smaller of d(0) and d at the root
    on the rising branch of p.
    """
    require_backlash(params)
    n = _check_n(n)
    K, T = params.velocity_constant, params.motor_time_constant
    a = K * _beta(n)
    q = 4.0 * params.friction_ratio * n / math.pi - K * _gamma(n)
    linear = 1.0 - 2.0 * T * a

    def cubic(omega: float) -> float:
        return (2.0 * T * T * omega * omega + linear) * omega + q

    def distance(omega: float) -> float:
        return (a - T * omega * omega) ** 2 + (omega + q) ** 2

    gain = K * abs(backlash_describing_function(n))
    if gain == 0.0:
        return ResonancePeak(n, 0.0, 0.0)
    # Rising branch of p starts at its minimum ω_c (or at 0 if p is monotone).
    start = math.sqrt(-linear / (6.0 * T * T)) if linear < 0.0 else 0.0
    best_omega, best_distance = 0.0, distance(0.0)
    if cubic(start) < 0.0:
        hi = 1.0 + max(abs(linear), abs(q)) / (2.0 * T * T) + start  # Cauchy bound on roots
        omega = refine_root(cubic, start, hi)
        if distance(omega) < best_distance:
            best_omega, best_distance = omega, distance(omega)
    if best_distance == 0.0:
        return ResonancePeak(n, math.inf, best_omega)
    return ResonancePeak(n, gain / math.sqrt(best_distance), best_omega)


@dataclass(frozen=True)
class DescribingLimitCycle:
    """A solution of 1/G(jω, θ̂m) + G_B(n) = 0 (the DF prediction of a sustained oscillation).

    Attributes:
        normalised_backlash: n = α/θ̂m [-].
        motor_amplitude: θ̂m = α/n [rad].
        frequency: ω [rad/s].
        stable: True if an amplitude perturbation decays (Loeb's criterion, see loeb_index).
        loeb_index: (∂X/∂θ̂m)(∂Y/∂ω) - (∂X/∂ω)(∂Y/∂θ̂m) for K·(1/G + G_B) = X + jY
            [1/(s·rad)], at the cycle; > 0 means stable.
    """

    normalised_backlash: float
    motor_amplitude: float
    frequency: float
    stable: bool
    loeb_index: float


@dataclass(frozen=True)
class DescribingPrediction:
    """Every DF limit cycle for one set of constants; ``cycles`` is empty when there is none."""

    params: PlantParams
    cycles: tuple[DescribingLimitCycle, ...]

    @property
    def none(self) -> bool:
        """True if the describing function predicts no sustained oscillation."""
        return not self.cycles


def _frequency_on_locus(n: float, params: PlantParams) -> float:
    """ω where Re(1/G) = -Re(G_B): T_m ω² = Kβ(n)."""
    return math.sqrt(params.velocity_constant * _beta(n) / params.motor_time_constant)


def _loeb_index(n: float, omega: float, params: PlantParams) -> float:
    K, T, alpha = params.velocity_constant, params.motor_time_constant, params.backlash_half_width
    slope = backlash_describing_function_slope(n)
    dx_dn = K * slope.real
    dy_dn = 4.0 * params.friction_ratio / math.pi + K * slope.imag
    dx_domega, dy_domega = -2.0 * T * omega, 1.0
    dn_damplitude = -n * n / alpha  # n = α/θ̂m
    return dn_damplitude * (dx_dn * dy_domega - dx_domega * dy_dn)


def describing_limit_cycles(params: PlantParams, scan_points: int = 2000) -> DescribingPrediction:
    """All DF limit cycles: roots (n, ω), ω > 0, of 1/G(jω, α/n) + G_B(n) = 0 with n in (0, 1).

    The real part gives ω(n) = √(Kβ(n)/T_m); the imaginary part is then a function of n alone,
    scanned on a fine grid (denser towards both ends) and every sign change refined to rounding.
    Stability by Loeb's criterion on K·(1/G + G_B) = X(ω, θ̂m) + jY(ω, θ̂m): the cycle is stable
    when a larger amplitude moves the characteristic root into the left half plane.
    """
    require_backlash(params)
    alpha = params.backlash_half_width

    def residual(n: float) -> float:
        """K·Im(1/G + G_B) on the real-part solution: ω(n) + 4(C/α)n/π - Kγ(n)."""
        bias = 4.0 * params.friction_ratio * n / math.pi
        return _frequency_on_locus(n, params) + bias - params.velocity_constant * _gamma(n)

    ends = [10.0 ** -e for e in range(4, 13)]
    grid = sorted({k / scan_points for k in range(1, scan_points)} | set(ends)
                  | {1.0 - e for e in ends})
    cycles = []
    for lo, hi in sign_change_brackets(residual, grid):
        n = refine_root(residual, lo, hi)
        omega = _frequency_on_locus(n, params)
        if not 0.0 < n < 1.0 or omega <= 0.0:
            continue
        index = _loeb_index(n, omega, params)
        cycles.append(DescribingLimitCycle(
            normalised_backlash=n, motor_amplitude=alpha / n, frequency=omega,
            stable=index > 0.0, loeb_index=index))
    return DescribingPrediction(params, tuple(cycles))
