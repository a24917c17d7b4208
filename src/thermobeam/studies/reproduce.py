"""``thermobeam reproduce``: the application of Sec. VI, end to end.

One design (controller kernels and law of Sec. III, observer of Sec. IV) on the scenario's grid,
then four runs from the printed initial data:

``open-loop``           U = 0 (Fig. 3, Fig. 6 left);
``output-feedback``     U = U_of, d(0) = [S0, S0] (Figs. 4–9): Theorem 3, X -> 0, the rest bounded;
``output-feedback-d0``  U = U_of, d = 0: exponential decay of the whole state;
``state-feedback``      U = F S (the law on the true state), for comparison.

Written to ``DIR``: one sub-directory per run (``results.nc``, ``summary.json``), the figures
``fig3_…png`` to ``fig9_…png`` and the extra figures, ``summary.json`` (a
:class:`ReproduceSummary`: the settings, every run's :class:`~thermobeam.runs.results.RunSummary`
with its design, spectrum and figures of merit, the design study, the timings) and
``report.md``, published as a whole (``thermobeam.io.output``).

**On the full Timoshenko plant** (the scenario's ``[model] kind = "timoshenko"``,
``thermobeam reproduce --model timoshenko``): the same design (on the slender model, as the
paper's) and the same four runs, each on the full plant
(:func:`thermobeam.robustness.implemented.simulate_full_plant`, exact exponential steps) with the
model's ``u1_source`` for the output-feedback runs (the state-feedback run has no estimate:
u1 from the state).  The design study is not run: it varies the slender design on the slender
plant, which the full model does not change (:attr:`ReproduceSummary.notes`).  The
verdicts hold the paper's claims, made for the slender model, against these runs.  The loops
grow: the command line's closed-loop horizon is :data:`FULL_PLANT_T_CLOSED` unless given, and
figures whose energy would pass :data:`PLOTTABLE_ENERGY_J` are left out with a note.
"""

from __future__ import annotations

import json
import os
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from thermobeam import __version__
from thermobeam._core.loop import Loop
from thermobeam.errors import ParameterError, SimulationBlowUp
from thermobeam.io.output import RunDirectory, atomic_path, atomic_write_text, pause_point
from thermobeam.io.records import Record
from thermobeam.reports.plots import reproduce_figures
from thermobeam.reports.report import write_report
from thermobeam.robustness.diagnostic import Diagnostic, diagnose
from thermobeam.robustness.implemented import full_model, simulate_full_plant
from thermobeam.runs import provenance
from thermobeam.runs.metrics import DEFAULT_X_THRESHOLD
from thermobeam.runs.provenance import configuration_attributes
from thermobeam.runs.results import Results, RunSummary
from thermobeam.runs.run import LoopDesign, design_loop, simulate_scenario, state_feedback_design
from thermobeam.runs.scenario import ModelSettings, Scenario
from thermobeam.runs.study import StudyRow, _design_key, run_study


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
    X_threshold: float = DEFAULT_X_THRESHOLD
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


@dataclass(frozen=True)
class StudyRecord(Record):
    """The design study of ``reproduce``: its horizon ``t_final``, cadence ``dt_out`` and
    ``X_threshold`` (dimensionless), and one :class:`~thermobeam.runs.study.StudyRow` per case."""

    t_final: float
    dt_out: float
    X_threshold: float
    rows: tuple[StudyRow, ...]


@dataclass(frozen=True)
class ReproduceTiming(Record):
    """Wall times of ``reproduce`` (s): the design, the four simulations, the study (None if
    not run), the output (figures, report, files; None in the report's own copy, written
    during it), the total, and of the output the writing of the runs' data files
    (``results.nc``, compressed, and ``summary.json`` of the four runs).  The runs' datasets
    and figures of merit count as simulation."""

    design_s: float
    simulation_s: float
    study_s: float | None = None
    output_s: float | None = None
    total_s: float | None = None
    data_files_s: float | None = None


@dataclass(frozen=True)
class ReproduceSummary(Record):
    """``summary.json`` of ``reproduce``: the version, scenario, machine and settings, every
    run's :class:`~thermobeam.runs.results.RunSummary` (keyed by :data:`RUN_NAMES`), the design
    study, the timings, and the provenance: the code's ``git_revision`` and the scenario's
    ``configuration_sha256`` (:mod:`thermobeam.runs.provenance`; each run's results.nc holds its
    own, the d = 0 run's differs); ``diagnostic``: whether a delay-robust design can exist
    for the scenario's plant (:class:`~thermobeam.robustness.diagnostic.Diagnostic`).  The
    runs on the full Timoshenko plant add ``model``, the ``[model]`` settings run (``mu`` the
    value used), and ``notes``, what was left out and why."""

    thermobeam_version: str
    scenario: str
    machine: dict[str, str]
    settings: ReproduceSettings
    runs: dict[str, RunSummary]
    study: StudyRecord | None
    timing: ReproduceTiming
    git_revision: str = "unknown"
    configuration_sha256: str = ""
    diagnostic: Diagnostic | None = None
    model: ModelSettings | None = None
    notes: tuple[str, ...] | None = None

    @property
    def grid_warnings(self) -> tuple[str, ...]:
        """The runs' grid warnings, each once."""
        return tuple(sorted({w for r in self.runs.values() for w in r.grid_warnings}))

    #: In summary.json only for the runs on the full plant.
    OPTIONAL_PARTS = ("model", "notes")


#: The closed-loop horizon of ``thermobeam reproduce --model timoshenko`` unless given: the
#: paper's loops grow on the full blade at about +7.2, so by t = 10 by some 30 decades; at the
#: paper's t = 40 the energy is past 1e265 J.
FULL_PLANT_T_CLOSED = 10.0
#: Above this energy (J) the figures are not drawn: matplotlib's log axis overflows when a
#: series spans more than about 260 decades (the energy of a run near its blow-up does).
PLOTTABLE_ENERGY_J = 1e250

#: Why ``reproduce`` on the full plant leaves the design study out.
STUDY_NOTE = ("design study not run on the full plant: it varies the slender design and "
              "measures it on the slender plant, which --model timoshenko does not change; "
              "run reproduce without --model for it")


@dataclass
class Reproduction:
    """What ``reproduce`` computed: the runs, the design, the summary and the files written."""

    runs: dict[str, Results]
    design: LoopDesign
    summary: ReproduceSummary
    files: list[Path]


def _machine() -> dict[str, str]:
    """Python, platform, CPUs and the BLAS thread setting: OpenBLAS's LU and eigenvalue
    routines sum in an order that depends on its thread count, so runs are bit-identical only
    at the same count (1 and 2 threads differ by 1e-13 in the open loop, 5e-9 after the
    closed loops' transient; docs/benchmarks.md)."""
    threads = {k: os.environ[k] for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")
               if k in os.environ}
    return {"python": platform.python_version(), "platform": platform.platform(),
            "cpu_count": str(os.cpu_count()),
            "blas_threads": ", ".join(f"{k}={v}" for k, v in threads.items())
            or "not set (OpenBLAS: one per CPU)"}


def d0_scenario(scenario: Scenario) -> Scenario:
    """The scenario without disturbance: d(0) = 0 (the observer still starts at d_hat(0) =
    d(0) + offset, so it has an error to remove).

    Parameters
    ----------
    scenario : Scenario
        The scenario.

    Returns
    -------
    Scenario
        The same with ``initial.d0`` zero, named ``"<name> (d = 0)"``.
    """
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
    directory published as a whole at the end (:class:`~thermobeam.io.output.RunDirectory`): an
    interrupted or failed reproduce leaves an earlier run in ``out_dir`` intact, or else the
    finished runs marked incomplete (``status.json``).

    Parameters
    ----------
    scenario : Scenario
        The scenario (its ``[model] kind`` picks the slender or the full Timoshenko plant).
    out_dir : str or pathlib.Path
        The output directory.
    settings : ReproduceSettings
        Horizons, cadence, grid (``nx``: None keeps the scenario's), the design study and
        the figures.
    log : callable, optional
        Called with one line per step (None: silent).
    overwrite : bool
        Whether a non-empty ``out_dir`` is replaced.

    Returns
    -------
    Reproduction
        The runs, the output-feedback design, the summary and the files written.
    """
    # The files' history names this call unless a command line is already recorded.
    with provenance.invoked_as(provenance.invocation("thermobeam.studies.reproduce.reproduce")):
        return _reproduce(scenario, out_dir, settings, log or (lambda msg: None), overwrite)


def _simulate(scenario: Scenario, loop: str, t_final: float, design: LoopDesign,
              full_cache: dict) -> Results:
    """One run of ``reproduce``: on the slender plant, or on the full one (the scenario's
    ``[model]``; exact exponential steps; the state feedback's u1 from the state)."""
    if scenario.model.kind == "slender":
        return simulate_scenario(scenario, loop, t_final=t_final, design=design)

    model = scenario.model if loop == Loop.OUTPUT_FEEDBACK else replace(scenario.model,
                                                                      u1_source="state")
    run = replace(scenario, model=model, simulation=replace(
        scenario.simulation, t_final=t_final, method="expm"))
    return simulate_full_plant(run, loop, design=design, cache=full_cache)


def _reproduce(scenario: Scenario, out_dir: str | Path, settings: ReproduceSettings,
               log: Callable[[str], None], overwrite: bool) -> Reproduction:
    sc = scenario
    if settings.nx is not None:
        sc = replace(sc, simulation=replace(sc.simulation, nx=settings.nx))
    sc = replace(sc, simulation=replace(sc.simulation, dt_out=settings.dt_out))
    full = sc.model.kind != "slender"
    notes: tuple[str, ...] = ()
    if full:
        sc.check_model("output-feedback")
        if settings.study:
            notes = (STUDY_NOTE,)
            settings = replace(settings, study=False)

    with RunDirectory(out_dir, overwrite=overwrite) as run:
        stage = run.path
        t0 = time.perf_counter()
        pause_point("design")
        log("design: controller kernels, law, observer kernels and gains, spectra")
        parts: dict = {}  # kernels and observer, shared with the design study
        of_design = design_loop(sc, "output-feedback", cache=parts)
        sf_design = state_feedback_design(of_design)
        open_design = design_loop(sc, "open", plant=of_design.plant)
        design_s = time.perf_counter() - t0

        t0 = time.perf_counter()
        write_s = 0.0  # the runs' files, written as each run finishes: output time
        files: list[Path] = []
        runs: dict[str, Results] = {}
        full_cache: dict = {}  # the loops on the full plant, shared by the two d(0) runs
        plan = (("open-loop", sc, "open", settings.t_open, open_design),
                ("output-feedback", sc, "output-feedback", settings.t_closed, of_design),
                ("output-feedback-d0", d0_scenario(sc), "output-feedback", settings.t_closed,
                 of_design),
                ("state-feedback", sc, "state-feedback", settings.t_closed, sf_design))
        for name, scen, loop, t_final, design in plan:
            pause_point("simulate")
            log(f"simulate: {name} to t = {t_final:g}"
                + (" on the full Timoshenko plant" if full else ""))
            try:
                res = _simulate(scen, loop, t_final, design, full_cache)
            except SimulationBlowUp as exc:
                # Publish what was computed (the finished runs and the partial one), marked
                # incomplete, then report.
                if exc.results is not None:
                    runs[name] = replace(exc.results, X_threshold=settings.X_threshold)
                    runs[name].save(stage / name)
                error = f"run '{name}': {exc}"
                atomic_write_text(stage / "summary.json", json.dumps(
                    {"complete": False, "error": error, "saved_runs": list(runs)},
                    indent=2) + "\n")
                run.publish(incomplete=error)
                raise
            runs[name] = replace(res, X_threshold=settings.X_threshold)
            _ = runs[name].summary  # dataset and figures of merit: simulation time, not output
            w0 = time.perf_counter()
            files += runs[name].save(stage / name)
            write_s += time.perf_counter() - w0
        simulation_s = time.perf_counter() - t0 - write_s

        study, study_s = None, None
        if settings.study:
            t0 = time.perf_counter()

            log("design study (one parameter at a time)")
            rows = run_study(sc, t_final=settings.study_t_final, dt_out=settings.study_dt_out,
                             X_threshold=settings.X_threshold,
                             designs={_design_key(sc): of_design}, parts=parts,
                             progress=lambda k, n, c: log(f"  study {k + 1}/{n}: "
                                                          f"{c.parameter} = {c.value}"))
            study = StudyRecord(settings.study_t_final, settings.study_dt_out,
                                settings.X_threshold, tuple(rows))
            study_s = time.perf_counter() - t0

        t0 = time.perf_counter() - write_s
        pause_point("write")
        log(f"write figures and report to {out_dir}")
        figures: dict[str, Path] = {}
        if full and settings.figures:
            peak = max(r.metrics.physical.energy_peak_J for r in runs.values())
            if not peak <= PLOTTABLE_ENERGY_J:
                notes += (f"figures not drawn: the energy reaches {peak:.3g} J, beyond "
                          f"{PLOTTABLE_ENERGY_J:.0e} J, more decades than the figures' log "
                          "axes can draw; rerun with a shorter --t-closed",)
                settings = replace(settings, figures=False)
        if settings.figures:

            figures = reproduce_figures(runs, stage, study.rows if study else None)
            files += list(figures.values())
        for note in notes:
            log(f"note: {note}")
        # The report's copy of the timing: without the output step it is written in.
        common = dict(
            thermobeam_version=__version__, scenario=sc.name,
            machine=_machine(),
            settings=settings, runs={name: r.summary for name, r in runs.items()},
            study=study, timing=ReproduceTiming(design_s, simulation_s, study_s,
                                                data_files_s=write_s),
            git_revision=provenance.git_revision(),
            configuration_sha256=configuration_attributes(sc)["configuration_sha256"],
            diagnostic=diagnose(sc))
        summary = ReproduceSummary(
            **common, **({"model": replace(sc.model, mu=float(full_model(sc).mu)),
                          "notes": tuple(notes)} if full else {}))

        with atomic_path(stage / "report.md") as tmp:
            write_report(tmp, summary, figures)
        files.append(stage / "report.md")
        output_s = time.perf_counter() - t0
        total_s = design_s + simulation_s + output_s + (study_s or 0.0)
        summary = replace(summary, timing=ReproduceTiming(design_s, simulation_s, study_s,
                                                          output_s, total_s, write_s))
        files.append(atomic_write_text(stage / "summary.json",
                                       json.dumps(summary.to_dict(), indent=2) + "\n"))
    return Reproduction(runs, of_design, summary, [run.final(f) for f in files])
