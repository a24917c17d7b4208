"""Energy and power balance of the full Timoshenko blade (docs/timoshenko.md §3).

Dimensionless (unit E* I* / L*), x in [0, 1] (x = 0 the free tip, x = 1 the root), the frame
rotating at omega_d, rotary inertia kept::

    E = 1/2 int_0^1 [a varpi_t^2 + mu Phi_t^2 + Phi_x^2 + b^2 (varpi_x - Phi)^2] dx
        + 1/2 J Delta omega^2

(transverse kinetic, rotary kinetic, bending, shear, disk).  With the structural damping of
docs/timoshenko.md §7 the shear force is ``b^2 Sf``, ``Sf = (varpi_x - Phi) + tau
(varpi_x - Phi)_t``, and the bending moment ``Mb = Phi_x + tau Phi_xt`` (tau = 0: undamped).
Multiplying (st0) by ``b^2 varpi_t`` (a = eps b^2) and (st1) by ``Phi_t``, integrating by parts
and adding, every interior term cancels except the flow and thermal work and the damping::

    dE/dt = b^2 [varpi_t Sf]_0^1 + [Mb Phi_t]_0^1
            + b^2 int (k1 varpi_t^2 + k2 varpi_t varpi_x) + I0 int Phi_t DeltaT_x
            + Delta omega (2 c Delta omega + U)
            - alpha int (a varpi_t^2 + mu Phi_t^2)                       (viscous)
            - tau int (b^2 (varpi_x - Phi)_t^2 + Phi_xt^2)              (Kelvin–Voigt)

with the boundary values from the boundary conditions: at x = 1 ``varpi_t = R Delta omega``,
``Mb = u1`` (minus ``k Phi_t`` with root damping); at x = 0 ``Sf = -Q1 X - Q2 varpi_t``,
``Mb = sigma I0 DeltaT(0)``.  The disk term uses (st3) in the scaling of the general form,
``J z' = J (c0 z + U_g)``.  The two damping powers are <= 0.

On the grid, every quantity is a linear map of the state (the plant's nodal field maps, the
Clenshaw–Curtis or trapezoid weights): :class:`TimoshenkoEnergy` gives the energy terms and
the power terms of a state and its rate, so that the balance is checked by comparing
``d/dt E`` (exact for the discrete fields: its gradient applied to ``A P + B U``) with the
power, and along a trajectory ``E(t) - E(0)`` with the integrated power.  The strain rates
``(varpi_x - Phi)_t = D varpi_t - Phi_t`` and ``Phi_xt = D Phi_t`` are the grid derivative of
the nodal velocities: on :class:`~thermobeam.plant.timoshenko.KelvinVoigtPlant` exactly the
rates its state equations integrate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from thermobeam.plant.timoshenko import KelvinVoigtPlant, TimoshenkoPlant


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
    """The power terms of dE/dt (module docstring): ``tip`` (x = 0 boundary, shear force and
    moment), ``root`` (x = 1 boundary), ``flow`` (piston theory), ``thermal`` (I0 int Phi_t
    DeltaT_x), ``disk``, and the dissipated powers (<= 0) ``viscous``
    (-alpha int (a varpi_t^2 + mu Phi_t^2)) and ``kelvin_voigt``
    (-tau int (b^2 (varpi_x - Phi)_t^2 + Phi_xt^2))."""

    tip: np.ndarray
    root: np.ndarray
    flow: np.ndarray
    thermal: np.ndarray
    disk: np.ndarray
    viscous: np.ndarray
    kelvin_voigt: np.ndarray

    @property
    def dissipated(self) -> np.ndarray:
        """The structural damping's power, ``viscous + kelvin_voigt`` (<= 0)."""
        return self.viscous + self.kelvin_voigt

    @property
    def total(self) -> np.ndarray:
        return (self.tip + self.root + self.flow + self.thermal + self.disk + self.viscous
                + self.kelvin_voigt)


class TimoshenkoEnergy:
    """Energy and power of states of ``plant`` (module docstring): a
    :class:`~thermobeam.plant.timoshenko.TimoshenkoPlant` or a
    :class:`~thermobeam.plant.timoshenko.KelvinVoigtPlant` (the same nodal maps).

    :meth:`field` names: ``varpi_t``, ``varpi_x``, ``Phi_t``, ``Phi_x``, ``Phi``,
    ``DeltaT_x``, ``shear_rate`` ((varpi_x - Phi)_t) and ``Phi_xt``."""

    def __init__(self, plant: TimoshenkoPlant | KelvinVoigtPlant):
        self.plant = plant
        mo, g = plant.model, plant.grid
        s, m = mo.s, mo.m
        self._w = np.asarray(g.w, dtype=float)
        D = g.D.toarray() if hasattr(g.D, "toarray") else np.asarray(g.D)
        vt, pt = (plant.E_r + plant.E_l) / (2 * s), (plant.E_p + plant.E_q) / (2 * m)
        self._maps = {
            "varpi_t": vt,
            "varpi_x": 0.5 * (plant.E_r - plant.E_l),
            "Phi_t": pt,
            "Phi_x": 0.5 * (plant.E_p - plant.E_q),
            "Phi": plant.E_Phi,
            "DeltaT_x": D @ plant.E_u,
            "shear_rate": D @ vt - pt,
            "Phi_xt": D @ pt,
        }

    def field(self, name: str, P: np.ndarray) -> np.ndarray:
        """A nodal field of state(s) ``P`` (last axis = state).

        Parameters
        ----------
        name : str
            One of the field names of the class docstring (``varpi_t``, ``varpi_x``,
            ``Phi_t``, ``Phi_x``, ``Phi``, ``DeltaT_x``, ``shear_rate``, ``Phi_xt``).
        P : numpy.ndarray
            A state (size,) or states (..., size) of the plant.

        Returns
        -------
        numpy.ndarray
            The field at the nodes, (..., N+1).
        """
        return np.asarray(P) @ self._maps[name].T

    def energy(self, P: np.ndarray) -> EnergyTerms:
        """The energy terms of state(s) ``P`` (module docstring), with the grid weights.

        Parameters
        ----------
        P : numpy.ndarray
            A state (size,) or states (..., size) of the plant.

        Returns
        -------
        EnergyTerms
            Transverse kinetic, rotary kinetic, bending, shear and disk energy (dimensionless,
            unit E* I*/L*), each one value per state.
        """
        mo, w = self.plant.model, self._w
        f = {k: self.field(k, P) for k in ("varpi_t", "varpi_x", "Phi_t", "Phi_x", "Phi")}
        z = np.asarray(P)[..., self.plant.layout.z]
        return EnergyTerms(0.5 * mo.a * f["varpi_t"] ** 2 @ w, 0.5 * mo.mu * f["Phi_t"] ** 2 @ w,
                           0.5 * f["Phi_x"] ** 2 @ w,
                           0.5 * mo.b2 * (f["varpi_x"] - f["Phi"]) ** 2 @ w,
                           0.5 * mo.J * z**2)

    def energy_rate(self, P: np.ndarray, dPdt: np.ndarray) -> np.ndarray:
        """d/dt of the discrete energy along ``dP/dt`` (the quadratic form's derivative).

        Parameters
        ----------
        P : numpy.ndarray
            A state (size,) or states (..., size) of the plant.
        dPdt : numpy.ndarray
            The time derivative of ``P`` (same shape), e.g. ``A P + B U``.

        Returns
        -------
        numpy.ndarray
            dE/dt, one value per state.
        """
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
        """The power terms of state(s) ``P`` with the disk input ``U_g`` (general form).

        Parameters
        ----------
        P : numpy.ndarray
            A state (size,) or states (..., size) of the plant.
        U : numpy.ndarray or float
            The general-form disk input U_g, one per state (broadcast), in the disk power
            ``J z (c0 z + U_g)``.

        Returns
        -------
        PowerTerms
            The power terms of the module docstring, each one value per state.
        """
        mo, w, L = self.plant.model, self._w, self.plant.layout
        vt, vx, pt, px, ph, Tx, St, pxt = (self.field(k, P) for k in (
            "varpi_t", "varpi_x", "Phi_t", "Phi_x", "Phi", "DeltaT_x", "shear_rate", "Phi_xt"))
        P = np.asarray(P)
        z = P[..., L.z]
        shear = vx - ph + mo.tau * St  # shear force / b^2 and moment, Kelvin–Voigt included
        moment = px + mo.tau * pxt
        tip = -(mo.b2 * vt[..., 0] * shear[..., 0] + moment[..., 0] * pt[..., 0])
        root = mo.b2 * vt[..., -1] * shear[..., -1] + moment[..., -1] * pt[..., -1]
        flow = mo.b2 * (mo.k1 * vt**2 + mo.k2 * vt * vx) @ w
        thermal = mo.I0 * (pt * Tx) @ w
        disk = mo.J * z * (mo.c0 * z + np.asarray(U))
        viscous = -mo.alpha * (mo.a * vt**2 + mo.mu * pt**2) @ w
        kelvin_voigt = -mo.tau * (mo.b2 * St**2 + pxt**2) @ w
        return PowerTerms(tip, root, flow, thermal, disk, viscous, kelvin_voigt)
