"""Measurement model of the output-feedback loop: the sampled (zero-order-hold) propagator and
:class:`~thermobeam.design.observer.SampledMeasurement` (sampling, additive noise).

Independent truths used here: a piecewise ``scipy.integrate.solve_ivp`` integration of a tiny
LTI system with the held sample (for :func:`propagate_sampled`); the ideal
continuous-measurement run (``measurement=None``, exact expm) as the p -> 0 limit of the
sampled loop, with the first-order error of a zero-order hold; the plant's own xi(0, t) for
the recorded noisy samples; superposition (the loop is linear in the injected noise).
"""

import itertools
from dataclasses import replace

import numpy as np
import pytest
import scipy.integrate

from plants import generic_output_feedback_scenario
from thermobeam import ParameterError
from thermobeam.design.observer import MeasurementModel, SampledMeasurement
from thermobeam.numerics.simulate import MethodSwitchWarning, propagate_sampled
from thermobeam.runs.run import design_loop, simulate_scenario

# --- a tiny LTI system: x' = A x + G y_k, y_k = C x(t_k) + w(t_k) held on [t_k, t_k + p) ------
A3 = np.array([[-0.3, 1.0, 0.0], [-1.0, -0.2, 0.5], [0.2, 0.0, -1.5]])
G3 = np.array([[0.0, 0.4], [1.0, 0.0], [-0.3, 0.8]])
C3 = np.array([[1.0, 0.0, 0.5], [0.0, -1.0, 0.2]])
X3 = np.array([1.0, -0.5, 2.0])


def measure3(t, x):
    # time-dependent on purpose: the propagator must pass the sample time, not the step time
    return C3 @ x + np.array([0.3 * np.cos(2.0 * t), 0.1 * t])


def reference_sampled(t_final, dt_out, period):
    """solve_ivp (DOP853, tight tolerances) from breakpoint to breakpoint (sample and output
    times), with y re-sampled only at the sample times k * period."""
    n_samples = int(np.ceil(t_final / period - 1e-9))
    t_samples = period * np.arange(n_samples)
    t_out = dt_out * np.arange(round(t_final / dt_out) + 1)
    breaks = np.unique(np.round(np.r_[t_samples, t_out], 12))
    x, y = X3.copy(), None
    out, ys = {0.0: X3.copy()}, []
    for a, b in itertools.pairwise(breaks):
        if np.min(np.abs(t_samples - a)) < 1e-12:
            y = measure3(a, x)
            ys.append(y)
        sol = scipy.integrate.solve_ivp(lambda t, s, y=y: A3 @ s + G3 @ y, (a, b), x,
                                        method="DOP853", rtol=1e-13, atol=1e-15)
        x = sol.y[:, -1]
        out[round(b, 12)] = x.copy()
    S = np.array([out[round(t, 12)] for t in t_out])
    return t_out, S, t_samples, np.array(ys)


@pytest.mark.parametrize("ratio", [1.0, 2.0, 0.25, 3.0])
def test_propagate_sampled_matches_piecewise_solve_ivp(ratio):
    """Truth: piecewise solve_ivp with the held sample (independent of the Van Loan expm).

    period = ratio * dt_out; ratio 3 does not divide t_final (the last hold is cut short)."""
    t_final, dt_out = 2.0, 0.1
    period = ratio * dt_out
    tr = propagate_sampled(A3, G3, measure3, X3, t_final, dt_out, period)
    t_ref, S_ref, ty_ref, y_ref = reference_sampled(t_final, dt_out, period)
    assert tr.t == pytest.approx(t_ref, abs=1e-12)
    err = np.abs(tr.S - S_ref).max() / np.abs(S_ref).max()
    assert err < 1e-9, err
    assert tr.info["t_y"] == pytest.approx(ty_ref, abs=1e-12)
    assert np.abs(tr.info["y"] - y_ref).max() < 1e-9
    assert tr.info["period"] == period
    # Sanity of the truth itself: the hold matters at this period (not a trivially equal run).
    cont = scipy.integrate.solve_ivp(lambda t, s: (A3 + G3 @ C3) @ s, (0, t_final), X3,
                                     t_eval=t_ref, rtol=1e-12, atol=1e-14).y.T
    assert np.abs(cont - S_ref).max() > 1e-4


def test_propagate_sampled_rejects_bad_input():
    """Truth: the documented contract (period, dt_out whole multiples of one another; finite
    samples)."""
    for period in (0.15, 0.04, 0.0, -0.1, np.nan):
        with pytest.raises(ParameterError, match="period"):
            propagate_sampled(A3, G3, measure3, X3, 1.0, 0.1, period)

    def bad(t, x):
        return measure3(t, x) * (np.nan if t > 0.45 else 1.0)

    with pytest.raises(ParameterError, match="measurement") as info:
        propagate_sampled(A3, G3, bad, X3, 1.0, 0.1, 0.1)
    assert "0.5" in str(info.value)  # names the first bad sample time


@pytest.mark.parametrize("kwargs", [dict(period=0.0), dict(period=-0.1), dict(period=np.inf),
                                    dict(period=0.1, noise_std=-0.01),
                                    dict(period=0.1, noise_std=(0.1, -0.1, 0.0)),
                                    dict(period=0.1, noise_std=np.nan)])
def test_sampled_measurement_rejects_bad_parameters(kwargs):
    """Truth: the documented constraints (period finite > 0, noise std finite >= 0)."""
    with pytest.raises(ParameterError, match="measurement"):
        SampledMeasurement(**kwargs)


def test_sampled_measurement_rejects_noise_std_of_wrong_length():
    """Truth: the documented constraint (one value, or one per measured signal: 3)."""
    with pytest.raises(ParameterError, match="noise_std"):
        SampledMeasurement(period=0.1, noise_std=(0.1, 0.2))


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


def test_sampled_loop_converges_to_the_ideal_loop_at_first_order(generic_design):
    """Truth: the ideal continuous-measurement run (measurement=None, exact expm); a
    zero-order hold of period p is an O(p) perturbation of it."""
    sc, design = generic_design
    ideal = simulate_scenario(sc, "output-feedback", design=design)
    X_ideal = ideal.dataset["X"].values
    dt = sc.simulation.dt_out
    errs = []
    for p in (dt, dt / 2, dt / 4):
        res = simulate_scenario(sc, "output-feedback", design=design,
                                measurement=SampledMeasurement(period=p))
        assert res.t == pytest.approx(ideal.t)
        assert res.summary.measurement.period == p
        assert (res.trajectory.method, res.summary.time_method_requested) == ("expm-zoh",
                                                                              "expm")
        errs.append(np.abs(res.dataset["X"].values - X_ideal).max())
    errs = np.array(errs)
    orders = np.log2(errs[:-1] / errs[1:])
    assert np.all((orders > 0.8) & (orders < 1.3)), (errs, orders)
    # The sampled runs are close to, but not equal to, the ideal one.
    assert 0 < errs[-1] < 0.1 * np.abs(X_ideal).max()


def test_noisy_measurement(generic_design):
    """Truths: the plant's own xi(0, t) (the noise is the recorded sample minus it), seeded
    reproducibility, superposition (the response to the noise is linear in its size), and
    boundedness of the closed loop under bounded-variance noise."""
    sc, design = generic_design
    sc = replace(sc, simulation=replace(sc.simulation, t_final=10.0))
    s = 0.05

    def run(std, seed=1):
        return simulate_scenario(sc, "output-feedback", design=design,
                                 measurement=SampledMeasurement(period=0.02,
                                                                noise_std=(std, 0.0, 0.0),
                                                                seed=seed))

    r1, r2, r3 = run(s), run(s), run(s, seed=2)
    assert np.array_equal(r1.trajectory.S, r2.trajectory.S)
    assert np.abs(r1.trajectory.S - r3.trajectory.S).max() > 1e-3
    # Samples at t_k = k * period (= the output times but the last), noise only on xi(0).
    info = r1.trajectory.info
    assert info["t_y"] == pytest.approx(r1.t[:-1], abs=1e-12)
    ds = r1.dataset
    assert r1.plant.grid.x[0] == 0.0
    noise = info["y"][:, 0] - ds["xi"].values[:-1, 0]
    assert noise.std() == pytest.approx(s, rel=0.2)
    assert abs(noise.mean()) < 4 * s / np.sqrt(noise.size)
    C = sc.general.C[0]
    X = ds["X"].values[:-1]
    scale_CX = np.abs(X @ C).max()
    assert np.abs(info["y"][:, 1] - X @ C).max() < 1e-12 * scale_CX
    scale_u = np.abs(ds["u"].values[:, 0]).max()
    assert np.abs(info["y"][:, 2] - ds["u"].values[:-1, 0]).max() < 1e-12 * scale_u
    # Superposition: same seed -> same standard normals; the response is linear in s.
    r0, r2s = run(0.0), run(2 * s)
    d1 = r1.trajectory.S - r0.trajectory.S
    d2 = r2s.trajectory.S - r0.trajectory.S
    assert np.abs(d2 - 2 * d1).max() < 1e-9 * np.abs(d2).max()
    # Bounded: the noisy loop does not drift away.  (d0 = 0: the noise-free sampled loop
    # decays, though more slowly than the ideal one: at p = 0.02 its rate is about -0.43.)
    norm = np.linalg.norm(r1.trajectory.S, axis=1)
    assert norm.max() < 10 * norm[0]
    assert norm[-len(norm) // 4:].max() < norm[0]
    assert np.linalg.norm(r0.trajectory.S[-1]) < 0.2 * norm[0]


def test_the_default_radau_switches_to_the_held_exponential_and_says_so(generic_design):
    """Truths: the run with 'expm' asked for (the same integrator, so the same numbers), and
    the documented contract (a MethodSwitchWarning; the method used and the one asked for
    both recorded, in the summary and in the data file's attributes)."""
    sc, design = generic_design
    radau = replace(sc, simulation=replace(sc.simulation, method="radau", t_final=1.0))
    m = SampledMeasurement(period=0.02, noise_std=0.01, seed=3)
    with pytest.warns(MethodSwitchWarning, match="'expm-zoh'"):
        a = simulate_scenario(radau, "output-feedback", design=design, measurement=m)
    b = simulate_scenario(radau, "output-feedback", design=design, measurement=m,
                          method="expm")
    assert np.array_equal(a.trajectory.S, b.trajectory.S)
    s = a.summary
    assert (s.time_method, s.time_method_requested) == ("expm-zoh", "radau")
    assert b.summary.time_method_requested == "expm"
    assert a.dataset.attrs["time_method_requested"] == "radau"


def test_reused_measurement_repeats_its_noise(generic_design):
    """Truth: the documented contract (the noise restarts from the seed at every run)."""
    sc, design = generic_design
    m = SampledMeasurement(period=0.02, noise_std=0.01, seed=3)
    a = simulate_scenario(sc, "output-feedback", design=design, measurement=m)
    b = simulate_scenario(sc, "output-feedback", design=design, measurement=m)
    assert np.array_equal(a.trajectory.info["y"], b.trajectory.info["y"])


def test_measurement_of_wrong_size_is_named(generic_design):
    sc, design = generic_design

    class TwoSignals:
        period = 0.02

        def __call__(self, t, y):
            return y[:2]

    with pytest.raises(ParameterError, match=r"measurement.*returned 2 values"):
        simulate_scenario(sc, "output-feedback", design=design, measurement=TwoSignals())


def test_measurement_is_only_for_output_feedback(generic_design):
    """Truth: the documented contract (the measurement feeds the observer)."""
    sc, _ = generic_design
    for loop in ("state-feedback", "open"):
        with pytest.raises(ParameterError, match="measurement"):
            simulate_scenario(sc, loop, measurement=SampledMeasurement(period=0.02))


def test_bad_measurement_models_in_a_run(generic_design):
    """Truth: the documented contract (a MeasurementModel with a period, finite samples, the
    exact zero-order-hold integrator)."""
    sc, design = generic_design

    class NaNAfter:
        period = 0.02

        def __call__(self, t, y):
            return y * (np.nan if t > 0.5 else 1.0)

    assert isinstance(NaNAfter(), MeasurementModel)
    with pytest.raises(ParameterError, match="measurement"):
        simulate_scenario(sc, "output-feedback", design=design, measurement=NaNAfter())
    with pytest.raises(ParameterError, match="measurement"):
        simulate_scenario(sc, "output-feedback", design=design,
                          measurement=lambda t, y: y)  # no period
    with pytest.raises(ParameterError, match="method"):
        simulate_scenario(sc, "output-feedback", design=design, method="rk4",
                          measurement=SampledMeasurement(period=0.02))
    with pytest.raises(ParameterError, match="period"):
        simulate_scenario(sc, "output-feedback", design=design,
                          measurement=SampledMeasurement(period=0.03))


def test_the_implemented_loops_noisy_samples_are_the_sampled_measurements_run():
    """Two engines, one run: the sampled, noisy measurement of the ideal law
    (simulate_scenario with a SampledMeasurement: propagate_sampled) and the same sampling and
    noise as an implementation (Implementation(measurement_period, noise_std, noise_seed):
    simulate_loop's exact block steps).  Truth: each other, to round-off."""
    from thermobeam.robustness.implemented import simulate_implemented
    from thermobeam.robustness.loops import Implementation

    sc = generic_output_feedback_scenario(t_final=4.0, dt_out=0.05).with_overrides(
        {"simulation": {"method": "expm"}})
    for std in (0.0, 1e-2):
        a = simulate_scenario(sc, "output-feedback", measurement=SampledMeasurement(
            period=0.1, noise_std=std, seed=3))
        b = simulate_implemented(sc, "output-feedback", Implementation(
            measurement_period=0.1, noise_std=std, noise_seed=3))
        scale = np.abs(a.trajectory.S).max()
        assert np.abs(a.trajectory.S - b.trajectory.S).max() <= 1e-9 * scale, std
        assert np.allclose(a.dataset["X_hat"].values, b.dataset["X_hat"].values,
                           rtol=1e-9, atol=1e-12 * scale)
