"""Observer kernels of Sec. IV: phi, psi, M of (z2Y)–(ettoa), the gains (Gamz)–(Gamxi), and the
coefficients of the target error system (tgY)–(tgalbtb) (Appendix G).

Transformation of the observer error (hat minus true, (widSt)) into the target error system::

    z~(t)    = Y~(t) + int_0^1 M(x) beta~(x) dx                          (z2Y)
    xi~(x)   = beta~(x) + int_0^x psi(x, y) beta~(y) dy                  (xitob)
    eta~(x)  = alpha~(x) + int_0^x phi(x, y) beta~(y) dy                 (ettoa)

The kernels solve the **corrected** system (O1)–(O5) of docs/theory/observer.md §3 on
D = {0 <= y <= x <= 1} (the paper prints the domain x <= y; its ``-int_x^y`` is ``+int_y^x`` here),
with r' = eps1/eps2:

(O1) = (phi)   phi_x - r' phi_y = f12 + c1(x) psi + int_y^x f12(x,z) psi(z,y) dz
                                              + int_y^x f11(x,z) phi(z,y) dz
(O2) = (phib)  phi(x, x) = eps2 c1(x) / (eps1 + eps2)           (printed: eps1 c1/(eps1+eps2))
(O3) = (psi)   psi_x + psi_y = -f22 - c2(x) phi - int_y^x f22(x,z) psi(z,y) dz
                                               - int_y^x f21(x,z) phi(z,y) dz
(O4) = (psib)  psi(1, y) = -q1 phi(1, y) + q0 M(y)
(O5) = (K0(x)), (K0b)   M' + eps2 c0 M + eps2 c_z psi(1, x) = 0,   M(1) = eps2 (L_z/q0 + c_z)

(c_z is the scalar c_1 of (gsz), ``system.cz``) and the observer gains (O6)::

    Gamma^z = M(0)/eps2,   Gamma^eta(x) = r' phi(x, 0) + g1(x),   Gamma^xi(x) = psi(x, 0) + g2(x)

which turn the error system (erz)–(erd) into (tgY)–(tgalbtb), a cascade that is exponentially
stable for every ``L_z > c0`` (eq:Lz), ``A - L_x C`` and ``A_d - L_d q`` Hurwitz.  (tgY) with the
corrected alpha~(1) coefficient ``L_z q1/q0`` (printed ``L_z/q0``, docs/theory/observer.md §3)::

    Y~' = (c0 - L_z) Y~ + (L_z q1/q0) alpha~(1) + int_0^1 G1 alpha~ + int_0^1 G3 u~
          - (int_0^1 M N2/eps2) X~ - (int_0^1 M N4/eps2) d~

Numerical method (Nystrom on characteristics, spectral)
--------------------------------------------------------
There is no heat kernel here, so phi, psi and M are as smooth as the data (analytic for the
paper's blade).  They are represented by their values on a tensor Chebyshev–Lobatto grid in the
collapsed (Duffy) coordinates ``(x, s)``, ``y = x s`` (``nx`` intervals in each direction, so
D maps onto the unit square and the corner (0, 0) is the row x = 0), and M by its values at the
Chebyshev–Lobatto nodes of [0, 1].  (O1)–(O5) are written as integral equations along the
characteristics, collocated at every node:

* phi along dy/dx = -r', from the diagonal point ``x0 = (eps1 x + eps2 y)/(eps1 + eps2)``:
  ``phi(x,y) = phi(x0,x0) + int_{x0}^x F_phi(s, x0 - r'(s - x0)) ds``;
* psi along x - y = const, from x = 1:
  ``psi(x,y) = psi(1, y + 1 - x) - int_x^1 F_psi(s, y + s - x) ds`` with (O4) for psi(1, .);
* M backwards from x = 1 after substituting (O4) into (O5):
  ``M' = -eps2 (c0 + c_z q0) M + eps2 c_z q1 phi(1, x)``, by the variation-of-constants formula.

F_phi, F_psi are the right-hand sides of (O1), (O3); their Volterra integrals and the line
integrals along the characteristics use Gauss–Legendre rules (``n_quad`` points) and the
tensor-Chebyshev interpolant of the nodal values.  The discrete problem is the linear fixed
point ``U = G U + b`` (U = all nodal values).  ``method="picard"`` (default) iterates
``U <- G U + b`` (the successive approximations of the paper's Appendix D) with G applied by
its factors, never formed (:class:`_FixedPointMap`), which converges for this Volterra
structure, with large transients when the coefficients are large; ``method="direct"`` forms G
and solves ``(I - G) U = b`` by LU and iterative refinement (``iterations`` refinement sweeps,
``change`` the last relative correction).  Either raises
:class:`ObserverKernelConvergenceError` when ``change`` does not fall below ``tol``.  Both give
the same discrete solution, which converges exponentially in ``nx`` for analytic data.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.linalg
from numpy.polynomial import chebyshev as npcheb

from thermobeam._core.gridops import chebyshev_lobatto
from thermobeam._core.readonly import readonly
from thermobeam._core.validation import instance, integer, one_of, real, real_array
from thermobeam.design.observer import ObserverGains
from thermobeam.errors import ParameterError, ThermobeamError
from thermobeam.model.system import MixedSystem, format_eigenvalues, place_gain

if TYPE_CHECKING:  # imported lazily at run time (thermobeam.design.observer imports the plant)
    from thermobeam.design.observer import ObserverGains

#: Diagonal value of (O2): the corrected one and the printed one (phib), kept as a private option
#: so that a test can show the printed one fails.
DIAGONALS = ("corrected", "printed")
#: Solvers of the collocated fixed point (module docstring).
METHODS = ("direct", "picard")

_TOL_DOMAIN = 1e-12


class ObserverKernelConvergenceError(ThermobeamError, RuntimeError):
    """The fixed point for the observer kernels (O1)–(O5) did not converge."""

    def __init__(self, method: str, nx: int, iterations: int, change: float, tol: float):
        self.method, self.nx, self.iterations = method, nx, iterations
        self.change, self.tol = change, tol
        hint = (" (try method='direct', or a larger max_iter)" if method == "picard"
                else " (the collocation matrix is numerically singular; try another nx)")
        super().__init__(
            f"observer kernels (method={method!r}, nx={nx}) did not converge: {iterations} "
            f"iterations, last relative sup-change {change:.3e} > tol {tol:.1e}{hint}")


# --- Chebyshev tensor grid in collapsed coordinates -----------------------------------------------
class _ChebLine:
    """Chebyshev–Lobatto nodes t_k = (1 - cos(pi k/N))/2 on [0, 1] and interpolation matrices."""

    def __init__(self, N: int):
        self.N = N
        self.t = chebyshev_lobatto(N)
        V = npcheb.chebvander(2.0 * self.t - 1.0, N)
        self.to_coef = np.linalg.solve(V, np.eye(N + 1))  # values -> Chebyshev coefficients

    def matrix(self, xq: np.ndarray) -> np.ndarray:
        """(..., N+1): values at xq of the interpolant of nodal values (exact at the nodes)."""
        xq = np.asarray(xq, dtype=float)
        return npcheb.chebvander(2.0 * xq - 1.0, self.N) @ self.to_coef

    def coef(self, values: np.ndarray, axis: int = 0) -> np.ndarray:
        return np.moveaxis(np.tensordot(self.to_coef, values, axes=(1, axis)), 0, axis)


def _collapse(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """s = y/x on D (0 where x = 0, the collapsed corner), clipped to [0, 1]."""
    s = np.divide(y, x, out=np.zeros(np.broadcast(x, y).shape), where=x > 0)
    return np.clip(s, 0.0, 1.0)


class _TriangleGrid:
    """Tensor Chebyshev grid on D in (x, s), y = x s; node p = i (N+1) + j at (x_i, x_i s_j)."""

    def __init__(self, N: int, n_quad: int):
        self.N = N
        self.line = _ChebLine(N)
        t = self.line.t
        Xn, Sn = np.meshgrid(t, t, indexing="ij")
        self.X, self.S = Xn.ravel(), Sn.ravel()
        self.Y = self.X * self.S
        self.P = self.X.size
        g, w = np.polynomial.legendre.leggauss(n_quad)
        self.tau, self.wq = (g + 1.0) / 2.0, w / 2.0

    def weights(self, xq: np.ndarray, yq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Interpolation factors Ex (..., N+1), Es (..., N+1) at points (xq, yq) of D:
        value = sum_ij Ex[., i] V[i, j] Es[., j]."""
        return self.line.matrix(xq), self.line.matrix(_collapse(xq, yq))

    def operator(self, coef: np.ndarray, xq: np.ndarray, yq: np.ndarray) -> np.ndarray:
        """(P, P) matrix of ``v -> sum_q coef[p, q] v(xq[p, q], yq[p, q])`` (v nodal on D)."""
        Ex, Es = self.weights(xq, yq)
        Wt = np.matmul(np.swapaxes(coef[:, :, None] * Ex, 1, 2), Es)  # (P, N+1, N+1)
        return Wt.reshape(self.P, self.P)

    def volterra_points(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Gauss points z_q of int_y^x at every node: (length*w (P, nq), x (P, nq), z (P, nq))."""
        L = (self.X - self.Y)[:, None]
        z = self.Y[:, None] + L * self.tau[None, :]
        return L * self.wq[None, :], np.broadcast_to(self.X[:, None], z.shape), z

    def volterra(self, f: Callable, lw, xb, z) -> np.ndarray:
        """(P, P) matrix of ``v -> int_y^x f(x, z) v(z, y) dz`` at every node (x, y)."""
        yb = np.broadcast_to(self.Y[:, None], z.shape)
        return self.operator(lw * f(xb, z), z, yb)

    def evaluate(self, values: np.ndarray, x, y, name: str) -> np.ndarray:
        """Interpolant of nodal values ``values`` ((N+1, N+1) or (N+1, N+1, k)) at points of D."""
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        if np.any((y < -_TOL_DOMAIN) | (y > x + _TOL_DOMAIN) | (x > 1 + _TOL_DOMAIN)):
            raise ParameterError(name, "is defined on D = {0 <= y <= x <= 1}")
        xc = np.clip(x, 0.0, 1.0).ravel()
        C = self.line.coef(self.line.coef(values, 0), 1)
        Tx = npcheb.chebvander(2.0 * xc - 1.0, self.N)
        Ts = npcheb.chebvander(2.0 * _collapse(xc, np.clip(y, 0.0, None).ravel()) - 1.0, self.N)
        out = np.einsum("pa,ab...,pb->p...", Tx, C, Ts)
        return out.reshape(x.shape + values.shape[2:])


def _line_eval(line: _ChebLine, values: np.ndarray, x, name: str) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if np.any((x < -_TOL_DOMAIN) | (x > 1 + _TOL_DOMAIN)):
        raise ParameterError(name, "is defined on 0 <= x <= 1")
    T = npcheb.chebvander(2.0 * np.clip(x, 0.0, 1.0).ravel() - 1.0, line.N)
    return np.tensordot(T, line.coef(values, 0), axes=(1, 0)).reshape(x.shape + values.shape[1:])


# --- result ---------------------------------------------------------------------------------------
@dataclass
class ObserverKernels:
    """Solution phi, psi, M of the corrected (O1)–(O5) for one ``L_z`` (docs/theory/observer.md §3).

    Nodal values on the collapsed Chebyshev grid: ``phi_nodes[i, j] = phi(x_i, x_i s_j)`` (same
    for ``psi_nodes``), ``M_nodes[j] = M(s_j)``, with ``nodes = x_i = s_i`` the Chebyshev–Lobatto
    points of [0, 1].  Callables (spectral interpolation, vectorised, broadcasting):
    ``phi(x, y)``, ``psi(x, y)`` on D = {0 <= y <= x <= 1} (outside D they raise: the kernels
    have Volterra support), ``M(x)`` on [0, 1].
    """

    eps1: float
    eps2: float
    L_z: float
    nx: int
    n_quad: int
    method: str
    nodes: np.ndarray
    phi_nodes: np.ndarray
    psi_nodes: np.ndarray
    M_nodes: np.ndarray
    iterations: int
    change: float
    converged: bool
    diagonal: str = "corrected"
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._grid = _TriangleGrid(self.nx, self.n_quad)
        # shared through the design caches: read-only
        readonly((self.nodes, self.phi_nodes, self.psi_nodes, self.M_nodes))

    def phi(self, x, y) -> np.ndarray:
        """phi(x, y) on D, (O1)–(O2).

        Parameters
        ----------
        x, y : array_like
            Points of D = {0 <= y <= x <= 1}, broadcast together (a point outside D raises
            ParameterError).

        Returns
        -------
        numpy.ndarray
            The values, of the broadcast shape of ``x`` and ``y``.
        """
        return self._grid.evaluate(self.phi_nodes, x, y, "phi")

    def psi(self, x, y) -> np.ndarray:
        """psi(x, y) on D, (O3)–(O4).

        Parameters
        ----------
        x, y : array_like
            Points of D = {0 <= y <= x <= 1}, broadcast together (a point outside D raises
            ParameterError).

        Returns
        -------
        numpy.ndarray
            The values, of the broadcast shape of ``x`` and ``y``.
        """
        return self._grid.evaluate(self.psi_nodes, x, y, "psi")

    def M(self, x) -> np.ndarray:
        """M(x) on [0, 1], (O5).

        Parameters
        ----------
        x : array_like
            Points of [0, 1] (a point outside raises ParameterError).

        Returns
        -------
        numpy.ndarray
            M, of the shape of ``x``.
        """
        return _line_eval(self._grid.line, self.M_nodes, x, "M")

    @property
    def max_abs(self) -> dict[str, float]:
        """Sup norms of the nodal values (a kernel's size sets the size of the gains)."""
        return {"phi": float(np.abs(self.phi_nodes).max()),
                "psi": float(np.abs(self.psi_nodes).max()),
                "M": float(np.abs(self.M_nodes).max())}


# --- the solver -----------------------------------------------------------------------------------
def _check_L_z(system: MixedSystem, L_z: Any) -> float:
    value = real("L_z", L_z)
    if not value > system.c0:
        raise ParameterError("L_z", f"(eq:Lz) needs L_z > c0 = {system.c0:.6g} (the target "
                             "Y~-equation decays at rate L_z - c0)", L_z)
    return value


def _check_system(system: Any) -> MixedSystem:
    return instance("system", system, MixedSystem, "a MixedSystem")


@dataclass(frozen=True, eq=False)
class _FixedPointMap:
    """The map ``U -> G U + b`` of the collocated integral equations, applied by its factors.

    U = [phi (P); psi (P); M (N+1)], P = (N+1)^2 nodes::

        phi <- Cphi (A_pp phi + A_ps psi) + b_phi
        psi <- Cpsi (A_sp phi + A_ss psi) + Eeta (q0 M - q1 phi(1, .)) + b_psi
        M   <- W_M phi(1, .) + b_M

    ``phi(1, .)`` is the last row of phi's nodal array (its last N + 1 entries).  The
    characteristics' line rules ``Cphi``, ``Cpsi`` and the Volterra operators ``A_*`` are
    (P, P), ``Eeta`` (P, N+1), ``W_M`` (N+1, N+1), ``b`` (2P + N + 1,).  A sweep by the
    factors is six P x P matrix-vector products (12 P^2 flops, 1.5 times those of ``G @ U``);
    forming G (:meth:`dense`) costs four P x P matrix products (8 P^3 flops), the work of
    order P sweeps, far more than the successive approximations take.
    """

    Cphi: np.ndarray
    Cpsi: np.ndarray
    A_pp: np.ndarray
    A_ps: np.ndarray
    A_sp: np.ndarray
    A_ss: np.ndarray
    Eeta: np.ndarray
    W_M: np.ndarray
    q0: float
    q1: float
    b: np.ndarray

    @property
    def P(self) -> int:
        """The number of nodes of phi (and of psi)."""
        return self.Cphi.shape[0]

    def __call__(self, U: np.ndarray) -> np.ndarray:
        P = self.P
        phi, psi, M = U[:P], U[P:2 * P], U[2 * P:]
        last = phi[P - self.W_M.shape[0]:]
        return self.b + np.concatenate([
            self.Cphi @ (self.A_pp @ phi + self.A_ps @ psi),
            self.Cpsi @ (self.A_sp @ phi + self.A_ss @ psi) + self.Eeta @ (self.q0 * M
                                                                         - self.q1 * last),
            self.W_M @ last])

    def dense(self) -> np.ndarray:
        """G itself, for the direct solve's ``I - G``.

        Returns
        -------
        numpy.ndarray
            G, shape (2P + N + 1, 2P + N + 1).
        """
        P, m = self.P, self.b.size - 2 * self.P
        G = np.zeros((self.b.size, self.b.size))
        ip, is_, im = slice(0, P), slice(P, 2 * P), slice(2 * P, None)
        G[ip, ip] = self.Cphi @ self.A_pp
        G[ip, is_] = self.Cphi @ self.A_ps
        G[is_, ip] = self.Cpsi @ self.A_sp
        G[is_, P - m:P] -= self.q1 * self.Eeta
        G[is_, is_] = self.Cpsi @ self.A_ss
        G[is_, im] = self.q0 * self.Eeta
        G[im, P - m:P] = self.W_M
        return G


def _fixed_point_map(system: MixedSystem, L_z: float, grid: _TriangleGrid, diagonal: str
                     ) -> _FixedPointMap:
    """The map ``U -> G U + b`` of the collocated integral equations, U = [phi (P); psi (P);
    M (N+1)]."""
    sy = system
    e1, e2 = sy.eps1, sy.eps2
    rp = e1 / e2
    X, Y = grid.X, grid.Y
    tau, wq = grid.tau, grid.wq
    line = grid.line
    # F_phi = f12 + c1 psi + V12 psi + V11 phi;  F_psi = -f22 - c2 phi - V22 psi - V21 phi.
    lw, xb, z = grid.volterra_points()
    V11, V12 = grid.volterra(sy.f11, lw, xb, z), grid.volterra(sy.f12, lw, xb, z)
    V21, V22 = grid.volterra(sy.f21, lw, xb, z), grid.volterra(sy.f22, lw, xb, z)
    A_pp, A_ps = V11, V12 + np.diag(sy.c1(X))
    A_sp, A_ss = V21 + np.diag(sy.c2(X)), V22  # F_psi = -f22 - (A_sp phi + A_ss psi)
    # phi: characteristic dy/dx = -r' from the diagonal point (x0, x0).
    x0 = (e2 * Y + e1 * X) / (e1 + e2)
    ell = (X - x0)[:, None]
    Cphi = grid.operator(ell * wq[None, :], x0[:, None] + ell * tau[None, :],
                         x0[:, None] - rp * ell * tau[None, :])
    c_diag = (e2 if diagonal == "corrected" else e1) / (e1 + e2)
    # psi: characteristic x - y = const from x = 1; psi(1, eta) = -q1 phi(1, eta) + q0 M(eta).
    h = (1.0 - X)[:, None]
    Cpsi = grid.operator(h * wq[None, :], X[:, None] + h * tau[None, :],
                         Y[:, None] + h * tau[None, :])
    Eeta = line.matrix(Y + 1.0 - X)  # (P, N+1) interpolation in s on the edge x = 1
    # M: M' = -a M + eps2 cz q1 phi(1, .), M(1) = M1, a = eps2 (c0 + cz q0).
    s = line.t
    a = e2 * (sy.c0 + sy.cz * sy.q0)
    M1 = e2 * (L_z / sy.q0 + sy.cz)
    hs = (1.0 - s)[:, None]
    sig = s[:, None] + hs * tau[None, :]
    Wm = (hs * wq[None, :] * np.exp(a * (sig - s[:, None])))[:, :, None] * line.matrix(sig)
    b = np.concatenate([c_diag * sy.c1(x0) + Cphi @ sy.f12(X, Y), Cpsi @ sy.f22(X, Y),
                        np.exp(a * (1.0 - s)) * M1])
    return _FixedPointMap(Cphi, Cpsi, A_pp, A_ps, A_sp, A_ss, Eeta,
                          -e2 * sy.cz * sy.q1 * Wm.sum(axis=1), float(sy.q0), float(sy.q1), b)


def solve_observer_kernels(system: MixedSystem, L_z: float, nx: int = 24, *,
                           method: str = "picard", n_quad: int | None = None, tol: float = 1e-13,
                           max_iter: int | None = None, _diagonal: str = "corrected"
                           ) -> ObserverKernels:
    """Solve the corrected observer kernel system (O1)–(O5) on D = {0 <= y <= x <= 1}.

    ``L_z`` must satisfy (eq:Lz) ``L_z > c0``; it enters only through
    ``M(1) = eps2 (L_z/q0 + c_z)``.
    ``nx`` (4..48): Chebyshev intervals per direction of the collapsed grid (the solution
    converges exponentially in nx for analytic data: residual about 1e-12 from nx = 16 for the
    test plant and the blade, docs/observer.md; cost O(nx^6)).  ``n_quad``:
    Gauss points per line integral (default ``nx + 8``).  ``method``: ``"picard"`` (default;
    successive approximations ``U <- G U + b`` of the collocated integral equations, at most
    ``max_iter`` = 2000 sweeps; about 30 for the test plant and the blade) or ``"direct"`` (LU of
    ``I - G`` with iterative refinement, at most ``max_iter`` = 8 sweeps; use it when the
    successive approximations grow too much before they converge, for very large coefficients).
    Raises :class:`ObserverKernelConvergenceError` when the relative sup-change of the last sweep
    exceeds ``tol``, :class:`~thermobeam.errors.ParameterError` when ``L_z <= c0``.

    Parameters
    ----------
    system : MixedSystem
        The system (gsz)–(gxd).
    L_z : float
        The heat-boundary gain, > c0 (eq:Lz).
    nx : int, default 24
        Chebyshev intervals per direction of the collapsed grid, 4..48.
    method : {"picard", "direct"}, default "picard"
        The solver of the collocated fixed point (above and the module docstring).
    n_quad : int, optional
        Gauss points per line integral, 4..400; None (default): ``nx + 8``.
    tol : float, default 1e-13
        The bound on the relative sup-change of the last sweep, > 0.
    max_iter : int, optional
        The most sweeps (``"picard"``: up to 10^6, None gives 2000; ``"direct"``: refinement
        sweeps up to 1000, None gives 8).
    _diagonal : {"corrected", "printed"}, default "corrected"
        Private: the diagonal value of (O2), the corrected one or the printed (phib), kept so
        that a test can show that the printed one fails.

    Returns
    -------
    ObserverKernels
        phi, psi and M with their nodal values, the sweeps done and the last change.

    Raises
    ------
    ObserverKernelConvergenceError
        If the last relative sup-change exceeds ``tol``.
    ParameterError
        If ``L_z <= c0`` or another argument is out of range (named).

    Example (the paper's blade; Gamma^z = M(0)/eps2 of (Gamz)):

    >>> from thermobeam.model.blade import Blade
    >>> sy = Blade().mixed_system()
    >>> k = solve_observer_kernels(sy, L_z=sy.c0 + 5.0)
    >>> k.converged, k.iterations < 60
    (True, True)
    >>> round(float(k.M(0.0) / sy.eps2), 4)
    11.6077
    """
    L_z = _check_L_z(_check_system(system), L_z)
    # the map's six P x P factors, P = (nx+1)^2: 280 MB at nx = 48 (the direct solve's G
    # adds 4 P^2 doubles)
    nx = integer("nx", nx, minimum=4, maximum=48)
    n_quad = nx + 8 if n_quad is None else integer("n_quad", n_quad, minimum=4, maximum=400)
    one_of("method", method, METHODS)
    one_of("_diagonal", _diagonal, DIAGONALS)
    tol = real("tol", tol, positive=True)
    if max_iter is not None:
        max_iter = integer("max_iter", max_iter, minimum=1,
                           maximum=1000 if method == "direct" else 10**6)
    grid = _TriangleGrid(nx, n_quad)
    T = _fixed_point_map(system, L_z, grid, _diagonal)
    b, n = T.b, T.b.size
    if method == "direct":
        max_iter = 8 if max_iter is None else max_iter
        G = T.dense()
        del T  # its factors: six P x P matrices, not needed beside G and its LU
        lu = scipy.linalg.lu_factor(np.eye(n) - G, check_finite=True)
        U = scipy.linalg.lu_solve(lu, b)
        it, change = 0, np.inf
        while it < max_iter:
            it += 1
            dU = scipy.linalg.lu_solve(lu, b - U + G @ U)
            U = U + dU
            change = float(np.abs(dU).max() / max(1.0, np.abs(U).max()))
            if not np.isfinite(change) or change <= tol:
                break
    else:
        max_iter = 2000 if max_iter is None else max_iter
        U = b.copy()
        it, change = 0, np.inf
        while it < max_iter:
            it += 1
            Un = T(U)
            scale = np.abs(Un).max()
            if not np.isfinite(scale) or scale > 1e200:
                change = np.inf
                break
            change = float(np.abs(Un - U).max() / max(1.0, scale))
            U = Un
            if change <= tol:
                break
    converged = bool(np.isfinite(change) and change <= tol)
    if not converged:
        raise ObserverKernelConvergenceError(method, nx, it, change, tol)
    P, N = grid.P, nx
    return ObserverKernels(
        eps1=system.eps1, eps2=system.eps2, L_z=L_z, nx=nx, n_quad=n_quad, method=method,
        nodes=grid.line.t.copy(), phi_nodes=U[:P].reshape(N + 1, N + 1).copy(),
        psi_nodes=U[P:2 * P].reshape(N + 1, N + 1).copy(), M_nodes=U[2 * P:].copy(),
        iterations=it, change=change, converged=converged, diagonal=_diagonal,
        info={"unknowns": n, "system_fingerprint": system.fingerprint()})


# --- gains ----------------------------------------------------------------------------------------
def _require_hurwitz(name: str, M: np.ndarray, what: str) -> None:
    lam = np.linalg.eigvals(M)
    if not np.all(lam.real < 0):
        raise ParameterError(name, f"{what} must be Hurwitz; its eigenvalues are "
                             f"{format_eigenvalues(lam)} (rightmost real part "
                             f"{lam.real.max():.4g})")


def _check_kernels(system: MixedSystem, kernels: ObserverKernels) -> None:
    instance("kernels", kernels, ObserverKernels, "the ObserverKernels of solve_observer_kernels")
    if kernels.info.get("system_fingerprint") != system.fingerprint():
        raise ParameterError("kernels", "were solved for another system (its fingerprint "
                             "differs)")


def observer_gains(system: MixedSystem, kernels: ObserverKernels, L_x: Any, L_d: Any):
    """The observer gains (Gamz)–(Gamxi) of ``kernels`` and the ODE gains, as an
    :class:`thermobeam.design.observer.ObserverGains`::

        Gamma^z = M(0)/eps2,  Gamma^eta(x) = (eps1/eps2) phi(x, 0) + g1(x),
        Gamma^xi(x) = psi(x, 0) + g2(x)

    ``L_x`` (n, 1) and ``L_d`` (m, 1) are checked: ``A - L_x C`` and ``A_d - L_d q`` must be
    Hurwitz (see :func:`place_L_x`, :func:`place_L_d`).  Gamma^eta, Gamma^xi are vectorised
    callables of x.  Sign convention (obz)–(obxi): each injection is
    ``-Gamma (xi_hat(0) - xi(0))``.

    Parameters
    ----------
    system : MixedSystem
        The system the kernels were solved for (checked by its fingerprint).
    kernels : ObserverKernels
        The kernels of :func:`solve_observer_kernels`.
    L_x : array_like
        The X-observer gain, shape (n, 1), with A - L_x C Hurwitz.
    L_d : array_like
        The d-observer gain, shape (m, 1), with A_d - L_d q Hurwitz.

    Returns
    -------
    ObserverGains
        Gamma^z, Gamma^eta, Gamma^xi, L_x and L_d.
    """
    _check_kernels(_check_system(system), kernels)
    Lx = real_array("L_x", L_x, (system.n, 1))
    Ld = real_array("L_d", L_d, (system.m, 1))
    _require_hurwitz("L_x", system.A - Lx @ system.C, "A - L_x C")
    _require_hurwitz("L_d", system.Ad - Ld @ system.q, "A_d - L_d q")
    rp = system.eps1 / system.eps2
    g1, g2 = system.g1, system.g2

    def Gamma_eta(x):
        x = np.asarray(x, dtype=float)
        return rp * kernels.phi(x, np.zeros_like(x)) + g1(x)

    def Gamma_xi(x):
        x = np.asarray(x, dtype=float)
        return kernels.psi(x, np.zeros_like(x)) + g2(x)

    Gz = float(kernels.M(0.0) / system.eps2)
    return ObserverGains(Gamma_z=Gz, Gamma_eta=Gamma_eta, Gamma_xi=Gamma_xi, L_x=Lx, L_d=Ld)


def place_L_x(system: MixedSystem, poles: Sequence[complex]) -> np.ndarray:
    """L_x (n, 1) with eig(A - L_x C) = ``poles`` (obx), by duality: ``place(A.T, C.T).T``.

    Checks Assumption 2's observability (``system.require_observable()``: (A, C) and (A_d, q))
    and the poles (:func:`thermobeam.model.system.place_gain`: n finite, distinct, conjugate pairs,
    open left half-plane, so that A - L_x C is Hurwitz as Sec. IV requires).

    Parameters
    ----------
    system : MixedSystem
        The system (its A, C; A_d, q for the observability check).
    poles : sequence of complex
        The n poles of A - L_x C (named ``L_x_poles`` in errors).

    Returns
    -------
    numpy.ndarray
        L_x, shape (n, 1).
    """
    _check_system(system).require_observable()
    return place_gain("L_x_poles", system.A.T, system.C.T, poles).T


def place_L_d(system: MixedSystem, poles: Sequence[complex]) -> np.ndarray:
    """L_d (m, 1) with eig(A_d - L_d q) = ``poles`` (obd), after checking Assumption 1
    (``system.require_assumption1()``) and observability (``system.require_observable()``);
    the poles as for :func:`place_L_x` (A_d - L_d q Hurwitz, Sec. IV).

    Example: the paper's ``q = [1 1]``, ``A_d = [[0, pi], [-pi, 0]]`` and poles {-2, -3} give
    ``L_d = [3.1159, 1.8841]^T``, in closed form [(5 + pi - 6/pi)/2, (5 - pi + 6/pi)/2]^T
    (docs/theory/observer.md §5).

    Parameters
    ----------
    system : MixedSystem
        The system (its A_d, q; A, C for the observability check).
    poles : sequence of complex
        The m poles of A_d - L_d q (named ``L_d_poles`` in errors).

    Returns
    -------
    numpy.ndarray
        L_d, shape (m, 1).
    """
    _check_system(system).require_assumption1()
    system.require_observable()
    return place_gain("L_d_poles", system.Ad.T, system.q.T, poles).T


#: Defaults of :func:`design_observer` (docs/theory/observer.md §5: the paper gives none of them).
DEFAULT_L_Z_MARGIN = 5.0


def default_L_x_poles(n: int) -> np.ndarray:
    """-5, -6, ..., -(n + 4): the X-observer's poles when none are given, here and in a
    scenario's ``[design] L_x_poles`` (docs/choices.md): five times a unit-rate loop.

    Parameters
    ----------
    n : int
        The dimension of X.

    Returns
    -------
    numpy.ndarray
        The n poles, shape (n,).
    """
    return -5.0 - np.arange(n, dtype=float)


def default_L_d_poles(m: int) -> np.ndarray:
    """-2, -3, ..., -(m + 1): {-2, -3} for the paper's m = 2 disturbance model.

    Parameters
    ----------
    m : int
        The dimension of d.

    Returns
    -------
    numpy.ndarray
        The m poles, shape (m,).
    """
    return -2.0 - np.arange(m, dtype=float)


#: Options of :func:`design_observer` passed on to :func:`solve_observer_kernels`.
KERNEL_OPTIONS = ("method", "n_quad", "tol", "max_iter", "_diagonal")


@dataclass(frozen=True)
class ObserverDesign:
    """The observer of Sec. IV designed for one system (what :func:`design_observer` returns).

    ``kernels`` phi, psi, M (O1)–(O5) on ``nx`` Chebyshev intervals; ``gains`` Gamma^z,
    Gamma^eta(x), Gamma^xi(x) (O6), L_x (n, 1), L_d (m, 1); ``L_z`` the heat-boundary gain
    (eq:Lz, > c0); ``design_rate`` the slowest target rate of the error system,
    max(c0 - L_z, eig(A - L_x C), eig(A_d - L_d q)) (dimensionless, 1/time).
    """

    kernels: ObserverKernels
    gains: ObserverGains
    L_z: float
    nx: int
    design_rate: float

    @property
    def L_x(self) -> np.ndarray:
        """L_x (n, 1): eig(A - L_x C) are the L_x poles (obx)."""
        return self.gains.L_x

    @property
    def L_d(self) -> np.ndarray:
        """L_d (m, 1): eig(A_d - L_d q) are the L_d poles (obd)."""
        return self.gains.L_d

    @property
    def Gamma_z(self) -> float:
        """Gamma^z = M(0)/eps2 (Gamz)."""
        return float(self.gains.Gamma_z)


def design_observer(system: MixedSystem, L_z: float | None = None,
                    L_x_poles: Sequence[complex] | None = None,
                    L_d_poles: Sequence[complex] | None = None, nx: int = 24,
                    **options) -> ObserverDesign:
    """Kernels and gains of the observer (obz)–(obd) in one call: an :class:`ObserverDesign`.

    Defaults (documented design choices, docs/theory/observer.md §5): ``L_z = c0 + 5`` (the
    target Y~ decays at rate 5), ``L_x_poles`` = :func:`default_L_x_poles` (-5, -6, ...),
    ``L_d_poles`` = :func:`default_L_d_poles` (-2, -3, ...).  ``options`` (:data:`KERNEL_OPTIONS`)
    go to :func:`solve_observer_kernels`.

    Checked first, before any kernel is solved, each error naming its parameter: Assumption 1
    (A_d diagonalisable, spectrum on the imaginary axis: ``Ad``), Assumption 2's
    observability of (A, C) and (A_d, q), ``L_z > c0`` (eq:Lz), the poles of A - L_x C and
    A_d - L_d q (n resp. m finite, distinct, conjugate pairs, open left half-plane:
    ``L_x_poles``, ``L_d_poles``), ``nx`` an integer in 4..48 and the option names.

    Parameters
    ----------
    system : MixedSystem
        The system (gsz)–(gxd).
    L_z : float, optional
        The heat-boundary gain, > c0 (eq:Lz); None (default): c0 + 5.
    L_x_poles : sequence of complex, optional
        The n poles of A - L_x C; None (default): :func:`default_L_x_poles`.
    L_d_poles : sequence of complex, optional
        The m poles of A_d - L_d q; None (default): :func:`default_L_d_poles`.
    nx : int, default 24
        Chebyshev intervals of the kernel grid, 4..48.
    **options
        ``method``, ``n_quad``, ``tol``, ``max_iter``, ``_diagonal`` of
        :func:`solve_observer_kernels`.

    Returns
    -------
    ObserverDesign
        The kernels, the gains, L_z, nx and the design rate.
    """
    _check_system(system).require_assumption1()
    system.require_observable()
    L_z = _check_L_z(system, system.c0 + DEFAULT_L_Z_MARGIN if L_z is None else L_z)
    nx = integer("nx", nx, minimum=4, maximum=48)
    for name in options:
        if name not in KERNEL_OPTIONS:
            raise ParameterError(name, f"is not an option of the observer kernels (options: "
                                 f"{', '.join(KERNEL_OPTIONS)})")
    Lx = place_L_x(system, default_L_x_poles(system.n) if L_x_poles is None else L_x_poles)
    Ld = place_L_d(system, default_L_d_poles(system.m) if L_d_poles is None else L_d_poles)
    kernels = solve_observer_kernels(system, L_z, nx, **options)
    gains = observer_gains(system, kernels, Lx, Ld)
    rate = max(system.c0 - L_z, np.linalg.eigvals(system.A - Lx @ system.C).real.max(),
               np.linalg.eigvals(system.Ad - Ld @ system.q).real.max())
    return ObserverDesign(kernels, gains, float(L_z), int(nx), float(rate))


# --- target error system (Appendix G) -------------------------------------------------------------
@dataclass
class ObserverTarget:
    """Target error system (tgY)–(tgalbtb), Appendix G (docs/theory/observer.md §3)::

        eps1 alpha~_t = -alpha~_x + int_0^x S11 alpha~ + int_0^x S13 u~ + mu1 u~ + N1 X~
                        + N3 d~                                                     (tgal)
        eps2 beta~_t  =  beta~_x + int_0^x S21 alpha~ + c2 alpha~ + int_0^x S23 u~ + mu2 u~
                         + N2 X~ + N4 d~                                            (tgbt)
        beta~(1) = -q1 alpha~(1) + q0 Y~,   alpha~(0) = 0                           (tgalbtb)
        Y~' = Y_decay Y~ + Y_alpha1 alpha~(1) + int_0^1 G1 alpha~ + int_0^1 G3 u~
              + Y_X X~ + Y_d d~                                                     (tgY)

    with ``Y_decay = c0 - L_z``, ``Y_alpha1 = L_z q1/q0`` (corrected; printed ``L_z/q0``),
    ``Y_X = -int_0^1 M N2 / eps2``, ``Y_d = -int_0^1 M N4 / eps2``.  Callables: ``S11 .. S23`` on
    D, ``N1``, ``N2`` -> (..., n), ``N3``, ``N4`` -> (..., m), ``G1``, ``G3`` of x.
    """

    Y_decay: float
    Y_alpha1: float
    Y_X: np.ndarray
    Y_d: np.ndarray
    nodes: dict
    _grid: Any = field(repr=False, default=None)

    def _tri(self, name, x, y):
        return self._grid.evaluate(self.nodes[name], x, y, name)

    def _lin(self, name, x):
        return _line_eval(self._grid.line, self.nodes[name], x, name)

    def S11(self, x, y):
        """S11(x, y) on D (tgal).

        Parameters
        ----------
        x, y : array_like
            Points of D = {0 <= y <= x <= 1}, broadcast together (a point outside D raises
            ParameterError).

        Returns
        -------
        numpy.ndarray
            The values, of the broadcast shape of ``x`` and ``y``.
        """
        return self._tri("S11", x, y)

    def S13(self, x, y):
        """S13(x, y) on D (tgal).

        Parameters
        ----------
        x, y : array_like
            Points of D = {0 <= y <= x <= 1}, broadcast together (a point outside D raises
            ParameterError).

        Returns
        -------
        numpy.ndarray
            The values, of the broadcast shape of ``x`` and ``y``.
        """
        return self._tri("S13", x, y)

    def S21(self, x, y):
        """S21(x, y) on D (tgbt).

        Parameters
        ----------
        x, y : array_like
            Points of D = {0 <= y <= x <= 1}, broadcast together (a point outside D raises
            ParameterError).

        Returns
        -------
        numpy.ndarray
            The values, of the broadcast shape of ``x`` and ``y``.
        """
        return self._tri("S21", x, y)

    def S23(self, x, y):
        """S23(x, y) on D (tgbt).

        Parameters
        ----------
        x, y : array_like
            Points of D = {0 <= y <= x <= 1}, broadcast together (a point outside D raises
            ParameterError).

        Returns
        -------
        numpy.ndarray
            The values, of the broadcast shape of ``x`` and ``y``.
        """
        return self._tri("S23", x, y)

    def N1(self, x):
        """N1(x) on [0, 1] (tgal).

        Parameters
        ----------
        x : array_like
            Points of [0, 1] (a point outside raises ParameterError).

        Returns
        -------
        numpy.ndarray
            N1, shape ``x.shape + (n,)``.
        """
        return self._lin("N1", x)

    def N2(self, x):
        """N2(x) on [0, 1] (tgbt).

        Parameters
        ----------
        x : array_like
            Points of [0, 1] (a point outside raises ParameterError).

        Returns
        -------
        numpy.ndarray
            N2, shape ``x.shape + (n,)``.
        """
        return self._lin("N2", x)

    def N3(self, x):
        """N3(x) on [0, 1] (tgal).

        Parameters
        ----------
        x : array_like
            Points of [0, 1] (a point outside raises ParameterError).

        Returns
        -------
        numpy.ndarray
            N3, shape ``x.shape + (m,)``.
        """
        return self._lin("N3", x)

    def N4(self, x):
        """N4(x) on [0, 1] (tgbt).

        Parameters
        ----------
        x : array_like
            Points of [0, 1] (a point outside raises ParameterError).

        Returns
        -------
        numpy.ndarray
            N4, shape ``x.shape + (m,)``.
        """
        return self._lin("N4", x)

    def G1(self, x):
        """G1(x) on [0, 1] (tgY).

        Parameters
        ----------
        x : array_like
            Points of [0, 1] (a point outside raises ParameterError).

        Returns
        -------
        numpy.ndarray
            G1, the shape of ``x``.
        """
        return self._lin("G1", x)

    def G3(self, x):
        """G3(x) on [0, 1] (tgY).

        Parameters
        ----------
        x : array_like
            Points of [0, 1] (a point outside raises ParameterError).

        Returns
        -------
        numpy.ndarray
            G3, the shape of ``x``.
        """
        return self._lin("G3", x)


def observer_target(system: MixedSystem, kernels: ObserverKernels) -> ObserverTarget:
    """Appendix G: S11, S13, S21, S23, N1–N4, G1, G3 (as printed; derived in
    docs/theory/observer.md §3) and the constants of (tgY), on the kernels' collapsed Chebyshev
    grid::

        S21(x,y) = f21 - c2(y) psi(x,y) - int_y^x S21(z,y) psi(x,z) dz        (Volterra, solved)
        S23(x,y) = f23 - mu2(y) psi(x,y) - int_y^x S23(z,y) psi(x,z) dz
        S11(x,y) = f11 - r' c2(y) phi(x,y) - r' int_y^x S21(z,y) phi(x,z) dz
        S13(x,y) = f13 - r' mu2(y) phi(x,y) - r' int_y^x S23(z,y) phi(x,z) dz
        N2 = D2 - int_0^x psi(x,y) N2(y) dy,   N4 = G2 - int_0^x psi N4,
        N1 = D1 - r' int_0^x phi N2,           N3 = G1 - r' int_0^x phi N4,
        G1(x) = -(M c2)(x)/eps2 - (1/eps2) int_x^1 S21(y,x) M(y) dy,  G3 likewise with mu2, S23.

    Parameters
    ----------
    system : MixedSystem
        The system the kernels were solved for (checked by its fingerprint).
    kernels : ObserverKernels
        The kernels of :func:`solve_observer_kernels`.

    Returns
    -------
    ObserverTarget
        The coefficients (callables on the kernels' grid) and the constants of (tgY).
    """
    _check_kernels(_check_system(system), kernels)
    sy, g = system, kernels._grid
    N, rp, e2 = g.N, sy.eps1 / sy.eps2, sy.eps2
    X, Y = g.X, g.Y
    lw, xb, z = g.volterra_points()
    Vpsi, Vphi = g.volterra(kernels.psi, lw, xb, z), g.volterra(kernels.phi, lw, xb, z)
    psiN, phiN = kernels.psi_nodes.ravel(), kernels.phi_nodes.ravel()
    lu = scipy.linalg.lu_factor(np.eye(g.P) + Vpsi)
    S21 = scipy.linalg.lu_solve(lu, sy.f21(X, Y) - sy.c2(Y) * psiN)
    S23 = scipy.linalg.lu_solve(lu, sy.f23(X, Y) - sy.mu2(Y) * psiN)
    S11 = sy.f11(X, Y) - rp * sy.c2(Y) * phiN - rp * Vphi @ S21
    S13 = sy.f13(X, Y) - rp * sy.mu2(Y) * phiN - rp * Vphi @ S23
    # Line Volterra operators int_0^x k(x, y) v(y) dy on the line nodes.
    x = g.line.t
    yq = x[:, None] * g.tau[None, :]
    E = g.line.matrix(yq)  # (N+1, nq, N+1)
    xq = np.broadcast_to(x[:, None], yq.shape)
    W = (x[:, None] * g.wq[None, :])

    def line_op(kernel):
        return np.einsum("iq,iqj->ij", W * kernel(xq, yq), E)

    Lpsi, Lphi = line_op(kernels.psi), line_op(kernels.phi)
    lu1 = scipy.linalg.lu_factor(np.eye(N + 1) + Lpsi)
    N2 = scipy.linalg.lu_solve(lu1, sy.D2(x))
    N4 = scipy.linalg.lu_solve(lu1, sy.G2(x))
    N1 = sy.D1(x) - rp * Lphi @ N2
    N3 = sy.G1(x) - rp * Lphi @ N4
    # G1, G3: int_x^1 S(y, x) M(y) dy at the line nodes.
    h = (1.0 - x)[:, None]
    yy = x[:, None] + h * g.tau[None, :]
    xx = np.broadcast_to(x[:, None], yy.shape)
    Mx = kernels.M(x)
    tri = {"S11": S11, "S13": S13, "S21": S21, "S23": S23}
    tri = {k: v.reshape(N + 1, N + 1) for k, v in tri.items()}
    Sy21 = g.evaluate(tri["S21"], yy, xx, "S21")
    Sy23 = g.evaluate(tri["S23"], yy, xx, "S23")
    Myy = kernels.M(yy)
    G1 = -(Mx * sy.c2(x)) / e2 - (h[:, 0] * ((Sy21 * Myy) @ g.wq)) / e2
    G3 = -(Mx * sy.mu2(x)) / e2 - (h[:, 0] * ((Sy23 * Myy) @ g.wq)) / e2
    # Constants of (tgY): Gauss on [0, 1] with the line interpolant.
    Eg = g.line.matrix(g.tau)
    Mg = kernels.M(g.tau)
    Y_X = -(g.wq * Mg) @ (Eg @ N2) / e2
    Y_d = -(g.wq * Mg) @ (Eg @ N4) / e2
    nodes = dict(tri, N1=N1, N2=N2, N3=N3, N4=N4, G1=G1, G3=G3)
    return ObserverTarget(Y_decay=sy.c0 - kernels.L_z, Y_alpha1=kernels.L_z * sy.q1 / sy.q0,
                          Y_X=np.asarray(Y_X), Y_d=np.asarray(Y_d), nodes=nodes, _grid=g)
