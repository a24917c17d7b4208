"""``thermobeam reproduce``: the application of Sec. VI, end to end.

One design (controller kernels and law of Sec. III, observer of Sec. IV) on the scenario's grid,
then four runs from the printed initial data:

``open-loop``           U = 0 (Fig. 3, Fig. 6 left);
``output-feedback``     U = U_of, d(0) = [S0, S0] (Figs. 4–9): Theorem 3, X -> 0, the rest bounded;
``output-feedback-d0``  U = U_of, d = 0: exponential decay of the whole state;
``state-feedback``      U = F S (the law on the true state), for comparison.

Written to ``DIR``: one sub-directory per run (``results.nc``, ``summary.json``), the figures
``fig3_…png`` to ``fig9_…png`` and the extra figures, ``summary.json`` (the figures of merit of
every run, the spectrum, the design, the grid and step, the timings) and ``report.md``, published
as a whole (``thermobeam.output``).
"""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .errors import ParameterError, SimulationBlowUp
from .metrics import run_metrics
from .output import RunDirectory, atomic_path, atomic_write_text, pause_point
from .results import Results, _jsonable
from .runs import LoopDesign, design_loop, simulate_scenario
from .scenario import Scenario


@dataclass(frozen=True)
class ReproduceSettings:
    """Horizons and cadence of ``reproduce`` (dimensionless time; 1 unit = 1/omega0* s).

    The open loop grows like e^{7.2 t}, so a short horizon shows it; the output-feedback
    transient on the blade lasts ~30 time units before |X| < 1e-3, so ``t_closed`` = 40.
    """

    t_open: float = 3.0
    t_closed: float = 40.0
    dt_out: float = 0.02
    nx: int | None = None
    X_threshold: float = 1e-3
    study: bool = True
    study_t_final: float = 40.0
    study_dt_out: float = 0.05
    figures: bool = True

    def __post_init__(self) -> None:
        for name in ("t_open", "t_closed", "dt_out", "study_t_final", "study_dt_out",
                     "X_threshold"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ParameterError(name, "must be finite and > 0", v)
        for horizon, cadence in (("t_open", "dt_out"), ("t_closed", "dt_out"),
                                 ("study_t_final", "study_dt_out")):
            k = getattr(self, horizon) / getattr(self, cadence)
            if abs(k - round(k)) > 1e-9 * max(1.0, k):
                raise ParameterError(cadence, f"must divide {horizon} = "
                                     f"{getattr(self, horizon):g} into whole steps",
                                     getattr(self, cadence))


RUN_NAMES = ("open-loop", "output-feedback", "output-feedback-d0", "state-feedback")


@dataclass
class Reproduction:
    """What ``reproduce`` computed: the runs, the design, the summary and the files written."""

    runs: dict[str, Results]
    design: LoopDesign
    summary: dict[str, Any]
    files: list[Path]


def _state_feedback_design(of: LoopDesign) -> LoopDesign:
    """The state-feedback loop of an output-feedback design (same law, no observer)."""
    p = of.plant
    info = {k: v for k, v in of.info.items()
            if k in ("design_rate", "K", "c1bar", "c1bar_sufficient_bound", "law_route",
                     "kernel_nx", "kernel_method", "kernel_iterations", "kernel_change")}
    sf = LoopDesign("state-feedback", p, of.law.A_cl, p.B, np.r_[0: p.layout.d.start], info,
                    law=of.law)
    sf._rightmost = of.info["rightmost_eigenvalue_state_feedback_block"]  # same matrix
    sf.design_time_s = of.design_time_s  # the same law
    return sf


def d0_scenario(scenario: Scenario) -> Scenario:
    """The scenario without disturbance: d(0) = 0 (the observer still starts at d_hat(0) =
    d(0) + offset, so it has an error to remove)."""
    m = scenario.system.m
    return replace(scenario, name=scenario.name + " (d = 0)",
                   initial=replace(scenario.initial, d0=tuple([0.0] * m)))


def reproduce(
    scenario: Scenario,
    out_dir: str | Path,
    settings: ReproduceSettings = ReproduceSettings(),
    *,
    log: Callable[[str], None] | None = None,
    overwrite: bool = False,
) -> Reproduction:
    """Design, simulate and write the Sec. VI application of ``scenario`` to ``out_dir``.

    ``out_dir`` must be absent or empty unless ``overwrite``.  Every run's files are written
    as soon as it is finished, the figures, report and ``summary.json`` last, into a staging
    directory published as a whole at the end (:class:`~thermobeam.output.RunDirectory`): an
    interrupted or failed reproduce leaves an earlier run in ``out_dir`` intact, or else the
    finished runs marked incomplete (``status.json``).
    """
    log = log or (lambda msg: None)
    timing: dict[str, float] = {}
    sc = scenario
    if settings.nx is not None:
        sc = replace(sc, simulation=replace(sc.simulation, nx=settings.nx))
    sc = replace(sc, simulation=replace(sc.simulation, dt_out=settings.dt_out))

    with RunDirectory(out_dir, overwrite=overwrite) as run:
        stage = run.path
        t0 = time.perf_counter()
        pause_point("design")
        log("design: controller kernels, law, observer kernels and gains")
        parts: dict = {}  # kernels and observer, shared with the design study
        of_design = design_loop(sc, "output-feedback", cache=parts)
        of_design.rightmost_eigenvalue  # noqa: B018 - the spectrum is part of the design step
        sf_design = _state_feedback_design(of_design)
        sf_design.rightmost_eigenvalue  # noqa: B018
        open_design = design_loop(sc, "open", plant=of_design.plant)
        open_design.rightmost_eigenvalue  # noqa: B018
        timing["design_s"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        write_s = 0.0  # the runs' files, written as each run finishes: output time
        files: list[Path] = []
        runs: dict[str, Results] = {}
        plan = (("open-loop", sc, "open", settings.t_open, open_design),
                ("output-feedback", sc, "output-feedback", settings.t_closed, of_design),
                ("output-feedback-d0", d0_scenario(sc), "output-feedback", settings.t_closed,
                 of_design),
                ("state-feedback", sc, "state-feedback", settings.t_closed, sf_design))
        for name, scen, loop, t_final, design in plan:
            pause_point("simulate")
            log(f"simulate: {name} to t = {t_final:g}")
            try:
                runs[name] = simulate_scenario(scen, loop, t_final=t_final, design=design)
            except SimulationBlowUp as exc:
                # Publish what was computed (the finished runs and the partial one), marked
                # incomplete, then report.
                partial = getattr(exc, "results", None)
                if partial is not None:
                    partial.extra_summary["error"] = str(exc)
                    runs[name] = partial
                    partial.save(stage / name, figures=False)
                error = f"run '{name}': {exc}"
                atomic_write_text(stage / "summary.json", json.dumps(
                    {"complete": False, "error": error, "saved_runs": list(runs)},
                    indent=2) + "\n")
                run.publish(incomplete=error)
                raise
            w0 = time.perf_counter()
            files += runs[name].save(stage / name, figures=False)
            write_s += time.perf_counter() - w0
        metrics = {name: run_metrics(r, settings.X_threshold) for name, r in runs.items()}
        timing["simulation_s"] = time.perf_counter() - t0 - write_s

        study_rows = None
        if settings.study:
            t0 = time.perf_counter()
            from .study import _design_key, run_study

            log("design study (one parameter at a time)")
            study_rows = run_study(sc, t_final=settings.study_t_final,
                                   dt_out=settings.study_dt_out,
                                   X_threshold=settings.X_threshold,
                                   designs={_design_key(sc): of_design}, parts=parts,
                                   progress=lambda k, n, c: log(f"  study {k + 1}/{n}: "
                                                                f"{c.parameter} = {c.value}"))
            timing["study_s"] = time.perf_counter() - t0

        t0 = time.perf_counter() - write_s
        pause_point("write")
        log(f"write figures and report to {out_dir}")
        figures: dict[str, Path] = {}
        if settings.figures:
            from .plots import reproduce_figures

            figures = reproduce_figures(runs, stage, study_rows)
            files += list(figures.values())
        summary = _summary(sc, settings, of_design, metrics, study_rows, timing)
        summary["grid"]["warnings"] = sorted({w for r in runs.values()
                                              for w in r.extra_summary.get("grid_warnings", [])})
        summary["timing"] = dict(timing)  # the report's copy: without the output step itself
        from .report import write_report

        with atomic_path(stage / "report.md") as tmp:
            write_report(tmp, summary, figures)
        files.append(stage / "report.md")
        timing["output_s"] = time.perf_counter() - t0
        timing["total_s"] = sum(timing[k] for k in ("design_s", "simulation_s", "output_s",
                                                    "study_s") if k in timing)
        summary["timing"] = timing
        files.append(atomic_write_text(stage / "summary.json",
                                       json.dumps(_jsonable(summary), indent=2) + "\n"))
    return Reproduction(runs, of_design, summary, [run.final(f) for f in files])


def _summary(sc: Scenario, settings: ReproduceSettings, design: LoopDesign,
             metrics: dict[str, dict], study_rows, timing) -> dict[str, Any]:
    info = design.info
    grid = design.plant.grid
    out: dict[str, Any] = {
        "thermobeam_version": __version__,
        "scenario": sc.name,
        "machine": {"python": platform.python_version(), "platform": platform.platform()},
        "settings": asdict(settings),
        "grid": {"discretisation": grid.kind.value, "nx": int(grid.N),
                 "kernel_nx": sc.design.kernel_nx, "kernel_method": sc.design.kernel_method,
                 "observer_nx": sc.design.observer_nx, "time_method": sc.simulation.method,
                 "dt_out": settings.dt_out,
                 "time_step": (f"'{sc.simulation.method}' propagator of the semi-discrete LTI "
                               "system (radau: L-stable Radau IIA rational propagator, order 5, "
                               "internal step 0.005, converged in the step; expm: exact "
                               "exponential up to round-off)")},
        "design": {k: info[k] for k in ("K", "c1bar", "c1bar_sufficient_bound", "law_route",
                                        "L_z", "L_x", "L_d", "Gamma_z") if k in info},
        "spectrum": {
            "open_loop_rightmost": metrics["open-loop"]["rightmost_eigenvalue"],
            "state_feedback_rightmost": metrics["state-feedback"]["rightmost_eigenvalue"],
            "controller_design_rate": info["design_rate"],
            "observer_error_rightmost": info["rightmost_eigenvalue_observer_error"],
            "observer_design_rate": info["observer_design_rate"],
            "output_feedback_rightmost_error_coordinates":
                info["rightmost_eigenvalue_error_coordinates"],
        },
        "runs": metrics,
    }
    if sc.blade is not None:
        out["units"] = {"time_unit_s": metrics["open-loop"].get("time_unit_s"),
                        "length_unit_m": float(sc.blade.params.L),
                        "energy_unit_J": float(sc.blade.EI / sc.blade.params.L)}
    if study_rows is not None:
        out["study"] = {"t_final": settings.study_t_final, "dt_out": settings.study_dt_out,
                        "X_threshold": settings.X_threshold, "rows": study_rows}
    return out
