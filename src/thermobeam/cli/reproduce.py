"""``thermobeam reproduce``: the paper's Sec. VI end to end."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from thermobeam._core.validation import count_type, number_type
from thermobeam.io.output import prepare_output

if TYPE_CHECKING:
    pass

from thermobeam.cli._common import (
    add_model_args,
    add_out_args,
    add_scenario_args,
    as_flags,
    scenario_from_args,
    warn_coarse,
)


def run(args) -> int:
    import time

    from thermobeam.studies.reproduce import FULL_PLANT_T_CLOSED, ReproduceSettings, reproduce

    prepare_output(args.out, args.overwrite)
    scenario = scenario_from_args(args, ("nx",))
    scenario.check_model("output-feedback")  # u1 from the estimate: the output-feedback runs
    flags = {"t_open": "--t-open", "t_closed": "--t-closed", "dt_out": "--dt-out", "nx": "--nx"}
    kw = {k: getattr(args, k) for k in flags if getattr(args, k) is not None}
    given = {k: flags[k] for k in kw}
    if args.quick:
        # A reduced run (coarse grids, short horizons, no study): checks the pipeline, not
        # the paper's numbers.
        scenario = scenario.with_overrides({"design": {"kernel_nx": 48, "observer_nx": 16}})
        kw = {"t_open": 1.0, "t_closed": 6.0, "dt_out": 0.05, "nx": 128, **kw}
    if scenario.model.kind != "slender" and "t_closed" not in kw:
        kw["t_closed"] = FULL_PLANT_T_CLOSED  # the paper's 40 grows past what figures draw
    with as_flags(given):
        settings = ReproduceSettings(study=not (args.no_study or args.quick),
                                     figures=not args.no_figures, **kw)
    warn_coarse(scenario, ("open", "state-feedback", "output-feedback"), settings.nx)
    t0 = time.perf_counter()

    def log(msg: str) -> None:
        if not args.quiet:
            print(f"[{time.perf_counter() - t0:6.1f} s] {msg}", file=sys.stderr)

    rep = reproduce(scenario, args.out, settings, log=log, overwrite=args.overwrite)
    s = rep.summary
    of = s.runs["output-feedback"]
    m = of.metrics
    key = {"X_peak": m.X_peak, "X_final": m.X_final,
           "time_to_X_below_threshold": m.time_to_X_below_threshold, "U_peak": m.U_peak,
           "observer.error_ratio": m.observer.error_ratio}
    if m.physical is not None:
        key["physical.energy_ratio"] = m.physical.energy_ratio
    spectra = {name: r.design.spectrum.to_dict() for name, r in s.runs.items()
               if name != "output-feedback-d0"}  # the d = 0 run shares the design
    printed = {"spectrum": spectra, "output_feedback": key, "timing": s.timing.to_dict()}
    if scenario.model.kind != "slender":  # the loops as run on the full plant
        printed["model"] = {name: r.model.to_dict() for name, r in s.runs.items()
                            if name != "output-feedback-d0"}
    print(json.dumps(printed, indent=2))
    print(f"wrote {len(rep.files)} files to {args.out}; read {Path(args.out) / 'report.md'}")
    return 0


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Add the ``reproduce`` subcommand to the command line's subparsers ``sub``."""
    p = sub.add_parser("reproduce", help="the application of Sec. VI end to end: open loop, output "
                                         "feedback (d != 0 and d = 0), figures 3-9, summary.json, "
                                         "report.md, design study")
    add_scenario_args(p)
    add_out_args(p)
    p.add_argument("--nx", type=count_type(1),
                   help="plant grid intervals (default: the scenario's)")
    p.add_argument("--t-open", dest="t_open", type=number_type(positive=True),
                   help="open-loop horizon (default 3)")
    p.add_argument("--t-closed", dest="t_closed", type=number_type(positive=True),
                   help="closed-loop horizon (default 40)")
    p.add_argument("--dt-out", dest="dt_out", type=number_type(positive=True),
                   help="output cadence (default 0.02)")
    p.add_argument("--no-study", action="store_true", help="skip the design study")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument("--quick", action="store_true",
                   help="reduced run (nx 128, kernels on 48, short horizons, no study) to "
                        "check the pipeline")
    p.add_argument("--quiet", action="store_true", help="no progress messages")
    add_model_args(p)
    p.set_defaults(func=run)
    return p
