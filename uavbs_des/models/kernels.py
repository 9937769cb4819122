"""Optional compiled kernels: numba versions of hot numpy code, bit for bit the same results.

Installed with the ``fast`` extra (``pip install 'uavbs-des[fast]'``). A kernel repeats its
numpy original's floating-point operations in the same order -- numpy's pairwise summation
included -- so the two give identical bits (tests/models/test_downlink.py). numba is imported, and the
kernel compiled (or loaded from numba's on-disk cache), only when a problem is large enough to
use it; without numba, or with the environment variable ``UAVBS_DES_NUMBA=0``,
:func:`best_sinr_kernel` returns None and the numpy code runs.
"""

from __future__ import annotations

import functools
import os

import numpy as np


@functools.cache
def _best_sinr():
    if os.environ.get("UAVBS_DES_NUMBA", "1") == "0":
        return None
    try:
        from uavbs_des.models._numba_kernels import best_sinr_free_space
    except ImportError:  # no numba: the numpy code runs instead
        return None
    return best_sinr_free_space


def best_sinr_kernel(load: bool = True):
    """The compiled kernel of :func:`uavbs_des.models.downlink.best_sinr` for alpha = 2
    (:func:`uavbs_des.models._numba_kernels.best_sinr_free_space`), or None without numba (or when
    disabled). Imported and compiled once per process, at its first use.

    ``load=False``: the kernel only if this process has loaded it already (:func:`preload`),
    else None, so that a small problem never pays numba's import."""
    if not load and _best_sinr.cache_info().currsize == 0:
        return None
    return _best_sinr()


def preload() -> bool:
    """Load the compiled association kernel now, if numba is there; returns whether it is.

    For a process that runs many tasks (a sweep's or the reproduction's worker): numba's import
    and the kernel's load from its cache (about 0.5 CPU s) are paid once, and from then on
    :func:`uavbs_des.models.downlink.best_sinr` runs the kernel at every size, the same bits as
    numpy's (docs/PERFORMANCE.md has the gain)."""
    kernel = _best_sinr()
    if kernel is None:
        return False
    one = np.zeros(1)
    kernel(one, one, one, one, one + 1.0, 1.0, 1.0, np.zeros(1, dtype=np.int64), np.zeros(1))  # its first call loads it
    return True


@functools.cache
def bounded_kernel():
    """The compiled kernel of :func:`uavbs_des.models.bounded.best_sinr_bounded` at alpha = 2
    (:func:`uavbs_des.models._numba_bounded.bounded_best_sinr`), or None without numba (or when
    disabled): :func:`uavbs_des.models.bounded.bounded_best_sinr_numpy` gives the same bits."""
    if os.environ.get("UAVBS_DES_NUMBA", "1") == "0":
        return None
    try:
        from uavbs_des.models._numba_bounded import bounded_best_sinr
    except ImportError:  # no numba: the exact sum runs instead
        return None
    return bounded_best_sinr
