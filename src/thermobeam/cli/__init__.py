"""The command line: one module per command, each turning its flags into a library call
(:mod:`.main` builds the parser and reports every failure in one line)."""

from thermobeam.cli.main import build_parser, main

__all__ = ["build_parser", "main"]
