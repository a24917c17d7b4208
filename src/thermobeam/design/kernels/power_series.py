"""The paper's power-series method for the controller kernels (Sec. VI).

Theory: docs/theory/numerical_methods.md §2.

    k(x, y) = sum_{i <= N} sum_{j <= i} k_ij x^(i-j) y^j,   l likewise,
    gamma_c(x) = sum_i g_ci x^i

(total degree N, N = 10 in the paper: 66 coefficients per kernel).  They are fitted by weighted
least squares to the corrected equations (kerK), (kerL) on a Gauss grid of D mapped from the
square ((x, y) = (X, X t)), (kerLGmab) on the diagonal, (kerKb) on y = 0, (kerGma) on [0, 1] and
gamma(0) = -K; every integral by Gauss–Legendre.  The heat-type kernel p cannot be a polynomial
(kink along y = x, docs/theory/controller_kernels.md §6): it comes from the grid solver
(:mod:`.heat`) inside a fixed point ``(k, l) -> H -> p_y(x, 0) -> (kerGma)``; Upsilon from
(kerUp) by the grid method's quadrature.  Polynomials cannot follow the sqrt(x) behaviour that
p_y(x, 0) gives gamma, so on heat-coupled plants the method converges only algebraically; its
residuals are reported in ``info["residual"]``.
"""

from __future__ import annotations

import numpy as np

from thermobeam._core.validation import integer, real
from thermobeam.design.kernels.controller import (
    ControllerKernels,
    _upsilon,
    build_setup,
    check_design,
)
from thermobeam.design.kernels.interpolate import LineInterpolant
from thermobeam.model.system import MixedSystem

_GU, _GW = np.polynomial.legendre.leggauss(24)
_GU = 0.5 * (_GU + 1.0)
_GW = 0.5 * _GW


def _exponents(N: int):
    a, b = [], []
    for i in range(N + 1):
        for j in range(i + 1):
            a.append(i - j)
            b.append(j)
    return np.array(a), np.array(b)


def _volterra_rows(f, x, y, a, b):
    """``int_y^x f(z, y) x^a z^b dz`` for points (x, y) (P,) and monomials (a, b) (B,)."""
    z = y[:, None] + (x - y)[:, None] * _GU  # (P, G)
    wz = (x - y)[:, None] * _GW * f(z, np.broadcast_to(y[:, None], z.shape))
    zb = z[:, :, None] ** b[None, None, :]
    return (x[:, None] ** a[None, :]) * np.einsum("pg,pgb->pb", wz, zb)


def _row_integrals(g, x, a, b):
    """``int_0^x g(y) x^a y^b dy``; g -> (..., c): returns (P, c, B)."""
    y = x[:, None] * _GU
    wy = x[:, None] * _GW
    gv = np.asarray(g(y)).reshape(y.shape + (-1,))
    yb = y[:, :, None] ** b[None, None, :]
    return (x[:, None, None] ** a[None, None, :]) * np.einsum("pg,pgc,pgb->pcb", wy, gv, yb)


class PowerSeriesKernels(ControllerKernels):
    """:class:`ControllerKernels` whose k, l, gamma callables evaluate the fitted polynomials."""

    def __post_init__(self) -> None:
        super().__post_init__()
        self._ps = self.info["power_series"]

    def _poly(self, c, x, y):
        a, b = self._ps["a"], self._ps["b"]
        x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        return np.sum(c * x[..., None] ** a * y[..., None] ** b, axis=-1)

    def k(self, x, y):
        """k(x, y) (kerK), (kerKb): the fitted polynomial of total degree ``degree``.

        Parameters
        ----------
        x, y : array_like
            Points of D = {0 <= y <= x <= 1}, where the polynomial was fitted (broadcast
            together; evaluated as given, without a domain check).

        Returns
        -------
        numpy.ndarray
            The values, of the broadcast shape of ``x`` and ``y``.
        """
        return self._poly(self._ps["k"], x, y)

    def l(self, x, y):
        """l(x, y) (kerL), (kerLGmab): the fitted polynomial of total degree ``degree``.

        Parameters
        ----------
        x, y : array_like
            Points of D = {0 <= y <= x <= 1}, where the polynomial was fitted (broadcast
            together; evaluated as given, without a domain check).

        Returns
        -------
        numpy.ndarray
            The values, of the broadcast shape of ``x`` and ``y``.
        """
        return self._poly(self._ps["l"], x, y)

    def gamma(self, x):
        """gamma(x), row (..., n) (kerGma): the fitted polynomials of degree ``degree``.

        Parameters
        ----------
        x : array_like
            Points of [0, 1], where the polynomials were fitted (evaluated as given, without a
            domain check).

        Returns
        -------
        numpy.ndarray
            gamma, shape ``x.shape + (n,)``.
        """
        x = np.asarray(x, float)
        g = self._ps["gamma"]  # (n, Nd+1)
        return np.stack([np.polynomial.polynomial.polyval(x, g[c]) for c in range(g.shape[0])],
                        axis=-1)


def solve_power_series(system: MixedSystem, K: np.ndarray, nx: int = 96, *, degree: int = 10,
                       bc_weight: float = 30.0, order: int = 5) -> ControllerKernels:
    """Power-series kernels of total degree ``degree`` (paper: 10); p on the uniform grid of
    ``nx`` intervals (see the module docstring).  ``bc_weight`` weights the boundary rows.

    Checked first: K real (1, n) with A + B K Hurwitz (gstx); ``nx`` and ``order`` as for the
    grid method (:func:`~thermobeam.design.kernels.controller.check_design`); ``degree`` an integer
    in
    1..16; ``bc_weight`` > 0.

    Parameters
    ----------
    system : MixedSystem
        The system.
    K : numpy.ndarray
        The gain, shape (1, n), gamma(0) = -K (kerLGmab), with A + B K Hurwitz (gstx).
    nx : int, default 96
        Intervals of the uniform grid of the heat-type kernel p.
    degree : int, default 10
        The total degree of the polynomials k, l and the degree of gamma, 1..16.
    bc_weight : float, default 30.0
        The least-squares weight of the boundary rows (kerLGmab), (kerKb) (100 times it for
        gamma(0) = -K), > 0.
    order : int, default 5
        The polynomial degree of the grid method's stencils (for p, Upsilon and the
        interpolation of p_y(x, 0)).

    Returns
    -------
    ControllerKernels
        A :class:`PowerSeriesKernels`; the residuals at points off the collocation grid in
        ``info["residual"]``.
    """
    K, nx, order = check_design(system, K, nx, order)
    degree = integer("degree", degree, minimum=1, maximum=16)
    bc_weight = real("bc_weight", bc_weight, positive=True)
    s = system
    n = s.n
    r = s.eps2 / s.eps1
    Dh = s.eps2 * s.kappa0
    a, b = _exponents(degree)
    B = a.size
    # collocation: Gauss grid of D, lines, ODE points
    Xs, Ts = np.meshgrid(_GU, _GU, indexing="ij")
    Xs, Ts = Xs.ravel(), Ts.ravel()
    Ys = Xs * Ts
    xl = _GU  # lines and ODE

    def mono(x, y, da=0, db=0):
        aa, bb = a - da, b - db
        coef = np.ones(B)
        if da:
            coef = a.astype(float)
        if db:
            coef = b.astype(float)
        with np.errstate(divide="ignore", invalid="ignore"):
            v = coef * np.where(aa >= 0, x[:, None] ** np.maximum(aa, 0), 0.0) \
                * np.where(bb >= 0, y[:, None] ** np.maximum(bb, 0), 0.0)
        return np.where((aa >= 0) & (bb >= 0), v, 0.0)

    P = Xs.size
    c1y, c2y = s.c1(Ys), s.c2(Ys)
    # unknown vector: [k (B), l (B), gamma (n * (degree+1))]
    ng = degree + 1
    nu = 2 * B + n * ng
    rows, rhs = [], []
    # (K1)
    A1 = np.zeros((P, nu))
    A1[:, :B] = mono(Xs, Ys, 1, 0) + mono(Xs, Ys, 0, 1) - _volterra_rows(s.f22, Xs, Ys, a, b)
    A1[:, B:2 * B] = -r * _volterra_rows(s.f12, Xs, Ys, a, b) - r * c1y[:, None] * mono(Xs, Ys)
    rows.append(A1)
    rhs.append(-s.f22(Xs, Ys))
    # (K2)
    A2 = np.zeros((P, nu))
    A2[:, B:2 * B] = (mono(Xs, Ys, 1, 0) - r * mono(Xs, Ys, 0, 1)
                      - r * _volterra_rows(s.f11, Xs, Ys, a, b))
    A2[:, :B] = -_volterra_rows(s.f21, Xs, Ys, a, b) - c2y[:, None] * mono(Xs, Ys)
    rows.append(A2)
    rhs.append(-s.f21(Xs, Ys))
    # (K3) on the diagonal
    A3 = np.zeros((xl.size, nu))
    A3[:, B:2 * B] = mono(xl, xl)
    rows.append(bc_weight * A3)
    rhs.append(bc_weight * (-s.c2(xl) / (1.0 + r)))
    # (K4) on y = 0
    A4 = np.zeros((xl.size, nu))
    z0 = np.zeros_like(xl)
    A4[:, :B] = mono(xl, z0) - _row_integrals(s.g2, xl, a, b)[:, 0, :]
    A4[:, B:2 * B] = -r * mono(xl, z0) - r * _row_integrals(s.g1, xl, a, b)[:, 0, :]
    pw = xl[:, None] ** np.arange(ng)[None, :]
    for cc in range(n):
        A4[:, 2 * B + cc * ng:2 * B + (cc + 1) * ng] = s.eps2 * s.B[cc, 0] * pw
    rows.append(bc_weight * A4)
    rhs.append(bc_weight * (-s.g2(xl)))
    # (K5) on [0, 1], n components; the p_y(x, 0) term is a right-hand side (fixed point)
    RD2 = _row_integrals(lambda y: s.D2(y), xl, a, b)  # (P, n, B)
    RD1 = _row_integrals(lambda y: s.D1(y), xl, a, b)
    dpw = np.where(np.arange(ng)[None, :] >= 1,
                   np.arange(ng)[None, :] * xl[:, None] ** np.maximum(np.arange(ng) - 1, 0), 0.0)
    A5 = np.zeros((xl.size * n, nu))
    for cc in range(n):
        blk = slice(cc * xl.size, (cc + 1) * xl.size)
        A5[blk, :B] = RD2[:, cc, :]
        A5[blk, B:2 * B] = r * RD1[:, cc, :] + r * s.C[0, cc] * mono(xl, z0)
        A5[blk, 2 * B + cc * ng:2 * B + (cc + 1) * ng] += dpw
        for dd in range(n):  # -(eps2 gamma A)_c = -eps2 sum_d gamma_d A[d, c]
            A5[blk, 2 * B + dd * ng:2 * B + (dd + 1) * ng] -= s.eps2 * s.A[dd, cc] * pw
    rows.append(A5)
    D2x = s.D2(xl).reshape(xl.size, n)
    # gamma(0) = -K
    A6 = np.zeros((n, nu))
    for cc in range(n):
        A6[cc, 2 * B + cc * ng] = 1.0
    rows.append(100.0 * bc_weight * A6)
    rhs_fixed = rhs + [None, 100.0 * bc_weight * (-K[0])]
    # p enters (kerGma) only through p_y(x, 0), which is affine in (k, l): p_y = flux(H0) +
    # sum_b c_b flux(H[phi_b]) with H[.] the source of (kerP).  The map is built column by
    # column with the grid heat solver, so the coupled least-squares problem is solved exactly
    # (the converged fixed point of "(k, l) -> p -> gamma", without iterating it).
    Sg = build_setup(s, nx, order)
    heat = Sg.heat
    low = Sg.Y2 <= Sg.X2
    c = Sg.coef

    def flux_at_xl(H):
        _, _, hc_ = heat.moment(H)
        return LineInterpolant(heat.flux(H, hc_), order, sqrt_start=True)(xl)

    phi = np.where(low[None], Sg.X2[None] ** a[:, None, None] * Sg.Y2[None] ** b[:, None, None],
                   0.0)
    f0 = flux_at_xl(np.where(low, -c["f23"], 0.0))
    fd = flux_at_xl(np.zeros_like(c["f23"]))  # point source only
    Tk = np.zeros((xl.size, B))
    Tl = np.zeros((xl.size, B))
    for q in range(B):
        Hk = np.where(low, phi[q] * c["mu2"][None, :] + Sg.opk.volterra(phi[q])[2], 0.0)
        Hl = np.where(low, r * phi[q] * c["mu1"][None, :] + r * Sg.opl.volterra(phi[q])[2], 0.0)
        Tk[:, q] = flux_at_xl(Hk) - fd
        Tl[:, q] = flux_at_xl(Hl) - fd
    for cc in range(n):
        blk = slice(cc * xl.size, (cc + 1) * xl.size)
        A5[blk, :B] += Dh * s.p2[0, cc] * Tk
        A5[blk, B:2 * B] += Dh * s.p2[0, cc] * Tl
    rhs5 = np.concatenate([D2x[:, cc] - Dh * f0 * s.p2[0, cc] for cc in range(n)])
    A = np.concatenate(rows)
    bvec = np.concatenate([rhs_fixed[0], rhs_fixed[1], rhs_fixed[2], rhs_fixed[3], rhs5,
                           rhs_fixed[5]])
    scale = np.linalg.norm(A, axis=0)
    scale[scale == 0] = 1.0
    As = A / scale
    U, sv, Vt = np.linalg.svd(As, full_matrices=False)
    keep = sv > sv[0] * 1e-15
    cond = float(sv[0] / sv[keep][-1])
    sol = (Vt[keep].T @ ((U[:, keep].T @ bvec) / sv[keep])) / scale
    kc, lc, gc = sol[:B], sol[B:2 * B], sol[2 * B:].reshape(n, ng)
    kg = np.where(low, np.sum(kc * Sg.X2[..., None] ** a * Sg.Y2[..., None] ** b, -1), 0.0)
    lg = np.where(low, np.sum(lc * Sg.X2[..., None] ** a * Sg.Y2[..., None] ** b, -1), 0.0)
    H = np.where(low, r * lg * c["mu1"][None, :] + kg * c["mu2"][None, :] - c["f23"]
                 + Sg.opk.volterra(kg)[2] + r * Sg.opl.volterra(lg)[2], 0.0)
    M, Q, hc = heat.moment(H)
    p_y0 = LineInterpolant(heat.flux(H, hc), order, sqrt_start=True)
    it, change = 1, 0.0
    gam_grid = np.stack([np.polynomial.polynomial.polyval(Sg.x, gc[cc]) for cc in range(n)], -1)
    rk = Sg.opk.rows(kg)
    rl = Sg.opl.rows(lg)
    loop = {"rk": rk, "rl": rl, "M": M, "Q": Q}
    Ups = _upsilon(Sg, loop, "corrected")
    field, flux = heat.field(H, hc), heat.flux(H, hc)
    # residuals at points not used for collocation
    rng = np.random.default_rng(12345)
    xr = rng.random(400)
    yr = xr * rng.random(400)
    res = {}
    r1 = (mono(xr, yr, 1, 0) + mono(xr, yr, 0, 1) - _volterra_rows(s.f22, xr, yr, a, b)) @ kc \
        - (r * _volterra_rows(s.f12, xr, yr, a, b) + r * s.c1(yr)[:, None] * mono(xr, yr)) @ lc \
        + s.f22(xr, yr)
    r2 = (mono(xr, yr, 1, 0) - r * mono(xr, yr, 0, 1)
          - r * _volterra_rows(s.f11, xr, yr, a, b)) @ lc \
        - (_volterra_rows(s.f21, xr, yr, a, b) + s.c2(yr)[:, None] * mono(xr, yr)) @ kc \
        + s.f21(xr, yr)
    xb = rng.random(100)
    r3 = mono(xb, xb) @ lc + s.c2(xb) / (1.0 + r)
    zb = np.zeros_like(xb)
    gb = np.stack([np.polynomial.polynomial.polyval(xb, gc[cc]) for cc in range(n)], -1)
    r4 = (mono(xb, zb) - _row_integrals(s.g2, xb, a, b)[:, 0, :]) @ kc \
        - (r * mono(xb, zb) + r * _row_integrals(s.g1, xb, a, b)[:, 0, :]) @ lc \
        + s.eps2 * (gb @ s.B)[:, 0] + s.g2(xb)
    dg = np.stack([np.polynomial.polynomial.polyval(xb, np.polynomial.polynomial.polyder(gc[cc]))
                   for cc in range(n)], -1)
    RD2b = _row_integrals(lambda y: s.D2(y), xb, a, b)
    RD1b = _row_integrals(lambda y: s.D1(y), xb, a, b)
    r5 = dg - s.eps2 * gb @ s.A - s.D2(xb).reshape(xb.size, n) + np.einsum("pcb,b->pc", RD2b, kc) \
        + r * np.einsum("pcb,b->pc", RD1b, lc) + r * (mono(xb, zb) @ lc)[:, None] * s.C \
        + Dh * p_y0(xb)[:, None] * s.p2
    res = {"kerK": float(np.abs(r1).max()), "kerL": float(np.abs(r2).max()),
           "l(x,x)": float(np.abs(r3).max()), "kerKb": float(np.abs(r4).max()),
           "kerGma": float(np.abs(r5).max()), "gamma(0)+K": float(np.abs(gc[:, 0] + K[0]).max()),
           "condition": cond}
    info = {"H": H, "Q": Q, "power_series": {"a": a, "b": b, "k": kc, "l": lc, "gamma": gc,
                                             "degree": degree},
            "residual": res, "n_modes": heat.Nm, "n_modes_delta": heat.Nmd,
            "system_fingerprint": system.fingerprint()}
    return PowerSeriesKernels(
        system=system, K=K, nx=nx, method="power-series", order=order, x=Sg.x, k_grid=kg,
        l_grid=lg, gamma_grid=gam_grid, p_grid=field, Upsilon_grid=Ups, p_y0_grid=flux,
        M_grid=M, iterations=it, change=float(change), tol=None, info=info)
