"""Input validation: the one place for the checks every public entry point applies to what a
user gives it.

Each helper takes the *key the user wrote* (``"[blade] E"``, ``"[initial] X0"``, ``"--t-final"``,
``"poles"``) and raises :class:`~thermobeam.errors.ParameterError` naming that key and the
violated condition, with at most a short excerpt of the value.  Nothing here computes anything
of the model: the helpers only refuse values of the wrong kind (a string for a number, a bool
for an integer, a complex number, NaN or inf, a value out of range) before any work starts.
"""

from __future__ import annotations

import argparse
import numbers
from collections.abc import Callable, Iterable, Sequence
from enum import StrEnum
from typing import Any

import numpy as np

from thermobeam.errors import ParameterError

#: Largest magnitude of a coefficient of the model (and, for one that must be positive, the
#: inverse of its smallest value).  The model is dimensionless in the blade's time and length
#: scales, so a coefficient beyond it sets a scale 1e8 times away from the blade's: outside
#: the continuum model, and beyond what a grid and the exponentials of double precision
#: resolve (kappa = 1e300 overflowed in the heat kernels, q1 = 1e300 gave an infinite
#: operator, eps1 = 1e-300 ran into a degenerate grid).
COEFFICIENT_MAX = 1e8


def _in_range(key: str, v: float, positive: bool, value: Any) -> None:
    """Refuse a coefficient outside [-COEFFICIENT_MAX, COEFFICIENT_MAX] (a positive one also
    below 1/COEFFICIENT_MAX)."""
    if abs(v) > COEFFICIENT_MAX:
        raise ParameterError(key, f"must have magnitude <= {COEFFICIENT_MAX:.0e} (the model is "
                             "dimensionless in the blade's scales; a larger coefficient is "
                             "outside what its grids and double precision resolve)", value)
    if positive and v < 1.0 / COEFFICIENT_MAX:
        raise ParameterError(key, f"must be >= {1.0 / COEFFICIENT_MAX:.0e} (the model is "
                             "dimensionless in the blade's scales; a smaller coefficient is "
                             "outside what its grids and double precision resolve)", value)


def real(key: str, value: Any, *, positive: bool = False, nonnegative: bool = False,
         nonzero: bool = False, finite: bool = True, coefficient: bool = False) -> float:
    """A real number (int or float, not bool, str or complex), finite unless told otherwise;
    a model ``coefficient`` also within :data:`COEFFICIENT_MAX`."""
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise ParameterError(key, "must be a real number", value)
    if isinstance(value, numbers.Complex) and not isinstance(value, numbers.Real):
        raise ParameterError(key, "must be real, not complex", value)
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
        if np.iscomplexobj(value):
            raise ParameterError(key, "must be real, not complex", value)
    if not isinstance(value, numbers.Real):
        raise ParameterError(key, "must be a real number", value)
    v = float(value)
    if finite and not np.isfinite(v):
        raise ParameterError(key, "must be finite", value)
    if np.isnan(v):
        raise ParameterError(key, "must be a number (not NaN)", value)
    if positive and not v > 0:
        raise ParameterError(key, "must be > 0", value)
    if nonnegative and not v >= 0:
        raise ParameterError(key, "must be >= 0", value)
    if nonzero and v == 0:
        raise ParameterError(key, "must be non-zero", value)
    if coefficient:
        _in_range(key, v, positive, value)
    return v


def integer(key: str, value: Any, *, minimum: int | None = None,
            maximum: int | None = None) -> int:
    """An integer (a float with an integral value is accepted; bool is not)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ParameterError(key, "must be an integer", value)
    if isinstance(value, numbers.Integral):
        v = int(value)
    else:
        f = float(value)
        if not (np.isfinite(f) and f == int(f)):
            raise ParameterError(key, "must be an integer", value)
        v = int(f)
    if minimum is not None and v < minimum:
        raise ParameterError(key, f"must be >= {minimum}", value)
    if maximum is not None and v > maximum:
        raise ParameterError(key, f"must be <= {maximum}", value)
    return v


def one_of(key: str, value: Any, allowed: Iterable[Any]) -> Any:
    """``value`` if it is one of ``allowed`` (compared by equality, type included; a member of a
    string enumeration, such as :class:`~thermobeam._core.loop.Loop`, as its string)."""
    allowed = tuple(allowed)
    if isinstance(value, StrEnum):
        value = value.value
    for a in allowed:
        if type(value) is type(a) and value == a:
            return value
    raise ParameterError(key, f"must be one of {list(allowed)}", value)


def boolean(key: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ParameterError(key, "must be true or false", value)
    return bool(value)


def real_array(key: str, value: Any, shape: Sequence[int] | None = None, *,
               ndim: int | None = None, coefficient: bool = False) -> np.ndarray:
    """A finite real array (nested lists or an ndarray), of ``shape`` if given; the entries of a
    model ``coefficient`` also within :data:`COEFFICIENT_MAX`.

    A vector given for a (1, k) or (k, 1) shape is reshaped; anything else of the wrong shape,
    any string, bool, complex or non-finite entry is refused.
    """
    if isinstance(value, (str, bytes)):
        raise ParameterError(key, "must be a real array, not a string", value)
    try:
        a = np.array(value)
    except (TypeError, ValueError):
        raise ParameterError(key, "must be a real array (ragged or not numeric)", value) from None
    if a.dtype == object:
        raise ParameterError(key, "must be a real array (ragged or not numeric)", value)
    if np.iscomplexobj(a):
        raise ParameterError(key, "must be real, not complex", value)
    if a.dtype.kind not in "iuf":
        raise ParameterError(key, "must be a real array of numbers", value)
    a = a.astype(float)
    if not np.all(np.isfinite(a)):
        raise ParameterError(key, "must be finite (contains NaN or inf)", value)
    if shape is not None:
        shape = tuple(shape)
        if a.shape != shape and a.size == int(np.prod(shape)) and len(shape) == 2 \
                and 1 in shape and a.ndim <= 1:
            a = a.reshape(shape)
        if a.shape != shape:
            raise ParameterError(key, f"must have shape {shape}, has shape {a.shape}", value)
    if ndim is not None and a.ndim != ndim:
        raise ParameterError(key, f"must be {ndim}-dimensional, is {a.ndim}-dimensional", value)
    if coefficient and a.size:
        _in_range(key, float(np.abs(a).max()), False, value)
    return a


def vector(key: str, value: Any, size: int) -> np.ndarray:
    """``size`` finite real numbers as a 1-D array: a list or array of that many entries (any
    shape, flattened), or a number when ``size`` is 1."""
    a = np.atleast_1d(real_array(key, value)).ravel()
    if a.size != size:
        raise ParameterError(key, f"must have {size} entries, has {a.size}", value)
    return a


def instance(key: str, value: Any, cls: type | tuple[type, ...], what: str) -> Any:
    """``value`` if it is an instance of ``cls``; else the error "``key`` must be ``what``",
    naming the type given (``what``: e.g. ``"a MixedSystem"``)."""
    if not isinstance(value, cls):
        raise ParameterError(key, f"must be {what}", type(value).__name__)
    return value


def poles(key: str, value: Any, count: int) -> np.ndarray:
    """``count`` desired closed-loop poles: finite, distinct, real or in complex-conjugate pairs.

    Distinct because with a single input (the paper's B is one column), or by duality a single
    output (C and q are one row), pole placement cannot assign a repeated pole; pairs because
    the gain must be real.
    """
    if isinstance(value, (str, bytes)):
        raise ParameterError(key, "must be a list of poles (numbers)", value)
    try:
        p = np.atleast_1d(np.array(value))
    except (TypeError, ValueError):  # ragged nesting
        raise ParameterError(key, "must be a list of poles (numbers)", value) from None
    if p.dtype.kind not in "iufc" or p.ndim != 1:
        raise ParameterError(key, "must be a flat list of poles (numbers)", value)
    p = p.astype(complex)
    if p.size == 0:
        raise ParameterError(key, "must not be empty", value)
    if p.size != count:
        raise ParameterError(key, f"must have {count} entries (one per state), has {p.size}",
                             value)
    if not np.all(np.isfinite(p)):
        raise ParameterError(key, "must be finite (contains NaN or inf)", value)
    scale = max(1.0, float(np.abs(p).max()))
    for i in range(p.size):
        for j in range(i + 1, p.size):
            if abs(p[i] - p[j]) <= 1e-9 * scale:
                raise ParameterError(key, "must be distinct (with a single input, or a single "
                                     "output for an observer, a repeated pole cannot be "
                                     "placed)", value)
    cplx = p[np.abs(p.imag) > 1e-12 * scale]
    for z in cplx:
        if not np.any(np.abs(cplx - np.conj(z)) <= 1e-9 * scale):
            raise ParameterError(key, f"complex pole {z} has no conjugate partner (the gain "
                                 "must be real)", value)
    return p if cplx.size else p.real.copy()


# --- the same checks as argparse types (the command lines' flags) -------------------------------

def number_type(*, positive: bool = False, nonnegative: bool = False) -> Callable[[str], float]:
    """An argparse type: a finite real number (> 0 or >= 0 if asked), refused with the
    condition of :func:`real`."""
    def parse(text: str) -> float:
        try:
            return real("value", float(text), positive=positive, nonnegative=nonnegative)
        except ValueError as exc:  # float() or the check (ParameterError is a ValueError)
            condition = getattr(exc, "condition", "must be a number")
            raise argparse.ArgumentTypeError(f"{condition} (got {text!r})") from None
    return parse


def count_type(minimum: int) -> Callable[[str], int]:
    """An argparse type: an integer >= ``minimum``, refused with the condition of
    :func:`integer`."""
    def parse(text: str) -> int:
        try:
            return integer("value", int(text), minimum=minimum)
        except ValueError as exc:
            condition = getattr(exc, "condition", "must be an integer")
            raise argparse.ArgumentTypeError(f"{condition} (got {text!r})") from None
    return parse
