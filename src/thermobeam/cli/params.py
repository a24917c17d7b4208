"""``thermobeam params``: Table I, the open choices, every derived number and whether a
delay-robust design can exist."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

from thermobeam._core.validation import count_type

if TYPE_CHECKING:
    pass

from thermobeam.cli._common import (
    add_model_args,
    add_scenario_args,
    print_diagnostic,
    scenario_from_args,
)


def run(args) -> int:
    scenario = scenario_from_args(args)
    if scenario.blade is None:  # a [system] of your own: constants, matrices, expressions
        print("\n".join(scenario.describe()))
        print_diagnostic(scenario, args.diagnostic_nx)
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
    print("## structural damping")
    for name, value in vars(blade.damping).items():
        print(f"  {name:19s} {value}")
    if scenario.model.kind != "slender":  # the plant runs simulate (the design is slender)
        print("## model (mu None: the blade's own, mu_phys above)")
        for name, value in vars(scenario.model).items():
            print(f"  {name:14s} {value}")
    print_diagnostic(scenario, args.diagnostic_nx)
    return 0


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Add the ``params`` subcommand to the command line's subparsers ``sub``."""
    p = sub.add_parser("params", help="print Table I, open choices, every derived number and "
                                      "whether a delay-robust design can exist")
    add_scenario_args(p)
    p.add_argument("--diagnostic-nx", dest="diagnostic_nx", type=count_type(4), nargs="+",
                   metavar="NX", help="grids of the unstable-spectrum check of the diagnostic "
                   "(default: 48 72)")
    add_model_args(p)
    p.set_defaults(func=run)
    return p
