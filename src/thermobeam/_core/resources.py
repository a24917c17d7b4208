"""Memory guards: estimate what a computation allocates, and refuse it *before* allocating.

Every builder of a large array (the dense plant operator, a closed-loop operator, a propagator,
the trajectory buffer, the physical reconstruction) computes an estimate of its peak memory with
one of the ``*_bytes`` functions below and calls :func:`require_memory` first, which raises a
:class:`~thermobeam.errors.ResourceError` naming what was asked for, the estimate, the limit and
the parameter to reduce, e.g.::

    the dense state-feedback loop (60003 states: operator, law, radau propagator) needs about
    418 GiB, more than the 17.6 GiB available (MemAvailable); reduce 'nx'

The estimates count the arrays the code really allocates (float64 = 8 bytes, complex128 = 16)
at the peak of each builder, temporaries included; they are checked against ``tracemalloc``
peaks in ``tests/test_resources.py`` (within a factor of 2).

The limit (:func:`available_memory_bytes`) is the smallest of

* ``MemAvailable`` of ``/proc/meminfo`` (what the kernel can hand out without swapping),
* the room left under every cgroup memory limit on the path of this process (cgroup v2
  ``memory.max - memory.current``, v1 ``memory.limit_in_bytes - memory.usage_in_bytes``),

or, when none of them can be read, :data:`FALLBACK_BYTES` (4 GiB).  The environment variable
``THERMOBEAM_MEMORY_LIMIT`` (bytes, or a number with a suffix K, M, G, T: binary multiples,
``"2G"`` = 2 GiB) replaces all of them.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

from thermobeam._core.loop import Loop
from thermobeam.errors import ParameterError, ResourceError

#: Environment variable that sets the memory limit (bytes or "2G", "512M", ...).
ENV_VAR = "THERMOBEAM_MEMORY_LIMIT"
#: Limit used when neither /proc/meminfo nor a cgroup limit can be read.
FALLBACK_BYTES = 4 * 2**30
_F8 = 8  # bytes of a float64
_C16 = 16  # bytes of a complex128
_SUFFIX = {"": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}
# A cgroup v1 "no limit" is a page-rounded 2^63 - 1; anything this large is no limit.
_UNLIMITED = 2**60


def parse_bytes(key: str, text: str) -> int:
    """``"123"``, ``"2G"``, ``"1.5GiB"``, ``"512 MB"`` -> bytes (binary multiples)."""
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([KMGT]?)(?:I?B)?\s*",
                     str(text), flags=re.IGNORECASE)
    if m is None:
        raise ParameterError(key, "must be a number of bytes, optionally with a suffix K, M, G "
                             "or T (e.g. 2G)", text)
    value = float(m.group(1)) * _SUFFIX[m.group(2).upper()]
    if not (math.isfinite(value) and value >= 1):
        raise ParameterError(key, "must be a finite number of at least one byte", text)
    return int(value)


def format_bytes(n: float) -> str:
    """Human units (binary): ``1536 -> '1.5 KiB'``."""
    n = float(n)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if abs(n) < 1024 or unit == "TiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.3g} {unit}"
        n /= 1024
    raise AssertionError("unreachable")


def _read_int(path: Path) -> int | None:
    try:
        text = path.read_text().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None  # "max" (cgroup v2: no limit) -> None


def _meminfo_available() -> int | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024  # kB
    except (OSError, ValueError, IndexError):
        return None
    return None


def _cgroup_dirs() -> list[tuple[Path, str, str]]:
    """(directory, limit file, usage file) of every cgroup level above this process."""
    root = Path("/sys/fs/cgroup")
    out = []
    try:
        lines = Path("/proc/self/cgroup").read_text().splitlines()
    except OSError:
        lines = []
    for line in lines:
        parts = line.split(":", 2)
        if len(parts) != 3:
            continue
        hid, controllers, rel = parts
        if hid == "0" and controllers == "":
            base, files = root, ("memory.max", "memory.current")  # v2 (unified)
        elif "memory" in controllers.split(","):
            base, files = root / "memory", ("memory.limit_in_bytes", "memory.usage_in_bytes")
        else:
            continue
        d = base / rel.lstrip("/")
        while True:
            out.append((d, *files))
            if d == base or base not in d.parents:
                break
            d = d.parent
    return out


def _cgroup_available() -> int | None:
    rooms = []
    for d, limit_file, usage_file in _cgroup_dirs():
        limit = _read_int(d / limit_file)
        if limit is None or limit >= _UNLIMITED:
            continue
        usage = _read_int(d / usage_file) or 0
        rooms.append(max(limit - usage, 0))
    return min(rooms) if rooms else None


def memory_limit() -> tuple[int, str]:
    """``(bytes, source)``: the memory a computation may allocate and where that number is from
    (``THERMOBEAM_MEMORY_LIMIT``, ``MemAvailable``, ``cgroup`` or ``fallback``)."""
    env = os.environ.get(ENV_VAR)
    if env is not None and env.strip():
        return parse_bytes(ENV_VAR, env), ENV_VAR
    found = [(v, s) for v, s in ((_meminfo_available(), "MemAvailable"),
                                 (_cgroup_available(), "cgroup limit")) if v is not None]
    if not found:
        return FALLBACK_BYTES, "fallback: neither /proc/meminfo nor a cgroup limit readable"
    return min(found)


def available_memory_bytes() -> int:
    """The memory a computation may allocate (module docstring: MemAvailable, cgroup limits,
    ``THERMOBEAM_MEMORY_LIMIT``, fallback)."""
    return memory_limit()[0]


def require_memory(what: str, nbytes: float, key: str = "nx") -> None:
    """Raise :class:`ResourceError` if ``nbytes`` (the estimate for ``what``) exceeds the
    available memory; ``key`` is the parameter whose reduction shrinks the request.

    The error carries ``estimate``, ``limit`` and ``key`` as attributes."""
    limit, source = memory_limit()
    if nbytes > limit:
        exc = ResourceError(f"{what} needs about {format_bytes(nbytes)}, more than the "
                            f"{format_bytes(limit)} available ({source}); reduce '{key}'")
        exc.estimate, exc.limit, exc.key = float(nbytes), limit, key
        raise exc


# --- estimates (bytes at the peak of each builder) ----------------------------------------------
def layout_size(N: int, n: int, m: int) -> int:
    """Size of the semi-discrete state (semidiscrete.StateLayout)."""
    return 3 * N + n + m


def dense_plant_bytes(N: int, n: int, m: int) -> float:
    """Dense assembly of SemiDiscretePlant (Chebyshev): the identity and A (S^2 each), the
    field maps E_xi, E_eta, E_u, R_xi, R_eta ((N+1) x S each) with the temporaries of the sum of
    the right-hand sides (three more), and the Volterra matrices of grid.volterra (meshgrid
    X, Y, the kernel values and Q * F: 4 (N+1)^2)."""
    S, n1 = layout_size(N, n, m), N + 1
    return _F8 * (2.0 * S * S + 8.0 * n1 * S + 4.0 * n1 * n1)


def dense_from_sparse_bytes(size: int, n_nodes: int) -> float:
    """SparseOperator.toarray (the first access of an upwind ``plant.A``): the result (S^2) and,
    per cumulative-trapezoid block, the dense integrand, the trapezoid's two temporaries and
    output, and the scattered product (about 7 (N+1) x S at the peak)."""
    return _F8 * (float(size) * size + 7.0 * n_nodes * size)


def dense_field_map_bytes(N: int, size: int, *, volterra: bool) -> float:
    """One dense (N+1) x S field map of a sparse plant: E_* (the array itself) or R_* (the
    local rows plus per block the integrand, trapezoid temporaries and the product: 6x)."""
    return _F8 * (6.0 if volterra else 1.0) * (N + 1) * size


def sparse_plant_bytes(N: int, n: int, m: int, rank: int = 12) -> float:
    """Sparse upwind assembly: CSR matrices of O(N) entries (about 600 bytes per state at the
    peak of the assembly, measured; 800 counted) and the kernel factors and cross
    approximation rows/columns (a few dozen vectors of N + 1 per rank)."""
    S, n1 = layout_size(N, n, m), N + 1
    return 800.0 * S + _F8 * (8.0 * rank + 64.0) * n1


def grid_volterra_bytes(N: int) -> float:
    """grid.volterra / volterra_lower / split_integral on a grid of N + 1 nodes: meshgrid X, Y,
    kernel values, the result (and a mask for volterra_lower): 5 (N+1)^2."""
    return _F8 * 5.0 * (N + 1) ** 2


def radau_propagator_bytes(size: int) -> float:
    """simulate.radau_propagator at its peak, the complex solve: the balanced A h, the
    identity, the accumulated real part, the complex identity, the shifted complex matrix and
    the solution (2 real + ... = about 9 real n^2 measured; 10 counted)."""
    return _F8 * 10.0 * size * size


def expm_propagator_bytes(size: int) -> float:
    """simulate.expm_propagator: A h, the balanced copy and scipy's Pade-13 work arrays
    (about 8 n^2) and the back-scaled result: ~11 n^2 float64."""
    return _F8 * 11.0 * size * size


def trajectory_bytes(n_out: int, size: int) -> float:
    """The stored states of propagate: n_out x size float64."""
    return _F8 * float(n_out) * size


def reconstruction_maps_bytes(N: int, size: int) -> float:
    """physics.Reconstruction's dense maps (Chebyshev): ten (N+1) x S maps, the energy matrix
    (S^2, three while it is symmetrised) and the cosh/sinh Volterra matrices with their
    meshgrids (8 (N+1)^2)."""
    n1 = N + 1
    return _F8 * (10.0 * n1 * size + 3.0 * float(size) * size + 8.0 * n1 * n1)


def reconstruction_series_bytes(N: int, n_out: int, *, dense: bool) -> float:
    """physics.Reconstruction.series over n_out states: the series and their temporaries,
    about 12 arrays of n_out x (N+1) with dense maps (measured 10), 24 field-wise on a sparse
    plant (the nodal fields and cumulative-trapezoid temporaries of each quantity; measured
    21)."""
    return _F8 * (12.0 if dense else 24.0) * float(n_out) * (N + 1)


def state_feedback_law_bytes(N: int, kind: str = "upwind") -> float:
    """control.direct_state_feedback on a plant of N + 1 nodes (measured with tracemalloc):
    about 205 (N+1)^2 float64 on upwind (the kernels k, l, p evaluated on the square and
    their quadrature matrices, the transformation rows T and the dense field maps); on
    Chebyshev also the three mapped Gauss–Legendre rules of grid.volterra_lower /
    split_integral, whose interpolation tensors are (N+1) x nq x (N+1) each, with the
    temporaries of their construction: a first design's traced peak grows like 3 (N+1)^3
    (tests/test_resources.py)."""
    n1 = float(N + 1)
    return _F8 * (230.0 * n1 * n1 + (3.0 * n1**3 if kind == "chebyshev" else 0.0))


def closed_loop_bytes(N: int, n: int, m: int, loop: str, method: str,
                      kind: str = "upwind") -> float:
    """The dense design and propagator of a closed loop (runs.design_loop, the rightmost
    eigenvalue and the propagator), summed over its phases.

    The dense plant (assembled, or formed from the sparse upwind form with its five dense
    maps), the law (:func:`state_feedback_law_bytes`), A + B F and B F (2 S^2) and the larger
    of the propagator of the loop (size S, or 2 S for output feedback) and the dense
    eigenvalue solve (4 S^2).  Output feedback adds the observer (its extended identity and
    matrices, ~4 S^2 and 6 (N+1) S), the error-coordinate operator (4 S^2) and the
    temporaries of its assembly and copy check (5 S^2)."""
    S = layout_size(N, n, m)
    n1 = N + 1
    size = S if loop == Loop.STATE_FEEDBACK else 2 * S
    prop = radau_propagator_bytes(size) if method == "radau" else expm_propagator_bytes(size)
    if kind == "chebyshev":
        plant = dense_plant_bytes(N, n, m)
    else:
        plant = dense_from_sparse_bytes(S, n1) + _F8 * 5.0 * n1 * S
    total = plant + state_feedback_law_bytes(N, kind) + _F8 * 2.0 * S * S
    total += max(prop, _F8 * 4.0 * S * S)
    if loop == Loop.OUTPUT_FEEDBACK:
        total += _F8 * (13.0 * float(S) * S + 6.0 * n1 * S)
    return total
