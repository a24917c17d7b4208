"""State feedback of Sec. III on the semi-discrete plant: gain K, the transformation (cxi2bt) on
the grid, and the control law U(t) from the dynamic boundary beta_t(1,t) = -c1bar beta(1,t).

Sign conventions (the paper's): U enters (gsz) with +; ``gamma(0) = -K`` (kerLGmab); the target
ODE is ``Xdot = (A + B K) X + B beta(0)`` (gstx), so K must make A + B K Hurwitz.

The direct law (docs/theory/control_law.md §1) comes from requiring the dynamic boundary
(eq:beta1), beta_t(1, t) = -c1bar beta(1, t):

    q0 U = -c1bar beta(1) + q1 eta_t(1) - (c0 + q0 cz) xi(1) - c0 q1 eta(1)
           - gamma(1)(A X + B xi(0))
           + int_0^1 k(1,y) xi_t dy + int_0^1 l(1,y) eta_t dy + kappa0 int_0^1 p(1,y) u_yy dy
           - Upsilon(1) A_d d                                                          (U-dir)

with beta(1) the transformation (cxi2bt) at x = 1.  Every term is a linear functional of the
semi-discrete state, so U = F S.  Two discrete readings are offered (``route=``):

``"pde"`` (default)
    xi_t, eta_t are the plant's own right-hand sides (gsxi)/eps2, (gseta)/eps1 collocated at
    every node (``plant.R_xi``, ``plant.R_eta``; xi_t(1) from the PDE at x = 1), u_yy the
    plant's discrete Laplacian, eta_x(1) inside eta_t(1) the plant's derivative.  The identity
    holds to discretisation error.
``"exact-boundary"``
    beta(1) = F_beta S and dS/dt = A S + B U give F = -F_beta (A + c1bar I)/(F_beta B): the
    discrete beta(1) decays exactly like e^{-c1bar t}; xi_t(1) is then the rate the boundary
    condition (gsxib) imposes.  On the paper's blade its zero dynamics carry spurious
    high-frequency modes with Re > 0 at every nx tried (docs/control.md), which is why it is
    not the default.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from thermobeam._core.readonly import readonly
from thermobeam._core.validation import instance, integer, one_of, real, real_array
from thermobeam.design.kernels import solve_controller_kernels
from thermobeam.design.kernels.controller import DEFAULT_ORDER, NX_MAX, nx_minimum
from thermobeam.design.kernels.solve import METHODS
from thermobeam.errors import ParameterError
from thermobeam.model.system import MixedSystem, place_gain
from thermobeam.plant.semidiscrete import SemiDiscretePlant

ROUTES = ("pde", "exact-boundary")


def _system(system: Any) -> MixedSystem:
    return instance("system", system, MixedSystem, "a MixedSystem")


def _plant(plant: Any) -> SemiDiscretePlant:
    return instance("plant", plant, SemiDiscretePlant, "a SemiDiscretePlant")


def place_K(system: MixedSystem, poles, *, key: str = "poles") -> np.ndarray:
    """K (1, n) with eig(A + B K) = ``poles`` (pole placement).

    Needs Assumption 2's (A, B) controllable and ``poles`` (named ``key`` in errors): n finite,
    distinct numbers, complex ones in conjugate pairs, in the open left half-plane, so that
    A + B K is Hurwitz as (gstx) requires.

    Parameters
    ----------
    system
        The system (its A, B).
    poles
        The n poles of A + B K.
    key
        How errors name ``poles``.

    Returns
    -------
    numpy.ndarray
        K, shape (1, n).
    """
    _system(system).require_controllable()
    # python-control places eig(A - B Kp); the paper's K enters as A + B K, so K = -Kp.
    return check_K(system, -place_gain(key, system.A, system.B, poles), key=key)


def check_K(system: MixedSystem, K: Any, *, key: str = "K") -> np.ndarray:
    """Validate a user K: a real, finite (1, n) row with A + B K Hurwitz (gstx).

    Parameters
    ----------
    system : MixedSystem
        The system (its A, B).
    K : array_like
        The gain to check, shape (1, n).
    key : str, default "K"
        How errors name ``K``.

    Returns
    -------
    numpy.ndarray
        K as a float array, shape (1, n).
    """
    return _system(system).check_gain(K, key)


def design_K(system: MixedSystem, K: Any = None, poles=None, *,
             poles_key: str = "poles") -> np.ndarray:
    """The gain from a given K or, if K is None, from the desired poles of A + B K (gstx).

    A given K takes precedence over ``poles``; errors about the poles name ``poles_key``.

    Parameters
    ----------
    system
        The system (its A, B).
    K
        A gain (1, n) with A + B K Hurwitz, or None.
    poles
        The poles of A + B K when K is None.
    poles_key
        How errors name ``poles``.

    Returns
    -------
    numpy.ndarray
        K, shape (1, n).
    """
    if K is not None:
        return check_K(system, K)
    if poles is None:
        raise ParameterError("K", "give K or the desired poles of A + B K")
    return place_K(system, poles, key=poles_key)


def c1bar_sufficient_bound(system: MixedSystem, K: np.ndarray, Q1=None) -> float:
    """The paper's sufficient condition (eq:conditionbarc1), infimum over admissible h.

    With P1 (A + B K) + (A + B K)^T P1 = -Q1 (default Q1 = I; Q1 symmetric positive definite,
    and A + B K Hurwitz (gstx) so that P1 exists and is positive definite):
    h > 4 |P1 B|^2 / lambda_min(Q1) + lambda_min(Q1) and c1bar > h e/2 + lambda_min(Q1)/2 (the
    printed "++" is a typo).  Only sufficient: any c1bar > 0 gives exponential decay of the
    target system (docs/theory/control_law.md §1); reported, not enforced.

    Parameters
    ----------
    system : MixedSystem
        The system (its A, B).
    K : numpy.ndarray
        The gain, shape (1, n), with A + B K Hurwitz (checked by :func:`check_K`).
    Q1 : array_like, optional
        The symmetric positive definite (n, n) right-hand side of the Lyapunov equation;
        None (default) for the identity.

    Returns
    -------
    float
        The bound h e/2 + lambda_min(Q1)/2 at the infimum of the admissible h.
    """
    import control

    K = check_K(system, K)
    n = system.n
    Q1 = np.eye(n) if Q1 is None else real_array("Q1", Q1, (n, n))
    if not np.allclose(Q1, Q1.T, rtol=1e-12, atol=0):
        raise ParameterError("Q1", "must be symmetric (eq:conditionbarc1)")
    lmin = float(np.linalg.eigvalsh(Q1).min())
    if not lmin > 0:
        raise ParameterError("Q1", f"must be positive definite (eq:conditionbarc1); "
                             f"lambda_min(Q1) = {lmin:.6g}")
    Acl = system.A + system.B @ K
    P1 = np.asarray(control.lyap(Acl.T, Q1), dtype=float)
    h = 4.0 * float(np.linalg.norm(P1 @ system.B)) ** 2 / lmin + lmin
    return h * np.e / 2.0 + lmin / 2.0


def transformation_rows(plant: SemiDiscretePlant, kernels) -> np.ndarray:
    """beta at every node as a linear map of the plant state: ``beta = T @ S`` (cxi2bt).

    beta(x) = xi + gamma X - int_0^x k xi - int_0^x l eta - int_0^1 p u + Upsilon d, with the
    triangle kernels integrated by ``grid.volterra_lower`` (k, l used only on 0 <= y <= x) and
    the heat kernel by ``grid.split_integral`` (split at its kink y = x).

    Parameters
    ----------
    plant : SemiDiscretePlant
        The plant (its grid and the state-to-field maps ``E_xi``, ``E_eta``, ``E_u``, ``E_X``,
        ``E_d``).
    kernels
        The controller kernels: callables k, l, p (on the grid's node pairs), gamma and
        Upsilon (on the nodes).

    Returns
    -------
    numpy.ndarray
        T, shape (number of nodes, size of S): row i gives beta at node ``grid.x[i]``.
    """
    return _rows(_plant(plant), kernels, kernel_integrals(plant, kernels))


def _rows(plant: SemiDiscretePlant, kernels, integrals: KernelIntegrals) -> np.ndarray:
    """:func:`transformation_rows` from the kernels' integral matrices, at their rows."""
    Vk, Vl, Vp = integrals.Vk, integrals.Vl, integrals.Vp
    sel = slice(None) if integrals.rows is None else np.asarray(integrals.rows, dtype=int)
    x = plant.grid.x[sel]
    gam = np.asarray(kernels.gamma(x)).reshape(x.size, -1)
    ups = np.asarray(kernels.Upsilon(x)).reshape(x.size, -1)
    return (plant.E_xi[sel] + gam @ plant.E_X - Vk @ plant.E_xi - Vl @ plant.E_eta
            - Vp @ plant.E_u + ups @ plant.E_d)


#: The rows of the kernels' integrals that the law (U-dir) reads: beta(1), the last node.
LAW_ROWS = (-1,)


@dataclass(frozen=True)
class KernelIntegrals:
    """The kernels' integral matrices on a plant's grid (:func:`kernel_integrals`), read-only:
    ``Vk`` of ``v -> int_0^x k v``, ``Vl`` of ``int_0^x l v``, ``Vp`` of ``int_0^1 p v``, at
    the node indices ``rows`` (None: every row)."""

    rows: tuple[int, ...] | None
    Vk: np.ndarray
    Vl: np.ndarray
    Vp: np.ndarray


@dataclass
class StateFeedback:
    """U = F S on ``plant``; ``T`` maps S to beta at the nodes (``T[-1]`` = beta(1)), formed
    when first read (the law itself needs only its last row)."""

    plant: SemiDiscretePlant
    kernels: Any
    K: np.ndarray
    c1bar: float
    F: np.ndarray

    def __post_init__(self) -> None:
        readonly(self.F)  # a law is shared (design caches, runs, the observer loop)
        self._T: np.ndarray | None = None

    @property
    def T(self) -> np.ndarray:
        """beta at every node as a map of S (:func:`transformation_rows`, the kernels'
        integrals on every row, formed on the first read and kept), read-only."""
        if self._T is None:
            self._T = readonly(transformation_rows(self.plant, self.kernels))
        return self._T

    @property
    def A_cl(self) -> np.ndarray:
        """Closed-loop semi-discrete operator A + B F."""
        return self.plant.A + self.plant.B @ self.F

    @property
    def design_rate(self) -> float:
        """The slower of eig(A + B K) and -c1bar (the target system's rate)."""
        sy = self.plant.system
        return float(max(np.linalg.eigvals(sy.A + sy.B @ self.K).real.max(), -self.c1bar))


def _check_kernels(plant: SemiDiscretePlant, kernels: Any, K: np.ndarray) -> None:
    """The kernels belong to this plant's system and this K.

    Kernels of :func:`~thermobeam.design.kernels.solve_controller_kernels` carry the fingerprint of
    their system (``info["system_fingerprint"]``) and their K; any other object must provide
    the callables k, l, p, gamma, Upsilon (closed-form kernels in the tests)."""
    missing = [f for f in ("k", "l", "p", "gamma", "Upsilon")
               if not callable(getattr(kernels, f, None))]
    if missing:
        raise ParameterError("kernels", f"must provide the kernel callables {missing}",
                             type(kernels).__name__)
    fp = getattr(kernels, "info", {}).get("system_fingerprint")
    if fp is not None and fp != plant.system.fingerprint():
        raise ParameterError("kernels", "were solved for another system (its fingerprint "
                             "differs from the plant's)")
    Kk = getattr(kernels, "K", None)
    if Kk is not None and not np.allclose(np.asarray(Kk, dtype=float).reshape(K.shape), K,
                                          rtol=1e-10, atol=0):
        raise ParameterError("K", f"differs from the K the kernels were solved for "
                             f"({np.ravel(Kk).tolist()})", K.tolist())


def kernel_integrals(plant: SemiDiscretePlant, kernels, rows=None) -> KernelIntegrals:
    """The kernels' integral matrices on the plant's grid, read-only: ``v -> int_0^x k v``,
    ``int_0^x l v`` (``grid.volterra_lower``) and ``int_0^1 p v`` (``grid.split_integral``),
    (N + 1, N + 1) each, or only their rows ``rows`` (:data:`LAW_ROWS`: what the law
    reads).  They depend on the kernels and the grid only (not on c1bar, nor on the rest of the
    plant), so a design cache may keep them (:func:`thermobeam.runs.run.design_loop`).

    Parameters
    ----------
    plant : SemiDiscretePlant
        The plant (its grid).
    kernels
        The controller kernels (callables k, l, p).
    rows : sequence of int, optional
        Only these rows (node indices x_i), (len(rows), N + 1) each; None: every row.

    Returns
    -------
    KernelIntegrals
        ``Vk``, ``Vl``, ``Vp`` and their ``rows``.
    """
    g = _plant(plant).grid
    if rows is not None:
        idx = np.asarray(rows).ravel()
        n = g.n_nodes
        if (idx.size == 0 or not np.issubdtype(idx.dtype, np.integer)
                or np.any((idx < -n) | (idx >= n))):
            raise ParameterError("rows", f"must be node indices of the plant's grid, in "
                                 f"[-{n}, {n})", rows)
        rows = tuple(int(i) for i in idx)
    return KernelIntegrals(rows, *readonly((g.volterra_lower(kernels.k, rows=rows),
                                            g.volterra_lower(kernels.l, rows=rows),
                                            g.split_integral(kernels.p, rows=rows))))


def direct_state_feedback(plant: SemiDiscretePlant, kernels, K: np.ndarray, c1bar: float,
                          route: str = "pde", *, integrals: tuple[np.ndarray, ...] | None = None
                          ) -> StateFeedback:
    """U = F S from (U-dir) on ``plant`` (module docstring; ``route`` 'pde' or
    'exact-boundary').

    Checks: K real (1, n) with A + B K Hurwitz (gstx); c1bar > 0 (eq:beta1); the kernels
    solved for this plant's system and this K; q0 != 0 for route 'pde' (U reaches beta(1)
    only through q0 z, (gsxib)).

    Parameters
    ----------
    plant : SemiDiscretePlant
        The semi-discrete plant the law acts on.
    kernels
        The controller kernels solved for this plant's system and ``K`` (callables k, l, p,
        gamma, Upsilon).
    K : numpy.ndarray
        The gain, shape (1, n), with A + B K Hurwitz (gstx).
    c1bar : float
        The target system's damping c1bar > 0 (eq:beta1).
    route : str, default "pde"
        ``"pde"`` or ``"exact-boundary"`` (module docstring).
    integrals : KernelIntegrals, optional
        :func:`kernel_integrals` of these kernels on this plant's grid, to reuse: every row,
        or their :data:`LAW_ROWS`; None: their :data:`LAW_ROWS` computed here.

    Returns
    -------
    StateFeedback
        The law U = F S, with T (beta at the nodes) and the kernels.
    """
    sy = _plant(plant).system
    K = check_K(sy, K)
    c1bar = real("c1bar", c1bar, positive=True)
    one_of("route", route, ROUTES)
    _check_kernels(plant, kernels, K)
    g = plant.grid
    n = g.n_nodes
    # T, formed when read, needs the integrals on every row: refused now, before any work,
    # where they would not fit (the upwind grid's square matrices)
    g.require_square("the transformation T")
    if integrals is None:  # the last rows, for (U-dir)
        integrals = kernel_integrals(plant, kernels, rows=LAW_ROWS)
    elif (not isinstance(integrals, KernelIntegrals) or integrals.rows not in (None, LAW_ROWS)
          or any(np.shape(V) != (n if integrals.rows is None else len(LAW_ROWS), n)
                 for V in (integrals.Vk, integrals.Vl, integrals.Vp))):
        raise ParameterError("integrals", "must be kernel_integrals(plant, kernels) of this "
                             "plant's grid, every row or its LAW_ROWS")
    last = KernelIntegrals(LAW_ROWS, integrals.Vk[-1:], integrals.Vl[-1:], integrals.Vp[-1:])
    Fb = _rows(plant, kernels, last)[-1]
    if route == "exact-boundary":
        gain = float(Fb @ plant.B[:, 0])
        if abs(gain) < 1e-12 * max(1.0, np.abs(Fb).max()):
            raise ParameterError("q0", "U does not reach beta(1): F_beta B = 0")
        F = -(Fb @ plant.A + c1bar * Fb) / gain
    else:
        if sy.q0 == 0:
            raise ParameterError("q0", "must be non-zero: U reaches beta(1) only through q0 z")
        wk, wl, wp = (V[-1] for V in (last.Vk, last.Vl, last.Vp))
        one = np.array([1.0])
        gam1 = np.asarray(kernels.gamma(one)).reshape(-1)
        ups1 = np.asarray(kernels.Upsilon(one)).reshape(-1)
        q0U = (-c1bar * Fb + sy.q1 * plant.R_eta[-1]
               - (sy.c0 + sy.q0 * sy.cz) * plant.E_xi[-1] - sy.c0 * sy.q1 * plant.E_eta[-1]
               - gam1 @ (sy.A @ plant.E_X + sy.B @ plant.E_xi[[0]])
               + wk @ plant.R_xi + wl @ plant.R_eta
               + sy.kappa0 * (wp[1:-1] @ (g.D2 @ plant.E_u)[1:-1])
               - ups1 @ sy.Ad @ plant.E_d)
        F = q0U / sy.q0
    return StateFeedback(plant, kernels, K, c1bar, F[None, :])


def design_state_feedback(plant: SemiDiscretePlant, *, K: Any = None, K_poles=None,
                          c1bar: float = 10.0, kernel_nx: int = 96, kernel_method: str = "grid",
                          route: str = "pde") -> StateFeedback:
    """The whole state-feedback design on ``plant``: K (given, or by pole placement of
    ``K_poles``; A + B K Hurwitz, (gstx)), the controller kernels (kerK)–(kerPUpb) and the law
    (U-dir) with c1bar > 0 (eq:beta1).  Every parameter is checked before the kernel solve.

    Parameters
    ----------
    plant
        The semi-discrete plant the law acts on.
    K, K_poles
        The gain, or the poles of A + B K that place it (:func:`design_K`).
    c1bar
        The target system's damping c1bar > 0 (eq:beta1).
    kernel_nx
        Intervals of the kernel grid.
    kernel_method
        ``"grid"`` or ``"power-series"``
        (:func:`~thermobeam.design.kernels.solve_controller_kernels`).
    route
        ``"pde"`` or ``"exact-boundary"`` (module docstring).

    Returns
    -------
    StateFeedback
        The law U = F S, its kernels and the closed-loop operator.
    """
    sy = _plant(plant).system
    real("c1bar", c1bar, positive=True)
    one_of("route", route, ROUTES)
    one_of("kernel_method", kernel_method, METHODS)
    integer("kernel_nx", kernel_nx, minimum=nx_minimum(DEFAULT_ORDER), maximum=NX_MAX)
    K = design_K(sy, K=K, poles=K_poles, poles_key="K_poles")
    kernels = solve_controller_kernels(sy, K, nx=kernel_nx, method=kernel_method)
    return direct_state_feedback(plant, kernels, K, c1bar, route=route)
