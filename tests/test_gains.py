"""Appendix route of the control law (Appendices A-C) against the direct law (U-dir).

Independent truths (docs/theory/control_law.md §1, §4, §5):

* (U-dir) is derived from the definition of the dynamic boundary beta_t(1) = -c1bar beta(1) and
  uses no Appendix formula; on the probe state of the generic test plant
  (docs/theory/numerical_methods.md §5) it is -24.90290, the Richardson value of an independent
  second-order solver (``python scripts/independent_controller.py``).
* The printed errors in closed form: h3 gives Delta U = -c0 (1 - q1) eta(1)/q0 = -0.063476; the
  printed n-route misses by -0.3007 (h3, n4, n5 in closed form, N10 from the script).
* The identity h2 + h4 = -g2(1)/eps2 (= -0.08 here), from comparing the xi(0) coefficients of the
  corrected Appendix C route and of (U-dir).

The corrected Appendix routes must converge to (U-dir) with the kernel grid; the printed ones
must not."""

import numpy as np
import pytest

from plants import GENERIC_K, generic_plant
from thermobeam.design.gains import AppendixGains, State, u_direct
from thermobeam.design.kernels import inverse_kernels, solve_controller_kernels
from thermobeam.design.kernels.checks import ProbeState, plant_rates


def probe(sy):
    st = ProbeState.default(sy)
    return State(st.xi, st.eta, st.u, lambda y: plant_rates(sy, st, y)[0],
                 lambda y: plant_rates(sy, st, y)[1], lambda y: plant_rates(sy, st, y)[2],
                 st.X, st.d)


def _check(route: str, nxs=(48, 96)):
    sy = generic_plant()
    s = probe(sy)
    diffs = []
    for nx in nxs:
        ker = solve_controller_kernels(sy, GENERIC_K, nx=nx)
        inv = inverse_kernels(ker)
        ud = u_direct(ker, s, 3.0)
        assert ud == pytest.approx(-24.90290, abs=2e-5)  # scripts/independent_controller.py
        gains = AppendixGains(ker, inv, GENERIC_K, 3.0)
        # xi(0) coefficients of the corrected n-route and of (U-dir) agree (control_law.md §4)
        assert gains.h2 + gains.h4 == pytest.approx(-float(sy.g2(np.array(1.0))) / sy.eps2,
                                                    abs=1e-6)
        law = getattr(gains, f"u_{route}_route")
        printed = getattr(AppendixGains(ker, inv, GENERIC_K, 3.0, printed=True), f"u_{route}_route")
        diffs.append(abs(law(s) - ud))
        assert printed(s) - ud == pytest.approx(-0.0635 if route == "h" else -0.301, abs=3e-3)
    assert diffs[1] < 0.5 * diffs[0] and diffs[1] < 1e-4


def test_appendix_B_h_route_converges_to_the_direct_law_and_printed_h3_does_not():
    # measured: |U_h - U_dir| = 1.2e-4, 4.0e-5 at kernel nx = 48, 96; printed: -0.0635.
    _check("h")


@pytest.mark.manual
def test_appendix_C_n_route_converges_to_the_direct_law_and_printed_n_does_not():
    # measured: |U_n - U_dir| = 8.5e-5, 3.2e-5 at kernel nx = 48, 96; printed: -0.3008.
    # Slow (several minutes: nested quadrature of interpolated inverse kernels); run with
    # `pytest -m manual`.
    _check("n")
