"""``thermobeam spectrum``: the rightmost eigenvalues of a loop's operator on one or more
grids."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

import numpy as np

from thermobeam._core.validation import count_type

if TYPE_CHECKING:
    pass

from thermobeam.cli._common import (
    add_model_args,
    add_scenario_args,
    as_flags,
    print_diagnostic,
    scenario_from_args,
)


def run(args) -> int:
    from thermobeam.numerics.spectra import rightmost_eigenvalues
    from thermobeam.runs.run import build_plant, design_loop

    scenario = scenario_from_args(args, ("discretisation",))
    scenario.check_model(args.loop)
    nxs = args.nx_list or [scenario.simulation.nx]
    with as_flags({"[simulation] nx": "--nx"}):
        for nx in nxs:  # every grid checked before the first is computed
            scenario.with_overrides({"simulation": {"nx": nx}})
    kind = args.discretisation or scenario.simulation.discretisation
    model = None
    if scenario.model.kind == "timoshenko":
        from thermobeam.plant.timoshenko import full_timoshenko_plant
        from thermobeam.robustness.implemented import full_loop, full_model

        model = full_model(scenario)
        print(f"# rightmost eigenvalues of the {args.loop}-loop operator on the full Timoshenko "
              f"plant (mu = {model.mu:.6g}, root damping {model.root_damping:g}; the design is "
              "the slender model's) (d switched off)")
    else:
        print(f"# rightmost eigenvalues of the semi-discrete {args.loop}-loop operator "
              "(d switched off)")
    print(f"# scenario '{scenario.name}', discretisation {kind}")
    cache: dict = {}  # the controller kernels do not depend on the plant grid: solved once
    for nx in nxs:
        plant = build_plant(scenario, nx=nx, discretisation=args.discretisation)
        A = plant.operator  # sparse on an upwind grid
        keep = np.r_[0 : plant.layout.d.start]
        if args.loop == "state-feedback":
            design = design_loop(scenario, "state-feedback", plant=plant, cache=cache)
            law = design.controller
            A = law.A_cl
            if nx == nxs[0]:
                print(f"# design rate {law.design_rate:+.6f} (slower of eig(A+BK) and -c1bar)")
            if model is not None:  # the loop on the full plant, on its d-off states
                A, keep = full_loop(design, model).generator(), None
        elif model is not None:
            full = full_timoshenko_plant(model, plant.grid)
            A, keep = full.A, full.keep
        spec = rightmost_eigenvalues(A, args.count, keep=keep)
        print(f"nx = {nx:4d}: "
              + "  ".join(f"{v.real:+.6f}{v.imag:+.6f}i" for v in spec.eigenvalues)
              + f"   [{spec.method}, max residual {spec.residuals.max():.1e}]")
    if args.loop == "open":  # the open loop's chains, on the grids asked for
        print_diagnostic(scenario, nxs)
    return 0


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Add the ``spectrum`` subcommand to the command line's subparsers ``sub``."""
    p = sub.add_parser("spectrum", help="rightmost eigenvalues of the semi-discrete operator")
    add_scenario_args(p)
    p.add_argument("--loop", default="open", choices=["open", "state-feedback"])
    p.add_argument("--nx", dest="nx_list", type=count_type(1), nargs="+",
                   help="one or more grid sizes")
    p.add_argument("--discretisation", choices=["chebyshev", "upwind"])
    p.add_argument("--count", type=count_type(1), default=6, help="how many eigenvalues to print")
    add_model_args(p)
    p.set_defaults(func=run)
    return p
