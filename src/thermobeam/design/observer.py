"""The observer (obz)–(obd) of Sec. IV as a semi-discrete linear system driven by measurements.

The observer is a copy of the plant on the same grid (same state layout, same discrete
operators) with output injections only where the paper puts them:

* ``z_hat' = c0 z_hat + cz xi_hat(1) - Gamma^z (xi_hat(0) - xi(0)) + U``          (obz)
* ``eps1 eta_hat_t = ... - Gamma^eta(x) (xi_hat(0) - xi(0))``                       (obeta)
* ``eps2 xi_hat_t  = ... - Gamma^xi(x) (xi_hat(0) - xi(0))``                        (obxi)
* ``xi_hat(1) = -q1 eta_hat(1) + q0 z_hat``,  ``eta_hat(0) = xi(0) + C X`` (measured)
                                                                                   (obxib, obetab)
* ``X_hat' = A X_hat + B xi(0) - L_x (C X_hat - C X)``                                (obx)
* ``u_hat_t = kappa0 u_hat_xx``, ``u_hat(0) = q d_hat + p2 X_hat``, ``u_hat(1) = 0``     (obu)
* ``d_hat' = A_d d_hat - L_d (u_hat(0) - u(0))``                                       (obd)

It is fed only by the measurements ``y = (xi(0,t), C X(t), u(0,t))`` (the Remark's u(1,t) is
identically zero; docs/theory/observer.md §1) and the input U(t):

    dS_hat/dt = A_o S_hat + B_y y + B_U U.

``measurement_map(plant)`` gives the ideal measurement ``y = C_y S``; another linear one is
another ``C_y`` passed to :meth:`ObserverDynamics.composite`.  Sampled and noisy measurements
are part of how a loop is implemented (:class:`thermobeam.robustness.loops.Implementation`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from thermobeam._core.readonly import readonly
from thermobeam.errors import ParameterError
from thermobeam.plant.semidiscrete import SemiDiscretePlant, pde_right_hand_sides

#: Names of the measured signals, in the order of ``y``.
MEASUREMENTS = ("xi(0)", "C X", "u(0)")


@dataclass(frozen=True)
class ObserverGains:
    """Gamma^z (scalar), Gamma^eta(x), Gamma^xi(x) (callables or nodal arrays), L_x (n, 1),
    L_d (m, 1) (Gamz–Gamxi, obx, obd)."""

    Gamma_z: float
    Gamma_eta: Callable | np.ndarray
    Gamma_xi: Callable | np.ndarray
    L_x: np.ndarray
    L_d: np.ndarray


def measurement_map(plant: SemiDiscretePlant) -> np.ndarray:
    """C_y (3, size): the ideal measurements xi(0), C X, u(0) of the plant state.

    Parameters
    ----------
    plant : SemiDiscretePlant
        The plant (its state-to-field maps and its system's C).

    Returns
    -------
    numpy.ndarray
        C_y, shape (3, size of S), rows in the order of :data:`MEASUREMENTS`.
    """
    sy = plant.system
    return np.vstack([plant.E_xi[0], sy.C[0] @ plant.E_X, plant.E_u[0]])


def _nodal(name: str, g, x: np.ndarray) -> np.ndarray:
    v = np.asarray(g(x) if callable(g) else g, dtype=float)
    v = np.broadcast_to(v, x.shape).copy() if v.ndim <= 1 and v.size in (1, x.size) else v
    if v.shape != x.shape or not np.all(np.isfinite(v)):
        raise ParameterError(name, f"must be finite on the {x.size} nodes")
    return v


class ObserverDynamics:
    """Matrices ``A_o`` (size, size), ``B_y`` (size, 3), ``B_U`` (size, 1) of the observer on
    ``plant``'s grid, in ``plant``'s state layout.  ``E_*`` are the observer's full nodal fields
    as maps of ``(S_hat, y)`` stacked as ``[S_hat; y]``."""

    def __init__(self, plant: SemiDiscretePlant, gains: ObserverGains):
        sy, g, L = plant.system, plant.grid, plant.layout
        N, S = g.N, L.size
        x = g.x
        Lx = np.asarray(gains.L_x, dtype=float).reshape(-1, 1)
        Ld = np.asarray(gains.L_d, dtype=float).reshape(-1, 1)
        if Lx.shape != (sy.n, 1) or not np.all(np.isfinite(Lx)):
            raise ParameterError("L_x", f"must be a finite ({sy.n}, 1) column")
        if Ld.shape != (sy.m, 1) or not np.all(np.isfinite(Ld)):
            raise ParameterError("L_d", f"must be a finite ({sy.m}, 1) column")
        Gz = float(gains.Gamma_z)
        Geta = _nodal("Gamma_eta", gains.Gamma_eta, x)
        Gxi = _nodal("Gamma_xi", gains.Gamma_xi, x)
        # Extended coordinates [S_hat (size); y (3)].
        ext = np.eye(S + 3)
        y_xi0, y_CX, y_u0 = ext[S], ext[S + 1], ext[S + 2]
        Ez = ext[[L.z]]
        EX = ext[L.X]
        Ed = ext[L.d]
        Exi = np.zeros((N + 1, S + 3))
        Exi[:N] = ext[L.xi]
        Eeta = np.zeros((N + 1, S + 3))
        Eeta[1:] = ext[L.eta]
        Exi[N] = -sy.q1 * Eeta[N] + sy.q0 * Ez[0]  # (obxib)
        Eeta[0] = y_xi0 + y_CX  # (obetab): the measured eta(0) = xi(0) + C X
        Eu = np.zeros((N + 1, S + 3))
        Eu[1:N] = ext[L.u]
        Eu[0] = sy.q[0] @ Ed + sy.p2[0] @ EX  # (obu)
        innov = Exi[0] - y_xi0  # xi_hat(0) - xi(0)
        rhs_xi, rhs_eta = pde_right_hand_sides(sy, g, Exi, Eeta, Eu, EX, Ed)
        rhs_xi = rhs_xi - np.outer(Gxi, innov) / sy.eps2
        rhs_eta = rhs_eta - np.outer(Geta, innov) / sy.eps1
        M = np.zeros((S, S + 3))
        M[L.xi] = rhs_xi[:N]
        M[L.eta] = rhs_eta[1:]
        M[L.u] = sy.kappa0 * (g.D2 @ Eu)[1:N]
        M[L.z] = sy.c0 * Ez[0] + sy.cz * Exi[N] - Gz * innov
        M[L.X] = sy.A @ EX + sy.B @ y_xi0[None, :] - Lx @ (sy.C @ EX - y_CX[None, :])
        M[L.d] = sy.Ad @ Ed - Ld @ (Eu[[0]] - y_u0[None, :])
        self.plant, self.gains = plant, gains
        self.A_o, self.B_y = M[:, :S], M[:, S:]
        self.B_U = plant.B.copy()
        self.E_xi, self.E_eta, self.E_u = Exi, Eeta, Eu
        self.R_xi, self.R_eta = rhs_xi, rhs_eta
        # shared through the design caches: read-only
        readonly((self.A_o, self.B_y, self.B_U, Exi, Eeta, Eu, rhs_xi, rhs_eta))

    def composite(self, C_y: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Plant + observer with measurements ``y = C_y S`` (ideal by default):
        ``d/dt [S; S_hat] = A_c [S; S_hat] + B_c U``.

        Parameters
        ----------
        C_y : numpy.ndarray, optional
            The measurement map, shape (3, size of S); None (default) for the ideal one,
            :func:`measurement_map` of the plant.

        Returns
        -------
        A_c : numpy.ndarray
            Shape (2 size, 2 size).
        B_c : numpy.ndarray
            Shape (2 size, 1).
        """
        A, B = self.plant.A, self.plant.B
        C_y = measurement_map(self.plant) if C_y is None else C_y
        S = A.shape[0]
        A_c = np.block([[A, np.zeros((S, S))], [self.B_y @ C_y, self.A_o]])
        B_c = np.vstack([B, self.B_U])
        return A_c, B_c
