"""Wall time of ``thermobeam reproduce`` at its default resolution, split into design,
simulation and output, with the design study timed separately.

Usage::

    python benchmarks/bench_reproduce.py [--repeats 3] [--study] [--out DIR]

Target (issue 4): the whole reproduce without the study (kernels, observer design, the four
simulations, the figures, the netCDF files and the report) in at most 10 s on 2 cores.  The
figures printed are the best of ``--repeats`` runs in one process, so the one-off cost of
importing numpy / scipy / python-control / xarray / matplotlib (printed separately, measured in
a fresh interpreter) is not in them.  Multi-threaded BLAS on a loaded machine makes the numbers
noisy; ``OPENBLAS_NUM_THREADS=2`` pins the thread count to the target's two cores.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time


def import_time() -> float:
    code = ("import time; t = time.perf_counter(); import numpy, scipy.linalg, control, xarray, "
            "matplotlib.pyplot, thermobeam.studies.reproduce; print(time.perf_counter() - t)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    return float(out.stdout.strip())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--study", action="store_true", help="also time the design study once")
    ap.add_argument("--out", help="keep the output here (default: a temporary directory)")
    args = ap.parse_args()

    from thermobeam.runs.scenario import load_preset
    from thermobeam.studies.reproduce import ReproduceSettings, reproduce

    print(f"# bench_reproduce: {os.cpu_count()} CPUs, OPENBLAS_NUM_THREADS="
          f"{os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}")
    print(f"imports (fresh interpreter): {import_time():.2f} s")
    sc = load_preset("paper")
    best = None
    for k in range(args.repeats):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            rep = reproduce(sc, args.out or tmp, ReproduceSettings(study=False), overwrite=True)
            wall = time.perf_counter() - t0
        tm = rep.summary.timing
        print(f"run {k + 1}: design {tm.design_s:.2f} s, simulation {tm.simulation_s:.2f} s, "
              f"output {tm.output_s:.2f} s, total {wall:.2f} s")
        if best is None or wall < best[0]:
            best = (wall, tm)
    wall, tm = best
    print(f"best: {wall:.2f} s (design {tm.design_s:.2f}, simulation {tm.simulation_s:.2f}, "
          f"output {tm.output_s:.2f}); target <= 10 s: {'met' if wall <= 10 else 'MISSED'}")
    if args.study:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            rep = reproduce(sc, args.out or tmp, ReproduceSettings(study=True), overwrite=True)
            total = time.perf_counter() - t0
        print(f"with the design study ({len(rep.summary.study.rows)} cases): {total:.2f} s, "
              f"of which the study {rep.summary.timing.study_s:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
