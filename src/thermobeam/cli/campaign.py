"""``thermobeam campaign``: run a campaign spec's cases into a Zarr store (rerun to resume), or
``--verify`` a store against its checksums (docs/campaigns.md)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from thermobeam._core.validation import count_type
from thermobeam.campaigns import DEFAULT_WORKERS
from thermobeam.errors import ParameterError
from thermobeam.io.output import interrupt_handling, on_watchdog

#: An argparse type: an integer >= 1.
_positive_int = count_type(1)


def _arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("spec", nargs="?", help="the campaign spec, a TOML file (docs/campaigns.md)")
    p.add_argument("--store", help="the Zarr store of the results (absent, empty, or this "
                                   "spec's store, which is verified and resumed); required "
                                   "with a spec")
    p.add_argument("--scheduler", help="address of a running Dask scheduler (tcp://HOST:PORT); "
                                       "default: a local cluster of --workers processes")
    p.add_argument("--workers", type=_positive_int,
                   help=f"worker processes of the local cluster (default {DEFAULT_WORKERS})")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the store as a whole (another spec's, or start this one over)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--verify", metavar="STORE",
                   help="instead of running a spec: check the campaign store STORE (or an "
                        "atlas's store.zarr, or the atlas's directory) chunk by chunk against "
                        "its checksums, computing nothing; exit status 0 if it is whole, 1 if "
                        "it is damaged (a rerun of its campaign recomputes what is damaged)")
    p.set_defaults(func=run)


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``campaign`` subcommand to the command line's ``subparsers``."""
    p = subparsers.add_parser(
        "campaign", help="run the cases of a campaign spec in parallel (Dask) into a Zarr store; "
                         "rerun to resume")
    _arguments(p)
    return p


def kept(store: str, what: str = "campaign store", cases: str = "cases") -> str:
    """What an interrupted campaign (or atlas: ``what``, ``cases`` its words) kept, for the
    command line's last line."""
    from thermobeam.campaigns.store import store_counts

    counts = store_counts(store)
    if counts is None:
        return f"nothing written to {store}"
    return (f"{what} {store} kept: {counts['done']} of {counts['cases']} {cases} done, "
            f"{counts['failed']} failed, {counts['pending']} pending (rerun the same command "
            "to resume)")


def _say(text: str) -> None:
    """A warning line of the command line."""
    print(f"thermobeam: warning: {text}", file=sys.stderr, flush=True)


def verify_command(path: str, key: str = "--verify") -> int:
    """``thermobeam campaign --verify STORE``: check a campaign store (an atlas's
    ``store.zarr`` is one) or an atlas's directory without computing anything (under the store's
    lock: not while a campaign writes it); print one line saying what was found; 0 if it is
    whole, 1 if it is damaged, ParameterError naming ``key`` if it is neither.

    Parameters
    ----------
    path
        The store (or the atlas's directory).
    key
        How errors name it.

    Returns
    -------
    int
        The exit status.
    """
    from thermobeam.campaigns.store import (
        is_campaign_store,
        read_attrs,
        store_lock,
        verify_store,
    )

    target = Path(path).expanduser()
    if not target.is_dir():
        raise ParameterError(key, "is not a directory (a Zarr store)", path)
    if not (target / ".zgroup").exists() and (target / "store.zarr" / ".zgroup").exists():
        target = target / "store.zarr"  # an atlas's output directory
    attrs = read_attrs(target)
    if is_campaign_store(target):
        with store_lock(target, key):
            check = verify_store(target, key=key)
        counts = check.counts()
        if check.ok:
            print(f"{path}: whole: {counts['done']} of {counts['cases']} cases done, "
                  f"{counts['failed']} failed, {counts['pending']} pending")
            return 0
        print(f"thermobeam: error: campaign store {path} is damaged: {check.describe()}; "
              "rerun its campaign to recompute them", file=sys.stderr)
        return 1
    if attrs is None and (target / ".zgroup").exists():
        raise ParameterError(key, f"is a Zarr store whose attributes cannot be read "
                             f"({target / '.zattrs'}): it cannot be verified", path)
    raise ParameterError(key, "is not a campaign store (nor an atlas's directory holding one): "
                         "there are no checksums to verify it against", path)


def run(args: argparse.Namespace) -> int:
    """``thermobeam campaign``: run the campaign, print its summary (JSON) and say how many
    cases failed or are left; 0 when the run ends (failed cases included), errors as
    ThermobeamError for the command line to report.  With ``--verify STORE``: check that
    store instead (:func:`verify_command`)."""
    if args.verify is not None:
        given = [flag for flag, v in (("a spec", args.spec), ("--store", args.store),
                                      ("--scheduler", args.scheduler),
                                      ("--workers", args.workers),
                                      ("--overwrite", args.overwrite or None)) if v is not None]
        if given:
            raise ParameterError("--verify", f"checks a store on its own: not with {given[0]}",
                                 args.verify)
        return verify_command(args.verify)
    if args.spec is None:
        raise ParameterError("spec", "is required: the campaign spec, a TOML file (or "
                             "--verify STORE to check a store)")
    if args.store is None:
        raise ParameterError("--store", "is required: the Zarr store of the results")
    from thermobeam.campaigns.engine import ArgumentNames, run_campaign

    flags = ArgumentNames("--store", "--scheduler", "--workers")
    with interrupt_handling() as journal, on_watchdog(lambda: kept(args.store)):
        start = len(journal)
        try:
            summary = run_campaign(args.spec, args.store, scheduler=args.scheduler,
                                   workers=args.workers, overwrite=args.overwrite,
                                   progress=not args.quiet, names=flags, warn=_say)
        except BaseException as exc:
            del journal[start:]  # the new store's publication is not what counts here
            if isinstance(exc, KeyboardInterrupt):
                journal.append(kept(args.store))
            raise
        del journal[start:]
    print(json.dumps(summary.to_dict(), indent=2))
    if summary.failed:
        print(f"thermobeam: warning: {summary.failed} of {summary.cases} cases failed (their "
              f"messages: variable 'error' of {summary.store})", file=sys.stderr)
    if summary.pending:
        print(f"thermobeam: warning: {summary.pending} cases were not computed (the scheduler "
              "or its workers went away); rerun the same command to resume", file=sys.stderr)
    return 0
