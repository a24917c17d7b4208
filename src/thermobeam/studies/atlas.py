"""The robustness atlas of a scenario: every margin of each loop, on two grids, cross-checked.

``thermobeam atlas --preset paper --out DIR [--quick]`` runs the atlas's tasks (one per loop
and grid, :func:`thermobeam.robustness.atlas_task.grid_task`) as the cases of a campaign of
kind ``atlas`` (:func:`atlas_spec`) into ``DIR/store.zarr`` (the campaign store: each task's
margins as variables, its whole result as ``result_json``), then writes ``DIR/atlas.json``
(per loop: the margins under the names of :mod:`thermobeam.robustness.loop_margins`, the grids,
their agreement and the simulation checks), ``DIR/report.md`` and figures from the stored
results.  An interrupted atlas keeps the tasks it finished; the same command resumes it
(``--overwrite`` starts over).  Besides the margins, per loop:

``nominal_rightmost_eigenvalue``   rate of the ideal loop (refined, 1/time)
``saturation_amplitude``           the largest multiple of the initial data (d = 0) brought to
                                   rest with the command held at h*/4 and limited to half its
                                   unsaturated peak (state feedback; ``saturation`` has the
                                   limit, also in N m, and the simulations, or why it was not
                                   computed)
``task_seconds``                   the time of its task on each grid
``shared_from``                    a loop that is the same system as another where some
                                   margins are searched (the applied-predictor loop and the
                                   output feedback): that loop, the keys and the cross-checks
                                   its task supplied (docs/robustness.md §3)

The atlas's ``workers`` / ``scheduler`` say where the tasks ran and ``wall_time_s`` how long.
A margin known only by a bound is written as the bound (``{"below": ...}``, ``{"above":
...}``), a delay margin whose crossing moves with rounding as ``{"unresolved": tau}``, its
computed tau (:meth:`~thermobeam.robustness.margins.Margin.to_json`).
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from thermobeam._core.loop import CLOSED_LOOPS
from thermobeam.campaigns.engine import (
    ArgumentNames,
    CampaignSpec,
    cluster_size,
    run_campaign,
    spec_from_document,
)
from thermobeam.campaigns.store import lock_path
from thermobeam.errors import ParameterError, ThermobeamError
from thermobeam.io.output import atomic_savefig, atomic_write_text, prepare_output
from thermobeam.io.records import jsonable
from thermobeam.reports.plots import _figure
from thermobeam.robustness.atlas_task import (
    DESIGNS,
    MISMATCH,
    MISMATCH_QUICK,
    SHARED_MARGINS,
    GridResult,
    shared_loops,
    with_shared,
)
from thermobeam.robustness.diagnostic import Diagnostic, diagnose
from thermobeam.robustness.loop_margins import SLENDERNESS, LoopMargins
from thermobeam.robustness.margins import SEARCH_FROM, GridAgreement, grid_agreement
from thermobeam.runs.provenance import canonical_json, scenario_configuration
from thermobeam.runs.scenario import Scenario

#: The files of a finished atlas besides its store (written last, from the store).
PRODUCTS = ("atlas.json", "report.md", "margins.png", "rate_vs_period.png")
STORE = "store.zarr"


@dataclass(frozen=True)
class AtlasSettings:
    """Grids (the margins on each, compared; the checks on the last), the loops, the
    mismatched parameters, the horizon of the simulation checks and the Monte Carlo
    (spread, samples, seed)."""

    nx: tuple[int, int] = (120, 160)
    designs: tuple[str, ...] = tuple(DESIGNS)
    mismatch: tuple[str, ...] = MISMATCH
    t_check: float = 30.0
    quick: bool = False
    monte_carlo: tuple[float, int, int] = (0.01, 20, 0)  # spread, samples, seed

    @classmethod
    def quick_settings(cls) -> AtlasSettings:
        """The quick atlas: the paper's two loops, one mismatched parameter, six samples."""
        return cls(designs=CLOSED_LOOPS, mismatch=MISMATCH_QUICK,
                   t_check=30.0, quick=True, monte_carlo=(0.01, 6, 0))


def atlas_spec(scenario: Scenario, settings: AtlasSettings = AtlasSettings()) -> CampaignSpec:
    """The campaign of the atlas's tasks: kind ``atlas``, the scenario as its base (its
    resolved configuration), one case per grid (finest first, with the checks) and loop.

    Parameters
    ----------
    scenario : Scenario
        The scenario (a slender plant; not one with Python callables, which a configuration
        only names).
    settings : AtlasSettings
        The grids, loops, mismatched parameters, checks and Monte Carlo.

    Returns
    -------
    CampaignSpec
        The spec; its content identifies the atlas's store, so that the same atlas resumes.
        Its ``atlas.shared`` lists the loops that leave what they share with another loop
        of the atlas to that loop's task (:func:`~thermobeam.robustness.atlas_task.shared_loops`).
    """
    grids = sorted(settings.nx, reverse=True)
    spread, samples, seed = settings.monte_carlo
    shared = list(shared_loops(settings.designs))
    doc = {"name": f"atlas-{scenario.name}", "base": scenario_configuration(scenario),
           "run": {"kind": "atlas", "loop": "open"},
           "atlas": {"mismatch": list(settings.mismatch), "t_check": settings.t_check,
                     "quick": settings.quick, "mc_spread": spread, "mc_samples": samples,
                     "mc_seed": seed, **({"shared": shared} if shared else {})},
           "axis": [{"key": "atlas.nx", "values": grids},
                    {"key": "atlas.checks", "values": [nx == grids[0] for nx in grids],
                     "zip": True},
                    {"key": "atlas.loop", "values": list(settings.designs)}]}
    return spec_from_document(doc, canonical_json(doc), "atlas", base=scenario)


@dataclass(frozen=True)
class AtlasEntry:
    """One loop of the atlas: its task's result on each grid, coarsest first."""

    name: str
    grids: tuple[GridResult, ...]

    @property
    def fine(self) -> GridResult:
        """The result on the finest grid (the one cross-checked)."""
        return self.grids[-1]

    def agreement(self, key: str) -> GridAgreement:
        """Margin ``key`` on the coarsest and the finest grid, compared (5 %).

        Parameters
        ----------
        key : str
            A margin's name (:mod:`thermobeam.robustness.loop_margins`).
        """
        return grid_agreement(self.nx, self.grids[0].margins.get(key),
                              self.fine.margins.get(key))

    @property
    def nx(self) -> tuple[int, int]:
        """The coarsest and the finest grid."""
        return (self.grids[0].nx, self.fine.nx)

    def saturation_skipped(self, quick: bool) -> str | None:
        """Why the saturation amplitude was not computed (None: it was).

        Parameters
        ----------
        quick : bool
            Whether the atlas is a quick one (which computes none).
        """
        if self.fine.saturation is not None:
            return None
        h = self.fine.margins.max_control_period
        if quick:
            return "a quick atlas computes none"
        if not self.fine.rate < 0:
            return f"the loop itself is unstable (rate {self.fine.rate:.4g})"
        if self.fine.margins.max_measurement_period is not None:
            return ("the saturation runs hold the command alone at h*/4, the sampled "
                    "implementation of the state-feedback loops; this loop samples its "
                    "measurements too")
        return f"no bracketed h* to hold the command at h*/4 (h*: {h.status})"

    def to_json(self, quick: bool) -> dict[str, Any]:
        """The loop's entry of ``atlas.json``.

        Parameters
        ----------
        quick : bool
            Whether the atlas is a quick one (the saturation's reason).
        """
        fine, coarse = self.fine.margins, self.grids[0].margins
        e: dict[str, Any] = {"nominal_rightmost_eigenvalue": self.fine.rate,
                             "nominal_rightmost_eigenvalue_per_grid": [g.rate for g in
                                                                       self.grids]}
        agreement: dict[str, Any] = {}
        details: dict[str, Any] = {}
        for key, m in fine.single():
            e[key] = m.to_json()
            agreement[key] = self.agreement(key).to_dict()
            details[key] = jsonable(m.to_dict())
        if fine.mismatch_margins:
            e["mismatch_margins"] = {mm.parameter: [mm.negative.to_json(),
                                                    mm.positive.to_json()]
                                     for mm in fine.mismatch_margins}
            agreement["mismatch_margins"] = {
                mm.parameter: [grid_agreement(self.nx, getattr(coarse.mismatch_of(
                    mm.parameter), side, None), getattr(mm, side)).to_dict()
                    for side in ("negative", "positive")] for mm in fine.mismatch_margins}
            details["mismatch_margins"] = [[jsonable(mm.negative.to_dict()),
                                            jsonable(mm.positive.to_dict())]
                                           for mm in fine.mismatch_margins]
        skipped = self.saturation_skipped(quick)
        e["saturation_amplitude"] = (None if skipped is not None
                                     else self.fine.saturation["amplitude"])
        e["saturation"] = {"skipped": skipped} if skipped is not None else self.fine.saturation
        e["grid_agreement"] = agreement
        e["details"] = details
        e["cross_checks"] = self.fine.cross_checks
        if self.fine.monte_carlo is not None:
            e["monte_carlo"] = self.fine.monte_carlo
        e["task_seconds"] = [g.seconds for g in self.grids]
        if self.fine.shared_from is not None:
            e["shared_from"] = {"loop": self.fine.shared_from,
                                "keys": [*SHARED_MARGINS, "mismatch_margins", "monte_carlo"],
                                "cross_checks": list(SHARED_MARGINS)}
        return jsonable(e)


def _out_dir(out_dir: str | Path, overwrite: bool) -> tuple[Path, bool]:
    """The atlas's directory and whether it resumes: absent or empty (new), holding only an
    unfinished atlas (its store, and the report and figures of a run stopped before its last
    file, atlas.json: resumed), or anything else only with ``overwrite``.  With ``overwrite``
    only the finished atlas's last file goes now (atlas.json, which the store can give again:
    a run that fails its later checks leaves an unfinished atlas that resumes); the store is
    replaced by the campaign under its lock, after its checks, and anything else once the
    tasks are done (:func:`_clear_foreign`)."""
    target = Path(out_dir).expanduser()
    present = ({p.name for p in target.iterdir()} if target.is_dir() else set())
    if not present or overwrite:  # what will be written or replaced: every check of a new one
        out = prepare_output(out_dir, overwrite=overwrite, key="--out")
        if overwrite and (out / "atlas.json").exists():
            (out / "atlas.json").unlink()
        return out, False
    out = target.resolve()  # resumed in place (the current directory too): nothing replaced
    if "atlas.json" in present:
        raise ParameterError("--out", "holds a finished atlas: pass --overwrite to replace it",
                             str(out_dir))
    if not present <= _own(out):
        raise ParameterError("--out", "is a non-empty directory that is not an unfinished "
                             "atlas: pass --overwrite to replace it", str(out_dir))
    return out, True


def _own(out: Path) -> set[str]:
    """The names of what an atlas keeps in ``out``: its store, the store's lock, its files."""
    return {STORE, lock_path(out / STORE).name, *PRODUCTS}


def _clear_foreign(out: Path) -> None:
    """Remove what is not the atlas's from ``out`` (an overwritten directory's other files)."""
    own = _own(out)
    for entry in out.iterdir():
        if entry.name not in own:
            shutil.rmtree(entry) if entry.is_dir() else entry.unlink()


def _stored_results(store: Path) -> list[GridResult]:
    """Every finished task of the atlas's store, in case order."""
    import xarray as xr

    with xr.open_zarr(store) as ds:
        status = ds["status"].values
        texts = ds["result_json"].values
        errors = ds["error"].values
    failed = [f"case {i}: {errors[i]}" for i in range(status.size) if status[i] != "done"]
    if failed:
        raise ThermobeamError(f"atlas: {len(failed)} of {status.size} tasks did not finish "
                              f"({'; '.join(failed[:3])}); the store {store} keeps the others: "
                              "run the same command again to retry them")
    return [GridResult.from_json(str(t)) for t in texts]


def run_atlas(scenario: Scenario, out_dir: str | Path, settings: AtlasSettings = AtlasSettings(),
              *, log: Callable[[str], None] = lambda m: None, overwrite: bool = False,
              scheduler: str | None = None, workers: int | None = 1,
              progress: bool = False) -> dict[str, Any]:
    """Compute the atlas and write ``atlas.json``, ``report.md`` and figures beside its
    campaign store ``store.zarr`` (module docstring).

    Parameters
    ----------
    scenario : Scenario
        The scenario (a slender plant).
    out_dir : str or pathlib.Path
        The atlas's directory: new, or an unfinished atlas of the same scenario and settings
        (resumed: the finished tasks are not recomputed).
    settings : AtlasSettings
        Grids, loops, mismatched parameters, checks and Monte Carlo.
    log : callable
        Receives progress lines: each task's log when the atlas is written.
    overwrite : bool
        Start over in a directory that holds anything (a finished atlas included).
    scheduler : str, optional
        Address of a running Dask scheduler whose workers run the tasks.
    workers : int, optional
        Worker processes of the local Dask cluster (default 1).
    progress : bool
        A progress bar of the tasks, with ETA, on stderr.

    Returns
    -------
    dict
        The content of ``atlas.json``.
    """
    start = time.perf_counter()
    workers = cluster_size(scheduler, workers, scheduler_key="--scheduler",
                           workers_key="--workers")
    spec = atlas_spec(scenario, settings)
    out, resumed = _out_dir(out_dir, overwrite)
    store = out / STORE
    log(f"{'resuming' if resumed else 'running'} the atlas's {spec.n_cases} tasks in {store}")
    summary = run_campaign(spec, store, scheduler=scheduler, workers=workers, progress=progress,
                           overwrite=overwrite,
                           names=ArgumentNames("--out", "--scheduler", "--workers"), warn=log)
    if overwrite:
        _clear_foreign(out)
    results = _stored_results(store)
    for r in results:
        for line in r.log:
            log(f"{r.name} nx={r.nx}: {line}")
    by_task = {(r.name, r.nx): r for r in results}
    by_task = {key: r if r.shared_from is None
               else with_shared(r, by_task[(r.shared_from, r.nx)])
               for key, r in by_task.items()}
    entries = [AtlasEntry(name, tuple(by_task[(name, nx)] for nx in sorted(settings.nx)))
               for name in settings.designs]
    atlas: dict[str, Any] = {"scenario": scenario.name, "grids": sorted(settings.nx),
                             "quick": settings.quick,
                             "loops": {e.name: e.to_json(settings.quick) for e in entries},
                             "notes": [f"{e.name}: no saturation_amplitude: "
                                       f"{e.saturation_skipped(settings.quick)}."
                                       for e in entries
                                       if e.saturation_skipped(settings.quick) is not None]
                             + [f"{e.name}: {', '.join(SHARED_MARGINS)}, the mismatch margins, "
                                "the Monte Carlo and these margins' checks are those of "
                                f"{e.fine.shared_from}, computed once: without an input delay "
                                "or a sampled measurement the two loops are one system."
                                for e in entries if e.fine.shared_from is not None]}
    diagnostics = _diagnostics(scenario)
    atlas["diagnostic"] = {plant: d.to_dict() for plant, d in diagnostics.items()}
    atlas["blade_mu"] = None if scenario.blade is None else scenario.blade.mu_phys
    atlas["workers"] = workers
    atlas["scheduler"] = scheduler
    atlas["tasks_computed"] = summary.computed
    atlas["tasks_resumed"] = summary.skipped
    atlas["wall_time_s"] = time.perf_counter() - start
    figures = _figures(out, atlas, {e.name: e.fine.margins for e in entries})
    atomic_write_text(out / "report.md", _report(atlas, figures, diagnostics))
    atomic_write_text(out / "atlas.json", json.dumps(jsonable(atlas), indent=2))  # last: done
    return atlas


def _diagnostics(scenario: Scenario) -> dict[str, Diagnostic]:
    """Can a delay-robust design exist (thermobeam.robustness.diagnostic): on the scenario's plant,
    and
    for a blade also on the other one of the slender and the full plant."""
    out = {scenario.model.kind: diagnose(scenario)}
    if scenario.blade is not None:
        other = "timoshenko" if scenario.model.kind == "slender" else "slender"
        alt = scenario.with_overrides({"model": {"kind": other, "mu": None,
                                                 "root_damping": 0.0}})
        if other == "timoshenko" or alt.blade.damping.loss_factor == 0:
            out[other] = diagnose(alt)
    return out


def _figures(out: Path, atlas: dict[str, Any], fine: dict[str, LoopMargins]) -> list[str]:
    names = []
    keys = ("max_control_period", "max_measurement_period", "max_control_only_period",
            "input_delay_margin", "measurement_delay_margin")
    fig = _figure(figsize=(9, 4.5))
    ax = fig.add_subplot(1, 1, 1)
    loops = list(atlas["loops"])
    width = 0.8 / max(1, len(loops))
    for i, name in enumerate(loops):
        e = atlas["loops"][name]
        vals = []
        for k in keys:
            v = e.get(k)
            vals.append(v if isinstance(v, float) else (v.get("below") if isinstance(v, dict)
                                                         and "below" in v else np.nan))
        ax.bar(np.arange(len(keys)) + i * width, vals, width, label=name)
    ax.set_yscale("log")
    ax.set_xticks(np.arange(len(keys)) + 0.4 - width / 2, [k.replace("_", " ") for k in keys],
                  rotation=15, fontsize=7)
    ax.set_ylabel("margin (time units; bars at 1e-6: below the search floor)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    atomic_savefig(fig, out / "margins.png", dpi=110)
    names.append("margins.png")
    fig = _figure(figsize=(7, 4.5))
    ax = fig.add_subplot(1, 1, 1)
    for name, m in fine.items():
        b = m.max_control_period
        if b.rates:
            h, r = np.array(sorted(b.rates)).T
            ax.semilogx(h, r, "o-", ms=3, label=name)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("sampling period h (time units)")
    ax.set_ylabel("rate log(rho)/h of the one-period map")
    ax.legend(fontsize=7)
    fig.tight_layout()
    atomic_savefig(fig, out / "rate_vs_period.png", dpi=110)
    names.append("rate_vs_period.png")
    return names


def _fmt(v: Any) -> str:
    if v is None:
        return "—"
    if isinstance(v, dict):
        if "unresolved" in v:  # a crossing that rounding moves: its tau as computed
            return f"unresolved (computed {v['unresolved']:.3g})"
        if "below" in v:
            return f"< {v['below']:.3g}"
        if "above" in v:
            return f"> {v['above']:.3g}" if isinstance(v["above"], float) else "none found"
        return "unstable"
    return f"{v:.4g}"


def _cells(entry: dict[str, Any], keys: tuple[str, ...]) -> list[str]:
    """A loop's margins ``keys`` as table cells, marked ✓ where the two grids agree."""
    cells = []
    for k in keys:
        ag = entry.get("grid_agreement", {}).get(k)
        converged = isinstance(ag, dict) and ag.get("converged")
        cells.append(_fmt(entry.get(k)) + (" ✓" if converged else ""))
    return cells


def _report(atlas: dict[str, Any], figures: list[str],
            diagnostics: dict[str, Diagnostic]) -> str:
    nx = atlas["grids"]
    lines = [f"# Robustness atlas: {atlas['scenario']}", "",
             f"Grids nx = {nx[0]} and {nx[1]} (values on nx = {nx[1]}; agreement within 5 % "
             "is marked ✓).  Times in the scenario's units (t = omega0* t*).  Definitions and "
             "methods: docs/robustness.md.", ""]
    keys = ("nominal_rightmost_eigenvalue", "max_control_period", "max_measurement_period",
            "max_control_only_period", "input_delay_margin", "input_delay_margin_spectrum",
            "measurement_delay_margin")
    lines.append("| loop | " + " | ".join(k.replace("_", " ") for k in keys) + " |")
    lines.append("|---" * (len(keys) + 1) + "|")
    for name, e in atlas["loops"].items():
        lines.append(f"| {name} | " + " | ".join(_cells(e, keys)) + " |")
    lines += ["", "## Can a delay-robust design exist? (docs/real_blade.md)", "",
              "The high-frequency chains in closed form, the open-loop unstable spectrum on two "
              "grids and the verdict per actuation; the margins above can only be as good as "
              "this allows.", "", "```"]
    for d in diagnostics.values():
        lines += d.lines()
    lines += ["```"]
    lines += ["", "## Parameter mismatch (largest relative error, each sign)", ""]
    params = sorted({p for e in atlas["loops"].values() for p in e.get("mismatch_margins", {})})
    lines.append("| loop | " + " | ".join(params) + " |")
    lines.append("|---" * (len(params) + 1) + "|")
    for name, e in atlas["loops"].items():
        mm = e.get("mismatch_margins", {})
        lines.append(f"| {name} | " + " | ".join(
            f"{_fmt(mm[p][0])} / {_fmt(mm[p][1])}" if p in mm else "—" for p in params) + " |")
    lines += ["", "## Saturation", "",
              "The largest multiple of the initial data (d = 0) brought to rest with the "
              "command held at h*/4 and |U| limited to half its unsaturated peak.", "",
              "| loop | amplitude | u_max (U_g) | disk torque limit (N m) | period |",
              "|---|---|---|---|---|"]
    for name, e in atlas["loops"].items():
        sat = e.get("saturation") or {}
        if "u_max" in sat:
            amp = sat["amplitude"]
            shown = _fmt(amp) if amp is not None else (
                f"< {sat['tried'][0][0]:g}" if sat.get("status") == "unstable-at-start"
                and sat.get("tried") else "—")
            lines.append(f"| {name} | {shown} | {_fmt(sat['u_max'])} | "
                         f"{_fmt(sat.get('u_max_Nm'))} | {_fmt(sat['control_period'])} |")
    if any(k in e for e in atlas["loops"].values() for k in SLENDERNESS):
        lines += ["", "## Slenderness: the loop on the full Timoshenko plant", "",
                  "The largest rotary inertia mu with the loop stable on the full plant "
                  f"(searched from 1e-12; the blade's mu is {atlas['blade_mu']:.3g}), with the "
                  "paper's root "
                  "moment and with the matched root damper (docs/timoshenko.md).  Below "
                  "mu = 1e-4 the grids do not resolve the rotation branch of the undamped "
                  "plant, so a bound below that is not a converged number.", "",
                  "| loop | paper root | with the root damper |", "|---|---|---|"]
        for name, e in atlas["loops"].items():
            lines.append(f"| {name} | " + " | ".join(_cells(e, tuple(SLENDERNESS))) + " |")
    lines += ["", "## Joint mismatch (Monte Carlo)", "",
              "| loop | spread | samples | fraction stable | rate (min / median / max) | "
              "peak abs(X) median | peak abs(U) median |", "|---|---|---|---|---|---|---|"]
    for name, e in atlas["loops"].items():
        mc = e.get("monte_carlo")
        if mc:
            r, x, u = mc["rate_quartiles"], mc["X_peak_quartiles"], mc["U_peak_quartiles"]
            lines.append(f"| {name} | {mc['spread']:g} | {mc['n']} | "
                         f"{mc['fraction_stable']:.2f} | {_fmt(r[0])} / {_fmt(r[2])} / "
                         f"{_fmt(r[4])} | {_fmt(x[2] if x else None)} | "
                         f"{_fmt(u[2] if u else None)} |")
    lines += ["", "## Cross-checks by simulation (0.8x and 1.25x each margin)", ""]
    for name, e in atlas["loops"].items():
        for k, c in e.get("cross_checks", {}).items():
            if "skipped" in c:
                lines.append(f"* {name}, {k}: not simulated ({c['skipped']}).")
            else:
                verdict = "passed" if c["passed"] else "FAILED"
                lines.append(f"* {name}, {k}: rate {_fmt(c['below_rate'])} at "
                             f"{_fmt(c['below'])}, {_fmt(c['above_rate'])} at "
                             f"{_fmt(c['above'])}: {verdict}.")
    lines += ["", "## Figures", ""] + [f"![{f}]({f})" for f in figures]
    lines += ["", "## Notes", ""] + [f"* {n}" for n in atlas["notes"]]
    where = (f"the Dask cluster of {atlas['scheduler']}" if atlas.get("scheduler")
             else f"{atlas.get('workers', 1)} worker process(es)")
    resumed = atlas.get("tasks_resumed", 0)
    lines += ["", f"Wall time {atlas['wall_time_s']:.0f} s on {where}, computing "
              f"{atlas.get('tasks_computed', 0)} tasks"
              + (f" ({resumed} finished before, resumed from the store)" if resumed else "")
              + "; each loop's tasks (seconds per grid) are in atlas.json, `task_seconds`.", ""]
    return "\n".join(lines)


__all__ = ["DESIGNS", "SEARCH_FROM", "AtlasEntry", "AtlasSettings", "atlas_spec",
           "run_atlas"]
