"""The encoder model (core/model/sensor.py): seeded, one stream per sample or per array, counts
of a fixed zero, σ as asked."""

from __future__ import annotations

import math

import numpy as np
import pytest

from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT

ANGLES = np.linspace(-3.0, 7.0, 20_001)


@pytest.mark.parametrize('encoder', [
    Encoder(TWELVE_BIT, 3e-4, 7), Encoder(0.0, 1e-3, 3), Encoder(1e-2, 0.0, 0)])
def test_the_same_seed_gives_the_same_readings(encoder: Encoder) -> None:
    first = encoder.reader().read(ANGLES, ANGLES + 1.0)
    second = encoder.reader().read(ANGLES, ANGLES + 1.0)
    assert np.array_equal(first[0], second[0]) and np.array_equal(first[1], second[1])


def test_another_seed_gives_other_noise() -> None:
    a = Encoder(TWELVE_BIT, 3e-4, 1).reader().read(ANGLES, ANGLES)[0]
    b = Encoder(TWELVE_BIT, 3e-4, 2).reader().read(ANGLES, ANGLES)[0]
    assert np.mean(a != b) > 0.1


@pytest.mark.parametrize('encoder', [Encoder(TWELVE_BIT, 3e-4, 11), Encoder(0.0, 2e-3, 5)])
def test_sample_by_sample_equals_the_array(encoder: Encoder) -> None:
    motor, load = ANGLES[:500], 0.5 - ANGLES[:500]
    whole = encoder.reader().read(motor, load)
    reader = encoder.reader()
    one = np.array([reader.read_one(float(m), float(lo)) for m, lo in zip(motor, load,
                                                                           strict=True)])
    assert np.array_equal(one[:, 0], whole[0]) and np.array_equal(one[:, 1], whole[1])


@pytest.mark.parametrize('resolution', [TWELVE_BIT, 1e-3, 0.1])
def test_noise_free_readings_are_whole_counts_within_half_a_count(resolution: float) -> None:
    motor, load = Encoder(resolution).reader().read(ANGLES, -ANGLES)
    for reading, angle in ((motor, ANGLES), (load, -ANGLES)):
        counts = reading / resolution
        assert np.max(np.abs(counts - np.round(counts))) <= 1e-9
        # q/2 at the exact midpoints, plus the rounding of q·count (a few ulp of the angle)
        slack = 4.0 * np.finfo(float).eps * np.abs(angle)
        assert np.all(np.abs(reading - angle) <= resolution / 2.0 + slack)
    assert not np.any(np.signbit(motor) & (motor == 0.0))  # no -0.0 readings


@pytest.mark.parametrize('sigma', [1e-4, 3e-4, 1e-2])
def test_the_noise_has_the_sigma_asked_and_motor_and_load_are_independent(
        sigma: float) -> None:
    n = 200_000
    motor, load = Encoder(0.0, sigma, 4).reader().read(np.zeros(n), np.ones(n))
    # σ of a sample of n normals: relative standard error 1/sqrt(2n) = 0.16 %
    assert np.std(motor) == pytest.approx(sigma, rel=0.01)
    assert np.std(load - 1.0) == pytest.approx(sigma, rel=0.01)
    assert abs(np.mean(motor)) <= 5.0 * sigma / math.sqrt(n)
    assert abs(np.corrcoef(motor, load)[0, 1]) <= 5.0 / math.sqrt(n)


def test_noise_comes_before_the_rounding() -> None:
    """A constant angle a quarter count above a count: readings are counts near it,
    and the share above is P(n > q/4) of the noise."""
    q, sigma, n = TWELVE_BIT, 0.5 * TWELVE_BIT, 100_000
    motor, _ = Encoder(q, sigma, 9).reader().read(np.full(n, 0.25 * q), np.zeros(n))
    counts = np.round(motor / q)
    assert np.max(np.abs(counts)) <= 4.0  # beyond needs |n| > 3.25q = 6.5σ
    expected = 0.5 * math.erfc((0.25 * q) / (sigma * math.sqrt(2.0)))  # P(0.25q + n > 0.5q)
    assert np.mean(counts >= 1.0) == pytest.approx(expected, abs=5.0 * math.sqrt(
        expected / n))


@pytest.mark.parametrize(('field', 'value', 'match'), [
    ('resolution', -1.0, 'resolution must be finite'),
    ('noise', math.nan, 'noise must be finite'),
    ('noise', True, 'noise must be a number'),
    ('seed', -1, 'seed must be an integer'),
])
def test_bad_settings_are_refused(field: str, value: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        Encoder(**{field: value})  # type: ignore[arg-type]
