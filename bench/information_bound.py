"""What a record can tell of K, T_m, C, α: the Cramér–Rao bound of its quantised readings.

Each reading is the exact angle μ plus white Gaussian noise σ, rounded to the count q (the
project's encoder model, ``core/model/sensor.py``), so the count k has the probability
P_k(μ) = Φ((q(k + 1/2) - μ)/σ) - Φ((q(k - 1/2) - μ)/σ) and one sample carries the Fisher
information I(μ) = Σ_k P_k'(μ)²/P_k(μ) about μ. Over a record, the information about the
quantities ``identify`` fits (K, T_m, C, α, the initial angle θ0 and the place u in the gap;
δ and θ_d held, as the bench holds them) is Σ I(μ_i) J_i J_iᵀ over the samples of each observed
angle, J the derivative of the exact simulation at the truth (central differences). Its inverse
is the least covariance any unbiased estimator reaches on that record.

A parameter whose truth is 0 (C = 0, α = 0) lies on its bound: it is held there, and the bound
of the others is the one with it held (``bound_free``: free too, its derivative one-sided).
"""

from __future__ import annotations

from collections.abc import Mapping
import math
from typing import Any

import numpy as np
from scipy.special import ndtr

from servo_backlash.core.model import compiled_at
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.plant import PlantState

PARAMETERS = ('velocity_constant', 'motor_time_constant', 'coulomb_friction',
              'backlash_half_width')
_STATE = ('initial_angle', 'initial_offset')


def reading_information(angle: Any, resolution: float, noise: float) -> Any:
    """I(μ) [1/rad²] of one reading (counts of ``resolution`` q [rad], noise σ [rad]) about
    its exact angle μ [rad], per sample."""
    mu = np.asarray(angle, dtype=float)
    nearest = np.round(mu / resolution)
    reach = int(math.ceil(6.0 * noise / resolution)) + 2
    density = 1.0 / math.sqrt(2.0 * math.pi)
    total = np.zeros(mu.shape)
    for offset in range(-reach, reach + 1):
        count = nearest + offset
        high = (resolution * (count + 0.5) - mu) / noise
        low = (resolution * (count - 0.5) - mu) / noise
        probability = ndtr(high) - ndtr(low)
        slope = density * (np.exp(-0.5 * low ** 2) - np.exp(-0.5 * high ** 2)) / noise
        total += np.where(probability > 1e-300,
                          slope ** 2 / np.maximum(probability, 1e-300), 0.0)
    return total


def _angles(values: Mapping[str, float], times: Any, input_times: Any,
            input_values: Any) -> tuple[Any, Any]:
    params = PlantParams(*(values[name] for name in PARAMETERS))
    offset = values['initial_offset'] * values['backlash_half_width']
    state = PlantState(float(times[0]), values['initial_angle'] + offset, 0.0,
                       values['initial_angle'], 0.0)
    return compiled_at.angles_at(params, input_times, input_values, times, initial=state)


def information_bound(params: PlantParams, times: Any, input_times: Any, input_values: Any,
                      observe: str, resolution: float, noise: float,
                      bound_free: bool = False) -> dict[str, float]:
    """The Cramér–Rao σ [the parameter's unit] of each of K, T_m, C, α on a record of
    ``params`` from rest at 0 (θm = θo = 0, the input ``input_times``/``input_values`` held
    between changes) sampled at ``times`` and read by an encoder of ``resolution`` and
    ``noise`` [rad]; ``observe``: 'both' or 'motor'. nan: held at its bound 0."""
    truth = {name: float(getattr(params, name)) for name in PARAMETERS}
    truth.update(initial_angle=0.0, initial_offset=0.0)
    free = [name for name in PARAMETERS if bound_free or truth[name] != 0.0] + list(_STATE)
    if truth['backlash_half_width'] == 0.0:
        free.remove('initial_offset')  # no gap: u moves nothing
    base = _angles(truth, times, input_times, input_values)
    pick = (0, 1) if observe == 'both' else (0,)
    columns = []
    for name in free:
        step = 1e-6 * max(abs(truth[name]), 1e-3)
        up = _angles({**truth, name: truth[name] + step}, times, input_times, input_values)
        if name in PARAMETERS and truth[name] == 0.0:
            down, width = base, step
        else:
            down = _angles({**truth, name: truth[name] - step}, times, input_times,
                           input_values)
            width = 2.0 * step
        columns.append([(up[i] - down[i]) / width for i in pick])
    fisher = np.zeros((len(free), len(free)))
    for slot, index in enumerate(pick):
        weight = reading_information(base[index], resolution, noise)
        jacobian = np.stack([column[slot] for column in columns], axis=1)
        fisher += jacobian.T @ (weight[:, None] * jacobian)
    covariance = np.linalg.inv(fisher)
    return {name: math.sqrt(covariance[free.index(name), free.index(name)])
            if name in free else math.nan for name in PARAMETERS}
