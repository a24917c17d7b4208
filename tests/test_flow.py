"""Piston-theory flow coefficients (thermobeam.model.flow; docs/theory/flow.md), against truths
computed here independently of the module:

* the dimensional force per length by hand from the SI numbers, with omega0, E I and k'GA
  recomputed from Table I in this file, and the coefficients converted back to newtons per
  metre through the paper's scaling P = P* L^3/(E I), varpi_t = upsilon*_t*/(L omega0);
* the projection onto upsilon by vector algebra (face normal, normal velocity, force vector);
* the energy sign: the power of the load for a test motion is negative (damping), and equals
  the dimensional power times the power unit E I omega0/L;
* the first-mode damping ratio from the single-mode equation eps q'' - k1 q' + q = 0;
* limits, the round trip through Blade.with_, and refused inputs.
"""

from __future__ import annotations

import math
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from thermobeam.errors import ParameterError
from thermobeam.model.blade import Blade
from thermobeam.model.flow import FlowConditions, piston_coefficients, real_blade_flow

# Table I, SI, written out again (not read from thermobeam.model.blade)
E, G, RHO_S, A, I, K_SHEAR, L = 200e9, 77.5e9, 7833.0, 0.005, 0.00013876, 0.53066, 1.0
EI = E * I
OMEGA0 = 1.8751040687119611**2 * math.sqrt(EI / (RHO_S * A * L**4))  # rad/s
KGA = K_SHEAR * G * A  # N
B2 = KGA * L**2 / EI  # dimensionless k'GA
EPS = RHO_S * OMEGA0**2 * L**2 / (K_SHEAR * G)  # rho/(k'G) = (omega0 L/c_shear)^2

FLOW = FlowConditions(mach=2.0, density=1.2, speed_of_sound=340.0, chord=0.4, stagger=30.0,
                      spanwise_fraction=0.1)


def hand_force_per_length(vel: float, slope: float) -> float:
    """f* [N/m] for section velocity vel [m/s] and slope [-], FLOW's numbers by hand.

    Both faces: (p_lower - p_upper) = -2 rho a v_n, times the chord; v_n = -sin(30°)
    (vel + W_s slope) with W_s = 0.1 * 2 * 340 = 68 m/s; the e_upsilon part of the normal is
    -sin(30°) again: -2 * 1.2 * 340 * 0.4 * 0.25 * (vel + 68 slope).
    """
    c_a = 2 * 1.2 * 340.0 * 0.4 * 0.25  # 81.6 N s/m^2
    return -c_a * (vel + 68.0 * slope)


def test_dimensional_force_matches_hand_computation():
    co = piston_coefficients(FLOW, Blade())
    assert co.damping_per_length == pytest.approx(81.6, rel=1e-12)
    assert co.slope_coefficient == pytest.approx(81.6 * 68.0, rel=1e-12)
    assert co.k1 == pytest.approx(-81.6 * OMEGA0 * L**2 / KGA, rel=1e-10)
    assert co.k2 == pytest.approx(-81.6 * 68.0 * L / KGA, rel=1e-10)
    for vel, slope in ((1.0, 0.0), (0.0, 1e-3), (-0.3, 2e-3)):
        varpi_t, varpi_x = vel / (L * OMEGA0), slope
        P = B2 * (co.k1 * varpi_t + co.k2 * varpi_x)  # (st0) times k'GA, units E I/L^3
        newton_per_metre = P * EI / L**3
        assert newton_per_metre == pytest.approx(hand_force_per_length(vel, slope), rel=1e-10)


@pytest.mark.parametrize("stagger", [0.0, 10.0, 30.0, 45.0, 72.5, 90.0])
def test_projection_by_vector_algebra(stagger):
    g = math.radians(stagger)
    e_ups = np.array([1.0, 0.0])  # in the plane of rotation (tangential), the model's upsilon
    chord = np.array([math.cos(g), math.sin(g)])  # chord at the stagger to the plane of rotation
    n = np.array([-chord[1], chord[0]])  # face normal
    rho, a, c, vel = 1.1, 330.0, 0.5, 0.7
    v_n = n @ (vel * e_ups)
    force = -2 * rho * a * c * v_n * n  # both faces, integrated over the chord
    flow = FlowConditions(mach=1.8, density=rho, speed_of_sound=a, chord=c, stagger=stagger)
    co = piston_coefficients(flow)
    assert -co.damping_per_length * vel == pytest.approx(force @ e_ups, abs=1e-12)


def test_power_of_the_load_is_negative_and_scales_to_watts():
    co = piston_coefficients(FLOW, Blade())
    x = np.linspace(0.0, 1.0, 2001)
    w = np.full_like(x, x[1] - x[0])
    w[[0, -1]] *= 0.5  # trapezoid weights
    for t in (0.0, 0.4, 1.3):
        # a test motion (Delta theta = 0, so varpi = upsilon): first-mode-like, nonzero at the tip
        varpi_t = np.cos(np.pi * x / 2) * math.cos(1.7 * t) + 0.3 * (1 - x) ** 2
        varpi_x = np.zeros_like(x)  # the k2 part is not sign-definite; here the k1 part alone
        P = B2 * (co.k1 * varpi_t + co.k2 * varpi_x)
        power = float(w @ (P * varpi_t))
        assert power < 0.0  # damping
        # dimensional: int -c_a (upsilon*_t*)^2 dx*, in watts per (E I omega0/L)
        ups_t = varpi_t * L * OMEGA0
        watts = float(w @ (-81.6 * ups_t**2)) * L
        assert power * EI * OMEGA0 / L == pytest.approx(watts, rel=1e-10)


def test_tip_spring_and_damper_have_the_model_signs():
    flow = replace(FLOW, tip_stiffness=2.0e6, tip_damping=150.0)
    co = piston_coefficients(flow, Blade())
    q1, q2 = -2.0e6 * L / KGA, -150.0 * OMEGA0 * L / KGA
    tip = (co.Q1, co.Q2)
    assert tip == pytest.approx((q1, q2), rel=1e-10)
    # power of the tip force b^2 (Q1 X + Q2 X_t) X_t (blade_model.md §8) against the damper's
    # -c_t (upsilon*_t)^2 and the spring's -k_t upsilon* upsilon*_t
    X, Xt = 0.01, 0.02
    tip_power = B2 * (co.Q1 * X + co.Q2 * Xt) * Xt * EI * OMEGA0 / L
    watts = -2.0e6 * (X * L) * (Xt * L * OMEGA0) - 150.0 * (Xt * L * OMEGA0) ** 2
    assert tip_power == pytest.approx(watts, rel=1e-10)
    assert B2 * co.Q2 * Xt**2 < 0.0  # a damper removes energy


def test_modal_damping_ratio_from_the_single_mode_equation():
    co = piston_coefficients(FLOW, Blade())
    # a mode of unit frequency (omega0): eps q'' + eps q = k1 q', roots of eps s^2 - k1 s + eps
    roots = np.roots([EPS, -co.k1, EPS])
    assert abs(roots[0]) == pytest.approx(1.0, rel=1e-12)
    zeta = -roots.real[0] / abs(roots[0])
    assert co.modal_damping_ratio == pytest.approx(zeta, rel=1e-9)
    assert co.modal_damping_ratio == pytest.approx(81.6 / (2 * RHO_S * A * OMEGA0), rel=1e-10)


def test_limits():
    base = piston_coefficients(FLOW)
    twice_rho = piston_coefficients(replace(FLOW, density=2.4))
    twice_a = piston_coefficients(replace(FLOW, speed_of_sound=680.0))
    assert twice_rho.k1 == pytest.approx(2 * base.k1, rel=1e-12)
    assert twice_rho.k2 == pytest.approx(2 * base.k2, rel=1e-12)
    assert twice_a.k1 == pytest.approx(2 * base.k1, rel=1e-12)
    assert twice_a.k2 == pytest.approx(4 * base.k2, rel=1e-12)  # rho a * (mach a)
    flat = piston_coefficients(replace(FLOW, stagger=0.0))
    assert flat.k1 == 0.0 and flat.k2 == 0.0 and flat.damping_per_length == 0.0
    chordwise = piston_coefficients(replace(FLOW, spanwise_fraction=0.0))
    assert chordwise.k2 == 0.0 and chordwise.k1 == base.k1
    # first-order piston theory: the damping term does not depend on the Mach number
    assert piston_coefficients(replace(FLOW, mach=5.0)).k1 == base.k1
    assert (base.Q1, base.Q2) == (0.0, 0.0)
    assert FLOW.linear_theory_ratio == pytest.approx(2 / math.sqrt(3), rel=1e-12)


def test_round_trip_through_the_scenario():
    blade = Blade()
    for flow in (FLOW, real_blade_flow(), replace(FLOW, tip_stiffness=1e5, tip_damping=50.0)):
        co = piston_coefficients(flow, blade)
        built = blade.with_(**co.as_scenario())
        assert isinstance(built, Blade)
        assert (built.scenario.k1, built.scenario.k2, built.scenario.Q1, built.scenario.Q2) == (
            co.k1, co.k2, co.Q1, co.Q2)
        built.mixed_system()


def test_real_blade_flow_is_the_isa_fan_tip():
    f = real_blade_flow()
    T = 288.15 / (1 + 0.2 * 0.36)
    a = math.sqrt(1.4 * 287.05287 * T)
    assert f.speed_of_sound == pytest.approx(a, rel=1e-12)
    assert f.density == pytest.approx(101325.0 * (T / 288.15) ** 3.5 / (287.05287 * T),
                                      rel=1e-12)
    assert f.mach == pytest.approx(math.hypot(0.6 * a, 450.0) / a, rel=1e-12)
    assert f.stagger == pytest.approx(math.degrees(math.atan(0.6 * a / 450.0)), rel=1e-12)
    assert f.mach > 1 and f.spanwise_fraction == 0.0 and f.chord == 0.5
    with pytest.raises(ParameterError, match=r"\[flow\] mach"):
        real_blade_flow(tip_speed=200.0)  # subsonic relative flow


def test_the_numbers_quoted_in_the_docs_are_the_codes():
    text = (Path(__file__).resolve().parents[1] / "docs" / "theory" / "flow.md").read_text(
        encoding="utf-8")
    f, co = real_blade_flow(), piston_coefficients(real_blade_flow())
    values = {"mach": f.mach, "density": f.density, "speed_of_sound": f.speed_of_sound,
              "stagger": f.stagger, "k1": co.k1, "k2": co.k2, "Q1": co.Q1, "Q2": co.Q2,
              "damping_per_length": co.damping_per_length,
              "modal_damping_ratio": co.modal_damping_ratio}
    for name, value in values.items():
        m = re.search(rf"^\| `{name}` \|[^|]*\| ([-+0-9.e]+) \|", text, re.M)
        assert m, f"docs/theory/flow.md quotes no value for {name}"
        quoted = m.group(1)
        digits = len(quoted.split("e")[0].replace("-", "").replace(".", "").lstrip("0"))
        assert float(quoted) == pytest.approx(value, rel=10.0 ** (1 - max(digits, 1)),
                                              abs=0.0 if value else 1e-300), name


BAD = [
    ("mach", 0.5), ("mach", 1.0), ("mach", float("nan")), ("mach", float("inf")),
    ("mach", "2"), ("mach", True),
    ("density", -1.0), ("density", 0.0), ("density", float("nan")), ("density", float("inf")),
    ("speed_of_sound", -340.0), ("speed_of_sound", float("nan")),
    ("speed_of_sound", float("inf")),
    ("chord", 0.0), ("chord", float("nan")), ("chord", float("inf")),
    ("stagger", -5.0), ("stagger", 95.0), ("stagger", float("nan")), ("stagger", float("inf")),
    ("spanwise_fraction", 1.5), ("spanwise_fraction", float("nan")),
    ("spanwise_fraction", float("-inf")),
    ("tip_stiffness", float("nan")), ("tip_stiffness", float("inf")),
    ("tip_damping", float("nan")), ("tip_damping", 1j),
]


@pytest.mark.parametrize(("key", "value"), BAD)
def test_bad_inputs_name_their_key(key, value):
    kwargs = {"mach": 2.0, "density": 1.2, "speed_of_sound": 340.0, "chord": 0.4,
              "stagger": 30.0, key: value}
    with pytest.raises(ParameterError) as err:
        FlowConditions(**kwargs)
    assert err.value.parameter == f"[flow] {key}"
    assert f"[flow] {key}" in str(err.value)


def test_wrong_argument_types_are_refused():
    with pytest.raises(ParameterError, match="FlowConditions"):
        piston_coefficients({"mach": 2.0})
    with pytest.raises(ParameterError, match="a Blade"):
        piston_coefficients(FLOW, blade="Table I")
