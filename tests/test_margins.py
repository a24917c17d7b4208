"""Margins of small loops with closed-form answers (thermobeam.robustness.margins,
thermobeam.robustness.loops).

Independent truths: the scalar loop x' = a x + b U(t - tau), U = -k x, is stable iff
tau < arccos(a / (b k)) / sqrt((b k)^2 - a^2) (the root crosses at s = i w with
w = sqrt((b k)^2 - a^2)); with zero-order hold of period h it is the map
x_{j+1} = (e^{a h} - (b k / a)(e^{a h} - 1)) x_j, stable iff h < ln((bk/a + 1)/(bk/a - 1)) / a.
Both margins are computed by the library from spectra (the delay as a Chebyshev transport
line; the one-period map), from the loop transfer (Nyquist) and checked by simulation at
0.8x / 1.25x (method of steps, which does not use the transport line).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from thermobeam.errors import ParameterError
from thermobeam.robustness.loops import Implementation, LinearLoop, simulate_loop
from thermobeam.robustness.margins import (
    NYQUIST_RESOLUTION,
    Margin,
    cross_check,
    delay_implementation,
    delay_margin,
    delay_margin_nyquist,
    grid_agreement,
    max_period,
    period_implementation,
    saturation_amplitude,
    stability_boundary,
)

A_, B_, K_ = 1.0, 1.0, 2.0
TAU_STAR = np.arccos(A_ / (B_ * K_)) / np.sqrt((B_ * K_) ** 2 - A_**2)
H_STAR = np.log((B_ * K_ / A_ + 1) / (B_ * K_ / A_ - 1)) / A_


def scalar_loop_k(k: float) -> LinearLoop:
    one = np.array([[1.0]])
    return LinearLoop("scalar", A_ * one, B_ * one, one, np.array([[-k]]), np.array([0]))


def scalar_loop(L: float | None = None) -> LinearLoop:
    one = np.array([[1.0]])
    kw = {} if L is None else {"L": np.array([[L]]), "A_o": np.array([[A_ - L]])}
    return LinearLoop("scalar", A_ * one, B_ * one, one, np.array([[-K_]]), np.array([0]), **kw)


def test_input_delay_margin_of_the_scalar_loop_is_the_closed_form():
    lp = scalar_loop()
    b = delay_margin(lp, "input", rtol=1e-4)
    assert b.status == "found"
    assert b.value == pytest.approx(TAU_STAR, rel=2e-4)
    assert delay_margin_nyquist(lp).value == pytest.approx(TAU_STAR, rel=1e-9)
    # the characteristic root is on the imaginary axis at tau*: rate 0 there
    assert abs(lp.rate(Implementation(input_delay=TAU_STAR))) < 1e-8


def test_zero_order_hold_margin_of_the_scalar_loop_is_the_closed_form():
    lp = scalar_loop()
    b = max_period(lp, "control", rtol=1e-4, stop=10.0)
    assert b.value == pytest.approx(H_STAR, rel=2e-4)
    # the one-period map is the scalar closed form
    h = 0.5
    mono = lp.one_period_map(Implementation(control_period=h))
    assert mono[0, 0] == pytest.approx(np.exp(A_ * h) - B_ * K_ / A_ * (np.exp(A_ * h) - 1))


def test_cross_check_by_simulation_decays_below_and_grows_above_each_margin():
    lp = scalar_loop()
    c = cross_check(lp, lambda t: delay_implementation("input", t, 24), TAU_STAR, [1.0], 30.0)
    assert c.passed and c.below_rate < -0.1 and c.above_rate > 0.1
    c = cross_check(lp, lambda h: period_implementation("control", h), H_STAR, [1.0], 30.0)
    assert c.passed


def test_simulated_rates_match_the_spectral_rates():
    """Method of steps (history interpolation) against the transport-line spectrum, and exact
    hold against the one-period map, for state and output feedback."""
    for lp, z0 in ((scalar_loop(), [1.0]), (scalar_loop(L=3.0), [1.0, 0.5])):
        for impl in (Implementation(input_delay=0.2), Implementation(control_period=0.1)):
            tr = simulate_loop(lp, impl, z0, 40.0)
            assert tr.rate == pytest.approx(lp.rate(impl), abs=0.02)
    lp = scalar_loop(L=3.0)
    for impl in (Implementation(measurement_delay=0.2), Implementation(measurement_period=0.1),
                 Implementation(control_period=0.1, measurement_period=0.1)):
        tr = simulate_loop(lp, impl, [1.0, 0.5], 40.0)
        assert tr.rate == pytest.approx(lp.rate(impl), abs=0.03)


def test_output_feedback_delay_margins_by_two_methods_agree():
    """The observer-based scalar loop: eigenvalues of the transport-line loop and the loop
    transfer agree on both channels; the input and the measurement channel of a scalar
    observer loop see the same loop transfer, hence the same margin."""
    lp = scalar_loop(L=3.0)
    for ch in ("input", "measurement"):
        n = delay_margin_nyquist(lp, ch).value
        e = delay_margin(lp, ch, rtol=1e-4).value
        assert e == pytest.approx(n, rel=3e-4)
    assert delay_margin_nyquist(lp, "input").value == pytest.approx(
        delay_margin_nyquist(lp, "measurement").value, rel=1e-9)


@pytest.mark.parametrize("moved, status", [(1e-3, "found"), (0.5, "unresolved"),
                                           (None, "unresolved")])
def test_a_nyquist_margin_whose_crossing_moves_with_rounding_is_unresolved(monkeypatch, moved,
                                                                         status):
    # The scalar observer loop's factorisations round alike; here the other factorisations
    # find the smallest crossing's tau larger by 1 + moved (None: no crossing in its bracket),
    # so its resolution is moved (its definition): resolved for 1e-3, not for 0.5 or none;
    # the value is the own factorisation's either way
    import thermobeam.robustness.margins as margins
    from thermobeam.studies.atlas import _fmt

    lp = scalar_loop(L=3.0)
    own = delay_margin_nyquist(lp, "input", orderings=1)
    made, init = [], margins._LoopTransfer.__init__
    tau, inside = margins._LoopTransfer.tau, margins._LoopTransfer.inside

    def tracked(self, *args):
        init(self, *args)
        made.append(self)

    def moved_tau(self, w):
        return tau(self, w) * (1.0 if self is made[0] or moved is None else 1.0 + moved)

    def no_crossing(self, w):
        return inside(self, w) if self is made[0] or moved is not None else 0

    monkeypatch.setattr(margins._LoopTransfer, "__init__", tracked)
    monkeypatch.setattr(margins._LoopTransfer, "tau", moved_tau)
    monkeypatch.setattr(margins._LoopTransfer, "inside", no_crossing)
    m = delay_margin_nyquist(lp, "input")
    assert own.status == "found" and own.resolution is None and m.status == status
    assert len(made) == (2 if moved is None else margins.NYQUIST_ORDERINGS)  # none: stops
    assert m.resolution == (np.inf if moved is None else pytest.approx(moved, rel=1e-9))
    assert m.crossings == own.crossings and m.frequency == own.frequency
    if status == "found":
        assert (m.value, m.lower, m.upper) == (own.value, None, None)
    else:
        assert m.value is None and (m.lower, m.upper) == (None, own.value)
        assert m.to_json() == {"unresolved": own.value} and not grid_agreement(
            (1, 2), m, m).converged
        assert _fmt(m.to_json()) == f"unresolved (computed {own.value:.3g})"
    assert Margin.from_dict(dataclasses.asdict(m)) == m


def test_every_ordering_of_the_schur_form_factorises_the_same_generator():
    # M = Z T Z^H with T upper triangular and Z unitary, for the states' own order and for
    # permuted ones (a wrong restore of Z's rows breaks the identity)
    from thermobeam.examples.plants import generic_output_feedback_scenario
    from thermobeam.robustness.atlas_task import atlas_loop

    lp, _ = atlas_loop(generic_output_feedback_scenario(), "output-feedback", 12)
    M = lp.generator()
    for order in range(3):
        T, Z = lp.schur(order)
        assert np.allclose(np.tril(T, -1), 0.0, atol=0.0)
        assert np.abs(Z.conj().T @ Z - np.eye(M.shape[0])).max() < 1e-12
        assert np.abs(Z @ T @ Z.conj().T - M).max() <= 1e-12 * np.abs(M).max()
    assert not np.array_equal(lp.schur(1)[0], lp.schur(0)[0])  # another rounding


def test_the_blades_output_feedback_delay_margin_moves_with_rounding():
    # nx 72 (its smallest stable grid here): the loop transfer's smallest crossing lies where
    # its gain is ~1e5, and its tau moves by 15 % over other factorisations of the loop (its
    # states permuted), so no value is reported; the state feedback's moves by 2 % (measured)
    import thermobeam as tb
    from thermobeam.robustness.atlas_task import atlas_loop

    sc = tb.load_preset("paper")
    of, _ = atlas_loop(sc, "output-feedback", 72)
    m = delay_margin_nyquist(of, "input", points=1500)
    one = delay_margin_nyquist(of, "input", points=1500, orderings=1)
    assert m.status == "unresolved" and m.resolution > NYQUIST_RESOLUTION
    assert m.upper == one.value
    sf, _ = atlas_loop(sc, "state-feedback", 72)
    m = delay_margin_nyquist(sf, "input", points=1500)
    assert m.status == "found" and m.resolution < NYQUIST_RESOLUTION


def test_delay_line_converges_spectrally_in_its_nodes():
    lp = scalar_loop()
    exact_rate_at = 0.5  # below tau*: compare the rates on three delay grids
    r = [lp.rate(Implementation(input_delay=exact_rate_at, delay_nodes=n)) for n in (4, 8, 16)]
    assert abs(r[1] - r[2]) < 1e-3 * abs(r[2]) and abs(r[0] - r[2]) > abs(r[1] - r[2])


def test_stability_boundary_statuses():
    assert stability_boundary(lambda v: v - 0.3, "p", start=0.01, stop=1.0).status == "found"
    assert stability_boundary(lambda v: -1.0, "p").status == "stable-throughout"
    assert stability_boundary(lambda v: 1.0, "p").status == "unstable-at-start"
    assert stability_boundary(lambda v: -1.0, "p", nominal_rate=0.5).status == "unstable-nominal"
    b = stability_boundary(lambda v: v - 0.3, "p", start=0.01, stop=1.0, rtol=1e-3)
    assert b.lower < 0.3 <= b.upper and b.upper / b.lower <= 1.001


def test_saturation_amplitude_of_an_unstable_scalar_plant_is_the_closed_form():
    """x' = a x + b sat(U), U = -k x held at period h: with saturation the loop pulls x back
    only while b u_max > a |x|, so the region of attraction is |x| < b u_max / a (for small
    h); from x0 = 1 the largest amplitude is b u_max / a."""
    lp = scalar_loop()
    impl = Implementation(control_period=1e-3)
    res = saturation_amplitude(lp, impl, [1.0], u_max=3.0, t_final=15.0, rtol=0.01)
    assert res.status == "found"
    assert res.amplitude == pytest.approx(B_ * 3.0 / A_, rel=0.02)


def test_grid_agreement_and_bad_input_names_the_key():
    lp = scalar_loop()
    a = delay_margin(lp, rtol=1e-3)
    assert grid_agreement((8, 16), a, a).converged
    with pytest.raises(ParameterError, match="measurement_period"):
        Implementation(control_period=0.1, measurement_period=0.2)
    with pytest.raises(ParameterError, match="input_delay"):
        Implementation(control_period=0.1, input_delay=0.1)
    with pytest.raises(ParameterError, match="which"):
        max_period(lp, "both")  # state feedback holds only its command
    with pytest.raises(ParameterError, match="measurement_delay"):
        lp.rate(Implementation(measurement_delay=0.1))


def test_observer_fed_the_applied_input_has_the_state_feedback_delay_margin():
    """With the observer fed the input the plant receives, an input delay no longer excites
    the observer error (e' = A_o e exactly), so the loop's delay margin is the state
    feedback's closed form arccos(a/(bk))/sqrt((bk)^2 - a^2); fed the command it is smaller."""
    lo = scalar_loop(L=3.0)
    la = lo.with_options(observer_input="applied")
    assert delay_margin_nyquist(la).value == pytest.approx(TAU_STAR, rel=1e-9)
    assert delay_margin(la, rtol=1e-4).value == pytest.approx(TAU_STAR, rel=3e-4)
    assert delay_margin_nyquist(lo).value < 0.9 * TAU_STAR
    tr = simulate_loop(la, Implementation(input_delay=0.5), [1.0, 0.5], 40.0)
    assert tr.rate == pytest.approx(la.rate(Implementation(input_delay=0.5)), abs=0.02)


def test_predictor_hold_decouples_the_sampled_observer_error():
    """With the held innovation and the observer's own prediction between samples, the error
    obeys e' = a e - L e(t_k), the map e_{k+1} = (e^{ah} - (L/a)(e^{ah} - 1)) e_k, and the
    loop's rate is the slower of it and the continuous state feedback (a - bk = -1)."""
    h, L = 0.3, 1.5
    lp = scalar_loop(L=L).with_options(measurement_hold="predictor")
    e_map = np.log(abs(np.exp(A_ * h) - (L / A_) * (np.exp(A_ * h) - 1))) / h
    assert e_map > A_ - B_ * K_  # the error map is the slower one here
    impl = Implementation(measurement_period=h)
    assert lp.rate(impl) == pytest.approx(e_map, rel=1e-9)
    assert simulate_loop(lp, impl, [1.0, 0.5], 40.0).rate == pytest.approx(e_map, abs=0.02)


def test_a_blown_up_simulation_reports_its_growth_rate():
    """x' = x + U(t - 1.0), U = -2x is far beyond tau*: the run stops at blow_up and its rate
    is the mean growth up to there, positive, so a cross-check counts it as not decaying."""
    tr = simulate_loop(scalar_loop(), Implementation(input_delay=1.0), [1.0], 400.0,
                       blow_up=1e6)
    assert tr.t[-1] < 400.0 and np.isfinite(tr.rate) and tr.rate > 0.1
    # the run says so: the blow-up that stopped it, at its last output, past 1e6 x |x(0)| = 1e6
    assert not tr.complete and tr.blow_up.time == tr.t[-1]
    assert tr.blow_up.value == tr.norm[-1] > 1e6 and tr.blow_up.threshold == 1e6
    assert tr.norm[-2] <= 1e6
    assert simulate_loop(scalar_loop(), Implementation(input_delay=0.5), [1.0], 40.0).complete


def test_an_unstable_loop_stops_where_its_closed_form_passes_the_threshold():
    """x' = x + U, U = -x/2: x = e^{t/2}, past 1e3 at t = 2 ln(1e3) = 13.8; the run stops at
    the first output after that (outputs every 0.1)."""
    tr = simulate_loop(scalar_loop_k(0.5), Implementation(), [1.0], 40.0, step=0.1,
                       blow_up=1e3)
    crossing = 2 * np.log(1e3)
    assert tr.blow_up is not None and crossing <= tr.blow_up.time < crossing + 0.1 + 1e-9
    assert tr.norm[-1] == pytest.approx(np.exp(tr.t[-1] / 2), rel=1e-9)


def test_joint_mismatch_monte_carlo_matches_the_scalar_closed_form():
    """x' = a(1 + delta) x + b U, U = -k x (a = 1.5, b k = 2): the rate is a(1 + delta) - bk
    exactly, stable iff delta < bk/a - 1 = 1/3, so with delta uniform on [-0.9, 0.9] the
    stable fraction is (1/3 + 0.9)/1.8 = 0.685 (binomial scatter for 400 samples)."""
    from thermobeam.robustness.margins import joint_mismatch

    a = 1.5

    def loop_at(d):
        one = np.array([[1.0]])
        base = LinearLoop("s", a * one, B_ * one, one, np.array([[-K_]]), np.array([0]))
        return base.with_plant(a * (1 + d["a"]) * one, B_ * one)

    mc = joint_mismatch(loop_at, ("a",), 0.9, 400, seed=7, z0=np.array([1.0]),
                        t_final=5.0, X_index=np.array([0]))
    d = np.asarray(mc.deltas)[:, 0]
    np.testing.assert_allclose(mc.rates, a * (1 + d) - B_ * K_, atol=1e-10)
    p = (1 / 3 + 0.9) / 1.8
    assert abs(mc.fraction_stable - p) < 4 * np.sqrt(p * (1 - p) / 400)
    # peaks: |x| starts at 1 and decays or grows monotonically
    X = np.asarray(mc.X_peaks)
    stable = np.asarray(mc.rates) < 0
    np.testing.assert_allclose(X[stable], 1.0, rtol=1e-12)
    assert np.all(X[~stable] > 1.0)
    assert joint_mismatch(loop_at, ("a",), 0.9, 5, seed=7).rates == mc.rates[:5]


def test_parameter_margin_of_the_scalar_loop_is_the_closed_form():
    """x' = a (1 + delta) x + b U, U = -k x is stable iff delta < bk/a - 1 = 1 (a = 1,
    bk = 2); on the negative side it stays stable up to the search's end (0.9)."""
    from thermobeam.robustness.margins import parameter_margin

    one = np.array([[1.0]])
    base = scalar_loop()

    def loop_at(d):
        return base.with_plant(A_ * (1 + d) * one, B_ * one)

    up = parameter_margin(loop_at, "a", +1, stop=5.0, rtol=1e-4)
    assert up.status == "found" and up.value == pytest.approx(B_ * K_ / A_ - 1, rel=2e-4)
    down = parameter_margin(loop_at, "a", -1)
    assert down.status == "stable-throughout" and down.lower == 0.9


def test_simulated_input_is_the_one_the_plant_receives_at_each_output_time():
    # Truth: U = -k x, so U(t) = -k x(t) without delay and -k x(t - tau) with an input delay
    # (the stored states at every step); a held command is constant over each period.
    lp = scalar_loop()
    x0 = np.array([1.0])
    tr = simulate_loop(lp, Implementation(), x0, 1.0, step=0.01, outputs=100)
    assert np.allclose(tr.U, -K_ * tr.z[:, 0], rtol=1e-14)
    tau, step = 0.2, 0.01
    tr = simulate_loop(lp, Implementation(input_delay=tau), x0, 1.0, step=step, outputs=100)
    lag = round(tau / step)
    assert np.all(tr.U[:lag] == 0.0)  # U_c(t - tau) = 0 before t = tau
    assert np.allclose(tr.U[lag:], -K_ * tr.z[:-lag, 0], rtol=1e-12)
    tr = simulate_loop(lp, Implementation(control_period=0.1), x0, 1.0, step=0.01,
                       outputs=100)
    held = -K_ * tr.z[::10, 0]  # the state at each update t_k = 0, 0.1, ...
    for j in range(1, tr.t.size):
        assert tr.U[j] == pytest.approx(held[(j - 1) // 10], rel=1e-14)


def test_delayed_scalar_loop_follows_the_method_of_steps_closed_form():
    # Truth: x' = a x + b U_c(t - tau), U_c = -k x, U_c = 0 before t = 0: x = e^{a t} x0 on
    # [0, tau] and x = e^{a t} x0 - b k x0 (t - tau) e^{a (t - tau)} on [tau, 2 tau].  The
    # simulation steps blocks of a lag each (two outputs); the linear interpolant of the
    # history smears the jump of U_c(t - tau) at t = tau over one step: first order in it.
    lp, tau, x0 = scalar_loop(), 0.5, 1.0
    exact = np.array([np.exp(A_ * tau) * x0,
                      np.exp(2 * A_ * tau) * x0 - B_ * K_ * x0 * tau * np.exp(A_ * tau)])
    errors = []
    for m in (8, 16, 32, 64):
        tr = simulate_loop(lp, Implementation(input_delay=tau), [x0], 2 * tau, step=tau / m,
                           outputs=2)
        assert tr.t.tolist() == pytest.approx([0.0, tau, 2 * tau])
        errors.append(np.abs(tr.z[1:, 0] - exact))
    errors = np.array(errors)
    orders = np.log2(errors[:-1] / errors[1:])
    assert np.all(np.abs(orders[-1] - 1.0) < 0.05), orders
    assert np.all(errors[-1] < 2e-2 * np.abs(exact))


def test_blocks_of_steps_reproduce_one_step_at_a_time():
    # Truth: the same recurrence stepped one step at a time (an output every step makes each
    # block one step) on a loop with an observer, both delays (lags 6 and 3 steps, neither
    # dividing the output interval of 20) and a held, clipped command; the outputs keep the
    # cadence asked for.
    from thermobeam.examples.plants import generic_output_feedback_scenario
    from thermobeam.runs.run import build_plant, design_loop

    sc = generic_output_feedback_scenario()
    lp = LinearLoop.from_design(design_loop(sc, "output-feedback", build_plant(sc, nx=12)))
    z0 = np.random.default_rng(3).standard_normal(lp.system().M.shape[0])
    for impl, kw in ((Implementation(input_delay=0.06, measurement_delay=0.03), {}),
                     (Implementation(control_period=0.05), {"u_max": 0.5})):
        fine = simulate_loop(lp, impl, z0, 1.2, step=0.01, outputs=120, **kw)
        blocks = simulate_loop(lp, impl, z0, 1.2, step=0.01, outputs=6, **kw)
        idx = np.searchsorted(fine.t, blocks.t - 1e-12)
        assert np.allclose(blocks.t, np.linspace(0.0, 1.2, 7), rtol=0, atol=1e-12)
        assert np.allclose(fine.t[idx], blocks.t, rtol=0, atol=1e-12)
        scale = np.abs(fine.z).max()
        assert np.max(np.abs(fine.z[idx] - blocks.z)) < 1e-12 * scale
        assert np.allclose(fine.U[idx], blocks.U, rtol=1e-12, atol=1e-12 * np.abs(fine.U).max())


def test_noise_on_the_held_samples_is_the_sampled_measurements_noise():
    """Truths: superposition (the loop is linear and the noise an input: the noisy run minus
    the clean one is the noisy run from rest); the first sample's noise is the first draw
    std * default_rng(seed).standard_normal(3) (Implementation's documented draw), whose
    response over the first period is exp([[M, G], [0, 0]] h) of the loop system (a second
    method beside simulate_loop's steps); no noise is the noise-free run bit for bit."""
    import scipy.linalg

    one = np.array([[1.0]])
    lp = LinearLoop("scalar", one, one, np.ones((3, 1)), np.array([[-2.0]]), np.array([0]),
                    L=np.array([[3.0, 0.0, 0.0]]), A_o=np.array([[1.0 - 3.0]]))
    h, std, seed = 0.1, 0.05, 4
    clean = simulate_loop(lp, Implementation(measurement_period=h), [1.0, 0.5], 2.0,
                          outputs=20)
    # zero noise given per signal, with a seed: no draw at all
    zero = simulate_loop(lp, Implementation(measurement_period=h, noise_std=(0.0, 0.0, 0.0),
                                            noise_seed=5), [1.0, 0.5], 2.0, outputs=20)
    assert np.array_equal(clean.z, zero.z)
    impl = Implementation(measurement_period=h, noise_std=std, noise_seed=seed)
    noisy = simulate_loop(lp, impl, [1.0, 0.5], 2.0, outputs=20)
    alone = simulate_loop(lp, impl, [0.0, 0.0], 2.0, outputs=20)
    assert np.abs(noisy.z - clean.z - alone.z).max() < 1e-12 * np.abs(noisy.z).max()
    assert np.abs(alone.z).max() > 1e-3  # the noise did enter
    s = lp.system(impl)
    w = np.zeros(s.G.shape[1])
    w[-3:] = std * np.random.default_rng(seed).standard_normal(3)
    n = s.M.shape[0]
    aug = np.zeros((n + w.size, n + w.size))
    aug[:n, :n], aug[:n, n:] = s.M * h, s.G * h
    z1 = (scipy.linalg.expm(aug) @ np.r_[np.zeros(n), w])[:n]
    assert alone.z[1] == pytest.approx(z1, rel=1e-10, abs=1e-15)
    with pytest.raises(ParameterError, match="'noise_std': is noise on the sampled"):
        Implementation(noise_std=0.1)
