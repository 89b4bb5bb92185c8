"""The jittered reading stamps the sample-path tests, CLI tests and benches draw their records at.

Every caller passes its own generator and keeps drawing from it afterwards (step instants, rest
levels), so the draw order of each record stays that of the caller; sorting, clipping at zero or
pinning the first stamp to zero is left to the caller, which does it in its own order.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt


def jittered(rng: np.random.Generator, count: int, rate: float = 1000.0,
             jitter: float = 2e-4) -> npt.NDArray[np.float64]:
    """Nominal instants k/``rate`` [s], k < ``count``, each moved by one uniform draw from
    ``rng`` in ±``jitter`` [s]; unsorted and not clipped."""
    return np.arange(count) / rate + rng.uniform(-jitter, jitter, count)
