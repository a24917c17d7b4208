"""``--model slender|timoshenko``, ``--mu``, ``--root-damping``, ``--u1-source`` and the TOML
``[model]`` table: the slender design run on the full Timoshenko plant from the command line.

Each test names its independent truth: the eigenvalues of the full plant's matrix
(``TimoshenkoPlant(...).A``, with the law ``U = F Pi P`` added by hand for state feedback)
computed here with numpy; the matrix exponential of that matrix applied to the initial state
(not thermobeam.robustness.loops.simulate_loop's stepping); simulate_loop run directly on the loop
of thermobeam.robustness.full_plant (u1 from the estimate, where the loop has an observer block the
test does not rebuild); the model's energy of those states; the run without any model flag; and for
bad inputs the flag or key the user wrote.

Small grids (plant nx 24, kernels on 48, observer on 8): seconds per run.  On this grid the
slender loops are already unstable (a grid mode, docs/convergence.md), the full plant's loops
more so; the tests compare numbers, not stability.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import scipy.linalg

from plants import SMALL_BLADE_CONFIG, small_blade_config
from thermobeam.cli import main
from thermobeam.plant.timoshenko import TimoshenkoModel, TimoshenkoPlant
from thermobeam.plant.timoshenko_energy import TimoshenkoEnergy
from thermobeam.robustness.full_plant import full_plant_loop, full_state_from_slender
from thermobeam.robustness.loops import Implementation, LinearLoop, simulate_loop
from thermobeam.runs.results import open_results
from thermobeam.runs.run import design_loop, initial_loop_state
from thermobeam.runs.scenario import load_config

EIGENVALUE = re.compile(r"([+-]\d+\.\d+)([+-]\d+\.\d+)i")


@pytest.fixture(scope="module")
def config(tmp_path_factory):
    return small_blade_config(tmp_path_factory)


@pytest.fixture(scope="module")
def designs(config):
    """The slender designs of the small scenario, made here from Python."""
    sc = load_config(config)
    return {loop: design_loop(sc, loop) for loop in ("open", "state-feedback",
                                                     "output-feedback")}


def full(config, designs, mu=None, root_damping=0.0):
    """The full plant of the small scenario on the design grid, built here."""
    blade = load_config(config).blade
    model = TimoshenkoModel.from_blade(blade, mu=mu).with_(root_damping=root_damping)
    return TimoshenkoPlant(model, designs["open"].plant.grid)


def closed_matrix(fp, design):
    """The full plant with the slender law on its slender variables, U = F Pi P, on the
    d-off states: assembled by hand from the plant's A, B and projection."""
    A = fp.A if design.controller is None else (
        fp.A + fp.B @ design.controller.F @ fp.slender_projection())
    return A[np.ix_(fp.keep, fp.keep)]


def rightmost(M, count):
    ev = np.linalg.eigvals(M)
    return ev[np.argsort(-ev.real)][:count]


def printed_eigenvalues(text: str) -> np.ndarray:
    line = next(ln for ln in text.splitlines() if ln.startswith("nx ="))
    return np.array([complex(float(a), float(b)) for a, b in EIGENVALUE.findall(line)])


def same_spectrum(got, truth, tol=1e-5):
    """Equal as sets (a conjugate pair may come in either order)."""
    got, truth = (sorted(v, key=lambda v: (round(v.real, 4), v.imag)) for v in (got, truth))
    return len(got) == len(truth) and np.allclose(got, truth, atol=tol, rtol=1e-7)


def simulate(tmp_path, config, name, *flags):
    """``simulate`` on the small scenario; (exit status, summary or None, out dir)."""
    out = tmp_path / name
    rc = main(["simulate", "--config", str(config), "--method", "expm", "--quiet",
               "--no-figures", "--out", str(out), *flags])
    summary = out / "summary.json"
    return rc, (json.loads(summary.read_text()) if summary.exists() else None), out


@pytest.mark.parametrize("flags, mu, damping", [
    ((), None, 0.0), (("--mu", "0.05", "--root-damping", "0.2"), 0.05, 0.2)])
def test_spectrum_open_is_the_full_plants(config, designs, capsys, flags, mu, damping):
    """Truth: numpy's eigenvalues of TimoshenkoPlant(...).A on the d-off states, built here
    (mu default: the blade's own rho I)."""
    assert main(["spectrum", "--config", str(config), "--model", "timoshenko", "--loop",
                 "open", "--count", "5", *flags]) == 0
    text = capsys.readouterr().out
    fp = full(config, designs, mu, damping)
    assert same_spectrum(printed_eigenvalues(text), rightmost(closed_matrix(fp, designs["open"]),
                                                             5))
    assert f"mu = {fp.model.mu:.6g}, root damping {damping:g}" in text
    assert "full Timoshenko plant" in text


def test_spectrum_state_feedback_is_the_slender_law_on_the_full_plant(config, designs, capsys):
    """Truth: eig(A + B F Pi) of the full plant with the slender design's law, by hand."""
    assert main(["spectrum", "--config", str(config), "--model", "timoshenko", "--loop",
                 "state-feedback", "--count", "4"]) == 0
    text = capsys.readouterr().out
    truth = rightmost(closed_matrix(full(config, designs), designs["state-feedback"]), 4)
    assert same_spectrum(printed_eigenvalues(text), truth)
    assert truth[0].real > 5  # the slender design does not stabilise the full plant


@pytest.mark.parametrize("loop", ["open", "state-feedback"])
def test_simulate_is_the_exponential_of_the_full_loop(tmp_path, config, designs, loop):
    """Truth: expm((A + B F Pi) t) P0 (U = 0 for the open loop) from the full state of the
    slender initial data; X(t), U(t) = F Pi P(t) and the full model's energy of those states
    must be the run's, and the summary records the model and the loop's rightmost
    eigenvalue (numpy's, of the same matrix)."""
    rc, s, out = simulate(tmp_path, config, loop, "--model", "timoshenko", "--loop", loop,
                          "--t-final", "1", "--dt-out", "0.05")
    assert rc == 0 and s["completed"]
    sc = load_config(config)
    design = designs[loop]
    fp = full(config, designs)
    P0 = full_state_from_slender(initial_loop_state(sc, design), design.plant, sc.blade, fp)
    A = fp.A if design.controller is None else (
        fp.A + fp.B @ design.controller.F @ fp.slender_projection())
    t = np.arange(21) * 0.05
    P = np.array([scipy.linalg.expm(A * tk) @ P0 for tk in t])
    with open_results(out / "results.nc") as ds:
        X, U, E = ds["X"].values, ds["U"].values, ds["energy"].values
        assert np.allclose(ds["t"].values, t, rtol=0, atol=1e-12)
        assert json.loads(ds.attrs["model_json"]) == s["model"]
        assert json.loads(ds.attrs["configuration_json"])["model"]["kind"] == "timoshenko"
    X_truth = P[:, fp.layout.X]
    assert np.abs(X - X_truth).max() <= 1e-8 * np.abs(X_truth).max()
    U_truth = (np.zeros(t.size) if design.controller is None
               else P @ (design.controller.F @ fp.slender_projection())[0])
    assert np.abs(U - U_truth).max() <= 1e-8 * max(np.abs(U_truth).max(), 1.0)
    E_truth = TimoshenkoEnergy(fp).energy(P).total
    assert np.abs(E - E_truth).max() <= 1e-7 * E_truth.max()
    m = s["model"]
    assert (m["kind"], m["u1_source"], m["root_damping"]) == ("timoshenko", "state", 0.0)
    assert m["mu"] == m["mu_physical"] == pytest.approx(sc.blade.mu_phys, rel=1e-15)
    ev = rightmost(A[np.ix_(fp.keep, fp.keep)], 1)[0]
    assert m["rightmost_eigenvalue"] == pytest.approx(ev.real, abs=1e-6)
    assert s["time_method"] == "expm" and s["implementation"]["blew_up"] is False


def test_simulate_output_feedback_u1_from_the_estimate(tmp_path, config, designs):
    """Truth: thermobeam.robustness.loops.simulate_loop run here on full_plant_loop of the slender
    output-feedback design (u1 from the estimate, a damped root), from the full state of the
    slender initial data and the slender run's observer error: X(t) and the observer error
    of X (the error block e of the loop state) are the run's."""
    flags = ("--model", "timoshenko", "--loop", "output-feedback", "--u1-source", "estimate",
             "--root-damping", "0.5", "--mu", "0.1", "--t-final", "1", "--dt-out", "0.05")
    rc, s, out = simulate(tmp_path, config, "of", *flags)
    assert rc == 0
    sc = load_config(config)
    design = designs["output-feedback"]
    fp = full(config, designs, 0.1, 0.5)
    loop = full_plant_loop(LinearLoop.from_design(design), design.plant, fp.model,
                           u1_source="estimate")
    z0 = initial_loop_state(sc, design)
    n = design.size
    P0 = full_state_from_slender(z0[:n], design.plant, sc.blade, fp)
    tr = simulate_loop(loop, Implementation(), np.r_[P0, z0[n:]], 1.0, step=0.05, outputs=20)
    X_truth = tr.z[:, fp.layout.X]
    e_X = tr.z[:, fp.layout.size:][:, design.plant.layout.X][:, 0]
    with open_results(out / "results.nc") as ds:
        X, X_err = ds["X"].values, ds["X_err"].values
    assert np.abs(X - X_truth).max() <= 1e-9 * np.abs(X_truth).max()
    assert np.abs(X_err - e_X).max() <= 1e-9 * np.abs(e_X).max()
    m = s["model"]
    assert (m["u1_source"], m["root_damping"], m["mu"]) == ("estimate", 0.5, 0.1)
    assert m["rightmost_eigenvalue"] == pytest.approx(loop.rate(), rel=1e-9)


def test_full_plant_output_feedback_with_sampled_noisy_measurements(tmp_path, config, designs):
    """Truth: thermobeam.robustness.loops.simulate_loop run here on full_plant_loop of the slender
    output-feedback design under Implementation(measurement_period, noise_std, noise_seed)
    (the engine's sampling and noise are checked against solve_ivp in test_measurement); the
    run with the same seed and no noise differs (the noise entered); the summary records
    both."""
    flags = ("--model", "timoshenko", "--loop", "output-feedback", "--t-final", "1",
             "--dt-out", "0.05", "--sample-period", "0.025", "--seed", "2")
    rc, s, out = simulate(tmp_path, config, "noisy", *flags, "--noise-std", "1e-3", "0", "2e-3")
    assert rc == 0
    rc, _, clean = simulate(tmp_path, config, "clean", *flags)
    assert rc == 0
    sc = load_config(config)
    design = designs["output-feedback"]
    fp = full(config, designs)
    loop = full_plant_loop(LinearLoop.from_design(design), design.plant, fp.model)
    z0 = initial_loop_state(sc, design)
    n = design.size
    P0 = full_state_from_slender(z0[:n], design.plant, sc.blade, fp)
    impl = Implementation(measurement_period=0.025, noise_std=(1e-3, 0.0, 2e-3), noise_seed=2)
    tr = simulate_loop(loop, impl, np.r_[P0, z0[n:]], 1.0, step=0.025, outputs=20)
    X_truth = tr.z[:, fp.layout.X]
    with open_results(out / "results.nc") as ds, open_results(clean / "results.nc") as dc:
        X, X_clean = ds["X"].values, dc["X"].values
    assert np.abs(X - X_truth).max() <= 1e-9 * np.abs(X_truth).max()
    assert np.abs(X - X_clean).max() > 1e-9 * np.abs(X_clean).max()
    imp = s["implementation"]
    assert (imp["measurement_period"], imp["control_period"]) == (0.025, None)
    assert (imp["noise_std"], imp["noise_seed"]) == ([1e-3, 0.0, 2e-3], 2)
    assert s["time_method"] == "expm-zoh"


def test_model_slender_is_the_run_without_the_flag(tmp_path, config, capsys):
    """Truth: the same command without any model flag: every variable of results.nc, the
    summary (but for the wall times) and the spectrum's output are identical."""
    common = ("--loop", "open", "--t-final", "0.5", "--dt-out", "0.05")
    assert simulate(tmp_path, config, "plain", *common)[0] == 0
    assert simulate(tmp_path, config, "slender", *common, "--model", "slender")[0] == 0
    a, b = (json.loads((tmp_path / n / "summary.json").read_text()) for n in ("plain",
                                                                              "slender"))
    for s in (a, b):
        s.pop("simulation_time_s"), s.pop("total_time_s")
        s["design"].pop("design_time_s")
    assert a == b and "model" not in a
    with open_results(tmp_path / "plain" / "results.nc") as x, \
            open_results(tmp_path / "slender" / "results.nc") as y:
        assert set(x.data_vars) == set(y.data_vars)
        for name in x.data_vars:
            assert np.array_equal(x[name].values, y[name].values), name
        assert x.attrs["configuration_sha256"] == y.attrs["configuration_sha256"]
    capsys.readouterr()
    spectra = []
    for extra in ((), ("--model", "slender")):
        assert main(["spectrum", "--config", str(config), "--count", "3", *extra]) == 0
        spectra.append(capsys.readouterr().out)
    assert spectra[0] == spectra[1]


def test_config_model_table_is_the_flags(tmp_path, config, capsys):
    """Truth: the same settings given as flags; a flag overrides the table's key."""
    path = tmp_path / "model.toml"
    path.write_text(SMALL_BLADE_CONFIG
                    + '[model]\nkind = "timoshenko"\nmu = 0.1\nroot_damping = 0.3\n')
    out = []
    for argv in (["--config", str(path)],
                 ["--config", str(config), "--model", "timoshenko", "--mu", "0.1",
                  "--root-damping", "0.3"],
                 ["--config", str(path), "--mu", "0.2"]):
        assert main(["spectrum", "--loop", "open", "--count", "3", *argv]) == 0
        out.append(capsys.readouterr().out)
    assert out[0] == out[1] and "mu = 0.1, root damping 0.3" in out[0]
    assert "mu = 0.2, root damping 0.3" in out[2] and out[2] != out[0]


def test_blow_up_on_the_full_plant_is_saved_marked_incomplete(tmp_path, config):
    """Truth: the convention of every run (a blow-up saves the part computed, marked
    incomplete, exit 2): the slender state feedback on the full plant grows at +7.09 and
    passes 1e150 before t = 60."""
    rc, s, out = simulate(tmp_path, config, "blow", "--model", "timoshenko", "--loop",
                          "state-feedback", "--t-final", "60", "--dt-out", "0.1")
    assert rc == 2
    assert s["completed"] is False and "blew up" in s["error"]
    assert s["implementation"]["blew_up"] is True and s["metrics"]["t_final"] < 60
    assert json.loads((out / "status.json").read_text())["complete"] is False
    assert s["implementation"]["rate_fit"] == pytest.approx(s["model"]["rightmost_eigenvalue"],
                                                            rel=0.05)


def test_reproduce_on_the_full_plant(tmp_path, config, designs):
    """Truths: the open-loop run is expm(A t) P0 of the full plant (built here), the state
    feedback's rightmost eigenvalue numpy's of A + B F Pi; the design study is left out with
    its note, and the report says which model it ran."""
    out = tmp_path / "rep"
    rc = main(["reproduce", "--config", str(config), "--model", "timoshenko", "--t-open", "0.5",
               "--t-closed", "0.5", "--dt-out", "0.05", "--quiet", "--out", str(out)])
    assert rc == 0
    assert (out / "fig9_energy.png").stat().st_size > 10_000
    s = json.loads((out / "summary.json").read_text())
    assert s["study"] is None and any("design study not run" in n for n in s["notes"])
    assert s["model"]["kind"] == "timoshenko" and s["settings"]["study"] is False
    fp = full(config, designs)
    sf = s["runs"]["state-feedback"]["model"]["rightmost_eigenvalue"]
    truth = rightmost(closed_matrix(fp, designs["state-feedback"]), 1)[0].real
    assert sf == pytest.approx(truth, abs=1e-6)
    sc = load_config(config)
    P0 = full_state_from_slender(initial_loop_state(sc, designs["open"]),
                                 designs["open"].plant, sc.blade, fp)
    with open_results(out / "open-loop" / "results.nc") as ds:
        X, t = ds["X"].values, ds["t"].values
    X_truth = np.array([(scipy.linalg.expm(fp.A * tk) @ P0)[fp.layout.X] for tk in t])
    assert np.abs(X - X_truth).max() <= 1e-8 * np.abs(X_truth).max()
    report = (out / "report.md").read_text()
    assert "## Model: the full Timoshenko plant" in report
    assert "design study not run on the full plant" in report


def test_reproduce_leaves_out_figures_it_cannot_draw(tmp_path, config):
    """Truth: the energy of the runs in J (their own summaries): past 1e250 J (here 1e276,
    the loops growing at +15 on this grid) the figures are left out with a note, the data and
    report written, exit 0 (matplotlib's log axis would overflow)."""
    out = tmp_path / "rep"
    rc = main(["reproduce", "--config", str(config), "--model", "timoshenko", "--t-open", "0.5",
               "--t-closed", "20", "--dt-out", "0.1", "--quiet", "--out", str(out)])
    assert rc == 0
    s = json.loads((out / "summary.json").read_text())
    peak = max(r["metrics"]["physical"]["energy_peak_J"] for r in s["runs"].values())
    assert peak > 1e250 and s["settings"]["figures"] is False
    assert any(n.startswith("figures not drawn") for n in s["notes"])
    assert not list(out.glob("*.png")) and (out / "report.md").exists()


#: Config files with a bad [model] (plus the small scenario's sections).
CONFIGS = {
    "kind": '[model]\nkind = "euler"\n',
    "mu0": '[model]\nkind = "timoshenko"\nmu = 0\n',
    "mu_slender": "[model]\nmu = 0.2\n",
    "estimate": '[model]\nkind = "timoshenko"\nu1_source = "estimate"\n',
    "system": ("[system]\neps1 = 0.8\neps2 = 1.25\nkappa0 = 0.4\nq0 = 1.1\nq1 = 0.9\n"
               "A = [[0.0]]\nB = [[1.0]]\nC = [[0.5]]\np2 = [[0.0]]\nq = [[1.0]]\n"
               'Ad = [[0.0]]\n[model]\nkind = "timoshenko"\n'),
}


@pytest.mark.parametrize("argv, bad, name", [
    (["simulate", "--mu", "0.1"], None, "--mu"),
    (["simulate", "--root-damping", "1"], None, "--root-damping"),
    (["simulate", "--u1-source", "estimate", "--loop", "output-feedback"], None, "--u1-source"),
    (["simulate", "--model", "timoshenko", "--loop", "state-feedback", "--u1-source",
      "estimate"], None, "--u1-source"),
    (["simulate", "--model", "timoshenko", "--loop", "state-feedback", "--sample-period",
      "0.05"], None, "--sample-period"),
    (["simulate", "--model", "timoshenko", "--loop", "open", "--control-period", "1e-3"], None,
     "--control-period"),
    (["simulate", "--model", "timoshenko", "--loop", "state-feedback", "--u-max", "1"], None,
     "--u-max"),
    (["spectrum", "--mu", "0.1"], None, "--mu"),
    (["reproduce", "--root-damping", "0.5"], None, "--root-damping"),
    (["simulate"], "kind", "[model] kind"),
    (["simulate", "--model", "timoshenko"], "mu0", "[model] mu"),
    (["simulate"], "mu_slender", "[model] mu"),
    (["spectrum", "--loop", "state-feedback"], "estimate", "[model] u1_source"),
    (["simulate"], "system", "[model] kind"),
    (["atlas"], "estimate", "[model] kind"),
])
def test_bad_model_input_is_one_line_naming_it(tmp_path, config, patch_everywhere, capsys,
                                                argv, bad, name):
    """Truth: the flag or key the user wrote (``bad``: a config of :data:`CONFIGS`), named in
    one line, exit 2, before any design (the design would raise here), nothing written."""
    import thermobeam.robustness.implemented
    import thermobeam.runs.run

    def no_design(*args, **kwargs):
        raise AssertionError("designed before the input was checked")

    patch_everywhere(thermobeam.robustness.implemented, "design_loop", no_design)
    patch_everywhere(thermobeam.runs.run, "design_loop", no_design)
    path = config
    if bad is not None:
        path = tmp_path / "bad.toml"
        path.write_text(CONFIGS[bad] if bad == "system" else SMALL_BLADE_CONFIG + CONFIGS[bad])
    out = tmp_path / "out"
    command, *rest = argv
    argv = [command, "--config", str(path), *rest]
    if command != "spectrum":
        argv += ["--out", str(out), "--quiet"]
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2, err
    last = err.strip().splitlines()[-1]
    assert last.startswith("thermobeam: error:") and f"'{name}'" in last, last
    assert "Traceback" not in err and not out.exists()


@pytest.mark.parametrize("flags, flag", [
    (["--model", "euler"], "--model"), (["--model", "timoshenko", "--mu", "0"], "--mu"),
    (["--model", "timoshenko", "--mu", "nan"], "--mu"),
    (["--model", "timoshenko", "--root-damping", "-1"], "--root-damping"),
    (["--model", "timoshenko", "--u1-source", "observer"], "--u1-source")])
def test_bad_model_values_are_usage_errors(tmp_path, config, capsys, flags, flag):
    rc, _, out = simulate(tmp_path, config, "o", *flags)
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1
    assert err.startswith(f"thermobeam: error: argument {flag}:") and "Traceback" not in err
    assert not out.exists()
