"""The exact limit cycle of the model and how well the describing function predicts it.

The half cycle of eqs. (15)-(28) maps a motor peak φα to the next one, on the other side, at
(1 + Δ(φ)(φ - 1))α. By the odd symmetry of the model the same map applies to every half cycle,
so a symmetric limit cycle is a fixed point Δ(φ*) = 1, of half period T/2(φ*), and it is stable
when the slope of the map P(φ) = 1 + Δ(φ)(φ - 1) at φ* has |P'(φ*)| < 1.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.theory.describing import describing_limit_cycles, DescribingLimitCycle
from servo_backlash.core.theory.roots import refine_root, sign_change_brackets
from servo_backlash.core.theory.transient import half_cycle

__all__ = [
    'ExactLimitCycle', 'ExactLimitCycleSearch', 'exact_limit_cycles', 'half_cycle_map',
    'LimitCycleComparison', 'compare_limit_cycles',
]

_DERIVATIVE_STEP = 1e-6


def half_cycle_map(params: PlantParams, normalised_amplitude: float) -> float:
    """P(φ) = 1 + Δ(φ)(φ - 1) [-]: the next peak over α; NaN when there is no next peak."""
    solution = half_cycle(params, normalised_amplitude)
    if solution.decrement is None:
        return math.nan
    return 1.0 + solution.decrement * (normalised_amplitude - 1.0)


@dataclass(frozen=True)
class ExactLimitCycle:
    """A fixed point Δ(φ*) = 1 of the half-cycle map: the model's exact symmetric limit cycle.

    Attributes:
        normalised_amplitude: φ* = θ̂m/α [-].
        motor_amplitude: θ̂m = φ*α [rad], the peak |θm|.
        half_period: T/2 [s] (eqs. 21, 22, 25).
        map_slope: P'(φ*) = 1 + Δ'(φ*)(φ* - 1) [-] (central difference).
        stable: |P'(φ*)| < 1.
    """

    normalised_amplitude: float
    motor_amplitude: float
    half_period: float
    map_slope: float
    stable: bool

    @property
    def frequency(self) -> float:
        """ω = π/(T/2) [rad/s]."""
        return math.pi / self.half_period


@dataclass(frozen=True)
class ExactLimitCycleSearch:
    """Every fixed point of the half-cycle map found over the scanned amplitudes.

    Attributes:
        params: the model constants.
        cycles: the fixed points, by increasing amplitude (empty: none in the range).
        excess_range: (lowest, highest) φ - 1 scanned [-]; below the lowest the motor sticks.
        max_decrement: the largest Δ met on the scan grid [-] (< 1 backs up 'none'; NaN when
            no half cycle of the range has a next peak).
    """

    params: PlantParams
    cycles: tuple[ExactLimitCycle, ...]
    excess_range: tuple[float, float]
    max_decrement: float

    @property
    def none(self) -> bool:
        return not self.cycles


def _decrement_minus_one(params: PlantParams, phi: float) -> float:
    decrement = half_cycle(params, phi).decrement
    return math.nan if decrement is None else decrement - 1.0


def _fixed_point(params: PlantParams, phi: float) -> ExactLimitCycle:
    solution = half_cycle(params, phi)
    assert solution.half_period is not None
    h = _DERIVATIVE_STEP * (phi - 1.0)
    slope = (half_cycle_map(params, phi + h) - half_cycle_map(params, phi - h)) / (2.0 * h)
    return ExactLimitCycle(
        normalised_amplitude=phi, motor_amplitude=phi * params.backlash_half_width,
        half_period=solution.half_period, map_slope=slope, stable=abs(slope) < 1.0)


def exact_limit_cycles(
        params: PlantParams, max_excess: float = 1e3, scan_points: int = 600,
) -> ExactLimitCycleSearch:
    """Every fixed point Δ(φ) = 1 with φ - 1 <= ``max_excess``: log-grid scan, refined to rounding.

    The scan starts just above the sticking amplitude φ - 1 = C/(Kα) (at 1e-6 when C = 0).
    Raises ValueError if α = 0.
    """
    alpha = params.backlash_half_width
    if alpha <= 0.0:
        raise ValueError('the exact limit cycle needs backlash_half_width (alpha) > 0')
    stick_excess = params.coulomb_friction / (params.velocity_constant * alpha)
    lowest = stick_excess * (1.0 + 1e-9) if stick_excess > 0.0 else 1e-6
    if lowest >= max_excess:
        return ExactLimitCycleSearch(params, (), (lowest, max_excess), math.nan)
    ratio = (max_excess / lowest) ** (1.0 / (scan_points - 1))
    grid = [1.0 + lowest * ratio ** i for i in range(scan_points)]

    def residual(phi: float) -> float:
        return _decrement_minus_one(params, phi)

    values = [residual(phi) for phi in grid]
    finite = [v for v in values if math.isfinite(v)]
    max_decrement = 1.0 + max(finite) if finite else math.nan
    cycles = tuple(
        _fixed_point(params, refine_root(residual, lo, hi))
        for lo, hi in sign_change_brackets(residual, grid))
    return ExactLimitCycleSearch(params, cycles, (lowest, max_excess), max_decrement)


@dataclass(frozen=True)
class LimitCycleComparison:
    """A DF-predicted limit cycle beside the exact one of the same stability.

    Attributes:
        describing: the DF prediction (amplitude α/n, frequency ω).
        exact: the fixed point of the half-cycle map.
        amplitude_relative_error: (θ̂m,DF - θ̂m,exact)/θ̂m,exact [-].
        frequency_relative_error: (ω_DF - ω_exact)/ω_exact [-], ω_exact = π/(T/2).
    """

    describing: DescribingLimitCycle
    exact: ExactLimitCycle
    amplitude_relative_error: float
    frequency_relative_error: float


def compare_limit_cycles(params: PlantParams) -> tuple[LimitCycleComparison, ...]:
    """Pair each stable DF limit cycle with the stable exact cycle nearest in amplitude."""
    exact = [c for c in exact_limit_cycles(params).cycles if c.stable]
    pairs = []
    for predicted in describing_limit_cycles(params).cycles:
        if not predicted.stable or not exact:
            continue
        match = min(exact, key=lambda c: abs(c.motor_amplitude - predicted.motor_amplitude))
        pairs.append(LimitCycleComparison(
            describing=predicted, exact=match,
            amplitude_relative_error=(
                predicted.motor_amplitude - match.motor_amplitude) / match.motor_amplitude,
            frequency_relative_error=(predicted.frequency - match.frequency) / match.frequency))
    return tuple(pairs)
