"""Gain scheduling (thermobeam.design.schedule, thermobeam.studies.schedule, ``thermobeam
schedule``).

Independent truths: polynomial interpolation is exact for a polynomial of degree below the
nodes on each axis (uniqueness of the interpolant), and the error for an analytic function
falls geometrically with the nodes; the law (U-dir) is affine in c1bar (q0 U = -c1bar beta(1)
+ terms without c1bar), so two nodes reproduce a direct design at any c1bar to round-off, and
K does not depend on c1bar at all; direct designs at points the schedule was not built on;
a constant operating point, for which the ramp is the exponential of one loop; the file read
back against the table in memory.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg

import thermobeam as tb
from plants import generic_output_feedback_scenario
from thermobeam.cli import main
from thermobeam.design.schedule import GainSchedule, ScheduleAxis
from thermobeam.errors import ConfigError, ParameterError
from thermobeam.runs.run import design_loop, initial_loop_state
from thermobeam.studies.schedule import (
    build_schedule,
    check_axes,
    check_schedule,
    held_out_points,
    loop_rightmost,
    open_schedule,
    operating_ramp,
    scenario_at,
    write_schedule,
)


def small_blade():
    """The paper's blade on a small grid (plant nx 16, kernels on 48): a design in 0.2 s."""
    return tb.load_preset("paper", design={"kernel_nx": 48, "observer_nx": 8},
                          simulation={"nx": 16})


# --- the interpolant ------------------------------------------------------------------------
def table_of(f, axes):
    """f(theta_1, ..., theta_d) -> (rows, cols) at every node, as a node array."""
    grids = np.meshgrid(*(a.points() for a in axes), indexing="ij")
    values = np.array([f(*p) for p in zip(*(g.ravel() for g in grids), strict=True)])
    return values.reshape(*(a.nodes for a in axes), *values.shape[1:])


def test_a_polynomial_of_lower_degree_is_reproduced_exactly():
    """Truth: the interpolant of degree < nodes per axis is unique, so a polynomial of that
    degree is its own interpolant (to round-off)."""
    axes = (ScheduleAxis("scenario.Q1", 0.5, 2.0, 5), ScheduleAxis("blade.E", 1.8e11, 2.2e11, 3))

    def f(a, e):
        e = e / 1e11
        return np.array([[a**4 - 3 * a * e**2 + 1.0, 2.0 * e - a**3 * e]])

    g = GainSchedule(axes, table_of(f, axes), table_of(lambda a, e: np.array([[a]]), axes))
    rng = np.random.default_rng(1)
    for p in zip(rng.uniform(0.5, 2.0, 20), rng.uniform(1.8e11, 2.2e11, 20), strict=True):
        got = g.at(p)
        np.testing.assert_allclose(got.F, f(*p), rtol=1e-12, atol=1e-12)
        assert got.K[0, 0] == pytest.approx(p[0], rel=1e-14)
        assert got.B_y is None
    # at a node, the node's value; by key as by position
    node = (axes[0].points()[1], axes[1].points()[2])
    assert np.array_equal(g.at(node).F, g.F[1, 2])
    assert np.array_equal(g.at({"scenario.Q1": node[0], "blade.E": node[1]}).F, g.F[1, 2])


def test_the_error_for_an_analytic_function_falls_geometrically():
    """Truth: exp(a) cos(2 b), analytic: the interpolation error on Chebyshev-Lobatto nodes
    falls geometrically with their number."""
    def f(a, b):
        return np.array([[np.exp(a) * np.cos(2 * b)]])

    pts = np.random.default_rng(2).uniform(0, 1, (30, 2))
    errors = []
    for n in (4, 8, 12):
        axes = (ScheduleAxis("design.c1bar", 0.0, 1.0, n), ScheduleAxis("scenario.Q1", 0, 1, n))
        g = GainSchedule(axes, table_of(f, axes), table_of(f, axes))
        errors.append(max(abs(g.at(p).F[0, 0] - f(*p)[0, 0]) for p in pts))
    assert errors[2] < 1e-9 and errors[1] < 1e-2 * errors[0] and errors[2] < 1e-3 * errors[1]


@pytest.mark.parametrize(("point", "match"), [
    ((2.5,), r"'scenario.Q1': lies outside"), ((0.4,), "outside"), ((1.0, 2.0), "needs 1"),
    ({"scenario.Q2": 1.0}, "no axis"), ({}, "needs a value"), ((np.nan,), "scenario.Q1")])
def test_a_point_outside_the_box_or_malformed_is_refused(point, match):
    """Truth: the documented contract (no extrapolation; one value per axis)."""
    axes = (ScheduleAxis("scenario.Q1", 0.5, 2.0, 3),)
    g = GainSchedule(axes, np.zeros((3, 1, 4)), np.zeros((3, 1, 1)))
    with pytest.raises(ParameterError, match=match):
        g.at(point)


@pytest.mark.parametrize(("kwargs", "match"), [
    (dict(key="Q1", low=0, high=1, nodes=3), "section.name"),
    (dict(key="scenario.Q1", low=1, high=1, nodes=3), "must exceed"),
    (dict(key="scenario.Q1", low=0, high=np.inf, nodes=3), "scenario.Q1 high"),
    (dict(key="scenario.Q1", low=0, high=1, nodes=1), "scenario.Q1 nodes"),
    (dict(key="scenario.Q1", low=0, high=1, nodes=66), "scenario.Q1 nodes")])
def test_bad_axes_are_refused(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        ScheduleAxis(**kwargs)


# --- schedules of designs -------------------------------------------------------------------
def test_the_law_is_affine_in_c1bar_so_two_nodes_are_exact():
    """Truth: (U-dir) is affine in c1bar and K does not depend on it: a two-node schedule
    equals the direct design at held-out c1bar to round-off; the loop's rightmost eigenvalue
    with the scheduled law on the direct design's plant is the direct design's."""
    sc = small_blade()
    axes = (ScheduleAxis("design.c1bar", 5.0, 15.0, 2),)
    table = build_schedule(sc, "state-feedback", axes)
    result = check_schedule(table, held_out_points(axes, 2, seed=3))
    assert result.met and result.max_error < 1e-11
    for r in result.points:
        assert r.K_error == 0.0 and r.B_y_error is None
        assert r.rightmost_scheduled == pytest.approx(r.rightmost_direct, abs=1e-6)
    assert table.rightmost.shape == (2,) and table.loop == "state-feedback"


def test_the_blades_schedule_in_k1_converges_geometrically_and_is_checked_held_out():
    """Truth: direct designs at points the schedule was not built on; the error falls by
    orders of magnitude from 2 to 5 to 9 nodes (the gains are analytic in k1), and the check
    does fail a schedule too coarse for the target."""
    sc = small_blade()
    points = held_out_points((ScheduleAxis("scenario.k1", 0.5, 1.5, 2),), 2, seed=0)
    errors, met = [], []
    for n in (2, 5, 9):
        table = build_schedule(sc, "state-feedback", (ScheduleAxis("scenario.k1", 0.5, 1.5, n),))
        result = check_schedule(table, points)
        errors.append(result.max_error)
        met.append(result.met)
    assert errors[2] < 1e-3 * errors[1] < 1e-3 * errors[0] and errors[2] < 1e-6, errors
    assert met == [False, False, True]
    assert (table.schedule.discretisation, table.schedule.nx) == ("chebyshev", 16)


def test_the_output_feedback_schedule_carries_the_observer_injection():
    """Truth: direct output-feedback designs at held-out L_z margins (the observer's B_y
    changes with it; the law does not)."""
    sc = generic_output_feedback_scenario()
    axes = (ScheduleAxis("design.L_z_margin", 2.0, 4.0, 7),)
    table = build_schedule(sc, "output-feedback", axes)
    assert table.schedule.B_y.shape[:2] == (7, table.schedule.F.shape[-1])
    result = check_schedule(table, held_out_points(axes, 2, seed=1))
    for r in result.points:
        assert r.F_error < 1e-12 and r.B_y_error is not None and r.B_y_error < 1e-6
        assert r.rightmost_scheduled == pytest.approx(r.rightmost_direct, abs=1e-6)
    # the injection does change across the box (a schedule that could not be constant)
    assert np.abs(table.schedule.B_y[0] - table.schedule.B_y[-1]).max() > 1e-3


def test_loop_rightmost_is_the_design_spectrum_for_the_direct_gains():
    """Truth: the direct design's own spectrum (LoopSpectrum), for both loops, and with a
    slow observer, whose error operator A_o (the design's, not A - B_y C_y) decides it."""
    from thermobeam.studies.schedule import _gains

    sc = generic_output_feedback_scenario()
    slow = sc.with_overrides({"design": {"L_x_poles": [-0.2, -0.3]}})
    for s, loop in ((sc, "state-feedback"), (sc, "output-feedback"),
                    (slow, "output-feedback")):
        d = design_loop(s, loop)
        assert loop_rightmost(s, _gains(d)) == pytest.approx(
            d.spectrum.rightmost_eigenvalue, abs=1e-8)
    sp = design_loop(slow, "output-feedback").spectrum
    assert sp.observer_error_rightmost > sp.state_feedback_rightmost + 0.5


def test_bad_schedules_are_refused_before_any_design(patch_everywhere):
    """Truth: the documented contract (sections a plant or a design reads; each key once;
    a design count limit; every corner a valid scenario, its error naming the key)."""
    import thermobeam.studies.schedule

    def no_design(*a, **k):
        raise AssertionError("designed before the axes were checked")

    patch_everywhere(thermobeam.studies.schedule, "design_loop", no_design)
    sc = small_blade()
    ax = ScheduleAxis("scenario.k1", 0.5, 1.5, 3)
    with pytest.raises(ParameterError, match="a key of"):
        build_schedule(sc, "state-feedback", (ScheduleAxis("simulation.nx", 10, 20, 3),))
    with pytest.raises(ParameterError, match="twice"):
        build_schedule(sc, "state-feedback", (ax, ax))
    with pytest.raises(ParameterError, match="at most 5000"):
        build_schedule(sc, "state-feedback", (ScheduleAxis("scenario.k1", 0.5, 1.5, 65),
                                              ScheduleAxis("scenario.k2", 0.5, 1.5, 65),
                                              ScheduleAxis("scenario.Q1", 0.5, 1.5, 2)))
    with pytest.raises(ParameterError, match=r"\[blade\] E"):
        build_schedule(sc, "state-feedback", (ScheduleAxis("blade.E", -1.0, 2e11, 3),))
    with pytest.raises(ConfigError, match="unknown key 'kk1'"):
        build_schedule(sc, "state-feedback", (ScheduleAxis("scenario.kk1", 0.5, 1.5, 3),))
    with pytest.raises(ParameterError, match="loop"):
        check_axes(sc, "open", (ax,))
    # between the corners: Q1 = 0 makes C X = 0, so X is not observable at the middle node
    with pytest.raises(ParameterError, match="observable"):
        build_schedule(sc, "output-feedback", (ScheduleAxis("scenario.Q1", -1.0, 1.0, 3),))
    with pytest.raises(ParameterError, match=r"'design\.kernel_nx' is not a real number"):
        build_schedule(sc, "state-feedback", (ScheduleAxis("design.kernel_nx", 40, 60, 3),))
    with pytest.raises(ParameterError, match="no \\[flow\\] section"):
        build_schedule(sc, "state-feedback", (ScheduleAxis("flow.mach", 2.0, 3.0, 3),))
    with pytest.raises(ParameterError, match="loss_factor"):  # the slender plant drops it
        build_schedule(sc, "state-feedback", (ScheduleAxis("damping.loss_factor", 0, 0.01, 2),))


def test_the_file_reads_back_the_same_schedule(tmp_path):
    """Truth: the table in memory (bit for bit at any point); a file whose nodes are not its
    axes' is refused."""
    sc = generic_output_feedback_scenario()
    axes = (ScheduleAxis("design.L_z_margin", 2.0, 4.0, 3),
            ScheduleAxis("design.c1bar", 1.0, 3.0, 2))
    table = build_schedule(sc, "output-feedback", axes)
    files = write_schedule(table, None, tmp_path / "s")
    assert sorted(f.name for f in files) == ["schedule.json", "schedule.nc"]
    back = open_schedule(tmp_path / "s" / "schedule.nc")
    for p in ((2.3, 1.7), (4.0, 1.0)):
        a, b = table.schedule.at(p), back.at(p)
        assert np.array_equal(a.F, b.F) and np.array_equal(a.B_y, b.B_y)
        assert np.array_equal(a.K, b.K)
    summary = json.loads((tmp_path / "s" / "schedule.json").read_text())
    assert summary["designs"] == 6 and summary["check"] is None
    assert [a["key"] for a in summary["axes"]] == ["design.L_z_margin", "design.c1bar"]
    import xarray as xr

    with xr.open_dataset(tmp_path / "s" / "schedule.nc") as ds:
        bad = ds.load().assign_coords(axis0=ds.axis0.values * 1.01)
    bad.to_netcdf(tmp_path / "bad.nc")
    with pytest.raises(ParameterError, match="not its Chebyshev-Lobatto points"):
        open_schedule(tmp_path / "bad.nc")
    bad.drop_vars("F").assign_coords(axis0=ds.axis0.values).to_netcdf(tmp_path / "noF.nc")
    with pytest.raises(ParameterError, match=r"noF\.nc: not a thermobeam schedule"):
        open_schedule(tmp_path / "noF.nc")
    (tmp_path / "text.nc").write_text("not netCDF")
    with pytest.raises(ParameterError, match=r"text\.nc: cannot be read"):
        open_schedule(tmp_path / "text.nc")
    assert (back.discretisation, back.nx) == ("chebyshev", 24)


def test_a_constant_operating_point_is_one_loops_exponential():
    """Truth: with start == end the plant never changes, so both runs are
    expm((A + B F) t) S0 (scipy's expm, not the ramp's balanced propagator), and the
    scheduled and frozen gains are the same."""
    sc = small_blade()
    axes = (ScheduleAxis("scenario.Q1", 0.5, 1.5, 3),)
    table = build_schedule(sc, "state-feedback", axes)
    run = operating_ramp(table, (1.0,), (1.0,), 0.5, 2, outputs_per_segment=2)
    assert run.norm_scheduled == run.norm_frozen
    assert run.t == pytest.approx([0.0, 0.125, 0.25, 0.375, 0.5])
    s = scenario_at(sc, axes, (1.0,))
    d = design_loop(s, "open")
    z0 = initial_loop_state(s, d)
    A_cl = np.asarray(d.plant.A) + d.plant.B @ table.schedule.at((1.0,)).F
    truth = [np.linalg.norm((scipy.linalg.expm(A_cl * t) @ z0)[d.keep]) for t in run.t]
    assert np.allclose(run.norm_scheduled, truth, rtol=1e-6)
    assert run.rightmost_scheduled[0] == pytest.approx(
        loop_rightmost(s, table.schedule.at((1.0,))), abs=1e-12)


def test_a_changing_operating_point_carries_the_state_from_plant_to_plant():
    """Truth: the product of scipy's expm of each segment's loop, built here from the plant of
    the segment's midpoint (build_plant) and the schedule's gains there, applied to the
    initial state in turn; the frozen run uses the start's gains throughout."""
    from thermobeam.runs.run import build_plant

    sc = small_blade()
    axes = (ScheduleAxis("scenario.Q1", 0.5, 1.5, 3),)
    table = build_schedule(sc, "state-feedback", axes)
    run = operating_ramp(table, (0.6,), (1.0,), 0.4, 2, outputs_per_segment=1)
    d0 = design_loop(scenario_at(sc, axes, (0.6,)), "open")
    z = {"scheduled": initial_loop_state(scenario_at(sc, axes, (0.6,)), d0)}
    z["frozen"] = z["scheduled"].copy()
    for j, q in enumerate((0.7, 0.9)):
        assert run.point[j] == pytest.approx((q,))
        plant = build_plant(scenario_at(sc, axes, (q,)))
        for name, F in (("scheduled", table.schedule.at((q,)).F),
                        ("frozen", table.schedule.at((0.6,)).F)):
            z[name] = scipy.linalg.expm((np.asarray(plant.A) + plant.B @ F) * 0.2) @ z[name]
            norms = getattr(run, f"norm_{name}")
            assert norms[j + 1] == pytest.approx(np.linalg.norm(z[name][d0.keep]), rel=1e-6)
            assert getattr(run, f"X_{name}")[j + 1] == pytest.approx(
                z[name][d0.plant.layout.X.start], rel=1e-6)
    assert run.norm_scheduled[-1] != run.norm_frozen[-1]
    # k1 changes the Riemann coordinates: the ramp says it is an approximation
    k1 = build_schedule(sc, "state-feedback", (ScheduleAxis("scenario.k1", 0.5, 1.5, 2),))
    with pytest.warns(UserWarning, match="frozen-coordinates approximation"):
        operating_ramp(k1, (0.5,), (0.6,), 0.2, 1, outputs_per_segment=1)


def test_the_command_line_builds_checks_and_writes(tmp_path, capsys):
    out = tmp_path / "s"
    rc = main(["schedule", "--preset", "paper", "--axis", "design.c1bar", "5", "15", "--nodes",
               "2", "--held-out", "1", "--out", str(out), "--quiet"])
    text = capsys.readouterr().out
    assert rc == 0, text
    summary = json.loads((out / "schedule.json").read_text())
    assert summary["check"]["met"] is True and len(summary["check"]["points"]) == 1
    assert "target 1e-06: met" in text and "design.c1bar in [5, 15], 2" in text
    assert open_schedule(out / "schedule.nc").nodes == (2,)


@pytest.mark.parametrize(("argv", "flag"), [
    (["--axis", "scenario.k1", "a", "1"], "--axis"),
    (["--axis", "scenario.k1", "1", "0.5"], "--axis"),
    (["--axis", "simulation.nx", "1", "2"], "--axis"),
    (["--axis", "scenario.k1", "0.5", "1", "--nodes", "3", "4"], "--nodes"),
    ([], "--axis"),
    (["--axis", "scenario.k1", "0.5", "1", "--loop", "open"], "--loop"),
])
def test_bad_command_lines_name_the_flag(tmp_path, capsys, argv, flag):
    rc = main(["schedule", "--preset", "paper", *argv, "--out", str(tmp_path / "x"),
               "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and flag in err and "Traceback" not in err, err
    assert not (tmp_path / "x").exists()
