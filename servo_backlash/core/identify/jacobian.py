"""A Jacobian for ``least_squares`` that updates itself along the steps taken (Broyden's
rank-one update) and takes forward differences again only when the update stops predicting
the residuals.

Every residual evaluation of ``identify`` is one simulation, and a forward-difference
Jacobian costs one per free quantity. A stage that another follows (a continuation window
before the full one, or the full window's least squares before the likelihood runs) only
has to bring the parameters into the basin of the next stage, so there the Jacobian
after an accepted step is the last one corrected along that step (the secant condition
J s = f(x + s) - f(x)), as long as the step's actual reduction of the cost is at least
``_AGREEMENT`` of what that Jacobian predicted and at most ``_UPDATES`` updates have been made
since the last differences. Otherwise (and at the first point) it is the forward difference
with scipy's '2-point' steps (``_differences``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = ['SecantJacobian']

FloatArray = npt.NDArray[np.float64]

# The fraction of its predicted reduction a step must achieve for the Jacobian to be updated
# rather than differenced again.
_AGREEMENT = 0.5
# Updates in a row before the Jacobian is differenced again.
_UPDATES = 3


class SecantJacobian:
    """``fun`` and ``jac`` for ``least_squares`` (with the same ``args``) around
    ``function``; ``bounds`` as given to ``least_squares``."""

    def __init__(self, function: Callable[..., FloatArray],
                 bounds: tuple[FloatArray, FloatArray]) -> None:
        self._function = function
        self._bounds = bounds
        self._seen: tuple[FloatArray, FloatArray] | None = None  # the last x and f(x)
        self._base: tuple[FloatArray, FloatArray, FloatArray] | None = None  # x, f, J
        self._updates = 0

    def fun(self, x: FloatArray, *args: Any) -> FloatArray:
        f = np.asarray(self._function(x, *args), dtype=float)
        self._seen = (np.array(x, dtype=float), f)
        return f

    def jac(self, x: FloatArray, *args: Any) -> FloatArray:
        if self._seen is not None and np.array_equal(self._seen[0], x):
            f = self._seen[1]
        else:
            f = self.fun(x, *args)
        if self._base is not None and self._updates < _UPDATES:
            x0, f0, jacobian = self._base
            step = x - x0
            size = float(np.dot(step, step))
            if size > 0.0:
                predicted = f0 + jacobian @ step
                before = float(np.dot(f0, f0))
                wanted = before - float(np.dot(predicted, predicted))
                gained = before - float(np.dot(f, f))
                if wanted > 0.0 and gained >= _AGREEMENT * wanted:
                    jacobian = jacobian + np.outer(f - predicted, step / size)
                    self._base = (np.array(x, dtype=float), f, jacobian)
                    self._updates += 1
                    return jacobian
        jacobian = _differences(self._function, x, f, self._bounds, args)
        self._base = (np.array(x, dtype=float), f, jacobian)
        self._updates = 0
        return jacobian


def _differences(function: Callable[..., FloatArray], x: FloatArray, f: FloatArray,
                 bounds: tuple[FloatArray, FloatArray], args: tuple[Any, ...]) -> FloatArray:
    """Forward differences of ``function`` at x (f = function(x)): the step of scipy's
    '2-point' (sqrt(eps) * max(1, |x|), along the sign of x, backwards where the forward step
    would leave the bounds)."""
    low, high = (np.broadcast_to(np.asarray(b, dtype=float), x.shape) for b in bounds)
    sign = np.where(x >= 0.0, 1.0, -1.0)
    h = np.sqrt(np.finfo(float).eps) * sign * np.maximum(1.0, np.abs(x))
    outside = (x + h < low) | (x + h > high)
    h = np.where(outside, -h, h)
    jacobian = np.empty((f.size, x.size))
    for column in range(x.size):
        moved = np.array(x, dtype=float)
        moved[column] += h[column]
        jacobian[:, column] = (np.asarray(function(moved, *args), dtype=float) - f) / (
            moved[column] - x[column])
    return jacobian
