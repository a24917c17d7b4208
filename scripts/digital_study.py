"""The digital LQG on the real blade: every number of docs/digital_control.md.

    .venv/bin/python scripts/digital_study.py [--grids 32 48 72 96] [--out PATH]

Prints, per input variant (disk torque U only; U and the root moment u1), the closed-loop
rate on each design grid, the LQR gain on smooth test states per grid, each design on finer
plants (1.5 nx, 2 nx), the delay margins and the parameter mismatch on two grids, and a
transient from the low modes at 1 mm tip displacement; then the "continuous" design (h -> 0)
implemented at h = 0.1.  Saves docs/real_blade/digital_study.json.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from thermobeam.digital import lqg as dg
from thermobeam.io.records import jsonable
from thermobeam.robustness.implemented import full_model
from thermobeam.runs.scenario import load_preset

H, DU, DY = 0.1, 0.05, 0.05
T_FINAL = 40.0
START = time.perf_counter()


def log(*a):
    print(f"[{time.perf_counter() - START:7.1f}s]", *a, flush=True)


def test_states(cp: dg.ContinuousPlant) -> dict[str, np.ndarray]:
    """Smooth states on cp's grid (design coordinates): grid-independent test functions."""
    full, keep = cp.full, np.asarray(cp.full.keep)
    zero = 0.0
    specs = {
        "varpi_t=sin(pi x/2)": dict(varpi_t=lambda x: np.sin(np.pi * x / 2)),
        "varpi_x=x^2": dict(varpi_x=lambda x: x**2),
        "Phi_t=cos(pi x)": dict(Phi_t=lambda x: np.cos(np.pi * x)),
        "Phi_x=1-x^2": dict(Phi_x=lambda x: 1 - x**2),
        "DeltaT=sin(pi x) K": dict(DeltaT=lambda x: np.sin(np.pi * x)),
        "z=1": dict(z0=1.0),
        "X=1 (T(0)=-Gamma)": dict(X0=1.0),
    }
    out = {}
    for name, kw in specs.items():
        args = dict(varpi_t=zero, varpi_x=zero, Phi_t=zero, Phi_x=zero, DeltaT=zero, z0=0.0,
                    X0=0.0, Y0=0.0, d0=np.zeros(full.model.n_d))
        args.update(kw)
        P = full.initial_state(**args)
        out[name] = cp.restrict @ P[keep]
    return out


def design(cp, h=H, du=DU, dy=DY):
    sp = dg.sample(cp, h, input_delay=du, measurement_delay=dy)
    return dg.design_lqg(sp)


def variant_study(inputs: str, grids: list[int], sc, mo) -> dict:
    res: dict = {"inputs": inputs, "grids": grids}
    ctrls, cps = {}, {}
    rows = []
    for nx in grids:
        t0 = time.perf_counter()
        cp = dg.continuous_plant(mo, nx, inputs=inputs)
        c = design(cp)
        r = dg.loop_rate(c)
        cps[nx], ctrls[nx] = cp, c
        gains = {k: (c.F[:, : cp.n] @ v).tolist() for k, v in test_states(cp).items()}
        row = dict(nx=nx, states=cp.n, first_integrals=cp.first_integrals.shape[1],
                   radius=r.radius, rate=r.rate, lqr_radius=c.lqr_radius,
                   lqr_rate=float(np.log(c.lqr_radius) / H), kalman_radius=c.kalman_radius,
                   kalman_rate=float(np.log(c.kalman_radius) / H),
                   lqr_residual=c.lqr_residual, kalman_residual=c.kalman_residual,
                   gain_on_test_states=gains, memory_gain=c.F[:, cp.n:].tolist(),
                   time_s=time.perf_counter() - t0)
        rows.append(row)
        log(inputs, f"nx {nx}: rho_cl {r.radius:.6f} rate {r.rate:+.5f} "
            f"(lqr {row['lqr_rate']:+.5f},"
            f" kalman {row['kalman_rate']:+.5f}); DARE residuals {c.lqr_residual:.1e}, "
            f"{c.kalman_residual:.1e}; {row['time_s']:.0f}s")
        for k, g in gains.items():
            log("   F on", k, np.round(g, 6))
    res["per_grid"] = rows
    # gain convergence: differences to the finest grid, per test state
    fin = rows[-1]["gain_on_test_states"]
    conv = []
    for row in rows[:-1]:
        d = {k: float(np.max(np.abs(np.array(v) - np.array(fin[k])))
                      / max(np.max(np.abs(fin[k])), 1e-300))
             for k, v in row["gain_on_test_states"].items()}
        conv.append({"nx": row["nx"], "vs_nx": rows[-1]["nx"], "relative_difference": d})
        log(inputs, f"gain nx {row['nx']} vs {rows[-1]['nx']}: max rel diff "
            f"{max(d.values()):.2e}", {k: f"{v:.1e}" for k, v in d.items()})
    res["gain_convergence"] = conv
    # cross-grid: the design on finer plants
    cross = []
    for nx in grids:
        for f in (1.5, 2.0):
            nf = round(nx * f)
            if nf > 144 or (f == 2.0 and nx > 48):
                continue
            t0 = time.perf_counter()
            fine = dg.with_plant(cps[nx], mo, nf)
            r = dg.loop_rate(ctrls[nx], dg.sample(fine, H, input_delay=DU, measurement_delay=DY))
            cross.append(dict(design_nx=nx, plant_nx=nf, radius=r.radius, rate=r.rate,
                              stable=r.stable))
            log(inputs, f"design nx {nx} on plant nx {nf}: rho {r.radius:.6f} rate "
                f"{r.rate:+.5f} stable {r.stable} ({time.perf_counter() - t0:.0f}s)")
    res["cross_grid"] = cross
    # margins on two grids
    mg = []
    for nx in grids[1:3]:
        c = ctrls[nx]
        t0 = time.perf_counter()
        mi = dg.delay_margin(c, channel="input", tol=2e-3)
        mm = dg.delay_margin(c, channel="measurement", tol=2e-3)
        # beyond h - delta on one channel: move the other (the spectrum depends on the sum)
        total = None
        if mi >= H - DU - 1e-12:
            lo, hi = mi, mi + (H - DY)

            def st(extra, c=c, nx=nx):
                du = min(DU + extra, H)
                dy = DY + max(0.0, DU + extra - H)
                return dg.loop_rate(c, dg.sample(cps[nx], H, input_delay=du,
                                                 measurement_delay=dy)).stable
            if st(hi):
                total = hi
            else:
                while hi - lo > 2e-3:
                    mid = 0.5 * (lo + hi)
                    lo, hi = (mid, hi) if st(mid) else (lo, mid)
                total = lo
        # period: the controller clock slower or faster than designed
        per = {}
        for hp in (0.09, 0.095, 0.105, 0.11, 0.12):
            r = dg.loop_rate(c, dg.sample(cps[nx], hp, input_delay=DU, measurement_delay=DY))
            per[str(hp)] = dict(radius=r.radius, rate=r.rate, stable=r.stable)
        mg.append(dict(nx=nx, extra_input_delay=mi, extra_measurement_delay=mm,
                       extra_total_delay=total if total is not None else mi, period=per))
        log(inputs, f"nx {nx}: extra input delay {mi:.4f}, extra measurement delay {mm:.4f}, "
            f"extra total {total if total is not None else mi:.4f}; periods",
            {k: (round(v['rate'], 5), v['stable']) for k, v in per.items()},
            f"({time.perf_counter() - t0:.0f}s)")
    res["margins"] = mg
    # mismatch
    mis = []
    cases = [("blade", "E"), ("blade", "G"), ("blade", "rho"), ("flow", "density")]
    for nx in grids[:2]:
        c = ctrls[nx]
        for sec, key in cases:
            for f in ((0.95, 1.05) if key != "density" else (0.8, 1.2)):
                base = getattr(getattr(sc, sec) if sec == "flow" else sc.blade.params, key)
                scp = sc.with_overrides({sec: {key: float(base * f)}})
                p, ratio = dg.plant_in_units_of(scp, sc, nx, inputs=inputs)
                sp = dg.sample(p, H * ratio, input_delay=DU * ratio,
                               measurement_delay=DY * ratio)
                r = dg.loop_rate(c, sp)
                k1 = float(full_model(scp).k1)
                mis.append(dict(nx=nx, parameter=f"{sec}.{key}", factor=f, k1=k1,
                                radius=r.radius, rate=float(np.log(r.radius) / H),
                                stable=r.stable))
                log(inputs, f"nx {nx} {sec}.{key} x{f}: rho {r.radius:.6f} rate "
                    f"{np.log(r.radius) / H:+.5f} stable {r.stable}")
    res["mismatch"] = mis
    # transient: design nx = grids[1] on its own plant and on 1.5 nx
    tr = []
    units = dg._units(sc)
    for nx_d, nx_p in ((grids[1], grids[1]), (grids[1], int(1.5 * grids[1]))):
        c = ctrls[nx_d]
        p = cps[nx_d] if nx_p == nx_d else dg.with_plant(cps[nx_d], mo, nx_p)
        x0 = dg.low_mode_state(p, count=4, tip=1e-3)
        run = dg.simulate(c, x0, T_FINAL, plant=p, substeps=10)
        X0 = run.X[0]
        out = dict(design_nx=nx_d, plant_nx=nx_p, X0_m=X0,
                   peak_X_over_X0=float(np.abs(run.X).max() / abs(X0)),
                   final_X_over_X0=float(abs(run.X[-1]) / abs(X0)),
                   peak_disk_torque_Nm=float(np.abs(run.u[:, 0]).max() * units["torque"]),
                   peak_temperature_change_K=float(run.T_max.max()),
                   initial_temperature_change_K=float(run.T_max[0]),
                   energy_ratio_final=float(run.E[-1] / run.E[0]),
                   peak_energy_ratio=float(run.E.max() / run.E[0]))
        if run.u.shape[1] > 1:
            out["peak_root_moment_Nm"] = float(np.abs(run.u[:, 1]).max() * units["moment"])
        else:
            out["peak_root_moment_Nm"] = float(np.abs(run.u1_paper).max() * units["moment"])
            out["root_moment_is"] = "the paper's u1 law in the plant"
        tr.append(out)
        log(inputs, "transient", {k: (f"{v:.4g}" if isinstance(v, float) else v)
                                  for k, v in out.items()})
    res["transient"] = tr
    return res


def continuous_limit(sc, mo, nx: int, inputs: str) -> dict:
    """The design that ignores the delays: the nominal rate of the near-continuous design
    (h = 0.01, no delay), and the delay-free design at h = 0.1 run on the plant with the
    delays 0.05 + 0.05 it was not told about (its delay margin)."""
    cp = dg.continuous_plant(mo, nx, inputs=inputs)
    out = {}
    c0 = dg.design_lqg(dg.sample(cp, 0.01))
    r0 = dg.loop_rate(c0)
    out["h0.01_no_delay_nominal"] = dict(radius=r0.radius, rate=r0.rate)
    cn = dg.design_lqg(dg.sample(cp, H))  # delay-free design at h = 0.1
    rn = dg.loop_rate(cn, dg.sample(cp, H, input_delay=DU, measurement_delay=DY))
    out["h0.1_delay_ignored_on_delayed_plant"] = dict(radius=rn.radius, rate=rn.rate,
                                                      stable=rn.stable)
    mi = dg.delay_margin(cn, channel="input", tol=2e-3)
    out["h0.1_delay_ignored_input_delay_margin"] = mi
    log(inputs, "continuous-limit/delay-ignored designs", out)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grids", type=int, nargs="+", default=[32, 48, 72, 96])
    ap.add_argument("--variants", nargs="+", default=list(dg.INPUTS))
    ap.add_argument("--out", default="docs/real_blade/digital_study.json")
    args = ap.parse_args()
    sc = load_preset("real-blade")
    mo = full_model(sc)
    results = {"command": "scripts/digital_study.py --grids " + " ".join(map(str, args.grids)),
               "period": H, "input_delay": DU, "measurement_delay": DY,
               "weights": dg.DigitalWeights().to_dict(), "noise": dg.SensorNoise().to_dict(),
               "units": dg._units(sc), "variants": {}}
    for v in args.variants:
        results["variants"][v] = variant_study(v, args.grids, sc, mo)
        Path(args.out).write_text(json.dumps(jsonable(results), indent=1))
    results["delay_ignored"] = {v: continuous_limit(sc, mo, args.grids[1], v)
                                for v in args.variants}
    Path(args.out).write_text(json.dumps(jsonable(results), indent=1))
    log("saved", args.out)


if __name__ == "__main__":
    main()
