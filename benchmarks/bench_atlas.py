"""Wall time of ``thermobeam atlas`` on the paper's blade, against its targets (the default
atlas and ``--quick`` each within 2 minutes on 2 cores), and of its two costliest kernels.

Usage::

    python benchmarks/bench_atlas.py [--runs quick default] [--workers 2] [--parts]
    python benchmarks/bench_atlas.py --parts --runs     # the parts alone
    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_atlas.py --floor --runs  # its dense floor
    python benchmarks/bench_atlas.py ... --save now.json [--compare before.json]

Per run (``run_atlas`` into a fresh directory, the cluster's start-up included): the wall
time, the target, the longest task (loop and grid) and the sum of the tasks' times over the
wall time (the parallelism reached), and the peak resident memory of this process and of its
largest child (a Dask worker).  ``--parts``: on the nx = 160 loops, the time of one delay
margin from the loop transfer (``delay_margin_nyquist``, Schur form included) and of the
search of h* with the command held alone (``max_period``, rtol 0.02; the output feedback's
``max_control_only_period``) for the state and the output feedback, and of the state
feedback's delay cross-check (two simulations to t = 30, ``cross_check``).  ``--floor``: the
default atlas's tasks computed one after the other in this process (no Dask), with the CPU
time of every call on a matrix of order >= 200 of ``numpy.linalg.eigvals`` and ``eig``,
``scipy.linalg.schur``, ``expm`` and ``lu_factor``, and of the sampled loops' blockwise
exponentials (``block_exponential`` and ``square`` of ``numerics/exponential.py``: matrix
products), a call inside another counted as its part, told apart by their inputs' bytes and
options: the sum over the distinct ones is what these problems cost at this machine's LAPACK
and BLAS speed, printed against the target's 2 cores x 2 minutes.  With one BLAS thread
(set for the floor by threadpoolctl) LAPACK runs in the calling thread, whose CPU time is
measured.
Timings depend on the machine and its load (the load average is printed); nothing is
asserted.  ``--save`` writes the figures to a JSON file, ``--compare`` prints an earlier one's
(another commit's) beside them.
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
from pathlib import Path

from _figures import add_arguments, beside, blas_gflops, earlier, save

TARGETS_S = {"quick": 120.0, "default": 120.0}


def _atlas(run: str, workers: int, figures: dict, before: dict) -> None:
    from thermobeam.runs.scenario import load_preset
    from thermobeam.studies.atlas import AtlasSettings, run_atlas

    settings = AtlasSettings.quick_settings() if run == "quick" else AtlasSettings()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        atlas = run_atlas(load_preset("paper"), Path(tmp) / "atlas", settings, workers=workers)
        wall = time.perf_counter() - t0
    tasks = {(name, nx): s for name, e in atlas["loops"].items()
             for nx, s in zip(atlas["grids"], e["task_seconds"], strict=True)}
    (name, nx), longest = max(tasks.items(), key=lambda kv: kv[1])
    target = TARGETS_S[run]
    key = f"atlas {run} workers {workers}"
    figures[f"{key} wall_s"], figures[f"{key} tasks_s"] = wall, sum(tasks.values())
    print(f"atlas {run:7s} workers {workers}: {wall:7.1f} s{beside(before, key + ' wall_s', '.1f')}"
          f" (target {target:.0f} s: {'met' if wall <= target else 'NOT met'}); {len(tasks)} "
          f"tasks, {sum(tasks.values()):.0f} s in all{beside(before, key + ' tasks_s', '.0f')}, "
          f"longest {name} nx {nx} {longest:.1f} s; parallelism {sum(tasks.values()) / wall:.2f}")


def _parts(figures: dict, before: dict) -> None:
    from thermobeam.robustness.atlas_task import _initial, atlas_loop
    from thermobeam.robustness.margins import (
        cross_check,
        delay_implementation,
        delay_margin_nyquist,
        max_period,
    )
    from thermobeam.runs.scenario import load_preset

    sc = load_preset("paper")

    def timed(key: str, run, what):
        """``run()`` timed into ``figures[key]``, printed with ``what(result)``."""
        t0 = time.perf_counter()
        out = run()
        figures[key] = time.perf_counter() - t0
        print(f"{key}: {figures[key]:.1f} s{beside(before, key, '.1f')} ({what(out)})")
        return out

    for name in ("state-feedback", "output-feedback"):
        lp, _ = atlas_loop(sc, name, 160)
        states = lp.generator().shape[0]
        m = timed(f"delay_margin_nyquist {name} nx 160",
                  lambda lp=lp: delay_margin_nyquist(lp, "input", points=1500),
                  lambda m, n=states: f"{n} states, tau* {m.to_json()}")
        timed(f"max_period (command held) {name} nx 160",
              lambda lp=lp: max_period(lp, "control", rtol=0.02),
              lambda h: f"{len(h.rates)} periods tried, h* {h.value:.4g}")
        if name == "state-feedback":
            timed(f"cross_check input delay {name} nx 160",
                  lambda lp=lp, m=m: cross_check(
                      lp, lambda tau: delay_implementation("input", tau, 24), m.value,
                      _initial(lp), 30.0),
                  lambda c: f"two simulations to t = 30, rates {c.below_rate:.3f}, "
                            f"{c.above_rate:.3f}")


def _floor(figures: dict, before: dict) -> None:
    import hashlib
    from contextlib import ExitStack

    import numpy as np
    import scipy.linalg

    import thermobeam.robustness.loops as loops
    from thermobeam.robustness.atlas_task import DESIGNS, AtlasTaskSettings, grid_task, shared_loops
    from thermobeam.runs.scenario import load_preset

    stack = ExitStack()
    seen: dict[str, tuple[float, str]] = {}  # content -> (seconds of its first solve, task)
    state = {"all": 0.0, "inside": False, "task": "", "again in its task": 0,
             "again in another": 0}

    def timed(f, name):
        def call(*args, **kwargs):
            arrays = [a for a in args if isinstance(a, np.ndarray) and a.ndim == 2]
            if state["inside"] or not arrays or arrays[0].shape[0] < 200:
                return f(*args, **kwargs)  # a call inside a timed one is its part
            h = hashlib.blake2b(name.encode(), digest_size=16)
            for a in arrays:
                h.update(repr((a.shape, a.dtype.str)).encode())
                h.update(np.ascontiguousarray(a).view(np.uint8))
            h.update(repr([a for a in args if not isinstance(a, np.ndarray)]).encode())
            for k, v in sorted(kwargs.items()):
                if callable(v):  # a sort key: its code and the values it closes over
                    v = (v.__code__.co_code, [c.cell_contents for c in v.__closure__ or ()])
                h.update(repr((k, v)).encode())
            state["inside"] = True
            try:
                t0 = time.thread_time()  # CPU: one BLAS thread, the calling one
                out = f(*args, **kwargs)
                dt = time.thread_time() - t0
            finally:
                state["inside"] = False
            state["all"] += dt
            key = h.hexdigest()
            if key in seen:
                state["again in its task" if seen[key][1] == state["task"]
                      else "again in another"] += 1
            else:
                seen[key] = (dt, state["task"])
            return out

        return call

    patched = [(owner, name, getattr(owner, name))
               for owner, names in ((np.linalg, ("eigvals", "eig")),
                                    (scipy.linalg, ("schur", "expm", "lu_factor")),
                                    (loops, ("block_exponential", "square")))
               for name in names]
    from threadpoolctl import threadpool_limits

    try:
        # one BLAS thread, the calling one, so that its CPU time is the problems' whole cost
        stack.enter_context(threadpool_limits(1))
        gflops = blas_gflops()
        for owner, name, f in patched:
            setattr(owner, name, timed(f, name))
        sc, designs = load_preset("paper"), tuple(DESIGNS)
        shared, tasks = shared_loops(designs), 0.0
        for nx, checks in ((160, True), (120, False)):
            for name in designs:
                state["task"] = f"{name} nx {nx}"
                t0 = time.thread_time()
                grid_task(sc, name, nx, checks, AtlasTaskSettings(shared=name in shared))
                tasks += time.thread_time() - t0
                print(f"  {state['task']}: {time.thread_time() - t0:.1f} s of CPU")
    finally:
        stack.close()
        for owner, name, f in patched:
            setattr(owner, name, f)
    distinct = sum(dt for dt, _ in seen.values())
    print(f"this machine's phase: a 1000 x 1000 product at {gflops:.0f} GFlop/s on one thread")
    figures.update({"floor blas_gflops": gflops, "floor tasks_s": tasks,
                    "floor dense_s": state["all"], "floor distinct_s": distinct,
                    "floor distinct_problems": len(seen)})
    was = {key: beside(before, f"floor {key}_s", ".0f") for key in ("tasks", "dense", "distinct")}
    print(f"CPU of the tasks, one after the other: {tasks:.0f} s{was['tasks']}; in the dense "
          f"problems {state['all']:.0f} s{was['dense']}, in the distinct ones ({len(seen)}) "
          f"{distinct:.0f} s{was['distinct']}; repeated: {state['again in its task']} first "
          f"seen in the same task, {state['again in another']} first seen in another task")
    print(f"floor on 2 cores: {distinct / 2:.0f} s (target {TARGETS_S['default']:.0f} s: "
          f"{'below' if distinct / 2 <= TARGETS_S['default'] else 'ABOVE'} it)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", nargs="*", choices=tuple(TARGETS_S), default=["quick"],
                    help="the atlases to run (none: only --parts or --floor)")
    ap.add_argument("--workers", type=int, nargs="+", default=[2])
    ap.add_argument("--parts", action="store_true")
    ap.add_argument("--floor", action="store_true",
                    help="the default atlas's dense problems, timed in one process")
    add_arguments(ap)
    args = ap.parse_args()
    before, figures = earlier(args), {}
    print(f"load average at start: {os.getloadavg()[0]:.2f} ({os.cpu_count()} CPUs)")
    if args.parts:
        _parts(figures, before)
    if args.floor:
        _floor(figures, before)
    for run in args.runs:
        for w in args.workers:
            _atlas(run, w, figures, before)
    me = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    print(f"peak resident memory: this process {me:.0f} MB, largest child {kids:.0f} MB")
    save(args, figures)


if __name__ == "__main__":
    main()
