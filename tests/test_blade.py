"""The blade model of Sec. II and its mapping onto the general form (gsz)–(gxd).

The mapping test is *independent* of thermobeam's derivation: a manufactured smooth field
varpi(x, t), Delta T(x, t) (polynomials in x times cos/sin in t, the tip condition (shearbon)
built in) is evaluated

(a) in eq. (shearb) directly, with this file's own code and Gauss–Legendre quadrature for the
    Volterra integrals, giving the residual R(x, t) = eps varpi_tt - RHS(shearb) (non-zero: the
    field is not a solution), and
(b) in the general form (gseta), (gsxi) with the library's :class:`MixedSystem` coefficient
    functions (``Blade.mixed_system()``), after the Riemann transform (trm0)–(trm3) and the
    scaling (b) of docs/theory/blade_model.md §5: xi = (s varpi_t + varpi_x)/phi2,
    eta_g = (s varpi_t - varpi_x)/(r0 phi1).

Because (trm0)–(trm1) are exact, the general-form residuals must be R/phi2 and R/(r0 phi1) to
round-off, and the boundary conditions (gsxib), (gsetab), (gsx) must hold to round-off.  The
same machinery demonstrates errata E12 (the printed (eta)) and E22 (the Remark's varpi).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from numpy.polynomial import Polynomial as Poly

from thermobeam.model.blade import Blade

# Gauss–Legendre rule on [0, 1]; the integrands below are entire, so 48 points give the
# integrals over [0, x] to rounding.
_GX, _GW = np.polynomial.legendre.leggauss(48)
_Y01 = 0.5 * (_GX + 1.0)
_W01 = 0.5 * _GW


def volterra(kernel, f, x: np.ndarray) -> np.ndarray:
    """int_0^x kernel(x, y) f(y) dy for each x (vectorised Gauss–Legendre on [0, x])."""
    x = np.asarray(x, dtype=float)[..., None]
    y = x * _Y01
    return np.sum(x * _W01 * kernel(x, y) * f(y), axis=-1)


class Manufactured:
    """varpi(x,t) = p(x) cos(w t) + r(x) sin(w t), Delta T(x,t) = T0(t)(1 - x) + x(1 - x) h(x,t).

    p'(0), r'(0) are chosen so that the tip condition (shearbon)
    varpi_x(0) = -Q1 varpi(0) - Q2 varpi_t(0) holds for all t, and T0(t) = q d(t) - Gamma varpi(0,t)
    with d(t) = expm(Ad t) d0 (htbd, gxd), so that Delta T(1) = 0 and u(0) = q d + p2 X.
    """

    def __init__(self, blade: Blade, w: float = 1.7, w2: float = 2.3):
        sc = blade.scenario
        self.w, self.w2 = w, w2
        Q1, Q2 = sc.Q1, sc.Q2
        p0, r0_ = 0.12, -0.07
        p = [p0, 0.0, 0.35, -0.22, 0.05, 0.04]
        r = [r0_, 0.0, -0.18, 0.11, 0.09, -0.03]
        # p'(0) cos + r'(0) sin = -Q1 (p0 cos + r0 sin) - Q2 w (-p0 sin + r0 cos)
        p[1] = -Q1 * p0 - Q2 * w * r0_
        r[1] = -Q1 * r0_ + Q2 * w * p0
        self.p, self.r = Poly(p), Poly(r)
        self.h1 = Poly([300.0, -500.0, 250.0])
        self.h2 = Poly([-150.0, 400.0, 100.0])
        self.q = np.asarray(sc.q, dtype=float)
        self.Ad = np.asarray(sc.Ad, dtype=float)
        self.d0 = np.array([0.8, -0.5])
        self.Gamma = blade.Gamma

    # varpi and its derivatives: (k_x, k_t) -> field
    def varpi(self, x, t, kx: int = 0, kt: int = 0):
        w = self.w
        c = [np.cos(w * t), -w * np.sin(w * t), -w * w * np.cos(w * t)][kt]
        s = [np.sin(w * t), w * np.cos(w * t), -w * w * np.sin(w * t)][kt]
        return self.p.deriv(kx)(x) * c + self.r.deriv(kx)(x) * s if kx else \
            self.p(x) * c + self.r(x) * s

    def d(self, t):
        return scipy.linalg.expm(self.Ad * t) @ self.d0

    def T0(self, t):
        return self.q @ self.d(t) - self.Gamma * self.varpi(0.0, t)

    def dT(self, x, t):
        x = np.asarray(x, dtype=float)
        h = self.h1(x) * np.cos(self.w2 * t) + self.h2(x) * np.sin(self.w2 * t)
        return self.T0(t) * (1.0 - x) + x * (1.0 - x) * h


class Coefficients:
    """The Riemann-form constants recomputed here from their definitions (trm0)–(trm1), (etab)."""

    def __init__(self, blade: Blade):
        sc = blade.scenario
        self.eps = blade.eps
        self.s = np.sqrt(self.eps)
        self.b = np.sqrt(blade.a / blade.eps)  # b = sqrt(a/eps) (after (ODE))
        self.k1, self.k2, self.Q1, self.Q2 = sc.k1, sc.k2, sc.Q1, sc.Q2
        self.I0, self.Gamma = blade.I0, blade.Gamma
        self.R = blade.params.R / blade.params.L
        self.src = 0.0 if blade.choices.tip_heat_sign == "hamilton" else 1.0
        s = self.s
        self.ar = (self.k1 + s * self.k2) / (2 * s)
        self.as_ = (self.k1 - s * self.k2) / (2 * s)
        self.r0 = (s + self.Q2) / (s - self.Q2)

    def phi1(self, x):
        return np.exp(self.as_ * x)  # exp(int_0^x (k1 - s k2)/(2 s))

    def phi2(self, x):
        return np.exp(-self.ar * x)  # exp(int_0^x -(k1 + s k2)/(2 s))


def riemann(m: Manufactured, c: Coefficients, x, t):
    """xi, eta (unscaled) and their x-, t-derivatives from (trm0), (trm1)."""
    s = c.s
    vt, vx = m.varpi(x, t, 0, 1), m.varpi(x, t, 1, 0)
    r, sig = s * vt + vx, s * vt - vx
    r_x = s * m.varpi(x, t, 1, 1) + m.varpi(x, t, 2, 0)
    sig_x = s * m.varpi(x, t, 1, 1) - m.varpi(x, t, 2, 0)
    r_t = s * m.varpi(x, t, 0, 2) + m.varpi(x, t, 1, 1)
    sig_t = s * m.varpi(x, t, 0, 2) - m.varpi(x, t, 1, 1)
    p1, p2 = c.phi1(x), c.phi2(x)
    xi, eta = r / p2, sig / p1
    xi_x = (r_x + c.ar * r) / p2  # phi2' = -a_r phi2
    eta_x = (sig_x - c.as_ * sig) / p1  # phi1' = a_s phi1
    return xi, eta, xi_x, eta_x, r_t / p2, sig_t / p1


def shearb_residual(m: Manufactured, c: Coefficients, x, t):
    """R = eps varpi_tt - RHS of (shearb) (with the 2 I0 cosh term only for the printed sign)."""
    b, I0 = c.b, c.I0
    rhs = (m.varpi(x, t, 2, 0)
           - c.src * 2 * I0 * np.cosh(b * x) * m.T0(t)
           + c.k1 * m.varpi(x, t, 0, 1) + c.k2 * m.varpi(x, t, 1, 0)
           + I0 * m.dT(x, t)
           + b * I0 * volterra(lambda X, Y: np.sinh(b * (X - Y)), lambda y: m.dT(y, t), x)
           + b * b * volterra(lambda X, Y: np.cosh(b * (X - Y)), lambda y: m.varpi(y, t, 1, 0), x))
    return c.eps * m.varpi(x, t, 0, 2) - rhs


BLADES = {
    "paper": Blade(),
    "hamilton-sign": Blade().with_(tip_heat_sign="hamilton"),
    "generic": Blade().with_(k1=0.7, k2=-0.4, Q1=0.8, Q2=0.3, c=2.0, I0_convention="hamilton"),
}
X_EVAL = np.linspace(0.0, 1.0, 23)
T_EVAL = (0.0, 0.37, 1.9)


@pytest.mark.parametrize("name", sorted(BLADES))
def test_general_form_residuals_equal_scaled_shearb_residual(name):
    # Independent truth: eq. (shearb) evaluated with this file's own code on a manufactured
    # field; the general form must reproduce its residual R exactly, scaled by 1/phi2 (xi-eq)
    # and 1/(r0 phi1) (eta_g-eq).
    blade = BLADES[name]
    ms = blade.mixed_system()
    m, c = Manufactured(blade), Coefficients(blade)
    x = X_EVAL
    for t in T_EVAL:
        R = shearb_residual(m, c, x, t)
        xi, eta, xi_x, eta_x, xi_t, eta_t = riemann(m, c, x, t)
        eg, eg_x, eg_t = eta / c.r0, eta_x / c.r0, eta_t / c.r0  # scaling (b): eta_g = eta/r0

        def xi_f(y, t=t):
            return riemann(m, c, y, t)[0]

        def eg_f(y, t=t):
            return riemann(m, c, y, t)[1] / c.r0

        def u_f(y, t=t):
            return m.dT(y, t)

        X, d, u, xi0 = m.varpi(0.0, t), m.d(t), m.dT(x, t), xi_f(0.0)
        rhs_xi = (xi_x + ms.c2(x) * eg + ms.D2(x)[:, 0] * X
                  + volterra(ms.f22, xi_f, x) + ms.g2(x) * xi0
                  + volterra(ms.f21, eg_f, x) + ms.mu2(x) * u
                  + volterra(ms.f23, u_f, x) + ms.G2(x) @ d)
        rhs_eta = (-eg_x + ms.c1(x) * xi + ms.D1(x)[:, 0] * X
                   + volterra(ms.f12, xi_f, x) + ms.g1(x) * xi0
                   + volterra(ms.f11, eg_f, x) + ms.mu1(x) * u
                   + volterra(ms.f13, u_f, x) + ms.G1(x) @ d)
        res_xi = ms.eps2 * xi_t - rhs_xi
        res_eta = ms.eps1 * eg_t - rhs_eta
        want_xi, want_eta = R / c.phi2(x), R / (c.r0 * c.phi1(x))
        assert np.abs(R).max() > 0.1  # the field is not a solution: the check is not vacuous
        assert np.abs(res_xi - want_xi).max() <= 1e-10 * np.abs(want_xi).max()
        assert np.abs(res_eta - want_eta).max() <= 1e-10 * np.abs(want_eta).max()


@pytest.mark.parametrize("name", sorted(BLADES))
def test_general_form_boundary_conditions(name):
    # Independent truth: the manufactured field satisfies (shearbon) by construction, and
    # z = Delta omega = varpi_t(1)/R, X = varpi(0) (trm3); then (gsxib), (gsetab), (gsx) hold
    # with the library's q1, q0, C, A, B.
    blade = BLADES[name]
    ms = blade.mixed_system()
    m, c = Manufactured(blade), Coefficients(blade)
    for t in T_EVAL:
        xi, eta = riemann(m, c, np.array([0.0, 1.0]), t)[:2]
        eg = eta / c.r0
        z = m.varpi(1.0, t, 0, 1) / c.R
        X, Xdot = m.varpi(0.0, t), m.varpi(0.0, t, 0, 1)
        scale = max(abs(xi).max(), abs(eg).max(), abs(X), abs(Xdot))
        assert abs(xi[1] - (-ms.q1 * eg[1] + ms.q0 * z)) <= 1e-13 * scale  # (gsxib)
        assert abs(eg[0] - (xi[0] + ms.C[0, 0] * X)) <= 1e-13 * scale  # (gsetab)
        assert abs(Xdot - (ms.A[0, 0] * X + ms.B[0, 0] * xi[0])) <= 1e-13 * scale  # (gsx)
        # (gxub): u(0) = q d + p2 X, u(1) = 0
        assert abs(m.dT(0.0, t) - (ms.q[0] @ m.d(t) + ms.p2[0, 0] * X)) <= 1e-12 * c.Gamma
        assert m.dT(1.0, t) == 0.0


def _eta_equation(m, c, x, t, last_divisor):
    """Residual of the (unscaled) eta-equation with the given divisor of its last term."""
    b, I0 = c.b, c.I0
    xi, _, _, eta_x, _, eta_t = riemann(m, c, x, t)

    def zeta(y):
        xi_y, eta_y = riemann(m, c, y, t)[:2]
        return c.phi2(y) * xi_y - c.phi1(y) * eta_y

    p1 = c.phi1(x)
    rhs = (-eta_x + (c.k1 + c.s * c.k2) * c.phi2(x) / (2 * c.s * p1) * xi
           + b * b / 2 * volterra(lambda X, Y: np.cosh(b * (X - Y)), zeta, x) / p1
           + I0 * m.dT(x, t) / p1
           + b * I0 * volterra(lambda X, Y: np.sinh(b * (X - Y)), lambda y: m.dT(y, t), x) / p1
           - 2 * I0 * np.cosh(b * x) / last_divisor(x) * m.T0(t))
    return c.s * eta_t - rhs


def test_erratum_E12_printed_eta_equation_does_not_match():
    # Independent truth: (shearb) residual R.  The corrected (eta) (last term / phi1) has
    # residual R/phi1 to round-off; the printed one (/ phi2) misses by 2 I0 cosh(bx) T0
    # (1/phi2 - 1/phi1), which is O(1) here.
    blade = BLADES["paper"]
    m, c = Manufactured(blade), Coefficients(blade)
    x = X_EVAL
    for t in T_EVAL:
        want = shearb_residual(m, c, x, t) / c.phi1(x)
        corrected = _eta_equation(m, c, x, t, c.phi1)
        printed = _eta_equation(m, c, x, t, c.phi2)
        scale = np.abs(want).max()
        assert np.abs(corrected - want).max() <= 1e-10 * scale
        mismatch = np.abs(printed - want).max()
        assert mismatch >= 1e-2 * scale and mismatch >= 1.0
        expected = 2 * c.I0 * np.cosh(c.b * x) * m.T0(t) * (1 / c.phi2(x) - 1 / c.phi1(x))
        assert np.allclose(printed - want, expected, rtol=1e-9, atol=1e-10 * scale)


def test_erratum_E22_remark_varpi_formula_gives_two_varpi_minus_tip():
    # Independent truth: the manufactured varpi itself.  The Remark of Sec. V,
    # varpi = int_0^x (phi2 xi - phi1 eta) dy - (s+Q2)/(2 s Q1) xi(0) + (s-Q2)/(2 s Q1) eta(0),
    # evaluates to 2 varpi(x) - varpi(0); with the factor 1/2 on the integral it is varpi.
    blade = BLADES["paper"]
    m, c = Manufactured(blade), Coefficients(blade)
    s, Q1, Q2 = c.s, c.Q1, c.Q2
    x = X_EVAL
    for t in T_EVAL:
        def zeta(y, t=t):
            xi_y, eta_y = riemann(m, c, y, t)[:2]
            return c.phi2(y) * xi_y - c.phi1(y) * eta_y

        xi0, eta0 = riemann(m, c, 0.0, t)[:2]
        boundary = -(s + Q2) / (2 * s * Q1) * xi0 + (s - Q2) / (2 * s * Q1) * eta0
        integral = volterra(lambda X, Y: np.ones_like(X * Y), zeta, x)
        printed = integral + boundary
        corrected = 0.5 * integral + boundary
        v, v0 = m.varpi(x, t), m.varpi(0.0, t)
        scale = np.abs(v).max()
        assert abs(boundary - v0) <= 1e-13 * scale  # the boundary part is X (inverse of (etab))
        assert np.abs(corrected - v).max() <= 1e-13 * scale
        assert np.abs(printed - (2 * v - v0)).max() <= 1e-13 * scale
        assert np.abs(printed - v).max() >= 0.1 * scale


# Independent values: ``python scripts/blade_numbers.py`` (pure Python, the closed forms of
# docs/theory/blade_model.md §4-§6, no thermobeam code) with the default open choices (omega0 =
# Euler–Bernoulli cantilever frequency, dimensionless c = 5, paper I0, J scaled with omega0),
# scaling (b); 6 significant digits.
INDEPENDENT_NUMBERS = {
    "eps": 1.66843, "q1": 17.0403, "q0": 3.13627, "A": 3.42845, "B": 3.42845, "C": 1.12728,
    "c0": 1.35172, "J": 7.39801, "I0": 1.22686e-4, "Gamma": 82497.2,
}


def test_numbers_match_independent_closed_forms():
    blade = Blade()
    ms = blade.mixed_system()
    got = {
        "eps": blade.eps, "q1": ms.q1, "q0": ms.q0, "A": ms.A[0, 0], "B": ms.B[0, 0],
        "C": ms.C[0, 0], "c0": ms.c0, "J": blade.J_nd, "I0": blade.I0, "Gamma": blade.Gamma,
    }
    for key, want in INDEPENDENT_NUMBERS.items():
        assert got[key] == pytest.approx(want, rel=5e-6), key
    assert ms.eps1 == ms.eps2 == pytest.approx(np.sqrt(1.66843), rel=5e-6)
    assert ms.p2[0, 0] == pytest.approx(-82497.2, rel=5e-6)
    assert blade.r0 == pytest.approx(7.85690, rel=5e-6)
    assert ms.cz == 0.0


def test_si_reading_of_disk_damping_uses_omega0():
    # Independent truth: c* = 5 N m s/rad scaled as c* omega0 L/(E I) (E2;
    # docs/theory/blade_model.md §1, §6; ``python scripts/blade_numbers.py``, "SI reading").
    blade = Blade().with_(c_reading="si")
    assert blade.c_nd == pytest.approx(5.33242e-4, rel=1e-5)
    assert blade.mixed_system().c0 == pytest.approx(1.44158e-4, rel=1e-5)
