"""Shared pieces of the independent second-order kernel solvers (scripts/independent_*.py).

Nothing here imports thermobeam or the test suite: the generic test plant and the probe state
are typed in again from their definitions (docs/theory/numerical_methods.md, section
"Reference problems"), and the numerics are plain uniform-grid, second-order schemes (trapezoid
rules, linear interpolation), deliberately unlike the library's high-order solvers.  Agreement
between the two is therefore evidence for both.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

Fn = Callable[[np.ndarray], np.ndarray]


def _zero1(x):
    return np.zeros_like(np.asarray(x, dtype=float))


def _zero2(x, y):
    return np.zeros(np.broadcast(np.asarray(x, float), np.asarray(y, float)).shape)


@dataclass
class Plant:
    """A member of the class (gsz)-(gxd) as plain numbers and callables.

    Scalar functions of x: c1, c2, g1, g2, mu1, mu2.  Row functions x -> (..., n) or (..., m):
    D1, D2, G1, G2.  Kernels (x, y) -> scalar: f11, f12, f13 (eta-equation; column 1 eta,
    2 xi, 3 u), f21, f22, f23 (xi-equation).  cz is the scalar c_1 of (gsz).
    """

    eps1: float
    eps2: float
    kappa0: float
    q0: float
    q1: float
    c0: float
    cz: float
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    p2: np.ndarray
    q: np.ndarray
    Ad: np.ndarray
    c1: Fn = _zero1
    c2: Fn = _zero1
    g1: Fn = _zero1
    g2: Fn = _zero1
    mu1: Fn = _zero1
    mu2: Fn = _zero1
    D1: Fn | None = None
    D2: Fn | None = None
    G1: Fn | None = None
    G2: Fn | None = None
    f11: Callable = _zero2
    f12: Callable = _zero2
    f13: Callable = _zero2
    f21: Callable = _zero2
    f22: Callable = _zero2
    f23: Callable = _zero2
    name: str = "plant"
    extra: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return self.A.shape[0]

    @property
    def m(self) -> int:
        return self.Ad.shape[0]

    def row(self, name: str, x: np.ndarray) -> np.ndarray:
        f = getattr(self, name)
        k = self.n if name.startswith("D") else self.m
        x = np.asarray(x, dtype=float)
        if f is None:
            return np.zeros(x.shape + (k,))
        return np.asarray(f(x), dtype=float).reshape(x.shape + (k,))


def generic_plant() -> Plant:
    """The generic test plant: eps1 != eps2, n = m = 2, every coefficient non-zero.

    (Same data as thermobeam.examples.generic_test_plant_coefficients, typed in again here.)"""
    return Plant(
        name="generic test plant",
        eps1=0.8, eps2=1.25, kappa0=0.4, q0=1.1, q1=0.9, c0=0.6, cz=0.4,
        A=np.array([[0.0, 1.0], [1.0, -0.5]]), B=np.array([[0.0], [1.0]]),
        C=np.array([[1.0, 0.5]]), p2=np.array([[0.7, -0.3]]),
        q=np.array([[1.0, 0.5]]), Ad=np.array([[0.0, np.pi], [-np.pi, 0.0]]),
        c1=lambda x: 0.8 + 0.4 * x,
        c2=lambda x: -0.6 + 0.5 * np.sin(2 * x),
        g1=lambda x: 0.3 * np.cos(x),
        g2=lambda x: -0.2 + 0.3 * x,
        mu1=lambda x: 0.5 + 0.2 * x,
        mu2=lambda x: 0.7 - 0.3 * x**2,
        D1=lambda x: np.stack([0.2 * x, np.full_like(x, -0.1)], axis=-1),
        D2=lambda x: np.stack([np.full_like(x, 0.3), 0.2 * np.cos(x)], axis=-1),
        G1=lambda x: np.stack([np.full_like(x, 0.1), 0.2 * x], axis=-1),
        G2=lambda x: np.stack([0.25 - 0.1 * x, np.full_like(x, 0.15)], axis=-1),
        f11=lambda x, y: 0.3 * np.sin(x + y),
        f12=lambda x, y: 0.4 * (x - y) + 0.1 + 0.0 * y,
        f13=lambda x, y: 0.2 * np.cos(x * y),
        f21=lambda x, y: -0.3 + 0.2 * x * y,
        f22=lambda x, y: 0.25 * np.exp(-(x - y)),
        f23=lambda x, y: 0.3 * np.sin(x - 2 * y),
    )


#: The generic plant's gain K (eig(A + B K) = -1, -2) and design constant c1bar.
GENERIC_K = np.array([[-3.0, -2.5]])
GENERIC_C1BAR = 3.0


@dataclass
class Probe:
    """The probe state: smooth, satisfying (gsetab) and (gxub), with analytic derivatives."""

    X: np.ndarray
    d: np.ndarray
    xi: Fn
    xi_y: Fn
    eta: Fn
    eta_y: Fn
    u: Fn
    u_yy: Fn


def probe_state(P: Plant) -> Probe:
    """xi = 0.5 + 0.3 sin 3y + 0.2 y^2, eta = xi(0) + C X + 0.4 sin 2y - 0.3 y^2 + 0.1 y^3,
    u = (1 - y)(q d + p2 X) + y (1 - y)(0.6 + 0.5 cos 4y), X = (0.7, -0.4), d = (0.5, 0.8)."""
    X = np.resize(np.array([0.7, -0.4]), P.n)
    d = np.resize(np.array([0.5, 0.8]), P.m)
    cX = float((P.C @ X)[0])
    ub = float((P.q @ d + P.p2 @ X)[0])
    xi = lambda y: 0.5 + 0.3 * np.sin(3 * y) + 0.2 * y**2
    xi_y = lambda y: 0.9 * np.cos(3 * y) + 0.4 * y
    eta = lambda y: 0.5 + cX + 0.4 * np.sin(2 * y) - 0.3 * y**2 + 0.1 * y**3
    eta_y = lambda y: 0.8 * np.cos(2 * y) - 0.6 * y + 0.3 * y**2
    g = lambda y: 0.6 + 0.5 * np.cos(4 * y)
    gp = lambda y: -2.0 * np.sin(4 * y)
    gpp = lambda y: -8.0 * np.cos(4 * y)
    u = lambda y: (1 - y) * ub + y * (1 - y) * g(y)
    u_yy = lambda y: -2.0 * g(y) + 2.0 * (1 - 2 * y) * gp(y) + y * (1 - y) * gpp(y)
    return Probe(X, d, xi, xi_y, eta, eta_y, u, u_yy)


_GX, _GW = np.polynomial.legendre.leggauss(40)


def volterra_gauss(kernel, f: Fn, x: np.ndarray) -> np.ndarray:
    """int_0^x kernel(x, y) f(y) dy by 40-point Gauss–Legendre (entire integrands)."""
    x = np.asarray(x, dtype=float)[..., None]
    y = 0.5 * x * (_GX + 1.0)
    return np.sum(0.5 * x * _GW * kernel(x, y) * f(y), axis=-1)


def plant_rates(P: Plant, s: Probe, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """xi_t, eta_t of the probe state from (gsxi), (gseta) (divided by eps2, eps1)."""
    y = np.asarray(y, dtype=float)
    xi0 = float(s.xi(np.array(0.0)))
    rhs_xi = (s.xi_y(y) + P.c2(y) * s.eta(y) + P.row("D2", y) @ s.X
              + volterra_gauss(P.f22, s.xi, y) + P.g2(y) * xi0
              + volterra_gauss(P.f21, s.eta, y) + P.mu2(y) * s.u(y)
              + volterra_gauss(P.f23, s.u, y) + P.row("G2", y) @ s.d)
    rhs_eta = (-s.eta_y(y) + P.c1(y) * s.xi(y) + P.row("D1", y) @ s.X
               + volterra_gauss(P.f12, s.xi, y) + P.g1(y) * xi0
               + volterra_gauss(P.f11, s.eta, y) + P.mu1(y) * s.u(y)
               + volterra_gauss(P.f13, s.u, y) + P.row("G1", y) @ s.d)
    return rhs_xi / P.eps2, rhs_eta / P.eps1


# --- uniform grid on D = {0 <= y <= x <= 1} ------------------------------------------------------
def trapezoid_rows(g: np.ndarray, v: np.ndarray, h: float) -> np.ndarray:
    """int_0^{x_i} g(x_i, y) v(y) dy for every row i (trapezoid; g lower triangular).

    v may be (N+1,) or (N+1, k)."""
    N = g.shape[0] - 1
    v2 = v.reshape(N + 1, -1)
    full = h * (np.tril(g) @ v2)
    i = np.arange(N + 1)
    corr = 0.5 * h * (g[:, [0]] * v2[[0]] + g[i, i][:, None] * v2[i])
    out = full - corr
    return out.reshape((N + 1,) + v.shape[1:])


def characteristic_operator(N: int, slope: float) -> sp.csr_matrix:
    """Sparse map R -> int_{x0}^{x_i} R(s, y_j + slope (x_i - s)) ds for every node (i, j) of D.

    The straight characteristic through (x_i, y_j) with dy/dx = -slope meets the diagonal at
    x0 = (slope x_i + y_j)/(1 + slope).  The integral is the trapezoid rule on the partition
    {x0, the grid columns in (x0, x_i]}, with R interpolated linearly along each column (and
    along the diagonal at the foot).  R is given at the nodes, flattened row-major (i, j)."""
    h = 1.0 / N
    rows, cols, vals = [], [], []

    def node(i, j):
        return i * (N + 1) + j

    for i in range(1, N + 1):
        for j in range(i):
            X0 = (slope * i + j) / (1.0 + slope)  # index units
            m0 = int(np.floor(X0 + 1e-12)) + 1
            ms = np.arange(m0, i + 1)
            ts = np.concatenate([[X0], ms.astype(float)])
            w = np.zeros(ts.size)
            dt = np.diff(ts) * h
            w[:-1] += 0.5 * dt
            w[1:] += 0.5 * dt
            # foot on the diagonal, between (a, a) and (a + 1, a + 1)
            a = int(np.floor(X0 + 1e-12))
            th = X0 - a if a < N else 0.0
            Ym = j + slope * (i - ms)  # y positions (index units) on column m
            b = np.floor(Ym + 1e-12).astype(int)
            tb = Ym - b
            c = np.concatenate([[node(a, a), node(a + 1, min(a + 1, N))],
                                node(ms, b), node(ms, np.minimum(b + 1, ms))])
            v = np.concatenate([[w[0] * (1 - th), w[0] * th], w[1:] * (1 - tb), w[1:] * tb])
            rows.append(np.full(c.size, node(i, j)))
            cols.append(c)
            vals.append(v)
    n = (N + 1) ** 2
    rows, cols, vals = (np.concatenate(a) for a in (rows, cols, vals))
    return sp.csr_matrix((vals, (rows, cols)), shape=(n, n))


def richardson(v_coarse, v_fine, order: float = 2.0):
    """Richardson extrapolation of two results on grids h and h/2."""
    return v_fine + (v_fine - v_coarse) / (2.0**order - 1.0)
