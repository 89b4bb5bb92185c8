"""How well an identified model explains its record: the sensor's noise from the record
itself, residual rms against it, the fit % of each angle, and where the misfit lies.

* The noise of each angle is ``core.halfcycles.samples.noise.estimate_noise`` of its readings in
  the window: σ from what no smooth motion explains (cubics over blocks of readings that move over
  4 counts or more; every 4th reading against the cubic through its neighbours when not quantised)
  and the count q. It owes nothing to the fit, so a fit that misses shows as a residual well above
  it. A perfect fit leaves the encoder's error: rms √(σ² + q²/12), the ``noise_floor`` (on a rest
  the rounding is a fixed bias of up to q/2, so a record that mostly rests may sit up to ~1.7
  floors).
* The fit % is MATLAB's ``compare`` figure (the normalised root-mean-square error):
  fit = 100·(1 - ‖y - ŷ‖/‖y - mean(y)‖) [%], 100 for a perfect fit, 0 for the mean, negative
  for worse than the mean.
* The samples are split by what the fitted model does there: ``contacts`` (within
  ``CONTACT_FRACTION`` of an oscillation period of a sample where the load starts moving:
  the gap closes, eq. 3), ``reversals`` (as near a change of the motor's direction), ``rests``
  (the fitted motor stuck: two equal samples in a row, eq. 4) and ``motion`` (the rest of
  it); a sample near both a contact and a reversal counts as a contact.

``misfit_warning`` names the phases whose residual rms is more than ``MISFIT_RATIO`` noise
floors when the residual rms of an angle is.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math

import numpy as np
import numpy.typing as npt

from servo_backlash.core.halfcycles.samples.noise import estimate_noise, NoiseEstimate

__all__ = ['AngleFit', 'PhaseMisfit', 'record_noise', 'fit_percent', 'angle_fit', 'phases',
           'phase_misfits', 'misfit_warning', 'explains', 'MISFIT_RATIO', 'CONTACT_FRACTION',
           'PHASES']

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

# Residual rms beyond this many noise floors: the model does not explain the record.
MISFIT_RATIO = 3.0
# How closely [rad per rad of the angle] the exact simulation reproduces readings of the same
# model taken without an encoder (the project holds its closed forms to 1e-12).
EXACT_AGREEMENT = 1e-12
# The half-width of the neighbourhood of a contact or a reversal, in oscillation periods.
CONTACT_FRACTION = 0.025
PHASES = ('contacts', 'reversals', 'rests', 'motion')


@dataclass(frozen=True)
class AngleFit:
    """How well the model explains one recorded angle.

    Attributes:
        angle: 'motor' (θm) or 'load' (θo).
        residual_rms: rms of reading - model [rad].
        noise_level: σ [rad] of the sensor noise, from the readings (``record_noise``) or as
            given.
        quantum: q [rad per count] of the readings (0: not quantised).
        noise_floor: √(σ² + q²/12) [rad], the residual rms of a perfect fit.
        fit_percent: 100·(1 - ‖y - ŷ‖/‖y - mean(y)‖) [%].
    """

    angle: str
    residual_rms: float
    noise_level: float
    quantum: float
    noise_floor: float
    fit_percent: float

    @property
    def ratio(self) -> float:
        """residual_rms / noise_floor (inf for a floor of 0 and a residual)."""
        if self.noise_floor > 0.0:
            return self.residual_rms / self.noise_floor
        return 0.0 if self.residual_rms == 0.0 else math.inf

    def as_dict(self) -> dict[str, float]:
        return {'residual_rms': self.residual_rms, 'noise_level': self.noise_level,
                'quantum': self.quantum, 'noise_floor': self.noise_floor,
                'fit_percent': self.fit_percent}


@dataclass(frozen=True)
class PhaseMisfit:
    """The residual of the observed angles over one phase of the fitted motion.

    Attributes:
        phase: one of ``PHASES``.
        samples: sample instants in it.
        residual_rms: rms of reading - model over those instants and the observed angles
            [rad].
        ratio: the rms of the residuals each divided by its angle's noise floor.
    """

    phase: str
    samples: int
    residual_rms: float
    ratio: float


def record_noise(times: FloatArray, angle: FloatArray, quantum: float) -> NoiseEstimate:
    """σ [rad] of an angle's readings and their count ``quantum`` [rad] (the count
    ``identify`` found; ``estimate_noise`` finds σ), σ at least ``EXACT_AGREEMENT`` of the
    angle's largest magnitude (1 rad at least): readings without an encoder agree with the
    exact simulation to rounding, and a floor of 0 would call a 1e-15 rad residual a
    misfit."""
    found = estimate_noise(angle, times)
    largest = float(np.max(np.abs(angle))) if angle.size else 0.0
    return NoiseEstimate(max(found.sigma, EXACT_AGREEMENT * max(1.0, largest)), quantum)


def fit_percent(measured: FloatArray, fitted: FloatArray) -> float:
    """MATLAB's ``compare`` fit [%]: 100·(1 - ‖y - ŷ‖/‖y - mean(y)‖); -inf for a constant
    record that the model misses, 100 for one it hits."""
    spread = float(np.linalg.norm(measured - np.mean(measured)))
    miss = float(np.linalg.norm(measured - fitted))
    if spread == 0.0:
        return 100.0 if miss == 0.0 else -math.inf
    return 100.0 * (1.0 - miss / spread)


def angle_fit(name: str, measured: FloatArray, fitted: FloatArray,
              noise: NoiseEstimate) -> AngleFit:
    """The ``AngleFit`` of one angle (readings and model at the same instants [rad])."""
    rms = float(np.sqrt(np.mean((measured - fitted) ** 2)))
    floor = math.sqrt(noise.sigma ** 2 + noise.quantum ** 2 / 12.0)
    return AngleFit(name, rms, noise.sigma, noise.quantum, floor,
                    fit_percent(measured, fitted))


def _near(times: FloatArray, instants: FloatArray, reach: float) -> BoolArray:
    """Samples within ``reach`` [s] of any of ``instants`` [s] (sorted)."""
    if instants.size == 0:
        return np.zeros(times.size, dtype=bool)
    index = np.searchsorted(instants, times)
    after = instants[np.minimum(index, instants.size - 1)]
    before = instants[np.maximum(index - 1, 0)]
    return np.asarray((np.abs(after - times) <= reach) | (np.abs(times - before) <= reach))


def phases(times: FloatArray, motor: FloatArray, load: FloatArray,
           period: float) -> dict[str, BoolArray]:
    """Each sample's phase of the fitted motion (θm, θo [rad] of the model at ``times``
    [s]; ``period`` [s]: one oscillation period of the contact piece)."""
    size = times.size
    if size < 3:
        return {'contacts': np.zeros(size, bool), 'reversals': np.zeros(size, bool),
                'rests': np.zeros(size, bool), 'motion': np.ones(size, bool)}
    step = np.diff(motor)
    still = step == 0.0
    rests = np.zeros(size, dtype=bool)
    rests[1:] |= still
    rests[:-1] |= still
    load_moves = np.diff(load) != 0.0
    starts = np.flatnonzero(load_moves[1:] & ~load_moves[:-1]) + 1  # load frozen, then moving
    sign = np.sign(step)
    moving = np.flatnonzero(sign != 0.0)
    turns = moving[1:][sign[moving[1:]] != sign[moving[:-1]]]
    spacing = float(np.median(np.diff(times)))
    reach = max(CONTACT_FRACTION * period, 2.0 * spacing)
    contacts = _near(times, times[starts], reach)
    reversals = _near(times, times[turns], reach) & ~contacts
    rests &= ~(contacts | reversals)
    motion = ~(contacts | reversals | rests)
    return {'contacts': contacts, 'reversals': reversals, 'rests': rests, 'motion': motion}


def phase_misfits(residuals: list[FloatArray], fits: list[AngleFit],
                  masks: dict[str, BoolArray]) -> tuple[PhaseMisfit, ...]:
    """The residual of the observed angles (reading - model [rad], one array per angle, in
    the order of ``fits``) over each phase that holds samples."""
    out = []
    for phase in PHASES:
        mask = masks[phase]
        count = int(np.count_nonzero(mask))
        if count == 0:
            continue
        squares = [float(np.mean(part[mask] ** 2)) for part in residuals]
        scaled = [s / fit.noise_floor ** 2 if fit.noise_floor > 0.0 else (
            0.0 if s == 0.0 else math.inf) for s, fit in zip(squares, fits, strict=True)]
        out.append(PhaseMisfit(phase, count, math.sqrt(float(np.mean(squares))),
                               math.sqrt(float(np.mean(scaled)))))
    return tuple(out)


def explains(residuals: FloatArray, floors: Sequence[float]) -> bool:
    """Whether ``residuals`` (model - reading, one equal part per observed angle, motor
    first) have an rms within ``MISFIT_RATIO`` noise floors (``floors`` [rad]) on every
    angle."""
    parts = np.split(np.asarray(residuals, dtype=float), len(floors))
    return all(math.sqrt(float(np.mean(part ** 2))) <= MISFIT_RATIO * floor
               for part, floor in zip(parts, floors, strict=True))


def misfit_warning(fits: list[AngleFit], misfits: tuple[PhaseMisfit, ...]) -> str | None:
    """A line for the user when an angle's residual rms is above ``MISFIT_RATIO`` noise
    floors: the angles, their figures and the phases where the misfit lies (largest first);
    None when the model explains the record."""
    bad = [fit for fit in fits if fit.ratio > MISFIT_RATIO]
    if not bad:
        return None
    angles = ', '.join(
        f'{fit.angle} {fit.residual_rms:.3g} rad = {fit.ratio:.3g}x the noise floor '
        f'{fit.noise_floor:.3g} rad (fit {fit.fit_percent:.4g} %)' for fit in bad)
    worst = sorted((item for item in misfits if item.ratio > MISFIT_RATIO),
                   key=lambda item: -item.ratio)
    where = ', '.join(f'{"during" if item.phase in ("rests", "motion") else "at"} '
                      f'{item.phase} ({item.residual_rms:.3g} rad rms over {item.samples} '
                      'samples)' for item in worst)
    return (f'the model does not explain the record: residual rms {angles}; the misfit is '
            f'largest {where or "spread over the record"}; the spreads cover the encoder '
            'only, not this misfit')
