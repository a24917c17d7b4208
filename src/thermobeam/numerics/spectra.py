"""Rightmost eigenvalues of semi-discrete operators, each with its residual.

The operators of this project are real, stiff and very non-normal: on the blade the heat block
reaches -1e13 while the eigenvalues that matter (growth rates, closed-loop decay) are O(1), and
the eigenvalue condition numbers of the Chebyshev closed loops reach ~1e10, so a dense
``np.linalg.eigvals`` is unreliable above nx ~ 200 there (docs/convergence.md).  This module
computes the ``count`` eigenvalues with the largest real part and, for every one of them, the
backward error of the computed pair (lambda, v)::

    residual = ||A v - lambda v|| / (||A||_1 ||v||)

(small means "an exact eigenvalue of a matrix within residual * ||A|| of A"; the forward
error is that times the eigenvalue's condition number).

Two methods (:func:`rightmost_eigenvalues`):

``dense+refined``
    ``np.linalg.eigvals`` (LAPACK geev) for a dense operator of at most ``dense_limit`` states,
    each reported eigenvalue then refined by inverse iteration at it until its Rayleigh
    quotient stalls (:func:`refine_eigenvalue`; two solves were not enough on the blade's
    closed loops).
``shift-invert``
    For a sparse operator (:class:`~thermobeam.numerics.operator.SparseOperator`, scipy.sparse) or
    a larger dense one: ARPACK (``scipy.sparse.linalg.eigs``) on ``(A - sigma I)^-1`` (one
    sparse or dense LU), which finds the eigenvalues nearest ``sigma``.  A first pass around
    ``sigma_0`` (default 0) locates the spectrum's right end; the final pass uses
    ``sigma = Re(lambda_max) + 0.5 + 0.1 |lambda_max|``, just right of it, so that the
    rightmost eigenvalues are the nearest; the distance of the first pass's rightmost
    eigenvalue to the second's set is reported (``info['cross_check']``; small when the first
    disc already reached the right end) and every
    result is refined by inverse iteration at itself (Rayleigh quotient).

    Limitation: a shift finds the eigenvalues in a disc around it.  An eigenvalue further
    right than those found but farther from sigma than all of them (a large imaginary part)
    is missed; ``info['radius']`` is the radius searched.  ``probes=k`` adds k passes with
    complex shifts ``sigma + 1.5 j r i`` (j = 1..k, r that radius) up the imaginary axis
    (the conjugates follow, A being real).  Measured on the blade: the upwind open loop has
    nothing right of its fourth eigenvalue beyond the first disc (dense eigvals agrees up to
    nx = 400), but the Chebyshev state-feedback loop at nx = 160 has -1.17 +- 245i second
    after -1.001, which only a sweep (``probes=30``) or the dense path finds.

On the blade's graded operators (rows from 1 to 1e13) shift-invert is the more accurate of the
two for the eigenvalues it finds: at upwind nx = 100 and 400 it gives the rightmost eigenvalue
7.22471223 and 7.22597819, equal to the open-loop growth rates fitted in docs/convergence.md to
all printed digits, where eigvals gives 7.22471221 and 7.22597801; on the Chebyshev state
feedback it gives -1.001033 at nx = 160 and -1.000963 at nx = 240, where eigvals moves
from -1.001571 to -0.999450.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from thermobeam._core.resources import require_memory
from thermobeam._core.validation import integer, real
from thermobeam.errors import ParameterError
from thermobeam.numerics.operator import SparseOperator

#: Largest dense operator handed to np.linalg.eigvals.
DENSE_LIMIT = 1500
#: Change of the Rayleigh quotient between two inverse-iteration solves that ends a
#: refinement (relative, at least 1 in scale): above the rounding floor of the blade's
#: non-normal closed loops, well below what a design or a margin reads.
RQ_RTOL = 1e-8
#: Most inverse-iteration solves of one refinement.
MAX_REFINE = 30
#: Largest ||A v - lambda v|| (v a unit vector), relative to max(1, |lambda|), of a converged
#: refinement.
PAIR_RTOL = 1e-6


@dataclass(frozen=True)
class Spectrum:
    """``eigenvalues`` (complex, by decreasing real part, then decreasing imaginary part),
    their ``residuals`` (module docstring), the ``method`` (``"dense+refined"``
    or ``"shift-invert"``), the final ``shift`` and ``info`` (passes, shifts, search radius,
    cross-check and refinement differences)."""

    eigenvalues: np.ndarray
    residuals: np.ndarray
    method: str
    shift: float | None = None
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def rightmost(self) -> complex:
        return complex(self.eigenvalues[0])


@dataclass(frozen=True)
class RefinedEigenvalue:
    """An eigenpair after inverse iteration: the eigenvalue (Rayleigh quotient, or the given
    value when not updated), its unit right vector, the residual of the pair, the number of
    solves, and whether the Rayleigh quotient stalled (``converged``; True when not updated).

    On these operators the residual alone certifies little (it is relative to ||A||_1, which
    the heat rows make ~1e12): a point of the pseudospectrum far from every eigenvalue can
    have a residual of 1e-21.  Convergence of the Rayleigh quotient is the test."""

    eigenvalue: complex
    vector: np.ndarray
    residual: float
    steps: int = 0
    converged: bool = True


def _operator(A, keep) -> np.ndarray | SparseOperator:
    """A dense ndarray or a SparseOperator, restricted to ``keep`` (rows and columns)."""
    if isinstance(A, SparseOperator):
        op = A
    elif sp.issparse(A):
        op = SparseOperator(A)
    else:
        try:
            op = np.asarray(A, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError("A", "must be a real square matrix or a SparseOperator",
                                 type(A).__name__) from None
        if op.ndim != 2 or op.shape[0] != op.shape[1] or not np.all(np.isfinite(op)):
            raise ParameterError("A", f"must be a finite square matrix, has shape {op.shape}")
    if keep is None:
        return op
    keep = np.asarray(keep)
    if keep.dtype == bool:
        keep = np.flatnonzero(keep)
    if keep.ndim != 1 or keep.size == 0 or keep.dtype.kind not in "iu" \
            or keep.min() < 0 or keep.max() >= op.shape[0]:
        raise ParameterError("keep", f"must be indices into the {op.shape[0]} states", keep)
    return op[np.ix_(keep, keep)]


def _norm1(op) -> float:
    return float(np.abs(op).sum(axis=0).max()) if isinstance(op, np.ndarray) else op.onenorm()


class _Solver:
    """``v -> (A - mu I)^-1 v``: a dense LU (LAPACK) or the sparse one of the operator."""

    def __init__(self, op, mu: complex):
        n = op.shape[0]
        mu = complex(mu)
        self.complex = mu.imag != 0.0
        shift = mu if self.complex else mu.real
        if isinstance(op, np.ndarray):
            require_memory(f"the LU of a {n} x {n} shifted operator",
                           (16.0 if self.complex else 8.0) * 2 * n * n)
            M = op - shift * np.eye(n)
            # LAPACK's getrf itself, as lu_factor calls it: its exact zero pivot (info > 0) is
            # reported here, without the warning lu_factor gives, which only a process-wide
            # (and not thread-safe) warning filter could silence
            (getrf,) = scipy.linalg.get_lapack_funcs(("getrf",), (M,))
            lu, piv, info = getrf(M, overwrite_a=True)
            if info > 0:  # U[info - 1, info - 1] is exactly zero
                raise ParameterError("shift", f"A - {shift} I is singular", shift)
            self.solve = lambda v: scipy.linalg.lu_solve((lu, piv), v, check_finite=False)
        else:
            self.solve = op.factor(1.0, shift).solve


def refine_eigenvalue(A, lam0: complex, v0: np.ndarray | None = None, *, iterations: int = 2,
                      update: bool = True, rtol: float = RQ_RTOL,
                      max_iterations: int | None = None) -> RefinedEigenvalue:
    """Inverse iteration at ``lam0``, then the Rayleigh quotient and the pair's residual.

    Inverse iteration at ``lam0`` (solves with one LU of ``A - lam0 I``) from ``v0`` (default:
    a fixed pseudo-random vector): at least ``iterations`` solves, then on until the Rayleigh
    quotient ``v^H A v / v^H v`` of two successive solves agrees to ``rtol`` (relative, at
    least 1 in scale), with ``||A v - lambda v|| <= PAIR_RTOL max(1, |lambda|)`` for the unit
    vector, or ``max_iterations`` solves are done (``converged`` False then).  The
    last Rayleigh quotient is the refined eigenvalue (``update=False`` keeps ``lam0``, after
    exactly ``iterations`` solves); the residual ``||A v - lambda v|| / (||A||_1 ||v||)`` is the
    returned pair's.  A shift ``d`` from the eigenvalue with the next eigenvalue ``D`` away
    contracts the vector's error by ``d / D`` per solve, so two solves from a poor estimate
    (eigvals' on the blade's closed loops) can leave the third digit wrong.

    ``A``: a dense ndarray, a scipy.sparse matrix or a SparseOperator.  A ``lam0`` that is an
    eigenvalue to machine precision makes the shifted matrix numerically singular; the solve
    is then taken at ``lam0 (1 + 1e-12)``, which inverse iteration does not notice.

    Parameters
    ----------
    A : numpy.ndarray, scipy.sparse matrix or SparseOperator
        The real square operator.
    lam0 : complex
        The eigenvalue estimate (finite) the iteration is shifted to.
    v0 : numpy.ndarray, optional
        The start vector, finite, of ``A``'s size; default a fixed pseudo-random vector.
    iterations : int
        The fewest inverse-iteration solves, >= 1.
    update : bool
        Whether to return the Rayleigh quotient (True) or ``lam0`` itself (False).
    rtol : float
        The change of the Rayleigh quotient between two solves that ends the iteration, > 0.
    max_iterations : int, optional
        The most solves, >= ``iterations``; default the larger of :data:`MAX_REFINE` and
        ``iterations``.

    Returns
    -------
    RefinedEigenvalue
        The eigenvalue, its unit right vector and the residual of the pair.

    Raises
    ------
    ParameterError
        If ``A``, ``lam0``, ``v0`` or ``iterations`` is not valid.
    """
    op = _operator(A, None)
    iterations = integer("iterations", iterations, minimum=1)
    max_iterations = integer("max_iterations", max(MAX_REFINE, iterations)
                             if max_iterations is None else max_iterations, minimum=iterations)
    rtol = real("rtol", rtol, positive=True)
    lam0 = complex(lam0)
    if not np.isfinite(lam0):
        raise ParameterError("lam0", "must be finite", lam0)
    n = op.shape[0]
    try:
        solver = _Solver(op, lam0)
    except ParameterError:
        solver = _Solver(op, lam0 + 1e-12 * max(1.0, abs(lam0)))
    if v0 is None:
        v = np.random.default_rng(2024).standard_normal(n)
    else:
        v = np.asarray(v0)
        if v.shape != (n,) or not np.all(np.isfinite(v)):
            raise ParameterError("v0", f"must be a finite vector of {n} entries")
    if solver.complex:
        v = v.astype(complex)
    elif np.iscomplexobj(v):  # a real eigenvalue's vector is real up to a phase
        v = v.real if np.linalg.norm(v.real) >= np.linalg.norm(v.imag) else v.imag
    steps, converged, previous = 0, not update, None
    while True:
        v = solver.solve(v)
        v = v / np.linalg.norm(v)
        steps += 1
        if not update:
            if steps >= iterations:
                break
            continue
        Av = op @ v
        lam = complex(np.vdot(v, Av) / np.vdot(v, v))
        # stalled, and a pair of its own scale (a real shift next to a complex pair can stall
        # at the pair's real part with a residual of the pair's size)
        if steps >= iterations and previous is not None \
                and abs(lam - previous) <= rtol * max(1.0, abs(lam)) \
                and np.linalg.norm(Av - lam * v) <= PAIR_RTOL * max(1.0, abs(lam)):
            converged = True
            break
        if steps >= max_iterations:
            break
        previous = lam
    if not update:
        lam, Av = lam0, op @ v
    if not solver.complex:
        lam = complex(lam.real, 0.0) if lam0.imag == 0.0 else lam
    res = float(np.linalg.norm(Av - lam * v) / (_norm1(op) * np.linalg.norm(v)))
    return RefinedEigenvalue(lam, v, res, steps, converged)


def _ordered(lam: np.ndarray) -> np.ndarray:
    """Indices by decreasing real part, ties (conjugate pairs) by decreasing imaginary part."""
    return np.lexsort((-lam.imag, -lam.real))


def rightmost_eigenvalues(A, count: int, *, keep=None, dense_limit: int = DENSE_LIMIT,
                          shift: float | None = None, probes: int = 0) -> Spectrum:
    """The ``count`` eigenvalues of ``A`` with the largest real part, with residuals.

    Restricted to the states ``keep`` (e.g. the d-off states); residuals as in the module
    docstring.  ``A``: a dense ndarray, a scipy.sparse matrix or a
    :class:`~thermobeam.numerics.operator.SparseOperator` (``plant.operator``).  Dense operators
    of at most ``dense_limit`` states use ``np.linalg.eigvals``; others (and any call with a
    ``shift``, the first-pass shift sigma_0) use shift-invert ARPACK.  ``probes``: further
    shift-invert passes up the imaginary axis (complex shifts ``sigma + i y_k``, discs
    1.5 radius of the second pass apart), for spectra with weakly damped
    high-frequency modes far from the real axis (the blade's Chebyshev state-feedback loop at
    nx = 160 has -1.17 +- 245i next to its rightmost -1.001, and -4.8 +- 20..70i between: the
    real part along such a branch is not monotone, so every probe is run).

    Parameters
    ----------
    A : numpy.ndarray, scipy.sparse matrix or SparseOperator
        The real square operator.
    count : int
        Number of eigenvalues, 1 to the number of (kept) states.
    keep : array_like, optional
        Indices (or a boolean mask) of the states to keep, rows and columns; default all.
    dense_limit : int
        Largest dense operator (states) handed to ``np.linalg.eigvals``, >= 0.
    shift : float, optional
        The first-pass shift sigma_0 of shift-invert (given, shift-invert is used even for
        a small dense operator); default 0.
    probes : int
        Number of further shift-invert passes up the imaginary axis, >= 0.

    Returns
    -------
    Spectrum
        The eigenvalues (by decreasing real part), their residuals, the method, the final
        shift and ``info``.

    Raises
    ------
    ParameterError
        If an argument is not valid, or shift-invert finds fewer than ``count`` eigenvalues.
    """
    op = _operator(A, keep)
    n = op.shape[0]
    count = integer("count", count, minimum=1, maximum=n)
    dense_limit = integer("dense_limit", dense_limit, minimum=0)
    probes = integer("probes", probes, minimum=0)
    if shift is not None:
        shift = real("shift", shift)
    if isinstance(op, np.ndarray) and n <= dense_limit and shift is None:
        return _dense(op, count)
    return _shift_invert(op, count, 0.0 if shift is None else shift, probes)


def _dense(op: np.ndarray, count: int) -> Spectrum:
    """eigvals, then each of the rightmost ``count`` estimates refined by inverse iteration
    (eigvals alone is off in the third digit on the blade's Chebyshev closed loops; module
    docstring); an estimate whose refinement does not stall is kept as eigvals gave it and
    listed in ``info["unrefined"]``."""
    require_memory(f"the dense eigenvalues of a {op.shape[0]} x {op.shape[0]} operator",
                   8.0 * 4 * op.shape[0] ** 2)
    lam = np.linalg.eigvals(op)
    lam = lam[_ordered(lam)][:count]
    out = np.empty(count, dtype=complex)
    res = np.empty(count)
    done: dict[complex, RefinedEigenvalue] = {}
    unconverged = []
    for i, value in enumerate(lam):
        key = complex(value.real, abs(value.imag))  # a conjugate pair is refined once
        if key not in done:
            done[key] = refine_eigenvalue(op, key)
        if done[key].converged:
            refined = done[key].eigenvalue
            out[i] = refined if value.imag >= 0 else np.conj(refined)
            res[i] = done[key].residual
        else:  # a quotient that did not stall may have drifted anywhere: eigvals' estimate
            out[i] = value
            res[i] = refine_eigenvalue(op, value, iterations=1, update=False).residual
            unconverged.append(complex(value))
    order = _ordered(out)
    return Spectrum(out[order], res[order], "dense+refined",
                    info={"unrefined": tuple(unconverged)})


def _nearest(op, sigma: complex, nev: int) -> tuple[np.ndarray, np.ndarray, complex]:
    """ARPACK's ``nev`` eigenpairs nearest ``sigma`` (shift-invert; complex arithmetic for a
    complex sigma); sigma is moved by a small amount if A - sigma I is singular."""
    n = op.shape[0]
    for attempt in range(3):
        try:
            solver = _Solver(op, sigma)
            break
        except ParameterError:
            sigma = sigma + 1e-3 * (attempt + 1) * max(1.0, abs(sigma))
    else:
        raise ParameterError("shift", f"A - sigma I is singular near sigma = {sigma}", sigma)
    dtype = complex if solver.complex else float
    sigma = complex(sigma) if solver.complex else float(np.real(sigma))
    inv = spla.LinearOperator((n, n), matvec=solver.solve, dtype=dtype)
    lin = spla.LinearOperator((n, n), matvec=op.__matmul__, dtype=dtype)
    ncv = min(n, max(2 * nev + 1, 40))
    # a fixed start vector: ARPACK's own is random, and the converged eigenvalues then differ
    # from run to run by about 1e-9 (seen against a test's 1e-9 tolerance)
    v0 = np.random.default_rng(0).standard_normal(n).astype(dtype)
    try:
        lam, vec = spla.eigs(lin, k=nev, sigma=sigma, OPinv=inv, which="LM", ncv=ncv,
                             maxiter=500, v0=v0)
    except spla.ArpackNoConvergence as exc:  # keep what converged
        lam, vec = exc.eigenvalues, exc.eigenvectors
        if lam.size == 0:
            raise ParameterError("A", f"ARPACK found no eigenvalue near sigma = {sigma:.6g}"
                                 ) from exc
    return lam, vec, sigma


def _shift_invert(op, count: int, sigma0: float, probes: int) -> Spectrum:
    n = op.shape[0]
    if n < 4:
        return _dense(op.toarray() if isinstance(op, SparseOperator) else op, count)
    nev = min(n - 2, max(2 * count + 8, 16))
    lam0, _, sigma0 = _nearest(op, sigma0, nev)
    top = lam0[_ordered(lam0)[0]]
    sigma = float(top.real + 0.5 + 0.1 * abs(top))
    lam, vec, sigma = _nearest(op, sigma, nev)
    if lam.size < count:
        raise ParameterError("count", f"only {lam.size} eigenvalues converged near "
                             f"sigma = {sigma:.6g}", count)
    # Reported, not enforced: the second pass keeps only the nev eigenvalues nearest its
    # shift, which need not include the first pass's (it may lie far left, near sigma_0).
    cross = float(np.abs(lam - top).min() / max(1.0, abs(top)))
    radius = float(np.abs(lam - sigma).max())
    pool_lam, pool_vec = [lam], [vec]
    centres: list[float] = []
    r = radius
    for k in range(1, probes + 1):
        # Centres 1.5 radius apart: the discs of the nev nearest overlap where the spectrum is
        # as dense as near the real axis.
        lk, vk, ck = _nearest(op, complex(sigma, 1.5 * k * radius), nev)
        r = float(np.abs(lk - ck).max())
        centres.append(float(np.imag(ck)))
        # A is real: the conjugates are eigenpairs too.
        pool_lam += [lk, np.conj(lk)]
        pool_vec += [vk, np.conj(vk)]
    lam, vec = np.concatenate(pool_lam), np.concatenate(pool_vec, axis=1)
    order = _ordered(lam)
    keep_i: list[int] = []
    for i in order:  # drop the duplicates of overlapping discs
        if all(abs(lam[i] - lam[j]) > 1e-8 * max(1.0, abs(lam[i])) for j in keep_i):
            keep_i.append(i)
        if len(keep_i) == count:
            break
    refined = [refine_eigenvalue(op, lam[i], vec[:, i]) for i in keep_i]
    values = np.array([rr.eigenvalue for rr in refined])
    change = float(np.max(np.abs(values - lam[keep_i]) / np.maximum(1.0, np.abs(lam[keep_i]))))
    order = _ordered(values)
    info = {"passes": 2 + len(centres), "shifts": [float(sigma0), sigma], "nev": int(nev),
            "radius": radius, "probe_centres_imag": centres,
            "imag_covered": (centres[-1] if centres else 0.0) + r,
            "cross_check": cross, "refinement_change": change}
    return Spectrum(values[order], np.array([refined[i].residual for i in order]),
                    "shift-invert", sigma, info)
