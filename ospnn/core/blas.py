"""One BLAS thread while the analyses run: OpenBLAS's threads stall on a loaded machine.

numpy and scipy each bundle an OpenBLAS (``numpy.libs``, ``scipy.libs``) that by default runs
every large enough product or factorisation on all cores. The analyses call it on small and
medium matrices (100 x 100 eigendecompositions, 600 x 130 products, the linear analyses' matrix
exponentials), where the threads bring nothing and, on a machine whose cores are busy with other
work, wait for each other: measured on 2 shared cores, a 130 x 130 ``eigh`` took 132 ms with two
threads and 2.3 ms with one. :func:`single_threaded` sets both libraries to one thread for the
duration of a block and restores their counts after it. A library that is not an OpenBLAS with
the thread-count functions (another BLAS, another build) is left alone.
"""

from __future__ import annotations

import contextlib
import ctypes
import glob
import os
from collections.abc import Iterator

_PREFIXES = ("scipy_openblas", "openblas")
_SUFFIXES = ("64_", "")


def _controls() -> list[tuple[object, object]]:
    """(get, set) thread-count functions of every bundled OpenBLAS found (numpy's, scipy's)."""
    import numpy
    import scipy

    out = []
    for package in (numpy, scipy):
        folder = os.path.dirname(package.__file__) + ".libs"
        for path in sorted(glob.glob(os.path.join(folder, "lib*openblas*.so*"))):
            try:
                lib = ctypes.CDLL(path)
            except OSError:
                continue
            for prefix in _PREFIXES:
                for suffix in _SUFFIXES:
                    get = getattr(lib, f"{prefix}_get_num_threads{suffix}", None)
                    put = getattr(lib, f"{prefix}_set_num_threads{suffix}", None)
                    if get is not None and put is not None:
                        get.restype, put.argtypes = ctypes.c_int, [ctypes.c_int]
                        out.append((get, put))
                        break
                else:
                    continue
                break
    return out


@contextlib.contextmanager
def single_threaded() -> Iterator[int]:
    """Run the block with one BLAS thread; yields how many libraries were set (0: none found)."""
    controls = _controls()
    before = [get() for get, _ in controls]
    for _, put in controls:
        put(1)
    try:
        yield len(controls)
    finally:
        for (_, put), count in zip(controls, before):
            put(count)
