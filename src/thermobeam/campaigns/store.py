"""The Zarr store of a campaign: one xarray Dataset indexed by ``case``, written as cases finish.

Layout (``xarray.open_zarr(store)`` opens it): dimension ``case`` (and ``t`` and
``<name>_component`` for series); coordinates ``case`` and one per axis (its value in every
case); data variables the bookkeeping of every case (``status`` "pending" / "done" /
"failed", ``error``, ``wall_time_s``, ...), the kind's scalars and its series, and ``checksum``,
preallocated at creation with their fill values (NaN, "", -1, 0) and every chunk written (also
one of fill values only, so that a missing chunk file is damage, never an empty chunk).
Attributes: the campaign's provenance, static but for ``sessions`` (one entry per run of the
campaign on this store), the names of the per-case variables the checksum covers
(``checksum_variables``) and the SHA-256 of every coordinate and static variable
(``array_digests``).

**Writes.**  Only the driver writes, in batches (:meth:`CampaignStore.write`): every variable
of the batch's cases into its preallocated array (orthogonal region writes), then each case's
``checksum`` (:func:`case_checksums` of the exact values of every per-case variable, ``status``
included), ``status`` last, so a case is "done" only once everything it produced is on disk.
Zarr's local store writes each chunk under a temporary name and renames it into place, so a
killed process never leaves a torn chunk: what was written before stays readable, and a case
being written when the process died is still "pending" (or fails its checksum, and is
recomputed).

**Verification.**  :func:`verify_store` reads the store chunk by chunk: a chunk file that is
missing or cannot be decoded, an array that is gone, or a finished case whose values do not
give its checksum (a chunk holding other content than was written) is damage.  A resume
(:meth:`CampaignStore.open`) repairs it before any work: removed arrays are recreated from the
layout, damaged chunks rewritten with fill values, the damaged cases marked pending (they are
recomputed); a store whose metadata cannot be read is refused, naming the store and the file.

**Creation and replacement.**  A new store is written in full (every array preallocated) in a
staging directory beside the target and published as a whole (:class:`thermobeam.io.output
.RunDirectory`: one rename, or an atomic exchange with the store it replaces), so the target is
at every moment either the earlier store or the complete new one, never a mixture.  A creation
that fails (a full disk) leaves nothing behind.

**One writer.**  A driver holds an exclusive lock (``flock``) on the hidden file
``.<name>.lock`` beside the store from before it looks at the store until it ends; the file
holds the driver's pid, and a second driver on the same store is refused naming it.  The lock
goes with the process, however it ends (also ``kill -9``); the file is never removed (removing
it would let two drivers lock two different files).

**Full disks.**  Before any work the estimated size of what the run writes (the uncompressed
size of the preallocated arrays, or of the cases still to compute) is compared with the free
space; more than is free is refused, more than :data:`DISK_WARN_FRACTION` of it is warned of.  A
write that finds the disk full is one error naming the path; the store keeps its whole cases.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import shutil
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from thermobeam.errors import ParameterError
from thermobeam.io.output import (
    RunDirectory,
    atomic_write_text,
    critical_section,
    pause_point,
    prepare_output,
)

try:  # POSIX: one writer per store; elsewhere the lock is left out
    import fcntl
except ImportError:  # pragma: no cover - not on Linux
    fcntl = None

#: Marks a Zarr group as a campaign store (its value: the layout's version).
FORMAT_ATTRIBUTE = "thermobeam_campaign_format"
FORMAT = "2"
#: Attribute with the identity of the campaign (the spec's content hash): a store is resumed
#: only by the campaign it was made for.
IDENTITY_ATTRIBUTE = "spec_content_sha256"
#: Attribute listing the per-case variables the checksum covers (JSON list).
CHECKSUM_ATTRIBUTE = "checksum_variables"
#: Attribute with the SHA-256 of every array written once (JSON ``{name: hex}``); also the
#: atlas's store.zarr, for all its arrays.
DIGEST_ATTRIBUTE = "array_digests"
#: The per-case checksum variable.
CHECKSUM = "checksum"
#: Largest chunk of one variable along ``case`` (bytes): a batch rewrites the chunks it touches.
CHUNK_BYTES = 1 << 20
STATUSES = ("pending", "done", "failed")
#: Bytes a string entry is estimated at (the disk-space check).
STRING_BYTES = 64
#: Share of the free space above which the disk-space check warns.
DISK_WARN_FRACTION = 0.5
#: Most damaged chunks a message lists by name.
LISTED = 4


@dataclass(frozen=True)
class Variable:
    """A data variable of the store: its ``dims`` (``case`` first), ``dtype`` ("float64",
    "int32", "uint64" or "str"), attributes and the value it is preallocated with
    (``initial``; by default NaN, -1, 0 or "" by dtype, also a failed case's value)."""

    name: str
    dims: tuple[str, ...]
    dtype: str
    attrs: Mapping[str, Any] = field(default_factory=dict)
    initial: Any = None

    @property
    def fill(self) -> Any:
        """A failed case's value: NaN, -1, 0 or ""."""
        return {"float64": np.nan, "int32": -1, "uint64": 0, "str": ""}[self.dtype]

    @property
    def start(self) -> Any:
        """The value the variable is preallocated with."""
        return self.fill if self.initial is None else self.initial


@dataclass(frozen=True, eq=False)
class StoreLayout:
    """Everything a new store holds before its first case: ``n_cases``, the sizes of the other
    dimensions, the coordinates (``name -> (dims, values, attrs)``), the per-case ``variables``
    (preallocated), the ``static`` data variables written once (``name -> (dims, values,
    attrs)``), the global ``attrs`` and the campaign's ``identity``.  The ``checksum``
    variable is the store's own (:data:`CHECKSUM`), not one of ``variables``."""

    n_cases: int
    sizes: Mapping[str, int]
    coords: Mapping[str, tuple[tuple[str, ...], np.ndarray, Mapping[str, Any]]]
    variables: tuple[Variable, ...]
    static: Mapping[str, tuple[tuple[str, ...], np.ndarray, Mapping[str, Any]]]
    attrs: Mapping[str, str]
    identity: str

    @property
    def checked(self) -> list[str]:
        """The per-case variables the checksum covers, in order (``status`` included)."""
        return [v.name for v in self.variables]

    @property
    def once(self) -> list[str]:
        """The arrays written once: the coordinates and static variables."""
        return [*self.coords, *self.static]


@dataclass(frozen=True)
class Row:
    """What a batch writes for one case: ``values`` by variable name (a scalar, or an array
    of the variable's shape without ``case``)."""

    index: int
    values: Mapping[str, Any]


# --- checksums --------------------------------------------------------------------------------

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


def _mix(h: np.ndarray) -> np.ndarray:
    """splitmix64's finaliser, element by element (uint64 arithmetic wraps)."""
    h = h ^ (h >> np.uint64(30))
    h = h * _M1
    h = h ^ (h >> np.uint64(27))
    h = h * _M2
    return h ^ (h >> np.uint64(31))


def _words(values: Any, rows: int) -> tuple[np.ndarray, np.ndarray]:
    """The exact bytes of ``values`` (``rows`` rows along the first axis) as uint64 words, one
    row per case, and each row's length in bytes: numbers as little-endian machine values,
    strings as their UTF-8 bytes (NUL-padded to the longest, which the length leaves out when
    a row is one string: so a case's words do not depend on the other cases read with it);
    each row zero-padded to whole words."""
    a = np.asarray(values)
    text = a.dtype.kind in "OTU"
    if text:
        if hasattr(np, "strings"):
            raw = np.strings.encode(a.astype(np.dtypes.StringDType()), "utf-8")
        else:  # numpy 1: no variable-width strings
            raw = np.char.encode(a.astype(str), "utf-8")
    else:
        raw = np.ascontiguousarray(a, dtype=a.dtype.newbyteorder("<"))
    if rows == 0:
        return np.zeros((0, 0), dtype=np.uint64), np.zeros(0, dtype=np.int64)
    b = np.ascontiguousarray(raw.reshape(rows, -1)).view(np.uint8).reshape(rows, -1)
    if text and raw.ndim == 1:
        length = np.char.str_len(raw).astype(np.int64)
    else:
        length = np.full(rows, b.shape[1], dtype=np.int64)
    pad = -b.shape[1] % 8
    if pad:
        b = np.concatenate([b, np.zeros((rows, pad), dtype=np.uint8)], axis=1)
    return np.ascontiguousarray(b).view("<u8").astype(np.uint64), length


def _seed(name: str) -> np.uint64:
    return np.uint64(int.from_bytes(hashlib.sha256(name.encode()).digest()[:8], "little"))


def column_checksums(name: str, values: Any) -> np.ndarray:
    """One 64-bit checksum per case (per entry along the first axis) of the values of the
    variable ``name``: every byte of the row enters (:func:`_words`), and the name, so that
    the same values in another variable give another checksum.

    Parameters
    ----------
    name
        The variable's name.
    values
        Its values for some cases, as written or as read back (``case`` first).

    Returns
    -------
    numpy.ndarray
        uint64, one per case.
    """
    a = np.asarray(values)
    rows = a.shape[0]
    words, length = _words(a, rows)
    h = np.full(rows, _seed(name), dtype=np.uint64) ^ length.astype(np.uint64)
    count = (length + 7) // 8  # the row's own words (not the padding of a longer one)
    for j in range(words.shape[1]):  # a vector operation per word of the row
        h = np.where(j < count, _mix(h ^ words[:, j]), h)
    return h


def case_checksums(columns: Mapping[str, Any]) -> np.ndarray:
    """The checksum of each case: the sum (modulo 2**64) of :func:`column_checksums` over the
    per-case variables ``columns`` (``name -> values``, every variable the store's
    ``checksum_variables`` lists).  Computed from the values written (:meth:`CampaignStore
    .write`) and from those read back, chunk by chunk (:func:`verify_store`).

    Parameters
    ----------
    columns
        The values of every checksummed variable for the same cases.

    Returns
    -------
    numpy.ndarray
        uint64, one per case.
    """
    total = None
    for name, values in columns.items():
        h = column_checksums(name, values)
        total = h if total is None else total + h
    if total is None:
        raise ValueError("no variables to checksum")
    return total


def array_digest(values: Any) -> str:
    """The SHA-256 (hex) of an array's shape and exact bytes (:func:`_words`).

    Parameters
    ----------
    values
        The array (numbers or strings), as written or as read back.

    Returns
    -------
    str
    """
    a = np.asarray(values)
    h = hashlib.sha256(repr(a.shape).encode())
    h.update(_words(a.reshape(1, -1), 1)[0].tobytes())
    return h.hexdigest()


# --- layout on disk ---------------------------------------------------------------------------

def _checksum_variable() -> Variable:
    return Variable(CHECKSUM, ("case",), "uint64", {
        "long_name": "checksum of the case's values of every variable in the attribute "
                     f"'{CHECKSUM_ATTRIBUTE}' (thermobeam.campaigns.store.case_checksums); "
                     "0: not written"})


def _dataset(layout: StoreLayout, names: Sequence[str] | None = None):
    """The new store as an xarray Dataset: every variable at its initial value (only
    ``names``, with no coordinates but those among them, if given)."""
    import xarray as xr

    sizes = {"case": layout.n_cases, **layout.sizes}
    data = {}
    for v in (*layout.variables, _checksum_variable()):
        if names is None or v.name in names:
            shape = tuple(sizes[d] for d in v.dims)
            dtype = object if v.dtype == "str" else v.dtype
            data[v.name] = (v.dims, np.full(shape, v.start, dtype=dtype), dict(v.attrs))
    for name, (dims, values, attrs) in layout.static.items():
        if names is None or name in names:
            data[name] = (dims, values, dict(attrs))
    coords = {name: (dims, values, dict(attrs)) for name, (dims, values, attrs)
              in layout.coords.items() if names is None or name in names}
    if names is not None:  # written as variables: xarray keeps them as coordinates anyway
        data.update(coords)
        coords = {}
    return xr.Dataset(data, coords=coords, attrs=dict(layout.attrs) if names is None else {})


def _chunks(dataset) -> dict[str, dict[str, tuple[int, ...]]]:
    """About :data:`CHUNK_BYTES` per chunk along ``case``, whole along the other dimensions."""
    out = {}
    for name, var in {**dataset.data_vars, **dataset.coords}.items():
        if "case" not in var.dims:
            continue
        row = int(np.prod([var.sizes[d] for d in var.dims if d != "case"], dtype=int)) * 8
        along = max(1, min(var.sizes["case"], CHUNK_BYTES // max(row, 1)))
        out[name] = {"chunks": tuple(along if d == "case" else var.sizes[d] for d in var.dims)}
    return out


#: Bytes a file takes on disk at least (a file system block): every chunk and metadata file.
BLOCK_BYTES = 4096


def layout_bytes(layout: StoreLayout) -> tuple[int, int]:
    """``(per case, once)``: the estimated bytes on disk of one case's values (uncompressed,
    strings at :data:`STRING_BYTES`) and of everything else: the arrays written once, the
    large attributes (twice: ``.zattrs`` and ``.zmetadata``) and a block (:data:`BLOCK_BYTES`)
    per file, every chunk and metadata file.

    Parameters
    ----------
    layout
        The store's layout.

    Returns
    -------
    tuple of (int, int)
    """
    sizes = {"case": 1, **layout.sizes}
    n = max(1, layout.n_cases)
    per_case, files = 8, 2 + -(-8 * n // CHUNK_BYTES)  # the checksum
    for v in layout.variables:
        entries = int(np.prod([sizes[d] for d in v.dims], dtype=np.int64))
        row = entries * (STRING_BYTES if v.dtype == "str" else 8)
        per_case += row
        files += 2 + -(-row * n // CHUNK_BYTES)
    # the large attributes, twice; the rest (dates, the command) is within the blocks
    once = 2 * sum(len(str(layout.attrs.get(k, ""))) for k in ("spec_toml", "axes_json",
                                                               "base_configuration_json"))
    for _, values, _ in [*layout.coords.values(), *layout.static.values()]:
        a = np.asarray(values)
        size = a.size * (STRING_BYTES if a.dtype.kind in "OTU" else a.dtype.itemsize)
        once += size
        files += 2 + -(-size // CHUNK_BYTES)
    return per_case, once + (files + 4) * BLOCK_BYTES


def check_disk_space(path: str | Path, needed: int, *, key: str) -> str | None:
    """Refuse (ParameterError naming ``key``) if ``needed`` bytes exceed the free space of the
    file system of ``path`` (its nearest existing parent); a warning (its text) if they exceed
    :data:`DISK_WARN_FRACTION` of it, else None.

    Parameters
    ----------
    path
        The store (it need not exist yet).
    needed
        The estimated bytes the run writes (:func:`layout_bytes`).
    key
        How the error names the store.

    Returns
    -------
    str or None
    """
    target = Path(path).expanduser().resolve()
    base = next(p for p in (target, *target.parents) if p.exists())
    free = shutil.disk_usage(base).free
    if needed > free:
        raise ParameterError(key, f"needs about {_size(needed)} of disk space (estimated from "
                             f"the arrays it writes), and its disk has {_size(free)} free",
                             str(path))
    if needed > DISK_WARN_FRACTION * free:
        return (f"{path} needs about {_size(needed)} of the {_size(free)} free on its disk "
                "(estimated from the arrays it writes)")
    return None


def _size(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if n < 1000 or unit == "TB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return f"{n:.1f} TB"  # pragma: no cover


@contextmanager
def disk_errors(path: str | Path, key: str) -> Iterator[None]:
    """Turn a write that finds the disk full (or over quota, or read-only) into one
    ParameterError naming ``key``, the path and that the store keeps its whole cases.

    Parameters
    ----------
    path
        The store as the user named it (the message names the file below it that failed,
        if it is one).
    key
        How the error names the store.
    """
    try:
        yield
    except OSError as exc:
        where = Path(path)  # the store as the user named it, and the file below it if known
        with suppress(TypeError, ValueError):
            where = where / Path(exc.filename).relative_to(Path(path).expanduser().resolve())
        if exc.errno in (errno.ENOSPC, errno.EDQUOT):
            reason = "the disk is full"
        elif exc.errno in (errno.EROFS, errno.EACCES, errno.EPERM):
            reason = exc.strerror or str(exc)
        else:
            raise
        raise ParameterError(key, f"cannot be written: {reason} (writing {where}); the store "
                             "keeps its whole cases", str(path)) from None


def read_attrs(path: Path) -> dict[str, Any] | None:
    """The group attributes of the Zarr store at ``path`` (``.zattrs``, else the consolidated
    ``.zmetadata``), or None if neither can be read.

    Parameters
    ----------
    path : pathlib.Path
        The store's directory.

    Returns
    -------
    dict or None
    """
    with suppress(OSError, ValueError, TypeError):
        attrs = json.loads((path / ".zattrs").read_text(encoding="utf-8"))
        if isinstance(attrs, dict) and attrs:
            return attrs
    try:
        meta = json.loads((path / ".zmetadata").read_text(encoding="utf-8"))
        return dict(meta["metadata"][".zattrs"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def is_campaign_store(path: str | Path) -> bool:
    """Whether ``path`` holds a campaign store.

    Parameters
    ----------
    path : str or pathlib.Path
        A directory (its attributes carry :data:`FORMAT_ATTRIBUTE` if it is one).

    Returns
    -------
    bool
    """
    attrs = read_attrs(Path(path))
    return attrs is not None and FORMAT_ATTRIBUTE in attrs


def _open_group(path: Path, mode: str):
    """The Zarr group at ``path``, its arrays found on disk (not from the consolidated
    metadata, which lists an array also after its directory is gone)."""
    import zarr

    return zarr.open_group(str(path), mode=mode, zarr_format=2, use_consolidated=False)


def _open_array(group: Any, name: str):
    """The array ``name`` of ``group``, opened so that a chunk of fill values only is written
    too (by default Zarr deletes it: a missing chunk file could not be told from damage)."""
    import zarr

    with zarr.config.set({"array.write_empty_chunks": True}):
        return group[name]


def store_counts(path: str | Path) -> dict[str, int] | None:
    """``{"done": ..., "failed": ..., "pending": ..., "cases": ...}`` of the store at ``path``,
    or None if it is not a readable campaign store.

    Parameters
    ----------
    path : str or pathlib.Path
        The store.

    Returns
    -------
    dict of str to int or None
    """
    if not is_campaign_store(path):
        return None
    try:
        status = _open_group(Path(path), "r")["status"][:]
    except Exception:  # a store being replaced, or damaged: no counts
        return None
    return {**{s: int(np.count_nonzero(status == s)) for s in STATUSES}, "cases": status.size}


def _flag(key: str) -> str:
    """How the caller that names the store ``key`` asks for a replacement."""
    return "--overwrite" if key.startswith("--") else "overwrite=True"


def inspect_store(path: str | Path, identity: str, *, overwrite: bool, key: str) -> str:
    """What a campaign does with ``path``, checked before any work: ``"new"`` (absent or an
    empty directory), ``"resume"`` (a store of this campaign) or ``"replace"`` (with
    ``overwrite``: an earlier store or any other non-empty directory).  Refused (ParameterError
    naming ``key``): a file, an unwritable place, another campaign's store, a store whose
    attributes cannot be read or a non-empty directory without ``overwrite``.  The caller holds
    the store's lock (:func:`store_lock`).

    Parameters
    ----------
    path : str or pathlib.Path
        The store.
    identity : str
        The campaign's identity (the spec's content hash, :data:`IDENTITY_ATTRIBUTE`).
    overwrite : bool
        Whether an earlier store or another non-empty directory is replaced.
    key : str
        How the error names the store (``--store``, ``store``; a key starting with ``--``
        suggests ``--overwrite``, else ``overwrite=True``).

    Returns
    -------
    str
        ``"new"``, ``"resume"`` or ``"replace"``.
    """
    target = prepare_output(path, overwrite=True, key=key)  # the checks except emptiness
    if not target.exists() or not any(target.iterdir()):
        return "new"
    attrs = read_attrs(target)
    flag = _flag(key)
    if attrs is None and (target / ".zgroup").exists():
        if overwrite:
            return "replace"
        given = Path(path)
        raise ParameterError(key, f"holds a Zarr store whose attributes cannot be read "
                             f"({given / '.zattrs'}, {given / '.zmetadata'}): it cannot be "
                             f"verified or resumed; pass {flag} to replace it", str(path))
    if attrs is None or FORMAT_ATTRIBUTE not in attrs:
        if not overwrite:
            raise ParameterError(key, "is a non-empty directory that is not a campaign store: "
                                 f"pass {flag} to replace it", str(path))
        return "replace"
    if overwrite:
        return "replace"
    if attrs.get(IDENTITY_ATTRIBUTE) != identity:
        raise ParameterError(key, "holds the store of another campaign spec (content sha256 "
                             f"{str(attrs.get(IDENTITY_ATTRIBUTE))[:12]}..., this spec "
                             f"{identity[:12]}...): pass {flag} to replace it", str(path))
    return "resume"


# --- one writer -------------------------------------------------------------------------------

def lock_path(path: str | Path) -> Path:
    """The lock file of the store at ``path``: ``.<name>.lock`` beside it.

    Parameters
    ----------
    path
        The store.

    Returns
    -------
    pathlib.Path
    """
    target = Path(path).expanduser().resolve()
    return target.with_name(f".{target.name}.lock")


@contextmanager
def store_lock(path: str | Path, key: str) -> Iterator[Path]:
    """Hold the exclusive lock of the store at ``path`` (:func:`lock_path`, created with its
    parents if need be, never removed) for the block, the pid of this process written into
    it; a ParameterError naming ``key``, the store and the holder's pid if another process
    holds it.  Taken before the store is looked at, so two drivers started together on a new
    store cannot both create it.

    Parameters
    ----------
    path
        The store.
    key
        How the error names it.

    Yields
    ------
    pathlib.Path
        The lock file.
    """
    lock = lock_path(path)
    if fcntl is None:  # pragma: no cover - not on Linux
        yield lock
        return
    try:
        lock.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)  # not inherited by the workers
    except OSError as exc:
        raise ParameterError(key, f"cannot be locked ({lock}: {exc.strerror or exc})",
                             str(path)) from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
            raise ParameterError(key, f"is being written by another campaign process (pid "
                                 f"{holder}, holding the lock file {lock.name} beside it): "
                                 "wait for it or stop it", str(path)) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield lock
    finally:
        os.close(fd)  # releases the lock; the file stays


# --- verification -----------------------------------------------------------------------------

@dataclass
class StoreCheck:
    """What :func:`verify_store` found: the store's ``path`` and ``n_cases``, every case's
    ``status`` (as read; "pending" where its chunk is damaged), the finished cases found
    ``damaged``, the damaged ``chunks`` (``"X/0.0 (missing)"``, ``"U/2 (undecodable)"``), the
    ``variables`` they belong to, the arrays ``removed`` (gone, or their metadata unreadable),
    the arrays written once that were found ``altered``, the finished cases whose checksum
    did not match (``mismatched``), and the chunks to rewrite (``name -> [(start, stop)]``)."""

    path: Path
    n_cases: int
    status: np.ndarray
    damaged: np.ndarray
    chunks: list[str] = field(default_factory=list)
    variables: list[str] = field(default_factory=list)
    removed: list[str] = field(default_factory=list)
    altered: list[str] = field(default_factory=list)
    mismatched: int = 0
    rewrite: dict[str, list[tuple[int, int]]] = field(default_factory=dict)
    attributes: dict[str, Any] | None = None  # to restore into .zattrs
    legacy: bool = False  # a store of format 1, without checksums

    @property
    def ok(self) -> bool:
        """Whether nothing is damaged."""
        return not (self.damaged.any() or self.chunks or self.removed or self.altered
                    or self.attributes is not None)

    def counts(self) -> dict[str, int]:
        """How many cases are in each status (damaged ones as pending)."""
        status = np.where(self.damaged, "pending", self.status)
        return {**{s: int(np.count_nonzero(status == s)) for s in STATUSES},
                "cases": self.n_cases}

    def describe(self) -> str:
        """The damage in one line (counts, variables, chunks)."""
        damaged = int(self.damaged.sum())
        parts = [f"{damaged} of {self.n_cases} finished cases damaged" if damaged
                 else "no case damaged"]
        if self.legacy:
            parts.append("made by an earlier version without checksums: every finished case "
                         "counts as damaged")
        if self.variables:
            parts.append("variables " + ", ".join(self.variables))
        if self.chunks:
            more = len(self.chunks) - LISTED
            parts.append("chunks " + ", ".join(self.chunks[:LISTED])
                         + (f" and {more} more" if more > 0 else ""))
        if self.mismatched:
            parts.append(f"{self.mismatched} cases whose values do not give their checksum "
                         "(a chunk holds other content than was written)")
        if self.removed:
            parts.append("arrays removed or unreadable: " + ", ".join(self.removed))
        if self.altered:
            parts.append("arrays written once that are damaged or differ from their digest: "
                         + ", ".join(self.altered))
        return "; ".join(parts)


def _chunk_file(path: Path, arr: Any, name: str, i: int) -> Path:
    """The file of the ``i``-th chunk along ``case`` of the array ``name``."""
    sep = getattr(arr.metadata, "dimension_separator", ".") or "."
    return path / name / sep.join([str(i)] + ["0"] * (arr.ndim - 1))


def _chunk_ranges(arr: Any) -> Iterator[tuple[int, int, int]]:
    """``(chunk index, first case, end)`` of every chunk of ``arr`` along its first axis."""
    n, c = arr.shape[0], arr.chunks[0]
    for i, start in enumerate(range(0, n, c)):
        yield i, start, min(n, start + c)


def _read_chunks(path: Path, arr: Any, name: str, check: StoreCheck
                 ) -> Iterator[tuple[int, int, np.ndarray | None]]:
    """``(start, stop, values)`` of every chunk along the first axis, values None for a
    chunk that is missing or cannot be decoded (recorded in ``check``)."""
    for i, start, stop in _chunk_ranges(arr):
        file = _chunk_file(path, arr, name, i)
        what = None
        if not file.is_file():
            what = "missing"
        else:
            try:
                values = np.asarray(arr[start:stop])
            except Exception:  # a truncated or garbled chunk: the codec's own error
                what = "undecodable"
        if what is not None:
            check.chunks.append(f"{name}/{file.name} ({what})")
            if name not in check.variables:
                check.variables.append(name)
            check.rewrite.setdefault(name, []).append((start, stop))
            yield start, stop, None
        else:
            yield start, stop, values


def _expected(attrs: Mapping[str, Any], layout: StoreLayout | None, path: Path
              ) -> tuple[int, list[str], dict[str, str]]:
    """``(cases, checksummed variables, digests of the arrays written once)``: from the
    layout where there is one, else from the store's attributes."""
    try:
        digests = json.loads(attrs.get(DIGEST_ATTRIBUTE, "{}"))
        checked = json.loads(attrs[CHECKSUM_ATTRIBUTE]) if CHECKSUM_ATTRIBUTE in attrs else None
        n = int(attrs.get("n_cases", -1))
    except (ValueError, TypeError):
        digests, checked, n = {}, None, -1
    if layout is not None:
        return layout.n_cases, layout.checked, digests
    if checked is None or n < 0:
        raise ValueError(f"{path} has no checksums (made by an earlier version of thermobeam "
                         "that did not record them)")
    return n, list(checked), digests


def verify_store(path: str | Path, *, key: str, layout: StoreLayout | None = None
                 ) -> StoreCheck:
    """Check the campaign store at ``path`` chunk by chunk without changing it: every chunk
    of every array there (missing, undecodable), every array (gone), every finished case
    against its checksum (:func:`case_checksums`), every coordinate and static array against
    its digest; with ``layout`` (a resume) the arrays written once also against the layout,
    whose variables are then the expected ones.  A store whose attributes cannot be read, or
    whose arrays written once are readable but differ from the layout (other cases), is
    refused: ParameterError naming ``key``, the store and the file.

    Parameters
    ----------
    path
        The store.
    key
        How errors name it (``--store``, ``--verify``, ``store``).
    layout
        The campaign's layout, on a resume.

    Returns
    -------
    StoreCheck
    """
    target = Path(path).expanduser().resolve()
    attrs = read_attrs(target)
    if attrs is None:
        raise ParameterError(key, f"cannot be verified: its attributes cannot be read "
                             f"({Path(path) / '.zattrs'}, {Path(path) / '.zmetadata'})",
                             str(path))
    try:
        n, checked, digests = _expected(attrs, layout, target)
        group = _open_group(target, "r")
    except Exception as exc:  # no .zgroup, or the version above
        raise ParameterError(key, f"cannot be verified as a campaign store ({exc})",
                             str(path)) from None
    once = layout.once if layout is not None else list(digests)
    check = StoreCheck(target, n, np.full(n, "pending", dtype=object), np.zeros(n, bool),
                       legacy=CHECKSUM_ATTRIBUTE not in attrs)
    try:
        json.loads((target / ".zattrs").read_text(encoding="utf-8"))["sessions"]
    except (OSError, ValueError, KeyError, TypeError):  # read from .zmetadata above
        check.attributes = attrs
        check.chunks.append(".zattrs (unreadable)")
    arrays: dict[str, Any] = {}
    for name in [*once, *checked, CHECKSUM]:
        try:
            arr = group[name]
            if name not in once and arr.shape[0] != n:
                raise ValueError("wrong number of cases")
            arrays[name] = arr
        except Exception:  # gone, or its .zarray unreadable
            check.removed.append(name)
    expected = _dataset(layout, once) if layout is not None else None
    for name in once:
        if name not in arrays:
            continue
        parts = [v for _, _, v in _read_chunks(target, arrays[name], name, check)]
        if any(v is None for v in parts):
            check.altered.append(name)  # rewritten whole from the layout
            continue
        values = np.concatenate(parts) if parts else np.asarray(arrays[name][...])
        if name in digests and array_digest(values) != digests[name]:
            check.altered.append(name)
        elif expected is not None and not np.array_equal(
                np.asarray(values, dtype=expected[name].dtype), expected[name].values):
            raise ParameterError(key, f"holds other cases ('{name}' differs) for the same spec "
                                 f"(made by another version?): pass {_flag(key)}", str(path))
    known = np.zeros(n, bool)  # the case's status was read
    bad = np.zeros(n, bool)  # a chunk of one of its variables is missing or undecodable
    total = np.zeros(n, dtype=np.uint64)
    stored = np.zeros(n, dtype=np.uint64)
    for name in [*checked, CHECKSUM]:
        if name not in arrays:
            bad[:] = True
            continue
        for start, stop, values in _read_chunks(target, arrays[name], name, check):
            if values is None:
                bad[start:stop] = True
                continue
            if name == CHECKSUM:
                stored[start:stop] = values
                continue
            if name == "status":
                check.status[start:stop] = values.astype(object)
                known[start:stop] = True
            total[start:stop] += column_checksums(name, values)
    finished = ~known | (check.status != "pending")
    mismatch = finished & ~bad & (total != stored)
    check.mismatched = int(mismatch.sum())
    check.damaged = finished & (bad | mismatch)
    check.status[~known] = "pending"
    return check


def _recreate(path: Path, layout: StoreLayout, names: Sequence[str]) -> None:
    """Write the arrays ``names`` afresh from the layout (their initial values), replacing
    what is left of them."""
    import zarr

    attrs = read_attrs(path) or {}
    for name in names:
        shutil.rmtree(path / name, ignore_errors=True)
    zarr.consolidate_metadata(str(path), zarr_format=2)  # so that xarray sees them gone
    ds = _dataset(layout, names)
    ds.to_zarr(path, mode="a", zarr_format=2, consolidated=False, encoding=_chunks(ds),
               write_empty_chunks=True)
    _open_group(path, "r+").attrs.update(attrs)  # xarray's append replaced them


def repair_store(check: StoreCheck, layout: StoreLayout, *, key: str) -> None:
    """Repair the damage ``check`` found, so that the store is whole again with the damaged
    cases pending: removed and altered arrays recreated from ``layout``, damaged chunks
    rewritten with fill values, the damaged cases' ``status`` set to "pending", temporary
    files of writes cut short removed, the metadata consolidated again.

    Parameters
    ----------
    check
        What :func:`verify_store` found (its ``status`` is updated).
    layout
        The campaign's layout.
    key
        How an error (a full disk) names the store.
    """
    import zarr

    path = check.path
    with critical_section(), disk_errors(path, key):
        for stray in path.rglob("*.partial"):  # a write cut by a killed process
            with suppress(OSError):
                stray.unlink()
        if check.attributes is not None:  # .zattrs lost: restored from .zmetadata
            atomic_write_text(path / ".zattrs", json.dumps(check.attributes, indent=2))
        redo = [*check.removed, *(a for a in check.altered if a not in check.removed)]
        if redo:
            _recreate(path, layout, redo)
        group = _open_group(path, "r+")
        starts = {v.name: v.start for v in (*layout.variables, _checksum_variable())}
        for name, ranges in check.rewrite.items():
            if name in redo or name not in starts:
                continue
            arr = _open_array(group, name)
            for start, stop in ranges:
                _chunk_file(path, arr, name, start // arr.chunks[0]).unlink(missing_ok=True)
                shape = (stop - start, *arr.shape[1:])
                arr[start:stop] = np.full(shape, starts[name],
                                          dtype=object if arr.dtype.kind in "OTU"
                                          else arr.dtype)
        # a store of format 1 (no checksums): its checksums start now
        group.attrs.update({FORMAT_ATTRIBUTE: FORMAT, CHECKSUM_ATTRIBUTE: json.dumps(
            layout.checked), **({} if DIGEST_ATTRIBUTE in group.attrs else {
                DIGEST_ATTRIBUTE: json.dumps({n: array_digest(group[n][...])
                                              for n in layout.once})})})
        index = np.flatnonzero(check.damaged)
        if index.size:
            _open_array(group, CHECKSUM).oindex[index] = np.zeros(index.size, dtype=np.uint64)
            _open_array(group, "status").oindex[index] = np.full(index.size, "pending",
                                                                 dtype=object)
        check.status[index] = "pending"
        zarr.consolidate_metadata(str(path), zarr_format=2)


class CampaignStore:
    """A campaign store opened for writing by the driver (:meth:`create` or :meth:`open`);
    the driver holds its lock (:func:`store_lock`) meanwhile."""

    def __init__(self, path: Path, key: str = "store"):
        self.path = path
        self.key = key
        self._group = _open_group(path, "r+")
        self._arrays: dict[str, Any] = {}
        self.checked = json.loads(self._group.attrs[CHECKSUM_ATTRIBUTE])

    @classmethod
    def create(cls, path: str | Path, layout: StoreLayout, *, overwrite: bool,
               key: str) -> CampaignStore:
        """Write the new store (staged, published whole; module docstring) and open it.  A
        write that fails leaves nothing behind (no partial store fills a full disk).

        Parameters
        ----------
        path : str or pathlib.Path
            The store.
        layout : StoreLayout
            Everything the store holds before its first case.
        overwrite : bool
            Whether an existing store (or non-empty directory) at ``path`` is replaced.
        key : str
            How errors name the store.

        Returns
        -------
        CampaignStore
        """
        import zarr

        dataset = _dataset(layout)
        dataset.attrs[CHECKSUM_ATTRIBUTE] = json.dumps(layout.checked)
        with critical_section(), RunDirectory(path, overwrite=overwrite, key=key) as run:
            try:
                with disk_errors(path, key):
                    # mode "w" into the (empty) staging directory, which becomes the store
                    dataset.to_zarr(run.path, mode="w", zarr_format=2, consolidated=False,
                                    encoding=_chunks(dataset), write_empty_chunks=True)
                    group = _open_group(run.path, "r+")
                    # the digests of what was stored, read back
                    group.attrs[DIGEST_ATTRIBUTE] = json.dumps(
                        {name: array_digest(group[name][...]) for name in layout.once})
                    zarr.consolidate_metadata(str(run.path), zarr_format=2)
            except BaseException:
                # nothing finished: emptied (xarray may have removed it), the run is dropped
                shutil.rmtree(run.path, ignore_errors=True)
                with suppress(OSError):
                    run.path.mkdir(exist_ok=True)
                raise
        return cls(run.target, key)

    @classmethod
    def open(cls, path: str | Path, layout: StoreLayout, *, key: str
             ) -> tuple[CampaignStore, StoreCheck]:
        """Open the store of this campaign for resuming, verified and repaired first
        (:func:`verify_store`, :func:`repair_store`): returns the store and what was found.
        Its coordinates and static variables must be the layout's (the cases are the same),
        else ParameterError naming ``key``.

        Parameters
        ----------
        path : str or pathlib.Path
            The store.
        layout : StoreLayout
            The campaign's layout.
        key : str
            How errors name the store.

        Returns
        -------
        (CampaignStore, StoreCheck)
            The store, and what :func:`verify_store` found (its ``status`` as repaired).
        """
        target = Path(path).expanduser().resolve()
        check = verify_store(target, key=key, layout=layout)
        if not check.ok or any(target.rglob("*.partial")):
            repair_store(check, layout, key=key)
        return cls(target, key), check

    def _array(self, name: str):
        if name not in self._arrays:
            self._arrays[name] = _open_array(self._group, name)
        return self._arrays[name]

    def status(self) -> np.ndarray:
        """The status of every case ("pending", "done", "failed")."""
        return np.asarray(self._array("status")[:], dtype=object)

    def counts(self) -> dict[str, int]:
        """How many cases are in each status."""
        status = self.status()
        return {s: int(np.count_nonzero(status == s)) for s in STATUSES}

    def attrs(self) -> dict[str, Any]:
        return dict(self._group.attrs)

    def add_session(self, info: Mapping[str, Any]) -> int:
        """Append ``info`` to the ``sessions`` attribute (a JSON list); the new session's
        index.  The attributes are rewritten atomically and the consolidated metadata
        refreshed.

        Parameters
        ----------
        info : mapping
            The session's entries (JSON-serialisable); ``"session"``, its index, is added
            before them.

        Returns
        -------
        int
        """
        import zarr

        sessions = json.loads(self._group.attrs.get("sessions", "[]"))
        index = len(sessions)
        sessions.append({"session": index, **info})
        with critical_section(), disk_errors(self.path, self.key):
            for stray in self.path.glob(".*.partial"):  # a write cut by a killed process
                with suppress(OSError):
                    stray.unlink()
            self._group.attrs["sessions"] = json.dumps(sessions)
            zarr.consolidate_metadata(str(self.path), zarr_format=2)
        return index

    def write(self, rows: Sequence[Row]) -> None:
        """Write the rows into their cases' places, each case's checksum, then ``status``
        (module docstring).  Every row holds a value of every checksummed variable.

        Parameters
        ----------
        rows : sequence of Row
            One per case written (empty: nothing is written).
        """
        if not rows:
            return
        order = sorted(rows, key=lambda r: r.index)
        index = np.array([r.index for r in order])
        columns = {}
        for name in self.checked:
            arr = self._array(name)
            values = [r.values[name] for r in order]
            columns[name] = (np.array(values, dtype=object) if arr.dtype.kind in "OTU"
                             else np.asarray(values, dtype=arr.dtype))
        checksum = case_checksums(columns)
        with critical_section(), disk_errors(self.path, self.key):
            for name in [*(n for n in self.checked if n != "status"), CHECKSUM, "status"]:
                arr = self._array(name)
                data = checksum if name == CHECKSUM else columns[name]
                arr.oindex[(index,) + (slice(None),) * (arr.ndim - 1)] = data
                if name == CHECKSUM:
                    pause_point("campaign-write")  # test hook: values on disk, status not

    def close(self) -> None:
        """Nothing to release (the lock is the driver's); kept for ``with``."""

    def __enter__(self) -> CampaignStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
