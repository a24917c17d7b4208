"""Every public function of the library documents each of its parameters (numpydoc).

Read from the source with ``ast`` (nothing is imported): each public function and method (its
name, its class's and its module's without a leading underscore; the command line and the
example plants left out) must have a ``Parameters`` section naming every parameter of its
signature (``self``, ``cls`` and ``*args``/``**kwargs`` excepted; ``a, b : float`` names both).
A function without parameters needs none.
"""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "thermobeam"
SKIP = ("cli", "examples")


def _documented(doc: str) -> set[str]:
    """The names a numpydoc ``Parameters`` section lists."""
    lines = doc.splitlines()
    names: set[str] = set()
    for i, line in enumerate(lines[:-1]):
        if line.strip() == "Parameters" and set(lines[i + 1].strip()) == {"-"}:
            indent = len(line) - len(line.lstrip())
            rest = lines[i + 2:]
            for j, entry in enumerate(rest):
                if j + 1 < len(rest) and rest[j + 1].strip() and set(rest[j + 1].strip()) == {"-"}:
                    break  # the next section's title
                if entry.strip() and len(entry) - len(entry.lstrip()) == indent:
                    head = entry.split(" : ")[0].strip()
                    names.update(n.strip().lstrip("*") for n in head.split(","))
            break
    return names


def _parameters(fn: ast.FunctionDef) -> list[str]:
    a = fn.args
    names = [x.arg for x in (*a.posonlyargs, *a.args, *a.kwonlyargs)]
    return [n for n in names if n not in ("self", "cls")]


def public_functions():
    """``(module:qualname, missing parameters)`` of every public function."""
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).with_suffix("")
        if rel.parts[0] in SKIP or any(p.startswith("_") and p != "__init__" for p in rel.parts):
            continue
        module = ".".join(p for p in rel.parts if p != "__init__")
        tree = ast.parse(path.read_text(encoding="utf-8"))
        scopes = [("", tree.body)] + [(f"{n.name}.", n.body) for n in tree.body
                                      if isinstance(n, ast.ClassDef) and not n.name.startswith("_")]
        for prefix, body in scopes:
            for fn in body:
                if not isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
                    continue
                if fn.name.startswith("_") or any(
                        (isinstance(d, ast.Name) and d.id in ("property", "cached_property"))
                        or (isinstance(d, ast.Attribute) and d.attr in ("setter", "deleter"))
                        for d in fn.decorator_list):
                    continue
                params = _parameters(fn)
                missing = [p for p in params if p not in _documented(ast.get_docstring(fn) or "")]
                yield f"{module}:{prefix}{fn.name}", missing


def test_public_functions_document_their_parameters():
    missing = {name: params for name, params in public_functions() if params}
    assert not missing, "undocumented parameters (numpydoc Parameters): " + ", ".join(
        f"{n} {p}" for n, p in sorted(missing.items()))


def test_the_reader_sees_a_numpydoc_parameters_section():
    # the reader above against a docstring written here (its truth: the numpydoc format)
    doc = """Summary.

    Parameters
    ----------
    a, b : float
        Two numbers.
    *args
        More.
    key
        A name.

    Returns
    -------
    float
        A number.
    """
    assert _documented(inspect.cleandoc(doc)) == {"a", "b", "args", "key"}
    assert _documented("No sections.") == set()
