"""``thermobeam kernels``: the controller kernels into kernels.nc, their surfaces and a
residual report."""

from __future__ import annotations

import argparse
import json
from typing import Any

from thermobeam._core.validation import count_type
from thermobeam.cli._common import (
    add_out_args,
    add_scenario_args,
    as_flags,
    scenario_from_args,
)
from thermobeam.io.output import prepare_output


def run(args) -> int:
    from thermobeam.studies.kernels import kernels_study, write_kernels

    prepare_output(args.out, args.overwrite)
    scenario = scenario_from_args(args)
    given = {k: v for k, v in (("kernel_nx", args.nx), ("kernel_method", args.method))
             if v is not None}
    if given:  # --nx and --method here are the kernel solver's: [design] kernel_nx, ...
        with as_flags({"[design] kernel_nx": "--nx", "[design] kernel_method": "--method"}):
            scenario = scenario.with_overrides({"design": given})
    study = kernels_study(scenario)
    files = write_kernels(study, args.out, overwrite=args.overwrite, key="--out")
    print(json.dumps(study.report, indent=2))
    print("wrote " + ", ".join(str(f) for f in files))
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
