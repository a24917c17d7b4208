"""The exponential of a block matrix ``X = [[A, B], [0, 0]]`` (A and B n x n), by blocks.

``exp(X) = [[e^A, phi1(A) B], [0, I]]`` with ``phi1(z) = (e^z - 1) / z``: the one-period map of
a sampled-data loop (:meth:`thermobeam.robustness.loops.LinearLoop.one_period_map`) is built
from its top-right block without ever forming ``e^A - I``.  A general 2n x 2n ``expm`` spends
most of its work on the zero and identity blocks; here every polynomial in X keeps the form
``[[P, Q], [0, c I]]``, and a product of two such matrices costs two n x n products
(``[[P, Q], [0, a I]] [[R, S], [0, b I]] = [[P R, P S + b Q], [0, a b I]]``), a quarter of
the dense one.

The method is the scaling and squaring of Higham (2005), *The scaling and squaring method for
the matrix exponential revisited*, SIAM J. Matrix Anal. Appl. 26(4): the Pade approximant
``r_m = (V - U)^{-1} (V + U)`` (U the odd, V the even part) of the lowest degree m in
{3, 5, 7, 9} whose ``theta_m`` bounds ``||X||_1``, else of degree 13 at ``X / 2^s`` with
``s = max(0, ceil(log2(||X||_1 / theta_13)))``, then s squarings.  The solve keeps the block
form: ``(V - U)`` is ``[[P, Q], [0, b0 I]]`` and its inverse applied to
``[[P', Q'], [0, b0 I]]`` is ``[[P^-1 P', P^-1 (Q' - Q)], [0, I]]`` (one LU of P), where
``Q' - Q`` is twice the top-right block of U, taken as such: V's top-right block cancels.
It agrees with :func:`scipy.linalg.expm` of the whole matrix to rounding
(``tests/test_exponential.py``).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from thermobeam.errors import ParameterError

#: The largest 1-norm at which the degree-m Pade approximant of exp is accurate to unit
#: roundoff in exact arithmetic, m = 3, 5, 7, 9, 13 (Higham 2005, Table 2.3).
THETA = {3: 1.495585217958292e-2, 5: 2.539398330063230e-1, 7: 9.504178996162932e-1,
         9: 2.097847961257068e0, 13: 5.371920351148152e0}
THETA_13 = THETA[13]
#: The coefficients b_0 .. b_m of the degree-m Pade approximants (Higham 2005, (2.8)).
PADE = {
    3: (120.0, 60.0, 12.0, 1.0),
    5: (30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0),
    7: (17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0),
    9: (17643225600.0, 8821612800.0, 2075673600.0, 302702400.0, 30270240.0, 2162160.0,
        110880.0, 3960.0, 90.0, 1.0),
    13: (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
         129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
         40840800.0, 960960.0, 16380.0, 182.0, 1.0)}


def pade_degree_and_scaling(A: np.ndarray, B: np.ndarray) -> tuple[int, int]:
    """Higham's (2005) choice for ``X = [[A, B], [0, 0]]``: the lowest degree m whose
    ``theta_m`` bounds ``||X||_1`` (no scaling), else m = 13 and the smallest s >= 0 with
    ``||X / 2^s||_1 <= theta_13``.

    Parameters
    ----------
    A, B : numpy.ndarray
        The blocks of ``X``, n x n each.

    Returns
    -------
    (int, int)
        ``(m, s)``.
    """
    norm = max(float(np.abs(A).sum(axis=0).max()), float(np.abs(B).sum(axis=0).max()))
    if not math.isfinite(norm):
        raise ParameterError("A, B", "must be finite (the blocks of the exponential)")
    for m in (3, 5, 7, 9):
        if norm <= THETA[m]:
            return m, 0
    return 13, max(0, math.ceil(math.log2(norm / THETA_13)))


def square(E: np.ndarray, F: np.ndarray, times: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """``[[E, F], [0, I]]`` squared ``times`` times: ``[[E^2, E F + F], [0, I]]`` each time.

    Parameters
    ----------
    E, F : numpy.ndarray
        The top blocks, n x n each.
    times : int
        How many squarings.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        The top blocks of the power ``2^times``.
    """
    for _ in range(times):
        E, F = E @ E, E @ F + F
    return E, F


def block_exponential(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The top blocks ``(e^A, phi1(A) B)`` of ``exp([[A, B], [0, 0]])``.

    Parameters
    ----------
    A, B : numpy.ndarray
        The blocks of ``X``, n x n each (real).

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        ``E = e^A`` and ``F = phi1(A) B``; the bottom blocks of ``exp(X)`` are 0 and I.
    """
    m, s = pade_degree_and_scaling(A, B)
    A, B = A * 2.0**-s, B * 2.0**-s  # a power of two: exact
    b = PADE[m]
    eye = np.eye(A.shape[0])
    # The even powers X^k = [[A^k, A^(k-1) B], [0, 0]], k = 2, 4, ...: (A^k, A^(k-1) B).
    powers = [(A @ A, A @ B)]
    for _ in range(2, m // 2 + 1) if m < 13 else ():
        P = powers[-1][0]
        powers.append((P @ powers[0][0], P @ powers[0][1]))
    if m == 13:  # X^4, X^6, and Horner in X^6 (Higham 2005, (2.11))
        (A2, Q2) = powers[0]
        A4, Q4 = A2 @ A2, A2 @ Q2
        A6, Q6 = A4 @ A2, A4 @ Q2
        Zu, Zu_q = b[13] * A6 + b[11] * A4 + b[9] * A2, b[13] * Q6 + b[11] * Q4 + b[9] * Q2
        Yu = A6 @ Zu + b[7] * A6 + b[5] * A4 + b[3] * A2 + b[1] * eye
        Yu_q = A6 @ Zu_q + b[7] * Q6 + b[5] * Q4 + b[3] * Q2
        V = A6 @ (b[12] * A6 + b[10] * A4 + b[8] * A2) + b[6] * A6 + b[4] * A4 \
            + b[2] * A2 + b[0] * eye
    else:  # U = X sum_k b_(2k+1) X^(2k), V = sum_k b_(2k) X^(2k)
        Yu = b[1] * eye + sum(b[2 * k + 3] * P for k, (P, _) in enumerate(powers))
        Yu_q = sum(b[2 * k + 3] * Q for k, (_, Q) in enumerate(powers))
        V = b[0] * eye + sum(b[2 * k + 2] * P for k, (P, _) in enumerate(powers))
    # The odd part U = X Yu: its bottom-right block is 0, V's is b0 I.
    U, U_q = A @ Yu, A @ Yu_q + b[1] * B
    # r_m = (V - U)^-1 (V + U), both [[., .], [0, b0 I]]; V's top-right block cancels.
    lu = scipy.linalg.lu_factor(V - U, check_finite=False)
    E = scipy.linalg.lu_solve(lu, V + U, check_finite=False)
    F = scipy.linalg.lu_solve(lu, 2.0 * U_q, check_finite=False)
    return square(E, F, s)


__all__ = ["PADE", "THETA", "THETA_13", "block_exponential", "pade_degree_and_scaling",
           "square"]
