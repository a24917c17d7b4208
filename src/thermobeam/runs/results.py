"""Results of a run: an xarray Dataset (saved as netCDF) and its summary (summary.json).

Dataset variables (dimensionless general-form states unless a unit says otherwise):
``xi(t, x)``, ``eta(t, x)`` (the beam's eta = r0 eta_g; for a general system eta itself),
``u(t, x)``, ``X(t)`` (``X(t, n)`` if n > 1), ``z(t)``, ``d(t, m)``, ``U(t)`` (general-form input
U_g) and, for the blade, ``U_beam(t)`` = J U_g, the physical energy series and physical-unit
quantities (tip displacement in m, Delta omega in rad/s, root moment and disk torque in N m,
Delta T in K).  Every variable and coordinate has ``units`` (CF: "1" when dimensionless; the
energies' unit is E* I*/L*, written as that many J) and ``long_name``.

Global attributes (CF-1.10, ACDD-1.3; :mod:`thermobeam.runs.provenance`): ``Conventions``,
``title``, ``summary``, ``source``, ``references``, the code's ``thermobeam_version``,
``git_revision``, ``git_status``, the full resolved scenario ``configuration_json`` with its
``configuration_sha256``, and the run's parameters named as in the summary (``scenario``,
``loop``, ``discretisation``, ``nx``, ``dt_out``, ``time_method``, ``time_method_requested``,
``rightmost_eigenvalue``, ``t_final`` = ``metrics.t_final``, ``implementation_json``, ...).

``results.nc`` (:meth:`Results.write`) adds ``date_created`` and ``history`` (the only
attributes that differ between two runs of the same inputs), is compressed (zlib level
:data:`COMPLEVEL` with shuffle, chunks of about :data:`CHUNK_BYTES` along t; lossless) and
leaves out the observer estimates ``*_hat``, which are the state plus its error,
``xi_hat = xi + xi_err`` (:data:`ESTIMATES`): :func:`open_results` opens a file with them
rebuilt (:func:`with_estimates`).

The summary is one typed record, :class:`RunSummary` (``Results.summary``; ``summary.json`` is
its ``to_dict()``): the facts of the run, its design (:class:`~thermobeam.runs.run.DesignRecord`)
and its figures of merit (:class:`~thermobeam.runs.metrics.RunMetrics`, vocabulary in
:mod:`thermobeam.runs.metrics`).  Figures are not written here: the command line and ``reproduce``
draw them (:mod:`thermobeam.reports.plots`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from thermobeam import __version__
from thermobeam.io.output import RunDirectory, atomic_write_netcdf, atomic_write_text
from thermobeam.io.records import Record, jsonable
from thermobeam.numerics.simulate import Trajectory
from thermobeam.plant.physics import Reconstruction
from thermobeam.plant.semidiscrete import SemiDiscretePlant
from thermobeam.plant.timoshenko import KelvinVoigtPlant, TimoshenkoPlant
from thermobeam.plant.timoshenko_energy import TimoshenkoEnergy
from thermobeam.runs import provenance
from thermobeam.runs.metrics import DEFAULT_X_THRESHOLD, RunMetrics, run_metrics
from thermobeam.runs.scenario import Scenario

if TYPE_CHECKING:  # runs imports this module
    import xarray as xr

    from thermobeam.design.control import StateFeedback
    from thermobeam.runs.run import DesignRecord, LoopDesign

#: The states whose observer estimate ``<name>_hat`` results.nc leaves out: it is the state
#: plus the error, ``<name>_hat = <name> + <name>_err``, both stored (3 of the 14 (t, x)
#: fields of an output-feedback run; :func:`with_estimates` rebuilds them).
ESTIMATES = ("xi", "eta", "u", "z", "X", "d")
#: zlib level of results.nc (with the shuffle filter; lossless).  Levels 1, 4 and 9 leave
#: 75.7, 74.9 and 74.5 % of an output-feedback file (float64 mantissas compress little), 9 at
#: 1.4x the write time of 4, 1 no faster (docs/benchmarks.md).
COMPLEVEL = 4
#: Target chunk size (bytes) along t: whole rows in x, so a time slice and a whole field
#: both read few chunks, and below HDF5's 1 MiB per-variable chunk cache.
CHUNK_BYTES = 1 << 19
#: The unit of the dimensionless energies, as physics.Reconstruction names it, and the
#: series in it that are rates (d/dt; also the power terms P_*).
_ENERGY_UNIT = "E* I*/L*"
_ENERGY_RATES = ("energy_rate", "power_total")


@dataclass(frozen=True)
class ImplementationRecord(Record):
    """How the law was implemented and what it did (``summary.json``'s ``"implementation"``).

    ``control_period``: the command held (zero-order hold) for this period, the state (state
    feedback) or the three measurements (output feedback) sampled at the same clock;
    ``measurement_period``: the observer's measurements sampled and held with this period
    (that clock, or alone with a continuous command; None: measured continuously);
    ``input_delay``, ``measurement_delay``: the delays (0: none); ``u_max``: the limit
    ``|U_g| <= u_max`` of the applied input (None: none) and ``u_max_Nm`` the same limit as
    the blade's disk torque ``J* omega0*^2 U_g / 2`` in N m
    (:func:`thermobeam.robustness.implemented.input_unit_Nm`);
    ``step``: the exact propagator's step; ``saturated_fraction``: of the control updates,
    those clipped; ``rate_fit``: the fitted exponential rate (1/time, negative: decaying) of
    ``loop_state_norm`` = ||z|| on the d-off states over the second half of the run (after a
    blow-up: the mean growth rate up to it); ``loop_rate``: the exponential rate of the
    linear loop under this implementation, without the limit
    (:meth:`thermobeam.robustness.loops.LinearLoop.rate`: log(spectral radius)/h of the one-period
    map, or the rightmost root of the delay-line discretisation), a computation independent of the
    time stepping; ``blew_up``: the run stopped at the blow-up threshold; ``noise_std`` and
    ``noise_seed``: the noise on the sampled measurements (0: none;
    :class:`~thermobeam.robustness.loops.Implementation`).
    """

    control_period: float | None
    measurement_period: float | None
    input_delay: float
    measurement_delay: float
    u_max: float | None
    u_max_Nm: float | None
    step: float
    saturated_fraction: float
    rate_fit: float
    loop_rate: float
    blew_up: bool
    noise_std: float | tuple[float, ...] = 0.0
    noise_seed: int = 0


@dataclass(frozen=True)
class ModelRecord(Record):
    """The plant a full-model run simulated (``summary.json``'s ``"model"``, results.nc's
    ``model_json``), dimensionless in the scenario's time scale.

    ``kind``: ``"timoshenko"``; ``mu``: the rotary inertia rho I used and ``mu_physical`` the
    blade's own (:attr:`~thermobeam.model.blade.Blade.mu_phys`); ``root_damping``: K of the root
    damper, Phi_x(1) = u1 - K Phi_t(1); ``u1_source``: the paper's root moment u1 computed
    from the true state or from the observer's estimate; ``rightmost_eigenvalue``: the
    refined rightmost eigenvalue (1/time) of the continuous loop on the full plant with d off,
    its exponential rate (``design.spectrum`` is the design's own, on the slender plant).
    """

    kind: str
    mu: float
    mu_physical: float
    root_damping: float
    u1_source: str
    rightmost_eigenvalue: float


@dataclass(frozen=True)
class RunSummary(Record):
    """The summary of one run (``summary.json``).

    Facts: ``scenario``, ``loop``, ``completed`` (reached the requested final time without
    error), ``error`` (the blow-up message, or None), the grid (``discretisation``, ``nx``,
    ``grid_warnings``: resolutions below their verified minimum), time (``dt_out``,
    ``t_final_requested``; ``time_method`` the integrator used, ``time_method_requested`` the
    one asked for, ``time_step`` its internal step, NaN for an adaptive one), wall times in s
    (``simulation_time_s`` the time integration, ``total_time_s`` the whole call, with the
    design when it was made there).
    ``design``: the loop's design record; ``metrics``: the run's figures of merit; ``diagnostic``:
    whether a delay-robust design can exist for the scenario's plant
    (:class:`thermobeam.robustness.diagnostic.Diagnostic`; None unless the caller attached it, as
    the command line does).  Provenance: ``configuration_sha256`` (of the scenario, as in
    results.nc) and the code's ``git_revision`` (:mod:`thermobeam.runs.provenance`).  A loop
    run as implemented adds its ``implementation``, a run on the full plant its ``model``.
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
    design: DesignRecord
    metrics: RunMetrics
    simulation_time_s: float
    total_time_s: float
    configuration_sha256: str = ""
    git_revision: str = "unknown"
    diagnostic: Record | None = None
    implementation: ImplementationRecord | None = None
    model: ModelRecord | None = None

    #: In summary.json only for a run that has them (an implemented loop; the full plant).
    OPTIONAL_PARTS = ("implementation", "model")


@dataclass
class Results:
    """A finished (or, after a blow-up, partial: ``error`` set) run of ``design`` from the
    initial data of ``scenario`` (whose ``simulation`` holds the settings asked for).

    ``trajectory`` holds the plant state (the observer's appear in ``extra_data``, the dataset
    variables ``*_hat``, ``*_err``); ``X_threshold`` is the level of the metric
    ``time_to_X_below_threshold``; ``diagnostic`` the scenario's
    :class:`~thermobeam.robustness.diagnostic.Diagnostic` when the caller attached one
    (summary.json).  A loop run as implemented (held, delayed, limited:
    :mod:`thermobeam.robustness.implemented`) has its ``implementation`` (its trajectory's
    ``U`` is the input the plant received), a run on the full Timoshenko plant also its
    ``full_plant`` (:class:`FullPlantRun`); the summary and the file carry both.
    """

    scenario: Scenario
    design: LoopDesign
    trajectory: Trajectory
    simulation_time_s: float = 0.0
    total_time_s: float = 0.0
    grid_warnings: tuple[str, ...] = ()
    extra_data: dict = field(default_factory=dict)
    error: str | None = None
    X_threshold: float = DEFAULT_X_THRESHOLD
    diagnostic: Record | None = None
    implementation: ImplementationRecord | None = None
    full_plant: FullPlantRun | None = None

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
        if self.full_plant is not None:
            return self.full_plant.physical(self)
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
        blade = self.scenario.blade
        unit_s = 1.0 / float(blade.omega0) if blade is not None else None
        data = {k: (v[0], v[1], _cf_attributes(k, v[2] if len(v) > 2 else {}, unit_s))
                for k, v in data.items()}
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
        """The CF/ACDD global attributes and provenance (:mod:`thermobeam.runs.provenance`), the
        run's parameters, named as in :class:`RunSummary` (and ``t_final`` as in
        :class:`~thermobeam.runs.metrics.RunMetrics`), and the scenario's inputs as JSON (also
        section by section, the older names)."""
        sc, traj = self.scenario, self.trajectory
        model = (f"the blade of scenario '{sc.name}' (Timoshenko beam, disk, heat)"
                 if sc.blade is not None else f"the general mixed system '{sc.name}'")
        summary = (f"{self.loop} loop of {model}, simulated on a {self.plant.grid.kind.value} "
                   f"grid of nx = {self.plant.grid.N} to t = {float(self.t[-1]):g}: the "
                   "general-form states (xi, eta, u, z, X, d), the input U"
                   + (", the observer errors" if "xi_err" in self.extra_data else "")
                   + (", the energies and physical-unit quantities" if sc.blade is not None
                      else "") + " (PDE backstepping boundary control, Wang and Wang).")
        attrs: dict[str, Any] = provenance.global_attributes(
            f"thermobeam run: scenario '{sc.name}', loop '{self.loop}'", summary)
        attrs.update(provenance.configuration_attributes(sc))
        attrs.update({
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
        })
        if sc.blade is not None:
            attrs["blade_params_json"] = json.dumps(jsonable(sc.blade.params))
            attrs["blade_scenario_json"] = json.dumps(jsonable(sc.blade.scenario))
            attrs["open_choices_json"] = json.dumps(jsonable(sc.blade.choices))
            attrs["derived_json"] = json.dumps({r[0]: [r[1], r[2]] for r in sc.blade.derived()})
            attrs["time_unit_s"] = 1.0 / sc.blade.omega0
        if self.implementation is not None:
            attrs["implementation_json"] = json.dumps(jsonable(self.implementation))
        if self.full_plant is not None:
            m = self.full_plant.model
            attrs["summary"] = (f"The slender design on the full Timoshenko plant (mu = "
                                f"{m.mu:.6g}, root damping {m.root_damping:g}, u1 from the "
                                f"{m.u1_source}): " + attrs["summary"])
            attrs["model_json"] = json.dumps(jsonable(m))
        return attrs

    @cached_property
    def metrics(self) -> RunMetrics:
        """The run's figures of merit (:func:`thermobeam.runs.metrics.run_metrics`)."""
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
            design=self.design.record, metrics=self.metrics,
            simulation_time_s=float(self.simulation_time_s),
            total_time_s=float(self.total_time_s),
            configuration_sha256=self.dataset.attrs["configuration_sha256"],
            git_revision=provenance.git_revision(), diagnostic=self.diagnostic,
            implementation=self.implementation,
            model=None if self.full_plant is None else self.full_plant.model)

    def write(self, directory: str | Path) -> list[Path]:
        """Write ``results.nc`` (:func:`file_form` of the dataset: compressed, without the
        estimates, stamped) then ``summary.json`` into the existing ``directory`` (each
        atomically); the files written.  Figures are the caller's
        (:func:`thermobeam.reports.plots.plot_results`).

        Parameters
        ----------
        directory : str or pathlib.Path
            An existing directory (existing files of those names are replaced).

        Returns
        -------
        list of pathlib.Path
            ``results.nc`` and ``summary.json``.
        """
        directory = Path(directory)
        # Computed before the writes: interruptible.
        ds = file_form(self.dataset, api="thermobeam.runs.results.Results.write")
        summary = self.summary
        return [atomic_write_netcdf(ds, directory / "results.nc"),
                atomic_write_text(directory / "summary.json",
                                  json.dumps(summary.to_dict(), indent=2) + "\n")]

    def save(self, out_dir: str | Path, *, overwrite: bool = False) -> list[Path]:
        """Write ``results.nc`` and ``summary.json`` to ``out_dir``, published as a whole
        (:class:`~thermobeam.io.output.RunDirectory`): ``out_dir`` must be absent or empty unless
        ``overwrite``, which replaces the earlier run entirely.  A run that stopped early (a
        blow-up) is published marked incomplete (``status.json``).  Returns the files written,
        under ``out_dir``.  To add figures, write into the run directory yourself::

            with RunDirectory(out_dir) as run:
                files = results.write(run.path) + plot_results(results, run.path)

        Parameters
        ----------
        out_dir : str or pathlib.Path
            The run directory.
        overwrite : bool
            Whether a non-empty ``out_dir`` is replaced.

        Returns
        -------
        list of pathlib.Path
            ``results.nc`` and ``summary.json`` under ``out_dir``.
        """
        with RunDirectory(out_dir, overwrite=overwrite) as run:
            written = self.write(run.path)
            if not self.completed:
                run.publish(incomplete=self.error or "the run stopped before t_final")
        return [run.final(p) for p in written]


# --- the file form ----------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class FullPlantRun:
    """What a run of the slender design on the full Timoshenko plant adds to its
    :class:`Results` (``Results.full_plant``; made by
    :func:`thermobeam.robustness.implemented.simulate_full_plant`).

    The results' trajectory holds the slender variables of the full state P, ``S = Pi P``
    (:meth:`~thermobeam.plant.timoshenko.TimoshenkoPlant.slender_projection`: xi, eta, u, z, X,
    d keep their names and meaning), the observer error ``e = S_hat - Pi P`` and the input the
    plant received.  ``model``: the plant simulated; ``plant``: the full plant; ``states`` P
    and ``rates`` dP/dt at the output times; ``u1`` the root moment the plant received
    (dimensionless).  The energy series are the full model's
    (:class:`~thermobeam.plant.timoshenko_energy.TimoshenkoEnergy`, rotary kinetic included),
    as are ``Phi``, ``shear_strain`` and ``root_moment``; the slender model's power balance
    (``power_total``, ``P_*``) and thermal pairing ``E_thermal`` do not hold for this plant
    and are left out.  With u1 from the estimate, the fields' values at the root node (where
    p(1) follows from u1) are those of u1 of the true state, as the plant's field maps give
    them; ``root_moment`` uses the u1 the plant received.
    """

    model: ModelRecord
    plant: TimoshenkoPlant | KelvinVoigtPlant
    states: np.ndarray
    rates: np.ndarray
    u1: np.ndarray

    def physical(self, results: Results) -> dict[str, Any]:
        """The physical series of ``results`` (its :attr:`Results.physical`) on this plant.

        Parameters
        ----------
        results : Results
            The run this plant was simulated in.
        """
        fp, P, dP = self.plant, self.states, self.rates
        Pi = fp.slender_projection(results.plant.system.n)
        rec = Reconstruction(results.scenario.blade, results.plant)
        # The slender series of the projected state, with its true rate Pi dP/dt: the fields
        # the two models share (varpi, Delta T, Delta omega, the input) are exact.
        out = rec.series(results.trajectory.S, dP @ Pi.T, results.trajectory.U)
        for name in ("E_thermal", "power_total", *[k for k in out if k.startswith("P_")]):
            out.pop(name, None)
        en = TimoshenkoEnergy(fp)
        E = en.energy(P)
        sc = rec.scales
        eu = {"units": "E* I*/L*", "unit_J": sc.energy_J}
        mo = fp.model
        Phi = en.field("Phi", P)
        out.update({
            "energy": (("t",), E.total, {
                "long_name": "E of the full Timoshenko model (transverse kinetic + rotary "
                             "kinetic + bending + shear + disk), docs/timoshenko.md", **eu}),
            "E_kinetic": (("t",), E.transverse_kinetic,
                          {"long_name": "1/2 a int varpi_t^2", **eu}),
            "E_rotary": (("t",), E.rotary_kinetic,
                         {"long_name": f"1/2 mu int Phi_t^2 (mu = {mo.mu:.6g})", **eu}),
            "E_bending": (("t",), E.bending, {"long_name": "1/2 int Phi_x^2", **eu}),
            "E_shear": (("t",), E.shear, {"long_name": "1/2 b^2 int (varpi_x - Phi)^2", **eu}),
            "E_disk": (("t",), E.disk, {"long_name": "1/2 J Delta omega^2", **eu}),
            "energy_rate": (("t",), en.energy_rate(P, dP),
                            {"long_name": "dE/dt of the full model along dP/dt", **eu}),
            "Phi": (("t", "x"), Phi, {"long_name": "section rotation Phi (a state of the "
                                                   "full model)", "units": "rad"}),
            "shear_strain": (("t", "x"), en.field("varpi_x", P) - Phi,
                             {"long_name": "shear strain varpi_x - Phi", "units": "1"}),
            "root_moment": (("t",), sc.moment_Nm * fp.root_moment(P, self.u1),
                            {"long_name": "root moment u1* = Phi_x(1) E I/L (u1 - K Phi_t(1) "
                                          "on the full plant)", "units": "N m"}),
        })
        return out


def _cf_attributes(name: str, attrs: dict[str, Any],
                   time_unit_s: float | None = None) -> dict[str, Any]:
    """``attrs`` with CF's ``units`` and a ``long_name``.  A dimensionless energy (unit
    E* I*/L*) gets that many joules, a rate of one (d/dt in time units of ``time_unit_s``:
    the energy rate and the power terms) that many watts, both as udunits reads them
    ("27752000.0 J"); a missing long name of an observer variable comes from its name."""
    attrs = dict(attrs)
    if attrs.get("units") == _ENERGY_UNIT and "unit_J" in attrs:
        unit_J = float(attrs["unit_J"])
        if name in _ENERGY_RATES or name.startswith("P_"):
            if time_unit_s is not None:
                attrs["units"] = f"{unit_J / time_unit_s!r} W"
            attrs.setdefault("comment", f"dimensionless power, unit {_ENERGY_UNIT} per time "
                                        f"unit = {unit_J!r} J / {time_unit_s!r} s")
        else:
            attrs["units"] = f"{unit_J!r} J"
            attrs.setdefault("comment", f"dimensionless energy, unit {_ENERGY_UNIT} = "
                                        f"{unit_J!r} J")
    if "long_name" not in attrs:
        state, _, kind = name.rpartition("_")
        if kind == "hat":
            attrs["long_name"] = f"observer estimate of {state}"
        elif kind == "err":
            attrs["long_name"] = f"observer error {state}_hat - {state}"
        else:
            attrs["long_name"] = name
    if attrs.get("units") == _ENERGY_UNIT:  # no time unit known: dimensionless
        attrs["units"] = "1"
    attrs.setdefault("units", "1")
    return attrs


def _encoding(var: xr.Variable) -> dict[str, Any]:
    """Lossless compression; chunks of whole rows along a leading t of about
    :data:`CHUNK_BYTES` (an empty variable is left unchunked: HDF5 needs chunks > 0)."""
    enc: dict[str, Any] = {"zlib": True, "complevel": COMPLEVEL, "shuffle": True}
    if var.ndim and var.size and var.dims[0] == "t":
        row = var.dtype.itemsize * int(np.prod(var.shape[1:], dtype=int))
        enc["chunksizes"] = (max(1, min(var.shape[0], CHUNK_BYTES // row)), *var.shape[1:])
    elif var.ndim and var.size:
        enc["chunksizes"] = tuple(var.shape)
    return enc


def file_form(ds: xr.Dataset, *, api: str = "thermobeam.runs.results.file_form",
              created: str | None = None) -> xr.Dataset:
    """``ds`` as results.nc stores it: the observer estimates left out (:data:`ESTIMATES`,
    rebuilt by :func:`with_estimates`), every variable compressed (its ``encoding``, which
    ``to_netcdf`` applies), and ``date_created`` / ``history`` (``created`` or now; ``api``
    the call recorded unless a command line is, :func:`thermobeam.runs.provenance.invocation`).
    A new Dataset sharing the arrays; ``ds`` is unchanged.

    Parameters
    ----------
    ds : xarray.Dataset
        A run's dataset (:attr:`Results.dataset`).
    api : str
        The Python API call recorded in ``history``.
    created : str, optional
        The creation time (ISO 8601); default now.

    Returns
    -------
    xarray.Dataset
    """
    dropped = [f"{n}_hat" for n in ESTIMATES
               if f"{n}_hat" in ds and n in ds and f"{n}_err" in ds]
    out = ds.drop_vars(dropped).copy(deep=False)
    for var in out.variables.values():
        var.encoding = _encoding(var)
    attrs = dict(out.attrs)
    attrs.update(provenance.creation_attributes(api, created))
    if dropped:
        attrs["comment"] = (
            "The observer estimates " + ", ".join(dropped) + " are not stored: each is the "
            "state plus its error (xi_hat = xi + xi_err); thermobeam.runs.results.open_results "
            "opens this file with them rebuilt.")
        attrs["estimates_omitted"] = " ".join(dropped)
    out.attrs = attrs
    return out


def with_estimates(ds: xr.Dataset) -> xr.Dataset:
    """``ds`` with each observer estimate ``<name>_hat = <name> + <name>_err`` that it lacks
    and can rebuild (:data:`ESTIMATES`).  The same numbers as the run's own, except eta_hat
    (r0 (eta_g + e) there, eta + r0 e here: within one rounding, 2e-16 relative).

    Parameters
    ----------
    ds : xarray.Dataset
        A run's dataset, or ``results.nc`` opened.

    Returns
    -------
    xarray.Dataset
        ``ds`` itself if nothing is rebuilt, else a new Dataset.
    """
    extra = {}
    for n in ESTIMATES:
        if f"{n}_hat" not in ds and n in ds and f"{n}_err" in ds:
            est = ds[n] + ds[f"{n}_err"]
            est.attrs = _cf_attributes(f"{n}_hat", {"units": ds[n].attrs.get("units", "1")})
            extra[f"{n}_hat"] = est
    return ds.assign(extra) if extra else ds


def open_results(path: str | Path) -> xr.Dataset:
    """Open a ``results.nc`` (``xarray.open_dataset``) with the observer estimates rebuilt
    (:func:`with_estimates`); use it as a context manager to close the file.

    Parameters
    ----------
    path : str or pathlib.Path
        The ``results.nc`` file.

    Returns
    -------
    xarray.Dataset
    """
    import xarray as xr

    ds = xr.open_dataset(path)
    full = with_estimates(ds)
    if full is not ds:
        full.set_close(ds.close)
    return full
