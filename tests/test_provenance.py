"""thermobeam.runs.provenance: the git revision (never failing, never hanging), the command recorded
in ``history``, the canonical configuration JSON and its hash.

Independent truths: ``git rev-parse HEAD`` run here in the package's directory, a git that is
missing, fails or hangs (simulated), the CF ``history`` form ``<ISO 8601 time>: <command>``,
and hashlib on the canonical text.
"""

from __future__ import annotations

import hashlib
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from thermobeam import __version__
from thermobeam.runs import provenance

PACKAGE = Path(provenance.__file__).resolve().parents[1]  # thermobeam/


@pytest.fixture
def fresh_git_state():
    provenance.git_state.cache_clear()
    yield
    provenance.git_state.cache_clear()


def test_git_revision_is_the_checkouts_commit_or_unknown(fresh_git_state):
    revision, status = provenance.git_state()
    tracked = shutil.which("git") and subprocess.run(
        ["git", "ls-files", "--error-unmatch", "__init__.py"], cwd=PACKAGE,
        capture_output=True, check=False).returncode == 0
    if not tracked:
        assert (revision, status) == ("unknown", "unknown")
        return
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=PACKAGE, capture_output=True,
                          text=True, check=True).stdout.strip()
    assert revision == head and re.fullmatch(r"[0-9a-f]{40}", revision)
    assert status in ("clean", "modified")
    assert provenance.git_revision() == head


@pytest.mark.parametrize("failure", [FileNotFoundError("no git"),
                                     subprocess.TimeoutExpired("git", 5.0),
                                     PermissionError("not executable")],
                         ids=["missing", "hangs", "not-executable"])
def test_git_revision_is_unknown_when_git_cannot_answer(fresh_git_state, monkeypatch, failure):
    calls = []

    def broken(*args, **kwargs):
        calls.append(kwargs)
        raise failure

    monkeypatch.setattr(subprocess, "run", broken)
    assert provenance.git_state() == ("unknown", "unknown")
    assert calls and all(kw["timeout"] == provenance.GIT_TIMEOUT_S for kw in calls)
    assert all(kw["stdin"] is subprocess.DEVNULL for kw in calls)  # never waits on input
    provenance.git_state()
    assert len(calls) == 1  # cached per process: git is asked once


def test_git_revision_is_unknown_outside_a_checkout(fresh_git_state, monkeypatch):
    monkeypatch.setattr(subprocess, "run", lambda *a, **k: subprocess.CompletedProcess(
        a, 128, "", "fatal: not a git repository"))
    assert provenance.git_state() == ("unknown", "unknown")


def test_history_names_the_command_line_or_the_api_call(monkeypatch):
    monkeypatch.setattr(sys, "argv", ["/venv/bin/thermobeam", "reproduce", "--out", "a b"])
    assert provenance.invocation("x.y") == "thermobeam reproduce --out 'a b'"
    monkeypatch.setattr(sys, "argv", ["script.py", "--flag"])
    assert provenance.invocation("x.y") == "x.y (Python API, in: script.py --flag)"
    # The outermost wins: the command line's survives the API calls it makes.
    with provenance.invoked_as("thermobeam simulate --out r"), provenance.invoked_as("inner"):
        assert provenance.invocation("x.y") == "thermobeam simulate --out r"
    assert provenance.invocation("x.y").startswith("x.y")  # reset after the block
    attrs = provenance.creation_attributes("x.y", created="2026-01-02T03:04:05Z")
    assert attrs == {"date_created": "2026-01-02T03:04:05Z",
                     "history": "2026-01-02T03:04:05Z: x.y (Python API, in: script.py --flag)"}
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", provenance.utc_now())


def test_global_attributes_follow_cf_and_acdd():
    attrs = provenance.global_attributes("a title", "a summary")
    assert attrs["Conventions"] == "CF-1.10, ACDD-1.3"
    assert attrs["source"] == f"thermobeam {__version__}"
    assert attrs["thermobeam_version"] == __version__
    assert "Wang" in attrs["references"] and "arXiv:2503.21281" in attrs["references"]
    assert not set(provenance.TIME_ATTRIBUTES) & set(attrs)


def test_canonical_json_is_sorted_compact_and_hashed():
    text = provenance.canonical_json({"b": (1.0, 0.1), "a": {"d": None, "c": "x"}})
    assert text == '{"a":{"c":"x","d":null},"b":[1.0,0.1]}'
    assert provenance.sha256(text) == hashlib.sha256(text.encode()).hexdigest()
