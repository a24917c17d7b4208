"""A run of the robust digital controller on the full blade: what ``thermobeam simulate --loop
output-feedback`` does for a scenario with ``[model] output_feedback = "robust-digital"``
(the ``real-blade`` preset).

**Plant and controller.**  The full Kelvin–Voigt Timoshenko plant of the scenario on the
simulation grid (``[simulation] nx``, Chebyshev; :func:`thermobeam.digital.lqg.continuous_plant`,
inputs and sensors the controller's), and the robust controller of
:func:`thermobeam.digital.robust.preset_controller` (the stored design where it applies),
designed on its own, coarser grid: the run is the spillover and grid check.

**Initial data** (:func:`thermobeam.digital.lqg.low_mode_state`).  The four lowest open-loop modes
of the simulated plant (nonzero |lambda|, Im >= 0, real parts at unit energy, tip displacement
positive), summed and scaled to a tip displacement of ``initial_tip`` (1 mm).  The
controller's estimate and its previous command start at zero.  The scenario's ``[initial]``
(the slender model's data) is not used.

**Stepping.**  Exact between samples (:func:`thermobeam.digital.lqg.simulate`: the plant's
exponential over sub-steps of h/10; the command reaches the plant delta_u after each sample,
the measurement is read from the simulated state delta_y before it).  Time unit 1/omega0;
the summary gives the physical figures: tip displacement [m], disk torque and root moment
[N m], temperature change [K], time [s].

**Rate.**  The spectral radius of the sampled loop of the controller with the simulated plant
(:func:`thermobeam.digital.reduced.reduced_closed_loop`), ``log(rho)/h``: negative means the
loop decays, whatever the initial data.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from thermobeam._core import validation as check
from thermobeam.digital import lqg as dg
from thermobeam.digital import reduced as dr
from thermobeam.digital import robust as rb
from thermobeam.errors import ParameterError
from thermobeam.io.output import atomic_write_netcdf, atomic_write_text
from thermobeam.io.records import Record
from thermobeam.robustness.implemented import full_model
from thermobeam.runs.provenance import (
    configuration_attributes,
    global_attributes,
    scenario_configuration,
)

#: Initial tip displacement of a run [m] (module docstring).
INITIAL_TIP = 1e-3
#: Sub-steps per control period of the exact simulation.
SUBSTEPS = 10


@dataclass(frozen=True)
class DigitalRunSummary(Record):
    """The figures of a digital run (module docstring), physical where a unit is named.

    Parameters
    ----------
    scenario : str
    plant_nx, design_nx : int
        Grids of the simulated plant and of the controller's design plant.
    period, input_delay, measurement_delay : float
        The controller's clock (time units 1/omega0).
    period_us, input_delay_us, measurement_delay_us : float
        The same in microseconds.
    inputs : str
    sensors : tuple of str
    stored_design : bool
        Whether the controller's gains were the stored design's.
    loop_rate : float
        log(spectral radius)/h of the sampled loop on the simulated plant (< 0: decays).
    decays : bool
        loop_rate < 0 and the final energy below the initial.
    t_final, t_final_s : float
        Run length (time units; seconds).
    initial_tip_m, peak_tip_m, final_tip_m : float
        Tip displacement X [m]: at t = 0, the peak of |X|, |X| at the end.
    peak_tip_ratio : float
        peak |X| / X(0) (the target: at most 10).
    final_energy_ratio, peak_energy_ratio : float
        Energy E(t_final)/E(0) and max E/E(0).
    peak_disk_torque_Nm, peak_root_moment_Nm : float
        Peaks of the commands [N m] (the root moment NaN when it is not an input).
    initial_temperature_change_K, peak_temperature_change_K : float
        max |DeltaT| [K] at t = 0 and its peak over the run.
    wall_time_s : float
    """

    scenario: str
    plant_nx: int
    design_nx: int
    period: float
    input_delay: float
    measurement_delay: float
    period_us: float
    input_delay_us: float
    measurement_delay_us: float
    inputs: str
    sensors: tuple[str, ...]
    stored_design: bool
    loop_rate: float
    decays: bool
    t_final: float
    t_final_s: float
    initial_tip_m: float
    peak_tip_m: float
    final_tip_m: float
    peak_tip_ratio: float
    final_energy_ratio: float
    peak_energy_ratio: float
    peak_disk_torque_Nm: float
    peak_root_moment_Nm: float
    initial_temperature_change_K: float
    peak_temperature_change_K: float
    wall_time_s: float


@dataclass(frozen=True, eq=False)
class DigitalRun:
    """A digital run: its summary, the scenario, the trajectory (:class:`thermobeam.digital.lqg.
    Transient`, dimensionless, at every sub-step) and the physical units used."""

    summary: DigitalRunSummary
    scenario: Any
    transient: dg.Transient
    torque_unit_Nm: float
    moment_unit_Nm: float
    omega0: float

    def to_dataset(self):
        """The trajectory as an xarray Dataset (``results.nc``): time [1/omega0] and [s], tip
        displacement [m], disk torque and root moment [N m], max |DeltaT| [K], energy."""
        import xarray as xr

        tr = self.transient
        data = {"X": (("t",), tr.X, {"long_name": "tip displacement", "units": "m"}),
                "disk_torque": (("t",), tr.u[:, 0] * self.torque_unit_Nm,
                                {"long_name": "disk torque as applied (held)", "units": "N m"}),
                "temperature_change_max": (("t",), tr.T_max, {
                    "long_name": "max |DeltaT| over the blade", "units": "K"}),
                "energy": (("t",), tr.E, {"long_name": "mechanical energy (dimensionless)"})}
        if tr.u.shape[1] > 1:
            data["root_moment"] = (("t",), tr.u[:, 1] * self.moment_unit_Nm, {
                "long_name": "root moment as applied (held)", "units": "N m"})
        ds = xr.Dataset(data, coords={
            "t": ("t", tr.t, {"long_name": "time", "units": "1/omega0"}),
            "t_s": ("t", tr.t / self.omega0, {"long_name": "time", "units": "s"})})
        ds.attrs.update(global_attributes("thermobeam digital run", "the robust digital "
                                          "controller on the full Timoshenko blade"))
        ds.attrs.update(configuration_attributes(self.scenario))
        return ds

    def write(self, directory: str | Path) -> list[Path]:
        """``results.nc`` (:meth:`to_dataset`) and ``summary.json`` in ``directory``.

        ``summary.json`` holds the summary and the scenario's configuration; each file is
        written atomically.

        Parameters
        ----------
        directory : str or Path
            The output directory.

        Returns
        -------
        list of Path
            The paths written: ``results.nc`` and ``summary.json``.
        """
        d = Path(directory)
        doc = {"summary": self.summary.to_dict(),
               "configuration": scenario_configuration(self.scenario)}
        return [atomic_write_netcdf(self.to_dataset(), d / "results.nc"),
                atomic_write_text(d / "summary.json", json.dumps(doc, indent=2) + "\n")]


def digital_settings(*, period: float | None = None, input_delay: float | None = None,
                     measurement_delay: float | None = None) -> rb.RobustSettings:
    """The robust design's settings for a run.

    The defaults of :class:`~thermobeam.digital.robust.RobustSettings` (h = 0.1,
    delta_u = delta_y = 0.05), with the given clock values instead, each checked.

    Parameters
    ----------
    period : float, optional
        The control period h > 0 (time units 1/omega0).
    input_delay : float, optional
        delta_u in [0, h].
    measurement_delay : float, optional
        delta_y in [0, h].

    Returns
    -------
    RobustSettings
        The default settings with the given values replaced.

    Raises
    ------
    ParameterError
        Naming the parameter, for a value out of range or a delay above the period.
    """
    base = rb.RobustSettings()
    given = {"period": period, "input_delay": input_delay,
             "measurement_delay": measurement_delay}
    values = {name: check.real(name, v, positive=name == "period",
                               nonnegative=name != "period")
              for name, v in given.items() if v is not None}
    h = values.get("period", base.period)
    for name in ("input_delay", "measurement_delay"):
        v = values.get(name, getattr(base, name))
        if v > h:
            raise ParameterError(name, f"must be <= the control period {h:g} (the digital "
                                 "model holds one period of memory)", v)
    return replace(base, **values)


def run_digital(scenario: Any, settings: rb.RobustSettings | None = None, *,
                log: Any = None) -> DigitalRun:
    """The robust controller of ``scenario`` run on its full plant (module docstring).

    Parameters
    ----------
    scenario : Scenario
        A blade on the full model (``[model] kind = "timoshenko"``) with Kelvin–Voigt damping.
    settings : RobustSettings, optional
        The controller's design (default: :func:`digital_settings` defaults, the stored
        design of the ``real-blade`` preset).
    log : callable, optional
        Progress lines of a fresh design.

    Returns
    -------
    DigitalRun
    """
    start = time.perf_counter()
    settings = digital_settings() if settings is None else settings
    if scenario.blade is None or scenario.blade.damping.loss_factor <= 0:
        raise ParameterError("[damping] loss_factor", "must be > 0 for the robust digital "
                             "controller (its plant is the Kelvin-Voigt one; without it no "
                             "delay-robust controller exists: thermobeam params)")
    design = rb.preset_controller(scenario, settings, log=log)
    ctrl = design.controller
    sim = scenario.simulation
    cp = dg.continuous_plant(full_model(scenario), sim.nx, inputs=settings.inputs)
    sampled = dg.sample(cp, settings.period, input_delay=settings.input_delay,
                        measurement_delay=settings.measurement_delay)
    rate = dr.reduced_loop_rate(ctrl, sampled).rate
    x0 = dg.low_mode_state(cp, count=4, tip=INITIAL_TIP)
    tr = dg.simulate(ctrl, x0, sim.t_final, plant=cp, substeps=SUBSTEPS)
    units = dg._units(scenario)
    w0 = units["omega0"]
    X0 = float(tr.X[0])
    root = float(np.abs(tr.u[:, 1]).max() * units["moment"]) if tr.u.shape[1] > 1 \
        else float("nan")
    final_energy = float(tr.E[-1] / tr.E[0])
    summary = DigitalRunSummary(
        scenario=scenario.name, plant_nx=sim.nx, design_nx=settings.nx,
        period=settings.period, input_delay=settings.input_delay,
        measurement_delay=settings.measurement_delay, period_us=settings.period / w0 * 1e6,
        input_delay_us=settings.input_delay / w0 * 1e6,
        measurement_delay_us=settings.measurement_delay / w0 * 1e6,
        inputs=settings.inputs, sensors=tuple(cp.sensors), stored_design=design.stored,
        loop_rate=float(rate), decays=bool(rate < 0 and final_energy < 1.0),
        t_final=float(tr.t[-1]), t_final_s=float(tr.t[-1] / w0), initial_tip_m=X0,
        peak_tip_m=float(np.abs(tr.X).max()), final_tip_m=float(abs(tr.X[-1])),
        peak_tip_ratio=float(np.abs(tr.X).max() / abs(X0)),
        final_energy_ratio=final_energy, peak_energy_ratio=float(tr.E.max() / tr.E[0]),
        peak_disk_torque_Nm=float(np.abs(tr.u[:, 0]).max() * units["torque"]),
        peak_root_moment_Nm=root, initial_temperature_change_K=float(tr.T_max[0]),
        peak_temperature_change_K=float(tr.T_max.max()),
        wall_time_s=time.perf_counter() - start)
    return DigitalRun(summary, scenario, tr, units["torque"], units["moment"], w0)


__all__ = ["INITIAL_TIP", "DigitalRun", "DigitalRunSummary", "digital_settings", "run_digital"]
