"""Physical reconstruction, energy and power balance (thermobeam.plant.physics;
docs/theory/blade_model.md §7-§8).

* (i)   Phi, Phi_x and u1 = Phi_x(1) against an independent high-accuracy solution of the mu = 0
        moment equation (ODE) ``Phi_xx - b^2 Phi = -b^2 varpi_x - I0 Delta T_x``,
        Phi(0) = 0, Phi_x(0) = sigma I0 Delta T(0) (scipy solve_ivp, DOP853), on a manufactured
        field;
* (ii)  varpi, varpi_t, varpi_x, Delta T, Delta omega, Delta theta against the manufactured field;
* (iii) the power balance dE_model/dt = sum of the works (docs/theory/blade_model.md §8) along
        simulated trajectories of the SemiDiscretePlant (Chebyshev grid, method='expm'), with the
        destabilising terms off (only the root works remain) and on (the paper's blade), and
        its convergence with nx.

Manufactured initial data are polynomials (varpi0, varpi_t0, Delta T0, plus d0) whose free
coefficients are fixed so that every boundary condition holds at t = 0 *and* its first time
derivative does too (first-order compatibility: (shearbon) and varpi_t(1) = R Delta omega
differentiated once, the heat corner conditions), computed with this file's own (shearb)
and Gauss–Legendre quadrature.  Only zeroth-order compatibility is strictly needed; the first
order removes the O(nx^-2) boundary-layer error of the Clenshaw–Curtis endpoint weights, so
the power balance converges at a clear rate (about nx^-3).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.integrate
from numpy.polynomial import Polynomial as Poly

from thermobeam.errors import ParameterError
from thermobeam.model.blade import Blade
from thermobeam.numerics.grid import make_grid
from thermobeam.numerics.simulate import propagate
from thermobeam.plant.physics import PhysicalScales, Reconstruction
from thermobeam.plant.semidiscrete import SemiDiscretePlant

_GX, _GW = np.polynomial.legendre.leggauss(48)
_Y01, _W01 = 0.5 * (_GX + 1.0), 0.5 * _GW

OFF = Blade().with_(k1=0, k2=0, Q1=0, Q2=0, c=0, thermal_coupling=False)
PAPER = Blade()
HAMILTON = Blade().with_(tip_heat_sign="hamilton")


def quad01(f) -> float:
    """int_0^1 f(y) dy, Gauss–Legendre (entire integrands: exact to rounding)."""
    return float(np.sum(_W01 * f(_Y01)))


def volterra(kernel, f, x: float) -> float:
    """int_0^x kernel(x, y) f(y) dy for one x."""
    return quad01(lambda y: x * kernel(x, x * y) * f(x * y))


# --- manufactured, compatible initial data --------------------------------------------------
def _constraints(blade: Blade, w: Poly, v: Poly, u: Poly, d0: np.ndarray, order: int) -> np.ndarray:
    """Boundary conditions at t = 0 (order 0) and their first time derivatives (order 1)."""
    sc = blade.scenario
    eps, b, I0 = blade.eps, np.sqrt(blade.a / blade.eps), blade.I0
    q, Ad, p2 = np.asarray(sc.q), np.asarray(sc.Ad), -blade.Gamma
    src = 0.0 if blade.choices.tip_heat_sign == "hamilton" else 1.0
    c0 = 2.0 * blade.c_nd / blade.J_nd  # (st3): J dOmega/dt = 2 c dOmega + U, U = 0 here
    wx, wxx = w.deriv(), w.deriv(2)

    def F(x: float) -> float:  # the non-local part of (shearb)
        return (-2 * src * I0 * np.cosh(b * x) * u(0.0) + I0 * u(x)
                + b * I0 * volterra(lambda X, Y: np.sinh(b * (X - Y)), u, x)
                + b * b * volterra(lambda X, Y: np.cosh(b * (X - Y)), wx, x))

    def wtt(x: float) -> float:  # varpi_tt from (shearb)
        return (wxx(x) + sc.k1 * v(x) + sc.k2 * wx(x) + F(x)) / eps

    g = [wx(0) + sc.Q1 * w(0) + sc.Q2 * v(0),  # (shearbon)
         u(0) - q @ d0 - p2 * w(0), u(1)]  # (htbd)
    if order >= 1:
        g += [v.deriv()(0) + sc.Q1 * v(0) + sc.Q2 * wtt(0),  # d/dt (shearbon)
              wtt(1) - c0 * v(1),  # d/dt varpi_t(1) = R dOmega/dt, z0 = v(1)/R
              sc.kappa * u.deriv(2)(0) - q @ Ad @ d0 - p2 * v(0),  # d/dt (htbd) at x = 0
              u.deriv(2)(1)]  # d/dt (htbd) at x = 1
    return np.array(g, dtype=float)


def compatible_data(blade: Blade, order: int = 1, d0=(0.01, -0.02)):
    """Polynomials (varpi0, varpi_t0, Delta T0) and d0 satisfying the BCs to ``order``.

    Built in a fixed sequence, each step solving one condition exactly:
    varpi0(0), varpi_t0(0) given; varpi0'(0) from (shearbon); Delta T0 = T0 (1 - x)
    + x(1 - x)(g0 + g1 x) + a x^3 (1 - x)^3 with T0 = q d0 + p2 X0 (htbd) and g0, g1 from the
    heat corner conditions; then varpi_t0'(0) from d/dt (shearbon) and the x^4 coefficient of
    varpi0 (which leaves varpi0 and its first three derivatives at 0 alone) from
    d/dt varpi_t(1) = R d(Delta omega)/dt.
    """
    sc = blade.scenario
    d0 = np.asarray(d0, dtype=float)
    q, Ad, p2 = np.asarray(sc.q), np.asarray(sc.Ad), -blade.Gamma
    X0, V0 = 0.1, 0.3
    v = Poly([V0, 0.1, -0.25, 0.05])
    w = Poly([X0, -sc.Q1 * X0 - sc.Q2 * V0, 0.3, -0.2])
    T0 = q @ d0 + p2 * X0
    H = (q @ Ad @ d0 + p2 * V0) / sc.kappa if order >= 1 else 0.0  # u''(0); u''(1) = 0
    bubble = Poly([0.0, 1.0, -1.0])  # x (1 - x)
    u = (T0 * Poly([1.0, -1.0]) + bubble * Poly([-H / 3.0, H / 6.0])
         + 0.7 * T0 * bubble ** 3)
    if order >= 1:
        def g(vv, ww):
            return _constraints(blade, ww, vv, u, d0, 1)

        e1 = Poly([0.0, 1.0])
        c_v = g(v, w)[3]
        v = v - c_v / (g(v + e1, w)[3] - c_v) * e1  # d/dt (shearbon)
        e4 = Poly([0.0] * 4 + [1.0])
        c_w = g(v, w)[4]
        w = w - c_w / (g(v, w + e4)[4] - c_w) * e4  # d/dt varpi_t(1) = R dOmega/dt
    scale = 1.0 + abs(T0)
    assert np.abs(_constraints(blade, w, v, u, d0, order)).max() <= 1e-12 * scale
    return w, v, u, d0


def setup(blade: Blade, nx: int, order: int = 1):
    """Plant, reconstruction, manufactured data and the initial state built from them."""
    plant = SemiDiscretePlant(blade.mixed_system(), make_grid("chebyshev", nx))
    w, v, u, d0 = compatible_data(blade, order)
    s, r0, R = np.sqrt(blade.eps), blade.r0, blade.params.R / blade.params.L
    wx = w.deriv()
    # (trm0), (trm1) and scaling (b): eta_g = eta/r0
    S0 = plant.initial_state(lambda x: (s * v(x) + wx(x)) / blade.phi2(x),
                             lambda x: (s * v(x) - wx(x)) / (r0 * blade.phi1(x)),
                             u, v(1.0) / R, [w(0.0)], d0)
    return plant, Reconstruction(blade, plant), (w, v, u, d0), S0


# --- (i), (ii): reconstruction ----------------------------------------------------------------
@pytest.mark.parametrize("blade", [PAPER, HAMILTON], ids=["paper-sign", "hamilton-sign"])
def test_Phi_matches_independent_moment_ode(blade):
    # Independent truth: solve_ivp (DOP853, rtol 1e-13) of the mu = 0 moment ODE with the
    # manufactured varpi_x and Delta T_x, Phi(0) = 0 (u1 chosen by (ps0)) and
    # Phi_x(0) = sigma I0 Delta T(0) ((eq:Phi0) printed sigma = +1; Hamilton sigma = -1).
    plant, rec, (w, _v, u, _d0), S0 = setup(blade, 32, order=0)
    b2, I0 = blade.a / blade.eps, blade.I0
    sigma = -1.0 if blade.choices.tip_heat_sign == "hamilton" else 1.0
    wx, ux = w.deriv(), u.deriv()

    def rhs(x, y):
        return [y[1], b2 * y[0] - b2 * wx(x) - I0 * ux(x)]

    x = plant.grid.x
    sol = scipy.integrate.solve_ivp(rhs, (0.0, 1.0), [0.0, sigma * I0 * u(0.0)], method="DOP853",
                                    t_eval=x, rtol=1e-13, atol=1e-15)
    Phi, Phi_x = sol.y
    scale = np.abs(Phi).max() + np.abs(Phi_x).max()
    assert abs(I0 * u(0.0)) > 0.1  # the thermal tip moment is significant here
    assert np.abs(rec.Phi(S0) - Phi).max() <= 1e-10 * scale
    assert np.abs(rec.Phi_x(S0) - Phi_x).max() <= 1e-10 * scale
    assert abs(rec.root_moment(S0) - Phi_x[-1]) <= 1e-10 * scale  # u1 = Phi_x(1)
    assert np.abs(rec.shear_strain(S0) - (wx(x) - Phi)).max() <= 1e-10 * scale
    # moving frame: alpha = Phi + Delta theta
    assert np.allclose(rec.alpha(S0), Phi + w(1.0) / (blade.params.R / blade.params.L),
                       rtol=0, atol=1e-10 * scale)


def test_varpi_reconstruction_matches_manufactured_field():
    # Independent truth: the manufactured polynomials themselves (varpi = X + 1/2 int zeta,
    # the corrected Remark formula E22; docs/theory/blade_model.md §7).
    blade = PAPER
    plant, rec, (w, v, u, _d0), S0 = setup(blade, 32, order=0)
    x, R = plant.grid.x, blade.params.R / blade.params.L
    sc = np.abs(w(x)).max() + np.abs(v(x)).max()
    assert np.abs(rec.varpi(S0) - w(x)).max() <= 1e-12 * sc
    assert np.abs(rec.varpi_t(S0) - v(x)).max() <= 1e-12 * sc
    assert np.abs(rec.varpi_x(S0) - w.deriv()(x)).max() <= 1e-12 * sc
    assert np.abs(rec.delta_T(S0) - u(x)).max() <= 1e-12 * np.abs(u(x)).max()
    assert np.abs(rec.delta_T_x(S0) - u.deriv()(x)).max() <= 1e-9 * np.abs(u.deriv()(x)).max()
    assert rec.tip_displacement(S0) == pytest.approx(w(0.0), rel=1e-14)
    assert rec.delta_omega(S0) == pytest.approx(v(1.0) / R, rel=1e-14)
    assert rec.delta_theta(S0) == pytest.approx(w(1.0) / R, rel=1e-12)
    ups = rec.upsilon(S0)
    assert abs(ups[-1]) <= 1e-12 * sc  # upsilon(1) = 0 (clamped root)
    assert np.allclose(ups, w(x) - (1 + R - x) * w(1.0) / R, rtol=0, atol=1e-12 * sc)
    # trajectories: (K, size) in, (K, N+1) out
    traj = np.stack([S0, 2 * S0, -S0])
    assert rec.varpi(traj).shape == (3, x.size)
    assert np.allclose(rec.varpi(traj)[1], 2 * w(x), atol=1e-12 * sc)
    assert rec.root_moment(traj).shape == (3,)


def test_reconstruction_on_upwind_grid_converges():
    # Independent truth: the manufactured polynomials and the solve_ivp moment solution; on the
    # upwind grid the maps use its trapezoidal Q, w and centred D, so the error is O(h^2).
    blade = PAPER
    w, v, u, d0 = compatible_data(blade, order=0)
    b2, I0 = blade.a / blade.eps, blade.I0
    wx, ux = w.deriv(), u.deriv()
    errs = []
    s, r0, R = np.sqrt(blade.eps), blade.r0, blade.params.R / blade.params.L
    for nx in (50, 100, 200):
        grid = make_grid("upwind", nx)
        plant = SemiDiscretePlant(blade.mixed_system(), grid)
        S0 = plant.initial_state(lambda x: (s * v(x) + wx(x)) / blade.phi2(x),
                                 lambda x: (s * v(x) - wx(x)) / (r0 * blade.phi1(x)),
                                 u, v(1.0) / R, [w(0.0)], d0)
        rec = Reconstruction(blade, plant)
        sol = scipy.integrate.solve_ivp(
            lambda x, y: [y[1], b2 * y[0] - b2 * wx(x) - I0 * ux(x)], (0.0, 1.0),
            [0.0, I0 * u(0.0)], method="DOP853", t_eval=grid.x, rtol=1e-13, atol=1e-15)
        errs.append(max(np.abs(rec.varpi(S0) - w(grid.x)).max(),
                        np.abs(rec.Phi(S0) - sol.y[0]).max() / np.abs(sol.y[0]).max(),
                        np.abs(rec.Phi_x(S0) - sol.y[1]).max() / np.abs(sol.y[1]).max()))
    assert errs[-1] <= 1e-4
    assert errs[1] <= errs[0] / 3.5 and errs[2] <= errs[1] / 3.5, errs


def test_energy_parts_match_independent_quadrature():
    # Independent truth: Gauss–Legendre quadrature of the manufactured fields and of the
    # solve_ivp moment solution (docs/theory/blade_model.md §8 definitions).
    blade = PAPER
    _plant, rec, (w, v, u, _d0), S0 = setup(blade, 40, order=0)
    a, b2, I0, J = blade.a, blade.a / blade.eps, blade.I0, blade.J_nd
    R = blade.params.R / blade.params.L
    wx, ux = w.deriv(), u.deriv()
    sol = scipy.integrate.solve_ivp(
        lambda x, y: [y[1], b2 * y[0] - b2 * wx(x) - I0 * ux(x)], (0.0, 1.0), [0.0, I0 * u(0.0)],
        method="DOP853", dense_output=True, rtol=1e-13, atol=1e-15)

    def Phi(y):
        return sol.sol(y)[0]

    def Phi_x(y):
        return sol.sol(y)[1]

    want = {
        "bending": 0.5 * quad01(lambda y: Phi_x(y) ** 2),
        "shear": 0.5 * b2 * quad01(lambda y: (wx(y) - Phi(y)) ** 2),
        "transverse_kinetic": 0.5 * a * quad01(lambda y: v(y) ** 2),
        "disk": 0.5 * J * (v(1.0) / R) ** 2,
        "thermal": 0.5 * I0 * quad01(lambda y: u(y) * Phi_x(y)),  # I0_H = I0/2 (paper I0)
    }
    want["model"] = sum(want[k] for k in ("bending", "shear", "transverse_kinetic", "disk"))
    got = rec.energy(S0)
    for key, val in want.items():
        assert got[key] == pytest.approx(val, rel=1e-9), key
    assert got["model"] == pytest.approx(S0 @ rec.energy_matrix @ S0, rel=1e-12)
    assert got["rotary_kinetic"] >= 0.0
    assert got["model_plus_rotary"] == pytest.approx(got["model"] + got["rotary_kinetic"])


# --- (iii): power balance along simulated trajectories -------------------------------------
def balance_error(blade: Blade, nx: int, t_final: float = 1.0, dt_out: float = 0.05):
    """max over the output times of |dE/dt - sum P| / max_k |P_k| and the power series."""
    plant, rec, _, S0 = setup(blade, nx, order=1)
    traj = propagate(plant.A, plant.B, S0, t_final, dt_out, method="expm")
    S = traj.S
    dS = rec.rate(S)  # U = 0
    dE = rec.energy_rate(S, dS)  # = 2 S^T M A S, exact for the discrete E_model
    P = rec.power(S, dS)
    terms = {k: p for k, p in P.items() if k != "total"}
    scale = np.max(np.abs(np.stack(list(terms.values()))), axis=0)
    return np.max(np.abs(dE - P["total"]) / scale), dE, terms, scale


NX_LEVELS = (16, 32, 64)


@pytest.mark.parametrize("blade,active", [
    (OFF, ("root_shear", "root_moment")),
    (PAPER, ("pressure", "thermal", "tip", "root_shear", "root_moment", "disk")),
    (PAPER.with_(viscous_ratio=0.05),
     ("pressure", "damping", "thermal", "tip", "root_shear", "root_moment", "disk")),
], ids=["destabilising-off", "paper-blade", "paper-blade-viscous-damping"])
def test_power_balance_converges_with_nx(blade, active):
    # Independent truth: the continuous power identity of docs/theory/blade_model.md §8
    # (re-derived in the physics module docstring).  The discrete dE/dt (exact quadratic form of
    # the simulated semi-discrete state) must match the sum of the works up to the spatial
    # discretisation error, which must shrink with nx (observed about nx^-3 for these compatible
    # data).
    errs = []
    for nx in NX_LEVELS:
        err, dE, terms, scale = balance_error(blade, nx)
        errs.append(err)
        inactive = set(terms) - set(active)
        for k in inactive:
            assert np.abs(terms[k]).max() <= 1e-12 * scale.max(), k
    for coarse, fine in itertools.pairwise(errs):
        assert fine <= coarse / 3.0, errs
    assert errs[-1] <= 2e-5, errs
    # Every active work is needed: leaving one out breaks the balance far beyond the error.
    for k in active:
        miss = np.max(np.abs(dE - (sum(terms.values()) - terms[k])) / scale)
        assert miss >= 100 * errs[-1], (k, miss, errs[-1])


def test_disk_power_with_input():
    # Independent truth: (st3), d/dt 1/2 J dOmega^2 = dOmega (2 c dOmega + U_beam), U_beam = J U_g.
    _plant, rec, _, S0 = setup(PAPER, 16, order=0)
    Ug = 0.37
    dS = rec.rate(S0, Ug)
    dw = rec.delta_omega(S0)
    want = dw * (2 * PAPER.c_nd * dw + rec.beam_input(Ug))
    assert rec.power(S0, dS)["disk"] == pytest.approx(want, rel=1e-13)


def test_energy_rate_and_Phi_t_match_time_differences():
    # Independent truth: central differences in time of E_model and Phi along a trajectory at a
    # fine output cadence (O(dt^2)); the trajectory is exact for the semi-discrete LTI system.
    # The tolerance 1e-5 covers dt^2 times the third derivative of the stiff collocation modes.
    plant, rec, _, S0 = setup(PAPER, 24, order=1)
    dt = 2e-5
    S = propagate(plant.A, plant.B, S0, 20 * dt, dt, method="expm").S
    E = rec.energy(S)["model"]
    fd = (E[2:] - E[:-2]) / (2 * dt)
    dE = rec.energy_rate(S)[1:-1]
    assert np.abs(fd - dE).max() <= 1e-5 * np.abs(dE).max()
    Phi = rec.Phi(S)
    fd_Phi = (Phi[2:] - Phi[:-2]) / (2 * dt)
    Phi_t = rec.Phi_t(S)[1:-1]
    assert np.abs(fd_Phi - Phi_t).max() <= 1e-5 * np.abs(Phi_t).max()
    rot = 0.5 * PAPER.mu_phys * (rec.Phi_t(S) ** 2) @ plant.grid.w
    assert np.allclose(rec.energy(S)["rotary_kinetic"], rot, rtol=1e-13)


# --- units and interfaces ---------------------------------------------------------------------
def test_physical_units():
    # Independent truth: the scale factors of docs/theory/blade_model.md §7 from Table I directly.
    blade = PAPER
    plant, rec, (w, _v, _u, _d0), S0 = setup(blade, 16, order=0)
    p = blade.params
    EI_L = p.E * p.I / p.L
    sc = PhysicalScales.from_blade(blade)
    assert sc.moment_Nm == pytest.approx(2.7752e7) and sc.energy_J == pytest.approx(2.7752e7)
    assert sc.time_s == pytest.approx(1 / 2959.71, rel=1e-6)
    Ug = np.array([0.2, -0.1])
    traj = np.stack([S0, 0.5 * S0])
    out = rec.physical(np.array([0.0, 1.0]), traj, Ug)
    assert np.allclose(out["t_s"], [0.0, 1 / blade.omega0])
    assert np.allclose(out["x_m"], p.L * plant.grid.x)
    assert np.allclose(out["tip_displacement_m"], p.L * w(0.0) * np.array([1, 0.5]))
    assert np.allclose(out["root_moment_Nm"], EI_L * rec.root_moment(traj))
    assert np.allclose(out["delta_omega_rad_s"], blade.omega0 * rec.delta_omega(traj))
    assert np.allclose(out["delta_T_K"], rec.delta_T(traj))
    # tau_m = U_beam/2 - c omega_d (E7), U_beam = J U_g
    tau = 0.5 * blade.J_nd * Ug - blade.c_nd * blade.scenario.omega_d
    assert np.allclose(out["disk_torque_Nm"], EI_L * tau)
    assert np.allclose(out["energy_model_J"], EI_L * rec.energy(traj, U=Ug)["model"])
    spun = Blade().with_(omega_d=0.3)
    rec2 = Reconstruction(spun, SemiDiscretePlant(spun.mixed_system(), plant.grid))
    assert rec2.disk_torque(1.0) == pytest.approx(0.5 * spun.J_nd - 0.3 * spun.c_nd)


def test_series_for_results_dataset():
    # Interface check (no numerical truth): the {name: (dims, values, attrs)} layout that
    # thermobeam.runs.results puts into its xarray Dataset.
    plant, rec, _, S0 = setup(PAPER, 12, order=0)
    traj = np.stack([S0, S0])
    U = np.zeros(2)
    out = rec.series(traj, traj @ plant.A.T, U)
    for name in ("energy", "E_bending", "E_shear", "E_kinetic", "E_disk", "tip_displacement",
                 "U_beam", "disk_torque", "root_moment"):
        dims, values, _attrs = out[name]
        assert dims == ("t",) and values.shape == (2,), name
    dims, values, _ = out["varpi"]
    assert dims == ("t", "x") and values.shape == (2, plant.grid.n_nodes)
    assert np.allclose(out["energy"][1], rec.energy(traj)["model"])


def test_reconstruction_rejects_foreign_plant():
    # A plant built from another blade (different r0) must not be reconstructed silently.
    plant = SemiDiscretePlant(OFF.mixed_system(), make_grid("chebyshev", 8))
    with pytest.raises(ParameterError):
        Reconstruction(PAPER, plant)
    with pytest.raises(ParameterError):
        Reconstruction(PAPER, SemiDiscretePlant(PAPER.mixed_system(), make_grid("chebyshev", 8))
                       ).apply("nope", np.zeros(3 * 8 + 3))
