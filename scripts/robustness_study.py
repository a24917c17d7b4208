"""What sets the blade's delay margins, and which design choices move them.

For the paper's blade on one grid: the input and measurement delay margins (loop transfer,
``thermobeam.robustness.margins.delay_margin_nyquist``) of the state- and output-feedback loops,
each measurement delayed alone, the split of the output-feedback loop transfer at its crossing
frequency into the part through the plant state and the part through the observer error, and the
margins of design variants (c1bar, observer gains, K poles, a filtered command).

    python scripts/robustness_study.py [--nx 120]

Prints a markdown table (docs/robustness.md quotes it).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from thermobeam.design.observer import MEASUREMENTS
from thermobeam.robustness.loops import LinearLoop
from thermobeam.robustness.margins import delay_margin_nyquist, max_period
from thermobeam.runs.run import build_plant, design_loop, state_feedback_design
from thermobeam.runs.scenario import load_preset

VARIANTS = [
    ("paper (c1bar 10, L_z margin 5, L_x pole -5, K pole -1)", {}, None),
    ("c1bar 2", {"c1bar": 2.0}, None),
    ("c1bar 30", {"c1bar": 30.0}, None),
    ("L_z margin 1", {"L_z_margin": 1.0}, None),
    ("L_z margin 20", {"L_z_margin": 20.0}, None),
    ("L_x pole -1", {"L_x_poles": [-1.0]}, None),
    ("L_x pole -20", {"L_x_poles": [-20.0]}, None),
    ("K pole -0.5", {"K_poles": [-0.5]}, None),
    ("K pole -3", {"K_poles": [-3.0]}, None),
    ("command filter 1000", {}, 1000.0),
    ("command filter 50", {}, 50.0),
]


def fmt(v):
    return "—" if v is None else f"{v:.3g}"


def fmt_delay(m) -> str:
    """A delay margin from the loop transfer: its value, or the computed tau of an
    unresolved one (a crossing that rounding moves, docs/robustness.md)."""
    if m is None:
        return "—"
    if m.status == "unresolved":
        return f"unresolved (computed {fmt(m.upper)})"
    return fmt(m.value)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--nx", type=int, default=120)
    args = ap.parse_args()
    base = load_preset("paper")
    t0 = time.perf_counter()
    D = design_loop(base, "output-feedback", build_plant(base, nx=args.nx))
    of = LinearLoop.from_design(D)
    sy, p = base.system, D.plant
    keep = np.r_[0: p.layout.d.start]
    lam = np.linalg.eigvals(p.A[np.ix_(keep, keep)])
    chain = lam[(np.abs(lam.imag) > 100) & (np.abs(lam.imag) < 1000)].real
    print(f"nx = {args.nx}; open loop, median real part for 100 < |Im| < 1000: "
          f"{np.median(chain):.4f} (ln(q1)/(eps1 + eps2) = "
          f"{np.log(sy.q1) / (sy.eps1 + sy.eps2):.4f})\n")
    print("| measurement delayed alone | tau* | w* |\n|---|---|---|")
    for i, name in enumerate(MEASUREMENTS):
        r = delay_margin_nyquist(of, "measurement", measurements=(i,), points=1500)
        print(f"| {name} | {fmt_delay(r)} | {fmt(r.frequency)} |")
    r = delay_margin_nyquist(of, "input", points=1500)
    w = r.frequency
    n = of.size
    A, B, F, A_o = of.A, of.B, of.F, of.A_o
    keep = of.keep
    Ik = np.eye(keep.size)
    Fk, Bk = F[:, keep], B[keep]
    g_state = (Fk @ np.linalg.solve(1j * w * Ik - (A + B @ F)[np.ix_(keep, keep)], Bk))[0, 0]
    g_obs = (F @ np.linalg.solve(1j * w * np.eye(n) - A_o, B))[0, 0]
    print(f"\noutput feedback, input delay: tau* = {fmt_delay(r)} at w* = {fmt(w)}; at w*: "
          f"|F (iw - A - BF)^-1 B| = {abs(g_state):.3g} (through the state), "
          f"|F (iw - A_o)^-1 B| = {abs(g_obs):.3g} (through the observer error)\n")
    print("| implementation of the output feedback | tau* input | h* measurements | h* both |"
          "\n|---|---|---|---|")
    for label, opts in (("paper (observer fed the command, measurements held)", {}),
                        ("observer fed the applied input", {"observer_input": "applied"}),
                        ("inter-sample prediction", {"measurement_hold": "predictor"}),
                        ("both", {"observer_input": "applied",
                                  "measurement_hold": "predictor"})):
        lo = of.with_options(**opts)
        t_u = delay_margin_nyquist(lo, points=1500)
        h_y = max_period(lo, "measurement", rtol=0.02)
        h_b = max_period(lo, "both", rtol=0.02)
        print(f"| {label} | {fmt_delay(t_u)} | {fmt(h_y.value or h_y.upper)}"
              f"{'' if h_y.status == 'found' else ' (' + h_y.status + ')'} | "
              f"{fmt(h_b.value or h_b.upper)}"
              f"{'' if h_b.status == 'found' else ' (' + h_b.status + ')'} |", flush=True)
    print()
    print("| design | SF rate | SF h* | SF tau* input | OF rate | OF tau* input | "
          "OF tau* measurements |\n|---|---|---|---|---|---|---|")
    for label, over, bw in VARIANTS:
        sc = base.with_overrides({"design": over}) if over else base
        d = design_loop(sc, "output-feedback", build_plant(sc, nx=args.nx))
        of_v = LinearLoop.from_design(d, filter_bandwidth=bw)
        sf_v = LinearLoop.from_design(state_feedback_design(d), filter_bandwidth=bw)
        r_sf, r_of = sf_v.rate(), of_v.rate()
        h = max_period(sf_v, "control", rtol=0.02).value if r_sf < 0 else None
        t_sf = delay_margin_nyquist(sf_v, points=1500) if r_sf < 0 else None
        t_of = delay_margin_nyquist(of_v, points=1500) if r_of < 0 else None
        t_y = (delay_margin_nyquist(of_v, "measurement", points=1500)
               if r_of < 0 else None)
        print(f"| {label} | {r_sf:.4g} | {fmt(h)} | {fmt_delay(t_sf)} | {r_of:.4g} | "
              f"{fmt_delay(t_of)} | {fmt_delay(t_y)} |", flush=True)
    print(f"\n({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
