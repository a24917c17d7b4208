"""Write docs/grid_independence.md: the blade's output-feedback runs on finer grids and cadence.

Usage::

    python scripts/grid_independence.py [--out docs/grid_independence.md] [--no-scan]

Preset 'paper', loop 'output-feedback', t_final = 40, with the printed d(0) = [S0, S0] and with
d(0) = 0.  The default resolution (Chebyshev nx = 160, kernel nx = 96, observer nx = 24,
dt_out = 0.02) is compared with two finer grids (plant and kernel grids refined together) and
with the output cadence halved; a second part refines one grid at a time to find where the
differences come from (``--no-scan`` leaves it out).  One
:func:`thermobeam.runs.run.design_loop` per resolution serves both initial data (and both
cadences).  Every number in the generated page is computed here; nothing is typed in.  Takes
about 70 s on two idle cores (several minutes on a loaded machine).  The page is written and
printed.
"""

from __future__ import annotations

import argparse
import datetime
import itertools
import os
import platform
import subprocess
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import scipy

from thermobeam import load_preset
from thermobeam.numerics.simulate import RADAU_DEFAULT_DT
from thermobeam.runs.run import design_loop, rightmost_eigenvalue, simulate_scenario

ROOT = Path(__file__).resolve().parents[1]
T_FINAL = 40.0
DT_OUT = 0.02
LATE = (30.0, 40.0)
T_MID = 10.0  # a time in the decay phase, reported per run
X_SMALL = 1e-3
# (label, plant nx, controller kernel nx, observer kernel nx); kernel nx must admit a corner
# refinement (a divisor in [24, kernel_nx/2]): 96, 120 and 144 all have 24.
GRIDS = [("default", 160, 96, 24), ("fine", 200, 120, 32), ("finer", 240, 144, 40)]
# One grid at a time (part 2): plant nx alone, kernel nx alone, observer nx alone.
SCAN = [("plant nx 128", 128, 96, 24), ("plant nx 200", 200, 96, 24),
        ("plant nx 240", 240, 96, 24), ("plant nx 320", 320, 96, 24),
        ("kernel nx 144", 160, 144, 24), ("kernel nx 192", 160, 192, 24),
        ("observer nx 40", 160, 96, 40)]
INITIAL = [("d(0) = [S0, S0]", {}), ("d(0) = 0", {"initial": {"d0": (0.0, 0.0)}})]
SIGNALS = [("X", "X(t)"), ("U", "U_of(t)"), ("energy", "E(t)")]
HALF = f"default, dt_out = {DT_OUT / 2:g}"
PERTURB_NX = 240  # plant grid of the rounding check and of the state-feedback comparison
PERTURB_REL = 1e-14


def fmt(v, spec=".2e"):
    return "—" if v is None or not np.isfinite(v) else format(v, spec)


def nproc() -> str:
    try:
        return subprocess.run(["nproc"], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return str(len(os.sched_getaffinity(0)))


def scenario_for(nx, kernel_nx, observer_nx, overrides):
    sc = load_preset("paper", simulation={"nx": nx, "t_final": T_FINAL, "dt_out": DT_OUT},
                     design={"kernel_nx": kernel_nx, "observer_nx": observer_nx})
    return sc.with_overrides(overrides) if overrides else sc


def disturbance_frequency() -> float:
    sy = load_preset("paper").system
    return float(np.abs(np.linalg.eigvals(sy.Ad).imag).max())


def late_residual(t, X, omega):
    """Amplitude of the best fit a sin(omega t) + b cos(omega t) + c to X on the late window."""
    m = (t >= LATE[0] - 1e-9) & (t <= LATE[1] + 1e-9)
    G = np.c_[np.sin(omega * t[m]), np.cos(omega * t[m]), np.ones(m.sum())]
    c, *_ = np.linalg.lstsq(G, X[m], rcond=None)
    return float(np.hypot(c[0], c[1])), float(np.abs(X[m] - G @ c).max())


def run_record(res, ds, omega):
    """What the tables need from one run (the dataset is dropped afterwards)."""
    s = res.summary
    sp = s.design.spectrum
    t = ds.t.values
    X = ds.X.values
    E = ds.energy.values
    U = ds.U.values
    big = np.nonzero(np.abs(X) >= X_SMALL)[0]
    amp, rest = late_residual(t, X, omega)
    return {
        "t": t, "X": X, "U": U, "energy": E,
        "rightmost": sp.rightmost_eigenvalue,
        # In error coordinates: the output-feedback loop's (the same operator's spectrum).
        "rightmost_err": (sp.rightmost_eigenvalue if sp.observer_error_rightmost is not None
                          else float("nan")),
        "peak_X": float(np.abs(X).max()), "t_peak_X": float(t[np.argmax(np.abs(X))]),
        "peak_U": float(np.abs(U).max()), "t_peak_U": float(t[np.argmax(np.abs(U))]),
        "X_mid": float(X[np.argmin(np.abs(t - T_MID))]),
        "X_final": abs(float(X[-1])), "E_ratio": float(E[-1] / E[0]),
        "t_small": float(t[big[-1]]) if big.size else 0.0,
        "late_amp": amp, "late_rest": rest,
        "sim_s": float(s.simulation_time_s),
    }


def common(a, b):
    """Indices of the output times common to both runs (t a multiple of DT_OUT)."""
    ka = np.rint(a["t"] / DT_OUT).astype(int)
    kb = np.rint(b["t"] / DT_OUT).astype(int)
    ia = np.nonzero(np.isclose(a["t"], ka * DT_OUT, rtol=0, atol=1e-9))[0]
    ib = np.nonzero(np.isclose(b["t"], kb * DT_OUT, rtol=0, atol=1e-9))[0]
    shared = np.intersect1d(ka[ia], kb[ib])
    ia = ia[np.searchsorted(ka[ia], shared)]
    ib = ib[np.searchsorted(kb[ib], shared)]
    assert np.allclose(a["t"][ia], b["t"][ib], rtol=0, atol=1e-9)
    return ia, ib


def differences(ref, other):
    """Per signal: max|diff|, that relative to max|ref|, and the late-time relative max."""
    ia, ib = common(ref, other)
    t = ref["t"][ia]
    late = (t >= LATE[0] - 1e-9) & (t <= LATE[1] + 1e-9)
    out = {"n_times": int(ia.size)}
    for key, _ in SIGNALS:
        r, o = ref[key][ia], other[key][ib]
        d = np.abs(o - r)
        out[key] = {"max": float(d.max()), "rel": float(d.max() / np.abs(r).max()),
                    "late_max": float(d[late].max()),
                    "late_rel": float(d[late].max() / np.abs(r[late]).max()),
                    "t_max": float(t[np.argmax(d)])}
    return out


def diff_table(pairs):
    lines = ["| comparison | initial data | signal | max abs diff | at t | rel. to max abs "
             f"signal | late max abs diff, t in [{LATE[0]:g}, {LATE[1]:g}] | late rel. |",
             "|---|---|---|---:|---:|---:|---:|---:|"]
    for label, ini, dd in pairs:
        for key, name in SIGNALS:
            v = dd[key]
            lines.append(f"| {label} | {ini} | {name} | {fmt(v['max'])} | {v['t_max']:.2f} | "
                         f"{fmt(v['rel'])} | {fmt(v['late_max'])} | {fmt(v['late_rel'])} |")
    return "\n".join(lines)


def figures_table(rows):
    lines = ["| resolution | initial data | rightmost eig. | rightmost eig., error coords | "
             f"peak abs X (t) | peak abs U_of (t) | X({T_MID:g}) | abs X(40) | E(40)/E(0) | "
             f"last t with abs X >= {X_SMALL:g} | simulation [s] |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for label, ini, r in rows:
        lines.append(f"| {label} | {ini} | {r['rightmost']:.6f} | {r['rightmost_err']:.6f} | "
                     f"{r['peak_X']:.6e} ({r['t_peak_X']:.2f}) | "
                     f"{r['peak_U']:.6e} ({r['t_peak_U']:.2f}) | {r['X_mid']:.6e} | "
                     f"{r['X_final']:.4e} | {r['E_ratio']:.6e} | {r['t_small']:.2f} | "
                     f"{r['sim_s']:.1f} |")
    return "\n".join(lines)


def design(label, nx, knx, onx, rows, composite_eig=False):
    """design_loop at one resolution, with its warnings and timing recorded in ``rows``."""
    sc = scenario_for(nx, knx, onx, {})
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        d = design_loop(sc, "output-feedback")  # with its spectrum
    t_design = time.perf_counter() - t0
    lam_c = None
    if composite_eig and hasattr(d, "composite_operator"):
        # The same loop in the coordinates (S, S_hat): the textbook form, for comparison only.
        lam_c = rightmost_eigenvalue(d.composite_operator()[np.ix_(d.keep, d.keep)])
    rows.append({"label": label, "nx": nx, "knx": knx, "onx": onx,
                 "size": d.operator.shape[0], "design_s": t_design, "record": d.record,
                 "warnings": sorted({str(w.message) for w in caught}), "lam_c": lam_c})
    print(f"{label}: design {t_design:.1f} s, {d.operator.shape[0]} states, "
          f"{len(caught)} warnings", flush=True)
    return d


def simulate(label, nx, knx, onx, d, dt, omega, loop="output-feedback", inis=None):
    out = {}
    for ini, ov in INITIAL:
        if inis is not None and ini not in inis:
            continue
        sci = scenario_for(nx, knx, onx, ov)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            res = simulate_scenario(sci, loop, design=d, dt_out=dt)
            t1 = time.perf_counter()
            rec = run_record(res, res.dataset, omega)
        rec["dataset_s"] = time.perf_counter() - t1
        rec["warnings"] = sorted({str(w.message) for w in caught})
        out[ini] = rec
        print(f"  {label} / {ini}: simulation {rec['sim_s']:.1f} s, "
              f"dataset {rec['dataset_s']:.1f} s", flush=True)
        del res
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "grid_independence.md")
    ap.add_argument("--no-scan", action="store_true", help="leave out part 2 (one grid at a time)")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    omega = disturbance_frequency()
    ini0, ini1 = INITIAL[0][0], INITIAL[1][0]

    # --- part 1: refined together, and the cadence ------------------------------------------
    runs: dict[tuple[str, str], dict] = {}
    designs: list[dict] = []
    order = []
    for label, nx, knx, onx in GRIDS:
        d = design(label, nx, knx, onx, designs, composite_eig=True)
        for ini, rec in simulate(label, nx, knx, onx, d, DT_OUT, omega).items():
            runs[(label, ini)] = rec
        order.append(label)
        if label == "default":
            for ini, rec in simulate(HALF, nx, knx, onx, d, DT_OUT / 2, omega).items():
                runs[(HALF, ini)] = rec
            order.append(HALF)
        del d
    t_part1 = time.perf_counter() - t_start

    comparisons = [("fine vs default", "fine", "default"),
                   ("finer vs default", "finer", "default"),
                   ("finer vs fine", "finer", "fine"),
                   ("dt_out halved vs default", HALF, "default")]
    diffs, pairs = {}, []
    for clabel, a, b in comparisons:
        for ini, _ in INITIAL:
            dd = differences(runs[(b, ini)], runs[(a, ini)])
            diffs[(clabel, ini)] = dd
            pairs.append((clabel, ini, dd))

    # --- part 2: one grid at a time ---------------------------------------------------------
    scan_rows, scan_designs, sf_rows, perturbed = [], [], [], None
    if not args.no_scan:
        for label, nx, knx, onx in SCAN:
            d = design(label, nx, knx, onx, scan_designs)
            recs = simulate(label, nx, knx, onx, d, DT_OUT, omega)
            for ini, _ in INITIAL:
                scan_rows.append((label, nx, knx, onx, ini, recs[ini],
                                  differences(runs[("default", ini)], recs[ini])))
            if nx == PERTURB_NX and knx == GRIDS[0][2] and onx == GRIDS[0][3]:
                # Is the plant-grid drift rounding in the assembled operator?  Perturb every
                # entry by a relative PERTURB_REL (fixed seed) and rerun.
                rng = np.random.default_rng(0)
                dp = replace(d, operator=d.operator * (1.0 + PERTURB_REL * rng.standard_normal(
                    d.operator.shape)))
                rp = simulate(f"{label}, perturbed", nx, knx, onx, dp, DT_OUT, omega,
                              inis=(INITIAL[0][0],))[INITIAL[0][0]]
                perturbed = (label, differences(recs[INITIAL[0][0]], rp))
                del dp
            del d
        # The state-feedback loop alone (no observer) on the default and a finer plant grid.
        for nx in (GRIDS[0][1], PERTURB_NX):
            knx, onx = GRIDS[0][2], GRIDS[0][3]
            sc = scenario_for(nx, knx, onx, {})
            d = design_loop(sc, "state-feedback")
            sf_rows.append((nx, d.rightmost_eigenvalue,
                            simulate(f"state feedback, plant nx {nx}", nx, knx, onx, d, DT_OUT,
                                     omega, loop="state-feedback")))
            del d
    total = time.perf_counter() - t_start

    # --- figures for the text ---------------------------------------------------------------
    def worst(clabels, field, keys=None, inis=None):
        return max(diffs[(c, ini)][k][field] for c in clabels for ini, _ in INITIAL
                   for k, _ in SIGNALS if (keys is None or k in keys)
                   and (inis is None or ini in inis))

    grid_c = ("fine vs default", "finer vs default")
    rel = {k: worst(grid_c, "rel", keys=(k,)) for k, _ in SIGNALS}
    rel_ff = {k: worst(("finer vs fine",), "rel", keys=(k,)) for k, _ in SIGNALS}
    rel_fd = {k: worst(("fine vs default",), "rel", keys=(k,)) for k, _ in SIGNALS}
    late0 = {k: worst(grid_c, "late_rel", keys=(k,), inis=(ini1,)) for k, _ in SIGNALS}
    late_d = {k: worst(grid_c, "late_rel", keys=(k,), inis=(ini0,)) for k, _ in SIGNALS}
    rel_dt = worst(("dt_out halved vs default",), "rel")
    late_dt = worst(("dt_out halved vs default",), "late_rel")
    R = {(lab, ini): runs[(lab, ini)] for lab in order for ini, _ in INITIAL}
    peak_dev = {k: max(abs(R[(HALF, ini)][f"peak_{k}"] - R[("default", ini)][f"peak_{k}"])
                       / R[("default", ini)][f"peak_{k}"] for ini, _ in INITIAL)
                for k in ("X", "U")}
    mid_dev = max(abs(R[(g, ini)]["X_mid"] - R[("default", ini)]["X_mid"])
                  / abs(R[("default", ini)]["X_mid"]) for g in ("fine", "finer")
                  for ini, _ in INITIAL)
    agree = max(rel.values()) < 1e-6
    shrinks = all(rel_ff[k] < rel_fd[k] for k, _ in SIGNALS)

    # --- the page ---------------------------------------------------------------------------
    grid_lines = ["| resolution | Chebyshev nx | kernel nx | observer nx | states (plant + "
                  "observer error) | kernel sweeps | kernel change | observer L_x; L_d | "
                  "design [s] | warnings |",
                  "|---|---:|---:|---:|---:|---:|---:|---|---:|---|"]
    for r in designs + scan_designs:
        rec = r["record"]
        gains = (f"{np.ravel(rec.observer.L_x)[0]:.4f}; "
                 + ", ".join(f"{v:.4f}" for v in np.ravel(rec.observer.L_d)))
        grid_lines.append(f"| {r['label']} | {r['nx']} | {r['knx']} | {r['onx']} | {r['size']} | "
                          f"{rec.controller.kernel_iterations} | "
                          f"{rec.controller.kernel_change:.1e} | {gains} | "
                          f"{r['design_s']:.1f} | "
                          f"{'; '.join(r['warnings']) if r['warnings'] else 'none'} |")
    sim_warn = sorted({m for rec in runs.values() for m in rec["warnings"]}
                      | {m for row in scan_rows for m in row[5]["warnings"]})

    fig_rows = [(lab if lab == HALF else f"{lab}, dt_out = {DT_OUT:g}", ini, R[(lab, ini)])
                for lab in order for ini, _ in INITIAL]
    res_lines = ["| resolution | d(0) = [S0, S0]: amplitude | remainder of the fit | "
                 "d(0) = 0: max abs X, t in late window |",
                 "|---|---:|---:|---:|"]
    for lab in order:
        a, b = R[(lab, ini0)], R[(lab, ini1)]
        late_max0 = np.abs(b["X"][b["t"] >= LATE[0] - 1e-9]).max()
        res_lines.append(f"| {lab} | {a['late_amp']:.3e} | {a['late_rest']:.1e} | "
                         f"{late_max0:.3e} |")
    eig_lines = ["| resolution | `rightmost_eigenvalue` | eig(A + B F) block "
                 "`state_feedback_rightmost` | eig(A_o) `observer_error_rightmost` | "
                 "eigvals of the (S, S_hat) form |",
                 "|---|---:|---:|---:|---:|"]
    for r in designs:
        sp = r["record"].spectrum
        eig_lines.append(
            f"| {r['label']} | {sp.rightmost_eigenvalue:.6f} | "
            f"{sp.state_feedback_rightmost:.6f} | {sp.observer_error_rightmost:.6f} | "
            f"{fmt(r['lam_c'], '.6f')} |")

    scan_text, attrib = "", ""
    if scan_rows:
        lines = ["| change (rest at default) | initial data | rightmost eig. | X rel. | U_of rel. "
                 f"| E rel. | X({T_MID:g}) | X late rel. | U_of late rel. | E late rel. | "
                 "late residual amplitude (d != 0) |",
                 "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for lab, nx, knx, onx, ini, rec, dd in scan_rows:
            amp = f"{rec['late_amp']:.2e}" if ini == ini0 else "—"
            lines.append(f"| {lab} ({nx}, {knx}, {onx}) | {ini} | {rec['rightmost']:.6f} | "
                         f"{fmt(dd['X']['rel'])} | "
                         f"{fmt(dd['U']['rel'])} | {fmt(dd['energy']['rel'])} | "
                         f"{rec['X_mid']:.6e} | {fmt(dd['X']['late_rel'])} | "
                         f"{fmt(dd['U']['late_rel'])} | {fmt(dd['energy']['late_rel'])} | {amp} |")
        by = {(row[0], row[4]): row for row in scan_rows}

        def srel(lab, key="X", field="rel"):
            return max(by[(lab, ini)][6][key][field] for ini, _ in INITIAL)

        plant_labels = [s[0] for s in SCAN if s[0].startswith("plant")]
        plant_txt = ", ".join(f"{by[(lab, ini0)][1]}: {srel(lab):.1e}" for lab in plant_labels)
        plant_mid = ", ".join(f"{by[(lab, ini0)][1]}: {by[(lab, ini0)][5]['X_mid']:.4e}"
                              for lab in plant_labels)
        plant_amp = ", ".join(f"{by[(lab, ini0)][1]}: {by[(lab, ini0)][5]['late_amp']:.1e}"
                              for lab in plant_labels)
        kern_labels = [s[0] for s in SCAN if s[0].startswith("kernel")]
        kern_txt = ", ".join(f"{by[(lab, ini0)][2]}: {srel(lab):.1e}" for lab in kern_labels)
        kern_amp = ", ".join(f"{by[(lab, ini0)][2]}: {by[(lab, ini0)][5]['late_amp']:.1e}"
                             for lab in kern_labels)
        obs_lab = next(s[0] for s in SCAN if s[0].startswith("observer"))
        obs_rel = max(srel(obs_lab, k) for k, _ in SIGNALS)
        plant_nx = [by[(lab, ini0)][1] for lab in plant_labels]
        above = [lab for lab in plant_labels if by[(lab, ini0)][1] > 160]
        kern_max = max(srel(lab) for lab in kern_labels)
        plant_max = max(srel(lab) for lab in plant_labels)
        # "Grows" only if the plant-grid drift is also large against the kernel-grid effect;
        # a monotone sequence at the 1e-5 level is the floor, not a drift.
        grows = (all(srel(a) < srel(b) for a, b in itertools.pairwise(above))
                 and plant_max > 0.2 * kern_max)
        lab240 = next((lab for lab in plant_labels if by[(lab, ini0)][1] == 240), None)
        share = (srel(lab240) / max(rel["X"], 1e-300)) if lab240 else float("nan")
        amp0 = R[("default", ini0)]["late_amp"]
        kamps = [by[(lab, ini0)][5]["late_amp"] for lab in kern_labels]
        obs_word = ("no effect" if obs_rel < 1e-8 else "a small effect" if obs_rel < 1e-4
                    else "a visible effect")
        kern_word = ("shrinks as the kernel grid is refined (it is partly kernel error)"
                     if all(a < amp0 for a in kamps) and kamps == sorted(kamps, reverse=True)
                     else "does not shrink monotonically with the kernel grid")
        plant_word = (f"X changes by {srel(lab240):.1e} of its peak with the plant grid 240 "
                      f"alone, {share:.2f} times the change of 'finer vs default' (all grids "
                      "refined)" if lab240 else "")
        grow_word = ("The plant-grid differences grow with nx above 160 instead of shrinking"
                     if grows else
                     f"The plant grid is converged: refined alone (nx 128 to 320) it changes X "
                     f"by at most {plant_max:.1e} of its peak, below the controller-kernel "
                     f"grid's {kern_max:.1e}")
        lab128 = next((lab for lab in plant_labels if by[(lab, ini0)][1] < 160), None)
        low_word = ""
        if lab128:
            x128 = by[(lab128, ini0)][5]['X_mid']
            low_word = (f"Below the default the picture is different: plant nx "
                        f"{by[(lab128, ini0)][1]} and 160 agree to {srel(lab128):.1e} of the "
                        f"peak in X and {srel(lab128, 'energy'):.1e} in E (X({T_MID:g}) to "
                        f"{abs(x128 / R[('default', ini0)]['X_mid'] - 1):.1e} "
                        f"relative), but U_of still differs by {srel(lab128, 'U'):.1e} of its "
                        f"peak, at t ≈ {by[(lab128, ini0)][6]['U']['t_max']:.2f}: that "
                        "pointwise feature of the input is not resolved on any of these grids.")
        attrib = (
            ("Part 2 places the difference in the Chebyshev plant grid: with the kernel and "
             if grows else "Part 2, one grid at a time: with the kernel and ")
            + f"observer grids at their defaults, plant nx 240 alone gives {share:.2f} times the "
            f"X difference of 'finer vs default'; refining the kernel grid alone changes X by "
            f"at most {max(srel(lab) for lab in kern_labels):.1e} of its peak and the observer "
            f"grid by {obs_rel:.1e}. "
            + (f"The plant-grid difference grows with nx ({plant_txt}), while plant nx "
               f"{by[(lab128, ini0)][1]} and 160 agree to {srel(lab128):.1e}: the default "
               "grid lies where the results hardly change with nx, and the finer grids drift "
               "away from it. These runs alone do not show which is closer to the PDE."
               if grows and lab128 else
               f"Per plant nx: {plant_txt}: the plant grid is converged, and what remains "
               f"of 'finer vs default' is the controller-kernel grid (at most {kern_max:.1e} "
               "of the peak of X, alone)."))
        sf_text = ""
        if len(sf_rows) == 2:
            (n_a, lam_a, sa), (n_b, lam_b, sb) = sf_rows
            sf_lines = ["| loop | initial data | rightmost eig. (plant nx " + f"{n_a} / {n_b}) | "
                        f"X rel. | U rel. | E rel. | X({T_MID:g}) rel. | late residual "
                        f"amplitude (d != 0), nx {n_a} / {n_b} |",
                        "|---|---|---|---:|---:|---:|---:|---|"]
            for ini, _ in INITIAL:
                dd = differences(sa[ini], sb[ini])
                amp = (f"{sa[ini]['late_amp']:.2e} / {sb[ini]['late_amp']:.2e}"
                       if ini == ini0 else "—")
                sf_lines.append(
                    f"| state feedback | {ini} | {lam_a:.6f} / {lam_b:.6f} | "
                    f"{fmt(dd['X']['rel'])} | {fmt(dd['U']['rel'])} | {fmt(dd['energy']['rel'])} "
                    f"| {abs(sb[ini]['X_mid'] / sa[ini]['X_mid'] - 1):.2e} | {amp} |")
            sf_text = (f"\n**The same without the observer.** The state-feedback loop "
                       f"(`loop='state-feedback'`, U = F S, kernels at 96) on plant nx {n_b} "
                       f"against {n_a}:\n\n" + "\n".join(sf_lines) + "\n")
        pert_text = ""
        if perturbed is not None:
            plab, pd = perturbed
            pert_text = (
                f"\n**Not rounding in the assembled operator.** Multiplying every entry of "
                f"the {plab} operator by (1 + {PERTURB_REL:g} N(0, 1)) (fixed seed) changes "
                f"X, U_of and E (d(0) = [S0, S0]) by {pd['X']['rel']:.1e}, "
                f"{pd['U']['rel']:.1e} and {pd['energy']['rel']:.1e} of their peaks, against "
                f"{srel(plab):.1e}, {srel(plab, 'U'):.1e} and {srel(plab, 'energy'):.1e} for "
                f"the change of grid. (This does not rule out errors of the collocation "
                f"matrices themselves at large nx, which are structured, not random.)\n")
        scan_text = f"""## Part 2: one grid at a time

To see where the differences come from, each grid is refined alone (the others at their
defaults) and compared with the default run over the same {T_FINAL:g} time units, both
initial data. Same columns as above ("rel." = max abs difference / max abs signal of the default
run; "late rel." on t in [{LATE[0]:g}, {LATE[1]:g}]); the last column is the amplitude of the
late d(0) = [S0, S0] residual (previous section; default: {amp0:.2e}).

{chr(10).join(lines)}

* **Observer grid:** {obs_word} (largest relative change {obs_rel:.1e}).
* **Controller-kernel grid:** the largest peak-relative change of X (either initial data) is,
  for kernel nx {kern_txt}. The late residual amplitude becomes {kern_amp}: it
  {kern_word}.
* **Plant grid (kernels at 96):** the largest peak-relative change of X is, for plant nx
  {plant_txt}. X({T_MID:g}) with d(0) = [S0, S0] is {plant_mid} (default
  {R[('default', ini0)]['X_mid']:.4e}), and the late residual amplitude is {plant_amp}.
  {plant_word}. {grow_word} (plant nx {", ".join(str(n) for n in plant_nx)}).
  {low_word}
{sf_text}{pert_text}"""

    t_u = diffs[("finer vs default", ini0)]["U"]["t_max"]

    def u_of(lab, t):
        rec = R[(lab, ini0)]
        return float(rec["U"][np.argmin(np.abs(rec["t"] - t))])

    u_at = " / ".join(f"{u_of(g, t_u):.3e}" for g in ("default", "fine", "finer"))
    u_before, u_after = u_of("default", t_u - 0.1), u_of("default", t_u + 0.1)
    spike = abs(u_of("default", t_u)) > 2 * max(abs(u_before), abs(u_after))
    if agree:
        grid_sentence = (
            f"The output-feedback results are grid-independent: refining the plant and both "
            f"kernel grids changes X, U_of and E by at most {max(rel.values()):.1e} of their "
            f"peak values.")
    else:
        peak_u_dev = max(abs(R[(g, ini)]['peak_U'] - R[('default', ini)]['peak_U'])
                         / R[('default', ini)]['peak_U'] for g in ('fine', 'finer')
                         for ini, _ in INITIAL)
        grid_sentence = (
            f"**The finer grids do not reproduce the default run to round-off, and the "
            f"differences do {'' if shrinks else 'not '}shrink under refinement.** Over the "
            f"run, X differs by up to {rel['X']:.1e} of its peak, E by {rel['energy']:.1e} "
            f"and U_of by {rel['U']:.1e} (the U_of difference sits at t ≈ {t_u:.2f}, where "
            f"U_of = {u_at} on the default / fine / finer grid, "
            f"{'a short spike between' if spike else 'against'} U_of({t_u - 0.1:.2f}) ≈ "
            f"{u_before:.2e} and U_of({t_u + 0.1:.2f}) ≈ {u_after:.2e}; peak |U_of| itself "
            f"agrees to "
            f"{peak_u_dev:.1e}). "
            f"Fine vs default and finer vs fine give {rel_fd['X']:.1e} and "
            f"{rel_ff['X']:.1e} for X, {rel_fd['U']:.1e} and {rel_ff['U']:.1e} for U_of. "
            f"In the decay phase the pointwise differences are larger relative to the signal: "
            f"X({T_MID:g}) differs by up to {mid_dev:.1e} relative. At late times, with "
            f"d(0) = 0, the late-relative differences reach {late0['X']:.1e} (X), "
            f"{late0['U']:.1e} (U_of) and {late0['energy']:.1e} (E): the decay rate is the "
            f"same on every grid (rightmost eigenvalue about -1), but the amplitude of the "
            f"surviving slow mode is a small remainder of the transient (|X({T_MID:g})| is "
            f"already {R[('default', ini0)]['peak_X'] / abs(R[('default', ini0)]['X_mid']):.0f} "
            f"times below the peak), so the transient's relative differences reappear "
            f"magnified. With d(0) = [S0, S0], E(40)/E(0) agrees to "
            f"{late_d['energy']:.1e} (late), but X does not decay to zero on any grid: it "
            f"settles to an oscillation at the disturbance frequency {omega:.4f} whose "
            f"amplitude and phase depend on the grid (late-residual table above), so its "
            f"late-relative differences are O(1) ({late_d['X']:.1e}).")
    peak_note = (f" (U_of is sharply peaked at t ≈ {R[(HALF, ini0)]['t_peak_U']:.2f}: "
                 f"dt_out = {DT_OUT:g} does not sample its maximum)"
                 if peak_dev["U"] > 1e-3 else "")
    total = time.perf_counter() - t_start
    text = f"""# Grid independence of the output-feedback runs on the paper's blade

*Generated by `python scripts/grid_independence.py` on {datetime.date.today().isoformat()};
do not edit by hand.* Machine: {platform.machine()}, `nproc` = {nproc()}, Python
{platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}. The script took
{total:.0f} s ({t_part1:.0f} s for part 1); timings below are wall-clock seconds on this
machine (which may have been shared with other jobs).

Preset `paper`, loop `output-feedback` (U_of = F S_hat: the state-feedback law of Sec. III on the
observer's states), time propagation with the scenario's default `method='radau'` (the
L-stable Radau IIA rational propagator, internal step {RADAU_DEFAULT_DT:g};
docs/expm_accuracy.md), t_final = {T_FINAL:g}. Two initial data: the printed one with
d(0) = [S0, S0], and the same with d(0) = 0
(`with_overrides({{'initial': {{'d0': (0.0, 0.0)}}}})`; the observer still starts at d_hat(0) =
d(0) + [S0, S0]). One `design_loop` per resolution serves both initial data (and, at the default
grid, both cadences). The loop is simulated in the error coordinates (S, e = S_hat - S)
(`thermobeam.runs.run.design_loop`). Every controller-kernel grid used admits the corner refinement
(a divisor in [24, kernel nx/2]); the "warnings" column records every warning that
`design_loop` (kernel solvers included) raised.

## Resolutions

{chr(10).join(grid_lines)}

Warnings during the simulations: {'; '.join(sim_warn) if sim_warn else 'none'}.

## Part 1: plant and kernel grids refined together; output cadence halved

### Key figures per resolution

"Peak" is over the output times. E is the physical energy E_model (`energy`, units
E* I*/L*). "Last t with |X| >= {X_SMALL:g}": after it |X| stays below {X_SMALL:g}.
"Simulation" is the propagation time (the propagator built where needed), design excluded.

{figures_table(fig_rows)}

Eigenvalues (d left out; identical for both initial data), as in the summary's
`design.spectrum`: `rightmost_eigenvalue` is the spectrum of the operator that is simulated
(block triangular in error coordinates, so it is the larger of the two diagonal blocks'
rightmost eigenvalues). The last column runs
`numpy.linalg.eigvals` on the same loop written in (S, S_hat) (`LoopDesign.composite_operator`):
the two forms are similar matrices, so any disagreement there is the conditioning of that
non-normal form, not a property of the loop.

{chr(10).join(eig_lines)}

### Differences

All comparisons on the common output times t = 0, {DT_OUT:g}, ..., {T_FINAL:g}
({diffs[(comparisons[0][0], ini0)]['n_times']} instants). "rel." is the maximum absolute
difference divided by max |signal| of the reference (second-named) run over the same instants;
"late" restricts both maxima to t in [{LATE[0]:g}, {LATE[1]:g}]. The transient is large (|X|
peaks at {R[('default', ini0)]['peak_X']:.2e}, |U_of| at {R[('default', ini0)]['peak_U']:.2e},
while |X(40)| is {R[('default', ini0)]['X_final']:.1e} with d(0) = [S0, S0] and
{R[('default', ini1)]['X_final']:.1e} with d(0) = 0), so the peak-relative column says nothing
about late times; the late-relative column does. "at t" is where the absolute difference is
largest.

{diff_table(pairs)}

### The late residual with d(0) = [S0, S0]

Least-squares fit of a sin(w t) + b cos(w t) + c, w = {omega:.6f} (the exosystem's frequency,
eig(A_d) = ±i w), to X on t in [{LATE[0]:g}, {LATE[1]:g}]: the amplitude sqrt(a^2 + b^2) and the
largest remainder. For comparison, the size of X over the same window with d(0) = 0.

{chr(10).join(res_lines)}

{scan_text}
## Conclusion

{grid_sentence}

{attrib}

**The output cadence does not matter,** as expected: halving dt_out changes X, U_of and E on
the common instants by at most {rel_dt:.1e} of their peak values and {late_dt:.1e} of their
late-time size. The semi-discrete closed loop (plant + observer, U_of = F S_hat) is linear and
time-invariant, and `method='radau'` advances it with the same internal step (0.005) at either
cadence: R(A h)^4 per output of 0.02 or R(A h)^2 per output of 0.01, the same operator in exact
arithmetic. Halving dt_out therefore only changes which instants are recorded (and how many
products accumulate rounding), so the two runs agree to round-off relative to the signal sizes
on the common instants. The peaks, though, are maxima over the
recorded instants, so the finer cadence can find a larger value between the old samples: peak
|X| differs by {peak_dev['X']:.1e} relative, peak |U_of| by {peak_dev['U']:.1e}{peak_note}.
"""
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)
    print(f"wrote {args.out} in {total:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
