"""The control law by the Appendix route: gains h1..H10 (Appendix B), n1..N10 (Appendix C) and
the target coefficients F11, F12, F13, D1, D2 (Appendix A), corrected as derived in
docs/theory/control_law.md §3-§4 (Appendix A: docs/theory/inverse_kernels.md §2),
with the printed formulas available (``printed=True``) to demonstrate the errata.

Corrections (docs/errata.md): h3 = sigma(1,1)/eps1 + c0 q1 (printed: + c0); H7's integral of
F12(z, y) sigma(1, z) runs over z in [y, 1] (printed [0, 1]); n4 gains (q1/eps1) G1(1) in its
bracket; n5 = ((q1/eps1) g1(1) - h2 - h4)/q0 (printed q1/(eps1 q0)(g1(1) - h2 - h4)); N10 =
-H10/q0 (printed +H10/q0).

These routes act on continuous fields (callables of y) with Gauss–Legendre quadrature; they
serve as the cross-check of the direct law (U-dir) of :mod:`thermobeam.design.control`, which is
what the simulator uses.  The scalar c_1 of (gsz) is ``cz`` (the paper's ``q0 c1 + c0`` is
``q0 cz + c0``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from thermobeam._core.validation import boolean, instance, real
from thermobeam.design.kernels import ControllerKernels, InverseKernels
from thermobeam.errors import ParameterError

_G = 40


def _rule(a, b, G: int = _G):
    """Gauss–Legendre nodes (..., G) and weights on [a, b] (arrays broadcast)."""
    g, w = np.polynomial.legendre.leggauss(G)
    a = np.asarray(a, dtype=float)[..., None]
    b = np.asarray(b, dtype=float)[..., None]
    return a + (b - a) * (g + 1) / 2, (b - a) / 2 * w


def _dy(f: Callable, x: float, y: np.ndarray, h: float = 1e-4) -> np.ndarray:
    """d/dy f(x, y) by a fourth-order difference kept inside 0 <= y <= x."""
    y = np.asarray(y, dtype=float)
    c = np.clip(y, 2 * h, x - 2 * h)
    X = np.full_like(c, x)
    d = (-f(X, c + 2 * h) + 8 * f(X, c + h) - 8 * f(X, c - h) + f(X, c - 2 * h)) / (12 * h)
    return d


@dataclass
class State:
    """Continuous fields xi, eta, u (callables), their rates xi_t, eta_t, u_t, and X, d."""

    xi: Callable
    eta: Callable
    u: Callable
    xi_t: Callable
    eta_t: Callable
    u_t: Callable
    X: np.ndarray
    d: np.ndarray


def _int01(f: Callable, G: int = _G) -> float:
    y, w = _rule(0.0, 1.0, G)
    return float(np.sum(w * f(y)))


def beta(kernels, s: State, x: np.ndarray) -> np.ndarray:
    """(cxi2bt) at points x by quadrature (p split at its kink y = x).

    Parameters
    ----------
    kernels : ControllerKernels
        The controller kernels k, l, p, gamma, Upsilon.
    s : State
        The continuous fields xi, eta, u and the vectors X, d.
    x : array_like
        Points of [0, 1] (a scalar is one point).

    Returns
    -------
    numpy.ndarray
        beta at ``x``, shape (number of points,).
    """
    x = np.atleast_1d(np.asarray(x, dtype=float))
    Y, W = _rule(np.zeros_like(x), x)
    Xb = np.broadcast_to(x[:, None], Y.shape)
    ik = np.sum(W * kernels.k(Xb, Y) * s.xi(Y), axis=1)
    il = np.sum(W * kernels.l(Xb, Y) * s.eta(Y), axis=1)
    Y2, W2 = _rule(x, np.ones_like(x))
    ip = (np.sum(W * kernels.p(Xb, Y) * s.u(Y), axis=1)
          + np.sum(W2 * kernels.p(np.broadcast_to(x[:, None], Y2.shape), Y2) * s.u(Y2), axis=1))
    return (s.xi(x) + kernels.gamma(x) @ s.X - ik - il - ip + kernels.Upsilon(x) @ s.d)


def _check_kernels(kernels) -> None:
    instance("kernels", kernels, ControllerKernels,
             "the ControllerKernels of solve_controller_kernels")


def _check_state(s) -> None:
    instance("s", s, State, "a thermobeam.design.gains.State")


def u_direct(kernels, s: State, c1bar: float) -> float:
    """(U-dir) (docs/theory/control_law.md §1) on continuous fields; c1bar > 0 (eq:beta1).

    Parameters
    ----------
    kernels : ControllerKernels
        The controller kernels of ``solve_controller_kernels`` (their system gives the
        coefficients).
    s : State
        The continuous fields and their rates xi_t, eta_t, u_t, and X, d.
    c1bar : float
        The target system's damping c1bar > 0 (eq:beta1).

    Returns
    -------
    float
        The control U.
    """
    _check_kernels(kernels)
    _check_state(s)
    c1bar = real("c1bar", c1bar, positive=True)
    sy = kernels.system
    one = np.array([1.0])
    b1 = beta(kernels, s, one)[0]
    g1, u1 = kernels.gamma(one)[0], kernels.Upsilon(one)[0]
    xi0 = float(s.xi(np.array(0.0)))
    q0U = (-c1bar * b1 + sy.q1 * float(s.eta_t(one)[0])
           - (sy.c0 + sy.q0 * sy.cz) * float(s.xi(one)[0])
           - sy.c0 * sy.q1 * float(s.eta(one)[0]) - g1 @ (sy.A @ s.X + sy.B[:, 0] * xi0)
           + _int01(lambda y: kernels.k(np.ones_like(y), y) * s.xi_t(y))
           + _int01(lambda y: kernels.l(np.ones_like(y), y) * s.eta_t(y))
           + _int01(lambda y: kernels.p(np.ones_like(y), y) * s.u_t(y))
           - u1 @ sy.Ad @ s.d)
    return q0U / sy.q0


class AppendixGains:
    """h1..h6, H7..H10 (Appendix B) and n1..n6, N7..N10 (Appendix C) for given kernels.

    Checked: ``kernels`` from ``solve_controller_kernels`` and ``inverse`` =
    ``inverse_kernels(kernels)``; ``K`` the gain the kernels were solved for (gamma(0) = -K,
    (kerLGmab); A + B K Hurwitz, (gstx)); ``c1bar`` > 0 (eq:beta1); ``printed`` a bool."""

    def __init__(self, kernels, inverse, K, c1bar: float, printed: bool = False):
        _check_kernels(kernels)
        if not isinstance(inverse, InverseKernels) or inverse.forward is not kernels:
            raise ParameterError("inverse", "must be inverse_kernels(kernels) of these kernels",
                                 type(inverse).__name__)
        K = kernels.system.check_gain(K)
        if not np.allclose(K, kernels.K, rtol=1e-10, atol=0):
            raise ParameterError("K", f"differs from the K the kernels were solved for "
                                 f"({kernels.K.ravel().tolist()})", K.tolist())
        self.kernels, self.inverse = kernels, inverse
        self.c1bar = real("c1bar", c1bar, positive=True)
        self.printed = boolean("printed", printed)
        sy = self.sy = kernels.system
        self.K = K
        e1, e2 = sy.eps1, sy.eps2
        inv = inverse
        one = np.array([1.0])
        self.a = sy.q0 * sy.cz + sy.c0
        sig1 = lambda y: inv.sigma(np.ones_like(y), y)
        self.h1 = sy.c0 + sy.q0 * sy.cz - float(inv.rho(1.0, 1.0)) / e2
        self.h2 = (float(inv.rho(1.0, 0.0)) / e2 + inv.lambda_(one)[0] @ sy.B[:, 0]
                   - _int01(lambda y: sig1(y) * sy.g1(y)) / e1)
        self.h3 = float(inv.sigma(1.0, 1.0)) / e1 + (sy.c0 if printed else sy.c0 * sy.q1)
        self.h4 = -float(inv.sigma(1.0, 0.0)) / e1
        lam1, th1 = inv.lambda_(one)[0], inv.vartheta(one)[0]
        self.h5 = (lam1 @ (sy.A + sy.B @ self.K)
                   - np.array([_int01(lambda y, i=i: sig1(y) * self.D1cal(y)[..., i])
                               for i in range(sy.n)]) / e1
                   - self.a * lam1)
        self.h6 = (-np.array([_int01(lambda y, i=i: sig1(y) * self.D2cal(y)[..., i])
                              for i in range(sy.m)]) / e1
                   - self.a * th1 + th1 @ sy.Ad)

    # --- Appendix A --------------------------------------------------------------------------
    def _F1j(self, f1j, kernel, x, y):
        """f1j(x, y) + int_y^x f12(x, z) kernel(z, y) dz + c1(x) kernel(x, y) (mF11, mF12)."""
        sy = self.sy
        Z, W = _rule(y, x)
        Xb = np.broadcast_to(np.asarray(x, float)[..., None], Z.shape)
        Yb = np.broadcast_to(np.asarray(y, float)[..., None], Z.shape)
        return f1j(x, y) + np.sum(W * sy.f12(Xb, Z) * kernel(Z, Yb), -1) + sy.c1(x) * kernel(x, y)

    def F11(self, x, y):
        """F11(x, y) = f11(x, y) + int_y^x f12(x, z) sigma(z, y) dz + c1(x) sigma(x, y) (mF11).

        Parameters
        ----------
        x, y : array_like
            Points of the triangle 0 <= y <= x <= 1 (broadcast together).

        Returns
        -------
        numpy.ndarray
            The values, of the broadcast shape of ``x`` and ``y``.
        """
        return self._F1j(self.sy.f11, self.inverse.sigma, x, y)

    def F12(self, x, y):
        """F12(x, y) = f12(x, y) + int_y^x f12(x, z) rho(z, y) dz + c1(x) rho(x, y) (mF12).

        Parameters
        ----------
        x, y : array_like
            Points of the triangle 0 <= y <= x <= 1 (broadcast together).

        Returns
        -------
        numpy.ndarray
            The values, of the broadcast shape of ``x`` and ``y``.
        """
        return self._F1j(self.sy.f12, self.inverse.rho, x, y)

    def F13(self, x, y):
        """F13(x, y) = 1_{y<x} f13(x, y) + int_0^x f12(x, z) varrho(z, y) dz + c1(x) varrho(x, y)
        (mF13), for all y in [0, 1]; the step 1_{y<x} takes the value 1/2 at y = x.

        Parameters
        ----------
        x, y : array_like
            Points of [0, 1] (broadcast together).

        Returns
        -------
        numpy.ndarray
            The values, of the broadcast shape of ``x`` and ``y``.
        """
        sy, inv = self.sy, self.inverse
        x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        Z, W = _rule(np.zeros_like(x), x)
        Xb = np.broadcast_to(x[..., None], Z.shape)
        Yb = np.broadcast_to(y[..., None], Z.shape)
        step = np.where(y < x, 1.0, np.where(y == x, 0.5, 0.0))
        return (step * sy.f13(x, y) + np.sum(W * sy.f12(Xb, Z) * inv.varrho(Z, Yb), -1)
                + sy.c1(x) * inv.varrho(x, y))

    def D1cal(self, x):
        """D1(x) - int_0^x f12(x, y) lambda(y) dy + g1(x) K - c1(x) lambda(x) (mD1).

        Parameters
        ----------
        x : array_like
            Points of [0, 1].

        Returns
        -------
        numpy.ndarray
            The row at each point, shape ``x.shape + (n,)``.
        """
        sy, inv = self.sy, self.inverse
        x = np.asarray(x, float)
        Y, W = _rule(np.zeros_like(x), x)
        Xb = np.broadcast_to(x[..., None], Y.shape)
        lam = inv.lambda_(Y)
        return (sy.D1(x) - np.sum((W * sy.f12(Xb, Y))[..., None] * lam, axis=-2)
                + sy.g1(x)[..., None] * self.K[0] - sy.c1(x)[..., None] * inv.lambda_(x))

    def D2cal(self, x):
        """G1(x) - c1(x) vartheta(x) - int_0^x f12(x, y) vartheta(y) dy (mD2).

        Parameters
        ----------
        x : array_like
            Points of [0, 1].

        Returns
        -------
        numpy.ndarray
            The row at each point, shape ``x.shape + (m,)``.
        """
        sy, inv = self.sy, self.inverse
        x = np.asarray(x, float)
        Y, W = _rule(np.zeros_like(x), x)
        Xb = np.broadcast_to(x[..., None], Y.shape)
        th = inv.vartheta(Y)
        return (sy.G1(x) - sy.c1(x)[..., None] * inv.vartheta(x)
                - np.sum((W * sy.f12(Xb, Y))[..., None] * th, axis=-2))

    # --- Appendix B functions ------------------------------------------------------------------
    def H7(self, y):
        """H7(y) = a rho(1, y) + rho_y(1, y)/eps2 - c1(y) sigma(1, y)/eps1
        - (1/eps1) int_y^1 F12(z, y) sigma(1, z) dz (Appendix B; corrected limits, the printed
        ones are [0, 1]); a = q0 cz + c0, rho_y by a fourth-order difference.

        Parameters
        ----------
        y : array_like
            Points of [0, 1].

        Returns
        -------
        numpy.ndarray
            The values at ``y``, of the shape of ``y``.
        """
        sy, inv = self.sy, self.inverse
        y = np.asarray(y, float)
        # Printed over [0, 1]: F12 lives on z >= y, so that reading equals this one once F12 is
        # extended by zero (docs/theory/control_law.md §3); only the corrected limits are coded.
        Z, W = _rule(y, np.ones_like(y))
        Yb = np.broadcast_to(y[..., None], Z.shape)
        tail = np.sum(W * self.F12(Z, Yb) * inv.sigma(np.ones_like(Z), Z), -1)
        return (self.a * inv.rho(np.ones_like(y), y) + _dy(inv.rho, 1.0, y) / sy.eps2
                - sy.c1(y) * inv.sigma(np.ones_like(y), y) / sy.eps1 - tail / sy.eps1)

    def H8(self, y):
        """H8(y) = -sigma_y(1, y)/eps1 - (1/eps1) int_y^1 F11(z, y) sigma(1, z) dz
        + a sigma(1, y) (Appendix B); a = q0 cz + c0, sigma_y by a fourth-order difference.

        Parameters
        ----------
        y : array_like
            Points of [0, 1].

        Returns
        -------
        numpy.ndarray
            The values at ``y``, of the shape of ``y``.
        """
        sy, inv = self.sy, self.inverse
        y = np.asarray(y, float)
        Z, W = _rule(y, np.ones_like(y))
        Yb = np.broadcast_to(y[..., None], Z.shape)
        tail = np.sum(W * self.F11(Z, Yb) * inv.sigma(np.ones_like(Z), Z), -1)
        return (-_dy(inv.sigma, 1.0, y) / sy.eps1 - tail / sy.eps1
                + self.a * inv.sigma(np.ones_like(y), y))

    def H9(self, y):
        """H9(y) = -(1/eps1) int_0^1 F13(z, y) sigma(1, z) dz - sigma(1, y) mu1(y)/eps1
        + a varrho(1, y) (Appendix B); a = q0 cz + c0.

        Parameters
        ----------
        y : array_like
            Points of [0, 1].

        Returns
        -------
        numpy.ndarray
            The values at ``y``, of the shape of ``y``.
        """
        sy, inv = self.sy, self.inverse
        y = np.asarray(y, float)
        Z, W = _rule(np.zeros_like(y), np.ones_like(y))
        Yb = np.broadcast_to(y[..., None], Z.shape)
        tail = np.sum(W * self.F13(Z, Yb) * inv.sigma(np.ones_like(Z), Z), -1)
        return (-tail / sy.eps1 - inv.sigma(np.ones_like(y), y) * sy.mu1(y) / sy.eps1
                + self.a * inv.varrho(np.ones_like(y), y))

    def H10(self, y):
        """H10(y) = kappa0 varrho_y(1, y) (Appendix B), varrho_y by a fourth-order difference.

        Parameters
        ----------
        y : array_like
            Points of [0, 1].

        Returns
        -------
        numpy.ndarray
            The values at ``y``, of the shape of ``y``.
        """
        y = np.asarray(y, float)
        return self.sy.kappa0 * _dy(lambda a, b: self.inverse.varrho(np.ones_like(b), b), 1.0, y)

    # --- the two laws ----------------------------------------------------------------------------
    def u_h_route(self, s: State) -> float:
        """(Utag): U from (bet) with the h's, target states beta and eta.

        Parameters
        ----------
        s : State
            The continuous fields, their rates, and X, d.

        Returns
        -------
        float
            The control U.
        """
        _check_state(s)
        sy, c1bar = self.sy, self.c1bar
        one = np.array([1.0])
        b = lambda y: beta(self.kernels, s, y)
        u_y = lambda y: (s.u(y + 1e-5) - s.u(y - 1e-5)) / 2e-5
        q0U = (-(c1bar + self.h1) * b(one)[0] + sy.q1 * float(s.eta_t(one)[0])
               - self.h2 * b(np.array([0.0]))[0] - self.h3 * float(s.eta(one)[0])
               - self.h4 * float(s.eta(np.array(0.0))) - self.h5 @ s.X - self.h6 @ s.d
               - _int01(lambda y: self.H7(y) * b(y.ravel()).reshape(y.shape))
               - _int01(lambda y: self.H8(y) * s.eta(y))
               - _int01(lambda y: self.H9(y) * s.u(y))
               - _int01(lambda y: self.H10(y) * u_y(y)))
        return q0U / sy.q0

    def u_n_route(self, s: State) -> float:
        """(U(t)): the law in original states with the n's of Appendix C.

        Parameters
        ----------
        s : State
            The continuous fields, their rates, and X, d.

        Returns
        -------
        float
            The control U.
        """
        _check_state(s)
        sy, ker, c1bar, e1 = self.sy, self.kernels, self.c1bar, self.sy.eps1
        one, zero = np.array([1.0]), np.array([0.0])
        q0, q1 = sy.q0, sy.q1
        H7 = self.H7
        cH = c1bar + self.h1
        gam = lambda y: ker.gamma(y)
        ups = lambda y: ker.Upsilon(y)
        iH7g = np.array([_int01(lambda y, i=i: H7(y) * gam(y)[..., i]) for i in range(sy.n)])
        iH7u = np.array([_int01(lambda y, i=i: H7(y) * ups(y)[..., i]) for i in range(sy.m)])
        n1 = (-cH + (q1 / e1) * sy.c1(one)[0]) / q0
        n2 = -self.h3 / q0
        n3 = (-cH * gam(one)[0] + (q1 / e1) * sy.D1(one)[0] - self.h2 * gam(zero)[0]
              - self.h4 * sy.C[0] - self.h5 - iH7g) / q0
        n4 = (-cH * ups(one)[0] - self.h6 - iH7u - self.h2 * ups(zero)[0]
              + (0.0 if self.printed else (q1 / e1) * sy.G1(one)[0])) / q0
        if self.printed:
            n5 = q1 / (e1 * q0) * (sy.g1(one)[0] - self.h2 - self.h4)
        else:
            n5 = ((q1 / e1) * sy.g1(one)[0] - self.h2 - self.h4) / q0
        n6 = -q1 / (e1 * q0)

        def tail(kern, y, lo_zero=False):
            y = np.asarray(y, float)
            parts = ([(np.zeros_like(y), y), (y, np.ones_like(y))] if lo_zero
                     else [(y, np.ones_like(y))])
            total = 0.0
            for a, b in parts:
                Z, W = _rule(a, b)
                Yb = np.broadcast_to(y[..., None], Z.shape)
                total = total + np.sum(W * kern(Z, Yb) * H7(Z), -1)
            return total

        N7 = lambda y: (cH * ker.k(np.ones_like(y), y) + (q1 / e1) * sy.f12(1.0, y) - H7(y)
                        + tail(ker.k, y)) / q0
        N8 = lambda y: (cH * ker.l(np.ones_like(y), y) + (q1 / e1) * sy.f11(1.0, y)
                        - self.H8(y) + tail(ker.l, y)) / q0
        N9 = lambda y: (cH * ker.p(np.ones_like(y), y) + (q1 / e1) * sy.f13(1.0, y)
                        + tail(ker.p, y, lo_zero=True) - self.H9(y)) / q0
        sign = 1.0 if self.printed else -1.0
        N10 = lambda y: sign * self.H10(y) / q0
        h = 1e-4
        eta_x1 = float((25 * s.eta(one) - 48 * s.eta(one - h) + 36 * s.eta(one - 2 * h)
                        - 16 * s.eta(one - 3 * h) + 3 * s.eta(one - 4 * h))[0] / (12 * h))
        u_y = lambda y: (s.u(y + 1e-5) - s.u(y - 1e-5)) / 2e-5
        return float(n1 * s.xi(one)[0] + n2 * s.eta(one)[0] + n3 @ s.X + n4 @ s.d
                     + n5 * float(s.xi(np.array(0.0))) + n6 * eta_x1
                     + _int01(lambda y: N7(y) * s.xi(y)) + _int01(lambda y: N8(y) * s.eta(y))
                     + _int01(lambda y: N9(y) * s.u(y)) + _int01(lambda y: N10(y) * u_y(y)))
