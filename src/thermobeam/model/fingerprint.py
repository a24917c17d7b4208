"""Content keys of design caches: what a cached design object depends on, hashed.

A cache of designs (controller kernels, observers, whole loops) must key on the *content* a
design depends on, never on ``id()`` of an object (reused after the object is freed) or on
part of the inputs (two systems with the same gain K but a different f22 have different
kernels).  :func:`design_key` hashes the system's content,
:meth:`thermobeam.model.system.MixedSystem.fingerprint`, with every design parameter given to it::

    design_key(plant.system, K=K, nx=kernel_nx, method=kernel_method)

Parameters are encoded canonically, so that equal values give equal keys whatever their
container: every real number (int or float, alone or in a list, tuple or array) as float64,
complex numbers with a non-zero imaginary part as complex128, with the array's shape;
strings as UTF-8; None and bools as tags; sequences of mixed content element by element.
Anything else is refused (a ``repr`` could hold an address or drop digits).
"""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np

from thermobeam._core.validation import instance
from thermobeam.errors import ParameterError
from thermobeam.model.system import MixedSystem


def design_key(system: MixedSystem, **parameters: Any) -> str:
    """SHA-256 (hex) of ``system.fingerprint()`` and ``parameters`` (by name, in sorted order).

    Pass every parameter the cached object depends on (for the controller kernels: K, the
    kernel grid and the method; for an observer built on a plant's grid: L_z, the L_x and L_d
    poles, the observer kernel grid and the plant grid's kind and N).

    Parameters
    ----------
    system : MixedSystem
        The system whose content (:meth:`~thermobeam.model.system.MixedSystem.fingerprint`)
        the key includes.
    **parameters
        The design parameters, by name: numbers, arrays, strings, None, bools and sequences of
        them (encoded canonically, module docstring).

    Returns
    -------
    str
        The key, 64 hexadecimal digits.

    Raises
    ------
    ParameterError
        If a parameter value is of another kind (named by its keyword).
    """
    instance("system", system, MixedSystem, "a MixedSystem")
    h = hashlib.sha256(b"thermobeam.design_key/1")
    h.update(system.fingerprint().encode())
    for name in sorted(parameters):
        h.update(b"\0" + name.encode() + b"=")
        _encode(h, name, parameters[name])
    return h.hexdigest()


def _encode(h, key: str, value: Any) -> None:
    if value is None:
        h.update(b"N")
    elif isinstance(value, (bool, np.bool_)):
        h.update(b"T" if value else b"F")
    elif isinstance(value, str):  # str Enums (GridKind) by their value
        b = value.encode()
        h.update(b"S%d:" % len(b) + b)
    else:
        a = _numeric(value)
        if a is not None:
            h.update(f"A{a.dtype.kind}{a.shape}".encode())
            h.update(a.tobytes())
        elif isinstance(value, (list, tuple)):
            h.update(b"L%d" % len(value))
            for item in value:
                _encode(h, key, item)
        else:
            raise ParameterError(key, "cannot be part of a design key (numbers, arrays, "
                                 "strings, None, bools and sequences of them only)",
                                 type(value).__name__)


def _numeric(value: Any) -> np.ndarray | None:
    """``value`` as a canonical little-endian float64 (or complex128) array, or None when it is
    not a plain numeric array."""
    try:
        a = np.asarray(value)
    except ValueError:  # ragged
        return None
    if a.dtype.kind == "c" and not np.any(a.imag):
        a = a.real
    if a.dtype.kind in "iuf":
        return (a.astype(float) + 0.0).astype("<f8")  # + 0.0: -0.0 and 0.0 are one value
    if a.dtype.kind == "c":
        return (a.astype(complex) + 0.0).astype("<c16")
    return None
