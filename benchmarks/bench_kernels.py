"""Controller-kernel solve time and accuracy vs nx, for the blade and the closed-form case.

    python benchmarks/bench_kernels.py                 # nx = 25 50 100 200 400
    python benchmarks/bench_kernels.py --nx 25 50 100  # a subset

Accuracy: the closed-form case (constant c1, c2; exact Picard polynomials,
thermobeam.design.kernels.references) against the exact solution; the blade against its finest nx
(self-convergence).  Times: wall clock of `solve_controller_kernels` (+ `inverse_kernels`), cold
(first call at this nx: per-grid tables built) and warm (tables cached), on this machine.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from thermobeam.design.kernels import inverse_kernels, solve_controller_kernels
from thermobeam.design.kernels.references import constant_case_picard
from thermobeam.examples import CONSTANT_K, blade_plant, constant_plant


def _timed(f, *a, **k):
    t = time.perf_counter()
    out = f(*a, **k)
    return out, time.perf_counter() - t


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--nx", type=int, nargs="+", default=[25, 50, 100, 200, 400])
    args = ap.parse_args(argv)
    ns = sorted(args.nx)

    kf, lf, gf, _ = constant_case_picard(0.8, 1.25, 1.5, -1.0, 1.0, 0.5, -2.0)
    pts = np.linspace(0.0, 1.0, 21)
    X, Y = np.meshgrid(pts, pts, indexing="ij")
    m = Y <= X
    print("closed-form case (constant c1, c2): max error of k, l, gamma on 21x21 points of D")
    print(f"{'nx':>5} {'levels':>6} {'cold [s]':>9} {'warm [s]':>9} {'+inverse [s]':>12} "
          f"{'max err':>10}")
    for nx in ns:
        ck, tc = _timed(solve_controller_kernels, constant_plant(), CONSTANT_K, nx=nx)
        ck, tw = _timed(solve_controller_kernels, constant_plant(), CONSTANT_K, nx=nx)
        _, ti = _timed(inverse_kernels, ck)
        e = max(np.abs(ck.k(X[m], Y[m]) - kf(X[m], Y[m])).max(),
                np.abs(ck.l(X[m], Y[m]) - lf(X[m], Y[m])).max(),
                np.abs(ck.gamma(pts)[:, 0] - gf(pts)).max())
        print(f"{nx:5d} {ck.info['corner_levels']:6d} {tc:9.2f} {tw:9.2f} {ti:12.2f} {e:10.2e}")

    s, K = blade_plant()
    print("\nblade (K: A + B K = -2): relative difference to the finest nx of gamma(1), k(1,0), "
          "l(1,0)")
    rows = {}
    for nx in ns:
        ck, tc = _timed(solve_controller_kernels, s, K, nx=nx)
        ck, tw = _timed(solve_controller_kernels, s, K, nx=nx)
        _, ti = _timed(inverse_kernels, ck)
        rows[nx] = (ck.info["corner_levels"], tc, tw, ti,
                    np.array([ck.gamma(1.0)[0], ck.k(1.0, 0.0), ck.l(1.0, 0.0)]))
    ref = rows[ns[-1]][4]
    print(f"{'nx':>5} {'levels':>6} {'cold [s]':>9} {'warm [s]':>9} {'+inverse [s]':>12} "
          f"{'gamma(1)':>14} {'rel diff':>10}")
    for nx in ns:
        lv, tc, tw, ti, v = rows[nx]
        d = np.abs(v - ref).max() / np.abs(ref).max() if nx != ns[-1] else float("nan")
        print(f"{nx:5d} {lv:6d} {tc:9.2f} {tw:9.2f} {ti:12.2f} {v[0]:14.6e} {d:10.2e}")


if __name__ == "__main__":
    main()
