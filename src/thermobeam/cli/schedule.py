"""``thermobeam schedule``: the loop's gains over a box of operating parameters, built from
direct designs at Chebyshev nodes, checked on held-out points, into schedule.nc."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from thermobeam._core.validation import count_type
from thermobeam.cli._common import add_out_args, add_scenario_args, as_flags, scenario_from_args
from thermobeam.errors import ParameterError
from thermobeam.io.output import prepare_output


def _axes(args) -> tuple:
    from thermobeam.design.schedule import ScheduleAxis

    if not args.axis:
        raise ParameterError("--axis", "give at least one: --axis KEY LOW HIGH")
    nodes = args.nodes
    if len(nodes) not in (1, len(args.axis)):
        raise ParameterError("--nodes", f"give one count, or one per --axis ({len(args.axis)})")
    nodes = nodes * len(args.axis) if len(nodes) == 1 else nodes
    axes = []
    for (key, low, high), n in zip(args.axis, nodes, strict=True):
        with as_flags({f"{key} low": "--axis", f"{key} high": "--axis", "axis": "--axis",
                       f"{key} nodes": "--nodes"}):
            try:
                low, high = float(low), float(high)
            except ValueError:
                raise ParameterError("--axis", f"{key}: LOW and HIGH must be numbers",
                                     f"{low} {high}") from None
            axes.append(ScheduleAxis(key, low, high, n))
    return tuple(axes)


def run(args) -> int:
    from tqdm import tqdm

    from thermobeam.studies.schedule import (
        build_schedule,
        check_axes,
        check_schedule,
        held_out_points,
        write_schedule,
    )

    prepare_output(args.out, args.overwrite)
    scenario = scenario_from_args(args)
    axes = _axes(args)
    with as_flags({"loop": "--loop", "axis": "--axis", "nodes": "--nodes",
                   "held_out": "--held-out", "seed": "--seed"}):
        axes = check_axes(scenario, args.loop, axes)
        points = held_out_points(axes, args.held_out, args.seed)
    designs = 1
    for a in axes:
        designs *= a.nodes
    with tqdm(total=designs, desc="designs at the nodes", file=sys.stderr,
              disable=args.quiet) as bar:
        table = build_schedule(scenario, args.loop, axes, progress=lambda k, n: bar.update(1))
    with tqdm(total=len(points), desc="held-out designs", file=sys.stderr,
              disable=args.quiet) as bar:
        result = check_schedule(table, points, progress=lambda k, n: bar.update(1))
    files = write_schedule(table, result, args.out, overwrite=args.overwrite, key="--out")
    print(f"# gain schedule of the {args.loop} loop of scenario '{scenario.name}' "
          f"({table.grid_kind} nx = {table.nx})")
    for a in axes:
        print(f"#   {a.key} in [{a.low:g}, {a.high:g}], {a.nodes} Chebyshev-Lobatto nodes")
    print(f"built from {designs} designs in {table.build_seconds:.1f} s")
    print("held-out point                   F error   K error   B_y error  rightmost "
          "direct / scheduled")
    for r in result.points:
        point = ", ".join(f"{v:.6g}" for v in r.point)
        b_y = "-" if r.B_y_error is None else f"{r.B_y_error:.1e}"
        print(f"({point:>28}) {r.F_error:9.1e} {r.K_error:9.1e} {b_y:>10}  "
              f"{r.rightmost_direct:+.6f} / {r.rightmost_scheduled:+.6f}")
    verdict = "met" if result.met else "NOT met"
    print(f"max relative error of the scheduled gains: {result.max_error:.2e} (target "
          f"{result.target:.0e}: {verdict})")
    print(f"one evaluation on one core: {result.evaluation_seconds * 1e6:.1f} us (target "
          f"{result.target_evaluation_seconds * 1e3:g} ms); a direct design: "
          f"{result.design_seconds:.2f} s")
    print("wrote " + ", ".join(str(f) for f in files))
    if not result.met:
        print(f"thermobeam: warning: the schedule's error {result.max_error:.2e} exceeds "
              f"{result.target:.0e}: use more --nodes or a smaller box", file=sys.stderr)
    return 0


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Add the ``schedule`` subcommand to the command line's subparsers ``sub``."""
    p = sub.add_parser("schedule", help="the loop's gains over a box of operating parameters "
                                        "(gain scheduling): schedule.nc, checked on held-out "
                                        "points")
    add_scenario_args(p)
    p.add_argument("--loop", default="state-feedback",
                   choices=["state-feedback", "output-feedback"])
    p.add_argument("--axis", action="append", nargs=3, metavar=("KEY", "LOW", "HIGH"),
                   help="an operating parameter and its range, e.g. --axis scenario.Q1 0.5 1.5 "
                        "(a real-valued key of [blade], [scenario], [damping], [flow] or "
                        "[design] that the scenario has); repeat for a box")
    p.add_argument("--nodes", type=count_type(2), nargs="+", default=[9],
                   help="Chebyshev-Lobatto nodes per axis (one count for all, or one per "
                        "--axis; default 9)")
    p.add_argument("--held-out", dest="held_out", type=count_type(1), default=6,
                   help="random points of the box, designed directly to check the schedule "
                        "(default 6)")
    p.add_argument("--seed", type=count_type(0), default=0, help="seed of the held-out points")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    add_out_args(p)
    p.set_defaults(func=run)
    return p
