"""The robustness atlas of a scenario: every margin of each loop, on two grids, cross-checked.

``thermobeam atlas --preset paper --out DIR [--quick]`` writes ``DIR/atlas.json`` (per loop:
the margins under the names below, the grids, their agreement and the simulation checks),
``DIR/report.md``, figures and ``DIR/store.zarr`` (the same margins and the Monte Carlo
samples as one xarray Dataset, :func:`_store`).  Names (one per quantity, as in the JSON):

``nominal_rightmost_eigenvalue``   rate of the ideal loop (refined, 1/time)
``max_control_period``             h*: command held and measurements sampled (one clock);
                                   state feedback: its command held
``max_measurement_period``         h*: measurements only sampled (output feedback)
``max_control_only_period``        h*: command only held (output feedback)
``input_delay_margin``             tau* of the input (loop transfer, Nyquist)
``input_delay_margin_spectrum``    the same from the transport-line spectrum (state feedback)
``measurement_delay_margin``       tau* of the three measurements (Nyquist)
``mismatch_margins``               parameter -> [largest negative delta, largest positive]
``saturation_amplitude``           the largest multiple of the initial data (d = 0) brought to
                                   rest with the command held at h*/4 and limited to half its
                                   unsaturated peak (state feedback; ``saturation`` has the
                                   limit, also in N m, and the simulations)
``slenderness_margin``             the largest rotary inertia mu with the loop stable on the
                                   full Timoshenko plant (the blade; docs/timoshenko.md),
                                   searched from 1e-12; ``slenderness_margin_damped`` the same
                                   with the root damper Phi_x(1) = u1 - sqrt(mu) Phi_t(1)

Per loop also ``task_seconds`` (the time of its task on each grid, :class:`GridTask`); the
atlas's ``workers`` / ``scheduler`` say where the tasks ran and ``wall_time_s`` how long.

A margin below the search floor (``robustness.margins.PERIOD_FROM`` = 1e-5/2^10 for periods; 1e-6
for mismatch) is reported as its bound, ``{"below": ...}``; one beyond the search range as
``{"above": ...}``.  Loops: the paper's state and output feedback
and the robustified implementations and designs (:data:`DESIGNS`).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from thermobeam._core.loop import CLOSED_LOOPS, Loop
from thermobeam.campaigns.engine import cluster_size, dask_client
from thermobeam.campaigns.store import seal_arrays
from thermobeam.design.observer import measurement_map
from thermobeam.io.output import RunDirectory, atomic_savefig, atomic_write_text, prepare_output
from thermobeam.io.records import jsonable
from thermobeam.plant.timoshenko import TimoshenkoModel
from thermobeam.reports.plots import _figure
from thermobeam.robustness.baselines import kalman_observer, lqr_feedback
from thermobeam.robustness.diagnostic import Diagnostic, diagnose
from thermobeam.robustness.full_plant import full_plant_loop, model_at
from thermobeam.robustness.loop_margins import (
    SLENDERNESS,
    LoopMargins,
    MarginSettings,
    compute_margins,
)
from thermobeam.robustness.loops import Implementation, LinearLoop, simulate_loop
from thermobeam.robustness.margins import (
    SEARCH_FROM,
    Margin,
    cross_check,
    delay_implementation,
    grid_agreement,
    joint_mismatch,
    period_implementation,
    saturation_amplitude,
)
from thermobeam.robustness.mismatch import mismatched_loop
from thermobeam.runs.run import build_plant, design_loop, state_feedback_design
from thermobeam.runs.scenario import Scenario


@dataclass(frozen=True)
class Variant:
    """A loop of the atlas: the base loop, design overrides, and how it is implemented
    (:class:`~thermobeam.robustness.loops.LinearLoop` options)."""

    base: str
    overrides: dict[str, Any] = field(default_factory=dict)
    filter_bandwidth: float | None = None
    observer_input: str = "command"
    measurement_hold: str = "zero-order"


#: The paper's loops and the robustified ones.
DESIGNS: dict[str, Variant] = {
    "state-feedback": Variant("state-feedback"),
    "output-feedback": Variant("output-feedback"),
    "output-feedback-applied-predictor": Variant("output-feedback", observer_input="applied",
                                                 measurement_hold="predictor"),
    "output-feedback-filtered": Variant("output-feedback", filter_bandwidth=100.0),
    "state-feedback-c1bar-2": Variant("state-feedback", {"c1bar": 2.0}),
    "lqr": Variant("lqr"),
    "lqg": Variant("lqg"),
}
#: The baselines' tuning: the backstepping design's rates (law 1, observer error 2).
BASELINE_RATES = (1.0, 2.0)
MISMATCH = ("E", "G", "rho", "J", "kappa", "k1", "Q2", "c")
MISMATCH_QUICK = ("c",)


@dataclass(frozen=True)
class AtlasSettings:
    """Grids (the margins on each, compared), the loops, the mismatched parameters and the
    horizon of the simulation checks."""

    nx: tuple[int, int] = (120, 160)
    designs: tuple[str, ...] = tuple(DESIGNS)
    mismatch: tuple[str, ...] = MISMATCH
    t_check: float = 30.0
    quick: bool = False
    monte_carlo: tuple[float, int, int] = (0.01, 20, 0)  # spread, samples, seed

    @classmethod
    def quick_settings(cls) -> AtlasSettings:
        return cls(designs=CLOSED_LOOPS, mismatch=MISMATCH_QUICK,
                   t_check=30.0, quick=True, monte_carlo=(0.01, 6, 0))


def _loop(scenario: Scenario, name: str, nx: int, cache: dict) -> tuple[LinearLoop, Any]:
    """The loop ``name`` of :data:`DESIGNS` on the scenario's plant at ``nx``, and the plant."""
    v = DESIGNS[name]
    sc = scenario.with_overrides({"design": v.overrides}) if v.overrides else scenario
    plant = build_plant(sc, nx=nx)
    if v.base in ("lqr", "lqg"):
        return _baseline(v.base, plant, name, cache), plant
    d = design_loop(sc, "output-feedback", plant, cache=cache)
    if v.base == Loop.STATE_FEEDBACK:
        d = state_feedback_design(d)
    lp = LinearLoop.from_design(d, name=name, filter_bandwidth=v.filter_bandwidth)
    if lp.has_observer:
        lp = lp.with_options(observer_input=v.observer_input,
                             measurement_hold=v.measurement_hold)
    return lp, plant


def _baseline(kind: str, plant: Any, name: str, cache: dict) -> LinearLoop:
    """LQR (``"lqr"``) or LQR + Kalman (``"lqg"``) on the same plant and measurements, tuned
    to the backstepping design's rates (:data:`BASELINE_RATES`); the Kalman filter weighs the
    u(0) channel by p2^2 (u(0) = q d + p2 X is p2 times larger than the other channels)."""
    key = ("baseline-law", plant.grid.N, plant.system.fingerprint())
    if key not in cache:
        cache[key] = lqr_feedback(plant, decay_rate=BASELINE_RATES[0])
    law = cache[key]
    keep = np.r_[0: plant.layout.d.start]
    C = measurement_map(plant)
    if kind == "lqr":
        return LinearLoop(name, plant.A, plant.B, C, law.F, keep)
    p2 = float(np.asarray(plant.system.p2)[0, 0]) or 1.0
    obs = kalman_observer(plant, decay_rate=BASELINE_RATES[1], V=[1.0, 1.0, p2**2])
    return LinearLoop(name, plant.A, plant.B, C, law.F, keep, L=obs.L,
                      A_o=plant.A - obs.L @ C)


def _on_full_plant(scenario: Scenario, lp: LinearLoop, plant: Any, mu: float,
                   damped: bool) -> LinearLoop:
    """``lp`` on the full Timoshenko plant with rotary inertia ``mu`` (u1 from the state;
    ``damped``: the matched root damper sqrt(mu) Phi_t(1))."""
    model = TimoshenkoModel.from_blade(scenario.blade)
    return full_plant_loop(lp, plant, model_at(model, mu, matched_damper=damped))


def _initial(lp: LinearLoop, seed: int = 0) -> np.ndarray:
    """A seeded random loop state on the d-off states (d = 0): it excites every mode, so
    that a simulation shows the growth of an unstable mode that smooth initial data would
    leave at round-off level within the horizon."""
    s = lp.system()
    z = np.zeros(s.M.shape[0])
    z[s.keep] = np.random.default_rng(seed).standard_normal(s.keep.size)
    return z


@dataclass(frozen=True)
class GridTask:
    """One task of the atlas: the margins of loop ``name`` on grid ``nx`` and, on the finest
    grid (``checks``), its simulation cross-checks, saturation and Monte Carlo."""

    name: str
    nx: int
    checks: bool


@dataclass(frozen=True)
class GridResult:
    """What a :class:`GridTask` found: the loop's ``rate``, its ``margins`` (all
    ``UNSTABLE_NOMINAL`` when the ideal loop is unstable), ``saturation`` / ``cross_checks`` /
    ``monte_carlo`` (the checks task only; None otherwise), its ``log`` lines and the
    ``seconds`` it took."""

    task: GridTask
    rate: float
    margins: LoopMargins
    saturation: dict[str, Any] | None
    cross_checks: dict[str, Any] | None
    monte_carlo: dict[str, Any] | None
    log: tuple[str, ...]
    seconds: float


def grid_task(scenario: Scenario, task: GridTask, settings: AtlasSettings) -> GridResult:
    """Run one :class:`GridTask` (in this process or on a Dask worker: it depends only on its
    arguments)."""
    start = time.perf_counter()
    lines: list[str] = []

    def note(msg: str) -> None:  # the task's own clock: its log is printed when it is done
        lines.append(f"{time.perf_counter() - start:6.1f} s {msg}")

    lp, plant = _loop(scenario, task.name, task.nx, {})
    r = lp.rate()
    note(f"rate {r:.5f}")
    margins = compute_margins(lp, MarginSettings(mismatch=settings.mismatch),
                              scenario=scenario, plant=plant, log=note)
    sat = checks = mc = None
    if task.checks:
        h = margins.max_control_period
        if not lp.has_observer and h.found and not settings.quick:
            sat = _saturation(scenario, lp, plant, h.value / 4, note)
        stable = r < 0
        checks = (_cross_checks(lp, margins, settings.t_check, note,
                                full_plant=(scenario, plant)) if stable else {})
        if stable and settings.mismatch:
            mc = _monte_carlo(scenario, lp, plant, settings, note)
    return GridResult(task, r, margins, sat, checks, mc, tuple(lines),
                      time.perf_counter() - start)


def _tasks(settings: AtlasSettings) -> list[GridTask]:
    """The atlas's tasks, longest first (each loop's checks grid, then the others, finest
    first): the order a cluster starts them in."""
    fine = settings.nx[-1]
    out = [GridTask(name, fine, True) for name in settings.designs]
    out += [GridTask(name, nx, False) for nx in sorted(settings.nx[:-1], reverse=True)
            for name in settings.designs]
    return out


def _results(scenario: Scenario, settings: AtlasSettings, tasks: list[GridTask],
             scheduler: str | None, workers: int | None, log: Callable[[str], None]
             ) -> list[GridResult]:
    """Run ``tasks``: here, one after the other (one local worker, no scheduler), or on a
    Dask cluster (:func:`thermobeam.campaigns.engine.dask_client`); each task's log is printed as it
    finishes."""
    def report(res: GridResult) -> None:
        where = f"{res.task.name} nx={res.task.nx}"
        for line in res.log:
            log(f"{where}: {line}")
        log(f"{where}: done in {res.seconds:.1f} s")

    done: list[GridResult] = []
    if scheduler is None and workers == 1:
        for t in tasks:
            done.append(grid_task(scenario, t, settings))
            report(done[-1])
        return done
    from distributed import as_completed

    with dask_client(scheduler, workers or 1, scheduler_key="--scheduler") as client:
        futures = [client.submit(grid_task, scenario, t, settings, pure=False,
                                 priority=len(tasks) - i) for i, t in enumerate(tasks)]
        try:
            for f in as_completed(futures, loop=client.loop):
                done.append(f.result())
                report(done[-1])
        finally:
            client.cancel(futures)
    return done


def run_atlas(scenario: Scenario, out_dir: str | Path, settings: AtlasSettings = AtlasSettings(),
              *, log: Callable[[str], None] = lambda m: None, overwrite: bool = False,
              scheduler: str | None = None, workers: int | None = 1) -> dict[str, Any]:
    """Compute the atlas and write ``atlas.json``, ``report.md``, figures and ``store.zarr``
    (returns the JSON content).  Its tasks (:class:`GridTask`, one per loop and grid) run
    here one after the other (``workers=1``, the default), on a local Dask cluster of
    ``workers`` processes, or on the cluster of ``scheduler``."""
    start = time.perf_counter()
    workers = cluster_size(scheduler, workers, scheduler_key="--scheduler",
                           workers_key="--workers")
    prepare_output(out_dir, overwrite=overwrite, key="--out")
    tasks = _tasks(settings)
    by_task = {r.task: r for r in _results(scenario, settings, tasks, scheduler, workers, log)}
    atlas: dict[str, Any] = {"scenario": scenario.name, "grids": list(settings.nx),
                             "quick": settings.quick, "loops": {}, "notes": []}
    rates_for: dict[str, LoopMargins] = {}
    margins_for: dict[str, list[LoopMargins]] = {}
    for name in settings.designs:
        grids = [by_task[GridTask(name, nx, nx == settings.nx[-1])] for nx in settings.nx]
        per_grid, rates, last = [g.margins for g in grids], [g.rate for g in grids], grids[-1]
        entry: dict[str, Any] = {"nominal_rightmost_eigenvalue": rates[-1],
                                 "nominal_rightmost_eigenvalue_per_grid": rates}
        fine, coarse = per_grid[-1], per_grid[0]
        agreement: dict[str, Any] = {}
        details: dict[str, Any] = {}
        for key, m in fine.single():
            entry[key] = m.to_json()
            agreement[key] = grid_agreement(settings.nx, coarse.get(key), m).to_dict()
            details[key] = jsonable(m.to_dict())
        if fine.mismatch_margins:
            entry["mismatch_margins"] = {mm.parameter: [mm.negative.to_json(),
                                                        mm.positive.to_json()]
                                         for mm in fine.mismatch_margins}
            agreement["mismatch_margins"] = {
                mm.parameter: [grid_agreement(settings.nx, getattr(coarse.mismatch_of(
                    mm.parameter), side, None), getattr(mm, side)).to_dict()
                    for side in ("negative", "positive")] for mm in fine.mismatch_margins}
            details["mismatch_margins"] = [[jsonable(mm.negative.to_dict()),
                                            jsonable(mm.positive.to_dict())]
                                           for mm in fine.mismatch_margins]
        entry["saturation_amplitude"] = None
        entry["saturation"] = {"skipped": "no stable sampled implementation"}
        if last.saturation is not None:
            entry["saturation_amplitude"] = last.saturation["amplitude"]
            entry["saturation"] = last.saturation
        entry["grid_agreement"] = agreement
        entry["details"] = details
        entry["cross_checks"] = last.cross_checks
        if last.monte_carlo is not None:
            entry["monte_carlo"] = last.monte_carlo
        entry["task_seconds"] = [g.seconds for g in grids]
        rates_for[name] = fine
        margins_for[name] = per_grid
        atlas["loops"][name] = entry
    atlas["notes"].append(
        "saturation_amplitude needs a stable held implementation of the command: it is "
        "computed for the state-feedback loops (not with --quick); the output-feedback "
        "loops' held implementations are stable only below periods too small to simulate.")
    diagnostics = _diagnostics(scenario)
    atlas["diagnostic"] = {plant: d.to_dict() for plant, d in diagnostics.items()}
    atlas["workers"] = workers
    atlas["scheduler"] = scheduler
    atlas["wall_time_s"] = time.perf_counter() - start
    with RunDirectory(out_dir, overwrite=overwrite, key="--out") as run:
        atomic_write_text(run.path / "atlas.json", json.dumps(jsonable(atlas), indent=2))
        figures = _figures(run.path, atlas, rates_for)
        # Zarr format 2, as the campaign store (its string arrays have a stable encoding)
        _store(atlas, margins_for, settings).to_zarr(run.path / "store.zarr", mode="w",
                                                       zarr_format=2, consolidated=True,
                                                       write_empty_chunks=True)
        # every array's digest, as stored: `thermobeam campaign --verify DIR` checks them
        seal_arrays(run.path / "store.zarr")
        atomic_write_text(run.path / "report.md", _report(atlas, figures, diagnostics))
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


def _initial_state(scenario: Scenario, plant: Any) -> np.ndarray:
    """The scenario's initial data on ``plant`` with d = 0 (the margins are of the d-off
    loop)."""
    ini = scenario.initial_values()
    return plant.initial_state(ini["xi0"], ini["eta0"], ini["u0"], ini["z0"], ini["X0"],
                               0 * np.asarray(ini["d0"], dtype=float))


def _store(atlas: dict[str, Any], margins_for: dict[str, list[LoopMargins]],
           settings: AtlasSettings):
    """The atlas as one xarray Dataset (``DIR/store.zarr``): every margin per ``loop`` and
    ``grid`` (its value, NaN where not bracketed, with ``<name>_status``, ``_lower``,
    ``_upper``: :meth:`Margin.stored`), the mismatch margins per ``parameter`` and ``sign``,
    and the Monte Carlo samples per ``loop`` and ``sample`` (each parameter's delta, the rate,
    peak |X|, peak |U|).  Names as in ``atlas.json``."""
    import xarray as xr

    loops, grids = list(margins_for), list(settings.nx)
    keys = sorted({k for pg in margins_for.values() for m in pg for k, _ in m.single()})
    params = list(settings.mismatch)
    shape = (len(loops), len(grids))
    data: dict[str, Any] = {}
    for k in keys:
        cols = {suffix: np.full(shape, np.nan, dtype=float if kind is float else object)
                for suffix, _, kind in Margin.STORED}
        for i, name in enumerate(loops):
            for j, m in enumerate(margins_for[name]):
                for suffix, v in Margin.stored(m.get(k)).items():
                    cols[suffix][i, j] = v
        for suffix, arr in cols.items():
            data[k + suffix] = (("loop", "grid"), arr)
    mm = np.full(shape + (len(params), 2), np.nan)
    for i, name in enumerate(loops):
        for j, m in enumerate(margins_for[name]):
            for pair in m.mismatch_margins:
                for side, b in enumerate((pair.negative, pair.positive)):
                    mm[i, j, params.index(pair.parameter), side] = Margin.stored(b)[""]
    data["mismatch_margin"] = (("loop", "grid", "parameter", "sign"), mm)
    data["nominal_rightmost_eigenvalue"] = (("loop", "grid"), np.array(
        [atlas["loops"][n]["nominal_rightmost_eigenvalue_per_grid"] for n in loops]))
    n = settings.monte_carlo[1]
    mc = {k: np.full((len(loops), n), np.nan) for k in ("rate", "X_peak", "U_peak")}
    deltas = np.full((len(loops), n, len(params)), np.nan)
    for i, name in enumerate(loops):
        s = atlas["loops"][name].get("monte_carlo", {}).get("samples")
        if s:
            mc["rate"][i], mc["X_peak"][i], mc["U_peak"][i] = (s["rates"], s["X_peaks"],
                                                              s["U_peaks"])
            deltas[i] = np.asarray(s["deltas"])
    for k, v in mc.items():
        data[f"monte_carlo_{k}"] = (("loop", "sample"), v)
    data["monte_carlo_delta"] = (("loop", "sample", "parameter"), deltas)
    ds = xr.Dataset(data, coords={"loop": loops, "grid": grids, "parameter": params,
                                  "sign": [-1, 1], "sample": np.arange(n)})
    ds.attrs.update(scenario=atlas["scenario"], quick=int(atlas["quick"]),
                    atlas_json="atlas.json", wall_time_s=float(atlas["wall_time_s"]))
    return ds


def _saturation(scenario: Scenario, lp: LinearLoop, plant: Any, period: float,
                log: Callable[[str], None], t_final: float = 10.0) -> dict[str, Any]:
    """The largest multiple of the scenario's initial data (d = 0) that the state feedback,
    its command held at ``period`` (h*/4) and limited to half the unsaturated peak |U|,
    brings to rest within ``t_final``; the limit also as a disk torque in N m."""
    z0 = _initial_state(scenario, plant)
    impl = Implementation(control_period=period)
    peak = float(np.abs(simulate_loop(lp, impl, z0, t_final).U).max())
    u_max = 0.5 * peak
    res = saturation_amplitude(lp, impl, z0, u_max, t_final, start=0.5, rtol=0.05)
    out = {"amplitude": res.amplitude, "status": res.status, "u_max": u_max,
           "unsaturated_peak_U": peak, "control_period": period, "t_final": t_final,
           "tried": [list(a) for a in res.amplitudes]}
    if scenario.blade is not None:
        b = scenario.blade
        # U_g = U / J and U = 2 (tau_m + c omega_d) (st3), so a bound u_max on U_g bounds the
        # disk torque by u_max J* omega0*^2 / 2 N m (omega_d = 0, the paper's scenario).
        out["u_max_Nm"] = 0.5 * u_max * b.params.J * b.omega0**2
    log(f"  saturation: amplitude {res.amplitude} at u_max = {u_max:.4g}")
    return out


def _monte_carlo(scenario: Scenario, lp: LinearLoop, plant: Any, settings: AtlasSettings,
                 log: Callable[[str], None]) -> dict[str, Any]:
    """Joint mismatch of the atlas's parameters (seeded, uniform in +-spread): the fraction
    stable and the quartiles of the rate, peak |X| and peak |U| from the scenario's data."""
    spread, n, seed = settings.monte_carlo
    S0 = _initial_state(scenario, plant)
    z0 = np.zeros(lp.system().M.shape[0])
    z0[:S0.size] = S0
    X = np.arange(plant.layout.X.start, plant.layout.X.stop)
    mc = joint_mismatch(lambda d: mismatched_loop(lp, scenario, plant.grid, d),
                        tuple(settings.mismatch), spread, n, seed, z0=z0, t_final=10.0,
                        X_index=X)

    def quartiles(v) -> list[float]:
        v = np.asarray(v, dtype=float)
        v = v[np.isfinite(v)]
        return np.quantile(v, [0.0, 0.25, 0.5, 0.75, 1.0]).tolist() if v.size else []

    log(f"  Monte Carlo: {mc.fraction_stable:.2f} of {n} stable at +-{spread:g}")
    return {"spread": spread, "n": n, "seed": seed, "parameters": list(mc.parameters),
            "fraction_stable": mc.fraction_stable, "rate_quartiles": quartiles(mc.rates),
            "X_peak_quartiles": quartiles(mc.X_peaks), "U_peak_quartiles": quartiles(mc.U_peaks),
            "samples": mc.to_dict()}


def _cross_checks(lp: LinearLoop, fine: LoopMargins, t_final: float,
                  log: Callable[[str], None], full_plant: tuple[Scenario, Any] | None = None
                  ) -> dict[str, Any]:
    """Simulations at 0.8x and 1.25x each found margin from a seeded random state, where the
    work (matrix-vector products x states^2: one per period or per delay, the blocks of
    :func:`~thermobeam.robustness.loops.simulate_loop`) stays below 2e11 (the others are named
    with the reason); a slenderness margin on the full plant at 0.8x and 1.25x its mu
    (``full_plant``: the scenario and the slender plant)."""
    z0 = _initial(lp)
    nz = lp.system().M.shape[0]
    out: dict[str, Any] = {}

    def found(m: Margin | None) -> float | None:
        return m.value if m is not None and m.found else None

    # The input delay margin by its two methods: one pair of simulations, at 0.8x the smaller
    # and 1.25x the larger, checks both when they agree within 5 %.
    pair = [found(fine.get(k)) for k in ("input_delay_margin", "input_delay_margin_spectrum")]
    shared = (None not in pair and max(pair) / min(pair) <= 1.05)
    for key, v in fine.single():
        if shared and key == "input_delay_margin_spectrum":
            continue
        value = found(v)
        if value is None:
            out[key] = {"skipped": "no bracketed margin to check"}
            continue
        if key in SLENDERNESS:
            def loop_at(mu, d=SLENDERNESS[key], sp=full_plant) -> LinearLoop:
                return _on_full_plant(sp[0], lp, sp[1], mu, d)

            mid = loop_at(value)
            c = cross_check(mid, lambda v: Implementation(), value, _initial(mid), t_final,
                            loop_at=loop_at)
            log(f"  check {key}: rates {c.below_rate:.3f} at 0.8x, {c.above_rate:.3f} at "
                "1.25x")
            out[key] = c.to_dict()
            continue
        if "period" in key:
            which = {"max_control_period": "both" if lp.has_observer else "control",
                     "max_measurement_period": "measurement",
                     "max_control_only_period": "control"}[key]

            def impl_at(h, which=which) -> Implementation:
                return period_implementation(which, h)
            products = t_final / (0.8 * value)  # a step per period
        else:
            channel = "measurement" if key.startswith("measurement") else "input"

            def impl_at(tau, channel=channel) -> Implementation:
                return delay_implementation(channel, tau, 24)
            products = t_final / (0.8 * value)  # a block of steps per delay
        if products * nz**2 > 2e11:
            out[key] = {"skipped": f"a simulation would need {products:.2g} products with "
                        f"the {nz}-state loop's matrix"}
            if shared and key == "input_delay_margin":
                out["input_delay_margin_spectrum"] = out[key]
            continue
        if shared and key == "input_delay_margin":
            c = cross_check(lp, impl_at, min(pair), z0, t_final,
                            factors=(0.8, 1.25 * max(pair) / min(pair)))
            log(f"  check input delay margins (both methods): rates {c.below_rate:.3f} at "
                f"{c.below:.4g}, {c.above_rate:.3f} at {c.above:.4g}")
            out[key] = c.to_dict()
            out["input_delay_margin_spectrum"] = {**c.to_dict(),
                                                  "shared_with": "input_delay_margin"}
            continue
        c = cross_check(lp, impl_at, value, z0, t_final)
        log(f"  check {key}: rates {c.below_rate:.3f} at 0.8x, {c.above_rate:.3f} at 1.25x")
        out[key] = c.to_dict()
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
                  "(searched from 1e-12; the blade's mu is 0.343), with the paper's root "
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
    lines += ["", f"Wall time {atlas['wall_time_s']:.0f} s on {where}; each loop's tasks "
              "(seconds per grid) are in atlas.json, `task_seconds`.", ""]
    return "\n".join(lines)


__all__ = ["DESIGNS", "SEARCH_FROM", "AtlasSettings", "run_atlas"]
