"""identify on trajectory-commanded records: a new input value at every 1 ms tick it moves."""

from __future__ import annotations

import numpy as np
import pytest
from stamp_jitter import jittered
from trapezoid import trapezoid_record

from servo_backlash.core.identify.identification import identify, IdentifyOptions
from servo_backlash.core.identify.problem import window_ends
from servo_backlash.core.identify.start import tracking_start
from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT
from servo_backlash.core.model.simulate import simulate_at


def _record(params: PlantParams, seconds: float) -> tuple[np.ndarray, ...]:
    """Jittered 1 kHz stamps, 12-bit readings; out and back by 1 rad at 1 rad/s, 4 rad/s²."""
    rng = np.random.default_rng(9)
    count = int(seconds * 1000.0)
    times = np.sort(np.clip(jittered(rng, count), 0.0, None))
    ticks = np.arange(count) / 1000.0
    tau = ticks % 3.0  # moves at 0.5 s and 2.0 s of every 3 s
    ramp = np.clip(tau - 0.5, 0.0, 1.25)
    moved = np.minimum(np.minimum(2.0 * ramp ** 2, ramp - 0.125),
                       1.0 - 2.0 * np.clip(1.25 - ramp, 0.0, None) ** 2)
    moved = np.where(ramp < 0.25, 2.0 * ramp ** 2, np.where(ramp > 1.0, moved, ramp - 0.125))
    values = np.where(tau < 2.0, moved, 1.0 - np.interp(tau, [2.0, 3.0], [0.0, 1.0]))
    keep = np.flatnonzero(np.diff(values, prepend=0.0) != 0.0)
    run = simulate_at(params, ticks[keep].tolist(), values[keep].tolist(), times,
                      encoder=Encoder(TWELVE_BIT, 3e-4, 1))
    return times, run.motor_angle, run.load_angle, ticks[keep], values[keep]


# A stiff servo (K = 150, K·T_m = 1.5) with both encoders; with the motor encoder alone such
# a servo can end in a local minimum on some BLAS kernels (docs/performance.md, trajectory
# records), so the motor-alone case is a servo of K = 10, K·T_m = 1.5.
@pytest.mark.parametrize(('observe', 'truth'), [
    ('motor', PlantParams(10.0, 0.15, 0.05, 0.05)),
    ('both', PlantParams(150.0, 0.01, 0.05, 0.05)),
])
def test_a_servo_on_a_trajectory_is_identified(observe: str, truth: PlantParams) -> None:
    times, motor, load, input_times, input_values = _record(truth, 6.0)
    seen = load if observe == 'both' else None
    start = tracking_start(times, motor, seen, input_times, input_values, 0.0)
    assert start is not None
    assert abs(start.velocity_constant / truth.velocity_constant - 1.0) < 0.5
    result = identify(times, motor, seen, input_times, input_values,
                      options=IdentifyOptions(fit_time_shift=False, fixed={'input_offset': 0.0},
                                              replicas=32))
    assert abs(result.params.velocity_constant / truth.velocity_constant - 1.0) < 1e-2
    assert abs(result.params.backlash_half_width - truth.backlash_half_width) < 2e-3


def test_windows_of_a_long_record_grow_faster() -> None:
    assert window_ends(1.0, 16.0, 2.0) == [3.0, 5.0, 9.0]  # doubling: 15 s, 2 s a period
    ends = window_ends(0.5, 25.0, 0.05)  # 490 periods: three windows
    assert len(ends) == 3 and ends[0] == 0.55 and ends[-1] < 25.0


def test_friction_traded_for_gain_is_found() -> None:
    """A stiff servo without backlash cruises at the following error (v + C)/K, which C ≈ 0
    and a K 5 % low also give. From the data's start the fit came to rest there (K 5 % off,
    C 0, the K spread 0.26 not covering the error); the start from the following error
    explains the first window better and leads to the truth (the bench's trajectory
    record: moves of 1, -2, 1.5, -0.5 rad at 1 rad/s, 25 s)."""
    truth = PlantParams(150.0, 4.0 / 150.0, 0.05, 0.0)
    times, motor, load, input_times, input_values = trapezoid_record(truth, 25.0)
    result = identify(times, motor, load, input_times, input_values,
                      options=IdentifyOptions(fit_time_shift=False, fixed={'input_offset': 0.0},
                                              replicas=64))
    estimates = {item.name: item for item in result.estimates}
    for name, tolerance in (('velocity_constant', 1e-2), ('coulomb_friction', 0.2)):
        error = abs(estimates[name].value - getattr(truth, name))
        assert error <= tolerance * getattr(truth, name), (name, estimates[name])
        assert estimates[name].spread is not None and error <= estimates[name].spread, (
            name, estimates[name])


@pytest.mark.parametrize(('product', 'republished'), [(0.5, False), (4.0, False), (4.0, True)])
def test_moves_at_several_speeds_need_no_restart(product: float, republished: bool) -> None:
    """Moves at 1, 2, 0.5 and 0.25 rad/s (4 and 20 rad/s²), a stiff servo (K = 150, C = 0,
    both encoders). K·T_m = 0.5: the regression over the whole record put T_m 100x off, and
    the start from the following error explains the first window better; K·T_m = 4: the fit
    of the first move, simulated on, misses the 2 rad/s move by 9 mrad and a window through
    it comes before the full one. Without either, the full window ended 20-30 noise floors
    off and the restarts took the fit past 1000 evaluations. ``republished``: the schedule as
    read from an input topic that a trajectory controller writes at every 1 ms tick, holds
    included (the same input: the plant's run is the same)."""
    truth = PlantParams(150.0, product / 150.0, 0.0, 0.05)
    times, motor, load, input_times, input_values = trapezoid_record(truth, 25.0, varied=True)
    if republished:
        ticks = np.arange(25_000) / 1000.0
        held = np.searchsorted(input_times, ticks, side='right') - 1
        input_values = np.where(held >= 0, input_values[np.maximum(held, 0)], 0.0)
        input_times = ticks
    result = identify(times, motor, load, input_times, input_values,
                      options=IdentifyOptions(fit_time_shift=False, fixed={'input_offset': 0.0},
                                              replicas=32))
    assert result.evaluations < 500
    for name in ('velocity_constant', 'motor_time_constant', 'backlash_half_width'):
        fitted = getattr(result.params, name)
        assert abs(fitted / getattr(truth, name) - 1.0) < 1e-3, (name, fitted)
