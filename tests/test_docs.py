"""The documentation states what the code does.

* docs/choices.md: the table "All defaults" lists every key of the config sections exactly once
  with the default of its dataclass (``thermobeam.model.blade``: BladeParameters, BladeScenario,
  OpenChoices; ``thermobeam.runs.scenario``: InitialData, DesignParameters, SimulationSettings) and
  the value of the ``paper`` preset; the defaults quoted in the table of open choices agree.
* No page says "next issue", "next session" or names an issue by number: the docs describe the
  code as it is.
(Every page is linked from the README: tests/test_self_contained.py.)
"""

from __future__ import annotations

import re
from dataclasses import MISSING, fields
from pathlib import Path

import numpy as np
import pytest

from thermobeam.model.blade import BladeParameters, BladeScenario, OpenChoices, StructuralDamping
from thermobeam.runs.scenario import (
    DesignParameters,
    InitialData,
    ModelSettings,
    SimulationSettings,
    load_preset,
)

ROOT = Path(__file__).resolve().parents[1]
CHOICES = ROOT / "docs" / "choices.md"
# [flow] has required keys (no defaults): docs/theory/flow.md documents it.
SECTIONS = {"blade": BladeParameters, "scenario": BladeScenario, "choices": OpenChoices,
            "damping": StructuralDamping, "initial": InitialData, "design": DesignParameters,
            "simulation": SimulationSettings, "model": ModelSettings}
CODE = re.compile(r"`([^`]+)`")


def literal(text: str):
    """A default as written in the docs: a Python literal, ``pi`` allowed."""
    return eval(text, {"__builtins__": {}, "pi": np.pi, "True": True, "False": False,
                       "None": None})


def same(a, b) -> bool:
    if isinstance(a, str) or isinstance(b, str) or a is None or b is None:
        return a == b and type(a) is type(b)
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    try:
        return bool(np.array_equal(np.asarray(a, dtype=float), np.asarray(b, dtype=float)))
    except (TypeError, ValueError):
        return a == b


def table(heading: str) -> list[list[str]]:
    """Rows (cells) of the first Markdown table after ``heading`` in docs/choices.md."""
    lines = CHOICES.read_text(encoding="utf-8").splitlines()
    start = next(i for i, line in enumerate(lines) if line.strip() == heading)
    rows, seen = [], False
    for line in lines[start + 1:]:
        if line.startswith("|"):
            seen = True
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if not set("".join(cells)) <= set("-: "):
                rows.append(cells)
        elif seen:
            break
    return rows[1:]  # without the header


def code_defaults() -> dict[str, object]:
    out = {}
    for section, cls in SECTIONS.items():
        for f in fields(cls):
            assert f.default is not MISSING, f"{cls.__name__}.{f.name} has no plain default"
            out[f"[{section}] {f.name}"] = f.default
    return out


def preset_values() -> dict[str, object]:
    sc = load_preset("paper")
    objects = {"blade": sc.blade.params, "scenario": sc.blade.scenario,
               "choices": sc.blade.choices, "damping": sc.blade.damping,
               "initial": sc.initial, "design": sc.design, "simulation": sc.simulation,
               "model": sc.model}
    return {f"[{section}] {f.name}": getattr(objects[section], f.name)
            for section, cls in SECTIONS.items() for f in fields(cls)}


@pytest.fixture(scope="module")
def documented() -> dict[str, str]:
    rows = table("## All defaults")
    keys = [CODE.fullmatch(r[0]).group(1) for r in rows]
    duplicates = sorted({k for k in keys if keys.count(k) > 1})
    assert not duplicates, f"docs/choices.md lists these keys twice: {duplicates}"
    return {k: CODE.fullmatch(r[1]).group(1) for k, r in zip(keys, rows, strict=True)}


def test_every_key_is_documented_once_and_nothing_else(documented):
    code = code_defaults()
    assert sorted(set(code) - set(documented)) == [], "keys missing from docs/choices.md"
    assert sorted(set(documented) - set(code)) == [], "docs/choices.md lists keys the code lacks"


def test_documented_defaults_are_the_dataclass_defaults(documented):
    code = code_defaults()
    wrong = [f"{k}: docs {v}, code {code[k]!r}" for k, v in documented.items()
             if not same(literal(v), code[k])]
    assert not wrong, "docs/choices.md, 'All defaults':\n" + "\n".join(wrong)


def test_documented_defaults_are_the_paper_preset(documented):
    preset = preset_values()
    wrong = [f"{k}: docs {v}, preset {preset[k]!r}" for k, v in documented.items()
             if not same(literal(v), preset[k])]
    assert not wrong, "docs/choices.md vs load_preset('paper'):\n" + "\n".join(wrong)


def test_the_table_of_open_choices_quotes_the_defaults():
    by_name: dict[str, list[object]] = {}
    for key, value in code_defaults().items():
        by_name.setdefault(key.split("] ", 1)[1], []).append(value)
    checked = 0
    for row in table("# Open choices and defaults"):
        names = CODE.findall(row[0].split("(")[0])
        if not names or not all(n in by_name and len(by_name[n]) == 1 for n in names):
            continue  # a derived quantity (J, Gamma, the eta scaling), not a key
        quoted = CODE.findall(row[1])
        assert len(quoted) >= len(names), f"docs/choices.md: the default of {names} is not quoted"
        for name, text in zip(names, quoted, strict=False):
            assert same(literal(text), by_name[name][0]), (
                f"docs/choices.md: {name} = {text}, the code's default is {by_name[name][0]!r}")
            checked += 1
    assert checked >= 14


STALE = re.compile(r"\bnext (?:issue|session)s?\b|\bissue \d+\b|\(issue\b", re.IGNORECASE)


def test_no_page_refers_to_the_development_history():
    pages = [*sorted((ROOT / "docs").rglob("*.md")), ROOT / "README.md"]
    bad = [f"{p.relative_to(ROOT)}:{i}: {line.strip()}" for p in pages
           for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
           if STALE.search(line)]
    assert not bad, "pages that describe the history instead of the code:\n" + "\n".join(bad)
