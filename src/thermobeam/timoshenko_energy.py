"""Energy and power balance of the full Timoshenko blade (docs/timoshenko.md §4).

Dimensionless (unit E* I* / L*), the frame rotating at omega_d, rotary inertia kept::

    E = 1/2 int_0^1 [a varpi_t^2 + mu Phi_t^2 + Phi_x^2 + b^2 (varpi_x - Phi)^2] dx
        + 1/2 J Delta omega^2

(transverse kinetic, rotary kinetic, bending, shear, disk).  Multiplying (st0) by
``b^2 varpi_t`` (a = eps b^2) and (st1) by ``Phi_t``, integrating by parts and adding, every
interior term cancels except the flow and thermal work::

    dE/dt = b^2 [varpi_t (varpi_x - Phi)]_0^1 + [Phi_x Phi_t]_0^1
            + b^2 int (k1 varpi_t^2 + k2 varpi_t varpi_x) + I0 int Phi_t DeltaT_x
            + Delta omega (2 c Delta omega + U)

with the boundary values from the boundary conditions: at x = 1 ``varpi_t = R Delta omega``,
``Phi_x = u1`` (minus ``k Phi_t`` with root damping); at x = 0 ``varpi_x - Phi = -Q1 X -
Q2 varpi_t``, ``Phi_x = sigma I0 DeltaT(0)``.  The disk term uses (st3) in the scaling of the
general form, ``J z' = J (c0 z + U_g)``.

On the grid, every quantity is a linear map of the state (the plant's nodal field maps, the
Clenshaw–Curtis or trapezoid weights): :class:`TimoshenkoEnergy` gives the energy terms and
the power terms of a state and its rate, so that the balance is checked by comparing
``d/dt E`` (exact for the discrete fields: its gradient applied to ``A P + B U``) with the
power, and along a trajectory ``E(t) - E(0)`` with the integrated power.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .timoshenko import TimoshenkoPlant


@dataclass(frozen=True)
class EnergyTerms:
    """The energy of one state (or arrays over states), dimensionless."""

    transverse_kinetic: np.ndarray
    rotary_kinetic: np.ndarray
    bending: np.ndarray
    shear: np.ndarray
    disk: np.ndarray

    @property
    def total(self) -> np.ndarray:
        return (self.transverse_kinetic + self.rotary_kinetic + self.bending + self.shear
                + self.disk)


@dataclass(frozen=True)
class PowerTerms:
    """The power terms of dE/dt (module docstring): ``tip`` (x = 0 boundary, shear and
    moment), ``root`` (x = 1 boundary), ``flow`` (piston theory), ``thermal`` (I0 int Phi_t
    DeltaT_x) and ``disk``."""

    tip: np.ndarray
    root: np.ndarray
    flow: np.ndarray
    thermal: np.ndarray
    disk: np.ndarray

    @property
    def total(self) -> np.ndarray:
        return self.tip + self.root + self.flow + self.thermal + self.disk


class TimoshenkoEnergy:
    """Energy and power of states of ``plant`` (module docstring)."""

    def __init__(self, plant: TimoshenkoPlant):
        self.plant = plant
        mo, g = plant.model, plant.grid
        s, m = mo.s, mo.m
        self._w = np.asarray(g.w, dtype=float)
        self._maps = {
            "varpi_t": (plant.E_r + plant.E_l) / (2 * s),
            "varpi_x": 0.5 * (plant.E_r - plant.E_l),
            "Phi_t": (plant.E_p + plant.E_q) / (2 * m),
            "Phi_x": 0.5 * (plant.E_p - plant.E_q),
            "Phi": plant.E_Phi,
            "DeltaT_x": (g.D.toarray() if hasattr(g.D, "toarray") else np.asarray(g.D))
            @ plant.E_u,
        }

    def field(self, name: str, P: np.ndarray) -> np.ndarray:
        """A nodal field of state(s) ``P`` (last axis = state)."""
        return np.asarray(P) @ self._maps[name].T

    def energy(self, P: np.ndarray) -> EnergyTerms:
        mo, w = self.plant.model, self._w
        f = {k: self.field(k, P) for k in ("varpi_t", "varpi_x", "Phi_t", "Phi_x", "Phi")}
        z = np.asarray(P)[..., self.plant.layout.z]
        return EnergyTerms(0.5 * mo.a * f["varpi_t"] ** 2 @ w, 0.5 * mo.mu * f["Phi_t"] ** 2 @ w,
                           0.5 * f["Phi_x"] ** 2 @ w,
                           0.5 * mo.b2 * (f["varpi_x"] - f["Phi"]) ** 2 @ w,
                           0.5 * mo.J * z**2)

    def energy_rate(self, P: np.ndarray, dPdt: np.ndarray) -> np.ndarray:
        """d/dt of the discrete energy along ``dP/dt`` (the quadratic form's derivative)."""
        mo, w = self.plant.model, self._w
        L = self.plant.layout

        def pair(name):
            return self.field(name, P), self.field(name, dPdt)

        (vt, vt_), (vx, vx_), (pt, pt_), (px, px_), (ph, ph_) = (
            pair(k) for k in ("varpi_t", "varpi_x", "Phi_t", "Phi_x", "Phi"))
        P, dPdt = np.asarray(P), np.asarray(dPdt)
        return ((mo.a * vt * vt_ + mo.mu * pt * pt_ + px * px_
                 + mo.b2 * (vx - ph) * (vx_ - ph_)) @ w
                + mo.J * P[..., L.z] * dPdt[..., L.z])

    def power(self, P: np.ndarray, U: np.ndarray | float) -> PowerTerms:
        """The power terms of state(s) ``P`` with the disk input ``U_g`` (general form)."""
        mo, w, L = self.plant.model, self._w, self.plant.layout
        vt, vx, pt, px, ph, Tx = (self.field(k, P) for k in (
            "varpi_t", "varpi_x", "Phi_t", "Phi_x", "Phi", "DeltaT_x"))
        P = np.asarray(P)
        z = P[..., L.z]
        gam = vx - ph
        tip = -(mo.b2 * vt[..., 0] * gam[..., 0] + px[..., 0] * pt[..., 0])
        root = mo.b2 * vt[..., -1] * gam[..., -1] + px[..., -1] * pt[..., -1]
        flow = mo.b2 * (mo.k1 * vt**2 + mo.k2 * vt * vx) @ w
        thermal = mo.I0 * (pt * Tx) @ w
        disk = mo.J * z * (mo.c0 * z + np.asarray(U))
        return PowerTerms(tip, root, flow, thermal, disk)
