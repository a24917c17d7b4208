"""Kernel checks that use no kernel equation: the definition-based residual and the round trip.

*Definition-based residual* (docs/theory/controller_kernels.md §7).  For a smooth state
(xi, eta, u, X, d) that satisfies the plant boundary conditions, beta(x) and beta_t(x) are
computed from the definition (cxi2bt) with the plant right-hand sides (gsxi), (gseta), (gxu),
(gsx), (gxd), by Gauss–Legendre quadrature of the kernel callables, and beta_x by a sixth-order
centred difference of beta.  The kernels are right iff ``eps2 beta_t - beta_x -> 0`` under
refinement (and beta(0) = xi(0) - K X).  Nothing here uses (kerK)–(kerPUpb).

Quadrature: the kernel integrals over [0, x] use the substitution y = x (1 - t^2), which keeps the
Gauss rule accurate for integrands with (x - y)^{3/2}, ... terms (the kernels' behaviour next to
the diagonal); p(x, .) is integrated separately on [0, x] and [x, 1] (kink at y = x).

*Round trip*: beta from (cxi2bt), then xi from (cbt2xi) with the inverse kernels; the difference
with the original xi is the discretisation error of the pair.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from thermobeam.model.system import MixedSystem

_FD = np.array([-1 / 60, 3 / 20, -3 / 4, 0.0, 3 / 4, -3 / 20, 1 / 60])


@dataclass
class ProbeState:
    """A smooth state satisfying (gsetab) and (gxub), with hand-coded derivatives.

    Defaults: the probe state of docs/theory/numerical_methods.md §5,
    xi = 0.5 + 0.3 sin 3y + 0.2 y^2, eta = xi(0) + C X + 0.4 sin 2y - 0.3 y^2 + 0.1 y^3,
    u = (1-y)(q d + p2 X) + y(1-y)(0.6 + 0.5 cos 4y), X = (0.7, -0.4, ...), d = (0.5, 0.8, ...).
    """

    X: np.ndarray
    d: np.ndarray
    xi: Callable
    xi_y: Callable
    eta: Callable
    eta_y: Callable
    u: Callable
    u_yy: Callable

    @classmethod
    def default(cls, system: MixedSystem) -> ProbeState:
        """The default probe state (class docstring) for ``system``.

        Parameters
        ----------
        system : MixedSystem
            The system: its n, m (X and d repeat (0.7, -0.4) and (0.5, 0.8) to length n, m)
            and C, q, p2 (the boundary values eta(0) = xi(0) + C X, u(0) = q d + p2 X).

        Returns
        -------
        ProbeState
            The state and its hand-coded derivatives.
        """
        s = system
        X = np.resize(np.array([0.7, -0.4]), s.n)
        d = np.resize(np.array([0.5, 0.8]), s.m)
        cX = float((s.C @ X)[0])
        ub = float((s.q @ d)[0] + (s.p2 @ X)[0])
        xi = lambda y: 0.5 + 0.3 * np.sin(3 * y) + 0.2 * y**2
        xi_y = lambda y: 0.9 * np.cos(3 * y) + 0.4 * y
        eta = lambda y: xi(0.0) + cX + 0.4 * np.sin(2 * y) - 0.3 * y**2 + 0.1 * y**3
        eta_y = lambda y: 0.8 * np.cos(2 * y) - 0.6 * y + 0.3 * y**2
        g = lambda y: 0.6 + 0.5 * np.cos(4 * y)
        u = lambda y: (1 - y) * ub + y * (1 - y) * g(y)

        def u_yy(y):
            gp, gpp = -2.0 * np.sin(4 * y), -8.0 * np.cos(4 * y)
            return -2.0 * g(y) + 2.0 * (1 - 2 * y) * gp + (y - y * y) * gpp

        return cls(X, d, xi, xi_y, eta, eta_y, u, u_yy)


def _gauss(G: int):
    u, w = np.polynomial.legendre.leggauss(G)
    return 0.5 * (u + 1.0), 0.5 * w


def plant_rates(system: MixedSystem, state: ProbeState, y: np.ndarray, G: int = 48):
    """xi_t, eta_t, u_t at the points y from (gsxi), (gseta), (gxu); X_t, d_t.

    Parameters
    ----------
    system : MixedSystem
        The system whose right-hand sides are evaluated.
    state : ProbeState
        The state.
    y : numpy.ndarray
        Points of [0, 1].
    G : int, default 48
        Gauss–Legendre points per integral.

    Returns
    -------
    xi_t, eta_t, u_t : numpy.ndarray
        The rates at ``y``, of the shape of ``y``.
    X_t : numpy.ndarray
        A X + B xi(0), shape (n,).
    d_t : numpy.ndarray
        Ad d, shape (m,).
    """
    s, st = system, state
    t, w = _gauss(G)
    shape = np.shape(y)
    y = np.ravel(np.asarray(y, dtype=float))
    Y = y[:, None] * t
    W = y[:, None] * w

    def vol(f, phi):
        return np.sum(W * f(np.broadcast_to(y[:, None], Y.shape), Y) * phi(Y), axis=1)

    xi0 = st.xi(0.0)
    xi_t = (st.xi_y(y) + s.c2(y) * st.eta(y) + s.D2(y) @ st.X + vol(s.f22, st.xi)
            + s.g2(y) * xi0 + vol(s.f21, st.eta) + s.mu2(y) * st.u(y) + vol(s.f23, st.u)
            + s.G2(y) @ st.d) / s.eps2
    eta_t = (-st.eta_y(y) + s.c1(y) * st.xi(y) + s.D1(y) @ st.X + vol(s.f12, st.xi)
             + s.g1(y) * xi0 + vol(s.f11, st.eta) + s.mu1(y) * st.u(y) + vol(s.f13, st.u)
             + s.G1(y) @ st.d) / s.eps1
    u_t = s.kappa0 * st.u_yy(y)
    Xt = s.A @ st.X + s.B[:, 0] * xi0
    dt = s.Ad @ st.d
    return xi_t.reshape(shape), eta_t.reshape(shape), u_t.reshape(shape), Xt, dt


def transform(kernels, x: np.ndarray, fxi: Callable, feta: Callable, fu: Callable,
              X: np.ndarray, d: np.ndarray, G: int = 48) -> np.ndarray:
    """beta(x) of (cxi2bt) for fields fxi, feta, fu (callables) and vectors X, d.

    Parameters
    ----------
    kernels : ControllerKernels
        The controller kernels (callables k, l, p, gamma, Upsilon; ``system`` and ``K``).
    x : numpy.ndarray
        Points of [0, 1], shape (P,).
    fxi, feta, fu : callable
        The fields xi, eta, u, vectorised in y.
    X : numpy.ndarray
        The ODE state, shape (n,).
    d : numpy.ndarray
        The disturbance state, shape (m,).
    G : int, default 48
        Gauss–Legendre points per integral.

    Returns
    -------
    numpy.ndarray
        beta at ``x``, shape (P,).
    """
    t, w = _gauss(G)
    x = np.asarray(x, dtype=float)
    xb = x[:, None]
    # int_0^x k(x, y) f(y) dy with y = x (1 - t^2): smooth for (x - y)^{m/2} kernels
    Y = xb * (1.0 - t**2)
    W = xb * 2.0 * t * w
    Xb = np.broadcast_to(xb, Y.shape)
    ik = np.sum(W * kernels.k(Xb, Y) * fxi(Y), axis=1)
    il = np.sum(W * kernels.l(Xb, Y) * feta(Y), axis=1)
    Y1, W1 = xb * t, xb * w
    Y2, W2 = xb + (1.0 - xb) * t, (1.0 - xb) * w
    ip = np.sum(W1 * kernels.p(np.broadcast_to(xb, Y1.shape), Y1) * fu(Y1), axis=1) \
        + np.sum(W2 * kernels.p(np.broadcast_to(xb, Y2.shape), Y2) * fu(Y2), axis=1)
    return fxi(x) + kernels.gamma(x) @ X - ik - il - ip + kernels.Upsilon(x) @ d


def definition_residual(kernels, x: np.ndarray | None = None, state: ProbeState | None = None,
                        dx: float = 2e-3) -> dict:
    """``eps2 beta_t - beta_x`` at the points x (default 40 points in [0.2, 0.98]).

    Returns ``{"x", "residual", "beta", "beta0_defect"}`` (beta0_defect = beta(0) - xi(0) + K X).

    Parameters
    ----------
    kernels : ControllerKernels
        The controller kernels (callables k, l, p, gamma, Upsilon; ``system`` and ``K``).
    x : numpy.ndarray, optional
        Points of [0, 1]; None (default): 40 points in [0.2, 0.98].
    state : ProbeState, optional
        The probe state; None (default): :meth:`ProbeState.default` of the kernels' system.
    dx : float, default 2e-3
        The step of the sixth-order centred difference for beta_x (its points clipped to
        [0, 1]).

    Returns
    -------
    dict
        ``"x"``, ``"residual"`` (eps2 beta_t - beta_x at x), ``"beta"`` (at x) and
        ``"beta0_defect"`` (a float).
    """
    s = kernels.system
    st = state or ProbeState.default(s)
    x = np.linspace(0.2, 0.98, 40) if x is None else np.asarray(x, dtype=float)
    xi_t = lambda y: plant_rates(s, st, y)[0]
    eta_t = lambda y: plant_rates(s, st, y)[1]
    u_t = lambda y: plant_rates(s, st, y)[2]
    _, _, _, Xt, dt = plant_rates(s, st, np.array([0.5]))
    beta_t = transform(kernels, x, xi_t, eta_t, u_t, Xt, dt)
    beta = lambda z: transform(kernels, z, st.xi, st.eta, st.u, st.X, st.d)
    beta_x = sum(c * beta(np.clip(x + (k - 3) * dx, 0.0, 1.0)) for k, c in enumerate(_FD)) / dx
    b0 = beta(np.array([0.0]))[0] - (st.xi(0.0) - float(kernels.K[0] @ st.X))
    return {"x": x, "residual": s.eps2 * beta_t - beta_x, "beta": beta(x), "beta0_defect": b0}


def round_trip(kernels, inverse, x: np.ndarray | None = None, state: ProbeState | None = None,
               G: int = 48) -> dict:
    """xi -> beta (cxi2bt) -> xi (cbt2xi); returns ``{"x", "xi", "xi_back", "error"}``.

    Parameters
    ----------
    kernels : ControllerKernels
        The controller kernels (callables k, l, p, gamma, Upsilon; ``system`` and ``K``).
    inverse : InverseKernels
        The inverse kernels rho, sigma, varrho, lambda, vartheta of ``kernels``.
    x : numpy.ndarray, optional
        Points of [0, 1]; None (default): 41 points from 0 to 1.
    state : ProbeState, optional
        The probe state; None (default): :meth:`ProbeState.default` of the kernels' system.
    G : int, default 48
        Gauss–Legendre points per integral.

    Returns
    -------
    dict
        ``"x"``, ``"xi"`` (the original xi at x), ``"xi_back"`` (after the round trip) and
        ``"error"`` = xi_back - xi.
    """
    s = kernels.system
    st = state or ProbeState.default(s)
    x = np.linspace(0.0, 1.0, 41) if x is None else np.asarray(x, dtype=float)
    t, w = _gauss(G)
    # beta is needed at the Gauss points of the inverse integrals: evaluate it there directly
    beta = lambda z: transform(kernels, np.ravel(z), st.xi, st.eta, st.u, st.X,
                               st.d).reshape(np.shape(z))
    xb = x[:, None]
    Y = xb * (1.0 - t**2)
    W = xb * 2.0 * t * w
    Xb = np.broadcast_to(xb, Y.shape)
    ir = np.sum(W * inverse.rho(Xb, Y) * beta(Y), axis=1)
    isg = np.sum(W * inverse.sigma(Xb, Y) * st.eta(Y), axis=1)
    Y1, W1 = xb * t, xb * w
    Y2, W2 = xb + (1.0 - xb) * t, (1.0 - xb) * w
    iv = np.sum(W1 * inverse.varrho(np.broadcast_to(xb, Y1.shape), Y1) * st.u(Y1), axis=1) \
        + np.sum(W2 * inverse.varrho(np.broadcast_to(xb, Y2.shape), Y2) * st.u(Y2), axis=1)
    xi_back = beta(x) - inverse.lambda_(x) @ st.X + ir + isg + iv - inverse.vartheta(x) @ st.d
    return {"x": x, "xi": st.xi(x), "xi_back": xi_back, "error": xi_back - st.xi(x)}
