"""``simulate``'s loop of events and samples as one numba-compiled kernel (engine='compiled').

The plant of ``plant.py`` handles one event at a time in Python objects (about 15 us each) and
samples each closed-form piece with a few numpy calls (about 50 us each); on a long run with
many pieces that overhead is most of the time. This module runs the same hybrid state machine
over flat arrays instead, compiled by numba: the same closed forms (the functions of
``closed_form.py``, compiled unchanged), the same event logic and order as ``Plant`` (velocity
zero: stick if |K*θe| <= C, else reverse; contact; separation; input changes), and samples
written straight into the output columns.

Samples of pieces of at least two blocks (``_BLOCK`` samples each) whose time scale is long
against the rounding of their grid times (``_anchors_hold``) are evaluated by anchors: the
exponentials and sinusoids only at the first sample of every block and at the offsets δ_j of
the first block's samples from its start, the grid being uniform; in between a few products per
sample (e^{-(a+δ)} - 1 = m_a + m_d + m_a*m_d with m = expm1(-·), which keeps the relative
precision of m near the piece start, and φ2 by its series there; a sinusoid's P·U_j + Q·V_j).
The offsets of a later block differ from δ_j by the rounding of the absolute grid times (ε, up
to ulp(t)), so each sample is then moved to its own time by a second-order Taylor step, the
derivatives taken from eq. 1; left out: ε³·θm‴/6, at most (ε·rate)³/6 <= 1.7e-19 of the
amplitude given ``ANCHOR_STEP_LIMIT``. Shorter or faster pieces are evaluated sample by sample
by the closed forms themselves. The samples agree with the Python engine to rounding; the
events are computed by the same scalar code and agree to the last bit up to differences of the
libm.

``numba`` is optional: ``available()`` says whether it imports. ``compiled_simulation()``
compiles on first use (5-15 s) and keeps the machine code in a disk cache,
``$XDG_CACHE_HOME/servo_backlash/numba/<hash>`` (default ``~/.cache``), that later processes load
in about a second (0.5 s of it importing numba). The hash covers this file, ``closed_form.py``
and the numba version: numba's own cache checks only the file that defines each function, so
it would keep the old machine code of a closed form changed in ``closed_form.py``. Where no
cache directory can be made the kernel is compiled in every process. (numba reads its cache
directory from the process-wide ``numba.config.CACHE_DIR`` when a dispatcher is made: it is
set for those moments only, under the compile lock; other numba code making dispatchers in
another thread at that very moment would see it too.)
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

from servo_backlash.core import closed_form
from servo_backlash.core.closed_form import (
    ANCHOR_STEP_LIMIT,
    CONTACT_CODE,
    contact_next_event,
    contact_state,
    contact_terms,
    gap_next_event,
    gap_state,
    NO_EVENT,
    phi2,
    PHI2_SERIES_LIMIT,
    VELOCITY_ZERO_CODE,
)
from servo_backlash.core.plant import _MAX_EVENTS_AT_ONE_INSTANT, EventKind

__all__ = ['available', 'compiled_simulation', 'STATE_SIZE', 'EVENT_FIELDS', 'PARAM_SIZE']

# Slots of the state vector ``st`` (float64): the plant's own variables, then its piece.
TIME, INPUT, LOAD, SIDE = 0, 1, 2, 3
KIND, T0, THETA0, OMEGA0, DIRECTION = 4, 5, 6, 7, 8
# Piece constants: gap (T_m, w∞, distance to the far side), contact (K, T_m, equilibrium θ*).
COEF_A, COEF_B, COEF_C = 9, 10, 11
EVENT_TAU, EVENT_CODE = 12, 13
STATE_SIZE = 14

STUCK_PIECE, GAP_PIECE, CONTACT_PIECE = 0.0, 1.0, 2.0

# Slots of the parameter vector: K, T_m, C, α, C/K.
P_GAIN, P_TIME_CONSTANT, P_FRICTION, P_ALPHA, P_DEAD_BAND = 0, 1, 2, 3, 4
PARAM_SIZE = 5

# Codes of the event kinds the kernel logs: their index in EVENT_KINDS; -1: no event to log.
EVENT_KINDS = (EventKind.REVERSAL, EventKind.STICK, EventKind.BREAKAWAY, EventKind.CONTACT,
               EventKind.SEPARATION, EventKind.INPUT_CHANGE)
NO_LOG = -1
K_REVERSAL, K_STICK, K_BREAKAWAY, K_CONTACT, K_SEPARATION, K_INPUT_CHANGE = range(
    len(EVENT_KINDS))
# Columns of the event table: time, kind, θm, θm', θo, θi, direction, side.
EVENT_FIELDS = 8

# counts[0]: events logged; counts[1]: 1 when the table was too small.
N_EVENTS, OVERFLOW = 0, 1
# Status of a run.
OK, FULL, CASCADE = 0, 1, 2

_BLOCK = 64


def _piece_state(st: Any, tau: float) -> tuple[float, float]:
    kind = st[KIND]
    if kind == GAP_PIECE:
        return gap_state(st[THETA0], st[OMEGA0], st[COEF_A], st[COEF_B], tau)
    if kind == CONTACT_PIECE:
        return contact_state(st[THETA0], st[OMEGA0], st[COEF_A], st[COEF_B], st[COEF_C], tau)
    return st[THETA0], 0.0


def _log(st: Any, p: Any, events: Any, counts: Any, kind: int, theta: float,
         omega: float) -> None:
    n = counts[N_EVENTS]
    if n >= events.shape[0]:
        counts[OVERFLOW] = 1
        return
    side = st[SIDE]
    events[n, 0] = st[TIME]
    events[n, 1] = kind
    events[n, 2] = theta
    events[n, 3] = omega
    events[n, 4] = theta - side * p[P_ALPHA] if side != 0.0 else st[LOAD]
    events[n, 5] = st[INPUT]
    events[n, 6] = st[DIRECTION]
    events[n, 7] = side
    counts[N_EVENTS] = n + 1


def _stick(st: Any, theta: float) -> None:
    st[KIND] = STUCK_PIECE
    st[T0] = st[TIME]
    st[THETA0] = theta
    st[OMEGA0] = 0.0
    st[DIRECTION] = 0.0
    st[EVENT_TAU] = math.inf
    st[EVENT_CODE] = NO_EVENT


def _rest_direction(st: Any, p: Any, theta: float) -> float:
    """Plant._rest_direction: 0 if the motor sticks at θ (eq. 4), else the drive's sign."""
    side = st[SIDE]
    load = theta - side * p[P_ALPHA] if side != 0.0 else st[LOAD]
    drive = p[P_GAIN] * (st[INPUT] - load)
    if abs(drive) <= p[P_FRICTION]:
        return 0.0
    return 1.0 if drive > 0.0 else -1.0


def _move(st: Any, p: Any, events: Any, counts: Any, theta: float, omega: float,
          direction: float, first: int) -> None:
    """Plant._move: start moving in ``direction``; log ``first``, then the separation."""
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
        equilibrium = st[INPUT] + direction * (alpha - p[P_DEAD_BAND])
        tau = contact_next_event(theta, omega, p[P_GAIN], p[P_TIME_CONSTANT], equilibrium)
        st[KIND] = CONTACT_PIECE
        st[COEF_A] = p[P_GAIN]
        st[COEF_B] = p[P_TIME_CONSTANT]
        st[COEF_C] = equilibrium
        st[EVENT_TAU] = tau
        st[EVENT_CODE] = VELOCITY_ZERO_CODE if math.isfinite(tau) else NO_EVENT
    else:
        terminal = p[P_GAIN] * (st[INPUT] - st[LOAD]) - direction * p[P_FRICTION]
        far_side = st[LOAD] + direction * alpha
        distance = max(direction * (far_side - theta), 0.0)
        tau, code = gap_next_event(direction, omega, p[P_TIME_CONSTANT], terminal, distance)
        st[KIND] = GAP_PIECE
        st[COEF_A] = p[P_TIME_CONSTANT]
        st[COEF_B] = terminal
        st[COEF_C] = distance
        st[EVENT_TAU] = tau
        st[EVENT_CODE] = code
    if first != NO_LOG:
        _log(st, p, events, counts, first, theta, omega)
    if separated:
        _log(st, p, events, counts, K_SEPARATION, theta, omega)


def _handle_event(st: Any, p: Any, events: Any, counts: Any) -> None:
    """Plant._handle_event, at st[TIME] = the event's time."""
    theta, omega = _piece_state(st, st[EVENT_TAU])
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
        _stick(st, theta)
        _log(st, p, events, counts, K_STICK, theta, 0.0)
    else:
        _move(st, p, events, counts, theta, 0.0, new_direction, K_REVERSAL)


def _begin(st: Any, p: Any, events: Any, counts: Any, theta: float, omega: float,
           kind: int) -> None:
    """Plant._begin."""
    was_stuck = st[DIRECTION] == 0.0
    if kind != NO_LOG:
        _log(st, p, events, counts, kind, theta, omega)
    if omega != 0.0:
        _move(st, p, events, counts, theta, omega, 1.0 if omega > 0.0 else -1.0, NO_LOG)
        return
    direction = _rest_direction(st, p, theta)
    if direction == 0.0:
        _stick(st, theta)
    else:
        _move(st, p, events, counts, theta, 0.0, direction,
              K_BREAKAWAY if was_stuck else NO_LOG)


def _restart(st: Any, p: Any, events: Any, counts: Any, kind: int) -> None:
    """Plant._restart: a new piece from the current state."""
    theta, omega = _piece_state(st, st[TIME] - st[T0])
    if st[SIDE] != 0.0:
        st[LOAD] = theta - st[SIDE] * p[P_ALPHA]
    _begin(st, p, events, counts, theta, omega, kind)


def _run_until(st: Any, p: Any, events: Any, counts: Any, to_time: float) -> int:
    """Plant.run_until: every event up to ``to_time``, then the time set to it."""
    same_instant = 0
    while st[T0] + st[EVENT_TAU] <= to_time:
        event_time = st[T0] + st[EVENT_TAU]
        same_instant = same_instant + 1 if event_time == st[TIME] else 0
        if same_instant > _MAX_EVENTS_AT_ONE_INSTANT:
            return CASCADE
        st[TIME] = event_time
        _handle_event(st, p, events, counts)
        if counts[OVERFLOW]:
            return FULL
    st[TIME] = to_time
    return OK


def _anchors_hold(times: Any, lo: int, hi: int, rate: float) -> bool:
    """Whether times[lo:hi] may be sampled by anchors: two blocks at least, and the rounding
    of the grid times (<= 2.3e-16*|t|) short against the time scale 1/rate [s] of the piece
    (ANCHOR_STEP_LIMIT)."""
    if hi - lo < 2 * _BLOCK:
        return False
    latest = max(abs(times[lo]), abs(times[hi - 1]))
    return latest * 2.3e-16 * rate <= ANCHOR_STEP_LIMIT


def _sample_gap(st: Any, times: Any, lo: int, hi: int, motor: Any, velocity: Any) -> None:
    """θm [rad], θm' [rad/s] of a gap piece at times[lo:hi] [s]: with x = τ/T_m and
    m = e^{-x} - 1, θm = θ0 + T_m*(w∞*φ2(x) - ω0*m), θm' = ω0 + (ω0 - w∞)*m (φ2 = x + m, by
    its series below x = 0.125); by anchors, each sample stepped to its own time
    (θm'' = (w∞ - θm')/T_m, θm‴ = -θm''/T_m)."""
    t0, theta0, omega0 = st[T0], st[THETA0], st[OMEGA0]
    tc, w_inf = st[COEF_A], st[COEF_B]
    if not _anchors_hold(times, lo, hi, 1.0 / tc):
        for i in range(lo, hi):
            motor[i], velocity[i] = gap_state(theta0, omega0, tc, w_inf, times[i] - t0)
        return
    steps = np.empty(_BLOCK)
    m_steps = np.empty(_BLOCK)
    for j in range(_BLOCK):
        steps[j] = times[lo + j] - times[lo]
        m_steps[j] = math.expm1(-steps[j] / tc)
    for start in range(lo, hi, _BLOCK):
        tau_a = times[start] - t0
        m_a = math.expm1(-tau_a / tc)
        head = tau_a / tc < PHI2_SERIES_LIMIT  # (a loop invariant: the loop is unswitched)
        for i in range(start, min(start + _BLOCK, hi)):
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


def _sample_contact(st: Any, times: Any, lo: int, hi: int, motor: Any,
                    velocity: Any) -> None:
    """θm [rad], θm' [rad/s] of a contact piece at times[lo:hi] [s]; underdamped and long:
    e^{-ρτ}(a·cos λτ + b·sin λτ) as P·U_j + Q·V_j with P, Q at the anchors and U_j, V_j at the
    offsets, each sample stepped to its own time (θm'' = -ω_n²*(θm - θ*) - 2ρ*θm',
    θm‴ = -ω_n²*θm' - 2ρ*θm'')."""
    t0, theta0, omega0 = st[T0], st[THETA0], st[OMEGA0]
    gain, tc, equilibrium = st[COEF_A], st[COEF_B], st[COEF_C]
    x0, v0, rho, wn2, disc = contact_terms(theta0, omega0, gain, tc, equilibrium)
    if disc <= 0.0 or not _anchors_hold(times, lo, hi, math.sqrt(wn2)):
        for i in range(lo, hi):
            motor[i], velocity[i] = contact_state(
                theta0, omega0, gain, tc, equilibrium, times[i] - t0)
        return
    lam = math.sqrt(disc) * rho
    b_theta = (v0 + rho * x0) / lam
    b_omega = -(wn2 * x0 + rho * v0) / lam
    steps = np.empty(_BLOCK)
    u = np.empty(_BLOCK)
    w = np.empty(_BLOCK)
    for j in range(_BLOCK):
        steps[j] = times[lo + j] - times[lo]
        decay = math.exp(-rho * steps[j])
        u[j] = decay * math.cos(lam * steps[j])
        w[j] = decay * math.sin(lam * steps[j])
    for start in range(lo, hi, _BLOCK):
        tau = times[start] - t0
        decay = math.exp(-rho * tau)
        cos, sin = math.cos(lam * tau), math.sin(lam * tau)
        p_theta = decay * (x0 * cos + b_theta * sin)
        q_theta = decay * (b_theta * cos - x0 * sin)
        p_omega = decay * (v0 * cos + b_omega * sin)
        q_omega = decay * (b_omega * cos - v0 * sin)
        for i in range(start, min(start + _BLOCK, hi)):
            j = i - start
            x = p_theta * u[j] + q_theta * w[j]
            v = p_omega * u[j] + q_omega * w[j]
            eps = (times[i] - times[start]) - steps[j]
            accel = -(wn2 * x + 2.0 * rho * v)
            jerk = -(wn2 * v + 2.0 * rho * accel)
            motor[i] = equilibrium + (x + eps * (v + 0.5 * eps * accel))
            velocity[i] = v + eps * (accel + 0.5 * eps * jerk)


def _sample(st: Any, p: Any, times: Any, lo: int, hi: int, inputs: Any, motor: Any,
            velocity: Any, load: Any) -> None:
    """The current piece at times[lo:hi] into the four output columns."""
    kind = st[KIND]
    if kind == GAP_PIECE:
        _sample_gap(st, times, lo, hi, motor, velocity)
    elif kind == CONTACT_PIECE:
        _sample_contact(st, times, lo, hi, motor, velocity)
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


def _simulate(p: Any, st: Any, step_times: Any, step_values: Any, t_end: float, rate: float,
              table: Any, events: Any, counts: Any, final: Any) -> int:
    """simulate's loop into ``table`` (rows t, θi, θm, θm', θo): the sample times t0 + k/rate
    (rounded as numpy's arange/rate + t0), then each piece sampled up to the next input change
    or event, which is handled; at the end the state at ``t_end`` into ``final`` (θm, θm').
    Returns a status."""
    times, inputs, motor, velocity, load = table[0], table[1], table[2], table[3], table[4]
    t0 = st[TIME]
    for k in range(times.size):
        times[k] = k / rate + t0
    done = 0
    index = 0
    while True:
        t_input = step_times[index] if index < step_times.size else math.inf
        event_time = st[T0] + st[EVENT_TAU]
        boundary = min(t_input, event_time)
        upto = np.searchsorted(times, boundary)
        if upto > done:
            _sample(st, p, times, done, upto, inputs, motor, velocity, load)
            done = upto
        if boundary > t_end:
            break
        if t_input <= event_time:
            status = _run_until(st, p, events, counts, t_input)
            if status != OK:
                return status
            st[INPUT] = step_values[index]
            _restart(st, p, events, counts, K_INPUT_CHANGE)
            index += 1
        else:
            status = _run_until(st, p, events, counts, event_time)
            if status != OK:
                return status
        if counts[OVERFLOW]:
            return FULL
    status = _run_until(st, p, events, counts, t_end)
    final[0], final[1] = _piece_state(st, st[TIME] - st[T0])
    return status


_KERNEL = (_piece_state, _log, _stick, _rest_direction, _move, _handle_event, _begin,
           _restart, _run_until, _anchors_hold, _sample_gap, _sample_contact, _sample,
           _simulate)
_CLOSED_FORMS = ('phi2', 'ulp_bracket', 'gap_state', 'gap_velocity', 'gap_travel_terms',
                 'gap_travel', 'gap_velocity_zero_tau', 'gap_next_event', '_gap_grow_bracket',
                 '_gap_solve_contact', 'contact_terms', 'contact_state', 'contact_next_event')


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
    """``_simulate`` compiled with everything it calls (on the first call: 5-15 s).

    Each function is compiled from a copy sharing one namespace, in which every name of this
    module and of ``closed_form`` is bound and the functions are replaced by their compiled
    versions: the Python originals stay plain functions for ``pieces.py``.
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
    functions = [getattr(closed_form, name) for name in _CLOSED_FORMS] + list(_KERNEL)
    cache_dir = _cache_dir(numba.__version__)
    config: Any = numba.config  # (its settings are set at import: untyped)
    saved = config.CACHE_DIR
    try:
        if cache_dir is not None:
            config.CACHE_DIR = cache_dir  # read when each dispatcher is made
        for function in functions:
            code = function.__code__
            copy = types.FunctionType(code, namespace, function.__name__, function.__defaults__)
            namespace[function.__name__] = numba.njit(
                cache=cache_dir is not None, nogil=True)(copy)
    finally:
        config.CACHE_DIR = saved
    compiled: Callable[..., int] = namespace['_simulate']
    # Compile now, for the argument types of simulate's call: a stuck plant, two samples.
    params = np.array([1.0, 1.0, 1.0, 0.0, 1.0])
    state = np.zeros(STATE_SIZE)
    state[EVENT_TAU] = math.inf
    compiled(params, state, np.zeros(1), np.zeros(1), 1.0, 1.0, np.zeros((5, 2)),
             np.empty((4, EVENT_FIELDS)), np.zeros(2, dtype=np.int64), np.empty(2))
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
