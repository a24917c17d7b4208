"""Inverse transformation (cbt2xi): kernels by the Volterra resolvent.

Theory: docs/theory/inverse_kernels.md.

The paper omits the inverse kernels ("similar to those of gamma, k, l, p, Upsilon").  Writing
(cxi2bt) as ``(I - K) xi = beta - gamma X + L eta + P u - Upsilon d`` with the Volterra operator
``(K xi)(x) = int_0^x k(x, y) xi(y) dy``, its inverse is ``I + R`` with the resolvent kernel

    rho(x, y) = k(x, y) + int_y^x k(x, s) rho(s, y) ds                       on D,

and reading (cbt2xi) ``xi = beta - lambda X + int rho beta + int sigma eta + int varrho u -
vartheta d`` term by term:

    lambda(x)     = gamma(x) + int_0^x rho(x, s) gamma(s) ds
    sigma(x, y)   = l(x, y) + int_y^x rho(x, s) l(s, y) ds                     on D
    varrho(x, y)  = p(x, y) + int_0^x rho(x, s) p(s, y) ds                     y in [0, 1]
    vartheta(x)   = Upsilon(x) + int_0^x rho(x, s) Upsilon(s) ds

(the "similar PDE" route is bilinear, docs/theory/inverse_kernels.md §1).  Discretisation: the
forward kernels' grid values; rho by forward substitution in x (one vectorised step per grid
row, all columns at once); the integrals by the composite degree-p rule with the end corrections
of :mod:`.singular` wherever an integrand has a half-integer power expansion (at s = x for
rho(x, .), at s = y for rho(., y), l(., y), at s = 0 for gamma, Upsilon); p(., y) has a kink at
s = y, so that integral is split there.
"""

from __future__ import annotations

from dataclasses import dataclass
from decimal import Decimal
from functools import cache, lru_cache

import numpy as np

from thermobeam._core.readonly import readonly
from thermobeam._core.validation import instance
from thermobeam.design.kernels.controller import ControllerKernels
from thermobeam.design.kernels.interpolate import (
    LineInterpolant,
    SplitSquareInterpolant,
    TriangleInterpolant,
)
from thermobeam.design.kernels.quadrature import singular_row_weights
from thermobeam.design.kernels.singular import (
    EXPONENTS,
    K_END,
    decimal_context,
    decimal_min_norm,
    decimal_pow,
    end_correction,
)
from thermobeam.design.kernels.stencils import composite_weights


@lru_cache(maxsize=8)
def _interval_rules(N: int, p: int) -> dict:
    """Weights (index units) of ``int_{y_j}^{x_i}`` on nodes j..i for integrands with a half-
    integer power expansion at both ends; keyed by L = i - j."""
    a = end_correction()
    rules = {}
    for L in range(1, N + 1):
        if 2 * K_END + p + 3 <= L + 1:
            w = np.array(composite_weights(L + 1, p))
            w[:K_END] = 1.0 + a
            w[L - K_END + 1:] = 1.0 + a[::-1]
        else:
            # both ends singular: exact for t^beta and (L - t)^beta, lowest exponents first
            ex_both = []
            for e in EXPONENTS:
                ex_both.append(("lo", e))
                if e != round(e):
                    ex_both.append(("hi", e))
            ex_both = ex_both[: L + 1]
            w = _two_sided_rule(L, tuple(ex_both))
        rules[L] = w
    return readonly(rules)


@cache
def _two_sided_rule(L: int, basis: tuple) -> np.ndarray:
    """Weights on nodes 0..L exact for t^e ("lo") and (L - t)^e ("hi") over [0, L] (decimal)."""
    with decimal_context():
        t = [Decimal(k) for k in range(L + 1)]
        Ld = Decimal(L)
        V, c = [], []
        for side, e in basis:
            V.append([decimal_pow(tk if side == "lo" else Ld - tk, e) for tk in t])
            c.append(decimal_pow(Ld, e + 1) / Decimal(repr(e + 1.0)))
        w = decimal_min_norm(V, c)
    return readonly(np.array([float(v) for v in w]))


@dataclass
class InverseKernels:
    """Kernels of (cbt2xi) on the forward kernels' grid, with interpolating callables.

    ``rho(x, y)``, ``sigma(x, y)`` on D; ``varrho(x, y)`` on [0, 1]^2; ``lambda_(x)`` -> (..., n);
    ``vartheta(x)`` -> (..., m).  Consequences (checked in the tests): rho(x, x) = k(x, x),
    sigma(x, x) = l(x, x), lambda(0) = -K, vartheta(0) = 0, varrho(0, y) = 0.
    """

    forward: ControllerKernels
    x: np.ndarray
    rho_grid: np.ndarray
    sigma_grid: np.ndarray
    lambda_grid: np.ndarray
    varrho_grid: np.ndarray
    vartheta_grid: np.ndarray

    def __post_init__(self) -> None:
        p = self.forward.order
        self._rho = TriangleInterpolant(self.rho_grid, p, "rho", singular_diagonal=True)
        self._sigma = TriangleInterpolant(self.sigma_grid, p, "sigma", singular_diagonal=True)
        self._varrho = SplitSquareInterpolant(self.varrho_grid, p, "varrho")
        self._lambda = LineInterpolant(self.lambda_grid, p, name="lambda")
        self._vartheta = LineInterpolant(self.vartheta_grid, p, name="vartheta")
        readonly((self.x, self.rho_grid, self.sigma_grid, self.lambda_grid, self.varrho_grid,
                  self.vartheta_grid))

    def rho(self, x, y) -> np.ndarray:
        """rho(x, y) on D: resolvent kernel of k.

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
        return self._rho(x, y)

    def sigma(self, x, y) -> np.ndarray:
        """sigma(x, y) on D.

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
        return self._sigma(x, y)

    def varrho(self, x, y) -> np.ndarray:
        """varrho(x, y) on [0, 1]^2 (kink along y = x, inherited from p).

        Parameters
        ----------
        x, y : array_like
            Points of [0, 1]^2, broadcast together (a point outside raises ParameterError).

        Returns
        -------
        numpy.ndarray
            The values, of the broadcast shape of ``x`` and ``y``.
        """
        return self._varrho(x, y)

    def lambda_(self, x) -> np.ndarray:
        """lambda(x), row (..., n); lambda(0) = -K.

        Parameters
        ----------
        x : array_like
            Points of [0, 1] (a point outside raises ParameterError).

        Returns
        -------
        numpy.ndarray
            lambda, shape ``x.shape + (n,)``.
        """
        return self._lambda(x)

    def vartheta(self, x) -> np.ndarray:
        """vartheta(x), row (..., m); vartheta(0) = 0.

        Parameters
        ----------
        x : array_like
            Points of [0, 1] (a point outside raises ParameterError).

        Returns
        -------
        numpy.ndarray
            vartheta, shape ``x.shape + (m,)``.
        """
        return self._vartheta(x)


def _volterra_both(A: np.ndarray, B: np.ndarray, rules: dict, h: float) -> np.ndarray:
    """``out[i, j] = int_{y_j}^{x_i} A(x_i, s) B(s, y_j) ds`` on D (both factors on D)."""
    N = A.shape[0] - 1
    out = np.zeros_like(A)
    for L, w in rules.items():
        i = np.arange(L, N + 1)
        j = i - L
        m = j[:, None] + np.arange(L + 1)[None, :]
        out[i, j] = h * np.sum(w * A[i[:, None], m] * B[m, j[:, None]], axis=1)
    return out


def inverse_kernels(kernels: ControllerKernels) -> InverseKernels:
    """Inverse kernels rho, sigma, lambda, varrho, vartheta of (cbt2xi)
    (docs/theory/inverse_kernels.md).

    Works on the forward kernels' grid (``kernels.nx``) with their polynomial degree, so
    ``kernels`` must be the :class:`ControllerKernels` of ``solve_controller_kernels`` (their
    grid values, not only callables).

    Parameters
    ----------
    kernels : ControllerKernels
        The forward kernels (their grid values ``k_grid``, ``l_grid``, ``p_grid``,
        ``gamma_grid``, ``Upsilon_grid``, their ``nx`` and ``order``).

    Returns
    -------
    InverseKernels
        rho, sigma, lambda, varrho, vartheta on the same grid, with ``forward`` = ``kernels``.
    """
    instance("kernels", kernels, ControllerKernels,
             "the ControllerKernels of solve_controller_kernels")
    k, l, p_ = kernels.k_grid, kernels.l_grid, kernels.p_grid
    N, order = kernels.nx, kernels.order
    h = 1.0 / N
    rules = _interval_rules(N, order)
    # rho: forward substitution in x; at row i all columns j < i at once.  The node s = x_i of
    # int_{y_j}^{x_i} k(x_i, s) rho(s, y_j) ds multiplies rho(x_i, y_j) itself.
    rho = np.zeros_like(k)
    rho[0, 0] = k[0, 0]
    a = end_correction()
    Lmin = 2 * K_END + order + 3  # intervals at least this long: interior weights 1
    for i in range(1, N + 1):
        rho[i, i] = k[i, i]
        acc = np.zeros(i)
        self_w = np.zeros(i)
        jl = np.arange(0, i - Lmin + 2)  # long intervals (L = i - j >= Lmin - 1)
        jl = jl[i - jl + 1 >= Lmin]
        if jl.size:
            acc[jl] = k[i, :i] @ rho[:i, jl]
            for e in range(K_END):  # lower-end corrections at s = y_j + e
                acc[jl] += a[e] * k[i, jl + e] * rho[jl + e, jl]
            for e in range(1, K_END):  # upper-end corrections at s = x_i - e
                acc[jl] += a[e] * k[i, i - e] * rho[i - e, jl]
            self_w[jl] = (1.0 + a[0]) * k[i, i]
        for jj in range(max(0, i - Lmin + 2), i):
            w = rules[i - jj]
            if i - jj + 1 >= Lmin:
                continue
            acc[jj] = np.dot(w[:-1] * k[i, jj:i], rho[jj:i, jj])
            self_w[jj] = w[-1] * k[i, i]
        rho[i, :i] = (k[i, :i] + h * acc) / (1.0 - h * self_w)
    sigma = l + _volterra_both(rho, l, rules, h)
    # rows int_0^{x_i} rho(x_i, s) f(s) ds, f with a half-integer expansion at s = 0 and rho
    # singular at s = x_i: both-end rule on 0..i
    Wb = np.zeros((N + 1, N + 1))
    for i in range(1, N + 1):
        Wb[i, : i + 1] = rules[i]
    lam = kernels.gamma_grid + h * (rho * Wb) @ kernels.gamma_grid
    vart = kernels.Upsilon_grid + h * (rho * Wb) @ kernels.Upsilon_grid
    # varrho: p(., y_j) has a kink at s = y_j: split there
    Q = singular_row_weights(N, order)  # rule for [0, x_L] singular at the top
    varrho = p_.copy()
    for i in range(1, N + 1):
        W = np.zeros((i + 1, N + 1))  # W[m, j]: weight of node m for column j
        W[:, i:] = Q[i, : i + 1][:, None]
        for j in range(1, i):
            W[: j + 1, j] = composite_weights(j + 1, order)
            W[j:, j] += Q[i - j, : i - j + 1]
        W[:, 0] = Q[i, : i + 1]
        varrho[i] += h * np.einsum("m,mj,mj->j", rho[i, : i + 1], W, p_[: i + 1])
    return InverseKernels(forward=kernels, x=kernels.x, rho_grid=rho, sigma_grid=sigma,
                          lambda_grid=lam, varrho_grid=varrho, vartheta_grid=vart)
