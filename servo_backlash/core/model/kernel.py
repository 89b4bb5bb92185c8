"""The hybrid state machine of eqs. (1)-(4) over a flat state vector: the one copy of its
transitions and of ``simulate``'s run loop.

The state is a vector ``st`` (slots below: the plant's own variables, then its current
closed-form piece) and the model constants a vector ``p``. The transitions: a velocity zero
(the motor sticks if |K*θe| <= C, eq. 4, else it reverses), contact with the far side of the
gap (eq. 3), separation when a pushing motor turns back, an input or parameter change
(breakaway when |K*θe| > C), and the cascade guard (``MAX_EVENTS_AT_ONE_INSTANT``). A gap
piece locates its contact only when it is needed (``has_event_by``), so a plant advanced in
many short steps pays for the root finding once.

Two builds of the same functions: plain Python (``st``, ``p``, ``counts`` lists; events
appended to a list) for ``Plant`` (plant.py) and simulate's engine='python' (pieces sampled by
numpy, ``pieces.py``), and numba (``compiled_simulation()``: numpy vectors, events written into
a table, samples by the scalar closed forms or by anchors, below) for engine='compiled'. They
differ only in ``_log`` (the event sink) and ``sample`` (the sampler); every event comes from
the same scalar code, so the two agree to the last bit up to differences of the libm.

Sampling by anchors, on a uniform grid where ``closed_form.anchors_hold`` (at least two blocks
of ``ANCHOR_BLOCK`` samples, the rounding of the grid times short against the piece's time
scale): the exponentials and sinusoids only at the first sample of every block and at the
offsets δ_j of the first block's samples from its start; in between a few products per sample
(e^{-(a+δ)} - 1 = m_a + m_d + m_a*m_d with m = expm1(-·), which keeps the relative precision of
m near the piece start, and φ2 by its series there; a sinusoid's P·U_j + Q·V_j). The offsets of
a later block differ from δ_j by the rounding of the absolute grid times (ε, up to ulp(t)), so
each sample is then moved to its own time by a second-order Taylor step, the derivatives taken
from eq. 1; left out: ε³·θm‴/6, at most (ε·rate)³/6 <= 1.7e-19 of the amplitude.

``numba`` is optional (``available()``). ``compiled_simulation()`` compiles on first use
(docs/limits.md, "Compiled engine") into a disk cache,
``$XDG_CACHE_HOME/servo_backlash/numba/<hash>`` (default ``~/.cache``), that later processes
load; where none can be made, every process compiles. The hash covers this file,
``closed_form.py`` and the numba version: numba's own cache checks only the file that defines
each function, so it would keep the old machine code of a closed form changed in
``closed_form.py``. (numba reads its cache directory from the process-wide
``numba.config.CACHE_DIR`` when a dispatcher is made: it is set for those moments only, under
the compile lock; other numba code making dispatchers in another thread at that very moment
would see it too.)
"""

from __future__ import annotations

from collections.abc import Callable
import functools
import hashlib
import importlib.util
import math
import os
from pathlib import Path
import threading
import types
from typing import Any

import numpy as np

from servo_backlash.core.model import closed_form, pieces
from servo_backlash.core.model.closed_form import (
    ANCHOR_BLOCK,
    anchors_hold,
    CONTACT_CODE,
    contact_next_event,
    contact_state,
    contact_terms,
    gap_next_event,
    gap_state,
    gap_travel_terms,
    gap_velocity_zero_tau,
    NO_EVENT,
    phi2,
    PHI2_SERIES_LIMIT,
    VELOCITY_ZERO_CODE,
)
from servo_backlash.core.model.params import PlantParams

__all__ = ['available', 'compiled_simulation', 'STATE_SIZE', 'EVENT_FIELDS', 'EVENT_KIND_NAMES',
           'param_vector', 'piece_state', 'event_time', 'has_event_by', 'stick', 'begin',
           'restart', 'run_until', 'sample', 'run_schedule', 'MAX_EVENTS_AT_ONE_INSTANT']

# Slots of the state vector ``st`` (float64): the plant's own variables, then its piece.
TIME, INPUT, LOAD, SIDE = 0, 1, 2, 3
KIND, T0, THETA0, OMEGA0, DIRECTION = 4, 5, 6, 7, 8
# Piece constants: gap (T_m, w∞, distance to the far side), contact (K, T_m, equilibrium θ*).
COEF_A, COEF_B, COEF_C = 9, 10, 11
# The next event: τ from T0 [s] and its closed_form code; UNLOCATED: a gap piece's, not yet
# located (EVENT_TAU then NaN).
EVENT_TAU, EVENT_CODE = 12, 13
STATE_SIZE = 14
UNLOCATED = -1

STUCK_PIECE, GAP_PIECE, CONTACT_PIECE = 0.0, 1.0, 2.0

# Slots of the parameter vector: K, T_m, C, α, C/K, θ_d (the drive acts on θi + θ_d; st[INPUT]
# and the event rows keep θi as commanded).
P_GAIN, P_TIME_CONSTANT, P_FRICTION, P_ALPHA, P_DEAD_BAND, P_OFFSET = 0, 1, 2, 3, 4, 5

# Codes of the event kinds: their index here (the values of plant.EventKind); -1: none.
EVENT_KIND_NAMES = ('reversal', 'stick', 'breakaway', 'contact', 'separation', 'input_change',
                    'parameter_change', 'reset')
NO_LOG = -1
(K_REVERSAL, K_STICK, K_BREAKAWAY, K_CONTACT, K_SEPARATION, K_INPUT_CHANGE, K_PARAMETER_CHANGE,
 K_RESET) = range(len(EVENT_KIND_NAMES))
# Fields of an event row: time, kind, θm, θm', θo, θi, direction, side.
EVENT_FIELDS = 8

# counts[N_EVENTS]: events logged; counts[OVERFLOW]: 1 once one more did not fit in ROOM.
N_EVENTS, OVERFLOW, ROOM = 0, 1, 2
# Status of a run.
OK, FULL, CASCADE = 0, 1, 2

# More events than this at one instant: a cascade (a bug or a degenerate state), not physics.
MAX_EVENTS_AT_ONE_INSTANT = 64
# Up to this many samples a piece is evaluated sample by sample in plain Python too (numpy's
# per-call overhead dominates there).
SCALAR_SAMPLES = 16


def param_vector(params: PlantParams) -> list[float]:
    """The constants as the vector ``p``: K, T_m, C, α, C/K, θ_d."""
    return [params.velocity_constant, params.motor_time_constant, params.coulomb_friction,
            params.backlash_half_width, params.dead_band, params.input_offset]


# --- the state machine ----------------------------------------------------------------------

def piece_state(st: Any, tau: float) -> tuple[float, float]:
    """(θm [rad], θm' [rad/s]) τ [s] after the current piece's start."""
    kind = st[KIND]
    if kind == GAP_PIECE:
        return gap_state(st[THETA0], st[OMEGA0], st[COEF_A], st[COEF_B], tau)
    if kind == CONTACT_PIECE:
        return contact_state(st[THETA0], st[OMEGA0], st[COEF_A], st[COEF_B], st[COEF_C], tau)
    return st[THETA0], 0.0


def event_time(st: Any) -> float:
    """Absolute time of the current piece's next event [s] (inf if none), located if need be."""
    if st[EVENT_CODE] == UNLOCATED:
        tau, code = gap_next_event(
            st[DIRECTION], st[OMEGA0], st[COEF_A], st[COEF_B], st[COEF_C])
        st[EVENT_TAU] = tau
        st[EVENT_CODE] = code
    return st[T0] + st[EVENT_TAU]


def has_event_by(st: Any, time: float) -> bool:
    """Whether the next event happens at or before ``time`` [s], without locating a gap's
    contact that clearly lies beyond it: the travel up to ``time`` (widened by a few ulp of the
    absolute times, which round t0 + τ) falls short of the far side by far more than its
    rounding error (1e-9 of the terms)."""
    distance = st[COEF_C]
    if st[EVENT_CODE] == UNLOCATED and 0.0 < distance < math.inf:
        t0, direction, omega0, tc, w_inf = (
            st[T0], st[DIRECTION], st[OMEGA0], st[COEF_A], st[COEF_B])
        latest = max(abs(time), abs(t0))
        horizon = time - t0 + 4.0 * (math.nextafter(latest, math.inf) - latest)
        tau_zero = gap_velocity_zero_tau(direction, omega0, tc, w_inf)
        if 0.0 <= horizon < tau_zero:
            ahead, braking = gap_travel_terms(omega0, tc, w_inf, horizon)
            travel = direction * tc * (ahead + braking)
            margin = 1e-9 * (tc * (abs(ahead) + abs(braking)) + distance) + 1e-290
            if travel < distance - margin:
                return False
    return event_time(st) <= time


def _event_row(st: Any, p: Any, kind: int, theta: float,
               omega: float) -> tuple[float, int, float, float, float, float, float, float]:
    """An event at st[TIME] with the state just after it (mode from the current piece)."""
    side = st[SIDE]
    load = theta - side * p[P_ALPHA] if side != 0.0 else st[LOAD]
    return st[TIME], kind, theta, omega, load, st[INPUT], st[DIRECTION], side


def _log(st: Any, p: Any, events: Any, counts: Any, kind: int, theta: float,
         omega: float) -> None:
    """The event sink of the plain-Python build: a row appended to the list ``events``."""
    n = counts[N_EVENTS]
    if n >= counts[ROOM]:
        counts[OVERFLOW] = 1
        return
    events.append(_event_row(st, p, kind, theta, omega))
    counts[N_EVENTS] = n + 1


def _log_into_table(st: Any, p: Any, events: Any, counts: Any, kind: int, theta: float,
                    omega: float) -> None:
    """The event sink of the compiled build: the row written into the table ``events``."""
    n = counts[N_EVENTS]
    if n >= counts[ROOM]:
        counts[OVERFLOW] = 1
        return
    time, code, theta, omega, load, value, direction, side = _event_row(
        st, p, kind, theta, omega)
    events[n, 0], events[n, 1], events[n, 2], events[n, 3] = time, code, theta, omega
    events[n, 4], events[n, 5], events[n, 6], events[n, 7] = load, value, direction, side
    counts[N_EVENTS] = n + 1


def stick(st: Any, theta: float) -> None:
    """A stuck piece at θ [rad] from st[TIME] on."""
    st[KIND] = STUCK_PIECE
    st[T0] = st[TIME]
    st[THETA0] = theta
    st[OMEGA0] = 0.0
    st[DIRECTION] = 0.0
    st[EVENT_TAU] = math.inf
    st[EVENT_CODE] = NO_EVENT


def _rest_direction(st: Any, p: Any, theta: float) -> float:
    """At rest at θ: 0 if the motor sticks (|K*(θi + θ_d - θo)| <= C, eq. 4), else the
    drive's sign."""
    side = st[SIDE]
    load = theta - side * p[P_ALPHA] if side != 0.0 else st[LOAD]
    drive = p[P_GAIN] * (st[INPUT] + p[P_OFFSET] - load)
    if abs(drive) <= p[P_FRICTION]:
        return 0.0
    return 1.0 if drive > 0.0 else -1.0


def _move(st: Any, p: Any, events: Any, counts: Any, theta: float, omega: float,
          direction: float, first: int) -> None:
    """Start moving in ``direction``; log ``first``, then the separation if it happens."""
    alpha = p[P_ALPHA]
    separated = False
    side = st[SIDE]
    if side != 0.0 and side != direction:
        if alpha == 0.0:
            st[SIDE] = direction
        else:
            st[LOAD] = theta - side * alpha
            st[SIDE] = 0.0
            separated = True
    st[T0] = st[TIME]
    st[THETA0] = theta
    st[OMEGA0] = omega
    st[DIRECTION] = direction
    if st[SIDE] != 0.0:
        equilibrium = (st[INPUT] + p[P_OFFSET]) + direction * (alpha - p[P_DEAD_BAND])
        tau = contact_next_event(theta, omega, p[P_GAIN], p[P_TIME_CONSTANT], equilibrium)
        st[KIND] = CONTACT_PIECE
        st[COEF_A] = p[P_GAIN]
        st[COEF_B] = p[P_TIME_CONSTANT]
        st[COEF_C] = equilibrium
        st[EVENT_TAU] = tau
        st[EVENT_CODE] = VELOCITY_ZERO_CODE if math.isfinite(tau) else NO_EVENT
    else:
        far_side = st[LOAD] + direction * alpha
        st[KIND] = GAP_PIECE
        st[COEF_A] = p[P_TIME_CONSTANT]
        st[COEF_B] = (p[P_GAIN] * (st[INPUT] + p[P_OFFSET] - st[LOAD])
                      - direction * p[P_FRICTION])
        st[COEF_C] = max(direction * (far_side - theta), 0.0)
        st[EVENT_TAU] = math.nan
        st[EVENT_CODE] = UNLOCATED
    if first != NO_LOG:
        _log(st, p, events, counts, first, theta, omega)
    if separated:
        _log(st, p, events, counts, K_SEPARATION, theta, omega)


def _handle_event(st: Any, p: Any, events: Any, counts: Any) -> None:
    """The current piece's event, at st[TIME] = its time: contact, then (if the motor does not
    go on into the load) the velocity zero: an extremum of θm, a stick or a reversal."""
    theta, omega = piece_state(st, st[EVENT_TAU])
    direction = st[DIRECTION]
    if st[EVENT_CODE] == CONTACT_CODE:
        theta = st[LOAD] + direction * p[P_ALPHA]
        st[SIDE] = direction
        if omega * direction > 0.0:
            _move(st, p, events, counts, theta, omega, direction, NO_LOG)
            _log(st, p, events, counts, K_CONTACT, theta, omega)
            return
        _log(st, p, events, counts, K_CONTACT, theta, 0.0)
    new_direction = _rest_direction(st, p, theta)
    if new_direction == 0.0:
        stick(st, theta)
        _log(st, p, events, counts, K_STICK, theta, 0.0)
    else:
        _move(st, p, events, counts, theta, 0.0, new_direction, K_REVERSAL)


def begin(st: Any, p: Any, events: Any, counts: Any, theta: float, omega: float,
          kind: int) -> None:
    """A new piece from θ [rad], θ' [rad/s] at st[TIME], after logging ``kind`` (NO_LOG:
    none): moving on, or at rest sticking (eq. 4) or breaking away."""
    was_stuck = st[DIRECTION] == 0.0
    if kind != NO_LOG:
        _log(st, p, events, counts, kind, theta, omega)
    if omega != 0.0:
        _move(st, p, events, counts, theta, omega, 1.0 if omega > 0.0 else -1.0, NO_LOG)
        return
    direction = _rest_direction(st, p, theta)
    if direction == 0.0:
        stick(st, theta)
    else:
        _move(st, p, events, counts, theta, 0.0, direction,
              K_BREAKAWAY if was_stuck else NO_LOG)


def restart(st: Any, p: Any, events: Any, counts: Any, kind: int) -> None:
    """A new piece from the current state (after an input or parameter change ``kind``)."""
    theta, omega = piece_state(st, st[TIME] - st[T0])
    if st[SIDE] != 0.0:
        st[LOAD] = theta - st[SIDE] * p[P_ALPHA]
    begin(st, p, events, counts, theta, omega, kind)


def run_until(st: Any, p: Any, events: Any, counts: Any, to_time: float) -> int:
    """Every event up to ``to_time`` [s], then the time set to it; a status (OK, FULL: the
    event room ran out, CASCADE: more than MAX_EVENTS_AT_ONE_INSTANT at one instant)."""
    same_instant = 0
    while has_event_by(st, to_time):
        time = st[T0] + st[EVENT_TAU]
        same_instant = same_instant + 1 if time == st[TIME] else 0
        if same_instant > MAX_EVENTS_AT_ONE_INSTANT:
            return CASCADE
        st[TIME] = time
        _handle_event(st, p, events, counts)
        if counts[OVERFLOW]:
            return FULL
    st[TIME] = to_time
    return OK


# --- sampling -------------------------------------------------------------------------------

def sample(st: Any, p: Any, times: Any, lo: int, hi: int, uniform: bool, inputs: Any,
           motor: Any, velocity: Any, load: Any) -> None:
    """The current piece at times[lo:hi] [s] into the four output columns (plain Python:
    numpy per piece, ``pieces.py``; ``uniform``: the times are a sample grid)."""
    if hi - lo <= SCALAR_SAMPLES:
        t0 = st[T0]
        for i, t in enumerate(times[lo:hi].tolist(), lo):
            motor[i], velocity[i] = piece_state(st, t - t0)
    else:
        kind = st[KIND]
        if kind == GAP_PIECE:
            pieces.fill_gap(times[lo:hi], st[T0], st[THETA0], st[OMEGA0], st[COEF_A],
                            st[COEF_B], motor[lo:hi], velocity[lo:hi], load[lo:hi])
        elif kind == CONTACT_PIECE:
            pieces.fill_contact(times[lo:hi], st[T0], st[THETA0], st[OMEGA0], st[COEF_A],
                                st[COEF_B], st[COEF_C], uniform, motor[lo:hi],
                                velocity[lo:hi])
        else:
            motor[lo:hi] = st[THETA0]
            velocity[lo:hi] = 0.0
    inputs[lo:hi] = st[INPUT]
    side = st[SIDE]
    if side != 0.0:
        np.subtract(motor[lo:hi], side * p[P_ALPHA], out=load[lo:hi])
    else:
        load[lo:hi] = st[LOAD]


def _sample_gap(st: Any, times: Any, lo: int, hi: int, uniform: bool, motor: Any,
                velocity: Any) -> None:
    """θm [rad], θm' [rad/s] of a gap piece at times[lo:hi] [s]: with x = τ/T_m and
    m = e^{-x} - 1, θm = θ0 + T_m*(w∞*φ2(x) - ω0*m), θm' = ω0 + (ω0 - w∞)*m (φ2 = x + m, by
    its series below x = 0.125); by anchors, each sample stepped to its own time
    (θm'' = (w∞ - θm')/T_m, θm‴ = -θm''/T_m)."""
    t0, theta0, omega0 = st[T0], st[THETA0], st[OMEGA0]
    tc, w_inf = st[COEF_A], st[COEF_B]
    if not (uniform and anchors_hold(hi - lo, times[lo], times[hi - 1], 1.0 / tc)):
        for i in range(lo, hi):
            motor[i], velocity[i] = gap_state(theta0, omega0, tc, w_inf, times[i] - t0)
        return
    steps = np.empty(ANCHOR_BLOCK)
    m_steps = np.empty(ANCHOR_BLOCK)
    for j in range(ANCHOR_BLOCK):
        steps[j] = times[lo + j] - times[lo]
        m_steps[j] = math.expm1(-steps[j] / tc)
    for start in range(lo, hi, ANCHOR_BLOCK):
        tau_a = times[start] - t0
        m_a = math.expm1(-tau_a / tc)
        head = tau_a / tc < PHI2_SERIES_LIMIT  # (a loop invariant: the loop is unswitched)
        for i in range(start, min(start + ANCHOR_BLOCK, hi)):
            j = i - start
            m = m_a + m_steps[j] + m_a * m_steps[j]
            x = (tau_a + steps[j]) / tc
            phi = phi2(x) if head and x < PHI2_SERIES_LIMIT else x + m  # (x + m cancels near 0)
            theta = theta0 + tc * (w_inf * phi - omega0 * m)
            omega = omega0 + (omega0 - w_inf) * m
            eps = (times[i] - times[start]) - steps[j]
            accel = (w_inf - omega) / tc
            motor[i] = theta + eps * (omega + 0.5 * eps * accel)
            velocity[i] = omega + eps * (accel - 0.5 * eps * accel / tc)


def _sample_contact(st: Any, times: Any, lo: int, hi: int, uniform: bool, motor: Any,
                    velocity: Any) -> None:
    """θm [rad], θm' [rad/s] of a contact piece at times[lo:hi] [s]; underdamped, by anchors:
    e^{-ρτ}(a·cos λτ + b·sin λτ) as P·U_j + Q·V_j with P, Q at the anchors and U_j, V_j at the
    offsets, each sample stepped to its own time (θm'' = -ω_n²*(θm - θ*) - 2ρ*θm',
    θm‴ = -ω_n²*θm' - 2ρ*θm'')."""
    t0, theta0, omega0 = st[T0], st[THETA0], st[OMEGA0]
    gain, tc, equilibrium = st[COEF_A], st[COEF_B], st[COEF_C]
    x0, v0, rho, wn2, disc = contact_terms(theta0, omega0, gain, tc, equilibrium)
    if disc <= 0.0 or not (
            uniform and anchors_hold(hi - lo, times[lo], times[hi - 1], math.sqrt(wn2))):
        for i in range(lo, hi):
            motor[i], velocity[i] = contact_state(
                theta0, omega0, gain, tc, equilibrium, times[i] - t0)
        return
    lam = math.sqrt(disc) * rho
    b_theta = (v0 + rho * x0) / lam
    b_omega = -(wn2 * x0 + rho * v0) / lam
    steps = np.empty(ANCHOR_BLOCK)
    u = np.empty(ANCHOR_BLOCK)
    w = np.empty(ANCHOR_BLOCK)
    for j in range(ANCHOR_BLOCK):
        steps[j] = times[lo + j] - times[lo]
        decay = math.exp(-rho * steps[j])
        u[j] = decay * math.cos(lam * steps[j])
        w[j] = decay * math.sin(lam * steps[j])
    for start in range(lo, hi, ANCHOR_BLOCK):
        tau = times[start] - t0
        decay = math.exp(-rho * tau)
        cos, sin = math.cos(lam * tau), math.sin(lam * tau)
        p_theta = decay * (x0 * cos + b_theta * sin)
        q_theta = decay * (b_theta * cos - x0 * sin)
        p_omega = decay * (v0 * cos + b_omega * sin)
        q_omega = decay * (b_omega * cos - v0 * sin)
        for i in range(start, min(start + ANCHOR_BLOCK, hi)):
            j = i - start
            x = p_theta * u[j] + q_theta * w[j]
            v = p_omega * u[j] + q_omega * w[j]
            eps = (times[i] - times[start]) - steps[j]
            accel = -(wn2 * x + 2.0 * rho * v)
            jerk = -(wn2 * v + 2.0 * rho * accel)
            motor[i] = equilibrium + (x + eps * (v + 0.5 * eps * accel))
            velocity[i] = v + eps * (accel + 0.5 * eps * jerk)


def _sample_each(st: Any, p: Any, times: Any, lo: int, hi: int, uniform: bool, inputs: Any,
                 motor: Any, velocity: Any, load: Any) -> None:
    """``sample`` of the compiled build: each sample by the scalar closed forms or by
    anchors."""
    kind = st[KIND]
    if kind == GAP_PIECE:
        _sample_gap(st, times, lo, hi, uniform, motor, velocity)
    elif kind == CONTACT_PIECE:
        _sample_contact(st, times, lo, hi, uniform, motor, velocity)
    else:
        motor[lo:hi] = st[THETA0]
        velocity[lo:hi] = 0.0
    inputs[lo:hi] = st[INPUT]
    side = st[SIDE]
    if side != 0.0:
        offset = side * p[P_ALPHA]
        for i in range(lo, hi):
            load[i] = motor[i] - offset
    else:
        load[lo:hi] = st[LOAD]


# --- the run loop ---------------------------------------------------------------------------

def run_schedule(p: Any, st: Any, step_times: Any, step_values: Any, t_end: float,
                 uniform: bool, rate: float, table: Any, events: Any, counts: Any,
                 final: Any) -> int:
    """simulate's loop: rows 1-4 of ``table`` (θi, θm, θm', θo) at the times of row 0
    (ascending; ``uniform``: a sample grid; with ``rate`` > 0 [Hz] row 0 is first set to
    st[TIME] + k/rate, rounded as numpy's arange/rate + t0), each piece sampled up to the next
    input change or event, which is then handled; at the end the state at ``t_end`` into
    ``final`` (θm, θm'). Returns a status (see ``run_until``)."""
    times, inputs, motor, velocity, load = table[0], table[1], table[2], table[3], table[4]
    if rate > 0.0:
        t0 = st[TIME]
        for k in range(times.size):
            times[k] = k / rate + t0
    done = 0
    index = 0
    while True:
        t_input = step_times[index] if index < len(step_times) else math.inf
        next_event = event_time(st)
        boundary = min(t_input, next_event)
        upto = int(np.searchsorted(times, boundary))
        if upto > done:
            sample(st, p, times, done, upto, uniform, inputs, motor, velocity, load)
            done = upto
        if boundary > t_end:
            break
        status = run_until(st, p, events, counts, boundary)
        if status != OK:
            return status
        if t_input <= next_event:
            st[INPUT] = step_values[index]
            restart(st, p, events, counts, K_INPUT_CHANGE)
            index += 1
        if counts[OVERFLOW]:
            return FULL
    status = run_until(st, p, events, counts, t_end)
    final[0], final[1] = piece_state(st, st[TIME] - st[T0])
    return status


# --- the compiled build ---------------------------------------------------------------------

_KERNEL = (piece_state, event_time, has_event_by, _event_row, stick, _rest_direction, _move,
           _handle_event, begin, restart, run_until, _sample_gap, _sample_contact,
           run_schedule)
# The compiled build's own event sink and sampler, under the names the kernel calls.
_COMPILED_AS = {'_log': _log_into_table, 'sample': _sample_each}
_CLOSED_FORMS = ('phi2', 'ulp_bracket', 'anchors_hold', 'gap_state', 'gap_velocity',
                 'gap_travel_terms', 'gap_travel', 'gap_velocity_zero_tau', 'gap_next_event',
                 '_gap_grow_bracket', '_gap_solve_contact', 'contact_terms', 'contact_state',
                 'contact_next_event')


def available() -> bool:
    """Whether numba can be imported (engine='compiled' needs it)."""
    return importlib.util.find_spec('numba') is not None


_COMPILE_LOCK = threading.Lock()


def compiled_simulation() -> Callable[..., int]:
    """``_compile()``, once per process (thread-safe: one thread compiles, others wait)."""
    with _COMPILE_LOCK:
        return _compile()


@functools.cache
def _compile() -> Callable[..., int]:
    """``run_schedule`` compiled with everything it calls (on the first call).

    Each function is compiled from a copy sharing one namespace, in which every name of this
    module and of ``closed_form`` is bound and the functions are replaced by their compiled
    versions (``_log`` and ``sample`` by those of ``_COMPILED_AS``): the Python originals stay
    plain functions for ``Plant`` and engine='python'.
    """
    if not available():
        raise RuntimeError(
            "engine='compiled' needs numba, which is not installed (pip install numba)")
    try:
        import numba
    except ImportError as error:  # installed but broken (e.g. a numpy it does not support)
        raise RuntimeError(
            f"engine='compiled' needs numba, which fails to import: {error}") from None

    namespace: dict[str, Any] = {**vars(closed_form), **globals()}
    functions = [(name, getattr(closed_form, name)) for name in _CLOSED_FORMS]
    functions += [(function.__name__, function) for function in _KERNEL]
    functions += list(_COMPILED_AS.items())
    cache_dir = _cache_dir(numba.__version__)
    config: Any = numba.config  # (its settings are set at import: untyped)
    saved = config.CACHE_DIR
    try:
        if cache_dir is not None:
            config.CACHE_DIR = cache_dir  # read when each dispatcher is made
        for name, function in functions:
            copy = types.FunctionType(
                function.__code__, namespace, function.__name__, function.__defaults__)
            namespace[name] = numba.njit(cache=cache_dir is not None, nogil=True)(copy)
    finally:
        config.CACHE_DIR = saved
    compiled: Callable[..., int] = namespace['run_schedule']
    # Compile now, for the argument types of simulate's call: a stuck plant, two samples.
    params = np.array([1.0, 1.0, 1.0, 0.0, 1.0, 0.0])
    state = np.zeros(STATE_SIZE)
    state[EVENT_TAU] = math.inf
    counts = np.array([0, 0, 4], dtype=np.int64)
    compiled(params, state, np.zeros(1), np.zeros(1), 1.0, True, 1.0, np.zeros((5, 2)),
             np.empty((4, EVENT_FIELDS)), counts, np.empty(2))
    return compiled


def _cache_dir(numba_version: str) -> str | None:
    """The disk cache for this kernel's sources and numba version, made if needed (None if
    it cannot be)."""
    digest = hashlib.sha256(numba_version.encode())
    base = os.environ.get('XDG_CACHE_HOME', '')
    if not os.path.isabs(base):  # unset or relative: ignored, as the XDG spec says
        base = os.path.join(os.path.expanduser('~'), '.cache')
    try:
        for source in (closed_form.__file__, __file__):
            digest.update(Path(source).read_bytes())
        path = os.path.join(base, 'servo_backlash', 'numba', digest.hexdigest()[:16])
        os.makedirs(path, exist_ok=True)
    except OSError:
        return None
    return path if os.access(path, os.W_OK) else None
