"""Command line: ``thermobeam params | simulate | spectrum | kernels | reproduce``.

Errors of the user's making (bad parameters, unknown keys, a blow-up) are printed as one line
naming the parameter and the condition, with exit status 2; on a blow-up the part of the run
that was computed is saved first.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from .errors import ParameterError, SimulationBlowUp, ThermobeamError
from .scenario import Scenario, load_config, load_preset


def _scenario(args) -> Scenario:
    scenario = load_config(args.config) if args.config else load_preset(args.preset)
    overrides = {}
    names = ("nx", "discretisation", "t_final", "dt_out", "method")
    if args.command == "kernels":
        names = ()  # --nx / --method there are the kernel solver's
    for name in names:
        value = getattr(args, name.replace("-", "_"), None)
        if value is not None:
            overrides[name] = value
    if overrides:
        scenario = scenario.with_overrides({"simulation": overrides})
    return scenario


def _add_scenario_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--preset", default="paper", help="preset scenario (default: paper)")
    p.add_argument("--config", help="TOML file: preset + overrides (see docs/usage.md)")


def _add_sim_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--nx", type=int, help="number of grid intervals (nodes = nx + 1)")
    p.add_argument("--discretisation", choices=["chebyshev", "upwind"])


def cmd_params(args) -> int:
    scenario = _scenario(args)
    if scenario.blade is None:
        print(json.dumps(scenario.system.summary(), indent=2))
        return 0
    blade = scenario.blade
    print(f"# scenario '{scenario.name}'")
    print("## Table I (SI)")
    for name, value in vars(blade.params).items():
        print(f"  {name:14s} {value:<14.6g} {blade.params.UNITS[name]}")
    print("## Sec. VI constants (dimensionless)")
    for name, value in vars(blade.scenario).items():
        print(f"  {name:14s} {value}")
    print("## open choices")
    for name, value in vars(blade.choices).items():
        print(f"  {name:16s} {value}")
    print("## derived (dimensionless unless a unit is given)")
    for name, value, unit, how in blade.derived():
        print(f"  {name:14s} {value:<14.6g} {unit:8s} {how}")
    print("## design parameters")
    for name, value in vars(scenario.design).items():
        print(f"  {name:14s} {value}")
    return 0


def cmd_simulate(args) -> int:
    from tqdm import tqdm

    from .runs import simulate_scenario

    scenario = _scenario(args)
    out = Path(args.out)
    sim = scenario.simulation
    n_steps = int(round(sim.t_final / sim.dt_out))
    with tqdm(total=n_steps, desc=f"simulate {args.loop}", unit="step",
              disable=args.quiet or n_steps < 200, file=sys.stderr) as bar:
        def progress(k: int, K: int) -> None:
            bar.update(k - bar.n)

        measurement = None
        if args.sample_period is not None or args.noise_std is not None:
            from .observer import SampledMeasurement

            if args.loop != "output-feedback":
                raise ParameterError("--sample-period/--noise-std",
                                     "feed the observer: only with --loop output-feedback")
            measurement = SampledMeasurement(
                period=args.sample_period if args.sample_period is not None else sim.dt_out,
                noise_std=tuple(args.noise_std) if args.noise_std else 0.0, seed=args.seed)
        try:
            results = simulate_scenario(scenario, loop=args.loop, progress=progress,
                                        measurement=measurement)
        except SimulationBlowUp as exc:
            partial = getattr(exc, "results", None)
            if partial is not None:
                partial.extra_summary["error"] = str(exc)
                files = partial.save(out, figures=not args.no_figures)
                print(f"partial results up to t = {partial.t[-1]:.6g} saved: "
                      + ", ".join(str(f) for f in files), file=sys.stderr)
            raise
    files = results.save(out, figures=not args.no_figures)
    summary = results.summary
    print(json.dumps({k: summary[k] for k in ("loop", "t_final", "nx", "discretisation",
                                              "X_initial", "X_final", "max_abs_U",
                                              "energy_initial", "energy_final",
                                              "rightmost_eigenvalue")}, indent=2))
    print("wrote " + ", ".join(str(f) for f in files))
    return 0


def cmd_spectrum(args) -> int:
    from .runs import build_plant, design_loop

    scenario = _scenario(args)
    nxs = args.nx_list or [scenario.simulation.nx]
    print(f"# rightmost eigenvalues of the semi-discrete {args.loop}-loop operator (d switched off)")
    print(f"# scenario '{scenario.name}', discretisation {args.discretisation or scenario.simulation.discretisation}")
    cache: dict = {}  # the controller kernels do not depend on the plant grid: solved once
    for nx in nxs:
        plant = build_plant(scenario, nx=nx, discretisation=args.discretisation)
        A = plant.A
        if args.loop == "state-feedback":
            law = design_loop(scenario, "state-feedback", plant=plant, cache=cache).law
            A = law.A_cl
            if nx == nxs[0]:
                print(f"# design rate {law.design_rate:+.6f} (slower of eig(A+BK) and -c1bar)")
        keep = np.r_[0 : plant.layout.d.start]
        lam = np.linalg.eigvals(A[np.ix_(keep, keep)])
        lam = lam[np.argsort(-lam.real)][: args.count]
        print(f"nx = {nx:4d}: " + "  ".join(f"{v.real:+.6f}{v.imag:+.6f}i" for v in lam))
    return 0


def cmd_kernels(args) -> int:
    import time

    import xarray as xr

    from .control import design_K
    from .kernels import solve_controller_kernels
    from .kernels.checks import definition_residual
    from .plots import kernel_surfaces

    scenario = _scenario(args)
    sy, d = scenario.system, scenario.design
    K = design_K(sy, K=d.K, poles=d.K_poles)
    nx = args.nx or d.kernel_nx
    t0 = time.perf_counter()
    ker = solve_controller_kernels(sy, K, nx=nx, method=args.method or d.kernel_method)
    wall = time.perf_counter() - t0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    x = np.linspace(0.0, 1.0, 101)
    X, Y = np.meshgrid(x, x, indexing="ij")
    lower = Y <= X
    k = np.where(lower, ker.k(X, np.minimum(X, Y)), np.nan)
    l = np.where(lower, ker.l(X, np.minimum(X, Y)), np.nan)
    p = ker.p(X, Y)
    ds = xr.Dataset(
        {"k": (("x", "y"), k, {"long_name": "k(x,y) on 0<=y<=x<=1 (kerK), NaN above"}),
         "l": (("x", "y"), l, {"long_name": "l(x,y) on 0<=y<=x<=1 (kerL), NaN above"}),
         "p": (("x", "y"), p, {"long_name": "p(x,y) on [0,1]^2 (kerP)"}),
         "gamma": (("x", "n"), ker.gamma(x), {"long_name": "gamma(x) (kerGma), gamma(0) = -K"}),
         "Upsilon": (("x", "m"), ker.Upsilon(x), {"long_name": "Upsilon(x) (kerUp, corrected)"})},
        coords={"x": x, "y": x})
    ds.attrs.update({"scenario": scenario.name, "K": json.dumps(K.tolist()), "kernel_nx": nx,
                     "method": ker.method, "iterations": int(ker.iterations),
                     "change": float(ker.change), "solve_time_s": wall})
    ds.to_netcdf(out / "kernels.nc", engine="netcdf4")
    res = definition_residual(ker)
    beta_scale = float(np.abs(res["beta"]).max())
    report = {
        "scenario": scenario.name, "K": K.tolist(), "kernel_nx": nx, "method": ker.method,
        "iterations": int(ker.iterations), "final_change": float(ker.change),
        "converged": bool(ker.converged), "solve_time_s": wall,
        "gamma(1)": ker.gamma(np.array([1.0]))[0].tolist(),
        "k(1,0)": float(ker.k(np.array(1.0), np.array(0.0))),
        "l(1,0)": float(ker.l(np.array(1.0), np.array(0.0))),
        "definition_residual_max": float(np.abs(res["residual"]).max()),
        "definition_residual_relative": float(np.abs(res["residual"]).max() / beta_scale),
        "beta0_defect": float(res["beta0_defect"]),
        "residual_note": "eps2 beta_t - beta_x on x in [0.2, 0.98] for a smooth probe state, "
                         "computed from the definition (cxi2bt) without the kernel equations",
    }
    (out / "kernels_report.json").write_text(json.dumps(report, indent=2) + "\n")
    files = [out / "kernels.nc", out / "kernels_report.json"]
    files += kernel_surfaces(out, x, {"k": k, "l": l, "p": p})
    print(json.dumps(report, indent=2))
    print("wrote " + ", ".join(str(f) for f in files))
    return 0


def cmd_reproduce(args) -> int:
    import time

    from .reproduce import ReproduceSettings, reproduce

    scenario = _scenario(args)
    kw = {k: getattr(args, k) for k in ("t_open", "t_closed", "dt_out", "nx")
          if getattr(args, k) is not None}
    if args.quick:
        # A reduced run (coarse grids, short horizons, no study): checks the pipeline, not
        # the paper's numbers.
        scenario = scenario.with_overrides({"design": {"kernel_nx": 48, "observer_nx": 16}})
        kw = {"t_open": 1.0, "t_closed": 6.0, "dt_out": 0.05, "nx": 128, **kw}
    settings = ReproduceSettings(study=not (args.no_study or args.quick),
                                 figures=not args.no_figures, **kw)
    t0 = time.perf_counter()

    def log(msg: str) -> None:
        if not args.quiet:
            print(f"[{time.perf_counter() - t0:6.1f} s] {msg}", file=sys.stderr)

    rep = reproduce(scenario, args.out, settings, log=log)
    s = rep.summary
    of = s["runs"]["output-feedback"]
    key = {k: of.get(k) for k in ("X_peak", "X_final", "time_to_X_below_threshold", "U_peak",
                                  "energy_ratio", "observer_error_ratio")}
    print(json.dumps({"spectrum": s["spectrum"], "output_feedback": key,
                      "timing": s["timing"]}, indent=2))
    print(f"wrote {len(rep.files)} files to {args.out}; read {Path(args.out) / 'report.md'}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="thermobeam", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("params", help="print Table I, open choices and every derived number")
    _add_scenario_args(p)
    p.set_defaults(func=cmd_params)

    p = sub.add_parser("simulate", help="simulate a scenario and write results.nc, summary.json, PNGs")
    _add_scenario_args(p)
    _add_sim_args(p)
    p.add_argument("--loop", default="open", choices=["open", "state-feedback", "output-feedback"],
                   help="open loop (U = 0), the state feedback of Sec. III, or the "
                        "observer-based output feedback of Sec. V")
    p.add_argument("--t-final", dest="t_final", type=float, help="final (dimensionless) time")
    p.add_argument("--dt-out", dest="dt_out", type=float, help="output cadence")
    p.add_argument("--method", choices=["expm", "radau", "rk4", "ivp"], help="time integrator")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--sample-period", dest="sample_period", type=float,
                   help="output feedback: sample the measurements xi(0), C X, u(0) with this "
                        "period (zero-order hold) instead of measuring continuously")
    p.add_argument("--noise-std", dest="noise_std", type=float, nargs="+",
                   help="output feedback: Gaussian noise on the samples (one value, or three: "
                        "xi(0), C X, u(0)); the period defaults to --dt-out")
    p.add_argument("--seed", type=int, default=0, help="seed of the measurement noise")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("spectrum", help="rightmost eigenvalues of the semi-discrete operator")
    _add_scenario_args(p)
    p.add_argument("--loop", default="open", choices=["open", "state-feedback"])
    p.add_argument("--nx", dest="nx_list", type=int, nargs="+", help="one or more grid sizes")
    p.add_argument("--discretisation", choices=["chebyshev", "upwind"])
    p.add_argument("--count", type=int, default=6, help="how many eigenvalues to print")
    p.set_defaults(func=cmd_spectrum)

    p = sub.add_parser("kernels", help="solve the controller kernels; write kernels.nc, surfaces "
                                       "of k, l, p and a residual report")
    _add_scenario_args(p)
    p.add_argument("--nx", type=int, help="kernel grid intervals (default: design.kernel_nx)")
    p.add_argument("--method", choices=["grid", "power-series"])
    p.add_argument("--out", required=True, help="output directory")
    p.set_defaults(func=cmd_kernels)

    p = sub.add_parser("reproduce", help="the application of Sec. VI end to end: open loop, output "
                                         "feedback (d != 0 and d = 0), figures 3-9, summary.json, "
                                         "report.md, design study")
    _add_scenario_args(p)
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--nx", type=int, help="plant grid intervals (default: the scenario's)")
    p.add_argument("--t-open", dest="t_open", type=float, help="open-loop horizon (default 3)")
    p.add_argument("--t-closed", dest="t_closed", type=float,
                   help="closed-loop horizon (default 40)")
    p.add_argument("--dt-out", dest="dt_out", type=float, help="output cadence (default 0.02)")
    p.add_argument("--no-study", action="store_true", help="skip the design study")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument("--quick", action="store_true",
                   help="reduced run (nx 128, kernels on 48, short horizons, no study) to check the pipeline")
    p.add_argument("--quiet", action="store_true", help="no progress messages")
    p.set_defaults(func=cmd_reproduce)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ThermobeamError as exc:
        print(f"thermobeam: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
