"""One BLAS thread while ``identify`` fits: the fit's matrices are small (a few thousand rows,
at most eight columns), and on a machine whose cores are busy OpenBLAS's worker threads wait
for a core for up to seconds per product.

The thread count of every OpenBLAS that numpy and scipy loaded (found in ``/proc/self/maps``,
called through ctypes) is set to 1 inside ``single_blas_thread()`` and restored after it;
where none is found (another BLAS, another OS) it does nothing. The count is the library's,
so it holds for every thread of the process while inside; outside, the process keeps its BLAS
threads.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
import contextlib
import ctypes

__all__ = ['single_blas_thread', 'blas_thread_counts']

# (get, set) symbol pairs of OpenBLAS builds: numpy's and scipy's wheels, a system OpenBLAS.
_SYMBOLS = (('scipy_openblas_get_num_threads64_', 'scipy_openblas_set_num_threads64_'),
            ('scipy_openblas_get_num_threads', 'scipy_openblas_set_num_threads'),
            ('openblas_get_num_threads64_', 'openblas_set_num_threads64_'),
            ('openblas_get_num_threads', 'openblas_set_num_threads'))

_Pair = tuple[Callable[[], int], Callable[[int], None]]
_found: list[_Pair] | None = None


def _libraries() -> list[_Pair]:
    """The (get, set) thread-count functions of each OpenBLAS loaded in this process."""
    global _found
    if _found is not None:
        return _found
    paths: set[str] = set()
    try:
        with open('/proc/self/maps', encoding='utf-8', errors='replace') as maps:
            for line in maps:
                path = line.rsplit(' ', 1)[-1].strip()
                if path.startswith('/') and 'openblas' in path.lower():
                    paths.add(path)
    except OSError:
        return []
    pairs: list[_Pair] = []
    for path in sorted(paths):
        try:
            library = ctypes.CDLL(path)  # loaded already: the same handle
        except OSError:
            continue
        for get_name, set_name in _SYMBOLS:
            getter = getattr(library, get_name, None)
            setter = getattr(library, set_name, None)
            if getter is not None and setter is not None:
                getter.restype = ctypes.c_int
                getter.argtypes = []
                setter.restype = None
                setter.argtypes = [ctypes.c_int]
                pairs.append((getter, setter))
                break
    _found = pairs
    return pairs


def blas_thread_counts() -> list[int]:
    """The thread count of each OpenBLAS loaded (empty: none found)."""
    return [int(getter()) for getter, _ in _libraries()]


@contextlib.contextmanager
def single_blas_thread() -> Iterator[None]:
    """Run the body with one OpenBLAS thread; the counts before are restored after it."""
    pairs = _libraries()
    before = [int(getter()) for getter, _ in pairs]
    for _, setter in pairs:
        setter(1)
    try:
        yield
    finally:
        for (_, setter), count in zip(pairs, before, strict=True):
            setter(count)
