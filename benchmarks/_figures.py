"""``--save`` / ``--compare`` of the benchmarks: their figures as a JSON file, and an earlier
run's (another commit's) printed beside the new ones; and the timings they share (the fastest
of a few runs, the machine's BLAS rate).  Imported by the scripts of this directory (Python
puts a script's directory first on its path)."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The two options, on the benchmark's parser."""
    ap.add_argument("--save", type=Path, help="write the figures to this JSON file")
    ap.add_argument("--compare", type=Path, help="an earlier --save, printed beside")


def earlier(args: argparse.Namespace) -> dict:
    """The figures of ``--compare`` (empty without it)."""
    return json.loads(args.compare.read_text()) if args.compare else {}


def beside(before: dict, key: str, fmt: str) -> str:
    """``"  (before X)"`` for the earlier figure ``key``, formatted by ``fmt``; empty if the
    earlier run has none."""
    return f"  (before {before[key]:{fmt}})" if key in before else ""


def save(args: argparse.Namespace, figures: dict) -> None:
    """Write ``figures`` to ``--save``, if given."""
    if args.save:
        args.save.write_text(json.dumps(figures, indent=2) + "\n")


def fastest(f, repeats: int = 5) -> float:
    """The shortest of ``repeats`` wall times of ``f()`` (seconds)."""
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return min(times)


def blas_gflops() -> float:
    """This machine's BLAS rate at the moment, to compare its phases: a 1000 x 1000 product
    (GFlop/s, the fastest of 3, with this process's BLAS threads)."""
    import numpy as np

    Z = np.random.default_rng(0).standard_normal((1000, 1000))
    return 2.0 / fastest(lambda: Z @ Z, 3)
