"""The mismatched plant (thermobeam.robustness.mismatch).

Independent truths: the Euler–Bernoulli time scale omega0 = 1.8751^2 sqrt(E I/(rho A L^4))
gives theta = sqrt(1 + delta) for E and 1/sqrt(1 + delta) for rho; U_g = torque/(J* omega0^2)
gives the input scale 1/(1 + delta) for J; the disk damping c enters only c0 = 2 c/J of the
z-equation, so a mismatch in c changes only the z row of the operator, by the closed form.
"""

from __future__ import annotations

import numpy as np
import pytest

from thermobeam.errors import ParameterError
from thermobeam.robustness.loops import LinearLoop
from thermobeam.robustness.mismatch import blade_plant, general_plant, mismatched_loop
from thermobeam.runs.run import build_plant, design_loop
from thermobeam.runs.scenario import load_preset


@pytest.fixture(scope="module")
def paper16():
    sc = load_preset("paper")
    return sc, build_plant(sc, nx=16)


def test_time_and_input_scales_follow_the_scaling(paper16):
    sc, p = paper16
    assert blade_plant(sc, p.grid, {"E": 0.21}).theta == pytest.approx(1.1, rel=1e-12)
    assert blade_plant(sc, p.grid, {"rho": 0.21}).theta == pytest.approx(1 / 1.1, rel=1e-12)
    m = blade_plant(sc, p.grid, {"J": 0.25})
    assert m.theta == 1.0 and m.input_scale == pytest.approx(0.8, rel=1e-12)
    np.testing.assert_allclose(m.B, 0.8 * p.B, rtol=1e-12)


def test_disk_damping_changes_only_the_z_row_by_two_delta_c_over_J(paper16):
    sc, p = paper16
    m = blade_plant(sc, p.grid, {"c": 0.1})
    dA = m.A - p.A
    z = p.layout.z
    rows = np.flatnonzero(np.abs(dA).max(axis=1) > 0)
    assert rows.tolist() == [z]
    expected = 2 * 0.1 * sc.blade.c_nd / sc.blade.J_nd  # d c0, times z
    assert dA[z, z] == pytest.approx(expected, rel=1e-10)


def test_zero_mismatch_is_the_nominal_plant_and_bad_keys_are_named(paper16):
    sc, p = paper16
    np.testing.assert_array_equal(blade_plant(sc, p.grid, {}).A, p.A)
    np.testing.assert_array_equal(general_plant(sc.system, p.grid, {}).A, p.A)
    with pytest.raises(ParameterError, match=r"mismatch\.Young"):
        blade_plant(sc, p.grid, {"Young": 0.1})
    with pytest.raises(ParameterError, match=r"mismatch\.E"):
        blade_plant(sc, p.grid, {"E": -1.5})


def test_mismatched_loop_keeps_the_design_and_changes_the_rate():
    sc = load_preset("paper")
    plant = build_plant(sc, nx=24)
    d = design_loop(sc, "state-feedback", plant)
    lp = LinearLoop.from_design(d)
    assert lp.rate() == pytest.approx(d.rightmost_eigenvalue, abs=1e-8)
    off = mismatched_loop(lp, sc, plant.grid, {"c": 0.2})
    assert off.F is lp.F and off.plant is not None
    assert off.rate() != pytest.approx(lp.rate(), abs=1e-6)
