"""The JSON form of thermobeam's typed records (``summary.json``, the netCDF attributes).

Every record of a run (:class:`~thermobeam.runs.metrics.RunMetrics`,
:class:`~thermobeam.runs.results.RunSummary`, :class:`~thermobeam.runs.run.DesignRecord`, the
study's rows, the reproduce summary) is a frozen dataclass deriving from :class:`Record`; its
``to_dict()`` is :func:`jsonable` of it, the one path from a record to JSON: dataclasses by field
name (nested records nested), numpy arrays as lists, numpy scalars as Python numbers, complex
numbers (complex poles given from Python) as ``{"real": ..., "imag": ...}``.
"""

from __future__ import annotations

import math
from dataclasses import fields, is_dataclass
from typing import Any

import numpy as np


def jsonable(obj: Any) -> Any:
    """``obj`` as plain JSON data (dicts, lists, numbers, strings, None).

    Parameters
    ----------
    obj : Any
        A :class:`Record` (its ``to_dict()``), another dataclass instance (field by
        field), dict (keys as strings), list, tuple, numpy
        array or scalar, complex number, callable (by its ``__name__``) or plain value; nested
        values are converted alike.

    Returns
    -------
    Any
        The JSON data: complex numbers as ``{"real": ..., "imag": ...}``, NaN and inf as None.
    """
    if isinstance(obj, Record):  # its own JSON form, wherever it is nested
        return obj.to_dict()
    if is_dataclass(obj) and not isinstance(obj, type):
        return _by_field(obj)
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist()) if np.iscomplexobj(obj) else obj.tolist()
    if isinstance(obj, (np.floating, np.integer, np.bool_, np.complexfloating)):
        obj = obj.item()
    if isinstance(obj, complex):  # JSON has no complex numbers
        return {"real": jsonable(obj.real), "imag": jsonable(obj.imag)}
    if isinstance(obj, float) and not math.isfinite(obj):  # JSON has no NaN or inf
        return None
    if callable(obj):
        return getattr(obj, "__name__", repr(obj))
    return obj


def _by_field(obj: Any) -> dict[str, Any]:
    # Field by field (not dataclasses.asdict): asdict deep-copies every value first.
    return {f.name: jsonable(getattr(obj, f.name)) for f in fields(obj)}


class Record:
    """Mixin of the typed records: ``to_dict()``, their JSON form, which :func:`jsonable`
    uses wherever the record is nested.  ``OPTIONAL_PARTS`` names the fields left out of it
    when None (parts a record of that kind may not have)."""

    OPTIONAL_PARTS: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """The record as plain JSON data, field by field, nested like the record
        (:func:`jsonable`), without its absent optional parts."""
        d = _by_field(self)
        for key in self.OPTIONAL_PARTS:
            if d[key] is None:
                del d[key]
        return d
