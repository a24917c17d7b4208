"""The heat-type kernel p of (kerP), (kerPb): a sine-mode solver, exact in y, high order in x.

Problem ((K6) of docs/theory/controller_kernels.md §4; ``Dh = eps2 kappa0``)::

    p_x = Dh p_yy + 1_{y<x} H(x, y) - mu2(x) delta(y - x),   0 <= x, y <= 1,
    p(x, 0) = p(x, 1) = 0,   p(0, y) = 0.

x plays the role of time.  p is continuous with a jump of p_y across y = x (the moving point
source) and p_y(x, 0) has a jump at x = 0 and a sqrt(x) layer
(docs/theory/controller_kernels.md §6).  All of this lives in the *sum over modes*: each sine mode

    a_n' = -lambda_n a_n + b_n(x),  lambda_n = Dh (n pi)^2,
    b_n(x) = 2 int_0^x H(x, y) sin(n pi y) dy - 2 mu2(x) sin(n pi x)

is smooth in x, so it is integrated exactly by an exponential integrator with b_n replaced by
its degree-p Lagrange interpolant in x (stencils as in :mod:`.stencils`).  Then

* the **quasi-static part** ``b_n / lambda_n`` is summed in closed form in physical space
  (point source: ``-(mu2(x)/Dh) G0(y, x)``; the H source: ``(1/Dh) int_0^x G0(y, s) H(x, s) ds``,
  ``G0`` the Green's function of -d^2/dy^2 with Dirichlet ends), and only the remainders
  ``a_n - b_n/lambda_n`` are summed over modes, which decay like n^-3 (point source) and n^-4;
* ``b_n`` of the H part is the exact sine moment of the piecewise degree-p interpolant of
  ``H(x_i, .)`` on its row (Filon-type weights), so it is accurate for every n, not only n << N;
* the point-source modes use ``sin(n pi x) = Im e^{i n pi x}`` with the exponential carried
  exactly (complex exponential-integrator weights), so they are accurate for any n.

What the fixed point for (k, l, gamma) needs is only the **moment**
``M(x) = int_0^1 (1 - y) p(x, y) dy``: from (kerP) with the weight 1 - y,

    Dh p_y(x, 0) = -M'(x) + Q(x),   Q(x) = int_0^x (1 - y) H(x, y) dy - mu2(x) (1 - x),

so the flux forcing of (kerGma)/(kerUp) integrates by parts into terms in M and Q, both smooth
enough for high-order quadrature; the conditionally convergent flux series is never needed in
the loop.  The flux itself (``p_y(x, 0)``, an output) is summed with the analytic quasi-static
part and the closed-form tail of the point-source modes.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from math import comb, factorial

import numpy as np
from scipy.special import zeta

from thermobeam._core.readonly import readonly
from thermobeam.design.kernels.quadrature import VolterraOperator, row_cumulative
from thermobeam.design.kernels.singular import EXPONENTS, K_FIT, muntz_inverse, muntz_pinv
from thermobeam.design.kernels.stencils import centre, lagrange_derivative_weights

_GL64_U, _GL64_W = np.polynomial.legendre.leggauss(80)


def _g1(y):
    """``int_0^1 (1 - s) G0(s, y) ds``: the moment of the quasi-static Green's function."""
    return y / 3.0 - y**2 / 2.0 + y**3 / 6.0

_GL64_U = 0.5 * (_GL64_U + 1.0)
_GL64_W = 0.5 * _GL64_W


def _local_basis_coefficients(p: int) -> np.ndarray:
    """``coef[t, s, k]``: l_s(t + u) = sum_k coef[t, s, k] u^k, Lagrange basis on nodes 0..p."""
    nodes = np.arange(p + 1, dtype=float)
    V = np.vander(nodes, p + 1, increasing=True)  # rows: nodes, cols: powers
    Cinv = np.linalg.inv(V)  # l_s(x) = sum_k Cinv[k, s] x^k
    coef = np.zeros((p, p + 1, p + 1))

    for t in range(p):
        # x = t + u: x^k = sum_j comb(k, j) t^(k-j) u^j
        shift = np.zeros((p + 1, p + 1))
        for k in range(p + 1):
            for j in range(k + 1):
                shift[k, j] = comb(k, j) * t ** (k - j)
        coef[t] = (Cinv.T @ shift)  # [s, j]
    return coef


def psi_moments(z: np.ndarray, kmax: int) -> np.ndarray:
    """``psi[k] = int_0^1 exp(-z (1 - u)) u^k du`` for k = 0..kmax (z real >= 0 or complex,
    Re z >= 0).

    Taylor series for |z| <= 1, 80-point Gauss–Legendre for 1 < |z| <= 40, the stable forward
    recurrence of the phi-functions for |z| > 40.

    Parameters
    ----------
    z : numpy.ndarray
        The arguments (real >= 0 or complex with Re z >= 0), any shape.
    kmax : int
        The highest power k.

    Returns
    -------
    numpy.ndarray
        psi, shape ``(kmax + 1,) + z.shape`` (complex if ``z`` is).
    """
    z = np.asarray(z)
    dtype = np.result_type(z.dtype, np.float64)
    out = np.zeros((kmax + 1,) + z.shape, dtype=dtype)
    az = np.abs(z)
    small = az <= 1.0
    mid = (az > 1.0) & (az <= 40.0)
    big = az > 40.0

    if np.any(small):
        zs = z[small]
        for k in range(kmax + 1):
            acc = np.zeros(zs.shape, dtype=dtype)
            term = np.full(zs.shape, 1.0 / factorial(k + 1), dtype=dtype)
            for j in range(40):
                acc = acc + term
                term = term * (-zs) / (k + j + 2)
            out[k][small] = factorial(k) * acc
    if np.any(mid):
        zm = z[mid]
        E = np.exp(-np.multiply.outer(zm, 1.0 - _GL64_U))  # (..., G)
        Wk = np.stack([_GL64_W * _GL64_U**k for k in range(kmax + 1)], axis=1)
        vals = E.real @ Wk + 1j * (E.imag @ Wk) if np.iscomplexobj(E) else E @ Wk
        for k in range(kmax + 1):
            out[k][mid] = vals[..., k]
    if np.any(big):
        w = -z[big]
        phi = np.exp(w)  # phi_0
        for k in range(kmax + 1):
            phi = (phi - 1.0 / factorial(k)) / w  # phi_{k+1}
            out[k][big] = factorial(k) * phi
    return out


def _fourier_moments(theta: np.ndarray, kmax: int) -> np.ndarray:
    """``mu[k] = int_0^1 u^k exp(i theta u) du`` (Gauss–Legendre, theta <= ~50)."""
    arg = np.multiply.outer(theta, _GL64_U)
    Wk = np.stack([_GL64_W * _GL64_U**k for k in range(kmax + 1)], axis=1)  # (G, k)
    return (np.cos(arg) @ Wk + 1j * (np.sin(arg) @ Wk)).T


def _power_fourier_moments(theta: np.ndarray, L: float, exponents) -> np.ndarray:
    """``mu[beta, n] = int_0^L t^beta e^{-i theta_n t} dt`` for t^beta with half-integer beta.

    [0, 1] with t = u^2 (smooth integrand), then unit intervals with Gauss–Legendre.
    """
    ex = np.asarray(exponents, dtype=float)
    out = np.zeros((ex.size, theta.size), dtype=complex)
    gu, gw = np.polynomial.legendre.leggauss(24)
    gu = 0.5 * (gu + 1.0)
    gw = 0.5 * gw
    for a in range(int(np.ceil(L))):
        b = min(a + 1.0, L)
        if a == 0:
            u = np.sqrt(b) * gu
            t = u**2
            w = np.sqrt(b) * gw * 2.0 * u
        else:
            t = a + (b - a) * gu
            w = (b - a) * gw
        E = np.exp(-1j * np.multiply.outer(t, theta))  # (G, n)
        P = t[None, :] ** ex[:, None]  # (beta, G)
        out += (P * w[None, :]) @ E
    return out


def _row_stencils(L: int, p: int):
    """Stencil start and in-stencil position of every interval of a row with nodes 0..L."""
    q = np.arange(L)
    deg = min(p, L)
    st = np.clip(q - centre(deg), 0, L - deg)
    return q, st, q - st, deg


@lru_cache(maxsize=256)
def _tail_by_residue(n_max: int, P: int, k: int) -> np.ndarray:
    """``T[r] = sum_{n > n_max, n = r mod P} n^-k`` (Hurwitz zeta), r = 0..P-1.

    Trigonometric factors sin(n pi x_i), cos(n pi x_i) on a grid x_i = i X/N with 2N/X = P an
    integer depend on n only through n mod P, so a tail sum over all n > n_max folds onto P
    residues exactly.
    """
    r = np.arange(P)
    n0 = r + P * ((n_max - r) // P + 1)  # smallest n > n_max with n = r (mod P)
    return readonly(zeta(float(k), n0 / P) / float(P) ** k)


_BERNOULLI = {
    2: lambda t: t**2 - t + 1.0 / 6.0,
    3: lambda t: t**3 - 1.5 * t**2 + 0.5 * t,
    4: lambda t: t**4 - 2 * t**3 + t**2 - 1.0 / 30.0,
    5: lambda t: t**5 - 2.5 * t**4 + 5.0 / 3.0 * t**3 - t / 6.0,
    6: lambda t: t**6 - 3 * t**5 + 2.5 * t**4 - 0.5 * t**2 + 1.0 / 42.0,
}


@lru_cache(maxsize=32)
def _node_trig_tails(N: int, X: float, n_max: int) -> dict:
    """:func:`_trig_tail` at theta = pi x_i on the grid x_i = i X/N, divided by pi^k, for
    k = 2..6: they depend on the grid only, so every diffusivity shares them."""
    th = np.pi * np.linspace(0.0, X, N + 1)
    return readonly({k: _trig_tail(th, k, n_max) / np.pi**k for k in range(2, 7)})


def _trig_tail(theta: np.ndarray, k: int, n_max: int) -> np.ndarray:
    """``sum_{n > n_max} cos(n theta)/n^k`` (k even) or ``sin(n theta)/n^k`` (k odd).

    Closed forms by Bernoulli polynomials (theta reduced to [0, 2 pi), sine odd) minus the
    partial sums up to n_max.
    """
    theta = np.asarray(theta, dtype=float)
    t = np.mod(theta, 2 * np.pi) / (2 * np.pi)
    half = (k - 1) // 2 if k % 2 else k // 2
    sign = (-1.0) ** (half - 1)
    full = sign * (2 * np.pi) ** k / (2.0 * factorial(k)) * _BERNOULLI[k](t)
    n = np.arange(1, n_max + 1, dtype=float)
    trig = np.cos if k % 2 == 0 else np.sin
    part = trig(np.multiply.outer(theta, n)) @ (1.0 / n**k)
    return full - part


@lru_cache(maxsize=16)
def _filon_tables(N: int, X: float, p: int, Nm: int) -> dict:
    # the Filon weights and row integrals depend on the grid, not on Dh: a new operating point
    # (another eps2 or kappa0) reuses them
    return readonly(HeatKernelSolver._build_filon_tables(N, X, p, Nm))


@lru_cache(maxsize=16)
def _heat_tables(N: int, X: float, Dh: float, p: int, Nm: int, Nmd: int) -> dict:
    tables = dict(_filon_tables(N, X, p, Nm))
    tables.update(HeatKernelSolver._build_march_tables(N, X, Dh, p, Nm, Nmd))
    return readonly(tables)


@dataclass
class HeatResult:
    """Outputs of the p-solver on the grid (see :class:`HeatKernelSolver.finish`)."""

    p: np.ndarray  # p(x_i, y_m), (N+1, N+1)
    p_y0: np.ndarray  # p_y(x_i, 0); entry 0 is the right limit -mu2(0)/Dh
    M: np.ndarray  # int (1-y) p dy
    Q: np.ndarray  # int_0^x (1-y) H dy - mu2 (1-x)
    cache: dict | None = None


class HeatKernelSolver:
    """Sine-mode solver of (kerP) on the uniform grid x_i = y_i = i/N; see the module docstring.

    ``n_modes`` modes carry the H source (default 2N), ``n_modes_delta`` the point source (default
    8N); both only sum *remainders* after the closed-form quasi-static part.
    """

    def __init__(self, N: int, Dh: float, mu2: np.ndarray, p: int = 5,
                 n_modes: int | None = None, n_modes_delta: int | None = None, X: float = 1.0):
        self.N, self.Dh, self.p = int(N), float(Dh), int(p)
        self.X = float(X)
        self.h = self.X / self.N
        self.x = np.linspace(0.0, self.X, self.N + 1)
        # period (in n) of sin(n pi x_i) on this grid, for the folded tail sums
        P = 2.0 * self.N / self.X
        self.P = round(P)
        if abs(P - self.P) > 1e-9:
            raise ValueError("2 N / X must be an integer")
        self.mu2 = np.asarray(mu2, dtype=float)
        self.Nm = int(n_modes) if n_modes else 2 * self.N
        self.Nmd = int(n_modes_delta) if n_modes_delta else 8 * self.N
        if self.Nm > 15 * self.N:
            raise ValueError("n_modes must be <= 15 N (Filon moments by Gauss–Legendre)")
        self._coef = _local_basis_coefficients(self.p)
        # everything that depends on (N, X, Dh, p, modes) only is built once and shared
        tab = _heat_tables(self.N, self.X, self.Dh, self.p, self.Nm, self.Nmd)
        self.__dict__.update(tab)
        # the weights of each step's interval position, gathered once per solver (about
        # N / (p + 1) times the size of the weights themselves, so not kept with the tables)
        self._Ew_steps, self._Ewc_steps = self._steps(self.Ew), self._steps(self.Ewc)
        self._solve_delta()

    # ------------------------------------------------------------------ tables
    @classmethod
    def _table_builder(cls, N, X, p, Nm, Dh=None, Nmd=None) -> HeatKernelSolver:
        self = cls.__new__(cls)
        self.N, self.X, self.Dh, self.p, self.Nm, self.Nmd = N, X, Dh, p, Nm, Nmd
        self.h = X / N
        self.x = np.linspace(0.0, X, N + 1)
        self.P = round(2.0 * N / X)
        self._coef = _local_basis_coefficients(p)
        return self

    @classmethod
    def _build_filon_tables(cls, N, X, p, Nm) -> dict:
        self = cls._table_builder(N, X, p, Nm)
        self._setup_filon()
        # corner-exact row integrals of H against (1 - y) and g1(y) = int (1-s) G0(s, y) ds
        self._rows = VolterraOperator(N, p, [], [lambda y: 1.0 - y, _g1], X=X)
        # per sweep: the oscillation e^{i n pi x} of the modes, and the split of a row at y = x
        self._eix = np.exp(1j * np.multiply.outer(self.x, np.arange(1, Nm + 1) * np.pi))
        Xg, Yg = np.meshgrid(self.x, self.x, indexing="ij")
        self._lower, self._y_minus_x = Yg <= Xg, Yg - Xg
        keep = ("theta", "W", "L0", "ncorr", "Cl", "Cr", "ncorr_r", "short_rows", "E", "_rows",
                "_eix", "_lower", "_y_minus_x")
        return {k: getattr(self, k) for k in keep if hasattr(self, k)}

    @classmethod
    def _build_march_tables(cls, N, X, Dh, p, Nm, Nmd) -> dict:
        self = cls._table_builder(N, X, p, Nm, Dh, Nmd)
        self._setup_march()
        n = np.arange(1, Nmd + 1)
        lam = Dh * (n * np.pi) ** 2
        self._delta_Ewc = self._ei_weights((lam + 1j * n * np.pi) * self.h)
        keep = ("lam", "omega", "Ew", "Ewc", "_dback", "rho", "_low", "_step_st", "_step_t",
                "_delta_Ewc")
        return {k: getattr(self, k) for k in keep}

    # ------------------------------------------------------------------ x-march
    def _step_stencils(self):
        """Steps i = 1..N: the first node of each step's stencil, and its interval's position
        in it."""
        N, p = self.N, self.p
        i = np.arange(1, N + 1)
        st = np.clip(i - 1 - centre(p), 0, N - p)
        return st, (i - 1) - st

    def _ei_weights(self, z: np.ndarray) -> np.ndarray:
        """``Ew[t, s, n] = h int_0^1 exp(-z_n (1-u)) l_s(t+u) du`` (interval at position t)."""
        psi = psi_moments(z, self.p)  # (k, n)
        return self.h * np.einsum("tsk,kn->tsn", self._coef, psi)

    def _setup_march(self):
        n = np.arange(1, self.Nm + 1)
        self.lam = self.Dh * (n * np.pi) ** 2
        self.omega = n * np.pi
        self._step_st, self._step_t = self._step_stencils()
        self.Ew = self._ei_weights(self.lam * self.h)
        self.Ewc = self._ei_weights((self.lam + 1j * self.omega) * self.h)

        nodes = self.N - np.arange(self.p + 1, dtype=float)  # backward stencil i, i-1, ..., i-p
        self._dback = lagrange_derivative_weights(nodes, np.float64(self.N))
        self.rho = np.exp(-self.lam * self.h)
        self._low = np.nonzero(self.lam * self.h <= 40.0)[0]

    def _steps(self, Ew: np.ndarray) -> tuple[np.ndarray, ...]:
        """``out[s][i - 1] = Ew[t_i, s]``: the weights of step i's position t_i in its stencil,
        one contiguous array (N, modes) per stencil node s."""
        return tuple(Ew[self._step_t, s, :] for s in range(self.p + 1))

    def _increments(self, b: np.ndarray, Ew_steps: np.ndarray) -> np.ndarray:
        """``c[i] = int_{x_{i-1}}^{x_i} e^{-lambda (x_i - s)} b(s) ds``, b interpolated from
        nodes (``Ew_steps``: :meth:`_steps` of the weights :meth:`_ei_weights`)."""
        st = self._step_st
        c = np.zeros((self.N + 1, Ew_steps[0].shape[1]), dtype=np.result_type(b, Ew_steps[0]))
        for s in range(self.p + 1):
            c[1:] += Ew_steps[s] * b[st + s]
        return c

    def _increments_oscillating(self, A: np.ndarray, Ewc: np.ndarray, eix: np.ndarray
                                ) -> np.ndarray:
        """Increments of the source ``Im(e^{i omega s} A(s))``, the exponential carried exactly
        (``eix = e^{i omega x_i}`` on the nodes)."""
        c = self._increments(A, Ewc)
        return (eix * c).imag

    def _recursion(self, c: np.ndarray, rho: np.ndarray, low: np.ndarray) -> np.ndarray:
        """a[i] = rho a[i-1] + c[i], a[0] = c[0], for every mode (column).

        Modes with rho^2 < e^-80 keep one step of memory (vectorised); the slowly decaying ones
        are marched step by step (each step vectorised over those modes).
        """
        a = c.copy()
        high = np.ones(c.shape[1], dtype=bool)
        high[low] = False
        a[1:, high] += rho[high] * c[:-1, high]
        if low.size:
            rl = rho[low]
            al = a[:, low]
            for i in range(1, c.shape[0]):
                al[i] += rl * al[i - 1]
            a[:, low] = al
        return a

    # ------------------------------------------------------------------ Filon b_n
    #: end intervals of a row integrated with the mixed-power fit instead of polynomials
    END_INTERVALS = 4

    def _filon_row(self, L: int, theta: np.ndarray, only_last: int | None = None) -> np.ndarray:
        """Complex node weights ``omega[m, n]`` of ``int_0^L f(t) e^{i theta t} dt`` (index units).

        ``only_last``: restrict to the contributions of the last intervals.
        """
        q, st, t, deg = _row_stencils(L, self.p)
        if only_last is not None:
            keep = q >= L - only_last
            q, st, t = q[keep], st[keep], t[keep]
        coef = self._coef if deg == self.p else _local_basis_coefficients(deg)
        mu = _fourier_moments(theta, deg)  # (k, n)
        Om = np.einsum("tsk,kn->tsn", coef, mu)  # (t, s, n)
        om = np.zeros((L + 1, theta.size), dtype=complex)
        ph = np.exp(1j * np.multiply.outer(q, theta))  # (q, n)
        for s in range(deg + 1):
            np.add.at(om, st + s, ph * Om[t, s, :])
        return om

    def _setup_filon(self):
        N, p = self.N, self.p
        n = np.arange(1, self.Nm + 1)
        theta = n * np.pi * self.h
        self.theta = theta
        c = centre(p)
        mu = _fourier_moments(theta, p)
        Omc = np.einsum("sk,kn->sn", self._coef[c], mu)
        self.W = np.sum(np.exp(1j * np.multiply.outer(c - np.arange(p + 1), theta)) * Omc, axis=0)
        self.L0 = min(4 * p + 4, N + 1)
        self.ncorr = 2 * p + 2
        if N >= self.L0:
            L = self.L0
            om = self._filon_row(L, theta)
            m = np.arange(L + 1)
            ref = np.exp(1j * np.multiply.outer(m, theta)) * self.W
            self.Cl = (om - ref)[: self.ncorr]
            e = np.arange(self.ncorr)
            # weight of node i - e in row i is e^{i theta i} (W e^{-i theta e} + Cr[e])
            self.Cr = om[L - e] * np.exp(-1j * L * theta) \
                - self.W * np.exp(-1j * np.multiply.outer(e, theta))
        # H ~ (x - y)^{3/2}, ... at the end y = x of each row (docs/theory/controller_kernels.md
        # §6): on the last END_INTERVALS intervals the piecewise polynomial is replaced by the
        # least-squares fit in the mixed-power span on the last K_FIT nodes (exact for the end
        # expansion); rows with fewer than K_FIT nodes use the mixed-power interpolant on all
        # their nodes.
        Le = self.END_INTERVALS
        mu_end = _power_fourier_moments(theta, float(Le), EXPONENTS)  # (beta, n)
        mix = muntz_pinv().T @ mu_end  # (K_FIT, n): weight of node i - k, times e^{i theta i}
        if N >= self.L0:
            L = self.L0
            E_ = max(self.ncorr, K_FIT)
            e = np.arange(E_)
            om = self._filon_row(L, theta)
            Cr = om[L - e] * np.exp(-1j * L * theta) \
                - self.W * np.exp(-1j * np.multiply.outer(e, theta))
            polyend = self._filon_row(L, theta, only_last=Le)
            Cr -= polyend[L - e] * np.exp(-1j * L * theta)
            Cr[:K_FIT] += mix
            self.Cr = Cr
            self.ncorr_r = E_
        self.short_rows = {}
        for L in range(1, min(self.L0, N + 1)):
            if L + 1 >= K_FIT:
                om = self._filon_row(L, theta)
                om -= self._filon_row(L, theta, only_last=Le)
                om[L - np.arange(K_FIT)] += np.exp(1j * L * theta) * mix
            else:
                ex = EXPONENTS[: L + 1]
                mu_L = _power_fourier_moments(theta, float(L), ex)
                P = muntz_inverse(ex) if len(EXPONENTS) >= L + 1 else muntz_pinv(ex, L + 1)
                wL = P.T @ mu_L  # (L+1, n): node L - k
                om = np.zeros((L + 1, theta.size), dtype=complex)
                om[L - np.arange(L + 1)] = np.exp(1j * L * theta) * wL
            self.short_rows[L] = om
        self.E = np.exp(1j * np.multiply.outer(np.arange(N + 1), theta))  # e^{i theta m}, (m, n)

    def sine_coefficients(self, H: np.ndarray) -> np.ndarray:
        """``b[i, n] = 2 int_0^{x_i} H(x_i, y) sin(n pi y) dy`` (Filon), H zero above the
        diagonal.

        Parameters
        ----------
        H : numpy.ndarray
            The source H on D, ``H[i, j] = H(x_i, y_j)``, shape (N+1, N+1), zero above the
            diagonal.

        Returns
        -------
        numpy.ndarray
            b, shape (N+1, n_modes), for the modes n = 1..n_modes.
        """
        N = self.N
        h = self.h
        b = np.zeros((N + 1, self.Nm))
        for L, om in self.short_rows.items():
            b[L] = 2.0 * h * (H[L, : L + 1] @ om).imag
        if N >= self.L0:
            rows = np.arange(self.L0, N + 1)
            Hr = H[rows]
            S = Hr @ self.E.real + 1j * (Hr @ self.E.imag)
            acc = self.W * S + H[rows, : self.ncorr] @ self.Cl
            e = np.arange(self.ncorr_r)
            Hrev = H[rows[:, None], rows[:, None] - e[None, :]]
            acc = acc + self.E[rows] * (Hrev @ self.Cr)
            b[rows] = 2.0 * h * acc.imag
        return b

    # ------------------------------------------------------------------ point source (once)
    def _solve_delta(self):
        N, Dh = self.N, self.Dh
        n = np.arange(1, self.Nmd + 1)
        lam = Dh * (n * np.pi) ** 2
        om = n * np.pi
        x = self.x
        Ewc = self._steps(self._delta_Ewc)  # [s] (step, n)
        # source -2 mu2(s) sin(n pi s) = Im(e^{i n pi s} (-2 mu2(s)))
        c = self._increments_oscillating(-2.0 * np.broadcast_to(self.mu2[:, None], (N + 1, 1)),
                                         Ewc, np.exp(1j * np.multiply.outer(x, om)))
        rho = np.exp(-lam * self.h)
        low = np.nonzero(lam * self.h <= 40.0)[0]
        a = self._recursion(c, rho, low)
        b = -2.0 * self.mu2[:, None] * np.sin(np.multiply.outer(x, om))
        rem = a - b / lam  # remainder after the quasi-static part
        mu2 = self.mu2
        dmu2 = np.gradient(mu2, x, edge_order=2) if N >= 2 else np.zeros_like(mu2)
        # Tails n > Nmd of the remainder, from its large-n expansion with mu2 frozen at x
        # (exact for constant mu2:
        # rem_n = 2 mu2 [cos/(w (D^2 w^2 + 1)) + sin/(D w^2 (D^2 w^2 + 1))], w = n pi, D = Dh)
        # plus the leading mu2' term; powers of 1/n summed by Hurwitz zeta.
        D = Dh
        m2 = 2.0 * mu2
        Tc = Ts = _node_trig_tails(N, self.X, self.Nmd)  # cosine tails at even k, sine at odd
        # moment terms rem/w
        tail_M = m2 * (Tc[4] / D**2 - Tc[6] / D**4 + Ts[5] / D**3)
        # flux terms rem*w
        tail_f = m2 * (Tc[2] / D**2 - Tc[4] / D**4 + Tc[6] / D**6 + Ts[3] / D**3 - Ts[5] / D**5) \
            + 2.0 * dmu2 * Ts[3] / D**2
        self.M_delta = -(mu2 / Dh) * _g1(x) + rem @ (1.0 / om) + tail_M
        self.flux_delta = -(mu2 / Dh) * (1.0 - x) + rem @ om + tail_f
        # right limit at x = 0 (docs/theory/controller_kernels.md §6)
        self.flux_delta[0] = -mu2[0] / Dh
        self.M_delta[0] = 0.0
        self.rem_delta = rem
        # field tail: rem_n sin(n pi y) summed over n > Nmd, per residue of n mod P (times
        # sin(r pi y) at any y on the extended grid); only where P is small (on the finest corner
        # levels P = 2N/X is huge, and this tail, O(Nmd^-2), is negligible there)
        self._fold_ok = self.P <= 16 * N
        if self._fold_ok:
            r = np.arange(self.P)
            thr = np.pi * np.outer(x, r)
            C, S = np.cos(thr), np.sin(thr)
            T = {k: _tail_by_residue(self.Nmd, self.P, k) / np.pi**k for k in range(3, 6)}
            cy = (m2[:, None] * C) * (T[3] / D**2 - T[5] / D**4) + (m2[:, None] * S) * (T[4] / D**3)
            cy[0] = 0.0
            self._field_tail_delta_coef = cy
        self.rem_delta_fold = self._fold(rem) if self._fold_ok else None

    def _fold(self, coeff: np.ndarray) -> np.ndarray:
        """Fold mode coefficients (n = 1..) onto the residues n mod P: sin(n pi y_m) at the nodes
        y_m = m h depends on n only through n mod P (P = 2N/X)."""
        nmod = coeff.shape[1]
        r = np.arange(1, nmod + 1) % self.P
        out = np.zeros((coeff.shape[0], self.P))
        np.add.at(out.T, r, coeff.T)
        return out

    # ------------------------------------------------------------------ per sweep
    def moment(self, H: np.ndarray, restart: tuple | None = None
               ) -> tuple[np.ndarray, np.ndarray, dict]:
        """``(M, Q, cache)`` for the source H (values on D, zero above the diagonal).

        The source is split on each row as ``H = J0(x) + J1(x) (y - x) + H~`` with ``J0(x) =
        H(x, x)`` and ``J1`` a one-sided estimate of H_y(x, x-): the sine coefficients of the
        first two terms are closed forms whose oscillating factor e^{i n pi x} the exponential
        integrator carries exactly, and those of H~ (which vanishes at the diagonal to second
        order) oscillate only weakly, so no mode is limited by resolving e^{i n pi x} on the grid.
        (The split is an identity on the grid: any J1 gives the same continuous problem.)

        ``restart = (istar, a_star, M_star)``: the modes of the H part are known at x_istar
        (a_star, from a finer solution of [0, x_istar]) and M on x <= x_istar (M_star); the
        march starts there.

        Parameters
        ----------
        H : numpy.ndarray
            The source H on D, ``H[i, j] = H(x_i, y_j)``, shape (N+1, N+1), zero above the
            diagonal.
        restart : tuple, optional
            ``(istar, a_star, M_star)`` to start the march at x_istar (above); None (default)
            marches from x = 0.

        Returns
        -------
        M : numpy.ndarray
            ``int_0^1 (1 - y) p(x_i, y) dy``, shape (N+1,).
        Q : numpy.ndarray
            ``int_0^{x_i} (1 - y) H(x_i, y) dy - mu2(x_i) (1 - x_i)``, shape (N+1,).
        cache : dict
            The mode remainders, the row integrals and the modes, for :meth:`flux` and
            :meth:`field`.
        """
        x, Dh = self.x, self.Dh
        N, p = self.N, self.p
        J0 = np.diagonal(H).copy()
        J1 = np.zeros(N + 1)
        if p <= N:
            ii = np.arange(p, N + 1)
            J1[ii] = (H[ii[:, None], ii[:, None] - np.arange(p + 1)] @ self._dback) / self.h
        Ht = np.where(self._lower, H - J0[:, None] - J1[:, None] * self._y_minus_x, 0.0)
        om = self.omega
        bt = self.sine_coefficients(Ht)
        smooth = np.outer(J0 - x * J1, 2.0 / om)  # (2/w)(J0 - x J1)
        A = np.outer(J1, 2.0 / om**2) - 1j * np.outer(J0, 2.0 / om)
        c = self._increments(bt + smooth, self._Ew_steps) \
            + self._increments_oscillating(A, self._Ewc_steps, self._eix)
        if restart is not None:
            istar, a_star, _ = restart
            c[:istar] = 0.0
            c[istar] = a_star
        a = self._recursion(c, self.rho, self._low)
        b = bt + smooth + (self._eix * A).imag
        rem = a - b / self.lam
        rows = self._rows.rows(H)  # int_0^x H (1-y) dy, int_0^x H g1(y) dy
        M = rows[:, 1] / Dh + rem @ (1.0 / om) + self.M_delta
        Q = rows[:, 0] - self.mu2 * (1.0 - x)
        if restart is not None:
            M[: restart[0] + 1] = restart[2]
        return M, Q, {"rem": rem, "rows": rows, "a": a}

    def flux(self, H: np.ndarray, cache: dict) -> np.ndarray:
        """p_y(x_i, 0): quasi-static H part + remainder modes + tail + point-source part.

        Tail of the remainder's leading asymptotics rem_n ~ -2 J0(x) sin(n pi x)/(Dh^2 (n pi)^4)
        (J0 = H(x, x), the jump of the source at y = x), summed in closed form for n > Nm.

        Parameters
        ----------
        H : numpy.ndarray
            The source H on D, ``H[i, j] = H(x_i, y_j)``, shape (N+1, N+1), zero above the
            diagonal.
        cache : dict
            The third output of :meth:`moment` for the same ``H``.

        Returns
        -------
        numpy.ndarray
            p_y(x_i, 0), shape (N+1,); entry 0 is the right limit -mu2(0)/Dh.
        """
        x, Dh = self.x, self.Dh
        J0 = np.diagonal(H)
        T3 = _trig_tail(np.pi * x, 3, self.Nm)
        return cache["rows"][:, 0] / Dh + cache["rem"] @ self.omega + self.flux_delta \
            - (2.0 * J0 / (Dh**2 * np.pi**3)) * T3

    def field(self, H: np.ndarray, cache: dict, ys: np.ndarray | None = None,
              rows: np.ndarray | None = None) -> np.ndarray:
        """p(x_i, y) for own rows i (default all) at the points ``ys`` (multiples of h; default
        own nodes).

        Parameters
        ----------
        H : numpy.ndarray
            The source H on D, ``H[i, j] = H(x_i, y_j)``, shape (N+1, N+1), zero above the
            diagonal.
        cache : dict
            The third output of :meth:`moment` for the same ``H``.
        ys : numpy.ndarray, optional
            The points y, multiples of h in [0, 1]; None (default): the grid nodes.
        rows : numpy.ndarray of int, optional
            The row indices i; None (default): all rows 0..N.

        Returns
        -------
        numpy.ndarray
            p, shape (number of rows, number of points).
        """
        if rows is not None:
            return self._field_rows(H, cache, ys, np.asarray(rows))
        return self._field_rows(H, cache, ys, np.arange(self.N + 1))

    def _field_rows(self, H, cache, ys, rows):
        N, Dh = self.N, self.Dh
        ys = self.x if ys is None else np.asarray(ys, dtype=float)
        x = self.x[rows]
        m = np.round(ys / self.h).astype(np.int64)
        J0 = np.diagonal(H)[rows]
        if self._fold_ok:
            r = np.arange(self.P)
            thx = np.pi * np.outer(x, r)
            thy = np.pi * np.outer(ys, r)
            T4 = _tail_by_residue(self.Nm, self.P, 4)
            Sy = np.sin(thy).T  # (P, ny)
            out = (self._fold(cache["rem"][rows]) + self.rem_delta_fold[rows]) @ Sy
            out += self._field_tail_delta_coef[rows] @ Sy
            out -= ((2.0 * J0 / (Dh**2 * np.pi**4))[:, None] * np.sin(thx) * T4) @ Sy
        else:  # direct mode sums (the tails beyond Nm, Nmd are O(Nm^-3), O(Nmd^-2): dropped)
            out = cache["rem"][rows] @ np.sin(np.outer(self.omega, ys)) \
                + self.rem_delta[rows] @ np.sin(np.pi * np.outer(np.arange(1, self.Nmd + 1), ys))
        X, Yv = np.meshgrid(x, ys, indexing="ij")
        G0 = np.where(Yv <= X, Yv * (1.0 - X), X * (1.0 - Yv))
        out += -(self.mu2[rows][:, None] / Dh) * G0
        A, B = self._cumulative_moments(H)
        A, B = A[rows], B[rows]
        Atot, Btot = A[np.arange(rows.size), rows], B[np.arange(rows.size), rows]
        mm = np.minimum(m, N)[None, :]
        below = m[None, :] < rows[:, None]
        Am = np.take_along_axis(A, np.broadcast_to(mm, (rows.size, ys.size)), axis=1)
        Bm = np.take_along_axis(B, np.broadcast_to(mm, (rows.size, ys.size)), axis=1)
        out += np.where(below, (1.0 - Yv) * Am + Yv * (Btot[:, None] - Bm),
                        (1.0 - Yv) * Atot[:, None]) / Dh
        out[:, np.isclose(ys, 0.0) | np.isclose(ys, 1.0)] = 0.0
        out[rows == 0] = 0.0
        return out

    def finish(self, H: np.ndarray, restart: tuple | None = None) -> HeatResult:
        """p at the grid nodes, p_y(x, 0), M and Q for the converged source H.

        Parameters
        ----------
        H : numpy.ndarray
            The source H on D, ``H[i, j] = H(x_i, y_j)``, shape (N+1, N+1), zero above the
            diagonal.
        restart : tuple, optional
            ``(istar, a_star, M_star)`` to start the march at x_istar (:meth:`moment`); None
            (default) marches from x = 0.

        Returns
        -------
        HeatResult
            p (N+1, N+1), p_y(x_i, 0), M, Q and the cache of :meth:`moment`.
        """
        M, Q, cache = self.moment(H, restart)
        return HeatResult(p=self.field(H, cache), p_y0=self.flux(H, cache), M=M, Q=Q,
                          cache=cache)

    def _cumulative_moments(self, H: np.ndarray):
        """Row-cumulative ``int_0^{y_m} s H(x_i, s) ds`` and ``int_0^{y_m} (1-s) H ds``."""
        N, x, h = self.N, self.x, self.h
        A = row_cumulative(H * x[None, :], np.arange(N + 1), self.p) * h
        B = row_cumulative(H * (1.0 - x)[None, :], np.arange(N + 1), self.p) * h
        return A, B
