"""One simulation of a scenario, written as a run directory: what ``thermobeam simulate`` does,
for Python users too.

A :class:`SimulationRequest` says which loop to run and how it is implemented;
:func:`check_request` checks it against the scenario before any work and picks the engine
(:class:`Engine`); :func:`simulate_run` runs it and writes its files into one run directory
(:class:`~thermobeam.io.output.RunDirectory`, published whole or not at all):

* ``DIGITAL``: a full-blade scenario whose output feedback is the robust digital controller
  (``[model] output_feedback = "robust-digital"``, loop ``output-feedback``):
  :func:`thermobeam.digital.run.run_digital`, its clock from ``control_period``,
  ``input_delay`` and ``measurement_delay`` (the design's defaults otherwise);
* ``FULL_PLANT``: any other loop of a full-blade scenario (``[model] kind = "timoshenko"``):
  :func:`thermobeam.robustness.implemented.simulate_full_plant`, ideal or implemented;
* ``IMPLEMENTED``: a slender-model loop with a control period, sampled or noisy
  measurements, delays or an input limit:
  :func:`thermobeam.robustness.implemented.simulate_implemented`;
* ``IDEAL``: the slender model's ideal loop: :func:`thermobeam.runs.run.simulate_scenario`.

Every run but the digital one writes ``results.nc``, ``summary.json`` (with the diagnostic of
whether a delay-robust design can exist) and, if asked, the figures.  A blow-up writes the part
of the run that was computed, marked incomplete, and raises the
:class:`~thermobeam.errors.SimulationBlowUp` again.  Errors are
:class:`~thermobeam.errors.ParameterError` naming the request's field (``control_period``,
...) or, given ``names``, the caller's name for it (the command line passes its flags).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any

import numpy as np

from thermobeam._core.loop import CLOSED_LOOPS, Loop
from thermobeam.digital.robust import RobustSettings
from thermobeam.digital.run import digital_settings, run_digital
from thermobeam.errors import ParameterError, SimulationBlowUp, renamed_parameters
from thermobeam.io.output import RunDirectory, pause_point, prepare_output
from thermobeam.reports.plots import plot_digital_run, plot_results
from thermobeam.robustness.diagnostic import diagnose
from thermobeam.robustness.implemented import (
    check_implemented,
    input_unit_Nm,
    loop_implementation,
    simulate_full_plant,
    simulate_implemented,
)
from thermobeam.robustness.loops import Implementation
from thermobeam.runs.results import Results
from thermobeam.runs.run import simulate_scenario
from thermobeam.runs.scenario import Scenario

#: The request's fields that implement a designed law (a digital controller, sampled or noisy
#: measurements, delays, a limit).
IMPLEMENTATION_FIELDS = ("control_period", "sample_period", "noise_std", "input_delay",
                         "measurement_delay", "u_max", "u_max_torque")


class Engine(StrEnum):
    """Which simulation runs a request (module docstring)."""

    IDEAL = "ideal"
    IMPLEMENTED = "implemented"
    FULL_PLANT = "full-plant"
    DIGITAL = "robust-digital"


@dataclass(frozen=True)
class SimulationRequest:
    """What to simulate of a scenario, beyond the scenario itself.

    Parameters
    ----------
    loop
        ``"open"`` (U = 0), ``"state-feedback"`` (Sec. III) or ``"output-feedback"``
        (Sec. V).
    sample_period
        Output feedback: the measurements xi(0), C X, u(0) sampled with this period and held
        (zero-order hold; with ``control_period``, equal to it); None measures continuously,
        or samples at the output cadence (or the control period) when ``noise_std`` is
        given.
    noise_std
        Gaussian noise on those samples: one value, or three (xi(0), C X, u(0)).
    seed
        Seed of the measurement noise.
    control_period
        A digital controller: the command held for this period, computed from the state or
        the measurements sampled at the same clock.
    input_delay, measurement_delay
        The plant receives the command, the observer the measurements, this late.
    u_max
        Actuator limit on the held command, in the system's input unit (needs
        ``control_period``).
    u_max_torque
        The same limit in N m (the blade's scaling); not with ``u_max``.
    figures
        Write the PNG figures.
    """

    loop: str = "open"
    sample_period: float | None = None
    noise_std: float | tuple[float, ...] | None = None
    seed: int = 0
    control_period: float | None = None
    input_delay: float | None = None
    measurement_delay: float | None = None
    u_max: float | None = None
    u_max_torque: float | None = None
    figures: bool = True


@dataclass(frozen=True)
class CheckedRequest:
    """A request checked against its scenario: the request, the engine and what it runs with."""

    request: SimulationRequest
    engine: Engine
    implementation: Implementation | None = None
    u_max: float | None = None
    digital: RobustSettings | None = None


@dataclass(frozen=True)
class SimulationOutcome:
    """What :func:`simulate_run` did: the engine, the files written (at their final paths) and
    the run's summary (a :class:`~thermobeam.runs.results.RunSummary`, or the robust digital
    run's summary)."""

    engine: Engine
    files: tuple[Path, ...]
    summary: Any


def _namer(names: Mapping[str, str] | None) -> Callable[[str], str]:
    return lambda field: (names or {}).get(field, field)


def _implementation(scenario: Scenario, request: SimulationRequest, nm: Callable[[str], str]
                    ) -> tuple[Implementation, float | None] | None:
    """``(Implementation, u_max)`` of the request, or None for the ideal loop; every
    combination the model does not cover refused, naming the fields."""
    given = [f for f in IMPLEMENTATION_FIELDS if getattr(request, f) is not None]
    if not given:
        return None
    measured = [f for f in ("sample_period", "noise_std") if f in given]
    if measured and request.loop != Loop.OUTPUT_FEEDBACK:
        raise ParameterError("/".join(nm(f) for f in measured),
                             f"{'feed' if len(measured) > 1 else 'feeds'} the observer: only "
                             f"with {nm('loop')} output-feedback")
    if request.loop not in CLOSED_LOOPS:
        raise ParameterError(nm(given[0]), f"implements a designed law: only with {nm('loop')} "
                             "state-feedback or output-feedback")
    if request.sample_period is not None and request.control_period is not None \
            and request.sample_period != request.control_period:
        raise ParameterError(nm("sample_period"), "a digital controller has one clock: must "
                             f"equal {nm('control_period')} = {request.control_period:g}",
                             request.sample_period)
    if request.measurement_delay is not None and request.loop != Loop.OUTPUT_FEEDBACK:
        raise ParameterError(nm("measurement_delay"), "delays the measurements of the "
                             f"observer: only with {nm('loop')} output-feedback (state feedback "
                             f"uses the true state; its delay is {nm('input_delay')})")
    delay = next((f for f in ("input_delay", "measurement_delay") if f in given), None)
    clock = next((f for f in ("control_period", "sample_period", "noise_std") if f in given),
                 None)  # noise alone is on samples at the output cadence
    if delay is not None and clock is not None:
        raise ParameterError(nm(delay), f"together with {nm(clock)} (a delay together with "
                             "sampling) is not modelled: give one perturbation at a time")
    if request.u_max is not None and request.u_max_torque is not None:
        raise ParameterError(nm("u_max_torque"), f"and {nm('u_max')} are the same limit: give "
                             "one")
    limit = "u_max" if request.u_max is not None else "u_max_torque"
    if limit in given and request.control_period is None:
        raise ParameterError(nm(limit), f"limits the held command: needs {nm('control_period')}")
    u_max = request.u_max
    if request.u_max_torque is not None:
        unit = input_unit_Nm(scenario)
        if unit is None:
            raise ParameterError(nm("u_max_torque"), "needs the blade's scaling (J*, omega0*): "
                                 f"give {nm('u_max')} in the input unit of the system")
        u_max = request.u_max_torque / unit
    # Measurements sampled without a controller's clock: at sample_period, or at the output
    # cadence when only noise is asked for (the noise is drawn once per sample).
    noisy = request.noise_std is not None and bool(np.any(np.asarray(request.noise_std)))
    if request.sample_period is None and not noisy and given == ["noise_std"]:
        return None  # no noise and no sampling: the ideal loop, as Implementation reads it
    period = None
    if (request.sample_period is not None or noisy) and request.control_period is None:
        period = (request.sample_period if request.sample_period is not None
                  else scenario.simulation.dt_out)
    names = {f: nm(f) for f in given}
    if u_max is not None:
        names["u_max"] = nm(limit)
    names.update(noise_std=nm("noise_std"), noise_seed=nm("seed"),
                 measurement_period=nm("sample_period"))
    noise = request.noise_std
    with renamed_parameters(names):
        impl = loop_implementation(request.loop, control_period=request.control_period,
                                   measurement_period=period,
                                   input_delay=request.input_delay or 0.0,
                                   measurement_delay=request.measurement_delay or 0.0,
                                   noise_std=tuple(noise) if isinstance(noise, list | tuple)
                                   else (noise or 0.0), noise_seed=request.seed)
        check_implemented(scenario, request.loop, impl, u_max)
    return impl, u_max


def check_request(scenario: Scenario, request: SimulationRequest, *,
                  names: Mapping[str, str] | None = None) -> CheckedRequest:
    """Check ``request`` against ``scenario`` before any work and pick its engine.

    Parameters
    ----------
    scenario
        The scenario (its ``[model]`` decides the plant).
    request
        What to simulate.
    names
        How errors name the request's fields (and ``loop``, ``dt_out``, ``out``): e.g. the
        command line's flags; default the field names.

    Returns
    -------
    CheckedRequest
        The engine, and the implementation, input limit or digital settings it runs with.
    """
    nm = _namer(names)
    scenario.check_model(request.loop)
    model = scenario.model
    if (model.kind == "timoshenko" and request.loop == Loop.OUTPUT_FEEDBACK
            and model.output_feedback == "robust-digital"):
        for field in ("sample_period", "noise_std", "u_max", "u_max_torque"):
            if getattr(request, field) is not None:
                raise ParameterError(nm(field), "is not an option of the robust digital "
                                     'controller ([model] output_feedback = "robust-digital"): '
                                     f"it samples with {nm('control_period')} and steps exactly")
        with renamed_parameters({"period": nm("control_period"),
                                 "input_delay": nm("input_delay"),
                                 "measurement_delay": nm("measurement_delay")}):
            settings = digital_settings(period=request.control_period,
                                        input_delay=request.input_delay,
                                        measurement_delay=request.measurement_delay)
        return CheckedRequest(request, Engine.DIGITAL, digital=settings)
    if model.kind == "timoshenko":
        impl, u_max = _implementation(scenario, request, nm) or (None, None)
        return CheckedRequest(request, Engine.FULL_PLANT, implementation=impl, u_max=u_max)
    implementation = _implementation(scenario, request, nm)
    if implementation is not None:
        impl, u_max = implementation
        return CheckedRequest(request, Engine.IMPLEMENTED, implementation=impl, u_max=u_max)
    return CheckedRequest(request, Engine.IDEAL)


def write_run(results: Results, out: str | Path, *, figures: bool = True,
              overwrite: bool = False, key: str = "out") -> tuple[Path, ...]:
    """Write ``results`` as one run directory ``out``: ``results.nc``, ``summary.json`` (with
    the diagnostic of whether a delay-robust design can exist) and, with ``figures``, the PNG
    figures; marked incomplete after a blow-up.

    Parameters
    ----------
    results
        A run's results (complete, or the part computed before a blow-up).
    out
        The run directory (absent or empty, or replaced as a whole with ``overwrite``).
    figures
        Also write the figures.
    overwrite
        Replace an earlier run in ``out``.
    key
        How errors name ``out``.

    Returns
    -------
    tuple of Path
        The files written, at their final paths.
    """
    results.diagnostic = diagnose(results.scenario)
    with RunDirectory(out, overwrite=overwrite, key=key) as run:
        written = results.write(run.path)
        if figures:
            written += plot_results(results, run.path)
        if not results.completed:
            run.publish(incomplete=results.error or "the run stopped before t_final")
    return tuple(run.final(p) for p in written)


def simulate_run(scenario: Scenario, request: SimulationRequest | CheckedRequest,
                 out: str | Path, *,
                 overwrite: bool = False, names: Mapping[str, str] | None = None,
                 progress: Callable[[int, int], None] | None = None,
                 log: Callable[[str], None] | None = None) -> SimulationOutcome:
    """Simulate ``scenario`` as ``request`` asks and write the run directory ``out``.

    Parameters
    ----------
    scenario
        The scenario.
    request
        What to simulate: a :class:`SimulationRequest`, or the :class:`CheckedRequest` that
        :func:`check_request` gave for this scenario (then not checked again).
    out
        The run directory: absent or empty, or replaced as a whole with ``overwrite``.
    overwrite
        Replace an earlier run in ``out``.
    names
        How errors name the request's fields and ``out`` (:func:`check_request`).
    progress
        ``progress(k, K)`` after each of the ideal loop's K output steps.
    log
        The robust digital design's progress lines.

    Returns
    -------
    SimulationOutcome
        The engine, the files and the summary.

    Raises
    ------
    ParameterError
        A request, scenario or output directory that cannot be run (before any work).
    SimulationBlowUp
        The run blew up; the part computed is written, marked incomplete.
    """
    nm = _namer(names)
    prepare_output(out, overwrite, key=nm("out"))
    checked = (request if isinstance(request, CheckedRequest)
               else check_request(scenario, request, names=names))
    request = checked.request
    pause_point("design")
    if checked.engine is Engine.DIGITAL:
        run = run_digital(scenario, checked.digital, log=log)
        with RunDirectory(out, overwrite=overwrite, key=nm("out")) as directory:
            written = run.write(directory.path)
            if request.figures:
                written += plot_digital_run(run, directory.path)
        return SimulationOutcome(checked.engine, tuple(directory.final(p) for p in written),
                                 run.summary)
    loop, impl, u_max = request.loop, checked.implementation, checked.u_max
    compute = {
        Engine.FULL_PLANT: lambda: simulate_full_plant(scenario, loop, impl, u_max=u_max),
        Engine.IMPLEMENTED: lambda: simulate_implemented(scenario, loop, impl, u_max=u_max),
        Engine.IDEAL: lambda: simulate_scenario(scenario, loop=loop, progress=progress),
    }[checked.engine]
    try:
        results = compute()
    except SimulationBlowUp as exc:
        if exc.results is not None:
            write_run(exc.results, out, figures=request.figures, overwrite=overwrite,
                      key=nm("out"))
        raise
    files = write_run(results, out, figures=request.figures, overwrite=overwrite,
                      key=nm("out"))
    return SimulationOutcome(checked.engine, files, results.summary)
