"""Provenance of the files thermobeam writes: what made them, from what, and when.

* :func:`global_attributes`: the CF-1.10 / ACDD-1.3 global attributes of a netCDF file
  (``Conventions``, ``title``, ``summary``, ``source``, ``references``) and its provenance:
  ``thermobeam_version`` and ``git_revision`` / ``git_status`` (:func:`git_revision`).
* :func:`scenario_configuration`: the full resolved scenario as the sections and keys a user
  could write in a TOML file (``docs/usage.md``); :func:`configuration_attributes` stores it
  as ``configuration_json`` (canonical JSON) with its ``configuration_sha256``.
* :func:`creation_attributes`: ``date_created`` (ISO 8601, UTC) and ``history`` (that time and
  the command line or API call, :func:`invocation`).  These two, listed in
  :data:`TIME_ATTRIBUTES`, are the only attributes that differ between two runs with the same
  inputs; everything else, data included, is identical (``tests/test_reproduce.py``).

The standard library only at import: the command line imports this before numpy.
"""

from __future__ import annotations

import hashlib
import json
import os
import shlex
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import fields
from datetime import UTC, datetime
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

from thermobeam import __version__
from thermobeam.io.records import jsonable
from thermobeam.model.system import CONSTANT_FIELDS, MATRIX_FIELDS

if TYPE_CHECKING:
    from thermobeam.runs.scenario import Scenario

CONVENTIONS = "CF-1.10, ACDD-1.3"
REFERENCES = ('C. Wang and J. Wang, "Output-Feedback Boundary Control of Thermally and '
              'Flow-Induced Vibrations in Slender Timoshenko Beams", arXiv:2503.21281')
#: Global attributes that record when a file was made: excluded when two runs are compared.
TIME_ATTRIBUTES = ("date_created", "history")
#: How long a git query may take before the revision is reported "unknown" (s).
GIT_TIMEOUT_S = 5.0

#: The package's directory (thermobeam/), where the git queries run.
_PACKAGE = Path(__file__).resolve().parents[1]

_INVOCATION: ContextVar[str | None] = ContextVar("thermobeam_invocation", default=None)


def source() -> str:
    """The ACDD/CF ``source``: ``"thermobeam <version>"``."""
    return f"thermobeam {__version__}"


def _git(*args: str) -> str | None:
    """``git args`` in the package's directory: its stdout, or None if git is missing, fails,
    or takes longer than :data:`GIT_TIMEOUT_S` (never prompts, never takes a lock)."""
    env = {**os.environ, "GIT_TERMINAL_PROMPT": "0", "GIT_OPTIONAL_LOCKS": "0"}
    try:
        done = subprocess.run(["git", *args], cwd=_PACKAGE, env=env,
                              stdin=subprocess.DEVNULL, capture_output=True, text=True,
                              timeout=GIT_TIMEOUT_S, check=False)
    except (OSError, subprocess.SubprocessError, ValueError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


@cache  # once per process: the source tree of a running interpreter does not move
def git_state() -> tuple[str, str]:
    """``(revision, status)`` of the git checkout the package is imported from: the commit
    ``git rev-parse HEAD`` and ``"clean"`` or ``"modified"`` (tracked files of the package
    differ from it); ``("unknown", "unknown")`` when the package is not a tracked file of a
    git checkout (an installed wheel, inside some other repository) or git is unavailable."""
    # The package's own files must be tracked: a site-packages inside another checkout
    # (a virtual environment in a repository) must not report that repository's commit.
    if _git("ls-files", "--error-unmatch", "--", "__init__.py") is None:
        return "unknown", "unknown"
    revision = _git("rev-parse", "--verify", "HEAD")
    if not revision:
        return "unknown", "unknown"
    changes = _git("status", "--porcelain", "--untracked-files=no", "--", ".")
    return revision, "unknown" if changes is None else ("modified" if changes else "clean")


def git_revision() -> str:
    """The commit the package's source is checked out at, or ``"unknown"``
    (:func:`git_state`)."""
    return git_state()[0]


@contextmanager
def invoked_as(command: str) -> Iterator[None]:
    """Record ``command`` as what writes the files made inside the block (their ``history``).

    The outermost one wins, so the command line's is kept through the API calls it makes.

    Parameters
    ----------
    command : str
        The command, e.g. ``"thermobeam reproduce --out DIR"``.

    Yields
    ------
    None
        Inside the block, :func:`invocation` returns ``command`` (unless an outer block set
        one).
    """
    token = _INVOCATION.set(command) if _INVOCATION.get() is None else None
    try:
        yield
    finally:
        if token is not None:
            _INVOCATION.reset(token)


def invocation(api: str) -> str:
    """What is writing the file.

    The command set by :func:`invoked_as`, else the ``thermobeam`` console script's command
    line, else the Python ``api`` call and the process it runs in.

    Parameters
    ----------
    api : str
        The Python API call that writes the file (e.g. a function's name), reported when
        there is neither a recorded command nor the console script.

    Returns
    -------
    str
        The command line or ``"<api> (Python API, in: <process>)"``.
    """
    given = _INVOCATION.get()
    if given is not None:
        return given
    argv = list(sys.argv) or [""]
    program = Path(argv[0]).name
    if program == "thermobeam":
        return shlex.join(["thermobeam", *argv[1:]])
    process = shlex.join([program or "python", *argv[1:]])
    if len(process) > 300:  # a test runner's argument list is not provenance
        process = process[:297] + "..."
    return f"{api} (Python API, in: {process})"


def utc_now() -> str:
    """The current time, ISO 8601 in UTC to the second: ``2026-12-15T20:33:07Z``."""
    return datetime.now(UTC).replace(microsecond=0).isoformat().replace("+00:00", "Z")


def creation_attributes(api: str, created: str | None = None) -> dict[str, str]:
    """``date_created`` (``created`` or now) and ``history`` (CF: ``"<time>: <command>"``).

    Parameters
    ----------
    api : str
        The Python API call that writes the file (:func:`invocation`).
    created : str, optional
        The creation time (ISO 8601); default now (:func:`utc_now`).

    Returns
    -------
    dict of str to str
        ``{"date_created": ..., "history": ...}``.
    """
    created = created or utc_now()
    return {"date_created": created, "history": f"{created}: {invocation(api)}"}


def global_attributes(title: str, summary: str) -> dict[str, str]:
    """The CF/ACDD global attributes and the code's provenance (no time attributes).

    Parameters
    ----------
    title : str
        The file's ``title``.
    summary : str
        The file's ``summary``.

    Returns
    -------
    dict of str to str
        ``Conventions``, ``title``, ``summary``, ``source``, ``references``,
        ``thermobeam_version``, ``git_revision`` and ``git_status``.
    """
    revision, status = git_state()
    return {"Conventions": CONVENTIONS, "title": title, "summary": summary,
            "source": source(), "references": REFERENCES, "thermobeam_version": __version__,
            "git_revision": revision, "git_status": status}


# --- the configuration ------------------------------------------------------------------------

def canonical_json(obj: Any) -> str:
    """``obj`` as canonical JSON text.

    Plain data (:func:`thermobeam.io.records.jsonable`), keys sorted, no whitespace, floats in
    their shortest round-trip form.

    Parameters
    ----------
    obj : Any
        What :func:`~thermobeam.io.records.jsonable` turns into plain data.

    Returns
    -------
    str
        The JSON text.
    """
    return json.dumps(jsonable(obj), sort_keys=True, separators=(",", ":"), ensure_ascii=False)


def sha256(text: str) -> str:
    """The SHA-256 hex digest of ``text`` (UTF-8).

    Parameters
    ----------
    text : str
        The text, encoded as UTF-8.

    Returns
    -------
    str
        The 64 hexadecimal digits.
    """
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _toml_value(value: Any) -> Any:
    """A scenario value as a user writes it in TOML: expressions as their text, other Python
    callables named (they cannot be written in a file), tuples as lists; None (TOML has no
    null: the key is left out) is dropped by the caller."""
    if isinstance(value, str):
        return value
    text = getattr(value, "source", None)
    if isinstance(text, str):  # an Expression
        return text
    if callable(value):
        return f"<python function {getattr(value, '__qualname__', type(value).__name__)}>"
    return jsonable(value)


def _section(part: Any) -> dict[str, Any]:
    return {f.name: _toml_value(getattr(part, f.name)) for f in fields(part)
            if getattr(part, f.name) is not None}


def scenario_configuration(scenario: Scenario) -> dict[str, Any]:
    """The full resolved ``scenario`` as a TOML file's top-level ``name`` and sections.

    Every key given (``None``, i.e. not set, left out): for the blade ``blade``, ``scenario``,
    ``choices``, for a general system ``system`` (constants, matrices and the coefficient
    functions' sources, :meth:`~thermobeam.model.system.MixedSystem.summary`), then ``initial``,
    ``design``, ``simulation`` (and ``model`` for the full plant).  Written back as TOML it
    loads (:func:`thermobeam.runs.scenario.load_config`) as the same scenario, except for Python
    callables, which are only named.

    Parameters
    ----------
    scenario : Scenario
        The scenario.

    Returns
    -------
    dict
        ``{"name": ..., section: {key: value}, ...}`` in TOML-writable values.
    """
    config: dict[str, Any] = {"name": scenario.name}
    if scenario.blade is not None:
        b = scenario.blade
        config.update(blade=_section(b.params), scenario=_section(b.scenario),
                      choices=_section(b.choices))
    else:
        info = scenario.system.summary()
        system = {k: _toml_value(info[k]) for k in (*CONSTANT_FIELDS, *MATRIX_FIELDS)}
        system.update({k: _toml_value(v) for k, v in info["functions"].items()})
        config["system"] = system
    config.update(initial=_section(scenario.initial), design=_section(scenario.design),
                  simulation=_section(scenario.simulation))
    if scenario.model.kind != "slender":  # a slender run's configuration is unchanged
        config["model"] = _section(scenario.model)
    return config


def configuration_attributes(scenario: Scenario) -> dict[str, str]:
    """``configuration_json`` (canonical JSON of :func:`scenario_configuration`) and
    ``configuration_sha256``, the SHA-256 of that text.

    Parameters
    ----------
    scenario : Scenario
        The scenario.

    Returns
    -------
    dict of str to str
        ``{"configuration_json": ..., "configuration_sha256": ...}``.
    """
    text = canonical_json(scenario_configuration(scenario))
    return {"configuration_json": text, "configuration_sha256": sha256(text)}
