"""Atomic files, runs published whole, signals deferred in critical sections, and ``--out``
checked before any work (thermobeam.io.output and the command line's use of it).

Independent truths: the bytes of the earlier file or run, compared before and after; the
directory listings themselves (no temporary or staging name may survive); the exit status and
stderr of the command line; a stand-in for the simulation that fails the test if it is called.
"""

import json
import os
import signal
import time

import numpy as np
import pytest
import xarray as xr

from thermobeam.cli import main
from thermobeam.errors import Interrupted, ParameterError
from thermobeam.io import output
from thermobeam.io.output import (
    STATUS,
    RunDirectory,
    atomic_path,
    atomic_write_netcdf,
    atomic_write_text,
    critical_section,
    interrupt_handling,
    prepare_output,
)


def listing(root):
    """Every path under ``root`` (relative), files with their bytes."""
    return {str(p.relative_to(root)): p.read_bytes() if p.is_file() else None
            for p in sorted(root.rglob("*"))}


def hidden(root):
    return [p for p in root.rglob(".*")]


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "summary.json"
    atomic_write_text(path, "old\n")
    with pytest.raises(RuntimeError, match="disk on fire"), atomic_path(path) as tmp:
        tmp.write_bytes(b"half a fi")  # some bytes written, then the writer fails
        raise RuntimeError("disk on fire")
    assert path.read_text() == "old\n" and hidden(tmp_path) == []


def test_a_failed_netcdf_write_leaves_the_old_file_readable(tmp_path, monkeypatch):
    path = tmp_path / "results.nc"
    old = xr.Dataset({"X": ("t", np.arange(5.0))})
    atomic_write_netcdf(old, path)

    def broken(self, target, **kw):
        with open(target, "wb") as fh:
            fh.write(b"\x89HDF\r\n\x1a\n" + b"\0" * 100)  # a truncated HDF5 header
        raise OSError("no space left on device")

    monkeypatch.setattr(xr.Dataset, "to_netcdf", broken)
    with pytest.raises(OSError, match="no space"):
        atomic_write_netcdf(xr.Dataset({"X": ("t", np.zeros(9))}), path)
    with xr.open_dataset(path) as ds:
        assert ds["X"].values.tolist() == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert hidden(tmp_path) == []


@pytest.mark.parametrize("swap", [True, False], ids=["renameat2-exchange", "two-renames"])
def test_overwrite_replaces_the_earlier_run_as_a_whole(tmp_path, monkeypatch, swap):
    if not swap:
        monkeypatch.setattr(output, "_exchange", lambda a, b: False)
    target = tmp_path / "run"
    with RunDirectory(target) as run:
        atomic_write_text(run.path / "summary.json", "first\n")
        atomic_write_text(run.path / "stale.png", "a figure of the first run\n")
    assert listing(target) == {"summary.json": b"first\n",
                               "stale.png": b"a figure of the first run\n"}
    with pytest.raises(ParameterError, match=r"out_dir.*overwrite=True"):
        RunDirectory(target)
    with RunDirectory(target, overwrite=True) as run:
        atomic_write_text(run.path / "summary.json", "second\n")
    assert listing(target) == {"summary.json": b"second\n"}  # no stale figure beside it
    assert hidden(tmp_path) == []


def test_publish_into_an_empty_directory_and_below_missing_parents(tmp_path):
    (tmp_path / "empty").mkdir()
    for target in (tmp_path / "empty", tmp_path / "a" / "b" / "c"):
        with RunDirectory(target) as run:
            atomic_write_text(run.path / "x.txt", "x\n")
        assert listing(target) == {"x.txt": b"x\n"}
    assert hidden(tmp_path) == []


def test_an_interrupt_keeps_the_earlier_run_intact(tmp_path):
    target = tmp_path / "run"
    with RunDirectory(target) as run:
        atomic_write_text(run.path / "summary.json", "earlier\n")
    before = listing(target)
    with pytest.raises(Interrupted), RunDirectory(target, overwrite=True) as run:
        atomic_write_text(run.path / "summary.json", "new\n")
        raise Interrupted(signal.SIGTERM)
    assert listing(target) == before and hidden(tmp_path) == []


def test_an_interrupt_without_earlier_run_publishes_the_finished_parts_marked(tmp_path):
    target = tmp_path / "run"
    with pytest.raises(Interrupted), RunDirectory(target) as run:
        with RunDirectory(run.path / "open-loop") as sub:  # a finished sub-run
            atomic_write_text(sub.path / "summary.json", "{}\n")
        raise Interrupted(signal.SIGINT)
    status = json.loads((target / STATUS).read_text())
    assert status == {"complete": False, "reason": "interrupted by SIGINT",
                      "complete_parts": ["open-loop"], "incomplete_parts": []}
    assert hidden(tmp_path) == []


def test_an_error_with_nothing_finished_leaves_nothing(tmp_path):
    target = tmp_path / "new" / "run"
    with pytest.raises(ZeroDivisionError), RunDirectory(target):
        1 / 0  # noqa: B018
    assert list(tmp_path.iterdir()) == []  # not even the parent it had created


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_signals_are_deferred_to_the_end_of_a_critical_section(signum):
    with interrupt_handling():
        with pytest.raises(Interrupted) as info, critical_section():
            os.kill(os.getpid(), signum)
            time.sleep(0.05)  # the handler runs here and must not raise
            finished = True
        assert finished and info.value.signum == signum
    with interrupt_handling():
        t0 = time.monotonic()
        with pytest.raises(Interrupted):  # outside a critical section: at once
            os.kill(os.getpid(), signum)
            time.sleep(1.0)
        assert time.monotonic() - t0 < 0.5


def test_a_critical_section_defers_ctrl_c_in_library_use():
    # Python's own handler, as in an interactive session (a suite started in the background
    # inherits SIGINT ignored, which a critical section leaves as it is)
    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt), critical_section():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
            finished = True
        assert finished and signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, inherited)


def test_a_critical_section_leaves_an_ignored_ctrl_c_ignored():
    inherited = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with critical_section():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN  # and nothing raised
    finally:
        signal.signal(signal.SIGINT, inherited)


def test_prepare_output_refuses_bad_targets_and_creates_nothing(tmp_path):
    (tmp_path / "file.txt").write_text("x")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "old").write_text("x")
    for path, says in ((tmp_path / "file.txt", "is a file"),
                       (tmp_path / "file.txt" / "below", "lies below a file"),
                       (tmp_path / "full", "--overwrite")):
        with pytest.raises(ParameterError, match="--out") as info:
            prepare_output(path)
        assert says in str(info.value)
    assert prepare_output(tmp_path / "full", overwrite=True) == (tmp_path / "full").resolve()
    with pytest.raises(ParameterError, match="current directory"):
        prepare_output(os.getcwd(), overwrite=True)  # never wipe the directory one works in
    assert prepare_output(tmp_path / "new" / "deeper") == (tmp_path / "new" / "deeper").resolve()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt", "full"]


def _no_work(*args, **kw):
    raise AssertionError("computing started although --out is unusable")


def _refusals(tmp_path):
    (tmp_path / "file.txt").write_text("x")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "old").write_text("an earlier run\n")
    yield str(tmp_path / "file.txt"), "is a file"
    yield str(tmp_path / "file.txt" / "below"), "lies below a file"
    yield str(tmp_path / "full"), "--overwrite"


@pytest.mark.parametrize("command", [
    ["simulate", "--preset", "paper", "--nx", "16", "--t-final", "1", "--quiet"],
    ["reproduce", "--quick", "--quiet"],
    ["kernels", "--preset", "paper", "--nx", "48"],
])
def test_cli_refuses_an_unusable_out_before_any_work(tmp_path, capsys, patch_everywhere,
                                                   command):
    import thermobeam.design.control
    import thermobeam.runs.run
    import thermobeam.studies.reproduce

    patch_everywhere(thermobeam.runs.run, "simulate_scenario", _no_work)
    patch_everywhere(thermobeam.studies.reproduce, "design_loop", _no_work)
    patch_everywhere(thermobeam.design.control, "design_K", _no_work)
    for out, says in _refusals(tmp_path):
        before = listing(tmp_path)
        assert main([*command, "--out", out]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("thermobeam: error: parameter '--out'")
        assert says in err and "Traceback" not in err
        assert listing(tmp_path) == before


def test_cli_refuses_an_unwritable_parent(tmp_path, capsys, patch_everywhere):
    import thermobeam.runs.run

    patch_everywhere(thermobeam.runs.run, "simulate_scenario", _no_work)
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    if os.access(locked, os.W_OK):
        pytest.skip("running as root: a read-only mode does not stop writes")
    assert main(["simulate", "--preset", "paper", "--out", str(locked / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "parameter '--out'" in err and "not writable" in err


def test_cli_overwrite_leaves_no_stale_figure(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "xi_surface.png").write_bytes(b"a figure of an earlier run")
    argv = ["simulate", "--preset", "paper", "--nx", "16", "--t-final", "0.5", "--dt-out", "0.05",
            "--out", str(out), "--quiet", "--no-figures"]
    assert main(argv) == 2 and "--overwrite" in capsys.readouterr().err
    assert main([*argv, "--overwrite"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["results.nc", "summary.json"]
    with xr.open_dataset(out / "results.nc") as ds:
        assert ds.sizes["t"] == 11
    assert hidden(tmp_path) == []


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs Linux's /proc")
def test_an_out_that_cannot_be_created_is_refused_before_any_work(tmp_path, capsys,
                                                                  patch_everywhere):
    # /proc takes no new directory whatever the permission bits say (root passes os.access):
    # the probe finds it at once, before the run, naming --out.
    import thermobeam.runs.run

    with pytest.raises(ParameterError, match="cannot be created in /proc") as info:
        output.prepare_output("/proc/thermobeam-test/run", key="--out")
    assert info.value.parameter == "--out"

    def no_run(*args, **kwargs):
        raise AssertionError("the simulation ran before --out was checked")

    patch_everywhere(thermobeam.runs.run, "simulate_scenario", no_run)
    assert main(["simulate", "--out", "/proc/thermobeam-test/run", "--t-final", "1",
                 "--nx", "16", "--no-figures", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "'--out'" in err and "Traceback" not in err and "internal error" not in err


def test_the_creatability_probe_leaves_nothing(tmp_path):
    before = sorted(os.listdir(tmp_path))
    assert output.prepare_output(tmp_path / "a" / "b") == (tmp_path / "a" / "b").resolve()
    assert sorted(os.listdir(tmp_path)) == before
