"""Evaluate kernels stored on the uniform solver grid at arbitrary points (local Lagrange).

The solver's values are interpolated with the same polynomial degree ``p`` the solver uses,
so values at arbitrary points keep its accuracy:

* :class:`LineInterpolant` — functions of x on [0, 1] (gamma, Upsilon, lambda, vartheta, ...):
  centred clipped (p+1)-point stencils; optionally in the variable ``t = sqrt(x)`` on the first
  cells, for functions with a ``sqrt(x)`` expansion at x = 0 (p_y(x, 0); see
  docs/theory/controller_kernels.md §6).
* :class:`TriangleInterpolant` — kernels on D = {0 <= y <= x <= 1} (k, l, rho, sigma): total
  degree ``p`` on a triangular principal lattice of grid nodes that lies inside D and contains
  the point, so no value outside D (where nothing is defined) is ever touched.
* :class:`SplitSquareInterpolant` — kernels on [0, 1]^2 that are continuous with a kink along
  y = x (p, varrho): each side of the diagonal is interpolated from its own closed triangle.
"""

from __future__ import annotations

import numpy as np

from thermobeam.design.kernels.singular import K_FIT, muntz_fit_weights
from thermobeam.design.kernels.stencils import (
    lagrange_derivative_weights,
    lagrange_point_weights,
    lattice_weights,
    uniform_interp_stencil,
)
from thermobeam.errors import ParameterError

_TOL = 1e-12


def _as_points(*arrays):
    arrs = np.broadcast_arrays(*[np.asarray(a, dtype=float) for a in arrays])
    return arrs[0].shape, [a.ravel() for a in arrs]


class LineInterpolant:
    """Local Lagrange interpolation of ``values`` (shape (N+1, *tail)) given on x_i = i/N."""

    def __init__(self, values: np.ndarray, p: int, *, sqrt_start: bool = False, name: str = "f"):
        self.values = np.asarray(values, dtype=float)
        self.N = self.values.shape[0] - 1
        self.p = min(p, self.N)
        self.sqrt_start = sqrt_start
        self.name = name

    def __call__(self, x, derivative: bool = False) -> np.ndarray:
        shape, (xf,) = _as_points(x)
        if np.any((xf < -_TOL) | (xf > 1 + _TOL)):
            raise ParameterError(self.name, "is defined on 0 <= x <= 1")
        xf = np.clip(xf, 0.0, 1.0)
        N, p = self.N, self.p
        pos = xf * N
        idx, w, _ = uniform_interp_stencil(pos, 0, N, p)
        if derivative:
            w = lagrange_derivative_weights(idx.astype(float), pos) * N
        if self.sqrt_start and not derivative:
            near = pos < p
            if np.any(near):
                tn = np.sqrt(np.arange(p + 1) / N)
                wn = lagrange_point_weights(np.broadcast_to(tn, (near.sum(), p + 1)),
                                            np.sqrt(xf[near]))
                idx[near] = np.arange(p + 1)
                w[near] = wn
        out = np.einsum("ks,ks...->k...", w, self.values[idx])
        return out.reshape(shape + self.values.shape[1:])


class TriangleInterpolant:
    """Total-degree-p interpolation of ``values[i, j]`` (j <= i) on D = {0 <= y <= x <= 1}.

    Each point uses a triangular principal lattice of grid nodes inside D that contains it
    (:func:`.stencils.lattice_weights`), so no value outside D (where nothing is defined) is used.
    """

    def __init__(self, values: np.ndarray, p: int, name: str = "kernel",
                 singular_diagonal: bool = False):
        self.values = np.asarray(values, dtype=float)
        self.N = self.values.shape[0] - 1
        self.p = min(p, self.N)
        self.name = name
        self.singular_diagonal = singular_diagonal and self.N >= 2 * K_FIT

    def __call__(self, x, y, dx: int = 0, dy: int = 0) -> np.ndarray:
        shape, (xf, yf) = _as_points(x, y)
        if np.any((yf < -_TOL) | (yf > xf + _TOL) | (xf > 1 + _TOL)):
            raise ParameterError(self.name, "is defined on D = {0 <= y <= x <= 1}")
        xf = np.clip(xf, 0.0, 1.0)
        yf = np.clip(yf, 0.0, xf)
        N = self.N
        I, J, W = lattice_weights(N, self.p, xf * N, yf * N, dx=dx, dy=dy)
        out = np.sum(W * self.values[I, J], axis=1) * float(N) ** (dx + dy)
        if self.singular_diagonal and dx == 0 and dy == 0:
            near = ((xf - yf) * N < 4.0) & (xf * N >= K_FIT)
            if np.any(near):
                out[near] = self._near_diagonal(xf[near] * N, yf[near] * N)
        return out.reshape(shape)

    def _near_diagonal(self, X: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """Kernels behave like (x - y)^{3/2}, ... next to the diagonal
        (docs/theory/controller_kernels.md §6): along the diagonals d = 0..K_FIT-1 (smooth
        direction) interpolate to the abscissa X, then fit across them in the mixed-power span
        (:func:`.singular.muntz_fit_weights`)."""
        N, p = self.N, self.p
        d = np.arange(K_FIT)
        m = X[:, None] - d[None, :]  # position along diagonal d (nodes (d + m, m), m <= N - d)
        idx, w, _ = uniform_interp_stencil(m, 0, N - d[None, :], p)
        vals = np.sum(w * self.values[d[None, :, None] + idx, idx], axis=-1)  # (npts, K_FIT)
        wf = muntz_fit_weights(X - Y)
        out = np.sum(wf * vals, axis=1)
        on = (X - Y) < 1e-12  # on the diagonal itself: the diagonal's own interpolant
        out[on] = vals[on, 0]
        return out


class SplitSquareInterpolant:
    """Interpolation on [0, 1]^2 of a kernel continuous across y = x with a kink there.

    Points with y <= x use the lower closed triangle (values[i, j], j <= i), points with y > x the
    upper one (values[i, j], j >= i), each by :class:`TriangleInterpolant`.
    """

    def __init__(self, values: np.ndarray, p: int, name: str = "kernel"):
        self.values = np.asarray(values, dtype=float)
        self.name = name
        self._lower = TriangleInterpolant(self.values, p, name)
        self._upper = TriangleInterpolant(self.values.T, p, name)

    def __call__(self, x, y, dy: int = 0, dx: int = 0) -> np.ndarray:
        shape, (xf, yf) = _as_points(x, y)
        if np.any((xf < -_TOL) | (xf > 1 + _TOL) | (yf < -_TOL) | (yf > 1 + _TOL)):
            raise ParameterError(self.name, "is defined on [0, 1]^2")
        xf = np.clip(xf, 0.0, 1.0)
        yf = np.clip(yf, 0.0, 1.0)
        out = np.empty(xf.shape)
        lo = yf <= xf
        if np.any(lo):
            out[lo] = self._lower(xf[lo], yf[lo], dx=dx, dy=dy)
        up = ~lo
        if np.any(up):
            out[up] = self._upper(yf[up], xf[up], dx=dy, dy=dx)
        return out.reshape(shape)
