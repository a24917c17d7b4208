"""``thermobeam kernels``: the controller kernels into kernels.nc, their surfaces and a
residual report."""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING, Any

import numpy as np

from thermobeam._core.validation import count_type
from thermobeam.io.output import RunDirectory, prepare_output
from thermobeam.runs import provenance

if TYPE_CHECKING:
    pass

from thermobeam.cli._common import (
    add_out_args,
    add_scenario_args,
    as_flags,
    scenario_from_args,
)


def run(args) -> int:
    import time

    import xarray as xr

    from thermobeam.design.control import design_K
    from thermobeam.design.kernels import solve_controller_kernels
    from thermobeam.design.kernels.checks import definition_residual
    from thermobeam.io.output import atomic_write_netcdf, atomic_write_text
    from thermobeam.reports.plots import kernel_surfaces

    prepare_output(args.out, args.overwrite)
    scenario = scenario_from_args(args)
    given = {k: v for k, v in (("kernel_nx", args.nx), ("kernel_method", args.method))
             if v is not None}
    if given:  # --nx and --method here are the kernel solver's: [design] kernel_nx, ...
        with as_flags({"[design] kernel_nx": "--nx", "[design] kernel_method": "--method"}):
            scenario = scenario.with_overrides({"design": given})
    sy, d = scenario.system, scenario.design
    scenario.check_design("state-feedback")
    K = design_K(sy, K=d.K, poles=d.K_poles, poles_key="[design] K_poles")
    nx = d.kernel_nx
    t0 = time.perf_counter()
    ker = solve_controller_kernels(sy, K, nx=nx, method=d.kernel_method)
    wall = time.perf_counter() - t0
    x = np.linspace(0.0, 1.0, 101)
    X, Y = np.meshgrid(x, x, indexing="ij")
    lower = Y <= X
    k = np.where(lower, ker.k(X, np.minimum(X, Y)), np.nan)
    l = np.where(lower, ker.l(X, np.minimum(X, Y)), np.nan)
    p = ker.p(X, Y)
    one = {"units": "1"}  # the kernels are dimensionless (general-form variables)
    ds = xr.Dataset(
        {"k": (("x", "y"), k, {"long_name": "k(x,y) on 0<=y<=x<=1 (kerK), NaN above", **one}),
         "l": (("x", "y"), l, {"long_name": "l(x,y) on 0<=y<=x<=1 (kerL), NaN above", **one}),
         "p": (("x", "y"), p, {"long_name": "p(x,y) on [0,1]^2 (kerP)", **one}),
         "gamma": (("x", "n"), ker.gamma(x),
                   {"long_name": "gamma(x) (kerGma), gamma(0) = -K", **one}),
         "Upsilon": (("x", "m"), ker.Upsilon(x),
                     {"long_name": "Upsilon(x) (kerUp, corrected)", **one})},
        coords={"x": ("x", x, {"long_name": "dimensionless position x", **one}),
                "y": ("y", x, {"long_name": "dimensionless position y", **one})})
    ds.attrs.update(provenance.global_attributes(
        f"thermobeam controller kernels: scenario '{scenario.name}'",
        "Backstepping kernels k, l, p, gamma, Upsilon of the state-feedback law (Sec. III)"))
    ds.attrs.update(provenance.creation_attributes("thermobeam kernels"))
    ds.attrs.update(provenance.configuration_attributes(scenario))
    ds.attrs.update({"scenario": scenario.name, "K": json.dumps(K.tolist()), "kernel_nx": nx,
                     "method": ker.method, "iterations": int(ker.iterations),
                     "change": float(ker.change), "solve_time_s": wall})
    res = definition_residual(ker)
    beta_scale = float(np.abs(res["beta"]).max())
    report = {
        "scenario": scenario.name, "K": K.tolist(), "kernel_nx": nx, "method": ker.method,
        "iterations": int(ker.iterations), "final_change": float(ker.change),
        "tol": ker.tol, "solve_time_s": wall,
        "gamma(1)": ker.gamma(np.array([1.0]))[0].tolist(),
        "k(1,0)": float(ker.k(np.array(1.0), np.array(0.0))),
        "l(1,0)": float(ker.l(np.array(1.0), np.array(0.0))),
        "definition_residual_max": float(np.abs(res["residual"]).max()),
        "definition_residual_relative": float(np.abs(res["residual"]).max() / beta_scale),
        "beta0_defect": float(res["beta0_defect"]),
        "residual_note": "eps2 beta_t - beta_x on x in [0.2, 0.98] for a smooth probe state, "
                         "computed from the definition (cxi2bt) without the kernel equations",
    }
    with RunDirectory(args.out, overwrite=args.overwrite, key="--out") as run:
        files = [atomic_write_netcdf(ds, run.path / "kernels.nc"),
                 atomic_write_text(run.path / "kernels_report.json",
                                   json.dumps(report, indent=2) + "\n")]
        files += kernel_surfaces(run.path, x, {"k": k, "l": l, "p": p})
    print(json.dumps(report, indent=2))
    print("wrote " + ", ".join(str(run.final(f)) for f in files))
    return 0


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Add the ``kernels`` subcommand to the command line's subparsers ``sub``."""
    p = sub.add_parser("kernels", help="solve the controller kernels; write kernels.nc, surfaces "
                                       "of k, l, p and a residual report")
    add_scenario_args(p)
    p.add_argument("--nx", type=count_type(1),
                   help="kernel grid intervals (default: design.kernel_nx)")
    p.add_argument("--method", choices=["grid", "power-series"])
    add_out_args(p)
    p.set_defaults(func=run)
    return p
