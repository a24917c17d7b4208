"""Observer kernels (O1)–(O6) (docs/theory/observer.md §3), gains (Gamz)–(Gamxi) and the target
error system (tgY)–(tgalbtb) with Appendix G.

Independent truths used here (none is the solver's own discretisation):

* the **definition** of (O1)–(O5): derivatives of the returned callables by 6th-order central
  differences, Volterra integrals by 40-point Gauss–Legendre, at random points of D
  (:func:`thermobeam.examples.observer_checks.kernel_residual`);
* a **hand closed form** (c1 = f11 = f12 = f22 = 0: phi = 0, psi = q0 M(1) e^{a(x-y)});
* **exact Picard iteration in numpy polynomials** (Appendix D's successive approximations,
  polynomial data, no grid, no interpolation) for a case with every coupling term;
* an independent second-order solver (``python scripts/independent_observer.py``):
  Gamma^z = 6.905808, Gamma^eta(0) = 0.612195, Gamma^xi(1) = 6.205463 (printed diagonal:
  7.038614, 0.499805, 6.431693); Gamma^eta(0) and L_d = [(5 + pi - 6/pi)/2, (5 - pi + 6/pi)/2]
  = [3.1159, 1.8841] also in closed form (docs/theory/observer.md §5);
* the **error system of the library's observer** (ObserverDynamics.A_o, whose agreement with
  (erz)–(erd) is tests/test_observer_dynamics.py): transformed by phi, psi, M (the inverse by a
  triangular solve on the grid), it must satisfy the target equations;
* the target cascade's spectrum {c0 - L_z} ∪ eig(A - L_x C) ∪ eig(A_d - L_d q) ∪ heat modes.
"""

from __future__ import annotations

import numpy as np
import pytest

from thermobeam import ParameterError, ThermobeamError, propagate
from thermobeam.design.kernels.observer import (
    ObserverKernelConvergenceError,
    design_observer,
    observer_gains,
    observer_target,
    place_L_d,
    place_L_x,
    solve_observer_kernels,
)
from thermobeam.examples import generic_test_plant
from thermobeam.examples.observer_checks import TargetCheck, compatible_state, kernel_residual
from thermobeam.model.blade import Blade
from thermobeam.model.system import MixedSystem

L_Z_TEST = 2.0  # the reference value of docs/theory/numerical_methods.md §5


@pytest.fixture(scope="module")
def plant_sys():
    return generic_test_plant()


@pytest.fixture(scope="module")
def blade_sys():
    return Blade().mixed_system()


def test_residual_converges_exponentially_test_plant(plant_sys):
    """Definition-based residual of (O1)–(O5), generic plant (eps1 != eps2, cz != 0): falls
    geometrically in nx (spectral: analytic data) down to the finite-difference floor."""
    res = {nx: kernel_residual(plant_sys, solve_observer_kernels(plant_sys, L_Z_TEST, nx), L_Z_TEST)
           for nx in (4, 6, 8, 16)}
    worst = {nx: max(r.values()) for nx, r in res.items()}
    assert worst[4] > 1e-5                        # the coarse grid is visibly inexact ...
    assert worst[6] < worst[4] / 20 and worst[8] < worst[6] / 20   # ... geometric decay ...
    assert worst[16] < 1e-10                      # ... to the FD floor (about 1e-12)
    assert max(res[16]["O2"], res[16]["O4"], res[16]["O5"]) < 1e-12


def test_residual_converges_blade(blade_sys):
    """The paper's blade (f21 up to 540, q1 = 17): same definition-based residual."""
    L_z = blade_sys.c0 + 5.0
    worst = {nx: max(kernel_residual(blade_sys, solve_observer_kernels(blade_sys, L_z, nx),
                                     L_z).values()) for nx in (6, 10, 16)}
    assert worst[6] > 1e-6
    assert worst[10] < worst[6] / 100
    assert worst[16] < 1e-9


def test_printed_diagonal_violates_corrected_O2(plant_sys):
    """The printed (phib) phi(x, x) = eps1 c1/(eps1 + eps2) misses the corrected (O2) by
    |eps2 - eps1| c1/(eps1 + eps2) (0.22 c1 here); the gains move to the printed-diagonal values
    of scripts/independent_observer.py."""
    k = solve_observer_kernels(plant_sys, L_Z_TEST, 12, _diagonal="printed")
    r = kernel_residual(plant_sys, k, L_Z_TEST)
    assert r["O2"] * max(1.0, *k.max_abs.values()) > 0.15
    g = observer_gains(plant_sys, k, *_place(plant_sys))
    assert g.Gamma_z == pytest.approx(7.0386, abs=1e-3)
    assert float(g.Gamma_eta(0.0)) == pytest.approx(0.4998, abs=1e-3)
    assert float(g.Gamma_xi(1.0)) == pytest.approx(6.4317, abs=1e-3)


def _place(sy):
    return place_L_x(sy, -3.0 - np.arange(sy.n)), place_L_d(sy, -2.0 - np.arange(sy.m))


def test_gains_test_plant_match_independent_solver(plant_sys):
    """scripts/independent_observer.py: Gamma^z = 6.9058, Gamma^eta(0) = 0.6122,
    Gamma^xi(1) = 6.2055 (L_z = 2);
    Gamma^eta(0) = r' eps2 c1(0)/(eps1 + eps2) + g1(0) exactly (O2 at the corner)."""
    k = solve_observer_kernels(plant_sys, L_Z_TEST, 16)
    assert k.converged and k.iterations < 60 and k.change < 1e-13
    g = observer_gains(plant_sys, k, *_place(plant_sys))
    assert g.Gamma_z == pytest.approx(6.9058, abs=5e-4)
    assert float(g.Gamma_eta(0.0)) == pytest.approx(0.6122, abs=5e-4)
    assert float(g.Gamma_xi(1.0)) == pytest.approx(6.2055, abs=5e-4)
    e1, e2 = plant_sys.eps1, plant_sys.eps2
    assert float(g.Gamma_eta(0.0)) == pytest.approx(e1 / (e1 + e2) * 0.8 + 0.3, abs=1e-13)
    # direct solve = successive approximations (same discrete fixed point)
    kd = solve_observer_kernels(plant_sys, L_Z_TEST, 16, method="direct")
    assert np.abs(kd.psi_nodes - k.psi_nodes).max() < 1e-12
    assert np.abs(kd.phi_nodes - k.phi_nodes).max() < 1e-12


@pytest.mark.parametrize("which", ["test plant", "blade"])
def test_the_map_applied_by_its_factors_is_the_formed_map(which, plant_sys):
    # The successive approximations apply U -> G U + b by its factors; the direct solve forms
    # G.  Truth: the formed G, whose blocks are the products the factors' sweep takes in
    # another order, on random U (the kernels' agreement of the two methods is tested above).
    from thermobeam.design.kernels.observer import _fixed_point_map, _TriangleGrid

    sy = plant_sys if which == "test plant" else Blade().mixed_system()
    T = _fixed_point_map(sy, sy.c0 + 2.0, _TriangleGrid(12, 20), "corrected")
    G = T.dense()
    P, m = T.P, T.b.size - 2 * T.P
    assert G.shape == (2 * P + m,) * 2 and m == 13
    assert np.array_equal(G[P:2 * P, 2 * P:], T.q0 * T.Eeta)  # M enters psi through (O4) only
    assert not G[2 * P:, :P - m].any() and not G[2 * P:, P:].any()  # M reads phi(1, .) only
    for seed in range(3):
        U = np.random.default_rng(seed).standard_normal(T.b.size)
        ref = G @ U + T.b
        assert np.abs(T(U) - ref).max() <= 1e-13 * np.abs(ref).max()


# --- closed forms ---------------------------------------------------------------------------------
def _small_system(**kw):
    base = dict(eps1=0.8, eps2=1.25, kappa0=1.0, q0=1.1, q1=0.9, c0=0.6, cz=0.4, A=[[0.0]],
                B=[[1.0]], C=[[1.0]], p2=[[0.0]], q=[[1.0]], Ad=[[0.0]])
    base.update(kw)
    return MixedSystem(**base)


def test_hand_closed_form():
    """c1 = f11 = f12 = f22 = 0 (c2, f21 arbitrary): (O1)-(O2) give phi = 0, so psi is constant
    along x - y = const and (O4)-(O5) give M(y) = M1 e^{a(1-y)}, psi = q0 M1 e^{a(x-y)},
    a = eps2 (c0 + cz q0), M1 = eps2 (L_z/q0 + cz)."""
    sy = _small_system(c2=lambda x: -0.6 + 0.5 * np.sin(2 * x), f21=lambda x, y: 0.7 + x * y,
                       g1=0.2, g2=lambda x: 0.1 * x)
    L_z = 1.7
    k = solve_observer_kernels(sy, L_z, 10)
    a, M1 = sy.eps2 * (sy.c0 + sy.cz * sy.q0), sy.eps2 * (L_z / sy.q0 + sy.cz)
    x = np.linspace(0, 1, 41)
    X, Y = np.meshgrid(x, x, indexing="ij")
    X, Y = X[Y <= X], Y[Y <= X]
    assert np.abs(k.phi(X, Y)).max() < 1e-13
    assert np.abs(k.psi(X, Y) - sy.q0 * M1 * np.exp(a * (X - Y))).max() < 1e-11
    assert np.abs(k.M(x) - M1 * np.exp(a * (1 - x))).max() < 1e-11
    g = observer_gains(sy, k, [[2.0]], [[1.0]])
    assert g.Gamma_z == pytest.approx(M1 * np.exp(a) / sy.eps2, rel=1e-12)
    assert np.abs(g.Gamma_xi(x) - (sy.q0 * M1 * np.exp(a * x) + 0.1 * x)).max() < 1e-11
    assert np.abs(g.Gamma_eta(x) - 0.2).max() < 1e-13


class _Poly:
    """Bivariate polynomials sum C[a, b] x^a y^b, total degree <= DEG, in exact monomial
    arithmetic up to rounding (truncation is harmless: the Picard terms fall like C^k/k!)."""

    DEG = 30

    @classmethod
    def zero(cls):
        return np.zeros((cls.DEG + 1, cls.DEG + 1))

    @classmethod
    def mask(cls, C):
        i, j = np.indices(C.shape[-2:])
        C[..., i + j > cls.DEG] = 0.0
        return C

    @classmethod
    def times_linear(cls, C, form):
        """C * (fx x + fy y + f0) (works on stacks C[..., a, b])."""
        fx, fy, f0 = form
        out = f0 * C
        out[..., 1:, :] += fx * C[..., :-1, :]
        out[..., :, 1:] += fy * C[..., :, :-1]
        return cls.mask(out)

    @classmethod
    def subst(cls, C, u, v):
        """C(u . (x, y, 1), v . (x, y, 1)) for affine forms u, v (double Horner scheme)."""
        D = cls.DEG
        Q = np.zeros((D + 1, D + 1, D + 1))   # Q[a] = sum_b C[a, b] V^b
        for b in range(D, -1, -1):
            Q = cls.times_linear(Q, v)
            Q[:, 0, 0] += C[:, b]
        out = cls.zero()
        for a in range(D, -1, -1):
            out = cls.times_linear(out, u) + Q[a]
        return out

    @classmethod
    def integral(cls, C, axis):
        """Antiderivative vanishing at 0 in variable ``axis``."""
        out = cls.zero()
        n = np.arange(1, cls.DEG + 1, dtype=float)
        if axis == 0:
            out[1:, :] = C[:-1, :] / n[:, None]
        else:
            out[:, 1:] = C[:, :-1] / n[None, :]
        return cls.mask(out)

    @classmethod
    def volterra(cls, F, G):
        """int_y^x f(x, z) g(z, y) dz; f(x, z) = sum F[a, b] x^a z^b, g(z, y) = sum G[c, d] z^c y^d:
        x^a y^d (x^n - y^n)/n with n = b + c + 1."""
        D = cls.DEG
        out = np.zeros((2 * D + 3, 2 * D + 3))
        for a, b in zip(*np.nonzero(F), strict=True):
            for c in range(D + 1):
                n = b + c + 1
                row = F[a, b] * G[c] / n
                out[a + n, : D + 1] += row
                out[a, n: n + D + 1] -= row
        return cls.mask(out[: D + 1, : D + 1].copy())

    @classmethod
    def evaluate(cls, C, x, y):
        return np.polynomial.polynomial.polyval2d(x, y, C)


def _poly(coeffs):
    C = _Poly.zero()
    for (a, b), v in coeffs.items():
        C[a, b] = v
    return C


def test_exact_picard_polynomials():
    """Polynomial data with every coupling of (O1)–(O5) (c1, c2, f11, f12, f21, f22, cz != 0,
    eps1 != eps2) and c0 = -cz q0 (then M is a polynomial): successive approximations carried
    out exactly on bivariate polynomials (no grid) agree with the spectral solution to 1e-12."""
    e1, e2, q0, q1, cz, L_z = 0.8, 1.25, 1.0, 0.9, 0.5, 1.0
    c0 = -cz * q0
    sy = _small_system(eps1=e1, eps2=e2, q0=q0, q1=q1, cz=cz, c0=c0,
                       c1=lambda x: 0.8 + 0.4 * x, c2=lambda x: -0.6 + 0.5 * x,
                       f11=0.3, f12=lambda x, y: 0.4 * (x - y) + 0.1,
                       f21=lambda x, y: -0.3 + 0.2 * x * y, f22=lambda x, y: 0.25 - 0.1 * (x - y))
    P = _Poly
    c1 = _poly({(0, 0): 0.8, (1, 0): 0.4})   # c2 = -0.6 + 0.5 x enters as times_linear below
    f11, f12 = _poly({(0, 0): 0.3}), _poly({(0, 0): 0.1, (1, 0): 0.4, (0, 1): -0.4})
    f21, f22 = _poly({(0, 0): -0.3, (1, 1): 0.2}), _poly({(0, 0): 0.25, (1, 0): -0.1, (0, 1): 0.1})
    rp = e1 / e2
    M1 = e2 * (L_z / q0 + cz)
    x0_form = (rp / (1 + rp), 1 / (1 + rp), 0.0)   # x0 = (r' x + y)/(1 + r')
    ell_form = (1 / (1 + rp), -1 / (1 + rp), 0.0)   # x - x0
    diag = P.subst(c1, x0_form, (0, 0, 0)) * e2 / (e1 + e2)
    phi, psi = np.zeros_like(c1), np.zeros_like(c1)
    for it in range(80):  # noqa: B007 (the sweep count, asserted below)
        F_phi = (f12 + P.times_linear(psi, (0.4, 0, 0.8)) + P.volterra(f12, psi)
                 + P.volterra(f11, phi))
        Ft = P.subst(F_phi, (1, 1, 0), (1, -rp, 0))          # F(x0 + tau, x0 - r' tau)
        phi_new = diag + P.subst(P.integral(Ft, 1), x0_form, ell_form)
        F_psi = (-f22 - P.times_linear(phi_new, (0.5, 0, -0.6)) - P.volterra(f22, psi)
                 - P.volterra(f21, phi_new))
        K = P.integral(P.subst(F_psi, (0, 1, 0), (-1, 1, 0)), 1)   # in (c, s): F(s, s - c)
        phi1 = P.subst(phi_new, (0, 0, 1), (1, 0, 0))        # phi(1, x) as a polynomial in x
        Phi1 = P.integral(phi1, 0)
        M = -e2 * cz * q1 * (P.subst(Phi1, (0, 0, 1), (0, 0, 0)) - Phi1)
        M[0, 0] += M1  # M(eta) = M1 - eps2 cz q1 int_eta^1 phi(1,.)
        psi1 = -q1 * phi1 + q0 * M
        psi_new = (P.subst(psi1, (-1, 1, 1), (0, 0, 0))
                   - (P.subst(K, (1, -1, 0), (0, 0, 1)) - P.subst(K, (1, -1, 0), (1, 0, 0))))
        change = max(np.abs(phi_new - phi).max(), np.abs(psi_new - psi).max())
        phi, psi = phi_new, psi_new
        if change < 1e-14:
            break
    assert change < 1e-14 and it < 50
    k = solve_observer_kernels(sy, L_z, 16)
    rng = np.random.default_rng(3)
    xs = rng.uniform(0, 1, 300)
    ys = rng.uniform(0, 1, 300) * xs
    assert np.abs(k.phi(xs, ys) - P.evaluate(phi, xs, ys)).max() < 1e-12
    assert np.abs(k.psi(xs, ys) - P.evaluate(psi, xs, ys)).max() < 1e-12
    assert np.abs(k.M(xs) - P.evaluate(M, xs, 0 * xs)).max() < 1e-12


# --- the target error system (TargetCheck, compatible_state: thermobeam.examples) -----------------
@pytest.fixture(scope="module")
def test_plant_design(plant_sys):
    design = design_observer(plant_sys, L_z=L_Z_TEST, nx=20, L_x_poles=(-3.0, -4.0))
    return design.kernels, design.gains, observer_target(plant_sys, design.kernels)


def test_target_system_instantaneous(plant_sys, test_plant_design):
    """Generic plant, smooth compatible error state: the transformed error satisfies (tgal),
    (tgbt), (tgY) (corrected alpha~(1) coefficient L_z q1/q0, Appendix G's G1, G3, N1–N4, S11–S23)
    and (tgalbtb), with a residual falling exponentially in the simulation grid's nx; with the
    printed (tgY) coefficient L_z/q0 the Y~ residual stays O(0.1)."""
    kernels, gains, tg = test_plant_design
    X0, d0 = np.array([0.4, -0.2]), np.array([0.3, 0.1])
    res = {}
    for N in (8, 12, 20):
        chk = TargetCheck(plant_sys, kernels, gains, tg, N)
        S0 = compatible_state(plant_sys, gains, chk, X0, d0)
        res[N] = chk.residuals(S0)
        printed = chk.residuals(S0, alpha1=L_Z_TEST / plant_sys.q0)["tgY"]
        assert printed > 0.02
    w = {N: max(r.values()) for N, r in res.items()}
    assert w[8] > 1e-8 and w[12] < w[8] / 1e3 and w[20] < 1e-12
    assert res[20]["alpha(0)"] == 0.0


def test_target_system_printed_diagonal_fails(plant_sys):
    """With the printed (phib) diagonal value the alpha~ equation (tgal) is missed by O(0.5)
    under refinement (docs/theory/observer.md §3); the beta~, Y~ equations still hold."""
    design = design_observer(plant_sys, L_z=L_Z_TEST, nx=16, _diagonal="printed",
                             L_x_poles=(-3.0, -4.0))
    kernels, gains = design.kernels, design.gains
    tg = observer_target(plant_sys, kernels)
    for N in (12, 20):
        chk = TargetCheck(plant_sys, kernels, gains, tg, N)
        r = chk.residuals(compatible_state(plant_sys, gains, chk, np.array([0.4, -0.2]),
                                           np.array([0.3, 0.1])))
        assert r["tgal"] > 0.1 and r["tgbt"] < 1e-8 and r["tgY"] < 1e-8


def test_error_trajectory_and_decay(plant_sys, test_plant_design):
    """Simulated observer error (expm of A_o): the transformed trajectory satisfies the target
    equations (residual falling with nx; the data are only first-order compatible, so the
    convergence in time is algebraic), the spectral abscissa of A_o equals
    max(c0 - L_z, eig(A - L_x C), eig(A_d - L_d q), -kappa0 pi^2) = c0 - L_z = -1.4, and the error
    decays at that rate."""
    kernels, gains, tg = test_plant_design
    sy = plant_sys
    X0, d0 = np.array([0.4, -0.2]), np.array([0.3, 0.1])
    worst = {}
    for N in (16, 32):
        chk = TargetCheck(sy, kernels, gains, tg, N)
        S0 = compatible_state(sy, gains, chk, X0, d0)
        tr = propagate(chk.obs.A_o, np.zeros((S0.size, 1)), S0, 20.0, 0.5)
        worst[N] = max(max(chk.residuals(tr.S[k]).values()) for k in (1, 2, 4))
        lam = np.linalg.eigvals(chk.obs.A_o)
        expected = max(sy.c0 - L_Z_TEST, *np.linalg.eigvals(sy.A - gains.L_x @ sy.C).real,
                       *np.linalg.eigvals(sy.Ad - gains.L_d @ sy.q).real, -sy.kappa0 * np.pi**2)
        assert lam.real.max() == pytest.approx(expected, abs=1e-6)
    assert worst[16] < 1e-3 and worst[32] < worst[16] / 5
    nrm = np.linalg.norm(tr.S, axis=1)
    late = tr.t >= 12.0
    rate = np.polyfit(tr.t[late], np.log(nrm[late]), 1)[0]
    assert rate == pytest.approx(sy.c0 - L_Z_TEST, rel=0.01)
    assert nrm[-1] < 1e-9 * nrm.max()


def test_blade_design_and_spectrum(blade_sys):
    """The blade with the documented defaults (L_z = c0 + 5, L_x pole -5, L_d poles {-2, -3}):
    L_d = [3.1159, 1.8841] = [(5 + pi - 6/pi)/2, (5 - pi + 6/pi)/2] (q = [1 1],
    A_d = [[0, pi], [-pi, 0]]; closed form in docs/theory/observer.md §5); the error
    operator's spectral abscissa is -2 = max eig(A_d - L_d q), and the target equations hold."""
    design = design_observer(blade_sys, nx=20)
    kernels, gains = design.kernels, design.gains
    L_d = [(5 + np.pi - 6 / np.pi) / 2, (5 - np.pi + 6 / np.pi) / 2]  # = [3.1159, 1.8841]
    assert np.allclose(gains.L_d.ravel(), L_d, atol=5e-5)
    # The ObserverDesign record: its gains are the ObserverGains', its rate the slowest target
    # max(c0 - L_z, L_x pole -5, L_d poles {-2, -3}) = -2 (L_z = c0 + 5), its grid nx.
    assert design.L_z == pytest.approx(blade_sys.c0 + 5.0) and design.nx == 20
    assert np.array_equal(design.L_d, gains.L_d) and np.array_equal(design.L_x, gains.L_x)
    assert design.Gamma_z == gains.Gamma_z == pytest.approx(kernels.M(0.0) / blade_sys.eps2)
    assert design.design_rate == pytest.approx(-2.0, abs=1e-9)
    assert np.allclose(np.linalg.eigvals(blade_sys.A - gains.L_x @ blade_sys.C), -5.0)
    tg = observer_target(blade_sys, kernels)
    chk = TargetCheck(blade_sys, kernels, gains, tg, 24)
    lam = np.linalg.eigvals(chk.obs.A_o)
    assert lam.real.max() == pytest.approx(-2.0, abs=1e-6)
    S0 = compatible_state(blade_sys, gains, chk, np.array([1e-5]), np.array([0.3, 0.1]))
    assert max(chk.residuals(S0).values()) < 1e-9


# --- bad input ------------------------------------------------------------------------------------
def test_L_z_must_exceed_c0(plant_sys):
    with pytest.raises(ParameterError, match="L_z"):
        solve_observer_kernels(plant_sys, plant_sys.c0)
    with pytest.raises(ParameterError, match="L_z"):
        design_observer(plant_sys, L_z=0.0)


def test_unobservable_and_assumption1():
    unobs = _small_system(A=[[0.0, 1.0], [0.0, 0.0]], B=[[0.0], [1.0]], C=[[0.0, 1.0]],
                          p2=[[0.0, 0.0]])
    with pytest.raises(ParameterError, match=r"\(A, C\)"):
        place_L_x(unobs, [-1.0, -2.0])
    unobs_d = _small_system(Ad=[[0.0, 1.0], [-1.0, 0.0]], q=[[0.0, 0.0]])
    with pytest.raises(ParameterError, match=r"\(Ad, q\)"):
        place_L_d(unobs_d, [-1.0, -2.0])
    unstable_d = _small_system(Ad=[[0.5, 0.0], [0.0, 0.0]], q=[[1.0, 1.0]])
    with pytest.raises(ParameterError, match="Ad"):
        place_L_d(unstable_d, [-1.0, -2.0])
    jordan = _small_system(Ad=[[0.0, 1.0], [0.0, 0.0]], q=[[1.0, 0.0]])
    with pytest.raises(ParameterError, match="diagonalisable"):
        design_observer(jordan)


def test_bad_poles_gains_and_convergence_error(plant_sys):
    with pytest.raises(ParameterError, match="L_x_poles"):
        place_L_x(plant_sys, [-1.0, -1.0])  # repeated pole with one output
    with pytest.raises(ParameterError, match="L_d_poles"):
        place_L_d(plant_sys, [-1.0])
    with pytest.raises(ParameterError, match="L_x_poles"):
        place_L_x(plant_sys, [1.0, -2.0])
    k = solve_observer_kernels(plant_sys, L_Z_TEST, 6)
    with pytest.raises(ParameterError, match="L_x"):
        observer_gains(plant_sys, k, [[0.0], [0.0]], place_L_d(plant_sys, [-2, -3]))
    with pytest.raises(ParameterError, match="kernels"):
        observer_gains(_small_system(eps1=0.9), k, [[1.0]], [[1.0]])
    with pytest.raises(ObserverKernelConvergenceError, match="did not converge") as exc:
        solve_observer_kernels(plant_sys, L_Z_TEST, 6, max_iter=3)
    assert isinstance(exc.value, ThermobeamError) and exc.value.iterations == 3
    with pytest.raises(ParameterError, match="phi"):
        k.phi(0.2, 0.5)  # outside D


def test_docstring_examples_run():
    """The module's docstring examples are machine-checked."""
    import doctest

    import thermobeam.design.kernels.observer as mod

    failed, attempted = doctest.testmod(mod, optionflags=doctest.ELLIPSIS)
    assert attempted > 0 and failed == 0


def test_the_observer_default_poles_are_the_scenarios(blade_sys, plant_sys):
    """One default for the X- and d-observer poles: design_observer without poles places them
    where a scenario's [design] defaults do (the paper preset; a general system's defaults)."""
    from thermobeam.runs.scenario import general_design, load_preset

    paper = load_preset("paper").design
    design = design_observer(blade_sys, nx=12)
    assert np.allclose(np.sort(np.linalg.eigvals(blade_sys.A - design.L_x @ blade_sys.C).real),
                       np.sort(paper.L_x_poles))
    general = general_design(plant_sys.n, plant_sys.m)
    design = design_observer(plant_sys, L_z=L_Z_TEST, nx=12)
    assert np.allclose(np.sort(np.linalg.eigvals(plant_sys.A - design.L_x @ plant_sys.C).real),
                       np.sort(general.L_x_poles))
    assert np.allclose(np.sort(np.linalg.eigvals(plant_sys.Ad - design.L_d @ plant_sys.q).real),
                       np.sort(general.L_d_poles))
