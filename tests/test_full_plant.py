"""A design on a plant with its own state (LinearLoop.on_plant) and the slender design on the
full Timoshenko plant (thermobeam.robustness.full_plant).

Truths: a change of coordinates of the plant (P = T S) changes no rate, margin or trajectory
of any implementation, so every number must equal the nominal loop's; the loop matrix of a
scalar plant fed by the estimate error, assembled by hand; the slender plant as mu -> 0 (the
full plant's eigenvalues near the slender design's converge, at an observed order in mu).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from thermobeam.errors import ParameterError
from thermobeam.plant.timoshenko import TimoshenkoModel, TimoshenkoPlant
from thermobeam.robustness.full_plant import full_plant_loop, full_state_from_slender
from thermobeam.robustness.loops import Implementation, LinearLoop, SimulatedPlant, simulate_loop
from thermobeam.robustness.margins import delay_margin_nyquist
from thermobeam.runs.run import build_plant, design_loop, state_feedback_design
from thermobeam.runs.scenario import paper_scenario


def _small_loop() -> LinearLoop:
    """A 3-state unstable plant with 2 measurements, pole-placed law and observer."""
    A = np.array([[0.5, 1.0, 0.0], [0.0, 0.2, 1.0], [0.3, -0.4, 0.1]])
    B = np.array([[0.0], [0.0], [1.0]])
    C = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    F = -scipy.signal.place_poles(A, B, [-1.0, -1.5, -2.0]).gain_matrix
    L = scipy.signal.place_poles(A.T, C.T, [-3.0, -3.5, -4.0]).gain_matrix.T
    return LinearLoop("small", A, B, C, F, np.arange(3), L=L, A_o=A - L @ C)


def _transformed(lp: LinearLoop) -> LinearLoop:
    T = np.array([[2.0, 0.3, 0.0], [0.0, -1.0, 0.5], [0.4, 0.0, 1.5]])
    Ti = np.linalg.inv(T)
    return lp.on_plant(SimulatedPlant(T @ lp.A @ Ti, T @ lp.B, lp.C @ Ti, projection=Ti,
                                      keep=np.arange(3)))


IMPLEMENTATIONS = [Implementation(), Implementation(control_period=0.05),
                   Implementation(control_period=0.05, measurement_period=0.05),
                   Implementation(measurement_period=0.05), Implementation(input_delay=0.1),
                   Implementation(measurement_delay=0.1)]


@pytest.mark.parametrize("options", [{}, {"observer_input": "applied"},
                                     {"measurement_hold": "predictor"},
                                     {"filter_bandwidth": 20.0}])
@pytest.mark.parametrize("impl", IMPLEMENTATIONS)
def test_a_change_of_plant_coordinates_changes_no_rate(impl, options):
    lp = _small_loop().with_options(**options)
    tp = _transformed(lp)
    assert tp.rate(impl) == pytest.approx(lp.rate(impl), rel=1e-9, abs=1e-11)


def test_a_change_of_plant_coordinates_changes_no_trajectory_or_margin():
    lp = _small_loop()
    tp = _transformed(lp)
    T = np.linalg.inv(tp.plant.projection)
    z0 = np.r_[0.3, -0.2, 0.5, 0.1, 0.0, -0.1]
    for impl in (Implementation(control_period=0.05), Implementation(input_delay=0.1),
                 Implementation(measurement_delay=0.1)):
        a = simulate_loop(lp, impl, z0, 2.0, u_max=0.5 if impl.sampled else None)
        b = simulate_loop(tp, impl, np.r_[T @ z0[:3], z0[3:]], 2.0,
                          u_max=0.5 if impl.sampled else None)
        assert np.allclose(b.U, a.U, rtol=1e-9, atol=1e-12)
        assert np.allclose(b.z[:, 3:], a.z[:, 3:], rtol=1e-9, atol=1e-12)  # the error e
        assert np.allclose(b.z[:, :3] @ tp.plant.projection.T, a.z[:, :3], atol=1e-11)
    for ch in ("input", "measurement"):
        a, b = delay_margin_nyquist(lp, ch), delay_margin_nyquist(tp, ch)
        assert a.found and b.found and b.value == pytest.approx(a.value, rel=1e-8)


def test_a_plant_fed_by_the_estimate_error_has_the_hand_assembled_loop_matrix():
    # x' = a x + b U + g e, U = f x_hat = f (x + e); observer with l: e' = (a - l) e - g e.
    a, b, f, lg, g = 0.4, 1.2, -2.0, 3.0, 0.7
    one = np.array([[1.0]])
    lp = LinearLoop("s", a * one, b * one, one, f * one, np.array([0]), L=lg * one,
                    A_o=(a - lg) * one)
    fed = lp.on_plant(SimulatedPlant(a * one, b * one, one, from_error=g * one))
    M = fed.generator()
    assert np.allclose(M, [[a + b * f, b * f + g], [0.0, a - lg - g]], rtol=1e-15)
    with pytest.raises(ParameterError, match="from_error"):
        LinearLoop("s", a * one, b * one, one, f * one, np.array([0])).on_plant(
            SimulatedPlant(a * one, b * one, one, from_error=g * one))


# --- the blade ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def blade_loops():
    sc = paper_scenario()
    plant = build_plant(sc, nx=24)
    d = design_loop(sc, "output-feedback", plant)
    return sc, plant, LinearLoop.from_design(state_feedback_design(d)), LinearLoop.from_design(d)


def test_full_plant_loop_validates_its_arguments(blade_loops):
    sc, plant, sf, of = blade_loops
    base = TimoshenkoModel.from_blade(sc.blade)
    with pytest.raises(ParameterError, match="u1_source"):
        full_plant_loop(sf, plant, base, u1_source="estimate")
    with pytest.raises(ParameterError, match="u1_source"):
        full_plant_loop(of, plant, base.with_(root="free-moment"), u1_source="estimate")
    with pytest.raises(ParameterError, match="u1_source"):
        full_plant_loop(of, plant, base, u1_source="observer")
    other = build_plant(sc, nx=20)
    with pytest.raises(ParameterError, match="share the grid"):
        full_plant_loop(sf, other, base)


def test_slender_design_on_the_full_plant_converges_as_mu_tends_to_zero(blade_loops):
    # With the matched root damper the full-plant eigenvalue next to the slender loop's
    # rightmost one converges as mu -> 0, its increments shrinking like sqrt(mu) (the damper
    # sqrt(mu) Phi_t(1)); the limit differs from the slender loop by the discretisation
    # difference of the two plants, amplified by the loop's eigenvalue condition number.
    sc, plant, sf, of = blade_loops
    base = TimoshenkoModel.from_blade(sc.blade)
    for lp in (sf, of):
        ev = np.linalg.eigvals(lp.generator())
        lam_s = ev[np.argmax(ev.real)]
        near = []
        for mu in (1e-10, 1e-12, 1e-14):
            fl = full_plant_loop(lp, plant, base.with_(mu=mu, root_damping=np.sqrt(mu)))
            e = np.linalg.eigvals(fl.generator())
            near.append(e[np.argmin(np.abs(e - lam_s))])
        steps = np.abs(np.diff(near))
        assert steps[1] < steps[0] / 5 and steps[1] < 1e-3, (near, steps)


def test_full_state_from_slender_keeps_the_physical_fields(blade_loops):
    # Truth: the slender state's own physical reconstruction (thermobeam.plant.physics) and the
    # full plant's Riemann variables read back with varpi_t = (r + l)/(2 s) etc.
    from thermobeam.plant.physics import Reconstruction

    sc, plant, _, _ = blade_loops
    ini = sc.initial_values()
    S0 = plant.initial_state(ini["xi0"], ini["eta0"], ini["u0"], ini["z0"], ini["X0"],
                             ini["d0"])
    fp = TimoshenkoPlant(TimoshenkoModel.from_blade(sc.blade), plant.grid)
    P0 = full_state_from_slender(S0, plant, sc.blade, fp)
    rec = Reconstruction(sc.blade, plant)
    s = fp.model.s
    N = plant.grid.N
    vt = (fp.E_r + fp.E_l) @ P0 / (2 * s)
    assert np.allclose(vt[1:N], rec.varpi_t(S0)[1:N], rtol=1e-12, atol=1e-12)
    assert np.allclose((fp.E_p - fp.E_q)[1:N] @ P0 / 2, rec.Phi_x(S0)[1:N], rtol=1e-12,
                       atol=1e-9)
    assert P0[fp.layout.X] == S0[plant.layout.X][0] and P0[fp.layout.Y] == 0.0


def test_the_matched_damper_makes_the_root_non_reflecting(blade_loops):
    # Truth: p(1) = ((1 - k/m) q(1) + 2 u1) / (1 + k/m) no longer depends on the incoming q(1)
    # when k = m = sqrt(mu); a bad mu is refused naming it.
    from thermobeam.robustness.full_plant import model_at

    sc, plant, _, _ = blade_loops
    base = TimoshenkoModel.from_blade(sc.blade)
    mo = model_at(base, 0.01, matched_damper=True)
    assert mo.root_damping == pytest.approx(0.1, rel=1e-15) and mo.mu == 0.01
    fp = TimoshenkoPlant(mo.with_(root="free-moment"), plant.grid)
    L, N = fp.layout, plant.grid.N
    assert np.all(fp.E_p[N, L.q] == 0.0)
    assert model_at(base, 0.01).root_damping == 0.0
    with pytest.raises(ParameterError, match="mu"):
        model_at(base, -1.0)
