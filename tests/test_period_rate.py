"""The rate of a sampled loop for small periods (thermobeam.robustness.loops.LinearLoop.rate).

With the command and/or the measurements held over a period h the loop maps
z(t_k + h) = Phi_h z(t_k), Phi_h = I + h W_h, and its rate is log(rho(Phi_h)) / h; the library
takes it from the eigenvalues of W_h = phi1(h M) (M + G W), formed without Phi_h - I.
Independent truths:

* closed forms, evaluated in extended precision (``decimal``, 60 digits): the scalar loop
  x' = a x + b U, U = -k x(t_k), maps x by e^{a h} - (b k / a)(e^{a h} - 1); the same plant
  with an observer and both signals held maps z = (x, e) by e^{M h} + (int_0^h e^{M s} ds) G W,
  its matrices written here from the equations (e' = (a - L) e - L x + L x(t_k),
  U = -k (x + e)(t_k)) and the exponentials summed as Taylor series; the double integrator
  x'' = U, U = -k1 x - k2 x' (held) maps (x, x') by [[1 - k1 h^2/2, h - k2 h^2/2],
  [-k1 h, 1 - k2 h]], a complex pair of modulus sqrt(1 - k2 h + k1 h^2 / 2) (log1p of a
  double is exact to rounding);
* first-order perturbation theory of the continuous loop A_c = M + G W: with
  A_c x = lam x, y^H A_c = lam y^H and W_h = (I + h M / 2 + O(h^2)) A_c,
  rate(h) = Re lam + h Re(lam y^H M x / (2 y^H x) - lam^2 / 2) + O(h^2);
* the closed-form margins of the double integrator: h* = 2 k2 / k1 (Jury: the pair leaves the
  unit circle where 1 - k2 h + k1 h^2 / 2 = 1, for k2^2 < k1), and tau* = phi / w with
  w^4 = k1^2 + k2^2 w^2, tan(phi) = k2 w / k1 (the delayed loop's root on the imaginary
  axis), so h* / (2 tau*) = tan(phi) / phi;
* the formula the library used before, log(rho(E11 + E12 W)) / h with E = expm([[M, G],
  [0, 0]] h), re-implemented here: where it is accurate (h = 1e-2) the library must agree
  with it, and at h = 1e-8 it must be visibly wrong (so that the closed-form tests could not
  pass with it).
"""

from __future__ import annotations

import dataclasses
import math
from decimal import Decimal, localcontext

import numpy as np
import pytest
import scipy.linalg

from thermobeam.robustness.loops import Implementation, LinearLoop
from thermobeam.robustness.margins import PERIOD_FROM, delay_margin_nyquist, max_period

A_, B_, K_, L_ = 1.0, 1.0, 2.0, 3.0
PERIODS = np.geomspace(1e-8, 1.0, 9)
ONE = np.array([[1.0]])


def scalar_loop(L: float | None = None) -> LinearLoop:
    kw = {} if L is None else {"L": L * ONE, "A_o": (A_ - L) * ONE}
    return LinearLoop("scalar", A_ * ONE, B_ * ONE, ONE, np.array([[-K_]]), np.array([0]), **kw)


def double_integrator(k1: float, k2: float) -> LinearLoop:
    return LinearLoop("double integrator", np.array([[0.0, 1.0], [0.0, 0.0]]),
                      np.array([[0.0], [1.0]]), np.eye(2), np.array([[-k1, -k2]]),
                      np.array([0, 1]))


def old_rate(M: np.ndarray, G: np.ndarray, W: np.ndarray, h: float,
             keep: np.ndarray | None = None) -> float:
    """The earlier formula: the map from the exponential's blocks (on the states ``keep``),
    then log(rho) / h."""
    n, k = M.shape[0], G.shape[1]
    aug = np.zeros((n + k, n + k))
    aug[:n, :n], aug[:n, n:] = M * h, G * h
    E = scipy.linalg.expm(aug)
    mono = E[:n, :n] + E[:n, n:] @ W
    if keep is not None:
        mono = mono[np.ix_(keep, keep)]
    return float(np.log(np.max(np.abs(np.linalg.eigvals(mono)))) / h)


def scalar_truth(h: float) -> float:
    with localcontext() as ctx:
        ctx.prec = 60
        a, bk, H = Decimal(A_), Decimal(B_ * K_), Decimal(h)
        e = (a * H).exp()
        return float(abs(e - bk / a * (e - 1)).ln() / H)


def observer_matrices() -> tuple[list[list[float]], ...]:
    """M, G, W of the scalar observer loop with both signals held, from its equations."""
    M = [[A_, 0.0], [-L_, A_ - L_]]
    G = [[B_, 0.0], [0.0, L_]]
    W = [[-K_, -K_], [1.0, 0.0]]
    return M, G, W


def observer_truth(h: float) -> float:
    """log(rho) / h of e^{M h} + (int_0^h e^{M s} ds) G W, Taylor series in 60 digits."""
    with localcontext() as ctx:
        ctx.prec = 60
        M, G, W = ([[Decimal(v) for v in row] for row in X] for X in observer_matrices())
        H = Decimal(h)

        def mul(P, Q):
            return [[sum(P[i][m] * Q[m][j] for m in range(2)) for j in range(2)]
                    for i in range(2)]

        eye = [[Decimal(int(i == j)) for j in range(2)] for i in range(2)]
        term, E = eye, [row[:] for row in eye]  # term = (M h)^j / j!
        X = [[H * v for v in row] for row in eye]  # int_0^h e^{M s} ds
        j = 0
        while max(abs(v) for row in term for v in row) > Decimal(10) ** -58:
            j += 1
            term = [[v * H / j for v in row] for row in mul(term, M)]
            E = [[E[r][c] + term[r][c] for c in range(2)] for r in range(2)]
            X = [[X[r][c] + term[r][c] * H / (j + 1) for c in range(2)] for r in range(2)]
        XGW = mul(X, mul(G, W))
        P = [[E[r][c] + XGW[r][c] for c in range(2)] for r in range(2)]
        half, det = (P[0][0] + P[1][1]) / 2, P[0][0] * P[1][1] - P[0][1] * P[1][0]
        disc = half * half - det
        rho = max(abs(half + disc.sqrt()), abs(half - disc.sqrt())) if disc >= 0 \
            else det.sqrt()
        return float(rho.ln() / H)


def test_scalar_hold_rate_is_the_closed_form_to_1e_12():
    lp = scalar_loop()
    for h in PERIODS:
        assert lp.rate(Implementation(control_period=h)) == pytest.approx(scalar_truth(h),
                                                                          rel=1e-12), h
    # The earlier formula loses eps / h: about 1e-8 of the rate at h = 1e-8 (measured 1.1e-8).
    h = 1e-8
    err = abs(old_rate(A_ * ONE, B_ * ONE, -K_ * ONE, h) / scalar_truth(h) - 1.0)
    assert err > 1e-10


def test_observer_loop_with_both_signals_held_is_the_closed_form_to_1e_12():
    lp = scalar_loop(L=L_)
    for h in PERIODS:
        impl = Implementation(control_period=h, measurement_period=h)
        assert lp.rate(impl) == pytest.approx(observer_truth(h), rel=1e-12), h
    h = 1e-8
    M, G, W = (np.array(X) for X in observer_matrices())
    assert abs(old_rate(M, G, W, h) / observer_truth(h) - 1.0) > 1e-10


@pytest.mark.parametrize("L", [L_, 1.5])
def test_observer_loop_with_the_command_held_alone_is_the_closed_form(L):
    # Measurements continuous: e' = (a - L) e on its own, and the map is
    # [[e^{a h} - (b k / a)(e^{a h} - 1), *], [0, e^{(a - L) h}]], so the rate is the larger of
    # the scalar hold's closed form and a - L (L = 3: the hold's; L = 1.5: a - L = -0.5)
    lp = scalar_loop(L=L)
    for h in PERIODS:
        impl = Implementation(control_period=h)
        assert lp._autonomous_error(impl) is not None
        truth = max(scalar_truth(h), A_ - L)
        assert lp.rate(impl) == pytest.approx(truth, rel=1e-12, abs=1e-14), h
    # with the measurements sampled the error reads the held samples: no shortcut
    for impl in (Implementation(control_period=0.1, measurement_period=0.1),
                 Implementation(measurement_period=0.1)):
        assert lp._autonomous_error(impl) is None


def test_no_block_shortcut_where_the_error_is_driven():
    # Each of the two conditions on its own: (i) a predictor hold of sampled measurements
    # feeds its held innovation into e' while e's rows of M read nothing else (with the rule
    # on M alone the rate would be +1.0 instead of about -1.0); (ii) a plant other than the
    # design's puts (A - A_p) S into e' while no held signal enters e (with the rule on G alone
    # 0.553 instead of 1.446).  Both must take the whole map, equal to its closed form.
    pred = scalar_loop(L=L_).with_options(measurement_hold="predictor")
    impl = Implementation(measurement_period=0.1)
    s = pred.system(impl)
    e = np.zeros(s.M.shape[0], dtype=bool)
    e[s.blocks["e"]] = True
    assert not np.any(s.M[np.ix_(e, ~e)]) and np.any(s.G[e])
    assert pred._autonomous_error(impl) is None
    other = scalar_loop(L=L_).with_plant(np.array([[2.5]]), ONE)
    impl = Implementation(control_period=0.1)
    s = other.system(impl)
    assert np.any(s.M[np.ix_(e, ~e)]) and not np.any(s.G[e])
    assert other._autonomous_error(impl) is None
    # the whole map of (ii) from its equations: x' = 2.5 x + U, e' = (a - L) e + (a - 2.5) x,
    # U = -k (x + e)(t_k) held
    M = np.array([[2.5, 0.0], [A_ - 2.5, A_ - L_]])
    G = np.array([[1.0], [0.0]])
    W = np.array([[-K_, -K_]])
    assert other.rate(impl) == pytest.approx(old_rate(M, G, W, 0.1), rel=1e-9)


def test_double_integrator_complex_pair_is_the_closed_form_to_1e_12():
    k1, k2 = 1.0, 0.2
    lp = double_integrator(k1, k2)
    for h in PERIODS[:-1]:  # h < h* = 2 k2 / k1 = 0.4, where the pair is complex
        truth = math.log1p(k1 * h * h / 2 - k2 * h) / (2 * h)
        assert lp.rate(Implementation(control_period=h)) == pytest.approx(truth, rel=1e-12), h


def test_the_one_period_map_is_the_closed_form():
    """The map itself, ``I + h W_h`` back in the loop's coordinates: the double integrator's
    matrix entry by entry, at a period where the hold matters (h k2 = 0.1)."""
    k1, k2, h = 1.0, 0.2, 0.5
    exact = np.array([[1 - k1 * h * h / 2, h - k2 * h * h / 2], [-k1 * h, 1 - k2 * h]])
    got = double_integrator(k1, k2).one_period_map(Implementation(control_period=h))
    np.testing.assert_allclose(got, exact, rtol=1e-14, atol=1e-15)


@pytest.fixture(scope="module")
def generic() -> dict[str, tuple[LinearLoop, str]]:
    """The generic plant's loops on nx = 12 (40 design states) and the signals they hold."""
    from thermobeam.examples.plants import generic_output_feedback_scenario
    from thermobeam.runs.run import build_plant, design_loop, state_feedback_design

    sc = generic_output_feedback_scenario()
    d = design_loop(sc, "output-feedback", build_plant(sc, nx=12))
    return {"state feedback, command held": (
                LinearLoop.from_design(state_feedback_design(d)), "control"),
            "output feedback, both held": (LinearLoop.from_design(d), "both")}


def first_order_slope(lp: LinearLoop, impl: Implementation) -> tuple[float, float]:
    """(Re lam, d rate / dh at h = 0) from the continuous loop's rightmost eigentriple."""
    s = lp.system(impl)
    M = s.M[np.ix_(s.keep, s.keep)]
    lam, Y, X = scipy.linalg.eig(lp.generator(), left=True, right=True)
    i = int(np.argmax(lam.real))
    x, y, mu = X[:, i], Y[:, i], lam[i]
    c = mu * (y.conj() @ M @ x) / (2 * (y.conj() @ x))
    return float(mu.real), float((c - mu * mu / 2).real)


def test_a_held_command_alone_rates_the_output_feedback_by_its_blocks(generic):
    # The generic plant's observer loop with only its command held: the rate from the two
    # blocks equals log(rho) / h of the whole one-period map (eigvals of the full map)
    lp, _ = generic["output feedback, both held"]
    for h in (1e-2, 1e-1):
        impl = Implementation(control_period=h)
        assert lp._autonomous_error(impl) is not None
        rho = np.abs(np.linalg.eigvals(lp.one_period_map(impl))).max()
        assert lp.rate(impl) == pytest.approx(np.log(rho) / h, rel=1e-9), h


def test_rate_tends_to_the_continuous_rate_at_first_order(generic):
    """On the generic plant's loops: rate(h) - rate(0) = s h (1 + c h + ...)
    from h = 1e-4 down to 1e-8, with s from perturbation theory.  The relative second-order
    term c h is below 6e-2 at h = 1e-4 (output feedback; 10 times less per decade), so the
    observed orders lie within 0.05 of 1 and approach it down to h = 1e-7, and s h matches to
    1e-3 from h = 1e-6 on.  At h = 1e-8 the difference of the two rates is s h, 7e-9 on the
    state feedback, and its rounding (~1e-5 of it) exceeds the second-order term (~2e-7 of
    it): there the order's distance from 1 is asserted below a tenth of the decade before's
    plus 1e-5."""
    from thermobeam.robustness.margins import period_implementation

    hs = np.geomspace(1e-4, 1e-8, 5)
    for name, (lp, which) in generic.items():
        r0 = lp.rate()
        lam_re, slope = first_order_slope(lp, period_implementation(which, 1.0))
        assert r0 == pytest.approx(lam_re, rel=1e-10), name
        err = np.array([lp.rate(period_implementation(which, h)) - r0 for h in hs])
        orders = np.log10(err[:-1] / err[1:])
        assert np.all(np.abs(orders - 1.0) < 0.05), (name, orders)
        assert np.all(np.diff(np.abs(orders[:-1] - 1.0)) < 0), (name, orders)
        # the second-order term a tenth of the decade before's, plus the rounding floor
        assert abs(orders[-1] - 1.0) < abs(orders[-2] - 1.0) / 10 + 1e-5, (name, orders)
        np.testing.assert_allclose(err[2:] / hs[2:], slope, rtol=1e-3, err_msg=name)


def test_rates_at_periods_the_old_formula_resolved_are_unchanged(generic):
    """h = 1e-2 on the generic plant's loops: the earlier formula's rounding costs about
    eps kappa / h there (kappa the eigenvalue condition number, small on these loops), so
    the two must agree to 1e-10."""
    from thermobeam.robustness.margins import period_implementation

    for name, (lp, which) in generic.items():
        impl = period_implementation(which, 1e-2)
        s = lp.system(impl)
        old = old_rate(s.M, s.G, s.W, 1e-2, s.keep)
        assert lp.rate(impl) == pytest.approx(old, rel=1e-10), name


def test_period_margin_of_a_low_frequency_crossing_is_twice_the_delay_margin():
    """The double integrator with crossover w0 = 1e6 and phase margin ~0.1: h* = 2e-7, below
    the earlier search floor of 1e-5.  A zero-order hold's frequency response is
    e^{-i w h/2} sinc(w h/2): exactly the phase of a delay h/2, with a gain error of
    (w h)^2 / 24; for this loop h* / (2 tau*) = tan(phi) / phi = 1 + phi^2/3 + 2 phi^4/15 + ...
    with phi = w* tau* the phase margin, so the two agree within phi^2 / 2 (phi < 0.5), and
    the library's margins reproduce tan(phi) / phi to their bisection widths."""
    w0, phi0 = 1e6, 0.1
    k1, k2 = w0**2, phi0 * w0
    lp = double_integrator(k1, k2)
    b = max_period(lp, "control", rtol=1e-5)  # from PERIOD_FROM
    assert b.status == "found" and b.rates[0][0] == PERIOD_FROM
    assert b.value == pytest.approx(2 * k2 / k1, rel=1e-5)
    w = math.sqrt((k2**2 + math.sqrt(k2**4 + 4 * k1**2)) / 2)
    phi = math.atan(k2 * w / k1)
    tau = delay_margin_nyquist(lp)
    assert tau.value == pytest.approx(phi / w, rel=1e-8)
    assert phi < 0.5 and abs(b.value / (2 * tau.value) - 1.0) < phi**2 / 2
    assert b.value / (2 * tau.value) == pytest.approx(math.tan(phi) / phi, rel=2e-5)


def test_blade_output_feedback_rate_is_first_order_down_to_1e_8():
    """The paper's output-feedback loop on nx = 120 (726 states, rightmost eigenvalue
    condition number ~3e6, heat rows ~1e12), command held: at h = 1e-7 and 1e-8 the rate
    is Re lam + s h with s from perturbation theory, within 1e-3 of s h: the O(h^2) term is
    of relative size ~h |lam| (2e-5 at h = 1e-7, lam = -0.78 + 184i), and the continuous
    eigenvalue's own rounding (~1e-9) is 4e-5 of s h at h = 1e-8.  The earlier formula missed
    s h at h = 1e-7 by more than s h itself."""
    from thermobeam.runs.run import build_plant, design_loop
    from thermobeam.runs.scenario import load_preset

    sc = load_preset("paper")
    lp = LinearLoop.from_design(design_loop(sc, "output-feedback", build_plant(sc, nx=120)))
    lam_re, slope = first_order_slope(lp, Implementation(control_period=1.0))
    assert lp.rate() == pytest.approx(lam_re, abs=1e-8)
    for h in (1e-7, 1e-8):
        drift = lp.rate(Implementation(control_period=h)) - lam_re
        assert drift == pytest.approx(slope * h, rel=1e-3), h


def _generator_by_full_expm(lp: LinearLoop, impl: Implementation) -> np.ndarray:
    """W_h = (Phi_h - I) / h as the top-right block of scipy's expm of the whole augmented
    matrix [[M, M + G W], [0, 0]] h, balanced as the library balances it (on the d-off
    states)."""
    s = lp.system(impl)
    n, h = s.M.shape[0], impl.period
    _, (t, _) = scipy.linalg.matrix_balance(s.M, permute=False, separate=True)
    aug = np.zeros((2 * n, 2 * n))
    aug[:n, :n] = s.M * (h / t[:, None]) * t[None, :]
    aug[:n, n:] = (s.M + s.G @ s.W) * (h / t[:, None]) * t[None, :]
    W = scipy.linalg.expm(aug)[:n, n:] / h
    return W[np.ix_(s.keep, s.keep)]


def test_the_blockwise_exponential_is_scipys_expm_of_the_augmented_matrix(generic, monkeypatch):
    """The library forms the exponential by blocks (thermobeam.numerics.exponential) and, in a
    search's scan, a doubled period by one more squaring of the last exponential when that one
    was scaled (degree 13, s >= 1).  Run as a search runs (``rate`` alone: a scan doubling from
    PERIOD_FROM, then periods that are not doublings), on the generic plant's loops and on the
    blade's output feedback at nx = 24 (heat rows ~1e9; its first periods use degrees 3 to 9):
    the kept exponential is bit for bit a new one at that period (so the scan's shortcut adds
    no error and no dependence on what was asked before), ``W_h`` agrees with scipy's expm of
    the whole augmented matrix to 1e-12 of its largest entry (the two differ by rounding,
    amplified at the longest periods, where the loop grows fastest), and the rate with the rate
    of the reference's eigenvalues (log|1 + h mu| / h, largest) to 1e-10."""
    import thermobeam.robustness.loops as loops_module
    from thermobeam.numerics.exponential import block_exponential, square
    from thermobeam.robustness.margins import period_implementation
    from thermobeam.runs.run import build_plant, design_loop
    from thermobeam.runs.scenario import load_preset

    sc = load_preset("paper")
    blade = LinearLoop.from_design(design_loop(sc, "output-feedback", build_plant(sc, nx=24)))
    # fresh copies (their own caches): other tests of the module ask the fixture's loops
    # for rates, which would skip this test's evaluations
    loops = {name: (dataclasses.replace(lp), which) for name, (lp, which) in generic.items()}
    loops["blade output feedback nx 24"] = (blade, "both")
    periods = [PERIOD_FROM * 2.0**k for k in range(22)] + [3.3e-6, 1.1e-3, 2.2e-3, 0.05]
    squarings = []
    monkeypatch.setattr(loops_module, "square", lambda E, F: squarings.append(1) or square(E, F))
    for name, (lp, which) in loops.items():
        for h in periods:
            impl = period_implementation(which, h)
            rate = lp.rate(impl)
            _, h_kept, _, E, F = lp._cache["exponential"]
            assert h_kept == h
            s = lp.system(impl)
            _, (t, _) = scipy.linalg.matrix_balance(s.M, permute=False, separate=True)
            E1, F1 = block_exponential(s.M * (h / t[:, None]) * t[None, :],
                                       (s.M + s.G @ s.W) * (h / t[:, None]) * t[None, :])
            assert np.array_equal(E, E1) and np.array_equal(F, F1), (name, h)
            ref = _generator_by_full_expm(lp, impl)
            W = (F / h)[np.ix_(s.keep, s.keep)]
            err = np.abs(W - ref).max() / np.abs(ref).max()
            assert err < 1e-12, (name, h, err)  # measured: at most 2.5e-13 (h = 0.05)
            mu = np.linalg.eigvals(ref) * h  # |1 + mu|^2 - 1 of the largest, then log
            expected = float(0.5 * np.log1p(np.max(2 * mu.real + np.abs(mu) ** 2)) / h)
            assert rate == pytest.approx(expected, rel=1e-10, abs=1e-10), (name, h)
    assert len(squarings) >= 10  # the scans took the shortcut
