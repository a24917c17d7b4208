"""The slender design on the full Timoshenko blade: the numbers of docs/timoshenko.md.

For the paper's blade, on two grids:

0. the verification numbers of docs/timoshenko.md §4 from the tests' own oracles (the
   manufactured solution of tests/test_timoshenko.py, the frequency equation of
   tests/timoshenko_reference.py): errors against nx;
1. the open-loop rightmost eigenvalue of the full plant as mu -> 0 against the slender one
   (+7.22629), with the observed rate in mu;
2. the closed-loop rate of each slender design (state feedback, output feedback with u1 from
   the state or from the estimate, c1bar = 2, LQR) on the full plant for mu from 1e-12 to the
   physical 0.343, without and with a matched root damper (Phi_x(1) = u1 - sqrt(mu) Phi_t(1));
3. the slenderness margin of each loop (largest mu still stable), its grid agreement and a
   cross-check by simulation at 0.8x and 1.25x;
4. what sets it: the same with the heat coupling off and with the Hamilton tip sign;
5. at the physical mu: the rightmost eigenvalues, and a simulation of the state-feedback loop
   from the paper's initial data (X(t), the energy), written as figures;
6. an LQR designed on the full plant itself;
7. the figure of part 2's rates against mu (from study.json, no computation).

    python scripts/timoshenko_study.py [--nx 120 160] [--part 0 1 2 3 4 5 6 7] [--out DIR]

Prints markdown tables; ``--out`` (default docs/timoshenko) receives study.json and figures.
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from pathlib import Path

import numpy as np

from thermobeam.design.observer import measurement_map
from thermobeam.plant.timoshenko import TimoshenkoModel, TimoshenkoPlant
from thermobeam.plant.timoshenko_energy import TimoshenkoEnergy
from thermobeam.reports.plots import lines
from thermobeam.robustness.baselines import lqr_feedback, lqr_gain
from thermobeam.robustness.full_plant import (
    full_plant_loop,
    full_state_from_slender,
    model_at,
    slenderness_margin,
)
from thermobeam.robustness.loops import Implementation, LinearLoop, simulate_loop
from thermobeam.robustness.margins import cross_check, grid_agreement
from thermobeam.runs.run import build_plant, design_loop, state_feedback_design
from thermobeam.runs.scenario import load_preset

MUS = (1e-12, 1e-10, 1e-9, 1e-8, 1e-6, 1e-4, 1e-3, 1e-2, 0.1)


def loops(scenario, nx: int) -> tuple[dict[str, tuple[LinearLoop, str]], object]:
    """The slender designs on one grid: name -> (loop, u1_source)."""
    plant = build_plant(scenario, nx=nx)
    of = design_loop(scenario, "output-feedback", plant)
    sf = LinearLoop.from_design(state_feedback_design(of))
    ofl = LinearLoop.from_design(of)
    c2 = LinearLoop.from_design(design_loop(scenario.with_overrides({"design": {"c1bar": 2.0}}),
                                            "state-feedback", plant))
    keep = np.r_[0:plant.layout.d.start]
    lqr = LinearLoop("lqr", plant.A, plant.B, measurement_map(plant),
                     lqr_feedback(plant, decay_rate=1.0).F, keep)
    return {"state-feedback": (sf, "state"), "output-feedback": (ofl, "state"),
            "output-feedback, u1 from the estimate": (ofl, "estimate"),
            "state-feedback, c1bar = 2": (c2, "state"), "lqr": (lqr, "state")}, plant


def part0(scenario, nxs, out):
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from test_timoshenko import MODELS, Manufactured, _beam_frequencies, _uncoupled
    from thermobeam.numerics.grid import make_grid
    from timoshenko_reference import frequencies

    mo = MODELS["paper-root"]
    ms = Manufactured(mo, 0.7 + 2.0j)
    rows = {}
    for kind, nx_list in (("chebyshev", (6, 10, 16)), ("upwind", (100, 200, 400))):
        errs = [ms.error(TimoshenkoPlant(mo, make_grid(kind, n))) for n in nx_list]
        rows[kind] = dict(nx=list(nx_list), error=errs)
        print(f"manufactured solution, {kind}: nx {nx_list}: " +
              ", ".join(f"{e:.3g}" for e in errs), flush=True)
    ups = rows["upwind"]["error"]
    print("upwind observed orders:", [round(float(np.log2(a / b)), 3)
                                      for a, b in itertools.pairwise(ups)])
    for root, ref_root in (("clamped", "clamped"), ("free-moment", "hinged")):
        m = _uncoupled(scenario.blade, root)
        ref = frequencies(m.eps, m.mu, m.b2, root=ref_root, count=6)
        errs = []
        for nx in (30, 60):
            om, _ = _beam_frequencies(m, nx, 6)
            errs.append(float(np.abs(om - ref).max() / ref.max()))
        rows[root] = dict(reference=ref.tolist(), error_nx30_60=errs)
        print(f"frequencies, {root}: reference {np.round(ref, 6).tolist()}, max relative "
              f"error nx 30 / 60: {errs[0]:.2g} / {errs[1]:.2g}", flush=True)
    out["verification"] = rows


def part1(scenario, nxs, out):
    blade = scenario.blade
    rows = []
    for nx in nxs:
        plant = build_plant(scenario, nx=nx)
        keep = np.r_[0:plant.layout.d.start]
        lam_s = float(np.linalg.eigvals(plant.A[np.ix_(keep, keep)]).real.max())
        for mu in (1e-2, 1e-3, 1e-4, 1e-5, blade.mu_phys):
            fp = TimoshenkoPlant(TimoshenkoModel.from_blade(blade, mu=mu), plant.grid)
            ev = np.linalg.eigvals(fp.A[np.ix_(fp.keep, fp.keep)])
            near = ev[np.argmin(np.abs(ev - lam_s))]
            rows.append(dict(nx=nx, mu=mu, slender=lam_s, nearest=float(near.real),
                             gap=float(abs(near - lam_s)), rightmost=float(ev.real.max()),
                             rightmost_imag=float(abs(ev[np.argmax(ev.real)].imag))))
    print("\n| nx | mu | eigenvalue near the slender +7.22629 | gap | rightmost (frequency) |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['nx']} | {r['mu']:.4g} | {r['nearest']:.6f} | {r['gap']:.3e} | "
              f"{r['rightmost']:+.4f} ({r['rightmost_imag']:.1f}) |")
    out["open_loop"] = rows


def part2(scenario, nxs, out):
    base = TimoshenkoModel.from_blade(scenario.blade)
    res = []
    for nx in nxs:
        lp, plant = loops(scenario, nx)
        for name, (loop, src) in lp.items():
            for damped in (False, True):
                row = dict(nx=nx, loop=name, damped=damped, slender=loop.rate(), rates={})
                for mu in (*MUS, base.mu):
                    model = model_at(base, mu, matched_damper=damped)
                    row["rates"][f"{mu:.4g}"] = full_plant_loop(loop, plant, model,
                                                                u1_source=src).rate()
                res.append(row)
                print(nx, name, "damped" if damped else "undamped",
                      {k: round(v, 3) for k, v in row["rates"].items()}, flush=True)
    print("\n| loop | root | nx | slender | " + " | ".join(f"{m:.0e}" for m in MUS)
          + f" | {base.mu:.3f} |")
    print("|---|---|---|---|" + "---|" * (len(MUS) + 1))
    for r in res:
        print(f"| {r['loop']} | {'damped' if r['damped'] else 'paper'} | {r['nx']} | "
              f"{r['slender']:+.3f} | " + " | ".join(f"{v:+.2f}" for v in r["rates"].values())
              + " |")
    out["rates"] = res


def _z0(loop: LinearLoop, seed: int = 0) -> np.ndarray:
    s = loop.system()
    z = np.zeros(s.M.shape[0])
    z[s.keep] = np.random.default_rng(seed).standard_normal(s.keep.size)
    return z


def part3(scenario, nxs, out, overrides=None, label="paper", names=None):
    sc = scenario.with_overrides(overrides) if overrides else scenario
    base = TimoshenkoModel.from_blade(sc.blade)
    per_grid = {}
    for nx in nxs:
        lp, plant = loops(sc, nx)
        lp = {k: v for k, v in lp.items() if names is None or k in names}
        for name, (loop, src) in lp.items():
            for damped in (False, True):
                t0 = time.perf_counter()
                b = slenderness_margin(loop, plant, base, u1_source=src,
                                       matched_damper=damped, start=1e-12, factor=10.0,
                                       rtol=0.05)
                per_grid[(nx, name, damped)] = (b, loop, plant, src)
                print(label, nx, name, "damped" if damped else "undamped", b.status, b.value,
                      b.lower, b.upper, f"{time.perf_counter() - t0:.0f} s", flush=True)
    rows = []
    for name in lp:
        for damped in (False, True):
            (b1, *_), (b2, loop, plant, src) = (per_grid[(nx, name, damped)] for nx in nxs)
            agree = grid_agreement(tuple(nxs), b1, b2)
            row = dict(loop=name, damped=damped, status=[b1.status, b2.status],
                       margin=[b1.value, b2.value], lower=[b1.lower, b2.lower],
                       upper=[b1.upper, b2.upper], agreement=agree.relative_difference,
                       converged=agree.converged)
            if b2.status == "found" and label == "paper":
                def loop_at(mu, loop=loop, plant=plant, src=src, damped=damped):
                    return full_plant_loop(loop, plant, model_at(base, mu, matched_damper=damped),
                                           u1_source=src)

                lp_mid = loop_at(b2.value)
                cc = cross_check(lp_mid, lambda v: Implementation(), b2.value, _z0(lp_mid),
                                 60.0, loop_at=loop_at)
                row["cross_check"] = dict(below=cc.below, below_rate=cc.below_rate,
                                          above=cc.above, above_rate=cc.above_rate,
                                          passed=cc.passed)
                print("  cross-check", row["cross_check"], flush=True)
            rows.append(row)
    print(f"\n| loop ({label}) | root | mu* nx {nxs[0]} | mu* nx {nxs[1]} | agreement | "
          "cross-check 0.8x / 1.25x |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        def fmt(i, r=r):
            if r["status"][i] == "found":
                return f"{r['margin'][i]:.3g}"
            if r["status"][i] == "unstable-at-start":
                return f"< {r['upper'][i]:.0e}"
            if r["status"][i] == "stable-throughout":
                return f"> {r['lower'][i]:.3g}"
            return r["status"][i]
        cc = r.get("cross_check")
        ccs = (f"{cc['below_rate']:+.3f} / {cc['above_rate']:+.3f} "
               f"({'pass' if cc['passed'] else 'FAIL'})") if cc else "—"
        agr = f"{r['agreement']:.1%}" if r["agreement"] is not None else "—"
        print(f"| {r['loop']} | {'damped' if r['damped'] else 'paper'} | {fmt(0)} | {fmt(1)} | "
              f"{agr} | {ccs} |")
    out[f"margins_{label}"] = rows


def part4(scenario, nxs, out):
    for label, ov in (("no-heat-coupling", {"choices": {"thermal_coupling": False}}),
                      ("hamilton-sign", {"choices": {"tip_heat_sign": "hamilton"}})):
        part3(scenario, nxs, out, overrides=ov, label=label, names=("state-feedback",))


def part5(scenario, nxs, out, fig_dir: Path):
    nx = nxs[-1]
    lp, plant = loops(scenario, nx)
    base = TimoshenkoModel.from_blade(scenario.blade)
    sf, _ = lp["state-feedback"]
    fl = full_plant_loop(sf, plant, base)
    M = fl.generator()
    ev = np.linalg.eigvals(M)
    ev = ev[np.argsort(-ev.real)][:8]
    print(f"\nrightmost eigenvalues, state feedback on the full plant (mu = {base.mu:.4f}, "
          f"nx {nx}):", np.round(ev, 4))
    # the paper's initial data, d = 0 (its disturbance would hide the growth)
    ini = scenario.initial_values()
    S0 = plant.initial_state(ini["xi0"], ini["eta0"], ini["u0"], ini["z0"], ini["X0"],
                             0 * np.asarray(ini["d0"], dtype=float))
    fp = TimoshenkoPlant(base, plant.grid)
    P0 = full_state_from_slender(S0, plant, scenario.blade, fp)
    series = {}
    for name, loop in (("slender plant", sf), ("full plant", fl)):
        z0 = S0 if loop is sf else P0
        tr = simulate_loop(loop, Implementation(), z0, 4.0, step=1e-3, outputs=400)
        if loop is sf:
            X = tr.z[:, plant.layout.X][:, 0]
        else:
            X = tr.z[:, fp.layout.X]
            E = TimoshenkoEnergy(fp).energy(tr.z[:, :fp.layout.size])
            lines(fig_dir / "energy_full_plant.png", tr.t,
                  {"transverse kinetic": E.transverse_kinetic, "rotary kinetic":
                   E.rotary_kinetic, "bending": E.bending, "shear": E.shear, "disk": E.disk},
                  "Energy, slender state feedback on the full plant (mu = 0.343)",
                  "energy (E* I* / L*)")
            out["trajectory"] = dict(t=tr.t[::10].tolist(), X=X[::10].tolist(),
                                     energy=E.total[::10].tolist(), rate=tr.rate)
        series[f"X(t), {name}"] = X
        print(name, "rate", tr.rate, "final |X|", abs(X[-1]), flush=True)
    lines(fig_dir / "X_full_plant.png", tr.t, series,
          "Tip displacement X(t) under the slender state feedback", "X (varpi(0))")
    out["physical_spectrum"] = [[float(v.real), float(v.imag)] for v in ev]


def part6(scenario, nxs, out):
    nx = nxs[0]
    plant = build_plant(scenario, nx=nx)
    fp = TimoshenkoPlant(TimoshenkoModel.from_blade(scenario.blade), plant.grid)
    K = fp.keep
    g = lqr_gain(fp.A[np.ix_(K, K)], fp.B[K], decay_rate=0.5, Q=np.ones(K.size), R=1.0)
    ev = np.linalg.eigvals(fp.A[np.ix_(K, K)] + fp.B[K] @ g.F)
    print(f"\nLQR designed on the full plant (nx {nx}, decay 0.5): rightmost {ev.real.max():+.4f}")
    out["full_plant_lqr"] = dict(nx=nx, rightmost=float(ev.real.max()))


def part7(out, fig_dir: Path):
    from thermobeam.io.output import atomic_savefig
    from thermobeam.reports.plots import _figure

    fig = _figure(figsize=(7.5, 4.5))
    ax = fig.subplots()
    nx = max(r["nx"] for r in out["rates"])
    for r in out["rates"]:
        if r["nx"] != nx or r["loop"] not in ("state-feedback", "output-feedback"):
            continue
        mus = np.array([float(k) for k in r["rates"]])
        rates = np.array(list(r["rates"].values()))
        ax.plot(mus, np.sign(rates) * np.log10(1 + np.abs(rates)), "o-" if r["damped"] else
                "s--", label=f"{r['loop']}, {'damped root' if r['damped'] else 'paper root'}")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.axvspan(1e-12, 1e-4, color="0.9", zorder=0)
    ax.set_xscale("log")
    ax.set_xlabel("rotary inertia mu (physical: 0.343; grey: rotation branch unresolved "
                  "without the damper)")
    ax.set_ylabel("sign(rate) log10(1 + |rate|)")
    ax.set_title(f"Slender designs on the full Timoshenko plant (nx {nx})")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    atomic_savefig(fig, fig_dir / "rate_vs_mu.png", dpi=110)
    print("wrote", fig_dir / "rate_vs_mu.png")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nx", type=int, nargs=2, default=[120, 160])
    ap.add_argument("--part", type=int, nargs="+", default=[0, 1, 2, 3, 4, 5, 6, 7])
    ap.add_argument("--out", default="docs/timoshenko")
    args = ap.parse_args()
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "study.json"
    out = json.loads(path.read_text()) if path.exists() else {}
    sc = load_preset("paper")
    parts = {0: part0, 1: part1, 2: part2, 3: part3, 4: part4, 6: part6}
    for p in args.part:
        t0 = time.perf_counter()
        if p == 5:
            part5(sc, args.nx, out, out_dir)
        elif p == 7:
            part7(out, out_dir)
        else:
            parts[p](sc, args.nx, out)
        print(f"[part {p}: {time.perf_counter() - t0:.0f} s]", flush=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(out, indent=1, default=float))
        tmp.replace(path)  # each part saved whole: the study resumes by --part


if __name__ == "__main__":
    main()
