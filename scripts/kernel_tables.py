"""Regenerate the convergence tables of docs/kernels.md (controller and inverse kernels).

    python scripts/kernel_tables.py      # rewrites the block between the markers

Every number in the generated block comes from this script, so the page cannot drift from
the code (timings vary with the machine).  Runtime: about two minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from thermobeam.design.kernels import inverse_kernels, solve_controller_kernels
from thermobeam.design.kernels.checks import definition_residual, round_trip
from thermobeam.design.kernels.references import constant_case_picard, point_source_series
from thermobeam.examples.plants import (
    CONSTANT_K,
    CONSTANT_REFERENCE,
    GENERIC_K,
    blade_plant,
    constant_plant,
    mu2_only_K,
    mu2_only_plant,
)
from thermobeam.examples.plants import generic_test_plant as generic_plant

ROOT = Path(__file__).resolve().parents[1]

DOC = ROOT / "docs" / "kernels.md"
BEGIN = "<!-- BEGIN GENERATED: scripts/kernel_tables.py -->"
END = "<!-- END GENERATED -->"


def orders(ns, errs):
    out = ["–"]
    for i in range(1, len(ns)):
        if errs[i] > 0 and errs[i - 1] > 0:
            out.append(f"{np.log(errs[i - 1] / errs[i]) / np.log(ns[i] / ns[i - 1]):.1f}")
        else:
            out.append("–")
    return out


def timed(f, *a, **k):
    t = time.perf_counter()
    out = f(*a, **k)
    return out, time.perf_counter() - t


def table(header, rows):
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def constant_case():
    kf, lf, gf, _ = constant_case_picard(0.8, 1.25, 1.5, -1.0, 1.0, 0.5, -2.0)
    xs = np.linspace(0.0, 1.0, 21)
    X, Y = np.meshgrid(xs, xs, indexing="ij")
    m = Y <= X
    ns, errs, rows = [24, 48, 96, 192], [], []
    for nx in ns:
        ck, dt = timed(solve_controller_kernels, constant_plant(), CONSTANT_K, nx=nx)
        e = max(np.abs(ck.k(X[m], Y[m]) - kf(X[m], Y[m])).max(),
                np.abs(ck.l(X[m], Y[m]) - lf(X[m], Y[m])).max(),
                np.abs(ck.gamma(xs)[:, 0] - gf(xs)).max())
        errs.append(e)
        rows.append([nx, ck.info["corner_levels"], f"{e:.1e}",
                     f"{abs(ck.k(1.0, 0.0) - CONSTANT_REFERENCE['k(1,0)']):.1e}",
                     f"{abs(ck.gamma(1.0)[0] - CONSTANT_REFERENCE['gamma(1)']):.1e}",
                     f"{dt:.2f}"])
    for r, o in zip(rows, orders(ns, errs), strict=True):
        r.insert(3, o)
    return table(["nx", "corner levels", "max err k, l, gamma (21x21 pts of D)", "order",
                  "k(1,0) vs exact", "gamma(1) vs exact", "time [s]"], rows)


def point_source():
    mu2, Dh = 0.7, 0.5
    ns, rows, ep, ef = [24, 48, 96], [], [], []
    for nx in ns:
        ck = solve_controller_kernels(mu2_only_plant(mu2, Dh), mu2_only_K(), nx=nx)
        xs = np.array([1, nx // 8, nx // 2, nx]) / nx
        ys = np.arange(nx + 1) / nx
        p_ref, _ = point_source_series(mu2, Dh, xs, ys)
        ep.append(np.abs(ck.p(xs[:, None], ys[None, :]) - p_ref).max())
        xf = np.array([nx // 8, nx // 2, nx]) / nx
        ef.append(np.abs(ck.p_y0(xf) - point_source_series(mu2, Dh, xf, ys[:1])[1]).max())
        rows.append([nx, f"{ep[-1]:.1e}", f"{ef[-1]:.1e}"])
    return table(["nx", "max err p at nodes (x = h, 1/8, 1/2, 1)",
                  "max err p_y(x,0) (x = 1/8, 1/2, 1)"], rows)


def generic():
    s, K = generic_plant(), GENERIC_K
    ref = solve_controller_kernels(s, K, nx=192)

    def vals(ck):
        return np.array([ck.k(1.0, 0.0), ck.l(1.0, 0.0), *ck.gamma(1.0), ck.p(1.0, 0.5),
                         *ck.Upsilon(1.0), ck.p_y0(0.5)])

    rv = vals(ref)
    ns, res, dif, rows = [24, 48, 96], [], [], []
    for nx in ns:
        ck, dt = timed(solve_controller_kernels, s, K, nx=nx)
        r = definition_residual(ck)
        res.append(np.abs(r["residual"]).max())
        dif.append(np.abs(vals(ck) - rv).max() / np.abs(rv).max())
        rows.append([nx, ck.info["corner_levels"], f"{res[-1]:.1e}", f"{dif[-1]:.1e}",
                     ck.iterations, f"{dt:.2f}"])
    for r, o1, o2 in zip(rows, orders(ns, res), orders(ns, dif), strict=True):
        r.insert(3, o1)
        r.insert(5, o2)
    rres = np.abs(definition_residual(ref)["residual"]).max()
    rows.append([192, ref.info["corner_levels"], f"{rres:.1e}", "", "(reference)", "",
                 ref.iterations, ""])
    printed = []
    for var in ("printed-kerGma", "printed-kerUp"):
        rr = [np.abs(definition_residual(solve_controller_kernels(s, K, nx=nx, _variant=var))
                     ["residual"]).max() for nx in (48, 96)]
        printed.append([var, f"{rr[0]:.2e}", f"{rr[1]:.2e}"])
    t1 = table(["nx", "corner levels", "max abs(eps2 beta_t - beta_x), x in [0.2, 0.98]", "order",
                "rel. diff vs nx = 192 (k(1,0), l(1,0), gamma(1), p(1,.5), Upsilon(1), p_y(.5,0))",
                "order", "sweeps", "time [s]"], rows)
    t2 = table(["kernel system", "residual nx = 48", "residual nx = 96"],
               [["corrected (K1)–(K7)", f"{res[1]:.2e}", f"{res[2]:.2e}"]] + printed)
    return t1, t2, f"{np.abs(definition_residual(ref)['beta']).max():.2f}"


def blade():
    s, K = blade_plant()
    ref, tref = timed(solve_controller_kernels, s, K, nx=192)

    def vals(ck):
        return np.array([ck.gamma(1.0)[0], ck.k(1.0, 0.0), ck.l(1.0, 0.0), ck.p(1.0, 0.5),
                         ck.Upsilon(1.0)[0]])

    rv = vals(ref)
    ns, dif, rows = [48, 72, 96, 128], [], []
    for nx in ns:
        solve_controller_kernels(s, K, nx=nx)  # warm the per-grid tables
        ck, dt = timed(solve_controller_kernels, s, K, nx=nx)
        d = np.abs(vals(ck) - rv) / np.abs(rv)
        dif.append(d.max())
        r = definition_residual(ck)
        rows.append([nx, ck.info["corner_levels"], f"{d[0]:.1e}", f"{d[1]:.1e}", f"{d[2]:.1e}",
                     f"{d[3]:.1e}", f"{d[4]:.1e}",
                     f"{np.abs(r['residual']).max() / np.abs(r['beta']).max():.1e}", f"{dt:.2f}"])
    head = (f"gamma(1) = {rv[0]:.6e}, k(1,0) = {rv[1]:.6e}, l(1,0) = {rv[2]:.6e} "
            f"(nx = 192, {tref:.1f} s)")
    levels = []
    for lv in (0, 1, 2, 3):
        ck = solve_controller_kernels(s, K, nx=96, corner_levels=lv)
        levels.append([lv, f"{(np.abs(vals(ck) - rv) / np.abs(rv)).max():.1e}"])
    t1 = table(["nx", "corner levels", "rel. diff gamma(1)", "k(1,0)", "l(1,0)", "p(1, 0.5)",
                "Upsilon(1)", "definition residual / max abs(beta)", "time [s] (warm)"], rows)
    t2 = table(["corner levels (nx = 96)", "max rel. diff vs nx = 192"], levels)
    return head, t1, t2, ref


def power_series(blade_ref):
    rows = []
    cases = [("constant", constant_plant(), CONSTANT_K), ("generic", generic_plant(), GENERIC_K)]
    s, K = blade_plant()
    cases.append(("blade", s, K))
    pts = np.linspace(0.0, 1.0, 11)
    X, Y = np.meshgrid(pts, pts, indexing="ij")
    m = Y <= X
    for name, sys_, K_ in cases:
        grid = blade_ref if name == "blade" else solve_controller_kernels(sys_, K_, nx=96)
        for deg in (6, 8, 10, 12):
            ps = solve_controller_kernels(sys_, K_, nx=48, method="power-series", degree=deg)
            dk = np.abs(ps.k(X[m], Y[m]) - grid.k(X[m], Y[m])).max() / np.abs(grid.k_grid).max()
            dg = np.abs(ps.gamma(pts) - grid.gamma(pts)).max() / np.abs(grid.gamma_grid).max()
            res = ps.info["residual"]
            rows.append([name, deg, f"{dk:.1e}", f"{dg:.1e}", f"{res['kerK']:.1e}",
                         f"{res['kerL']:.1e}", f"{res['kerGma']:.1e}", f"{res['condition']:.0e}"])
    return table(["plant", "degree N", "rel. diff k vs grid", "rel. diff gamma", "res. (kerK)",
                  "res. (kerL)", "res. (kerGma)", "cond"], rows)


def inverse():
    s, K = generic_plant(), GENERIC_K
    rows, errs, ns = [], [], [48, 96, 144]
    for nx in ns:
        ck = solve_controller_kernels(s, K, nx=nx)
        inv, dt = timed(inverse_kernels, ck)
        errs.append(np.abs(round_trip(ck, inv)["error"]).max())
        rows.append([nx, f"{errs[-1]:.1e}", f"{dt:.2f}"])
    for r, o in zip(rows, orders(ns, errs), strict=True):
        r.insert(2, o)
    sb, Kb = blade_plant()
    br = []
    for nx in (96, 128, 192):
        inv = inverse_kernels(solve_controller_kernels(sb, Kb, nx=nx))
        br.append([nx, f"{inv.rho(1.0, 0.0):.6f}", f"{inv.sigma(1.0, 0.0):.5f}",
                   f"{inv.lambda_(1.0)[0]:.5f}"])
    return (table(["nx", "round trip max abs(xi_back - xi)", "order", "time inverse [s]"], rows),
            table(["nx (blade)", "rho(1,0)", "sigma(1,0)", "lambda(1)"], br))


def generate() -> str:
    t0 = time.perf_counter()
    c = constant_case()
    ps_ = point_source()
    g1, g2, bscale = generic()
    bh, b1, b2, bref = blade()
    pw = power_series(bref)
    i1, i2 = inverse()
    total = time.perf_counter() - t0
    parts = [
        BEGIN,
        "",
        "### Constant c1, c2 (exact successive approximations, "
        "docs/theory/controller_kernels.md §7)",
        "",
        "eps1 = 4/5, eps2 = 5/4, c1 = 3/2, c2 = -1, A = 0, B = 1, C = 1/2, K = -2. Reference: "
        "`references.constant_case_picard` (our derivation, polynomial arithmetic in s = x - y, "
        "w = r x + y); \"exact\": the exact rational values of `scripts/constant_case_exact.py` "
        "(thermobeam.examples.CONSTANT_REFERENCE, rounded to 10 digits).",
        "",
        c,
        "",
        "### Point source alone (mu2 = 0.7, Dh = 0.5; Fourier series with 2e5 modes, "
        "docs/theory/controller_kernels.md §7)",
        "",
        ps_,
        "",
        f"### Generic test plant (docs/theory/numerical_methods.md §5; max abs(beta) = {bscale})",
        "",
        g1,
        "",
        "Printed equations (private option `_variant`): the definition-based residual does not "
        "converge.",
        "",
        g2,
        "",
        "### Blade (Blade().mixed_system(), K placing A + B K at -2)",
        "",
        bh,
        "",
        b1,
        "",
        b2,
        "",
        "### Power series (paper, Sec. VI; p from the grid heat solver) vs grid solver",
        "",
        pw,
        "",
        "### Inverse kernels (resolvent, docs/theory/inverse_kernels.md)",
        "",
        i1,
        "",
        i2,
        "",
        f"_Generated in {total:.0f} s._",
        "",
        END,
    ]
    return "\n".join(parts)


def main(argv=None) -> int:
    argparse.ArgumentParser(description=__doc__).parse_args(argv)
    text = DOC.read_text()
    a, b = text.index(BEGIN), text.index(END) + len(END)
    DOC.write_text(text[:a] + generate() + text[b:])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
