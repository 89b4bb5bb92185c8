"""Physical parameters of the servo (eqs. 1-4 of the paper)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
import math

__all__ = ['INPUT_LIMIT', 'LIMITS', 'PlantParams', 'check_finite']

# The largest |θi| [rad] our front ends take (CLI steps, the plant's input_limit): K·θe stays
# far from overflow (θi = 1e308 gave -inf).
INPUT_LIMIT = 1e9

# The range of each parameter [its unit], beyond which the closed forms stop being meaningful in
# floating point: a contact frequency sqrt(K/T_m) of up to 1e6 rad/s, time scales from 1 µs to
# 12 days, angles and friction levels up to 1e6. (K = 1e20 would mean ~1e9 events per second.)
LIMITS: dict[str, tuple[float, float]] = {
    'velocity_constant': (1e-6, 1e6),
    'motor_time_constant': (1e-6, 1e6),
    'coulomb_friction': (0.0, 1e6),
    'backlash_half_width': (0.0, 1e6),
    'input_offset': (-INPUT_LIMIT, INPUT_LIMIT),
}


def check_finite(name: str, value: float) -> float:
    """Return ``value`` as a float, or raise ValueError naming ``name`` if it is not finite."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be a real number, got {value!r}') from None
    if not math.isfinite(number):
        raise ValueError(f'{name} must be finite, got {number!r}')
    return number


@dataclass(frozen=True)
class PlantParams:
    """Parameters of eq. (1): ``T_m*θm'' + θm' + F = K*θe``, viscous friction normalised to 1.

    Attributes (each also within ``LIMITS``):
        velocity_constant: K > 0 [1/s], the velocity constant of the linear loop.
        motor_time_constant: T_m > 0 [s], the motor (mechanical) time constant.
        coulomb_friction: C >= 0 [rad/s], the Coulomb friction level of eq. (4), in the
            paper's normalised torque units (torque divided by the viscous coefficient).
        backlash_half_width: α >= 0 [rad], half the width of the play of eq. (3).
        input_offset: θ_d [rad], a constant drive offset: a torque D on the motor (in the
            units of C) is θ_d = D/K, eq. (1) with ``K*(θi + θ_d - θo)``; every closed form
            holds with θi + θ_d for θi. 0 (the default) is the paper's model.
    """

    velocity_constant: float = 4.0
    motor_time_constant: float = 1.0
    coulomb_friction: float = 0.0
    backlash_half_width: float = 1.0
    input_offset: float = 0.0

    def __post_init__(self) -> None:
        checks = (
            ('velocity_constant', 'K', False),
            ('motor_time_constant', 'T_m', False),
            ('coulomb_friction', 'C', True),
            ('backlash_half_width', 'alpha', True),
        )
        offset = check_finite('input_offset', self.input_offset)
        low, high = LIMITS['input_offset']
        if not low <= offset <= high:
            raise ValueError(f'input_offset must be in [{low:g}, {high:g}], got {offset!r}')
        object.__setattr__(self, 'input_offset', offset)
        for name, symbol, zero_ok in checks:
            value = check_finite(name, getattr(self, name))
            if value < 0.0 or (value == 0.0 and not zero_ok):
                bound = '>= 0' if zero_ok else '> 0'
                raise ValueError(f'{name} ({symbol}) must be {bound}, got {value!r}')
            low, high = LIMITS[name]
            if not low <= value <= high:
                raise ValueError(f'{name} ({symbol}) must be in [{low:g}, {high:g}], '
                                 f'got {value!r}')
            object.__setattr__(self, name, value)

    @property
    def dead_band(self) -> float:
        """C/K [rad]: half-width of the band of θe inside which a resting motor stays stuck."""
        return self.coulomb_friction / self.velocity_constant

    @property
    def friction_ratio(self) -> float:
        """C/α [1/s], the paper's normalised friction; inf when α = 0 and C > 0."""
        if self.backlash_half_width == 0.0:
            return math.inf if self.coulomb_friction > 0.0 else 0.0
        return self.coulomb_friction / self.backlash_half_width

    def as_dict(self) -> dict[str, float]:
        """The five parameters by their names (JSON-ready)."""
        return asdict(self)
