"""Design study: how the transient of the output-feedback loop depends on the design.

One parameter at a time around the scenario's design (the others at their defaults): the
controller pole K (``K_poles``), the target-system rate ``c1bar``, the disturbance-observer
poles (``L_d_poles``), the heat-boundary observer gain (``L_z = c0 + L_z_margin``) and the size
of the observer's initial errors (the Sec. VI offsets scaled by a factor; 0 starts the observer
on the true state, which makes U_of the state-feedback law).  Each case reports peak |X|,
peak |U_of|, the time after which |X| < threshold, and the rightmost semi-discrete eigenvalue;
a design that is unstable on the grid or blows up is reported as such, not dropped.

Each case is a :class:`StudyRow`: the case, its status, the design's spectrum
(:class:`~thermobeam.runs.run.LoopSpectrum`) and the run's figures of merit
(:class:`~thermobeam.runs.metrics.RunMetrics`), in the vocabulary of :mod:`thermobeam.runs.metrics`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from thermobeam.errors import SimulationBlowUp, ThermobeamError
from thermobeam.io.records import Record
from thermobeam.model.fingerprint import design_key
from thermobeam.runs.metrics import DEFAULT_X_THRESHOLD, RunMetrics, run_metrics
from thermobeam.runs.run import LoopSpectrum, build_plant, design_loop, simulate_scenario
from thermobeam.runs.scenario import Scenario


@dataclass(frozen=True)
class StudyCase:
    """One run of the study: ``parameter`` set to ``value`` (as a label) in ``scenario``."""

    parameter: str
    value: str
    scenario: Scenario
    default: bool = False


#: ``StudyRow.status`` of a case whose design and run succeeded and whose loop is stable.
OK = "ok"


@dataclass(frozen=True)
class StudyRow(Record):
    """One case of the study: ``parameter`` = ``value`` (``default``: the scenario's own
    value), its ``status`` (:data:`OK`, ``"unstable on the grid"`` (a rightmost eigenvalue
    >= 0), or what failed: ``"design failed: ..."``, ``"blew up: ..."``, ``"simulation failed:
    ..."``), the design's ``spectrum`` and the run's ``metrics`` (None where they were not
    reached), and the case's wall time (s)."""

    parameter: str
    value: str
    default: bool
    status: str
    spectrum: LoopSpectrum | None
    metrics: RunMetrics | None
    wall_time_s: float


def _scaled_offsets(sc: Scenario, s: float) -> Scenario:
    """The Sec. VI observer offsets times ``s`` (xi, eta: s sin(2 pi x); X: s; d: s [S0, S0])."""
    i = sc.initial
    S0 = sc.blade.params.S0 if sc.blade is not None else 1.0
    m = sc.system.m
    d_off = np.full(m, S0) if isinstance(i.d_hat_offset, str) else np.asarray(i.d_hat_offset)
    return replace(sc, initial=replace(
        i, xi_hat_offset=_times(i.xi_hat_offset, s), eta_hat_offset=_times(i.eta_hat_offset, s),
        u_hat_offset=_times(i.u_hat_offset, s), z_hat_offset=s * float(i.z_hat_offset),
        X_hat_offset=tuple(s * np.asarray(i.X_hat_offset, dtype=float).ravel()),
        d_hat_offset=tuple(s * d_off)))


def _times(spec: Any, s: float) -> Any:
    if isinstance(spec, str):
        return f"({s!r})*({spec})"
    if callable(spec):
        return lambda x: s * spec(x)
    return s * float(spec)


def default_cases(scenario: Scenario) -> list[StudyCase]:
    """The study grid around ``scenario``'s design (its values marked ``default``).

    Parameters
    ----------
    scenario : Scenario
        The scenario whose design (and observer offsets) the cases vary.

    Returns
    -------
    list of StudyCase
        Three values each of ``K_poles``, ``c1bar``, ``L_d_poles`` and ``L_z_margin``, and
        four observer-error scales (0, 0.5, 1, 2).
    """
    d = scenario.design

    def with_design(**kw) -> Scenario:
        return replace(scenario, design=replace(d, **kw))

    cases = [StudyCase("K_poles", str(list(p)), with_design(K_poles=p, K=None),
                       p == tuple(d.K_poles)) for p in ((-0.5,), (-1.0,), (-1.5,))]
    cases += [StudyCase("c1bar", f"{c:g}", with_design(c1bar=c), c == d.c1bar)
              for c in (5.0, 10.0, 20.0)]
    cases += [StudyCase("L_d_poles", str(list(p)), with_design(L_d_poles=p),
                        p == tuple(d.L_d_poles))
              for p in ((-1.0, -1.5), (-2.0, -3.0), (-4.0, -6.0))]
    cases += [StudyCase("L_z_margin", f"{mz:g}", with_design(L_z_margin=mz), mz == d.L_z_margin)
              for mz in (2.0, 5.0, 10.0)]
    cases += [StudyCase("observer_error_scale", f"{s:g}", _scaled_offsets(scenario, s), s == 1.0)
              for s in (0.0, 0.5, 1.0, 2.0)]
    return cases


def _design_key(sc: Scenario) -> str:
    """Key of the study's design cache: the system's content, every design parameter and the
    plant grid (a :class:`LoopDesign` depends on all three; keying on the design parameters
    alone would hand one system's design to another)."""
    d, sim = sc.design, sc.simulation
    return design_key(sc.system, loop="output-feedback", grid_kind=sim.discretisation,
                      grid_N=sim.nx, **{f.name: getattr(d, f.name) for f in fields(d)})


def run_study(
    scenario: Scenario,
    cases: list[StudyCase] | None = None,
    *,
    t_final: float = 40.0,
    dt_out: float = 0.05,
    X_threshold: float = DEFAULT_X_THRESHOLD,
    designs: dict | None = None,
    parts: dict | None = None,
    progress: Callable[[int, int, StudyCase], None] | None = None,
) -> list[StudyRow]:
    """Run every case (output feedback) and return one :class:`StudyRow` per case.

    Designs are shared between cases that differ only in initial data; ``designs`` may hold
    already-built :class:`~thermobeam.runs.run.LoopDesign` objects keyed like the study's own
    cache.

    Parameters
    ----------
    scenario : Scenario
        The scenario (its plant grid; the cases' default scenario).
    cases : list of StudyCase, optional
        The cases; default :func:`default_cases` of ``scenario``.
    t_final : float
        End time of each run (dimensionless).
    dt_out : float
        Output interval of each run (dimensionless).
    X_threshold : float
        The level of ``time_to_X_below_threshold`` (dimensionless ``|X|``).
    designs : dict, optional
        Loop designs by design key, reused and filled with the designs built; when given
        (non-empty), its first design's plant is the plant of every case.
    parts : dict, optional
        :func:`~thermobeam.runs.run.design_loop`'s ``cache`` (controller kernels and
        observers), shared between the cases' designs and filled.
    progress : callable, optional
        Called as ``progress(k, count, case)`` before case k of count.

    Returns
    -------
    list of StudyRow
        One row per case, in order (a failed case has its status and no metrics).
    """
    cases = default_cases(scenario) if cases is None else cases
    designs = {} if designs is None else designs
    parts = {} if parts is None else parts  # kernels and observers (design_loop's cache)
    plant = next(iter(designs.values())).plant if designs else build_plant(scenario)
    rows = []
    for k, case in enumerate(cases):
        if progress is not None:
            progress(k, len(cases), case)
        start = time.perf_counter()
        spectrum = metrics = None
        try:
            key = _design_key(case.scenario)
            if key not in designs:
                designs[key] = design_loop(case.scenario, "output-feedback", plant=plant,
                                           cache=parts)
            design = designs[key]
            spectrum = design.spectrum
            res = simulate_scenario(case.scenario, "output-feedback", t_final=t_final,
                                    dt_out=dt_out, design=design)
            metrics = run_metrics(res, X_threshold)
            status = OK if spectrum.rightmost_eigenvalue < 0 else "unstable on the grid"
        except SimulationBlowUp as exc:
            status = f"blew up: {exc}"
        except ThermobeamError as exc:
            status = (f"simulation failed: {exc}" if spectrum is not None
                      else f"design failed: {exc}")
        rows.append(StudyRow(case.parameter, case.value, case.default, status, spectrum,
                             metrics, time.perf_counter() - start))
    return rows
