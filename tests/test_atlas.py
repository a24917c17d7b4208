"""The atlas pipeline end to end on the generic test plant (small grids), and its contract:
the JSON keys of the issue per loop, margins that are consistent with the loop's own rate at
the reported value (a second evaluation, not the search's), and the report's table.

The paper's blade is the subject of ``thermobeam atlas --preset paper``
(docs/robustness.md); its numbers are too slow for the suite.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from thermobeam.campaigns.store import store_counts
from thermobeam.errors import ParameterError
from thermobeam.examples.plants import generic_output_feedback_scenario
from thermobeam.robustness.atlas_task import (
    SHARED_MARGINS,
    AtlasTaskSettings,
    GridResult,
    grid_task,
)
from thermobeam.robustness.loop_margins import LoopMargins
from thermobeam.robustness.loops import LinearLoop
from thermobeam.robustness.margins import period_implementation
from thermobeam.runs.run import build_plant, design_loop, state_feedback_design
from thermobeam.studies.atlas import AtlasSettings, run_atlas

AP = "output-feedback-applied-predictor"
KEYS = ("max_control_period", "input_delay_margin", "mismatch_margins", "saturation_amplitude",
        "nominal_rightmost_eigenvalue")


@pytest.fixture(scope="module")
def atlas(tmp_path_factory):
    sc = generic_output_feedback_scenario()
    settings = AtlasSettings(nx=(20, 24), designs=("state-feedback", "output-feedback",
                                                   "output-feedback-applied-predictor", "lqg"),
                             mismatch=("c0",), t_check=40.0)
    out = tmp_path_factory.mktemp("atlas") / "run"
    run_atlas(sc, out, settings)
    return sc, out, json.loads((out / "atlas.json").read_text())


def test_atlas_has_every_key_per_loop_and_a_report(atlas):
    _, out, a = atlas
    for name in ("state-feedback", "output-feedback", "output-feedback-applied-predictor",
                 "lqg"):
        e = a["loops"][name]
        for k in KEYS:
            assert k in e
    of = a["loops"]["output-feedback"]
    for k in ("max_measurement_period", "measurement_delay_margin"):
        assert k in of
    assert "c0" in of["mismatch_margins"] and len(of["mismatch_margins"]["c0"]) == 2
    mc = a["loops"]["state-feedback"]["monte_carlo"]
    assert mc["n"] == 20 and 0.0 <= mc["fraction_stable"] <= 1.0
    assert len(mc["samples"]["rates"]) == 20
    report = (out / "report.md").read_text()
    assert "| state-feedback |" in report and (out / "margins.png").stat().st_size > 0
    # The diagnostic of the plant: the generic plant's chain from its q1 (closed form).
    sc = atlas[0]
    (chain,) = a["diagnostic"]["slender"]["chains"]
    assert chain["gain"] == pytest.approx(abs(sc.system.q1))
    assert chain["abscissa"] == pytest.approx(
        np.log(abs(sc.system.q1)) / (sc.system.eps1 + sc.system.eps2))
    assert "## Can a delay-robust design exist?" in report and "chain transverse" in report


def test_reported_period_margin_separates_stable_from_unstable(atlas):
    """Recompute the state-feedback loop's rate at 0.9x and 1.1x the reported h*."""
    sc, _, a = atlas
    h = a["loops"]["state-feedback"]["max_control_period"]
    assert isinstance(h, float)
    d = state_feedback_design(design_loop(sc, "output-feedback", build_plant(sc, nx=24)))
    lp = LinearLoop.from_design(d)
    assert lp.rate(period_implementation("control", 0.9 * h)) < 0
    assert lp.rate(period_implementation("control", 1.1 * h)) > 0


def test_existing_atlas_is_not_overwritten(atlas, tmp_path):
    sc, out, _ = atlas
    with pytest.raises(ParameterError, match="'--out': holds a finished atlas"):
        run_atlas(sc, out, AtlasSettings(nx=(20, 24), designs=("state-feedback",),
                                          mismatch=()))


def test_store_holds_the_margins_of_the_json(atlas):
    # Truth: atlas.json, written from the stored results (result_json) by another path
    # (Margin.to_json) than the store's margin variables (Margin.stored).
    import xarray as xr

    _, out, a = atlas
    ds = xr.open_zarr(out / "store.zarr").load()
    assert set(ds["status"].values) == {"done"} and ds.attrs["campaign_kind"] == "atlas"
    assert sorted(set(ds["atlas.nx"].values.tolist())) == [20, 24]
    for name, e in a["loops"].items():
        (i,) = np.flatnonzero((ds["atlas.loop"].values == name) & (ds["atlas.nx"].values == 24))
        assert bool(ds["atlas.checks"].values[i])
        assert ds.nominal_rightmost_eigenvalue.values[i] == e["nominal_rightmost_eigenvalue"]
        for key in ("max_control_period", "input_delay_margin"):
            v = e[key]
            if isinstance(v, float):
                assert ds[key].values[i] == v and ds[f"{key}_status"].values[i] == "found"
            else:
                assert np.isnan(ds[key].values[i])
        # a loop's case does not hold the margins it shares: atlas.json takes them from the
        # case of the loop it shares them with
        shared = e.get("shared_from") is not None
        assert shared == (name == AP)
        if name != "state-feedback":  # the loops with an observer
            for key in ("max_control_only_period", "measurement_delay_margin"):
                assert (ds[f"{key}_status"].values[i] == "not computed") == shared, key
        stored = GridResult.from_json(str(ds["result_json"].values[i]))
        assert stored.shared_from == ("output-feedback" if shared else None)
        assert (stored.monte_carlo is None and not stored.margins.mismatch_margins) == shared
        # the stored result reads back as the record it was written from, exactly
        text = str(ds["result_json"].values[i])
        assert GridResult.from_json(text).to_json() == text


SCRIPT = """
import sys
from thermobeam.examples.plants import generic_output_feedback_scenario
from thermobeam.studies.atlas import AtlasSettings, run_atlas

if __name__ == "__main__":
    settings = AtlasSettings(nx=(20, 24), designs=("state-feedback",), mismatch=("c0",),
                             t_check=40.0)
    run_atlas(generic_output_feedback_scenario(), sys.argv[1], settings)
"""


def test_an_atlas_killed_after_a_task_resumes_without_it_and_equals_the_serial_run(
        atlas, tmp_path):
    # The driver is killed (SIGKILL) once its first task is in the store (the test hook
    # holds it there); the same atlas run again, on a local cluster of two worker
    # processes, computes only the other task.  Truth: the module's fixture (one worker,
    # not interrupted; one BLAS thread each, so the last digits may differ).
    from test_campaign import WORKER_ENV, group_members, wait_for_pause

    script = tmp_path / "atlas_run.py"
    script.write_text(SCRIPT)
    out = tmp_path / "resumed"
    env = {**os.environ, **WORKER_ENV, "THERMOBEAM_TEST_PAUSE_AT": "campaign-batch:60"}
    proc = subprocess.Popen([sys.executable, str(script), str(out)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        wait_for_pause(proc)
        os.kill(proc.pid, signal.SIGKILL)
        assert proc.wait(timeout=30) == -signal.SIGKILL
        deadline = time.monotonic() + 20
        while group_members(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.1)
    finally:
        for pid in group_members(proc.pid):
            os.kill(pid, signal.SIGKILL)
        proc.kill()
        proc.communicate()
    counts = store_counts(out / "store.zarr")
    assert counts["done"] == 1 and counts["pending"] == 1 and not (out / "atlas.json").exists()
    sc, _, a = atlas
    settings = AtlasSettings(nx=(20, 24), designs=("state-feedback",), mismatch=("c0",),
                             t_check=40.0)
    b = run_atlas(sc, out, settings, workers=2)
    assert b["workers"] == 2 and b["tasks_resumed"] == 1 and b["tasks_computed"] == 1
    serial, resumed = a["loops"]["state-feedback"], b["loops"]["state-feedback"]
    for key in ("nominal_rightmost_eigenvalue", "max_control_period", "input_delay_margin",
                "input_delay_margin_spectrum", "saturation_amplitude"):
        assert isinstance(serial[key], float)
        assert resumed[key] == pytest.approx(serial[key], rel=1e-6), key
    for p, pair in serial["mismatch_margins"].items():  # a number or its bound (exact)
        for x, y in zip(pair, resumed["mismatch_margins"][p], strict=True):
            assert y == (pytest.approx(x, rel=1e-6) if isinstance(x, float) else x)
    assert resumed["cross_checks"].keys() == serial["cross_checks"].keys()
    # finished now: the same command refuses to redo it, --overwrite starts over
    with pytest.raises(ParameterError, match="'--out': holds a finished atlas"):
        run_atlas(sc, out, settings)


def test_an_atlas_directory_holding_anything_else_is_refused(tmp_path):
    out = tmp_path / "notes"
    out.mkdir()
    (out / "a.txt").write_text("x")
    settings = AtlasSettings(nx=(20, 24), designs=("state-feedback",), mismatch=())
    with pytest.raises(ParameterError, match="'--out': is a non-empty directory that is not "
                                             "an unfinished atlas"):
        run_atlas(generic_output_feedback_scenario(), out, settings)
    assert sorted(p.name for p in out.iterdir()) == ["a.txt"]


def test_one_pair_of_simulations_checks_both_input_delay_margins(atlas):
    # The two methods' margins (loop transfer; transport-line spectrum) agree, so one pair of
    # simulations at 0.8x the smaller and 1.25x the larger checks both.
    _, _, a = atlas
    e = a["loops"]["state-feedback"]
    pair = [e["input_delay_margin"], e["input_delay_margin_spectrum"]]
    assert max(pair) / min(pair) <= 1.05
    c, s = e["cross_checks"]["input_delay_margin"], e["cross_checks"][
        "input_delay_margin_spectrum"]
    assert s["shared_with"] == "input_delay_margin" and s["below"] == c["below"]
    assert c["below"] == pytest.approx(0.8 * min(pair)) and c["above"] == pytest.approx(
        1.25 * max(pair))
    assert c["passed"] and c["below_rate"] < 0 <= c["above_rate"]


def test_the_margins_a_loop_shares_are_those_its_own_task_computes(atlas):
    # Truth: the applied-predictor loop's task run on its own, every margin its own search,
    # against its entry, whose shared parts came from the output feedback's task.
    sc, _, a = atlas
    e = a["loops"][AP]
    assert e["shared_from"] == {"loop": "output-feedback", "keys": [
        *SHARED_MARGINS, "mismatch_margins", "monte_carlo"], "cross_checks": [*SHARED_MARGINS]}
    own = json.loads(GridResult.from_json(grid_task(
        sc, AP, 24, True, AtlasTaskSettings(mismatch=("c0",), t_check=40.0)).to_json()
        ).to_json())  # its JSON, as the store keeps it
    fine = own["margins"]
    for key, m in LoopMargins.from_dict(fine).single():
        assert e[key] == m.to_json(), key
    (mm,) = LoopMargins.from_dict(fine).mismatch_margins
    assert e["mismatch_margins"]["c0"] == [mm.negative.to_json(), mm.positive.to_json()]
    assert e["monte_carlo"] == own["monte_carlo"]
    assert e["cross_checks"] == own["cross_checks"]
    assert fine["measurement_delay_margin"] is not None and own["monte_carlo"] is not None


def test_every_simulated_cross_check_of_the_fixture_passes(atlas):
    # Truth: simulations (thermobeam.robustness.loops.simulate_loop, not the spectra that found the
    # margins) decaying at 0.8x and not decaying at 1.25x each margin, over 40 time units.
    _, _, a = atlas
    simulated = 0
    for name, e in a["loops"].items():
        for key, c in e["cross_checks"].items():
            if "skipped" not in c:
                simulated += 1
                assert c["passed"], (name, key, c)
    assert simulated >= 8


def test_an_atlas_stopped_before_its_last_file_is_finished_from_its_store(atlas, tmp_path):
    # The report and figures written, atlas.json not (its last file): the same atlas run
    # again computes nothing and writes the same atlas.  Truth: the fixture's atlas.json.
    import shutil

    sc, out, a = atlas
    again = tmp_path / "again"
    shutil.copytree(out, again)
    (again / "atlas.json").unlink()
    settings = AtlasSettings(nx=(20, 24), designs=("state-feedback", "output-feedback",
                                                   "output-feedback-applied-predictor", "lqg"),
                             mismatch=("c0",), t_check=40.0)
    b = run_atlas(sc, again, settings)
    assert b["tasks_computed"] == 0 and b["tasks_resumed"] == 8
    assert json.loads((again / "atlas.json").read_text())["loops"] == a["loops"]
    assert "computing 0 tasks (8 finished before" in (again / "report.md").read_text()


def test_an_overwrite_that_fails_its_checks_loses_nothing_the_store_holds(atlas, tmp_path,
                                                                          monkeypatch):
    # --overwrite removes only the finished atlas's last file before the campaign's own checks
    # (here an unreachable scheduler): the store stays, and the same atlas, run again in that
    # directory as the current one, is finished from it with nothing computed.
    import shutil

    sc, out, a = atlas
    again = tmp_path / "again"
    shutil.copytree(out, again)
    settings = AtlasSettings(nx=(20, 24), designs=("state-feedback", "output-feedback",
                                                   "output-feedback-applied-predictor", "lqg"),
                             mismatch=("c0",), t_check=40.0)
    with pytest.raises(ParameterError, match="'--scheduler'"):
        run_atlas(sc, again, settings, overwrite=True, scheduler="tcp://127.0.0.1:1",
                  workers=None)
    assert not (again / "atlas.json").exists() and (again / "store.zarr").is_dir()
    monkeypatch.chdir(again)
    b = run_atlas(sc, ".", settings)
    assert b["tasks_computed"] == 0 and b["loops"] == a["loops"]
