"""The package's import structure: no cycles, and every import points down the packages.

The graph is read from the source with ``ast`` (every ``import`` and ``from ... import`` of a
thermobeam module, at module level or inside a function; imports under ``if TYPE_CHECKING:``
are annotations only and not counted), so a lazy import inside a function cannot hide a cycle.

The packages, lowest first, are ``LAYERS`` below (a module may import its own package and the
packages below it); README.md's "Layout" table lists the same packages in the same order
(checked here).  The facade ``thermobeam/__init__.py`` imports its public names lazily and is not
part of the graph.
"""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "thermobeam"
ROOT = "thermobeam"

LAYERS = [
    ("errors", {"errors"}),
    ("_core", {"_core"}),
    ("io", {"io"}),
    ("model", {"model"}),
    ("numerics", {"numerics"}),
    ("plant", {"plant"}),
    ("design", {"design"}),
    ("runs", {"runs"}),
    ("examples", {"examples"}),
    ("robustness", {"robustness"}),
    ("digital", {"digital"}),
    ("reports", {"reports"}),
    ("campaigns", {"campaigns"}),
    ("studies", {"studies"}),
    ("gym", {"gym"}),
    ("cli", {"cli", "__main__"}),
]

#: Known exceptions, each in a file its owner is changing; remove an entry when it is fixed
#: (the tests fail on a new exception and on an entry that no longer applies).
KNOWN_CYCLES: set[frozenset[str]] = set()
KNOWN_UPWARD: set[tuple[str, str]] = set()


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join([ROOT, *parts])


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST):
    """Import nodes outside ``if TYPE_CHECKING:`` blocks."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If) and _is_type_checking(node):
            stack.extend(node.orelse)
            continue
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        stack.extend(ast.iter_child_nodes(node))


def import_graph() -> dict[str, set[str]]:
    """``module -> modules of thermobeam it imports`` (the facade thermobeam itself left out)."""
    mods = modules()
    graph: dict[str, set[str]] = {}
    for name, path in mods.items():
        if name == ROOT:
            continue
        package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        targets: set[str] = set()
        for node in _imports(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                candidates = [a.name for a in node.names]
            else:
                base = package[:len(package) - node.level + 1] if node.level else []
                mod = ".".join(base + ([node.module] if node.module else []))
                # "from . import x": the submodule x if there is one, else the package
                candidates = [f"{mod}.{a.name}" for a in node.names if f"{mod}.{a.name}" in mods]
                if len(candidates) < len(node.names):
                    candidates.append(mod)
            for c in candidates:
                while c and c not in mods:  # "import thermobeam.design.kernels.x as y" etc.
                    c = c.rpartition(".")[0]
                if c and c != name and c != ROOT:
                    targets.add(c)
        graph[name] = targets
    return graph


def cycles(graph: dict[str, set[str]]) -> set[frozenset[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: set[frozenset[str]] = set()
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.add(frozenset(m.removeprefix(ROOT + ".") for m in comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def layer_of(module: str) -> int:
    short = module.removeprefix(ROOT + ".")
    top = short.split(".")[0]
    for rank, (_, members) in enumerate(LAYERS):
        if short in members or top in members:
            return rank
    raise AssertionError(f"{module} is in no layer of tests/test_structure.py: add it to LAYERS")


@pytest.fixture(scope="module")
def graph():
    return import_graph()


def test_the_graph_sees_lazy_imports(graph):
    # control imports the kernel solver inside design_state_feedback: still an edge
    assert "thermobeam.design.kernels" in graph["thermobeam.design.control"]
    assert "thermobeam.design.kernels.controller" in graph["thermobeam.design.kernels.power_series"]


def test_there_are_no_import_cycles(graph):
    found = cycles(graph)
    new = found - KNOWN_CYCLES
    assert not new, "import cycles: " + "; ".join(" <-> ".join(sorted(c)) for c in new)
    assert not KNOWN_CYCLES - found, "fixed, remove from KNOWN_CYCLES: " + str(KNOWN_CYCLES - found)


def test_every_module_is_in_a_layer(graph):
    for module in graph:
        layer_of(module)


def test_imports_point_down_the_layers(graph):
    upward = {(a.removeprefix(ROOT + "."), b.removeprefix(ROOT + "."))
              for a, targets in graph.items() for b in targets if layer_of(b) > layer_of(a)}
    new = upward - KNOWN_UPWARD
    def layer(m: str) -> str:
        return LAYERS[layer_of(f"{ROOT}.{m}")][0]

    assert not new, "imports against the layering (module -> higher layer): " + ", ".join(
        f"{a} -> {b} ({layer(a)} -> {layer(b)})" for a, b in sorted(new))
    assert not KNOWN_UPWARD - upward, "fixed, remove from KNOWN_UPWARD: " + str(
        KNOWN_UPWARD - upward)


def test_only_the_cli_and_the_campaigns_reach_the_top(graph):
    # nothing imports the command line; plotting only from the report layer up
    for module, targets in graph.items():
        if not module.startswith(("thermobeam.cli", "thermobeam.__main__")):
            assert not any(t.startswith("thermobeam.cli") for t in targets), (
                f"{module} imports the CLI")
        if "thermobeam.reports.plots" in targets:
            assert layer_of(module) >= layer_of("thermobeam.reports.plots"), (
                f"{module} imports plotting ({LAYERS[layer_of(module)][0]} layer)")


def test_nothing_in_the_library_imports_the_examples(graph):
    users = sorted(m for m, t in graph.items()
                   if any(x.startswith("thermobeam.examples") for x in t)
                   and not m.startswith("thermobeam.examples"))
    assert not users, f"library modules importing thermobeam.examples: {users}"


README = PACKAGE.parents[1] / "README.md"
#: Modules loose at the top of the package besides the facade (at most eight).
LOOSE_MAX = 8


def _tree_entries() -> list[str]:
    """The package's top level as README names it: ``pkg/`` for a subpackage, ``mod.py``."""
    out = []
    for p in sorted(PACKAGE.iterdir()):
        if p.is_dir() and (p / "__init__.py").exists():
            out.append(p.name + "/")
        elif p.suffix == ".py" and not p.name.startswith("__"):  # not the facade, __main__
            out.append(p.name)
    return out


def _readme_layout() -> list[str]:
    text = README.read_text(encoding="utf-8")
    section = text.split("## Layout", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("| `")]
    return [row.split("`")[1] for row in rows]


def test_the_readme_layout_table_lists_the_layers_in_order_and_matches_the_tree():
    listed = _readme_layout()
    order = [LAYERS[layer_of(f"{ROOT}.{e.removesuffix('/').removesuffix('.py')}")][0]
             for e in listed]
    assert order == sorted(order, key=[name for name, _ in LAYERS].index), (
        f"README's Layout table is not in the order of LAYERS: {listed}")
    assert sorted(listed) == sorted(_tree_entries()), (
        "README's Layout table and src/thermobeam/ differ: only in README "
        f"{sorted(set(listed) - set(_tree_entries()))}, only in the tree "
        f"{sorted(set(_tree_entries()) - set(listed))}")


def test_few_modules_are_loose_at_the_top_and_every_package_says_what_it_holds():
    loose = [e for e in _tree_entries() if e.endswith(".py")]
    assert len(loose) <= LOOSE_MAX, f"{len(loose)} modules loose at the top: {loose}"
    for entry in _tree_entries():
        if entry.endswith("/"):
            doc = ast.get_docstring(ast.parse((PACKAGE / entry / "__init__.py").read_text()))
            assert doc and len(doc) > 40, f"{entry}__init__.py: no docstring saying what it holds"


#: Third-party packages a library function may import where it uses them, and why: each is
#: slow to import or has an import-time effect that a module of thermobeam must not impose
#: on whoever imports it.
LAZY_THIRD_PARTY = {
    "matplotlib": "importing pyplot selects a backend (a process-wide effect); only to draw",
    "xarray": "a second of import (pandas) that a design or a simulation does not need",
    "zarr": "only to read or write a store",
    "dask": "the scheduler, only to run a campaign",
    "distributed": "the cluster, only to run a campaign",
    "control": "python-control, only to design (place, lqr, lqe)",
    "tqdm": "only to show a progress bar",
    "gymnasium": "an optional extra",
    "scipy.integrate": "a quarter of a second of import that only the ivp method needs",
}


def _function_imports(path: Path):
    """``(line, module)`` of every import inside a function body of ``path``: its top-level
    package, or the module itself where :data:`LAZY_THIRD_PARTY` names it."""
    tree = ast.parse(path.read_text(encoding="utf-8"))

    def named(module: str) -> str:
        return module if module in LAZY_THIRD_PARTY else module.split(".")[0]

    for fn in ast.walk(tree):
        if isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
            for node in ast.walk(fn):
                if isinstance(node, ast.Import):
                    yield from ((node.lineno, named(a.name)) for a in node.names)
                elif isinstance(node, ast.ImportFrom):
                    yield node.lineno, "thermobeam" if node.level else named(node.module)


def test_the_library_imports_at_module_level():
    # Outside the command line (whose commands import their library calls when they run, so
    # that the parser and the signal handlers come first) and the lazy facades, a module's
    # dependencies are its module-level imports: no thermobeam or standard-library import
    # inside a function, third-party ones only as LAZY_THIRD_PARTY allows.
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE)
        if rel.parts[0] == "cli" or path.name in ("__init__.py", "__main__.py"):
            continue
        for line, top in _function_imports(path):
            if top not in LAZY_THIRD_PARTY:
                found.append(f"{rel}:{line} imports {top} inside a function")
    assert not found, "\n".join(found)


def test_a_campaign_worker_imports_none_of_the_lazy_packages():
    # Truth: the modules of a fresh interpreter.  A Dask worker imports the case module when it
    # unpickles its first case; every package it would import for nothing costs each worker
    # (and each command-line process) that much time before its first case.
    import subprocess
    import sys

    lazy = sorted(LAZY_THIRD_PARTY) + ["pandas"]
    code = ("import sys, thermobeam.campaigns.cases, thermobeam.robustness.diagnostic\n"
            f"print(sorted(m for m in {lazy!r} if m in sys.modules))\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


# --- no process-wide side effects -----------------------------------------------------------------
def test_the_decimal_tables_leave_the_callers_context_alone():
    import decimal

    from thermobeam.design.kernels import resolvent, singular

    saved = decimal.getcontext().copy()
    try:
        decimal.getcontext().prec = 7
        decimal.getcontext().rounding = decimal.ROUND_DOWN
        # the cached functions themselves, bypassing their caches, so that their bodies run here
        fresh = singular.end_correction.__wrapped__()
        pinv = singular.muntz_pinv.__wrapped__()
        rule = resolvent._two_sided_rule.__wrapped__(3, (("lo", 0.0), ("lo", 1.0), ("hi", 1.5)))
        assert decimal.getcontext().prec == 7
        assert decimal.getcontext().rounding == decimal.ROUND_DOWN
    finally:
        decimal.setcontext(saved)
    # ... and their values do not depend on it (40 digits whatever the caller's precision)
    assert np.array_equal(fresh, singular.end_correction())
    assert np.array_equal(pinv, singular.muntz_pinv())
    assert np.array_equal(rule, resolvent._two_sided_rule(3, (("lo", 0.0), ("lo", 1.0),
                                                              ("hi", 1.5))))


def _writable(obj) -> list[str]:
    """Names of the writable arrays in obj (arrays, sparse matrices, containers)."""
    import scipy.sparse as sp

    out = []
    if isinstance(obj, np.ndarray):
        if obj.flags.writeable:
            out.append(f"array {obj.shape}")
    elif sp.issparse(obj):
        out += [f"sparse.{n}" for n in ("data", "indices", "indptr")
                if getattr(obj, n, None) is not None and getattr(obj, n).flags.writeable]
    elif isinstance(obj, dict | tuple | list) or hasattr(obj, "items"):
        items = obj.values() if hasattr(obj, "values") else obj
        for v in items:
            out += _writable(v)
    return out


def test_cached_tables_and_operators_are_read_only():
    from thermobeam.design.kernels import (
        characteristics,
        heat,
        quadrature,
        resolvent,
        singular,
        stencils,
    )

    cached = {
        "composite_weights (short)": stencils.composite_weights(3, 5),
        "composite_weights": stencils.composite_weights(30, 5),
        "omega_table": stencils.omega_table(5),
        "line_weights": stencils.line_weights(30, 5),
        "singular_row_weights": quadrature.singular_row_weights(30, 5),
        "short_interval_rules": quadrature._short_interval_rules(30, 5)[1:],
        "short_interval_gather": quadrature._short_interval_gather(30, 5),
        "diagonal_plan": characteristics.diagonal_plan(30, 5),
        "l_characteristic_operator": characteristics.l_characteristic_operator(30, 1.5, 5),
        "end_correction": singular.end_correction(),
        "interval_rules": resolvent._interval_rules(30, 5),
        "heat tables": heat._heat_tables(30, 1.0, 0.5, 5, 60, 240),
        "Filon tables": heat._filon_tables(30, 1.0, 5, 60),
    }
    bad = {name: w for name, obj in cached.items() if (w := _writable(obj))}
    assert not bad, f"cached objects with writable arrays: {bad}"
    with pytest.raises(ValueError):
        stencils.composite_weights(30, 5)[0] = 1.0
    with pytest.raises(TypeError):
        resolvent._interval_rules(30, 5)[1] = None


def test_grids_and_their_rules_are_read_only():
    from thermobeam.numerics.grid import make_grid

    for kind in ("chebyshev", "upwind"):
        g = make_grid(kind, 16)
        g.volterra_lower(lambda x, y: x + y)
        g.Q  # noqa: B018 (built and cached on first access for the upwind grid)
        arrays = [g.x, g.D_left, g.D_right, g.D, g.D2, g.w, g.Q, *g._rules.values()]
        bad = [w for a in arrays for w in _writable(a)]
        assert not bad, (kind, bad)
        with pytest.raises(ValueError):
            g.x[0] = 1.0


def test_solved_kernels_are_read_only():
    from thermobeam.design.kernels import inverse_kernels, solve_controller_kernels
    from thermobeam.examples import CONSTANT_K, constant_plant

    ck = solve_controller_kernels(constant_plant(), CONSTANT_K, nx=24, corner_levels=0)
    ik = inverse_kernels(ck)
    for obj in (ck, ik):
        bad = [name for name, value in vars(obj).items()
               if isinstance(value, np.ndarray) and value.flags.writeable]
        assert not bad, (type(obj).__name__, bad)


def test_plant_operators_are_read_only():
    from thermobeam.examples import generic_test_plant
    from thermobeam.numerics.grid import make_grid
    from thermobeam.plant.semidiscrete import SemiDiscretePlant

    for kind, nx in (("chebyshev", 8), ("upwind", 40)):
        plant = SemiDiscretePlant(generic_test_plant(), make_grid(kind, nx))
        arrays = [plant.B, plant.A, plant.E_xi, plant.E_eta, plant.E_u, plant.R_xi, plant.R_eta]
        if plant.is_sparse:
            arrays += [plant.A_sparse.local, plant.A_sparse.right, *plant.sparse_maps.values()]
        bad = [w for a in arrays for w in _writable(a)]
        assert not bad, (kind, bad)

