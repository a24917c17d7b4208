"""Sparse semi-discrete operators with Volterra blocks, and their shifted solves.

A :class:`SparseOperator` is ``A = local + left @ blockdiag(Q, ..., Q) @ right`` on an upwind
grid, with ``Q`` the cumulative trapezoid applied in O(N) and never formed; the semi-discrete
plant (:mod:`thermobeam.plant.semidiscrete`) builds one, and the time integrators
(:mod:`thermobeam.numerics.simulate`) and the eigenvalue solvers
(:mod:`thermobeam.numerics.spectra`) take it like a scipy.sparse matrix.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from thermobeam._core.gridops import cumulative_trapezoid, cumulative_trapezoid_transpose
from thermobeam._core.resources import dense_from_sparse_bytes, require_memory
from thermobeam.errors import ParameterError


class SparseOperator:
    """A semi-discrete operator ``A = local + left @ blockdiag(Q, ..., Q) @ right`` (shape (S, S)).

    ``local`` (S, S), ``left`` (S, k (N+1)) and ``right`` (k (N+1), S) are CSR arrays and ``Q`` is
    the upwind grid's cumulative trapezoid (spacing ``h``, N + 1 nodes), applied in O(N) and never
    formed: block r of ``right`` gives the integrand ``b_r * field`` at the nodes, block r of
    ``left`` puts ``a_r(x_i) / eps`` into the rows of the equations at node i.  With no blocks it is
    just the sparse matrix ``local``.

    Products: ``op @ v`` (v of shape (S,) or (S, k)), :meth:`apply_rows` (``S @ A.T`` for a batch
    of states), :meth:`rmatvec`.  Shifted solves ``(alpha A - shift I)^-1`` go through one sparse
    LU of the augmented matrix (:meth:`factor`), in which the cumulative trapezoids are the
    bidiagonal recursions ``w_i - w_{i-1} = h/2 (g_{i-1} + g_i)``, ``w_0 = 0``.
    """

    def __init__(self, local, left=None, right=None, *, n_nodes: int = 1, h: float = 1.0):
        self.local = sp.csr_array(local)
        S = self.local.shape[0]
        if self.local.shape != (S, S):
            raise ParameterError("A", f"must be square, has shape {self.local.shape}")
        self.left = sp.csr_array((S, 0)) if left is None else sp.csr_array(left)
        self.right = sp.csr_array((0, S)) if right is None else sp.csr_array(right)
        self.n_nodes, self.h = int(n_nodes), float(h)
        k = self.left.shape[1]
        if self.right.shape != (k, S) or (k and k % self.n_nodes):
            raise ParameterError("A", "left/right factors do not match the operator")
        self.blocks = k // self.n_nodes if k else 0

    # --- shape and products ----------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        return self.local.shape

    @property
    def dtype(self):
        return np.dtype(float)

    @property
    def nnz(self) -> int:
        return int(self.local.nnz + self.left.nnz + self.right.nnz)

    @property
    def nbytes(self) -> int:
        return sum(m.data.nbytes + m.indices.nbytes + m.indptr.nbytes
                   for m in (self.local, self.left, self.right))

    def _Q(self, g: np.ndarray, transpose: bool = False) -> np.ndarray:
        """blockdiag(Q, ..., Q) (or its transpose) applied to g of shape (k (N+1), ...)."""
        G = g.reshape((self.blocks, self.n_nodes) + g.shape[1:])
        f = cumulative_trapezoid_transpose if transpose else cumulative_trapezoid
        return f(G, self.h, axis=1).reshape(g.shape)

    def matvec(self, v: np.ndarray) -> np.ndarray:
        """``A @ v`` for v of shape (S,) or (S, k).

        Parameters
        ----------
        v : numpy.ndarray
            A vector (S,) or k column vectors (S, k).

        Returns
        -------
        numpy.ndarray
            ``A @ v``, the shape of ``v``.
        """
        out = self.local @ v
        if self.blocks:
            out = out + self.left @ self._Q(self.right @ v)
        return out

    def rmatvec(self, y: np.ndarray) -> np.ndarray:
        """``A.T @ y``.

        Parameters
        ----------
        y : numpy.ndarray
            A vector (S,) or k column vectors (S, k).

        Returns
        -------
        numpy.ndarray
            ``A.T @ y``, the shape of ``y``.
        """
        out = self.local.T @ y
        if self.blocks:
            out = out + self.right.T @ self._Q(self.left.T @ y, transpose=True)
        return out

    def __matmul__(self, v):
        return self.matvec(np.asarray(v))

    def apply_rows(self, S: np.ndarray) -> np.ndarray:
        """``S @ A.T`` for state(s) S (last axis = state), without forming A.

        Parameters
        ----------
        S : numpy.ndarray
            A state (S,) or states (..., S).

        Returns
        -------
        numpy.ndarray
            ``A`` applied to each state, the shape of ``S``.
        """
        S = np.asarray(S, dtype=float)
        flat = S.reshape(-1, S.shape[-1])
        return self.matvec(flat.T).T.reshape(S.shape)

    def __getitem__(self, index) -> SparseOperator:
        """``op[np.ix_(rows, cols)]``: the operator restricted to those rows and columns."""
        try:
            rows, cols = (np.asarray(i).ravel() for i in index)
        except (TypeError, ValueError):
            raise ParameterError("index", "a SparseOperator is indexed by np.ix_(rows, cols)",
                                 index) from None
        return SparseOperator(self.local[rows][:, cols], self.left[rows], self.right[:, cols],
                              n_nodes=self.n_nodes, h=self.h)

    def toarray(self, what: str = "the dense operator") -> np.ndarray:
        """The dense matrix (memory-guarded): ``local`` plus every block's ``left Q right``.

        Parameters
        ----------
        what : str
            What the matrix is, for the message of the memory guard.

        Returns
        -------
        numpy.ndarray
            The dense operator (S, S).
        """
        S = self.shape[0]
        require_memory(f"{what} ({S} x {S})",
                       dense_from_sparse_bytes(S, self.n_nodes if self.blocks else 0))
        A = self.local.toarray()
        n = self.n_nodes
        for r in range(self.blocks):
            cols = slice(r * n, (r + 1) * n)
            W = cumulative_trapezoid(self.right[cols].toarray(), self.h, axis=0)  # (N+1, S)
            lb = self.left[:, cols].tocoo()
            if np.unique(lb.row).size == lb.row.size:
                A[lb.row] += lb.data[:, None] * W[lb.col]
            else:
                np.add.at(A, lb.row, lb.data[:, None] * W[lb.col])
        return A

    def onenorm(self) -> float:
        """||A||_1: exact without blocks, else scipy's estimate (Higham–Tisseur)."""
        if not self.blocks:
            return float(abs(self.local).sum(axis=0).max()) if self.local.nnz else 0.0
        lin = spla.LinearOperator(self.shape, matvec=self.matvec, rmatvec=self.rmatvec,
                                  matmat=self.matvec, rmatmat=self.rmatvec, dtype=float)
        return float(spla.onenormest(lin))

    # --- shifted solves ----------------------------------------------------------------------
    def shifted(self, alpha: float, shift: complex) -> sp.csc_array:
        """The augmented matrix ``[[alpha local - shift I, alpha left], [-M right, D]]`` (CSC).

        Its solution of ``[v; 0]`` has ``(alpha A - shift I)^-1 v`` as first block.

        Parameters
        ----------
        alpha : float
            The factor of ``A``.
        shift : complex
            The shift; a real shift (zero imaginary part) gives a real matrix.

        Returns
        -------
        scipy.sparse.csc_array
            The augmented matrix, (S + k (N+1)) square (just ``alpha local - shift I``
            without blocks).
        """
        S = self.shape[0]
        dtype = complex if np.iscomplexobj(shift) and np.imag(shift) != 0 else float
        shift = shift if dtype is complex else float(np.real(shift))
        top = alpha * self.local - shift * sp.eye_array(S, dtype=dtype, format="csr")
        if not self.blocks:
            return sp.csc_array(top.astype(dtype))
        n = self.n_nodes
        # w_0 = 0 and w_i - w_{i-1} = h/2 (g_{i-1} + g_i): D w = M g per block.
        Dm = sp.diags_array([np.ones(n), -np.ones(n - 1)], offsets=[0, -1], shape=(n, n))
        mdiag = np.full(n, 0.5 * self.h)
        mdiag[0] = 0.0
        Mm = sp.diags_array([mdiag, np.full(n - 1, 0.5 * self.h)], offsets=[0, -1],
                            shape=(n, n))
        eye_k = sp.eye_array(self.blocks, format="csr")
        Dk, Mk = sp.kron(eye_k, Dm, format="csr"), sp.kron(eye_k, Mm, format="csr")
        M = sp.block_array([[top, alpha * self.left], [-(Mk @ self.right), Dk]], format="csc")
        return M.astype(dtype)

    def factor(self, alpha: float, shift: complex) -> ShiftedSolver:
        """A reusable solver for ``(alpha A - shift I) s = v`` (one sparse LU).

        Parameters
        ----------
        alpha : float
            The factor of ``A``.
        shift : complex
            The shift.

        Returns
        -------
        ShiftedSolver
            The factorised solver.

        Raises
        ------
        ParameterError
            If ``alpha A - shift I`` is singular.
        """
        return ShiftedSolver(self, alpha, shift)


class ShiftedSolver:
    """``v -> (alpha A - shift I)^-1 v`` for a :class:`SparseOperator` A: one SuperLU
    factorisation (COLAMD ordering, partial pivoting) of the augmented matrix, reused for every
    right-hand side.  Not equilibrated: on the blade (heat rows 1e12 times the transport rows)
    row scaling made SuperLU's pivots worse (solution errors 2e-15..5e-14 against 2e-16..8e-16
    unscaled, measured against an exact rational solve and dense LAPACK)."""

    def __init__(self, op: SparseOperator, alpha: float, shift: complex):
        M = op.shifted(alpha, shift)
        self.size = op.shape[0]
        self.dtype = M.dtype
        self._n_aug = M.shape[0]
        # SuperLU's fill for these banded-plus-dense-column matrices stays a small multiple of
        # nnz (measured: 3.2x on the blade); guard for 12x with its work arrays.
        item = 16 if M.dtype.kind == "c" else 8
        require_memory(f"the sparse LU of the shifted operator ({self._n_aug} unknowns, "
                       f"{M.nnz} entries)", 12.0 * M.nnz * (item + 4) + 40.0 * self._n_aug * item)
        try:
            self._lu = spla.splu(M, permc_spec="COLAMD")
        except RuntimeError as exc:  # "Factor is exactly singular"
            raise ParameterError("shift", f"alpha A - {shift} I is singular ({exc})",
                                 shift) from None

    def solve(self, v: np.ndarray) -> np.ndarray:
        """``(alpha A - shift I)^-1 v``, v of shape (S,) or (S, k).

        Parameters
        ----------
        v : numpy.ndarray
            The right-hand side(s), (S,) or (S, k).

        Returns
        -------
        numpy.ndarray
            The solution(s), the shape of ``v`` (complex for a complex shift or ``v``).
        """
        v = np.asarray(v)
        rhs = np.zeros((self._n_aug,) + v.shape[1:], dtype=np.result_type(self.dtype, v.dtype))
        rhs[: self.size] = v
        return self._lu.solve(rhs)[: self.size]
