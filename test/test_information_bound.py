"""The Cramér–Rao bound of ``bench/information_bound.py``, judged against what it claims:
the information of one quantised reading is the variance of its score (a Monte Carlo of the
encoder model), and it tends to the Gaussian's 1/σ² where the count is far finer than the
noise."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import norm

from bench.information_bound import reading_information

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
