"""Spatial grids, differentiation and quadrature on [0, 1]: the one place where they live.

Every piece of thermobeam that differentiates or integrates a field in x (the plant's
semi-discrete operator, the control laws, the physical reconstruction, the energy) uses the
matrices of one :class:`Grid`, so that a law evaluated on the simulator's state sees exactly the
discrete operators the simulator integrates.

Two families are provided:

``chebyshev``
    Chebyshev–Lobatto collocation, nodes ``x_j = (1 - cos(pi j / N)) / 2``. Differentiation by the
    collocation matrix, ``int_0^1`` by Clenshaw–Curtis weights and the Volterra integral
    ``int_0^{x_i} v(y) dy`` by exact integration of the degree-N interpolant. Spectrally accurate
    (exponential convergence) for smooth fields.
``upwind``
    Uniform nodes ``x_j = j / N``; first-order one-sided (upwind) differences for the transport
    terms, second-order central differences for the heat equation, trapezoidal quadrature.
    First order overall, monotone and robust for rough data.  Its difference matrices are
    ``scipy.sparse`` CSR arrays (three diagonals; ``nx`` up to 20000), its Volterra matrix ``Q``
    (the cumulative trapezoid, lower triangular, (N+1)^2) is formed only on request
    (memory-guarded): :meth:`Grid.cumulative` applies it in O(N), and a smooth Volterra kernel
    is applied through its separable form (:meth:`Grid.separable`).

A grid provides, for the ``N + 1`` nodes:

* ``D_left``  derivative for a field transported towards x = 0 (xi: information from the right),
* ``D_right`` derivative for a field transported towards x = 1 (eta: information from the left),
* ``D``       a centred derivative for post-processing (equal to the above for Chebyshev),
* ``D2``      second derivative (heat equation),
* ``w``       weights of ``int_0^1 v dx ~ w @ v``,
* ``Q``       Volterra matrix: ``(Q @ v)[i] ~ int_0^{x_i} v(y) dy``.

A Volterra operator with kernel f(x, y) is ``(Q * f(x_i, y_j)) @ v``; see :meth:`Grid.volterra`.
On the upwind grid, with the kernel factored on the nodes as ``f(x_i, y_j) = sum_r a_r(x_i)
b_r(y_j)`` (:class:`SeparableKernels`), the same sum is ``sum_r a_r * cumulative(b_r * v)``:
O(r N) work and memory instead of (N+1)^2.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from functools import lru_cache

import numpy as np
import scipy.sparse as sp
from numpy.polynomial import chebyshev as npcheb

from thermobeam._core.gridops import chebyshev_lobatto, cumulative_trapezoid
from thermobeam._core.readonly import readonly
from thermobeam._core.resources import grid_volterra_bytes, require_memory
from thermobeam.errors import ParameterError


class GridKind(str, Enum):  # noqa: UP042 (a StrEnum would change str() of its members)
    """Available spatial discretisations."""

    CHEBYSHEV = "chebyshev"
    UPWIND = "upwind"


@dataclass(frozen=True)
class SeparableKernels:
    """Kernels f_k sharing one set of y-factors: ``f_k(x_i, y_j) = sum_r a[k][i, r] b[j, r]``
    on the grid nodes (:meth:`Grid.separable`); ``error`` is the largest sampled deviation
    relative to ``max |f|``."""

    a: tuple[np.ndarray, ...]
    b: np.ndarray
    error: float

    def __post_init__(self) -> None:
        readonly((self.a, self.b))  # cached per grid and shared by every operator built on it

    @property
    def rank(self) -> int:
        return self.b.shape[1]


@dataclass(frozen=True)
class Grid:
    """Nodes, derivative and quadrature matrices of one spatial discretisation of [0, 1].

    Chebyshev: dense ndarrays.  Upwind: ``D_left``, ``D_right``, ``D``, ``D2`` are
    ``scipy.sparse.csr_array`` (``D @ v`` and ``D[rows] @ v`` work on ndarrays as before);
    ``Q`` is built on first access (memory-guarded).
    """

    kind: GridKind
    N: int
    x: np.ndarray
    D_left: np.ndarray | sp.csr_array
    D_right: np.ndarray | sp.csr_array
    D: np.ndarray | sp.csr_array
    D2: np.ndarray | sp.csr_array
    w: np.ndarray
    _Q: np.ndarray | None = field(default=None, repr=False)
    order: float = field(default=np.inf)
    # Quadrature points, weights and interpolation tensors of the mapped rules, which depend
    # only on the grid (not on the kernel): built once per (end, nq, graded); and the dense Q
    # and separable kernels of the upwind grid, built on request.
    _rules: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # One grid serves the plant, its observer and every law built on it: its arrays, and
        # everything cached in _rules, are read-only.
        readonly((self.x, self.D_left, self.D_right, self.D, self.D2, self.w, self._Q))

    @property
    def n_nodes(self) -> int:
        return self.N + 1

    @property
    def h(self) -> float:
        """Node spacing of the upwind grid (1/N)."""
        return 1.0 / self.N

    @property
    def Q(self) -> np.ndarray:
        """Volterra matrix ``(Q @ v)[i] ~ int_0^{x_i} v dy`` (dense; upwind: built now)."""
        if self._Q is not None:
            return self._Q
        if "Q" not in self._rules:
            n = self.n_nodes
            require_memory(f"the dense Volterra matrix of the upwind grid ({n} x {n})",
                           2.0 * 8 * n * n)
            self._rules["Q"] = readonly(self._trapezoid_rows(np.arange(n)))
        return self._rules["Q"]

    def volterra(self, f) -> np.ndarray:
        """Matrix of ``v -> int_0^{x_i} f(x_i, y) v(y) dy`` evaluated on the nodes.

        ``f`` is a vectorised callable of (x, y); it is evaluated on the whole square, as the
        paper's f_ij are C^1 on [0, 1]^2, so the Chebyshev product rule stays spectral.

        Parameters
        ----------
        f : callable
            The kernel ``f(x, y)``, vectorised over arrays of x and y (a scalar result is
            broadcast).

        Returns
        -------
        numpy.ndarray
            The (N+1, N+1) matrix ``Q * f(x_i, y_j)`` (memory-guarded).
        """
        self.require_square("grid.volterra")
        X, Y = np.meshgrid(self.x, self.x, indexing="ij")
        F = np.broadcast_to(np.asarray(f(X, Y), dtype=float), X.shape)
        return self.Q * F

    def volterra_lower(self, f, nq: int | None = None, rows=None) -> np.ndarray:
        """Matrix of ``v -> int_0^{x_i} f(x_i, y) v(y) dy`` using f only on 0 <= y <= x.

        For kernels that live on the triangle (the backstepping kernels k, l): upwind uses the
        lower-triangular trapezoid rows; Chebyshev maps ``nq`` (default N + 1) Gauss–Legendre
        points onto each [0, x_i] through y = x_i (1 - t^2), which clusters them at the diagonal
        where the kernels behave like (x - y)^{3/2} (docs/theory/controller_kernels.md §6), and
        interpolates v there with the collocation polynomial.

        Parameters
        ----------
        f : callable
            The kernel ``f(x, y)``, vectorised; evaluated on 0 <= y <= x only.
        nq : int, optional
            Number of Gauss–Legendre points per row (Chebyshev only); default N + 1.
        rows : array_like of int, optional
            Only these rows i (indices of the nodes x_i); None: every row.

        Returns
        -------
        numpy.ndarray
            The (N+1, N+1) matrix acting on nodal values (its ``rows`` if given).
        """
        if self.kind is GridKind.UPWIND:
            X, Y = self._node_pairs("grid.volterra_lower", rows)
            F = np.where(Y <= X, np.asarray(f(X, np.minimum(Y, X)), dtype=float), 0.0)
            return (self.Q if rows is None else self._trapezoid_rows(rows)) * F
        return self._mapped_rule(f, 0.0, nq, graded=True, rows=rows)

    def split_integral(self, f, nq: int | None = None, rows=None) -> np.ndarray:
        """Matrix of ``v -> int_0^1 f(x_i, y) v(y) dy`` for f with a kink on y = x.

        The integral is split at y = x_i so that each part sees a smooth integrand (the heat
        kernel p has a jump of p_y across the diagonal); upwind uses the trapezoid rule, whose
        nodes fall on the kink.

        Parameters
        ----------
        f : callable
            The kernel ``f(x, y)`` on [0, 1]^2, vectorised.
        nq : int, optional
            Number of Gauss–Legendre points on each part of each row (Chebyshev only);
            default N + 1.
        rows : array_like of int, optional
            Only these rows i (indices of the nodes x_i); None: every row.

        Returns
        -------
        numpy.ndarray
            The (N+1, N+1) matrix acting on nodal values (its ``rows`` if given).
        """
        if self.kind is GridKind.UPWIND:
            X, Y = self._node_pairs("grid.split_integral", rows)
            return np.asarray(f(X, Y), dtype=float) * self.w[None, :]
        return (self._mapped_rule(f, 0.0, nq, rows=rows)
                + self._mapped_rule(f, 1.0, nq, rows=rows))

    def require_square(self, what: str) -> None:
        """Refuse (ResourceError, naming ``what``) a kernel matrix on the square of this grid's
        nodes that would not fit in the available memory.

        Parameters
        ----------
        what : str
            What needs the matrix, for the error.
        """
        n = self.n_nodes
        require_memory(f"{what} ({n} x {n} kernel matrix)", grid_volterra_bytes(self.N))

    @staticmethod
    def _rows(a: np.ndarray, rows) -> np.ndarray:
        """``a`` (first axis: the nodes) at the node indices ``rows``; None: all of it."""
        return a if rows is None else a[np.asarray(rows, dtype=int)]

    def _node_pairs(self, what: str, rows) -> tuple[np.ndarray, np.ndarray]:
        """(x_i, x_j) for the rows i (all: memory-guarded) and every node j."""
        if rows is None:
            self.require_square(what)
            return np.meshgrid(self.x, self.x, indexing="ij")
        xi = self.x[np.asarray(rows, dtype=int)]
        return np.meshgrid(xi, self.x, indexing="ij")

    def _trapezoid_rows(self, rows) -> np.ndarray:
        """The rows ``rows`` of the upwind grid's :attr:`Q` (the cumulative trapezoid), built
        without the square matrix (all rows: Q itself)."""
        i = np.arange(self.n_nodes)[np.asarray(rows, dtype=int)]
        j = np.arange(self.n_nodes)[None, :]
        h = self.h
        Q = np.where(j < i[:, None], h, 0.0)
        Q[:, 0] = h / 2
        Q[j == i[:, None]] = h / 2
        Q[i == 0, 0] = 0.0
        return Q

    def _mapped_rule(self, f, end: float, nq: int | None, graded: bool = False,
                     rows=None) -> np.ndarray:
        """Rows i (all, or ``rows``): Gauss–Legendre on [0, x_i] (end = 0) or [x_i, 1]
        (end = 1), interpolated.

        ``graded`` (end = 0 only): y = x_i (1 - t^2), t in [0, 1], dy = 2 x_i t dt.
        """
        nq = nq or self.N + 1
        key = (end, nq, graded)
        if key not in self._rules:
            if (self.kind is GridKind.CHEBYSHEV and 8 * self.n_nodes**2 * nq <= SHARED_RULE_BYTES
                    and np.array_equal(self.x, chebyshev_lobatto(self.N))):
                self._rules[key] = _shared_mapped_points(self.N, end, nq, graded)
            else:
                self._rules[key] = readonly(_mapped_points(self.x, end, nq, graded))
        Y, W, P = (self._rows(a, rows) for a in self._rules[key])
        X = np.broadcast_to(self._rows(self.x, rows)[:, None], Y.shape)
        F = np.asarray(f(X, Y), dtype=float) * W  # (rows, nq)
        return np.einsum("iq,iqj->ij", F, P)

    def integral(self, v: np.ndarray) -> np.ndarray:
        """``int_0^1 v dx`` along the last axis.

        Parameters
        ----------
        v : numpy.ndarray
            Nodal values, (..., N+1).

        Returns
        -------
        numpy.ndarray
            The integrals, (...), with the grid weights ``w``.
        """
        return v @ self.w

    def cumulative(self, v: np.ndarray, axis: int = -1) -> np.ndarray:
        """``int_0^{x_i} v dy`` along ``axis`` (default: the last): ``Q @ v``.

        Upwind: the cumulative trapezoid itself, O(N).

        Parameters
        ----------
        v : numpy.ndarray
            Nodal values, N+1 along ``axis``.
        axis : int
            The axis of the nodes.

        Returns
        -------
        numpy.ndarray
            The cumulative integrals at every node, the shape of ``v``.
        """
        if self.kind is GridKind.UPWIND:
            return cumulative_trapezoid(v, self.h, axis)
        if axis in (-1, np.ndim(v) - 1):
            return v @ self.Q.T
        return np.moveaxis(np.moveaxis(v, axis, -1) @ self.Q.T, -1, axis)

    def interpolate(self, v: np.ndarray, xq: np.ndarray) -> np.ndarray:
        """Evaluate the grid function ``v`` (last axis = nodes) at points ``xq``.

        Chebyshev: barycentric interpolation of the collocation polynomial; upwind: linear.

        Parameters
        ----------
        v : numpy.ndarray
            Nodal values, (..., N+1).
        xq : numpy.ndarray
            The points in [0, 1] to evaluate at.

        Returns
        -------
        numpy.ndarray
            The values at ``xq``, the leading axes of ``v`` kept.
        """
        xq = np.asarray(xq, dtype=float)
        if self.kind is GridKind.UPWIND:
            v2 = np.atleast_2d(v)
            out = np.stack([np.interp(xq, self.x, row) for row in v2.reshape(-1, self.n_nodes)])
            return out.reshape(v.shape[:-1] + xq.shape)
        return v @ _barycentric_matrix(self.x, xq).T

    def separable(self, kernels, tol: float = 1e-14, max_rank: int | None = None
                  ) -> SeparableKernels | None:
        """The kernels (callables of (x, y)) factored on the nodes with shared y-factors.

        By adaptive cross approximation of the stacked matrix ``[f_k(x_i, y_j)]_{(k, i), j}``
        (a few of its rows and columns are evaluated, never the whole square), or None if
        that takes more than ``max_rank`` terms (default min(40, (N+1)/4): beyond that the
        factors cost as much as the matrix) or a sampled check misses by more than ``1e3 tol``
        (relative to max |f|): then the caller forms the matrices densely.

        Cached per grid and kernel objects (the plant and its observer share them).

        Parameters
        ----------
        kernels : iterable of callable
            The kernels ``f_k(x, y)``, vectorised.
        tol : float
            Relative pivot tolerance of the cross approximation (relative to max |f|).
        max_rank : int, optional
            The most terms allowed; default ``min(40, max(2, (N+1) // 4))``.

        Returns
        -------
        SeparableKernels or None
            The factors ``a`` (one (N+1, r) per kernel) and ``b`` (N+1, r), or None.
        """
        if max_rank is None:
            max_rank = min(40, max(2, self.n_nodes // 4))
        kernels = tuple(kernels)
        key = ("separable", tuple(id(k) for k in kernels), tol, max_rank)
        hit = self._rules.get(key)
        if hit is None or any(a is not b for a, b in zip(hit[0], kernels, strict=True)):
            hit = (kernels, _cross_approximation(kernels, self.x, tol, max_rank))
            self._rules[key] = hit
        return hit[1]


def _cross_approximation(kernels, x: np.ndarray, tol: float, max_rank: int):
    """Adaptive cross approximation with partial pivoting (Bebendorf 2000) of the stacked
    kernel matrix, stopped when the next pivot is below ``tol max|f|``, then checked on a few
    random full rows and columns."""
    n, K = x.size, len(kernels)

    def row(I: int) -> np.ndarray:
        k, i = divmod(I, n)
        return np.broadcast_to(np.asarray(kernels[k](np.full(n, x[i]), x), dtype=float),
                               (n,)).copy()

    def col(j: int) -> np.ndarray:
        return np.concatenate([np.broadcast_to(np.asarray(f(x, np.full(n, x[j])), dtype=float),
                                               (n,)) for f in kernels])

    rng = np.random.default_rng(12345)
    U: list[np.ndarray] = []
    V: list[np.ndarray] = []
    used = np.zeros(K * n, dtype=bool)
    scale = 0.0
    resolved = 0
    I = n // 2
    while True:
        raw = row(I)
        if not np.all(np.isfinite(raw)):
            return None
        scale = max(scale, float(np.abs(raw).max()))
        r = raw - sum(u[I] * v for u, v in zip(U, V, strict=True))
        used[I] = True
        j = int(np.argmax(np.abs(r)))
        if abs(r[j]) <= tol * scale:
            # This row is reproduced already: try a few random others before stopping.
            resolved += 1
            free = np.flatnonzero(~used)
            if resolved >= 3 or free.size == 0:
                break
            I = int(rng.choice(free))
            continue
        if len(U) == max_rank:
            return None
        resolved = 0
        v = r / r[j]
        c = col(j)
        scale = max(scale, float(np.abs(c).max()))
        U.append(c - sum(vv[j] * u for u, vv in zip(U, V, strict=True)))
        V.append(v)
        masked = np.where(used, -1.0, np.abs(U[-1]))
        I = int(np.argmax(masked))
        if masked[I] < 0:
            break
    if scale == 0.0:
        return SeparableKernels(tuple(np.zeros((n, 0)) for _ in kernels), np.zeros((n, 0)), 0.0)
    Um = np.array(U).T if U else np.zeros((K * n, 0))
    Vm = np.array(V).T if V else np.zeros((n, 0))
    err = 0.0
    for I in rng.choice(K * n, size=min(8, K * n), replace=False):
        err = max(err, float(np.abs(row(int(I)) - Um[I] @ Vm.T).max()))
    for j in rng.choice(n, size=min(8, n), replace=False):
        err = max(err, float(np.abs(col(int(j)) - Um @ Vm[j]).max()))
    err /= scale
    if not err <= 1e3 * tol:
        return None
    return SeparableKernels(tuple(Um[k * n:(k + 1) * n] for k in range(K)), Vm, err)


#: Mapped rules (points, weights and interpolation tensor, 8 (N+1)^2 nq bytes) up to this size
#: are shared by every Chebyshev grid with the same N, so that a plant at a new operating point
#: reuses them; larger ones live with their grid only (at most 4 shared: under 200 MiB).
SHARED_RULE_BYTES = 48 * 2**20


@lru_cache(maxsize=4)
def _shared_mapped_points(N: int, end: float, nq: int, graded: bool):
    return readonly(_mapped_points(chebyshev_lobatto(N), end, nq, graded))


def _mapped_points(x: np.ndarray, end: float, nq: int, graded: bool):
    """Gauss–Legendre points Y and weights W of each row's interval, and the tensor P that
    interpolates nodal values (nodes x) at Y."""
    g, wg = np.polynomial.legendre.leggauss(nq)
    if graded:
        t, wt = (g + 1.0) / 2.0, wg / 2.0
        xb = x[:, None]
        Y = xb * (1.0 - t[None, :] ** 2)
        W = xb * 2.0 * t[None, :] * wt[None, :]
    else:
        a = np.where(end == 0.0, 0.0, x)[:, None]
        b = np.where(end == 0.0, x, 1.0)[:, None]
        Y = a + (b - a) * (g[None, :] + 1.0) / 2.0  # (N+1, nq)
        W = (b - a) / 2.0 * wg[None, :]
    P = _barycentric_matrix(x, Y.ravel()).reshape(x.size, nq, x.size)
    return Y, W, P


#: Points per block of :func:`_barycentric_matrix`: its temporaries stay small and are reused,
#: so a first call (whose time is mostly first touches of fresh memory) touches the result only.
BARYCENTRIC_BLOCK = 2048


def _barycentric_matrix(nodes: np.ndarray, xq: np.ndarray) -> np.ndarray:
    """Interpolation matrix from Chebyshev–Lobatto values at ``nodes`` to points ``xq``."""
    N = nodes.size - 1
    lam = np.ones(N + 1)
    lam[0] = lam[-1] = 0.5
    lam *= (-1.0) ** np.arange(N + 1)
    xq = np.atleast_1d(xq).ravel()
    M = np.empty((xq.size, N + 1))
    for a in range(0, xq.size, BARYCENTRIC_BLOCK):
        diff = np.subtract.outer(xq[a:a + BARYCENTRIC_BLOCK], nodes)
        block = M[a:a + BARYCENTRIC_BLOCK]
        with np.errstate(divide="ignore", invalid="ignore"):
            np.divide(lam[None, :], diff, out=block)
            block /= block.sum(axis=1, keepdims=True)  # every row: the exact ones are reset
        exact = np.abs(diff) <= 1e-15
        rows_exact = exact.any(axis=1)
        block[rows_exact] = exact[rows_exact]
    return M


def _chebyshev(N: int) -> Grid:
    j = np.arange(N + 1)
    t = -np.cos(np.pi * j / N)  # ascending on [-1, 1], for the differentiation matrix
    x = chebyshev_lobatto(N)  # = (t + 1) / 2
    # Collocation differentiation (Trefethen, Spectral Methods in MATLAB, cheb.m), negative-sum
    # diagonal for accuracy; d/dx = 2 d/dt on [0, 1].
    c = np.ones(N + 1)
    c[0] = c[-1] = 2.0
    c *= (-1.0) ** j
    T = np.tile(t, (N + 1, 1)).T
    dT = T - T.T
    Dt = np.outer(c, 1.0 / c) / (dT + np.eye(N + 1))
    Dt -= np.diag(Dt.sum(axis=1))
    D = 2.0 * Dt
    # Values -> Chebyshev coefficients (Vandermonde of well-conditioned Chebyshev points).
    V = npcheb.chebvander(t, N)
    Cmat = np.linalg.solve(V, np.eye(N + 1))
    # Volterra matrix: integrate each cardinal polynomial from t = -1, evaluate at the nodes.
    Cint = npcheb.chebint(Cmat, m=1, lbnd=-1.0, axis=0)
    Q = 0.5 * npcheb.chebvander(t, N + 1) @ Cint
    w = Q[-1].copy()  # Clenshaw–Curtis weights on [0, 1]
    return Grid(GridKind.CHEBYSHEV, N, x, D, D, D, D @ D, w, Q, np.inf)


def _upwind(N: int) -> Grid:
    h = 1.0 / N
    x = np.linspace(0.0, 1.0, N + 1)
    n = N + 1
    i = np.arange(n)

    def csr(rows, cols, vals) -> sp.csr_array:
        return sp.csr_array((np.asarray(vals, dtype=float), (rows, cols)), shape=(n, n))

    inner = i[1:-1]
    # Forward difference (for xi, which moves towards x = 0); last row backward, unused by the
    # plant because xi(1) is set by its boundary condition.
    D_left = csr(np.r_[i[:-1], i[:-1], N, N], np.r_[i[:-1], i[1:], N - 1, N],
                 np.r_[np.full(N, -1.0 / h), np.full(N, 1.0 / h), -1.0 / h, 1.0 / h])
    # Backward difference (for eta, which moves towards x = 1); first row forward, unused.
    D_right = csr(np.r_[0, 0, i[1:], i[1:]], np.r_[0, 1, i[1:], i[:-1]],
                  np.r_[-1.0 / h, 1.0 / h, np.full(N, 1.0 / h), np.full(N, -1.0 / h)])
    c = 1.0 / (2 * h)
    Dc = csr(np.r_[inner, inner, 0, 0, 0, N, N, N],
             np.r_[inner + 1, inner - 1, 0, 1, 2, N - 2, N - 1, N],
             np.r_[np.full(N - 1, c), np.full(N - 1, -c), -3.0 * c, 4.0 * c, -1.0 * c,
                   1.0 * c, -4.0 * c, 3.0 * c])
    # Second differences; the boundary rows copy their neighbours (unused by the plant).
    rows = np.r_[inner, 0, N]
    center = np.r_[inner, 1, N - 1]
    D2 = csr(np.r_[rows, rows, rows], np.r_[center - 1, center, center + 1],
             np.r_[np.full(N + 1, 1.0 / h**2), np.full(N + 1, -2.0 / h**2),
                   np.full(N + 1, 1.0 / h**2)])
    w = np.full(n, h)
    w[0] = w[-1] = h / 2
    return Grid(GridKind.UPWIND, N, x, D_left, D_right, Dc, D2, w, None, 1.0)


def make_grid(kind: str | GridKind, nx: int) -> Grid:
    """Build the grid ``kind`` ('chebyshev' or 'upwind') with ``nx`` intervals (nx + 1 nodes).

    Parameters
    ----------
    kind
        ``"chebyshev"`` (Chebyshev–Lobatto collocation) or ``"upwind"`` (uniform).
    nx
        Intervals of [0, 1].

    Returns
    -------
    Grid
        Its nodes, differentiation and quadrature.
    """
    try:
        kind = GridKind(kind)
    except ValueError:
        raise ParameterError(
            "discretisation", f"must be one of {[k.value for k in GridKind]}", kind
        ) from None
    if not isinstance(nx, (int, np.integer)) or isinstance(nx, bool):
        raise ParameterError("nx", "must be an integer", nx)
    nx = int(nx)
    if kind is GridKind.CHEBYSHEV:
        if not 4 <= nx <= 400:
            raise ParameterError(
                "nx", "Chebyshev collocation needs 4 <= nx <= 400 (rounding grows like nx^2)", nx
            )
        # ~12 dense (nx+1)^2 arrays at the peak (collocation, Vandermonde, its inverse, Q).
        require_memory(f"the Chebyshev grid with nx = {nx}", 12.0 * 8 * (nx + 1) ** 2)
        return _chebyshev(nx)
    if not 4 <= nx <= 20000:
        raise ParameterError("nx", "upwind grid needs 4 <= nx <= 20000", nx)
    return _upwind(nx)
