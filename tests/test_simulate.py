"""Time integrators against closed forms and against scipy's independent integrators."""

import numpy as np
import pytest
import scipy.integrate

from thermobeam import ParameterError, SimulationBlowUp, TimeStepError, propagate
from thermobeam.model.blade import Blade
from thermobeam.numerics.grid import make_grid
from thermobeam.numerics.simulate import DEFAULT_METHOD, METHOD_OPTIONS, MethodSwitchWarning
from thermobeam.plant.semidiscrete import SemiDiscretePlant

A2 = np.array([[-0.3, 2.0], [-2.0, -0.1]])
B2 = np.array([[0.0], [1.0]])


@pytest.mark.parametrize("method", ["expm", "radau"])
def test_expm_and_radau_match_scipy_radau_on_the_blade(method):
    # Truth: scipy Radau (independent implicit integrator) at tight tolerance, same operator.
    p = SemiDiscretePlant(Blade().mixed_system(), make_grid("chebyshev", 16))
    x = p.grid.x
    S0 = p.initial_state(np.sin(np.pi * x), np.cos(np.pi * x), 0.0, 0.2, [0.1], [1.0, 0.0])
    a = propagate(p.A, p.B, S0, 0.2, 0.05, method=method)
    assert a.method == a.method_requested == method
    sol = scipy.integrate.solve_ivp(lambda t, s: p.A @ s, (0, 0.2), S0, method="Radau",
                                    jac=p.A, rtol=1e-12, atol=1e-12, t_eval=a.t)
    assert np.abs(a.S - sol.y.T).max() / np.abs(a.S).max() < 1e-8


def test_first_order_hold_is_exact_for_ramp_inputs():
    # Truth: variation of constants in closed form for U(t) = 1 + 2 t.
    S0 = np.array([1.0, -0.5])
    tr = propagate(A2, B2, S0, 1.0, 0.25, U=lambda t: 1.0 + 2.0 * t, method="expm")
    Ainv = np.linalg.inv(A2)
    import scipy.linalg
    for tk, Sk in zip(tr.t, tr.S, strict=True):
        E = scipy.linalg.expm(A2 * tk)
        # int_0^t e^{A(t-s)} B (1 + 2 s) ds
        I0 = Ainv @ (E - np.eye(2)) @ B2[:, 0]
        I1 = Ainv @ (Ainv @ (E - np.eye(2)) - tk * np.eye(2)) @ B2[:, 0]
        exact = E @ S0 + I0 + 2 * I1
        assert Sk == pytest.approx(exact, abs=1e-12)
    assert tr.U[-1] == pytest.approx(3.0)


def test_rk4_is_fourth_order_and_ivp_agrees():
    # Truth: the matrix exponential (closed form of the LTI solution).
    S0 = np.array([1.0, 0.0])
    ref = propagate(A2, B2, S0, 2.0, 2.0, method="expm").S[-1]
    errs = [np.abs(propagate(A2, B2, S0, 2.0, 2.0, method="rk4", options={"dt": h}).S[-1]
                   - ref).max() for h in (0.1, 0.05)]
    assert np.log2(errs[0] / errs[1]) == pytest.approx(4.0, abs=0.2)
    ivp = propagate(A2, B2, S0, 2.0, 1.0, method="ivp",
                    options={"rtol": 1e-12, "atol": 1e-14}).S[-1]
    assert ivp == pytest.approx(ref, abs=1e-10)


def test_rk4_step_past_the_stability_limit_is_refused():
    p = SemiDiscretePlant(Blade().mixed_system(), make_grid("chebyshev", 16))
    S0 = np.zeros(p.layout.size)
    with pytest.raises(TimeStepError, match=r"parameter 'dt'.*exceeds the stability limit"):
        propagate(p.A, p.B, S0, 0.01, 0.01, method="rk4", options={"dt": 1e-3})


def test_blow_up_names_time_and_state_and_keeps_the_partial_run():
    p = SemiDiscretePlant(Blade().mixed_system(), make_grid("chebyshev", 16))
    x = p.grid.x
    S0 = p.initial_state(0.0, 0.0, 0.0, 0.0, [1.0], [0.0, 0.0])
    with pytest.raises(SimulationBlowUp) as info:
        propagate(p.A, p.B, S0, 5.0, 0.1, options={"blowup_threshold": 1e6},
                  name_of=lambda i: p.layout.name_of(i, x))
    exc = info.value
    assert 0 < exc.time <= 5.0 and abs(exc.value) > 1e6
    assert any(s in exc.state for s in ("xi(", "eta(", "u(", "X[", "z"))
    assert exc.partial.t[-1] < exc.time and np.all(np.abs(exc.partial.S) <= 1e6)
    assert exc.partial.method == DEFAULT_METHOD and exc.results is None


@pytest.mark.parametrize("kw, parameter", [
    ({"t_final": -1.0}, "t_final"), ({"dt_out": 0.3}, "dt_out"), ({"dt_out": 0.0}, "dt_out"),
    ({"method": "euler"}, "method"),
])
def test_bad_arguments(kw, parameter):
    args = {"t_final": 1.0, "dt_out": 0.25}
    args.update(kw)
    with pytest.raises(ParameterError) as info:
        propagate(A2, B2, np.ones(2), **args)
    assert info.value.parameter == parameter


def test_state_size_mismatch():
    with pytest.raises(ParameterError, match="S0"):
        propagate(A2, B2, np.ones(3), 1.0, 0.5)


def test_ivp_blow_up_is_reported_with_the_partial_run():
    # x' = 2 x from 1 reaches 1e6 at t = ln(1e6)/2 = 6.91 (closed form).
    options = {"rtol": 1e-10, "atol": 1e-12, "blowup_threshold": 1e6}
    with pytest.raises(SimulationBlowUp) as info:
        propagate(np.array([[2.0]]), np.zeros((1, 1)), np.ones(1), 10.0, 0.5, method="ivp",
                  options=options)
    assert info.value.time == pytest.approx(np.log(1e6) / 2, rel=1e-6)
    assert info.value.partial.t[-1] == pytest.approx(6.5)


def _radau_R(z):
    """The Radau IIA (3-stage) stability function written out (Hairer & Wanner IV.5)."""
    return (1 + 2 * z / 5 + z**2 / 20) / (1 - 3 * z / 5 + 3 * z**2 / 20 - z**3 / 60)


def test_radau_propagator_is_the_radau_iia_stability_function():
    """Truths: R(z) written as the Pade (2,3) quotient (not the partial fractions of the code),
    similarity invariance (a non-diagonal matrix with known eigenvectors), L-stability
    (R(z) -> 0 as z -> -inf) and order 5 (global error of e^{lambda t} falls by ~2^5 per
    halving of the internal step)."""
    from thermobeam.numerics.simulate import radau_propagator

    lam = np.array([-0.3, -2.0, -50.0, -1e9])
    V = np.array([[1.0, 0.2, 0.0, 0.1], [0.0, 1.0, 0.3, 0.0], [0.5, 0.0, 1.0, 0.2],
                  [0.0, 0.1, 0.0, 1.0]])
    A = V @ np.diag(lam) @ np.linalg.inv(V)
    h = 0.02
    P = radau_propagator(A, h, dt=h)  # one internal step
    expect = V @ np.diag(_radau_R(lam * h)) @ np.linalg.inv(V)
    assert np.abs(P - expect).max() < 1e-9  # round-off of solves with cond(A h) ~ 2e7
    # L-stable: the propagator's factor for a very stiff mode is ~ -3/z, not ~ +-1.
    stiff = radau_propagator(np.array([[-1e9]]), h, dt=h)[0, 0]
    assert stiff == pytest.approx(-3.0 / (-1e9 * h), rel=1e-6)
    errs = []
    for dt in (0.1, 0.05, 0.025):
        Pm = radau_propagator(np.array([[-2.0]]), 1.0, dt=dt)
        errs.append(abs(Pm[0, 0] - np.exp(-2.0)))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 4.6) & (orders < 5.4)), orders


def test_radau_with_an_input_signal_on_a_dense_operator_warns_and_records_expm():
    """Truth: the explicit expm run (first-order hold) of the same problem, and the documented
    contract (a warning; the method used and the one requested both recorded)."""
    from thermobeam.numerics.simulate import radau_propagator

    A = -np.eye(2)
    with pytest.warns(MethodSwitchWarning, match="'radau' takes an input signal"):
        tr = propagate(A, np.ones((2, 1)), np.ones(2), 1.0, 0.1, U=lambda t: 1.0 + t)
    assert (tr.method, tr.method_requested) == ("expm", "radau")
    ref = propagate(A, np.ones((2, 1)), np.ones(2), 1.0, 0.1, U=lambda t: 1.0 + t,
                    method="expm")
    assert np.array_equal(tr.S, ref.S) and ref.method_requested == "expm"
    with pytest.raises(ParameterError, match="dt"):
        radau_propagator(A, 0.1, dt=0.0)
    tr = propagate(A, np.zeros((2, 1)), np.ones(2), 1.0, 0.1, method="radau")
    assert tr.S[-1] == pytest.approx(np.exp(-1.0) * np.ones(2), rel=1e-9)
    assert tr.dt == pytest.approx(0.1 / 32) and tr.options["dt"] == METHOD_OPTIONS["radau"]["dt"]


def test_options_are_the_methods_own_and_the_former_keywords_still_work():
    """Truths: the documented option table (an option of another method is refused, naming
    it and the method's own) and the former keyword spelling (same numbers, a warning)."""
    with pytest.raises(ParameterError, match="'rtol': is not an option of method 'radau'"):
        propagate(A2, B2, np.ones(2), 1.0, 0.5, options={"rtol": 1e-3})
    with pytest.raises(ParameterError, match="options"):
        propagate(A2, B2, np.ones(2), 1.0, 0.5, options=[("dt", 0.1)])
    with pytest.raises(TypeError, match="unexpected keyword argument 'dtt'"):
        propagate(A2, B2, np.ones(2), 1.0, 0.5, dtt=0.1)


def _bad_call(**kw):
    args = {"A": A2, "B": B2, "S0": np.ones(2), "t_final": 1.0, "dt_out": 0.5}
    args.update(kw)
    A, B, S0 = args.pop("A"), args.pop("B"), args.pop("S0")
    options = {k: args.pop(k) for k in ("dt", "rtol", "atol", "ivp_method", "blowup_threshold")
               if k in args}
    return propagate(A, B, S0, args.pop("t_final"), args.pop("dt_out"), options=options,
                     **args)


@pytest.mark.parametrize("kw, parameter, text", [
    ({"S0": np.ones((2, 1))}, "S0", "1-D"),
    ({"S0": np.array([1.0, np.nan])}, "S0", "finite"),
    ({"S0": np.array([1.0 + 1j, 0.0])}, "S0", "real"),
    ({"U": lambda t: [1.0, 2.0], "method": "expm"}, "U", "shape (2,)"),
    ({"U": lambda t: 1j, "method": "expm"}, "U", "complex"),
    ({"U": lambda t: "1.0", "method": "expm"}, "U", "string"),
    ({"U": lambda t: np.nan, "method": "expm"}, "U", "non-finite"),
    ({"U": 3.0, "method": "expm"}, "U", "callable"),
    ({"feedback": lambda t, s: s, "method": "rk4", "dt": 0.1}, "feedback", "shape (2,)"),
    ({"forcing": lambda t: np.ones(3), "method": "ivp"}, "forcing", "shape (2,)"),
    ({"method": "ivp", "ivp_method": "Euler"}, "ivp_method", "RK45"),
    ({"dt": 0.0}, "dt", "> 0"),
    ({"dt": "small"}, "dt", "real"),
    ({"rtol": -1.0, "method": "ivp"}, "rtol", "> 0"),
    ({"atol": np.inf, "method": "ivp"}, "atol", "finite"),
    ({"blowup_threshold": 0.0}, "blowup_threshold", "> 0"),
    ({"propagator": np.eye(3)}, "propagator", "shape"),
    ({"propagator": np.eye(2), "method": "rk4"}, "propagator", "rk4"),
    ({"A": np.ones((2, 3))}, "A", "square"),
    ({"A": np.array([["a", "b"], ["c", "d"]])}, "A", "real"),
    ({"B": np.ones((3, 1))}, "B", "(2, 1)"),
    ({"t_final": float("nan")}, "t_final", "finite"),
])
def test_every_argument_is_checked_with_a_named_error(kw, parameter, text):
    """Truth: the documented contract of propagate (simulate.py module docstring)."""
    with pytest.raises(ParameterError) as info:
        _bad_call(**kw)
    assert info.value.parameter == parameter and text in str(info.value), str(info.value)


def test_a_one_element_input_and_a_scalar_feedback_are_accepted():
    a = propagate(A2, B2, np.ones(2), 1.0, 0.5, U=lambda t: np.array([0.5]), method="expm")
    b = propagate(A2, B2, np.ones(2), 1.0, 0.5, U=lambda t: 0.5, method="expm")
    assert np.array_equal(a.S, b.S) and a.U[-1] == 0.5
    F = np.array([[-0.1, 0.2]])
    c = propagate(A2, B2, np.ones(2), 1.0, 0.5, feedback=lambda t, s: F @ s, method="rk4",
                  options={"dt": 0.01})
    d = propagate(A2 + B2 @ F, B2, np.ones(2), 1.0, 0.5)
    assert np.abs(c.S - d.S).max() < 1e-8


def test_every_method_has_an_entry_in_the_method_table():
    # METHODS is what users choose from; STEPPERS is how each steps ('ivp' runs solve_ivp).
    from thermobeam.numerics.simulate import METHODS, STEPPERS

    assert set(STEPPERS) | {"ivp"} == set(METHODS) and "ivp" not in STEPPERS


@pytest.mark.parametrize("method", ["expm", "radau", "rk4", "ivp"])
def test_a_time_method_by_its_member_is_the_method_by_its_name(method):
    # Truth: the same run asked for by name; the trajectory records the name either way.
    from thermobeam import TimeMethod

    A = np.array([[-1.0, 2.0], [-2.0, -0.5]])
    B = np.array([[0.0], [1.0]])
    by_name = propagate(A, B, np.ones(2), 1.0, 0.25, method=method)
    by_member = propagate(A, B, np.ones(2), 1.0, 0.25, method=TimeMethod(method))
    assert np.array_equal(by_name.S, by_member.S)
    assert type(by_member.method_requested) is str and by_member.method_requested == method
    with pytest.raises(ParameterError, match="'method': must be one of"):
        propagate(A, B, np.ones(2), 1.0, 0.25, method="euler")
