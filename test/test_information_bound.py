"""The Cramér–Rao bound of ``bench/information_bound.py``, judged against what it claims:
the information of one quantised reading is the variance of its score (a Monte Carlo of the
encoder model), and it tends to the Gaussian's 1/σ² where the count is far finer than the
noise; over a record, a second encoder lowers the bound, and where counts are fine it grows
as the noise does."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import norm
from trapezoid import trapezoidal_input

from bench.information_bound import information_bound, PARAMETERS, reading_information
from servo_backlash.core.model.params import PlantParams

QUANTUM = 2.0 * np.pi / 4096


@pytest.mark.parametrize('angle', [0.0, 0.3 * QUANTUM, 0.5 * QUANTUM])
@pytest.mark.parametrize('noise', [0.2 * QUANTUM, 1.0 * QUANTUM])
def test_information_is_the_variance_of_the_score(angle: float, noise: float) -> None:
    rng = np.random.default_rng(5)
    readings = QUANTUM * np.round((angle + noise * rng.standard_normal(200_000)) / QUANTUM)

    def log_probability(mu: float) -> np.ndarray:
        return np.log(norm.cdf((readings + 0.5 * QUANTUM - mu) / noise)
                      - norm.cdf((readings - 0.5 * QUANTUM - mu) / noise))

    step = 1e-4 * noise
    score = (log_probability(angle + step) - log_probability(angle - step)) / (2.0 * step)
    assert abs(float(np.mean(score))) < 0.02 * float(np.std(score))  # a score has mean 0
    assert reading_information(np.array([angle]), QUANTUM, noise)[0] == pytest.approx(
        float(np.var(score)), rel=0.02)


def test_a_fine_count_carries_the_gaussian_information() -> None:
    noise = 20.0 * QUANTUM
    angles = np.linspace(0.0, QUANTUM, 7)
    information = reading_information(angles, QUANTUM, noise)
    # Sheppard: rounding to q adds q²/12 of variance, a relative loss of ~q²/(12 σ²).
    assert information == pytest.approx(np.full(7, 1.0 / noise ** 2), rel=1e-3)


def _record() -> tuple[PlantParams, np.ndarray, np.ndarray, np.ndarray]:
    params = PlantParams(10.0, 0.15, 0.05, 0.05)
    input_times, input_values = trapezoidal_input(4.0)
    return params, np.arange(4000) / 1000.0, input_times, input_values


def test_a_second_encoder_tells_more() -> None:
    params, times, input_times, input_values = _record()
    both = information_bound(params, times, input_times, input_values, 'both', QUANTUM, 3e-4)
    motor = information_bound(params, times, input_times, input_values, 'motor', QUANTUM,
                              3e-4)
    for name in PARAMETERS:
        assert 0.0 < both[name] < 0.9 * motor[name], name


def test_the_bound_scales_with_the_noise_where_counts_are_fine() -> None:
    params, times, input_times, input_values = _record()
    fine = QUANTUM / 64.0
    one = information_bound(params, times, input_times, input_values, 'both', fine, 2e-4)
    two = information_bound(params, times, input_times, input_values, 'both', fine, 4e-4)
    for name in PARAMETERS:
        assert two[name] == pytest.approx(2.0 * one[name], rel=1e-2), name
