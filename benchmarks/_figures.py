"""``--save`` / ``--compare`` of the benchmarks: their figures as a JSON file, and an earlier
run's (another commit's) printed beside the new ones.  Imported by the scripts of this
directory (Python puts a script's directory first on its path)."""

from __future__ import annotations

import argparse
import json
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
