"""docs/tutorial.md runs as written (machine-checked documentation, like tests/test_readme.py).

The blocks are executed in document order in one temporary directory: a ```toml block whose
first line is ``# NAME`` is written to the file NAME; every line of a ```bash block must be a
``thermobeam ...`` command (``\\`` continuations joined, ``#`` comments dropped) and is run
through :func:`thermobeam.cli.main`, which must return 0; the ```python blocks run in one
shared namespace (later blocks use earlier names), and their asserts are the tutorial's own
checks (decay, convergence, the Python equivalent's fingerprint).  ```text blocks are not run.
"""

import re
import shlex
from pathlib import Path

import pytest

from thermobeam.cli import main

TUTORIAL = Path(__file__).parents[1] / "docs" / "tutorial.md"


def _blocks() -> list[tuple[str, str]]:
    return re.findall(r"```(\w+)\n(.*?)```", TUTORIAL.read_text(), flags=re.DOTALL)


def _commands(code: str) -> list[list[str]]:
    out = []
    for line in code.replace("\\\n", " ").splitlines():
        argv = shlex.split(line, comments=True)
        if not argv:
            continue
        assert argv[0] == "thermobeam", f"tutorial bash line is not a thermobeam command: {line}"
        out.append(argv[1:])
    return out


@pytest.mark.slow
def test_tutorial_runs_as_written(tmp_path, monkeypatch, capsys):
    blocks = _blocks()
    kinds = [kind for kind, _ in blocks]
    assert {"toml", "bash", "python"} <= set(kinds)
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for kind, code in blocks:
        if kind == "toml":
            name = code.splitlines()[0].lstrip("# ").strip()
            assert name.endswith(".toml"), "a toml block starts with '# NAME.toml'"
            (tmp_path / name).write_text(code)
        elif kind == "bash":
            for argv in _commands(code):
                rc = main(argv)
                captured = capsys.readouterr()
                assert rc == 0, f"thermobeam {' '.join(argv)} -> {rc}: {captured.err}"
        elif kind == "python":
            exec(compile(code, str(TUTORIAL), "exec"), namespace)
    for path in ("runs/open/results.nc", "runs/state-feedback/summary.json",
                 "runs/kernels/kernels_report.json", "runs/output-feedback/results.nc",
                 "runs/python/summary.json"):
        assert (tmp_path / path).exists(), path


def test_tutorial_text_matches_the_run(tmp_path, monkeypatch, capsys):
    """The numbers the tutorial's prose quotes for the open loop are the ones printed."""
    toml = next(code for kind, code in _blocks() if kind == "toml")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine.toml").write_text(toml)
    assert main(["spectrum", "--config", "mine.toml", "--nx", "16", "64", "--count", "1"]) == 0
    out = capsys.readouterr().out
    assert out.count("+0.586364") == 2 and "+0.586364" in TUTORIAL.read_text()
    assert main(["params", "--config", "mine.toml"]) == 0
    text = capsys.readouterr().out
    assert "X in R^2, d in R^1" in text and "  f22      0.2*exp(-(x - y))" in text
