"""The independent reference scripts under scripts/ reproduce the values the tests assert.

The scripts share no code with thermobeam (docs/theory/numerical_methods.md §6); these tests
tie the constants stored in the test suite to them. The two second-order kernel solvers take
10-20 s each and are marked ``manual``.
"""

from __future__ import annotations

import importlib.util
import sys
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from plants import CONSTANT_REFERENCE
from test_blade import INDEPENDENT_NUMBERS

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


def load(name: str):
    if str(SCRIPTS) not in sys.path:
        sys.path.insert(0, str(SCRIPTS))
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_constant_case_reference_is_the_exact_rational_solution():
    vals, _, change = load("constant_case_exact").solve()
    assert change < 1e-20
    assert vals["k(1,1)"] == Fraction(-40, 41)
    for key, want in CONSTANT_REFERENCE.items():
        assert round(float(vals[key]), 10) == want, key


def test_blade_numbers_are_the_closed_forms():
    v = load("blade_numbers").numbers()
    for key, want in INDEPENDENT_NUMBERS.items():
        assert v[key] == pytest.approx(want, rel=5e-6), key
    assert v["u0(0)"] == pytest.approx(-150194.4, abs=0.05)
    si = load("blade_numbers").numbers("si")
    assert si["c"] == pytest.approx(5.33242e-4, rel=1e-5)
    assert si["c0"] == pytest.approx(1.44158e-4, rel=1e-5)


@pytest.mark.manual
def test_independent_controller_reproduces_U_dir_and_the_printed_n_route_error():
    ic = load("independent_controller")
    P = ic.generic_plant()
    res = {N: ic.law_values(P, ic.GENERIC_K, ic.GENERIC_C1BAR, ic.solve_kernels(P, ic.GENERIC_K, N))
           for N in (100, 200)}
    rich = {k: ic.richardson(res[100][k], res[200][k]) for k in ("U_dir", "dU_N10", "h2+h4")}
    assert rich["U_dir"] == pytest.approx(-24.90290, abs=1e-5)  # tests/test_gains.py
    assert rich["h2+h4"] == pytest.approx(-0.08, abs=1e-6)
    cf = ic.closed_form_parts(P)
    total = cf["dU_h3"] + cf["dU_n4"] + cf["dU_n5"] + rich["dU_N10"]
    assert total == pytest.approx(-0.301, abs=3e-3)  # tests/test_gains.py (n-route)
    assert cf["dU_h3"] == pytest.approx(-0.0635, abs=3e-3)  # tests/test_gains.py (h-route)


@pytest.mark.manual
def test_independent_observer_reproduces_the_gains():
    io = load("independent_observer")
    P = io.generic_plant()
    for diagonal, want in (("corrected", (6.9058, 0.6122, 6.2055)),
                           ("printed", (7.0386, 0.4998, 6.4317))):
        g = io.richardson(io.solve(P, 2.0, 100, diagonal)["gains"],
                          io.solve(P, 2.0, 200, diagonal)["gains"])
        assert np.allclose(g, want, atol=1e-4), (diagonal, g)
    a, b = io.L_d_closed_form()
    assert (a, b) == pytest.approx((3.1159, 1.8841), abs=5e-5)
