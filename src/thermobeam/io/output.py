"""Output that is never lost, stale or truncated, even when the process is interrupted.

**Files.**  Every file is written under a hidden temporary name in its own directory
(``.<name>.tmp-<pid>``), flushed to disk and renamed into place (:func:`atomic_path`): a reader
sees the old file or the new one, never a part of one.

**Runs.**  A run's directory is written as a hidden staging directory beside its target
(``.<name>.staging-<pid>``) and published as a whole (:class:`RunDirectory`):

1. target absent or empty: ``rename(staging, target)``, one atomic step (a rename replaces an
   empty directory);
2. target holding an earlier run (only with ``overwrite``): the two are swapped in one atomic
   step (Linux ``renameat2(RENAME_EXCHANGE)``), then the earlier run, now under the staging
   name, is deleted.  Where the swap is unavailable: ``rename(target, .<name>.old-<pid>)``,
   ``rename(staging, target)``, delete the old; a crash between the two renames leaves both
   complete sets under their hidden names and nothing under the target, never a mixture.

A run that ends by an interrupt or an error keeps an earlier run in the target intact (the
staging directory is removed); with no earlier run, what was finished is published marked
incomplete (``status.json``: ``"complete": false``, the reason, the finished parts), or nothing
if nothing was finished.  A directory without ``status.json`` is a complete run.

**Interrupts.**  Inside :func:`interrupt_handling` (installed by the command line) SIGINT and
SIGTERM raise :class:`~thermobeam.errors.Interrupted`; inside a :func:`critical_section` (a
netCDF write, a publish) they are deferred to its end, so the netCDF library is never
interrupted inside its lock.  A watchdog ends the process ``GRACE_S`` after the first signal if
it is still running (a critical section or a C call that does not return): it removes the
unpublished staging directories and temporary files and exits with status 128 + signal.
"""

from __future__ import annotations

import ctypes
import errno
import json
import os
import shutil
import signal
import socket
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any, Self

from thermobeam.errors import Interrupted, ParameterError

#: Seconds after the first SIGINT/SIGTERM at which the watchdog ends a process still running.
GRACE_S = 1.5
#: Marker of a published directory that is not a complete run.
STATUS = "status.json"

_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class _State:
    """Signals are process-wide, so is this (used from the main thread only)."""

    def __init__(self) -> None:
        self.active = False  # inside interrupt_handling()
        self.signum: int | None = None  # the first SIGINT/SIGTERM received
        self.depth = 0  # nesting of critical sections
        self.pending = False  # a signal received inside a critical section, not yet raised
        self.journal: list[str] | None = None  # what the top-level runs published or kept


_state = _State()
# Held while a publish renames: the watchdog never removes a staging directory mid-publish.
_publish_lock = threading.Lock()
# Hidden paths (staging directories, temporary files) the watchdog removes before exiting.
_unfinished: set[Path] = set()


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def _on_signal(signum: int, frame: Any) -> None:
    if _state.signum is not None:
        return  # the process is already ending: one interrupt is enough
    _state.signum = signum
    if _state.depth == 0:
        raise Interrupted(signum)
    _state.pending = True


@contextmanager
def critical_section() -> Iterator[None]:
    """Defer SIGINT/SIGTERM to the end of the block (main thread), then raise
    :class:`Interrupted`.  Outside :func:`interrupt_handling` (library use) SIGINT is deferred
    too, if Python's default handler is in place."""
    own = (_state.depth == 0 and not _state.active and _main_thread()
           and signal.getsignal(signal.SIGINT) is signal.default_int_handler)
    previous = signal.signal(signal.SIGINT, _on_signal) if own else None
    _state.depth += 1
    try:
        yield
    finally:
        _state.depth -= 1
        if own:
            signal.signal(signal.SIGINT, previous)
        if _state.depth == 0 and _state.pending:
            signum, _state.pending = _state.signum, False
            if own:
                _state.signum = None  # library use: a later Ctrl-C counts again
            raise Interrupted(signum)


@contextmanager
def interrupt_handling(grace: float = GRACE_S) -> Iterator[list[str]]:
    """SIGINT and SIGTERM raise :class:`Interrupted` inside the block, deferred in critical
    sections; the watchdog ends the process ``grace`` seconds after the first signal if it has
    not ended by then.  Yields the journal: one line per top-level run directory, saying what
    was published or kept.  Does nothing outside the main thread.

    Parameters
    ----------
    grace : float, default GRACE_S
        Seconds after the first SIGINT/SIGTERM at which the watchdog ends a process that is
        still running.

    Yields
    ------
    list of str
        The journal (filled as runs publish or keep their directories).
    """
    if not _main_thread() or _state.active:
        yield _state.journal if _state.journal is not None else []
        return
    _state.__init__()
    _state.active, _state.journal = True, []
    previous = {s: signal.signal(s, _on_signal) for s in _SIGNALS}
    # The C-level handler writes the signal number here at once, even while the main thread is
    # inside a long C call that delays the Python handler.  (The watchdog is a thread: a C call
    # that holds the GIL, e.g. numpy's eigvals below 500 x 500, holds it up as well.)
    reader, writer = socket.socketpair()
    writer.setblocking(False)
    old_fd = signal.set_wakeup_fd(writer.fileno(), warn_on_full_buffer=False)
    old_hook = sys.unraisablehook
    sys.unraisablehook = _resend_lost_interrupt(old_hook)
    stop = threading.Event()
    watchdog = threading.Thread(target=_watch, args=(reader, stop, grace), daemon=True,
                                name="thermobeam-watchdog")
    watchdog.start()
    try:
        yield _state.journal
    finally:
        stop.set()
        sys.unraisablehook = old_hook
        signal.set_wakeup_fd(old_fd)
        for s, handler in previous.items():
            signal.signal(s, handler)
        with suppress(OSError):
            writer.send(b"\0")  # wake the watchdog so that it sees `stop`
        watchdog.join(1.0)
        reader.close()
        writer.close()
        _state.__init__()


#: Delay before a signal whose Interrupted Python could not raise is sent again.
RESEND_S = 0.01


def _resend_lost_interrupt(previous: Callable[[Any], None]) -> Callable[[Any], None]:
    """An unraisable hook: an :class:`Interrupted` raised where Python cannot pass an exception
    on (a garbage-collector callback, such as distributed's, or a finaliser: it would print
    "Exception ignored" with a traceback and carry on) is not reported; its signal is sent
    again once that code has returned.  Everything else goes to ``previous``."""

    def hook(unraisable: Any) -> None:
        exc = unraisable.exc_value
        if isinstance(exc, Interrupted) and _state.signum == exc.signum:
            _state.signum = None  # so that the signal sent again is handled
            resend = threading.Timer(RESEND_S, os.kill, (os.getpid(), exc.signum))
            resend.daemon = True
            resend.start()
            return
        previous(unraisable)

    return hook


def _watch(reader: socket.socket, stop: threading.Event, grace: float) -> None:
    while True:
        data = reader.recv(64)
        if stop.is_set() or not data:
            return
        signum = next((b for b in data if b in _SIGNALS), None)
        if signum is not None:
            break
    if stop.wait(grace):
        return
    # Never in the middle of a publish: if one holds the lock, leave every path as it is.
    if _publish_lock.acquire(timeout=0.2):
        for path in list(_unfinished):
            _remove(path)
    notes = []
    for call in list(_watchdog_calls):
        try:
            note = call()
        except Exception:  # the process ends anyway: what can be said is said
            note = None
        if note:
            notes.append(note)
    name = signal.Signals(signum).name
    tail = "; ".join(notes) or "unfinished output removed, any earlier results kept"
    os.write(2, f"thermobeam: interrupted ({name}); still busy {grace:g} s after the signal: "
                f"stopped, {tail}\n".encode())
    os._exit(128 + signum)


_watchdog_calls: list[Callable[[], str | None]] = []


@contextmanager
def on_watchdog(call: Callable[[], str | None]) -> Iterator[None]:
    """While the block runs, the watchdog calls ``call`` before it ends a process that is
    still busy after a signal: to stop what would outlive it (worker processes), and to say
    what was kept (a string it returns replaces "unfinished output removed, any earlier
    results kept" in the last line).

    Parameters
    ----------
    call
        Called from the watchdog's thread; its exceptions are ignored.
    """
    _watchdog_calls.append(call)
    try:
        yield
    finally:
        _watchdog_calls.remove(call)


_paused: set[str] = set()


def pause_point(name: str) -> None:
    """Test hook: with ``THERMOBEAM_TEST_PAUSE_AT=<name>[:<seconds>]`` in the environment, say
    ``thermobeam: test pause at <name>`` on stderr and sleep (default 1 s) the first time the
    process reaches the point ``name``, so that a test can send a signal there.

    Parameters
    ----------
    name : str
        The point's name, matched against the ``<name>`` of ``THERMOBEAM_TEST_PAUSE_AT``.
    """
    point, _, seconds = os.environ.get("THERMOBEAM_TEST_PAUSE_AT", "").partition(":")
    if point != name or name in _paused:
        return
    _paused.add(name)
    print(f"thermobeam: test pause at {name}", file=sys.stderr, flush=True)
    time.sleep(float(seconds or 1.0))


# --- files -----------------------------------------------------------------------------------

def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        with suppress(FileNotFoundError):
            path.unlink()


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary name beside ``path`` for a writer that takes a path: on success the file is
    flushed to disk and renamed to ``path``; on failure it is removed and ``path`` untouched.

    Parameters
    ----------
    path : str or pathlib.Path
        The file to write.

    Yields
    ------
    pathlib.Path
        The temporary path to write to (``.<name>.tmp-<pid>`` in the directory of ``path``).
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    _unfinished.add(tmp)
    try:
        yield tmp
        _fsync(tmp)
        os.replace(tmp, path)
        _fsync(path.parent)
    finally:
        _remove(tmp)  # gone after the rename; after a failure it must not stay behind
        _unfinished.discard(tmp)


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (:func:`atomic_path`).

    Parameters
    ----------
    path : str or pathlib.Path
        The file to write.
    text : str
        Its content.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def atomic_write_netcdf(dataset: Any, path: str | Path) -> Path:
    """``dataset.to_netcdf(path)`` (netCDF4 engine), atomic and never interrupted halfway.

    Parameters
    ----------
    dataset : xarray.Dataset
        The data to write (anything with a ``to_netcdf(path, engine=...)``).
    path : str or pathlib.Path
        The netCDF file to write.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    with critical_section(), atomic_path(path) as tmp:
        dataset.to_netcdf(tmp, engine="netcdf4")
        pause_point("netcdf")
    return Path(path)


def atomic_savefig(fig: Any, path: str | Path, **kwargs: Any) -> Path:
    """``fig.savefig(path, **kwargs)``, atomic; the format is the suffix of ``path``.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure to save (anything with a ``savefig``).
    path : str or pathlib.Path
        The file to write; its suffix names the format (``png`` if it has none).
    **kwargs
        Passed on to ``fig.savefig``.

    Returns
    -------
    pathlib.Path
        ``path`` as a :class:`~pathlib.Path`.
    """
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=path.suffix.lstrip(".") or "png", **kwargs)
    return path


# --- run directories -------------------------------------------------------------------------

def _occupied(directory: Path) -> bool:
    """Whether ``directory`` exists and holds anything (an earlier run)."""
    try:
        return any(directory.iterdir())
    except FileNotFoundError:
        return False


def prepare_output(path: str | Path, overwrite: bool = False, key: str = "--out") -> Path:
    """The absolute output directory for ``path``, checked before any computing: not a file,
    not below a file, creatable (the nearest existing parent writable), and absent or empty
    unless ``overwrite`` (never the current directory or one above it).  Creates nothing that
    stays: a probe directory is made and removed in the nearest existing parent, because
    permission bits do not tell (root passes ``os.access`` everywhere, and /proc or a read-only
    mount refuse anyway); raises :class:`ParameterError` naming ``key``.

    Parameters
    ----------
    path : str or pathlib.Path
        The output directory (``~`` expanded).
    overwrite : bool, default False
        Whether a non-empty directory (an earlier run) may be replaced.
    key : str, default "--out"
        How errors name ``path``; one starting with ``--`` makes the hint say ``--overwrite``,
        any other ``overwrite=True``.

    Returns
    -------
    pathlib.Path
        The resolved absolute directory.

    Raises
    ------
    ParameterError
        If the directory cannot be used (module docstring; named ``key``).
    """
    try:
        target = Path(path).expanduser().resolve()
    except (OSError, RuntimeError) as exc:
        raise ParameterError(key, f"cannot be resolved ({exc})", str(path)) from None
    if target == target.parent:
        raise ParameterError(key, "must not be the root directory", str(path))
    if target.exists():
        if not target.is_dir():
            raise ParameterError(key, "exists and is a file, not a directory", str(path))
        try:
            earlier = _occupied(target)
        except OSError as exc:
            raise ParameterError(key, f"cannot be read ({exc.strerror})", str(path)) from None
        if earlier and not overwrite:
            flag = "--overwrite" if key.startswith("--") else "overwrite=True"
            raise ParameterError(key, f"is a non-empty directory (an earlier run?): pass {flag} "
                                 "to replace it as a whole", str(path))
        if earlier and Path.cwd().resolve().is_relative_to(target):
            raise ParameterError(key, "holds the current directory: it cannot be replaced",
                                 str(path))
        if earlier and not os.access(target, os.W_OK | os.X_OK):
            raise ParameterError(key, "holds an earlier run that cannot be removed (not "
                                 "writable)", str(path))
    base = next(p for p in target.parents if p.exists())
    if not base.is_dir():
        given = next((p for p in Path(path).parents if p.exists()), base)  # as the user wrote it
        raise ParameterError(key, f"lies below a file ({given})", str(path))
    if not os.access(base, os.W_OK | os.X_OK):
        raise ParameterError(key, f"cannot be created: {base} is not writable", str(path))
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".thermobeam-probe-", dir=base))
    except OSError as exc:
        raise ParameterError(key, f"cannot be created in {base} ({_os_reason(exc)})",
                             str(path)) from None
    return target


def _os_reason(exc: OSError) -> str:
    """An OSError as a reason a user reads: a full disk said as such."""
    if exc.errno == errno.ENOSPC:
        return "the disk is full"
    return exc.strerror or str(exc)


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap two directories atomically (Linux); False where the system cannot."""
    renameat2 = getattr(ctypes.CDLL(None, use_errno=True), "renameat2", None)
    if renameat2 is None:
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                          ctypes.c_uint]
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(a), str(b))


class RunDirectory:
    """A run's output directory, staged beside the target and published as a whole.

    ``with RunDirectory(target) as run:`` write into ``run.path``; leaving the block publishes
    (``run.publish(incomplete=reason)`` publishes marked incomplete); an exception leaves an
    earlier run intact, or publishes what was finished marked incomplete (module docstring).
    """

    def __init__(self, path: str | Path, overwrite: bool = False, key: str = "out_dir"):
        self.given = Path(path)
        self.target = prepare_output(path, overwrite, key)
        self.overwrite = overwrite
        self.key = key
        self.path = self.target.with_name(f".{self.target.name}.staging-{os.getpid()}")
        self.published = False
        self._made: list[Path] = []  # parents created here, removed if nothing is published
        self._nested = False  # inside another run's staging: its publish is not the user's

    def final(self, staged: Path) -> Path:
        """Where a file written at ``staged`` is after publishing (as the caller named it).

        Parameters
        ----------
        staged : pathlib.Path
            A path inside the staging directory :attr:`path`.

        Returns
        -------
        pathlib.Path
            The same path below the target as the caller gave it.
        """
        return self.given / Path(staged).relative_to(self.path)

    def __enter__(self) -> Self:
        try:
            with critical_section():
                self._nested = any(self.target.is_relative_to(p) for p in _unfinished)
                try:
                    for parent in reversed([p for p in self.target.parents
                                            if not p.exists()]):
                        parent.mkdir()
                        self._made.append(parent)
                    _unfinished.add(self.path)
                    _remove(self.path)  # left by a crashed process that had this pid
                    self.path.mkdir()
                except OSError as exc:  # found only now (a race, a full disk): name the key
                    raise ParameterError(self.key, f"cannot be created ({_os_reason(exc)})",
                                         str(self.given)) from None
        except BaseException:
            self._drop()
            raise
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if self.published:
            return
        if exc is None:
            try:
                self.publish()
            except BaseException as failure:
                if not self.published:
                    self._abort(failure)
                raise
            return
        self._abort(exc)

    def _abort(self, exc: BaseException) -> None:
        """After an interrupt or an error: keep an earlier run, else publish what is finished
        marked incomplete, else nothing."""
        with critical_section():
            earlier = _occupied(self.target)
            if earlier or not any(not p.name.startswith(".") for p in self.path.iterdir()):
                self._drop()
                self._note(f"earlier results in {self.given} kept unchanged" if earlier
                           else f"nothing written to {self.given}")
                return
            reason = (str(exc) if isinstance(exc, KeyboardInterrupt)
                      else f"{type(exc).__name__}: {exc}")
            try:
                self.publish(incomplete=reason)
            except (OSError, ParameterError):  # cannot publish: drop rather than leave half
                self._drop()
                self._note(f"nothing written to {self.given}")

    def publish(self, incomplete: str | None = None) -> None:
        """Replace the target by the staged run (the sequence of the module docstring); with
        ``incomplete`` (the reason), mark it incomplete first.

        Parameters
        ----------
        incomplete : str, optional
            The reason the run is incomplete, written to ``status.json``; None (default)
            publishes a complete run.

        Raises
        ------
        ParameterError
            If the target was filled by another process during the run and ``overwrite`` is
            off.
        """
        with critical_section():
            if incomplete is not None:
                self._mark_incomplete(incomplete)
            _fsync(self.path)
            old = None
            with _publish_lock:
                if not _occupied(self.target):
                    os.replace(self.path, self.target)
                elif not self.overwrite:
                    raise ParameterError(self.key, "was filled by another process during the "
                                         "run", str(self.given))
                elif _exchange(self.path, self.target):
                    old = self.path
                else:
                    old = self.target.with_name(f".{self.target.name}.old-{os.getpid()}")
                    _unfinished.add(old)
                    os.rename(self.target, old)
                    try:
                        os.rename(self.path, self.target)
                    except OSError:  # put the earlier run back before reporting
                        os.rename(old, self.target)
                        _unfinished.discard(old)
                        raise
                if old != self.path:
                    _unfinished.discard(self.path)
            _fsync(self.target.parent)
            if old is not None:
                _remove(old)
                _unfinished.discard(old)
            self.published = True
            self._note(f"results written to {self.given}" if incomplete is None else
                       f"partial results saved in {self.given} (marked incomplete in {STATUS})")

    def _mark_incomplete(self, reason: str) -> None:
        names = sorted(p.name for p in self.path.iterdir())
        for name in names:
            if name.startswith("."):
                _remove(self.path / name)  # temporary files, unpublished sub-runs
        names = [n for n in names if not n.startswith(".")]
        partial = [n for n in names if (self.path / n / STATUS).exists()]
        status = {"complete": False, "reason": reason,
                  "complete_parts": [n for n in names if n not in partial],
                  "incomplete_parts": partial}
        atomic_write_text(self.path / STATUS, json.dumps(status, indent=2) + "\n")

    def _note(self, text: str) -> None:
        if _state.journal is not None and not self._nested:
            _state.journal.append(text)

    def _drop(self) -> None:
        _remove(self.path)
        _unfinished.discard(self.path)
        for parent in reversed(self._made):
            with suppress(OSError):
                parent.rmdir()
