"""Bracketed scalar root finding refined to one ulp, and sign-change scans.

Used by the analyses of the paper (describing functions, the transient of eqs. 15-28 and the
exact limit cycle): every root is first bracketed by a sign change, then located by Brent's
method and finally bisected down to two adjacent floating-point numbers.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import math

__all__ = ['refine_root', 'sign_change_brackets']

_RTOL = 4.0 * 2.0 ** -52 + 2.0 ** -60  # brentq refuses rtol < 4*eps


def _sign(value: float) -> int:
    return (value > 0.0) - (value < 0.0)


def refine_root(function: Callable[[float], float], lo: float, hi: float) -> float:
    """The root of ``function`` in [lo, hi], where it changes sign, to about one ulp.

    Raises ValueError if ``function`` has the same strict sign at both ends.
    """
    f_lo, f_hi = function(lo), function(hi)
    if f_lo == 0.0:
        return lo
    if f_hi == 0.0:
        return hi
    if _sign(f_lo) == _sign(f_hi):
        raise ValueError(f'no sign change on [{lo!r}, {hi!r}]: f = {f_lo!r}, {f_hi!r}')
    from scipy.optimize import brentq  # here: a CLI run that finds no root skips scipy's import

    guess = float(brentq(function, lo, hi, xtol=1e-300, rtol=_RTOL, maxiter=200))
    # Shrink [lo, hi] to a few ulps around the estimate, keeping the sign change.
    width = 4.0 * math.ulp(guess) if guess != 0.0 else 4.0 * math.ulp(max(abs(lo), abs(hi)))
    a, b = max(lo, guess - width), min(hi, guess + width)
    f_a, f_b = function(a), function(b)
    if f_a == 0.0:
        return a
    if f_b == 0.0:
        return b
    if _sign(f_a) == _sign(f_lo) and _sign(f_b) == _sign(f_hi):
        lo, hi, f_lo = a, b, f_a
    # Bisect until the bracket is two adjacent floats.
    while math.nextafter(lo, math.inf) < hi:
        mid = lo + 0.5 * (hi - lo)
        if mid <= lo or mid >= hi:
            break
        f_mid = function(mid)
        if f_mid == 0.0:
            return mid
        if _sign(f_mid) == _sign(f_lo):
            lo, f_lo = mid, f_mid
        else:
            hi = mid
    return lo if abs(f_lo) <= abs(function(hi)) else hi


def sign_change_brackets(
        function: Callable[[float], float], grid: Sequence[float],
) -> list[tuple[float, float]]:
    """Consecutive grid points [a, b] where ``function`` changes sign (or is zero at b).

    Non-finite values break the scan locally (no bracket across them).
    """
    brackets = []
    values = [function(x) for x in grid]
    for i in range(len(values) - 1):
        a, b, f_a, f_b = grid[i], grid[i + 1], values[i], values[i + 1]
        if not (math.isfinite(f_a) and math.isfinite(f_b)) or f_a == 0.0:
            continue
        if f_b == 0.0 or _sign(f_a) != _sign(f_b):
            brackets.append((a, b))
    return brackets
