"""The reduced-order digital LQG (thermobeam.digital.reduced) on the real blade, measured on
the FULL plant: every number of step 4 of its brief.

    .venv/bin/python scripts/digital_reduced_study.py [--nx 48] [--check-nx 72] [--out PATH]

Per input variant ("disk-torque+root-moment", "disk-torque") and for the loss-factor-1e-3
variant (U + u1): the reduced model size, the nominal rate (on the reduced model itself and
on the full nx plant: the spillover check), the design on the finer nx 72 plant and the nx 72
design, the extra input delay it survives, the periods 0.09 / 0.095 / 0.105 / 0.11, E, G, rho
+-5 % and flow density +-20 % (digital.plant_in_units_of, as scripts/digital_study.py), and
the transient from low_mode_state at 1 mm tip.  Saves docs/real_blade/digital_reduced.json.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from thermobeam.digital import lqg as dg
from thermobeam.digital import reduced as dr
from thermobeam.io.records import jsonable
from thermobeam.robustness.implemented import full_model
from thermobeam.runs.scenario import load_preset

H, DU, DY = 0.1, 0.05, 0.05
START = time.perf_counter()


def log(*a):
    print(f"[{time.perf_counter() - START:7.1f}s]", *a, flush=True)


def study(sc, inputs: str, nx: int, nx_check: int, weights, noise, *, transient=True) -> dict:
    mo = full_model(sc)
    cp = dg.continuous_plant(mo, nx, inputs=inputs)
    rp = dr.reduce_plant(cp)
    c = dr.design_reduced(rp, H, input_delay=DU, measurement_delay=DY, weights=weights,
                          noise=noise)
    full = dg.sample(cp, H, input_delay=DU, measurement_delay=DY)
    r_own = dg.loop_rate(c)
    r = dr.reduced_loop_rate(c, full)
    out = dict(inputs=inputs, nx=nx, full_states=cp.n, reduced_states=rp.r, cutoff=rp.cutoff,
               kept_eigenvalue_max_abs=float(np.abs(rp.eigenvalues).max()),
               unstable_kept=int(np.sum(np.real(rp.eigenvalues) > 0)),
               lqr_radius=c.lqr_radius, kalman_radius=c.kalman_radius,
               rate_on_reduced_model=r_own.rate, rate_on_full_plant=r.rate, stable=r.stable)
    log(inputs, f"nx {nx}: r {rp.r} (cutoff {rp.cutoff:.2f}); rate on reduced model "
        f"{r_own.rate:+.5f}, on the full plant {r.rate:+.5f}")
    cpf = dg.with_plant(cp, mo, nx_check)
    rf = dr.reduced_loop_rate(c, dg.sample(cpf, H, input_delay=DU, measurement_delay=DY))
    out["on_finer_plant"] = dict(plant_nx=nx_check, rate=rf.rate, stable=rf.stable)
    rpc = dr.reduce_plant(cpf)
    cc = dr.design_reduced(rpc, H, input_delay=DU, measurement_delay=DY, weights=weights,
                           noise=noise)
    rc = dr.reduced_loop_rate(cc, dg.sample(cpf, H, input_delay=DU, measurement_delay=DY))
    out["design_on_check_grid"] = dict(nx=nx_check, reduced_states=rpc.r, rate=rc.rate,
                                       stable=rc.stable)
    log(inputs, f"design nx {nx} on plant nx {nx_check}: {rf.rate:+.5f}; design nx {nx_check}"
        f" (r {rpc.r}) on its plant: {rc.rate:+.5f}")
    out["extra_input_delay"] = dr.extra_delay_margin(c, cp, tol=2e-3)
    log(inputs, f"extra input delay survived: {out['extra_input_delay']:.4f}")
    per = {}
    for hp in (0.09, 0.095, 0.105, 0.11):
        sp = dg.sample(cp, hp, input_delay=DU, measurement_delay=DY)
        rr = dr.reduced_loop_rate(c, sp)
        # the same period change on the reduced model alone: no spillover
        ro = dr.reduced_loop_rate(c, dg.sample(rp.plant, hp, input_delay=DU,
                                               measurement_delay=DY))
        per[str(hp)] = dict(rate=rr.rate, stable=rr.stable, rate_on_reduced_model=ro.rate)
    out["period"] = per
    log(inputs, "periods", {k: (round(v["rate"], 4), round(v["rate_on_reduced_model"], 4))
                            for k, v in per.items()})
    mis = []
    for sec, key in (("blade", "E"), ("blade", "G"), ("blade", "rho"), ("flow", "density")):
        for f in ((0.95, 1.05) if key != "density" else (0.8, 1.2)):
            base = getattr(getattr(sc, sec) if sec == "flow" else sc.blade.params, key)
            scp = sc.with_overrides({sec: {key: float(base * f)}})
            p, ratio = dg.plant_in_units_of(scp, sc, nx, inputs=inputs)
            sp = dg.sample(p, H * ratio, input_delay=DU * ratio, measurement_delay=DY * ratio)
            rr = dr.reduced_loop_rate(c, sp)
            rate = float(np.log(rr.radius) / H)
            mis.append(dict(parameter=f"{sec}.{key}", factor=f, rate=rate, stable=rr.stable))
            log(inputs, f"{sec}.{key} x{f}: rate {rate:+.5f} stable {rr.stable}")
    out["mismatch"] = mis
    if transient:
        units = dg._units(sc)
        x0 = dg.low_mode_state(cp, count=4, tip=1e-3)
        run = dg.simulate(c, x0, 40.0, plant=cp, substeps=10)
        X0 = run.X[0]
        tr = dict(peak_X_over_X0=float(np.abs(run.X).max() / abs(X0)),
                  final_X_over_X0=float(abs(run.X[-1]) / abs(X0)),
                  peak_disk_torque_Nm=float(np.abs(run.u[:, 0]).max() * units["torque"]))
        if run.u.shape[1] > 1:
            tr["peak_root_moment_Nm"] = float(np.abs(run.u[:, 1]).max() * units["moment"])
        out["transient"] = tr
        log(inputs, "transient", tr)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nx", type=int, default=48)
    ap.add_argument("--check-nx", type=int, default=72)
    ap.add_argument("--out", default="docs/real_blade/digital_reduced.json")
    args = ap.parse_args()
    w, nz = dr.REDUCED_WEIGHTS, dr.REDUCED_NOISE
    res = {"period": H, "input_delay": DU, "measurement_delay": DY,
           "weights": w.to_dict(), "noise": nz.to_dict(), "cases": {}}
    sc = load_preset("real-blade")
    for inputs in ("disk-torque+root-moment", "disk-torque"):
        res["cases"][f"real-blade, {inputs}"] = study(sc, inputs, args.nx, args.check_nx, w, nz)
        Path(args.out).write_text(json.dumps(jsonable(res), indent=1) + "\n")
    sc2 = sc.with_overrides({"damping": {"loss_factor": 1e-3}})
    res["cases"]["loss factor 1e-3, disk-torque+root-moment"] = study(
        sc2, "disk-torque+root-moment", args.nx, args.check_nx, w, nz)
    Path(args.out).write_text(json.dumps(jsonable(res), indent=1) + "\n")
    log("saved", args.out)


if __name__ == "__main__":
    main()
