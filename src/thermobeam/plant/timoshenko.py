"""The full Timoshenko blade (rotary inertia mu = rho I kept) as a semi-discrete linear plant.

The paper designs on the slender model (mu = 0 in (st1)); this module keeps mu and simulates
(st0), (st1), (st3), the heat PDE (ht)–(htbd) and the tip, root and disk boundary conditions
as they are (derivation: docs/timoshenko.md).  Dimensionless, x in [0, 1] (x = 0 the free tip,
x = 1 the root at the disk), the rotating frame of (up0om)–(up3om)::

    eps varpi_tt - varpi_xx = -Phi_x + k1 varpi_t + k2 varpi_x                       (st0)
    mu  Phi_tt   - Phi_xx   = -b^2 (Phi - varpi_x) + I0 DeltaT_x                      (st1)
    J Delta omega' = 2 c Delta omega + U                                             (st3)
    DeltaT_t = kappa' DeltaT_xx,  DeltaT(0) = q d - Gamma varpi(0),  DeltaT(1) = 0      (ht), (htbd)
    varpi_t(1) = R Delta omega,  varpi_x(0) = Phi(0) - Q1 varpi(0) - Q2 varpi_t(0),
    Phi_x(1) = u1,  Phi_x(0) = sigma I0 DeltaT(0)                             (eq:Phi1), (eq:Phi0)

(a root damper ``k = root_damping`` makes the root moment ``u1 - k Phi_t(1)``).

**Structural damping** (Rayleigh, docs/timoshenko.md §7; both 0 by default).  A viscous
(mass-proportional) rate ``alpha >= 0`` and a Kelvin–Voigt (stiffness-proportional) retardation
time ``tau >= 0`` acting on both the shear force and the bending moment: b^2 (varpi_x - Phi)
becomes b^2 [(varpi_x - Phi) + tau (varpi_x - Phi)_t] and Phi_x becomes Phi_x + tau Phi_xt
everywhere, in the equations and the natural boundary conditions::

    eps varpi_tt = [(varpi_x - Phi) + tau (varpi_x - Phi)_t]_x + k1 varpi_t + k2 varpi_x
                   - alpha eps varpi_t                                               (st0)
    mu  Phi_tt   = [Phi_x + tau Phi_xt]_x + b^2 [(varpi_x - Phi) + tau (varpi_x - Phi)_t]
                   + I0 DeltaT_x - alpha mu Phi_t                                    (st1)
    x = 0:  (varpi_x - Phi) + tau (varpi_x - Phi)_t = -Q1 varpi - Q2 varpi_t,
            Phi_x + tau Phi_xt = sigma I0 DeltaT(0)
    x = 1:  varpi_t = R Delta omega,   Phi_x + tau Phi_xt = u1 - k Phi_t

(modal damping ratios alpha / (2 omega) and tau omega / 2).  ``alpha`` is carried by the
Riemann form below (:class:`TimoshenkoPlant`); ``tau`` makes the velocities parabolic, and
:class:`KelvinVoigtPlant` discretises that model.  :func:`full_timoshenko_plant` picks the
plant.

**First-order form, four characteristic speeds.**  With ``s = sqrt(eps)``, ``m = sqrt(mu)``
the Riemann variables ``r = s varpi_t + varpi_x``, ``l = s varpi_t - varpi_x`` (speeds -1/s,
+1/s) and ``p = m Phi_t + Phi_x``, ``q = m Phi_t - Phi_x`` (speeds -1/m, +1/m) satisfy::

    s r_t =  r_x + F1,   s l_t = -l_x + F1,   F1 = -(p - q)/2 + k1 (r + l)/(2 s) + k2 (r - l)/2
    m p_t =  p_x + F2,   m q_t = -q_x + F2,   F2 = -b^2 (Phi - (r - l)/2) + I0 DeltaT_x

(with viscous damping F1 gets ``- alpha eps (r + l)/(2 s)`` and F2 ``- alpha mu (p + q)/(2 m)``)

with ``Phi = Y + 1/2 int_0^x (p - q) dy`` and the tip states ``X = varpi(0)``,
``Y = Phi(0)``: ``X' = varpi_t(0)``, ``Y' = Phi_t(0)``.  r and p enter at x = 1, l and q at
x = 0; the boundary conditions give the inflow values::

    r(1) = -l(1) + 2 s R z                          (varpi_t(1) = R Delta omega, z = Delta omega)
    p(1) =  q(1) + 2 u1                             (Phi_x(1) = u1; clamped root: p(1) = -q(1))
    l(0) = ((s + Q2) r(0) + 2 s (Q1 X - Y)) / (s - Q2)
    q(0) =  p(0) - 2 sigma I0 T0,   T0 = q d - Gamma X
    X' = (r(0) + Q1 X - Y) / (s - Q2),   Y' = (p(0) - sigma I0 T0) / m

**The root moment u1** is the paper's functional of the state (the choice that makes Phi(0) = 0
on the slender model), after one integration by parts of its DeltaT_y term::

    u1 = (1 + sigma) I0 cosh(b) T0 - b^2 int_0^1 cosh(b (1 - y)) varpi_y dy
         - b I0 int_0^1 sinh(b (1 - y)) DeltaT dy

computed from the plant's own state (``root="paper"``: the default, as in the slender model,
where u1 is part of the open loop), switched off (``root="free-moment"``: a hinged root, for
the classical frequency check), or the root clamped (``root="clamped"``: Phi(1) = 0).  Under
output feedback it can instead be computed from the observer's estimate
(:meth:`TimoshenkoPlant.u1_from_design_state`, used by :func:`slender_design_on_full_plant`).

**Discretisation.**  The slender plant's method (:mod:`thermobeam.plant.semidiscrete`): the fields
at the grid's nodes, each characteristic fed at its inflow end by eliminating its boundary
node exactly, transport derivatives ``D_left`` (r, p) and ``D_right`` (l, q), the heat
equation with ``D2``, ``DeltaT_x`` by ``D``, the integral for Phi by ``Q``.  Dense on both
grids.  The disk input is the general form's ``U_g = U/J`` (z' = c0 z + U_g, c0 = 2c/J), the
same input column as the slender plant.

**The Kelvin–Voigt plant** (:class:`KelvinVoigtPlant`, ``tau > 0``, Chebyshev grids).  The
state holds the velocities and strains ``v = varpi_t``, ``w = Phi_t``, ``S = varpi_x - Phi``,
``kappa = Phi_x``, with ``S_t = v_x - w``, ``kappa_t = w_x``, ``Phi = Y + int_0^x kappa`` and
``varpi_x = S + Phi``; (st0), (st1) in the shear-force form
``eps v_t = (S + tau S_t)_x + ...``, ``mu w_t = (kappa + tau kappa_t)_x + b^2 (S + tau S_t) +
...``.  Collocation at the nodes with the matrix ``D``: v and w at the interior nodes, their
boundary values eliminated exactly (v(1) = R z; w(0), w(1) from the two moment conditions, a
2 x 2 system, or w(1) = 0 for a clamped root; then v(0) from the tip shear condition, which
needs ``tau D[0, 0] + Q2 != 0``); S and kappa at every node (pointwise, no boundary condition
of their own).  The heat equation, disk, tip states X' = v(0), Y' = w(0), exosystem and u1
(the same functional of varpi_x = S + Phi and DeltaT) as in the undamped plant.  The grid must
resolve the Kelvin–Voigt boundary layer at the tip: on coarser grids the anti-damping tip force
Q2 gives spurious growing modes (docs/timoshenko.md §7).

**The slender design's state.**  The slender model's variables are functions of this state:
``xi = r / phi2``, ``eta_g = l / (r0 phi1)``, ``u = DeltaT``, ``z``, ``X``, ``d``
(docs/theory/blade_model.md §4–5); :meth:`TimoshenkoPlant.slender_projection` is that map on
the interior nodes, so a law designed on the slender plant on the same grid acts on it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from thermobeam._core import validation as check
from thermobeam._core.readonly import readonly
from thermobeam._core.resources import require_memory
from thermobeam.errors import ParameterError
from thermobeam.model.blade import Blade
from thermobeam.numerics.grid import Grid, GridKind

#: How the root moment u1 (eq:Phi1) is set.
ROOTS = ("paper", "free-moment", "clamped")
#: The smallest rotary inertia the full plant takes: the rotation wave's speed 1/sqrt(mu) is
#: then 1e8, far beyond what any grid here resolves (the slender model is mu = 0); the
#: studies of the slender limit go down to 1e-14, and mu = 1e-300 gave a NaN operator.
MU_MIN = 1e-16


def _dense(M) -> np.ndarray:
    return M.toarray() if hasattr(M, "toarray") else np.asarray(M, dtype=float)


def check_mu(mu: float, key: str = "[model] mu") -> float:
    """``mu`` as a rotary inertia the full plant can take: real, finite, >= :data:`MU_MIN`.

    Parameters
    ----------
    mu : float
        The dimensionless rotary inertia to check.
    key : str
        The parameter name the error names.

    Returns
    -------
    float
        ``mu`` as a float.

    Raises
    ------
    ParameterError
        Naming ``key``, if ``mu`` is not a real, finite number >= :data:`MU_MIN`.
    """
    mu = check.real(key, mu, positive=True)
    if mu < MU_MIN:
        raise ParameterError(key, f"must be >= {MU_MIN:g}: the rotation wave's speed "
                             "1/sqrt(mu) would be beyond any grid (the slender model is "
                             'kind = "slender", mu = 0)', mu)
    return mu


@dataclass(frozen=True)
class TimoshenkoModel:
    """Coefficients of the full model (module docstring), dimensionless.

    ``eps``, ``mu`` > 0, ``b2`` = b^2 = k'GA, ``a`` = eps b^2 (mass per length); ``k1``,
    ``k2`` (piston theory), ``Q1``, ``Q2`` (tip force; ``Q2 != s``), ``R`` (disk radius /
    length), ``I0`` (thermal moment, per kelvin), ``sigma`` (+1: the printed tip condition
    Phi_x(0) = +I0 DeltaT(0), -1: the Hamilton sign), ``Gamma``, ``kappa``, ``q`` (1, m),
    ``Ad`` (m, m), ``c0`` = 2c/J, ``J``; ``root`` (:data:`ROOTS`), ``root_damping`` = k >= 0
    (Phi_x(1) = u1 - k Phi_t(1)); the Rayleigh structural damping (module docstring):
    ``alpha`` >= 0, the viscous (mass-proportional) rate, and ``tau`` >= 0, the Kelvin–Voigt
    (stiffness-proportional) retardation time of the shear force and the bending moment;
    both 0 by default (undamped).  The slender model's Riemann weights ``phi1``, ``phi2`` and
    ``r0`` are derived from the same numbers."""

    eps: float
    mu: float
    b2: float
    k1: float
    k2: float
    Q1: float
    Q2: float
    R: float
    I0: float
    sigma: float
    Gamma: float
    kappa: float
    q: np.ndarray
    Ad: np.ndarray
    c0: float
    J: float
    root: str = "paper"
    root_damping: float = 0.0
    alpha: float = 0.0
    tau: float = 0.0

    def __post_init__(self) -> None:
        for name in ("eps", "mu", "b2", "kappa", "J"):
            check.real(f"[model] {name}" if name == "mu" else name, getattr(self, name),
                       positive=True)
        check_mu(self.mu)
        for name in ("k1", "k2", "Q1", "Q2", "R", "I0", "Gamma", "c0"):
            check.real(name, getattr(self, name))
        if self.sigma not in (1.0, -1.0):
            raise ParameterError("sigma", "must be +1 or -1", self.sigma)
        Ad = check.real_array("Ad", self.Ad, ndim=2)
        q = check.real_array("q", self.q).reshape(1, -1)
        if Ad.shape != (q.shape[1], q.shape[1]):
            raise ParameterError("Ad", f"must be ({q.shape[1]}, {q.shape[1]})", self.Ad)
        object.__setattr__(self, "Ad", readonly(Ad.copy()))
        object.__setattr__(self, "q", readonly(q.copy()))
        check.one_of("root", self.root, ROOTS)
        check.real("root_damping", self.root_damping, nonnegative=True)
        for name in ("alpha", "tau"):
            check.real(f"[model] {name}", getattr(self, name), nonnegative=True)
        if self.root_damping > 0 and self.root == "clamped":
            raise ParameterError("root_damping", "a clamped root has no moment to damp with")
        if abs(self.s - self.Q2) <= 1e-12 * self.s:
            raise ParameterError("Q2", f"must differ from sqrt(eps) = {self.s:.6g} (the tip "
                                 "condition cannot be solved for the inflow l(0))", self.Q2)

    @classmethod
    def from_blade(cls, blade: Blade, mu: float | None = None, root: str = "paper"
                   ) -> TimoshenkoModel:
        """The full model of ``blade``.

        ``mu`` defaults to the physical rho I of Table I in the blade's time scale; the
        structural damping is the blade's (:class:`~thermobeam.model.blade.StructuralDamping`:
        alpha, tau).

        Parameters
        ----------
        blade : Blade
            The blade (its parameters, scenario and open choices give every coefficient).
        mu : float, optional
            The dimensionless rotary inertia, > 0; None (the default) takes the blade's
            physical ``mu_phys``.
        root : str
            How the root moment u1 is set, one of :data:`ROOTS` (default ``"paper"``).

        Returns
        -------
        TimoshenkoModel
            The full model's coefficients.
        """
        sc = blade.scenario
        mu = blade.mu_phys if mu is None else check.real("[model] mu", mu, positive=True)
        sigma = -1.0 if blade.choices.tip_heat_sign == "hamilton" else 1.0
        return cls(eps=blade.eps, mu=mu, b2=blade.b**2, k1=sc.k1, k2=sc.k2, Q1=sc.Q1,
                   Q2=sc.Q2, R=blade.params.R / blade.params.L, I0=blade.I0, sigma=sigma,
                   Gamma=blade.Gamma, kappa=sc.kappa, q=np.asarray(sc.q, dtype=float),
                   Ad=np.asarray(sc.Ad, dtype=float), c0=2.0 * blade.c_nd / blade.J_nd,
                   J=blade.J_nd, root=root, alpha=blade.damping_alpha,
                   tau=blade.damping_tau)

    def with_(self, **changes: Any) -> TimoshenkoModel:
        return replace(self, **changes)

    @property
    def s(self) -> float:
        return float(np.sqrt(self.eps))

    @property
    def m(self) -> float:
        return float(np.sqrt(self.mu))

    @property
    def b(self) -> float:
        return float(np.sqrt(self.b2))

    @property
    def a(self) -> float:
        """Mass per length a = rho A = eps b^2."""
        return self.eps * self.b2

    @property
    def n_d(self) -> int:
        return self.q.shape[1]

    # The slender model's Riemann weights (trm0), (trm1) and the rescaling r0 (scaling (b)).
    @property
    def a_r(self) -> float:
        return (self.k1 + self.s * self.k2) / (2.0 * self.s)

    @property
    def a_s(self) -> float:
        return (self.k1 - self.s * self.k2) / (2.0 * self.s)

    @property
    def r0(self) -> float:
        return (self.s + self.Q2) / (self.s - self.Q2)

    def phi1(self, x):
        """The slender model's Riemann weight phi1(x) = exp(a_s x).

        Parameters
        ----------
        x : array_like
            Positions in [0, 1].

        Returns
        -------
        numpy.ndarray
            phi1 at ``x``, the shape of ``x``.
        """
        return np.exp(self.a_s * np.asarray(x, dtype=float))

    def phi2(self, x):
        """The slender model's Riemann weight phi2(x) = exp(-a_r x).

        Parameters
        ----------
        x : array_like
            Positions in [0, 1].

        Returns
        -------
        numpy.ndarray
            phi2 at ``x``, the shape of ``x``.
        """
        return np.exp(-self.a_r * np.asarray(x, dtype=float))


@dataclass(frozen=True)
class _FullLayout:
    """What both full plants' states share after their four beam fields (4 N entries):
    DeltaT at nodes 1..N-1, then z = Delta omega, X = varpi(0), Y = Phi(0), d (m)."""

    N: int
    m: int

    @property
    def u(self) -> slice:
        return slice(4 * self.N, 5 * self.N - 1)

    @property
    def z(self) -> int:
        return 5 * self.N - 1

    @property
    def X(self) -> int:
        return 5 * self.N

    @property
    def Y(self) -> int:
        return 5 * self.N + 1

    @property
    def d(self) -> slice:
        return slice(5 * self.N + 2, 5 * self.N + 2 + self.m)

    @property
    def size(self) -> int:
        return 5 * self.N + 2 + self.m


@dataclass(frozen=True)
class TimoshenkoLayout(_FullLayout):
    """Where each unknown lives in the state: r at nodes 0..N-1, l at 1..N, p at 0..N-1,
    q at 1..N, then the shared part (:class:`_FullLayout`: DeltaT, z, X, Y, d)."""

    def _field(self, k: int) -> slice:
        return slice(k * self.N, (k + 1) * self.N)

    @property
    def r(self) -> slice:
        return self._field(0)

    @property
    def l(self) -> slice:
        return self._field(1)

    @property
    def p(self) -> slice:
        return self._field(2)

    @property
    def q(self) -> slice:
        return self._field(3)



class TimoshenkoPlant:
    """The full model on ``grid`` as ``dP/dt = A P + B U_g`` (module docstring).

    Attributes: ``A``, ``B`` (U_g on z), ``layout``, ``grid``, ``model``; the full nodal field
    maps ``E_r``, ``E_l``, ``E_p``, ``E_q``, ``E_u`` ((N+1, size), boundary values from the
    boundary conditions), ``E_Phi`` (Phi at the nodes), ``u1_row`` (the root moment as a row,
    zero unless ``root="paper"``), ``B_u1`` (the column through which a root moment given
    from outside enters: ``A`` is ``A_free + B_u1 u1_row``), ``keep`` (the states with d
    left out: the exosystem is autonomous, d = 0 is invariant)."""

    def __init__(self, model: TimoshenkoModel, grid: Grid):
        check.instance("model", model, TimoshenkoModel, "a TimoshenkoModel")
        check.instance("grid", grid, Grid, "a Grid (thermobeam.make_grid)")
        if model.tau > 0:  # the Riemann form has no parabolic part to carry it
            raise ParameterError("[model] tau", "Kelvin–Voigt damping needs the damped plant "
                                 "(full_timoshenko_plant)", model.tau)
        self.model, self.grid = model, grid
        mo, N, x = model, grid.N, grid.x
        self.layout = L = TimoshenkoLayout(N, model.n_d)
        S = L.size
        require_memory(f"the dense Timoshenko plant ({S} x {S}, nx = {N})", 8.0 * S * S * 14)
        Dl, Dr, D, D2 = (_dense(grid.D_left), _dense(grid.D_right), _dense(grid.D),
                         _dense(grid.D2))
        # Extended coordinates [P; u1]: the root moment as one more unknown, so that the
        # operator with u1 given from outside is A_free + B_u1 u1.
        ext = np.eye(S + 1)
        Ez, EX, EY, Ed, Eu1 = ext[L.z], ext[L.X], ext[L.Y], ext[L.d], ext[S]

        def field_map(sl: slice, first: int) -> np.ndarray:
            E = np.zeros((N + 1, S + 1))
            E[first:first + N] = ext[sl]
            return E

        Er, El, Ep, Eq = (field_map(L.r, 0), field_map(L.l, 1), field_map(L.p, 0),
                          field_map(L.q, 1))
        T0 = mo.q[0] @ Ed - mo.Gamma * EX
        Eu = np.zeros((N + 1, S + 1))
        Eu[1:N] = ext[L.u]
        Eu[0] = T0
        s, m, b = mo.s, mo.m, mo.b
        # Inflow values (module docstring).
        Er[N] = -El[N] + 2.0 * s * mo.R * Ez
        El[0] = ((s + mo.Q2) * Er[0] + 2.0 * s * (mo.Q1 * EX - EY)) / (s - mo.Q2)
        Eq[0] = Ep[0] - 2.0 * mo.sigma * mo.I0 * T0
        if mo.root == "clamped":
            Ep[N] = -Eq[N]
        else:  # Phi_x(1) = u1 - k Phi_t(1): p(1) = ((1 - k/m) q(1) + 2 u1) / (1 + k/m)
            kr = mo.root_damping / m
            Ep[N] = ((1.0 - kr) * Eq[N] + 2.0 * Eu1) / (1.0 + kr)
        Phi = EY + 0.5 * grid.Q @ (Ep - Eq)
        F1 = -0.5 * (Ep - Eq) + mo.k1 * (Er + El) / (2.0 * s) + mo.k2 * 0.5 * (Er - El)
        F2 = -mo.b2 * (Phi - 0.5 * (Er - El)) + mo.I0 * (D @ Eu)
        if mo.alpha:  # viscous damping -alpha eps varpi_t, -alpha mu Phi_t (skipped at 0: A
            # stays bit-identical to the undamped plant's)
            F1 = F1 - mo.alpha * mo.eps * (Er + El) / (2.0 * s)
            F2 = F2 - mo.alpha * mo.mu * (Ep + Eq) / (2.0 * m)
        M = np.zeros((S, S + 1))
        M[L.r] = ((Dl @ Er + F1) / s)[:N]
        M[L.l] = ((-Dr @ El + F1) / s)[1:]
        M[L.p] = ((Dl @ Ep + F2) / m)[:N]
        M[L.q] = ((-Dr @ Eq + F2) / m)[1:]
        M[L.u] = mo.kappa * (D2 @ Eu)[1:N]
        M[L.z] = mo.c0 * Ez
        M[L.X] = (Er[0] + mo.Q1 * EX - EY) / (s - mo.Q2)
        M[L.Y] = (Ep[0] - mo.sigma * mo.I0 * T0) / m
        M[L.d] = mo.Ad @ Ed
        # u1 of the paper from the state: varpi_y = (r - l)/2 and DeltaT at the nodes.
        w = grid.w
        u1 = ((1.0 + mo.sigma) * mo.I0 * np.cosh(b) * T0
              - mo.b2 * (w * np.cosh(b * (1.0 - x))) @ (0.5 * (Er - El))
              - b * mo.I0 * (w * np.sinh(b * (1.0 - x))) @ Eu)[:S]
        self.u1_row = readonly(u1 if mo.root == "paper" else np.zeros(S))
        self.A_free, self.B_u1 = readonly(M[:, :S]), readonly(M[:, S:])
        A = M[:, :S] + M[:, S:] @ self.u1_row[None, :]
        B = np.zeros((S, 1))
        B[L.z, 0] = 1.0
        self.A, self.B = readonly(A), readonly(B)

        def closed(E: np.ndarray) -> np.ndarray:  # u1 = u1_row P substituted
            return E[:, :S] + np.outer(E[:, S], self.u1_row)

        self.E_r, self.E_l, self.E_u = (readonly(closed(E)) for E in (Er, El, Eu))
        self.E_p, self.E_q, self.E_Phi = (readonly(closed(E)) for E in (Ep, Eq, Phi))
        self.keep = readonly(np.r_[0:L.d.start])

    def root_moment(self, P: np.ndarray, u1: np.ndarray | float) -> np.ndarray:
        """The bending moment Phi_x(1) at the root of state(s) ``P`` (last axis = state).

        When the root receives the moment ``u1`` (the state's own ``P @ u1_row``, or one from
        an estimate): ``u1 - k Phi_t(1) = (u1 - (k/m) q(1)) / (1 + k/m)`` with the inflow p(1)
        eliminated; for a clamped root the reaction ``-q(1)``.

        Parameters
        ----------
        P : numpy.ndarray
            A state (size,) or states (..., size) of this plant.
        u1 : numpy.ndarray or float
            The moment applied at the root, one per state (broadcast against ``P``'s leading
            axes); not used for a clamped root.

        Returns
        -------
        numpy.ndarray
            The root bending moment (dimensionless), one per state.
        """
        q1 = np.asarray(P) @ self.E_q[-1]
        if self.model.root == "clamped":
            return -q1
        kr = self.model.root_damping / self.model.m
        return (np.asarray(u1) - kr * q1) / (1.0 + kr)

    # --- the slender model's variables as functions of this state ----------------------------
    def slender_projection(self, n_X: int = 1) -> np.ndarray:
        """``Pi`` (slender size x size): the slender plant's state on the same grid
        (:class:`~thermobeam.plant.semidiscrete.StateLayout`: xi at nodes 0..N-1, eta_g at 1..N,
        u at 1..N-1, z, X, d) from this one: ``xi = r / phi2``, ``eta_g = l / (r0 phi1)``
        (trm0), (trm1) with scaling (b), the rest unchanged.  Y = Phi(0) has no slender
        counterpart (the slender u1 makes it 0).

        Parameters
        ----------
        n_X : int
            The slender plant's number of tip states X; must be 1 (the blade has one).

        Returns
        -------
        numpy.ndarray
            ``Pi`` (3 N + 1 + m, size).

        Raises
        ------
        ParameterError
            If ``n_X != 1``.
        """
        if n_X != 1:
            raise ParameterError("n_X", "the blade has one tip state X", n_X)
        mo, L, N, x = self.model, self.layout, self.grid.N, self.grid.x
        n_s = 3 * N + n_X + mo.n_d
        Pi = np.zeros((n_s, L.size))
        i = np.arange(N)
        Pi[i, L.r.start + i] = 1.0 / mo.phi2(x[:N])
        Pi[N + i, L.l.start + i] = 1.0 / (mo.r0 * mo.phi1(x[1:]))
        Pi[2 * N + np.arange(N - 1), L.u.start + np.arange(N - 1)] = 1.0
        Pi[3 * N - 1, L.z] = 1.0
        Pi[3 * N, L.X] = 1.0
        Pi[3 * N + 1 + np.arange(mo.n_d), L.d.start + np.arange(mo.n_d)] = 1.0
        return Pi

    def measurements(self, C: float) -> np.ndarray:
        """The slender observer's measurements ``y = (xi(0), C X, u(0))`` of this state.

        ``xi(0) = r(0)`` (phi2(0) = 1), ``C X`` with the slender model's C,
        ``u(0) = DeltaT(0)``.

        Parameters
        ----------
        C : float
            The slender model's output coefficient of X (its ``C``, one tip state).

        Returns
        -------
        numpy.ndarray
            The measurement matrix (3, size).
        """
        L = self.layout
        Cy = np.zeros((3, L.size))
        Cy[0] = self.E_r[0]
        Cy[1, L.X] = float(C)
        Cy[2] = self.E_u[0]
        return Cy

    def initial_state(self, varpi_t, varpi_x, Phi_t, Phi_x, DeltaT, z0: float, X0: float,
                      Y0: float, d0) -> np.ndarray:
        """Pack initial data (callables of x or nodal arrays) into a state.

        The Riemann variables at their state nodes; boundary nodes follow the boundary
        conditions.

        Parameters
        ----------
        varpi_t, varpi_x, Phi_t, Phi_x, DeltaT : callable or array_like
            The initial fields: callables of the nodes x or values broadcast to the nodes
            (N+1,), finite at every node.  ``r = s varpi_t + varpi_x`` and
            ``p = m Phi_t + Phi_x`` are kept at nodes 0..N-1, ``l``, ``q`` at 1..N and DeltaT
            at 1..N-1.
        z0 : float
            The initial z = Delta omega.
        X0 : float
            The initial tip displacement X = varpi(0).
        Y0 : float
            The initial tip rotation Y = Phi(0).
        d0 : array_like
            The initial disturbance state d, m finite values.

        Returns
        -------
        numpy.ndarray
            The state vector (size,).

        Raises
        ------
        ParameterError
            If a field is not finite at every node or a scalar or ``d0`` is not valid.
        """
        mo, L, x = self.model, self.layout, self.grid.x
        s, m, N = mo.s, mo.m, self.grid.N
        vt, vx, pt, px, T = (_nodal(k, f, x) for k, f in (
            ("varpi_t", varpi_t), ("varpi_x", varpi_x), ("Phi_t", Phi_t), ("Phi_x", Phi_x),
            ("DeltaT", DeltaT)))
        P0 = np.zeros(L.size)
        P0[L.r] = (s * vt + vx)[:N]
        P0[L.l] = (s * vt - vx)[1:]
        P0[L.p] = (m * pt + px)[:N]
        P0[L.q] = (m * pt - px)[1:]
        P0[L.u] = T[1:N]
        P0[L.z] = check.real("z0", z0)
        P0[L.X] = check.real("X0", X0)
        P0[L.Y] = check.real("Y0", Y0)
        P0[L.d] = check.vector("d0", d0, mo.n_d)
        return P0


@dataclass(frozen=True)
class KelvinVoigtLayout(_FullLayout):
    """Where each unknown lives in the state: v = varpi_t at nodes 1..N-1, w = Phi_t at
    1..N-1, S = varpi_x - Phi at 0..N, kappa = Phi_x at 0..N, then the shared part
    (:class:`_FullLayout`: DeltaT, z, X, Y, d)."""

    @property
    def v(self) -> slice:
        return slice(0, self.N - 1)

    @property
    def w(self) -> slice:
        return slice(self.N - 1, 2 * self.N - 2)

    @property
    def S(self) -> slice:
        return slice(2 * self.N - 2, 3 * self.N - 1)

    @property
    def kappa(self) -> slice:
        return slice(3 * self.N - 1, 4 * self.N)



class KelvinVoigtPlant:
    """The full model with Kelvin–Voigt damping (``model.tau > 0``) on a Chebyshev ``grid`` as
    ``dP/dt = A P + B U_g`` (module docstring, "The Kelvin–Voigt plant").  The state has the
    undamped plant's size ``5 N + 2 + m``, with DeltaT, z, X, Y and d at the same indices.

    Parameters
    ----------
    model
        The full model; ``tau > 0`` (``alpha``, ``root_damping`` and every root option are
        carried as well).
    grid
        A Chebyshev grid (:func:`thermobeam.numerics.grid.make_grid`).

    Attributes: ``A``, ``B`` (U_g on z, as the undamped plant), ``layout``
    (:class:`KelvinVoigtLayout`), ``grid``, ``model``; the nodal field maps ((N+1, size),
    boundary values from the boundary conditions, u1 = ``u1_row P`` substituted) ``E_v``,
    ``E_w``, ``E_S``, ``E_kappa``, ``E_u`` (DeltaT), ``E_Phi``, and the undamped plant's
    Riemann maps ``E_r = s v + varpi_x``, ``E_l = s v - varpi_x``, ``E_p = m w + kappa``,
    ``E_q = m w - kappa`` of the same fields; ``u1_row``, ``B_u1``, ``A_free`` and ``keep`` as
    :class:`TimoshenkoPlant`.
    """

    def __init__(self, model: TimoshenkoModel, grid: Grid):
        check.instance("model", model, TimoshenkoModel, "a TimoshenkoModel")
        check.instance("grid", grid, Grid, "a Grid (thermobeam.make_grid)")
        if not model.tau > 0:
            raise ParameterError("[model] tau", "must be > 0 for the Kelvin–Voigt plant (the "
                                 "undamped one is TimoshenkoPlant)", model.tau)
        if grid.kind is not GridKind.CHEBYSHEV:
            raise ParameterError("discretisation", "the Kelvin–Voigt plant (tau > 0) is "
                                 "discretised on Chebyshev grids only", grid.kind.value)
        self.model, self.grid = model, grid
        mo, N, x, tau = model, grid.N, grid.x, model.tau
        self.layout = L = KelvinVoigtLayout(N, model.n_d)
        S = L.size
        require_memory(f"the dense Kelvin–Voigt Timoshenko plant ({S} x {S}, nx = {N})",
                       8.0 * S * S * 14)
        D, D2 = _dense(grid.D), _dense(grid.D2)
        # Extended coordinates [P; u1], as in TimoshenkoPlant: A = A_free + B_u1 u1_row.
        ext = np.eye(S + 1)
        Ez, EX, EY, Ed, Eu1 = ext[L.z], ext[L.X], ext[L.Y], ext[L.d], ext[S]

        def field_map(sl: slice, first: int) -> np.ndarray:
            E = np.zeros((N + 1, S + 1))
            E[first:first + sl.stop - sl.start] = ext[sl]
            return E

        Ev, Ew = field_map(L.v, 1), field_map(L.w, 1)
        ES, Ek = field_map(L.S, 0), field_map(L.kappa, 0)
        T0 = mo.q[0] @ Ed - mo.Gamma * EX
        Eu = np.zeros((N + 1, S + 1))
        Eu[1:N] = ext[L.u]
        Eu[0] = T0
        # w(0), w(1) from the moment conditions kappa + tau D w = sigma I0 T0 (x = 0) and
        # = u1 - k w (x = 1); the rows of Ew at 0 and N are still zero here.
        g0 = mo.sigma * mo.I0 * T0 - Ek[0] - tau * (D[0] @ Ew)
        if mo.root == "clamped":  # w(1) = 0 keeps Phi(1) = 0
            Ew[0] = g0 / (tau * D[0, 0])
        else:
            gN = Eu1 - Ek[N] - tau * (D[N] @ Ew)
            M2 = np.array([[tau * D[0, 0], tau * D[0, N]],
                           [tau * D[N, 0], tau * D[N, N] + mo.root_damping]])
            Ew[[0, N]] = np.linalg.solve(M2, np.vstack([g0, gN]))
        # v(1) = R z, then v(0) from S + tau (D v - w) = -Q1 X - Q2 v at x = 0.
        Ev[N] = mo.R * Ez
        c0 = tau * D[0, 0] + mo.Q2
        if abs(c0) <= 1e-12 * (abs(tau * D[0, 0]) + abs(mo.Q2)):
            raise ParameterError("[model] tau", f"tau D[0, 0] + Q2 = 0 on this grid (nx = {N}): "
                                 "the tip shear condition cannot be solved for v(0)", tau)
        Ev[0] = (-mo.Q1 * EX - ES[0] + tau * Ew[0] - tau * (D[0] @ Ev)) / c0
        Phi = EY + grid.Q @ Ek
        varpi_x = ES + Phi
        S_t, kappa_t = D @ Ev - Ew, D @ Ew
        shear, moment = ES + tau * S_t, Ek + tau * kappa_t  # shear force / b^2, moment
        dv = (D @ shear + mo.k1 * Ev + mo.k2 * varpi_x) / mo.eps - mo.alpha * Ev
        dw = (D @ moment + mo.b2 * shear + mo.I0 * (D @ Eu)) / mo.mu - mo.alpha * Ew
        M = np.zeros((S, S + 1))
        M[L.v], M[L.w] = dv[1:N], dw[1:N]
        M[L.S], M[L.kappa] = S_t, kappa_t
        M[L.u] = mo.kappa * (D2 @ Eu)[1:N]
        M[L.z] = mo.c0 * Ez
        M[L.X], M[L.Y] = Ev[0], Ew[0]
        M[L.d] = mo.Ad @ Ed
        # u1 of the paper from the state: varpi_y = S + Phi and DeltaT at the nodes.
        w, b = grid.w, mo.b
        u1 = ((1.0 + mo.sigma) * mo.I0 * np.cosh(b) * T0
              - mo.b2 * (w * np.cosh(b * (1.0 - x))) @ varpi_x
              - b * mo.I0 * (w * np.sinh(b * (1.0 - x))) @ Eu)[:S]
        self.u1_row = readonly(u1 if mo.root == "paper" else np.zeros(S))
        self.A_free, self.B_u1 = readonly(M[:, :S]), readonly(M[:, S:])
        self.A = readonly(M[:, :S] + M[:, S:] @ self.u1_row[None, :])
        B = np.zeros((S, 1))
        B[L.z, 0] = 1.0
        self.B = readonly(B)
        # Phi_t(1) in extended coordinates: the root moment for a u1 given from outside.
        self._w_root = readonly(Ew[N].copy())

        def closed(E: np.ndarray) -> np.ndarray:  # u1 = u1_row P substituted
            return E[:, :S] + np.outer(E[:, S], self.u1_row)

        self.E_v, self.E_w, self.E_S, self.E_kappa, self.E_u, self.E_Phi = (
            readonly(closed(E)) for E in (Ev, Ew, ES, Ek, Eu, Phi))
        s, m = mo.s, mo.m
        vx = self.E_S + self.E_Phi
        self.E_r, self.E_l = readonly(s * self.E_v + vx), readonly(s * self.E_v - vx)
        self.E_p = readonly(m * self.E_w + self.E_kappa)
        self.E_q = readonly(m * self.E_w - self.E_kappa)
        self.keep = readonly(np.r_[0:L.d.start])

    def root_moment(self, P: np.ndarray, u1: np.ndarray | float) -> np.ndarray:
        """The bending moment ``Phi_x(1) + tau Phi_xt(1)`` at the root of state(s) ``P``.

        When the root receives the moment ``u1`` (the state's own ``P @ u1_row``, or one from
        an estimate): ``u1 - k Phi_t(1)``, with Phi_t(1) from the moment conditions for that
        u1; for a clamped root the reaction ``kappa(1) + tau (D w)(1)``.

        Parameters
        ----------
        P : numpy.ndarray
            A state (size,) or states (..., size) of this plant (last axis = state).
        u1 : numpy.ndarray or float
            The moment applied at the root, one per state (broadcast against ``P``'s leading
            axes); not used for a clamped root.

        Returns
        -------
        numpy.ndarray
            The root bending moment (dimensionless), one per state.
        """
        P = np.asarray(P)
        if self.model.root == "clamped":
            return P @ (self.E_kappa[-1] + self.model.tau * (_dense(self.grid.D)[-1]
                                                            @ self.E_w))
        u1 = np.asarray(u1)
        w1 = P @ self._w_root[:-1] + self._w_root[-1] * u1
        return u1 - self.model.root_damping * w1

    def slender_projection(self, n_X: int = 1) -> np.ndarray:
        """``Pi`` (slender size x size): the slender plant's state on the same grid.

        xi at nodes 0..N-1, eta_g at 1..N, u at 1..N-1, z, X, d, from this one:
        ``xi = r / phi2``, ``eta_g = l / (r0 phi1)`` with ``r = s varpi_t + varpi_x``,
        ``l = s varpi_t - varpi_x`` (:meth:`TimoshenkoPlant.slender_projection`).

        Parameters
        ----------
        n_X : int
            The slender plant's number of tip states X; must be 1 (the blade has one).

        Returns
        -------
        numpy.ndarray
            ``Pi`` (3 N + 1 + m, size).

        Raises
        ------
        ParameterError
            If ``n_X != 1``.
        """
        if n_X != 1:
            raise ParameterError("n_X", "the blade has one tip state X", n_X)
        mo, L, N, x = self.model, self.layout, self.grid.N, self.grid.x
        Pi = np.zeros((3 * N + n_X + mo.n_d, L.size))
        Pi[:N] = self.E_r[:N] / mo.phi2(x[:N])[:, None]
        Pi[N:2 * N] = self.E_l[1:] / (mo.r0 * mo.phi1(x[1:]))[:, None]
        Pi[2 * N + np.arange(N - 1), L.u.start + np.arange(N - 1)] = 1.0
        Pi[3 * N - 1, L.z] = 1.0
        Pi[3 * N, L.X] = 1.0
        Pi[3 * N + 1 + np.arange(mo.n_d), L.d.start + np.arange(mo.n_d)] = 1.0
        return Pi

    # The same rows of the same maps (E_r, E_u, X) as the undamped plant's.
    measurements = TimoshenkoPlant.measurements

    def initial_state(self, varpi_t, varpi_x, Phi_t, Phi_x, DeltaT, z0: float, X0: float,
                      Y0: float, d0) -> np.ndarray:
        """Pack initial data (callables of x or nodal arrays) into a state.

        v, w at the interior nodes, ``kappa = Phi_x`` and ``S = varpi_x - Phi`` with
        ``Phi = Y0 + int_0^x Phi_x`` (the grid's ``Q``) at every node; boundary values of v
        and w follow the boundary conditions.

        Parameters
        ----------
        varpi_t, varpi_x, Phi_t, Phi_x, DeltaT : callable or array_like
            The initial fields: callables of the nodes x or values broadcast to the nodes
            (N+1,), finite at every node.
        z0 : float
            The initial z = Delta omega.
        X0 : float
            The initial tip displacement X = varpi(0).
        Y0 : float
            The initial tip rotation Y = Phi(0).
        d0 : array_like
            The initial disturbance state d, m finite values.

        Returns
        -------
        numpy.ndarray
            The state vector (size,).

        Raises
        ------
        ParameterError
            If a field is not finite at every node or a scalar or ``d0`` is not valid.
        """
        L, x, N = self.layout, self.grid.x, self.grid.N
        vt, vx, pt, px, T = (_nodal(k, f, x) for k, f in (
            ("varpi_t", varpi_t), ("varpi_x", varpi_x), ("Phi_t", Phi_t), ("Phi_x", Phi_x),
            ("DeltaT", DeltaT)))
        Y0 = check.real("Y0", Y0)
        P0 = np.zeros(L.size)
        P0[L.v], P0[L.w] = vt[1:N], pt[1:N]
        P0[L.S] = vx - (Y0 + self.grid.Q @ px)
        P0[L.kappa] = px
        P0[L.u] = T[1:N]
        P0[L.z] = check.real("z0", z0)
        P0[L.X] = check.real("X0", X0)
        P0[L.Y] = Y0
        P0[L.d] = check.vector("d0", d0, self.model.n_d)
        return P0


def full_timoshenko_plant(model: TimoshenkoModel, grid: Grid
                          ) -> TimoshenkoPlant | KelvinVoigtPlant:
    """The full model's plant on ``grid``: :class:`TimoshenkoPlant` (the Riemann form, viscous
    damping ``alpha`` included) when ``model.tau == 0``, else
    :class:`KelvinVoigtPlant` (velocities and strains, the
    Kelvin–Voigt terms parabolic).  Both have the same interface: ``A``, ``B``, ``A_free``,
    ``B_u1``, ``u1_row``, ``keep``, ``layout`` (``u``, ``z``, ``X``, ``Y``, ``d``, ``size`` at
    the same places), the nodal maps ``E_r``, ``E_l``, ``E_p``, ``E_q``, ``E_u``, ``E_Phi``,
    :meth:`~TimoshenkoPlant.root_moment`, :meth:`~TimoshenkoPlant.slender_projection`,
    :meth:`~TimoshenkoPlant.measurements` and :meth:`~TimoshenkoPlant.initial_state`.

    Parameters
    ----------
    model : TimoshenkoModel
        The full model (its ``tau`` picks the plant).
    grid : Grid
        The grid (a Chebyshev grid when ``model.tau > 0``).

    Returns
    -------
    TimoshenkoPlant or KelvinVoigtPlant
        The plant.
    """
    check.instance("model", model, TimoshenkoModel, "a TimoshenkoModel")
    return TimoshenkoPlant(model, grid) if model.tau == 0 else KelvinVoigtPlant(model, grid)


def _nodal(name: str, f, x: np.ndarray) -> np.ndarray:
    v = np.asarray(f(x) if callable(f) else f, dtype=float)
    v = np.broadcast_to(v, x.shape).copy()
    if not np.all(np.isfinite(v)):
        raise ParameterError(name, "must be finite at every node")
    return v


def slender_u1_row(slender_plant: Any, model: TimoshenkoModel) -> np.ndarray:
    """The paper's u1 as a row over the slender plant's state.

    What an observer computes from its estimate: ``varpi_y = (phi2 xi - r0 phi1 eta_g)/2``,
    ``DeltaT = u``, ``T0 = u(0)``; the same functional as :attr:`TimoshenkoPlant.u1_row`.

    Parameters
    ----------
    slender_plant : SemiDiscretePlant
        The slender plant (its grid and field maps ``E_xi``, ``E_eta``, ``E_u``).
    model : TimoshenkoModel
        The full model (b, I0, sigma and the Riemann weights phi1, phi2, r0).

    Returns
    -------
    numpy.ndarray
        The row (slender size,) with ``u1 = row @ S``.
    """
    mo, g = model, slender_plant.grid
    x, w, b = g.x, g.w, mo.b
    vy = 0.5 * (mo.phi2(x)[:, None] * slender_plant.E_xi
                - mo.r0 * mo.phi1(x)[:, None] * slender_plant.E_eta)
    Eu = slender_plant.E_u
    return ((1.0 + mo.sigma) * mo.I0 * np.cosh(b) * Eu[0]
            - mo.b2 * (w * np.cosh(b * (1.0 - x))) @ vy
            - b * mo.I0 * (w * np.sinh(b * (1.0 - x))) @ Eu)
