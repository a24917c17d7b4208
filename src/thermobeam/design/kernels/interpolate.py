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

import hashlib
import threading
from collections import OrderedDict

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
#: Bytes of the interpolation plans kept (:func:`_triangle_plan`): a design evaluates k and l
#: at the same quadrature points, and the next design on the same grids at the same points again.
PLAN_CACHE_BYTES = 64 * 2**20
_PLANS: OrderedDict = OrderedDict()
_PLANS_LOCK = threading.Lock()  # a campaign's worker may run tasks on several threads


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
        I, J, W, near = _triangle_plan(N, self.p, xf, yf, dx, dy,
                                       self.singular_diagonal and dx == 0 and dy == 0)
        out = np.sum(W * self.values[I, J], axis=1) * float(N) ** (dx + dy)
        if near is not None:
            where, rows, cols, w, wf, on = near
            vals = np.sum(w * self.values[rows, cols], axis=-1)  # (npts, K_FIT)
            fit = np.sum(wf * vals, axis=1)
            fit[on] = vals[on, 0]  # on the diagonal itself: the diagonal's own interpolant
            out[where] = fit
        return out.reshape(shape)


def _near_diagonal_plan(N: int, p: int, X: np.ndarray, Y: np.ndarray):
    """Kernels behave like (x - y)^{3/2}, ... next to the diagonal
    (docs/theory/controller_kernels.md §6): along the diagonals d = 0..K_FIT-1 (smooth
    direction) interpolate to the abscissa X, then fit across them in the mixed-power span
    (:func:`.singular.muntz_fit_weights`).  Returns the nodes (rows, cols) and weights w of
    the first step, the fit's weights wf, and the points on the diagonal itself."""
    d = np.arange(K_FIT)
    m = X[:, None] - d[None, :]  # position along diagonal d (nodes (d + m, m), m <= N - d)
    idx, w, _ = uniform_interp_stencil(m, 0, N - d[None, :], p)
    return d[None, :, None] + idx, idx, w, muntz_fit_weights(X - Y), (X - Y) < 1e-12


def _triangle_plan(N: int, p: int, xf: np.ndarray, yf: np.ndarray, dx: int, dy: int,
                   singular: bool):
    """Node indices and weights of :class:`TriangleInterpolant` at the points (xf, yf) of D:
    ``(I, J, W, near)``, ``near`` None or (the points next to the diagonal, their nodes and
    weights, :func:`_near_diagonal_plan`).  They depend on the grid and the points only, so the
    last few are kept (at most :data:`PLAN_CACHE_BYTES`), keyed by the points' bytes."""
    digest = hashlib.blake2b(digest_size=16)
    digest.update(xf.tobytes())
    digest.update(yf.tobytes())
    key = (N, p, dx, dy, singular, xf.size, digest.digest())
    with _PLANS_LOCK:
        plan = _PLANS.get(key)
        if plan is not None:
            _PLANS.move_to_end(key)
            return plan
    I, J, W = lattice_weights(N, p, xf * N, yf * N, dx=dx, dy=dy)
    near = None
    if singular:
        where = np.nonzero(((xf - yf) * N < 4.0) & (xf * N >= K_FIT))[0]
        if where.size:
            near = (where, *_near_diagonal_plan(N, p, xf[where] * N, yf[where] * N))
    plan = (I, J, W, near)
    for a in (I, J, W, *(near or ())):
        a.setflags(write=False)
    size = sum(a.nbytes for a in (I, J, W, *(near or ())))
    if size <= PLAN_CACHE_BYTES:
        with _PLANS_LOCK:
            _PLANS[key] = plan
            while sum(a.nbytes for v in _PLANS.values() for a in (*v[:3], *(v[3] or ()))) \
                    > PLAN_CACHE_BYTES:
                _PLANS.popitem(last=False)
    return plan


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
