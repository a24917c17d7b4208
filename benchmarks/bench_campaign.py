"""Throughput of ``thermobeam campaign`` on a local cluster: cases per minute, 1 and 2 workers.

Usage::

    python benchmarks/bench_campaign.py [--quick] [--workers 1 2] [--save F] [--compare F]

Two campaigns on the paper's blade (preset ``paper``), each run once per worker count on a
fresh local cluster (``run_campaign(..., workers=N)``, one thread and one BLAS thread per
worker process) into a fresh store:

* (a) ``spectrum``: state feedback on the Chebyshev grid nx = 96 (kernels on 48), a
  ``design.c1bar`` axis of 200 values from 2 to 20 (40 with ``--quick``).  The cases share
  the controller kernels (c1bar does not enter them: one solve per worker) and differ in the
  law and its spectrum.
* (b) ``simulate``: output feedback at the default grid (nx = 160, kernels on 96, observer on
  24) to t = 10, an ``initial.X0`` scale axis of 16 factors from 0.5 to 2 (``--quick``: 6
  factors, nx = 96, kernels on 48, t = 4).  The cases share one loop design, computed once
  (one task) and sent to the worker that needs it.

Figures per run: the wall time of ``run_campaign`` (cluster start-up and the workers' first
imports included), the cases' own span (first ``started_at`` to last ``finished_at`` in the
store, which leaves out the start-up), the mean wall and CPU times of a case on its worker
(equal CPU times for 1 and 2 workers with a longer wall time mean the workers waited for a
core: the machine had fewer free cores than workers), the parallelism actually reached (the sum
of the cases' wall times over the span: about the number of workers when the driver keeps them
busy), and two rates, cases per minute over the wall time and over the span; the speed-up is
the ratio of the span rates of N and 1 workers (of the first worker count given).  The spectrum
campaign on 2 workers is printed against its target (1000 cases per minute over the wall time;
not with ``--quick``, whose 40 cases are mostly start-up); ``--compare`` prints an earlier
``--save``'s (another commit's) rates on a line below each.  Timings depend on the machine and
its load (the load average is printed); nothing is asserted.

``--build N`` times instead what happens before any case runs, for specs of N cases (default
1,000,000, the most a campaign takes) on a general two-state system (nx 12), ``simulate`` cases
of its output feedback with sampled, noisy measurements:

* an axis of 100 ``design.c1bar`` values times an axis of N/100 ``measurement.seed`` values
  (100 scenarios, N/100 run settings, N distinct cases): the seconds to parse the spec, to
  build the cases (``build_cases``) and the store's layout (``_layout``), and to refuse the
  same spec with a misspelt key in an axis after a ``scale`` axis of N/100 factors;
* N distinct scenarios, a lazy build (more than ``LAZY_SCENARIOS``): three scenario axes of
  N^(1/3) values each (``design.c1bar``, ``design.L_z_margin``, ``initial.z0``: each value is
  checked alone in the driver), and one ``random`` axis of N ``design.c1bar`` draws (too many
  values to check in the driver): parse, build and layout, and the milliseconds to build one
  of the cases where it runs (``LazyCase.build``, a sample of 50 cases in this process);
* for comparison, the eager build of the three axes at 10 values each (1,000 distinct
  scenarios, each built in the driver): its seconds per scenario, and what N of them would
  take.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import xarray as xr
from _figures import add_arguments, earlier, save

from thermobeam.campaigns import engine as campaign
from thermobeam.campaigns.engine import _layout, build_cases, parse_spec, run_campaign
from thermobeam.errors import ThermobeamError

SPECTRUM = """name = "bench spectrum"
[base]
preset = "paper"
[base.design]
kernel_nx = 48
[base.simulation]
nx = 96
[run]
kind = "spectrum"
loop = "state-feedback"
[[axis]]
key = "design.c1bar"
values = {values}
"""

SIMULATE = """name = "bench simulate"
[base]
preset = "paper"
{grid}
[base.simulation]
{nx}t_final = {t_final}
[run]
kind = "simulate"
loop = "output-feedback"
[[axis]]
key = "initial.X0"
scale = {factors}
"""


#: Spectrum cases per minute (over the wall time) on 2 workers.
TARGET_SPECTRUM_PER_MIN = 1000.0


def campaigns(quick: bool) -> list[tuple[str, str]]:
    """(label, spec text) of the two campaigns."""
    n = 40 if quick else 200
    c1bar = [round(float(v), 6) for v in np.linspace(2.0, 20.0, n)]
    factors = [round(float(v), 6) for v in np.linspace(0.5, 2.0, 6 if quick else 16)]
    simulate = SIMULATE.format(
        grid="[base.design]\nkernel_nx = 48" if quick else "", nx="nx = 96\n" if quick else "",
        t_final=4.0 if quick else 10.0, factors=factors)
    return [(f"(a) spectrum, {n} c1bar values, nx 96", SPECTRUM.format(values=c1bar)),
            (f"(b) simulate, {len(factors)} X0 factors, "
             + ("nx 96, t 4" if quick else "default grid, t 10"), simulate)]


def run(text: str, workers: int, where: Path) -> dict:
    """One campaign on a fresh cluster of ``workers``: wall time, span, rates."""
    spec = where / f"spec-{workers}.toml"
    spec.write_text(text)
    store = where / f"store-{workers}"
    t0 = time.perf_counter()
    summary = run_campaign(spec, store, workers=workers, progress=False)
    wall = time.perf_counter() - t0
    with xr.open_zarr(store) as ds:
        span = float(ds.finished_at.max() - ds.started_at.min())
        busy = float(ds.wall_time_s.sum())
        cpu = float(ds.cpu_time_s.sum())
    n = summary.cases
    return {"cases": n, "done": summary.done, "wall": wall, "span": span, "case": busy / n,
            "cpu": cpu / n,
            "parallel": busy / span, "rate_wall": 60 * n / wall, "rate_span": 60 * n / span}


LARGE = """name = "bench build"
[base.system]
eps1 = 0.8
eps2 = 1.25
kappa0 = 0.4
q0 = 1.1
q1 = 0.9
A = [[0, 1], [1, -0.5]]
B = [[0], [1]]
C = [[1, 0.5]]
p2 = [[0.7, -0.3]]
q = [[1, 0.5]]
Ad = [[0, 1], [-1, 0]]
[base.design]
K_poles = [-1.0, -2.0]
kernel_nx = 24
observer_nx = 8
L_x_poles = [-3.0, -4.0]
[base.simulation]
nx = 12
t_final = 2.0
dt_out = 0.05
method = "expm"
[run]
kind = "simulate"
loop = "output-feedback"
sample_period = 0.05
noise_std = 0.001
"""


def build(n: int) -> None:
    """The seconds before any case runs, for a spec of ``n`` cases (module docstring)."""
    c1bar = [round(2.0 + 0.01 * i, 4) for i in range(100)]
    text = (LARGE + f'[[axis]]\nkey = "design.c1bar"\nvalues = {c1bar}\n[[axis]]\n'
            f'key = "measurement.seed"\nvalues = {list(range(n // 100))}\n')
    t0 = time.perf_counter()
    spec = parse_spec(text)
    t1 = time.perf_counter()
    built = build_cases(spec)
    t2 = time.perf_counter()
    _layout(spec, built)
    t3 = time.perf_counter()
    wrong = (LARGE + f'[[axis]]\nkey = "design.c1bar"\nscale = {[1.0] * (n // 100)}\n'
             '[[axis]]\nkey = "design.c1barr"\nvalues = [1.0]\n')
    t4 = time.perf_counter()
    try:
        parse_spec(wrong)
    except ThermobeamError as exc:
        refused = str(exc)[:60]
    t5 = time.perf_counter()
    print(f"# thermobeam campaign, before any case runs; {os.cpu_count()} CPUs, load average "
          f"{os.getloadavg()[0]:.1f}")
    print(f"{spec.n_cases} cases ({len(built.templates)} distinct): parse {t1 - t0:.1f} s, "
          f"build_cases {t2 - t1:.1f} s, layout {t3 - t2:.1f} s")
    print(f"misspelt axis key refused in {t5 - t4:.2f} s: {refused}...")
    side = round(n ** (1 / 3))
    grid = _scenario_axes(side)
    draws = (f'[[axis]]\nkey = "design.c1bar"\nrandom = {{ distribution = "uniform", '
             f'low = 2.0, high = 20.0, n = {n}, seed = 1 }}\n')
    for label, axes in ((f"{side} x {side} x {side} scenario values", grid),
                        (f"one random axis of {n} c1bar draws", draws)):
        t0 = time.perf_counter()
        spec = parse_spec(LARGE + axes)
        t1 = time.perf_counter()
        built = build_cases(spec)
        t2 = time.perf_counter()
        _layout(spec, built)
        t3 = time.perf_counter()
        sample = [built.lazy_case(i) for i in range(0, spec.n_cases, max(1, spec.n_cases // 50))]
        t4 = time.perf_counter()
        for case in sample:
            case.build()
        t5 = time.perf_counter()
        print(f"{spec.n_cases} cases, {built.lazy.distinct} distinct scenarios ({label}, lazy): "
              f"parse {t1 - t0:.1f} s, build_cases {t2 - t1:.1f} s, layout {t3 - t2:.1f} s; "
              f"one case built where it runs {1e3 * (t5 - t4) / len(sample):.1f} ms")
    spec = parse_spec(LARGE + _scenario_axes(10))
    t0 = time.perf_counter()
    built = build_cases(spec)
    t1 = time.perf_counter()
    each = (t1 - t0) / len(built.templates)
    print(f"eager build of {len(built.templates)} distinct scenarios (10 x 10 x 10): "
          f"{t1 - t0:.1f} s, {1e3 * each:.1f} ms each; {n} of them would take "
          f"{n * each / 3600:.1f} h (LAZY_SCENARIOS = {campaign.LAZY_SCENARIOS})")


def _scenario_axes(side: int) -> str:
    """Three scenario axes of ``side`` values each (``side``^3 distinct scenarios)."""
    values = {"design.c1bar": [round(2.0 + 0.01 * i, 4) for i in range(side)],
              "design.L_z_margin": [round(1.0 + 0.05 * i, 4) for i in range(side)],
              "initial.z0": [round(0.5 + 0.01 * i, 4) for i in range(side)]}
    return "".join(f'[[axis]]\nkey = "{k}"\nvalues = {v}\n' for k, v in values.items())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer, smaller cases")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--build", type=int, nargs="?", const=1_000_000, metavar="N",
                        help="time building the cases of a spec of N cases instead")
    add_arguments(parser)
    args = parser.parse_args()
    before, figures = earlier(args), {}
    if args.build:
        build(args.build)
        return
    print(f"# thermobeam campaign throughput; {os.cpu_count()} CPUs, load average "
          f"{os.getloadavg()[0]:.1f} at the start")
    print(f"{'campaign':44s} {'workers':>7s} {'cases':>5s} {'wall s':>7s} {'span s':>7s} "
          f"{'case s':>6s} {'cpu s':>6s} {'parallel':>8s} {'/min wall':>9s} {'/min span':>9s} "
          f"{'speed-up':>8s}")
    with tempfile.TemporaryDirectory(prefix="bench-campaign-") as tmp:
        for k, (label, text) in enumerate(campaigns(args.quick)):
            base = None
            for workers in args.workers:
                where = Path(tmp) / str(k)
                where.mkdir(exist_ok=True)
                r = run(text, workers, where)
                base = base or r["rate_span"]
                note = "" if r["done"] == r["cases"] else f"  ({r['cases'] - r['done']} not done)"
                print(f"{label:44s} {workers:7d} {r['cases']:5d} {r['wall']:7.1f} "
                      f"{r['span']:7.1f} {r['case']:6.2f} {r['cpu']:6.2f} {r['parallel']:8.2f} "
                      f"{r['rate_wall']:9.1f} {r['rate_span']:9.1f} "
                      f"{r['rate_span'] / base:7.2f}x{note}", flush=True)
                key = f"{label} workers {workers}"
                figures[key] = r
                b = before.get(key)
                if b:
                    print(f"{'  before':44s} {workers:7d} {b['cases']:5d} {b['wall']:7.1f} "
                          f"{b['span']:7.1f} {b['case']:6.2f} {b['cpu']:6.2f} "
                          f"{b['parallel']:8.2f} {b['rate_wall']:9.1f} {b['rate_span']:9.1f}")
                if k == 0 and workers == 2 and not args.quick:  # --quick: start-up dominates
                    met = r["rate_wall"] >= TARGET_SPECTRUM_PER_MIN
                    print(f"  target >= {TARGET_SPECTRUM_PER_MIN:.0f} spectrum cases per minute "
                          f"on 2 workers: {'met' if met else 'NOT met'}")
    print(f"# load average {os.getloadavg()[0]:.1f} at the end")
    save(args, figures)


if __name__ == "__main__":
    main()
