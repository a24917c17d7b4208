"""Figures of merit of a run: one typed record (:class:`RunMetrics`), one vocabulary.

:func:`run_metrics` computes them from a run's dataset; ``Results.metrics``,
``summary.json`` (``"metrics"``), the report of ``thermobeam reproduce`` and the rows of the
design study all use this record and these names, nothing else.

Conventions: ``X_initial`` / ``X_peak`` / ``X_final`` are ``|X(0)|``, ``max_t |X(t)|``,
``|X(T)|`` with ``|.|`` the Euclidean norm for n > 1 (the absolute value for n = 1; the signed
series are in ``results.nc``), T the last output time; ``*_rate_fit`` is the least-squares
exponential rate of the series over the second half of the run (:func:`fitted_rate`, 1/time,
negative for decay); norms of fields are discrete L2 norms in x with the grid's quadrature
weights (``grid.w``).  Units: dimensionless general-form (time t = omega0* t*) unless the
name ends in an SI unit (``_s``, ``_m``, ``_rad_s``, ``_Nm``, ``_K``, ``_J``).

==============================================  ================================================
name                                            meaning
==============================================  ================================================
``t_final``                                     last output time T of the run (dimensionless)
``X_initial``, ``X_peak``, ``X_final``          ``|X(0)|``, ``max_t |X(t)|``, ``|X(T)|``
``X_rate_fit``                                  fitted rate of ``|X(t)|``
``X_threshold``                                 level of ``time_to_X_below_threshold``
``time_to_X_below_threshold``                   first time after which ``|X| < X_threshold``
                                                holds to T (None: not within the run)
``U_peak``, ``U_final``                         ``max_t |U(t)|``, ``|U(T)|`` (the input U_g)
``d_initial``                                   ``|d(0)|`` (the disturbance's initial size)
``xi_eta_norm_{initial,peak,final,rate_fit}``   L2 norm of (xi, eta) (eta as in ``results.nc``)
``state_norm_{initial,peak,final,rate_fit}``    ``sqrt(|xi|^2 + |eta|^2 + |u|^2 + z^2 + |X|^2 +
                                                |d|^2)``
``state_norm_without_d_{final,rate_fit}``       the same without ``|d|^2``
``observer.error_{initial,final,rate_fit}``     state norm of the observer error e = S_hat - S
``observer.error_ratio``                        ``error_final / error_initial`` (0 if e(0) = 0)
``observer.xi_eta_error_{initial,peak,final}``  L2 norm of the (xi, eta) part of e
``physical.energy_{initial,peak,final}``        total energy of the blade (unit E* I*/L*)
``physical.energy_ratio``                       ``energy_final / energy_initial``
``physical.energy_rate_fit``                    fitted rate of the energy (twice the state's)
``physical.energy_{initial,peak,final}_J``      the same in J
``physical.U_beam_peak``                        ``max_t |J U_g|``, the input of (st3)
``physical.tip_displacement_{peak,final}_m``    tip displacement, m
``physical.delta_omega_{peak,final}_rad_s``     disk angular-velocity error, rad/s
``physical.root_moment_{peak,final}_Nm``        root bending moment, N m
``physical.disk_torque_{peak,final}_Nm``        disk torque (the control), N m
``physical.delta_T_{peak,final}_K``             ``max_x |Delta T|``, K
``physical.time_unit_s``                        one dimensionless time unit (1/omega0*), s
``physical.t_final_s``                          ``t_final`` in s
``physical.length_unit_m``                      blade length L*, m (tip displacement = X L*)
``physical.energy_unit_J``                      E* I*/L*, J
==============================================  ================================================

``observer`` is None without an observer (open loop, state feedback), ``physical`` None for a
system that is not the blade.  ``RunMetrics.to_dict()`` is the JSON form (nested the same way).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from thermobeam.io.records import Record

if TYPE_CHECKING:  # a run; metrics never imports results (results imports metrics)
    from thermobeam.runs.results import Results

#: Default level of ``time_to_X_below_threshold`` (dimensionless |X|).
DEFAULT_X_THRESHOLD = 1e-3


def fitted_rate(t: np.ndarray, y: np.ndarray, fraction: float = 0.5) -> float:
    """Least-squares exponential rate of ``|y|`` over the last ``fraction`` of the run.

    1/time; NaN when fewer than three non-zero values are left.

    Parameters
    ----------
    t : numpy.ndarray
        The output times (K,).
    y : numpy.ndarray
        The series (K,) at those times.
    fraction : float
        The part of the run, at its end, the fit uses (0 to 1).

    Returns
    -------
    float
        The slope of ``log |y|`` against t (negative for decay), or NaN.
    """
    k0 = int((1.0 - fraction) * (t.size - 1))
    ya = np.abs(y[k0:])
    ok = ya > 0
    if ok.sum() < 3:
        return float("nan")
    return float(np.polyfit(t[k0:][ok], np.log(ya[ok]), 1)[0])


def time_below(t: np.ndarray, y: np.ndarray, level: float) -> float | None:
    """First output time after which ``|y| < level`` holds to the end of the run.

    ``None`` if ``|y(T)| >= level`` (not reached within the run).

    Parameters
    ----------
    t : numpy.ndarray
        The output times (K,).
    y : numpy.ndarray
        The series (K,) at those times.
    level : float
        The threshold on ``|y|``.

    Returns
    -------
    float or None
        That time (``t[0]`` when ``|y| < level`` throughout), or None.
    """
    above = np.flatnonzero(np.abs(np.asarray(y)) >= level)
    if above.size == 0:
        return float(t[0])
    if above[-1] == t.size - 1:
        return None
    return float(t[above[-1] + 1])


def l2_norm(field: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Discrete L2 norm in x of a (t, x) field with quadrature weights ``w``.

    Parameters
    ----------
    field : numpy.ndarray
        The field (K, N+1): one row per output time.
    w : numpy.ndarray
        The grid's quadrature weights (N+1,) (``grid.w``).

    Returns
    -------
    numpy.ndarray
        ``sqrt(int field^2 dx)`` per output time (K,).
    """
    return np.sqrt(np.abs(field**2 @ w))


def series_norm(v: np.ndarray) -> np.ndarray:
    """``|v(t)|`` per output time.

    The absolute value of a (t,) series, the Euclidean norm of a (t, k) one.

    Parameters
    ----------
    v : numpy.ndarray
        The series, (K,) or (K, k).

    Returns
    -------
    numpy.ndarray
        ``|v|`` per output time (K,).
    """
    v = np.asarray(v, dtype=float)
    return np.abs(v) if v.ndim == 1 else np.linalg.norm(v, axis=1)


def state_norm(results: Results, prefix: str = "", suffix: str = "",
               with_d: bool = True) -> np.ndarray:
    """``sqrt(|xi|^2 + |eta|^2 + |u|^2 + z^2 + |X|^2 [+ |d|^2])`` along the run.

    For the plant (no prefix) or the observer error (``suffix='_err'``).

    Parameters
    ----------
    results : Results
        The run (its dataset and the plant's grid weights).
    prefix, suffix : str
        Put before and after each field's name to form the dataset variable read
        (``prefix + "xi" + suffix``, ...).
    with_d : bool
        Whether ``|d|^2`` is included.

    Returns
    -------
    numpy.ndarray
        The norm per output time.
    """
    ds, w = results.dataset, results.plant.grid.w
    total = np.zeros(ds.sizes["t"])
    for name in ("xi", "eta", "u"):
        total += l2_norm(ds[prefix + name + suffix].values, w) ** 2
    for name in ("z", "X") + (("d",) if with_d else ()):
        total += series_norm(ds[prefix + name + suffix].values) ** 2
    return np.sqrt(total)


@dataclass(frozen=True)
class ObserverErrorMetrics(Record):
    """The observer error e = S_hat - S (hat minus true, (widSt)), dimensionless: its whole
    state norm (``error_*``, as :func:`state_norm`) and its (xi, eta) L2 norm."""

    error_initial: float
    error_final: float
    error_ratio: float
    error_rate_fit: float
    xi_eta_error_initial: float
    xi_eta_error_peak: float
    xi_eta_error_final: float


@dataclass(frozen=True)
class PhysicalMetrics(Record):
    """The blade in physical units (names ending in an SI unit) and its energy (unit
    E* I*/L*, also in J).  Peaks are ``max_t |.|``, finals ``|.(T)|``; ``delta_T`` is
    ``max_x |Delta T(x, t)|``."""

    energy_initial: float
    energy_peak: float
    energy_final: float
    energy_ratio: float
    energy_rate_fit: float
    energy_initial_J: float
    energy_peak_J: float
    energy_final_J: float
    U_beam_peak: float
    tip_displacement_peak_m: float
    tip_displacement_final_m: float
    delta_omega_peak_rad_s: float
    delta_omega_final_rad_s: float
    root_moment_peak_Nm: float
    root_moment_final_Nm: float
    disk_torque_peak_Nm: float
    disk_torque_final_Nm: float
    delta_T_peak_K: float
    delta_T_final_K: float
    time_unit_s: float
    t_final_s: float
    length_unit_m: float
    energy_unit_J: float


@dataclass(frozen=True)
class RunMetrics(Record):
    """The figures of merit of one run (the vocabulary of the module docstring; dimensionless
    general-form units)."""

    t_final: float
    X_initial: float
    X_peak: float
    X_final: float
    X_rate_fit: float
    X_threshold: float
    time_to_X_below_threshold: float | None
    U_peak: float
    U_final: float
    d_initial: float
    xi_eta_norm_initial: float
    xi_eta_norm_peak: float
    xi_eta_norm_final: float
    xi_eta_norm_rate_fit: float
    state_norm_initial: float
    state_norm_peak: float
    state_norm_final: float
    state_norm_rate_fit: float
    state_norm_without_d_final: float
    state_norm_without_d_rate_fit: float
    observer: ObserverErrorMetrics | None = None
    physical: PhysicalMetrics | None = None


def _peak(v: np.ndarray) -> float:
    return float(np.abs(v).max())


def _final(v: np.ndarray) -> float:
    return float(np.abs(np.asarray(v)[-1]).max())


def observer_error_metrics(results: Results) -> ObserverErrorMetrics | None:
    """The observer-error figures of a run with an observer (``*_err`` in its dataset).

    Parameters
    ----------
    results : Results
        The run.

    Returns
    -------
    ObserverErrorMetrics or None
        The figures, or None when the dataset has no observer error.
    """
    ds, t, w = results.dataset, results.t, results.plant.grid.w
    if "xi_err" not in ds:
        return None
    xe = np.sqrt(l2_norm(ds["xi_err"].values, w) ** 2 + l2_norm(ds["eta_err"].values, w) ** 2)
    err = state_norm(results, suffix="_err")
    return ObserverErrorMetrics(
        error_initial=float(err[0]), error_final=float(err[-1]),
        error_ratio=float(err[-1] / err[0]) if err[0] > 0 else 0.0,
        error_rate_fit=fitted_rate(t, err),
        xi_eta_error_initial=float(xe[0]), xi_eta_error_peak=float(xe.max()),
        xi_eta_error_final=float(xe[-1]))


def physical_metrics(results: Results) -> PhysicalMetrics | None:
    """The physical-unit figures of a blade run (``energy`` and the SI series in its
    dataset).

    Parameters
    ----------
    results : Results
        The run.

    Returns
    -------
    PhysicalMetrics or None
        The figures, or None when the dataset has no ``energy`` (not a blade run).
    """
    ds, t = results.dataset, results.t
    if "energy" not in ds:
        return None
    E = ds["energy"].values
    unit = float(ds["energy"].attrs["unit_J"])
    tu = float(ds.attrs["time_unit_s"])
    blade = results.scenario.blade
    dT = np.abs(ds["delta_T"].values).max(axis=1)  # max over x, per time
    return PhysicalMetrics(
        energy_initial=float(E[0]), energy_peak=float(E.max()), energy_final=float(E[-1]),
        energy_ratio=float(E[-1] / E[0]), energy_rate_fit=fitted_rate(t, E),
        energy_initial_J=float(E[0] * unit), energy_peak_J=float(E.max() * unit),
        energy_final_J=float(E[-1] * unit),
        U_beam_peak=_peak(ds["U_beam"].values),
        tip_displacement_peak_m=_peak(ds["tip_displacement"].values),
        tip_displacement_final_m=_final(ds["tip_displacement"].values),
        delta_omega_peak_rad_s=_peak(ds["delta_omega"].values),
        delta_omega_final_rad_s=_final(ds["delta_omega"].values),
        root_moment_peak_Nm=_peak(ds["root_moment"].values),
        root_moment_final_Nm=_final(ds["root_moment"].values),
        disk_torque_peak_Nm=_peak(ds["disk_torque"].values),
        disk_torque_final_Nm=_final(ds["disk_torque"].values),
        delta_T_peak_K=float(dT.max()), delta_T_final_K=float(dT[-1]),
        time_unit_s=tu, t_final_s=float(t[-1] * tu),
        length_unit_m=float(blade.params.L), energy_unit_J=unit)


def run_metrics(results: Results, X_threshold: float = DEFAULT_X_THRESHOLD) -> RunMetrics:
    """The figures of merit of one run (module docstring), from its dataset.

    Parameters
    ----------
    results : Results
        The run.
    X_threshold : float
        The level of ``time_to_X_below_threshold`` (dimensionless ``|X|``).

    Returns
    -------
    RunMetrics
        The figures (``observer`` and ``physical`` None where they do not apply).
    """
    ds, t, w = results.dataset, results.t, results.plant.grid.w
    Xn = series_norm(ds["X"].values)
    U = ds["U"].values
    xe = np.sqrt(l2_norm(ds["xi"].values, w) ** 2 + l2_norm(ds["eta"].values, w) ** 2)
    norm = state_norm(results)
    norm_nod = state_norm(results, with_d=False)
    return RunMetrics(
        t_final=float(t[-1]),
        X_initial=float(Xn[0]), X_peak=float(Xn.max()), X_final=float(Xn[-1]),
        X_rate_fit=fitted_rate(t, Xn), X_threshold=float(X_threshold),
        time_to_X_below_threshold=time_below(t, Xn, X_threshold),
        U_peak=_peak(U), U_final=float(abs(U[-1])),
        d_initial=float(np.linalg.norm(ds["d"].values[0])),
        xi_eta_norm_initial=float(xe[0]), xi_eta_norm_peak=float(xe.max()),
        xi_eta_norm_final=float(xe[-1]), xi_eta_norm_rate_fit=fitted_rate(t, xe),
        state_norm_initial=float(norm[0]), state_norm_peak=float(norm.max()),
        state_norm_final=float(norm[-1]), state_norm_rate_fit=fitted_rate(t, norm),
        state_norm_without_d_final=float(norm_nod[-1]),
        state_norm_without_d_rate_fit=fitted_rate(t, norm_nod),
        observer=observer_error_metrics(results),
        physical=physical_metrics(results))
