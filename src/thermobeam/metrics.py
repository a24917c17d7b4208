"""Figures of merit of a finished run (what ``summary.json`` of ``reproduce`` and the design
study report): peaks, final values, fitted exponential rates, settling times, observer-error
ratios, and the physical-unit peaks of a blade run.

Norms of fields are discrete L2 norms with the grid's quadrature weights (``grid.w``), the same
quadrature every other part of thermobeam uses.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .results import Results, fitted_rate


def time_below(t: np.ndarray, y: np.ndarray, level: float) -> float | None:
    """First output time after which ``|y| < level`` holds to the end of the run; ``None`` if
    ``|y(T)| >= level`` (not reached within the run)."""
    above = np.flatnonzero(np.abs(np.asarray(y)) >= level)
    if above.size == 0:
        return float(t[0])
    if above[-1] == t.size - 1:
        return None
    return float(t[above[-1] + 1])


def _l2(results: Results, field: np.ndarray) -> np.ndarray:
    """Discrete L2 norm in x of a (t, x) field."""
    return np.sqrt(np.abs(field**2 @ results.plant.grid.w))


def state_norm(results: Results, prefix: str = "", suffix: str = "",
               with_d: bool = True) -> np.ndarray:
    """``sqrt(|xi|^2 + |eta|^2 + |u|^2 + z^2 + |X|^2 [+ |d|^2])`` along the run, for the plant
    (no prefix) or the observer error (``suffix='_err'``)."""
    ds = results.dataset
    total = np.zeros(results.t.size)
    for name in ("xi", "eta", "u"):
        total += _l2(results, ds[prefix + name + suffix].values) ** 2
    for name in ("z", "X") + (("d",) if with_d else ()):
        v = ds[prefix + name + suffix].values
        total += v**2 if v.ndim == 1 else (v**2).sum(axis=1)
    return np.sqrt(total)


def _peak(v: np.ndarray) -> float:
    return float(np.abs(v).max())


def run_metrics(results: Results, X_threshold: float = 1e-3) -> dict[str, Any]:
    """The figures of merit of one run (dimensionless general-form units unless the key says
    otherwise; ``*_m``, ``*_Nm``, ``*_rad_s``, ``*_K``, ``*_J`` are SI)."""
    ds, t, s = results.dataset, results.t, results.summary
    X = ds["X"].values
    Xn = np.abs(X) if X.ndim == 1 else np.linalg.norm(X, axis=1)
    U = ds["U"].values
    out: dict[str, Any] = {
        "loop": results.loop,
        "t_final": float(t[-1]),
        "completed": bool(s["completed"]),
        "dt_out": float(results.scenario.simulation.dt_out),
        "nx": int(results.plant.grid.N),
        "rightmost_eigenvalue": float(results.rightmost_eigenvalue),
        "X_initial": float(Xn[0]),
        "d_initial_norm": float(np.linalg.norm(ds["d"].values[0])),
        "X_peak": float(Xn.max()),
        "X_final": float(Xn[-1]),
        "X_rate_fit": fitted_rate(t, Xn),
        "time_to_X_below_threshold": time_below(t, Xn, X_threshold),
        "X_threshold": X_threshold,
        "U_peak": _peak(U),
        "U_final": float(abs(U[-1])),
    }
    xe = np.sqrt(_l2(results, ds["xi"].values) ** 2 + _l2(results, ds["eta"].values) ** 2)
    out.update({"xi_eta_norm_initial": float(xe[0]), "xi_eta_norm_peak": float(xe.max()),
                "xi_eta_norm_final": float(xe[-1]), "xi_eta_norm_rate_fit": fitted_rate(t, xe)})
    norm = state_norm(results)
    norm_nod = state_norm(results, with_d=False)
    out.update({
        "state_norm_initial": float(norm[0]),
        "state_norm_peak": float(norm.max()),
        "state_norm_final": float(norm[-1]),
        "state_norm_rate_fit": fitted_rate(t, norm),
        "state_norm_without_d_final": float(norm_nod[-1]),
        "state_norm_without_d_rate_fit": fitted_rate(t, norm_nod),
    })
    if "xi_err" in ds:
        xe_err = np.sqrt(_l2(results, ds["xi_err"].values) ** 2
                         + _l2(results, ds["eta_err"].values) ** 2)
        out.update({"xi_eta_error_initial": float(xe_err[0]),
                    "xi_eta_error_peak": float(xe_err.max()),
                    "xi_eta_error_final": float(xe_err[-1])})
        err = state_norm(results, suffix="_err")
        out.update({
            "observer_error_initial": float(err[0]),
            "observer_error_final": float(err[-1]),
            "observer_error_ratio": float(err[-1] / err[0]) if err[0] > 0 else 0.0,
            "observer_error_rate_fit": fitted_rate(t, err),
        })
    if "energy" in ds:
        E = ds["energy"].values
        unit = float(ds["energy"].attrs["unit_J"])
        out.update({
            "energy_initial": float(E[0]),
            "energy_peak": float(E.max()),
            "energy_final": float(E[-1]),
            "energy_ratio": float(E[-1] / E[0]),
            "energy_rate_fit": fitted_rate(t, E),
            "energy_initial_J": float(E[0] * unit),
            "energy_peak_J": float(E.max() * unit),
            "energy_final_J": float(E[-1] * unit),
            "U_beam_peak": _peak(ds["U_beam"].values),
            "tip_displacement_peak_m": _peak(ds["tip_displacement"].values),
            "tip_displacement_final_m": float(abs(ds["tip_displacement"].values[-1])),
            "delta_omega_peak_rad_s": _peak(ds["delta_omega"].values),
            "delta_omega_final_rad_s": float(abs(ds["delta_omega"].values[-1])),
            "root_moment_peak_Nm": _peak(ds["root_moment"].values),
            "root_moment_final_Nm": float(abs(ds["root_moment"].values[-1])),
            "disk_torque_peak_Nm": _peak(ds["disk_torque"].values),
            "disk_torque_final_Nm": float(abs(ds["disk_torque"].values[-1])),
            "delta_T_peak_K": _peak(ds["delta_T"].values),
            "delta_T_final_K": float(np.abs(ds["delta_T"].values[-1]).max()),
            "time_unit_s": float(ds.attrs["time_unit_s"]),
            "t_final_s": float(t[-1] * ds.attrs["time_unit_s"]),
        })
    return out
