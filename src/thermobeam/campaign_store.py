"""The Zarr store of a campaign: one xarray Dataset indexed by ``case``, written as cases finish.

Layout (``xarray.open_zarr(store)`` opens it): dimension ``case`` (and ``t`` and
``<name>_component`` for series); coordinates ``case`` and one per axis (its value in every
case); data variables the bookkeeping of every case (``status`` "pending" / "done" /
"failed", ``error``, ``wall_time_s``, ...), the kind's scalars and its series, preallocated at
creation with their fill values (NaN, "", -1).  Attributes: the campaign's provenance, static
but for ``sessions`` (one entry per run of the campaign on this store).

**Writes.**  Only the driver writes, in batches (:meth:`CampaignStore.write`): every variable
of the batch's cases into its preallocated array (orthogonal region writes), ``status`` last, so
a case is "done" only once everything it produced is on disk.  Zarr's local store writes each
chunk under a temporary name and renames it into place, so a killed process never leaves a
torn chunk: what was written before stays readable, and a case being written when the process
died is still "pending".

**Creation and replacement.**  A new store is written in full (every array preallocated) in a
staging directory beside the target and published as a whole (:class:`thermobeam.output
.RunDirectory`: one rename, or an atomic exchange with the store it replaces), so the target is
at every moment either the earlier store or the complete new one, never a mixture.

**One writer.**  A driver holds an exclusive lock (``flock``) on the store's ``.zgroup`` while it
runs; a second driver on the same store is refused.  The lock goes with the process, however
it ends.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from contextlib import suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ParameterError
from .output import RunDirectory, critical_section, prepare_output

try:  # POSIX: one writer per store; elsewhere the lock is left out
    import fcntl
except ImportError:  # pragma: no cover - not on Linux
    fcntl = None

#: Marks a Zarr group as a campaign store (its value: the layout's version).
FORMAT_ATTRIBUTE = "thermobeam_campaign_format"
FORMAT = "1"
#: Attribute with the identity of the campaign (the spec's content hash): a store is resumed
#: only by the campaign it was made for.
IDENTITY_ATTRIBUTE = "spec_content_sha256"
#: Largest chunk of one variable along ``case`` (bytes): a batch rewrites the chunks it touches.
CHUNK_BYTES = 1 << 20
STATUSES = ("pending", "done", "failed")


@dataclass(frozen=True)
class Variable:
    """A data variable of the store: its ``dims`` (``case`` first), ``dtype`` ("float64",
    "int32" or "str"), attributes and the value it is preallocated with (``initial``; by
    default NaN, -1 or "" by dtype, also a failed case's value)."""

    name: str
    dims: tuple[str, ...]
    dtype: str
    attrs: Mapping[str, Any] = field(default_factory=dict)
    initial: Any = None

    @property
    def fill(self) -> Any:
        """A failed case's value: NaN, -1 or ""."""
        return {"float64": np.nan, "int32": -1, "str": ""}[self.dtype]


@dataclass(frozen=True, eq=False)
class StoreLayout:
    """Everything a new store holds before its first case: ``n_cases``, the sizes of the other
    dimensions, the coordinates (``name -> (dims, values, attrs)``), the per-case ``variables``
    (preallocated), the ``static`` data variables written once (``name -> (dims, values,
    attrs)``), the global ``attrs`` and the campaign's ``identity``."""

    n_cases: int
    sizes: Mapping[str, int]
    coords: Mapping[str, tuple[tuple[str, ...], np.ndarray, Mapping[str, Any]]]
    variables: tuple[Variable, ...]
    static: Mapping[str, tuple[tuple[str, ...], np.ndarray, Mapping[str, Any]]]
    attrs: Mapping[str, str]
    identity: str


@dataclass(frozen=True)
class Row:
    """What a batch writes for one case: ``values`` by variable name (a scalar, or an array
    of the variable's shape without ``case``)."""

    index: int
    values: Mapping[str, Any]


def _dataset(layout: StoreLayout):
    """The new store as an xarray Dataset: every variable at its initial value."""
    import xarray as xr

    sizes = {"case": layout.n_cases, **layout.sizes}
    data = {}
    for v in layout.variables:
        shape = tuple(sizes[d] for d in v.dims)
        dtype = object if v.dtype == "str" else v.dtype
        initial = v.fill if v.initial is None else v.initial
        data[v.name] = (v.dims, np.full(shape, initial, dtype=dtype), dict(v.attrs))
    for name, (dims, values, attrs) in layout.static.items():
        data[name] = (dims, values, dict(attrs))
    coords = {name: (dims, values, dict(attrs)) for name, (dims, values, attrs)
              in layout.coords.items()}
    return xr.Dataset(data, coords=coords, attrs=dict(layout.attrs))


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


def _read_attrs(path: Path) -> dict[str, Any] | None:
    """The group attributes of the Zarr store at ``path``, or None if it is none."""
    try:
        meta = json.loads((path / ".zmetadata").read_text(encoding="utf-8"))
        return dict(meta["metadata"][".zattrs"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def is_campaign_store(path: str | Path) -> bool:
    """Whether ``path`` holds a campaign store."""
    attrs = _read_attrs(Path(path))
    return attrs is not None and FORMAT_ATTRIBUTE in attrs


def store_counts(path: str | Path) -> dict[str, int] | None:
    """``{"done": ..., "failed": ..., "pending": ..., "cases": ...}`` of the store at ``path``,
    or None if it is not a readable campaign store."""
    if not is_campaign_store(path):
        return None
    try:
        import zarr

        status = zarr.open_group(str(path), mode="r", zarr_format=2)["status"][:]
    except Exception:  # a store being replaced, or damaged: no counts
        return None
    return {**{s: int(np.count_nonzero(status == s)) for s in STATUSES}, "cases": status.size}


def inspect_store(path: str | Path, identity: str, *, overwrite: bool, key: str) -> str:
    """What a campaign does with ``path``, checked before any work: ``"new"`` (absent or an
    empty directory), ``"resume"`` (a store of this campaign) or ``"replace"`` (with
    ``overwrite``: an earlier store or any other non-empty directory).  Refused (ParameterError
    naming ``key``): a file, an unwritable place, another campaign's store or a non-empty
    directory without ``overwrite``, a store another process is writing."""
    target = prepare_output(path, overwrite=True, key=key)  # the checks except emptiness
    if not target.exists() or not any(target.iterdir()):
        return "new"
    attrs = _read_attrs(target)
    flag = _flag(key)
    if attrs is None or FORMAT_ATTRIBUTE not in attrs:
        if not overwrite:
            raise ParameterError(key, "is a non-empty directory that is not a campaign store: "
                                 f"pass {flag} to replace it", str(path))
        return "replace"
    _check_unlocked(target, key)
    if overwrite:
        return "replace"
    if attrs.get(IDENTITY_ATTRIBUTE) != identity:
        raise ParameterError(key, "holds the store of another campaign spec (content sha256 "
                             f"{str(attrs.get(IDENTITY_ATTRIBUTE))[:12]}..., this spec "
                             f"{identity[:12]}...): pass {flag} to replace it", str(path))
    return "resume"


def _flag(key: str) -> str:
    """How the caller that names the store ``key`` asks for a replacement."""
    return "--overwrite" if key.startswith("--") else "overwrite=True"


def _lock(target: Path, key: str) -> int | None:
    """An exclusive lock on the store's ``.zgroup`` (a file zarr never rewrites): its file
    descriptor, or None where there are no locks."""
    if fcntl is None:
        return None
    fd = os.open(target / ".zgroup", os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        raise ParameterError(key, "is being written by another campaign process (wait for it "
                             "or stop it)", str(target)) from None
    return fd


def _check_unlocked(target: Path, key: str) -> None:
    fd = _lock(target, key)
    if fd is not None:
        os.close(fd)


class CampaignStore:
    """A campaign store opened for writing by the driver (:meth:`create` or :meth:`open`),
    holding its lock until :meth:`close`."""

    def __init__(self, path: Path, lock: int | None):
        import zarr

        self.path = path
        self._lock = lock
        self._group = zarr.open_group(str(path), mode="r+", zarr_format=2)
        self._arrays: dict[str, Any] = {}

    @classmethod
    def create(cls, path: str | Path, layout: StoreLayout, *, overwrite: bool,
               key: str) -> CampaignStore:
        """Write the new store (staged, published whole; module docstring) and open it."""
        dataset = _dataset(layout)
        with critical_section(), RunDirectory(path, overwrite=overwrite, key=key) as run:
            # mode "w" into the (empty) staging directory, which becomes the store
            dataset.to_zarr(run.path, mode="w", zarr_format=2, consolidated=True,
                            encoding=_chunks(dataset))
        target = run.target
        return cls(target, _lock(target, key))

    @classmethod
    def open(cls, path: str | Path, layout: StoreLayout, *, key: str) -> CampaignStore:
        """Open the store of this campaign for resuming; its coordinates and static variables
        must be the layout's (the cases are the same), else ParameterError naming ``key``."""
        import xarray as xr

        target = Path(path).expanduser().resolve()
        lock = _lock(target, key)
        try:
            try:
                ds = xr.open_zarr(target)
            except Exception as exc:  # damaged, or written by something else: not resumable
                what = f"{type(exc).__name__}: {exc}"
                raise ParameterError(key, f"cannot be read as a campaign store ({what}): pass "
                                     f"{_flag(key)} to replace it", str(path)) from None
            with ds:
                expected = _dataset(layout)
                for name in [*layout.coords, *layout.static, *(v.name for v in layout.variables)]:
                    if name not in ds.variables:
                        raise ParameterError(key, f"lacks the variable '{name}' of this campaign "
                                             f"(made by another version?): pass {_flag(key)}",
                                             str(path))
                for name in [*layout.coords, *layout.static]:
                    if not np.array_equal(ds[name].values, expected[name].values):
                        raise ParameterError(key, f"holds other cases ('{name}' differs) for the "
                                             "same spec (made by another version?): pass "
                                             f"{_flag(key)}", str(path))
        except BaseException:
            if lock is not None:
                os.close(lock)
            raise
        return cls(target, lock)

    def _array(self, name: str):
        if name not in self._arrays:
            self._arrays[name] = self._group[name]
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
        refreshed."""
        import zarr

        sessions = json.loads(self._group.attrs.get("sessions", "[]"))
        index = len(sessions)
        sessions.append({"session": index, **info})
        with critical_section():
            for stray in self.path.glob(".*.partial"):  # a write cut by a killed process
                with suppress(OSError):
                    stray.unlink()
            self._group.attrs["sessions"] = json.dumps(sessions)
            zarr.consolidate_metadata(str(self.path), zarr_format=2)
        return index

    def write(self, rows: Sequence[Row]) -> None:
        """Write the rows into their cases' places, ``status`` last (module docstring)."""
        if not rows:
            return
        order = sorted(rows, key=lambda r: r.index)
        index = np.array([r.index for r in order])
        names = sorted({n for r in order for n in r.values} - {"status"}) + ["status"]
        with critical_section():
            for name in names:
                have = [i for i, r in enumerate(order) if name in r.values]
                arr = self._array(name)
                values = [order[i].values[name] for i in have]
                data = (np.array(values, dtype=object) if arr.dtype.kind in "OTU"
                        else np.asarray(values, dtype=arr.dtype))
                sel = (index[have],) + (slice(None),) * (arr.ndim - 1)
                arr.oindex[sel] = data

    def close(self) -> None:
        """Release the store's lock."""
        if self._lock is not None:
            os.close(self._lock)
            self._lock = None

    def __enter__(self) -> CampaignStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
