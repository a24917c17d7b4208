"""The README's test suite against its target (2 minutes on 2 cores), with its slowest items.

    python benchmarks/bench_suite.py                  # runs python -m pytest -q once
    python benchmarks/bench_suite.py --save now.json  # keep the figures
    python benchmarks/bench_suite.py --compare before.json

Runs the test command of the README (``python -m pytest -q``, with pytest's cache off so that
the run leaves nothing behind and ``--durations=15``) in this checkout, in a fresh interpreter,
and prints its wall time, the CPU time of it and its children (user + system: the work the two
cores share), the number of tests and the 15 slowest items.  ``--compare`` prints an earlier
``--save`` (another commit) beside.  Nothing is asserted; the machine's load changes the
figures (2-5x when other jobs run).
"""

from __future__ import annotations

import argparse
import re
import resource
import subprocess
import sys
import time
from pathlib import Path

from _figures import add_arguments, earlier, save

TARGET_S = 120.0
ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(ap)
    args = ap.parse_args(argv)
    before = earlier(args)
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                          "--durations=15"], cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = usage.ru_utime + usage.ru_stime
    lines = out.stdout.splitlines()
    # pytest's summary: the last line of its own output that counts the tests
    summary = next((ln for ln in reversed(lines)
                    if re.search(r"\d+ (passed|failed|error)", ln) and " in " in ln), "")
    if not summary:
        print("warning: no test summary in pytest's output", file=sys.stderr)
    counts = {kind: int(n)
              for n, kind in re.findall(r"(\d+) (passed|failed|skipped|errors?)", summary)}
    slowest = [ln for ln in lines if re.match(r"\s*\d+\.\d+s (call|setup|teardown)", ln)]
    failures = [ln for ln in lines if ln.startswith(("FAILED ", "ERROR "))]
    figures = {"wall_s": wall, "cpu_s": cpu, **counts}
    print(f"exit status {out.returncode}; tests: "
          + ", ".join(f"{n} {k}" for k, n in counts.items()))
    for key, label in (("wall_s", "wall"), ("cpu_s", "CPU (user + system)")):
        was = f"  (before {before[key]:.0f} s)" if key in before else ""
        print(f"{label:22s} {figures[key]:7.1f} s{was}")
    print(f"target: wall <= {TARGET_S:.0f} s: {'met' if wall <= TARGET_S else 'NOT met'}")
    for ln in failures:
        print("  " + ln)
    if out.returncode and not failures:
        print(out.stdout[-3000:] + out.stderr[-3000:])
    print("slowest:")
    for ln in slowest:
        print("  " + ln.strip())
    save(args, figures)
    return out.returncode


if __name__ == "__main__":
    sys.exit(main())
