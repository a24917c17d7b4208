"""Wall time and peak memory of the blade's upwind open loop: sparse vs dense Radau.

Usage::

    python benchmarks/bench_upwind_sparse.py [--nx 400 1600 6400] [--T 1.0] [--dt-out 0.01]
                                             [--dense-max 1600]

Plant: ``SemiDiscretePlant(Blade().mixed_system(), make_grid("upwind", nx))`` (d included),
the paper's initial data (thermobeam.examples.blade_paper_initial_state), propagated to t = T
with output step dt_out by ``propagate(method="radau")`` (internal step 0.005):

* ``sparse``: on ``plant.operator`` (the SparseOperator: one sparse LU per Radau pole, the
  rational map applied to the state vector; no dense matrix);
* ``dense``: on the dense ``plant.A`` (formed from the sparse form) with the dense
  ``radau_propagator`` (two dense complex/real LU solves with n right-hand sides), for
  nx <= ``--dense-max`` (default 1600: above it the dense run needs tens of GiB) and where the
  memory guard lets it through (else the ResourceError is printed).

Each case runs in a fresh interpreter; "peak RSS" is that process's maximum resident set size
(``ru_maxrss``, which includes SuperLU's and LAPACK's own allocations), "over imports" the
same minus the RSS after the imports, and "tracemalloc" the peak of numpy/Python allocations
alone.  For the sparse case the shift-invert rightmost eigenvalue (thermobeam.numerics.spectra) is
timed too.  ``rel. diff`` is max_t |X_sparse - X_dense| / max_t |X_dense| where both ran.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
import tracemalloc


def run_case(kind: str, nx: int, T: float, dt_out: float) -> dict:
    """One case in this process (called in a child interpreter)."""
    import numpy as np

    from thermobeam.errors import ResourceError
    from thermobeam.examples import blade_paper_initial_state
    from thermobeam.model.blade import Blade
    from thermobeam.numerics.grid import make_grid
    from thermobeam.numerics.simulate import propagate
    from thermobeam.numerics.spectra import rightmost_eigenvalues
    from thermobeam.plant.semidiscrete import SemiDiscretePlant

    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    tracemalloc.start()
    out: dict = {"kind": kind, "nx": nx}
    blade = Blade()
    t0 = time.perf_counter()
    plant = SemiDiscretePlant(blade.mixed_system(), make_grid("upwind", nx))
    S0 = blade_paper_initial_state(plant, blade)
    try:
        A = plant.operator if kind == "sparse" else plant.A
        t1 = time.perf_counter()
        traj = propagate(A, plant.B, S0, T, dt_out, method="radau")
    except ResourceError as exc:
        out["refused"] = str(exc)
        return out
    t2 = time.perf_counter()
    out.update(size=plant.layout.size, build_s=t1 - t0, propagate_s=t2 - t1,
               method=traj.method, X=traj.S[:, plant.layout.X][:, 0].tolist())
    if kind == "sparse":
        keep = np.r_[0: plant.layout.d.start]
        spec = rightmost_eigenvalues(plant.operator, 1, keep=keep)
        out["eig_s"] = time.perf_counter() - t2
        out["rightmost"] = float(spec.eigenvalues[0].real)
        out["dense_built"] = plant.dense_built
    out["tracemalloc_peak"] = tracemalloc.get_traced_memory()[1]
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    out.update(rss_peak=rss, rss_over_imports=rss - rss0)
    return out


def mib(n: float) -> str:
    return f"{n / 2**20:,.0f} MiB"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nx", type=int, nargs="+", default=[400, 1600, 6400])
    ap.add_argument("--T", type=float, default=1.0)
    ap.add_argument("--dt-out", dest="dt_out", type=float, default=0.01)
    ap.add_argument("--dense-max", dest="dense_max", type=int, default=1600)
    ap.add_argument("--case", nargs=2, metavar=("KIND", "NX"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.case:
        print(json.dumps(run_case(args.case[0], int(args.case[1]), args.T, args.dt_out)))
        return
    print(f"# blade, upwind open loop, radau (internal step 0.005), T = {args.T}, "
          f"dt_out = {args.dt_out}")
    print("| nx | states | path | build | propagate | rightmost eig. (time) | peak RSS "
          "(over imports) | tracemalloc peak | rel. diff X |")
    print("|---:|---:|---|---:|---:|---:|---:|---:|---:|")
    for nx in args.nx:
        res = {}
        for kind in ("sparse", "dense"):
            if kind == "dense" and nx > args.dense_max:
                from thermobeam._core.resources import format_bytes, radau_propagator_bytes

                need = format_bytes(radau_propagator_bytes(3 * nx + 3))
                res[kind] = {"refused": f"skipped (nx > --dense-max {args.dense_max}; the dense "
                                        f"radau propagator alone needs about {need})"}
                continue
            proc = subprocess.run([sys.executable, __file__, "--case", kind, str(nx), "--T",
                                   str(args.T), "--dt-out", str(args.dt_out)],
                                  capture_output=True, text=True, check=True)
            res[kind] = json.loads(proc.stdout.strip().splitlines()[-1])
        diff = "-"
        if "X" in res["sparse"] and "X" in res["dense"]:
            import numpy as np

            xs, xd = np.array(res["sparse"]["X"]), np.array(res["dense"]["X"])
            diff = f"{np.abs(xs - xd).max() / np.abs(xd).max():.1e}"
        for kind in ("sparse", "dense"):
            r = res[kind]
            if "refused" in r:
                print(f"| {nx} | | {kind} | {r['refused']} | | | | | |")
                continue
            eig = (f"{r['rightmost']:.8f} ({r['eig_s']:.2f} s)" if kind == "sparse" else "-")
            print(f"| {nx} | {r['size']} | {r['method']} | {r['build_s']:.2f} s | "
                  f"{r['propagate_s']:.2f} s | {eig} | {mib(r['rss_peak'])} "
                  f"({mib(r['rss_over_imports'])}) | {mib(r['tracemalloc_peak'])} | {diff} |")


if __name__ == "__main__":
    main()
