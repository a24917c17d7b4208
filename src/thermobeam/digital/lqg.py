"""A digital output-feedback LQG for the full Timoshenko blade, on its exact sampled-data model.

**Domain and plant.**  The full Timoshenko blade of :mod:`thermobeam.plant.timoshenko` on x in
[0, 1] (x = 0 the free tip, x = 1 the root at the disk), dimensionless (time unit 1/omega0,
lengths L* = 1 m, moments E I/L), discretised by :func:`~thermobeam.plant.timoshenko.
full_timoshenko_plant` on a grid (Chebyshev for the Kelvin–Voigt plant of the real blade):
``P' = A P + B_in u`` on the states ``keep`` (the exosystem d switched off: d = 0 is
invariant and no input reaches it).  Inputs (:data:`INPUTS`):

* ``"disk-torque"``: u = U_g, the disk torque of the general form (column ``B`` on z);
  physical disk torque ``J* omega0^2 U_g / 2`` [N m].  The plant is ``A`` (the paper's root
  moment ``u1 = u1_row P`` substituted, part of the plant as in the paper's open loop).
* ``"disk-torque+root-moment"``: u = (U_g, u1), the root moment u1 [E I/L N m] given from
  outside (a piezo stack at the root): the plant is ``A_free`` with columns ``[B, B_u1]``;
  the paper's u1 law is *not* in the plant.

Measurements (:data:`SENSORS`, any non-empty subset, in this order):

* ``"tip"``: the tip displacement X = varpi(0) [L* = 1 m] (blade-tip timing or a capacitive
  probe in the casing);
* ``"speed"``: the disk speed error z = Delta omega [omega0 rad/s] (a shaft encoder);
* ``"root"``: the elastic root bending moment Phi_x(1) [E I/L N m], what a strain gauge at
  the root (or the piezo stack used as a sensor) reads: the curvature at the root times E I.
  The full moment ``Phi_x + tau Phi_xt`` at the root equals u1 (``root_moment``, with no root
  damper), so when u1 is an input it would only echo the command: the strain is the
  measurement that carries information; on the paper's plant the two differ by the
  Kelvin–Voigt term tau Phi_xt(1) (tau = 1e-4).

All three are values of the continuum solution (not of the grid), so a controller designed on
one grid reads them from a plant on any other.

**The sampled-data model** (the modified z-transform).  The controller samples at
``t_k = k h``; the command u_k computed at t_k is held and reaches the plant ``delta_u``
late, so over ``[t_k, t_k + h)`` the plant sees u_{k-1} on ``[t_k, t_k + delta_u)`` and u_k
on ``[t_k + delta_u, t_k + h)`` (0 <= delta_u <= h).  With ``Gamma(s) = int_0^s e^{A r} dr
B_in`` (the top-right block of ``exp([[A, B_in], [0, 0]] s)``)::

    x_{k+1} = Phi x_k + Gamma_1 m_k + Gamma_0 u_k,   m_{k+1} = u_k   (m_k = u_{k-1})
    Phi = e^{A h},  Gamma_0 = Gamma(h - delta_u),  Gamma_1 = e^{A (h - delta_u)} Gamma(delta_u)

(x_k = P(t_k)).  The measurement y_k = C P(t_k - delta_y) (0 <= delta_y <= h) is taken
``sigma = h - delta_y`` after t_{k-1}: propagating forward from t_{k-1} (never backward:
e^{-A delta} of the heat and Kelvin–Voigt modes, |lambda| ~ 1e6, does not exist in floating
point), with s1 = min(sigma, delta_u)::

    P(t_{k-1} + sigma) = e^{A sigma} x_{k-1} + e^{A (sigma - s1)} Gamma(s1) m_{k-1}
                         + Gamma(sigma - s1) u_{k-1}

so ``y_k = C_x x_{k-1} + C_m m_{k-1} + D u_{k-1} + noise``: the measurement that arrives
during period k-1 is an output of step k-1 (with feedthrough D, zero when
sigma <= delta_u, as at the targets h = 0.1, delta_u = delta_y = 0.05).  A delay above h
needs more input (or state) memory and is refused (ParameterError naming ``input_delay`` or
``measurement_delay``).  The exponentials are taken of the diagonally balanced matrices
(LAPACK's power-of-two scaling, exact), which keeps the slow modes accurate next to the
heat rows of ``A`` (1e10 at nx 32).  Checked against a Radau integration of the continuous
plant (tests/test_digital.py).

**The design** (:func:`design_lqg`).  Discrete LQR on ``xi_k = (x_k, m_k)``: minimise
``sum_k xi_k^T Q xi_k h + u_k^T R u_k h`` with ``Q = Q_E + q_tip e_X e_X^T + q_Y e_Y e_Y^T +
q_T Q_T`` on x (0 on m): ``x^T Q_E x = 2 E`` the mechanical energy of the blade and disk,
``E = 1/2 int_0^1 [a varpi_t^2 + mu Phi_t^2 + Phi_x^2 + b^2 (varpi_x - Phi)^2] dx + 1/2 J
Delta omega^2`` (docs/timoshenko.md §3), with the grid's quadrature weights ``grid.w``
(Clenshaw–Curtis), so that the weight is a quadrature of one continuum functional and
converges with nx; on the Kelvin–Voigt state the velocities are used at the interior nodes
only (their boundary values are outputs of the boundary conditions, and with u1 an input
they would depend on the input; the end weights are O(1/nx^2)).  The energy does not see the
tip states X (the tip displacement) and Y = Phi(0) (the tip rotation, a rigid motion of the
hinged blade): they get their own weights.  ``Q_T = int DeltaT^2`` weights the heat
(default 0: the heat modes are stable).  R = rho I.  The gain ``F`` (``u_k = F xi_hat_k``,
the project's sign: u enters with +, the discrete closed loop ``A_d + B_d F`` is Schur)
is scipy's ``solve_discrete_are``.

The Kalman predictor (the dual DARE on (Phi, C_x)): process noise ``w_k`` entering through
the input columns (an input disturbance of standard deviation ``input_noise`` held over the
period: covariance ``Gamma(h) S_w Gamma(h)^T``) plus a small full-state term
``state_noise h diag(1 / w_i)`` (the nodal covariance of a spatially white noise: ``w_i`` the
quadrature weight of the state's node, 1 on z, X, Y), measurement noise
``diag(sensor_noise^2)`` at the sensor levels of :class:`SensorNoise`.  The controller knows
m_k = u_{k-1} exactly (it issued it), so the predictor estimates x only::

    x_hat_{k+1} = Phi x_hat_k + Gamma_1 m_k + Gamma_0 u_k
                  + L (y_{k+1} - C_x x_hat_k - C_m m_k - D u_k),   u_k = F_x x_hat_k + F_m m_k

**The controller** as a discrete state-space system (x_c, y_k) -> u_k
(:class:`DigitalController`): ``x_c,k = (x_hat_{k-1}, m_{k-1})``, ``x_c,k+1 = A_c x_c,k +
B_c y_k``, ``u_k = C_c x_c,k + D_c y_k`` (y_k, sampled delta_y before t_k, is in hand at t_k).

**The closed loop** (:func:`closed_loop`): on ``(x_k, m_k, x_hat_k)`` of size 2 n + n_u for
the controller on its own plant, or the controller on another sampled plant (a finer grid,
changed parameters, other delays or another period: the plant's matrices change, the
controller's do not; the plant must have the controller's inputs and sensors, which are grid
independent).  Its spectral radius rho_cl and rate ``log(rho_cl) / h``.

**What the loop's spectrum depends on.**  For a linear plant the closed loop's eigenvalues
depend on the delays only through their sum delta_u + delta_y (shift the plant's time origin
by delta_y: its samples become y = C P(s_k), its input switches delta_u + delta_y after s_k):
an extra input delay and an extra measurement delay are the same margin
(:func:`delay_margin`; checked in tests/test_digital.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import scipy.linalg

from thermobeam._core import validation as check
from thermobeam._core.readonly import readonly
from thermobeam.errors import ParameterError
from thermobeam.io.records import Record
from thermobeam.numerics.grid import Grid, make_grid
from thermobeam.plant.timoshenko import KelvinVoigtPlant, TimoshenkoModel, full_timoshenko_plant
from thermobeam.robustness.implemented import full_model

#: The input configurations (module docstring).
INPUTS = ("disk-torque", "disk-torque+root-moment")
#: The sensors (module docstring), in the order of the measurement vector.
SENSORS = ("tip", "speed", "root")


# --- the continuous plant -----------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class ContinuousPlant:
    """The blade's plant ``x' = A x + B u``, ``y = C x`` on the d-off states (module docstring).

    Parameters
    ----------
    A : ndarray, (n, n)
        The plant on ``keep`` (``A`` of the full plant, or ``A_free`` with the root moment as
        an input).
    B : ndarray, (n, n_u)
        Input columns: U_g (and u1).
    C : ndarray, (n_y, n)
        Measurement rows, in the order of ``sensors``.
    energy : ndarray, (n, n)
        ``Q_E`` with ``x^T Q_E x = 2 E`` (mechanical energy, module docstring).
    heat : ndarray, (n, n)
        ``Q_T`` with ``x^T Q_T x = int_0^1 DeltaT^2 dx`` [K^2].
    node_weights : ndarray, (n,)
        The quadrature weight of each state's node (1 on z, X, Y).
    inputs : str
        One of :data:`INPUTS`.
    sensors : tuple of str
        A subset of :data:`SENSORS`.
    index : dict
        ``"X"``, ``"Y"``, ``"z"``: the indices of the tip and disk states in x; ``"u"``, the
        slice of the heat nodes 1..N-1.
    full : TimoshenkoPlant or KelvinVoigtPlant
        The full plant it was taken from (its ``keep`` is x's states).
    lift, restrict : ndarray
        ``x = lift zeta`` and ``zeta = restrict x`` (for x in ker W^T): the design state zeta.
    first_integrals : ndarray, (n_x, n0)
        W: ``W^T x`` is conserved by the plant for every input (``W^T A_x = 0``, ``W^T B_x =
        0``).
    A_x, B_x, C_x, energy_x : ndarray
        The plant on the d-off nodal states x (before the reduction).
    tip_rotation_dropped : bool
        Whether Y was a read-out state and left out.

    **The design state.**  The collocated Kelvin–Voigt plant has n0 = 2 exact first
    integrals (``W^T x`` conserved whatever the input: grid-scale combinations of the
    shear-strain nodes, which no actuator reaches; measured on nx 32 and 48, a property of the
    collocation, not of the PDE).  No DARE has a stabilising solution with them (an
    uncontrollable eigenvalue 1), and every loop keeps them as eigenvalues 1.  The subspace
    ``ker W^T`` is invariant (``A x`` and ``B u`` lie in it) and holds every state reached
    from rest and every eigenvector of a nonzero eigenvalue, so the plant is restricted to it:
    ``zeta`` the coordinates in an orthonormal basis ``Zb`` of it in the balanced coordinates
    (``A = Zb^T T^-1 A_x T Zb``, ``x = T Zb zeta``), exact on ker W^T.  With the root moment
    an input (and k2 = 0) the tip rotation Y is a read-out state (nothing depends on it) and
    is left out first.  Fields: ``A``, ``B``, ``C``, ``energy``, ``heat`` act on zeta.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    energy: np.ndarray
    heat: np.ndarray
    node_weights: np.ndarray
    inputs: str
    sensors: tuple[str, ...]
    index: dict
    full: Any
    lift: np.ndarray
    restrict: np.ndarray
    first_integrals: np.ndarray
    A_x: np.ndarray
    B_x: np.ndarray
    C_x: np.ndarray
    energy_x: np.ndarray
    tip_rotation_dropped: bool

    @property
    def n(self) -> int:
        return self.A.shape[0]

    @property
    def n_u(self) -> int:
        return self.B.shape[1]

    @property
    def nx(self) -> int:
        return self.full.grid.N

    def temperature(self, x: np.ndarray) -> np.ndarray:
        """DeltaT [K] at the nodes 0..N-1 of design state(s) ``x`` (zeta, last axis).

        T(0) = -Gamma X (d = 0) included, T(1) = 0 left out.

        Parameters
        ----------
        x : numpy.ndarray
            Design state(s) zeta, (n,) or (..., n).

        Returns
        -------
        numpy.ndarray
            DeltaT at the nodes 0..N-1 [K], (..., N).
        """
        mo = self.full.model
        x = np.asarray(x) @ self.lift.T
        T0 = -mo.Gamma * x[..., self.index["X"]]
        return np.concatenate([T0[..., None], x[..., self.index["u"]]], axis=-1)

    def paper_root_moment(self, x: np.ndarray) -> np.ndarray:
        """The paper's root moment ``u1_row P`` of design state(s) zeta.

        Its law, in the plant for ``"disk-torque"``.

        Parameters
        ----------
        x : numpy.ndarray
            Design state(s) zeta, (n,) or (..., n).

        Returns
        -------
        numpy.ndarray
            u1 [E I/L], one per state (zero when the model's root is not ``"paper"``).
        """
        return np.asarray(x) @ self.lift.T @ self.full.u1_row[self.full.keep]

    def tip(self, zeta: np.ndarray) -> np.ndarray:
        """X of design state(s) ``zeta`` (last axis).

        Parameters
        ----------
        zeta : numpy.ndarray
            Design state(s), (n,) or (..., n).

        Returns
        -------
        numpy.ndarray
            The tip displacement X [L* = 1 m], one per state.
        """
        return np.asarray(zeta) @ self.lift[self.index["X"]]


def _sensor_rows(plant, sensors: tuple[str, ...], inputs: str) -> np.ndarray:
    L, keep = plant.layout, plant.keep
    rows = []
    for s in sensors:
        r = np.zeros(L.size)
        if s == "tip":
            r[L.X] = 1.0
        elif s == "speed":
            r[L.z] = 1.0
        elif isinstance(plant, KelvinVoigtPlant):  # kappa(1) = Phi_x(1) is a state
            r[L.kappa.stop - 1] = 1.0
        else:
            if inputs != "disk-torque":
                raise ParameterError("sensors", "the root strain of the undamped (Riemann) "
                                     "plant is p(1) - q(1) with p(1) = q(1) + 2 u1: a "
                                     "feedthrough of the root-moment input, not modelled; use "
                                     "the Kelvin–Voigt plant (tau > 0)", sensors)
            r = 0.5 * (plant.E_p[-1] - plant.E_q[-1])
        rows.append(r[keep])
    return np.array(rows)


def _energy_forms(plant) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Q_E (2 E), Q_T (int DeltaT^2) and the node weights on the d-off states."""
    mo, g, L, keep = plant.model, plant.grid, plant.layout, plant.keep
    w, N = g.w, g.N
    nodew = np.ones(L.size)
    QT = np.zeros((L.size, L.size))
    iu = np.arange(L.u.start, L.u.stop)
    QT[iu, iu] = w[1:N]
    nodew[iu] = w[1:N]
    if isinstance(plant, KelvinVoigtPlant):
        d = np.zeros(L.size)
        for sl, c, ww in ((L.v, mo.a, w[1:N]), (L.w, mo.mu, w[1:N]), (L.S, mo.b2, w),
                          (L.kappa, 1.0, w)):
            d[sl] = c * ww
            nodew[sl] = ww
        d[L.z] = mo.J
        QE = np.diag(d)
    else:
        s, m = mo.s, mo.m
        Ev = (plant.E_r + plant.E_l) / (2 * s)
        Evx = (plant.E_r - plant.E_l) / 2
        Ew = (plant.E_p + plant.E_q) / (2 * m)
        Ek = (plant.E_p - plant.E_q) / 2
        ES = Evx - plant.E_Phi
        QE = sum(c * (E.T * w) @ E for c, E in ((mo.a, Ev), (mo.mu, Ew), (1.0, Ek),
                                                 (mo.b2, ES)))
        QE[L.z, L.z] += mo.J
        for sl in (L.r, L.l, L.p, L.q):
            nodew[sl] = w[:N] if sl.start in (L.r.start, L.p.start) else w[1:]
        QE = 0.5 * (QE + QE.T)
    ix = np.ix_(keep, keep)
    return QE[ix], QT[ix], nodew[keep]


def continuous_plant(model: TimoshenkoModel, grid: Grid | int, *,
                     inputs: str = "disk-torque",
                     sensors: tuple[str, ...] = ("tip", "speed", "root"),
                     reduce: bool = True) -> ContinuousPlant:
    """The blade's continuous plant for a digital design (module docstring).

    Parameters
    ----------
    model : TimoshenkoModel
        The full model (``thermobeam.robustness.implemented.full_model(scenario)`` for a scenario).
    grid : Grid or int
        The grid, or nx for a Chebyshev grid (``make_grid("chebyshev", nx)``).
    inputs : str
        One of :data:`INPUTS`.
    sensors : tuple of str
        A non-empty subset of :data:`SENSORS`, without repetition.
    reduce : bool
        Restrict to ker W^T, the complement of the plant's first integrals (default; the
        class docstring of :class:`ContinuousPlant`); False keeps every d-off state (the
        first integrals are then eigenvalues 1 of every loop, and no DARE has a stabilising
        solution: for checking the sampled model only).

    Returns
    -------
    ContinuousPlant
    """
    check.instance("model", model, TimoshenkoModel, "a TimoshenkoModel")
    reduce = check.boolean("reduce", reduce)
    if not isinstance(grid, Grid):
        grid = make_grid("chebyshev", check.integer("nx", grid, minimum=4))
    inputs = check.one_of("inputs", inputs, INPUTS)
    sensors = tuple(sensors) if isinstance(sensors, (list, tuple)) else sensors
    if not isinstance(sensors, tuple) or not sensors or len(set(sensors)) != len(sensors) \
            or any(s not in SENSORS for s in sensors):
        raise ParameterError("sensors", f"must be a non-empty subset of {list(SENSORS)} "
                             "without repetition", sensors)
    sensors = tuple(s for s in SENSORS if s in sensors)
    if inputs != "disk-torque" and model.root == "clamped":
        raise ParameterError("inputs", "a clamped root takes no root moment", inputs)
    full = full_timoshenko_plant(model, grid)
    keep = np.asarray(full.keep)
    ix = np.ix_(keep, keep)
    if inputs == "disk-torque":
        A, B = np.array(full.A[ix]), np.array(full.B[keep])
    else:
        A = np.array(full.A_free[ix])
        B = np.hstack([full.B[keep], full.B_u1[keep]])
    QE, QT, nodew = _energy_forms(full)
    L = full.layout
    pos = {int(k): i for i, k in enumerate(keep)}
    index = {"X": pos[L.X], "Y": pos[L.Y], "z": pos[L.z],
             "u": slice(pos[L.u.start], pos[L.u.stop - 1] + 1)}
    C = _sensor_rows(full, sensors, inputs)
    n = A.shape[0]
    # Read-out states: a state no other state, sensor or energy depends on (Y = Phi(0) when
    # the paper's u1 law is off and k2 = 0: the tip rotation is then a pure integral, Y' =
    # w(0), of the other states) is left out of the design state.
    iY = index["Y"]
    read_out = not (np.any(A[:, iY]) or np.any(C[:, iY]) or np.any(QE[:, iY]))
    sel = np.array([i for i in range(n) if not (read_out and i == iY)])
    S = np.eye(n)[:, sel]                         # x = S x_sel (Y dropped)
    A_s, B_s = A[np.ix_(sel, sel)], B[sel]
    # First integrals: w^T x conserved for every input (w^T A = 0, w^T B = 0), grid-scale
    # combinations of the strain nodes of the collocation; the loop lives on ker W^T.
    t = _balance(A_s)
    Ab = A_s / t[:, None] * t[None, :]
    Bb = B_s / t[:, None]
    Uo, sv, _ = np.linalg.svd(np.hstack([Ab, Bb]))
    n0 = int(np.sum(sv < 1e-12 * sv[0])) if reduce else 0
    Zb = Uo[:, : len(sel) - n0]                   # orthonormal basis of ker Wb^T
    lift = S @ (t[:, None] * Zb)                  # x = lift zeta
    restrict = (Zb.T / t[None, :]) @ S.T          # zeta = restrict x (for x in range(lift))
    W = (Uo[:, len(sel) - n0:] / t[:, None]) if n0 else np.zeros((len(sel), 0))
    return ContinuousPlant(
        readonly(Zb.T @ Ab @ Zb), readonly(Zb.T @ Bb), readonly(C @ lift),
        readonly(lift.T @ QE @ lift), readonly(lift.T @ QT @ lift), readonly(nodew), inputs,
        sensors, index, full, readonly(lift), readonly(restrict), readonly(S @ W),
        readonly(A), readonly(B), readonly(C), readonly(QE), bool(read_out))


# --- the exact sampled-data model ---------------------------------------------------------------

def _balance(A: np.ndarray) -> np.ndarray:
    """LAPACK's diagonal balancing of A (powers of two), as the scaling vector t."""
    _, (t, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    return t


def hold_response(A: np.ndarray, B: np.ndarray, s: float, t: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """``(e^{A s}, Gamma(s) = int_0^s e^{A r} dr B)`` from ``exp([[A, B], [0, 0]] s)``.

    Taken of the balanced ``T^-1 A T`` (``t``: the diagonal of T, default LAPACK's balancing).

    Parameters
    ----------
    A : numpy.ndarray
        The plant matrix (n, n).
    B : numpy.ndarray
        The input columns (n, k).
    s : float
        The time span (time units 1/omega0); 0 gives ``(I, 0)``.
    t : numpy.ndarray, optional
        The diagonal (n,) of the balancing T; default LAPACK's balancing of ``A``.

    Returns
    -------
    E : numpy.ndarray
        ``e^{A s}`` (n, n).
    Gamma : numpy.ndarray
        ``Gamma(s)`` (n, k).
    """
    n, k = A.shape[0], B.shape[1]
    if s == 0.0:
        return np.eye(n), np.zeros((n, k))
    t = _balance(A) if t is None else t
    M = np.zeros((n + k, n + k))
    M[:n, :n] = A * (s / t[:, None]) * t[None, :]
    M[:n, n:] = B * (s / t[:, None])
    E = scipy.linalg.expm(M)
    return E[:n, :n] * t[:, None] / t[None, :], E[:n, n:] * t[:, None]


@dataclass(frozen=True, eq=False)
class SampledPlant:
    """The exact sampled-data model of a :class:`ContinuousPlant` (module docstring).

    ``x_{k+1} = Phi x_k + Gamma1 m_k + Gamma0 u_k``, ``m_{k+1} = u_k``;
    ``y_{k+1} = Cx x_k + Cm m_k + D u_k`` (the sample taken ``delta_y`` before t_{k+1}).

    Parameters
    ----------
    plant : ContinuousPlant
        The continuous plant.
    period : float
        h > 0 (time units 1/omega0).
    input_delay : float
        delta_u in [0, h].
    measurement_delay : float
        delta_y in [0, h].
    Phi, Gamma0, Gamma1, Cx, Cm, D : ndarray
        The matrices above.
    """

    plant: ContinuousPlant
    period: float
    input_delay: float
    measurement_delay: float
    Phi: np.ndarray
    Gamma0: np.ndarray
    Gamma1: np.ndarray
    Cx: np.ndarray
    Cm: np.ndarray
    D: np.ndarray
    _hold: np.ndarray = field(repr=False, default=None)

    @property
    def Ad(self) -> np.ndarray:
        """The discrete plant on ``xi = (x, m)``."""
        n, k = self.plant.n, self.plant.n_u
        return np.block([[self.Phi, self.Gamma1], [np.zeros((k, n)), np.zeros((k, k))]])

    @property
    def Bd(self) -> np.ndarray:
        return np.vstack([self.Gamma0, np.eye(self.plant.n_u)])

    @property
    def Cd(self) -> np.ndarray:
        return np.hstack([self.Cx, self.Cm])

    @property
    def Gamma_h(self) -> np.ndarray:
        """``Gamma(h)``: an input held over one whole period (the process noise's columns)."""
        return self._hold


def sampled_matrices(A: np.ndarray, B: np.ndarray, C: np.ndarray, h: float, du: float,
                     dy: float) -> tuple[np.ndarray, ...]:
    """``(Phi, Gamma0, Gamma1, Cx, Cm, D, Gamma(h))`` of the sampled-data model.

    The model of the module docstring of ``x' = A x + B u``, ``y = C x`` for the period h,
    input delay du and measurement delay dy (0 <= du, dy <= h; not checked here:
    :func:`sample` checks).

    Parameters
    ----------
    A : numpy.ndarray
        The plant matrix (n, n).
    B : numpy.ndarray
        The input columns (n, n_u).
    C : numpy.ndarray
        The measurement rows (n_y, n).
    h : float
        The period (time units 1/omega0), > 0.
    du : float
        The input delay delta_u, in [0, h].
    dy : float
        The measurement delay delta_y, in [0, h].

    Returns
    -------
    tuple of numpy.ndarray
        ``Phi`` (n, n), ``Gamma0``, ``Gamma1`` (n, n_u), ``Cx`` (n_y, n), ``Cm``, ``D``
        (n_y, n_u) and ``Gamma(h)`` (n, n_u).
    """
    t = _balance(A)

    def resp(s):
        return hold_response(A, B, s, t)

    E0, G0 = resp(h - du)      # e^{A (h - du)}, Gamma(h - du)
    Ed, Gd = resp(du)
    Phi = E0 @ Ed
    Gamma1 = E0 @ Gd
    sigma = h - dy             # the sample y_{k+1} is taken sigma after t_k
    s1 = min(sigma, du)        # ... of which s1 under the previous input m_k
    Es1, Gs1 = resp(s1)
    Er, Gr = resp(sigma - s1)
    return Phi, G0, Gamma1, C @ (Er @ Es1), C @ (Er @ Gs1), C @ Gr, resp(h)[1]


def sample(plant: ContinuousPlant, period: float, *, input_delay: float = 0.0,
           measurement_delay: float = 0.0) -> SampledPlant:
    """The exact sampled-data model (module docstring) of ``plant``.

    For a controller of period ``period`` (h > 0), input delay ``input_delay`` and measurement
    delay ``measurement_delay`` (each in [0, h]; time units 1/omega0).

    Parameters
    ----------
    plant : ContinuousPlant
        The continuous plant (:func:`continuous_plant`).
    period : float
        The controller period h > 0 (time units 1/omega0).
    input_delay : float
        delta_u in [0, h]: the delay from sampling to the command reaching the plant.
    measurement_delay : float
        delta_y in [0, h]: how long before t_k the measurement y_k is taken.

    Returns
    -------
    SampledPlant
        The sampled-data model.

    Raises
    ------
    ParameterError
        naming ``period``, ``input_delay`` or ``measurement_delay`` (a delay above h needs more
        memory states than this model carries).
    """
    check.instance("plant", plant, ContinuousPlant, "a ContinuousPlant (continuous_plant)")
    h = check.real("period", period, positive=True)
    du = check.real("input_delay", input_delay, nonnegative=True)
    dy = check.real("measurement_delay", measurement_delay, nonnegative=True)
    for key, v in (("input_delay", du), ("measurement_delay", dy)):
        if v > h * (1 + 1e-12):
            raise ParameterError(key, f"must be <= the period h = {h:.6g} (a longer delay "
                                 "needs more input states than this model carries)", v)
    du, dy = min(du, h), min(dy, h)
    Phi, G0, Gamma1, Cx, Cm, D, Gh = sampled_matrices(plant.A, plant.B, plant.C, h, du, dy)
    return SampledPlant(plant, h, du, dy, readonly(Phi), readonly(G0), readonly(Gamma1),
                        readonly(Cx), readonly(Cm), readonly(D), readonly(Gh))


# --- the design ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class DigitalWeights(Record):
    """LQR weights (module docstring).

    Parameters
    ----------
    tip : float
        q_tip >= 0, the weight of X^2 (tip displacement, L* = 1 m) next to 2 E.
    tip_rotation : float
        q_Y >= 0, the weight of Y^2 = Phi(0)^2.
    heat : float
        q_T >= 0, the weight of int DeltaT^2 [K^2].
    input : float or tuple of float
        rho > 0: R = diag(rho) (one per input, or one for all).
    """

    tip: float = 100.0
    tip_rotation: float = 1.0
    heat: float = 0.0
    input: float | tuple[float, ...] = 1e-2

    def __post_init__(self) -> None:
        for k in ("tip", "tip_rotation", "heat"):
            object.__setattr__(self, k, check.real(f"weights.{k}", getattr(self, k),
                                                   nonnegative=True))
        v = self.input
        if isinstance(v, (list, tuple, np.ndarray)):
            v = tuple(check.real("weights.input", x, positive=True) for x in v)
            if not v:
                raise ParameterError("weights.input", "must not be empty", self.input)
        else:
            v = check.real("weights.input", v, positive=True)
        object.__setattr__(self, "input", v)

    def R(self, n_u: int) -> np.ndarray:
        """The input weight R = diag(rho) (before the factor h of the design).

        Parameters
        ----------
        n_u : int
            The number of inputs.

        Returns
        -------
        numpy.ndarray
            R (n_u, n_u).

        Raises
        ------
        ParameterError
            If ``input`` is a tuple without exactly ``n_u`` entries.
        """
        v = self.input
        if isinstance(v, tuple):
            if len(v) != n_u:
                raise ParameterError("weights.input", f"must have {n_u} entries (one per "
                                     "input)", v)
            return np.diag(v)
        return v * np.eye(n_u)


@dataclass(frozen=True)
class SensorNoise(Record):
    """Noise levels of the Kalman predictor (module docstring), standard deviations per sample.

    Parameters
    ----------
    tip : float
        Tip displacement [m] (default 1e-5: 10 micrometres, blade-tip timing).
    speed : float
        Disk speed error in omega0 units (default 1e-5: 0.03 rad/s, a shaft encoder).
    root : float
        Root bending moment in E I/L units (default 1e-5: 280 N m on the real blade).
    input : float
        Input disturbance (in each input's unit) held over a period (default 1e-3).
    state : float
        Intensity of the full-state (spatially white) term (default 1e-6).
    """

    tip: float = 1e-5
    speed: float = 1e-5
    root: float = 1e-5
    input: float = 1e-3
    state: float = 1e-6

    def __post_init__(self) -> None:
        for k in ("tip", "speed", "root"):
            object.__setattr__(self, k, check.real(f"noise.{k}", getattr(self, k),
                                                   positive=True))
        for k in ("input", "state"):
            object.__setattr__(self, k, check.real(f"noise.{k}", getattr(self, k),
                                                   nonnegative=True))


def _dare(A, B, Q, R, key: str) -> tuple[np.ndarray, np.ndarray, float]:
    """Stabilising solution of ``X = A^T X A - A^T X B (R + B^T X B)^-1 B^T X A + Q`` (scipy,
    on the balanced pair), the gain ``K = (R + B^T X B)^-1 B^T X A`` and the relative DARE
    residual."""
    t = _balance(A)
    Ab = A * (1.0 / t[:, None]) * t[None, :]
    Bb = B / t[:, None]
    Qb = Q * t[:, None] * t[None, :]
    try:
        Xb = scipy.linalg.solve_discrete_are(Ab, Bb, Qb, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ParameterError(key, f"the DARE has no stabilising solution: {exc}") from exc
    Xb = 0.5 * (Xb + Xb.T)
    BX = Bb.T @ Xb
    Kb = np.linalg.solve(R + BX @ Bb, BX @ Ab)
    res = dare_residual(Ab, Bb, Qb, R, Xb)
    return Xb * (1.0 / t[:, None]) / t[None, :], Kb / t[None, :], res


def dlqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray
         ) -> tuple[np.ndarray, np.ndarray, float]:
    """Discrete LQR of ``x_{k+1} = A x_k + B u_k`` with cost ``sum x^T Q x + u^T R u``.

    ``(F, X, residual)`` with ``u = F x`` (``F = -(R + B^T X B)^-1 B^T X A``), X the
    stabilising DARE solution and its relative residual (:func:`dare_residual`, balanced
    coordinates).  The Kalman predictor gain of ``(A, C)`` with noise covariances ``W``,
    ``V`` is ``-dlqr(A.T, C.T, W, V)[0].T`` (``x_hat+ = A x_hat + L (y - C x_hat)``).

    Parameters
    ----------
    A : numpy.ndarray
        The discrete plant (n, n).
    B : numpy.ndarray
        The input columns (n, k).
    Q : numpy.ndarray
        The state weight (n, n), symmetric positive semidefinite.
    R : numpy.ndarray
        The input weight (k, k), symmetric positive definite.

    Returns
    -------
    F : numpy.ndarray
        The gain (k, n).
    X : numpy.ndarray
        The stabilising DARE solution (n, n).
    residual : float
        The relative DARE residual.

    Raises
    ------
    ParameterError
        Naming ``Q`` when the DARE has no stabilising solution (or naming a matrix that is
        not a real 2-D array).
    """
    A = check.real_array("A", A, ndim=2)
    B = check.real_array("B", B, ndim=2)
    X, K, res = _dare(A, B, check.real_array("Q", Q, ndim=2), check.real_array("R", R, ndim=2),
                      "Q")
    return -K, X, res


def dare_residual(A, B, Q, R, X) -> float:
    """``||A^T X A - X - A^T X B (R + B^T X B)^-1 B^T X A + Q||_1`` over the terms' norms.

    Parameters
    ----------
    A : numpy.ndarray
        The discrete plant (n, n).
    B : numpy.ndarray
        The input columns (n, k).
    Q : numpy.ndarray
        The state weight (n, n).
    R : numpy.ndarray
        The input weight (k, k).
    X : numpy.ndarray
        The candidate DARE solution (n, n).

    Returns
    -------
    float
        The residual's 1-norm over the sum of the four terms' 1-norms (0 if they are all 0).
    """
    AXA = A.T @ X @ A
    BXA = B.T @ X @ A
    G = BXA.T @ np.linalg.solve(R + B.T @ X @ B, BXA)
    den = np.linalg.norm(AXA, 1) + np.linalg.norm(X, 1) + np.linalg.norm(G, 1) \
        + np.linalg.norm(Q, 1)
    return float(np.linalg.norm(AXA - X - G + Q, 1) / den) if den > 0 else 0.0


@dataclass(frozen=True, eq=False)
class DigitalController:
    """A discrete output-feedback controller (module docstring).

    ``x_c,k+1 = Ac x_c,k + Bc y_k``, ``u_k = Cc x_c,k + Dc y_k`` with ``x_c,k = (x_hat_{k-1},
    m_{k-1})``; equivalently the predictor with ``F = (F_x, F_m)`` and ``L``.

    Parameters
    ----------
    model : SampledPlant
        The sampled plant it was designed on (its own model: grid, period, delays).
    F : ndarray, (n_u, n + n_u)
        LQR gain, ``u_k = F (x_hat_k, m_k)``; ``Ad + Bd F`` Schur.
    L : ndarray, (n, n_y)
        Predictor gain; ``Phi - L Cx`` Schur.
    weights : DigitalWeights
    noise : SensorNoise
    lqr_residual, kalman_residual : float
        Relative DARE residuals (:func:`dare_residual`, balanced coordinates).
    lqr_radius, kalman_radius : float
        Spectral radii of ``Ad + Bd F`` and ``Phi - L Cx``.
    """

    model: SampledPlant
    F: np.ndarray
    L: np.ndarray
    weights: DigitalWeights
    noise: SensorNoise
    lqr_residual: float
    kalman_residual: float
    lqr_radius: float
    kalman_radius: float

    @property
    def period(self) -> float:
        return self.model.period

    @property
    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(Ac, Bc, Cc, Dc)`` of the controller as a discrete system (x_c, y_k) -> u_k."""
        s = self.model
        n, k = s.plant.n, s.plant.n_u
        Fx, Fm = self.F[:, :n], self.F[:, n:]
        top = np.hstack([s.Phi - self.L @ s.Cx, s.Gamma1 - self.L @ s.Cm])
        Gu = np.vstack([s.Gamma0 - self.L @ s.D, np.eye(k)])
        G = np.vstack([top, np.zeros((k, n + k))]) + Gu @ np.hstack([Fx, Fm])
        H = np.vstack([self.L, np.zeros((k, self.L.shape[1]))])
        return G, H, self.F @ G, self.F @ H


def design_lqg(sampled: SampledPlant, weights: DigitalWeights = DigitalWeights(),
               noise: SensorNoise = SensorNoise()) -> DigitalController:
    """The discrete LQG (module docstring) on ``sampled``.

    Parameters
    ----------
    sampled : SampledPlant
        The design model (:func:`sample`).
    weights : DigitalWeights
        LQR weights.
    noise : SensorNoise
        Kalman noise levels.

    Returns
    -------
    DigitalController

    Raises
    ------
    ParameterError
        naming ``weights`` or ``noise`` when a DARE has no stabilising solution.
    """
    check.instance("sampled", sampled, SampledPlant, "a SampledPlant (sample)")
    check.instance("weights", weights, DigitalWeights, "DigitalWeights")
    check.instance("noise", noise, SensorNoise, "SensorNoise")
    p, h = sampled.plant, sampled.period
    n, k = p.n, p.n_u
    lX = p.lift[p.index["X"]]
    Q = p.energy + weights.tip * np.outer(lX, lX) + weights.heat * p.heat
    if not p.tip_rotation_dropped:
        lY = p.lift[p.index["Y"]]
        Q = Q + weights.tip_rotation * np.outer(lY, lY)
    Q = 0.5 * (Q + Q.T)
    Qxi = np.zeros((n + k, n + k))
    Qxi[:n, :n] = Q * h
    R = weights.R(k) * h
    Ad, Bd = sampled.Ad, sampled.Bd
    _, K, res_c = _dare(Ad, Bd, Qxi, R, "weights")
    F = -K
    # Kalman predictor: the dual DARE of (Phi^T, Cx^T).
    Gh = sampled.Gamma_h
    Sx = (p.restrict / p.node_weights[None, :]) @ p.restrict.T  # diag(1/w) on zeta
    W = noise.input**2 * (Gh @ Gh.T) + noise.state * h * Sx
    W = 0.5 * (W + W.T)
    lev = {"tip": noise.tip, "speed": noise.speed, "root": noise.root}
    V = np.diag([lev[s] ** 2 for s in p.sensors])
    _, Kt, res_o = _dare(sampled.Phi.T, sampled.Cx.T, W, V, "noise")
    L = Kt.T
    r_c = float(np.abs(np.linalg.eigvals(Ad + Bd @ F)).max())
    r_o = float(np.abs(np.linalg.eigvals(sampled.Phi - L @ sampled.Cx)).max())
    return DigitalController(sampled, readonly(F), readonly(L), weights, noise, res_c, res_o,
                             r_c, r_o)


# --- the closed loop ----------------------------------------------------------------------------

def _compatible(ctrl: DigitalController, plant: SampledPlant) -> None:
    c = ctrl.model.plant
    if plant.plant.inputs != c.inputs or plant.plant.sensors != c.sensors:
        raise ParameterError("plant", f"must have the controller's inputs {c.inputs!r} and "
                             f"sensors {c.sensors}, has {plant.plant.inputs!r}, "
                             f"{plant.plant.sensors}")


def closed_loop(ctrl: DigitalController, plant: SampledPlant | None = None) -> np.ndarray:
    """The sampled closed loop on ``(x_k, m_k, x_hat_k)`` (module docstring).

    The controller on ``plant`` (default: its own model), one step per controller period.

    Parameters
    ----------
    ctrl : DigitalController
        The controller (:func:`design_lqg`).
    plant : SampledPlant, optional
        The sampled plant it acts on, with the controller's inputs and sensors; default the
        controller's own model.

    Returns
    -------
    numpy.ndarray
        The one-step matrix, (n_p + n_u + n) square (n_p the plant's states, n the
        controller's).

    Raises
    ------
    ParameterError
        If ``plant`` has other inputs or sensors than the controller.
    """
    check.instance("ctrl", ctrl, DigitalController, "a DigitalController (design_lqg)")
    plant = ctrl.model if plant is None else check.instance("plant", plant, SampledPlant,
                                                            "a SampledPlant")
    _compatible(ctrl, plant)
    c = ctrl.model
    n_p, n, k = plant.plant.n, c.plant.n, c.plant.n_u
    Fx, Fm = ctrl.F[:, :n], ctrl.F[:, n:]
    L = ctrl.L
    # u = Fx x_hat + Fm m
    U = np.hstack([np.zeros((k, n_p)), Fm, Fx])
    rows_x = np.hstack([plant.Phi, plant.Gamma1, np.zeros((n_p, n))]) + plant.Gamma0 @ U
    rows_m = U
    meas = np.hstack([plant.Cx, plant.Cm, np.zeros((plant.Cx.shape[0], n))]) + plant.D @ U
    pred = np.hstack([np.zeros((n, n_p)), c.Gamma1 - L @ c.Cm, c.Phi - L @ c.Cx]) \
        + (c.Gamma0 - L @ c.D) @ U
    rows_e = pred + L @ meas
    return np.vstack([rows_x, rows_m, rows_e])


@dataclass(frozen=True)
class LoopRate(Record):
    """Spectral radius ``radius`` of a sampled loop, its rate ``log(radius) / period``
    (1/time units; negative: decaying) and whether it is stable (radius < 1)."""

    radius: float
    rate: float
    stable: bool
    period: float


def loop_rate(ctrl: DigitalController, plant: SampledPlant | None = None) -> LoopRate:
    """:class:`LoopRate` of :func:`closed_loop` (eigenvalues of the balanced matrix).

    Parameters
    ----------
    ctrl : DigitalController
        The controller.
    plant : SampledPlant, optional
        The sampled plant (its period is the loop's); default the controller's own model.

    Returns
    -------
    LoopRate
        The spectral radius, the rate ``log(radius) / period``, stability and the period.
    """
    M = closed_loop(ctrl, plant)
    r = float(np.abs(np.linalg.eigvals(M)).max())
    h = ctrl.period if plant is None else plant.period
    return LoopRate(r, float(np.log(r) / h), bool(r < 1.0), h)


def delay_margin(ctrl: DigitalController, plant: ContinuousPlant | None = None, *,
                 channel: str = "input", tol: float = 1e-3) -> float:
    """The largest extra delay (time units) on ``channel`` the fixed controller survives.

    On ``plant`` (default: its own model's continuous plant), found by bisection of the
    spectral radius on [0, h - design delay] (the model's limit); returns that limit when the
    loop is stable all the way (a lower bound then), and -inf when the loop is unstable at
    zero extra delay.

    Parameters
    ----------
    ctrl : DigitalController
        The controller (its period and design delays are kept).
    plant : ContinuousPlant, optional
        The continuous plant, sampled with the controller's period and the delays tried;
        default the controller's own model's.
    channel : str
        ``"input"`` or ``"measurement"``: which delay is increased.
    tol : float
        The bisection's width (time units 1/omega0).

    Returns
    -------
    float
        The extra delay, in [0, h - design delay], or -inf.
    """
    check.instance("ctrl", ctrl, DigitalController, "a DigitalController")
    channel = check.one_of("channel", channel, ("input", "measurement"))
    c = ctrl.model
    plant = c.plant if plant is None else plant
    h, du, dy = c.period, c.input_delay, c.measurement_delay
    base = du if channel == "input" else dy
    top = h - base

    def stable(extra):
        kw = {"input_delay": du + extra if channel == "input" else du,
              "measurement_delay": dy + extra if channel == "measurement" else dy}
        return loop_rate(ctrl, sample(plant, h, **kw)).stable

    return largest_stable(stable, top, tol)


def largest_stable(stable, top: float, tol: float) -> float:
    """The largest ``e`` in [0, ``top``] with ``stable(e)``, by bisection to ``tol``: ``top``
    when stable there, -inf when unstable at 0 (the first crossing from 0 is reported).

    Parameters
    ----------
    stable
        ``stable(e) -> bool`` for an extra delay ``e``.
    top
        The largest ``e`` admissible.
    tol
        The bisection's width.

    Returns
    -------
    float
    """
    if not stable(0.0):
        return -np.inf
    if stable(top):
        return top
    lo, hi = 0.0, top
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


# --- simulation ---------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Transient:
    """A sampled closed-loop run (:func:`simulate`), dimensionless: times ``t``, tip
    displacement ``X``, inputs ``u`` (held, as applied to the plant), the paper's root moment
    ``u1_paper`` (the plant's own law; zero for the root-moment input), max |DeltaT| ``T_max``
    [K], the energy ``E`` (1/2 x^T Q_E x), at every sub-step."""

    t: np.ndarray
    X: np.ndarray
    u: np.ndarray
    u1_paper: np.ndarray
    T_max: np.ndarray
    E: np.ndarray


def simulate(ctrl: DigitalController, x0: np.ndarray, t_final: float, *,
             plant: ContinuousPlant | None = None, substeps: int = 10,
             u_max: Any = None) -> Transient:
    """The controller on ``plant`` (default its model's), exact between samples: the plant
    propagated by the exponentials over sub-steps of h / ``substeps`` (the input delay and
    the measurement instant h - delta_y must fall on sub-steps); the measurement y_{k+1} read
    from the simulated state at t_{k+1} - delta_y (not from the discrete model's C_x, C_m,
    D); controller and memory start at zero (no estimate, no previous input).

    Parameters
    ----------
    ctrl : DigitalController
    x0 : ndarray, (n,)
        Initial plant state (``plant``'s d-off states).
    t_final : float
        End time (a whole number of periods is run).
    plant : ContinuousPlant, optional
        The plant (another grid or parameters); the controller's inputs and sensors.
    substeps : int
        Sub-steps per period.
    u_max : sequence of float, optional
        Saturation: each command clipped to ``|u_i| <= u_max[i]`` (the controller's units)
        before it is held; the controller is told the clipped command (its memory m), as an
        actuator's read-back would.
    """
    check.instance("ctrl", ctrl, DigitalController, "a DigitalController")
    c = ctrl.model
    p = c.plant if plant is None else check.instance("plant", plant, ContinuousPlant,
                                                     "a ContinuousPlant")
    if p.inputs != c.plant.inputs or p.sensors != c.plant.sensors:
        raise ParameterError("plant", "must have the controller's inputs and sensors")
    x = check.real_array("x0", x0).copy()
    if x.shape != (p.n,):
        raise ParameterError("x0", f"must have shape ({p.n},)", x.shape)
    T = check.real("t_final", t_final, positive=True)
    ns = check.integer("substeps", substeps, minimum=1)
    h, du, dy = c.period, c.input_delay, c.measurement_delay
    dt = h / ns
    j_u, j_y = du / dt, (h - dy) / dt
    if abs(j_u - round(j_u)) > 1e-9 or abs(j_y - round(j_y)) > 1e-9:
        raise ParameterError("substeps", "the input delay and h - measurement delay must be "
                             "whole numbers of sub-steps", ns)
    j_u, j_y = round(j_u), round(j_y)
    E1, G1 = hold_response(p.A, p.B, dt)
    n, k = c.plant.n, c.plant.n_u
    limit = None
    if u_max is not None:
        limit = check.real_array("u_max", u_max, (k,))
        if np.any(limit <= 0):
            raise ParameterError("u_max", "must be > 0 (one limit per input)", u_max)
    Fx, Fm = ctrl.F[:, :n], ctrl.F[:, n:]
    xh, m = np.zeros(n), np.zeros(k)
    steps = round(T / h)
    ts, Xs, us, u1s, Ts, Es = [], [], [], [], [], []

    def record(t, x, ua):
        ts.append(t)
        Xs.append(p.tip(x))
        us.append(ua.copy())
        u1s.append(p.paper_root_moment(x))
        Ts.append(np.abs(p.temperature(x)).max())
        Es.append(0.5 * x @ p.energy @ x)

    record(0.0, x, m)
    for kk in range(steps):
        u = Fx @ xh + Fm @ m
        if limit is not None:
            u = np.clip(u, -limit, limit)
        y = None
        for j in range(ns):
            if j == j_y:
                y = p.C @ x
            ua = m if j < j_u else u
            x = E1 @ x + G1 @ ua
            record((kk * ns + j + 1) * dt, x, ua)
        if y is None:  # j_y == ns: the sample at t_{k+1} itself (delta_y = 0)
            y = p.C @ x
        xh = (c.Phi @ xh + c.Gamma1 @ m + c.Gamma0 @ u
              + ctrl.L @ (y - c.Cx @ xh - c.Cm @ m - c.D @ u))
        m = u
    return Transient(np.array(ts), np.array(Xs), np.array(us), np.array(u1s), np.array(Ts),
                     np.array(Es))


def low_mode_state(plant: ContinuousPlant, count: int = 4, tip: float = 1e-3) -> np.ndarray:
    """Initial data (a design state zeta) from the open-loop plant's low modes: the
    eigenvectors of the ``count`` nonzero eigenvalues of smallest |lambda| with
    Im lambda >= 0 and a nonzero tip displacement
    (d-off states of the paper's open loop ``A`` with U = 0, whatever ``plant.inputs``, so
    both input variants start from the same state), real parts, each normalised to unit
    energy (``x^T Q_E x = 1``) with a positive tip displacement, summed and scaled so that
    X = ``tip`` (1e-3: 1 mm, L* = 1 m).

    Parameters
    ----------
    plant : ContinuousPlant
        The plant whose design state is returned.
    count : int
        Number of low modes summed, >= 1.
    tip : float
        The tip displacement X of the result [L* = 1 m], non-zero.

    Returns
    -------
    numpy.ndarray
        The design state zeta (n,).
    """
    check.instance("plant", plant, ContinuousPlant, "a ContinuousPlant")
    count = check.integer("count", count, minimum=1)
    tip = check.real("tip", tip, nonzero=True)
    full = plant.full
    keep = np.asarray(full.keep)
    A = np.array(full.A[np.ix_(keep, keep)])
    lam, V = np.linalg.eig(A)
    iX = plant.index["X"]
    order = np.argsort(np.abs(lam))
    x = np.zeros(plant.n)
    used = 0
    for i in order:
        if lam[i].imag < 0 or abs(lam[i]) < 1e-8:
            continue
        v = (V[:, i] * np.exp(-1j * np.angle(V[iX, i]))).real  # X real
        zeta = plant.restrict @ v
        e = zeta @ plant.energy @ zeta
        if abs(v[iX]) < 1e-8 * np.linalg.norm(v) or e <= 0:
            continue
        zeta = zeta / np.sqrt(e)
        x += zeta * np.sign(plant.tip(zeta))
        used += 1
        if used == count:
            break
    return x * (tip / plant.tip(x))


def with_plant(plant: ContinuousPlant, model: TimoshenkoModel, nx: int | None = None
               ) -> ContinuousPlant:
    """``plant``'s inputs and sensors on another model (changed blade) or grid (nx).

    Parameters
    ----------
    plant : ContinuousPlant
        The plant whose inputs and sensors are kept.
    model : TimoshenkoModel
        The full model of the new plant.
    nx : int, optional
        The Chebyshev grid's nx; default ``plant``'s.

    Returns
    -------
    ContinuousPlant
        The new plant (:func:`continuous_plant`, reduced).
    """
    return continuous_plant(model, plant.nx if nx is None else nx, inputs=plant.inputs,
                            sensors=plant.sensors)


def _units(scenario: Any) -> dict[str, float]:
    b = scenario.blade
    return {"omega0": float(b.omega0), "torque": float(0.5 * b.params.J * b.omega0**2),
            "moment": float(b.EI / b.params.L)}


def plant_in_units_of(scenario: Any, reference: Any, nx: int, *, inputs: str = "disk-torque",
                      sensors: tuple[str, ...] = ("tip", "speed", "root")
                      ) -> tuple[ContinuousPlant, float]:
    """The plant of ``scenario`` (a changed blade: E, rho change omega0, E I and the torque
    unit) with its inputs and measurements in the units of ``reference`` (the design's
    blade), and the factor ``omega0 / omega0_ref`` that turns the reference's time into the
    plant's (a controller period h is ``h omega0 / omega0_ref`` of the plant's time units).

    Inputs: U_g' = U_g T_ref / T (T = J* omega0^2 / 2, the torque per U_g), u1' = u1 M_ref / M
    (M = E I / L); measurements: X unchanged (L* = 1 m), z_ref = z' omega0 / omega0_ref, the
    root moment M / M_ref times the plant's.

    Parameters
    ----------
    scenario : Scenario
        The scenario of the plant: a blade scenario with ``[model] kind = "timoshenko"``
        (its blade and full model).
    reference : Scenario
        The scenario whose blade sets the units (the design's).
    nx : int
        The Chebyshev grid's nx.
    inputs : str
        One of :data:`INPUTS`.
    sensors : tuple of str
        A non-empty subset of :data:`SENSORS`.

    Returns
    -------
    plant : ContinuousPlant
        The plant with inputs and measurements in the reference's units.
    time_factor : float
        ``omega0 / omega0_ref``.
    """
    u, r = _units(scenario), _units(reference)
    p = continuous_plant(full_model(scenario), nx, inputs=inputs, sensors=sensors)
    su = np.array([r["torque"] / u["torque"], r["moment"] / u["moment"]])[: p.n_u]
    sy = {"tip": 1.0, "speed": u["omega0"] / r["omega0"], "root": u["moment"] / r["moment"]}
    sy = np.array([sy[s] for s in p.sensors])
    p = replace(p, B=readonly(p.B * su[None, :]), C=readonly(sy[:, None] * p.C),
                B_x=readonly(p.B_x * su[None, :]), C_x=readonly(sy[:, None] * p.C_x))
    return p, u["omega0"] / r["omega0"]


__all__ = [
    "INPUTS",
    "SENSORS",
    "ContinuousPlant",
    "DigitalController",
    "DigitalWeights",
    "LoopRate",
    "SampledPlant",
    "SensorNoise",
    "Transient",
    "closed_loop",
    "continuous_plant",
    "dare_residual",
    "delay_margin",
    "design_lqg",
    "dlqr",
    "hold_response",
    "largest_stable",
    "loop_rate",
    "low_mode_state",
    "plant_in_units_of",
    "sample",
    "sampled_matrices",
    "simulate",
    "with_plant",
]
