"""SIGINT and SIGTERM in every phase of a real ``thermobeam`` process, and internal errors.

The command line runs as a subprocess; the test hook ``THERMOBEAM_TEST_PAUSE_AT=<point>[:<s>]``
(thermobeam.io.output.pause_point) makes it announce a named point on stderr and sleep there, and
the signal is sent on the announcement.  Independent truths: the wall clock from the signal to
the exit, the exit status, stderr, and the files on disk, opened afresh (every results.nc must
open with all its variables and its full time axis; an earlier run must keep its bytes).
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import xarray as xr

from thermobeam.cli import main

SIM = ["simulate", "--preset", "paper", "--loop", "open", "--nx", "16", "--t-final", "1",
       "--dt-out", "0.05", "--quiet", "--no-figures"]
SMALL_TOML = 'preset = "paper"\n[design]\nkernel_nx = 48\nobserver_nx = 16\n'
REPRO = ["reproduce", "--no-study", "--no-figures", "--nx", "64", "--t-open", "0.5",
         "--t-closed", "1", "--dt-out", "0.05", "--quiet"]
RUN_STEPS = {"open-loop": 11, "output-feedback": 21, "output-feedback-d0": 21,
             "state-feedback": 21}
VARIABLES = ("xi", "eta", "u", "X", "z", "d", "U")


def interrupt(argv, point, signum, cwd):
    """Run the command line, send ``signum`` when it announces ``point``; (status, seconds
    from the signal to the exit, stderr without the hook's lines)."""
    env = dict(os.environ, THERMOBEAM_TEST_PAUSE_AT=point, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "thermobeam", *argv], cwd=cwd, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    before = ""
    while not (line := proc.stderr.readline()).startswith("thermobeam: test pause at"):
        assert line, before + proc.stderr.read()  # ended without reaching the point
        before += line
    t0 = time.monotonic()
    proc.send_signal(signum)
    err = proc.stderr.read()
    status = proc.wait(timeout=30)
    assert "Traceback" not in before, before
    return status, time.monotonic() - t0, err


def assert_one_line_exit(status, seconds, err, signum):
    assert status == 128 + signum
    assert seconds < 2.0, f"{seconds:.2f} s from the signal to the exit"
    assert "Traceback" not in err and err.count("\n") == 1, err
    assert err.startswith(f"thermobeam: interrupted ({signal.Signals(signum).name})"), err


def assert_whole(out: Path, steps: dict[str, int]):
    """Every results.nc under ``out`` is a whole run; no temporary or staging name is left."""
    assert not list(out.parent.rglob(".*")), list(out.parent.rglob(".*"))
    found = {}
    for nc in out.rglob("results.nc"):
        with xr.open_dataset(nc) as ds:
            assert all(v in ds for v in VARIABLES), nc
            found[nc.parent.name] = ds.sizes["t"]
            assert ds["t"].values[-1] == pytest.approx(ds.attrs["t_final"])
    assert found == steps


def snapshot(root: Path):
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file()}


@pytest.fixture(scope="module")
def earlier(tmp_path_factory) -> Path:
    """A complete earlier run (simulate) to be protected by the interrupted ones."""
    out = tmp_path_factory.mktemp("earlier") / "run"
    subprocess.run([sys.executable, "-m", "thermobeam", *SIM, "--out", str(out)],
                   check=True, capture_output=True)
    return out


def test_simulate_interrupted_while_designing_writes_nothing(tmp_path):
    status, seconds, err = interrupt([*SIM, "--out", "run"], "design", signal.SIGINT, tmp_path)
    assert_one_line_exit(status, seconds, err, signal.SIGINT)
    assert "nothing written" in err and list(tmp_path.iterdir()) == []


def test_simulate_terminated_while_simulating_writes_nothing(tmp_path):
    status, seconds, err = interrupt([*SIM, "--out", "run"], "simulate:0.5", signal.SIGTERM,
                                     tmp_path)
    assert_one_line_exit(status, seconds, err, signal.SIGTERM)
    assert list(tmp_path.iterdir()) == []


def test_simulate_interrupted_in_the_netcdf_write_keeps_a_whole_file(tmp_path):
    # The signal arrives inside the netCDF write: deferred to its end, so results.nc is whole;
    # the run is published marked incomplete (summary.json was not written yet).
    status, seconds, err = interrupt([*SIM, "--out", "run"], "netcdf:0.3", signal.SIGINT,
                                     tmp_path)
    assert_one_line_exit(status, seconds, err, signal.SIGINT)
    out = tmp_path / "run"
    assert "partial results saved in run" in err
    assert json.loads((out / "status.json").read_text())["complete_parts"] == ["results.nc"]
    assert_whole(out, {"run": 21})


def test_an_interrupted_overwrite_keeps_the_earlier_run(tmp_path, earlier):
    before = snapshot(earlier)
    status, seconds, err = interrupt([*SIM, "--out", str(earlier), "--overwrite"],
                                     "netcdf:0.3", signal.SIGTERM, tmp_path)
    assert_one_line_exit(status, seconds, err, signal.SIGTERM)
    assert "earlier results" in err and snapshot(earlier) == before
    assert_whole(earlier, {"run": 21})


def test_the_watchdog_ends_a_process_stuck_in_a_critical_section(tmp_path):
    # 5 s inside the netCDF write: the deferred signal cannot be raised in time, so the
    # watchdog removes the staging directory and exits 1.5 s after the signal.
    status, seconds, err = interrupt([*SIM, "--out", "run"], "netcdf:5", signal.SIGTERM,
                                     tmp_path)
    assert_one_line_exit(status, seconds, err, signal.SIGTERM)
    assert "unfinished output removed" in err and list(tmp_path.iterdir()) == []


def test_reproduce_interrupted_while_designing_writes_nothing(tmp_path):
    (tmp_path / "small.toml").write_text(SMALL_TOML)
    status, seconds, err = interrupt([*REPRO, "--config", "small.toml", "--out", "rep"],
                                     "design:0", signal.SIGINT, tmp_path)
    assert_one_line_exit(status, seconds, err, signal.SIGINT)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["small.toml"]


@pytest.mark.slow
def test_reproduce_terminated_in_its_first_netcdf_write_keeps_that_file(tmp_path):
    (tmp_path / "small.toml").write_text(SMALL_TOML)
    status, seconds, err = interrupt([*REPRO, "--config", "small.toml", "--out", "rep"],
                                     "netcdf:0.3", signal.SIGTERM, tmp_path)
    assert_one_line_exit(status, seconds, err, signal.SIGTERM)
    # The open loop's results.nc is whole; its summary.json was not written yet, so the run
    # and the reproduction are both marked incomplete, each saying what it holds.
    out = tmp_path / "rep"
    status = json.loads((out / "status.json").read_text())
    assert status["complete"] is False and status["incomplete_parts"] == ["open-loop"]
    status = json.loads((out / "open-loop" / "status.json").read_text())
    assert status["complete"] is False and status["complete_parts"] == ["results.nc"]
    assert_whole(out, {"open-loop": RUN_STEPS["open-loop"]})


@pytest.mark.slow
def test_reproduce_interrupted_in_the_write_phase_keeps_every_finished_run(tmp_path):
    (tmp_path / "small.toml").write_text(SMALL_TOML)
    status, seconds, err = interrupt([*REPRO, "--config", "small.toml", "--out", "rep"],
                                     "write", signal.SIGINT, tmp_path)
    assert_one_line_exit(status, seconds, err, signal.SIGINT)
    out = tmp_path / "rep"
    assert json.loads((out / "status.json").read_text())["complete_parts"] == sorted(RUN_STEPS)
    assert not (out / "summary.json").exists() and not (out / "report.md").exists()
    assert_whole(out, RUN_STEPS)


@pytest.mark.slow
def test_reproduce_interrupted_over_an_earlier_run_keeps_it(tmp_path, earlier):
    (tmp_path / "small.toml").write_text(SMALL_TOML)
    before = snapshot(earlier)
    status, seconds, err = interrupt([*REPRO, "--config", "small.toml", "--out", str(earlier),
                                      "--overwrite"], "write", signal.SIGTERM, tmp_path)
    assert_one_line_exit(status, seconds, err, signal.SIGTERM)
    assert snapshot(earlier) == before
    assert_whole(earlier, {"run": 21})


def test_an_internal_error_is_one_line_and_a_traceback_file(tmp_path, capsys, patch_everywhere):
    import thermobeam.runs.run

    def broken(*args, **kw):
        raise RuntimeError("a bug deep inside")

    patch_everywhere(thermobeam.runs.run, "simulate_scenario", broken)
    assert main([*SIM, "--out", str(tmp_path / "run")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("thermobeam: internal error: RuntimeError: a bug deep inside; "
                          "traceback written to ")
    path = Path(err.split("traceback written to ")[1].split(";")[0].strip())
    text = path.read_text()
    assert "Traceback" in text and "a bug deep inside" in text and "broken" in text
    path.unlink()
    assert not (tmp_path / "run").exists()


GC_SIGNAL_SCRIPT = """
import gc, os, signal, sys, time
from thermobeam.io.output import interrupt_handling
from thermobeam.errors import Interrupted
fired = []
def callback(phase, info):  # a garbage-collector callback that is running when SIGTERM comes
    if phase == "start" and not fired:
        fired.append(1)
        os.kill(os.getpid(), signal.SIGTERM)
        t = time.monotonic()
        while time.monotonic() - t < 0.05:
            pass
gc.callbacks.append(callback)
try:
    with interrupt_handling(grace=5.0):
        gc.collect()
        time.sleep(2.0)
        print("not interrupted")
except Interrupted as exc:
    print("interrupted", exc.signum)
    sys.exit(3)
"""


def test_a_signal_inside_a_garbage_collector_callback_still_interrupts(tmp_path):
    # Python swallows an exception raised in a gc callback (distributed registers one in the
    # driver's scheduler): it printed "Exception ignored" with a traceback, and the process ran
    # on until the watchdog stopped it.  Truth: the signal's Interrupted reaches the block.
    script = tmp_path / "gc_signal.py"
    script.write_text(GC_SIGNAL_SCRIPT)
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 3 and out.stdout.split() == ["interrupted", str(int(signal.SIGTERM))]
    assert "Exception ignored" not in out.stderr and "Traceback" not in out.stderr
