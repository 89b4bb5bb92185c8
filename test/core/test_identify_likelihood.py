"""The likelihood of quantised readings (core/identify/likelihood.py), judged by the project's
encoder model (core/model/sensor.py) and by scipy.stats' normal distribution."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.stats import norm

from servo_backlash.core.identify.likelihood import (
    DevianceTable,
    log_count_probability,
    MIN_NOISE_FRACTION,
)
from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT


@pytest.mark.parametrize('h', [0.2, 1.0, 5.0, 20.0])
def test_the_count_probability_is_the_gaussian_mass_over_the_count(h: float) -> None:
    u = np.linspace(-3.0 * h - 6.0, 3.0 * h + 6.0, 2001)
    mass = norm.cdf(0.5 * h - u) - norm.cdf(-0.5 * h - u)
    # Where the mass is >= 1e-8 the difference of cdfs (the judge) is good to 1e-8 relative.
    judged = mass >= 1e-8
    assert np.count_nonzero(judged) > 100
    assert np.allclose(log_count_probability(u, h)[judged], np.log(mass[judged]),
                       rtol=1e-7, atol=1e-8)


def test_far_tails_stay_finite_and_match_the_gaussian_tail() -> None:
    """Where scipy's difference of two cdfs rounds to 0, the log is still finite: the
    Gaussian tail log Φ(h/2 - u) - log(1 - ...) ~ -(u - h/2)^2 / 2."""
    h, u = 5.0, np.array([60.0, -60.0, 200.0])
    got = log_count_probability(u, h)
    assert np.all(np.isfinite(got))
    assert got[0] == pytest.approx(got[1], rel=1e-12)
    tail = norm.logcdf(0.5 * h - u[0])  # the other edge's mass is negligible here
    assert got[0] == pytest.approx(tail, rel=1e-9)


@pytest.mark.parametrize(('sigma', 'offset'), [(3e-4, 0.1), (1e-4, 0.45), (1e-3, -0.3)])
def test_the_probability_is_what_the_project_encoder_gives(sigma: float,
                                                            offset: float) -> None:
    """Readings of the sensor model at a fixed angle fall on each count as often as
    P(y | x) says (binomial bound, 5 σ)."""
    angle = (7 + offset) * TWELVE_BIT
    draws = 200_000
    encoder = Encoder(TWELVE_BIT, sigma, seed=11)
    readings, _ = encoder.reader().read(np.full(draws, angle), np.full(draws, angle))
    h = TWELVE_BIT / sigma
    for count in range(4, 11):
        y = count * TWELVE_BIT
        probability = float(np.exp(log_count_probability(np.array([(angle - y) / sigma]),
                                                         h)[0]))
        seen = np.count_nonzero(np.isclose(readings, y, rtol=0.0, atol=1e-3 * TWELVE_BIT))
        bound = 5.0 * np.sqrt(draws * probability * (1.0 - probability)) + 1.0
        assert abs(seen - draws * probability) <= bound, (count, seen, draws * probability)


@pytest.mark.parametrize(('quantum', 'sigma'), [(TWELVE_BIT, 3e-4), (TWELVE_BIT, 1e-3),
                                                (1e-3, 1e-5)])
def test_the_deviance_residual_squares_to_twice_the_negative_log_likelihood(
        quantum: float, sigma: float) -> None:
    table = DevianceTable.build(quantum, sigma)
    used = table.sigma
    h = quantum / used
    error = np.linspace(-0.5 * quantum - 30.0 * used, 0.5 * quantum + 30.0 * used, 4001)
    r, slope = table.evaluate(error)
    u = error / used
    deviance = 2.0 * (log_count_probability(np.zeros(1), h)[0] - log_count_probability(u, h))
    assert np.allclose(r ** 2, deviance, rtol=1e-3, atol=1e-6)
    assert np.array_equal(np.sign(r), np.sign(error))  # odd: signed by model - reading
    assert np.all(np.diff(r) > 0.0)  # monotone, so the fit has one minimum per sample
    assert np.all(slope > 0.0)
    numeric = np.gradient(r, error)
    assert np.allclose(slope[1:-1], numeric[1:-1], rtol=0.02,
                       atol=0.02 * float(np.max(numeric)))
    exact = np.sign(u) * np.sqrt(np.maximum(deviance, 0.0))
    assert np.max(np.abs(r - exact)) <= 1e-4 * max(1.0, float(np.max(np.abs(exact))))


def test_smooth_through_zero_error() -> None:
    """r has a finite, continuous slope at 0 (what Gauss-Newton needs)."""
    table = DevianceTable.build(TWELVE_BIT, 3e-4)
    tiny = np.array([-1e-9, 0.0, 1e-9])
    r, slope = table.evaluate(tiny)
    assert r[1] == 0.0
    assert slope[0] == slope[1] == slope[2]
    assert 0.0 < slope[1] < np.inf
    assert r[2] == pytest.approx(slope[2] * 1e-9, rel=1e-9)


def test_beyond_the_table_the_residual_goes_on_linearly() -> None:
    table = DevianceTable.build(TWELVE_BIT, 3e-4)
    edge = table.reach * table.sigma
    r, slope = table.evaluate(np.array([edge, 2.0 * edge]))
    assert r[1] == pytest.approx(r[0] + slope[0] * edge, rel=1e-9)
    assert slope[1] == slope[0]


def test_readings_not_quantised_give_plain_least_squares() -> None:
    table = DevianceTable.build(0.0, 2e-4)
    error = np.array([-1e-3, 0.0, 3e-4, 5.0])
    r, slope = table.evaluate(error)
    assert np.allclose(r, error / 2e-4, rtol=1e-12)
    assert np.allclose(slope, 1.0 / 2e-4, rtol=1e-12)


def test_no_noise_is_floored_at_a_fraction_of_the_count() -> None:
    table = DevianceTable.build(TWELVE_BIT, 0.0)
    assert table.sigma == pytest.approx(MIN_NOISE_FRACTION * TWELVE_BIT, rel=1e-12)


@pytest.mark.parametrize(('quantum', 'sigma', 'message'), [
    (0.0, 0.0, 'not both 0'), (-1e-3, 1e-4, 'q >= 0'), (1e-3, -1e-4, 'σ >= 0')])
def test_bad_table_arguments_are_refused(quantum: float, sigma: float, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        DevianceTable.build(quantum, sigma)


@pytest.mark.parametrize('error', [np.nan, np.inf, -np.inf, 1e300, -1e15])
def test_non_finite_or_huge_errors_are_a_large_finite_misfit(error: float) -> None:
    table = DevianceTable.build(TWELVE_BIT, 3e-4)
    r, slope = table.evaluate(np.array([error, 0.0, 1e-3]))
    assert np.all(np.isfinite(r)) and np.all(np.isfinite(slope))
    assert abs(r[0]) > 1e9
    assert r[1] == 0.0 and r[2] > 0.0


@pytest.mark.parametrize('h', [1e-17 / 0.04, 2.2e-16 / 0.04, 1e-12, 1e-6, 9.9e-5, 1e-4])
def test_a_count_far_finer_than_the_noise_has_a_finite_likelihood(h: float) -> None:
    """q/σ tiny (a count of a float's rounding beside a misfit of centiradians): no reading is
    impossible; the log mass is that of the Gaussian over the count, judged by quadrature over
    the count of φ(u + s)/φ(u) = exp(-u*s - s²/2) (φ(u) itself underflows far out)."""
    u = np.array([0.0, 0.3, -2.0, 7.5, 40.0, -1e3])
    got = log_count_probability(u, h)
    assert np.all(np.isfinite(got))
    for value, mine in zip(u.tolist(), got.tolist(), strict=True):
        scale = 0.5 * h
        mass, _ = quad(lambda x, v=value, c=scale: float(np.exp(-v * x * c - 0.5 * (x * c) ** 2)),
                       -1.0, 1.0, epsabs=0.0, epsrel=1e-13)
        assert mine == pytest.approx(norm.logpdf(value) + np.log(mass * scale), rel=1e-10,
                                     abs=1e-9)
    table = DevianceTable.build(1e-17, 0.04)
    assert np.all(np.isfinite(table.values)) and np.all(table.rises > 0.0)
    error = np.array([-0.1, -1e-3, 0.0, 2e-3, 0.05])
    r, slope = table.evaluate(error)
    assert np.allclose(r, error / 0.04, rtol=1e-9, atol=1e-12)  # plain least squares
    assert np.all(np.isfinite(slope))
