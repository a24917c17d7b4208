"""Checks of the observer kernels and of the target error system, by their definitions.

The oracles of tests/test_kernels_observer.py and of the tables of docs/observer.md
(``python scripts/observer_tables.py``); neither uses the solver's own discretisation:

* :func:`kernel_residual` — the residual of (O1)–(O5) (docs/theory/observer.md §3): derivatives
  of the returned callables by 6th-order central differences, Volterra integrals by 40-point
  Gauss–Legendre, at random points of D;
* :class:`TargetCheck` — the error system of the library's own semi-discrete observer
  (:class:`~thermobeam.design.observer.ObserverDynamics`), transformed by (z2Y)–(ettoa), against the
  target equations (tgY)–(tgalbtb) with Appendix G (docs/theory/observer.md §3);
* :func:`compatible_state` — a smooth error state that satisfies the boundary conditions and
  first-order compatibility at both inflow ends, so that the error solution is smooth at t = 0.
"""

from __future__ import annotations

import numpy as np

from thermobeam.design.observer import ObserverDynamics
from thermobeam.numerics.grid import make_grid
from thermobeam.plant.semidiscrete import SemiDiscretePlant

_FD = np.array([-1.0, 9.0, -45.0, 0.0, 45.0, -9.0, 1.0]) / 60.0  # 6th order, offsets -3..3
_OFF = np.arange(-3, 4)


def _d(f, x, y, h, axis):
    dx, dy = (h, 0.0) if axis == 0 else (0.0, h)
    return sum(c * f(x + o * dx, y + o * dy) for c, o in zip(_FD, _OFF, strict=True)) / h


def _volterra(f, k, x, y, order=40):
    """int_y^x f(x, z) k(z, y) dz by Gauss–Legendre."""
    s, w = np.polynomial.legendre.leggauss(order)
    z = y[:, None] + (x - y)[:, None] * (s[None, :] + 1) / 2
    X, Y = np.broadcast_to(x[:, None], z.shape), np.broadcast_to(y[:, None], z.shape)
    return (x - y) / 2 * ((f(X, z) * k(z, Y)) @ w)


def kernel_residual(sy, k, L_z, n=200, h=2e-3, seed=1):
    """Max residual of each of (O1)–(O5) at ``n`` random points of D, relative to the kernels'
    size: derivatives of the callables of ``k``
    (:class:`~thermobeam.design.kernels.ObserverKernels`)
    by 6th-order central differences of step ``h``, Volterra integrals by 40-point
    Gauss–Legendre (the definition, not the solver's discretisation)."""
    rng = np.random.default_rng(seed)
    m = 8 * h
    x = rng.uniform(2 * m, 1 - m, n)
    y = rng.uniform(m, 1.0, n) * (x - 2 * m)  # m <= ... : stencils stay inside D
    y = np.maximum(y, m)
    rp = sy.eps1 / sy.eps2
    phi, psi = k.phi, k.psi
    o1 = (_d(phi, x, y, h, 0) - rp * _d(phi, x, y, h, 1)
          - (sy.f12(x, y) + sy.c1(x) * psi(x, y) + _volterra(sy.f12, psi, x, y)
             + _volterra(sy.f11, phi, x, y)))
    o3 = (_d(psi, x, y, h, 0) + _d(psi, x, y, h, 1)
          + sy.f22(x, y) + sy.c2(x) * phi(x, y) + _volterra(sy.f22, psi, x, y)
          + _volterra(sy.f21, phi, x, y))
    t = np.linspace(0.0, 1.0, 101)
    o2 = phi(t, t) - sy.eps2 * sy.c1(t) / (sy.eps1 + sy.eps2)
    o4 = psi(np.ones_like(t), t) + sy.q1 * phi(np.ones_like(t), t) - sy.q0 * k.M(t)
    tm = np.linspace(4 * h, 1 - 4 * h, 101)
    Mfun = lambda a, b: k.M(a)
    o5 = (_d(Mfun, tm, 0 * tm, h, 0) + sy.eps2 * sy.c0 * k.M(tm)
          + sy.eps2 * sy.cz * psi(np.ones_like(tm), tm))
    o5b = k.M(1.0) - sy.eps2 * (L_z / sy.q0 + sy.cz)
    scale = max(1.0, *k.max_abs.values())
    return {"O1": np.abs(o1).max() / scale, "O2": np.abs(o2).max() / scale,
            "O3": np.abs(o3).max() / scale, "O4": np.abs(o4).max() / scale,
            "O5": max(np.abs(o5).max(), abs(float(o5b))) / scale}


class TargetCheck:
    """Observer error on a Chebyshev grid (S' = A_o S), transformed by (z2Y)–(ettoa): the inverse
    beta~ = (I + Psi)^{-1} xi~ by a triangular-kernel solve on the grid, alpha~ = eta~ - Phi beta~,
    Y~ = z~ - int M beta~; residuals of (tgal), (tgbt) at the collocated (non-inflow) nodes,
    of (tgY), and of the boundary relation beta~(1) = -q1 alpha~(1) + q0 Y~."""

    def __init__(self, sy, kernels, gains, target, N):
        self.sy, self.tg = sy, target
        self.grid = grid = make_grid("chebyshev", N)
        self.plant = plant = SemiDiscretePlant(sy, grid)
        self.obs = ObserverDynamics(plant, gains)
        x = grid.x
        self.E_eta = plant.E_eta.copy()
        self.E_eta[0] = 0.0  # (eretab): eta~(0) = 0
        self.Tinv = np.linalg.inv(np.eye(N + 1) + grid.volterra_lower(kernels.psi))
        self.Vphi = grid.volterra_lower(kernels.phi)
        self.wM = grid.w * kernels.M(x)
        self.VS = {n: grid.volterra_lower(getattr(target, n)) for n in ("S11", "S13", "S21", "S23")}

    def transform(self, S):
        p, L = self.plant, self.plant.layout
        beta = self.Tinv @ (p.E_xi @ S)
        return (self.E_eta @ S - self.Vphi @ beta, beta, S[L.z] - self.wM @ beta, p.E_u @ S,
                S[L.X], S[L.d])

    def residuals(self, S, alpha1=None):
        sy, tg, g = self.sy, self.tg, self.grid
        x = g.x
        a, b, Y, u, X, d = self.transform(S)
        at, bt, Yt, *_ = self.transform(self.obs.A_o @ S)
        c = tg.Y_alpha1 if alpha1 is None else alpha1
        ra = sy.eps1 * at - (-g.D @ a + self.VS["S11"] @ a + self.VS["S13"] @ u + sy.mu1(x) * u
                             + tg.N1(x) @ X + tg.N3(x) @ d)
        rb = sy.eps2 * bt - (g.D @ b + self.VS["S21"] @ a + sy.c2(x) * a + self.VS["S23"] @ u
                             + sy.mu2(x) * u + tg.N2(x) @ X + tg.N4(x) @ d)
        rY = Yt - (tg.Y_decay * Y + c * a[-1] + g.w @ (tg.G1(x) * a) + g.w @ (tg.G3(x) * u)
                   + tg.Y_X @ X + tg.Y_d @ d)
        scale = max(np.abs(S).max(), 1e-300)
        return {"tgal": np.abs(ra[1:]).max() / scale, "tgbt": np.abs(rb[:-1]).max() / scale,
                "tgY": abs(rY) / scale,
                "tgalbtb": abs(b[-1] + sy.q1 * a[-1] - sy.q0 * Y) / scale, "alpha(0)": abs(a[0])}


def compatible_state(sy, gains, check: TargetCheck, X0, d0):
    """A smooth error state with eta~(0) = 0, xi~(1) = -q1 eta~(1) + q0 z~, u~(0) = q d~ + p2 X~,
    u~(1) = 0 and first-order compatibility at both inflow ends (eta~_t(0) = 0 by (ereta), and
    xi~_t(1) by (erxi) = the time derivative of (eretab)), so that the solution is smooth at t = 0.
    The two free parameters are fixed on a fine grid (N = 48)."""
    grid = make_grid("chebyshev", 48)
    plant = SemiDiscretePlant(sy, grid)
    obs = ObserverDynamics(plant, gains)
    u0 = float(sy.q[0] @ d0 + sy.p2[0] @ X0)

    def build(lam, kap, p):
        xi = lambda x: np.cos(2 * x) + 0.3 * x + lam * x * (1 - x)
        eta = lambda x: np.sin(3 * x) * x + kap * x * np.exp(-x)
        z0 = (xi(1.0) + sy.q1 * eta(1.0)) / sy.q0
        return p.initial_state(xi, eta, lambda x: u0 * (1 - x) + 0.5 * np.sin(np.pi * x), z0,
                               X0, d0)

    S, N = plant.layout.size, 48

    def defect(lam, kap):
        s0 = build(lam, kap, plant)
        ds = obs.A_o @ s0
        bc = -sy.q1 * (obs.R_eta[N, :S] @ s0) + sy.q0 * ds[plant.layout.z]
        return np.array([obs.R_eta[0, :S] @ s0, obs.R_xi[N, :S] @ s0 - bc])

    r0 = defect(0.0, 0.0)
    J = np.column_stack([defect(1.0, 0.0) - r0, defect(0.0, 1.0) - r0])
    lam, kap = np.linalg.solve(J, -r0)
    if not np.abs(defect(lam, kap)).max() < 1e-10 * max(1.0, np.abs(r0).max()):
        raise RuntimeError("compatible_state: the compatibility conditions were not met")
    return build(lam, kap, check.plant)
