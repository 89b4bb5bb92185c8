"""The trapezoidal-velocity trajectory the trajectory benches and tests command: moves in
turn, each ramped at its acceleration to its speed, cruising, ramped down, then held; the
input held for each 1 ms tick, a new value at every tick it moves. ``trapezoid_record``: a
record of a servo driven by it, as ``bench_identify --trajectory`` makes them."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from stamp_jitter import jittered

from servo_backlash.core.model.params import PlantParams
from servo_backlash.core.model.sensor import Encoder, TWELVE_BIT
from servo_backlash.core.model.simulate import simulate_at

FloatArray = npt.NDArray[np.float64]

# The moves [rad], in turn, at 1 rad/s and 4 rad/s², each followed by a hold of 1.5 s.
MOVES = (1.0, -2.0, 1.5, -0.5)
SPEEDS = (1.0, 1.0, 1.0, 1.0)  # [rad/s]
ACCELERATIONS = (4.0, 4.0, 4.0, 4.0)  # [rad/s²]
# The same moves, each at a speed [rad/s] and acceleration [rad/s²] of its own.
VARIED_SPEEDS = (1.0, 2.0, 0.5, 0.25)
VARIED_ACCELERATIONS = (4.0, 20.0, 4.0, 20.0)
HOLD = 1.5  # [s]


def trapezoidal_input(duration: float, speeds: tuple[float, ...] = SPEEDS,
                      accelerations: tuple[float, ...] = ACCELERATIONS,
                      moves: tuple[float, ...] = MOVES, hold: float = HOLD,
                      begin: float = 0.5) -> tuple[FloatArray, FloatArray]:
    """(tick times [s], values [rad]) at each 1 ms tick of [0, ``duration``) where the input
    changes; the first move starts at ``begin`` [s] from 0 rad, ``moves`` repeat in turn."""
    ticks = np.arange(int(duration * 1000.0)) / 1000.0
    values = np.zeros(ticks.size)
    position, index = 0.0, 0
    while begin < duration:
        turn = index % len(moves)
        distance, speed, acceleration = moves[turn], speeds[turn], accelerations[turn]
        ramp = speed / acceleration
        cruise = abs(distance) / speed - ramp
        tau = np.clip(ticks - begin, 0.0, None)
        moved = np.where(tau < ramp, 0.5 * acceleration * tau ** 2,
                         np.where(tau < ramp + cruise, 0.5 * speed * ramp
                                  + speed * (tau - ramp),
                                  abs(distance) - 0.5 * acceleration * np.clip(
                                      2.0 * ramp + cruise - tau, 0.0, None) ** 2))
        inside = ticks >= begin
        values[inside] = position + math.copysign(1.0, distance) * moved[inside]
        position += distance
        begin += 2.0 * ramp + cruise + hold
        index += 1
    changes = np.flatnonzero(np.diff(values, prepend=0.0) != 0.0)
    return ticks[changes], values[changes]


def trapezoid_record(params: PlantParams, duration: float, varied: bool = False,
                     seed: int = 0) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray,
                                             FloatArray]:
    """(stamps, θm, θo readings, input times, input values) of ``params`` driven by
    ``trapezoidal_input`` (``varied``: at ``VARIED_SPEEDS``) from rest at 0, read at 1 kHz
    stamps jittered by ±0.2 ms by the project's 12-bit encoder, σ = 0.3 mrad (noise seed
    ``seed``, stamps seed 3000 + ``seed``)."""
    rng = np.random.default_rng(3000 + seed)
    times = np.sort(np.clip(jittered(rng, int(duration * 1000.0)), 0.0, None))
    input_times, input_values = trapezoidal_input(duration, *(
        (VARIED_SPEEDS, VARIED_ACCELERATIONS) if varied else ()))
    run = simulate_at(params, input_times.tolist(), input_values.tolist(), times,
                      encoder=Encoder(TWELVE_BIT, 3e-4, seed))
    return times, run.motor_angle, run.load_angle, input_times, input_values
