"""Appendix route of the control law (Appendices A-C) against the direct law (U-dir).

Independent truth: (U-dir) of control-audit §3.1 is derived from the definition of the
dynamic boundary beta_t(1) = -c1bar beta(1) and uses no Appendix formula; on the audit's probe
state of the generic test plant it is -24.90292 (control-audit §3.4, an independent
implementation).  The corrected Appendix routes must converge to it with the kernel grid; the
printed ones must not (h3 erratum: Delta U = -0.063; h3 + n4 + n5 + N10: Delta U = -0.30)."""

import numpy as np
import pytest

from plants import GENERIC_K, generic_plant
from thermobeam.gains import AppendixGains, State, u_direct
from thermobeam.kernels import inverse_kernels, solve_controller_kernels
from thermobeam.kernels.checks import ProbeState, plant_rates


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
        assert ud == pytest.approx(-24.90292, abs=2e-5)  # control-audit §3.4
        law = getattr(AppendixGains(ker, inv, GENERIC_K, 3.0), f"u_{route}_route")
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
