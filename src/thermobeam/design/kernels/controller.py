"""Controller kernels of the backstepping transformation (cxi2bt), Sec. III of the paper.

Transformation (cxi2bt)::

    beta(x) = xi(x) + gamma(x) X - int_0^x k(x, y) xi(y) dy - int_0^x l(x, y) eta(y) dy
              - int_0^1 p(x, y) u(y) dy + Upsilon(x) d .

The kernels solve the **corrected** system (K1)–(K7) of docs/theory/controller_kernels.md §4
(r = eps2/eps1, Dh = eps2 kappa0, D = {0 <= y <= x <= 1}):

(K1) = (kerK)      k_x + k_y = -f22 + int_y^x f22(z,y) k(x,z) dz + r int_y^x f12(z,y) l(x,z) dz
                              + r c1(y) l
(K2) = (kerL)      l_x - r l_y = -f21 + int_y^x f21(z,y) k(x,z) dz + r int_y^x f11(z,y) l(x,z) dz
                                + c2(y) k
(K3) = (kerLGmab)  l(x, x) = -eps1 c2(x)/(eps1 + eps2)
(K4) = (kerKb)     k(x, 0) = r l(x,0) - eps2 gamma(x) B + int_0^x k g2 + r int_0^x l g1 - g2(x)
(K5) = (kerGma)    gamma' = eps2 gamma A + D2 - int_0^x k D2 - r int_0^x l D1 - r l(x,0) C
                            - Dh p_y(x,0) p2,   gamma(0) = -K   (kerLGmab)
(K6) = (kerP), (kerPb)  p_x = Dh p_yy + 1_{y<x} H - mu2(x) delta(y - x),
                   p(x,0) = p(x,1) = p(0,y) = 0,
                   H = r l mu1(y) + k mu2(y) - f23 + int_y^x f23(z,y) k(x,z) dz
                       + r int_y^x f13(z,y) l(x,z) dz
(K7) = (kerUp), (kerPUpb)  Upsilon' = eps2 Upsilon Ad + G2 - int_0^x k G2 - r int_0^x l G1
                                      - Dh p_y(x,0) q,
                   Upsilon(0) = 0

(the printed (kerGma) repeats three terms and the printed (kerUp) misses ``-int k G2 - r int l G1``;
see docs/theory/controller_kernels.md §4).  Sign convention: U enters (gsz) with +,
``gamma(0) = -K``, so ``K`` is the gain of ``beta(0) = xi(0) - K X`` (A + B K Hurwitz).

Method ``"grid"`` (:func:`solve_grid`, through
:func:`thermobeam.design.kernels.solve_controller_kernels`): uniform grid x_i = y_i = i/nx on [0,
1]^2, fixed point (successive approximations, Appendix D, in Gauss-Seidel order: each sweep takes
gamma and p from the last iterate, then k, then l from the new k) of the whole loop
(k, l, gamma, p):

1. integrals on D by the composite degree-p rule (:mod:`.quadrature`, order p + 1), with the
   end corrections of :mod:`.singular` where integrands have half-integer power expansions;
2. k along grid diagonals, l along its characteristics (:mod:`.characteristics`);
3. p by the sine-mode solver :mod:`.heat` (exact in y, high order in x), which returns the
   moment ``M = int (1-y) p dy``; the flux term of (K5), (K7) is eliminated exactly through
   ``Dh p_y(x,0) = Q(x) - M'(x)`` and an integration by parts, so
   ``gamma(x) = -K E(x) + M(x) p2 + int_0^x [F(s) - Q(s) p2 + M(s) p2 eps2 A] E(x-s) ds``,
   ``E(t) = exp(eps2 A t)``, F the rest of the right-hand side of (K5) (same for Upsilon);
4. Upsilon downstream by (K7);
5. nested corner refinement: [0, x*] (x* = istar/nx, istar the smallest divisor of nx that is
   >= :data:`ISTAR_MIN`) is solved first on its own grid of nx intervals (recursively,
   ``corner_levels`` times) and frozen; the problem is causal in x, so this level restarts the
   characteristics, the ODEs and the heat march at x*.  The corner is where the point source
   of (kerP) meets the wall y = 0 (p_y(x, 0) = -mu2(0)/Dh + c sqrt(x) + ...,
   docs/theory/controller_kernels.md §6); through p2 it dominates the error of every
   uniform-grid scheme.

Default p = 5 (sixth order for smooth data).  Accuracy and timings: docs/kernels.md.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg

from thermobeam._core.readonly import readonly
from thermobeam._core.validation import instance, integer, one_of, real
from thermobeam.design.kernels.characteristics import (
    integrate_diagonals,
    integrate_diagonals_from,
    l_characteristic_operator,
    l_restart_operator,
)
from thermobeam.design.kernels.heat import HeatKernelSolver
from thermobeam.design.kernels.interpolate import (
    LineInterpolant,
    SplitSquareInterpolant,
    TriangleInterpolant,
)
from thermobeam.design.kernels.quadrature import VolterraOperator, singular_line_weights
from thermobeam.design.kernels.singular import K_FIT, muntz_fit_weights
from thermobeam.design.kernels.stencils import centre, omega_table, uniform_interp_stencil
from thermobeam.errors import ParameterError, ThermobeamError
from thermobeam.model.system import MixedSystem

#: Variants of (K5)/(K7): the corrected system, and the two printed (erroneous) equations,
#: kept (private option ``_variant``) so that a test can show that they do not converge.
VARIANTS = ("corrected", "printed-kerGma", "printed-kerUp")


class KernelConvergenceError(ThermobeamError, RuntimeError):
    """The fixed point for the controller kernels did not converge."""

    def __init__(self, method: str, nx: int, iterations: int, change: float, tol: float):
        self.method, self.nx, self.iterations = method, nx, iterations
        self.change, self.tol = change, tol
        super().__init__(
            f"controller kernels (method={method!r}, nx={nx}) did not converge: "
            f"{iterations} iterations, last relative sup-change {change:.3e} > tol {tol:.1e}")


@dataclass
class ControllerKernels:
    """Solution of (kerK)–(kerPUpb) (corrected; docs/theory/controller_kernels.md §4), one K.

    Grid values (uniform x_i = i/nx): ``k_grid``, ``l_grid`` (on D, zero for j > i),
    ``gamma_grid`` (nx+1, n), ``p_grid`` (nx+1, nx+1) on [0, 1]^2, ``Upsilon_grid`` (nx+1, m),
    ``p_y0_grid`` (entry 0: the right limit -mu2(0)/(eps2 kappa0)).  Callables interpolate them
    with the solver's polynomial degree: ``k(x, y)``, ``l(x, y)`` on 0 <= y <= x <= 1;
    ``p(x, y)``, ``p_y(x, y)`` on [0, 1]^2; ``gamma(x)`` -> (..., n), ``Upsilon(x)`` -> (..., m),
    ``p_y0(x)``.

    A solution is returned only when its fixed point has converged (``change <= tol``; the
    solver raises :class:`KernelConvergenceError` otherwise); ``tol`` is None for a direct
    solve without iteration (the power series).
    """

    system: MixedSystem
    K: np.ndarray
    nx: int
    method: str
    order: int
    x: np.ndarray
    k_grid: np.ndarray
    l_grid: np.ndarray
    gamma_grid: np.ndarray
    p_grid: np.ndarray
    Upsilon_grid: np.ndarray
    p_y0_grid: np.ndarray
    M_grid: np.ndarray
    iterations: int
    change: float
    tol: float | None
    variant: str = "corrected"
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        p = self.order
        # k ~ (x - y)^{3/2}, l ~ (x - y)^{5/2} next to the diagonal: mixed-power fit there
        self._k = TriangleInterpolant(self.k_grid, p, "k", singular_diagonal=True)
        self._l = TriangleInterpolant(self.l_grid, p, "l", singular_diagonal=True)
        self._p = SplitSquareInterpolant(self.p_grid, p, "p")
        self._gamma = LineInterpolant(self.gamma_grid, p, name="gamma")
        self._Ups = LineInterpolant(self.Upsilon_grid, p, name="Upsilon")
        self._py0 = LineInterpolant(self.p_y0_grid, p, sqrt_start=True, name="p_y0")
        # Kernels are shared (design caches, the law, the observer): their arrays are read-only.
        readonly((self.K, self.x, self.k_grid, self.l_grid, self.gamma_grid, self.p_grid,
                  self.Upsilon_grid, self.p_y0_grid, self.M_grid))

    def k(self, x, y) -> np.ndarray:
        """k(x, y) on D (kerK), (kerKb).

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
        return self._k(x, y)

    def l(self, x, y) -> np.ndarray:
        """l(x, y) on D (kerL), (kerLGmab).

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
        return self._l(x, y)

    def p(self, x, y) -> np.ndarray:
        """p(x, y) on [0, 1]^2 (kerP), (kerPb); continuous, kink along y = x.

        Parameters
        ----------
        x, y : array_like
            Points of [0, 1]^2, broadcast together (a point outside raises ParameterError).

        Returns
        -------
        numpy.ndarray
            The values, of the broadcast shape of ``x`` and ``y``.
        """
        return self._p(x, y)

    def p_y(self, x, y) -> np.ndarray:
        """p_y(x, y), one-sided across y = x (jump mu2(x)/(eps2 kappa0) there).

        Parameters
        ----------
        x, y : array_like
            Points of [0, 1]^2, broadcast together (a point outside raises ParameterError);
            y <= x takes the lower side's limit, y > x the upper's.

        Returns
        -------
        numpy.ndarray
            The values, of the broadcast shape of ``x`` and ``y``.
        """
        return self._p(x, y, dy=1)

    def p_y0(self, x) -> np.ndarray:
        """p_y(x, 0); at x = 0 the right limit -mu2(0)/(eps2 kappa0).

        (docs/theory/controller_kernels.md §6.)

        Parameters
        ----------
        x : array_like
            Points of [0, 1] (a point outside raises ParameterError).

        Returns
        -------
        numpy.ndarray
            p_y(x, 0), of the shape of ``x``.
        """
        return self._py0(x)

    def gamma(self, x) -> np.ndarray:
        """gamma(x), row (..., n) (kerGma), gamma(0) = -K.

        Parameters
        ----------
        x : array_like
            Points of [0, 1] (a point outside raises ParameterError).

        Returns
        -------
        numpy.ndarray
            gamma, shape ``x.shape + (n,)``.
        """
        return self._gamma(x)

    def Upsilon(self, x) -> np.ndarray:
        """Upsilon(x), row (..., m) (kerUp), Upsilon(0) = 0.

        Parameters
        ----------
        x : array_like
            Points of [0, 1] (a point outside raises ParameterError).

        Returns
        -------
        numpy.ndarray
            Upsilon, shape ``x.shape + (m,)``.
        """
        return self._Ups(x)

    def gamma_prime(self, x) -> np.ndarray:
        """d gamma/dx by differentiating the interpolant (for checks).

        Parameters
        ----------
        x : array_like
            Points of [0, 1] (a point outside raises ParameterError).

        Returns
        -------
        numpy.ndarray
            gamma', shape ``x.shape + (n,)``.
        """
        return self._gamma(x, derivative=True)


# --------------------------------------------------------------------------------------------
#: Polynomial degrees p of the grid method's stencils, and the default.
ORDERS = (3, 5, 7)
DEFAULT_ORDER = 5
#: Largest kernel grid: the cost grows like nx^2 to nx^3 (docs/kernels.md), so 1024 is already
#: minutes.
NX_MAX = 1024


def nx_minimum(order: int) -> int:
    """Fewest grid intervals the solvers accept with degree-``order`` stencils: 4 p + 4.

    Parameters
    ----------
    order : int
        The polynomial degree p of the stencils.

    Returns
    -------
    int
        4 order + 4.
    """
    return 4 * order + 4


def check_design(system: Any, K: Any, nx: Any, order: Any = DEFAULT_ORDER
                 ) -> tuple[np.ndarray, int, int]:
    """The checks shared by both methods: ``system`` a MixedSystem; ``K`` a real (1, n) row with
    A + B K Hurwitz, the target ODE (gstx); ``order`` in :data:`ORDERS`; ``nx`` an integer in
    [4 order + 4, :data:`NX_MAX`].  Returns (K, nx, order).

    Parameters
    ----------
    system : MixedSystem
        The system.
    K : array_like
        The gain, shape (1, n).
    nx : int
        The number of grid intervals.
    order : int, default DEFAULT_ORDER
        The polynomial degree p of the stencils, one of :data:`ORDERS`.

    Returns
    -------
    K : numpy.ndarray
        The checked gain, shape (1, n).
    nx, order : int
        The checked integers.

    Raises
    ------
    ParameterError
        Naming the first parameter that fails its check.
    """
    instance("system", system, MixedSystem, "a MixedSystem")
    order = integer("order", order)
    if order not in ORDERS:
        raise ParameterError("order", f"polynomial degree must be one of {list(ORDERS)}", order)
    nx = integer("nx", nx, minimum=nx_minimum(order), maximum=NX_MAX)
    return system.check_gain(K), nx, order


@dataclass
class _Setup:
    """Everything of the grid method on [0, X] that does not change during the fixed point."""

    system: MixedSystem
    N: int
    p: int
    X: float
    h: float
    r: float
    Dh: float
    x: np.ndarray
    X2: np.ndarray
    Y2: np.ndarray
    coef: dict
    opk: VolterraOperator
    opl: VolterraOperator
    Lop: Any
    x0: np.ndarray
    heat: HeatKernelSolver
    Wline: np.ndarray
    E: np.ndarray
    Ed: np.ndarray


def _lag_exponentials(Mat: np.ndarray, N: int, p: int, h: float) -> np.ndarray:
    """``E[i, s] = expm(Mat (x_i - x_s))`` wherever the line rule can couple s to i."""
    # powers of expm(+-Mat h) (two exponentials instead of one per lag)
    E1, Em1 = scipy.linalg.expm(Mat * h), scipy.linalg.expm(-Mat * h)
    n = Mat.shape[0]
    Es = np.empty((N + p + 1, n, n))
    Es[p] = np.eye(n)
    for L in range(1, N + 1):
        Es[p + L] = Es[p + L - 1] @ E1
    for L in range(1, p + 1):
        Es[p - L] = Es[p - L + 1] @ Em1
    i = np.arange(N + 1)
    return Es[(i[:, None] - i[None, :]).clip(-p, N) + p]


def build_setup(system: MixedSystem, N: int, p: int = 5, X: float = 1.0,
                n_modes: int | None = None, n_modes_delta: int | None = None) -> _Setup:
    """Precompute grids, coefficient samples and operators of the grid method on [0, X].

    Parameters
    ----------
    system : MixedSystem
        The system whose coefficients are sampled.
    N : int
        The number of grid intervals on [0, X] (at least :func:`nx_minimum` of ``p``; errors
        name it ``nx``).
    p : int, default 5
        The polynomial degree of the stencils.
    X : float, default 1.0
        The right end of the interval (below 1 on the finer levels of the corner refinement).
    n_modes, n_modes_delta : int, optional
        The sine modes of the heat solver's H source and point source
        (:class:`~thermobeam.design.kernels.heat.HeatKernelSolver`; None: 2 N and 8 N).

    Returns
    -------
    _Setup
        The grid x, the coefficient samples, the Volterra operators, the l-characteristic
        operator, the heat solver, the line weights and the lag exponentials of eps2 A and
        eps2 Ad.
    """
    N = integer("nx", N, minimum=nx_minimum(p))
    s = system
    h = X / N
    x = np.linspace(0.0, X, N + 1)
    X2, Y2 = np.meshgrid(x, x, indexing="ij")
    r = s.eps2 / s.eps1
    Dh = s.eps2 * s.kappa0
    coef = {name: getattr(s, name)(x) for name in ("c1", "c2", "g1", "g2", "mu1", "mu2")}
    for name in ("D1", "D2", "G1", "G2"):
        coef[name] = getattr(s, name)(x)
    for name in ("f11", "f12", "f13", "f21", "f22", "f23"):
        coef[name] = getattr(s, name)(X2, Y2)
    n, m = s.n, s.m
    opk = VolterraOperator(N, p, [s.f22, s.f21, s.f23],
                           [s.g2, lambda y: s.D2(y).reshape(np.shape(y) + (n,)),
                            lambda y: s.G2(y).reshape(np.shape(y) + (m,))], X=X)
    opl = VolterraOperator(N, p, [s.f12, s.f11, s.f13],
                           [s.g1, lambda y: s.D1(y).reshape(np.shape(y) + (n,)),
                            lambda y: s.G1(y).reshape(np.shape(y) + (m,))], X=X)
    Lop, x0 = l_characteristic_operator(N, float(r), p)
    heat = HeatKernelSolver(N, Dh, coef["mu2"], p, n_modes=n_modes, n_modes_delta=n_modes_delta,
                            X=X)
    Wline = singular_line_weights(N, p) * h
    E = _lag_exponentials(s.eps2 * s.A, N, p, h)
    Ed = _lag_exponentials(s.eps2 * s.Ad, N, p, h)
    return _Setup(s, N, p, X, h, r, Dh, x, X2, Y2, coef, opk, opl, Lop, x0, heat, Wline, E, Ed)


@dataclass
class _Frozen:
    """The solution on [0, x*] (x* = x_istar), from a finer level, at this level's nodes."""

    istar: int
    k: np.ndarray  # rows 0..istar
    l: np.ndarray
    gamma: np.ndarray
    M: np.ndarray
    a_star: np.ndarray  # sine modes of the H part of p at x*
    Ups_star: np.ndarray
    Ups: np.ndarray
    rest_i: np.ndarray  # l-characteristics restarted on column istar
    rest_j: np.ndarray
    l_start: np.ndarray
    Lrest: Any
    Wrest: np.ndarray  # line rule of int_{x*}^{x_i}
    child: Any  # the finer level (for p on x <= x*)


def _convolve(W: np.ndarray, f: np.ndarray, E: np.ndarray) -> np.ndarray:
    """``int f(s) E(x_i - s) ds`` by the line rule W (weights already times h)."""
    return np.einsum("is,sa,isab->ib", W, f, E)


def _sweep(S: _Setup, k, l, K, variant, F: _Frozen | None = None, Vk=None,
           gauss_seidel: bool = True):
    """One sweep of the successive approximations: (k, l) -> gamma and the loop data, then k
    from them, then l, from the new k (Gauss-Seidel order) or from the old one (Jacobi order).

    Both orders have the same fixed point; Gauss-Seidel resolves the k-l coupling of (K1),
    (K2) within the sweep.  ``Vk`` is ``S.opk.volterra(k)`` when the caller has it (the last
    Gauss-Seidel sweep's ``Vk_new``); returned: ``k_new, l_new, gamma, loop, Vk_new``
    (``Vk_new`` None in Jacobi order).
    """
    s, N, r, c, h = S.system, S.N, S.r, S.coef, S.h
    n = s.n
    if F is not None:
        k = k.copy()
        l = l.copy()
        k[: F.istar + 1] = F.k
        l[: F.istar + 1] = F.l
    Vk = S.opk.volterra(k) if Vk is None else Vk
    V22k, V23k = Vk[0], Vk[2]
    V12l, V11l, V13l = S.opl.volterra(l)
    rk = S.opk.rows(k)  # columns: g2 | D2 (n) | G2 (m)
    rl = S.opl.rows(l)  # columns: g1 | D1 (n) | G1 (m)
    low = S.Y2 <= S.X2
    Rk = np.where(low, -c["f22"] + V22k + r * V12l + r * c["c1"][None, :] * l, 0.0)
    H = np.where(low, r * l * c["mu1"][None, :] + k * c["mu2"][None, :] - c["f23"] + V23k
                 + r * V13l, 0.0)
    restart = None if F is None else (F.istar, F.a_star, F.M)
    M, Q, hc = S.heat.moment(H, restart)
    l0 = l[:, 0]
    Fg = c["D2"] - rk[:, 1:1 + n] - r * rl[:, 1:1 + n] - r * l0[:, None] * s.C
    if variant == "printed-kerGma":
        # the printed third line repeats -r l(x,0) C - r int l D1 + D2
        Fg = Fg + c["D2"] - r * rl[:, 1:1 + n] - r * l0[:, None] * s.C
    f = Fg - Q[:, None] * s.p2 + M[:, None] * (s.p2 @ (s.eps2 * s.A))
    if F is None:
        # (K5) integrated: gamma = -K E(x) + M p2 + int_0^x f E(x - s) ds  (Dh p_y(x,0) = Q - M')
        gamma = np.einsum("a,iab->ib", -K[0], S.E[:, 0]) + M[:, None] * s.p2 \
            + _convolve(S.Wline, f, S.E)
    else:
        i0 = F.istar
        g0 = F.gamma[i0] - M[i0] * s.p2[0]
        gamma = np.einsum("a,iab->ib", g0, S.E[:, i0]) + M[:, None] * s.p2 \
            + _convolve(F.Wrest, f, S.E)
        gamma[: i0 + 1] = F.gamma
    k0 = r * l0 - s.eps2 * (gamma @ s.B)[:, 0] + rk[:, 0] + r * rl[:, 0] - c["g2"]
    if F is None:
        k_new = integrate_diagonals(Rk, k0, S.p, h)
    else:
        kf = np.zeros_like(k)
        kf[: F.istar + 1] = F.k
        k_new = integrate_diagonals_from(Rk, k0, S.p, h, F.istar, kf)
        k_new[: F.istar + 1] = F.k
    k_new = np.where(low, k_new, 0.0)
    if gauss_seidel:
        Vk_new = S.opk.volterra(k_new)
        k_l, V21k = k_new, Vk_new[1]
    else:
        Vk_new = None
        k_l, V21k = k, Vk[1]
    Rl = np.where(low, -c["f21"] + V21k + r * V11l + c["c2"][None, :] * k_l, 0.0)
    l_new = np.zeros_like(l)
    ii, jj = np.nonzero(np.tril(np.ones_like(l, dtype=bool), -1))
    foot = S.x0[ii, jj] * h
    l_int = h * (S.Lop @ Rl.ravel()).reshape(N + 1, N + 1)
    l_new[ii, jj] = -s.c2(foot) / (1.0 + r) + l_int[ii, jj]
    l_new[np.arange(N + 1), np.arange(N + 1)] = -c["c2"] / (1.0 + r)
    if F is not None:
        l_new[F.rest_i, F.rest_j] = (F.l_start
                                     + h * (F.Lrest @ Rl.ravel())[F.rest_i * (N + 1) + F.rest_j])
        l_new[: F.istar + 1] = F.l
    loop = {"H": H, "M": M, "Q": Q, "rk": rk, "rl": rl, "heat": hc}
    return k_new, l_new, gamma, loop, Vk_new


def _upsilon(S: _Setup, loop: dict, variant: str, F: _Frozen | None = None) -> np.ndarray:
    s, r, c = S.system, S.r, S.coef
    n, m = s.n, s.m
    rk, rl, M, Q = loop["rk"], loop["rl"], loop["M"], loop["Q"]
    FU = c["G2"].reshape(S.N + 1, m).copy()
    if variant != "printed-kerUp":
        FU = FU - rk[:, 1 + n:1 + n + m] - r * rl[:, 1 + n:1 + n + m]
    f = FU - Q[:, None] * s.q + M[:, None] * (s.q @ (s.eps2 * s.Ad))
    if F is None:
        return M[:, None] * s.q + _convolve(S.Wline, f, S.Ed)
    i0 = F.istar
    u0 = F.Ups_star - M[i0] * s.q[0]
    U = np.einsum("a,iab->ib", u0, S.Ed[:, i0]) + M[:, None] * s.q + _convolve(F.Wrest, f, S.Ed)
    U[: i0 + 1] = F.Ups
    return U


@dataclass
class _Level:
    S: _Setup
    k: np.ndarray
    l: np.ndarray
    gamma: np.ndarray
    Ups: np.ndarray
    loop: dict
    iterations: int
    change: float
    F: _Frozen | None
    jacobi_from: int | None  # the sweep after which Gauss-Seidel order fell back to Jacobi's


#: A Gauss-Seidel level whose change grows beyond this factor times its smallest one so far goes on
#: in Jacobi order (on coarse grids without corner refinement, Gauss-Seidel can diverge where
#: Jacobi converges; both orders have the same fixed point).
GS_DIVERGENCE = 2.0
#: Sweeps from the zero start that this test leaves alone (their change may grow first).
GS_TRANSIENT = 4
#: Orders of the sweeps of the fixed point (:func:`_sweep`).
SWEEP_ORDERS = ("gauss-seidel", "jacobi")

#: Smallest frozen region (in nodes of the coarser level) of the corner refinement: the rows
#: x_i > x_istar must be long enough for the singular end rules of :mod:`.quadrature`.
ISTAR_MIN = 24


def _istar_for(N: int) -> int | None:
    for d in range(ISTAR_MIN, N // 2 + 1):
        if N % d == 0:
            return d
    return None


def _restart_line_weights(N: int, p: int, istar: int, h: float) -> np.ndarray:
    """``W[i, m]`` of ``int_{x_istar}^{x_i}`` for functions known on all nodes (centred
    stencils clipped to [0, N]), rows i > istar; times h."""
    om = omega_table(p)
    q = np.arange(N)
    st = np.clip(q - centre(p), 0, N - p)
    I = np.zeros((N, N + 1))
    for s_ in range(p + 1):
        I[q, st + s_] += om[q - st, s_]
    W = np.zeros((N + 1, N + 1))
    W[istar + 1:] = np.cumsum(I[istar:], axis=0)
    return W * h


def _column_interpolate(values: np.ndarray, pos: np.ndarray, p: int) -> np.ndarray:
    """Values of a column (nodes 0..len-1, the top one on the diagonal of D) at positions pos
    (index units): polynomial stencils, the mixed-power fit within 4 nodes of the top."""
    top = values.size - 1
    idx, w, _ = uniform_interp_stencil(pos, 0, top, p)
    out = np.sum(w * values[idx], axis=-1)
    t = top - pos
    sing = (t < 4.0) & (np.abs(t - np.round(t)) > 1e-9) & (top >= K_FIT)
    if np.any(sing):
        wf = muntz_fit_weights(t[sing])
        out[sing] = wf @ values[top - np.arange(K_FIT)]
    return out


def _make_frozen(child: _Level, S: _Setup, istar: int) -> _Frozen:
    """Restrict the finer level's solution of [0, x*] to this level's nodes."""
    Sc = child.S
    q = Sc.N // istar
    N, p = S.N, S.p
    ci = q * np.arange(istar + 1)
    kf = np.zeros((istar + 1, N + 1))
    lf = np.zeros((istar + 1, N + 1))
    kf[:, : istar + 1] = child.k[np.ix_(ci, ci)]
    lf[:, : istar + 1] = child.l[np.ix_(ci, ci)]
    up = np.triu(np.ones_like(kf, dtype=bool), 1)
    kf[up] = 0.0
    lf[up] = 0.0
    a_star = child.loop["heat"]["a"][Sc.N, : S.heat.Nm]
    rest_i, rest_j, yb, Lrest = l_restart_operator(N, float(S.r), p, istar)
    # l on the column x*: the finer level's last row, at fine positions q * yb
    l_start = _column_interpolate(child.l[Sc.N, : Sc.N + 1], q * yb, p)
    return _Frozen(istar=istar, k=kf, l=lf, gamma=child.gamma[ci], M=child.loop["M"][ci],
                   a_star=a_star, Ups_star=child.Ups[Sc.N], Ups=child.Ups[ci], rest_i=rest_i,
                   rest_j=rest_j,
                   l_start=l_start, Lrest=Lrest, Wrest=_restart_line_weights(N, p, istar, S.h),
                   child=child)


def _solve_level(system: MixedSystem, K: np.ndarray, N: int, X: float, *, p: int, tol: float,
                 max_iter: int, n_modes, n_modes_delta, variant: str, levels: int,
                 anderson: int = 0, sweep_order: str = "gauss-seidel") -> _Level:
    S = build_setup(system, N, p, X, n_modes, n_modes_delta)
    F = None
    istar = _istar_for(N) if levels > 0 else None
    if istar is not None:
        child = _solve_level(system, K, N, istar * X / N, p=p, tol=tol, max_iter=max_iter,
                             n_modes=n_modes, n_modes_delta=n_modes_delta, variant=variant,
                             levels=levels - 1, anderson=anderson, sweep_order=sweep_order)
        F = _make_frozen(child, S, istar)
    k = np.zeros((N + 1, N + 1))
    l = np.zeros((N + 1, N + 1))
    gamma = np.zeros((N + 1, system.n))
    change, it = np.inf, 0
    # successive approximations (Appendix D) with Anderson acceleration (depth `anderson`) of the
    # sweep map u -> T(u), u = (k, l): the map is affine, so mixing the last iterates is exact
    # extrapolation of its geometric tail
    shape_k = k.shape
    hist_u, hist_f = [], []
    u = np.concatenate([k.ravel(), l.ravel()])
    Vk = None
    gauss_seidel = sweep_order == "gauss-seidel"
    best, jacobi_from = np.inf, None
    for it in range(1, max_iter + 1):
        k_new, l_new, g_new, loop, Vk_new = _sweep(S, k, l, K, variant, F, Vk, gauss_seidel)
        scale = max(np.abs(k_new).max(), np.abs(l_new).max(), np.abs(g_new).max())
        diff = max(np.abs(k_new - k).max(), np.abs(l_new - l).max(), np.abs(g_new - gamma).max())
        change = diff / scale if scale > 0 else diff
        best = min(best, change)
        switched = gauss_seidel and it > GS_TRANSIENT and change > GS_DIVERGENCE * best
        if switched:
            gauss_seidel, jacobi_from, Vk_new = False, it, None
            hist_u.clear()  # the mixing's history (this sweep's too) belongs to the other map
            hist_f.clear()
        Tu = np.concatenate([k_new.ravel(), l_new.ravel()])
        gamma = g_new
        if change <= tol:
            k, l = k_new, l_new
            break
        if anderson and not switched:
            hist_u.append(u)
            hist_f.append(Tu - u)
            if len(hist_u) > anderson + 1:
                hist_u.pop(0)
                hist_f.pop(0)
            if len(hist_u) >= 2:
                dF = np.stack([hist_f[j + 1] - hist_f[j] for j in range(len(hist_f) - 1)], 1)
                dU = np.stack([hist_u[j + 1] - hist_u[j] for j in range(len(hist_u) - 1)], 1)
                coef, *_ = np.linalg.lstsq(dF, hist_f[-1], rcond=None)
                u = Tu - (dU + dF) @ coef
            else:
                u = Tu
        else:
            u = Tu
        k = u[: k.size].reshape(shape_k)
        l = u[k.size:].reshape(shape_k)
        # the Volterra products of the new k serve the next sweep unless mixing moved it
        Vk = None if anderson else Vk_new
    if not change <= tol:
        raise KernelConvergenceError("grid", N, it, float(change), tol)
    # loop data at the fixed point (the last sweep's belong to the previous iterate; its k, l
    # are not needed, so no Gauss-Seidel product of a new k)
    _, _, _, loop, _ = _sweep(S, k, l, K, variant, F, None if anderson else Vk_new,
                              gauss_seidel=False)
    Ups = _upsilon(S, loop, variant, F)
    return _Level(S, k, l, gamma, Ups, loop, it, float(change), F, jacobi_from)


def _heat_outputs(level: _Level, ys: np.ndarray | None = None,
                  rows: np.ndarray | None = None):
    """p at (x_i, ys) for the level's rows (default: all rows, own nodes) and p_y(x, 0) on the
    level's grid; rows x <= x* come from the finer levels."""
    S, F, H = level.S, level.F, level.loop["H"]
    hc = level.loop["heat"]
    ys = S.x if ys is None else ys
    rows = np.arange(S.N + 1) if rows is None else np.asarray(rows)
    field = S.heat.field(H, hc, ys, rows)
    flux = S.heat.flux(H, hc)
    if F is not None:
        q = F.child.S.N // F.istar
        frozen = rows <= F.istar
        cfield, cflux = _heat_outputs(F.child, ys, q * rows[frozen])
        field[frozen] = cfield
        flux[: F.istar + 1] = cflux[q * np.arange(F.istar + 1)]
    return field, flux


def _grid_options(nx: int, order: int, tol: Any = 1e-12, max_iter: Any = 400,
                  n_modes: Any = None, n_modes_delta: Any = None, corner_levels: Any = 3,
                  anderson: Any = 0, sweep_order: Any = "gauss-seidel",
                  _variant: str = "corrected") -> dict:
    """The grid method's options, checked (defaults in
    :func:`thermobeam.design.kernels.solve_controller_kernels`)."""
    return {
        "order": order, "tol": real("tol", tol, positive=True),
        "max_iter": integer("max_iter", max_iter, minimum=1),
        # the Filon moments of the heat solver are exact up to 15 nx modes
        "n_modes": None if n_modes is None else integer("n_modes", n_modes, minimum=1,
                                                        maximum=15 * nx),
        "n_modes_delta": None if n_modes_delta is None else integer(
            "n_modes_delta", n_modes_delta, minimum=1),
        "corner_levels": integer("corner_levels", corner_levels, minimum=0),
        "anderson": integer("anderson", anderson, minimum=0),
        "sweep_order": one_of("sweep_order", sweep_order, SWEEP_ORDERS),
        "_variant": one_of("_variant", _variant, VARIANTS)}


def _solve_grid(system: MixedSystem, K: np.ndarray, nx: int, *, order: int, tol: float,
                max_iter: int, n_modes: int | None, n_modes_delta: int | None,
                corner_levels: int, anderson: int, sweep_order: str,
                _variant: str) -> ControllerKernels:
    corner = float(np.abs(system.p2).max()) * abs(float(system.mu2(np.array([0.0]))[0]))
    if corner_levels > 0 and corner > 0 and _istar_for(nx) is None:
        # The heat loop's corner singularity (p2 mu2(0) != 0) needs the nested refinement.
        warnings.warn(
            f"controller kernels: nx = {nx} admits no corner refinement (needs nx >= 48 with a "
            f"divisor in [24, nx/2], e.g. 48, 72, 96, 144, 192); with p2 mu2(0) != 0 the "
            "accuracy is then limited (docs/kernels.md)", UserWarning, stacklevel=4)
    lev = _solve_level(system, K, nx, 1.0, p=order, tol=tol, max_iter=max_iter, n_modes=n_modes,
                       n_modes_delta=n_modes_delta, variant=_variant, levels=corner_levels,
                       anderson=anderson, sweep_order=sweep_order)
    field, flux = _heat_outputs(lev)
    S = lev.S
    chain = [lev]  # this level, then the finer corner levels
    while chain[-1].F is not None:
        chain.append(chain[-1].F.child)
    return ControllerKernels(
        system=system, K=K, nx=S.N, method="grid", order=order, x=S.x, k_grid=lev.k,
        l_grid=lev.l, gamma_grid=lev.gamma, p_grid=field, Upsilon_grid=lev.Ups, p_y0_grid=flux,
        M_grid=lev.loop["M"], iterations=lev.iterations, change=lev.change, tol=tol,
        variant=_variant,
        info={"H": lev.loop["H"], "Q": lev.loop["Q"], "n_modes": S.heat.Nm,
              "n_modes_delta": S.heat.Nmd, "corner_levels": len(chain) - 1,
              "sweep_order": sweep_order,
              # per level, outermost first: the sweep after which Gauss-Seidel fell back
              "jacobi_from": tuple(level.jacobi_from for level in chain),
              "system_fingerprint": system.fingerprint()})


def solve_grid(system: MixedSystem, K: Any, nx: Any = 96, *, order: Any = DEFAULT_ORDER,
               **options: Any) -> ControllerKernels:
    """The grid method (module docstring): ``K``, ``nx``, ``order`` checked by
    :func:`check_design`, the options (``tol``, ``max_iter``, ``n_modes``, ``n_modes_delta``,
    ``corner_levels``, ``anderson``) as documented in
    :func:`thermobeam.design.kernels.solve_controller_kernels`, the entry point, which also refuses
    unknown option names.

    Parameters
    ----------
    system : MixedSystem
        The system.
    K : array_like
        The gain, shape (1, n), gamma(0) = -K (kerLGmab), with A + B K Hurwitz (gstx).
    nx : int, default 96
        The number of intervals of the uniform kernel grid, in [4 order + 4, :data:`NX_MAX`].
    order : int, default DEFAULT_ORDER
        The polynomial degree p of the stencils, one of :data:`ORDERS`.
    **options
        ``tol``, ``max_iter``, ``n_modes``, ``n_modes_delta``, ``corner_levels``,
        ``anderson`` (:func:`thermobeam.design.kernels.solve_controller_kernels`).

    Returns
    -------
    ControllerKernels
        The converged kernels.

    Raises
    ------
    KernelConvergenceError
        If the fixed point does not converge within ``max_iter`` sweeps.
    """
    K, nx, order = check_design(system, K, nx, order)
    return _solve_grid(system, K, nx, **_grid_options(nx, order, **options))
