"""The flow coefficients k1, k2, Q1, Q2 of (st0) and the tip condition from physical flow
conditions, by first-order piston theory (derivation: ``docs/theory/flow.md``).

The paper writes the flow-induced load as (eq:pressure), ``P = k1* varpi_t + k2* varpi_x`` with
``k_i = k_i*/(k'GA)``, so that (st0) reads
``eps varpi_tt - varpi_xx = -Phi_x + k1 varpi_t + k2 varpi_x``: the force per unit span in the
``+upsilon`` direction (the plane of rotation) is ``P = b^2 (k1 varpi_t + k2 varpi_x)`` in the
blade's units ``E* I*/L*^3``, with ``b^2 = k'GA = k' G* A* L*^2/(E* I*)``.  It sets
``k1 = k2 = Q1 = Q2 = 1`` without deriving them.  Here they are derived:

1. Piston theory (Lighthill 1953; Ashley & Zartarian 1956): on each face
   ``p - p_inf = rho_inf a_inf v_n``, ``v_n`` the velocity of the face into the fluid, including
   the convective part ``W . grad`` of the displacement along the relative flow ``W``.
2. Both faces, integrated over the chord ``c``, projected onto the model's ``upsilon`` direction,
   which makes the angle ``gamma`` (the stagger: chord against the plane of rotation) with the
   chord: the force per unit span is
   ``f* = -c_a (upsilon*_t* + W_s upsilon*_x*)``, ``c_a = 2 rho_inf a_inf c sin^2(gamma)``
   [N s/m^2], ``W_s = spanwise_fraction * mach * a_inf`` [m/s].
3. In the blade's scaling (``x = x*/L*``, ``t = omega0* t*``, ``upsilon = upsilon*/L*``,
   ``P = P* L*^3/(E* I*)``):
   ``k1 = -c_a omega0* L*^2/(k' G* A*)``, ``k2 = -c_a W_s L*/(k' G* A*)``.
4. Tip force: first-order piston theory gives none (no face of the tip moves normal to itself
   when the tip moves in the plane of rotation), and tip-leakage flow gives no first-order force
   in this degree of freedom (the radial clearance does not change): ``Q1 = Q2 = 0`` unless a tip
   spring/damper is set explicitly, ``Q1 = -k_t L*/(k' G* A*)``,
   ``Q2 = -c_t omega0* L*/(k' G* A*)``.

Signs (power balance of docs/theory/blade_model.md §8: the flow works
``b^2 int (k1 varpi_t^2 + k2 varpi_t varpi_x) dx + b^2 (Q1 X X_t + Q2 X_t^2)``): first-order
piston theory gives ``k1 < 0``, i.e. positive aerodynamic damping of the plunging section, not
the paper's anti-damping ``k1 = +1``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from thermobeam._core import validation as check
from thermobeam.errors import ParameterError
from thermobeam.model.blade import Blade

#: Ratio of specific heats of air [-] (calorically perfect gas, moderate temperatures).
GAMMA_AIR = 1.4
#: Specific gas constant of dry air [J/(kg K)], the value of the ISA (ISO 2533:1975).
R_AIR = 287.05287
#: ISA sea-level static temperature [K] (ICAO Doc 7488, ISO 2533:1975).
ISA_SEA_LEVEL_TEMPERATURE = 288.15
#: ISA sea-level static pressure [Pa] (ICAO Doc 7488, ISO 2533:1975).
ISA_SEA_LEVEL_PRESSURE = 101325.0


@dataclass(frozen=True)
class FlowConditions:
    """The ``[flow]`` table: the relative flow at the blade section, SI units.

    First-order piston theory is the ``mach -> infinity`` limit of linear supersonic theory; it
    needs supersonic relative flow (``mach > 1`` is enforced) and is accurate for ``mach^2 >> 1``:
    against quasi-steady linear supersonic (Ackeret) theory it underestimates the loads by the
    factor ``sqrt(mach^2 - 1)/mach`` (:attr:`linear_theory_ratio` is its inverse), i.e. it is
    within 10 % from ``mach`` ≈ 2.3 and within 5 % from ``mach`` ≈ 3.2.  Towards hypersonic
    speeds the slope parameter ``mach * (thickness/chord)`` must stay well below 1 for the
    first-order (linear) form (docs/theory/flow.md §4).

    Parameters
    ----------
    mach : float
        Relative free-stream Mach number ``W/a_inf`` at the section [-], > 1.
    density : float
        Free-stream static density ``rho_inf`` [kg/m^3], > 0.
    speed_of_sound : float
        Free-stream static speed of sound ``a_inf`` [m/s], > 0.
    chord : float
        Chord ``c`` of the section [m], > 0.
    stagger : float
        Angle between the chord and the plane of rotation [deg], 0 to 90.  The model's
        displacement ``upsilon`` lies in the plane of rotation; only its component normal to
        the faces, ``upsilon sin(stagger)``, meets a pressure, and only the part
        ``sin(stagger)`` of the face-normal force acts along ``upsilon``: the projection factor
        is ``sin^2(stagger)`` (0: the motion lies in the face plane).
    spanwise_fraction : float
        Component of the relative flow along the span, as a fraction of its speed
        ``W = mach * speed_of_sound`` [-], -1 to 1; positive from the tip towards the root
        (the model's ``+x``).  0 for flow on cylindrical stream surfaces: then ``k2 = 0``.
    tip_stiffness : float
        Optional explicit tip spring ``k_t`` [N/m]: the tip force
        ``-k_t upsilon*(0) - c_t upsilon*_t(0)`` in the ``+upsilon`` direction.  Default 0
        (neither piston theory nor tip-leakage flow gives one in this degree of freedom).
        Negative values are an anti-stiffness.
    tip_damping : float
        Optional explicit tip damper ``c_t`` [N s/m]; default 0; negative values are an
        anti-damping.
    """

    mach: float
    density: float
    speed_of_sound: float
    chord: float
    stagger: float
    spanwise_fraction: float = 0.0
    tip_stiffness: float = 0.0
    tip_damping: float = 0.0

    UNITS: ClassVar[dict[str, str]] = {
        "mach": "-", "density": "kg/m^3", "speed_of_sound": "m/s", "chord": "m",
        "stagger": "deg", "spanwise_fraction": "-", "tip_stiffness": "N/m",
        "tip_damping": "N s/m",
    }

    def __post_init__(self) -> None:
        mach = check.real("[flow] mach", self.mach)
        if not mach > 1.0:
            raise ParameterError("[flow] mach", "must be > 1 (piston theory needs supersonic "
                                 "relative flow; it is accurate for mach^2 >> 1)", self.mach)
        for name in ("density", "speed_of_sound", "chord"):
            check.real(f"[flow] {name}", getattr(self, name), positive=True)
        stagger = check.real("[flow] stagger", self.stagger)
        if not 0.0 <= stagger <= 90.0:
            raise ParameterError("[flow] stagger", "must be in [0, 90] degrees (the angle "
                                 "between the chord and the plane of rotation)", self.stagger)
        fraction = check.real("[flow] spanwise_fraction", self.spanwise_fraction)
        if not -1.0 <= fraction <= 1.0:
            raise ParameterError("[flow] spanwise_fraction", "must be in [-1, 1] (a component "
                                 "of the relative flow as a fraction of its speed)",
                                 self.spanwise_fraction)
        for name in ("tip_stiffness", "tip_damping"):
            check.real(f"[flow] {name}", getattr(self, name))

    @property
    def velocity(self) -> float:
        """Relative flow speed ``W = mach * speed_of_sound`` [m/s]."""
        return float(self.mach * self.speed_of_sound)

    @property
    def spanwise_velocity(self) -> float:
        """Spanwise component ``W_s = spanwise_fraction * W`` [m/s], positive towards the root."""
        return float(self.spanwise_fraction * self.velocity)

    @property
    def projection(self) -> float:
        """Projection factor ``sin^2(stagger)`` of the face-normal load onto ``upsilon`` [-]."""
        return float(np.sin(np.radians(self.stagger)) ** 2)

    @property
    def linear_theory_ratio(self) -> float:
        """``mach/sqrt(mach^2 - 1)`` [-]: quasi-steady linear supersonic (Ackeret) loads over
        first-order piston theory's (``> 1``; tends to 1 as ``mach -> infinity``)."""
        return float(self.mach / np.sqrt(self.mach**2 - 1.0))


@dataclass(frozen=True)
class FlowCoefficients:
    """The flow coefficients in the blade's scaling, and what they mean dimensionally.

    Parameters
    ----------
    k1 : float
        Coefficient of ``varpi_t`` in (st0) [-]; ``k1 < 0`` removes energy (damping).
    k2 : float
        Coefficient of ``varpi_x`` in (st0) [-] (convective, from spanwise flow).
    Q1 : float
        Coefficient of ``varpi(0)`` in the tip condition
        ``varpi_x(0) = Phi(0) - Q1 varpi(0) - Q2 varpi_t(0)`` [-]; ``Q1 > 0`` is an
        anti-stiffness.
    Q2 : float
        Coefficient of ``varpi_t(0)`` in the tip condition [-]; ``Q2 > 0`` feeds energy in.
    damping_per_length : float
        Aerodynamic damping per unit span ``c_a = 2 rho a c sin^2(stagger)`` [N s/m^2]: the force
        per length is ``-c_a upsilon*_t*`` (plus the convective part).
    slope_coefficient : float
        ``e_a = c_a W_s`` [N/m]: the force per length is ``-e_a upsilon*_x*`` from spanwise flow.
    modal_damping_ratio : float
        ``zeta_1 = c_a/(2 rho* A* omega0*)`` [-]: the damping ratio the aerodynamic damping alone
        gives a mode of the blade's time-scale frequency ``omega0*`` (the first cantilever
        frequency by default); since ``c_a`` is uniform and so mass-proportional, a mode of
        frequency ``omega_n`` gets ``c_a/(2 rho* A* omega_n)`` whatever its shape.  In the
        model's units ``zeta_1 = -k1/(2 eps)``.
    """

    k1: float
    k2: float
    Q1: float
    Q2: float
    damping_per_length: float
    slope_coefficient: float
    modal_damping_ratio: float

    def as_scenario(self) -> dict[str, float]:
        """``{"k1", "k2", "Q1", "Q2"}`` as ``[scenario]`` overrides (``Blade.with_(**...)``)."""
        return {"k1": float(self.k1), "k2": float(self.k2), "Q1": float(self.Q1),
                "Q2": float(self.Q2)}


def shear_rigidity(blade: Blade) -> float:
    """``k' G* A* = b^2 E* I*/L*^2`` [N], the force unit the coefficients are divided by.

    Parameters
    ----------
    blade : Blade
        The blade (Table I and the open choices).

    Returns
    -------
    float
        The dimensional shear rigidity [N], computed through the code's ``b`` (``b^2 = k'GA``).
    """
    return float(blade.b**2 * blade.EI / blade.params.L**2)


def piston_coefficients(flow: FlowConditions, blade: Blade | None = None) -> FlowCoefficients:
    """k1, k2 of (st0)/(eq:pressure) and Q1, Q2 of the tip condition, by piston theory.

    Force per unit span on the section in the ``+upsilon`` direction (docs/theory/flow.md §2)::

        f* = -c_a (varpi*_t* + W_s varpi*_x*),   c_a = 2 rho_inf a_inf c sin^2(stagger)

    and, in the blade's scaling with ``P = b^2 (k1 varpi_t + k2 varpi_x)`` (§3)::

        k1 = -c_a omega0* L*^2/(k' G* A*)      k2 = -c_a W_s L*/(k' G* A*)
        Q1 = -k_t L*/(k' G* A*)                Q2 = -c_t omega0* L*/(k' G* A*)

    Parameters
    ----------
    flow : FlowConditions
        The relative flow (SI units).
    blade : Blade, optional
        The blade whose scaling is used (``omega0*``, ``k' G* A*``, ``rho* A*``, ``L*``); the
        default blade (Table I) if omitted.

    Returns
    -------
    FlowCoefficients
        Dimensionless k1, k2, Q1, Q2, the dimensional damping per length [N s/m^2] and slope
        coefficient [N/m], and the first-mode damping ratio.
    """
    check.instance("flow", flow, FlowConditions, "a FlowConditions")
    blade = Blade() if blade is None else check.instance("blade", blade, Blade, "a Blade")
    p = blade.params
    kGA = shear_rigidity(blade)
    omega0 = float(blade.omega0)
    c_a = 2.0 * flow.density * flow.speed_of_sound * flow.chord * flow.projection
    e_a = c_a * flow.spanwise_velocity
    # float(...) + 0.0: plain floats, and 0.0 rather than -0.0 where a term vanishes
    return FlowCoefficients(
        k1=float(-c_a * omega0 * p.L**2 / kGA) + 0.0,
        k2=float(-e_a * p.L / kGA) + 0.0,
        Q1=float(-flow.tip_stiffness * p.L / kGA) + 0.0,
        Q2=float(-flow.tip_damping * omega0 * p.L / kGA) + 0.0,
        damping_per_length=float(c_a) + 0.0,
        slope_coefficient=float(e_a) + 0.0,
        modal_damping_ratio=float(c_a / (2.0 * p.rho * p.A * omega0)) + 0.0,
    )


def real_blade_flow(*, tip_speed: float = 450.0, axial_mach: float = 0.6,
                    ambient_temperature: float = ISA_SEA_LEVEL_TEMPERATURE,
                    ambient_pressure: float = ISA_SEA_LEVEL_PRESSURE,
                    chord: float = 0.5) -> FlowConditions:
    """The relative flow at the tip of a large turbofan fan blade at take-off.

    Table I (span 1 m on a 0.5 m disk radius: tip radius 1.5 m, hub-to-tip ratio 1/3) is the
    size of a large civil fan blade; in an aero engine only the fan tip has a supersonic
    relative flow at such a span (low-pressure-turbine blades are shorter and run subsonic
    relative flow, outside piston theory).  Inputs (textbook typical values, not measured)::

        tip_speed           450 m/s    civil fan tip speed at take-off (typical 400-460 m/s;
                                       Cumpsty, Compressor Aerodynamics, transonic fans)
        axial_mach          0.6        fan-face axial Mach number (typical 0.55-0.65;
                                       Cumpsty; Dixon & Hall, Fluid Mechanics and
                                       Thermodynamics of Turbomachinery)
        ambient_temperature 288.15 K   ISA sea level (ICAO Doc 7488, ISO 2533)
        ambient_pressure    101325 Pa  ISA sea level (ICAO Doc 7488, ISO 2533)
        chord               0.5 m      wide-chord fan tip, span/chord about 2 (typical)

    Computed (static take-off, isentropic intake, no inlet guide vanes, so the absolute inflow is
    axial and the stagnation state is the ambient state)::

        T      = T0/(1 + (gamma - 1)/2 M_x^2)          static temperature
        p      = p0 (T/T0)^(gamma/(gamma - 1))         static pressure
        rho    = p/(R T)                               density
        a      = sqrt(gamma R T)                       speed of sound
        mach   = sqrt((M_x a)^2 + U_tip^2)/a           relative Mach number
        stagger = atan(M_x a/U_tip)                    relative inflow angle to the plane of
                                                       rotation, taken as the chord angle (thin,
                                                       lightly cambered tip section at about
                                                       zero incidence)

    with ``gamma = 1.4``, ``R = 287.05287 J/(kg K)``, and ``spanwise_fraction = 0`` (fan stream
    surfaces are close to cylindrical at the tip), no tip spring or damper.

    Parameters
    ----------
    tip_speed : float
        Blade tip speed ``U_tip`` [m/s], > 0.
    axial_mach : float
        Axial Mach number of the absolute inflow ``M_x`` [-], > 0.
    ambient_temperature : float
        Stagnation (ambient) temperature ``T0`` [K], > 0.
    ambient_pressure : float
        Stagnation (ambient) pressure ``p0`` [Pa], > 0.
    chord : float
        Tip chord [m], > 0.

    Returns
    -------
    FlowConditions
        The relative flow at the tip section (refused if it is not supersonic).
    """
    U = check.real("tip_speed", tip_speed, positive=True)
    Mx = check.real("axial_mach", axial_mach, positive=True)
    T0 = check.real("ambient_temperature", ambient_temperature, positive=True)
    p0 = check.real("ambient_pressure", ambient_pressure, positive=True)
    g = GAMMA_AIR
    T = T0 / (1.0 + 0.5 * (g - 1.0) * Mx**2)
    p = p0 * (T / T0) ** (g / (g - 1.0))
    a = float(np.sqrt(g * R_AIR * T))
    Vx = Mx * a
    return FlowConditions(
        mach=float(np.hypot(Vx, U) / a),
        density=float(p / (R_AIR * T)),
        speed_of_sound=a,
        chord=chord,
        stagger=float(np.degrees(np.arctan2(Vx, U))),
        spanwise_fraction=0.0,
    )
