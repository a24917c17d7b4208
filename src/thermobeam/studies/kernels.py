"""The controller kernels of a scenario, as data and a residual report (``thermobeam kernels``).

:func:`kernels_study` solves the kernels k, l, p, gamma, Upsilon of the state-feedback law
(Sec. III) with the scenario's ``[design]`` settings and returns a :class:`KernelsStudy`: the
kernels sampled on a uniform 101 x 101 grid of [0, 1]^2 as an xarray Dataset (k and l on the
triangle 0 <= y <= x <= 1, NaN above; p on the square), and a report with the solver's
convergence and the definition residual of :func:`thermobeam.design.kernels.checks.
definition_residual` (computed from the transformation's definition (cxi2bt), not from the
kernel equations: an independent check).  :func:`write_kernels` writes ``kernels.nc``,
``kernels_report.json`` and the surfaces' figures into a new run directory.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from thermobeam.design.control import design_K
from thermobeam.design.kernels import solve_controller_kernels
from thermobeam.design.kernels.checks import definition_residual
from thermobeam.io.output import RunDirectory, atomic_write_netcdf, atomic_write_text
from thermobeam.reports.plots import kernel_surfaces
from thermobeam.runs import provenance
from thermobeam.runs.scenario import Scenario

#: The points per direction of the sampled kernels (uniform on [0, 1]).
SAMPLES = 101


@dataclass(frozen=True, eq=False)
class KernelsStudy:
    """The kernels of one scenario: ``x`` (the sample points), ``dataset`` (k, l, p, gamma,
    Upsilon sampled there, with provenance) and ``report`` (``kernels_report.json``: the gain
    K, the solver, its iterations and final change against its tolerance, sample values and
    the definition residual)."""

    x: np.ndarray
    dataset: Any
    report: dict[str, Any]


def kernels_study(scenario: Scenario) -> KernelsStudy:
    """Solve the controller kernels of ``scenario`` and check them.

    Parameters
    ----------
    scenario : Scenario
        The scenario: its system, ``[design] K`` or ``K_poles``, ``kernel_nx`` and
        ``kernel_method``.

    Returns
    -------
    KernelsStudy
    """
    import xarray as xr

    sy, d = scenario.system, scenario.design
    scenario.check_design("state-feedback")
    K = design_K(sy, K=d.K, poles=d.K_poles, poles_key="[design] K_poles")
    nx = d.kernel_nx
    t0 = time.perf_counter()
    ker = solve_controller_kernels(sy, K, nx=nx, method=d.kernel_method)
    wall = time.perf_counter() - t0
    x = np.linspace(0.0, 1.0, SAMPLES)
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
    return KernelsStudy(x, ds, report)


def write_kernels(study: KernelsStudy, out_dir: str | Path, *, overwrite: bool = False,
                  key: str = "out") -> list[Path]:
    """Write ``kernels.nc``, ``kernels_report.json`` and the surfaces of k, l and p into the
    new run directory ``out_dir`` (published whole).

    Parameters
    ----------
    study : KernelsStudy
        What :func:`kernels_study` returned.
    out_dir : str or pathlib.Path
        The run directory: absent or empty, or replaced with ``overwrite``.
    overwrite : bool
        Replace an existing run.
    key : str
        How errors name ``out_dir`` (the command line: ``--out``).

    Returns
    -------
    list of pathlib.Path
        The files, at their final place.
    """
    ds = study.dataset
    with RunDirectory(out_dir, overwrite=overwrite, key=key) as run:
        files = [atomic_write_netcdf(ds, run.path / "kernels.nc"),
                 atomic_write_text(run.path / "kernels_report.json",
                                   json.dumps(study.report, indent=2) + "\n")]
        files += kernel_surfaces(run.path, study.x, {n: ds[n].values for n in ("k", "l", "p")})
    return [run.final(f) for f in files]


__all__ = ["KernelsStudy", "kernels_study", "write_kernels"]
