"""Gain scheduling against its targets: one evaluation of the law <= 1 ms on one core at
<= 1e-6 relative error on held-out points, beside the direct design it replaces.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_schedule.py            # Q1, 13 and 17 nodes
    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_schedule.py --key scenario.k1 --nodes 9
    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_schedule.py --save now.json --compare before.json

The paper's blade (nx 160, kernels on 96), state feedback; the schedule over one operating
parameter (default the tip anti-stiffness Q1 in [0.5, 1.5]); 6 held-out points (seed 0).
Printed per node count: the build (designs at the nodes), the largest relative error of the
scheduled F, the largest change of the loop's rightmost eigenvalue, the median time of one
evaluation (thermobeam.studies.schedule.evaluation_time, one BLAS thread) and of one direct
design, each against its target; ``--compare`` prints an earlier ``--save``'s (another
commit's) figures on a line of their own below each (``was``).  Timings vary by 2-5x when other jobs
share the machine.
"""

from __future__ import annotations

import argparse

from _figures import add_arguments, earlier, save

import thermobeam as tb
from thermobeam.design.schedule import ScheduleAxis
from thermobeam.studies.schedule import (
    TARGET_ERROR,
    TARGET_EVALUATION_S,
    build_schedule,
    check_schedule,
    held_out_points,
)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--key", default="scenario.Q1")
    ap.add_argument("--low", type=float, default=0.5)
    ap.add_argument("--high", type=float, default=1.5)
    ap.add_argument("--nodes", type=int, nargs="+", default=[13, 17])
    ap.add_argument("--held-out", type=int, default=6)
    add_arguments(ap)
    args = ap.parse_args(argv)
    before, figures = earlier(args), {}
    scenario = tb.load_preset("paper")
    print(f"paper blade, state feedback, {args.key} in [{args.low:g}, {args.high:g}], "
          f"{args.held_out} held-out points")
    print(f"{'nodes':>5} {'build [s]':>9} {'F error':>9} {'(target)':>9} "
          f"{'|d rightmost|':>13} {'eval [us]':>9} {'(target)':>9} {'design [s]':>10} "
          f"{'speed-up':>9}")
    for n in args.nodes:
        axes = (ScheduleAxis(args.key, args.low, args.high, n),)
        table = build_schedule(scenario, "state-feedback", axes)
        r = check_schedule(table, held_out_points(axes, args.held_out, seed=0))
        dev = max(abs(p.rightmost_scheduled - p.rightmost_direct) for p in r.points)
        f = figures[str(n)] = {"build_s": table.build_seconds, "error": r.max_error,
                               "rightmost": dev, "evaluation_s": r.evaluation_seconds,
                               "design_s": r.design_seconds}
        for label, g in (("", f), ("was", before.get(str(n)))):
            if g:
                print(f"{label or n:>5} {g['build_s']:9.1f} {g['error']:9.1e} {TARGET_ERROR:9.0e} "
                      f"{g['rightmost']:13.1e} {g['evaluation_s'] * 1e6:9.1f} "
                      f"{TARGET_EVALUATION_S * 1e6:9.0f} {g['design_s']:10.2f} "
                      f"{g['design_s'] / g['evaluation_s']:9.0f}")
        print(f"{'':5} targets met: error {'yes' if r.max_error <= TARGET_ERROR else 'no'}, "
              f"evaluation {'yes' if r.evaluation_seconds <= TARGET_EVALUATION_S else 'no'}")
    save(args, figures)


if __name__ == "__main__":
    main()
