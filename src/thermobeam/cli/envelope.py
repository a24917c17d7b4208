"""``thermobeam envelope``: where a delay-robust design can exist, as a campaign, and its
figure."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from thermobeam._core.validation import count_type
from thermobeam.errors import ParameterError

if TYPE_CHECKING:
    pass


def run(args) -> int:
    import xarray as xr

    from thermobeam.campaigns.engine import load_spec, run_campaign
    from thermobeam.reports.plots import plot_envelope
    from thermobeam.robustness.diagnostic import check_envelope, envelope_grid

    figure = Path(args.figure)
    if figure.suffix != ".png":
        raise ParameterError("--figure", "must name a .png file", args.figure)
    if figure.exists() and not args.overwrite:
        raise ParameterError("--figure", "exists: pass --overwrite to replace it", args.figure)
    spec = load_spec(args.spec)
    check_envelope(spec.kind, [a.key for a in spec.axes], "spec")  # before any work
    summary = run_campaign(spec, args.store, workers=args.workers, progress=not args.quiet)
    with xr.open_zarr(args.store) as store:
        grid = envelope_grid(store).load()
    plot_envelope(grid, figure)
    print(f"{summary.done} of {summary.cases} points done ({summary.failed} failed); "
          f"wrote {figure}")
    return 0 if summary.failed == 0 and summary.pending == 0 else 1


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Add the ``envelope`` subcommand to the command line's subparsers ``sub``."""
    p = sub.add_parser("envelope", help="where a delay-robust design can exist: a campaign of "
                       "kind 'diagnostic' over the flow, the loss factor and mu, and its figure "
                       "(docs/real_blade.md)")
    p.add_argument("spec", help="campaign spec of kind 'diagnostic' with the axes scenario.k1 "
                   "(zipped with k2, Q1, Q2), damping.loss_factor and run.mu, e.g. "
                   "docs/real_blade/envelope.toml")
    p.add_argument("--store", required=True, help="the campaign's Zarr store (resumed if it "
                   "holds this spec's cases)")
    p.add_argument("--figure", required=True, help="the envelope figure (.png)")
    p.add_argument("--workers", type=count_type(1), default=None, help="local Dask workers")
    p.add_argument("--overwrite", action="store_true", help="replace an existing figure")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
    return p
