"""Output feedback without disturbance (d = 0): the WHOLE state (plant and observer error)
decays exponentially, on the generic test plant and on the paper's blade; design reuse.

Independent truths: the design targets (eig(A + B K) = K_poles, -c1bar, the heat eigenvalue
-kappa0 pi^2, c0 - L_z, eig(A - L_x C) = L_x_poles, eig(A_d - L_d q) = L_d_poles), so the loop's
spectral abscissa is max(K_poles) (state-feedback block) against max(L_d_poles, L_x_poles,
c0 - L_z) (observer error); the paper's error ODEs (erx), (erd) solved by expm; the
exosystem d' = A_d d (d(0) = 0 stays 0); the (S, S_hat) form of the loop (ObserverDynamics
.composite) for the spectrum; energy quadratic in the state (rate 2 lambda); independent
simulate_scenario calls for design reuse.

On rates: a non-normal system decays like |S(t)| ~ c t^k e^{alpha t} only asymptotically
(alpha = spectral abscissa), so the fit is taken over the second half and checked to approach
alpha on a later window, not to equal it everywhere.
"""

from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg

from plants import generic_output_feedback_scenario
from thermobeam import ParameterError, load_preset
from thermobeam.runs.metrics import fitted_rate
from thermobeam.runs.run import design_loop, simulate_scenario

PLANT = ("xi", "eta", "u", "z", "X")
ERRORS = ("xi_err", "eta_err", "u_err", "z_err", "X_err", "d_err")

K_POLES, C1BAR = (-1.0, -2.0), 3.0
L_X_POLES, L_D_POLES, L_Z_MARGIN = (-3.0, -4.0), (-2.0, -3.0), 3.0


def generic_scenario(t_final=24.0, dt_out=0.05, **initial):
    return generic_output_feedback_scenario(t_final, dt_out, **initial)


def sup_norm(ds, name):
    """max over x (and components) of |field|, per output time."""
    v = np.abs(ds[name].values)
    return v.reshape(v.shape[0], -1).max(axis=1)


def window_rate(t, y, a, b):
    k = (t >= a) & (t <= b)
    return float(np.polyfit(t[k], np.log(y[k]), 1)[0])


@pytest.fixture(scope="module")
def generic_run():
    sc = generic_scenario()
    design = design_loop(sc, "output-feedback")
    return sc, design, simulate_scenario(sc, "output-feedback", design=design)


def test_generic_plant_whole_state_decays(generic_run):
    """Truths: d' = A_d d with d(0) = 0; the design targets (slowest mode max(K_poles) = -1,
    observer error at max(L_d_poles, L_x_poles, c0 - L_z) = -2); decay approaching the
    spectral abscissa asymptotically."""
    sc, _, res = generic_run
    ds, t, sp = res.dataset, res.t, res.summary.design.spectrum
    sy = sc.general
    assert sy.eps1 != sy.eps2 and sy.n == 2 and sy.m == 2
    assert np.all(ds["d"].values == 0.0)  # the exosystem from d(0) = 0
    total = np.zeros(t.size)
    for name in PLANT + ERRORS:
        m = sup_norm(ds, name)
        assert m.max() > 0.1, name  # every component is excited
        assert m[-1] < 1e-7 * m.max(), (name, m[-1], m.max())
        total += m / m.max()
    lam = sp.rightmost_eigenvalue
    target = max(max(K_POLES), -C1BAR, -sy.kappa0 * np.pi**2)
    assert target == -1.0
    assert lam == pytest.approx(target, abs=1e-3)
    # Second half within 10 % of the spectral abscissa, the last sixth within 2 %.
    half = fitted_rate(t, total)
    late = window_rate(t, total, 20.0, 24.0)
    assert half == pytest.approx(lam, rel=0.10), half
    assert late == pytest.approx(lam, rel=0.02), late
    # The observer error decays at the observer's (faster) design rate -2.
    err = sum(sup_norm(ds, n) / sup_norm(ds, n).max() for n in ERRORS)
    obs_target = max(max(L_D_POLES), max(L_X_POLES), -L_Z_MARGIN)
    assert obs_target == -2.0
    assert sp.observer_design_rate == pytest.approx(obs_target, abs=1e-9)
    assert sp.observer_error_rightmost == pytest.approx(obs_target, abs=1e-3)
    assert fitted_rate(t, err) == pytest.approx(obs_target, rel=0.05)
    # ... while the plant state follows the slowest closed-loop mode.
    assert fitted_rate(t, sup_norm(ds, "X")) == pytest.approx(lam, rel=0.05)


def test_generic_plant_X_and_d_errors_follow_erx_erd(generic_run):
    """Truth: the paper's error ODEs (erx) X~' = (A - L_x C) X~ and
    (erd) d~' = (A_d - L_d q) d~ - L_d p2 X~ (u~(0) = q d~ + p2 X~), solved by expm, with the
    gains' spectra checked against the requested poles."""
    sc, _, res = generic_run
    sy, obs = sc.general, res.summary.design.observer
    Lx = np.array(obs.L_x).reshape(-1, 1)
    Ld = np.array(obs.L_d).reshape(-1, 1)
    Ax, Ad = sy.A - Lx @ sy.C, sy.Ad - Ld @ sy.q
    assert np.sort(np.linalg.eigvals(Ax).real) == pytest.approx(sorted(L_X_POLES), abs=1e-9)
    assert np.sort(np.linalg.eigvals(Ad).real) == pytest.approx(sorted(L_D_POLES), abs=1e-9)
    M = np.block([[Ax, np.zeros((2, 2))], [-Ld @ sy.p2, Ad]])
    ds = res.dataset
    e0 = np.r_[sc.initial.X_hat_offset, sc.initial.d_hat_offset]
    got = np.hstack([ds["X_err"].values, ds["d_err"].values])
    P = scipy.linalg.expm(M * sc.simulation.dt_out)
    want = [e0]
    for _ in res.t[1:]:
        want.append(P @ want[-1])
    want = np.array(want)
    assert np.abs(got - want).max() < 1e-10 * np.abs(want).max()
    assert np.abs(want[-1]).max() < 1e-15  # and it does decay (e^{-2 t} at t = 24)


def test_generic_plant_spectrum_of_the_composite(generic_run):
    """Truth: the (S, S_hat) form of the loop (ObserverDynamics.composite with u = F S_hat),
    well conditioned on this small plant, and the design targets -1 (state feedback) and -2
    (observer); the composite's spectral abscissa is the larger of the two."""
    _, design, res = generic_run
    sp = res.summary.design.spectrum
    A_c, B_c = design.observer_dynamics.composite()
    size = design.size
    op = A_c + B_c @ np.hstack([np.zeros((1, size)), design.controller.F])
    d = design.plant.layout.d
    keep = np.r_[0:d.start, size + np.arange(size)]  # the plant's d (imaginary axis) off
    lam = np.linalg.eigvals(op[np.ix_(keep, keep)]).real.max()
    assert lam < 0
    block, obs = sp.state_feedback_rightmost, sp.observer_error_rightmost
    assert block == pytest.approx(max(max(K_POLES), -C1BAR), abs=1e-3)
    assert obs == pytest.approx(max(max(L_D_POLES), max(L_X_POLES), -L_Z_MARGIN), abs=1e-3)
    assert lam == pytest.approx(max(block, obs), abs=1e-6)
    assert sp.rightmost_eigenvalue == pytest.approx(max(block, obs), abs=1e-12)
    assert sp.rightmost_eigenvalue == pytest.approx(lam, abs=1e-6)
    assert np.allclose(design.composite_operator(), op)


@pytest.fixture(scope="module")
def blade_run():
    sc = load_preset("paper").with_overrides({"initial": {"d0": (0.0, 0.0)}})
    return sc, simulate_scenario(sc, "output-feedback", t_final=40.0, dt_out=0.05)


def test_blade_output_feedback_without_disturbance_decays(blade_run):
    """Truths: d' = A_d d with d(0) = 0; the design targets (K at -1, c1bar = 10: rate -1;
    observer at -2); energy quadratic in the state (its rate is twice the state's)."""
    sc, res = blade_run
    ds, t = res.dataset, res.t
    sp, metrics = res.summary.design.spectrum, res.summary.metrics
    assert np.all(ds["d"].values == 0.0)
    E = ds["energy"].values
    assert E[-1] < 1e-8 * E[0] and E[-1] < 1e-12 * E.max()
    # Errata C15: the energy does not "decay fast" from t = 0: with the printed data it first
    # grows by ~1e9 (peak |X| ~ 1e5 X(0)) before it decays.
    assert E.max() > 1e8 * E[0]
    U = np.abs(ds["U"].values)
    assert U[-1] < 1e-8 * U.max()
    total = np.zeros(t.size)
    for name in PLANT:
        m = sup_norm(ds, name)
        assert m[-1] < 1e-8 * m.max(), (name, m[-1], m.max())
        total += m / m.max()
    err = np.zeros(t.size)
    for name in ERRORS:
        m = sup_norm(ds, name)
        assert m[-1] < 1e-12 * m.max(), (name, m[-1], m.max())
        err += m / m.max()
    target = max(max(sc.design.K_poles), -sc.design.c1bar)
    obs_target = max(max(sc.design.L_d_poles), max(sc.design.L_x_poles),
                     -sc.design.L_z_margin)
    assert (target, obs_target) == (-1.0, -2.0)
    lam = sp.rightmost_eigenvalue
    assert lam == pytest.approx(target, rel=0.01)
    assert max(sp.state_feedback_rightmost, sp.observer_error_rightmost) == lam
    assert sp.observer_error_rightmost == pytest.approx(obs_target, rel=0.01)
    # Rates past the (large, non-normal) transient: peak |X| is ~1e5 times X(0).
    assert fitted_rate(t, total) == pytest.approx(lam, rel=0.05)
    assert window_rate(t, total, 30.0, 40.0) == pytest.approx(lam, rel=0.02)
    assert metrics.X_rate_fit == pytest.approx(lam, rel=0.05)
    assert metrics.physical.energy_rate_fit == pytest.approx(2 * lam, rel=0.05)
    assert fitted_rate(t, err) == pytest.approx(obs_target, rel=0.05)


def test_design_reuse_matches_independent_runs():
    """Truth: two independent simulate_scenario calls (each designing its own loop)."""
    sc_a = generic_scenario(t_final=4.0, dt_out=0.05)
    sc_b = generic_scenario(t_final=4.0, dt_out=0.05, X0=(-0.3, 0.8), z0=-0.5,
                            xi0="cos(pi*x)", eta0="x*(1-x)", X_hat_offset=(-0.2, 0.1),
                            d_hat_offset=(0.0, 0.4), xi_hat_offset="0.5*x")
    design = design_loop(sc_a, "output-feedback")
    reused = [simulate_scenario(sc, "output-feedback", design=design) for sc in (sc_a, sc_b)]
    fresh = [simulate_scenario(sc, "output-feedback") for sc in (sc_a, sc_b)]
    for r, f in zip(reused, fresh, strict=True):
        scale = np.abs(f.trajectory.S).max()
        assert np.abs(r.trajectory.S - f.trajectory.S).max() < 1e-10 * scale
        assert np.abs(r.trajectory.U - f.trajectory.U).max() < 1e-10 * np.abs(f.trajectory.U).max()
        for name in ("xi_err", "X_err", "d_err", "u_hat"):
            a, b = r.dataset[name].values, f.dataset[name].values
            assert np.abs(a - b).max() < 1e-10 * np.abs(b).max(), name
    # The two initial data give different runs (the comparison is not vacuous) ...
    assert np.abs(reused[0].trajectory.S - reused[1].trajectory.S).max() > 0.1
    # ... and using the design does not change it.
    again = simulate_scenario(sc_a, "output-feedback", design=design)
    assert np.array_equal(again.trajectory.S, reused[0].trajectory.S)


def test_design_for_another_loop_is_rejected():
    """Truth: the documented contract (a LoopDesign is for one loop and one grid)."""
    sc = generic_scenario(t_final=1.0, dt_out=0.05)
    sf = design_loop(sc, "state-feedback")
    with pytest.raises(ParameterError, match="design"):
        simulate_scenario(sc, "output-feedback", design=sf)
    with pytest.raises(ParameterError, match="design"):
        simulate_scenario(sc, "open", design=sf)
    with pytest.raises(ParameterError, match="nx"):
        simulate_scenario(sc, "state-feedback", design=sf, nx=32)
    # the right loop is accepted
    res = simulate_scenario(replace(sc, simulation=replace(sc.simulation, nx=32)),
                            "state-feedback", design=sf)
    assert res.plant.grid.N == 24


def test_generic_plant_with_disturbance_X_to_zero_rest_bounded(generic_run):
    """Theorem 3 with d != 0 on the generic plant (eps1 != eps2, n = m = 2). Truths: the
    exosystem d(t) = e^{A_d t} d(0) (bounded, not decaying, since eig(A_d) = +-i pi) and the
    design's spectral abscissa: X, the observer error and the transient part decay, the rest
    stays bounded by the disturbance."""
    sc, design, _ = generic_run
    sc = replace(sc, initial=replace(sc.initial, d0=(1.0, -0.5)))
    res = simulate_scenario(sc, "output-feedback", design=design)
    ds, t = res.dataset, res.t
    d_exact = np.array([scipy.linalg.expm(sc.general.Ad * tk) @ np.array([1.0, -0.5])
                        for tk in t[::40]])
    assert ds["d"].values[::40] == pytest.approx(d_exact, abs=1e-10)
    X = sup_norm(ds, "X")
    assert X.max() > 0.5
    assert X[t >= 20].max() < 1e-6 * X.max()  # X -> 0 despite the persistent d
    late = t >= 12
    assert window_rate(t[late], X[late], 12, 24) < -0.8  # at about the design rate -1
    for name in ("xi", "eta", "u", "z"):
        m = sup_norm(ds, name)
        assert m[late].max() > 1e-4  # forced by d: not decaying to zero...
        # ...but bounded: not growing over the last half (forced, periodic with d).
        assert m[t >= 18].max() < 1.5 * m[(t >= 12) & (t < 18)].max()
    err = sup_norm(ds, "xi_err")
    assert err[-1] < 1e-7 * err.max()
