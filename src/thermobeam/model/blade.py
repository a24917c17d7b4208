"""The rotating slender Timoshenko blade of Sec. II and VI: Table I, scaling, Riemann form,
and its mapping onto the general form (gsz)–(gxd).

Chain (equation labels of the paper; corrections from ``docs/errata.md``; derivation in
``docs/theory/blade_model.md``):

1. Table I in SI units (:class:`BladeParameters`) and the Sec. VI scenario constants
   (:class:`BladeScenario`: kappa', q, Q1, Q2, k1, k2, omega_d, A_d, c).
2. Non-dimensionalisation with the time scale omega0* (:class:`OpenChoices`, O1–O5):
   rho = rho* L^6 omega0^2/(E I) (E1), J = J* omega0^2 L/(E I) (E3), c as chosen (E2, O3),
   I0 from a rectangular section matching A*, I* (O2, E4, E8).
3. eps = rho/(k'G), b^2 = k'GA, Riemann variables (trm0)–(trm3) with
   phi1 = exp(a_s x), phi2 = exp(-a_r x), a_r = (k1 + s k2)/(2s), a_s = (k1 - s k2)/(2s),
   s = sqrt(eps).
4. The rescaling eta_g = eta/r0, r0 = (s + Q2)/(s - Q2), which makes eta(0) = xi(0) + C X exact
   (E14), U_g = U/J (E15), and the corrected 1/phi1 in the last term of (eta) (E12).

Everything derived is inspectable through :meth:`Blade.derived`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Any, ClassVar

import numpy as np

from thermobeam._core import validation as check
from thermobeam.errors import ParameterError
from thermobeam.model.system import MixedSystem

#: First root of the Euler–Bernoulli cantilever frequency equation cos(b) cosh(b) = -1.
EB_CANTILEVER_ROOT = 1.8751040687119611


@dataclass(frozen=True)
class BladeParameters:
    """Table I of the paper, SI units."""

    E: float = 200e9  # Young's modulus E* [Pa]
    G: float = 77.5e9  # modulus of rigidity G* [Pa]
    rho: float = 7833.0  # density rho* [kg/m^3]
    A: float = 0.005  # cross-sectional area A* [m^2]
    I: float = 0.00013876  # area moment of inertia I* [m^4]
    k_shear: float = 0.53066  # shear coefficient k' [-]
    L: float = 1.0  # blade length L* [m]
    R: float = 0.5  # disk radius R* [m]
    J: float = 23.4375  # inertia moment of the disk J* [kg m^2]
    alpha0: float = 1.18e-5  # thermal expansion alpha_0 [1/K]
    S0: float = 7400.0  # average heat flux level S0 [W/m^2]
    beta: float = 0.0897  # heat parameter beta* [m]

    UNITS: ClassVar[dict[str, str]] = {
        "E": "Pa", "G": "Pa", "rho": "kg/m^3", "A": "m^2", "I": "m^4", "k_shear": "-",
        "L": "m", "R": "m", "J": "kg m^2", "alpha0": "1/K", "S0": "W/m^2", "beta": "m",
    }

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            check.real(f"[blade] {name}", value, positive=True)


@dataclass(frozen=True)
class BladeScenario:
    """Sec. VI constants (dimensionless as printed)."""

    kappa: float = 1.0  # acute kappa, thermal diffusivity (dimensionless, E10)
    q: tuple = (1.0, 1.0)  # heat-flux output row
    Q1: float = 1.0  # tip anti-stiffness
    Q2: float = 1.0  # tip anti-damping
    k1: float = 1.0  # piston-theory anti-damping
    k2: float = 1.0  # piston-theory anti-stiffness
    omega_d: float = 0.0  # reference angular velocity (enters only the torque offset)
    Ad: tuple = ((0.0, np.pi), (-np.pi, 0.0))  # heat-flux exosystem
    c: float = 5.0  # disk damping ("c* = 5"), read according to OpenChoices.c_reading

    def __post_init__(self) -> None:
        # (ht) must be parabolic
        check.real("[scenario] kappa", self.kappa, positive=True, coefficient=True)
        for name in ("Q1", "Q2", "k1", "k2", "omega_d", "c"):
            check.real(f"[scenario] {name}", getattr(self, name), coefficient=True)
        Ad = check.real_array("[scenario] Ad", self.Ad, ndim=2, coefficient=True)
        if Ad.shape[0] != Ad.shape[1] or Ad.shape[0] < 1:
            raise ParameterError("[scenario] Ad", f"must be a square (m, m) matrix, has shape "
                                 f"{Ad.shape}", self.Ad)
        check.real_array("[scenario] q", self.q, (Ad.shape[0],), coefficient=True)


@dataclass(frozen=True)
class OpenChoices:
    """Choices the paper leaves open (docs/theory/blade_model.md §6), with the defaults.

    * ``omega0``: 'euler-bernoulli' (first cantilever frequency 1.8751^2 sqrt(EI/(rho A L^4)),
      2959.71 rad/s for Table I) or a number in rad/s.
    * ``c_reading``: 'dimensionless' (c = 5 is the dimensionless c, so c0 = 2c/J = 1.35) or 'si'
      (c* = 5 N m s/rad, scaled as c = c* omega0 L/(E I), E2).
    * ``I0_convention``: 'paper' (I0 = I0* L/I*) or 'hamilton' (I0* L/(2 I*), E4).
    * ``tip_heat_sign``: 'paper' keeps the printed Phi_x(0) = +I0 Delta T(0) (D_i, G_i != 0);
      'hamilton' uses the Hamilton-consistent minus sign, for which D_i = G_i = 0 (E5).
    * ``thermal_coupling``: False sets I0 = 0 (heat decoupled from the beam), for studies.
    """

    omega0: Any = "euler-bernoulli"
    c_reading: str = "dimensionless"
    I0_convention: str = "paper"
    tip_heat_sign: str = "paper"
    thermal_coupling: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.omega0, str):
            if self.omega0 != "euler-bernoulli":
                raise ParameterError("[choices] omega0",
                                     "must be 'euler-bernoulli' or a number in rad/s", self.omega0)
        else:
            check.real("[choices] omega0", self.omega0, positive=True)
        for name, allowed in (("c_reading", ("dimensionless", "si")),
                              ("I0_convention", ("paper", "hamilton")),
                              ("tip_heat_sign", ("paper", "hamilton"))):
            check.one_of(f"[choices] {name}", getattr(self, name), allowed)
        check.boolean("[choices] thermal_coupling", self.thermal_coupling)


@dataclass(frozen=True)
class StructuralDamping:
    """Structural (material) damping of the blade, ``[damping]``, in physical terms.

    Rayleigh damping C = alpha M + tau K of the beam (st0)–(st1), stated at a reference
    circular frequency omega_ref, where a mode's damping ratio is
    zeta(omega) = alpha / (2 omega) + tau omega / 2 (docs/real_blade.md §1):

    * ``loss_factor``: the material loss factor eta >= 0 (eta = 2 zeta at omega_ref),
      carried by Kelvin–Voigt damping (stiffness-proportional, on shear and bending):
      tau = eta / omega_ref.  Its damping grows with frequency.  It changes the principal
      part of the model (the velocities become parabolic), so only the full Timoshenko plant
      carries it (:class:`thermobeam.plant.timoshenko.TimoshenkoModel` ``tau``).
    * ``viscous_ratio``: the damping ratio zeta_v >= 0 at omega_ref of mass-proportional
      viscous damping, alpha = 2 zeta_v omega_ref: a force -alpha rho A varpi_t on the beam
      and -alpha rho I Phi_t on the rotation; on the slender plant it is k1 -> k1 - alpha eps
      in (st0).
    * ``reference_frequency``: omega_ref [rad/s]; None (the default) is the time scale omega0*,
      so that alpha and tau are the dimensionless 2 zeta_v and eta.
    """

    loss_factor: float = 0.0
    viscous_ratio: float = 0.0
    reference_frequency: float | None = None

    def __post_init__(self) -> None:
        # A loss factor or damping ratio of order 1 is no longer structural damping of a
        # metal blade, and the Rayleigh model's modal picture breaks down above it.
        for name in ("loss_factor", "viscous_ratio"):
            value = check.real(f"[damping] {name}", getattr(self, name), nonnegative=True)
            if value > 1.0:
                raise ParameterError(f"[damping] {name}", "must be <= 1 (structural damping; "
                                     "a loss factor or damping ratio of order 1 is outside "
                                     "the Rayleigh model's modal picture)", value)
        if self.reference_frequency is not None:
            check.real("[damping] reference_frequency", self.reference_frequency,
                       positive=True)


@dataclass(frozen=True)
class Blade:
    """The blade model: Table I + Sec. VI constants + open choices + structural damping, with
    all derived numbers."""

    params: BladeParameters = field(default_factory=BladeParameters)
    scenario: BladeScenario = field(default_factory=BladeScenario)
    choices: OpenChoices = field(default_factory=OpenChoices)
    damping: StructuralDamping = field(default_factory=StructuralDamping)

    def __post_init__(self) -> None:
        # The scaling of Sec. II divides by E I, k'G, s - Q2: extreme inputs can make a derived
        # number zero, inf or NaN; say which, in terms of the inputs.
        with np.errstate(all="ignore"):
            for name in ("omega0", "rho_nd", "G_nd", "eps", "b", "J_nd"):
                try:
                    value = float(getattr(self, name))
                except (ZeroDivisionError, OverflowError):
                    value = float("nan")
                if not (np.isfinite(value) and value > 0):
                    raise ParameterError(
                        "[blade]", f"these values give the derived {name} = {value:.4g}, which "
                        "must be finite and > 0; check their magnitudes")
        s, Q2 = self.s, self.scenario.Q2
        # (etab), (Xt) divide by s - Q2; the rescaling eta_g = eta/r0 also needs s + Q2 != 0.
        for sign, label in ((1.0, "+sqrt(eps)"), (-1.0, "-sqrt(eps)")):
            if abs(Q2 - sign * s) <= 1e-6 * s:
                raise ParameterError(
                    "[scenario] Q2", f"must differ from {label} = {sign * s:.6g} (the Riemann "
                    "form divides by sqrt(eps) - Q2 and the eta rescaling by sqrt(eps) + Q2)", Q2)
        # The Riemann weights exp(k1/s), phi1 = exp(a_s x), phi2 = exp(-a_r x) and q0 ~ exp(a_r),
        # a_r, a_s = k1/(2s) +- k2/2, must stay representable, with margin: their ratios enter
        # the coefficients.
        sc = self.scenario
        for name, arg in (("k1", self.k1_eff / s), ("k2", sc.k2)):
            if not np.isfinite(arg) or abs(arg) > 300:
                raise ParameterError(
                    f"[scenario] {name}", f"gives an exponent {arg:.4g} of the Riemann form "
                    "(k1/sqrt(eps) or k2, which enter exp(k1/sqrt(eps)), phi1, phi2) beyond "
                    f"+-300 (sqrt(eps) = {s:.4g} from [blade] and omega0)", getattr(sc, name))
        # Extreme but individually valid inputs can still give an unusable coefficient (an
        # overflow in q0 or the kernels): say so in terms of the inputs, not the derived name.
        try:
            with np.errstate(all="ignore"):
                self.mixed_system()
        except ParameterError as exc:
            raise ParameterError(
                "[blade]/[scenario]", f"these values give the general-form coefficient "
                f"'{exc.parameter}' that {exc.condition}; check the magnitudes of the [blade] "
                "and [scenario] values") from None

    # --- non-dimensionalisation ----------------------------------------------------------
    @property
    def EI(self) -> float:
        return self.params.E * self.params.I

    @property
    def omega0(self) -> float:
        """Time scale omega0* [rad/s] (O1)."""
        if isinstance(self.choices.omega0, str):
            p = self.params
            return EB_CANTILEVER_ROOT**2 * np.sqrt(self.EI / (p.rho * p.A * p.L**4))
        return float(self.choices.omega0)

    @property
    def rho_nd(self) -> float:
        """rho = rho* L^6 omega0^2 / (E I) (corrected E1)."""
        p = self.params
        return p.rho * p.L**6 * self.omega0**2 / self.EI

    @property
    def A_nd(self) -> float:
        return self.params.A / self.params.L**2

    @property
    def I_nd(self) -> float:
        return self.params.I / self.params.L**4

    @property
    def G_nd(self) -> float:
        return self.params.G * self.params.L**4 / self.EI

    @property
    def eps(self) -> float:
        """epsilon = rho / (k'G) (up2om)."""
        return self.rho_nd / (self.params.k_shear * self.G_nd)

    @property
    def s(self) -> float:
        return float(np.sqrt(self.eps))

    @property
    def a(self) -> float:
        """a = rho A (up2om)."""
        return self.rho_nd * self.A_nd

    @property
    def b(self) -> float:
        """b = sqrt(a/eps) = sqrt(k'GA)."""
        return float(np.sqrt(self.a / self.eps))

    @property
    def mu_phys(self) -> float:
        """mu = rho I (set to 0 in the model; used for the optional rotary energy)."""
        return self.rho_nd * self.I_nd

    @property
    def J_nd(self) -> float:
        """J = J* omega0^2 L / (E I) (E3, O4)."""
        return self.params.J * self.omega0**2 * self.params.L / self.EI

    @property
    def c_nd(self) -> float:
        """Dimensionless disk damping c (O3)."""
        if self.choices.c_reading == "dimensionless":
            return self.scenario.c
        return self.scenario.c * self.omega0 * self.params.L / self.EI

    @property
    def section_depth(self) -> float:
        """Bending depth of the rectangle matching A*, I*: h = sqrt(12 I*/A*) [m] (O2)."""
        return float(np.sqrt(12.0 * self.params.I / self.params.A))

    @property
    def I0_star(self) -> float:
        """I0* = iint alpha0 y dA = alpha0 A* h / 2 [m^3/K], y measured from a face (E8)."""
        return self.params.alpha0 * self.params.A * self.section_depth / 2.0

    @property
    def I0(self) -> float:
        """Dimensionless thermal-moment coefficient (per K)."""
        if not self.choices.thermal_coupling:
            return 0.0
        factor = 0.5 if self.choices.I0_convention == "hamilton" else 1.0
        return factor * self.I0_star * self.params.L / self.params.I

    @property
    def Gamma(self) -> float:
        """Gamma = S0/beta*, a pure number (E9, O5)."""
        return self.params.S0 / self.params.beta

    # --- structural damping (StructuralDamping) ------------------------------------------------
    @property
    def omega_ref_nd(self) -> float:
        """The damping's reference frequency in the time scale, omega_ref / omega0."""
        ref = self.damping.reference_frequency
        return 1.0 if ref is None else ref / self.omega0

    @property
    def damping_alpha(self) -> float:
        """Mass-proportional viscous rate alpha = 2 zeta_v omega_ref (dimensionless)."""
        return 2.0 * self.damping.viscous_ratio * self.omega_ref_nd

    @property
    def damping_tau(self) -> float:
        """Kelvin–Voigt retardation time tau = eta / omega_ref (dimensionless)."""
        return self.damping.loss_factor / self.omega_ref_nd

    @property
    def k1_eff(self) -> float:
        """The velocity coefficient of (st0) with the viscous damping: k1 - alpha eps."""
        return self.scenario.k1 - self.damping_alpha * self.eps

    # --- Riemann form ----------------------------------------------------------------------
    @property
    def a_r(self) -> float:
        return (self.k1_eff + self.s * self.scenario.k2) / (2.0 * self.s)

    @property
    def a_s(self) -> float:
        return (self.k1_eff - self.s * self.scenario.k2) / (2.0 * self.s)

    def phi1(self, x):
        """phi1(x) = exp(a_s x) (trm1).

        Parameters
        ----------
        x : array_like
            Dimensionless positions along the blade (x in [0, 1]).

        Returns
        -------
        numpy.ndarray
            phi1 at ``x``, of the shape of ``x``.
        """
        return np.exp(self.a_s * np.asarray(x, dtype=float))

    def phi2(self, x):
        """phi2(x) = exp(-a_r x) (trm0).

        Parameters
        ----------
        x : array_like
            Dimensionless positions along the blade (x in [0, 1]).

        Returns
        -------
        numpy.ndarray
            phi2 at ``x``, of the shape of ``x``.
        """
        return np.exp(-self.a_r * np.asarray(x, dtype=float))

    @property
    def r0(self) -> float:
        """Coefficient of xi(0) in (etab): r0 = (s + Q2)/(s - Q2)."""
        return (self.s + self.scenario.Q2) / (self.s - self.scenario.Q2)

    # --- the general form -------------------------------------------------------------------
    def mixed_system(self) -> MixedSystem:
        """The blade as an instance of (gsz)–(gxd), scaling (b): eta_g = eta/r0, U_g = U/J.

        Coefficients: the table of docs/theory/blade_model.md §5 (every entry re-derived in
        tests/test_blade.py against eq. (shearb) on a manufactured field).
        """
        s, b, r0, I0, Gam = self.s, self.b, self.r0, self.I0, self.Gamma
        sc = self.scenario
        ar, as_ = self.a_r, self.a_s
        q = np.asarray(sc.q, dtype=float).reshape(1, -1)
        src = 0.0 if self.choices.tip_heat_sign == "hamilton" else 1.0
        phi1, phi2 = self.phi1, self.phi2
        b2h = 0.5 * b * b
        return MixedSystem(
            name="blade (scaling b)",
            eps1=s, eps2=s, kappa0=sc.kappa,
            c0=2.0 * self.c_nd / self.J_nd, cz=0.0,
            q1=r0 * np.exp(self.k1_eff / s),
            q0=2.0 * s * self.params.R / self.params.L * np.exp(ar),
            A=[[sc.Q1 / (s - sc.Q2)]], B=[[1.0 / (s - sc.Q2)]], C=[[2.0 * s * sc.Q1 / (s + sc.Q2)]],
            p2=[[-Gam]], q=q, Ad=np.asarray(sc.Ad, dtype=float),
            c1=lambda x: ar * phi2(x) / (r0 * phi1(x)),
            c2=lambda x: r0 * as_ * phi1(x) / phi2(x),
            mu1=lambda x: I0 / (r0 * phi1(x)),
            mu2=lambda x: I0 / phi2(x),
            D1=lambda x: (src * 2 * I0 * Gam * np.cosh(b * x) / (r0 * phi1(x)))[..., None],
            D2=lambda x: (src * 2 * I0 * Gam * np.cosh(b * x) / phi2(x))[..., None],
            G1=lambda x: (-src * 2 * I0 * np.cosh(b * x) / (r0 * phi1(x)))[..., None] * q[0],
            G2=lambda x: (-src * 2 * I0 * np.cosh(b * x) / phi2(x))[..., None] * q[0],
            f11=lambda x, y: -b2h * np.cosh(b * (x - y)) * phi1(y) / phi1(x),
            f12=lambda x, y: b2h * np.cosh(b * (x - y)) * phi2(y) / (r0 * phi1(x)),
            f13=lambda x, y: b * I0 * np.sinh(b * (x - y)) / (r0 * phi1(x)),
            f21=lambda x, y: -r0 * b2h * np.cosh(b * (x - y)) * phi1(y) / phi2(x),
            f22=lambda x, y: b2h * np.cosh(b * (x - y)) * phi2(y) / phi2(x),
            f23=lambda x, y: b * I0 * np.sinh(b * (x - y)) / phi2(x),
            meta={"eta_scale": r0, "U_scale": 1.0 / self.J_nd},
        )

    def with_(self, **overrides: Any) -> Blade:
        """A copy with fields of params / scenario / choices / damping replaced by name."""
        groups = {"params": {}, "scenario": {}, "choices": {}, "damping": {}}
        for key, value in overrides.items():
            for g in groups:
                if key in getattr(self, g).__dataclass_fields__:
                    groups[g][key] = value
                    break
            else:
                raise ParameterError(key, "is not a blade parameter, scenario constant, open "
                                     "choice or damping setting")
        return Blade(replace(self.params, **groups["params"]),
                     replace(self.scenario, **groups["scenario"]),
                     replace(self.choices, **groups["choices"]),
                     replace(self.damping, **groups["damping"]))

    def derived(self) -> list[tuple[str, float, str, str]]:
        """Every derived number: (name, value, unit, how it is obtained)."""
        ms = self.mixed_system()
        rows = [
            ("omega0", self.omega0, "rad/s", f"time scale ({self.choices.omega0})"),
            ("time_unit", 1.0 / self.omega0, "s", "1/omega0"),
            ("EI", self.EI, "N m^2", "E* I*"),
            ("rho", self.rho_nd, "-", "rho* L^6 omega0^2/(E I)"),
            ("G", self.G_nd, "-", "G* L^4/(E I)"),
            ("eps", self.eps, "-", "rho/(k'G)"),
            ("sqrt_eps", self.s, "-", "sqrt(eps) = eps1 = eps2"),
            ("a", self.a, "-", "rho A"),
            ("b", self.b, "-", "sqrt(k'GA)"),
            ("mu_phys", self.mu_phys, "-", "rho I (set to 0 in the model)"),
            ("J", self.J_nd, "-", "J* omega0^2 L/(E I)"),
            ("c", self.c_nd, "-", f"disk damping ({self.choices.c_reading} reading)"),
            ("section_depth", self.section_depth, "m", "sqrt(12 I*/A*)"),
            ("I0_star", self.I0_star, "m^3/K", "alpha0 A* h/2"),
            ("I0", self.I0, "1/K", f"I0* L/I* ({self.choices.I0_convention})"),
            ("Gamma", self.Gamma, "-", "S0/beta* (pure number)"),
            ("I0_Gamma", self.I0 * self.Gamma, "-", "I0 Gamma"),
            ("damping_alpha", self.damping_alpha, "-", "2 zeta_v omega_ref (viscous)"),
            ("damping_tau", self.damping_tau, "-", "eta/omega_ref (Kelvin-Voigt)"),
            ("k1_eff", self.k1_eff, "-", "k1 - alpha eps (viscous damping in st0)"),
            ("a_r", self.a_r, "-", "(k1_eff + s k2)/(2 s)"),
            ("a_s", self.a_s, "-", "(k1_eff - s k2)/(2 s)"),
            ("phi1(1)", float(self.phi1(1.0)), "-", "exp(a_s)"),
            ("phi2(1)", float(self.phi2(1.0)), "-", "exp(-a_r)"),
            ("r0", self.r0, "-", "(s + Q2)/(s - Q2), eta_g = eta/r0"),
            ("eps1", ms.eps1, "-", "general form"),
            ("eps2", ms.eps2, "-", "general form"),
            ("c0", ms.c0, "-", "2c/J"),
            ("cz", ms.cz, "-", "xi(1) does not enter the disk ODE"),
            ("q0", ms.q0, "-", "2 s R e^{a_r}"),
            ("q1", ms.q1, "-", "r0 e^{k1_eff/s}"),
            ("A", float(ms.A[0, 0]), "-", "Q1/(s - Q2)"),
            ("B", float(ms.B[0, 0]), "-", "1/(s - Q2)"),
            ("C", float(ms.C[0, 0]), "-", "2 s Q1/(s + Q2)"),
            ("p2", float(ms.p2[0, 0]), "-", "-Gamma"),
            ("kappa0", ms.kappa0, "-", "acute kappa"),
            ("U_g/U", 1.0 / self.J_nd, "-", "1/J"),
        ]
        return rows
