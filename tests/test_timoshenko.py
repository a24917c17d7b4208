"""The full Timoshenko plant (thermobeam.plant.timoshenko).

Truths: a manufactured solution of the second-order equations (st0), (st1) and the boundary
conditions in the original variables (varpi, Phi, DeltaT), with hand-coded derivatives and
integrals by scipy quad (no grid matrix, no Riemann variable); the classical frequency
equation of the Timoshenko beam (tests/timoshenko_reference.py, independent of the package);
the slender plant (thermobeam.plant.semidiscrete) as mu -> 0.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.integrate

from thermobeam.errors import ParameterError
from thermobeam.model.blade import Blade
from thermobeam.numerics.grid import make_grid
from thermobeam.plant.semidiscrete import SemiDiscretePlant
from thermobeam.plant.timoshenko import KelvinVoigtPlant, TimoshenkoModel, TimoshenkoPlant
from timoshenko_reference import frequencies

#: O(1) coefficients with every term switched on (the blade's Gamma = 8e4 would hide terms).
GENERIC = dict(eps=1.3, mu=0.4, b2=2.5, k1=0.3, k2=-0.2, Q1=0.5, Q2=0.7, R=0.6, I0=0.8,
               sigma=1.0, Gamma=1.5, kappa=0.7, q=np.array([1.0, 0.5]),
               Ad=np.array([[0.0, np.pi], [-np.pi, 0.0]]), c0=0.4, J=2.0)


class Manufactured:
    """A solution ``Re(f(x) e^{lam t})`` of the forced full model at one complex ``lam``.

    varpi = W(x), Phi = P(x), DeltaT = T(x), Delta omega = w, d = v (eigenvector of Ad when
    lam is its eigenvalue, else 0); every boundary condition holds exactly by construction,
    with the Kelvin–Voigt factor ``g = 1 + tau lam`` on the shear force and the moment:
    T(0) = q v - Gamma W(0), T(1) = 0; P(0) from the tip shear condition
    g (W'(0) - P(0)) = -(Q1 + Q2 lam) W(0), g P'(0) = sigma I0 T(0), g P'(1) = u1 - k lam P(1)
    fixes the x^2 coefficient; w = lam W(1) / R.  The forcing is the residual of the damped
    (st0), (st1) and of (ht), (st3) with the input U.
    """

    def __init__(self, mo: TimoshenkoModel, lam: complex, U: complex = 0.3 - 0.2j):
        self.mo, self.lam, self.U = mo, lam, U
        evals, evecs = np.linalg.eig(mo.Ad)
        j = np.flatnonzero(np.abs(evals - lam) < 1e-12)
        self.v = evecs[:, j[0]] * (1.0 + 0.5j) if j.size else np.zeros(mo.n_d, complex)
        c = np.array([0.7 + 0.2j, -0.4 + 0.3j, 0.25 - 0.1j, 0.3j])
        # W = c0 cos(2x) + c1 x^3 + c2 exp(-x) + c3
        self.W = lambda x: c[0] * np.cos(2 * x) + c[1] * x**3 + c[2] * np.exp(-x) + c[3]
        self.W1 = lambda x: -2 * c[0] * np.sin(2 * x) + 3 * c[1] * x**2 - c[2] * np.exp(-x)
        self.W2 = lambda x: -4 * c[0] * np.cos(2 * x) + 6 * c[1] * x + c[2] * np.exp(-x)
        self.X = self.W(0.0)
        self.T0 = complex(mo.q[0] @ self.v) - mo.Gamma * self.X
        th = 0.6 - 0.5j
        # T = T0 (1 - x) + th x (1 - x) e^x
        self.T = lambda x: self.T0 * (1 - x) + th * x * (1 - x) * np.exp(x)
        self.T1 = lambda x: -self.T0 + th * (1 - x - x**2) * np.exp(x)
        self.T2 = lambda x: th * (-3 * x - x**2) * np.exp(x)
        g = self.g = 1.0 + mo.tau * lam  # the Kelvin–Voigt factor of S + tau S_t
        P0 = self.W1(0.0) + (mo.Q1 + mo.Q2 * lam) * self.X / g
        g1 = mo.sigma * mo.I0 * self.T0 / g
        p3 = -0.35 + 0.15j
        # P = P0 + g1 x + beta x^2 + p3 x^3, beta from g P'(1) = u1 - k lam P(1)
        k = mo.root_damping
        if mo.root == "clamped":  # P(1) = 0
            beta = -(P0 + g1 + p3)
        else:
            u1 = self.u1() if mo.root == "paper" else 0.0
            # g (g1 + 2 beta + 3 p3) = u1 - k lam (P0 + g1 + beta + p3)
            beta = (u1 - k * lam * (P0 + g1 + p3) - g * (g1 + 3 * p3)) / (2 * g + k * lam)
        self.P = lambda x: P0 + g1 * x + beta * x**2 + p3 * x**3
        self.P1 = lambda x: g1 + 2 * beta * x + 3 * p3 * x**2
        self.P2 = lambda x: 2 * beta + 6 * p3 * x
        self.Y = P0
        self.w = lam * self.W(1.0) / mo.R

    def u1(self) -> complex:
        mo, b = self.mo, self.mo.b

        # Gauss-Legendre, 40 points: the integrands are entire, so exact to rounding
        # (cross-checked with scipy quad in test_manufactured_u1_quadrature).
        y, wq = np.polynomial.legendre.leggauss(40)
        y, wq = (y + 1) / 2, wq / 2

        def quad(f):
            return complex(wq @ f(y))

        return ((1 + mo.sigma) * mo.I0 * np.cosh(b) * self.T0
                - mo.b2 * quad(lambda y: np.cosh(b * (1 - y)) * self.W1(y))
                - b * mo.I0 * quad(lambda y: np.sinh(b * (1 - y)) * self.T(y)))

    def residuals(self, x):
        mo, lam, g = self.mo, self.lam, self.g
        # (eps lam^2 + alpha eps lam) W - g (W'' - P') - k1 lam W - k2 W' and likewise (st1)
        f1 = (mo.eps * lam * (lam + mo.alpha) * self.W(x) - g * (self.W2(x) - self.P1(x))
              - mo.k1 * lam * self.W(x) - mo.k2 * self.W1(x))
        f2 = (mo.mu * lam * (lam + mo.alpha) * self.P(x) - g * self.P2(x)
              + g * mo.b2 * (self.P(x) - self.W1(x)) - mo.I0 * self.T1(x))
        f3 = lam * self.T(x) - mo.kappa * self.T2(x)
        fz = lam * self.w - mo.c0 * self.w - self.U
        return f1, f2, f3, fz

    def state(self, plant: TimoshenkoPlant | KelvinVoigtPlant) -> np.ndarray:
        """The exact nodal state: the Riemann variables (TimoshenkoPlant) or the velocities
        and strains (KelvinVoigtPlant) of the analytic fields."""
        mo, L, x, N, lam = self.mo, plant.layout, plant.grid.x, plant.grid.N, self.lam
        s, m = mo.s, mo.m
        S = np.zeros(L.size, complex)
        if isinstance(plant, KelvinVoigtPlant):
            S[L.v], S[L.w] = (lam * self.W(x))[1:N], (lam * self.P(x))[1:N]
            S[L.S], S[L.kappa] = self.W1(x) - self.P(x), self.P1(x)
        else:
            S[L.r] = (s * lam * self.W(x) + self.W1(x))[:N]
            S[L.l] = (s * lam * self.W(x) - self.W1(x))[1:]
            S[L.p] = (m * lam * self.P(x) + self.P1(x))[:N]
            S[L.q] = (m * lam * self.P(x) - self.P1(x))[1:]
        S[L.u] = self.T(x)[1:N]
        S[L.z], S[L.X], S[L.Y], S[L.d] = self.w, self.X, self.Y, self.v
        return S

    def forcing(self, plant: TimoshenkoPlant | KelvinVoigtPlant) -> np.ndarray:
        """The residuals placed in the state equations: (st0) and (st1) on r, l (divided by
        s) and p, q (by m), or on v (by eps) and w (by mu); (ht) on DeltaT, (st3) on z."""
        mo, L, x, N = self.mo, plant.layout, plant.grid.x, plant.grid.N
        f1, f2, f3, fz = self.residuals(x)
        F = np.zeros(L.size, complex)
        if isinstance(plant, KelvinVoigtPlant):
            F[L.v], F[L.w] = (f1 / mo.eps)[1:N], (f2 / mo.mu)[1:N]
        else:
            F[L.r], F[L.l] = (f1 / mo.s)[:N], (f1 / mo.s)[1:]
            F[L.p], F[L.q] = (f2 / mo.m)[:N], (f2 / mo.m)[1:]
        F[L.u] = f3[1:N]
        F[L.z] = fz
        return F

    def error(self, plant: TimoshenkoPlant | KelvinVoigtPlant) -> float:
        """max |S_h - S| / max |S| with (lam I - A) S_h = B U + F: the semi-discrete plant's
        steady response to the manufactured forcing."""
        L = plant.layout
        F = self.forcing(plant)
        # d = v exactly (Ad v = lam v): solve for the other states, d as a known input.
        S = self.state(plant)
        k, d = plant.keep, np.r_[L.d]
        rhs = plant.B[k, 0] * self.U + F[k] + plant.A[np.ix_(k, d)] @ S[d]
        S_h = np.linalg.solve(self.lam * np.eye(k.size) - plant.A[np.ix_(k, k)], rhs)
        return float(np.abs(S_h - S[k]).max() / np.abs(S).max())


def test_manufactured_derivatives_match_finite_differences():
    ms = Manufactured(TimoshenkoModel(**GENERIC), 0.7 + 2.0j)
    x, h = np.linspace(0.05, 0.95, 7), 1e-5
    for f, df in ((ms.W, ms.W1), (ms.W1, ms.W2), (ms.P, ms.P1), (ms.P1, ms.P2),
                  (ms.T, ms.T1), (ms.T1, ms.T2)):
        fd = (f(x - 2 * h) - 8 * f(x - h) + 8 * f(x + h) - f(x + 2 * h)) / (12 * h)
        assert np.abs(fd - df(x)).max() < 1e-8


def test_manufactured_u1_quadrature():
    ms = Manufactured(TimoshenkoModel(**GENERIC), 0.7 + 2.0j)
    b, mo = ms.mo.b, ms.mo

    def q(f):
        return (scipy.integrate.quad(lambda y: f(y).real, 0, 1, epsrel=1e-13)[0]
                + 1j * scipy.integrate.quad(lambda y: f(y).imag, 0, 1, epsrel=1e-13)[0])

    u1 = ((1 + mo.sigma) * mo.I0 * np.cosh(b) * ms.T0
          - mo.b2 * q(lambda y: np.cosh(b * (1 - y)) * ms.W1(y))
          - b * mo.I0 * q(lambda y: np.sinh(b * (1 - y)) * ms.T(y)))
    assert abs(ms.u1() - u1) < 1e-12 * abs(u1)


MODELS = {
    "paper-root": TimoshenkoModel(**GENERIC),
    "damped-root": TimoshenkoModel(**GENERIC, root_damping=0.45),
    "free-moment": TimoshenkoModel(**GENERIC, root="free-moment"),
    "clamped": TimoshenkoModel(**GENERIC, root="clamped"),
    "hamilton-sign": TimoshenkoModel(**{**GENERIC, "sigma": -1.0}),
}


@pytest.mark.parametrize("name", sorted(MODELS))
@pytest.mark.parametrize("lam", [1j * np.pi, 0.7 + 2.0j])
def test_chebyshev_manufactured_solution_converges_spectrally(name, lam):
    ms = Manufactured(MODELS[name], lam)
    assert abs(ms.residuals(np.linspace(0, 1, 5))[0]).max() > 0.1  # a forced solution
    errs = [ms.error(TimoshenkoPlant(MODELS[name], make_grid("chebyshev", n)))
            for n in (6, 10, 16)]
    assert errs[0] > 1e-6, errs  # not trivially resolved
    assert errs[1] < 1e-2 * errs[0] and errs[2] < 1e-11, errs


def test_upwind_manufactured_solution_converges_first_order():
    ms = Manufactured(MODELS["paper-root"], 0.7 + 2.0j)
    nxs = (100, 200, 400)
    errs = [ms.error(TimoshenkoPlant(MODELS["paper-root"], make_grid("upwind", n)))
            for n in nxs]
    orders = np.log(np.array(errs[:-1]) / errs[1:]) / np.log(2.0)
    assert all(0.8 < p < 1.3 for p in orders), (errs, orders)


# --- the classical beam ------------------------------------------------------------------------
def _uncoupled(blade: Blade, root: str) -> TimoshenkoModel:
    """No flow, no tip force, no heat coupling, disk held (R = 0), no disk dynamics."""
    return TimoshenkoModel.from_blade(blade, root=root).with_(
        k1=0.0, k2=0.0, Q1=0.0, Q2=0.0, I0=0.0, R=0.0, c0=0.0)


def _beam_frequencies(mo: TimoshenkoModel, nx: int, count: int) -> np.ndarray:
    P = TimoshenkoPlant(mo, make_grid("chebyshev", nx))
    L = P.layout
    beam = np.r_[L.r.start:L.q.stop, L.X, L.Y]  # heat, disk and d are decoupled
    ev = np.linalg.eigvals(P.A[np.ix_(beam, beam)])
    om = np.sort(ev.imag[ev.imag > 1e-6])
    return om[:count], ev


@pytest.mark.parametrize("root, reference_root", [("clamped", "clamped"),
                                                  ("free-moment", "hinged")])
def test_uncoupled_frequencies_match_classical_frequency_equation(root, reference_root):
    blade = Blade()
    mo = _uncoupled(blade, root)
    ref = frequencies(mo.eps, mo.mu, mo.b2, root=reference_root, count=6)
    om, ev = _beam_frequencies(mo, 60, 6)
    assert np.abs(om - ref).max() < 1e-12 * ref.max(), (om, ref)  # measured 6e-15
    # conservative: the modes below the 6th have zero real part to the discretisation error
    low = ev[np.abs(ev) <= ref[-1] * 1.01]
    assert np.abs(low.real).max() < 1e-6


def test_uncoupled_frequencies_tend_to_euler_bernoulli_in_slender_limit():
    # eps, mu -> lam eps, lam mu at fixed a = eps b2: the first clamped-free frequency -> 1
    # (the time unit is the Euler-Bernoulli cantilever's first frequency).
    blade = Blade()
    mo = _uncoupled(blade, "clamped")
    gaps = []
    for lam in (1e-2, 1e-3):
        m2 = mo.with_(eps=lam * mo.eps, mu=lam * mo.mu, b2=mo.a / (lam * mo.eps))
        om, _ = _beam_frequencies(m2, 40, 1)
        gaps.append(abs(om[0] - 1.0))
    assert gaps[1] < 2e-3 and 5 < gaps[0] / gaps[1] < 20, gaps  # first order in lam


# --- the slender limit of the blade ----------------------------------------------------------
def test_open_loop_tends_to_slender_rightmost_first_order_in_mu():
    blade = Blade()
    grid = make_grid("chebyshev", 48)
    slender = SemiDiscretePlant(blade.mixed_system(), grid)
    keep = np.r_[0:slender.layout.d.start]
    lam_s = np.linalg.eigvals(slender.A[np.ix_(keep, keep)]).real.max()
    assert abs(lam_s - 7.22629) < 1e-5
    gaps = []
    for mu in (1e-2, 1e-3, 1e-4):
        P = TimoshenkoPlant(TimoshenkoModel.from_blade(blade, mu=mu), grid)
        ev = np.linalg.eigvals(P.A[np.ix_(P.keep, P.keep)])
        gaps.append(np.abs(ev - lam_s).min())  # the eigenvalue nearest the slender one
    orders = np.log10(np.array(gaps[:-1]) / gaps[1:])
    assert gaps[-1] < 1e-2 and all(0.85 < p < 1.15 for p in orders), (gaps, orders)


def test_projection_gives_the_slender_variables():
    # Truth: (trm0), (trm1) with scaling (b) evaluated by hand on the manufactured fields.
    mo = MODELS["paper-root"]
    P = TimoshenkoPlant(mo, make_grid("chebyshev", 12))
    ms = Manufactured(mo, 0.7 + 2.0j)
    S = P.slender_projection() @ ms.state(P)
    x, N, lam = P.grid.x, P.grid.N, ms.lam
    xi = (mo.s * lam * ms.W(x) + ms.W1(x)) / mo.phi2(x)
    eta_g = (mo.s * lam * ms.W(x) - ms.W1(x)) / (mo.phi1(x) * mo.r0)
    assert np.allclose(S[:N], xi[:N], rtol=1e-14, atol=1e-14)
    assert np.allclose(S[N:2 * N], eta_g[1:], rtol=1e-14, atol=1e-14)
    assert np.allclose(S[2 * N:3 * N - 1], ms.T(x)[1:N])
    assert S[3 * N - 1] == ms.w and S[3 * N] == ms.X


def test_model_validation_names_the_key():
    with pytest.raises(ParameterError, match=r"\[model\] mu"):
        TimoshenkoModel(**{**GENERIC, "mu": -1.0})
    with pytest.raises(ParameterError, match="Q2"):
        TimoshenkoModel(**{**GENERIC, "Q2": np.sqrt(GENERIC["eps"])})
    with pytest.raises(ParameterError, match="root_damping"):
        TimoshenkoModel(**GENERIC, root="clamped", root_damping=1.0)
    with pytest.raises(ParameterError, match="root"):
        TimoshenkoModel(**GENERIC, root="pinned")


def test_a_rotary_inertia_below_the_grids_is_refused_with_its_key():
    # mu = 1e-300 ran into a NaN operator (1/sqrt(mu) = 1e150): refused, naming the key, in the
    # model and in the scenario alike; MU_MIN itself (the slenderness searches' start) is taken.
    from thermobeam.plant.timoshenko import MU_MIN
    from thermobeam.runs.scenario import load_preset

    with pytest.raises(ParameterError, match=r"\[model\] mu"):
        TimoshenkoModel.from_blade(Blade(), mu=1e-300)
    with pytest.raises(ParameterError, match=r"\[model\] mu"):
        load_preset("paper", model={"kind": "timoshenko", "mu": 1e-17})
    assert TimoshenkoModel.from_blade(Blade(), mu=MU_MIN).mu == MU_MIN
