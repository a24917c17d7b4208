"""Read-only views of cached arrays and operators (private).

A cache (``functools.lru_cache`` tables of the kernel solvers, the rules a
:class:`~thermobeam.numerics.grid.Grid` builds on request) hands the same object to every caller, so
a caller that wrote into it would silently change every later result.  :func:`readonly` marks such
objects read-only in place: NumPy arrays by ``setflags(write=False)``, SciPy sparse matrices through
their data and index arrays, containers element by element (a dict becomes a read-only mapping, a
list a tuple).  An attempt to write then raises ``ValueError``.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Any

import numpy as np

_SPARSE_ARRAYS = ("data", "indices", "indptr", "row", "col", "offsets")


def readonly(obj: Any) -> Any:
    """``obj`` with every array it holds marked read-only (see the module docstring)."""
    if isinstance(obj, np.ndarray):
        obj.setflags(write=False)
        return obj
    if isinstance(obj, dict):
        return MappingProxyType({k: readonly(v) for k, v in obj.items()})
    if isinstance(obj, (list, tuple)):
        return tuple(readonly(v) for v in obj)
    if hasattr(obj, "tocsr") and hasattr(obj, "nnz"):  # scipy.sparse matrix or array
        for name in _SPARSE_ARRAYS:
            a = getattr(obj, name, None)
            if isinstance(a, np.ndarray):
                a.setflags(write=False)
        return obj
    return obj
