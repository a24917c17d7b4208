"""Settings of the test session.

One BLAS thread per process, unless the environment names another count: the suite's matrices
are small (tens to a few hundred rows), where OpenBLAS's second thread costs more than it
gives (docs/benchmarks.md, "The test suite").  numpy is already loaded when this file runs
(by pytest's plugins), so the limit is set through threadpoolctl; the environment variables
carry it to the command-line tests' subprocesses.
"""

from __future__ import annotations

import os

from threadpoolctl import threadpool_limits

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
threadpool_limits(int(os.environ["OPENBLAS_NUM_THREADS"]))
