"""The general class of mixed hyperbolic–parabolic–ODE systems, eqs. (gsz)–(gxd) of the paper.

.. math::

    \\dot z &= c_0 z + c_z \\xi(1) + U                                         && (gsz)\\\\
    \\varepsilon_1 \\eta_t &= -\\eta_x + c_1 \\xi + D_1 X + \\int_0^x f_{12}\\xi
        + g_1 \\xi(0) + \\int_0^x f_{11} \\eta + \\mu_1 u + \\int_0^x f_{13} u + G_1 d   && (gseta)\\\\
    \\varepsilon_2 \\xi_t &= \\xi_x + c_2 \\eta + D_2 X + \\int_0^x f_{22}\\xi
        + g_2 \\xi(0) + \\int_0^x f_{21} \\eta + \\mu_2 u + \\int_0^x f_{23} u + G_2 d   && (gsxi)\\\\
    \\xi(1) &= -q_1 \\eta(1) + q_0 z,\\qquad \\eta(0) = \\xi(0) + C X             && (gsxib, gsetab)\\\\
    \\dot X &= A X + B \\xi(0),\\qquad u_t = \\kappa_0 u_{xx}                     && (gsx, gxu)\\\\
    u(0) &= q d + \\acute p_2 X,\\quad u(1) = 0,\\qquad \\dot d = A_d d           && (gxub, gxd)

Names follow the paper except where it reuses a symbol: the scalar ``c_1`` of (gsz) is ``cz``
(the function c_1(x) keeps the name ``c1``), and acute p_2 is ``p2``.  Index convention of the
f_ij: row 1 is the eta-equation, row 2 the xi-equation; column 1 multiplies eta, 2 xi, 3 u.

Shapes (the paper's row/column conventions): X in R^n, d in R^m; ``A`` (n, n), ``B`` (n, 1),
``C`` and ``p2`` (1, n), each ``D_i(x)`` (1, n), ``Ad`` (m, m), ``q`` and each ``G_i(x)`` (1, m).

Coefficient functions may be given as callables (vectorised in x, or in (x, y) for the f_ij) or
as constants; one left out is zero.  The constructor checks structure only; each design step
checks the assumption it needs (:meth:`MixedSystem.require_controllable`, ...).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from .errors import ParameterError

ScalarFn = Callable[[np.ndarray], np.ndarray]
KernelFn = Callable[[np.ndarray, np.ndarray], np.ndarray]

SCALAR_FUNCTIONS = ("c1", "c2", "g1", "g2", "mu1", "mu2")
ROW_FUNCTIONS = {"D1": "n", "D2": "n", "G1": "m", "G2": "m"}
KERNEL_FUNCTIONS = ("f11", "f12", "f13", "f21", "f22", "f23")

_PROBE_X = np.linspace(0.0, 1.0, 17)


def _finite_scalar(name: str, value: Any, *, positive: bool = False, nonzero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(name, "must be a real number", value) from None
    if not np.isfinite(v):
        raise ParameterError(name, "must be finite", value)
    if positive and not v > 0:
        raise ParameterError(name, "must be > 0", value)
    if nonzero and v == 0:
        raise ParameterError(name, "must be non-zero", value)
    return v


def _matrix(name: str, value: Any, shape: tuple[int, int]) -> np.ndarray:
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(name, f"must be a real array of shape {shape}", value) from None
    if a.ndim <= 1 and a.size == shape[0] * shape[1] and (shape[0] == 1 or shape[1] == 1):
        a = a.reshape(shape)
    if a.shape != shape:
        raise ParameterError(name, f"must have shape {shape}, has shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ParameterError(name, "must be finite (contains NaN or inf)")
    return a


class _Scalar:
    """A scalar coefficient function of x, vectorised, from a callable or a constant."""

    def __init__(self, name: str, f: Any):
        self.name = name
        self.constant = None if callable(f) else _finite_scalar(name, f)
        self._f = f

    def __call__(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if self.constant is not None:
            return np.full(x.shape, self.constant)
        return np.broadcast_to(np.asarray(self._f(x), dtype=float), x.shape).copy()

    def __repr__(self) -> str:
        return f"{self.name}={self.constant if self.constant is not None else self._f!r}"


class _Row:
    """A row-vector coefficient function x -> (..., k), from a callable or a constant."""

    def __init__(self, name: str, f: Any, k: int):
        self.name = name
        self.k = k
        self.constant = None if callable(f) else _matrix(name, f, (1, k))[0]
        self._f = f

    def __call__(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if self.constant is not None:
            return np.broadcast_to(self.constant, x.shape + (self.k,)).copy()
        out = np.asarray(self._f(x), dtype=float)
        target = x.shape + (self.k,)
        if self.k == 1 and out.shape == x.shape:
            out = out[..., None]
        try:
            out = np.broadcast_to(out, target)
        except ValueError:
            raise ParameterError(
                self.name,
                f"callable must return shape x.shape + ({self.k},) = {target}, returned {out.shape}",
            ) from None
        return np.array(out)


class _Kernel:
    """A coefficient kernel (x, y) -> scalar, vectorised, from a callable or a constant."""

    def __init__(self, name: str, f: Any):
        self.name = name
        self.constant = None if callable(f) else _finite_scalar(name, f)
        self._f = f

    def __call__(self, x, y) -> np.ndarray:
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        if self.constant is not None:
            return np.full(x.shape, self.constant)
        return np.broadcast_to(np.asarray(self._f(x, y), dtype=float), x.shape).copy()


@dataclass
class MixedSystem:
    """A member of the class (gsz)–(gxd); see the module docstring for the equations.

    Parameters are the paper's names (``cz`` is the scalar c_1 of (gsz), ``p2`` is acute p_2).
    """

    eps1: float
    eps2: float
    kappa0: float
    q0: float
    q1: float
    A: Any
    B: Any
    C: Any
    p2: Any
    q: Any
    Ad: Any
    c0: float = 0.0
    cz: float = 0.0
    c1: Any = 0.0
    c2: Any = 0.0
    g1: Any = 0.0
    g2: Any = 0.0
    mu1: Any = 0.0
    mu2: Any = 0.0
    D1: Any = None
    D2: Any = None
    G1: Any = None
    G2: Any = None
    f11: Any = 0.0
    f12: Any = 0.0
    f13: Any = 0.0
    f21: Any = 0.0
    f22: Any = 0.0
    f23: Any = 0.0
    name: str = "mixed system"
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.eps1 = _finite_scalar("eps1", self.eps1, positive=True)
        self.eps2 = _finite_scalar("eps2", self.eps2, positive=True)
        self.kappa0 = _finite_scalar("kappa0", self.kappa0, positive=True)
        self.q0 = _finite_scalar("q0", self.q0)
        self.q1 = _finite_scalar("q1", self.q1, nonzero=True)
        self.c0 = _finite_scalar("c0", self.c0)
        self.cz = _finite_scalar("cz", self.cz)
        A = np.atleast_2d(np.array(self.A, dtype=float)) if _is_numeric(self.A) else None
        if A is None or A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] < 1:
            raise ParameterError("A", "must be a square (n, n) real matrix with n >= 1", self.A)
        n = A.shape[0]
        self.A = _matrix("A", A, (n, n))
        self.B = _matrix("B", self.B, (n, 1))
        self.C = _matrix("C", self.C, (1, n))
        self.p2 = _matrix("p2", self.p2, (1, n))
        Ad = np.atleast_2d(np.array(self.Ad, dtype=float)) if _is_numeric(self.Ad) else None
        if Ad is None or Ad.ndim != 2 or Ad.shape[0] != Ad.shape[1] or Ad.shape[0] < 1:
            raise ParameterError("Ad", "must be a square (m, m) real matrix with m >= 1", self.Ad)
        m = Ad.shape[0]
        self.Ad = _matrix("Ad", Ad, (m, m))
        self.q = _matrix("q", self.q, (1, m))
        for name in SCALAR_FUNCTIONS:
            setattr(self, name, _Scalar(name, getattr(self, name)))
        dims = {"n": n, "m": m}
        for name, dim in ROW_FUNCTIONS.items():
            value = getattr(self, name)
            setattr(self, name, _Row(name, np.zeros(dims[dim]) if value is None else value, dims[dim]))
        for name in KERNEL_FUNCTIONS:
            setattr(self, name, _Kernel(name, getattr(self, name)))
        self._probe()

    @property
    def n(self) -> int:
        """Dimension of X."""
        return self.A.shape[0]

    @property
    def m(self) -> int:
        """Dimension of d."""
        return self.Ad.shape[0]

    def _probe(self) -> None:
        """Evaluate every coefficient function on a probe grid: shape and finiteness."""
        x = _PROBE_X
        for name in SCALAR_FUNCTIONS:
            _check_values(name, getattr(self, name), (x,), x.shape)
        for name, dim in ROW_FUNCTIONS.items():
            _check_values(name, getattr(self, name), (x,), x.shape + ({"n": self.n, "m": self.m}[dim],))
        X, Y = np.meshgrid(x, x, indexing="ij")
        for name in KERNEL_FUNCTIONS:
            _check_values(name, getattr(self, name), (X, Y), X.shape)

    # --- assumptions needed by later design steps -------------------------------------------
    def require_controllable(self) -> None:
        """Assumption 2, first part: (A, B) controllable (needed by pole placement of K)."""
        _require_rank("(A, B)", "controllable", _ctrb(self.A, self.B), self.n)

    def require_observable(self) -> None:
        """Assumption 2, second part: (A, C) and (Ad, q) observable (needed by the observer)."""
        _require_rank("(A, C)", "observable", _ctrb(self.A.T, self.C.T), self.n)
        _require_rank("(Ad, q)", "observable", _ctrb(self.Ad.T, self.q.T), self.m)

    def require_assumption1(self, tol: float = 1e-9) -> None:
        """Assumption 1: Ad diagonalisable with all eigenvalues on the imaginary axis."""
        lam, V = np.linalg.eig(self.Ad)
        off = np.abs(lam.real) > tol * max(1.0, np.abs(lam).max())
        if np.any(off):
            raise ParameterError(
                "Ad", "Assumption 1 needs all eigenvalues on the imaginary axis; "
                f"eigenvalues {np.round(lam, 6).tolist()}")
        if np.linalg.cond(V) > 1e10:
            raise ParameterError("Ad", "Assumption 1 needs Ad diagonalisable (eigenvectors are "
                                 "numerically dependent)")

    def summary(self) -> dict[str, Any]:
        """Constant parameters as plain Python values (for printing and attributes)."""
        return {
            "eps1": self.eps1, "eps2": self.eps2, "kappa0": self.kappa0, "q0": self.q0,
            "q1": self.q1, "c0": self.c0, "cz": self.cz, "n": self.n, "m": self.m,
            "A": self.A.tolist(), "B": self.B.tolist(), "C": self.C.tolist(),
            "p2": self.p2.tolist(), "q": self.q.tolist(), "Ad": self.Ad.tolist(),
        }


def _is_numeric(v: Any) -> bool:
    try:
        np.array(v, dtype=float)
    except (TypeError, ValueError):
        return False
    return True


def _check_values(name: str, fn, args, shape) -> None:
    try:
        with np.errstate(all="ignore"):
            v = fn(*args)
    except ParameterError:
        raise
    except Exception as exc:  # a user callable failed: report which one
        raise ParameterError(name, f"evaluating the coefficient function failed: {exc}") from exc
    v = np.asarray(v)
    if v.shape != shape:
        raise ParameterError(name, f"must evaluate to shape {shape} on the probe grid, got {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ParameterError(name, "must be finite on [0, 1] (NaN or inf on the probe grid)")


def _ctrb(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    import control

    return np.asarray(control.ctrb(A, B))


def _require_rank(pair: str, prop: str, M: np.ndarray, n: int) -> None:
    s = np.linalg.svd(M, compute_uv=False)
    rank = int(np.sum(s > 1e-10 * max(1.0, s[0])))
    if rank < n:
        raise ParameterError(pair, f"must be {prop} (rank {rank} < {n})")
