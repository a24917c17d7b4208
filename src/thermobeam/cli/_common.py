"""What every command shares: the scenario from --preset/--config and the flags that override
it, errors named by the flag, the usage-error parser, the grid warnings and what ``simulate``
prints of a run's summary."""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING, NoReturn

from thermobeam._core.validation import count_type, number_type
from thermobeam.errors import ParameterError, renamed_parameters

if TYPE_CHECKING:
    from thermobeam.runs.scenario import Scenario

# The scenario's key for each value a flag overrides (``[simulation] nx`` for ``--nx``).
SIMULATION_FLAGS = {"nx": "--nx", "discretisation": "--discretisation", "t_final": "--t-final",
                    "dt_out": "--dt-out", "method": "--method"}


# The same for ``[model]`` (the argparse destination is the key).
MODEL_FLAGS = {"kind": "--model", "mu": "--mu", "root_damping": "--root-damping",
               "u1_source": "--u1-source"}


#: Name the flag in an error about a value the user gave as that flag (the library names its
#: own key, e.g. ``[simulation] nx`` for ``--nx``): ``with as_flags({key: flag}): ...``.
as_flags = renamed_parameters


def scenario_from_args(args, names: tuple[str, ...] = ()) -> Scenario:
    """The scenario of ``--preset``/``--config`` with the simulation flags ``names`` and the
    model flags the command has (``--model``, ``--mu``, ...) applied."""
    from thermobeam.runs.scenario import load_config, load_preset

    if args.preset is not None and args.config:
        raise ParameterError("--config", "give --preset or --config, not both (a config file "
                             "names its own preset)")
    scenario = load_config(args.config) if args.config else load_preset(args.preset or "paper")
    overrides = {n: getattr(args, n) for n in names if getattr(args, n, None) is not None}
    if overrides:
        with as_flags({f"[simulation] {n}": SIMULATION_FLAGS[n] for n in overrides}):
            scenario = scenario.with_overrides({"simulation": overrides})
    model = {k: getattr(args, k) for k in MODEL_FLAGS if getattr(args, k, None) is not None}
    if model:
        with as_flags(model_flags(args)):
            scenario = scenario.with_overrides({"model": model})
    return scenario


def model_flags(args) -> dict[str, str]:
    """``[model] <key>`` -> the flag, for the model flags given (their errors name them)."""
    return {f"[model] {k}": flag for k, flag in MODEL_FLAGS.items()
            if getattr(args, k, None) is not None}


class Parser(argparse.ArgumentParser):
    """Usage errors as one line, like every other error of the command line."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"thermobeam: error: {message} (see '{self.prog} --help')\n")


def add_scenario_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--preset", help="preset scenario (default: paper; not with --config)")
    p.add_argument("--config", help="TOML file: preset + overrides (see docs/usage.md)")


def add_model_args(p: argparse.ArgumentParser, u1_source: bool = False) -> None:
    p.add_argument("--model", dest="kind", choices=["slender", "timoshenko"],
                   help="the plant: the slender model the design is made on (default), or the "
                        "full Timoshenko blade (rotary inertia kept) under that design")
    p.add_argument("--mu", type=number_type(positive=True), metavar="VALUE",
                   help="--model timoshenko: the rotary inertia rho I, dimensionless (default: "
                        "the blade's own, in the scenario's time scale)")
    p.add_argument("--root-damping", dest="root_damping", type=number_type(nonnegative=True),
                   metavar="K", help="--model timoshenko: a root damper, the root moment "
                   "Phi_x(1) = u1 - K Phi_t(1) (default 0)")
    if u1_source:
        p.add_argument("--u1-source", dest="u1_source", choices=["state", "estimate"],
                       help="--model timoshenko: the root moment u1 from the true state "
                            "(default) or from the observer's estimate (output feedback)")


def add_sim_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--nx", type=count_type(1), help="number of grid intervals (nodes = nx + 1)")
    p.add_argument("--discretisation", choices=["chebyshev", "upwind"])


def add_out_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, help="output directory (absent or empty)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an earlier run in --out as a whole")


def print_diagnostic(scenario: Scenario, nx: list[int] | None) -> None:
    """The chains, the unstable spectrum and the verdicts (thermobeam.robustness.diagnostic)."""
    from thermobeam.robustness.diagnostic import DIAGNOSTIC_NX, diagnose

    # One grid: it and 1.5 times it, so that convergence can be judged.
    one = (nx[0], (3 * nx[0]) // 2) if nx else DIAGNOSTIC_NX
    grids = tuple(nx) if nx and len(nx) >= 2 else one
    with as_flags({"nx": "--diagnostic-nx"}):
        print("\n".join(diagnose(scenario, grids).lines()))


def warn_coarse(scenario: Scenario, loops: tuple[str, ...], nx: int | None = None) -> None:
    """One warning line per resolution below its verified minimum (numerics.resolution)."""
    from thermobeam.numerics.resolution import grid_warnings

    sim, d = scenario.simulation, scenario.design
    seen = set()
    for loop in loops:
        for w in grid_warnings(sim.discretisation, nx or sim.nx, loop, d.kernel_nx,
                               d.observer_nx):
            if str(w) not in seen:
                seen.add(str(w))
                print(f"thermobeam: warning: {w}", file=sys.stderr)


def digest(summary) -> dict:
    """What ``simulate`` prints of its :class:`~thermobeam.runs.results.RunSummary`: the run, its
    time integrator, the design's spectrum and rates, and the main figures of merit (names as
    in summary.json)."""
    m, sp = summary.metrics, summary.design.spectrum
    out = {"scenario": summary.scenario, "loop": summary.loop, "completed": summary.completed,
           "discretisation": summary.discretisation, "nx": summary.nx,
           "time_method": summary.time_method}
    if summary.time_method_requested != summary.time_method:
        out["time_method_requested"] = summary.time_method_requested
    out.update({"rightmost_eigenvalue": sp.rightmost_eigenvalue, "design_rate": sp.design_rate,
                "t_final": m.t_final, "X_initial": m.X_initial, "X_peak": m.X_peak,
                "X_final": m.X_final, "X_rate_fit": m.X_rate_fit, "U_peak": m.U_peak})
    if m.observer is not None:
        out["observer.error_ratio"] = m.observer.error_ratio
    if m.physical is not None:
        p = m.physical
        out.update({"physical.energy_initial": p.energy_initial,
                    "physical.energy_final": p.energy_final,
                    "physical.tip_displacement_peak_m": p.tip_displacement_peak_m})
    implementation = getattr(summary, "implementation", None)
    if implementation is not None:
        out.update({f"implementation.{k}": v for k, v in implementation.to_dict().items()})
    model = getattr(summary, "model", None)
    if model is not None:
        out.update({f"model.{k}": v for k, v in model.to_dict().items()})
    return out
