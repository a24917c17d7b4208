"""The paper's blade through a changing operating point, with the scheduled law and with the
law frozen at the start (docs/schedule.md).

    python scripts/schedule_ramp.py                       # Q1 from 0.5 to 1.5 in t = 20
    python scripts/schedule_ramp.py --nodes 9 13 17       # the schedule's convergence too
    python scripts/schedule_ramp.py --ramp 0.5 0.6 200 200 --ramp 0.5 0.5 20 1   # other ramps

The tip anti-stiffness Q1 (flow at the tip; it enters only the ODE's A and C, not the state's
coordinates, so a piecewise-constant Q1 is simulated exactly for the semi-discrete plant)
ramps linearly from START to END over T time units, held over each of SEGMENTS intervals.
The state-feedback schedule over Q1 in [--low, --high] (the last of --nodes) is built from
direct designs at Chebyshev nodes and checked on held-out points; each ramp prints its
segments' loop rightmost eigenvalue with the scheduled and with the frozen law, and the
d-off state's norm and the tip displacement X.  ``--sensitivity`` also prints how far the
loop's rightmost eigenvalue moves under a random relative perturbation of the direct law.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import thermobeam as tb
from thermobeam.design.schedule import ScheduleAxis, ScheduledGains
from thermobeam.runs.run import design_loop
from thermobeam.studies.schedule import (
    build_schedule,
    check_schedule,
    held_out_points,
    loop_rightmost,
    operating_ramp,
)


def sensitivity(scenario, q1: float) -> None:
    """The loop's rightmost eigenvalue with the direct law F times (1 + eps N(0, 1))."""
    sc = scenario.with_overrides({"scenario": {"Q1": q1}})
    direct = design_loop(sc, "state-feedback").controller
    base = loop_rightmost(sc, ScheduledGains(direct.F, direct.K))
    rng = np.random.default_rng(0)
    print(f"\nQ1 = {q1:g}: rightmost {base:+.6f} with the direct law; with F (1 + eps N(0,1)):")
    for eps in (1e-12, 1e-10, 1e-8, 1e-6):
        F = direct.F * (1 + eps * rng.standard_normal(direct.F.shape))
        moved = loop_rightmost(sc, ScheduledGains(F, direct.K))
        print(f"  eps {eps:.0e}: {moved:+.6f} (moved {abs(moved - base):.1e})")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--low", type=float, default=0.5)
    ap.add_argument("--high", type=float, default=1.5)
    ap.add_argument("--nodes", type=int, nargs="+", default=[17])
    ap.add_argument("--held-out", type=int, default=6)
    ap.add_argument("--ramp", nargs=4, type=float, action="append",
                    metavar=("START", "END", "T", "SEGMENTS"),
                    help="a ramp of Q1 (default: --low to --high in 20 over 20 segments)")
    ap.add_argument("--outputs-per-segment", type=int, default=4)
    ap.add_argument("--sensitivity", action="store_true")
    args = ap.parse_args(argv)
    scenario = tb.load_preset("paper")
    if args.sensitivity:
        sensitivity(scenario, 0.9115864692328894)  # the first held-out point of seed 0
    print(f"scenario 'paper' (nx {scenario.simulation.nx}, kernels on "
          f"{scenario.design.kernel_nx}); Q1 in [{args.low:g}, {args.high:g}]")
    print(f"{'nodes':>5} {'build [s]':>9} {'max F error':>11} {'max |d rightmost|':>17} "
          f"{'eval [us]':>9} {'design [s]':>10}")
    for n in args.nodes:
        axes = (ScheduleAxis("scenario.Q1", args.low, args.high, n),)
        table = build_schedule(scenario, "state-feedback", axes)
        result = check_schedule(table, held_out_points(axes, args.held_out, seed=0))
        dev = max(abs(r.rightmost_scheduled - r.rightmost_direct) for r in result.points)
        print(f"{n:5d} {table.build_seconds:9.1f} {result.max_error:11.2e} {dev:17.2e} "
              f"{result.evaluation_seconds * 1e6:9.1f} {result.design_seconds:10.2f}")
    for start, end, t_final, segments in args.ramp or [(args.low, args.high, 20.0, 20)]:
        ramp(table, start, end, t_final, int(segments), args.outputs_per_segment)


def ramp(table, start: float, end: float, t_final: float, segments: int, per: int) -> None:
    """One ramp of Q1, printed."""
    t0 = time.perf_counter()
    run = operating_ramp(table, (start,), (end,), t_final, segments, outputs_per_segment=per)
    rate = (end - start) / t_final
    print(f"\nramp Q1 {start:g} -> {end:g} over t = {t_final:g} (rate {rate:.2g} per time "
          f"unit), {segments} segments of {per} outputs ({time.perf_counter() - t0:.1f} s)")
    if segments <= 40:
        print(f"{'Q1':>7} {'rightmost, scheduled':>21} {'rightmost, frozen':>18}")
        for p, s, f in zip(run.point, run.rightmost_scheduled, run.rightmost_frozen,
                           strict=True):
            print(f"{p[0]:7.4f} {s:21.4f} {f:18.4f}")
    print(f"largest segment rightmost: scheduled {max(run.rightmost_scheduled):+.4f}, frozen "
          f"{max(run.rightmost_frozen):+.4f}")
    ns, nf = np.asarray(run.norm_scheduled), np.asarray(run.norm_frozen)
    print(f"||S(t)|| (d off): start {ns[0]:.3g}; scheduled: peak {np.nanmax(ns):.3g}, end "
          f"{ns[-1]:.3g}; frozen: peak {np.nanmax(nf):.3g}, end {nf[-1]:.3g}")
    for name, X, blown in (("scheduled", run.X_scheduled, run.blow_up_scheduled),
                           ("frozen", run.X_frozen, run.blow_up_frozen)):
        x = np.abs(np.asarray(X))
        end_text = f"blew up at t = {blown:g}" if blown is not None else f"end {x[-1]:.3g}"
        print(f"|X(t)|, {name}: start {x[0]:.3g}, peak {np.nanmax(x):.3g}, {end_text}")

if __name__ == "__main__":
    main()
