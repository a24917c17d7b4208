"""Campaigns (thermobeam.campaigns.engine, thermobeam.campaigns.cases, thermobeam.campaigns.store;
docs/campaigns.md).

Every case runs on a small general system (a [system] of the class (gsz)-(gxd) with n = 2,
m = 2, kernels on 24 intervals, the observer on 8, the plant on 12), so that a case takes a
fraction of a second.  The independent truths:

* axis expansion: lists written out by hand, and numpy's generator called as docs/campaigns.md
  states it;
* spec validation: the key the user wrote appears in the message;
* results: the same scenario built and run directly through the library (design_loop,
  simulate_scenario), outside any campaign, cluster or cache;
* failed cases: the error the library itself raises for that input;
* resume: an uninterrupted run of the same spec, and the evaluation times and sessions that
  the killed run left in the store;
* provenance: hashlib on the spec's text and git on the checkout.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from thermobeam import __version__
from thermobeam.campaigns import engine as campaign
from thermobeam.campaigns.engine import (
    NONDETERMINISTIC,
    build_cases,
    load_spec,
    parse_spec,
    run_campaign,
)
from thermobeam.campaigns.store import store_counts
from thermobeam.cli import main
from thermobeam.errors import ConfigError, ParameterError
from thermobeam.robustness.implemented import simulate_implemented
from thermobeam.robustness.loops import Implementation
from thermobeam.runs.run import design_loop
from thermobeam.runs.scenario import scenario_from_document

#: What the campaign's own local cluster gives its workers, for the ones started here.
WORKER_ENV = campaign.WORKER_ENV

BASE = """
[base]
name = "small"
[base.system]
eps1 = 0.8
eps2 = 1.25
kappa0 = 0.4
q0 = 1.1
q1 = 0.9
c0 = 0.6
cz = 0.4
A = [[0, 1], [1, -0.5]]
B = [[0], [1]]
C = [[1, 0.5]]
p2 = [[0.7, -0.3]]
q = [[1, 0.5]]
Ad = [[0, "pi"], ["-pi", 0]]
c1 = "0.8 + 0.4*x"
f22 = "0.25*exp(-(x - y))"
[base.design]
c1bar = 3.0
K_poles = [-1.0, -2.0]
kernel_nx = 24
observer_nx = 8
L_x_poles = [-3.0, -4.0]
L_z_margin = 3.0
[base.initial]
X0 = [1.0, -0.5]
d0 = [0.0, 0.0]
X_hat_offset = [0.5, 0.2]
d_hat_offset = [0.3, -0.2]
[base.simulation]
nx = 12
t_final = 2.0
dt_out = 0.05
method = "expm"
"""

SPECTRUM = BASE + """
[run]
kind = "spectrum"
loop = "state-feedback"
"""

SIMULATE = BASE + """
[run]
kind = "simulate"
loop = "output-feedback"
sample_period = 0.05
noise_std = 0.001
series = 9
"""


def spec_of(text: str, tmp_path: Path, name: str = "spec.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def scenario_with(**sections):
    """The base scenario with ``{section: {key: value}}`` applied, built outside the campaign
    (the config-file path: thermobeam.runs.scenario)."""
    import tomllib

    doc = tomllib.loads(BASE)["base"]
    for section, values in sections.items():
        doc.setdefault(section, {}).update(values)
    return scenario_from_document(doc, "test", "small")


@pytest.fixture(scope="module")
def scheduler():
    """One local cluster (2 worker processes, one thread and one BLAS thread each) for the
    tests that do not test the cluster itself."""
    import dask
    from distributed import LocalCluster

    spawn = {**dask.config.get("distributed.nanny.pre-spawn-environ"), **campaign.WORKER_ENV}
    with campaign.preserved_environment(spawn):
        with dask.config.set({"distributed.nanny.pre-spawn-environ": spawn}):
            cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                   dashboard_address=":0")
        with cluster:
            yield cluster.scheduler_address


def same(expected):
    """Equal up to round-off: the workers run one BLAS thread, this process may run several,
    and the order of a BLAS sum changes the last bits."""
    return pytest.approx(expected, rel=1e-10, abs=1e-13)


def opened(store) -> xr.Dataset:
    with xr.open_zarr(store) as ds:
        return ds.load()


# --- axes -------------------------------------------------------------------------------------

def test_axes_form_their_product_in_spec_order():
    spec = parse_spec(SPECTRUM + """
[[axis]]
key = "design.c1bar"
values = [2.0, 4.0]
[[axis]]
key = "design.law_route"
values = ["pde", "exact-boundary", "pde"]
""")
    # Written out by hand: the first axis outermost, like nested loops.
    assert spec.points() == [
        (("design.c1bar", 2.0), ("design.law_route", "pde")),
        (("design.c1bar", 2.0), ("design.law_route", "exact-boundary")),
        (("design.c1bar", 2.0), ("design.law_route", "pde")),
        (("design.c1bar", 4.0), ("design.law_route", "pde")),
        (("design.c1bar", 4.0), ("design.law_route", "exact-boundary")),
        (("design.c1bar", 4.0), ("design.law_route", "pde")),
    ]
    assert spec.n_cases == 6


def test_zipped_axes_vary_together():
    spec = parse_spec(SIMULATE + """
[[axis]]
key = "design.c1bar"
values = [2.0, 3.0, 5.0]
[[axis]]
key = "measurement.seed"
values = [7, 8, 9]
zip = true
[[axis]]
key = "run.sample_period"
values = [0.05, 0.1]
""")
    assert spec.points() == [
        (("design.c1bar", c), ("measurement.seed", s), ("run.sample_period", p))
        for c, s in ((2.0, 7), (3.0, 8), (5.0, 9)) for p in (0.05, 0.1)]


def test_scale_multiplies_the_base_value():
    spec = parse_spec(SPECTRUM + """
[[axis]]
key = "design.c1bar"
scale = [0.5, 2.0]
[[axis]]
key = "design.K_poles"
scale = [1.0, 3.0]
zip = true
[[axis]]
key = "design.kernel_nx"
scale = [1.0, 2.0]
""")
    # base c1bar = 3, K_poles = (-1, -2), kernel_nx = 24 ([base.design])
    c1bar, poles, nx = (a.values for a in spec.axes)
    assert c1bar == (1.5, 6.0)
    assert poles == ([-1.0, -2.0], [-3.0, -6.0])
    assert nx == (24, 48) and all(type(v) is int for v in nx)


def test_random_draws_follow_the_documented_recipe():
    spec = parse_spec(SPECTRUM + """
[[axis]]
key = "design.c1bar"
random = { distribution = "uniform", low = 2.0, high = 6.0, n = 4, seed = 7 }
[[axis]]
key = "design.L_z_margin"
random = { distribution = "loguniform", low = 0.1, high = 10.0, n = 4, seed = 8 }
zip = true
[[axis]]
key = "system.eps1"
random = { distribution = "normal", mean = 0.8, std = 0.01, n = 2, seed = 9 }
""")
    uniform, loguniform, normal = (np.array(a.values) for a in spec.axes)
    # docs/campaigns.md: numpy.random.default_rng(seed), one generator per axis
    assert np.array_equal(uniform, np.random.default_rng(7).uniform(2.0, 6.0, 4))
    assert np.array_equal(loguniform,
                          np.exp(np.random.default_rng(8).uniform(np.log(0.1), np.log(10.0), 4)))
    assert np.array_equal(normal, np.random.default_rng(9).normal(0.8, 0.01, 2))
    assert np.all((uniform >= 2.0) & (uniform < 6.0))
    assert np.all((loguniform >= 0.1) & (loguniform < 10.0))
    assert spec.n_cases == 4 * 2  # the first two zipped
    assert spec.points()[3] == (("design.c1bar", uniform[1]), ("design.L_z_margin", loguniform[1]),
                                ("system.eps1", normal[1]))


# --- validation -------------------------------------------------------------------------------

BAD_SPECS = [
    # (what is appended to SPECTRUM or replaces a part of it, text the error must contain)
    ('[[axis]]\nkey = "design.c1bra"\nvalues = [1.0]\n', "axis[0].key"),
    ('[[axis]]\nkey = "design.c1bra"\nvalues = [1.0]\n', "did you mean 'c1bar'"),
    ('[[axis]]\nkey = "scenario.k1"\nvalues = [1.0]\n', "needs a blade base"),
    ('[[axis]]\nkey = "c1bar"\nvalues = [1.0]\n', "a key is <section>.<name>"),
    ('[[axis]]\nkey = "design.c1bar"\nvalues = [1.0]\nscale = [2.0]\n', "axis[0]"),
    ('[[axis]]\nkey = "design.c1bar"\n', "exactly one of values, scale, random"),
    ('[[axis]]\nkey = "design.c1bar"\nvalues = []\n', "axis[0].values"),
    ('[[axis]]\nkey = "design.c1bar"\nscale = ["x"]\n', "axis[0].scale[0]"),
    ('[[axis]]\nkey = "design.K"\nscale = [2.0]\n', "axis[0].scale"),
    ('[[axis]]\nkey = "design.kernel_nx"\nscale = [1.1]\n', "axis[0].scale[0]"),
    ('[[axis]]\nkey = "design.kernel_nx"\nrandom = { distribution = "uniform", low = 1, '
     'high = 2, n = 3, seed = 0 }\n', "axis[0].random"),
    ('[[axis]]\nkey = "design.c1bar"\nrandom = { distribution = "uniform", low = 1, high = 2, '
     'n = 3 }\n', "axis[0].random.seed"),
    ('[[axis]]\nkey = "design.c1bar"\nrandom = { distribution = "gamma", n = 3, seed = 0 }\n',
     "axis[0].random.distribution"),
    ('[[axis]]\nkey = "design.c1bar"\nrandom = { distribution = "uniform", low = 2, high = 1, '
     'n = 3, seed = 0 }\n', "axis[0].random.high"),
    ('[[axis]]\nkey = "design.c1bar"\nvalues = [1.0]\nzip = true\n', "axis[0].zip"),
    ('[[axis]]\nkey = "design.c1bar"\nvalues = [1.0, 2.0]\n[[axis]]\nkey = "design.L_z_margin"\n'
     'values = [1.0]\nzip = true\n', "axis[1].zip"),
    ('[[axis]]\nkey = "design.c1bar"\nvalues = [1.0]\n[[axis]]\nkey = "design.c1bar"\n'
     'values = [2.0]\n', "axis[1].key"),
    ('[[axis]]\nkey = "design.c1bar"\nvalues = [1.0]\nstep = 2\n', "unknown key 'step'"),
    ('[[axis]]\nkey = "measurement.seed"\nvalues = [1]\n', "not read by kind 'spectrum'"),
    ('[[axis]]\nkey = "run.t_final"\nvalues = [1.0]\n', "not read by kind 'spectrum'"),
    ("[measurement]\nseed = 3\n", "[measurement] seed"),
    ("[runs]\nkind = 1\n", "did you mean 'run'"),
]


@pytest.mark.parametrize("extra, named", BAD_SPECS)
def test_spec_errors_name_the_key(extra, named):
    with pytest.raises((ConfigError, ParameterError)) as info:
        parse_spec(SPECTRUM + extra, "spec.toml")
    assert named in str(info.value)


@pytest.mark.parametrize("old, new, named", [
    ('kind = "spectrum"', 'kind = "spectra"', "[run] kind"),
    ('loop = "state-feedback"', 'loop = "closed"', "[run] loop"),
    ('kind = "spectrum"', 'kind = "simulate"\nsample_period = -1.0', "[run] sample_period"),
    ('kind = "spectrum"', 'kind = "simulate"\nnoise_std = 0.1', "[run] noise_std"),
    ("c1bar = 3.0", "c1bar = -3.0", "[base.design] c1bar"),
    ("kappa0 = 0.4", "kappa0 = 0.4\nkapa1 = 1", "[base]"),
    ("[base.system]", "[base.sistem]", "unknown section [sistem]"),
])
def test_run_and_base_errors_name_the_key(old, new, named):
    assert old in SPECTRUM
    with pytest.raises((ConfigError, ParameterError)) as info:
        parse_spec(SPECTRUM.replace(old, new, 1), "spec.toml")
    assert named in str(info.value)


def test_nothing_in_a_spec_is_executed(tmp_path):
    # A Python expression is a string value: refused where a number is needed, and never
    # evaluated where an expression is (the whitelist grammar of thermobeam._core.expressions).
    witness = tmp_path / "witness"
    code = f"__import__('pathlib').Path('{witness}').touch()"
    spec = parse_spec(SPECTRUM + f'[[axis]]\nkey = "design.c1bar"\nvalues = ["{code}"]\n'
                      f'[[axis]]\nkey = "system.c1"\nvalues = ["{code}", "1 + x"]\n')
    built = build_cases(spec)
    assert sorted(built.refused) == [0, 1] and not built.cases  # both cases hold the code
    assert "[design] c1bar" in built.refused[1][0] and "[system] c1" in built.refused[0][0]
    assert not witness.exists()


def test_a_simulation_horizon_off_the_output_grid_is_refused_naming_run_t_final():
    """Truth: the documented contract (run.t_final a whole number of dt_out, for the ideal
    and the sampled loop alike, refused before any work)."""
    for run in ('', 'sample_period = 0.05\n'):
        spec = parse_spec(BASE + f'[run]\nkind = "simulate"\nloop = "output-feedback"\n{run}'
                          '[[axis]]\nkey = "run.t_final"\nvalues = [1.0, 1.03]\n')
        built = build_cases(spec)
        assert sorted(built.refused) == [1], run
        assert "parameter 'run.t_final'" in built.refused[1][0]
        assert "whole number" in built.refused[1][0]


# --- runs -------------------------------------------------------------------------------------

def test_failing_cases_are_recorded_and_the_others_finish(tmp_path, scheduler):
    # Five cases (zipped axes): one that runs, three refused before any work (a negative
    # c1bar, A + B K not Hurwitz, a sampling period without a common step with dt_out = 0.05
    # fine enough) and one
    # that fails on its worker (rk4 cannot integrate held samples).
    spec = spec_of(BASE + """
[run]
kind = "simulate"
loop = "output-feedback"
sample_period = 0.05
[[axis]]
key = "design.c1bar"
values = [2.0, -1.0, 2.0, 2.0, 2.0]
[[axis]]
key = "design.K"
values = [[[-3.0, -2.5]], [[-3.0, -2.5]], [[1.0, 1.0]], [[-3.0, -2.5]], [[-3.0, -2.5]]]
zip = true
[[axis]]
key = "run.sample_period"
values = [0.05, 0.05, 0.05, 0.0707, 0.05]
zip = true
[[axis]]
key = "simulation.method"
values = ["expm", "expm", "expm", "expm", "rk4"]
zip = true
""", tmp_path)
    summary = run_campaign(spec, tmp_path / "store", scheduler=scheduler, progress=False)
    ds = opened(tmp_path / "store")
    assert summary.cases == 5 and summary.done == 1 and summary.failed == 4
    assert list(ds.status.values) == ["done"] + ["failed"] * 4
    good = {"c1bar": 2.0, "K": [[-3.0, -2.5]]}
    # The library's own errors for those inputs, raised outside the campaign:
    with pytest.raises(ParameterError) as negative:
        scenario_with(design={"c1bar": -1.0})
    with pytest.raises(ParameterError) as unstable:
        design_loop(scenario_with(design={"K": [[1.0, 1.0]]}), "output-feedback")
    with pytest.raises(ParameterError) as rk4:
        simulate_implemented(scenario_with(design=good, simulation={"method": "rk4"}),
                             "output-feedback", Implementation(measurement_period=0.05))
    error = [str(e) for e in ds.error.values]
    assert error[0] == "" and error[1].endswith(str(negative.value))
    assert error[2].endswith(str(unstable.value))
    assert "run.sample_period" in error[3] and "common step" in error[3]
    assert error[4] == str(rk4.value)
    # refused before any work: no worker, no design; the rk4 case ran on a worker
    assert list(ds.worker.values[1:4]) == [""] * 3 and set(ds.error_type.values[1:]) == {
        "ParameterError"}
    assert ds.worker.values[4] != "" and ds.design_source.values[4] != ""
    assert np.all(np.isnan(ds.X_final.values[1:])) and np.all(np.isnan(ds.U_peak.values[1:]))
    # The case that ran: the same scenario simulated directly.
    direct = simulate_implemented(scenario_with(design=good), "output-feedback",
                                  Implementation(measurement_period=0.05))
    assert float(ds.X_final[0]) == same(direct.metrics.X_final)
    assert float(ds["observer.error_final"][0]) == same(direct.metrics.observer.error_final)
    assert float(ds.rightmost_eigenvalue[0]) == same(direct.design.spectrum.rightmost_eigenvalue)


def test_a_failing_shared_design_fails_its_cases_once(tmp_path, scheduler):
    # f22 this strong: the controller kernels' fixed point does not converge on 24 intervals.
    f22 = "60*exp(-(x - y))"
    spec = spec_of(SIMULATE + f"""
[[axis]]
key = "system.f22"
values = ["{f22}", "0.25*exp(-(x - y))"]
[[axis]]
key = "measurement.seed"
values = [0, 1]
""", tmp_path)
    summary = run_campaign(spec, tmp_path / "store", scheduler=scheduler, progress=False)
    ds = opened(tmp_path / "store")
    assert summary.designs == 2 and summary.done == 2 and summary.failed == 2
    with pytest.raises(Exception) as direct:  # the library's own error, outside the campaign
        design_loop(scenario_with(system={"f22": f22}), "output-feedback")
    strong = ds["system.f22"].values == f22
    assert list(ds.status.values[strong]) == ["failed"] * 2
    assert list(ds.status.values[~strong]) == ["done"] * 2
    assert set(ds.error.values[strong]) == {str(direct.value)}
    assert set(ds.error_type.values[strong]) == {type(direct.value).__name__}
    # The group's design failed once, in its task: its cases never ran (nor designed again).
    assert set(ds.design_source.values[strong]) == {""} and set(ds.worker.values[strong]) == {""}
    assert set(ds.design_parts_computed.values[strong]) == {-1}


def test_cases_that_share_a_design_do_not_redesign(tmp_path, scheduler):
    # One design for 6 cases that differ in their measurement only (sampling, noise seed).
    # run.t_final shorter than the base's: the horizon of every case and of its series.
    spec = spec_of(SIMULATE.replace("series = 9", "series = 9\nt_final = 1.5") + """
[[axis]]
key = "measurement.seed"
values = [0, 1, 2]
[[axis]]
key = "run.sample_period"
values = [0.05, 0.1]
""", tmp_path)
    summary = run_campaign(spec, tmp_path / "store", scheduler=scheduler, progress=False)
    ds = opened(tmp_path / "store")
    assert summary.done == 6 and summary.designs == 1
    assert set(ds.design_group.values) == {0}
    # Every case got the group's design (from the worker's cache or shipped to it); none
    # designed anything itself.
    assert set(ds.design_source.values) <= {"cache", "shared"}
    assert ds.design_parts_computed.values.sum() == 0
    times = np.linspace(0.0, 1.5, 9)
    short = scenario_with(simulation={"t_final": 1.5})
    design = design_loop(short, "output-feedback")
    for i in range(6):
        seed, period = int(ds["measurement.seed"][i]), float(ds["run.sample_period"][i])
        direct = simulate_implemented(short, "output-feedback", Implementation(
            measurement_period=period, noise_std=0.001, noise_seed=seed), design=design)
        assert direct.metrics.t_final == 1.5
        assert float(ds.X_final[i]) == same(direct.metrics.X_final)
        assert float(ds["observer.error_ratio"][i]) == same(direct.metrics.observer.error_ratio)
        X = direct.dataset["X"].values
        expected = np.stack([np.interp(times, direct.t, X[:, j]) for j in range(2)], axis=1)
        assert ds.X.values[i] == same(expected)
        U = direct.dataset["U"].values
        assert ds.U.values[i] == same(np.interp(times, direct.t, U))
    assert np.array_equal(ds.t.values, times)


def test_a_change_of_c1bar_reuses_the_kernels(tmp_path, scheduler):
    values = [1.5, 2.0, 2.5, 3.0, 3.5, 4.0]
    poles = [-1.3, -2.3]  # kernels that no other test has solved on these workers
    text = SPECTRUM.replace("K_poles = [-1.0, -2.0]", f"K_poles = {poles}")
    spec = spec_of(text + f'[[axis]]\nkey = "design.c1bar"\nvalues = {values}\n', tmp_path)
    summary = run_campaign(spec, tmp_path / "store", scheduler=scheduler, progress=False)
    ds = opened(tmp_path / "store")
    assert summary.done == 6 and summary.designs == 0  # six designs, one case each
    # The controller kernels and their integrals on the grid do not depend on c1bar: computed
    # at most once per worker (2 workers, 2 parts), not once per case (6).
    assert 2 <= ds.design_parts_computed.values.sum() <= 4
    for i, c1bar in enumerate(values):
        direct = design_loop(scenario_with(design={"c1bar": c1bar, "K_poles": poles}),
                             "state-feedback")
        assert float(ds.rightmost_eigenvalue[i]) == same(direct.spectrum.rightmost_eigenvalue)
        assert float(ds.controller_design_rate[i]) == same(direct.spectrum.controller_design_rate)
        assert np.isnan(ds.observer_error_rightmost[i])  # no observer in state feedback


def test_provenance_is_in_the_store(tmp_path, scheduler):
    text = SPECTRUM + """
[[axis]]
key = "design.c1bar"
random = { distribution = "uniform", low = 2.0, high = 4.0, n = 2, seed = 11 }
"""
    run_campaign(spec_of(text, tmp_path), tmp_path / "store", scheduler=scheduler,
                 progress=False)
    attrs = opened(tmp_path / "store").attrs
    # truths: the spec's text and hashlib on it, the seed as written, git on this checkout
    assert attrs["thermobeam_version"] == __version__
    assert attrs["spec_toml"] == text
    assert attrs["spec_sha256"] == hashlib.sha256(text.encode()).hexdigest()
    assert attrs["base_configuration_sha256"] == hashlib.sha256(
        attrs["base_configuration_json"].encode()).hexdigest()
    assert json.loads(attrs["base_configuration_json"])["design"]["kernel_nx"] == 24
    assert json.loads(attrs["random_seeds"]) == {"axis[0] design.c1bar": 11}
    assert attrs["campaign_kind"] == "spectrum" and attrs["n_cases"] == "2"
    sessions = json.loads(attrs["sessions"])
    assert [s["session"] for s in sessions] == [0]
    assert sessions[0]["thermobeam_version"] == __version__
    revision = attrs["git_revision"]
    root = Path(__file__).resolve().parents[1]
    if subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True).returncode:
        assert revision == "unknown"  # not a git checkout
    else:  # HEAD or, if someone committed since the store was made, before it
        git = subprocess.run(["git", "merge-base", "--is-ancestor", revision, "HEAD"],
                             cwd=root, capture_output=True)
        assert git.returncode == 0, f"{revision} is not a commit of this checkout"
        assert attrs["git_status"] in ("clean", "modified")


def test_another_spec_on_a_store_is_refused_unless_overwrite(tmp_path, scheduler):
    first = spec_of(SPECTRUM + '[[axis]]\nkey = "design.c1bar"\nvalues = [2.0]\n', tmp_path,
                    "first.toml")
    second = spec_of(SPECTRUM + '[[axis]]\nkey = "design.c1bar"\nvalues = [3.0, 4.0]\n',
                     tmp_path, "second.toml")
    store = tmp_path / "store"
    run_campaign(first, store, scheduler=scheduler, progress=False)
    # truth: the store's own content, read afresh after each attempt
    with pytest.raises(ParameterError, match=r"another campaign spec.*overwrite=True"):
        run_campaign(second, store, scheduler=scheduler, progress=False)
    assert opened(store)["design.c1bar"].values.tolist() == [2.0]  # untouched
    other = tmp_path / "notes"
    other.mkdir()
    (other / "a.txt").write_text("x")
    with pytest.raises(ParameterError, match="not a campaign store"):
        run_campaign(first, other, scheduler=scheduler, progress=False)
    run_campaign(second, store, scheduler=scheduler, overwrite=True, progress=False)
    ds = opened(store)
    assert ds["design.c1bar"].values.tolist() == [3.0, 4.0]
    assert ds.attrs["spec_toml"] == second.read_text() and list(ds.status.values) == ["done"] * 2
    # no staging left behind; the stores' lock files stay (docs/campaigns.md, One writer)
    assert sorted(p.name for p in tmp_path.iterdir()) == [".notes.lock", ".store.lock",
                                                         "first.toml", "notes", "second.toml",
                                                         "store"]


def wait_for_pause(proc: subprocess.Popen) -> None:
    """Read the process's stderr up to the announcement of the test hook's pause."""
    seen = []
    for line in proc.stderr:
        if line.strip() == "thermobeam: test pause at campaign-batch":
            return
        seen.append(line)
    raise AssertionError("the driver ended without pausing:\n" + "".join(seen))


def group_members(group: int) -> list[int]:
    """The live (not zombie) processes of the process group ``group`` (Linux /proc)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rpartition(")")[2].split()  # state, ppid, pgrp, ...
        except OSError:
            continue
        if int(fields[2]) == group and fields[0] != "Z":
            out.append(int(stat.parent.name))
    return out


def test_resume_after_the_driver_is_killed(tmp_path, scheduler):
    # The driver (python -m thermobeam campaign, its own local cluster of one worker) is
    # killed with SIGKILL once its first batch of cases is in the store, while its worker is
    # computing more (the test hook THERMOBEAM_TEST_PAUSE_AT holds the driver there).
    poles = [[-1.0 - 0.05 * k, -3.0] for k in range(6)]
    spec = spec_of(SIMULATE + f'[[axis]]\nkey = "design.K_poles"\nvalues = {poles}\n', tmp_path)
    store = tmp_path / "store"
    env = {**os.environ, **WORKER_ENV, "THERMOBEAM_TEST_PAUSE_AT": "campaign-batch:60"}
    proc = subprocess.Popen([sys.executable, "-m", "thermobeam", "campaign", str(spec), "--store",
                             str(store), "--workers", "1", "--quiet"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        wait_for_pause(proc)
        assert len(group_members(proc.pid)) >= 2  # the driver and its worker process
        os.kill(proc.pid, signal.SIGKILL)
        assert proc.wait(timeout=30) == -signal.SIGKILL
        # its worker ends with it: nothing is left computing or writing
        deadline = time.monotonic() + 20
        while group_members(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert group_members(proc.pid) == []
    finally:
        for pid in group_members(proc.pid):
            os.kill(pid, signal.SIGKILL)
        proc.kill()
        proc.communicate()
    before = opened(store)
    finished = before.status.values == "done"
    assert 1 <= finished.sum() < 6 and set(before.status.values[~finished]) == {"pending"}
    assert store_counts(store) == {"done": finished.sum(), "failed": 0,
                                   "pending": 6 - finished.sum(), "cases": 6}
    # Rerun the same campaign: it resumes.
    summary = run_campaign(spec, store, scheduler=scheduler, progress=False)
    assert summary.session == 1 and summary.skipped == finished.sum()
    assert summary.computed == 6 - finished.sum() and summary.done == 6
    after = opened(store)
    # The finished cases were not recomputed: their session, times and worker are the killed
    # run's; every other case is the second session's.
    for name in ("session", "started_at", "finished_at", "worker", "wall_time_s"):
        assert np.array_equal(after[name].values[finished], before[name].values[finished]), name
    assert set(after.session.values[finished]) == {0}
    assert set(after.session.values[~finished]) == {1}
    assert len(json.loads(after.attrs["sessions"])) == 2
    # The same campaign uninterrupted gives the same store, but for where and when cases ran.
    run_campaign(spec, tmp_path / "reference", scheduler=scheduler, progress=False)
    reference = opened(tmp_path / "reference")
    assert set(after.variables) == set(reference.variables)
    for name in set(after.variables) - set(NONDETERMINISTIC):
        assert after[name].dims == reference[name].dims, name
        np.testing.assert_array_equal(after[name].values, reference[name].values, err_msg=name)
    assert list(after.status.values) == ["done"] * 6


def test_sigint_stops_the_driver_and_keeps_the_store(tmp_path, scheduler):
    spec = spec_of(SPECTRUM + '[[axis]]\nkey = "design.c1bar"\nvalues = [2.0, 3.0, 4.0, 5.0]\n',
                   tmp_path)
    store = tmp_path / "store"
    env = {**os.environ, **WORKER_ENV, "THERMOBEAM_TEST_PAUSE_AT": "campaign-batch:60"}
    proc = subprocess.Popen([sys.executable, "-m", "thermobeam", "campaign", str(spec), "--store",
                             str(store), "--scheduler", scheduler, "--quiet"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        wait_for_pause(proc)
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        rest = proc.stderr.read()
        assert proc.wait(timeout=30) == 130
        assert time.monotonic() - sent < 5  # the command line's watchdog allows 1.5 s
    finally:
        proc.kill()
        proc.communicate()
    counts = store_counts(store)
    lines = rest.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in rest
    assert lines[0] == (f"thermobeam: interrupted (SIGINT); campaign store {store} kept: "
                        f"{counts['done']} of 4 cases done, 0 failed, {counts['pending']} "
                        "pending (rerun the same command to resume)")
    assert counts["done"] >= 1 and counts["done"] + counts["pending"] == 4


def test_a_running_dask_scheduler_and_worker(tmp_path):
    env = {**os.environ, **WORKER_ENV}
    file = tmp_path / "scheduler.json"
    dask = Path(sys.executable).with_name("dask")
    started = [subprocess.Popen([str(dask), "scheduler", "--host", "127.0.0.1", "--port", "0",
                                 "--no-dashboard", "--scheduler-file", str(file)], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 60
        while not (file.exists() and file.stat().st_size):
            assert time.monotonic() < deadline and started[0].poll() is None
            time.sleep(0.1)
        address = json.loads(file.read_text())["address"]
        assert address.startswith("tcp://")
        started.append(subprocess.Popen([str(dask), "worker", address, "--nworkers", "1",
                                         "--nthreads", "1", "--no-dashboard"], env=env,
                                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        spec = spec_of(SPECTRUM + '[[axis]]\nkey = "design.c1bar"\nvalues = [2.0, 5.0]\n',
                       tmp_path)
        summary = run_campaign(spec, tmp_path / "store", scheduler=address, progress=False)
        ds = opened(tmp_path / "store")
        assert summary.done == 2
        sessions = json.loads(ds.attrs["sessions"])
        assert sessions[0]["scheduler"] == address and sessions[0]["workers"] == 1
        for i, c1bar in enumerate((2.0, 5.0)):
            direct = design_loop(scenario_with(design={"c1bar": c1bar}), "state-feedback")
            assert float(ds.rightmost_eigenvalue[i]) == same(direct.spectrum.rightmost_eigenvalue)
        with pytest.raises(ParameterError, match=r"workers.*with a scheduler"):
            run_campaign(spec, tmp_path / "other", scheduler=address, workers=2)
    finally:
        for proc in reversed(started):
            proc.terminate()
        for proc in reversed(started):
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def test_an_unreachable_scheduler_is_an_error_naming_it(tmp_path, monkeypatch):
    import socket

    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.setattr(campaign, "CONNECT_TIMEOUT_S", 1.0)
    spec = spec_of(SPECTRUM, tmp_path)
    with pytest.raises(ParameterError, match="'scheduler': cannot be reached"):
        run_campaign(spec, tmp_path / "store", scheduler=f"tcp://127.0.0.1:{port}")
    assert not (tmp_path / "store").exists()  # checked before any store is written


def test_bad_input_on_the_command_line_is_one_line_and_status_2(tmp_path, capsys):
    bad = spec_of(SPECTRUM + '[[axis]]\nkey = "design.c1bar"\nscale = "big"\n', tmp_path)
    store = str(tmp_path / "store")
    # In a process of its own: stderr is all there is.
    done = subprocess.run([sys.executable, "-m", "thermobeam", "campaign", str(bad), "--store",
                           store], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert done.stderr.splitlines() == [
        "thermobeam: error: parameter 'axis[0].scale': must be a non-empty list (got 'big')"]
    # The same entry point in this process, for more inputs.
    good = spec_of(SPECTRUM, tmp_path, "good.toml")
    for argv, named in (([str(tmp_path / "missing.toml")], "does not exist"),
                        ([str(bad), "--workers", "0"], "argument --workers: must be >= 1"),
                        ([str(good), "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"],
                         "parameter '--workers': sizes the local cluster")):
        assert main(["campaign", *argv, "--store", store]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("thermobeam: error:") and named in err[0], err
    assert not (tmp_path / "store").exists()


def test_load_spec_reads_a_file(tmp_path):
    path = spec_of(SPECTRUM, tmp_path, "my campaign.toml")
    spec = load_spec(path)
    assert spec.name == "my campaign" and spec.source == str(path) and spec.n_cases == 1
    # the same content in another layout is the same campaign (the store's identity)
    again = parse_spec("# a comment\n" + SPECTRUM.replace("c1bar = 3.0", "c1bar    = 3.0"))
    assert again.content_sha256 == spec.content_sha256 and again.sha256 != spec.sha256


def test_the_docs_list_every_run_setting_and_kind():
    from thermobeam.campaigns.cases import KINDS, RUN_KEYS

    page = (Path(__file__).resolve().parents[1] / "docs" / "campaigns.md").read_text()
    # The example spec of the page is a valid spec of the 3 x 3 x 4 cases it says it has.
    example = page.split("```toml\n", 1)[1].split("```", 1)[0]
    spec = parse_spec(example, "example.toml")
    assert spec.n_cases == 36 and "This spec has 3 x 3 x 4 = 36 cases" in page
    assert not build_cases(spec).refused
    for key in RUN_KEYS:  # the table of [run] and [measurement] keys
        table, _, name = key.partition(".")
        assert f"| `[{table}] {name}` |" in page, key
    for kind in KINDS:
        assert f"`{kind}`" in page, kind


def test_rate_and_margins_kinds_match_the_loop_computed_directly(scheduler, tmp_path):
    """Kinds "rate" (a control_period axis) and "margins" against thermobeam.robustness.loops and
    thermobeam.robustness.margins called here on the same design (the engine adds nothing)."""
    from thermobeam.robustness.loops import Implementation, LinearLoop
    from thermobeam.robustness.margins import delay_margin_nyquist, max_period

    spec = spec_of(BASE + """
[run]
kind = "rate"
loop = "output-feedback"
[[axis]]
key = "run.control_period"
values = [0.01, 0.05]
""", tmp_path)
    run_campaign(spec, tmp_path / "store", scheduler=scheduler, progress=False)
    ds = opened(tmp_path / "store")
    lp = LinearLoop.from_design(design_loop(scenario_with(), "output-feedback"))
    for i, h in enumerate((0.01, 0.05)):
        expected = lp.rate(Implementation(control_period=h, measurement_period=h))
        assert float(ds["rate"].values[i]) == pytest.approx(expected, rel=1e-8)
    assert float(ds["ideal_rate"].values[0]) == pytest.approx(lp.rate(), rel=1e-8)
    spec = spec_of(BASE + """
[run]
kind = "margins"
loop = "output-feedback"
""", tmp_path, "margins.toml")
    run_campaign(spec, tmp_path / "margins", scheduler=scheduler, progress=False)
    ds = opened(tmp_path / "margins")
    assert list(ds.status.values) == ["done"]
    tau = delay_margin_nyquist(lp, "input", points=1500).value
    assert float(ds["input_delay_margin"].values[0]) == pytest.approx(tau, rel=1e-8)
    h = max_period(lp, "both", rtol=0.02)
    got = float(ds["max_control_period"].values[0])
    assert (np.isnan(got) if h.status != "found" else got == pytest.approx(h.value, rel=1e-8))
    # the search's status and bracket are stored beside the value (Margin.STORED)
    assert str(ds["max_control_period_status"].values[0]) == h.status
    for side in ("lower", "upper"):
        stored, direct = float(ds[f"max_control_period_{side}"].values[0]), getattr(h, side)
        assert np.isnan(stored) if direct is None else stored == pytest.approx(direct, rel=1e-8)


def test_mismatch_axis_of_rate_cases_matches_the_mismatched_loop(scheduler, tmp_path):
    """A [mismatch] c0 axis of kind "rate": each case's rate against the loop with its plant
    in error built here (thermobeam.robustness.mismatch), and a bad delta refused naming its key."""
    from thermobeam.robustness.loops import LinearLoop
    from thermobeam.robustness.mismatch import mismatched_loop

    spec = spec_of(BASE + """
[run]
kind = "rate"
loop = "state-feedback"
[[axis]]
key = "mismatch.c0"
values = [-0.2, 0.3]
""", tmp_path)
    run_campaign(spec, tmp_path / "store", scheduler=scheduler, progress=False)
    ds = opened(tmp_path / "store")
    sc = scenario_with()
    d = design_loop(sc, "state-feedback")
    lp = LinearLoop.from_design(d)
    for i, delta in enumerate((-0.2, 0.3)):
        expected = mismatched_loop(lp, sc, d.plant.grid, {"c0": delta}).rate()
        assert float(ds["rate"].values[i]) == pytest.approx(expected, rel=1e-8)
    with pytest.raises(ParameterError, match=r"\[mismatch\] c0"):
        parse_spec(BASE + '[run]\nkind = "rate"\nloop = "state-feedback"\n[mismatch]\nc0 = -2.0\n',
                   "bad.toml")


def test_a_campaign_leaves_the_environment_as_it_was(tmp_path):
    """The nanny writes the workers' settings into its parent's environment; after a campaign
    this process's environment (which its subprocesses inherit) is what it was."""
    import os

    before = {k: os.environ.get(k) for k in campaign.WORKER_ENV}
    run_campaign(spec_of(SPECTRUM, tmp_path), tmp_path / "store", workers=1, progress=False)
    assert {k: os.environ.get(k) for k in campaign.WORKER_ENV} == before


# --- the full Timoshenko plant (run.model = "timoshenko") -------------------------------------

#: The paper's blade on the smallest grid of these tests (the plant on 12 intervals, kernels
#: on 48): its slender design is not stable there, so the truths are the library's own
#: computations on the same design, not a sign.
PAPER = """
[base]
preset = "paper"
[base.design]
kernel_nx = 48
[base.simulation]
nx = 12
"""


def paper_scenario():
    import tomllib

    return scenario_from_document(tomllib.loads(PAPER)["base"], "test", "paper")


def test_mu_axis_of_rate_cases_matches_the_slender_design_on_the_full_plant(scheduler, tmp_path):
    """A run.mu axis of kind "rate" on the full plant: each case's rate against
    full_plant_loop built here on the same design, and one design for all the cases."""
    from thermobeam.plant.timoshenko import TimoshenkoModel
    from thermobeam.robustness.full_plant import full_plant_loop
    from thermobeam.robustness.loops import LinearLoop

    mus = [1e-9, 1e-6, 1e-3, 0.343]
    spec = spec_of(PAPER + f"""
[run]
kind = "rate"
loop = "state-feedback"
model = "timoshenko"
[[axis]]
key = "run.mu"
values = {mus}
""", tmp_path)
    summary = run_campaign(spec, tmp_path / "store", scheduler=scheduler, progress=False)
    ds = opened(tmp_path / "store")
    assert list(ds.status.values) == ["done"] * len(mus)
    assert summary.designs == 1 and set(ds.design_group.values) == {0}  # one design, shared
    assert set(ds.design_source.values) <= {"shared", "cache"}
    assert ds["run.mu"].values.tolist() == mus
    sc = paper_scenario()
    d = design_loop(sc, "state-feedback")
    lp = LinearLoop.from_design(d)
    rates = [full_plant_loop(lp, d.plant, TimoshenkoModel.from_blade(sc.blade, mu=mu)).rate()
             for mu in mus]
    np.testing.assert_allclose(ds["rate"].values, rates, rtol=1e-8)
    np.testing.assert_allclose(ds["ideal_rate"].values, rates, rtol=1e-8)  # no hold, no delay
    assert len(set(np.round(rates, 6))) == len(mus)  # mu changes the plant: the rates differ
    assert all(abs(r - lp.rate()) > 1e-6 for r in rates)  # and none is the slender plant's


def test_full_plant_defaults_estimate_and_margins_match_the_library(tmp_path):
    """Output feedback on the full plant with mu left out (the blade's physical value), u1
    from the estimate and a root damping, evaluated in this process: kind "rate" against
    full_plant_loop, kind "margins" against thermobeam.robustness.margins on the same loop."""
    from thermobeam.campaigns.cases import evaluate_case
    from thermobeam.plant.timoshenko import TimoshenkoModel
    from thermobeam.robustness.full_plant import full_plant_loop
    from thermobeam.robustness.loops import Implementation, LinearLoop
    from thermobeam.robustness.margins import delay_margin_nyquist

    run = ('loop = "output-feedback"\nmodel = "timoshenko"\nu1_source = "estimate"\n'
           "root_damping = 0.5\n")
    rate_case, = build_cases(parse_spec(
        PAPER + f'[run]\nkind = "rate"\n{run}control_period = 0.01\n')).cases
    margins_case, = build_cases(parse_spec(PAPER + f'[run]\nkind = "margins"\n{run}')).cases
    sc = paper_scenario()
    d = design_loop(sc, "output-feedback")
    model = TimoshenkoModel.from_blade(sc.blade).with_(root_damping=0.5)
    assert model.mu == sc.blade.mu_phys == pytest.approx(0.343, abs=5e-4)
    lp = full_plant_loop(LinearLoop.from_design(d), d.plant, model, u1_source="estimate")
    got = evaluate_case(rate_case)
    assert got.error is None, got.error
    h = Implementation(control_period=0.01, measurement_period=0.01)
    assert got.outcome.rate == pytest.approx(lp.rate(h), rel=1e-8)
    assert got.outcome.ideal_rate == pytest.approx(lp.rate(), rel=1e-8)
    # The margins of that loop: not stable on this grid (its rate, computed here, is not
    # negative), so every margin is "unstable-nominal", a finding the case records (no error).
    assert not lp.rate() < 0
    with pytest.raises(ParameterError):  # no delay margin to search for
        delay_margin_nyquist(lp, "input", points=1500)
    got = evaluate_case(margins_case)
    assert got.error is None, got.error
    assert got.outcome.nominal_rightmost_eigenvalue == pytest.approx(lp.rate(), rel=1e-8)
    scalars = got.outcome.scalars()
    for name in ("max_control_period", "max_measurement_period", "input_delay_margin",
                 "measurement_delay_margin"):
        assert scalars[f"{name}_status"] == "unstable-nominal"
        assert np.isnan(scalars[name])


@pytest.mark.parametrize("base, run, named", [
    ("paper", 'model = "timoshenko"\nmu = -1.0', "parameter '[run] mu': must be > 0"),
    ("paper", 'model = "timoshenko"\nmu = 0.0', "parameter '[run] mu': must be > 0"),
    ("paper", 'model = "euler"', "parameter '[run] model': must be one of ['slender', "
     "'timoshenko']"),
    ("paper", 'model = "timoshenko"\nu1_source = "estimate"', "parameter '[run] u1_source': "
     "'estimate'"),
    ("paper", 'model = "timoshenko"\nu1_source = "sensor"', "parameter '[run] u1_source': must "
     "be one of"),
    ("paper", "mu = 0.1", "parameter '[run] mu': is a setting of the full plant"),
    ("paper", 'model = "slender"\nroot_damping = 0.2', "parameter '[run] root_damping': is a "
     "setting of the full plant"),
    ("paper", 'model = "timoshenko"\nroot_damping = -0.2', "parameter '[run] root_damping': "
     "must be >= 0"),
    ("paper", 'model = "timoshenko"\n[mismatch]\nE = 0.1', "parameter '[mismatch] E': scales a "
     "parameter of the slender plant"),
    ("system", 'model = "timoshenko"', "parameter '[run] model': 'timoshenko' is the full model "
     "of the blade"),
])
def test_full_plant_settings_are_refused_naming_the_key(tmp_path, capsys, base, run, named):
    """Refused before any work: status 2, one line naming the key as written."""
    base = {"paper": PAPER, "system": BASE}[base]
    bad = spec_of(base + f'[run]\nkind = "rate"\nloop = "state-feedback"\n{run}\n', tmp_path)
    assert main(["campaign", str(bad), "--store", str(tmp_path / "store")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("thermobeam: error:") and named in err[0], err
    assert not (tmp_path / "store").exists()


def test_full_plant_settings_on_an_axis_refuse_their_cases():
    spec = parse_spec(PAPER + """
[run]
kind = "rate"
loop = "state-feedback"
model = "timoshenko"
[[axis]]
key = "run.mu"
values = [-1.0, 0.1]
[[axis]]
key = "run.model"
values = ["timoshenko", "slender"]
""")
    built = build_cases(spec)
    assert [c.index for c in built.cases] == [2]  # mu = 0.1 on the full plant
    assert built.refused[0][0] == ("run.mu = -1.0, run.model = 'timoshenko': parameter 'run.mu': "
                                   "must be > 0 (got -1.0)")
    assert "run.model = 'slender': parameter 'run.mu': is a setting of the full plant" in (
        built.refused[3][0])
    # the kinds that do not run a plant do not read the settings
    with pytest.raises(ParameterError, match=r"'\[run\] model': is not used by kind 'spectrum'"):
        parse_spec(PAPER + '[run]\nkind = "spectrum"\nloop = "state-feedback"\n'
                   'model = "timoshenko"\n')


def test_a_full_model_base_is_refused_naming_the_key():
    # Truth: the key the user wrote; the plant of the cases is [run] model.
    from thermobeam.campaigns.engine import parse_spec

    spec = ('[base]\npreset = "paper"\n[base.model]\nkind = "timoshenko"\n'
            '[run]\nkind = "rate"\nloop = "state-feedback"\n')
    with pytest.raises(ParameterError, match=r"\[base\] \[model\] kind"):
        parse_spec(spec)


@pytest.mark.parametrize("address, says", [
    ("not a url", "is not a scheduler address"),
    ("inproc://x", "protocol 'inproc' is not tcp or tls"),
    ("tcp://127.0.0.1:1", "cannot be reached"),
])
def test_a_bad_scheduler_fails_in_one_line_before_any_client(tmp_path, address, says):
    # Before: a clean first line, then a Client.__del__ traceback and a 20 s wait. Checked
    # in a fresh process, where that traceback would appear on stderr at exit.
    with pytest.raises(ParameterError, match=says) as info:
        campaign.check_scheduler_address(address, "--scheduler")
    assert info.value.parameter == "--scheduler"
    spec = tmp_path / "s.toml"
    spec.write_text('name = "s"\n[base]\npreset = "paper"\n[run]\nkind = "spectrum"\n'
                    'loop = "open"\n')
    run = subprocess.run([sys.executable, "-m", "thermobeam", "campaign", str(spec),
                          "--store", str(tmp_path / "s.zarr"), "--scheduler", address],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "'--scheduler'" in lines[0] and says in lines[0], run.stderr
    assert not (tmp_path / "s.zarr").exists()
