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
    First order overall, monotone and robust for rough data.

A grid provides, for the ``N + 1`` nodes:

* ``D_left``  derivative for a field transported towards x = 0 (xi: information from the right),
* ``D_right`` derivative for a field transported towards x = 1 (eta: information from the left),
* ``D``       a centred derivative for post-processing (equal to the above for Chebyshev),
* ``D2``      second derivative (heat equation),
* ``w``       weights of ``int_0^1 v dx ~ w @ v``,
* ``Q``       Volterra matrix: ``(Q @ v)[i] ~ int_0^{x_i} v(y) dy``.

A Volterra operator with kernel f(x, y) is ``(Q * f(x_i, y_j)) @ v``; see :meth:`Grid.volterra`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from numpy.polynomial import chebyshev as npcheb

from .errors import ParameterError


class GridKind(str, Enum):
    """Available spatial discretisations."""

    CHEBYSHEV = "chebyshev"
    UPWIND = "upwind"


@dataclass(frozen=True)
class Grid:
    """Nodes, derivative and quadrature matrices of one spatial discretisation of [0, 1]."""

    kind: GridKind
    N: int
    x: np.ndarray
    D_left: np.ndarray
    D_right: np.ndarray
    D: np.ndarray
    D2: np.ndarray
    w: np.ndarray
    Q: np.ndarray
    order: float = field(default=np.inf)
    # Quadrature points, weights and interpolation tensors of the mapped rules, which depend
    # only on the grid (not on the kernel): built once per (end, nq, graded).
    _rules: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def n_nodes(self) -> int:
        return self.N + 1

    def volterra(self, f) -> np.ndarray:
        """Matrix of ``v -> int_0^{x_i} f(x_i, y) v(y) dy`` evaluated on the nodes.

        ``f`` is a vectorised callable of (x, y); it is evaluated on the whole square, as the
        paper's f_ij are C^1 on [0, 1]^2, so the Chebyshev product rule stays spectral.
        """
        X, Y = np.meshgrid(self.x, self.x, indexing="ij")
        F = np.broadcast_to(np.asarray(f(X, Y), dtype=float), X.shape)
        return self.Q * F

    def volterra_lower(self, f, nq: int | None = None) -> np.ndarray:
        """Matrix of ``v -> int_0^{x_i} f(x_i, y) v(y) dy`` using f only on 0 <= y <= x.

        For kernels that live on the triangle (the backstepping kernels k, l): upwind uses the
        lower-triangular trapezoid rows; Chebyshev maps ``nq`` (default N + 1) Gauss–Legendre
        points onto each [0, x_i] through y = x_i (1 - t^2), which clusters them at the diagonal
        where the kernels behave like (x - y)^{3/2} (control-audit §1.5), and interpolates v
        there with the collocation polynomial.
        """
        if self.kind is GridKind.UPWIND:
            X, Y = np.meshgrid(self.x, self.x, indexing="ij")
            F = np.where(Y <= X, np.asarray(f(X, np.minimum(Y, X)), dtype=float), 0.0)
            return self.Q * F
        return self._mapped_rule(f, 0.0, nq, graded=True)

    def split_integral(self, f, nq: int | None = None) -> np.ndarray:
        """Matrix of ``v -> int_0^1 f(x_i, y) v(y) dy`` for f with a kink on y = x.

        The integral is split at y = x_i so that each part sees a smooth integrand (the heat
        kernel p has a jump of p_y across the diagonal); upwind uses the trapezoid rule, whose
        nodes fall on the kink.
        """
        if self.kind is GridKind.UPWIND:
            X, Y = np.meshgrid(self.x, self.x, indexing="ij")
            return np.asarray(f(X, Y), dtype=float) * self.w[None, :]
        return self._mapped_rule(f, 0.0, nq) + self._mapped_rule(f, 1.0, nq)

    def _mapped_rule(self, f, end: float, nq: int | None, graded: bool = False) -> np.ndarray:
        """Rows i: Gauss–Legendre on [0, x_i] (end = 0) or [x_i, 1] (end = 1), interpolated.

        ``graded`` (end = 0 only): y = x_i (1 - t^2), t in [0, 1], dy = 2 x_i t dt.
        """
        nq = nq or self.N + 1
        key = (end, nq, graded)
        if key not in self._rules:
            self._rules[key] = self._mapped_points(end, nq, graded)
        Y, W, P = self._rules[key]
        X = np.broadcast_to(self.x[:, None], Y.shape)
        F = np.asarray(f(X, Y), dtype=float) * W  # (N+1, nq)
        return np.einsum("iq,iqj->ij", F, P)

    def _mapped_points(self, end: float, nq: int, graded: bool):
        g, wg = np.polynomial.legendre.leggauss(nq)
        if graded:
            t, wt = (g + 1.0) / 2.0, wg / 2.0
            xb = self.x[:, None]
            Y = xb * (1.0 - t[None, :] ** 2)
            W = xb * 2.0 * t[None, :] * wt[None, :]
        else:
            a = np.where(end == 0.0, 0.0, self.x)[:, None]
            b = np.where(end == 0.0, self.x, 1.0)[:, None]
            Y = a + (b - a) * (g[None, :] + 1.0) / 2.0  # (N+1, nq)
            W = (b - a) / 2.0 * wg[None, :]
        P = _barycentric_matrix(self.x, Y.ravel()).reshape(self.n_nodes, nq, self.n_nodes)
        return Y, W, P

    def integral(self, v: np.ndarray) -> np.ndarray:
        """``int_0^1 v dx`` along the last axis."""
        return v @ self.w

    def cumulative(self, v: np.ndarray) -> np.ndarray:
        """``int_0^{x_i} v dy`` along the last axis."""
        return v @ self.Q.T

    def interpolate(self, v: np.ndarray, xq: np.ndarray) -> np.ndarray:
        """Evaluate the grid function ``v`` (last axis = nodes) at points ``xq``.

        Chebyshev: barycentric interpolation of the collocation polynomial; upwind: linear.
        """
        xq = np.asarray(xq, dtype=float)
        if self.kind is GridKind.UPWIND:
            v2 = np.atleast_2d(v)
            out = np.stack([np.interp(xq, self.x, row) for row in v2.reshape(-1, self.n_nodes)])
            return out.reshape(v.shape[:-1] + xq.shape)
        return v @ _barycentric_matrix(self.x, xq).T


def _barycentric_matrix(nodes: np.ndarray, xq: np.ndarray) -> np.ndarray:
    """Interpolation matrix from Chebyshev–Lobatto values at ``nodes`` to points ``xq``."""
    N = nodes.size - 1
    lam = np.ones(N + 1)
    lam[0] = lam[-1] = 0.5
    lam *= (-1.0) ** np.arange(N + 1)
    xq = np.atleast_1d(xq).ravel()
    diff = xq[:, None] - nodes[None, :]
    exact = np.isclose(diff, 0.0, atol=1e-15, rtol=0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        M = lam[None, :] / diff
    rows_exact = exact.any(axis=1)
    M[rows_exact] = exact[rows_exact].astype(float)
    M[~rows_exact] /= M[~rows_exact].sum(axis=1, keepdims=True)
    return M


def _chebyshev(N: int) -> Grid:
    j = np.arange(N + 1)
    t = -np.cos(np.pi * j / N)  # ascending on [-1, 1]
    x = 0.5 * (t + 1.0)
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
    # Forward difference (for xi, which moves towards x = 0); last row backward, unused by the
    # plant because xi(1) is set by its boundary condition.
    D_left = (np.eye(n, k=1) - np.eye(n)) / h
    D_left[-1, -2:] = np.array([-1.0, 1.0]) / h
    # Backward difference (for eta, which moves towards x = 1); first row forward, unused.
    D_right = (np.eye(n) - np.eye(n, k=-1)) / h
    D_right[0, :2] = np.array([-1.0, 1.0]) / h
    Dc = (np.eye(n, k=1) - np.eye(n, k=-1)) / (2 * h)
    Dc[0, :3] = np.array([-3.0, 4.0, -1.0]) / (2 * h)
    Dc[-1, -3:] = np.array([1.0, -4.0, 3.0]) / (2 * h)
    D2 = (np.eye(n, k=1) - 2 * np.eye(n) + np.eye(n, k=-1)) / h**2
    D2[0] = D2[1]
    D2[-1] = D2[-2]
    w = np.full(n, h)
    w[0] = w[-1] = h / 2
    Q = np.tril(np.full((n, n), h))
    Q[:, 0] = h / 2
    Q[np.arange(n), np.arange(n)] = h / 2
    Q[0, 0] = 0.0
    return Grid(GridKind.UPWIND, N, x, D_left, D_right, Dc, D2, w, Q, 1.0)


def make_grid(kind: str | GridKind, nx: int) -> Grid:
    """Build the grid ``kind`` ('chebyshev' or 'upwind') with ``nx`` intervals (nx + 1 nodes)."""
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
        return _chebyshev(nx)
    if not 4 <= nx <= 20000:
        raise ParameterError("nx", "upwind grid needs 4 <= nx <= 20000", nx)
    return _upwind(nx)
