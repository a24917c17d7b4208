"""Semi-discrete linear operator of a :class:`~thermobeam.system.MixedSystem` on a :class:`Grid`.

Method of lines: ``dS/dt = A S + B U(t)``, one operator for both discretisations (only the grid's
matrices differ).  The state ``S`` holds

* xi at the nodes x_0 .. x_{N-1}   (xi(1) is fixed by (gsxib): xi(1) = -q1 eta(1) + q0 z),
* eta at the nodes x_1 .. x_N      (eta(0) is fixed by (gsetab): eta(0) = xi(0) + C X),
* u at the nodes x_1 .. x_{N-1}    (u(0) = q d + p2 X and u(1) = 0 by (gxub)),
* z, X (n), d (m).

The boundary nodes are eliminated exactly: each full nodal field is a linear map of ``S``
(``E_xi``, ``E_eta``, ``E_u``), so no algebraic constraint is left and both characteristics are
fed at their inflow ends (xi enters at x = 1, eta at x = 0).  The transport derivative of xi uses
the grid's ``D_left`` (xi travels towards x = 0), that of eta ``D_right``; the Volterra terms
``int_0^x f(x, y) v(y) dy`` use ``grid.volterra(f)``.

Initial data that violate the boundary conditions (the paper's do) enter through the state
nodes only: the boundary nodes take the values the boundary conditions give, so the
incompatibility is a jump between the last interior node and the boundary node, which then
travels along the characteristic (resolved by upwind as a smeared front, by Chebyshev with
Gibbs oscillations that stay bounded and converge away from the front).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .errors import ParameterError
from .grid import Grid
from .system import MixedSystem


@dataclass(frozen=True)
class StateLayout:
    """Where each unknown lives in the semi-discrete state vector."""

    N: int
    n: int
    m: int

    @property
    def xi(self) -> slice:
        return slice(0, self.N)

    @property
    def eta(self) -> slice:
        return slice(self.N, 2 * self.N)

    @property
    def u(self) -> slice:
        return slice(2 * self.N, 3 * self.N - 1)

    @property
    def z(self) -> int:
        return 3 * self.N - 1

    @property
    def X(self) -> slice:
        return slice(3 * self.N, 3 * self.N + self.n)

    @property
    def d(self) -> slice:
        return slice(3 * self.N + self.n, 3 * self.N + self.n + self.m)

    @property
    def size(self) -> int:
        return 3 * self.N + self.n + self.m

    def name_of(self, index: int, x: np.ndarray) -> str:
        """Human-readable name of state component ``index`` (for error messages)."""
        if index < self.N:
            return f"xi(x={x[index]:.4g})"
        if index < 2 * self.N:
            return f"eta(x={x[index - self.N + 1]:.4g})"
        if index < 3 * self.N - 1:
            return f"u(x={x[index - 2 * self.N + 1]:.4g})"
        if index == self.z:
            return "z"
        if index < 3 * self.N + self.n:
            return f"X[{index - 3 * self.N}]"
        return f"d[{index - 3 * self.N - self.n}]"


class SemiDiscretePlant:
    """The plant (gsz)–(gxd) as ``dS/dt = A S + B U`` on ``grid``.

    Attributes: ``A`` (S, S), ``B`` (S, 1), ``layout``, ``grid``, ``system``, and the field maps
    ``E_xi``, ``E_eta``, ``E_u`` ((N+1, S): full nodal fields, boundary values included),
    ``E_z``, ``E_X``, ``E_d``; ``R_xi``, ``R_eta`` ((N+1, S)): the right-hand sides of (gsxi) and
    (gseta) divided by eps2, eps1 at every node (the time derivatives xi_t, eta_t).
    """

    def __init__(self, system: MixedSystem, grid: Grid):
        self.system = system
        self.grid = grid
        N, n, m = grid.N, system.n, system.m
        self.layout = L = StateLayout(N, n, m)
        S = L.size
        x = grid.x
        eye = np.eye(S)
        E_z = eye[[L.z]]
        E_X = eye[L.X]
        E_d = eye[L.d]
        E_xi = np.zeros((N + 1, S))
        E_xi[:N] = eye[L.xi]
        E_eta = np.zeros((N + 1, S))
        E_eta[1:] = eye[L.eta]
        # (gsxib) and (gsetab): the inflow values.
        E_xi[N] = -system.q1 * E_eta[N] + system.q0 * E_z[0]
        E_eta[0] = E_xi[0] + system.C[0] @ E_X
        E_u = np.zeros((N + 1, S))
        E_u[1:N] = eye[L.u]
        E_u[0] = system.q[0] @ E_d + system.p2[0] @ E_X

        rhs_xi, rhs_eta = pde_right_hand_sides(system, grid, E_xi, E_eta, E_u, E_X, E_d)
        sy = system
        A = np.zeros((S, S))
        A[L.xi] = rhs_xi[:N]
        A[L.eta] = rhs_eta[1:]
        A[L.u] = sy.kappa0 * (grid.D2 @ E_u)[1:N]
        A[L.z] = sy.c0 * E_z[0] + sy.cz * E_xi[N]
        A[L.X] = sy.A @ E_X + sy.B @ E_xi[[0]]
        A[L.d] = sy.Ad @ E_d
        B = np.zeros((S, 1))
        B[L.z, 0] = 1.0
        self.A, self.B = A, B
        self.E_xi, self.E_eta, self.E_u = E_xi, E_eta, E_u
        self.E_z, self.E_X, self.E_d = E_z, E_X, E_d
        self.R_xi, self.R_eta = rhs_xi, rhs_eta

    # --- states ----------------------------------------------------------------------------
    def initial_state(self, xi0, eta0, u0, z0: float, X0, d0) -> np.ndarray:
        """Pack initial data (callables of x or nodal arrays) into a state vector.

        Values at boundary nodes are ignored: the boundary conditions set them.
        """
        L, x = self.layout, self.grid.x
        S0 = np.zeros(L.size)
        S0[L.xi] = _nodal("xi0", xi0, x)[: L.N]
        S0[L.eta] = _nodal("eta0", eta0, x)[1:]
        S0[L.u] = _nodal("u0", u0, x)[1:-1]
        S0[L.z] = _finite("z0", z0)
        S0[L.X] = _vector("X0", X0, L.n)
        S0[L.d] = _vector("d0", d0, L.m)
        return S0

    def fields(self, S: np.ndarray) -> dict[str, np.ndarray]:
        """Full nodal fields of state(s) ``S`` (last axis = state): xi, eta, u, z, X, d."""
        S = np.asarray(S)
        return {
            "xi": S @ self.E_xi.T, "eta": S @ self.E_eta.T, "u": S @ self.E_u.T,
            "z": S[..., self.layout.z], "X": S[..., self.layout.X], "d": S[..., self.layout.d],
        }

    def without_d(self) -> np.ndarray:
        """The operator with the disturbance switched off (d removed): the rows and columns of
        every state but d."""
        keep = np.r_[0 : self.layout.d.start]
        return self.A[np.ix_(keep, keep)]


def pde_right_hand_sides(system: MixedSystem, grid: Grid, E_xi: np.ndarray, E_eta: np.ndarray,
                         E_u: np.ndarray, E_X: np.ndarray, E_d: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray]:
    """xi_t and eta_t at every node, (gsxi)/eps2 and (gseta)/eps1, as maps of a state vector.

    The ``E_*`` are the full nodal fields (or ODE states) as linear maps of whatever state vector
    the caller uses (the plant's, or plant + observer), so the observer reuses this assembly.
    """
    sy, x = system, grid.x
    rhs_xi = (grid.D_left @ E_xi
              + sy.c2(x)[:, None] * E_eta
              + sy.D2(x) @ E_X
              + grid.volterra(sy.f22) @ E_xi
              + np.outer(sy.g2(x), E_xi[0])
              + grid.volterra(sy.f21) @ E_eta
              + sy.mu2(x)[:, None] * E_u
              + grid.volterra(sy.f23) @ E_u
              + sy.G2(x) @ E_d) / sy.eps2
    rhs_eta = (-grid.D_right @ E_eta
               + sy.c1(x)[:, None] * E_xi
               + sy.D1(x) @ E_X
               + grid.volterra(sy.f12) @ E_xi
               + np.outer(sy.g1(x), E_xi[0])
               + grid.volterra(sy.f11) @ E_eta
               + sy.mu1(x)[:, None] * E_u
               + grid.volterra(sy.f13) @ E_u
               + sy.G1(x) @ E_d) / sy.eps1
    return rhs_xi, rhs_eta


def _finite(name: str, v) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise ParameterError(name, "must be a real number", v) from None
    if not np.isfinite(f):
        raise ParameterError(name, "must be finite", v)
    return f


def _vector(name: str, v, k: int) -> np.ndarray:
    a = np.atleast_1d(np.asarray(v, dtype=float)).ravel()
    if a.size != k:
        raise ParameterError(name, f"must have {k} entries, has {a.size}")
    if not np.all(np.isfinite(a)):
        raise ParameterError(name, "must be finite")
    return a


def _nodal(name: str, f: Callable | np.ndarray | float, x: np.ndarray) -> np.ndarray:
    if callable(f):
        v = np.asarray(f(x), dtype=float)
        v = np.broadcast_to(v, x.shape).copy()
    else:
        v = np.asarray(f, dtype=float)
        if v.ndim == 0:
            v = np.full(x.shape, float(v))
        elif v.shape != x.shape:
            raise ParameterError(name, f"nodal array must have shape {x.shape}, has {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ParameterError(name, "must be finite at every node")
    return v
