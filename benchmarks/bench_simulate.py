"""Wall time of the blade's open-loop simulation: exact propagator (expm) vs solve_ivp baselines.

Usage::

    python benchmarks/bench_simulate.py [--quick] [--T 1.0] [--dt-out 0.01]

Plant: ``SemiDiscretePlant(Blade().mixed_system(), grid)`` (d included) from the paper's initial
data (thermobeam.examples.blade_paper_initial_state), simulated to t = T with output step dt_out.
For every grid (Chebyshev nx = 16..192, upwind nx = 25..400; ``--quick`` uses a few small ones):

* ``expm``: ``propagate(method='expm')``, exact in time for the LTI semi-discrete system
  (one ``expm(A dt_out)`` plus one mat-vec per output step). Timed as build + apply.
* ``Radau/propagate``: ``propagate(method="ivp")``, the library's ivp path: one scipy
  ``solve_ivp(Radau, jac=A)`` call with ``t_eval`` = the output times and a blow-up event.
* ``Radau/one call`` and ``RK45/one call``: a single ``solve_ivp`` over [0, T] with
  ``t_eval`` = the output times, on the same operator A (the usual method-of-lines baseline).
  RK45 only where feasible: its stability limit needs about T rho(A)/3.3 steps; runs above the
  step budget are skipped (the operator is stiff: rho(A) ~ nx^4 for Chebyshev, ~4 nx^2 upwind).

Equal accuracy, and how the ivp tolerance is chosen. The expm result at a given nx is exact in
time up to rounding, so its error is the *spatial* error e_space, measured on the grid-independent
tip state X(t) against a finer reference (Chebyshev nx = 256, or 128 with ``--quick``):
``e_space = max_k |X_k - X_ref,k| / max_k |X_ref,k|`` over the output times. For each baseline
the tolerance (rtol = atol, decades 1e-2 .. 1e-12) is the *loosest* one whose time-integration
error against the expm run on the same grid, measured the same way, does not exceed e_space. The
baseline's total error is then at most about twice the expm's, so the timings compare runs of
equal accuracy. The expm's own time error is shown independently in the z column: for the blade
cz = 0, so z(t) = z(0) e^{c0 t} exactly, and the column is the rounding error of the
scaling-and-squaring propagator.

Times are wall-clock seconds per unit of simulated (dimensionless) time, the best of up to three
repeats (cheap runs only; runs over 1 s are timed once). Multi-threaded BLAS makes small runs
noisy; ``OPENBLAS_NUM_THREADS=1`` gives steadier numbers. Ratio = baseline time / expm time
(> 1: expm faster).
"""

from __future__ import annotations

import argparse
import re
import time

import numpy as np
import scipy
import scipy.integrate
import scipy.linalg

from thermobeam.errors import SimulationBlowUp
from thermobeam.examples import blade_paper_initial_state
from thermobeam.model.blade import Blade
from thermobeam.numerics.grid import make_grid
from thermobeam.numerics.simulate import propagate
from thermobeam.plant.semidiscrete import SemiDiscretePlant

RK45_STABILITY = 3.3  # |lambda h| on the negative real axis for Dormand–Prince 5(4)
RTOLS = [10.0**-k for k in range(2, 13)]


def timed(fn, repeats: int = 3, budget_s: float = 1.0):
    """(best wall time, result): up to ``repeats`` runs while less than ``budget_s`` is spent
    (cheap runs are repeated to beat timer and BLAS-thread noise, expensive ones run once)."""
    best, spent, out = np.inf, 0.0, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        dt = time.perf_counter() - t0
        best, spent = min(best, dt), spent + dt
        if spent >= budget_s:
            break
    return best, out


def rel_err(X, Xref) -> float:
    return float(np.max(np.abs(X - Xref)) / np.max(np.abs(Xref)))


class Case:
    """One grid: the plant, the initial state, the expm run."""

    def __init__(self, kind: str, nx: int, T: float, dt_out: float):
        self.kind, self.nx, self.T, self.dt_out = kind, nx, T, dt_out
        blade = Blade()
        self.plant = P = SemiDiscretePlant(blade.mixed_system(), make_grid(kind, nx))
        self.S0 = blade_paper_initial_state(P, blade)
        self.t = np.linspace(0.0, T, round(T / dt_out) + 1)
        self.iX, self.iz = P.layout.X.start, P.layout.z

    def expm(self) -> dict:
        P = self.plant
        t_build, _ = timed(lambda: scipy.linalg.expm(P.A * self.dt_out))
        t_total, tr = timed(lambda: propagate(P.A, P.B, self.S0, self.T, self.dt_out,
                                              method="expm"))
        z_exact = self.S0[self.iz] * np.exp(P.system.c0 * tr.t)
        return {"t_total": t_total, "t_build": t_build, "X": tr.S[:, self.iX],
                "z_err": rel_err(tr.S[:, self.iz], z_exact)}

    def propagate_ivp(self, rtol: float, method: str = "Radau"):
        P = self.plant
        options = {"ivp_method": method, "rtol": rtol, "atol": rtol}
        return timed(lambda: propagate(P.A, P.B, self.S0, self.T, self.dt_out, method="ivp",
                                       options=options).S[:, self.iX])

    def one_call_ivp(self, rtol: float, method: str):
        A = self.plant.A
        kw = {"jac": A} if method == "Radau" else {}

        def run():
            sol = scipy.integrate.solve_ivp(lambda t, y: A @ y, (0.0, self.T), self.S0,
                                            method=method, t_eval=self.t, rtol=rtol, atol=rtol,
                                            **kw)
            if not sol.success:
                raise RuntimeError(sol.message)
            return sol.y[self.iX]

        return timed(run)


def matched_tolerance(run, X_expm, target: float):
    """Loosest rtol of RTOLS with time error vs expm <= target: (rtol, error, seconds)."""
    last, failed = None, []
    for rtol in RTOLS:
        try:
            secs, X = run(rtol)
        except (SimulationBlowUp, RuntimeError) as exc:  # e.g. Radau's step-size underflow
            why = re.search(r"solve_ivp \((.*?)\)", str(exc))
            failed.append((rtol, (why.group(1) if why else str(exc))[:48]))
            continue
        err = rel_err(X, X_expm)
        last = (rtol, err, secs, failed)
        if err <= target:
            return last
    return last or (np.nan, np.nan, np.nan, failed)  # flagged in the table


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small grids only (about a minute)")
    ap.add_argument("--T", type=float, default=1.0, help="simulated time (default 1)")
    ap.add_argument("--dt-out", type=float, default=0.01, help="output step (default 0.01)")
    ap.add_argument("--rk45-steps", type=float, default=None,
                    help="skip RK45 when T rho(A)/3.3 exceeds this (default 3e4, quick 1e4)")
    args = ap.parse_args(argv)
    if args.quick:
        grids = ([("chebyshev", nx) for nx in (16, 32, 64)]
                 + [("upwind", nx) for nx in (25, 50, 100)])
        ref_nx, budget = 128, args.rk45_steps or 1e4
    else:
        grids = ([("chebyshev", nx) for nx in (16, 24, 32, 48, 64, 96, 128, 192)]
                 + [("upwind", nx) for nx in (25, 50, 100, 200, 400)])
        ref_nx, budget = 256, args.rk45_steps or 3e4
    T = args.T

    print(f"# bench_simulate: blade open loop, paper's initial data, T = {T:g}, dt_out = "
          f"{args.dt_out:g}; numpy {np.__version__}, scipy {scipy.__version__}")
    print(f"# reference for e_space: chebyshev nx = {ref_nx} (expm); times in s per unit "
          "simulated time; ratio = baseline / expm")
    ref = Case("chebyshev", ref_nx, T, args.dt_out).expm()
    head = (f"{'scheme':<9} {'nx':>4} {'states':>6} {'e_space':>8} {'expm z err':>10} "
            f"{'expm s':>9} {'(build)':>9} | {'baseline':<16} {'rtol':>6} {'e_time':>8} "
            f"{'s':>9} {'ratio':>7}")
    print(head)
    print("-" * len(head))
    for kind, nx in grids:
        case = Case(kind, nx, T, args.dt_out)
        ex = case.expm()
        e_space = rel_err(ex["X"], ref["X"])
        left = (f"{kind:<9} {nx:>4} {case.plant.layout.size:>6} {e_space:>8.1e} "
                f"{ex['z_err']:>10.1e} {ex['t_total'] / T:>9.4f} {ex['t_build'] / T:>9.4f}")
        rho = float(np.abs(np.linalg.eigvals(case.plant.A)).max())
        rk_steps = T * rho / RK45_STABILITY
        baselines = [
            ("Radau/propagate", lambda r, c=case: c.propagate_ivp(r)),
            ("Radau/one call", lambda r, c=case: c.one_call_ivp(r, "Radau")),
            ("RK45/one call", (lambda r, c=case: c.one_call_ivp(r, "RK45"))
             if rk_steps <= budget else None),
        ]
        for i, (name, run) in enumerate(baselines):
            prefix = left if i == 0 else " " * len(left)
            if run is None:
                print(f"{prefix} | {name:<16} skipped: stiff, ~{rk_steps:.1e} steps > budget "
                      f"{budget:.0e}")
                continue
            rtol, err, secs, failed = matched_tolerance(run, ex["X"], e_space)
            flag = "" if err <= e_space else " (target missed)"
            if failed:
                rtols = ", ".join(f"{r:.0e}" for r, _ in failed)
                flag += f" [failed at rtol {rtols}: {failed[0][1]}]"
            print(f"{prefix} | {name:<16} {rtol:>6.0e} {err:>8.1e} {secs / T:>9.4f} "
                  f"{secs / ex['t_total']:>7.1f}{flag}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
