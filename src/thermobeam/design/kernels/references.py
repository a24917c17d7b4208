"""Closed-form references for the kernel solvers (independent of them: no grid, no shared code).

* :func:`constant_case_picard` — constant c1, c2, nothing else, n = 1, A = 0
  (docs/theory/controller_kernels.md §7; exact rational values: scripts/constant_case_exact.py).
  In s = x - y, w = r x + y the kernel system becomes k_w = r c1/(1+r) l,
  l_s = c2/(1+r) k with l(0, w) = -c2/(1+r) (diagonal), k(s, r s) = r l(s, r s) - eps2 gamma(s) B
  (y = 0) and gamma(x) = -K - r C int_0^x l(t, r t) dt; successive approximations are exact
  polynomial arithmetic in (s, w) (numpy.polynomial, double precision).
* :func:`point_source_series` — only mu2 != 0 (constant), X-path off: k = l = 0 and p is the
  response to the moving point source (docs/theory/controller_kernels.md §7): closed-form modes
  a_n(x) = -2 mu2 [lambda_n sin(n pi x) - n pi cos(n pi x) + n pi e^{-lambda_n x}]/(lambda_n^2
  + n^2 pi^2), summed with the quasi-static part subtracted.
* :func:`step_source_series` — only f23 = const != 0, X-path off: k = l = 0, H = -f23 on y < x:
  sine modes in closed form, summed the same way.
"""

from __future__ import annotations

import numpy as np
from numpy.polynomial import polynomial as P


def _restrict_to_line(c: np.ndarray, slope: float) -> np.ndarray:
    """1-D coefficients of q(s) = c(s, slope * s) for 2-D coefficients c[i, j] (s^i w^j)."""
    ni, nj = c.shape
    out = np.zeros(ni + nj - 1)
    for i in range(ni):
        for j in range(nj):
            out[i + j] += c[i, j] * slope**j
    return out


def constant_case_picard(eps1: float, eps2: float, c1: float, c2: float, B: float, C: float,
                         K: float, sweeps: int = 40):
    """Successive approximations for the constant-coefficient case (A = 0, n = 1).

    Returns callables ``k(x, y)``, ``l(x, y)``, ``gamma(x)`` and the last sup-change of the
    coefficients.

    Parameters
    ----------
    eps1, eps2 : float
        The coefficients eps1, eps2 > 0 (r = eps2/eps1).
    c1, c2 : float
        The constant coefficients c1, c2.
    B, C : float
        The scalars B and C (n = 1).
    K : float
        The gain, gamma(0) = -K (kerLGmab).
    sweeps : int, default 40
        The most successive approximations (they stop early once the change is below 1e-16).

    Returns
    -------
    k, l : callable
        ``k(x, y)``, ``l(x, y)``, vectorised (broadcasting) polynomials.
    gamma : callable
        ``gamma(x)``, a vectorised polynomial.
    change : float
        The last sup-change of the polynomial coefficients.
    """
    r = eps2 / eps1
    al, be = r * c1 / (1 + r), c2 / (1 + r)
    k = np.zeros((1, 1))
    l = np.zeros((1, 1))
    g = np.array([-K])
    change = np.inf
    def add1(u, v):
        out = np.zeros(max(len(u), len(v)))
        out[: len(u)] += u
        out[: len(v)] += v
        return out

    for _ in range(sweeps):
        # l = -c2/(1+r) + be int_0^s k ds'   (characteristic of (kerL) from the diagonal s = 0)
        l_new = be * P.polyint(k, axis=0)
        l_new[0, 0] += -c2 / (1 + r)
        # gamma(x) = -K - r C int_0^x l(t, r t) dt                      (kerGma), A = 0
        lb = _restrict_to_line(l, r)
        g_new = -r * C * P.polyint(lb)
        g_new[0] += -K
        # k = kb(s) + al int_{r s}^{w} l(s, w') dw',  kb(s) = r l(s, r s) - eps2 gamma(s) B (kerKb)
        Lw = P.polyint(l, axis=1)
        kb = add1(r * lb, -eps2 * B * np.asarray(g))
        col = add1(kb, -al * _restrict_to_line(Lw, r))
        k_new = _pad(al * Lw, (max(Lw.shape[0], col.size), Lw.shape[1]))
        k_new[: col.size, 0] += col
        change = max(_diff(k_new, k), _diff(l_new, l),
                     _diff(np.atleast_2d(g_new), np.atleast_2d(g)))
        k, l, g = k_new, l_new, g_new
        if change < 1e-16:
            break

    def kf(x, y):
        x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        return P.polyval2d(x - y, r * x + y, k)

    def lf(x, y):
        x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        return P.polyval2d(x - y, r * x + y, l)

    def gf(x):
        return P.polyval(np.asarray(x, float), g)

    return kf, lf, gf, change


def _pad(a: np.ndarray, shape) -> np.ndarray:
    out = np.zeros(shape)
    out[: a.shape[0], : a.shape[1]] = a
    return out


def _diff(a: np.ndarray, b: np.ndarray) -> float:
    s = (max(a.shape[0], b.shape[0]), max(a.shape[1], b.shape[1]))
    return float(np.abs(_pad(a, s) - _pad(b, s)).max())


def point_source_series(mu2: float, Dh: float, x: np.ndarray, y: np.ndarray,
                        n_modes: int = 200_000) -> tuple[np.ndarray, np.ndarray]:
    """p(x, y) (outer grid x-by-y) and p_y(x, 0) for the point source alone
    (docs/theory/controller_kernels.md §7).

    Quasi-static part -(mu2/Dh) G0(y, x) in closed form, the remainder a_n + 2 mu2 sin(n pi x)
    / lambda_n summed over ``n_modes`` modes.

    Parameters
    ----------
    mu2 : float
        The constant coefficient mu2 (point-source strength).
    Dh : float
        Dh = eps2 kappa0, > 0.
    x, y : numpy.ndarray
        The points x and y of the outer grid (scalars allowed).
    n_modes : int, default 200_000
        The sine modes summed.

    Returns
    -------
    p : numpy.ndarray
        p(x_i, y_j), shape (x.size, y.size).
    p_y0 : numpy.ndarray
        p_y(x_i, 0), shape (x.size,).
    """
    x = np.atleast_1d(np.asarray(x, float))
    y = np.atleast_1d(np.asarray(y, float))
    p_out = np.zeros((x.size, y.size))
    f_out = np.zeros(x.size)
    n = np.arange(1, n_modes + 1, dtype=float)
    w = n * np.pi
    lam = Dh * w**2
    for i, xx in enumerate(x):
        a = -2 * mu2 * (lam * np.sin(w * xx) - w * np.cos(w * xx) + w * np.exp(-lam * xx)) \
            / (lam**2 + w**2)
        rem = a + 2 * mu2 * np.sin(w * xx) / lam
        G0 = np.where(y <= xx, y * (1 - xx), xx * (1 - y))
        p_out[i] = -(mu2 / Dh) * G0 + np.sin(np.outer(y, w)) @ rem
        f_out[i] = -(mu2 / Dh) * (1 - xx) + rem @ w
    return p_out, f_out


def step_source_series(f23: float, Dh: float, x: np.ndarray, y: np.ndarray,
                       n_modes: int = 200_000) -> tuple[np.ndarray, np.ndarray]:
    """p(x, y) and p_y(x, 0) for the source H = -f23 on y < x alone (k = l = 0).

    Parameters
    ----------
    f23 : float
        The constant coefficient f23.
    Dh : float
        Dh = eps2 kappa0, > 0.
    x, y : numpy.ndarray
        The points x and y of the outer grid (scalars allowed).
    n_modes : int, default 200_000
        The sine modes summed.

    Returns
    -------
    p : numpy.ndarray
        p(x_i, y_j), shape (x.size, y.size).
    p_y0 : numpy.ndarray
        p_y(x_i, 0), shape (x.size,).
    """
    c = -f23
    x = np.atleast_1d(np.asarray(x, float))
    y = np.atleast_1d(np.asarray(y, float))
    p_out = np.zeros((x.size, y.size))
    f_out = np.zeros(x.size)
    n = np.arange(1, n_modes + 1, dtype=float)
    w = n * np.pi
    lam = Dh * w**2
    for i, xx in enumerate(x):
        b = 2 * c * (1 - np.cos(w * xx)) / w
        I = (lam * np.cos(w * xx) + w * np.sin(w * xx) - lam * np.exp(-lam * xx)) / (lam**2 + w**2)
        a = (2 * c / w) * ((1 - np.exp(-lam * xx)) / lam - I)
        rem = a - b / lam
        # quasi-static part (1/Dh) int_0^x G0(y, s) c ds
        qs = np.where(y < xx, (1 - y) * c * y**2 / 2 + y * c * ((xx - y) - (xx**2 - y**2) / 2),
                      (1 - y) * c * xx**2 / 2) / Dh
        p_out[i] = qs + np.sin(np.outer(y, w)) @ rem
        f_out[i] = c * (xx - xx**2 / 2) / Dh + rem @ w
    return p_out, f_out
