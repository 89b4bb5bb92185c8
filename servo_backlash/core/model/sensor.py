"""A position encoder as real servos have: white Gaussian noise, then quantisation to counts.

    reading = q * round((θ + n) / q),   n ~ N(0, σ²) white,   q = resolution

for θm and θo independently, q = 0 meaning no quantisation and σ = 0 no noise (the sensor as
the plant node publishes it: docs/ros-interface.md, "A realistic sensor"). ``round`` is to the
nearest count of a fixed zero at 0 rad, so the error of a noise-free reading lies in
[-q/2, q/2]. The exact event log is not touched: it stays the ground truth the sample analysis
is judged against. The noise of one reader is one stream of a seeded PCG64 generator, drawn
two values a sample (motor, load): reading a run sample by sample (the plant node) or as
arrays (``simulate``) gives the same readings for the same seed.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
import numpy.typing as npt

__all__ = ['Encoder', 'EncoderReader', 'TWELVE_BIT']

FloatArray = npt.NDArray[np.float64]

TWELVE_BIT = 2.0 * math.pi / 4096.0  # rad per count of a 12-bit single-turn encoder


@dataclass(frozen=True)
class Encoder:
    """What the position sensor adds to the exact angles.

    Attributes:
        resolution: q, rad per count (0: exact, no quantisation) [rad].
        noise: σ of the white Gaussian noise added before quantisation (0: none) [rad].
        seed: seed of the noise generator (the same seed gives the same noise).
    """

    resolution: float = 0.0
    noise: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ('resolution', 'noise'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f'encoder {name} must be a number, got {value!r}')
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'encoder {name} must be finite and >= 0 rad, got {value!r}')
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f'encoder seed must be an integer >= 0, got {self.seed!r}')

    @property
    def exact(self) -> bool:
        """True when readings equal the angles (no noise, no quantisation)."""
        return self.resolution == 0.0 and self.noise == 0.0

    def reader(self) -> EncoderReader:
        """A fresh reader: its noise stream starts at the seed."""
        return EncoderReader(self)


class EncoderReader:
    """The stateful side of an ``Encoder``: its noise stream."""

    def __init__(self, encoder: Encoder) -> None:
        self.encoder = encoder
        self._rng = np.random.Generator(np.random.PCG64(encoder.seed))

    def read(self, motor: FloatArray, load: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Readings of the motor and load angles [rad] (arrays of one length, or 0-d)."""
        motor = np.asarray(motor, dtype=float)
        load = np.asarray(load, dtype=float)
        if self.encoder.exact:
            return motor.copy(), load.copy()
        both = np.stack([motor, load], axis=-1)
        if self.encoder.noise > 0.0:
            both = both + self.encoder.noise * self._rng.standard_normal(both.shape)
        step = self.encoder.resolution
        if step > 0.0:
            both = step * np.round(both / step) + 0.0  # (+ 0.0: no -0.0 readings)
        return both[..., 0], both[..., 1]

    def read_one(self, motor: float, load: float) -> tuple[float, float]:
        """``read`` of one sample (the plant node's path): the same stream, two draws."""
        m, lo = self.read(np.array([motor]), np.array([load]))
        return float(m[0]), float(lo[0])
