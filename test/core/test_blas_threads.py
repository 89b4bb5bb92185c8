"""``blas_threads``: one OpenBLAS thread inside, the counts before restored after."""

from __future__ import annotations

from collections.abc import Iterator
import contextlib

import numpy as np
import pytest

from servo_backlash.core.identify.blas_threads import (
    _libraries,
    blas_thread_counts,
    single_blas_thread,
)
from servo_backlash.core.identify.identification import identify, IdentifyOptions
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.simulate import simulate_at


@pytest.fixture()
def counts() -> Iterator[list[int]]:
    """The OpenBLAS of numpy's wheel is found, and set to two threads for the test."""
    before = blas_thread_counts()
    assert before, 'no OpenBLAS found in /proc/self/maps'
    for _, setter in _libraries():
        setter(2)
    yield blas_thread_counts()
    for (_, setter), count in zip(_libraries(), before, strict=True):
        setter(count)


@pytest.mark.parametrize('raises', [False, True])
def test_one_thread_inside_and_the_counts_restored(counts: list[int], raises: bool) -> None:
    assert counts == [2] * len(counts)
    outside = pytest.raises(RuntimeError, match='inside') if raises else (
        contextlib.nullcontext())
    with outside, single_blas_thread():
        assert blas_thread_counts() == [1] * len(counts)
        if raises:
            raise RuntimeError('inside')
    assert blas_thread_counts() == counts


def test_identify_leaves_the_counts_as_it_found_them(counts: list[int]) -> None:
    times = np.arange(3000) / 1000.0
    run = simulate_at(PlantParams(4.0, 1.0, 1.0, 1.0), [0.5], [4.0], times)
    result = identify(times, run.motor_angle, run.load_angle, [0.5], [4.0],
                      options=IdentifyOptions(fit_time_shift=False))
    assert result.params.velocity_constant == pytest.approx(4.0, rel=1e-6)
    assert blas_thread_counts() == counts
