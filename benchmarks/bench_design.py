"""A design at a new operating point against its target (0.1 s), with where the time goes.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_design.py                   # both loops
    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_design.py --save now.json   # keep figures
    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_design.py --compare before.json

The paper's blade at its default resolution (Chebyshev nx 160, controller kernels on 96,
observer kernels on 24; their accuracy: docs/kernels.md). One design of each loop is made first
(per-grid tables, imports); then ``--points`` designs, each at a new operating point (Young's
modulus E raised by 1 %, 2 %, ...: the system's coefficients change, the diffusivity among
them, so no kernel, law or observer can be reused), are timed with ``design_loop`` without a
cache.  Printed per loop: the fastest and the median design, against the target, and one more
design under cProfile split into its parts (controller kernels, their integrals and the law,
the observer's kernels and gains, the spectra, the rest; cProfile adds its own overhead).
``--compare`` prints the figures of an earlier ``--save`` (another commit) beside these.
Also printed, as a floor of the spectrum check that any design of this resolution pays: the
dense eigenvalues (LAPACK, ``numpy.linalg.eigvals``) of the closed loop's d-off block and of
the observer's error dynamics, fastest of 5, with this machine's BLAS rate (a 1000 x 1000
product) to compare phases of the machine.  Timings vary by 2-5x when other jobs share the
machine.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import time

import numpy as np
from _figures import add_arguments, blas_gflops, earlier, fastest, save

import thermobeam as tb
from thermobeam.runs.run import design_loop

TARGET_S = 0.1
LOOPS = ("state-feedback", "output-feedback")
# (part, the (module file, function) whose cumulative times it is; design_loop computes the
# integrals as a part of their own and hands them to the law)
PARTS = (
    ("controller kernels", (("kernels/solve.py", "solve_controller_kernels"),)),
    ("kernel integrals", (("design/control.py", "kernel_integrals"),)),
    ("law (rows, F)", (("design/control.py", "direct_state_feedback"),)),
    ("observer (kernels, gains, matrices)", (("kernels/observer.py", "design_observer"),
                                             ("design/observer.py", "__init__"))),
    ("spectra", (("runs/run.py", "rightmost_eigenvalue"),)),
)


def _at(scenario, i: int):
    return scenario.with_overrides({"blade": {"E": 2.0e11 * (1.0 + 0.01 * i)}})


def _parts(stats: pstats.Stats, total: float) -> dict[str, float]:
    out = {part: sum(ct for (file, _, name), (_, _, _, ct, _) in stats.stats.items()
                     if any(file.endswith(f) and name == n for f, n in where))
           for part, where in PARTS}
    out["rest"] = total - sum(out.values())
    return out


def measure(loop: str, points: int) -> dict:
    scenario = tb.load_preset("paper")
    design_loop(scenario, loop)
    times = []
    for i in range(1, points + 1):
        t = time.perf_counter()
        design_loop(_at(scenario, i), loop)
        times.append(time.perf_counter() - t)
    prof = cProfile.Profile()
    t = time.perf_counter()
    prof.runcall(design_loop, _at(scenario, points + 1), loop)
    total = time.perf_counter() - t
    return {"fastest_s": min(times), "median_s": float(np.median(times)),
            "profiled_s": total, "parts_s": _parts(pstats.Stats(prof), total)}


def floors() -> dict:
    """The dense eigenvalue problems of the spectrum check, and the BLAS rate."""
    d = design_loop(tb.load_preset("paper"), "output-feedback")
    keep = np.r_[0: d.plant.layout.d.start]
    A_cl, A_o = d.controller.A_cl[np.ix_(keep, keep)], d.observer_dynamics.A_o
    return {"eigvals_A_cl_s": fastest(lambda: np.linalg.eigvals(A_cl)), "n_A_cl": len(A_cl),
            "eigvals_A_o_s": fastest(lambda: np.linalg.eigvals(A_o)), "n_A_o": len(A_o),
            "blas_gflops": blas_gflops()}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--loops", nargs="+", default=list(LOOPS), choices=LOOPS)
    ap.add_argument("--points", type=int, default=6)
    add_arguments(ap)
    args = ap.parse_args(argv)
    before = earlier(args)
    figures = {}
    for loop in args.loops:
        f = figures[loop] = measure(loop, args.points)
        b = before.get(loop)
        print(f"\n{loop}: {args.points} designs at new operating points, target "
              f"{TARGET_S:g} s")
        print(f"{'':38s} {'now [s]':>9}" + (f" {'before [s]':>10}" if b else ""))
        for key in ("fastest_s", "median_s"):
            print(f"{key[:-2]:38s} {f[key]:9.3f}" + (f" {b[key]:10.3f}" if b else ""))
        print(f"{'under cProfile':38s} {f['profiled_s']:9.3f}"
              + (f" {b['profiled_s']:10.3f}" if b else ""))
        for part, s in f["parts_s"].items():
            print(f"  {part:36s} {s:9.3f}" + (f" {b['parts_s'][part]:10.3f}" if b else ""))
        print(f"{'target met':38s} {'yes' if f['fastest_s'] <= TARGET_S else 'no':>9}")
    f = figures["floors"] = floors()
    b = before.get("floors")
    print(f"\nthe spectrum check's floor (dense eigenvalues, fastest of 5; BLAS "
          f"{f['blas_gflops']:.0f} GFlop/s" + (f", before {b['blas_gflops']:.0f}" if b else "")
          + ")")
    for key, n in (("eigvals_A_cl_s", "n_A_cl"), ("eigvals_A_o_s", "n_A_o")):
        print(f"  {key[8:-2]:36s} {f[key]:9.3f}" + (f" {b[key]:10.3f}" if b else "")
              + f"  (order {f[n]})")
    save(args, figures)


if __name__ == "__main__":
    main()
