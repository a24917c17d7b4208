"""Settings of the test session.

One BLAS thread per process, unless the environment names another count: the suite's matrices
are small (tens to a few hundred rows), where OpenBLAS's second thread costs more than it
gives (docs/benchmarks.md, "The test suite").  numpy is already loaded when this file runs
(by pytest's plugins), so the limit is set through threadpoolctl; the environment variables
carry it to the command-line tests' subprocesses.
"""

from __future__ import annotations

import os
import sys

import pytest
from threadpoolctl import threadpool_limits

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
threadpool_limits(int(os.environ["OPENBLAS_NUM_THREADS"]))


@pytest.fixture
def patch_everywhere(monkeypatch):
    """``patch(module, name, value)``: monkeypatch ``module.name`` and every loaded thermobeam
    module that imported the same object under that name (``from m import f`` binds a
    reference of its own, which a patch of ``m.f`` alone would miss); at the end, also the
    modules first imported during the test, which bound the patched value."""
    patched = []

    def patch(module, name, value):
        original = getattr(module, name)
        patched.append((name, value, original))
        monkeypatch.setattr(module, name, value)
        for loaded in _thermobeam_modules():
            if loaded is not module and getattr(loaded, name, None) is original:
                monkeypatch.setattr(loaded, name, value)

    yield patch
    for name, value, original in patched:
        for loaded in _thermobeam_modules():
            if getattr(loaded, name, None) is value:
                setattr(loaded, name, original)


def _thermobeam_modules():
    return [m for m in list(sys.modules.values())
            if getattr(m, "__name__", "").startswith("thermobeam")]
