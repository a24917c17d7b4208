"""Every public design function checks its inputs and the paper's assumptions up front, with one
ParameterError naming the parameter at fault.

Independent truths: the conditions as the paper states them (A + B K Hurwitz (gstx), L_z > c0
(eq:Lz), A - L_x C and A_d - L_d q Hurwitz, Assumption 1 on A_d, Assumption 2's
controllability and observability, c1bar > 0 (eq:beta1)); placed poles are compared with
eig(A + B K) computed here.  Kernel solves are at nx = 24 on the constant-coefficient plant
(0.1 s), except the design-cache test, which needs two solves of the generic plant."""

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from mms import generic_test_plant_coefficients
from plants import (
    CONSTANT_K,
    GENERIC_K,
    constant_plant,
    generic_output_feedback_scenario,
    generic_plant,
)
from thermobeam import MixedSystem, ParameterError, SemiDiscretePlant, make_grid
from thermobeam.design.control import (
    c1bar_sufficient_bound,
    design_K,
    design_state_feedback,
    direct_state_feedback,
)
from thermobeam.design.gains import AppendixGains, State, u_direct
from thermobeam.design.kernels import (
    design_observer,
    inverse_kernels,
    observer_gains,
    solve_controller_kernels,
    solve_observer_kernels,
)
from thermobeam.design.kernels.observer import place_L_d, place_L_x
from thermobeam.design.kernels.power_series import solve_power_series


def refused(parameter: str, call, *args, match: str | None = None, **kwargs) -> ParameterError:
    """``call(*args, **kwargs)`` raises a ParameterError for ``parameter``, named in the message."""
    with pytest.raises(ParameterError, match=match) as info:
        call(*args, **kwargs)
    assert info.value.parameter == parameter
    assert f"'{parameter}'" in str(info.value)
    return info.value


@pytest.fixture(scope="module")
def const_kernels():
    return solve_controller_kernels(constant_plant(), CONSTANT_K, nx=24)


def _no_solve(*args, **kwargs):
    raise AssertionError("a kernel solve started before the parameters were checked")


# --- K: pole placement and a given K --------------------------------------------------------------
@pytest.mark.parametrize("poles", [[-1.0, -2.0], [-1 + 2j, -1 - 2j], [-0.5, -7.25]])
def test_placed_poles_are_the_requested_ones(poles):
    sy = generic_plant()
    K = design_K(sy, poles=poles)
    assert K.shape == (1, 2) and K.dtype == float
    lam = np.linalg.eigvals(sy.A + sy.B @ K)  # the paper's sign: A + B K (gstx)
    assert np.sort_complex(lam) == pytest.approx(np.sort_complex(np.asarray(poles, complex)),
                                                 abs=1e-10)


@pytest.mark.parametrize("poles, match", [
    ([-1 + 1j, -2.0], "conjugate"), ([-1.0, -1.0], "distinct"), ([np.nan, -1.0], "finite"),
    ([-1.0], "2 entries"), ([1.0, -2.0], "left half-plane"), ("-1, -2", "poles"),
    ([-1.0, None], "poles"), ([True, False], "poles"),
])
def test_bad_poles_are_refused_by_name(poles, match):
    refused("poles", design_K, generic_plant(), poles=poles, match=match)


def test_pole_placement_errors_of_python_control_are_wrapped(monkeypatch):
    import control

    def place(A, B, p):
        raise ValueError("scipy says no")

    monkeypatch.setattr(control, "place", place)
    err = refused("poles", design_K, generic_plant(), poles=[-1.0, -2.0], match="scipy says no")
    assert isinstance(err.__cause__, ValueError)
    refused("L_x_poles", place_L_x, generic_plant(), [-3.0, -4.0], match="scipy says no")


def test_inaccurate_placement_is_refused(monkeypatch):
    import control

    monkeypatch.setattr(control, "place", lambda A, B, p: np.zeros((1, A.shape[0])))
    refused("poles", design_K, generic_plant(), poles=[-1.0, -2.0], match="inaccurate")


@pytest.mark.parametrize("K, match", [
    ([[-3.0, -2.5, 1.0]], "shape"), ([[-3.0], [-2.5]], "shape"), ([[-3.0 + 0j, -2.5]], "complex"),
    ([[np.nan, -2.5]], "finite"), ("-3 -2.5", "string"), ([[0.0, 0.0]], "Hurwitz"),
])
def test_a_bad_K_is_refused_by_name(K, match):
    refused("K", design_K, generic_plant(), K=K, match=match)


def test_uncontrollable_pair_is_refused():
    sy = MixedSystem(eps1=1, eps2=1, kappa0=1, q0=1, q1=1, A=[[1.0]], B=[[0.0]], C=[[1]],
                     p2=[[0]], q=[[1]], Ad=[[0]])
    refused("(A, B)", design_K, sy, poles=[-1.0], match="controllable")


# --- controller kernels ---------------------------------------------------------------------------
def test_solve_controller_kernels_refuses_K_with_A_plus_BK_not_Hurwitz(const_kernels):
    sy = constant_plant()  # A = 0, B = 1: eig(A + B K) = K
    err = refused("K", solve_controller_kernels, sy, [[0.5]], nx=24, match="Hurwitz")
    assert "gstx" in str(err) and "0.5" in str(err)  # the eigenvalue is in the message
    refused("K", solve_controller_kernels, sy, [[0.0]], nx=24)  # on the axis: not Hurwitz
    refused("K", solve_controller_kernels, sy, [[1.0]], nx=24, method="power-series")
    # a valid K passes, and the kernels carry it: gamma(0) = -K (kerLGmab)
    assert float(const_kernels.gamma(0.0)[0]) == pytest.approx(-CONSTANT_K[0, 0], abs=1e-14)
    assert const_kernels.info["system_fingerprint"] == sy.fingerprint()


@pytest.mark.parametrize("kwargs, parameter", [
    ({"method": "spectral"}, "method"), ({"nx": 20}, "nx"), ({"nx": 2000}, "nx"),
    ({"nx": 24.5}, "nx"), ({"nx": True}, "nx"), ({"nx": "48"}, "nx"),
    ({"order": 4}, "order"), ({"order": 3, "nx": 15}, "nx"), ({"tol": -1.0}, "tol"),
    ({"max_iter": 0}, "max_iter"), ({"n_modes": 24 * 15 + 1}, "n_modes"),
    ({"corner_levels": -1}, "corner_levels"), ({"anderson": 1.5}, "anderson"),
    ({"_variant": "printed"}, "_variant"), ({"tolerance": 1e-9}, "tolerance"),
    ({"method": "power-series", "degree": 17}, "degree"),
    ({"method": "power-series", "bc_weight": 0.0}, "bc_weight"),
    ({"method": "power-series", "corner_levels": 0}, "corner_levels"),
])
def test_solve_controller_kernels_checks_its_parameters(kwargs, parameter):
    kwargs = {"nx": 24, **kwargs}
    refused(parameter, solve_controller_kernels, constant_plant(), CONSTANT_K, **kwargs)


def test_kernel_entry_points_check_their_arguments():
    refused("system", solve_controller_kernels, "blade", CONSTANT_K, nx=24)
    refused("K", solve_power_series, constant_plant(), [[1.0]], nx=24)
    refused("degree", solve_power_series, constant_plant(), CONSTANT_K, nx=24, degree=0)
    refused("kernels", inverse_kernels, SimpleNamespace(k=None))


# --- state-feedback law ---------------------------------------------------------------------------
def test_law_refuses_kernels_of_another_system_or_K(const_kernels):
    grid = make_grid("chebyshev", 16)
    plant = SemiDiscretePlant(constant_plant(), grid)
    direct_state_feedback(plant, const_kernels, CONSTANT_K, 3.0)  # the matching design passes
    other = SemiDiscretePlant(constant_plant(c1=1.6), grid)  # same K, another c1
    refused("kernels", direct_state_feedback, other, const_kernels, CONSTANT_K, 3.0,
            match="another system")
    refused("K", direct_state_feedback, plant, const_kernels, [[-3.0]], 3.0,
            match="solved for")
    refused("K", direct_state_feedback, plant, const_kernels, [[1.0]], 3.0, match="Hurwitz")
    refused("c1bar", direct_state_feedback, plant, const_kernels, CONSTANT_K, 0.0)
    refused("c1bar", direct_state_feedback, plant, const_kernels, CONSTANT_K, 1 + 0j)
    refused("route", direct_state_feedback, plant, const_kernels, CONSTANT_K, 3.0, route="ode")
    refused("kernels", direct_state_feedback, plant, SimpleNamespace(k=len), CONSTANT_K, 3.0)
    refused("plant", direct_state_feedback, constant_plant(), const_kernels, CONSTANT_K, 3.0)


@pytest.mark.parametrize("kwargs, parameter", [
    ({"c1bar": -1.0}, "c1bar"), ({"route": "ode"}, "route"), ({"kernel_nx": 10}, "kernel_nx"),
    ({"kernel_method": "fem"}, "kernel_method"), ({"K_poles": [-1.0, -2.0]}, "K_poles"),
    ({"K_poles": [2.0]}, "K_poles"), ({"K": [[1.0]]}, "K"), ({"K_poles": None}, "K"),
])
def test_design_state_feedback_checks_everything_before_solving(patch_everywhere, kwargs,
                                                                 parameter):
    import thermobeam.design.kernels

    patch_everywhere(thermobeam.design.kernels, "solve_controller_kernels", _no_solve)
    plant = SemiDiscretePlant(constant_plant(), make_grid("chebyshev", 16))
    kwargs = {"K_poles": [-1.0], **kwargs}
    refused(parameter, design_state_feedback, plant, **kwargs)


def test_c1bar_bound_checks_K_and_Q1():
    sy = generic_plant()
    refused("K", c1bar_sufficient_bound, sy, [[0.0, 0.0]], match="Hurwitz")
    refused("Q1", c1bar_sufficient_bound, sy, GENERIC_K, Q1=[[1.0, 2.0], [0.0, 1.0]],
            match="symmetric")
    refused("Q1", c1bar_sufficient_bound, sy, GENERIC_K, Q1=-np.eye(2), match="positive")


def test_appendix_gains_check_their_inputs(const_kernels):
    inv = inverse_kernels(const_kernels)
    other = inverse_kernels(solve_controller_kernels(constant_plant(), CONSTANT_K, nx=24))
    refused("inverse", AppendixGains, const_kernels, other, CONSTANT_K, 3.0)
    refused("K", AppendixGains, const_kernels, inv, [[-3.0]], 3.0, match="solved for")
    refused("c1bar", AppendixGains, const_kernels, inv, CONSTANT_K, 0.0)
    refused("printed", AppendixGains, const_kernels, inv, CONSTANT_K, 3.0, printed="yes")
    refused("kernels", AppendixGains, SimpleNamespace(), inv, CONSTANT_K, 3.0)
    s = State(*(lambda y: 0 * y,) * 6, np.zeros(1), np.zeros(1))
    refused("c1bar", u_direct, const_kernels, s, -1.0)
    refused("s", u_direct, const_kernels, {"xi": 0}, 3.0)


# --- observer -------------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, parameter, match", [
    ({"L_z": 0.6}, "L_z", "eq:Lz"), ({"L_z": -1.0}, "L_z", "c0"), ({"L_z": "4"}, "L_z", None),
    ({"L_x_poles": [-3.0, -3.0]}, "L_x_poles", "distinct"),
    ({"L_x_poles": [-3.0, 1.0]}, "L_x_poles", "left half-plane"),
    ({"L_d_poles": [-2 + 1j, -3.0]}, "L_d_poles", "conjugate"),
    ({"L_d_poles": [-2.0]}, "L_d_poles", "2 entries"),
    ({"nx": 2}, "nx", None), ({"nx": 24.5}, "nx", None),
    ({"max_iter": 0}, "max_iter", None), ({"method": "lu"}, "method", None),
    ({"solver": "lu"}, "solver", "option"),
])
def test_design_observer_checks_everything_before_solving(monkeypatch, kwargs, parameter, match):
    import thermobeam.design.kernels.observer as obs

    sy = generic_plant()  # c0 = 0.6
    if parameter in ("max_iter", "method"):  # checked by the kernel solver itself, first thing
        refused(parameter, design_observer, sy, nx=6, **kwargs, match=match)
        return
    monkeypatch.setattr(obs, "solve_observer_kernels", _no_solve)
    refused(parameter, design_observer, sy, **kwargs, match=match)


def test_observer_assumptions_are_checked_before_solving(monkeypatch):
    import thermobeam.design.kernels.observer as obs

    monkeypatch.setattr(obs, "solve_observer_kernels", _no_solve)
    coeffs = generic_test_plant_coefficients()
    refused("(A, C)", design_observer, MixedSystem(**{**coeffs, "C": [[0.0, 0.0]]}),
            match="observable")
    refused("(Ad, q)", design_observer, MixedSystem(**{**coeffs, "q": [[0.0, 0.0]]}),
            match="observable")
    refused("Ad", design_observer, MixedSystem(**{**coeffs, "Ad": [[-1.0, 0.0], [0.0, 0.0]]}),
            match="Assumption 1")
    refused("Ad", place_L_d, MixedSystem(**{**coeffs, "Ad": [[0.0, 1.0], [0.0, 0.0]]}),
            [-2.0, -3.0], match="diagonalisable")


def test_observer_gains_refuse_kernels_of_another_system():
    sy = generic_plant()
    k = solve_observer_kernels(sy, 3.6, 6)
    Lx, Ld = place_L_x(sy, [-3.0, -4.0]), place_L_d(sy, [-2.0, -3.0])
    observer_gains(generic_plant(), k, Lx, Ld)  # equal content, another object: accepted
    other = MixedSystem(**{**generic_test_plant_coefficients(), "f22": 0.3})
    refused("kernels", observer_gains, other, k, Lx, Ld, match="another system")
    refused("L_x", observer_gains, sy, k, [[0.0], [0.0]], Ld, match="Hurwitz")
    refused("L_d", observer_gains, sy, k, Lx, [[1j], [0.0]], match="complex")
    refused("L_z", solve_observer_kernels, sy, sy.c0, 6, match="eq:Lz")
    refused("system", solve_observer_kernels, None, 3.6, 6)


# --- design caches --------------------------------------------------------------------------------
def _f22_scenarios():
    """The generic output-feedback scenario and one that differs only in f22 (K unchanged)."""
    a = generic_output_feedback_scenario()
    coeffs = generic_test_plant_coefficients()
    b = replace(a, general=MixedSystem(**{**coeffs, "f22": lambda x, y: 0.5 * np.exp(x - y)}))
    return a, b


def test_study_design_key_follows_the_system_content():
    from thermobeam.runs.study import _design_key

    a, b = _f22_scenarios()
    assert np.array_equal(design_K(a.system, poles=a.design.K_poles),
                          design_K(b.system, poles=b.design.K_poles))
    assert _design_key(a) != _design_key(b)
    assert _design_key(a) == _design_key(generic_output_feedback_scenario())  # rebuilt: equal
    assert _design_key(a) != _design_key(replace(a, design=replace(a.design, c1bar=4.0)))


def test_design_loop_cache_does_not_share_kernels_between_systems():
    from thermobeam.runs.run import design_loop

    a, b = _f22_scenarios()
    cache: dict = {}
    da = design_loop(a, "state-feedback", cache=cache)
    db = design_loop(b, "state-feedback", cache=cache)
    assert np.array_equal(da.controller.K, db.controller.K)  # the same K ...
    assert db.controller.kernels is not da.controller.kernels  # ... but b's own kernels
    assert db.controller.kernels.info["system_fingerprint"] == b.system.fingerprint()
    assert sum(1 for key in cache if key[0] == "kernels") == 2
    assert da.controller.kernels is design_loop(a, "state-feedback", cache=cache).controller.kernels
