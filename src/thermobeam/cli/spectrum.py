"""``thermobeam spectrum``: the rightmost eigenvalues of a loop's operator on one or more
grids."""

from __future__ import annotations

import argparse
from typing import Any

from thermobeam._core.validation import count_type
from thermobeam.cli._common import (
    add_model_args,
    add_scenario_args,
    as_flags,
    print_diagnostic,
    scenario_from_args,
)


def run(args) -> int:
    from thermobeam.studies.spectrum import loop_spectra

    scenario = scenario_from_args(args, ("discretisation",))
    nxs = args.nx_list or [scenario.simulation.nx]
    with as_flags({"[simulation] nx": "--nx", "loop": "--loop", "count": "--count"}):
        report = loop_spectra(scenario, args.loop, nxs, count=args.count,
                              discretisation=args.discretisation)
    model = report.model
    if model is not None:
        print(f"# rightmost eigenvalues of the {args.loop}-loop operator on the full Timoshenko "
              f"plant (mu = {model.mu:.6g}, root damping {model.root_damping:g}; the design is "
              "the slender model's) (d switched off)")
    else:
        print(f"# rightmost eigenvalues of the semi-discrete {args.loop}-loop operator "
              "(d switched off)")
    print(f"# scenario '{scenario.name}', discretisation {report.discretisation}")
    for i, g in enumerate(report.grids):
        if i == 0 and report.design_rate is not None:
            print(f"# design rate {report.design_rate:+.6f} (slower of eig(A+BK) and -c1bar)")
        print(f"nx = {g.nx:4d}: "
              + "  ".join(f"{v.real:+.6f}{v.imag:+.6f}i" for v in g.eigenvalues)
              + f"   [{g.method}, max residual {g.residual:.1e}]")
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
