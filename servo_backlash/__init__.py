"""servo_backlash: a servomechanism with Coulomb friction and backlash, simulated exactly."""

from __future__ import annotations

__version__ = '0.1.0'
