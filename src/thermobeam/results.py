"""Results of a run: an xarray Dataset (saved as netCDF), the key figures (summary.json).

Dataset variables (dimensionless general-form states unless a unit says otherwise):
``xi(t, x)``, ``eta(t, x)`` (the beam's eta = r0 eta_g; for a general system eta itself),
``u(t, x)``, ``X(t)`` (``X(t, n)`` if n > 1), ``z(t)``, ``d(t, m)``, ``U(t)`` (general-form input
U_g) and, for the blade, ``U_beam(t)`` = J U_g, the physical energy series and physical-unit
quantities (tip displacement in m, Delta omega in rad/s, root moment and disk torque in N m,
Delta T in K).  The run's parameters are stored as attributes.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, is_dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .scenario import Scenario
from .semidiscrete import SemiDiscretePlant
from .simulate import Trajectory


def _jsonable(obj: Any) -> Any:
    if is_dataclass(obj) and not isinstance(obj, type):
        return {k: _jsonable(v) for k, v in asdict(obj).items()}
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if callable(obj):
        return getattr(obj, "__name__", repr(obj))
    return obj


def fitted_rate(t: np.ndarray, y: np.ndarray, fraction: float = 0.5) -> float:
    """Least-squares exponential rate of |y| over the last ``fraction`` of the run."""
    k0 = int((1.0 - fraction) * (t.size - 1))
    ya = np.abs(y[k0:])
    ok = ya > 0
    if ok.sum() < 3:
        return float("nan")
    return float(np.polyfit(t[k0:][ok], np.log(ya[ok]), 1)[0])


@dataclass
class Results:
    """A finished (or, after a blow-up, partial) run."""

    scenario: Scenario
    plant: SemiDiscretePlant
    trajectory: Trajectory
    loop: str
    operator: np.ndarray
    wall_time_s: float
    rightmost_eigenvalue: float
    extra_summary: dict = field(default_factory=dict)
    law: Any = None
    extra_data: dict = field(default_factory=dict)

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
                    {"long_name": "eta (beam Riemann variable, = eta_scale * eta_g)", "units": "1"}),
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
        if self.law is not None:
            data["beta"] = (("t", "x"), self.trajectory.S @ self.law.T.T,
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
        sc = self.scenario
        attrs = {
            "title": f"thermobeam run: scenario '{sc.name}', loop '{self.loop}'",
            "thermobeam_version": __version__,
            "scenario": sc.name,
            "loop": self.loop,
            "discretisation": self.plant.grid.kind.value,
            "nx": int(self.plant.grid.N),
            "t_final": float(self.t[-1]),
            "dt_out": float(sc.simulation.dt_out),
            "time_method": self.trajectory.method,
            "eta_scale": float(sc.eta_scale),
            "rightmost_eigenvalue": float(self.rightmost_eigenvalue),
            "system_json": json.dumps(_jsonable(self.plant.system.summary())),
            "initial_json": json.dumps(_jsonable(sc.initial)),
            "design_json": json.dumps(_jsonable(sc.design)),
        }
        if sc.blade is not None:
            attrs["blade_params_json"] = json.dumps(_jsonable(sc.blade.params))
            attrs["blade_scenario_json"] = json.dumps(_jsonable(sc.blade.scenario))
            attrs["open_choices_json"] = json.dumps(_jsonable(sc.blade.choices))
            attrs["derived_json"] = json.dumps({r[0]: [r[1], r[2]] for r in sc.blade.derived()})
            attrs["time_unit_s"] = 1.0 / sc.blade.omega0
        return attrs

    @cached_property
    def summary(self) -> dict[str, Any]:
        f = self.fields
        X = f["X"]
        Xn = np.linalg.norm(X, axis=1)
        out: dict[str, Any] = {
            "scenario": self.scenario.name,
            "loop": self.loop,
            "t_final": float(self.t[-1]),
            "completed": bool(np.isclose(self.t[-1], self.scenario.simulation.t_final)),
            "nx": int(self.plant.grid.N),
            "discretisation": self.plant.grid.kind.value,
            "dt_out": float(self.scenario.simulation.dt_out),
            "time_method": self.trajectory.method,
            "X_initial": X[0].tolist() if X.shape[1] > 1 else float(X[0, 0]),
            "X_final": X[-1].tolist() if X.shape[1] > 1 else float(X[-1, 0]),
            "max_abs_X": float(Xn.max()),
            "X_growth_rate_fit": fitted_rate(self.t, Xn),
            "max_abs_U": float(np.abs(self.trajectory.U).max()),
            "rightmost_eigenvalue": float(self.rightmost_eigenvalue),
            "wall_time_s": float(self.wall_time_s),
        }
        phys = self.physical
        if phys is not None:
            E = phys["energy"][1]
            out["energy_initial"] = float(E[0])
            out["energy_final"] = float(E[-1])
            out["energy_growth_rate_fit"] = fitted_rate(self.t, E)
            out["energy_unit_J"] = float(self.scenario.blade.EI / self.scenario.blade.params.L)
            out["tip_displacement_final_m"] = float(phys["tip_displacement"][1][-1])
            out["time_unit_s"] = float(1.0 / self.scenario.blade.omega0)
        else:
            out["energy_initial"] = None
            out["energy_final"] = None
        out.update(self.extra_summary)
        return out

    def save(self, out_dir: str | Path, figures: bool = True, *,
             overwrite: bool = False) -> list[Path]:
        """Write ``results.nc``, ``summary.json`` and (optionally) the PNG figures to
        ``out_dir``, published as a whole (:class:`~thermobeam.output.RunDirectory`): ``out_dir``
        must be absent or empty unless ``overwrite``, which replaces the earlier run entirely.
        A run that stopped early (a blow-up) is published marked incomplete (``status.json``).
        Returns the files written, under ``out_dir``."""
        from .output import RunDirectory, atomic_write_netcdf, atomic_write_text

        with RunDirectory(out_dir, overwrite=overwrite) as run:
            ds, summary = self.dataset, self.summary  # computed before the writes: interruptible
            written = [atomic_write_netcdf(ds, run.path / "results.nc"),
                       atomic_write_text(run.path / "summary.json",
                                         json.dumps(summary, indent=2) + "\n")]
            if figures:
                from .plots import plot_results

                written += plot_results(self, run.path)
            if not summary["completed"]:
                run.publish(incomplete=summary.get("error", "the run stopped before t_final"))
        return [run.final(p) for p in written]
