"""Semi-discrete linear operator of a :class:`~thermobeam.model.system.MixedSystem` on a
:class:`Grid`.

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

Storage.  On the Chebyshev grid every matrix is a dense ndarray (the operator is dense).  On the
upwind grid the differences couple neighbours only and the Volterra terms are cumulative
trapezoids of smooth kernels, so the plant is stored as a :class:`SparseOperator`
``A = local + left Q_blocks right``: ``local`` holds the differences, the pointwise
coefficients, the ODEs and the boundary elimination (CSR, O(N) entries), and each term
``sum_r a_r(x) int_0^x b_r(y) field(y) dy`` of the kernels factored on the nodes
(:meth:`~thermobeam.numerics.grid.Grid.separable`, shared y-factors per field) is one cumulative-
trapezoid block.  The dense attributes (``A``, ``E_*``, ``R_*``) are then formed on first
access from that same representation (memory-guarded), for the consumers that need matrices
(the control law, the observer, the closed loops).  A kernel that does not factor to
round-off (rank > 40) makes the upwind plant dense as well.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from thermobeam._core import validation as check
from thermobeam._core.gridops import cumulative_trapezoid
from thermobeam._core.readonly import readonly
from thermobeam._core.resources import (
    dense_field_map_bytes,
    dense_plant_bytes,
    require_memory,
    sparse_plant_bytes,
)
from thermobeam.errors import ParameterError
from thermobeam.model.system import MixedSystem
from thermobeam.numerics.grid import Grid, GridKind
from thermobeam.numerics.operator import SparseOperator

#: (field, kernel of the xi-equation, kernel of the eta-equation) of the Volterra terms.
_VOLTERRA = (("xi", "f22", "f12"), ("eta", "f21", "f11"), ("u", "f23", "f13"))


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
        """Human-readable name of state component ``index`` (for error messages).

        Parameters
        ----------
        index : int
            Position in the state vector, 0 <= index < size.
        x : numpy.ndarray
            The grid nodes (N+1,), for the position of a field component.

        Returns
        -------
        str
            E.g. ``"xi(x=0.5)"``, ``"z"``, ``"X[0]"`` or ``"d[1]"``.
        """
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
    (gseta) divided by eps2, eps1 at every node (the time derivatives xi_t, eta_t).  All are
    dense ndarrays.

    On the upwind grid the plant is stored sparse (module docstring): ``A_sparse`` is the
    :class:`SparseOperator`, ``sparse_maps`` the CSR field maps, and the dense attributes are
    formed on first access (``dense_built`` tells whether that happened).  ``operator`` is the
    cheapest exact form (``A_sparse`` or ``A``); :meth:`apply` and :meth:`fields` never form
    the dense matrices.  On the Chebyshev grid ``A_sparse`` and ``sparse_maps`` are None.
    """

    def __init__(self, system: MixedSystem, grid: Grid):
        check.instance("system", system, MixedSystem, "a MixedSystem")
        check.instance("grid", grid, Grid, "a Grid (thermobeam.make_grid)")
        self.system = system
        self.grid = grid
        N, n, m = grid.N, system.n, system.m
        self.layout = L = StateLayout(N, n, m)
        self.B = np.zeros((L.size, 1))
        self.B[L.z, 0] = 1.0
        readonly(self.B)
        self._dense: dict[str, np.ndarray] = {}
        self.A_sparse: SparseOperator | None = None
        self.sparse_maps: dict[str, sp.csr_array] | None = None
        blocks = (_upwind_volterra_blocks(system, grid) if grid.kind is GridKind.UPWIND
                  else None)
        if blocks is None:
            require_memory(f"the dense plant operator ({L.size} x {L.size}, nx = {N})",
                           dense_plant_bytes(N, n, m))
            self._assemble_dense()
        else:
            require_memory(f"the sparse upwind plant ({L.size} states)",
                           sparse_plant_bytes(N, n, m, len(blocks)))
            self._assemble_sparse(blocks)

    def _assemble_dense(self) -> None:
        system, grid, L = self.system, self.grid, self.layout
        N, S = grid.N, L.size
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
        del eye

        rhs_xi, rhs_eta = pde_right_hand_sides(system, grid, E_xi, E_eta, E_u, E_X, E_d)
        sy = system
        A = np.zeros((S, S))
        A[L.xi] = rhs_xi[:N]
        A[L.eta] = rhs_eta[1:]
        A[L.u] = sy.kappa0 * (grid.D2 @ E_u)[1:N]
        A[L.z] = sy.c0 * E_z[0] + sy.cz * E_xi[N]
        A[L.X] = sy.A @ E_X + sy.B @ E_xi[[0]]
        A[L.d] = sy.Ad @ E_d
        self._dense.update(readonly(dict(A=A, E_xi=E_xi, E_eta=E_eta, E_u=E_u, E_z=E_z,
                                         E_X=E_X, E_d=E_d, R_xi=rhs_xi, R_eta=rhs_eta)))

    def _assemble_sparse(self, blocks) -> None:
        """The same operator as :meth:`_assemble_dense`, in CSR plus cumulative-trapezoid
        blocks (the upwind grid)."""
        sy, grid, L = self.system, self.grid, self.layout
        N, S, x = grid.N, L.size, grid.x
        n1 = N + 1

        def rows_of(nodes, states, vals=1.0, shape=(n1, S)) -> sp.csr_array:
            nodes, states = np.atleast_1d(nodes), np.atleast_1d(states)
            vals = np.broadcast_to(np.asarray(vals, dtype=float), nodes.shape)
            return sp.csr_array((vals, (nodes, states)), shape=shape)

        nX, nd = np.arange(L.X.start, L.X.stop), np.arange(L.d.start, L.d.stop)
        E_z = rows_of(0, L.z, shape=(1, S))
        E_X = rows_of(np.arange(sy.n), nX, shape=(sy.n, S))
        E_d = rows_of(np.arange(sy.m), nd, shape=(sy.m, S))
        i = np.arange(N)
        # Same rows as the dense assembly: interior values, then (gsxib), (gsetab), (gxub).
        E_xi = rows_of(np.r_[i, N, N], np.r_[L.xi.start + i, L.eta.stop - 1, L.z],
                       np.r_[np.ones(N), -sy.q1, sy.q0])
        E_eta = rows_of(np.r_[i + 1, 0, np.zeros(sy.n, int)], np.r_[L.eta.start + i, 0, nX],
                        np.r_[np.ones(N), 1.0, sy.C[0]])
        E_u = rows_of(np.r_[np.arange(1, N), np.zeros(sy.n + sy.m, int)],
                      np.r_[np.arange(L.u.start, L.u.stop), nX, nd],
                      np.r_[np.ones(N - 1), sy.p2[0], sy.q[0]])

        def diag(v) -> sp.dia_array:
            return sp.diags_array(np.asarray(v, dtype=float))

        def dense_cols(M) -> sp.csr_array:
            return sp.csr_array(np.asarray(M, dtype=float))

        xi0 = E_xi[[0]]
        R_xi = (grid.D_left @ E_xi + diag(sy.c2(x)) @ E_eta + dense_cols(sy.D2(x)) @ E_X
                + dense_cols(sy.g2(x)[:, None]) @ xi0 + diag(sy.mu2(x)) @ E_u
                + dense_cols(sy.G2(x)) @ E_d) / sy.eps2
        R_eta = (-grid.D_right @ E_eta + diag(sy.c1(x)) @ E_xi + dense_cols(sy.D1(x)) @ E_X
                 + dense_cols(sy.g1(x)[:, None]) @ xi0 + diag(sy.mu1(x)) @ E_u
                 + dense_cols(sy.G1(x)) @ E_d) / sy.eps1
        local = sp.vstack([R_xi[:N], R_eta[1:], sy.kappa0 * (grid.D2 @ E_u)[1:N],
                           sy.c0 * E_z + sy.cz * E_xi[[N]],
                           dense_cols(sy.A) @ E_X + dense_cols(sy.B) @ xi0,
                           dense_cols(sy.Ad) @ E_d], format="csr")
        maps = {"E_xi": E_xi, "E_eta": E_eta, "E_u": E_u, "E_z": E_z, "E_X": E_X, "E_d": E_d}
        # Volterra blocks: right = b_r * field at the nodes; left = a_r / eps into the rows of
        # xi at nodes 0..N-1 and of eta at nodes 1..N (the R_* rows take every node).
        right, left_rows, left_cols, left_vals = [], [], [], []
        R_rows = {"xi": [], "eta": []}
        for r, (fname, b, a_xi, a_eta) in enumerate(blocks):
            right.append(diag(b) @ maps["E_" + fname])
            for eq, a, eps, start, nodes in (("xi", a_xi, sy.eps2, L.xi.start, np.arange(N)),
                                             ("eta", a_eta, sy.eps1, L.eta.start - 1,
                                              np.arange(1, n1))):
                if a is None:
                    continue
                left_rows.append(start + nodes)
                left_cols.append(r * n1 + nodes)
                left_vals.append(a[nodes] / eps)
                R_rows[eq].append((r, a / eps))
        k = len(blocks) * n1
        left = sp.csr_array((np.concatenate(left_vals), (np.concatenate(left_rows),
                                                         np.concatenate(left_cols))),
                            shape=(S, k)) if blocks else None
        self.A_sparse = SparseOperator(local, left, sp.vstack(right, format="csr")
                                       if blocks else None, n_nodes=n1, h=grid.h)
        self.sparse_maps = maps
        self._R_local = {"xi": sp.csr_array(R_xi), "eta": sp.csr_array(R_eta)}
        self._R_blocks = R_rows
        # The small maps are cheap dense: (n + m + 1) x S.
        self._dense.update(readonly(dict(E_z=E_z.toarray(), E_X=E_X.toarray(),
                                         E_d=E_d.toarray())))
        op = self.A_sparse
        readonly((tuple(maps.values()), op.local, op.left, op.right,
                  tuple(self._R_local.values())))

    # --- dense attributes (formed on first access for a sparse plant) ------------------------
    def _get(self, name: str) -> np.ndarray:
        if name not in self._dense:
            # the plant's operators are shared (laws, observers, runs): read-only
            self._dense[name] = readonly(self._densify(name))
        return self._dense[name]

    def _densify(self, name: str) -> np.ndarray:
        N, S = self.grid.N, self.layout.size
        if name == "A":
            return self.A_sparse.toarray(f"the dense plant operator A (nx = {N}) formed from "
                                         "its sparse upwind form")
        require_memory(f"the dense map {name} ({N + 1} x {S}, nx = {N})",
                       dense_field_map_bytes(N, S, volterra=name.startswith("R_")))
        if name.startswith("E_"):
            return self.sparse_maps[name].toarray()
        eq = name[2:]  # R_xi, R_eta: local rows plus a_r(x) int_0^x b_r field
        R = self._R_local[eq].toarray()
        op = self.A_sparse
        n1 = N + 1
        for r, a in self._R_blocks[eq]:
            W = cumulative_trapezoid(op.right[r * n1:(r + 1) * n1].toarray(), op.h, axis=0)
            R += a[:, None] * W
        return R

    @property
    def A(self) -> np.ndarray:
        return self._get("A")

    @property
    def E_xi(self) -> np.ndarray:
        return self._get("E_xi")

    @property
    def E_eta(self) -> np.ndarray:
        return self._get("E_eta")

    @property
    def E_u(self) -> np.ndarray:
        return self._get("E_u")

    @property
    def E_z(self) -> np.ndarray:
        return self._get("E_z")

    @property
    def E_X(self) -> np.ndarray:
        return self._get("E_X")

    @property
    def E_d(self) -> np.ndarray:
        return self._get("E_d")

    @property
    def R_xi(self) -> np.ndarray:
        return self._get("R_xi")

    @property
    def R_eta(self) -> np.ndarray:
        return self._get("R_eta")

    @property
    def is_sparse(self) -> bool:
        """Stored as a :class:`SparseOperator` (upwind grid)."""
        return self.A_sparse is not None

    @property
    def dense_built(self) -> bool:
        """Whether the dense operator ``A`` exists (always for a dense plant)."""
        return "A" in self._dense

    @property
    def operator(self) -> np.ndarray | SparseOperator:
        """``A_sparse`` if the plant is sparse, else the dense ``A``."""
        return self.A_sparse if self.A_sparse is not None else self.A

    def apply(self, S: np.ndarray) -> np.ndarray:
        """``S @ A.T`` for state(s) S (last axis = state): dS/dt without the input.

        Parameters
        ----------
        S : numpy.ndarray
            A state (size,) or states (..., size).

        Returns
        -------
        numpy.ndarray
            ``A S`` for each state, the shape of ``S``.
        """
        if self.A_sparse is None:
            return np.asarray(S) @ self.A.T
        return self.A_sparse.apply_rows(S)

    # --- states ----------------------------------------------------------------------------
    def initial_state(self, xi0, eta0, u0, z0: float, X0, d0) -> np.ndarray:
        """Pack initial data (callables of x or nodal arrays) into a state vector.

        Values at boundary nodes are ignored: the boundary conditions set them.

        Parameters
        ----------
        xi0, eta0, u0 : callable or array_like or float
            The initial fields xi, eta, u: a callable of the nodes x, a nodal array (N+1,) or a
            constant; finite at every node.  Only xi at x_0 .. x_{N-1}, eta at x_1 .. x_N and
            u at x_1 .. x_{N-1} are used.
        z0 : float
            The initial z.
        X0 : array_like
            The initial X, n finite values (a number when n = 1).
        d0 : array_like
            The initial disturbance state d, m finite values.

        Returns
        -------
        numpy.ndarray
            The state vector (size,).

        Raises
        ------
        ParameterError
            If a nodal array has the wrong shape, a value is not finite, or ``X0``, ``d0`` have
            the wrong size.
        """
        L, x = self.layout, self.grid.x
        S0 = np.zeros(L.size)
        S0[L.xi] = _nodal("xi0", xi0, x)[: L.N]
        S0[L.eta] = _nodal("eta0", eta0, x)[1:]
        S0[L.u] = _nodal("u0", u0, x)[1:-1]
        S0[L.z] = check.real("z0", z0)
        S0[L.X] = check.vector("X0", X0, L.n)
        S0[L.d] = check.vector("d0", d0, L.m)
        return S0

    def fields(self, S: np.ndarray) -> dict[str, np.ndarray]:
        """Full nodal fields of state(s) ``S`` (last axis = state): xi, eta, u, z, X, d.

        Parameters
        ----------
        S : numpy.ndarray
            A state (size,) or states (..., size).

        Returns
        -------
        dict of str to numpy.ndarray
            ``xi``, ``eta``, ``u`` (..., N+1) with the boundary values, ``z`` (...),
            ``X`` (..., n) and ``d`` (..., m).
        """
        S = np.asarray(S)
        L = self.layout
        if self.sparse_maps is None:
            E = {k: self._dense[k] for k in ("E_xi", "E_eta", "E_u")}
            nodal = {k[2:]: S @ M.T for k, M in E.items()}
        else:
            flat = S.reshape(-1, S.shape[-1]).T
            nodal = {k[2:]: (self.sparse_maps[k] @ flat).T.reshape(S.shape[:-1] + (-1,))
                     for k in ("E_xi", "E_eta", "E_u")}
        return {**nodal, "z": S[..., L.z], "X": S[..., L.X], "d": S[..., L.d]}

    def without_d(self) -> np.ndarray:
        """The operator with the disturbance switched off (d removed): the rows and columns of
        every state but d (dense; ``operator[np.ix_(keep, keep)]`` keeps a sparse plant
        sparse)."""
        keep = np.r_[0 : self.layout.d.start]
        return self.A[np.ix_(keep, keep)]


def _upwind_volterra_blocks(system: MixedSystem, grid: Grid):
    """The Volterra terms of (gsxi), (gseta) on the upwind grid as separable blocks
    ``[(field, b_r, a_r of the xi-equation or None, a_r of the eta-equation or None)]``: the
    two kernels acting on one field share the y-factors b_r.  Kernels given as the constant 0
    contribute nothing; None if some kernel does not factor (then the plant is dense)."""
    blocks = []
    for fname, k_xi, k_eta in _VOLTERRA:
        ks = [(eq, getattr(system, k)) for eq, k in (("xi", k_xi), ("eta", k_eta))]
        ks = [(eq, f) for eq, f in ks if f.constant != 0.0]
        if not ks:
            continue
        sep = grid.separable([f for _, f in ks])
        if sep is None:
            return None
        a = dict(zip((eq for eq, _ in ks), sep.a, strict=True))
        for r in range(sep.rank):
            blocks.append((fname, sep.b[:, r], a["xi"][:, r] if "xi" in a else None,
                           a["eta"][:, r] if "eta" in a else None))
    return blocks


def pde_right_hand_sides(system: MixedSystem, grid: Grid, E_xi: np.ndarray, E_eta: np.ndarray,
                         E_u: np.ndarray, E_X: np.ndarray, E_d: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray]:
    """xi_t and eta_t at every node, (gsxi)/eps2 and (gseta)/eps1, as maps of a state vector.

    The ``E_*`` are the full nodal fields (or ODE states) as dense linear maps of whatever
    state vector the caller uses (the plant's, or plant + observer), so the observer reuses
    this assembly.  On the upwind grid the Volterra terms are the separable blocks of the
    sparse plant (the same numbers as its ``A``), else ``grid.volterra(f)``.

    Parameters
    ----------
    system : MixedSystem
        The system whose (gsxi), (gseta) are assembled.
    grid : Grid
        The grid (its difference matrices and Volterra quadrature).
    E_xi, E_eta, E_u : numpy.ndarray
        The full nodal fields xi, eta, u as maps (N+1, S) of the state vector.
    E_X : numpy.ndarray
        X as a map (n, S) of the state vector.
    E_d : numpy.ndarray
        d as a map (m, S) of the state vector.

    Returns
    -------
    rhs_xi, rhs_eta : numpy.ndarray
        xi_t and eta_t at every node as maps (N+1, S) of the state vector.
    """
    sy, x = system, grid.x
    blocks = (_upwind_volterra_blocks(system, grid) if grid.kind is GridKind.UPWIND
              else None)
    if blocks is not None:
        E = {"xi": E_xi, "eta": E_eta, "u": E_u}
        vol = {"xi": 0.0, "eta": 0.0}
        for fname, b, a_xi, a_eta in blocks:
            W = cumulative_trapezoid(b[:, None] * E[fname], grid.h, axis=0)
            for eq, a in (("xi", a_xi), ("eta", a_eta)):
                if a is not None:
                    vol[eq] = vol[eq] + a[:, None] * W
        rhs_xi = (grid.D_left @ E_xi + sy.c2(x)[:, None] * E_eta + sy.D2(x) @ E_X
                  + np.outer(sy.g2(x), E_xi[0]) + sy.mu2(x)[:, None] * E_u + sy.G2(x) @ E_d
                  + vol["xi"]) / sy.eps2
        rhs_eta = (-grid.D_right @ E_eta + sy.c1(x)[:, None] * E_xi + sy.D1(x) @ E_X
                   + np.outer(sy.g1(x), E_xi[0]) + sy.mu1(x)[:, None] * E_u + sy.G1(x) @ E_d
                   + vol["eta"]) / sy.eps1
        return rhs_xi, rhs_eta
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
