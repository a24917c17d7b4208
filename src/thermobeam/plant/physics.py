"""Physical quantities, energy and power of the blade, reconstructed from general-form states.

Everything here is the map back of docs/theory/blade_model.md §7 under scaling (b) of its §5
(``eta = r0 eta_g``; xi, X, z = Delta omega and u = Delta T unchanged).  All quantities are
*linear* in the semi-discrete state ``S`` of
:class:`~thermobeam.plant.semidiscrete.SemiDiscretePlant`,
so :class:`Reconstruction` precomputes one matrix per field (``maps[name] @ S``) from the plant's
field maps ``E_xi``, ``E_eta``, ``E_u``, ``E_X``, ``E_z`` and the grid's matrices only: every
``int_0^x`` is ``grid.Q`` (through :meth:`~thermobeam.numerics.grid.Grid.volterra`), every
``int_0^1`` is ``grid.w`` and every ``d/dx`` is ``grid.D``, the same discrete operators the plant
integrates.

Reconstruction (docs/theory/blade_model.md §7; zeta := phi2 xi - r0 phi1 eta_g = 2 varpi_x)
-------------------------------------------------------------------------------------------

* ``varpi_t = (phi2 xi + r0 phi1 eta_g)/(2 s)``, ``varpi_x = zeta/2``  (inverse of (trm0), (trm1)),
* ``varpi = X + 1/2 int_0^x zeta dy``  ((trm3); the Remark of Sec. V prints the integral without
  the factor 1/2 and so gives ``2 varpi - varpi(0)``, erratum E22),
* ``Delta T = u``, ``Delta omega = z``, ``Delta theta = varpi(1)/R`` (because upsilon(1) = 0),
  moving frame ``upsilon = varpi - (1 + R - x) Delta theta``, ``alpha = Phi + Delta theta``
  ((up0om), (up1om)),
* Phi from (eq:phix) after one integration by parts (no u_y needed), with u1 chosen so that
  Phi(0) = 0 and Phi_x(0) = sigma I0 Delta T(0) ((eq:Phi0); sigma = +1 as printed, -1 for the
  Hamilton-consistent tip condition, erratum E5)::

      Phi   = (1+sigma)(I0/b) sinh(bx) u(0) - I0 int_0^x cosh(b(x-y)) u dy
              - b int_0^x sinh(b(x-y)) varpi_y dy
      Phi_x = (1+sigma) I0 cosh(bx) u(0) - I0 u - b I0 int_0^x sinh(b(x-y)) u dy
              - b^2 int_0^x cosh(b(x-y)) varpi_y dy

  Both solve the mu = 0 moment equation (ODE): ``Phi_xx - b^2 Phi = -b^2 varpi_x - I0 Delta T_x``.
* shear strain ``gamma = varpi_x - Phi``; root moment ``u1(t) = Phi_x(1, t)`` (eq:Phi1).

Energy (docs/theory/blade_model.md §8, dimensionless, unit E* I*/L*)
--------------------------------------------------------------------

``E_model = 1/2 int [a varpi_t^2 + Phi_x^2 + b^2 (varpi_x - Phi)^2] dx + 1/2 J Delta omega^2``
(transverse kinetic, bending, shear, disk), with a = rho A, b^2 = k'GA, and, reported
separately, the rotary kinetic energy ``E_rot = 1/2 mu_phys int Phi_t^2`` (mu_phys = rho I; the
model sets mu = 0) and the thermal part of (Pbend), ``E_th = I0_H int Delta T Phi_x`` with
``I0_H = I0* L/(2 I*)`` (= I0/2 under the paper's I0 convention, = I0 under 'hamilton'; E4).
``Phi_t = maps['Phi'] @ dS/dt`` with ``dS/dt = A S + B U`` (the plant's own right-hand side).
Rates are always the maps applied to dS/dt (not the plant's ``R_xi``, ``R_eta``): at the boundary
nodes this gives the rate the boundary conditions impose, i.e. the true time derivative of the
discrete fields, so ``energy_rate`` is exactly d/dt of the discrete E_model.

Power balance (docs/theory/blade_model.md §8, re-derived here)
--------------------------------------------------------------

Multiply (armw) ``eps varpi_tt = varpi_xx - Phi_x + k1 varpi_t + k2 varpi_x`` by ``b^2 varpi_t``
(``a = eps b^2``), and use (ODE) ``b^2 (Phi - varpi_x) - Phi_xx = I0 Delta T_x``::

    d/dt 1/2 int a varpi_t^2   = b^2 int varpi_t (varpi_x - Phi)_x
                                 + b^2 int (k1 varpi_t^2 + k2 varpi_t varpi_x)
    d/dt 1/2 int b^2 gamma^2   = b^2 int gamma varpi_xt - b^2 int gamma Phi_t
    d/dt 1/2 int Phi_x^2       = [Phi_x Phi_t]_0^1 - int Phi_xx Phi_t

The first terms of lines one and two combine to ``b^2 [varpi_t gamma]_0^1``; the remaining
``int Phi_t (b^2 (Phi - varpi_x) - Phi_xx) = I0 int Delta T_x Phi_t``.  With (st3),
``d/dt 1/2 J Delta omega^2 = Delta omega (2 c Delta omega + U_beam)``.  The boundary terms reduce by
the boundary conditions of (shearb), (shearbon) and (eq:Phi1): at x = 1,
``varpi_t(1) = R Delta omega`` and ``Phi_x(1) = u1``; at x = 0,
``gamma(0) = varpi_x(0) - Phi(0) = -Q1 X - Q2 Xdot`` (tip BC) and
``Phi_t(0) = 0`` (Phi(0) = 0 for all t).  Hence::

    dE_model/dt = b^2 int (k1 varpi_t^2 + k2 varpi_t varpi_x)           pressure work (eq:pressure)
                + I0 int Delta T_x Phi_t                                 thermal work
                + b^2 R Delta omega (varpi_x(1) - Phi(1))                disk-side (root shear) work
                + u1 Phi_t(1)                                            root-moment work
                + b^2 (Q1 X Xdot + Q2 Xdot^2)                            tip work
                + Delta omega (2 c Delta omega + U_beam)                 disk power

This agrees with docs/theory/blade_model.md §8 term by term.  Q2 > 0 and k1 > 0
inject energy; ``b^2 Q1 X Xdot = d/dt (b^2 Q1 X^2 / 2)`` is a negative spring.  The disk power
is computed as ``J Delta omega d(Delta omega)/dt`` from dS/dt, which equals the expression above
by (st3) (``U_beam = J U_g``).  Because (beam2) drops the disk's reaction to the beam (erratum
E6), the root works are not balanced by the disk: even with every destabilising term off,
E_model changes by the root-shear and root-moment works (the latter is done by the always-on
inner control u1).  On the semi-discrete plant the identity holds up to the spatial
discretisation error (tests/test_physics.py measures it against nx).

Physical units (docs/theory/blade_model.md §7): ``x* = L x``, ``t* = t/omega0``,
displacements ``* L``
[m], ``Delta omega* = omega0 Delta omega`` [rad/s], moments, torques and energies ``* E I/L``
[N m], [J], Delta T in K; the disk torque is ``tau_m = U_beam/2 - c omega_d`` (U = 2(tau_m +
c omega_d), erratum E7) with ``U_beam = J U_g``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from thermobeam._core.gridops import cumulative_trapezoid
from thermobeam._core.readonly import readonly
from thermobeam._core.resources import (
    reconstruction_maps_bytes,
    reconstruction_series_bytes,
    require_memory,
)
from thermobeam.errors import ParameterError
from thermobeam.model.blade import Blade
from thermobeam.plant.semidiscrete import SemiDiscretePlant

#: Field maps (N+1, size) provided by :class:`Reconstruction` (``maps[name] @ S``).
FIELD_MAPS = ("varpi", "varpi_t", "varpi_x", "Phi", "Phi_x", "shear_strain", "delta_T",
              "delta_T_x", "upsilon", "alpha")
#: Scalar maps (size,) provided by :class:`Reconstruction`.
SCALAR_MAPS = ("X", "delta_omega", "delta_theta", "root_moment")


@dataclass(frozen=True)
class PhysicalScales:
    """Conversion factors from dimensionless to SI quantities (docs/theory/blade_model.md §7)."""

    length_m: float  # L*: x* = L x, displacement* = L displacement
    time_s: float  # 1/omega0: t* = t/omega0
    angular_velocity_rad_s: float  # omega0: Delta omega* = omega0 Delta omega
    moment_Nm: float  # E* I*/L*: moments and torques
    energy_J: float  # E* I*/L*: energies
    temperature_K: float = 1.0  # Delta T is already in K

    @classmethod
    def from_blade(cls, blade: Blade) -> PhysicalScales:
        """The scales of ``blade`` (docs/theory/blade_model.md §7).

        Parameters
        ----------
        blade : Blade
            The blade whose length ``L``, reference frequency ``omega0`` and bending stiffness
            ``E I`` set the scales.

        Returns
        -------
        PhysicalScales
            ``length_m = L``, ``time_s = 1/omega0``, ``angular_velocity_rad_s = omega0`` and
            ``moment_Nm = energy_J = E I/L``.
        """
        L = blade.params.L
        return cls(length_m=L, time_s=1.0 / blade.omega0, angular_velocity_rad_s=blade.omega0,
                   moment_Nm=blade.EI / L, energy_J=blade.EI / L)


class Reconstruction:
    """Physical fields, energy and power of the blade from general-form states (scaling (b)).

    ``Reconstruction(blade, plant)`` needs the plant built from ``blade.mixed_system()``.  Every
    method accepts a state ``S`` (size,) or a trajectory (K, size) and returns (N+1,) / (K, N+1)
    for fields and () / (K,) for scalars.  ``maps`` holds the linear maps themselves and
    ``energy_matrix`` the quadratic form of E_model.

    On a dense (Chebyshev) plant the maps are built at construction and applied as matrices.
    On a sparse (upwind) plant nothing of size (N+1) x S is formed: the fields are computed
    from the nodal xi, eta, u of the plant's sparse maps, and every Volterra integral
    ``int_0^x cosh(b(x-y)) g`` / ``sinh`` is the cumulative trapezoid of the exponentials
    (``cosh(b(x-y)) = (e^{bx} e^{-by} + e^{-bx} e^{by}) / 2``), which has the same trapezoid
    weights as ``grid.volterra`` (O(N) per state); ``maps`` and ``energy_matrix`` are then built
    only on first access (memory-guarded).
    """

    def __init__(self, blade: Blade, plant: SemiDiscretePlant) -> None:
        ms = plant.system
        if ms.n != 1 or ms.meta.get("eta_scale") is None:
            raise ParameterError("plant", "must be built from Blade.mixed_system() (n = 1, "
                                 "meta['eta_scale'] = r0)")
        ref = blade.mixed_system()

        def key(m):
            return np.r_[m.meta["eta_scale"], m.eps1, m.q0, m.q1, m.c0, m.A.ravel(), m.B.ravel(),
                         m.C.ravel(), m.p2.ravel(), m.mu2(np.array([0.0, 1.0]))]

        if not np.allclose(key(ms), key(ref), rtol=1e-12, atol=0.0):
            raise ParameterError("plant", "was built from a different blade than the one given "
                                 "(r0, eps1, q0, q1, c0, A, B, C, p2 or I0 differ)")
        self.blade = blade
        self.plant = plant
        self.grid = g = plant.grid
        self.scales = PhysicalScales.from_blade(blade)
        x = g.x
        b = blade.b
        self.R = blade.params.R / blade.params.L
        self.a = blade.a
        self.b2 = b * b
        self.J = blade.J_nd
        self.c = blade.c_nd
        self.mu_phys = blade.mu_phys
        self.I0 = blade.I0
        # Thermal coefficient of (Pbend) in the Hamilton reading, I0* L/(2 I*)
        # (docs/theory/blade_model.md §8, E4).
        half = 0.5 if blade.choices.I0_convention == "paper" else 1.0
        self.I0_H = half * blade.I0
        self._sigma = -1.0 if blade.choices.tip_heat_sign == "hamilton" else 1.0
        self._p1, self._p2 = blade.phi1(x), blade.phi2(x)
        self._fieldwise = plant.is_sparse
        self._maps: dict[str, np.ndarray] | None = None
        self._energy_matrix: np.ndarray | None = None
        if self._fieldwise:
            self._ebx, self._emx = np.exp(b * x), np.exp(-b * x)
        else:
            N, S = g.N, plant.layout.size
            require_memory(f"the physical reconstruction maps ({N + 1} x {S}, nx = {N})",
                           reconstruction_maps_bytes(N, S))
            self._build_maps()

    def _build_maps(self) -> None:
        """The dense maps and the energy matrix (docs/theory/blade_model.md §7, §8)."""
        blade, plant, g = self.blade, self.plant, self.grid
        x = g.x
        s, b, r0, I0 = blade.s, blade.b, blade.r0, blade.I0
        sigma = self._sigma
        p1, p2 = self._p1[:, None], self._p2[:, None]
        Exi, Eeta, Eu = plant.E_xi, plant.E_eta, plant.E_u
        EX = plant.E_X[0]
        Ez = plant.E_z[0]
        ones = np.ones((x.size, 1))

        vt = (p2 * Exi + r0 * p1 * Eeta) / (2.0 * s)
        vx = (p2 * Exi - r0 * p1 * Eeta) / 2.0  # = zeta/2 = varpi_x
        v = ones * EX + g.Q @ vx
        K_cosh = g.volterra(lambda X, Y: np.cosh(b * (X - Y)))
        K_sinh = g.volterra(lambda X, Y: np.sinh(b * (X - Y)))
        T0 = Eu[0]
        Phi = ((1.0 + sigma) * I0 / b * np.sinh(b * x)[:, None] * T0
               - I0 * (K_cosh @ Eu) - b * (K_sinh @ vx))
        Phi_x = ((1.0 + sigma) * I0 * np.cosh(b * x)[:, None] * T0
                 - I0 * Eu - b * I0 * (K_sinh @ Eu) - self.b2 * (K_cosh @ vx))
        dtheta = v[-1] / self.R
        maps: dict[str, np.ndarray] = {
            "varpi": v, "varpi_t": vt, "varpi_x": vx, "Phi": Phi, "Phi_x": Phi_x,
            "shear_strain": vx - Phi, "delta_T": Eu.copy(), "delta_T_x": g.D @ Eu,
            "upsilon": v - (1.0 + self.R - x)[:, None] * dtheta, "alpha": Phi + ones * dtheta,
            "X": EX.copy(), "delta_omega": Ez.copy(), "delta_theta": dtheta,
            "root_moment": Phi_x[-1].copy(),
        }
        self._maps = maps
        # E_model = S^T M S (docs/theory/blade_model.md §8); symmetric, built with the
        # Clenshaw–Curtis / grid weights w.
        W = g.w[:, None]
        M = 0.5 * (self.a * vt.T @ (W * vt) + Phi_x.T @ (W * Phi_x)
                   + self.b2 * maps["shear_strain"].T @ (W * maps["shear_strain"])
                   + self.J * np.outer(Ez, Ez))
        self._energy_matrix = 0.5 * (M + M.T)
        # cached and handed out: read-only
        readonly((tuple(self._maps.values()), self._energy_matrix))

    @property
    def maps(self) -> dict[str, np.ndarray]:
        """The linear maps ``maps[name] @ S`` (built now for a sparse plant, memory-guarded)."""
        if self._maps is None:
            N, S = self.grid.N, self.plant.layout.size
            require_memory(f"the dense physical reconstruction maps ({N + 1} x {S}, nx = {N}) "
                           "of a sparse plant", reconstruction_maps_bytes(N, S))
            self._build_maps()
        return self._maps

    @property
    def energy_matrix(self) -> np.ndarray:
        """M with E_model = S^T M S (symmetric, size x size)."""
        if self._energy_matrix is None:
            self.maps  # noqa: B018 - builds both
        return self._energy_matrix

    # --- generic application ---------------------------------------------------------------------
    def apply(self, name: str, S: npt.ArrayLike) -> np.ndarray:
        """``maps[name]`` applied to state(s) ``S`` (last axis = state).

        Parameters
        ----------
        name : str
            One of :data:`FIELD_MAPS` or :data:`SCALAR_MAPS`.
        S : array_like
            A state (size,) or a trajectory (K, size) of the plant.

        Returns
        -------
        numpy.ndarray
            The field (N+1,) / (K, N+1) or the scalar () / (K,).

        Raises
        ------
        ParameterError
            If ``name`` is not a known map.
        """
        if name not in FIELD_MAPS + SCALAR_MAPS:
            raise ParameterError("name", f"must be one of {sorted(FIELD_MAPS + SCALAR_MAPS)}",
                                 name)
        S = np.asarray(S, dtype=float)
        if self._fieldwise:
            return self._field(name, S)
        Mx = self._maps[name]
        return S @ Mx.T if Mx.ndim == 2 else S @ Mx

    def _volterra(self, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(int_0^x cosh(b(x-y)) g dy, int_0^x sinh(b(x-y)) g dy)`` on the upwind grid
        (last axis = nodes), by the cumulative trapezoid of the exponential factors."""
        h = self.grid.h
        up = self._ebx * cumulative_trapezoid(self._emx * g, h)  # int e^{b(x-y)} g
        down = self._emx * cumulative_trapezoid(self._ebx * g, h)  # int e^{-b(x-y)} g
        return 0.5 * (up + down), 0.5 * (up - down)

    def _field(self, name: str, S: np.ndarray) -> np.ndarray:
        """One reconstructed quantity of state(s) S from the nodal fields (sparse plant)."""
        f = self.plant.fields(S)
        if name == "X":
            return f["X"][..., 0]
        if name == "delta_omega":
            return f["z"]
        u = f["u"]
        if name == "delta_T":
            return u
        if name == "delta_T_x":
            flat = u.reshape(-1, u.shape[-1])
            return (self.grid.D @ flat.T).T.reshape(u.shape)
        blade = self.blade
        r0, b, I0 = blade.r0, blade.b, self.I0
        xi, eta = f["xi"], f["eta"]
        if name == "varpi_t":
            return (self._p2 * xi + r0 * self._p1 * eta) / (2.0 * blade.s)
        vx = (self._p2 * xi - r0 * self._p1 * eta) / 2.0
        if name == "varpi_x":
            return vx
        if name in ("varpi", "upsilon", "delta_theta", "alpha"):
            v = f["X"][..., :1] + cumulative_trapezoid(vx, self.grid.h)
            dtheta = v[..., -1] / self.R
            if name == "varpi":
                return v
            if name == "delta_theta":
                return dtheta
            if name == "upsilon":
                return v - (1.0 + self.R - self.grid.x) * dtheta[..., None]
        x, T0 = self.grid.x, u[..., :1]
        Cu, Su = self._volterra(u)
        Cv, Sv = self._volterra(vx)
        if name in ("Phi", "shear_strain", "alpha"):
            Phi = (1.0 + self._sigma) * I0 / b * np.sinh(b * x) * T0 - I0 * Cu - b * Sv
            if name == "Phi":
                return Phi
            if name == "shear_strain":
                return vx - Phi
            return Phi + dtheta[..., None]
        Phi_x = ((1.0 + self._sigma) * I0 * np.cosh(b * x) * T0 - I0 * u - b * I0 * Su
                 - self.b2 * Cv)
        return Phi_x if name == "Phi_x" else Phi_x[..., -1]

    def rate(self, S: npt.ArrayLike, U: npt.ArrayLike | None = None) -> np.ndarray:
        """The plant's right-hand side ``dS/dt = A S + B U_g`` (U_g: general-form input).

        Parameters
        ----------
        S : array_like
            A state (size,) or a trajectory (K, size).
        U : array_like, optional
            The general-form input U_g, a scalar or one value per state (K,); omitted, the
            input term is left out (``dS/dt = A S``).

        Returns
        -------
        numpy.ndarray
            dS/dt, the shape of ``S``.
        """
        S = np.asarray(S, dtype=float)
        out = self.plant.apply(S)
        if U is not None:
            out = out + np.multiply.outer(np.asarray(U, dtype=float), self.plant.B[:, 0])
        return out

    def _dSdt(self, S: np.ndarray, dSdt: npt.ArrayLike | None, U: npt.ArrayLike | None):
        return self.rate(S, U) if dSdt is None else np.asarray(dSdt, dtype=float)

    def _int(self, f: np.ndarray) -> np.ndarray:
        """``int_0^1 f dx`` with the grid weights (last axis = nodes)."""
        return f @ self.grid.w

    # --- fields (docs/theory/blade_model.md §7) --------------------------------------------------
    def varpi(self, S: npt.ArrayLike) -> np.ndarray:
        """Reference-frame displacement varpi = X + 1/2 int_0^x zeta (trm3; Remark fixed, E22).

        Parameters
        ----------
        S : array_like
            A state (size,) or a trajectory (K, size).

        Returns
        -------
        numpy.ndarray
            varpi at the nodes (dimensionless, unit L), (N+1,) or (K, N+1).
        """
        return self.apply("varpi", S)

    def varpi_t(self, S: npt.ArrayLike) -> np.ndarray:
        """varpi_t = (phi2 xi + r0 phi1 eta_g)/(2 sqrt(eps)) (inverse of (trm0), (trm1)).

        Parameters
        ----------
        S : array_like
            A state (size,) or a trajectory (K, size).

        Returns
        -------
        numpy.ndarray
            varpi_t at the nodes, (N+1,) or (K, N+1).
        """
        return self.apply("varpi_t", S)

    def varpi_x(self, S: npt.ArrayLike) -> np.ndarray:
        """varpi_x = (phi2 xi - r0 phi1 eta_g)/2 (inverse of (trm0), (trm1)).

        Parameters
        ----------
        S : array_like
            A state (size,) or a trajectory (K, size).

        Returns
        -------
        numpy.ndarray
            varpi_x at the nodes, (N+1,) or (K, N+1).
        """
        return self.apply("varpi_x", S)

    def Phi(self, S: npt.ArrayLike) -> np.ndarray:
        """Cross-section rotation Phi in the reference frame ((eq:phix), integrated by parts).

        Parameters
        ----------
        S : array_like
            A state (size,) or a trajectory (K, size).

        Returns
        -------
        numpy.ndarray
            Phi at the nodes [rad], (N+1,) or (K, N+1).
        """
        return self.apply("Phi", S)

    def Phi_x(self, S: npt.ArrayLike) -> np.ndarray:
        """Curvature Phi_x (closed form of docs/theory/blade_model.md §3; Phi_x(1) = u1).

        Parameters
        ----------
        S : array_like
            A state (size,) or a trajectory (K, size).

        Returns
        -------
        numpy.ndarray
            Phi_x at the nodes, (N+1,) or (K, N+1).
        """
        return self.apply("Phi_x", S)

    def Phi_t(self, S: npt.ArrayLike, dSdt: npt.ArrayLike | None = None,
              U: npt.ArrayLike | None = None) -> np.ndarray:
        """Phi_t = maps['Phi'] @ dS/dt, dS/dt = A S + B U unless given.

        Parameters
        ----------
        S : array_like
            A state (size,) or a trajectory (K, size).
        dSdt : array_like, optional
            The time derivative of ``S`` (same shape); omitted, :meth:`rate` of ``S`` and ``U``.
        U : array_like, optional
            The general-form input U_g used for dS/dt when ``dSdt`` is omitted (scalar or
            (K,)); omitted too, dS/dt = A S.

        Returns
        -------
        numpy.ndarray
            Phi_t at the nodes, (N+1,) or (K, N+1).
        """
        S = np.asarray(S, dtype=float)
        return self.apply("Phi", self._dSdt(S, dSdt, U))

    def shear_strain(self, S: npt.ArrayLike) -> np.ndarray:
        """gamma = varpi_x - Phi (= upsilon_x - alpha).

        Parameters
        ----------
        S : array_like
            A state (size,) or a trajectory (K, size).

        Returns
        -------
        numpy.ndarray
            The shear strain gamma at the nodes, (N+1,) or (K, N+1).
        """
        return self.apply("shear_strain", S)

    def delta_T(self, S: npt.ArrayLike) -> np.ndarray:
        """Temperature change Delta T = u [K] (u(0) = q d + p2 X by (gxub)).

        Parameters
        ----------
        S : array_like
            A state (size,) or a trajectory (K, size).

        Returns
        -------
        numpy.ndarray
            Delta T at the nodes [K], (N+1,) or (K, N+1).
        """
        return self.apply("delta_T", S)

    def delta_T_x(self, S: npt.ArrayLike) -> np.ndarray:
        """Delta T_x = grid.D @ u.

        Parameters
        ----------
        S : array_like
            A state (size,) or a trajectory (K, size).

        Returns
        -------
        numpy.ndarray
            Delta T_x at the nodes, (N+1,) or (K, N+1).
        """
        return self.apply("delta_T_x", S)

    def upsilon(self, S: npt.ArrayLike) -> np.ndarray:
        """Moving-frame displacement upsilon = varpi - (1 + R - x) Delta theta (up0om).

        Parameters
        ----------
        S : array_like
            A state (size,) or a trajectory (K, size).

        Returns
        -------
        numpy.ndarray
            upsilon at the nodes (dimensionless, unit L), (N+1,) or (K, N+1).
        """
        return self.apply("upsilon", S)

    def alpha(self, S: npt.ArrayLike) -> np.ndarray:
        """Moving-frame cross-section angle alpha = Phi + Delta theta (up1om).

        Parameters
        ----------
        S : array_like
            A state (size,) or a trajectory (K, size).

        Returns
        -------
        numpy.ndarray
            alpha at the nodes [rad], (N+1,) or (K, N+1).
        """
        return self.apply("alpha", S)

    def tip_displacement(self, S: npt.ArrayLike) -> np.ndarray:
        """X = varpi(0, t) (trm3).

        Parameters
        ----------
        S : array_like
            A state (size,) or a trajectory (K, size).

        Returns
        -------
        numpy.ndarray
            The tip displacement X (dimensionless, unit L), () or (K,).
        """
        return self.apply("X", S)

    def delta_omega(self, S: npt.ArrayLike) -> np.ndarray:
        """Delta omega = z (scaling (b)).

        Parameters
        ----------
        S : array_like
            A state (size,) or a trajectory (K, size).

        Returns
        -------
        numpy.ndarray
            Delta omega (dimensionless, unit omega0), () or (K,).
        """
        return self.apply("delta_omega", S)

    def delta_theta(self, S: npt.ArrayLike) -> np.ndarray:
        """Delta theta = theta - omega_d t = varpi(1)/R (since upsilon(1) = 0).

        Parameters
        ----------
        S : array_like
            A state (size,) or a trajectory (K, size).

        Returns
        -------
        numpy.ndarray
            Delta theta [rad], () or (K,).
        """
        return self.apply("delta_theta", S)

    def root_moment(self, S: npt.ArrayLike) -> np.ndarray:
        """The inner control u1(t) = Phi_x(1, t) ((eq:Phi1); makes Phi(0) = 0, see (ps0)).

        Parameters
        ----------
        S : array_like
            A state (size,) or a trajectory (K, size).

        Returns
        -------
        numpy.ndarray
            The root moment u1 (dimensionless, unit E I/L), () or (K,).
        """
        return self.apply("root_moment", S)

    # --- inputs ----------------------------------------------------------------------------------
    def beam_input(self, U_g: npt.ArrayLike) -> np.ndarray:
        """U_beam = J U_g (docs/theory/blade_model.md §5, E15).

        Parameters
        ----------
        U_g : array_like
            The general-form input (scalar or array).

        Returns
        -------
        numpy.ndarray
            The dimensionless beam input U_beam, the shape of ``U_g``.
        """
        return self.J * np.asarray(U_g, dtype=float)

    def disk_torque(self, U_g: npt.ArrayLike) -> np.ndarray:
        """Dimensionless disk torque tau_m = U_beam/2 - c omega_d (U = 2(tau_m + c omega_d), E7).

        Parameters
        ----------
        U_g : array_like
            The general-form input (scalar or array); ``U_beam = J U_g``.

        Returns
        -------
        numpy.ndarray
            tau_m (unit E I/L), the shape of ``U_g``.
        """
        return 0.5 * self.beam_input(U_g) - self.c * self.blade.scenario.omega_d

    # --- energy (docs/theory/blade_model.md §8) --------------------------------------------------
    def energy(self, S: npt.ArrayLike, dSdt: npt.ArrayLike | None = None,
               U: npt.ArrayLike | None = None) -> dict[str, np.ndarray]:
        """Energy series (unit E* I*/L*).

        Keys: ``bending`` 1/2 int Phi_x^2, ``shear`` 1/2 b^2 int gamma^2, ``transverse_kinetic``
        1/2 a int varpi_t^2, ``disk`` 1/2 J Delta omega^2, ``model`` (their sum, E_model),
        ``rotary_kinetic`` 1/2 mu_phys int Phi_t^2, ``thermal`` I0_H int Delta T Phi_x and
        ``model_plus_rotary``.  Phi_t uses ``dSdt`` (default ``A S + B U``).

        Parameters
        ----------
        S : array_like
            A state (size,) or a trajectory (K, size).
        dSdt : array_like, optional
            The time derivative of ``S`` (same shape), used for Phi_t only; omitted,
            :meth:`rate` of ``S`` and ``U``.
        U : array_like, optional
            The general-form input U_g used for dS/dt when ``dSdt`` is omitted (scalar or
            (K,)); omitted too, dS/dt = A S.

        Returns
        -------
        dict of str to numpy.ndarray
            The energies above, each () or (K,), dimensionless (unit E* I*/L*).
        """
        S = np.asarray(S, dtype=float)
        vt, px, ga = self.varpi_t(S), self.Phi_x(S), self.shear_strain(S)
        dw = self.delta_omega(S)
        pt = self.Phi_t(S, dSdt, U)
        out = {
            "bending": 0.5 * self._int(px * px),
            "shear": 0.5 * self.b2 * self._int(ga * ga),
            "transverse_kinetic": 0.5 * self.a * self._int(vt * vt),
            "disk": 0.5 * self.J * dw * dw,
        }
        out["model"] = out["bending"] + out["shear"] + out["transverse_kinetic"] + out["disk"]
        out["rotary_kinetic"] = 0.5 * self.mu_phys * self._int(pt * pt)
        out["thermal"] = self.I0_H * self._int(self.delta_T(S) * px)
        out["model_plus_rotary"] = out["model"] + out["rotary_kinetic"]
        return out

    def energy_rate(self, S: npt.ArrayLike, dSdt: npt.ArrayLike | None = None,
                    U: npt.ArrayLike | None = None) -> np.ndarray:
        """dE_model/dt = 2 S^T M dS/dt, exact for the discrete E_model = S^T M S.

        On a sparse plant the same bilinear form, term by term: a int varpi_t(S) varpi_t(dS)
        + ...

        Parameters
        ----------
        S : array_like
            A state (size,) or a trajectory (K, size).
        dSdt : array_like, optional
            The time derivative of ``S`` (same shape); omitted, :meth:`rate` of ``S`` and ``U``.
        U : array_like, optional
            The general-form input U_g used for dS/dt when ``dSdt`` is omitted (scalar or
            (K,)); omitted too, dS/dt = A S.

        Returns
        -------
        numpy.ndarray
            dE_model/dt (unit E* I*/L* per unit dimensionless time), () or (K,).
        """
        S = np.asarray(S, dtype=float)
        dS = self._dSdt(S, dSdt, U)
        if not self._fieldwise:
            return 2.0 * np.sum((S @ self.energy_matrix) * dS, axis=-1)

        def pair(name: str) -> np.ndarray:
            return self._int(self.apply(name, S) * self.apply(name, dS))

        return (self.a * pair("varpi_t") + pair("Phi_x") + self.b2 * pair("shear_strain")
                + self.J * self.delta_omega(S) * self.delta_omega(dS))

    # --- power (docs/theory/blade_model.md §8, re-derived in the module docstring) ---------------
    def power(self, S: npt.ArrayLike, dSdt: npt.ArrayLike | None = None,
              U: npt.ArrayLike | None = None) -> dict[str, np.ndarray]:
        """The power terms whose sum is dE_model/dt (module docstring).

        Keys: ``pressure`` b^2 int (k1 varpi_t^2 + k2 varpi_t varpi_x), ``damping``
        -alpha a int varpi_t^2 (the viscous structural damping, a = eps b^2), ``thermal``
        I0 int Delta T_x Phi_t, ``root_shear`` b^2 R Delta omega (varpi_x(1) - Phi(1)),
        ``root_moment`` u1 Phi_t(1), ``tip`` b^2 (Q1 X Xdot + Q2 Xdot^2), ``disk``
        J Delta omega d(Delta omega)/dt (= Delta omega (2 c Delta omega + U_beam) by (st3)),
        ``total`` (their sum).

        Parameters
        ----------
        S : array_like
            A state (size,) or a trajectory (K, size).
        dSdt : array_like, optional
            The time derivative of ``S`` (same shape); omitted, :meth:`rate` of ``S`` and ``U``.
        U : array_like, optional
            The general-form input U_g used for dS/dt when ``dSdt`` is omitted (scalar or
            (K,)); omitted too, dS/dt = A S.

        Returns
        -------
        dict of str to numpy.ndarray
            The power terms above, each () or (K,), dimensionless.
        """
        S = np.asarray(S, dtype=float)
        dS = self._dSdt(S, dSdt, U)
        sc = self.blade.scenario
        vt, vx = self.varpi_t(S), self.varpi_x(S)
        pt = self.apply("Phi", dS)
        ga = self.shear_strain(S)
        X, Xdot = self.tip_displacement(S), self.apply("X", dS)
        dw, dw_t = self.delta_omega(S), self.apply("delta_omega", dS)
        out = {
            "pressure": self.b2 * self._int(sc.k1 * vt * vt + sc.k2 * vt * vx),
            "damping": -self.blade.damping_alpha * self.a * self._int(vt * vt),
            "thermal": self.I0 * self._int(self.delta_T_x(S) * pt),
            "root_shear": self.b2 * self.R * dw * ga[..., -1],
            "root_moment": self.root_moment(S) * pt[..., -1],
            "tip": self.b2 * (sc.Q1 * X * Xdot + sc.Q2 * Xdot * Xdot),
            "disk": self.J * dw * dw_t,
        }
        out["total"] = sum(out.values())
        return out

    # --- SI series (for results / plots) ---------------------------------------------------------
    def physical(self, t: npt.ArrayLike, S: npt.ArrayLike, U: npt.ArrayLike | None = None,
                 dSdt: npt.ArrayLike | None = None) -> dict[str, np.ndarray]:
        """The main quantities in SI units along a trajectory (docs/theory/blade_model.md §7).

        Keys: ``x_m``, ``t_s``, ``tip_displacement_m`` (L X), ``varpi_m``, ``upsilon_m``,
        ``Phi_rad``, ``alpha_rad``, ``shear_strain``, ``delta_T_K``, ``delta_omega_rad_s``
        (omega0 z), ``delta_theta_rad``, ``root_moment_Nm`` (u1 E I/L) and, when U is given,
        ``U_beam`` (dimensionless) and ``disk_torque_Nm``; energies as ``energy_<key>_J``.

        Parameters
        ----------
        t : array_like
            The dimensionless times of the states (K,) (``t_s = t/omega0``).
        S : array_like
            The trajectory (K, size) (or one state (size,)).
        U : array_like, optional
            The general-form input U_g at those times (scalar or (K,)); it also enters dS/dt
            when ``dSdt`` is omitted.  Omitted, no input quantities are returned and
            dS/dt = A S.
        dSdt : array_like, optional
            The time derivative of ``S`` (same shape), for the rotary kinetic energy; omitted,
            :meth:`rate` of ``S`` and ``U``.

        Returns
        -------
        dict of str to numpy.ndarray
            The quantities above, in SI units.
        """
        sc = self.scales
        S = np.asarray(S, dtype=float)
        out = {
            "x_m": sc.length_m * self.grid.x,
            "t_s": sc.time_s * np.asarray(t, dtype=float),
            "tip_displacement_m": sc.length_m * self.tip_displacement(S),
            "varpi_m": sc.length_m * self.varpi(S),
            "upsilon_m": sc.length_m * self.upsilon(S),
            "Phi_rad": self.Phi(S),
            "alpha_rad": self.alpha(S),
            "shear_strain": self.shear_strain(S),
            "delta_T_K": sc.temperature_K * self.delta_T(S),
            "delta_omega_rad_s": sc.angular_velocity_rad_s * self.delta_omega(S),
            "delta_theta_rad": self.delta_theta(S),
            "root_moment_Nm": sc.moment_Nm * self.root_moment(S),
        }
        if U is not None:
            out["U_beam"] = self.beam_input(U)
            out["disk_torque_Nm"] = sc.moment_Nm * self.disk_torque(U)
        for key, val in self.energy(S, dSdt, U).items():
            out[f"energy_{key}_J"] = sc.energy_J * val
        return out

    def series(self, S: npt.ArrayLike, dSdt: npt.ArrayLike | None = None,
               U: npt.ArrayLike | None = None) -> dict[str, tuple[tuple[str, ...], np.ndarray,
                                                                 dict[str, Any]]]:
        """Named series ``{name: (dims, values, attrs)}`` over a trajectory (K, size).

        For the xarray Dataset of :class:`~thermobeam.runs.results.Results` (dims "t" and "x").
        Energies are dimensionless (unit E* I*/L*, given in ``attrs['unit_J']``); the other
        physical quantities are in SI units.

        Parameters
        ----------
        S : array_like
            The trajectory (K, size); one state (size,) is taken as K = 1.
        dSdt : array_like, optional
            The time derivative of ``S`` (same shape); omitted, :meth:`rate` of ``S`` and ``U``.
        U : array_like, optional
            The general-form input U_g along the trajectory (scalar or (K,)); it also enters
            dS/dt when ``dSdt`` is omitted.  Given, the series ``U_beam`` and ``disk_torque``
            are added.

        Returns
        -------
        dict
            ``{name: (dims, values, attrs)}`` with dims ``("t",)`` or ``("t", "x")``.
        """
        S = np.atleast_2d(np.asarray(S, dtype=float))
        require_memory(f"the physical series of {S.shape[0]} states (nx = {self.grid.N})",
                       reconstruction_series_bytes(self.grid.N, S.shape[0],
                                                   dense=not self._fieldwise))
        dS = self._dSdt(S, dSdt, U)
        sc = self.scales
        e = self.energy(S, dS)
        p = self.power(S, dS)
        eu = {"units": "E* I*/L*", "unit_J": sc.energy_J}
        out: dict[str, tuple[tuple[str, ...], np.ndarray, dict[str, Any]]] = {
            "energy": (("t",), e["model"], {
                "long_name": "E_model (bending + shear + transverse kinetic + disk), "
                             "docs/theory/blade_model.md §8", **eu}),
            "E_bending": (("t",), e["bending"], {"long_name": "1/2 int Phi_x^2", **eu}),
            "E_shear": (("t",), e["shear"], {"long_name": "1/2 b^2 int (varpi_x - Phi)^2", **eu}),
            "E_kinetic": (("t",), e["transverse_kinetic"],
                          {"long_name": "1/2 a int varpi_t^2", **eu}),
            "E_disk": (("t",), e["disk"], {"long_name": "1/2 J Delta omega^2", **eu}),
            "E_rotary": (("t",), e["rotary_kinetic"],
                         {"long_name": "1/2 mu_phys int Phi_t^2 (not in the mu = 0 model)", **eu}),
            "E_thermal": (("t",), e["thermal"],
                          {"long_name": "I0_H int Delta T Phi_x (sign-indefinite)", **eu}),
            "energy_rate": (("t",), self.energy_rate(S, dS),
                            {"long_name": "dE_model/dt = 2 S^T M dS/dt", **eu}),
            "power_total": (("t",), p["total"],
                            {"long_name": "sum of the power terms, docs/theory/blade_model.md §8",
                             **eu}),
            "tip_displacement": (("t",), sc.length_m * self.tip_displacement(S),
                                 {"long_name": "tip displacement X = varpi(0) (reference frame)",
                                  "units": "m"}),
            "delta_omega": (("t",), sc.angular_velocity_rad_s * self.delta_omega(S),
                            {"long_name": "Delta omega* = omega0 z", "units": "rad/s"}),
            "delta_theta": (("t",), self.delta_theta(S),
                            {"long_name": "Delta theta = varpi(1)/R", "units": "rad"}),
            "root_moment": (("t",), sc.moment_Nm * self.root_moment(S),
                            {"long_name": "root moment u1* = Phi_x(1) E I/L", "units": "N m"}),
            "varpi": (("t", "x"), sc.length_m * self.varpi(S),
                      {"long_name": "reference-frame displacement varpi* = L varpi", "units": "m"}),
            "Phi": (("t", "x"), self.Phi(S),
                    {"long_name": "reference-frame section rotation Phi", "units": "rad"}),
            "shear_strain": (("t", "x"), self.shear_strain(S),
                             {"long_name": "shear strain varpi_x - Phi", "units": "1"}),
            "delta_T": (("t", "x"), sc.temperature_K * self.delta_T(S),
                        {"long_name": "temperature change Delta T = u", "units": "K"}),
        }
        if U is not None:
            Ub = np.broadcast_to(self.beam_input(U), (S.shape[0],)).copy()
            out["U_beam"] = (("t",), Ub, {"long_name": "U_beam = J U_g (input of (st3))",
                                          "units": "1"})
            out["disk_torque"] = (("t",), sc.moment_Nm * (0.5 * Ub - self.c
                                                          * self.blade.scenario.omega_d),
                                  {"long_name": "disk torque tau_m* = (U_beam/2 - c omega_d) E I/L",
                                   "units": "N m"})
        for key in ("pressure", "thermal", "root_shear", "root_moment", "tip", "disk"):
            out[f"P_{key}"] = (("t",), p[key], {
                "long_name": f"power: {key} (docs/theory/blade_model.md §8)", **eu})
        return out
