"""The margins of a digital controller (thermobeam.digital.atlas).

Independent truths: the stable-range search against stability tests with known boundaries;
the late-growth measure against exponential energies (closed form); the stationary noise
response (discrete Lyapunov equation) against the empirical variance of a simulated noisy run;
a margin found by eigenvalues against time simulations on a finer plant either side of it.
"""

from __future__ import annotations

import numpy as np
import pytest

from thermobeam.digital import atlas as da
from thermobeam.digital import lqg as dg
from thermobeam.digital import robust as rb
from thermobeam.errors import ParameterError
from thermobeam.robustness.implemented import full_model
from thermobeam.runs.scenario import load_preset


@pytest.mark.parametrize("lo, hi", [(0.93, 1.04), (0.8, 1.25), (0.999, 1.2)])
def test_stable_range_finds_known_boundaries(lo, hi):
    r = da.stable_range("E", lambda f: lo <= f <= hi, 1.0, (0.8, 1.25))
    span_lo, span_hi = 0.2, 0.25
    assert r.lower_bounded == (lo > 0.8) and r.upper_bounded == (hi < 1.25)
    # the bracket: TOL of the deviation, at least TOL_FLOOR of the span
    if r.lower_bounded:
        assert lo <= r.lower <= lo + max(da.TOL * (1 - lo), da.TOL_FLOOR * span_lo)
    else:
        assert r.lower == 0.8
    if r.upper_bounded:
        assert hi - max(da.TOL * (hi - 1), da.TOL_FLOOR * span_hi) <= r.upper <= hi
    else:
        assert r.upper == 1.25


def test_the_first_boundary_from_nominal_is_the_one_reported():
    # unstable on (1.05, 1.1) only: the range ends at 1.05, not at the search limit
    r = da.stable_range("G", lambda f: not 1.05 < f < 1.1, 1.0, (0.8, 1.25))
    assert r.upper_bounded and r.upper == pytest.approx(1.05, abs=da.TOL * 0.05)


def test_a_narrow_unstable_window_near_nominal_is_found():
    # a window 0.005 wide, 1.5 % above nominal (the width of those the robust design had):
    # the range must end there, not at the search limit
    r = da.stable_range("G", lambda f: not 1.015 < f < 1.02, 1.0, (0.8, 1.25))
    assert r.upper_bounded and r.upper == pytest.approx(1.015, abs=da.TOL * 0.015)


def test_late_growth_of_exponential_energies():
    t = np.linspace(0.0, 100.0, 1001)
    for rate in (-0.01, 0.02):
        E = np.exp(2 * rate * t) * (1.0 + 0.1 * np.cos(5 * t) ** 2)
        run = dg.Transient(t, np.zeros_like(t), np.zeros((t.size, 1)), np.zeros_like(t),
                           np.zeros_like(t), E)
        # peaks one tenth of the run apart: exp(2 rate * 10) up to the oscillation's phase
        assert da.late_growth(run) == pytest.approx(np.exp(2 * rate * 10.0), rel=0.02)


def test_timing_values_fall_on_the_substep_grid():
    h, du = 0.1, 0.05
    e = da._on_grid("input_delay", 0.0123, h, du)
    assert abs(e * da.SUBSTEPS / h - round(e * da.SUBSTEPS / h)) < 1e-12
    # a clock factor scales the delays with the period: they stay on the sub-step grid
    assert da._on_grid("clock", 1.0371, h, du) == 1.0371


@pytest.fixture(scope="module")
def lqg():
    sc = load_preset("real-blade")
    _, c0 = rb._start(sc, rb.RobustSettings(nx=24))   # nx 16 is too coarse: unstable there
    return sc, c0


def test_noise_response_matches_a_simulated_run(lqg):
    sc, c0 = lqg
    n = da.noise_response(c0, sc, 24, steps=6000)
    assert n.tip_rms_simulated_m == pytest.approx(n.tip_rms_m, rel=0.15)
    assert n.torque_rms_Nm > 0 and n.moment_rms_Nm > 0


def test_a_parameter_margin_is_confirmed_by_simulation_on_a_finer_plant(lqg):
    sc, c0 = lqg
    r = da.stable_range("rho", lambda f: rb.rates_on(
        c0, sc, (rb.Perturbation(rho=f),), 24).rates[0] < 0, 1.0, (0.8, 1.25))
    assert r.lower_bounded or r.upper_bounded
    checks = da.cross_check(c0, sc, r, 32)
    assert checks and all(c.agrees for c in checks), checks


# --- the bound for every controller under saturation ------------------------------------------

def test_recoverable_bound_of_a_scalar_unstable_mode_is_the_closed_form():
    # x' = sigma x + b u, |u| <= u_max: the best input -u_max holds x = b u_max / sigma, so
    # x(t) = (x0 - b u_max / sigma) e^(sigma t) + b u_max / sigma (closed form)
    sigma, b, u_max = 0.3, 2.0, 0.5
    s, lam = da.recoverable_bound(np.array([[sigma]]), np.array([[b]]), [u_max], np.ones(1))
    assert s == pytest.approx(b * u_max / sigma, rel=1e-12) and lam == pytest.approx(sigma)
    t = 20.0
    for factor, grows in ((0.99, False), (1.01, True)):
        x0 = factor * s
        x = (x0 - b * u_max / sigma) * np.exp(sigma * t) + b * u_max / sigma
        assert (x > x0) == grows


@pytest.mark.parametrize("A, B, u_max, x, key", [
    (np.eye(2)[:1], np.ones((1, 1)), [1.0], [1.0], "'A'"),
    (np.eye(2), np.ones((3, 1)), [1.0], [1.0, 0.0], "'B'"),
    (np.eye(2), np.ones((2, 1)), [0.0], [1.0, 0.0], "'u_max'"),
    (np.eye(2), np.ones((2, 1)), [1.0, 2.0], [1.0, 0.0], "'u_max'"),
    (np.eye(2), np.ones((2, 1)), [1.0], [1.0, np.nan], "'x'")])
def test_recoverable_bound_refuses_bad_input_naming_it(A, B, u_max, x, key):
    with pytest.raises(ParameterError, match=key):
        da.recoverable_bound(A, B, u_max, x)


def test_recoverable_bound_of_an_oscillating_unstable_mode():
    # x'' rotating at omega and growing at sigma, the input on the second state: in polar
    # coordinates r' = sigma r + u sin(theta) >= sigma r - u_max, so the bound is u_max / sigma
    # for a unit initial radius (closed form); bang-bang from just above it still grows
    sigma, omega, u_max = 0.2, 3.0, 0.4
    A = np.array([[sigma, -omega], [omega, sigma]])
    B = np.array([[0.0], [1.0]])
    s, lam = da.recoverable_bound(A, B, [u_max], np.array([1.0, 0.0]))
    assert s == pytest.approx(u_max / sigma, rel=1e-12)
    assert lam.real == pytest.approx(sigma) and abs(lam.imag) == pytest.approx(omega)
    x, dt = np.array([1.01 * s, 0.0]), 1e-3
    for _ in range(int(30.0 / dt)):
        x = x + dt * (A @ x + B[:, 0] * (-u_max * np.sign(x[1])))
    assert np.hypot(*x) > 10 * s


def test_recoverable_bound_of_the_real_blade_converges_in_the_grid():
    sc = load_preset("real-blade")
    units = dg._units(sc)
    lim = np.array(da.ACTUATOR_LIMITS_NM) / np.array([units["torque"], units["moment"]])
    out = []
    for nx in (24, 32):
        cp = dg.continuous_plant(full_model(sc), nx, inputs="disk-torque+root-moment")
        out.append(da.recoverable_bound(cp.A, cp.B, lim, dg.low_mode_state(cp, tip=1.0)))
    (s24, l24), (s32, l32) = out
    assert 0 < s32 < 1e-3             # a 1 mm tip vibration is beyond every controller
    assert s24 == pytest.approx(s32, rel=1e-3) and l24 == pytest.approx(l32, rel=1e-6)


def test_a_cross_check_beyond_a_narrow_unstable_window_simulates_inside_it():
    # The stored design is unstable for G in about (0.906, 0.924) and stable again below: the
    # run at 1.25x the deviation (G 0.905) decays, so the check simulates inside the window,
    # where the eigenvalues and the simulation must both say the loop grows
    sc = load_preset("real-blade")
    ctrl = rb.load_design(sc).controller
    rate = da.rate_function(ctrl, sc, "G", 32)[0]
    lower = 0.924
    assert rate(lower + 0.001) < 0 < rate(lower - 0.002) and rate(1 - 1.25 * (1 - lower)) < 0
    (c,) = da.cross_check(ctrl, sc, da.StableRange("G", 1.0, lower, 1.25, True, False), 32)
    assert c.outside_factor < 1.25 and c.rate_outside > 0 and c.rate_inside < 0
    assert c.agrees, c
