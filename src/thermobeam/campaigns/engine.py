"""Campaigns: many cases of one scenario, run in parallel on Dask, written to one Zarr store.

``thermobeam campaign SPEC.toml --store DIR [--scheduler ADDRESS] [--workers N] [--overwrite]``
(``docs/campaigns.md``).  A spec (:func:`load_spec`) names a base scenario (``[base]``, a
``--config`` document), what to run (``[run]``: the kind of case, the loop, perturbation keys;
``[measurement]``) and the axes along which cases differ (``[[axis]]``: a dotted key and its
``values``, ``scale`` factors of the base value, or ``random`` draws); the axes form their
product (an axis with ``zip = true`` varies together with the one before it).

:func:`run_campaign` validates everything before any work (the spec, the store under its lock,
every case's scenario and design assumptions, a resumed store's checksums, the free disk space,
the scheduler; above :data:`LAZY_SCENARIOS` distinct scenarios, each axis value alone, and
each case's scenario is built where it runs: :func:`build_cases`), then evaluates the cases
that are not done yet (:mod:`thermobeam.campaigns.cases`) on a Dask cluster (a local one of
``workers`` processes, or the ``scheduler`` given) and writes each case's results into the store as
it finishes (:mod:`thermobeam.campaigns.store`). Rerunning the same spec on the same store resumes:
cases already done are not recomputed; failed, interrupted, killed and damaged ones are.
``thermobeam campaign --verify STORE`` checks a store without computing
(:func:`thermobeam.cli.campaign.verify_command`).

Cases with the same loop design (the same system, grid and design parameters) form a group:
its design is computed once (one Dask task) and handed to the group's cases, and each worker
keeps the designs and design parts (controller kernels and their integrals on the grid,
observers) it has by content key, so a change of c1bar reuses the kernels.  Cases are
submitted grouped by design.
"""

from __future__ import annotations

import difflib
import itertools
import json
import logging
import math
import multiprocessing
import os
import signal
import socket
import sys
import time
import tomllib
import warnings
from collections import Counter
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import ExitStack, contextmanager, suppress
from dataclasses import dataclass, fields
from datetime import date, datetime
from datetime import time as clock_time
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any, get_type_hints

import numpy as np

from thermobeam import __version__
from thermobeam._core import validation as check
from thermobeam.campaigns import DEFAULT_WORKERS
from thermobeam.campaigns.cases import (
    KINDS,
    RUN_KEYS,
    Case,
    CaseResult,
    RunSettings,
    _process,
    _spec_keys,
    describe,
    design_task,
    evaluate_case,
    make_case,
    run_setting_default,
    run_setting_is_integer,
    run_setting_is_real,
    run_settings,
)
from thermobeam.campaigns.store import (
    FORMAT,
    FORMAT_ATTRIBUTE,
    IDENTITY_ATTRIBUTE,
    CampaignStore,
    Row,
    StoreLayout,
    Variable,
    check_disk_space,
    inspect_store,
    layout_bytes,
    store_lock,
)
from thermobeam.errors import ConfigError, ParameterError, ThermobeamError, excerpt
from thermobeam.io.output import on_watchdog, pause_point, prepare_output
from thermobeam.io.records import Record
from thermobeam.model.blade import BladeParameters, BladeScenario, OpenChoices, StructuralDamping
from thermobeam.model.system import CONSTANT_FIELDS
from thermobeam.runs import provenance
from thermobeam.runs.scenario import (
    SYSTEM_KEYS,
    DesignParameters,
    InitialData,
    SimulationSettings,
    read_text_file,
    scenario_from_document,
)

if TYPE_CHECKING:  # the model is imported where it is used: the command line starts light
    from thermobeam.campaigns.cases import Case, CaseKind, CaseResult, RunSettings, SharedDesign
    from thermobeam.runs.scenario import Scenario

#: The sections of a blade preset (refused with a [system]).
BLADE_SECTIONS = ("blade", "scenario", "choices", "damping")
AXIS_KEYS = ("key", "values", "scale", "random", "zip")
MODES = ("values", "scale", "random")
DISTRIBUTIONS = {"uniform": ("low", "high"), "loguniform": ("low", "high"),
                 "normal": ("mean", "std")}
#: Most cases of one campaign (the store preallocates every variable for every case).
MAX_CASES = 1_000_000
#: The environment of the local cluster's worker processes, set before they start: one
#: BLAS/OpenMP thread each (the workers are the parallelism, and the spectra of the blade's
#: closed loops vary with the BLAS thread count, thermobeam.runs.run), and glibc's malloc keeping
#: freed memory below 1 GiB for reuse.  (Dask's default MALLOC_TRIM_THRESHOLD_ = 65536 alone
#: turns every large numpy temporary into fresh pages: measured, 15 state-feedback designs of
#: the blade at nx = 96 took 6.1 s instead of 2.4 s, half of it page faults.)
WORKER_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
              "MALLOC_TRIM_THRESHOLD_": str(1 << 30), "MALLOC_MMAP_THRESHOLD_": str(32 << 20)}


@contextmanager
def preserved_environment(keys) -> Iterator[None]:
    """Restore this process's values of the environment variables ``keys`` on exit: the
    nanny writes the workers' settings (:data:`WORKER_ENV`) into its parent's environment,
    and a later subprocess of the caller would inherit one BLAS thread (and round
    differently).

    Parameters
    ----------
    keys : iterable of str
        The names of the environment variables; one unset on entry is unset again on exit.

    Yields
    ------
    None
    """
    saved = {k: os.environ.get(k) for k in keys}
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


#: Finished cases are written at most this often (s), and waited for at this interval while
#: some are not written yet.
WRITE_INTERVAL_S = 0.5
POLL_S = 0.02
#: Seconds to connect to a scheduler, and to wait for its first worker.
CONNECT_TIMEOUT_S = 10.0
WORKER_WAIT_S = 30.0


# --- the spec ---------------------------------------------------------------------------------

def scenario_sections() -> dict[str, type]:
    """The scenario sections an axis key may name, by their dataclass."""
    return {"blade": BladeParameters, "scenario": BladeScenario, "choices": OpenChoices,
            "damping": StructuralDamping, "initial": InitialData, "design": DesignParameters,
            "simulation": SimulationSettings}


def run_tables() -> tuple[str, ...]:
    """The spec's tables of run settings (``run``, ``measurement``): the namespaces of
    :data:`thermobeam.campaigns.cases.RUN_KEYS`."""
    return tuple(sorted({key.partition(".")[0] for key in RUN_KEYS}))


@dataclass(frozen=True)
class RandomDraw:
    """``n`` draws of ``numpy.random.default_rng(seed)``: ``uniform(low, high, n)``,
    ``normal(mean, std, n)`` or ``exp(uniform(log(low), log(high), n))`` (loguniform)."""

    distribution: str
    n: int
    seed: int
    low: float | None = None
    high: float | None = None
    mean: float | None = None
    std: float | None = None

    def draw(self) -> tuple[float, ...]:
        rng = np.random.default_rng(self.seed)
        if self.distribution == "uniform":
            v = rng.uniform(self.low, self.high, self.n)
        elif self.distribution == "normal":
            v = rng.normal(self.mean, self.std, self.n)
        else:
            v = np.exp(rng.uniform(np.log(self.low), np.log(self.high), self.n))
        return tuple(float(x) for x in v)


@dataclass(frozen=True)
class Axis:
    """One ``[[axis]]`` of a spec: its ``position`` (``axis[i]``), dotted ``key``, how its
    values were given (``mode``: values, scale or random), the values themselves (plain data:
    numbers, strings, booleans, lists), whether it is zipped with the axis before it, and the
    scale factors or random draw it was given."""

    position: int
    key: str
    mode: str
    values: tuple
    zip: bool = False
    factors: tuple[float, ...] | None = None
    random: RandomDraw | None = None

    @property
    def label(self) -> str:
        return f"axis[{self.position}]"


@dataclass(frozen=True, eq=False)
class CampaignSpec:
    """A validated campaign spec: where it came from (``source``), its ``text`` and the
    SHA-256 of the text; ``content_sha256``, the SHA-256 of its content (canonical JSON of
    the parsed TOML: comments and layout do not count), which identifies its store; its
    ``name``, ``kind``, base document (``base_json``, canonical JSON) and base scenario, the
    ``[run]``/``[measurement]`` values given (``run``: spec key -> value) and its axes."""

    source: str
    text: str
    sha256: str
    content_sha256: str
    name: str
    kind: str
    base_json: str
    base: Scenario
    run: tuple[tuple[str, Any], ...]
    axes: tuple[Axis, ...]

    def base_document(self) -> dict[str, Any]:
        """A fresh copy of the ``[base]`` document."""
        return json.loads(self.base_json)

    @property
    def factors(self) -> list[list[Axis]]:
        """The axes grouped into the factors of the product (zipped axes together)."""
        out: list[list[Axis]] = []
        for axis in self.axes:
            if axis.zip:
                out[-1].append(axis)
            else:
                out.append([axis])
        return out

    @property
    def n_cases(self) -> int:
        return int(np.prod([len(f[0].values) for f in self.factors], dtype=np.int64))

    def points(self) -> list[tuple[tuple[str, Any], ...]]:
        """Every case as ``((axis key, value), ...)`` in axis order: the product of the
        factors, the first one outermost (it varies slowest), like nested loops."""
        factors = self.factors
        out = []
        for combo in itertools.product(*(range(len(f[0].values)) for f in factors)):
            point: dict[str, Any] = {}
            for k, factor in zip(combo, factors, strict=True):
                for axis in factor:
                    point[axis.key] = axis.values[k]
            out.append(tuple((a.key, point[a.key]) for a in self.axes))
        return out


def _hint(word: str, options: Sequence[str]) -> str:
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=0.5)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _table_key(spec_key: str) -> str:
    """``run.sample_period`` as the user wrote it: ``[run] sample_period``."""
    table, _, name = spec_key.partition(".")
    return f"[{table}] {name}"


def _no_dates(value: Any, where: str, source: str) -> None:
    """TOML dates and times have no place in a spec (and no canonical JSON form)."""
    if isinstance(value, (datetime, date, clock_time)):
        raise ConfigError(f"{source}: {where} is a date/time; numbers, strings, booleans and "
                          "lists are expected")
    if isinstance(value, dict):
        for k, v in value.items():
            _no_dates(v, f"{where}.{k}" if where else k, source)
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _no_dates(v, f"{where}[{i}]", source)


@contextmanager
def _base_keys(source: str) -> Iterator[None]:
    """Name a [base] error by the key as written in the spec (``[base.design] c1bar``) and
    the spec (``source [base]: ...``)."""
    try:
        yield
    except ParameterError as exc:
        section, close, rest = exc.parameter.partition("] ")
        if exc.parameter.startswith("[") and close:
            raise ParameterError(f"[base.{section[1:]}] {rest}", exc.condition,
                                 exc.value) from None
        raise
    except ConfigError as exc:
        if str(exc).startswith(source):
            raise
        raise ConfigError(f"{source} [base]: {exc}") from None


def _numeric(value: Any) -> np.ndarray | None:
    """``value`` as a float array if it is a real number or an array of them, else None."""
    if value is None or isinstance(value, (bool, np.bool_, str, bytes)) or callable(value):
        return None
    try:
        a = np.asarray(value)
    except (TypeError, ValueError):
        return None
    if a.dtype.kind not in "iuf" or not np.all(np.isfinite(a)):
        return None
    return a


def _scaled(label: str, target: _Target, factors: Sequence[float]) -> tuple:
    """The base value times each factor: an integer key stays integral (refused otherwise),
    an array is scaled entry by entry (as nested lists)."""
    a = _numeric(target.base)
    if a is None:
        raise ParameterError(f"{label}.scale", f"needs a number (or numbers) as the base value "
                             f"of {target.key} to scale; the base has {excerpt(target.base)} "
                             "(give values instead)")
    if a.ndim == 0 and not target.integer:  # one number: all factors at once
        return tuple((float(a) * np.asarray(factors, dtype=float)).tolist())
    out = []
    for j, f in enumerate(factors):
        v = a.astype(float) * f
        if target.integer:
            if not np.all(np.abs(v - np.round(v)) <= 1e-12 * np.maximum(1.0, np.abs(v))):
                raise ParameterError(f"{label}.scale[{j}]", f"gives {v.tolist()} for "
                                     f"{target.key}, which takes an integer", f)
            v = np.round(v).astype(int)
        out.append(v.tolist())
    return tuple(out)


def _random(label: str, spec: Any, source: str) -> RandomDraw:
    """The ``random = {...}`` table of ``label``, checked."""
    where = f"{label}.random"
    if not isinstance(spec, dict):
        raise ConfigError(f"{source}: {where} must be a table {{ distribution = ..., n = ..., "
                          "seed = ..., ... }}")
    dist = spec.get("distribution")
    if dist not in DISTRIBUTIONS:
        raise ParameterError(f"{where}.distribution", f"must be one of {sorted(DISTRIBUTIONS)}",
                             dist)
    allowed = ("distribution", "n", "seed", *DISTRIBUTIONS[dist])
    for k in spec:
        if k not in allowed:
            raise ConfigError(f"{source}: {where}: unknown key '{k}' for distribution '{dist}'"
                              + _hint(k, allowed) + f"; valid keys: {list(allowed)}")
    for k in allowed:
        if k not in spec:
            raise ParameterError(f"{where}.{k}", f"is required (distribution '{dist}' takes "
                                 f"{', '.join(allowed[1:])})")
    n = check.integer(f"{where}.n", spec["n"], minimum=1, maximum=MAX_CASES)
    seed = check.integer(f"{where}.seed", spec["seed"], minimum=0)
    if dist == "normal":
        return RandomDraw(dist, n, seed, mean=check.real(f"{where}.mean", spec["mean"]),
                          std=check.real(f"{where}.std", spec["std"], nonnegative=True))
    low = check.real(f"{where}.low", spec["low"], positive=dist == "loguniform")
    high = check.real(f"{where}.high", spec["high"])
    if not high > low:
        raise ParameterError(f"{where}.high", f"must be > low = {low:g}", spec["high"])
    return RandomDraw(dist, n, seed, low=low, high=high)


@dataclass(frozen=True)
class _Target:
    """What an axis key names: the ``key``, its ``base`` value, whether it takes one real
    number (``real``: a random axis may draw it) and whether it takes integers."""

    key: str
    base: Any
    real: bool
    integer: bool


def _axis_base(label: str, key: str, base: Scenario, run: Mapping[str, Any], kind: CaseKind,
               source: str) -> _Target:
    """What the axis key ``key`` names: a scenario key (``design.c1bar``, ``system.eps1`` for
    a [system] base) or a run setting the kind reads; anything else is a ConfigError naming
    ``label.key`` with the closest valid name."""
    sections, tables = scenario_sections(), run_tables()
    section, dot, name = key.partition(".")
    where = f"{source}: {label}.key"
    general = base.blade is None
    if section in sections or section == "system":
        if section == "system" and not general:
            raise ConfigError(f"{where}: '{key}' needs a [base.system]; the base is a preset "
                              "(use its sections: blade., scenario., choices., ...)")
        if section in BLADE_SECTIONS and general:
            raise ConfigError(f"{where}: '{key}' needs a blade base (a preset); the base is a "
                              "[system] (use system.<name>)")
        valid = (list(SYSTEM_KEYS) if section == "system"
                 else [f.name for f in fields(sections[section])])
        if name not in valid:
            raise ConfigError(f"{where}: unknown key '{name}' in [{section}]"
                              + _hint(name, valid) + f"; valid keys: {valid}")
        if section == "system":
            return _Target(key, getattr(base.system, name), name in CONSTANT_FIELDS, False)
        owner = (getattr(base.blade, {"blade": "params"}.get(section, section))
                 if section in BLADE_SECTIONS else getattr(base, section))
        hint = get_type_hints(sections[section])[name]
        return _Target(key, getattr(owner, name), hint is float, hint is int)
    if section in tables:
        if key not in RUN_KEYS:
            names = [k for k in RUN_KEYS if k.startswith(section + ".")]
            raise ConfigError(f"{where}: unknown key '{name}' in [{section}]"
                              + _hint(key, names) + f"; valid keys: {names}")
        if RUN_KEYS[key] not in {"loop", *kind.uses}:
            raise ConfigError(f"{where}: '{key}' is not read by kind '{kind.name}'")
        return _Target(key, run.get(key, run_setting_default(key)), run_setting_is_real(key),
                       run_setting_is_integer(key))
    namespaces = sorted([*sections, "system", *tables])
    raise ConfigError(f"{where}: '{key}' names no setting"
                      + ("" if dot else " (a key is <section>.<name>, e.g. design.c1bar)")
                      + _hint(section, namespaces) + f"; sections: {namespaces}")


def _axis_head(position: int, table: Any, base: Scenario, run: Mapping[str, Any],
               kind: CaseKind, source: str) -> tuple[_Target, str, int]:
    """The cheap checks of one ``[[axis]]`` table, made for every axis before any is expanded
    (a wrong key in the last axis is refused before a million values of the first are):
    its keys, its ``key`` and what it names, its one mode; returns (what the key names, the
    mode, the number of values)."""
    label = f"axis[{position}]"
    if not isinstance(table, dict):
        raise ConfigError(f"{source}: {label} must be a table ([[axis]] key = ..., values = ...)")
    for k in table:
        if k not in AXIS_KEYS:
            raise ConfigError(f"{source}: {label}: unknown key '{k}'" + _hint(k, AXIS_KEYS)
                              + f"; valid keys: {list(AXIS_KEYS)}")
    key = table.get("key")
    if not isinstance(key, str):
        raise ParameterError(f"{label}.key", "is required: a dotted key such as "
                             "'design.c1bar' (a string)", key)
    target = _axis_base(label, key, base, run, kind, source)
    given = [m for m in MODES if m in table]
    if len(given) != 1:
        raise ParameterError(label, f"needs exactly one of {', '.join(MODES)} (has "
                             f"{', '.join(given) or 'none'})")
    mode = given[0]
    spec = table[mode]
    if mode == "random":
        count = spec.get("n") if isinstance(spec, dict) else None  # checked by _random
        ok = isinstance(count, int) and 0 < count <= MAX_CASES
        return target, mode, count if ok else 1
    if not isinstance(spec, list) or not spec:
        raise ParameterError(f"{label}.{mode}", "must be a non-empty list", spec)
    if len(spec) > MAX_CASES:
        raise ParameterError(f"{label}.{mode}", f"has {len(spec)} entries (at most {MAX_CASES})")
    return target, mode, len(spec)


def _factors(label: str, spec: list) -> tuple[float, ...]:
    """The ``scale`` factors, checked as one array (each entry on its own only to name the
    one at fault)."""
    try:
        a = np.asarray(spec, dtype=float)
        good = (a.ndim == 1 and np.all(np.isfinite(a))
                and not any(isinstance(f, (bool, str)) for f in spec))
    except (TypeError, ValueError):
        good = False
    if not good:
        for j, f in enumerate(spec):
            check.real(f"{label}.scale[{j}]", f)
    return tuple(a.tolist())


def _axis(position: int, table: Mapping[str, Any], target: _Target, mode: str,
          source: str) -> Axis:
    """One ``[[axis]]`` table (its head checked by :func:`_axis_head`), expanded."""
    label = f"axis[{position}]"
    key = target.key
    zipped = check.boolean(f"{label}.zip", table.get("zip", False))
    spec = table[mode]
    if mode == "random":
        if not target.real:
            raise ParameterError(f"{label}.random", f"draws real numbers; {key} is not one "
                                 "real number (give values or scale)")
        draw = _random(label, spec, source)
        return Axis(position, key, mode, draw.draw(), zipped, random=draw)
    if mode == "values":
        return Axis(position, key, mode, tuple(spec), zipped)
    factors = _factors(label, spec)
    return Axis(position, key, mode, _scaled(label, target, factors), zipped, factors=factors)


def parse_spec(text: str, source: str = "<spec>") -> CampaignSpec:
    """The :class:`CampaignSpec` of the TOML ``text`` (``docs/campaigns.md``), checked: an
    error names the key as written (``axis[2].scale``, ``[run] kind``, ``[base.design]
    c1bar``) and, for an unknown key, the closest valid one.  ``source`` names the spec in
    errors (its path).

    Parameters
    ----------
    text : str
        The spec's TOML text; recorded in the store with its SHA-256.
    source : str
        Names the spec in errors, and its stem is the campaign's name when the spec has no
        ``name`` (default ``"<spec>"``).

    Returns
    -------
    CampaignSpec
        The checked spec (:func:`spec_from_document`).

    Raises
    ------
    ConfigError
        When ``text`` is not valid TOML, holds a date or time, or has an unknown or
        malformed table or key.
    ParameterError
        Naming the key of a value that is refused.
    """
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"campaign spec '{source}' is not valid TOML: {exc}") from None
    _no_dates(doc, "", source)
    return spec_from_document(doc, text, source)


def spec_from_document(doc: dict[str, Any], text: str, source: str = "<spec>", *,
                       base: Scenario | None = None) -> CampaignSpec:
    """The :class:`CampaignSpec` of a spec's document (a TOML spec as parsed, or one built in
    Python, as :mod:`thermobeam.studies.atlas` does), checked as :func:`parse_spec` checks.

    Parameters
    ----------
    doc : dict
        The spec's tables (``name``, ``[base]``, ``[run]``, ``[[axis]]``, ...), plain data.
    text : str
        The spec's text, as recorded in the store (its SHA-256 too); the store's identity is
        the content of ``doc``.
    source : str
        Names the spec in errors.
    base : Scenario, optional
        The base scenario itself, built in Python: ``doc["base"]`` (its configuration,
        :func:`thermobeam.runs.provenance.scenario_configuration`) then only identifies it
        (Python callables are named there, not rebuilt), and the spec may have no scenario
        axis.

    Returns
    -------
    CampaignSpec
        The checked spec.
    """
    tables = run_tables()
    top_level = ("name", "base", "axis", *tables)
    for key in doc:
        if key not in top_level:
            raise ConfigError(f"{source}: unknown top-level key '{key}'" + _hint(key, top_level)
                              + f"; valid: {list(top_level)}")
    name = doc.get("name", Path(source).stem)
    if not isinstance(name, str):
        raise ConfigError(f"{source}: 'name' must be a string, got {type(name).__name__}")
    base_doc = doc.get("base")
    if not isinstance(base_doc, dict):
        raise ConfigError(f"{source}: [base] is required: a table with the schema of a --config "
                          "file (preset = ..., [base.design], ... or [base.system])")
    built_in_python = base is not None
    if base is None:
        with _base_keys(source):
            base = scenario_from_document(base_doc, f"{source} [base]", name)
    if base.model.kind != "slender":  # the cases choose their plant by [run] model
        raise ParameterError("[base] [model] kind", 'the plant of a campaign is set by [run] '
                             'model = "timoshenko" (with run.mu, run.root_damping, '
                             'run.u1_source), not in the base', base.model.kind)
    # [run] and [measurement]
    run_table = doc.get("run")
    if not isinstance(run_table, dict):
        raise ConfigError(f"{source}: [run] is required: kind = {sorted(KINDS)}, loop = ...")
    kind_name = run_table.get("kind")
    if kind_name not in KINDS:
        raise ParameterError("[run] kind", f"is required, one of {sorted(KINDS)}", kind_name)
    if "loop" not in run_table:
        raise ParameterError("[run] loop", "is required: 'open', 'state-feedback' or "
                             "'output-feedback'")
    kind = KINDS[kind_name]
    run: dict[str, Any] = {}
    for table_name in tables:
        table = doc.get(table_name, {})
        if not isinstance(table, dict):
            raise ConfigError(f"{source}: [{table_name}] must be a table of key = value")
        names = [k.partition(".")[2] for k in RUN_KEYS if k.startswith(table_name + ".")]
        for k, v in table.items():
            if table_name == "run" and k == "kind":
                continue
            if k not in names:
                raise ConfigError(f"{source}: unknown key '{k}' in [{table_name}]"
                                  + _hint(k, names) + f"; valid keys: {names}")
            run[f"{table_name}.{k}"] = v
    try:
        settings = run_settings(run)
        make_case(-1, kind, base, settings)  # the kind reads what is given
    except ParameterError as exc:
        raise ParameterError(_table_key(exc.parameter) if exc.parameter in RUN_KEYS
                             else exc.parameter, exc.condition, exc.value) from None
    # the axes
    axis_tables = doc.get("axis", [])
    if not isinstance(axis_tables, list):
        raise ConfigError(f"{source}: 'axis' must be an array of tables ([[axis]])")
    heads = [_axis_head(i, t, base, run, kind, source) for i, t in enumerate(axis_tables)]
    if built_in_python:
        for i, t in enumerate(axis_tables):
            if t.get("key") not in RUN_KEYS:
                raise ParameterError(f"axis[{i}].key", "a spec on a scenario built in Python "
                                     "varies run settings only", t.get("key"))
    _check_product(axis_tables, heads)
    axes = tuple(_axis(i, t, target, mode, source)
                 for i, (t, (target, mode, _)) in enumerate(zip(axis_tables, heads,
                                                                strict=True)))
    seen: dict[str, int] = {}
    for axis in axes:
        if axis.key in seen:
            raise ParameterError(f"{axis.label}.key", f"repeats the key of axis[{seen[axis.key]}]",
                                 axis.key)
        seen[axis.key] = axis.position
        if axis.zip:
            if axis.position == 0:
                raise ParameterError(f"{axis.label}.zip", "the first axis has no axis before it "
                                     "to vary with")
            before = axes[axis.position - 1]
            if len(axis.values) != len(before.values):
                raise ParameterError(f"{axis.label}.zip", f"varies with {before.label}, which has "
                                     f"{len(before.values)} values; this axis has "
                                     f"{len(axis.values)}")
    spec = CampaignSpec(source=source, text=text, sha256=provenance.sha256(text),
                        content_sha256=provenance.sha256(provenance.canonical_json(doc)),
                        name=name, kind=kind_name, base_json=provenance.canonical_json(base_doc),
                        base=base, run=tuple(sorted(run.items())), axes=axes)
    if spec.n_cases > MAX_CASES:
        raise ParameterError("axis", f"the axes give {spec.n_cases} cases (at most "
                             f"{MAX_CASES})")
    return spec


def _check_product(tables: Sequence[Mapping[str, Any]],
                   heads: Sequence[tuple[_Target, str, int]]) -> None:
    """The number of cases, from the axes' lengths before any is expanded: at most
    :data:`MAX_CASES`, and every key on one axis only."""
    seen: dict[str, int] = {}
    total = 1
    for i, (table, (target, _, count)) in enumerate(zip(tables, heads, strict=True)):
        if target.key in seen:
            raise ParameterError(f"axis[{i}].key", f"repeats the key of axis[{seen[target.key]}]",
                                 target.key)
        seen[target.key] = i
        if not (i > 0 and table.get("zip") is True):
            total *= count
    if total > MAX_CASES:
        raise ParameterError("axis", f"the axes give {total} cases (at most {MAX_CASES})")


def load_spec(path: str | Path) -> CampaignSpec:
    """Read and check the campaign spec at ``path`` (:func:`parse_spec`).

    Parameters
    ----------
    path : str or Path
        The spec's TOML file (UTF-8); it names the spec in errors (``source``).

    Returns
    -------
    CampaignSpec
        The checked spec.

    Raises
    ------
    ConfigError
        When the file cannot be read (:func:`thermobeam.runs.scenario.read_text_file`), or
        as :func:`parse_spec` raises.
    """
    path = Path(path)
    return parse_spec(read_text_file(path, "campaign spec"), str(path))


# --- cases ------------------------------------------------------------------------------------

#: Campaigns of at least this many cases say so before they are built (the progress line).
BUILD_NOTE_CASES = 10_000
#: A build running longer than this (s) says how far it is, at most this often.
BUILD_PROGRESS_S = 5.0
#: Above this many distinct scenarios (combinations of the scenario axes' values) the build is
#: lazy (:func:`build_cases`): each case's scenario is built where the case runs, and each
#: factor of at most this many distinct values has each value checked alone in the driver.
LAZY_SCENARIOS = 1_000


@dataclass(frozen=True, eq=False)
class _Lazy:
    """What a lazy build keeps to make its cases: the distinct run settings (or their errors)
    and each case's number among them, each case's group (the cases of one scenario and loop,
    which share one design; -1: refused before any work), and the scenarios it built (the
    base and each value checked alone)."""

    settings: tuple[Any, ...]
    settings_of: np.ndarray
    group_of: np.ndarray
    scenarios: tuple[Scenario, ...]


@dataclass(frozen=True, eq=False)
class LazyCase:
    """A case of a lazy build, made in the driver without its scenario and built where it runs
    (:meth:`build`): its ``index``, kind and run settings, its axis values (``point``: every
    axis, in axis order; ``values``: the scenario axes'), the spec's ``[base]`` document
    (canonical JSON), source and name, its ``group`` (:class:`CampaignCases`) and the store's
    series layout (``series``: :func:`_series_of`; None: none, or several, which
    :func:`_layout` refuses)."""

    index: int
    kind: CaseKind
    settings: RunSettings
    point: tuple[tuple[str, Any], ...]
    values: tuple[tuple[str, Any], ...]
    base_json: str
    source: str
    name: str
    group: int
    series: tuple | None

    def build(self) -> Case:
        """The case, built and checked as the build of a small spec builds it: the base with
        the case's scenario-axis values, built like a config file; its design assumptions for
        its loop; the kind's checks (:func:`thermobeam.campaigns.cases.make_case`); and its series
        must fit the store's.  Errors as those of the build (they name the key)."""
        scenario = _scenario_of(self.base_json, self.values, self.source, self.name)
        scenario.check_design(self.settings.loop)
        case = make_case(self.index, self.kind, scenario, self.settings)
        layout = _series_of(self.kind, scenario, self.settings)
        if self.series is not None and layout is not None and layout != self.series:
            raise ParameterError("[run] series", "needs the same t_final, number of times and "
                                 f"system size in every case (this case: "
                                 f"{_show_series(layout)}; the store's: "
                                 f"{_show_series(self.series)})")
        return case

    def refusal(self, exc: BaseException) -> tuple[str, str]:
        """What the store records of this case refused with ``exc`` (:func:`_refusal`).

        Parameters
        ----------
        exc : BaseException
            The error that refused the case (raised by :meth:`build`).

        Returns
        -------
        tuple of (str, str)
            The error as one line after the case's axis values (``point``), and the
            error's type name.
        """
        return _refusal(self.point, exc)


@dataclass(frozen=True, eq=False)
class CampaignCases:
    """The cases of a spec, built factor by factor (:func:`build_cases`): the ``spec``, each
    case's position in each factor of the product (``positions``), one case per distinct
    scenario and run settings that can run (``templates``, index -1), each case's template
    (``template_of``; -1: refused) and, by index, the ``refused`` cases with their error and
    its type (a value the scenario or its design assumptions refuse: recorded as failed before
    any work).  A lazy build (``lazy``: above :data:`LAZY_SCENARIOS` distinct scenarios) has
    no templates (``template_of`` is -1 throughout): its cases are :class:`LazyCase`,
    built where they run."""

    spec: CampaignSpec
    positions: tuple[np.ndarray, ...]
    templates: tuple[Case, ...]
    template_of: np.ndarray
    refused: Mapping[int, tuple[str, str]]
    lazy: _Lazy | None = None

    @property
    def n_cases(self) -> int:
        return int(self.template_of.size)

    @property
    def runnable(self) -> np.ndarray:
        """Whether each case is sent to run (it is not refused before any work)."""
        return self.template_of >= 0 if self.lazy is None else self.lazy.group_of >= 0

    def point(self, index: int) -> tuple[tuple[str, Any], ...]:
        """The axis values of case ``index``: ``((axis key, value), ...)`` in axis order.

        Parameters
        ----------
        index : int
            The case's index in the campaign, 0 to ``n_cases - 1``.

        Returns
        -------
        tuple of (str, Any)
            ``(axis key, value)`` of every axis, in the spec's axis order.
        """
        out = []
        for factor, where in zip(self.spec.factors, self.positions, strict=True):
            out += [(axis.position, axis.key, axis.values[where[index]]) for axis in factor]
        return tuple((key, value) for _, key, value in sorted(out, key=lambda e: e[0]))

    def select(self, mask: np.ndarray | None = None) -> list[Case]:
        """The cases that can run (``mask``: of those, where it is true), in index order.  In
        a lazy build each is built here (:meth:`LazyCase.build`), and a case whose values are
        refused together is left out.

        Parameters
        ----------
        mask : numpy.ndarray, optional
            Booleans, one per case (shape ``(n_cases,)``): only the cases where it is true
            are selected; default None: every case that can run.

        Returns
        -------
        list of Case
            The selected cases that can run (not refused), by index.
        """
        keep = self.runnable if mask is None else self.runnable & mask
        if self.lazy is not None:
            out = []
            for i in np.flatnonzero(keep):
                with suppress(ThermobeamError, ValueError, TypeError):
                    out.append(self.lazy_case(int(i)).build())
            return out
        templates, of = self.templates, self.template_of
        return [Case(int(i), t.kind, t.scenario, t.settings, t.design_key, t.parts_key)
                for i in np.flatnonzero(keep) for t in (templates[of[i]],)]

    @cached_property
    def cases(self) -> tuple[Case, ...]:
        """Every case that can run, in index order."""
        return tuple(self.select())

    def lazy_case(self, index: int) -> LazyCase:
        """Case ``index`` of a lazy build, not built (:class:`LazyCase`).

        Parameters
        ----------
        index : int
            The case's index in the campaign, 0 to ``n_cases - 1``; the build must be lazy
            (``lazy`` is not None).

        Returns
        -------
        LazyCase
            The case's kind, run settings, axis values, group and the store's series layout,
            with what builds its scenario where it runs.
        """
        kind, scenario_keys, series = self._shared
        lazy = self.lazy
        point = self.point(index)
        return LazyCase(index, kind, lazy.settings[lazy.settings_of[index]], point,
                        tuple((k, v) for k, v in point if k in scenario_keys),
                        self.spec.base_json, self.spec.source, self.spec.name,
                        int(lazy.group_of[index]), series)

    @cached_property
    def _shared(self) -> tuple[CaseKind, frozenset[str], tuple | None]:
        """What the cases of a lazy build share: the kind, the scenario axes' keys and the
        store's series layout (None: none, or no single one, which the store refuses)."""
        tables = run_tables()
        layouts = _series_layouts(self)
        return (KINDS[self.spec.kind],
                frozenset(a.key for a in self.spec.axes if a.key.partition(".")[0] not in tables),
                next(iter(layouts)) if len(layouts) == 1 else None)

    def _todo(self, mask: np.ndarray) -> list[Case] | _LazyTodo:
        """What a run submits of the cases that can run where ``mask`` is true: the cases, or
        those of a lazy build in submission order, group by group."""
        if self.lazy is None:
            return self.select(mask)
        indices = np.flatnonzero(self.runnable & mask)
        return _LazyTodo(self, indices[np.argsort(self.lazy.group_of[indices], kind="stable")])


@dataclass(frozen=True, eq=False)
class _LazyTodo:
    """The cases of a lazy build a run submits: their indices in submission ``order``, each
    :class:`LazyCase` made as it is submitted (a million of them are not all held at once)."""

    built: CampaignCases
    order: np.ndarray

    def __len__(self) -> int:
        return int(self.order.size)

    def __iter__(self) -> Iterator[LazyCase]:
        return (self.built.lazy_case(i) for i in self.order.tolist())

    def group_sizes(self) -> np.ndarray:
        """How many of these cases each group has (by group number)."""
        return np.bincount(self.built.lazy.group_of[self.order])


def _label(point: Sequence[tuple[str, Any]]) -> str:
    return ", ".join(f"{k} = {excerpt(v, 30)}" for k, v in point)


def _refusal(point: Sequence[tuple[str, Any]], exc: BaseException) -> tuple[str, str]:
    """What the store records of a case refused with ``exc``: the error as one line, after
    the case's axis values ``point``, and its type."""
    text = describe(exc)
    return (f"{_label(point)}: {text}" if point else text), type(exc).__name__


def _scenario_of(base_json: str, values: Sequence[tuple[str, Any]], source: str,
                 name: str) -> Scenario:
    """The ``[base]`` document (canonical JSON) with the scenario-axis ``values`` ((key,
    value), ...), built and checked like a config file (errors name ``source [base]``)."""
    doc = json.loads(base_json)
    for key, value in values:
        section, _, field = key.partition(".")
        doc.setdefault(section, {})[field] = value
    return scenario_from_document(doc, f"{source} [base]", name)


def _series_of(kind: CaseKind, scenario: Scenario, settings: RunSettings) -> tuple | None:
    """The series a case stores: (final time, number of times, ((name, components), ...)),
    or None."""
    components = tuple(kind.series_components(settings, scenario.system.n).items())
    return (settings.horizon(scenario), settings.series, components) if components else None


def _show_series(layout: tuple) -> str:
    horizon, times, components = layout
    return f"{times} times to t = {horizon:g}, " + ", ".join(f"{k} of {n}" for k, n in components)


def _positions(spec: CampaignSpec) -> tuple[np.ndarray, ...]:
    """Each case's position in each factor of the product (the first factor varies slowest,
    like nested loops), as index arrays over the cases."""
    sizes = [len(f[0].values) for f in spec.factors]
    n = int(np.prod(sizes, dtype=np.int64))
    case = np.arange(n, dtype=np.int64)
    out, stride = [], n
    for size in sizes:
        stride //= size
        out.append((case // stride) % size)
    return tuple(out)


def _value_key(value: Any) -> Any:
    """What tells an axis value from another: its type and repr for a number, string or
    boolean (1, 1.0 and True differ, as do 0.0 and -0.0), its canonical JSON otherwise."""
    if isinstance(value, (bool, int, float, str)):
        return type(value).__name__, repr(value)
    return provenance.canonical_json(value)


#: What :func:`_distinct` tells of one factor: its axes of a part, each of its positions'
#: number among their distinct value combinations, and how many there are.
_Part = tuple[list[Axis], np.ndarray, int]


def _distinct(factor: Sequence[Axis], part: Callable[[str], bool]) -> _Part:
    """The axes of ``factor`` whose key ``part`` selects, the number of each of the factor's
    positions among the distinct combinations of their values (numbered in order of first
    appearance) and how many there are (1 if none of its axes is selected)."""
    axes = [a for a in factor if part(a.key)]
    size = len(factor[0].values)
    if not axes:
        return axes, np.zeros(size, dtype=np.int64), 1
    names: dict[Any, int] = {}
    ids = np.array([names.setdefault(tuple(_value_key(a.values[j]) for a in axes), len(names))
                    for j in range(size)], dtype=np.int64)
    return axes, ids, len(names)


def _codes(positions: Sequence[np.ndarray], parts: Sequence[_Part]) -> np.ndarray:
    """Each case's combination of the parts' values as one integer (mixed radix: no loop
    over the cases); two cases have the same code where they have the same values."""
    code = np.zeros(positions[0].size if positions else 1, dtype=np.int64)
    for (axes, ids, count), where in zip(parts, positions, strict=True):
        if axes:  # a factor that does not vary the part adds nothing
            code = code * count + ids[where]
    return code


def _combinations(positions: Sequence[np.ndarray], parts: Sequence[_Part]
                  ) -> tuple[np.ndarray, list[list[tuple[str, Any]]]]:
    """Number the distinct combinations of the values of the axes of ``parts`` (one
    :func:`_distinct` per factor): ``(each case's number, each number's ((key, value), ...) in
    axis order)``, computed per factor and combined as integer codes (no loop over the
    cases)."""
    _, first, inverse = np.unique(_codes(positions, parts), return_index=True,
                                  return_inverse=True)
    combos = []
    for i in first:
        values = []
        for (axes, _, _), where in zip(parts, positions, strict=True):
            values += [(a.position, a.key, a.values[where[i]]) for a in axes]
        combos.append([(k, v) for _, k, v in sorted(values, key=lambda e: e[0])])
    return inverse.reshape(-1), combos


def _unread_setting(kind: CaseKind, settings: Any) -> ParameterError | None:
    """The error :func:`thermobeam.campaigns.cases.make_case` raises for a run setting that ``kind``
    does not read and that does not keep its default, or None (checked here once per
    distinct settings, so that make_case, which also fingerprints the system, about a
    millisecond, runs once per scenario and loop)."""
    for f in fields(RunSettings):
        if f.name != "loop" and f.name not in kind.uses and getattr(settings, f.name) != f.default:
            return ParameterError(f.metadata["key"], f"is not used by kind '{kind.name}' (it "
                                  f"reads: {sorted(_spec_keys(kind))})",
                                  getattr(settings, f.name))
    return None


class _Ticker:
    """The progress lines of a build: once it has run :data:`BUILD_PROGRESS_S`, how far it
    is, at most that often; ``said``: whether it has said anything."""

    def __init__(self, log: Callable[[str], None] | None, name: str):
        self._log, self._name = log, name
        self._start = self._last = time.perf_counter()
        self.said = False

    def say(self, text: str) -> None:
        if self._log is not None:
            self._log(f"campaign {self._name}: {text}")
            self.said = True

    def __call__(self, done: int, total: int, what: str) -> None:
        now = time.perf_counter()
        if self._log is not None and now - self._last >= BUILD_PROGRESS_S:
            self._last = now
            self.say(f"{done} of {total} {what} ({now - self._start:.0f} s)")


#: Steps of the build's loops over cases between two looks at the clock.
_TICK_EVERY = 4096


def build_cases(spec: CampaignSpec, log: Callable[[str], None] | None = None) -> CampaignCases:
    """Every case of ``spec``: its scenario (the base document with the case's scenario-axis
    values, built and checked like a config file, its design assumptions checked for its
    loop) and its run settings, each distinct scenario and run settings built once.  A case
    whose values are refused is recorded with the error, prefixed by its axis values.

    Above :data:`LAZY_SCENARIOS` distinct scenarios the build is lazy: the scenarios are
    built where the cases run (:class:`LazyCase`), and what needs no combination is checked
    here: the run settings, and each value of each factor of at most
    :data:`LAZY_SCENARIOS` distinct values, applied alone to the base (built, its design
    assumptions checked for each loop of the run settings).  A case with a value refused
    alone is refused with that value's error (the first such factor's); values refused only
    together, a value of a larger factor, and the kind's own check of the scenario and its
    run settings fail the case where it runs, with the error this build would record.

    Parameters
    ----------
    spec
        The campaign spec.
    log
        Called with a progress line before a large campaign (at least
        :data:`BUILD_NOTE_CASES` cases) is built, with how far it is every
        :data:`BUILD_PROGRESS_S` once a build takes longer, with what a lazy build leaves to
        where the cases run, and with the duration after.

    Returns
    -------
    CampaignCases
    """
    start = time.perf_counter()
    n = spec.n_cases
    if log is not None and n >= BUILD_NOTE_CASES:
        log(f"campaign {spec.name}: building {n} cases")
    tick = _Ticker(log, spec.name)
    tables = run_tables()
    in_run = lambda key: key.partition(".")[0] in tables
    scenario_parts = [_distinct(f, lambda k: not in_run(k)) for f in spec.factors]
    run_parts = [_distinct(f, in_run) for f in spec.factors]
    distinct = math.prod(count for _, _, count in scenario_parts)
    build = _build_lazy if distinct > LAZY_SCENARIOS else _build_eager
    built = build(spec, scenario_parts, run_parts, tick)
    if log is not None and (n >= BUILD_NOTE_CASES or tick.said):
        what = (f"{len(built.templates)} distinct" if built.lazy is None else
                f"{distinct} distinct scenarios, each built where its cases run")
        log(f"campaign {spec.name}: {n} cases built in {time.perf_counter() - start:.1f} s "
            f"({what}, {len(built.refused)} refused)")
    return built


def _settings(spec: CampaignSpec, run_values: Sequence[Sequence[tuple[str, Any]]]) -> list:
    """The run settings of each distinct combination of the run axes' values, or its error."""
    base_run = dict(spec.run)
    settings: list[Any] = []
    for values in run_values:
        try:
            settings.append(run_settings({**base_run, **dict(values)}))
        except (ThermobeamError, ValueError, TypeError) as exc:
            settings.append(exc)
    return settings


def _refused(built: CampaignCases, indices: np.ndarray,
             error_of: Callable[[int], BaseException], tick: _Ticker) -> dict[int, tuple[str, str]]:
    """The cases ``indices`` of ``built``, refused with ``error_of(index)``, as the store
    records them (:func:`_refusal`)."""
    out = {}
    for k, i in enumerate(indices.tolist(), 1):
        out[i] = _refusal(built.point(i), error_of(i))
        if not k % _TICK_EVERY:
            tick(k, indices.size, "refused cases recorded")
    return out


def _build_eager(spec: CampaignSpec, scenario_parts: Sequence[_Part],
                 run_parts: Sequence[_Part], tick: _Ticker) -> CampaignCases:
    """The cases of a spec of at most :data:`LAZY_SCENARIOS` distinct scenarios
    (:func:`build_cases`): each distinct scenario built here, each case checked here."""
    kind = KINDS[spec.kind]
    positions = _positions(spec)
    scenario_of, scenario_values = _combinations(positions, scenario_parts)
    settings_of, run_values = _combinations(positions, run_parts)
    scenarios: list[Scenario | Exception] = []
    for k, values in enumerate(scenario_values):
        try:
            scenarios.append(spec.base if not values else
                             _scenario_of(spec.base_json, values, spec.source, spec.name))
        except (ThermobeamError, ValueError, TypeError) as exc:
            scenarios.append(exc)
        tick(k + 1, len(scenario_values), "distinct scenarios built")
    settings = _settings(spec, run_values)
    pair = scenario_of * len(run_values) + settings_of
    pairs, pair_of = np.unique(pair, return_inverse=True)
    checked: dict[tuple[int, str], Exception | None] = {}  # (scenario, loop) -> its error
    first: dict[tuple[int, str], Case] = {}  # (scenario, loop) -> its first case
    unread: dict[int, Exception | None] = {}  # settings -> a setting the kind does not read
    templates: list[Case] = []
    template_id = np.full(pairs.size, -1, dtype=np.int64)
    errors: dict[int, Exception] = {}
    for p, code in enumerate(pairs.tolist()):
        if p and not p % _TICK_EVERY:
            tick(p, pairs.size, "distinct cases checked")
        si, ri = divmod(code, len(run_values))
        try:
            scenario, setting = scenarios[si], settings[ri]
            if isinstance(scenario, Exception):
                raise scenario
            if isinstance(setting, Exception):
                raise setting
            design = (si, setting.loop)
            if design not in checked:
                try:
                    scenario.check_design(setting.loop)
                    checked[design] = None
                except (ThermobeamError, ValueError, TypeError) as exc:
                    checked[design] = exc
            if checked[design] is not None:
                raise checked[design]
            if design not in first:
                first[design] = make_case(-1, kind, scenario, setting)
                templates.append(first[design])
            else:  # make_case's checks; the design keys depend on the scenario and loop only
                if ri not in unread:
                    unread[ri] = _unread_setting(kind, setting)
                if unread[ri] is not None:
                    raise unread[ri]
                if kind.check is not None:
                    kind.check(scenario, setting)
                like = first[design]
                templates.append(Case(-1, kind, scenario, setting, like.design_key,
                                      like.parts_key))
            template_id[p] = len(templates) - 1
        except (ThermobeamError, ValueError, TypeError) as exc:
            errors[p] = exc
    pair_of = pair_of.reshape(-1)
    template_of = template_id[pair_of]
    built = CampaignCases(spec, positions, tuple(templates), template_of, {})
    refused = _refused(built, np.flatnonzero(template_of < 0),
                       lambda i: errors[int(pair_of[i])], tick)
    return CampaignCases(spec, positions, tuple(templates), template_of, refused)


def _build_lazy(spec: CampaignSpec, scenario_parts: Sequence[_Part],
                run_parts: Sequence[_Part], tick: _Ticker) -> CampaignCases:
    """The cases of a spec of more than :data:`LAZY_SCENARIOS` distinct scenarios
    (:func:`build_cases`): the run settings built here, the values of each factor small
    enough checked alone, each case's scenario left to where it runs."""
    kind = KINDS[spec.kind]
    n = spec.n_cases
    positions = _positions(spec)
    distinct = math.prod(count for _, _, count in scenario_parts)
    tick.say(f"{distinct} distinct scenarios: each axis value is checked alone now, each "
             "case's scenario is built where the case runs")
    settings_of, run_values = _combinations(positions, run_parts)
    settings = _settings(spec, run_values)
    loops = sorted({s.loop for s in settings if not isinstance(s, Exception)})
    errors: list[BaseException] = []

    def number(exc: BaseException | None) -> int:
        if exc is None:
            return -1
        errors.append(exc)
        return len(errors) - 1

    setting_error = np.array([number(s if isinstance(s, Exception) else None)
                              for s in settings], dtype=np.int64)
    unread_error = np.array([-1 if isinstance(s, Exception) else number(_unread_setting(kind, s))
                             for s in settings], dtype=np.int64)
    loop_of = np.array([0 if isinstance(s, Exception) else loops.index(s.loop)
                        for s in settings], dtype=np.int64)[settings_of]
    checked_values = sum(count for axes, _, count in scenario_parts
                         if axes and count <= LAZY_SCENARIOS)
    scenarios, done = [spec.base], 0
    checks = []  # (factor's positions, their value numbers, each value's errors)
    for (axes, ids, count), where in zip(scenario_parts, positions, strict=True):
        if not axes:
            continue
        if count > LAZY_SCENARIOS:
            tick.say(", ".join(f"{a.label} {a.key}" for a in axes) + f": {count} distinct "
                     "values, each checked where its cases run")
            continue
        scenario_error = np.full(count, -1, dtype=np.int64)
        design_error = np.full((count, max(1, len(loops))), -1, dtype=np.int64)
        for k, j in enumerate(np.unique(ids, return_index=True)[1].tolist()):
            try:
                scenario = _scenario_of(spec.base_json, [(a.key, a.values[j]) for a in axes],
                                        spec.source, spec.name)
            except (ThermobeamError, ValueError, TypeError) as exc:
                scenario_error[k] = number(exc)
            else:
                scenarios.append(scenario)
                for m, loop in enumerate(loops):
                    try:
                        scenario.check_design(loop)
                    except (ThermobeamError, ValueError, TypeError) as exc:
                        design_error[k, m] = number(exc)
            done += 1
            tick(done, checked_values, "axis values checked alone")
        checks.append((where, ids, scenario_error, design_error))
    # Each case's first error, in the order of the eager build's checks.
    error_of = np.full(n, -1, dtype=np.int64)
    for where, ids, scenario_error, _ in checks:
        np.copyto(error_of, scenario_error[ids[where]], where=error_of < 0)
    np.copyto(error_of, setting_error[settings_of], where=error_of < 0)
    for where, ids, _, design_error in checks:
        np.copyto(error_of, design_error[ids[where], loop_of], where=error_of < 0)
    np.copyto(error_of, unread_error[settings_of], where=error_of < 0)
    runnable = error_of < 0
    group = _codes(positions, scenario_parts) * max(1, len(loops)) + loop_of
    group_of = np.full(n, -1, dtype=np.int64)
    group_of[runnable] = np.unique(group[runnable], return_inverse=True)[1].reshape(-1)
    lazy = _Lazy(tuple(settings), settings_of, group_of, tuple(scenarios))
    template_of = np.full(n, -1, dtype=np.int64)
    built = CampaignCases(spec, positions, (), template_of, {}, lazy)
    refused = _refused(built, np.flatnonzero(~runnable), lambda i: errors[int(error_of[i])],
                       tick)
    return CampaignCases(spec, positions, (), template_of, refused, lazy)


# --- the store's layout -----------------------------------------------------------------------

#: The bookkeeping of every case: name -> (dtype, long_name, units or "").
BOOKKEEPING = {
    "status": ("str", "state of the case: pending, done or failed", ""),
    "error": ("str", "the error of a failed case (one line)", ""),
    "error_type": ("str", "the class of the error of a failed case", ""),
    "warnings": ("str", "the distinct warnings the case raised, joined by ' | '", ""),
    "wall_time_s": ("float64", "wall time of the case on its worker", "s"),
    "cpu_time_s": ("float64", "CPU time of the case (its worker thread; BLAS threads left out)",
                   "s"),
    "started_at": ("float64", "when the case started (Unix time)", "s"),
    "finished_at": ("float64", "when the case finished (Unix time)", "s"),
    "session": ("int32", "index of the run of the campaign (attribute 'sessions') that computed "
                "the case; -1: not computed", ""),
    "worker": ("str", "host:pid of the worker process that computed the case", ""),
    "design_source": ("str", "where the case's loop design came from: cache (the worker's), "
                      "shared (its group's, computed once) or computed (by the case)", ""),
    "design_parts_computed": ("int32", "design parts (controller kernels, their integrals on "
                              "the grid, observer) the case computed itself; -1: not "
                              "computed", ""),
}
#: Variables that depend on where and when a case ran, not on its inputs (the checksum covers
#: the bookkeeping too).
NONDETERMINISTIC = ("warnings", "wall_time_s", "cpu_time_s", "started_at", "finished_at",
                    "session", "worker", "design_source", "design_parts_computed", "checksum")


def _coordinate(values: Sequence[Any]) -> np.ndarray:
    """An axis's values as one array: numbers, strings or booleans as they are, anything else
    (lists, mixed types) as canonical JSON text."""
    kinds = {type(v) for v in values}
    if kinds <= {bool}:
        return np.array(values, dtype=bool)
    if kinds <= {int}:
        return np.array(values, dtype=np.int64)
    if kinds <= {int, float}:
        return np.array(values, dtype=float)
    if kinds <= {str}:
        return np.array(values, dtype=object)
    return np.array([provenance.canonical_json(v) for v in values], dtype=object)


def _series_layouts(built: CampaignCases) -> set[tuple]:
    """The series layouts of the cases (:func:`_series_of`): of each template, or in a lazy
    build of each scenario it built with each run settings (a case whose scenario differs
    from them in its layout fails where it runs, :meth:`LazyCase.build`)."""
    kind = KINDS[built.spec.kind]
    if built.lazy is None:
        pairs = [(c.scenario, c.settings) for c in built.templates if c.settings.series]
    else:  # the layout reads t_final and series of the settings: one of each pair is enough
        by_layout = {(s.t_final, s.series): s for s in built.lazy.settings
                     if not isinstance(s, Exception) and s.series}
        pairs = [(sc, s) for sc in built.lazy.scenarios for s in by_layout.values()]
    return {lay for sc, s in pairs if (lay := _series_of(kind, sc, s)) is not None}


def _series_layout(spec: CampaignSpec, built: CampaignCases) -> tuple[np.ndarray | None,
                                                                      dict[str, int]]:
    """The series' times and components, one for every case (else ParameterError)."""
    layouts = _series_layouts(built)
    if not layouts:
        return None, {}
    if len(layouts) > 1:
        raise ParameterError("[run] series", "needs the same t_final, number of times and "
                             "system size in every case (the axes vary them: "
                             f"{sorted(str(lay[:2]) for lay in layouts)})")
    (horizon, n, components), = layouts
    return np.linspace(0.0, horizon, n), dict(components)


def _layout(spec: CampaignSpec, built: CampaignCases) -> StoreLayout:
    """The store of ``spec`` before its first case (:class:`StoreLayout`)."""
    kind = KINDS[spec.kind]
    n = built.n_cases
    times, components = _series_layout(spec, built)
    coords: dict[str, tuple] = {"case": (("case",), np.arange(n),
                                         {"long_name": "index of the case"})}
    factor_of = {a.key: f for f, factor in enumerate(spec.factors) for a in factor}
    for axis in spec.axes:
        values = _coordinate(axis.values)[built.positions[factor_of[axis.key]]]
        coords[axis.key] = (("case",), values,
                            {"long_name": f"{axis.label} ({axis.mode})", "axis": axis.position})
    sizes: dict[str, int] = {}
    variables = [Variable(name, ("case",), dtype,
                          {"long_name": text, **({"units": unit} if unit else {})},
                          initial="pending" if name == "status" else None)
                 for name, (dtype, text, unit) in BOOKKEEPING.items()]
    for name, kind_type in kind.outcome.scalar_types().items():
        variables.append(Variable(name, ("case",), "str" if kind_type is str else "float64"))
    if times is not None:
        sizes["t"] = times.size
        coords["t"] = (("t",), times, {"long_name": "time of the series (downsampled)"})
        for name, k in components.items():
            dims = ("case", "t") if k == 1 else ("case", "t", f"{name}_component")
            if k > 1:
                sizes[f"{name}_component"] = k
            variables.append(Variable(name, dims, "float64",
                                      {"long_name": f"{name}(t) at the times t (linear "
                                       "interpolation of the run's output)"}))
    names = [v.name for v in variables]
    clash = sorted((set(names) & set(coords)) | {x for x in names if names.count(x) > 1})
    if clash:
        raise ParameterError("axis", f"names clash with the store's variables: {clash}")
    # Groups of cases sharing one loop design, numbered in the order they are submitted (in
    # a lazy build, the cases of one scenario and loop: the design keys are not known yet).
    if built.lazy is None:
        keys = sorted({(c.parts_key, c.design_key) for c in built.templates})
        number = {design: i for i, (_, design) in enumerate(keys)}
        of_template = np.array([number[c.design_key] for c in built.templates] + [-1],
                               dtype=np.int32)
        group = of_template[built.template_of]  # -1 (refused) picks the last entry
    else:
        group = built.lazy.group_of.astype(np.int32)
    static = {"design_group": (("case",), group, {
        "long_name": "group of cases sharing one loop design (-1: refused before any work)"})}
    seeds = {f"{a.label} {a.key}": a.random.seed for a in spec.axes if a.random is not None}
    axes = [{"axis": a.position, "key": a.key, "mode": a.mode, "zip": a.zip,
             "count": len(a.values), **({"factors": list(a.factors)} if a.factors else {}),
             **({"random": vars(a.random)} if a.random else {})} for a in spec.axes]
    base = provenance.configuration_attributes(spec.base)
    attrs = {
        **provenance.global_attributes(
            f"thermobeam campaign '{spec.name}'",
            f"{n} cases of kind '{spec.kind}' (one per index 'case'), their status, errors and "
            "results; docs/campaigns.md"),
        **provenance.creation_attributes("thermobeam.campaigns.engine.run_campaign"),
        FORMAT_ATTRIBUTE: FORMAT, IDENTITY_ATTRIBUTE: spec.content_sha256,
        "campaign_name": spec.name, "campaign_kind": spec.kind, "n_cases": str(n),
        "spec_source": spec.source, "spec_toml": spec.text, "spec_sha256": spec.sha256,
        "random_seeds": json.dumps(seeds), "axes_json": json.dumps(axes),
        "base_configuration_json": base["configuration_json"],
        "base_configuration_sha256": base["configuration_sha256"],
        "sessions": "[]",
    }
    return StoreLayout(n, sizes, coords, tuple(variables), static, attrs, spec.content_sha256)


def _outcome_fill(layout: StoreLayout) -> dict[str, Any]:
    """The fill values of every result variable (a failed case's results)."""
    sizes = {"case": 1, **layout.sizes}
    out = {}
    for v in layout.variables:
        if v.name in BOOKKEEPING:
            continue
        shape = tuple(sizes[d] for d in v.dims[1:])
        out[v.name] = v.fill if not shape else np.full(shape, v.fill)
    return out


def _result_row(result: CaseResult, session: int, fill: Mapping[str, Any]) -> Row:
    """What the store records of a case its worker evaluated (done or failed)."""
    values: dict[str, Any] = {
        "status": "failed" if result.error is not None else "done",
        "error": result.error or "", "error_type": result.error_type or "",
        "warnings": " | ".join(result.warnings), "wall_time_s": result.wall_time_s,
        "cpu_time_s": result.cpu_time_s,
        "started_at": result.started_at, "finished_at": result.finished_at,
        "session": session, "worker": result.worker, "design_source": result.design_source,
        "design_parts_computed": result.design_parts_computed, **fill}
    if result.outcome is not None:
        values.update(result.outcome.scalars())
        values.update(result.outcome.series_values())
    return Row(result.index, values)


def _failed_row(index: int, error: str, error_type: str, session: int,
                fill: Mapping[str, Any]) -> Row:
    """A case that failed outside its evaluation (refused before any work, or its group's
    design or its worker failed)."""
    return Row(index, {"status": "failed", "error": error, "error_type": error_type,
                       "warnings": "", "wall_time_s": np.nan, "cpu_time_s": np.nan,
                       "started_at": np.nan,
                       "finished_at": np.nan, "session": session, "worker": "",
                       "design_source": "", "design_parts_computed": -1, **fill})


# --- execution --------------------------------------------------------------------------------

@dataclass(frozen=True)
class CampaignSummary(Record):
    """What one run of a campaign did: the ``store``, this run's ``session`` index, the number
    of ``cases`` and how many are ``done``, ``failed`` and ``pending`` now, how many this run
    ``computed`` (evaluated or refused) and ``skipped`` (done before), the ``designs`` it
    computed once for a group of cases, and its wall time (s)."""

    store: str
    session: int
    cases: int
    done: int
    failed: int
    pending: int
    computed: int
    skipped: int
    designs: int
    wall_time_s: float


@dataclass(frozen=True)
class ArgumentNames:
    """How errors name the arguments of :func:`run_campaign`: the Python API's names (the
    default), or the command line's flags."""

    store: str = "store"
    scheduler: str = "scheduler"
    workers: str = "workers"


def _worker_version() -> str:
    """The thermobeam version of the process this runs in (on a worker, the version that
    process imported)."""
    return __version__


def cluster_size(scheduler: str | None, workers: int | None, *,
                 scheduler_key: str = "scheduler", workers_key: str = "workers") -> int | None:
    """Check the cluster's arguments before any work: a scheduler's address, or the number of
    local worker processes (default :data:`DEFAULT_WORKERS`), not both; returns the workers
    (None with a scheduler).

    Parameters
    ----------
    scheduler : str or None
        The address of a Dask scheduler (a non-blank string; only its form is checked
        here, not that it can be reached), or None for a local cluster.
    workers : int or None
        The number of local worker processes, 1 to 1024 (an integral float is accepted);
        None: :data:`DEFAULT_WORKERS`.  Must be None with a scheduler.
    scheduler_key : str
        The name of the scheduler argument in errors (default ``"scheduler"``; the command
        line passes its flag).
    workers_key : str
        The name of the workers argument in errors (default ``"workers"``).

    Returns
    -------
    int or None
        The number of local worker processes, or None with a scheduler.

    Raises
    ------
    ParameterError
        Naming ``workers_key`` for workers given with a scheduler, not an integer or out of
        range, or ``scheduler_key`` for a scheduler that is not a non-blank string.
    """
    if scheduler is not None:
        if workers is not None:
            raise ParameterError(workers_key, "sizes the local cluster; with a scheduler, "
                                 "its workers run the tasks", workers)
        if not isinstance(scheduler, str) or not scheduler.strip():
            raise ParameterError(scheduler_key, "must be the address of a Dask scheduler, "
                                 "e.g. tcp://HOST:PORT", scheduler)
        return None
    return check.integer(workers_key, DEFAULT_WORKERS if workers is None else workers,
                         minimum=1, maximum=1024)


def check_scheduler_address(scheduler: str, key: str = "scheduler") -> tuple[str, int]:
    """``(host, port)`` of a Dask scheduler address ``tcp://HOST:PORT`` (or ``tls://``, or
    ``HOST:PORT``), checked to parse and to accept a TCP connection within
    :data:`CONNECT_TIMEOUT_S`; a ParameterError naming ``key`` otherwise.

    Parameters
    ----------
    scheduler
        The address the user gave.
    key
        The flag or key that names it in errors (``--scheduler``).

    Returns
    -------
    tuple of (str, int)
    """
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        protocol, location = parse_address(str(scheduler))
        if protocol not in ("tcp", "tls"):
            raise ValueError(f"protocol '{protocol}' is not tcp or tls")
        host, port = parse_host_port(location)
    except (ValueError, TypeError) as exc:
        raise ParameterError(key, f"is not a scheduler address ({exc}); expected "
                             "tcp://HOST:PORT", scheduler) from None
    try:
        socket.create_connection((host, port), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        raise ParameterError(key, f"cannot be reached ({exc.strerror or exc}; tried for "
                             f"{CONNECT_TIMEOUT_S:g} s)", scheduler) from None
    return host, int(port)


#: Seconds an interrupted driver gives its local cluster to close, once its workers are gone.
QUICK_CLOSE_S = 0.3


def _kill_workers(cluster: Any) -> None:
    """End the worker processes of the local ``cluster`` at once (SIGKILL): they compute
    nothing more for an interrupted driver, and print nothing (a worker that outlives its
    scheduler logs lost heartbeats with tracebacks)."""
    for nanny in list(getattr(cluster, "workers", {}).values()):
        process = getattr(getattr(nanny, "process", None), "process", None)
        pid = getattr(process, "pid", None)
        if pid:
            with suppress(OSError):
                os.kill(pid, signal.SIGKILL)


def _unretrieved(record: logging.LogRecord) -> bool:
    """A logging filter: drop asyncio's report of a task whose exception nobody retrieved
    (a nanny that could not start its killed worker)."""
    return not record.getMessage().startswith("Task exception was never retrieved")


def _comm_closed(record: logging.LogRecord) -> bool:
    """A logging filter: drop the scheduler's report, with a traceback, of a connection to a
    worker that closed (a worker an interrupt killed, written to afterwards)."""
    return not record.getMessage().startswith("Batched Comm Closed")


def _quiet_after_kill() -> None:
    """Drop what distributed and asyncio report of the workers an interrupt killed."""
    logging.getLogger("asyncio").addFilter(_unretrieved)
    logging.getLogger("distributed.batched").addFilter(_comm_closed)


@contextmanager
def _abandoned_on_error() -> Iterator[None]:
    """An interrupt (or an error) while a local cluster starts: kill the worker processes
    started in the block and drop the clusters made in it from distributed's list of those
    to close at exit (closing a half-started one prints a traceback and waits)."""
    from distributed.deploy.spec import SpecCluster

    instances = getattr(SpecCluster, "_instances", None)
    clusters = set(instances) if instances is not None else set()
    children = set(multiprocessing.active_children())
    try:
        yield
    except BaseException:
        for cluster in (set(instances) - clusters if instances is not None else ()):
            _kill_workers(cluster)
            instances.discard(cluster)
        for process in set(multiprocessing.active_children()) - children:
            with suppress(OSError):
                process.kill()
        # the nannies' start tasks fail with their workers, reported at garbage collection
        _quiet_after_kill()
        raise


@contextmanager
def _quick_stop(cluster: Any, client: Any, stack: ExitStack) -> Iterator[None]:
    """On an interrupt (or any error) inside the block: kill the local cluster's workers,
    then close the client and the cluster with a short timeout instead of the graceful
    close (which waits for the workers, seconds), so that the driver ends within the
    command line's 2 s; the watchdog (thermobeam.io.output) kills them as well if it has to
    end the process."""
    from distributed.deploy.spec import SpecCluster

    with on_watchdog(lambda: _kill_workers(cluster)):
        try:
            yield
        except BaseException:
            _kill_workers(cluster)
            _quiet_after_kill()
            stack.pop_all()  # the graceful closes are not run
            for thing in (client, cluster):
                with suppress(Exception):
                    thing.close(timeout=QUICK_CLOSE_S)
            # A close that timed out leaves the cluster in distributed's list of those to
            # close at exit, with the default timeout: 10 s more after the clean line.
            instances = getattr(SpecCluster, "_instances", None)
            if instances is not None:
                instances.discard(cluster)
            raise


@contextmanager
def dask_client(scheduler: str | None, workers: int, *, scheduler_key: str = "scheduler"
                ) -> Iterator[Any]:
    """A Dask client: of a new local cluster of ``workers`` processes (one thread and one
    BLAS thread each) or connected to ``scheduler``, whose workers must run this version of
    thermobeam (errors about the address name ``scheduler_key``).  Closed (the local cluster
    shut down) on leaving.

    Parameters
    ----------
    scheduler : str or None
        The address of a running Dask scheduler (``tcp://HOST:PORT``), checked to parse, to
        accept a connection, to have a worker within :data:`WORKER_WAIT_S` and that its
        workers run this thermobeam version; None: a local cluster.
    workers : int
        The number of processes of the local cluster (one thread each, environment
        :data:`WORKER_ENV`); not read with a scheduler.
    scheduler_key : str
        The name of the scheduler argument in errors (default ``"scheduler"``; the command
        line passes its flag).

    Yields
    ------
    distributed.Client
        The client (not set as Dask's default).

    Raises
    ------
    ParameterError
        Naming ``scheduler_key`` when the scheduler's address does not parse
        (:func:`check_scheduler_address`), or the scheduler cannot be reached, has no
        workers, or has workers that cannot run this thermobeam version.
    """
    import dask
    from distributed import Client, LocalCluster

    spawn = {**dask.config.get("distributed.nanny.pre-spawn-environ"), **WORKER_ENV}
    with preserved_environment(spawn), ExitStack() as stack:
        if scheduler is None:
            # Set in the nanny's environment before the workers start (numpy and malloc read
            # them at start-up); the nanny leaves them in this process's environment too.
            with dask.config.set({"distributed.nanny.pre-spawn-environ": spawn}), \
                    _abandoned_on_error():
                # CRITICAL: a worker that loses its scheduler logs the lost heartbeat as an
                # error with a traceback; the cases' own errors come back with their futures.
                cluster = stack.enter_context(LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True,
                    dashboard_address=":0", silence_logs=logging.CRITICAL))
                client = stack.enter_context(Client(cluster, set_as_default=False))
            # Registered last, run first: an interrupt ends the workers before the closes.
            stack.enter_context(_quick_stop(cluster, client, stack))
        else:
            # Checked before a Client exists: a Client that fails to connect still closes
            # itself at garbage collection, with a traceback and a 20 s wait.
            check_scheduler_address(scheduler, scheduler_key)
            try:
                client = stack.enter_context(Client(scheduler, timeout=CONNECT_TIMEOUT_S,
                                                    set_as_default=False))
            except (OSError, TimeoutError, ValueError, TypeError) as exc:
                raise ParameterError(scheduler_key, f"cannot be reached: {describe(exc)}",
                                     scheduler) from None
            try:
                client.wait_for_workers(1, timeout=WORKER_WAIT_S)
            except TimeoutError:
                raise ParameterError(scheduler_key, f"has no workers (waited "
                                     f"{WORKER_WAIT_S:g} s)", scheduler) from None
            try:
                versions = client.run(_worker_version)
            except Exception as exc:  # a worker without thermobeam (or an older one)
                raise ParameterError(scheduler_key, "has workers that cannot run thermobeam: "
                                     f"{describe(exc)}", scheduler) from None
            wrong = {w: v for w, v in versions.items() if v != __version__}
            if wrong:
                w, v = next(iter(wrong.items()))
                raise ParameterError(scheduler_key, f"has workers running another thermobeam "
                                     f"({w}: {v}; this process: {__version__})", scheduler)
        yield client


def evaluate_lazy_case(case: LazyCase, shared: SharedDesign | None = None) -> CaseResult:
    """Build ``case`` (:meth:`LazyCase.build`) and evaluate it
    (:func:`thermobeam.campaigns.cases.evaluate_case`, with its group's ``shared`` design if
    given); a case refused as it is built is a failed case with the error the build of a
    small spec records (its axis values first).

    Parameters
    ----------
    case : LazyCase
        The case, built here (on the worker).
    shared : SharedDesign, optional
        The design of the case's group (:func:`lazy_design_task`); None (the default, or a
        group whose design task found its case refused): the design is found in this
        worker's cache or computed here.

    Returns
    -------
    CaseResult
        The case's result; for a refused case, no outcome, the error
        (:meth:`LazyCase.refusal`), no warnings, no design source and -1 design parts.
    """
    started, t0, cpu0 = time.time(), time.perf_counter(), time.thread_time()
    try:
        built = case.build()
    except (ThermobeamError, ValueError, TypeError) as exc:
        error, error_type = case.refusal(exc)
        return CaseResult(case.index, None, error, error_type, (), started, time.time(),
                          time.perf_counter() - t0, time.thread_time() - cpu0, _process(), "",
                          -1)
    return evaluate_case(built, shared)


def lazy_design_task(case: LazyCase) -> SharedDesign | None:
    """The design of the group of ``case`` (:func:`thermobeam.campaigns.cases.design_task`), or None
    if the case is refused as it is built: each case of the group then records the refusal
    with its own axis values (:func:`evaluate_lazy_case`).

    Parameters
    ----------
    case : LazyCase
        A case of the group, built here (on the worker).

    Returns
    -------
    SharedDesign or None
        The group's design, or None if building ``case`` raised a ThermobeamError,
        ValueError or TypeError.
    """
    try:
        built = case.build()
    except (ThermobeamError, ValueError, TypeError):
        return None
    return design_task(built)


def _execute(client: Any, todo: Sequence[Case] | _LazyTodo, store: CampaignStore, session: int,
             fill: Mapping[str, Any], progress: _Progress) -> tuple[int, int]:
    """Evaluate ``todo`` on ``client`` and write each case as it finishes; returns (cases
    written, designs computed for groups).

    Cases are submitted in design order, a group's design as one task that its cases depend
    on (Dask moves it to the workers that need it, once each); at most a few tasks per worker
    thread are in flight, so that memory stays bounded and the workers are never idle while
    the driver writes.  The cases that finished are written together, at most every
    :data:`WRITE_INTERVAL_S` (each write of the store costs the driver about as much for one
    case as for a hundred).  The cases of a lazy build are grouped by scenario and loop, and
    each is built on its worker (:func:`evaluate_lazy_case`)."""
    from distributed import as_completed

    if isinstance(todo, _LazyTodo):
        queue: Iterator[Any] = iter(todo)
        group_of: Callable[[Any], Any] = lambda c: c.group
        size: Any = todo.group_sizes()
        design_of, evaluate = lazy_design_task, evaluate_lazy_case
    else:
        queue = iter(sorted(todo, key=lambda c: (c.parts_key, c.design_key, c.index)))
        group_of = lambda c: c.design_key
        size = Counter(c.design_key for c in todo)
        design_of, evaluate = design_task, evaluate_case
    left = len(todo)
    window = max(16, 8 * sum(client.nthreads().values()))
    shared: dict[Any, list] = {}  # group -> [design future, cases not finished]
    inflight: dict[str, tuple[Any, Any]] = {}
    running = as_completed(loop=client.loop)
    written = designs = 0

    def submit() -> None:
        nonlocal designs, left
        while left and len(inflight) < window:
            case, left = next(queue), left - 1
            group = group_of(case)
            dependency = None
            if size[group] > 1:
                if group not in shared:
                    shared[group] = [client.submit(design_of, case, pure=False), size[group]]
                    designs += 1
                dependency = shared[group][0]
            future = client.submit(evaluate, case, dependency, pure=False)
            inflight[future.key] = (future, case)
            running.add(future)

    rows: list[Row] = []
    last_write = time.monotonic()
    try:
        submit()
        pause_point("campaign-running")  # test hook: the first cases are on the workers
        while inflight or rows:
            # Block for results only when nothing waits to be written; else poll, so that
            # finished cases reach the store within WRITE_INTERVAL_S.
            batch = (running.next_batch(block=not rows) if inflight else [])
            for future in batch:
                _, case = inflight.pop(future.key)
                if future.status == "finished":
                    rows.append(_result_row(future.result(), session, fill))
                elif future.status == "error":  # its group's design or its worker failed
                    exc = future.exception()
                    rows.append(_failed_row(case.index, describe(exc), type(exc).__name__,
                                            session, fill))
                # cancelled (the scheduler or its workers went away): the case stays pending
                entry = shared.get(group_of(case))
                if entry is not None:
                    entry[1] -= 1
                    if entry[1] == 0:  # the group is finished: its design can go
                        del shared[group_of(case)]
            submit()
            now = time.monotonic()
            if rows and (not inflight or now - last_write >= WRITE_INTERVAL_S):
                store.write(rows)
                pause_point("campaign-batch")  # test hook: a batch is on disk, more running
                written += len(rows)
                progress.update(rows)
                rows, last_write = [], now
            elif not batch:
                time.sleep(POLL_S)
    finally:
        if inflight:  # interrupted: nothing more is computed for this driver
            client.cancel([f for f, _ in inflight.values()])
    return written, designs


class _Progress:
    """A tqdm bar over the cases (ETA from this run's rate) that counts the failed ones."""

    def __init__(self, total: int, done: int, name: str, enabled: bool):
        from tqdm import tqdm

        self._bar = tqdm(total=total, initial=done, desc=f"campaign {name}", unit="case",
                         file=sys.stderr, disable=not enabled, dynamic_ncols=True)
        self.failed = 0

    def update(self, rows: Sequence[Row]) -> None:
        self.failed += sum(r.values["status"] == "failed" for r in rows)
        if self.failed:
            self._bar.set_postfix(failed=self.failed, refresh=False)
        self._bar.update(len(rows))

    def close(self) -> None:
        self._bar.close()


def _session_info(scheduler: str | None, client: Any) -> dict[str, Any]:
    """What the ``sessions`` attribute records of one run of the campaign."""
    revision, status = provenance.git_state()
    return {"started": provenance.utc_now(), "thermobeam_version": __version__,
            "git_revision": revision, "git_status": status,
            "scheduler": scheduler or "local cluster",
            "workers": 0 if client is None else len(client.nthreads()),
            "history": provenance.invocation("thermobeam.campaigns.engine.run_campaign")}


def _warn(text: str) -> None:
    """The Python API's way of saying what the command line prints as a warning line."""
    warnings.warn(text, UserWarning, stacklevel=3)  # at the caller of run_campaign


def run_campaign(spec: CampaignSpec | str | Path, store: str | Path, *,
                 scheduler: str | None = None, workers: int | None = None,
                 overwrite: bool = False, progress: bool = True,
                 names: ArgumentNames | None = None,
                 warn: Callable[[str], None] | None = None) -> CampaignSummary:
    """Run the campaign ``spec`` (a :class:`CampaignSpec` or the path of its TOML file) into
    the Zarr store ``store`` and return what this run did.

    Everything is checked before any work: the spec, every case (a case whose values the
    scenario or its design assumptions refuse is recorded as failed with the error), the
    store (absent, empty, or the store of this same spec, which is then resumed; another
    campaign's store or any other non-empty directory only with ``overwrite``, which replaces
    it as a whole) and the scheduler.  The cases not done yet run on a local cluster of
    ``workers`` processes (default 2, one thread each) or on the Dask scheduler at
    ``scheduler`` (``tcp://HOST:PORT``); each is written to the store as it finishes.  A case
    that raises is recorded with its error and the others go on.  Above
    :data:`LAZY_SCENARIOS` distinct scenarios, the values refused only together fail their
    cases on the workers instead (:func:`build_cases`).

    Parameters
    ----------
    spec
        The campaign spec, or the path of its TOML file (docs/campaigns.md).
    store
        The Zarr store: absent, empty, or this spec's store (resumed).
    scheduler
        Address of a running Dask scheduler (``tcp://HOST:PORT``) whose workers run the cases;
        default a local cluster.
    workers
        Worker processes of the local cluster (default :data:`DEFAULT_WORKERS`); not with
        ``scheduler``.
    overwrite
        Replace the store as a whole (another spec's, or this one's to start over).
    progress
        A progress bar with ETA on stderr, and the build's progress lines.
    names
        How errors name the store, the scheduler and the workers (default: these names; the
        command line passes its flags).
    warn
        What is told a repaired store or a disk nearly full (default: a UserWarning).

    Returns
    -------
    CampaignSummary
        The cases done, failed and pending, what this run computed and skipped, its session.

    Notes
    -----
    The order is the checks' order: the spec and the cluster's arguments; the store's lock
    (taken before the store is looked at, so that two drivers started together cannot both
    find it new); the store; the cases (built, and refused ones recorded); a resumed store's
    verification and repair; the disk space; the cluster; a new store.
    """
    names = names or ArgumentNames()
    say = warn or _warn
    start = time.perf_counter()
    if not isinstance(spec, CampaignSpec):
        spec = load_spec(spec)
    workers = cluster_size(scheduler, workers, scheduler_key=names.scheduler,
                           workers_key=names.workers)
    log = (lambda text: print(text, file=sys.stderr, flush=True)) if progress else None
    prepare_output(store, overwrite=True, key=names.store)  # a place a store can be, first
    with ExitStack() as stack:
        stack.enter_context(store_lock(store, names.store))
        mode = inspect_store(store, spec.content_sha256, overwrite=overwrite, key=names.store)
        pause_point("campaign-locked")  # test hook: the store is locked, nothing written yet
        built = build_cases(spec, log)
        note = log if log is not None and built.n_cases >= BUILD_NOTE_CASES else None
        layout = _layout(spec, built)
        fill = _outcome_fill(layout)
        per_case, once = layout_bytes(layout)
        st = None
        if mode == "resume":
            if note is not None:  # verifying a million cases takes seconds
                note(f"campaign {spec.name}: verifying the store's {layout.n_cases} cases")
            st, found = CampaignStore.open(store, layout, key=names.store)
            if not found.ok:
                done = ("the damaged cases are marked pending and recomputed now"
                        if found.damaged.any() else "repaired from the spec")
                say(f"campaign store {store}: {found.describe()}: {done}")
            status = st.status()
            needed = per_case * int(np.count_nonzero(status != "done"))
        else:
            status = np.full(layout.n_cases, "pending", dtype=object)
            needed = per_case * layout.n_cases + once
        warning = check_disk_space(store, needed, key=names.store)
        if warning is not None:
            say(f"{warning}: it may fill the disk")
        done_before = int(np.count_nonzero(status == "done"))
        todo = built._todo(status != "done")
        # The scheduler is checked (or the cluster started) before a new store is written.
        client = (stack.enter_context(dask_client(scheduler, workers,
                                                  scheduler_key=names.scheduler))
                  if todo else None)
        if st is None:
            if note is not None:
                note(f"campaign {spec.name}: writing a new store of {layout.n_cases} cases")
            st = CampaignStore.create(store, layout, overwrite=mode == "replace",
                                      key=names.store)
        session = st.add_session(_session_info(scheduler, client))
        bar = _Progress(layout.n_cases, done_before, spec.name, progress)
        stack.callback(bar.close)
        refused = [_failed_row(i, error, error_type, session, fill)
                   for i, (error, error_type) in sorted(built.refused.items())
                   if status[i] != "done"]
        st.write(refused)
        bar.update(refused)
        written, designs = (_execute(client, todo, st, session, fill, bar) if todo
                            else (0, 0))
        counts = st.counts()
    return CampaignSummary(store=str(st.path), session=session, cases=layout.n_cases,
                           done=counts["done"], failed=counts["failed"],
                           pending=counts["pending"], computed=written + len(refused),
                           skipped=done_before, designs=designs,
                           wall_time_s=time.perf_counter() - start)
