"""Sampled, noisy measurements of the output-feedback loop, as an implementation
(:class:`~thermobeam.robustness.loops.Implementation` with ``measurement_period`` and
``noise_std``, run by :func:`~thermobeam.robustness.loops.simulate_loop` and
:func:`~thermobeam.robustness.implemented.simulate_implemented`).

Independent truths used here: a piecewise ``scipy.integrate.solve_ivp`` integration of a tiny
output-feedback loop, written in the plant-and-observer coordinates (S, S_hat) rather than the
engine's (S, e), with the held, noisy sample re-drawn only at the sample times; the ideal
continuous-measurement run (exact expm) as the p -> 0 limit of the sampled loop, with the
first-order error of a zero-order hold; superposition (the loop is linear in the injected
noise); the documented contract for refusals.
"""

import itertools
from dataclasses import replace

import numpy as np
import pytest
import scipy.integrate

from plants import generic_output_feedback_scenario
from thermobeam import ParameterError
from thermobeam.numerics.simulate import MethodSwitchWarning
from thermobeam.robustness.implemented import check_implemented, simulate_implemented
from thermobeam.robustness.loops import Implementation, LinearLoop, simulate_loop
from thermobeam.runs.run import design_loop, simulate_scenario

# --- a tiny loop: S' = A S + B F S_hat, S_hat' = A S_hat + B F S_hat + L (y_k - C S_hat),
# y_k = C S(t_k) + w_k held on [t_k, t_k + p) ----------------------------------------------------
A4 = np.array([[-0.3, 1.0, 0.0, 0.1], [-1.0, -0.2, 0.5, 0.0], [0.2, 0.0, -1.5, 0.3],
               [0.0, 0.4, 0.0, 0.2]])
B4 = np.array([[0.0], [1.0], [0.0], [0.5]])
C4 = np.array([[1.0, 0.0, 0.5, 0.0], [0.0, -1.0, 0.2, 0.0], [0.0, 0.0, 0.0, 1.0]])
F4 = np.array([[-0.5, -1.2, 0.1, -2.0]])
L4 = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.3, 0.0, 0.2], [0.0, 0.0, 2.0]])
S4, E4 = np.array([1.0, -0.5, 2.0, 0.3]), np.array([0.2, 0.0, -0.1, 0.4])


def tiny_loop() -> LinearLoop:
    return LinearLoop("tiny", A4, B4, C4, F4, np.arange(4), L=L4, A_o=A4 - L4 @ C4)


def reference_sampled(t_final, dt_out, period, std, seed):
    """solve_ivp (DOP853, tight tolerances) from breakpoint to breakpoint (sample and output
    times) of (S, S_hat), with y re-sampled, and its noise drawn, only at k * period: sample k
    gets std * the k-th standard_normal(3) of default_rng(seed)."""
    rng = np.random.default_rng(seed)
    t_samples = period * np.arange(int(np.ceil(t_final / period - 1e-9)))
    t_out = dt_out * np.arange(round(t_final / dt_out) + 1)
    breaks = np.unique(np.round(np.r_[t_samples, t_out], 12))
    x = np.r_[S4, S4 + E4]
    out, y = {0.0: x.copy()}, None
    K = np.block([[A4, B4 @ F4], [np.zeros((4, 4)), A4 + B4 @ F4 - L4 @ C4]])
    for a, b in itertools.pairwise(breaks):
        if np.min(np.abs(t_samples - a)) < 1e-12:
            y = C4 @ x[:4] + std * rng.standard_normal(3)
        g = np.r_[np.zeros(4), L4 @ y]
        x = scipy.integrate.solve_ivp(lambda t, s, g=g: K @ s + g, (a, b), x, method="DOP853",
                                      rtol=1e-13, atol=1e-15).y[:, -1]
        out[round(b, 12)] = x.copy()
    X = np.array([out[round(t, 12)] for t in t_out])
    return t_out, np.c_[X[:, :4], X[:, 4:] - X[:, :4]]  # the engine's z = [S; e]


@pytest.mark.parametrize(("ratio", "std"), [(1.0, 0.0), (2.0, 0.05), (0.25, 0.05),
                                            (3.0, 0.0), (0.5, (0.05, 0.0, 0.02))])
def test_sampled_noisy_measurements_match_piecewise_solve_ivp(ratio, std):
    """Truth: piecewise solve_ivp of plant and observer with the held, noisy sample
    (independent of simulate_loop's exponential block steps and of its error coordinates).

    period = ratio * dt_out; ratio 3 does not divide t_final (the last hold is cut short)."""
    t_final, dt_out, seed = 2.0, 0.1, 7
    period = ratio * dt_out
    impl = Implementation(measurement_period=period, noise_std=std, noise_seed=seed)
    std = np.asarray(std)  # one per signal xi(0), C X, u(0): the rows of C4, in order
    tr = simulate_loop(tiny_loop(), impl, np.r_[S4, E4], t_final,
                       step=min(period, dt_out), outputs=round(t_final / dt_out))
    t_ref, z_ref = reference_sampled(t_final, dt_out, period, std, seed)
    assert tr.t == pytest.approx(t_ref, abs=1e-12)
    err = np.abs(tr.z - z_ref).max() / np.abs(z_ref).max()
    assert err < 1e-9, err
    # Sanity of the truth itself: the hold matters at this period (not a trivially equal run).
    cont = simulate_loop(tiny_loop(), Implementation(), np.r_[S4, E4], t_final,
                         step=dt_out / 10, outputs=round(t_final / dt_out))
    assert np.abs(cont.z - z_ref).max() > 1e-4


@pytest.mark.parametrize(("kwargs", "name"), [
    (dict(measurement_period=0.0), "measurement_period"),
    (dict(measurement_period=-0.1), "measurement_period"),
    (dict(measurement_period=np.inf), "measurement_period"),
    (dict(measurement_period=0.1, noise_std=-0.01), "noise_std"),
    (dict(measurement_period=0.1, noise_std=(0.1, -0.1, 0.0)), "noise_std"),
    (dict(measurement_period=0.1, noise_std=np.nan), "noise_std"),
    (dict(measurement_period=0.1, noise_std=(0.1, 0.2)), "noise_std"),
    (dict(noise_std=0.1), "noise_std")])
def test_bad_sampled_measurements_are_refused(kwargs, name):
    """Truth: the documented constraints (period finite > 0; noise std finite >= 0, one value
    or one per measured signal, and only on sampled measurements)."""
    with pytest.raises(ParameterError) as info:
        Implementation(**kwargs)
    assert info.value.parameter == name


# --- the generic plant's output-feedback loop ---------------------------------------------------
def generic_scenario(t_final=5.0, dt_out=0.02, **initial):
    """The generic plant's loop with the exact exponential ('expm'): the ideal run is exact
    and the sampled runs use it with zero-order hold without a method switch."""
    sc = generic_output_feedback_scenario(t_final, dt_out, **initial)
    return replace(sc, simulation=replace(sc.simulation, method="expm"))


@pytest.fixture(scope="module")
def generic_design():
    sc = generic_scenario()
    return sc, design_loop(sc, "output-feedback")


def sampled(sc, design, period, std=0.0, seed=0):
    return simulate_implemented(sc, "output-feedback", Implementation(
        measurement_period=period, noise_std=std, noise_seed=seed), design=design)


def test_sampled_loop_converges_to_the_ideal_loop_at_first_order(generic_design):
    """Truth: the ideal continuous-measurement run (simulate_scenario, exact expm); a
    zero-order hold of period p is an O(p) perturbation of it."""
    sc, design = generic_design
    ideal = simulate_scenario(sc, "output-feedback", design=design)
    X_ideal = ideal.dataset["X"].values
    dt = sc.simulation.dt_out
    errs = []
    for p in (dt, dt / 2, dt / 4):
        res = sampled(sc, design, p)
        assert res.t == pytest.approx(ideal.t)
        assert res.summary.implementation.measurement_period == p
        assert res.summary.implementation.control_period is None
        assert (res.trajectory.method, res.summary.time_method_requested) == ("expm-zoh",
                                                                              "expm")
        errs.append(np.abs(res.dataset["X"].values - X_ideal).max())
    errs = np.array(errs)
    orders = np.log2(errs[:-1] / errs[1:])
    assert np.all((orders > 0.8) & (orders < 1.3)), (errs, orders)
    # The sampled runs are close to, but not equal to, the ideal one.
    assert 0 < errs[-1] < 0.1 * np.abs(X_ideal).max()


def test_noisy_measurement(generic_design):
    """Truths: seeded reproducibility, superposition (the response to the noise is linear in
    its size), the noise on xi(0) alone differing from the noise on u(0) alone, the record
    carrying the noise, and boundedness of the closed loop under bounded-variance noise."""
    sc, design = generic_design
    sc = replace(sc, simulation=replace(sc.simulation, t_final=10.0))
    s = 0.05

    def run(std, seed=1):
        return sampled(sc, design, 0.02, std, seed)

    r1, r2, r3 = run((s, 0.0, 0.0)), run((s, 0.0, 0.0)), run((s, 0.0, 0.0), seed=2)
    assert np.array_equal(r1.trajectory.S, r2.trajectory.S)
    assert np.abs(r1.trajectory.S - r3.trajectory.S).max() > 1e-3
    rec = r1.summary.implementation
    assert (rec.noise_std, rec.noise_seed, rec.measurement_period) == ((s, 0.0, 0.0), 1, 0.02)
    # Superposition: same seed -> same standard normals; the response is linear in s.
    r0, r2s = run(0.0), run((2 * s, 0.0, 0.0))
    d1 = r1.trajectory.S - r0.trajectory.S
    d2 = r2s.trajectory.S - r0.trajectory.S
    assert np.abs(d2 - 2 * d1).max() < 1e-9 * np.abs(d2).max()
    # The channels are not mixed up: the same draws on u(0) move the loop differently.
    du = run((0.0, 0.0, s)).trajectory.S - r0.trajectory.S
    assert np.abs(du - d1).max() > 1e-3 * np.abs(d1).max()
    # Bounded: the noisy loop does not drift away.  (d0 = 0: the noise-free sampled loop
    # decays, though more slowly than the ideal one.)
    norm = np.linalg.norm(r1.trajectory.S, axis=1)
    assert norm.max() < 10 * norm[0]
    assert norm[-len(norm) // 4:].max() < norm[0]
    assert np.linalg.norm(r0.trajectory.S[-1]) < 0.2 * norm[0]


def test_the_default_radau_switches_to_the_held_exponential_and_says_so(generic_design):
    """Truths: the run with 'expm' asked for (the same integrator, so the same numbers), and
    the documented contract (a MethodSwitchWarning; the method used and the one asked for
    both recorded, in the summary and in the data file's attributes)."""
    sc, design = generic_design
    sc = replace(sc, simulation=replace(sc.simulation, t_final=1.0))
    radau = replace(sc, simulation=replace(sc.simulation, method="radau"))
    impl = Implementation(measurement_period=0.02, noise_std=0.01, noise_seed=3)
    with pytest.warns(MethodSwitchWarning, match="'expm-zoh'"):
        a = simulate_implemented(radau, "output-feedback", impl, design=design)
    b = simulate_implemented(sc, "output-feedback", impl, design=design)
    assert np.array_equal(a.trajectory.S, b.trajectory.S)
    s = a.summary
    assert (s.time_method, s.time_method_requested) == ("expm-zoh", "radau")
    assert b.summary.time_method_requested == "expm"
    assert a.dataset.attrs["time_method_requested"] == "radau"


def test_sampled_measurements_are_only_for_output_feedback_and_fit_the_cadence(generic_design):
    """Truth: the documented contract (the measurements feed the observer; the period and the
    output cadence need a common exact step; another design is refused)."""
    sc, design = generic_design
    with pytest.raises(ParameterError, match=r"'measurement_period'.*output-feedback"):
        check_implemented(sc, "state-feedback", Implementation(measurement_period=0.02))
    with pytest.raises(ParameterError, match=r"'measurement_period'.*common step"):
        check_implemented(sc, "output-feedback",
                          Implementation(measurement_period=0.02 * np.sqrt(2)))
    # 0.03 and dt_out = 0.02 have the common step 0.01: accepted.
    assert check_implemented(sc, "output-feedback",
                             Implementation(measurement_period=0.03)) == pytest.approx(0.01)
    with pytest.raises(ParameterError, match="'method'"):
        simulate_implemented(replace(sc, simulation=replace(sc.simulation, method="rk4")),
                             "output-feedback", Implementation(measurement_period=0.02),
                             design=design)
    with pytest.raises(ParameterError, match=r"'design'.*state-feedback"):
        simulate_implemented(sc, "state-feedback", Implementation(control_period=0.02),
                             design=design)
    with pytest.raises(ParameterError, match=r"'design'.*nx = 24.*nx = 16"):
        simulate_implemented(sc.with_overrides({"simulation": {"nx": 16}}), "output-feedback",
                             Implementation(measurement_period=0.02), design=design)
    with pytest.raises(ParameterError, match=r"'design'.*other \[design\] settings"):
        simulate_implemented(sc.with_overrides({"design": {"c1bar": 7.0}}), "output-feedback",
                             Implementation(measurement_period=0.02), design=design)
