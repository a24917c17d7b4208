"""``thermobeam atlas``: the robustness atlas of the slender loops, or of a robust digital
controller."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from thermobeam._core.validation import count_type
from thermobeam.cli.campaign import kept
from thermobeam.errors import ParameterError
from thermobeam.io.output import RunDirectory, interrupt_handling, on_watchdog, prepare_output

if TYPE_CHECKING:
    from thermobeam.runs.scenario import Scenario

from thermobeam.cli._common import (
    add_out_args,
    add_scenario_args,
    scenario_from_args,
)


def run(args) -> int:
    import time

    from thermobeam.studies.atlas import STORE, AtlasSettings, run_atlas

    scenario = scenario_from_args(args)
    t0 = time.perf_counter()

    def log(msg: str) -> None:
        if not args.quiet:
            print(f"[{time.perf_counter() - t0:6.1f} s] {msg}", file=sys.stderr)

    if scenario.model.kind != "slender" and scenario.model.output_feedback == "robust-digital":
        prepare_output(args.out, args.overwrite)
        return _digital_atlas(args, scenario, log)
    if scenario.model.kind != "slender":
        raise ParameterError("[model] kind", "the atlas measures the margins of the slender "
                             "model's loops (or of a robust digital controller, [model] "
                             "output_feedback = \"robust-digital\"); run it with kind = "
                             "\"slender\"", scenario.model.kind)
    settings = AtlasSettings.quick_settings() if args.quick else AtlasSettings()
    store = str(Path(args.out) / STORE)
    with interrupt_handling() as journal, on_watchdog(lambda: kept(store, "atlas store",
                                                                   "tasks")):
        start = len(journal)
        try:
            atlas = run_atlas(scenario, args.out, settings, log=log, overwrite=args.overwrite,
                              scheduler=args.scheduler, workers=args.workers,
                              progress=not args.quiet)
        except KeyboardInterrupt:
            del journal[start:]
            if Path(store).exists():
                journal.append(kept(store, "atlas store", "tasks"))
            raise
    keys = ("nominal_rightmost_eigenvalue", "max_control_period", "input_delay_margin",
            "measurement_delay_margin")
    print(json.dumps({name: {k: e.get(k) for k in keys} for name, e in atlas["loops"].items()},
                     indent=2, default=str))
    print(f"wrote {args.out}; read {Path(args.out) / 'report.md'}")
    return 0


def _digital_atlas(args, scenario: Scenario, log: Callable[[str], None]) -> int:
    """``atlas`` of a robust digital scenario (thermobeam.digital.atlas): atlas.json and
    report.md in --out, published as one directory."""
    from thermobeam.digital.atlas import run_digital_atlas, write_atlas

    for flag, value in (("--quick", args.quick), ("--scheduler", args.scheduler),
                        ("--workers", args.workers)):
        if value:
            raise ParameterError(flag, "is an option of the slender model's atlas; the digital "
                                 "atlas runs in this process")
    atlas = run_digital_atlas(scenario, log=log)
    with RunDirectory(args.out, overwrite=args.overwrite, key="--out") as run:
        written = write_atlas(atlas, run.path)
    print(json.dumps({lp.name: [m.nominal_rate for m in lp.margins] or list(lp.nominal_rates)
                      for lp in atlas.loops}, indent=2))
    print("wrote " + ", ".join(str(run.final(p)) for p in written))
    return 0


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Add the ``atlas`` subcommand to the command line's subparsers ``sub``."""
    p = sub.add_parser("atlas", help="robustness atlas: sampling, delay and mismatch margins "
                                     "of each loop on two grids, cross-checked by simulation")
    add_scenario_args(p)
    add_out_args(p)
    p.add_argument("--quick", action="store_true",
                   help="the state- and output-feedback loops and one mismatched parameter")
    p.add_argument("--workers", type=count_type(1),
                   help="worker processes of the local Dask cluster that runs the loops and "
                        "grids (default 2)")
    p.add_argument("--scheduler", help="address of a running Dask scheduler (tcp://HOST:PORT) "
                                       "whose workers run them instead")
    p.add_argument("--quiet", action="store_true", help="no progress bar or messages")
    p.set_defaults(func=run)
    return p
