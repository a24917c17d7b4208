"""Command line: ``thermobeam params | simulate | spectrum | kernels | reproduce | atlas |
campaign``.

Every value is checked before any work: a bad flag, file or parameter is one line on stderr
naming it, exit status 2, never a traceback.  Output directories are checked first and written
as a whole (:mod:`thermobeam.io.output`): an existing non-empty ``--out`` needs ``--overwrite``.
SIGINT or SIGTERM end the process within 2 s with one line saying what was kept, exit status
130 or 143.  A blow-up saves the part of the run that was computed, marked incomplete.  Any other
failure is an internal error: one line, exit status 1, the traceback in a file it names.
"""

from __future__ import annotations

import argparse
import os
import shlex
import signal
import sys
import tempfile
import traceback
from pathlib import Path
from typing import TYPE_CHECKING

from thermobeam.errors import ThermobeamError
from thermobeam.io.output import interrupt_handling
from thermobeam.runs import provenance

if TYPE_CHECKING:
    pass

from thermobeam.cli import (
    atlas,
    campaign,
    envelope,
    gym_eval,
    kernels,
    params,
    reproduce,
    schedule,
    simulate,
    spectrum,
)
from thermobeam.cli._common import Parser

#: The subcommands, in the order of ``thermobeam --help``.
COMMANDS = (params, simulate, envelope, spectrum, kernels, schedule, reproduce, atlas, campaign,
            gym_eval)


def build_parser() -> argparse.ArgumentParser:
    """The command line's parser: one subcommand per module of :data:`COMMANDS`."""
    parser = Parser(prog="thermobeam", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


def _traceback_file(exc: BaseException) -> Path:
    """Write the traceback of an internal error to a file of its own; its path."""
    with tempfile.NamedTemporaryFile("w", prefix="thermobeam-traceback-", suffix=".txt",
                                     delete=False) as fh:
        fh.write("".join(traceback.format_exception(exc)))
    return Path(fh.name)


def main(argv: list[str] | None = None) -> int:
    """Run the command line; the exit status (0 ok, 1 internal error, 2 bad input or a failed
    run, 128 + signal number after SIGINT or SIGTERM)."""
    with interrupt_handling() as journal:
        def fail(message: str, status: int) -> int:
            print("; ".join([f"thermobeam: {message}", *journal]), file=sys.stderr)
            return status

        try:
            args = build_parser().parse_args(argv)
        except SystemExit as exc:  # a usage error (one line already printed) or --help
            return int(exc.code or 0)
        command = shlex.join(["thermobeam", *(argv if argv is not None else sys.argv[1:])])
        try:
            with provenance.invoked_as(command):  # the 'history' of every file written
                return args.func(args)
        except ThermobeamError as exc:
            return fail(f"error: {exc}", 2)
        except BrokenPipeError:  # the reader of stdout went away (``thermobeam ... | head``)
            # Point stdout at /dev/null so that the interpreter's final flush stays quiet.
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
            return 0
        except KeyboardInterrupt as exc:  # Interrupted (SIGINT, SIGTERM) or a plain Ctrl-C
            signum = getattr(exc, "signum", signal.SIGINT)
            return fail(f"interrupted ({signal.Signals(signum).name})"
                        + ("" if journal else "; nothing written"), 128 + signum)
        except Exception as exc:  # the one place that reports every failure
            try:
                path = _traceback_file(exc)
            except OSError:
                path = "nowhere (the temporary directory is not writable)"
            return fail(f"internal error: {type(exc).__name__}: {exc}; traceback written to "
                        f"{path}", 1)
