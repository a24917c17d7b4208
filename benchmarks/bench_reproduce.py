"""Wall time of ``thermobeam reproduce`` at its default resolution, split into design,
simulation and output, with the design study timed separately.

Usage::

    python benchmarks/bench_reproduce.py [--repeats 3] [--study] [--out DIR]
                                         [--cold 2] [--save F] [--compare F]

Targets: the whole reproduce without the study (kernels, observer design, the four
simulations, the figures, the netCDF files and the report) in at most 10 s on 2 cores, in
one process; and ``thermobeam reproduce --no-study`` cold from the shell in at most 2 s beyond
the interpreter's imports.  The in-process figures are the best of ``--repeats`` runs in one
process, so the one-off cost of importing numpy / scipy / python-control / xarray / matplotlib
(printed separately, measured in a fresh interpreter) is not in them.  ``--cold N`` also runs
the command N times in fresh interpreters and prints the fastest wall time less those imports,
and once more under ``python -X importtime`` for what that run itself imports (packages
imported on first use too, such as dask.array, which xarray loads when it makes a variable;
importtime's own overhead included, so that figure is a little high).
``--save`` writes the figures to a JSON file; ``--compare`` prints an earlier one's (another
commit's) beside them.  Multi-threaded BLAS on a loaded machine makes the numbers noisy;
``OPENBLAS_NUM_THREADS=2`` pins the thread count to the target's two cores.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _figures import add_arguments, earlier, save

TARGET_IN_PROCESS_S = 10.0
TARGET_COLD_BEYOND_IMPORTS_S = 2.0


def import_time() -> float:
    code = ("import time; t = time.perf_counter(); import numpy, scipy.linalg, control, xarray, "
            "matplotlib.pyplot, thermobeam.studies.reproduce; print(time.perf_counter() - t)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    return float(out.stdout.strip())


def run_import_time(out: Path) -> float:
    """Seconds the cold command spends importing: the sum of ``-X importtime``'s cumulative
    times of the imports at its top level (each module's imports nested in it)."""
    done = subprocess.run([sys.executable, "-X", "importtime", "-m", "thermobeam", "reproduce",
                           "--no-study", "--out", str(out)], check=True,
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    total = 0
    for ln in done.stderr.splitlines():
        if ln.startswith("import time:") and "[us]" not in ln:
            _, cumulative, name = ln.split(":", 1)[1].split("|")
            if not name.startswith("  "):  # one space after the bar: a top-level import
                total += int(cumulative)
    return total / 1e6


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--study", action="store_true", help="also time the design study once")
    ap.add_argument("--out", help="keep the output here (default: a temporary directory)")
    ap.add_argument("--cold", type=int, default=0, metavar="N",
                    help="also run the command N times cold from the shell")
    add_arguments(ap)
    args = ap.parse_args()
    if args.repeats < 1 or args.cold < 0:
        ap.error("--repeats must be >= 1 and --cold >= 0")
    before = earlier(args)

    def line(label: str, key: str, value: float, target: float) -> None:
        was = f", before {before[key]:.2f} s" if key in before else ""
        print(f"{label}: {value:.2f} s{was}; target <= {target:g} s: "
              f"{'met' if value <= target else 'MISSED'}")

    from thermobeam.runs.scenario import load_preset
    from thermobeam.studies.reproduce import ReproduceSettings, reproduce

    print(f"# bench_reproduce: {os.cpu_count()} CPUs, OPENBLAS_NUM_THREADS="
          f"{os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}")
    imports = import_time()
    print(f"imports (fresh interpreter): {imports:.2f} s")
    figures = {"imports_s": imports}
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
    print(f"best in one process: design {tm.design_s:.2f}, simulation {tm.simulation_s:.2f}, "
          f"output {tm.output_s:.2f} s")
    line("best in one process", "in_process_s", wall, TARGET_IN_PROCESS_S)
    figures["in_process_s"] = wall
    if args.cold:
        walls = []
        for k in range(args.cold):
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-m", "thermobeam", "reproduce", "--no-study",
                                "--out", str(Path(tmp) / "run")], check=True,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                walls.append(time.perf_counter() - t0)
            print(f"cold run {k + 1}: {walls[-1]:.2f} s")
        figures["cold_s"] = min(walls)
        print(f"cold from the shell, fastest: {min(walls):.2f} s")
        line("cold, beyond the imports", "cold_beyond_imports_s", min(walls) - imports,
             TARGET_COLD_BEYOND_IMPORTS_S)
        figures["cold_beyond_imports_s"] = min(walls) - imports
        with tempfile.TemporaryDirectory() as tmp:
            own = run_import_time(Path(tmp) / "run")
        print(f"what a cold run imports (python -X importtime, one more run): {own:.2f} s")
        figures["run_imports_s"] = own
        line("cold, beyond what the run imports", "cold_beyond_run_imports_s",
             min(walls) - own, TARGET_COLD_BEYOND_IMPORTS_S)
        figures["cold_beyond_run_imports_s"] = min(walls) - own
    if args.study:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            rep = reproduce(sc, args.out or tmp, ReproduceSettings(study=True), overwrite=True)
            total = time.perf_counter() - t0
        print(f"with the design study ({len(rep.summary.study.rows)} cases): {total:.2f} s, "
              f"of which the study {rep.summary.timing.study_s:.2f} s")
    save(args, figures)
    return 0


if __name__ == "__main__":
    sys.exit(main())
