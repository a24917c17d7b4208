"""Results of a run: an xarray Dataset (saved as netCDF) and its summary (summary.json).

Dataset variables (dimensionless general-form states unless a unit says otherwise):
``xi(t, x)``, ``eta(t, x)`` (the beam's eta = r0 eta_g; for a general system eta itself),
``u(t, x)``, ``X(t)`` (``X(t, n)`` if n > 1), ``z(t)``, ``d(t, m)``, ``U(t)`` (general-form input
U_g) and, for the blade, ``U_beam(t)`` = J U_g, the physical energy series and physical-unit
quantities (tip displacement in m, Delta omega in rad/s, root moment and disk torque in N m,
Delta T in K).  The run's parameters are stored as attributes, named as in the summary
(``scenario``, ``loop``, ``discretisation``, ``nx``, ``dt_out``, ``time_method``,
``time_method_requested``, ``rightmost_eigenvalue``, ``t_final`` = ``metrics.t_final``, ...).

The summary is one typed record, :class:`RunSummary` (``Results.summary``; ``summary.json`` is
its ``to_dict()``): the facts of the run, its design (:class:`~thermobeam.runs.DesignRecord`)
and its figures of merit (:class:`~thermobeam.metrics.RunMetrics`, vocabulary in
:mod:`thermobeam.metrics`).  Figures are not written here: the command line and ``reproduce``
draw them (:mod:`thermobeam.plots`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import __version__
from .metrics import DEFAULT_X_THRESHOLD, RunMetrics, run_metrics
from .records import Record, jsonable
from .scenario import Scenario
from .semidiscrete import SemiDiscretePlant
from .simulate import Trajectory

if TYPE_CHECKING:  # runs imports this module
    from .control import StateFeedback
    from .runs import DesignRecord, LoopDesign


@dataclass(frozen=True)
class MeasurementRecord(Record):
    """The measurement model that fed the observer: its class name, sampling ``period``
    (dimensionless time) and noise standard deviations (one per measured signal
    xi(0), C X, u(0), or one for all)."""

    model: str
    period: float
    noise_std: tuple[float, ...]


@dataclass(frozen=True)
class RunSummary(Record):
    """The summary of one run (``summary.json``).

    Facts: ``scenario``, ``loop``, ``completed`` (reached the requested final time without
    error), ``error`` (the blow-up message, or None), the grid (``discretisation``, ``nx``,
    ``grid_warnings``: resolutions below their verified minimum), time (``dt_out``,
    ``t_final_requested``; ``time_method`` the integrator used, ``time_method_requested`` the
    one asked for, ``time_step`` its internal step, NaN for an adaptive one), ``measurement``
    (None: the ideal continuous measurement), wall times in s (``simulation_time_s`` the time
    integration, ``total_time_s`` the whole call, with the design when it was made there).
    ``design``: the loop's design record; ``metrics``: the run's figures of merit.
    """

    thermobeam_version: str
    scenario: str
    loop: str
    completed: bool
    error: str | None
    discretisation: str
    nx: int
    dt_out: float
    t_final_requested: float
    time_method: str
    time_method_requested: str
    time_step: float
    grid_warnings: tuple[str, ...]
    measurement: MeasurementRecord | None
    design: DesignRecord
    metrics: RunMetrics
    simulation_time_s: float
    total_time_s: float


@dataclass
class Results:
    """A finished (or, after a blow-up, partial: ``error`` set) run of ``design`` from the
    initial data of ``scenario`` (whose ``simulation`` holds the settings asked for).

    ``trajectory`` holds the plant state (the observer's appear in ``extra_data``, the dataset
    variables ``*_hat``, ``*_err``); ``X_threshold`` is the level of the metric
    ``time_to_X_below_threshold``.
    """

    scenario: Scenario
    design: LoopDesign
    trajectory: Trajectory
    simulation_time_s: float = 0.0
    total_time_s: float = 0.0
    measurement: MeasurementRecord | None = None
    grid_warnings: tuple[str, ...] = ()
    extra_data: dict = field(default_factory=dict)
    error: str | None = None
    X_threshold: float = DEFAULT_X_THRESHOLD

    @property
    def plant(self) -> SemiDiscretePlant:
        return self.design.plant

    @property
    def loop(self) -> str:
        return self.design.loop

    @property
    def operator(self) -> Any:
        """The loop's operator (:attr:`LoopDesign.operator`)."""
        return self.design.operator

    @property
    def controller(self) -> StateFeedback | None:
        return self.design.controller

    @property
    def rightmost_eigenvalue(self) -> float:
        """Of the d-off loop (``design.spectrum.rightmost_eigenvalue``)."""
        return self.design.spectrum.rightmost_eigenvalue

    @property
    def completed(self) -> bool:
        """Whether the run reached the requested final time without error."""
        return self.error is None and bool(np.isclose(self.t[-1],
                                                      self.scenario.simulation.t_final))

    @property
    def t(self) -> np.ndarray:
        return self.trajectory.t

    @cached_property
    def fields(self) -> dict[str, np.ndarray]:
        """Full nodal fields of the general-form states along the trajectory."""
        return self.plant.fields(self.trajectory.S)

    @cached_property
    def physical(self) -> dict[str, np.ndarray] | None:
        """Physical quantities and energy series (blade scenarios only)."""
        if self.scenario.blade is None:
            return None
        from .physics import Reconstruction

        rec = Reconstruction(self.scenario.blade, self.plant)
        S = self.trajectory.S
        U = self.trajectory.U
        # The plant's own right-hand side with the input actually applied (any loop).
        dSdt = self.plant.apply(S) + np.outer(U, self.plant.B[:, 0])
        return rec.series(S, dSdt, U)

    @cached_property
    def dataset(self):
        import xarray as xr

        f = self.fields
        sy = self.plant.system
        x = self.plant.grid.x
        t = self.t
        data: dict[str, Any] = {
            "xi": (("t", "x"), f["xi"], {"long_name": "xi (Riemann variable)", "units": "1"}),
            "eta": (("t", "x"), f["eta"] * self.scenario.eta_scale,
                    {"long_name": "eta (beam Riemann variable, = eta_scale * eta_g)",
                     "units": "1"}),
            "u": (("t", "x"), f["u"], {"long_name": "u = Delta T (heat PDE state)", "units": "1"}),
            "z": (("t",), f["z"], {"long_name": "z (input ODE state; blade: Delta omega)",
                                   "units": "1"}),
            "d": (("t", "m"), f["d"], {"long_name": "d (heat-flux disturbance)", "units": "1"}),
            "U": (("t",), self.trajectory.U, {"long_name": "general-form input U_g",
                                              "units": "1"}),
        }
        if sy.n == 1:
            data["X"] = (("t",), f["X"][:, 0], {"long_name": "X (tip ODE state)", "units": "1"})
        else:
            data["X"] = (("t", "n"), f["X"], {"long_name": "X (distal ODE state)", "units": "1"})
        if self.controller is not None:
            data["beta"] = (("t", "x"), self.trajectory.S @ self.controller.T.T,
                            {"long_name": "beta (target variable of (cxi2bt))", "units": "1"})
        data.update(self.extra_data)
        phys = self.physical
        if phys is not None:
            for name, (dims, values, attrs) in phys.items():
                data[name] = (dims, values, attrs)
        ds = xr.Dataset(
            {k: xr.Variable(*v) for k, v in data.items()},
            coords={"t": ("t", t, {"long_name": "dimensionless time t = omega0* t*",
                                   "units": "1"}),
                    "x": ("x", x, {"long_name": "dimensionless position x = x*/L*",
                                   "units": "1"})},
        )
        ds.attrs.update(self._attributes())
        return ds

    def _attributes(self) -> dict[str, Any]:
        """The run's parameters, named as in :class:`RunSummary` (and ``t_final`` as in
        :class:`~thermobeam.metrics.RunMetrics`); the scenario's inputs as JSON."""
        sc, traj = self.scenario, self.trajectory
        attrs = {
            "title": f"thermobeam run: scenario '{sc.name}', loop '{self.loop}'",
            "thermobeam_version": __version__,
            "scenario": sc.name,
            "loop": self.loop,
            "discretisation": self.plant.grid.kind.value,
            "nx": int(self.plant.grid.N),
            "t_final": float(self.t[-1]),
            "t_final_requested": float(sc.simulation.t_final),
            "dt_out": float(sc.simulation.dt_out),
            "time_method": traj.method,
            "time_method_requested": traj.method_requested,
            "eta_scale": float(sc.eta_scale),
            "rightmost_eigenvalue": float(self.rightmost_eigenvalue),
            "system_json": json.dumps(jsonable(self.plant.system.summary())),
            "initial_json": json.dumps(jsonable(sc.initial)),
            "design_parameters_json": json.dumps(jsonable(sc.design)),
        }
        if sc.blade is not None:
            attrs["blade_params_json"] = json.dumps(jsonable(sc.blade.params))
            attrs["blade_scenario_json"] = json.dumps(jsonable(sc.blade.scenario))
            attrs["open_choices_json"] = json.dumps(jsonable(sc.blade.choices))
            attrs["derived_json"] = json.dumps({r[0]: [r[1], r[2]] for r in sc.blade.derived()})
            attrs["time_unit_s"] = 1.0 / sc.blade.omega0
        return attrs

    @cached_property
    def metrics(self) -> RunMetrics:
        """The run's figures of merit (:func:`thermobeam.metrics.run_metrics`)."""
        return run_metrics(self, self.X_threshold)

    @cached_property
    def summary(self) -> RunSummary:
        """The run's :class:`RunSummary` (``summary.json`` is its ``to_dict()``)."""
        sim, traj = self.scenario.simulation, self.trajectory
        return RunSummary(
            thermobeam_version=__version__, scenario=self.scenario.name, loop=self.loop,
            completed=self.completed, error=self.error,
            discretisation=self.plant.grid.kind.value, nx=int(self.plant.grid.N),
            dt_out=float(sim.dt_out), t_final_requested=float(sim.t_final),
            time_method=traj.method, time_method_requested=traj.method_requested,
            time_step=float(traj.dt), grid_warnings=tuple(self.grid_warnings),
            measurement=self.measurement, design=self.design.record, metrics=self.metrics,
            simulation_time_s=float(self.simulation_time_s),
            total_time_s=float(self.total_time_s))

    def write(self, directory: str | Path) -> list[Path]:
        """Write ``results.nc`` then ``summary.json`` into the existing ``directory`` (each
        atomically); the files written.  Figures are the caller's
        (:func:`thermobeam.plots.plot_results`)."""
        from .output import atomic_write_netcdf, atomic_write_text

        directory = Path(directory)
        ds, summary = self.dataset, self.summary  # computed before the writes: interruptible
        return [atomic_write_netcdf(ds, directory / "results.nc"),
                atomic_write_text(directory / "summary.json",
                                  json.dumps(summary.to_dict(), indent=2) + "\n")]

    def save(self, out_dir: str | Path, *, overwrite: bool = False) -> list[Path]:
        """Write ``results.nc`` and ``summary.json`` to ``out_dir``, published as a whole
        (:class:`~thermobeam.output.RunDirectory`): ``out_dir`` must be absent or empty unless
        ``overwrite``, which replaces the earlier run entirely.  A run that stopped early (a
        blow-up) is published marked incomplete (``status.json``).  Returns the files written,
        under ``out_dir``.  To add figures, write into the run directory yourself::

            with RunDirectory(out_dir) as run:
                files = results.write(run.path) + plot_results(results, run.path)
        """
        from .output import RunDirectory

        with RunDirectory(out_dir, overwrite=overwrite) as run:
            written = self.write(run.path)
            if not self.completed:
                run.publish(incomplete=self.error or "the run stopped before t_final")
        return [run.final(p) for p in written]
