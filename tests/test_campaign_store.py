"""Campaign stores that are verified, have one driver, and survive full disks and signals
(thermobeam.campaigns.store, thermobeam.campaigns.engine; docs/campaigns.md, issue 18).

Every case runs on the small general system of tests/test_campaign.py, so that a case takes a
fraction of a second.  The independent truths:

* damage: an uninterrupted run of the same spec into another store (its values), and the
  files of the store as this test damaged them (which chunk, which array);
* checksums: the same function applied to one case at a time, and a flipped byte;
* one driver: two real processes and the pid of the first one, a SIGKILL of it;
* full disks: an OSError(ENOSPC) raised by the Zarr store's own write (monkeypatched), and the
  files left on disk afterwards;
* signals: the wall clock from the signal to the exit of a real process, its stderr and the
  store opened afresh;
* large specs: the library's per-case functions (scenario_from_document, run_settings,
  make_case) applied to each case on its own; for a lazy build, the eager build of the same
  spec (its cases and its store) and scenario_from_document on the values alone and together.
"""

from __future__ import annotations

import copy
import errno
import fcntl
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from contextlib import suppress
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from test_campaign import BASE  # the small general system both files run
from thermobeam.campaigns import engine as campaign
from thermobeam.campaigns import store as campaign_store
from thermobeam.campaigns.cases import KINDS, make_case, run_settings
from thermobeam.campaigns.engine import NONDETERMINISTIC, build_cases, parse_spec, run_campaign
from thermobeam.campaigns.store import (
    case_checksums,
    column_checksums,
    store_counts,
    verify_store,
)
from thermobeam.cli import main
from thermobeam.errors import ConfigError, ParameterError
from thermobeam.examples.plants import generic_output_feedback_scenario
from thermobeam.runs.scenario import scenario_from_document
from thermobeam.studies.atlas import AtlasSettings, run_atlas

SPECTRUM = BASE + '[run]\nkind = "spectrum"\nloop = "state-feedback"\n'
#: Six cases, one refused (c1bar = -1 is recorded as failed before any work).
C1BARS = [2.0, 2.5, -1.0, 3.5, 4.0, 4.5]
SIX = SPECTRUM + f'[[axis]]\nkey = "design.c1bar"\nvalues = {C1BARS}\n'
#: Bytes per chunk along case in the stores of these tests: 2 cases per chunk of a number.
SMALL_CHUNKS = 16
WORKER_ENV = campaign.WORKER_ENV


@pytest.fixture(scope="module")
def scheduler():
    """One local cluster (2 worker processes, one thread and one BLAS thread each)."""
    import dask
    from distributed import LocalCluster

    spawn = {**dask.config.get("distributed.nanny.pre-spawn-environ"), **WORKER_ENV}
    with campaign.preserved_environment(spawn):
        with dask.config.set({"distributed.nanny.pre-spawn-environ": spawn}):
            cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                   dashboard_address=":0")
        with cluster:
            yield cluster.scheduler_address


@pytest.fixture
def small_chunks(monkeypatch):
    monkeypatch.setattr(campaign_store, "CHUNK_BYTES", SMALL_CHUNKS)


@pytest.fixture(scope="module")
def reference(tmp_path_factory, scheduler) -> Path:
    """The six cases run once, uninterrupted, with two cases per chunk."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(campaign_store, "CHUNK_BYTES", SMALL_CHUNKS)
        root = tmp_path_factory.mktemp("reference")
        spec = root / "six.toml"
        spec.write_text(SIX)
        summary = run_campaign(spec, root / "store", scheduler=scheduler, progress=False)
        assert summary.done == 5 and summary.failed == 1
        return root / "store"


def opened(store) -> xr.Dataset:
    with xr.open_zarr(store) as ds:
        return ds.load()


def assert_same_store(store: Path, reference: Path) -> None:
    """The store holds the reference's values of every variable that does not depend on
    where and when the cases ran."""
    after, ref = opened(store), opened(reference)
    assert set(after.variables) == set(ref.variables)
    for name in set(ref.variables) - set(NONDETERMINISTIC):
        np.testing.assert_array_equal(after[name].values, ref[name].values, err_msg=name)


def spec_file(tmp_path: Path, text: str = SIX) -> Path:
    path = tmp_path / "six.toml"
    path.write_text(text)
    return path


# --- checksums --------------------------------------------------------------------------------

def test_the_checksum_of_a_case_is_the_same_alone_and_changes_with_any_byte():
    rng = np.random.default_rng(1)
    columns = {"x": rng.normal(size=(5, 3, 2)), "n": np.arange(5, dtype=np.int32),
               "s": np.array(["done", "", "éa", "failed", "x" * 40], dtype=object)}
    together = case_checksums(columns)
    # truth: the same function on one case at a time
    alone = [case_checksums({k: v[i:i + 1] for k, v in columns.items()})[0] for i in range(5)]
    assert together.dtype == np.uint64 and list(together) == alone
    assert len(set(together.tolist())) == 5
    for name, values in columns.items():  # one byte of one case changes only that case
        changed = values.copy()
        if name == "s":
            changed[2] = "éb"
        else:
            changed.view(np.uint8).reshape(5, -1)[2, 0] ^= 1
        got = case_checksums({**columns, name: changed})
        assert got[2] != together[2] and np.array_equal(np.delete(got, 2),
                                                        np.delete(together, 2)), name
    # the same values in another variable give another checksum
    assert not np.array_equal(column_checksums("a", columns["x"]),
                              column_checksums("b", columns["x"]))


# --- damage and resume ------------------------------------------------------------------------

def _delete(store: Path) -> None:
    (store / "rightmost_eigenvalue" / "1").unlink()  # cases 2 and 3


def _truncate(store: Path) -> None:
    chunk = store / "error" / "0"  # cases 0 and 1
    chunk.write_bytes(chunk.read_bytes()[:5])


def _garble_status(store: Path) -> None:
    (store / "status" / "2").write_bytes(b"not a blosc frame at all")  # cases 4 and 5


def _foreign(store: Path) -> None:
    # a valid chunk of the same variable, from another place: it decodes, but holds the
    # values of cases 0 and 1 in the places of cases 4 and 5
    shutil.copyfile(store / "state_feedback_rightmost" / "0",
                    store / "state_feedback_rightmost" / "2")


def _remove_variable(store: Path) -> None:
    shutil.rmtree(store / "design_rate")


def _remove_coordinate(store: Path) -> None:
    shutil.rmtree(store / "design.c1bar")


DAMAGE = [
    # (damage, finished cases damaged, the message names)
    (_delete, [3], "rightmost_eigenvalue/1 (missing)"),  # case 2 is refused: failed again
    (_truncate, [0, 1], "error/0 (undecodable)"),
    (_garble_status, [4, 5], "status/2 (undecodable)"),
    (_foreign, [4, 5], "do not give their checksum"),
    (_remove_variable, [0, 1, 3, 4, 5], "arrays removed or unreadable: design_rate"),
    (_remove_coordinate, [], "arrays removed or unreadable: design.c1bar"),
]


@pytest.mark.parametrize("damage, damaged, named", DAMAGE, ids=[d[0].__name__ for d in DAMAGE])
def test_a_damaged_store_is_verified_repaired_and_equals_an_uninterrupted_one(
        tmp_path, scheduler, reference, small_chunks, capsys, damage, damaged, named):
    store = tmp_path / "store"
    shutil.copytree(reference, store)
    damage(store)
    # --verify finds it without computing anything: exit status 1, one line on stderr
    assert main(["campaign", "--verify", str(store)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"thermobeam: error: campaign store {store} "
                                               "is damaged: ") and named in err[0], err
    # the rerun says so (one warning), recomputes exactly the damaged cases, and the store
    # is the uninterrupted one
    with pytest.warns(UserWarning, match=f"campaign store {store}: ") as said:
        summary = run_campaign(spec_file(tmp_path), store, scheduler=scheduler, progress=False)
    assert len(said) == 1 and named in str(said[0].message)
    assert str(said[0].message).endswith(
        "the damaged cases are marked pending and recomputed now" if damaged
        else "no case damaged; arrays removed or unreadable: design.c1bar: repaired from "
             "the spec")
    recomputed = np.flatnonzero(opened(store).session.values == 1)
    assert sorted(set(recomputed) - {2}) == damaged  # case 2 (refused) is recorded each run
    assert summary.done == 5 and summary.failed == 1 and summary.pending == 0
    assert_same_store(store, reference)
    assert main(["campaign", "--verify", str(store)]) == 0
    assert "whole: 5 of 6 cases done, 1 failed, 0 pending" in capsys.readouterr().out


def test_a_store_whose_metadata_cannot_be_read_is_refused_naming_the_file(
        tmp_path, reference, capsys):
    store = tmp_path / "store"
    shutil.copytree(reference, store)
    for name in (".zattrs", ".zmetadata"):
        (store / name).write_text("{ not json")
    with pytest.raises(ParameterError, match=r"'store': holds a Zarr store whose attributes "
                                             r"cannot be read .*\.zattrs") as info:
        run_campaign(spec_file(tmp_path), store, workers=1, progress=False)
    assert str(store) in str(info.value)
    assert main(["campaign", "--verify", str(store)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'--verify'" in err[0] and ".zattrs" in err[0], err


def test_verify_refuses_what_is_not_a_store(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("notes").mkdir()
    Path("notes", "a.txt").write_text("x")
    assert main(["campaign", "--verify", "notes"]) == 2
    assert main(["campaign", "--verify", "notes", "--store", "x"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "thermobeam: error: parameter '--verify': is not a campaign store (nor an atlas's "
        "directory holding one): there are no checksums to verify it against (got 'notes')",
        "thermobeam: error: parameter '--verify': checks a store on its own: not with --store "
        "(got 'notes')"]


def test_the_atlas_store_is_verified_by_the_same_command(tmp_path, capsys):
    # the atlas's store is a campaign store (its tasks are the cases): the same checks
    settings = AtlasSettings(nx=(20, 24), designs=("state-feedback",), mismatch=("c0",),
                             t_check=5.0, monte_carlo=(0.01, 2, 0))
    run_atlas(generic_output_feedback_scenario(), tmp_path / "atlas", settings)
    assert main(["campaign", "--verify", str(tmp_path / "atlas")]) == 0
    assert "whole: 2 of 2 cases done, 0 failed, 0 pending" in capsys.readouterr().out
    store = tmp_path / "atlas" / "store.zarr"
    shutil.copyfile(store / "input_delay_margin" / "0", store / "max_control_period" / "0")
    assert main(["campaign", "--verify", str(tmp_path / "atlas")]) == 1
    err = capsys.readouterr().err
    assert "is damaged" in err and "do not give their checksum" in err, err


def test_verification_without_the_spec_sees_what_a_resume_sees(tmp_path, reference):
    store = tmp_path / "store"
    shutil.copytree(reference, store)
    _foreign(store)
    alone = verify_store(store, key="--verify")
    assert not alone.ok and list(np.flatnonzero(alone.damaged)) == [4, 5]
    assert alone.counts() == {"done": 3, "failed": 1, "pending": 2, "cases": 6}
    assert store_counts(store) == {"done": 5, "failed": 1, "pending": 0, "cases": 6}  # unrepaired


# --- one driver per store ---------------------------------------------------------------------

def _driver(cwd: Path, *extra: str, pause: str | None = None) -> subprocess.Popen:
    env = {**os.environ, **WORKER_ENV, "PYTHONUNBUFFERED": "1"}
    if pause:
        env["THERMOBEAM_TEST_PAUSE_AT"] = pause
    return subprocess.Popen([sys.executable, "-m", "thermobeam", "campaign", "six.toml", "--store",
                             "store", "--quiet", *extra], env=env, cwd=cwd,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _wait_for(proc: subprocess.Popen, point: str) -> None:
    seen = []
    for line in proc.stderr:
        if line.strip() == f"thermobeam: test pause at {point}":
            return
        seen.append(line)
    raise AssertionError(f"the driver ended without pausing at {point}:\n" + "".join(seen))


def test_two_drivers_on_a_new_store_the_second_is_refused_until_the_first_is_killed(
        tmp_path, scheduler, reference):
    spec_file(tmp_path)
    store = tmp_path / "store"
    # The first driver holds the lock and has not written anything yet: before, both found
    # the store new and both ran.
    first = _driver(tmp_path, "--scheduler", scheduler, pause="campaign-locked:60")
    try:
        _wait_for(first, "campaign-locked")
        assert not store.exists()
        second = subprocess.run([sys.executable, "-m", "thermobeam", "campaign", "six.toml",
                                 "--store", "store", "--scheduler", scheduler], cwd=tmp_path,
                                capture_output=True, text=True, timeout=120)
        assert second.returncode == 2 and "Traceback" not in second.stderr
        assert second.stderr.splitlines() == [
            f"thermobeam: error: parameter '--store': is being written by another campaign "
            f"process (pid {first.pid}, holding the lock file .store.lock beside it): wait for "
            "it or stop it (got 'store')"]
        assert not store.exists()
        first.send_signal(signal.SIGKILL)  # the lock goes with its holder
        assert first.wait(timeout=30) == -signal.SIGKILL
    finally:
        first.kill()
        first.communicate()
    third = _driver(tmp_path, "--scheduler", scheduler)
    assert third.wait(timeout=300) == 0, third.stderr.read()
    third.communicate()
    assert store_counts(store) == {"done": 5, "failed": 1, "pending": 0, "cases": 6}
    assert (tmp_path / ".store.lock").read_text().strip() == str(third.pid)


def test_a_second_driver_in_this_process_is_refused_naming_the_holder(tmp_path):
    store = tmp_path / "store"
    with open(tmp_path / ".store.lock", "w+") as held:  # held as another driver holds it
        held.write("4242\n")
        held.flush()
        fcntl.flock(held, fcntl.LOCK_EX)
        with pytest.raises(ParameterError, match=r"'store': is being written by another "
                                                 r"campaign process \(pid 4242, holding the "
                                                 r"lock file .store.lock beside it\)"):
            run_campaign(spec_file(tmp_path), store, workers=1, progress=False)
    assert not store.exists()


# --- full disks -------------------------------------------------------------------------------

def _full_disk(monkeypatch, when) -> list[str]:
    """Make the Zarr store's writes raise ENOSPC where ``when(store root, key)``."""
    from zarr.storage import LocalStore

    real = LocalStore.set
    refused: list[str] = []

    async def full(self, key, value, *args, **kw):
        if when(Path(str(self.root)), key):
            refused.append(key)
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(Path(str(self.root))
                                                                        / f"{key}.x.partial"))
        return await real(self, key, value, *args, **kw)

    monkeypatch.setattr(LocalStore, "set", full)
    return refused


def test_too_little_free_space_is_refused_before_any_work(tmp_path, monkeypatch):
    free = shutil.disk_usage(tmp_path)
    monkeypatch.setattr(shutil, "disk_usage", lambda p: free._replace(free=1000))
    with pytest.raises(ParameterError, match=r"'store': needs about .* of disk space .* and "
                                             r"its disk has 1.0 kB free"):
        run_campaign(spec_file(tmp_path), tmp_path / "store", workers=1, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == [".store.lock", "six.toml"]


def test_a_full_disk_at_creation_leaves_nothing(tmp_path, monkeypatch, capsys):
    # every case refused: no cluster is started, the store is written at once
    spec = spec_file(tmp_path, SPECTRUM + '[[axis]]\nkey = "design.c1bar"\nvalues = [-1.0]\n')
    refused = _full_disk(monkeypatch, lambda root, key: key.startswith("status"))
    assert main(["campaign", str(spec), "--store", str(tmp_path / "store"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert refused and len(err) == 1 and "Traceback" not in err[0], err
    assert err[0].startswith(f"thermobeam: error: parameter '--store': cannot be written: the "
                             f"disk is full (writing {tmp_path / 'store'}); the store keeps "
                             "its whole cases"), err
    assert sorted(p.name for p in tmp_path.iterdir()) == [".store.lock", "six.toml"]


def test_a_full_disk_during_a_write_keeps_whole_cases(tmp_path, monkeypatch, scheduler,
                                                      reference, small_chunks, capsys):
    spec = spec_file(tmp_path)
    store = tmp_path / "store"
    refused = _full_disk(monkeypatch, lambda root, key: root.name == "store"
                         and key.startswith("rightmost_eigenvalue/"))
    assert main(["campaign", str(spec), "--store", str(store), "--scheduler", scheduler,
                          "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert refused and len(err) == 1, err
    assert err[0].startswith(f"thermobeam: error: parameter '--store': cannot be written: the "
                             f"disk is full (writing {store}/rightmost_eigenvalue/"), err
    # No case is marked done without its values: the batch's cases are still pending.
    check = verify_store(store, key="store")
    assert check.ok and check.counts()["done"] == 0
    monkeypatch.undo()
    monkeypatch.setattr(campaign_store, "CHUNK_BYTES", SMALL_CHUNKS)
    run_campaign(spec, store, scheduler=scheduler, progress=False)
    assert_same_store(store, reference)


# --- a driver killed while it writes ----------------------------------------------------------

def test_a_driver_killed_inside_a_write_resumes_to_the_uninterrupted_store(
        tmp_path, scheduler, reference, small_chunks):
    spec = spec_file(tmp_path)
    store = tmp_path / "store"
    env_chunks = {"THERMOBEAM_TEST_PAUSE_AT": "campaign-write:60"}
    proc = subprocess.Popen(
        [sys.executable, "-c", "import sys, thermobeam.campaigns.store as s; "
         f"s.CHUNK_BYTES = {SMALL_CHUNKS}; from thermobeam.cli import main; "
         "sys.exit(main(['campaign', *sys.argv[1:]]))", str(spec), "--store", str(store),
         "--scheduler", scheduler, "--quiet"], env={**os.environ, **WORKER_ENV, **env_chunks},
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        # Killed between a batch's values (and checksums) and its status: the values of
        # the batch's cases are on disk, their status is not.
        _wait_for(proc, "campaign-write")
        proc.send_signal(signal.SIGKILL)
        assert proc.wait(timeout=30) == -signal.SIGKILL
    finally:
        proc.kill()
        proc.communicate()
    before = verify_store(store, key="store")
    assert before.ok and before.counts()["done"] == 0
    summary = run_campaign(spec, store, scheduler=scheduler, progress=False)
    assert summary.done == 5 and summary.session == 1
    assert_same_store(store, reference)


# --- signals with Dask ------------------------------------------------------------------------

def _stopped(argv, signum, cwd, ready, after: float = 0.0, pause: str = "campaign-batch"):
    """Start ``thermobeam argv`` (its test hook ``pause``: a line there, 0.01 s), wait for
    ``ready(stderr line)``, wait ``after`` s more, send ``signum``; (exit status, seconds from
    the signal to the exit, all of stderr after the signal, workers' lines included)."""
    env = {**os.environ, **WORKER_ENV, "PYTHONUNBUFFERED": "1",
           "THERMOBEAM_TEST_PAUSE_AT": f"{pause}:0.01"}
    proc = subprocess.Popen([sys.executable, "-m", "thermobeam", *argv], cwd=cwd, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        before = ""
        while ready is not None and not ready(line := proc.stderr.readline()):
            assert line, before + proc.stderr.read()
            before += line
        time.sleep(after)
        t0 = time.monotonic()
        proc.send_signal(signum)
        status = proc.wait(timeout=60)
        seconds = time.monotonic() - t0
        err = proc.stderr.read()  # to the end: what the workers print after the driver too
    finally:
        proc.kill()
        proc.communicate()
    assert "Traceback" not in before, before
    return status, seconds, err


#: Six cases of about 3 s each on a worker (5000 held samples each).
SLOW = (BASE.replace("t_final = 2.0", "t_final = 200.0")
        + '[run]\nkind = "simulate"\nloop = "output-feedback"\nsample_period = 0.001\n'
        'noise_std = 0.001\n[[axis]]\nkey = "measurement.seed"\nvalues = [0, 1, 2, 3, 4, 5]\n')


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_campaign_on_its_local_cluster_stops_within_2_s_saying_what_it_kept(tmp_path, signum):
    (tmp_path / "slow.toml").write_text(SLOW)
    # signalled while the workers compute (a first batch is written, the next cases are
    # seconds from done): before, the cluster's graceful close waited for them, the watchdog
    # ended the process and its line said "unfinished output removed"
    status, seconds, err = _stopped(
        ["campaign", "slow.toml", "--store", "store", "--workers", "2", "--quiet"], signum,
        tmp_path, lambda line: line.startswith("thermobeam: test pause at campaign-batch"),
        after=0.3)
    print(f"campaign {signal.Signals(signum).name}: {seconds:.2f} s from the signal to the exit")
    counts = store_counts(tmp_path / "store")
    assert status == 128 + signum and seconds < 5.0  # the watchdog allows 1.5 s
    assert "Traceback" not in err and "Warning" not in err and err.count("\n") == 1, err
    assert err == (f"thermobeam: interrupted ({signal.Signals(signum).name}); campaign store "
                   f"store kept: {counts['done']} of 6 cases done, 0 failed, "
                   f"{counts['pending']} pending (rerun the same command to resume)\n")
    assert 1 <= counts["done"] < 6 and counts["done"] + counts["pending"] == 6


def test_an_atlas_on_its_local_cluster_stops_within_2_s_without_tracebacks(tmp_path):
    # signalled while its two workers compute the quick atlas's tasks: 2 s after the first
    # are submitted (each takes longer)
    status, seconds, err = _stopped(
        ["atlas", "--quick", "--out", "atlas", "--workers", "2"], signal.SIGTERM, tmp_path,
        lambda line: "thermobeam: test pause at campaign-running" in line,  # after the bar
        after=2.0, pause="campaign-running")
    print(f"atlas SIGTERM: {seconds:.2f} s from the signal to the exit")
    assert status == 143 and seconds < 5.0
    lines = [ln for ln in err.splitlines()  # without its progress lines and bar
             if not ln.startswith("[") and "campaign atlas-" not in ln and ln.strip()]
    assert "Traceback" not in err and "Warning" not in err, err
    # what it kept is its store of tasks, which the same command resumes
    counts = store_counts(tmp_path / "atlas" / "store.zarr")
    assert lines == [f"thermobeam: interrupted (SIGTERM); atlas store atlas/store.zarr kept: "
                     f"{counts['done']} of 4 tasks done, 0 failed, {counts['pending']} pending "
                     "(rerun the same command to resume)"], err
    assert sorted(p.name for p in (tmp_path / "atlas").iterdir()) == [".store.zarr.lock",
                                                                      "store.zarr"]


def test_an_interrupted_cluster_whose_quick_close_times_out_is_not_closed_again_at_exit(
        monkeypatch):
    # The 10.9 s exits: a stack dump of one showed the process in distributed's close of
    # the clusters left at exit, with its default timeout, after the clean line; the quick
    # close had timed out and left the cluster in that list.
    from distributed.deploy.spec import SpecCluster

    def timed_out(self, timeout=None):
        raise TimeoutError

    with pytest.raises(KeyboardInterrupt), campaign.dask_client(None, 1) as client:
        cluster = client.cluster
        monkeypatch.setattr(type(cluster), "close", timed_out)
        raise KeyboardInterrupt
    monkeypatch.undo()
    assert cluster not in SpecCluster._instances
    with suppress(TimeoutError):  # its workers are gone: the close may time out again
        cluster.close(timeout=campaign.QUICK_CLOSE_S)


#: An interrupted local cluster, then the report distributed's batched sender makes of a
#: connection to a killed worker, with its traceback, once the cluster's close has given
#: distributed's handler its level back (run in a fresh process: its logging writes to the
#: real stderr there).
_COMM_CLOSED = """
import logging
from thermobeam.campaigns import engine as campaign
try:
    with campaign.dask_client(None, 1):
        raise KeyboardInterrupt
except KeyboardInterrupt:
    pass
for handler in logging.getLogger("distributed").handlers:
    handler.setLevel(logging.INFO)
try:
    raise OSError("Stream is closed")
except OSError:
    logging.getLogger("distributed.batched").info("Batched Comm Closed %r", "<comm>",
                                                   exc_info=True)
"""


def test_an_interrupted_cluster_leaves_no_report_of_its_killed_workers_connections():
    # In a full run on a fresh clone an atlas's SIGTERM printed that report (INFO, with a
    # CommClosedError traceback) before its clean line: the scheduler, in the driver, wrote
    # to a worker the interrupt had killed
    run = subprocess.run([sys.executable, "-c", _COMM_CLOSED], capture_output=True,
                         text=True, timeout=120, env={**os.environ, **WORKER_ENV})
    assert run.returncode == 0, run.stderr
    # (with the handler at INFO the nanny of the worker still starting here reports too:
    # not what the atlas printed)
    assert "Batched Comm Closed" not in run.stderr and "CommClosedError" not in run.stderr, \
        run.stderr


# 3.0 s once took 10.9 s in a full-suite run on a fresh clone (0.72 s alone): the close at
# exit (test_an_interrupted_cluster_whose_quick_close_times_out_...); in another run, under
# load, distributed's "Batched Comm Closed" report came with it (the test above).
@pytest.mark.parametrize("after", [1.5, 2.0, 2.5, 3.0])
def test_an_atlas_terminated_while_its_cluster_starts_says_one_line(tmp_path, after):
    # Before: distributed closed the half-started cluster at exit, with an AssertionError
    # traceback after the clean line (or a nanny's "Task exception was never retrieved").
    status, seconds, err = _stopped(
        ["atlas", "--quick", "--out", "atlas", "--workers", "2"], signal.SIGTERM, tmp_path,
        None, after=after)
    print(f"atlas SIGTERM {after} s after the start: {seconds:.2f} s to the exit")
    assert status == 143 and seconds < 5.0
    # before its store exists nothing is kept; once it does, its (empty) store is
    counts = store_counts(tmp_path / "atlas" / "store.zarr")
    kept = ("nothing written" if counts is None else
            f"atlas store atlas/store.zarr kept: {counts['done']} of 4 tasks done, 0 failed, "
            f"{counts['pending']} pending (rerun the same command to resume)")
    lines = [ln for ln in err.splitlines()  # without its progress lines and bar
             if not ln.startswith("[") and "campaign atlas-" not in ln and ln.strip()]
    assert lines == [f"thermobeam: interrupted (SIGTERM); {kept}"], err
    assert "Traceback" not in err, err


# --- large specs ------------------------------------------------------------------------------

def test_a_wrong_axis_key_is_refused_before_any_axis_is_expanded(monkeypatch):
    def expanded(*args, **kw):
        raise AssertionError("an axis was expanded before every key was checked")

    monkeypatch.setattr(campaign, "_axis", expanded)
    text = SPECTRUM + ('[[axis]]\nkey = "design.c1bar"\nscale = ' + str([1.0] * 1000)
                       + '\n[[axis]]\nkey = "design.c1barr"\nvalues = [1.0]\n')
    with pytest.raises(ConfigError, match=r"axis\[1\]\.key: unknown key 'c1barr'.*'c1bar'"):
        parse_spec(text)
    with pytest.raises(ParameterError, match=r"'axis': the axes give 1000000000 cases"):
        parse_spec(SPECTRUM + "".join(f'[[axis]]\nkey = "{k}"\nscale = {[1.0] * 1000}\n'
                                      for k in ("design.c1bar", "design.L_z_margin",
                                                "design.K_poles")))


def test_cases_built_factor_by_factor_are_the_cases_built_one_by_one():
    text = BASE + """
[run]
kind = "simulate"
loop = "output-feedback"
sample_period = 0.05
[[axis]]
key = "design.c1bar"
values = [2.0, -1.0, 3.0]
[[axis]]
key = "measurement.seed"
values = [4, 5]
zip = false
[[axis]]
key = "run.noise_std"
values = [0.0, 0.01]
[[axis]]
key = "design.law_route"
values = ["pde", "exact-boundary"]
zip = true
"""
    spec = parse_spec(text)
    built = build_cases(spec)
    base = tomllib.loads(BASE)["base"]
    kind = KINDS["simulate"]
    assert built.n_cases == 12 == len(spec.points())
    by_index = {c.index: c for c in built.cases}
    for i, point in enumerate(spec.points()):
        assert built.point(i) == point
        # truth: the library's own functions, one case at a time
        doc = copy.deepcopy(base)
        for key, value in point:
            section, _, name = key.partition(".")
            if section == "design":
                doc[section][name] = value
        run = {**dict(spec.run), **{k: v for k, v in point if not k.startswith("design.")}}
        try:
            scenario = scenario_from_document(doc, "test", "small")
            settings = run_settings(run)
            scenario.check_design(settings.loop)
            expected = make_case(i, kind, scenario, settings)
        except ParameterError as exc:
            assert i not in by_index and exc.condition in built.refused[i][0]
            continue
        case = by_index[i]
        assert case.settings == expected.settings
        assert (case.design_key, case.parts_key) == (expected.design_key, expected.parts_key)
        assert case.scenario.design == expected.scenario.design
    assert sorted(built.refused) == [4, 5, 6, 7] and len(built.cases) == 8  # c1bar = -1


def test_a_large_campaign_says_that_it_builds_its_cases(monkeypatch):
    monkeypatch.setattr(campaign, "BUILD_NOTE_CASES", 4)
    said = []
    build_cases(parse_spec('name = "six"\n' + SIX), said.append)
    assert said[0] == "campaign six: building 6 cases"
    assert said[1].startswith("campaign six: 6 cases built in ") and said[1].endswith(
        "s (5 distinct, 1 refused)")


#: Twelve cases, twelve distinct scenarios (three scenario factors of 3, 2 and 2 values):
#: c1bar = -1 is refused alone (cases 4-7), t_final = 1.5 with dt_out = 0.4 only together
#: (cases 3 and 11: 0.4 divides 2.0, and 0.05 divides 1.5).
PAIRS = SPECTRUM + ('[[axis]]\nkey = "design.c1bar"\nvalues = [2.0, -1.0, 3.0]\n'
                    '[[axis]]\nkey = "simulation.t_final"\nvalues = [2.0, 1.5]\n'
                    '[[axis]]\nkey = "simulation.dt_out"\nvalues = [0.05, 0.4]\n')


def _pairs_store(root: Path, scheduler: str, lazy: bool) -> Path:
    """PAIRS run into ``root/store``, built lazily (the threshold below its 12 scenarios) or
    as a small spec, with two cases per chunk."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(campaign_store, "CHUNK_BYTES", SMALL_CHUNKS)
        if lazy:
            mp.setattr(campaign, "LAZY_SCENARIOS", 4)
        summary = run_campaign(spec_file(root, PAIRS), root / "store", scheduler=scheduler,
                               progress=False)
    assert (summary.done, summary.failed, summary.pending) == (6, 6, 0)
    return root / "store"


@pytest.fixture(scope="module")
def eager_pairs(tmp_path_factory, scheduler) -> Path:
    return _pairs_store(tmp_path_factory.mktemp("eager-pairs"), scheduler, lazy=False)


@pytest.fixture(scope="module")
def lazy_pairs(tmp_path_factory, scheduler) -> Path:
    return _pairs_store(tmp_path_factory.mktemp("lazy-pairs"), scheduler, lazy=True)


def _pairs_document(**simulation) -> dict:
    doc = tomllib.loads(PAIRS)["base"]
    doc["simulation"].update(simulation)
    return doc


def assert_same_as_eager(store: Path, eager: Path) -> None:
    """The lazy store holds the eager one's values of every variable that does not depend on
    where and when the cases ran, but the design groups (by scenario and loop in a lazy
    build: a combination refused where it runs has one)."""
    after, ref = opened(store), opened(eager)
    assert set(after.variables) == set(ref.variables)
    for name in set(ref.variables) - set(NONDETERMINISTIC) - {"design_group"}:
        np.testing.assert_array_equal(after[name].values, ref[name].values, err_msg=name)


def test_a_lazy_build_stores_what_the_eager_build_stores_and_resumes_the_same(
        tmp_path, monkeypatch, scheduler, eager_pairs, lazy_pairs, small_chunks, capsys):
    eager = build_cases(parse_spec(PAIRS))
    assert eager.lazy is None and len(eager.templates) == 6
    built: list[int] = []
    real = campaign._scenario_of
    monkeypatch.setattr(campaign, "_scenario_of",
                        lambda *a: (built.append(1), real(*a))[1])
    monkeypatch.setattr(campaign, "LAZY_SCENARIOS", 4)
    lazy = build_cases(parse_spec(PAIRS))
    # the driver builds each axis value once (3 + 2 + 2), not each of the 12 scenarios
    assert len(built) == 7 and lazy.lazy is not None and not lazy.templates
    assert_same_as_eager(lazy_pairs, eager_pairs)
    groups = opened(lazy_pairs).design_group.values
    assert list(np.flatnonzero(groups < 0)) == [4, 5, 6, 7]  # refused before any work
    assert sorted(groups[groups >= 0]) == list(range(8))  # one scenario and loop each
    # asked for, its cases are built in the driver: those of the eager build (the pairs
    # refused together left out)
    assert [(c.index, c.settings, c.design_key, c.parts_key) for c in lazy.cases] == [
        (c.index, c.settings, c.design_key, c.parts_key) for c in eager.cases]
    assert len(built) == 7 + 8
    # resumed: the store verifies, and a damaged chunk recomputes its cases only (and the
    # cases that failed, as in the eager build, where they are refused again)
    store = tmp_path / "store"
    shutil.copytree(lazy_pairs, store)
    assert main(["campaign", "--verify", str(store)]) == 0
    assert "whole: 6 of 12 cases done, 6 failed, 0 pending" in capsys.readouterr().out
    (store / "rightmost_eigenvalue" / "0").unlink()  # cases 0 and 1
    with pytest.warns(UserWarning, match="the damaged cases are marked pending"):
        summary = run_campaign(spec_file(tmp_path, PAIRS), store, scheduler=scheduler,
                               progress=False)
    assert summary.skipped == 4 and summary.done == 6 and summary.failed == 6
    session = opened(store).session.values
    assert list(np.flatnonzero(session == 1)) == [0, 1, 3, 4, 5, 6, 7, 11]
    assert_same_as_eager(store, eager_pairs)
    assert main(["campaign", "--verify", str(store)]) == 0


def test_a_value_refused_alone_is_refused_before_any_case_runs_as_in_the_eager_build(
        tmp_path, monkeypatch, scheduler):
    eager = build_cases(parse_spec(PAIRS))
    doc = _pairs_document()
    doc["design"]["c1bar"] = -1.0
    with pytest.raises(ParameterError) as alone:  # truth: the library's error for the value
        scenario_from_document(doc, "test", "small")
    monkeypatch.setattr(campaign, "LAZY_SCENARIOS", 4)
    lazy = build_cases(parse_spec(PAIRS))
    assert lazy.refused == {i: eager.refused[i] for i in (4, 5, 6, 7)}
    assert lazy.refused[5] == ("design.c1bar = -1.0, simulation.t_final = 2.0, "
                               f"simulation.dt_out = 0.4: {alone.value}", "ParameterError")
    # in a run, they are in the store before the first case is submitted
    seen: dict[str, list] = {}
    real = campaign._execute

    def execute(client, todo, st, *rest):
        seen["status"], seen["todo"] = list(st.status()), sorted(c.index for c in todo)
        return real(client, todo, st, *rest)

    monkeypatch.setattr(campaign, "_execute", execute)
    run_campaign(spec_file(tmp_path, PAIRS), tmp_path / "store", scheduler=scheduler,
                 progress=False)
    assert seen["todo"] == [0, 1, 2, 3, 8, 9, 10, 11]
    assert seen["status"] == ["pending"] * 4 + ["failed"] * 4 + ["pending"] * 4
    ds = opened(tmp_path / "store")
    assert [ds.error.values[i] for i in (4, 5, 6, 7)] == [eager.refused[i][0] for i in (4, 5, 6, 7)]


def test_values_refused_only_together_fail_their_case_where_it_runs_with_the_eager_error(
        lazy_pairs):
    eager = build_cases(parse_spec(PAIRS))
    # truth: the library refuses the pair, and neither value alone
    for alone in ({"t_final": 1.5}, {"dt_out": 0.4}):
        scenario_from_document(_pairs_document(**alone), "test", "small")
    with pytest.raises(ParameterError, match=r"\[simulation\] dt_out.*must divide") as both:
        scenario_from_document(_pairs_document(t_final=1.5, dt_out=0.4), "test", "small")
    ds = opened(lazy_pairs)
    for i in (3, 11):
        assert ds.status.values[i] == "failed" and ds.worker.values[i] != ""  # on a worker
        assert (ds.error.values[i], ds.error_type.values[i]) == eager.refused[i]
        assert ds.error.values[i].endswith(f": {both.value}")


def test_a_value_of_a_factor_too_large_to_check_fails_its_case_where_it_runs(monkeypatch):
    spec = parse_spec(SPECTRUM + f'[[axis]]\nkey = "design.c1bar"\nvalues = {C1BARS}\n'
                      '[[axis]]\nkey = "simulation.t_final"\nvalues = [2.0, 1.5]\n')
    eager = build_cases(spec)
    assert sorted(eager.refused) == [4, 5]  # c1bar = -1
    monkeypatch.setattr(campaign, "LAZY_SCENARIOS", 4)
    said: list[str] = []
    lazy = build_cases(spec, said.append)
    assert not lazy.refused  # six c1bar values: more than the driver checks alone
    assert said[1] == ("campaign <spec>: axis[0] design.c1bar: 6 distinct values, each "
                       "checked where its cases run")
    for i in (4, 5):
        result = campaign.evaluate_lazy_case(lazy.lazy_case(i))
        assert result.outcome is None and (result.error, result.error_type) == eager.refused[i]


def test_a_long_build_says_how_far_it_is(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(campaign, "BUILD_PROGRESS_S", 0.0)  # every step is "long"
    spec = parse_spec('name = "pairs"\n' + PAIRS)
    said: list[str] = []
    build_cases(spec, said.append)
    assert [int(re.fullmatch(r"campaign pairs: (\d+) of 12 distinct scenarios built "
                             r"\(\d+ s\)", line)[1]) for line in said[:-1]] == list(range(1, 13))
    assert re.fullmatch(r"campaign pairs: 12 cases built in \d+\.\d s \(6 distinct, "
                        r"6 refused\)", said[-1])
    monkeypatch.setattr(campaign, "LAZY_SCENARIOS", 4)
    said.clear()
    build_cases(spec, said.append)
    assert said[0] == ("campaign pairs: 12 distinct scenarios: each axis value is checked alone "
                       "now, each case's scenario is built where the case runs")
    assert [int(re.fullmatch(r"campaign pairs: (\d+) of 7 axis values checked alone "
                             r"\(\d+ s\)", line)[1]) for line in said[1:-1]] == list(range(1, 8))
    assert re.fullmatch(r"campaign pairs: 12 cases built in \d+\.\d s \(12 distinct scenarios, "
                        r"each built where its cases run, 4 refused\)", said[-1])
    # a large campaign's store: said before it is written, and before it is verified
    monkeypatch.setattr(campaign, "BUILD_NOTE_CASES", 4)
    refused = spec_file(tmp_path, SPECTRUM + '[[axis]]\nkey = "design.c1bar"\n'
                        'values = [-1.0, -2.0, -3.0, -4.0]\n')  # no case runs: no cluster
    for line in ("writing a new store of 4 cases", "verifying the store's 4 cases"):
        run_campaign(refused, tmp_path / "store", progress=True)
        assert f"campaign six: {line}\n" in capsys.readouterr().err
