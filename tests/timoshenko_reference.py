"""Independent reference for the natural frequencies of a Timoshenko beam.

This module deliberately imports nothing from ``thermobeam`` (numpy and scipy only), so that
tests of the high-order Timoshenko simulator can be checked against a derivation that shares
no code with it.

Model (dimensionless, the project's scaling)
---------------------------------------------
On x in [0, 1], with x = 0 the free tip and x = 1 the root at the disk, the transverse
displacement varpi(x, t) and the cross-section rotation Phi(x, t) obey

    eps * varpi_tt - varpi_xx + Phi_x        = 0,
    mu  * Phi_tt   - Phi_xx  + b2 * (Phi - varpi_x) = 0,

with eps > 0, mu >= 0 (rotary inertia; mu = 0 is allowed here) and b2 > 0 (shear stiffness).
The mass per length is a = eps * b2; the Euler–Bernoulli limit is a * w_tt + w_xxxx = 0.
Sign conventions: Phi is the rotation that equals varpi_x when there is no shear strain
(shear strain varpi_x - Phi, shear force b2 (varpi_x - Phi), bending moment Phi_x); x grows
from the tip to the root; omega > 0 are angular frequencies in the time unit of the scaling.

Boundary conditions:

* free tip, x = 0: zero shear force varpi_x(0) = Phi(0) and zero moment Phi_x(0) = 0;
* ``root="clamped"``, x = 1: varpi(1) = 0 and Phi(1) = 0;
* ``root="hinged"``, x = 1: varpi(1) = 0 and Phi_x(1) = 0 (zero root moment). This case has
  the rigid-body rotation varpi = 1 - x, Phi = -1 at omega = 0, which is *excluded* from
  the frequencies returned here: only omega > 0 is reported.

Modes are varpi = W(x) e^{i omega t}, Phi = P(x) e^{i omega t}, so that

    W'' = P' - eps * omega^2 * W,            P'' = b2 * (P - W') - mu * omega^2 * P.   (*)

Multiplying the first equation by b2 makes the problem self-adjoint with the kinetic (mass)
inner product  <(W1, P1), (W2, P2)> = ∫ (eps*b2*W1*W2 + mu*P1*P2) dx  and the strain energy
∫ (P'^2 + b2 (W' - P)^2) dx; the tip conditions and the hinged root's Phi_x = 0 are its
natural boundary conditions. Mode shapes of distinct frequencies are orthogonal in it.

Fundamental solution (derivation)
---------------------------------
Try (W, P) = (A, B) e^{k x} in (*):  (k^2 + eps w^2) A = k B  and  b2 k A = (b2 - mu w^2 - k^2) B
(w = omega). A nonzero (A, B) needs, with s = k^2, the dispersion relation

    s^2 + (eps + mu) w^2 s + eps w^2 (mu w^2 - b2) = 0,

whose roots are

    s_{1,2} = ( -(eps + mu) w^2 ± sqrt(Delta) ) / 2,   Delta = (eps - mu)^2 w^4 + 4 eps b2 w^2 > 0.

So s1 > s2 for every w > 0; s2 < 0 always (k = ±i*beta, oscillatory), while the sign of s1
is that of b2 - mu w^2: below the cut-off  omega_c = sqrt(b2 / mu)  the pair k = ±alpha is
real (cosh/sinh), above it imaginary (cos/sin), and s1 = 0 at omega_c (infinite if mu = 0).
To be uniform across the cut-off the solution is written with the entire functions of s

    C(s, x) = cosh(sqrt(s) x),   S(s, x) = sinh(sqrt(s) x) / sqrt(s)   (C' = s S, S' = C),

which are cos(sqrt(-s) x) and sin(sqrt(-s) x)/sqrt(-s) for s < 0 and 1, x at s = 0. With
q_i = s_i + eps w^2 (never zero for w > 0; q1 + q2 = (eps - mu) w^2, q1 q2 = -a w^2) the four
functions (W, P) = (C_i, q_i S_i) and (s_i S_i / q_i, C_i), i = 1, 2, solve (*). Imposing the
two tip conditions leaves the two-dimensional family  c_u * u + c_v * v  with

    u:  W = q2 C1 - q1 C2,      P = q1 q2 (S1 - S2),
    v:  W = s1 S1 - s2 S2,      P = q1 C1 - q2 C2,

(u(0) = (s2 - s1) * (1, 0, 0, 0), v(0) = (s1 - s2) * (0, 1, 1, 0) in (W, W', P, P'), which are
independent because s1 != s2). The root conditions give the 2 x 2 boundary matrix
[[W_u(1), W_v(1)], [P_u(1), P_v(1)]] (clamped) or with P'(1) in the second row (hinged).
Expanding its determinant with the identity C^2 - s S^2 = 1 removes the cancellation of the
exponentially large terms:

    clamped:  D / (a w^2) = -2 - ((eps - mu)^2 w^2 / a + 2) C1 C2 + (eps + mu) w^2 S1 S2,
    hinged:   D / (s1 - s2) = s2 q2 C1 S2 - s1 q1 S1 C2,

all at x = 1. (The clamped form is Huang's (1961) frequency equation in other variables.)
Both are entire functions of w^2 (symmetric in s1, s2), so they have no poles and no jump
at the cut-off; they are divided by cosh(sqrt(max(s1, 0))) >= 1 so that they stay O(1) below
it (and the hinged one by a w^2 > 0 as well). The scaled hinged D vanishes like w at
w -> 0: the rigid rotation. Each zero for w > 0 is an eigenfrequency since u, v are
independent there.

A second, independent method (:func:`frequencies_transfer_matrix`) uses the transfer matrix
T = expm(M(w)) of y' = M(w) y, y = (W, W', P, P'), applied to the same tip subspace; its
``robust=True`` variant works in the shear-force variables (W, P, P', b2 (W' - P)) with
compound matrices (the 2 x 2 minors propagated directly), which stays accurate for slender
beams and high modes where the plain form loses digits.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import numpy as np
import scipy.linalg
import scipy.optimize

Root = Literal["clamped", "hinged"]

_XTOL = 1e-14
_RTOL = 4.0 * np.finfo(float).eps
# Scan resolution: grid points per pi of accumulated wavenumber (D oscillates like cos(k)).
_POINTS_PER_PI = 24
# A local minimum of |D| with no sign change counts as a double root below this relative size.
_TOUCH_TOL = 1e-10


def _check(eps: float, mu: float, b2: float, root: str, count: int) -> None:
    if not (eps > 0 and mu >= 0 and b2 > 0):
        raise ValueError(f"need eps > 0, mu >= 0, b2 > 0; got {eps=}, {mu=}, {b2=}")
    if root not in ("clamped", "hinged"):
        raise ValueError(f"root must be 'clamped' or 'hinged', got {root!r}")
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")


def wavenumbers(eps: float, mu: float, b2: float, omega: float) -> tuple[float, float]:
    """The roots s1 > s2 of the dispersion relation (s = k^2), computed without cancellation.

    s2 = -((eps + mu) w^2 + sqrt(Delta)) / 2 has no cancellation; s1 comes from the product
    s1 s2 = eps w^2 (mu w^2 - b2), which stays accurate near the cut-off where s1 -> 0.
    """
    w2 = omega * omega
    sq = np.sqrt((eps - mu) ** 2 * w2 * w2 + 4.0 * eps * b2 * w2)
    s2 = -0.5 * ((eps + mu) * w2 + sq)
    s1 = eps * w2 * (mu * w2 - b2) / s2
    return float(s1), float(s2)


def _q_pair(eps: float, mu: float, b2: float, omega: float) -> tuple[float, float]:
    """q_i = s_i + eps w^2, the roots of q^2 - (eps - mu) w^2 q - a w^2 = 0, stably."""
    w2 = omega * omega
    half_sum = 0.5 * (eps - mu) * w2
    half_sq = 0.5 * np.sqrt((eps - mu) ** 2 * w2 * w2 + 4.0 * eps * b2 * w2)
    prod = -eps * b2 * w2
    # Take the larger-magnitude root directly and the other from the product q1 q2 = -a w^2.
    if half_sum >= 0:
        q1 = half_sum + half_sq
        q2 = prod / q1
    else:
        q2 = half_sum - half_sq
        q1 = prod / q2
    return float(q1), float(q2)


def _C(s: float, x: np.ndarray | float) -> np.ndarray:
    """cosh(sqrt(s) x), continued analytically to s <= 0."""
    x = np.asarray(x, dtype=float)
    if s > 0:
        return np.cosh(np.sqrt(s) * x)
    if s < 0:
        return np.cos(np.sqrt(-s) * x)
    return np.ones_like(x)


def _S(s: float, x: np.ndarray | float) -> np.ndarray:
    """sinh(sqrt(s) x) / sqrt(s), continued analytically to s <= 0 (= x at s = 0)."""
    x = np.asarray(x, dtype=float)
    if s > 0:
        r = np.sqrt(s)
        return np.sinh(r * x) / r
    if s < 0:
        r = np.sqrt(-s)
        return np.sin(r * x) / r
    return x.copy()


def _scale(s1: float) -> float:
    """cosh of the real wavenumber (1 above the cut-off): keeps D = O(1), positive, no poles."""
    return float(np.cosh(np.sqrt(s1))) if s1 > 0 else 1.0


def characteristic_determinant(
    eps: float, mu: float, b2: float, omega: float, root: Root = "clamped"
) -> float:
    """The scaled characteristic determinant D(omega) of the closed-form method.

    Its zeros for omega > 0 are exactly the natural frequencies. See the module docstring for
    the formulas; the scaling factors (a w^2, s1 - s2, cosh(alpha)) are positive for w > 0.
    """
    s1, s2 = wavenumbers(eps, mu, b2, omega)
    c1, c2 = float(_C(s1, 1.0)), float(_C(s2, 1.0))
    z1, z2 = float(_S(s1, 1.0)), float(_S(s2, 1.0))
    w2 = omega * omega
    if root == "clamped":
        a = eps * b2
        d = -2.0 - ((eps - mu) ** 2 * w2 / a + 2.0) * c1 * c2 + (eps + mu) * w2 * z1 * z2
        return d / _scale(s1)
    q1, q2 = _q_pair(eps, mu, b2, omega)
    # Divided by a w^2 so that the large-w growth (~ w^3) is tamed a little; positive factor.
    d = (s2 * q2 * c1 * z2 - s1 * q1 * z1 * c2) / (eps * b2 * w2)
    return d / _scale(s1)


def _phase_rate(eps: float, mu: float, b2: float, omega: float) -> float:
    """|d/domega| of sqrt(|s1| + 1) + sqrt(|s2| + 1): how fast D can oscillate in omega.

    The "+1" caps the rate where |s| is small (there C and S are polynomial-like in s, even
    though sqrt(|s1|) has an infinite slope at the cut-off). Strictly positive for omega > 0.
    """
    w = omega
    w2 = w * w
    sq = np.sqrt((eps - mu) ** 2 * w2 * w2 + 4.0 * eps * b2 * w2)
    dsq = (2.0 * (eps - mu) ** 2 * w2 * w + 4.0 * eps * b2 * w) / sq
    s1, s2 = wavenumbers(eps, mu, b2, w)
    ds1 = -(eps + mu) * w + 0.5 * dsq
    ds2 = -(eps + mu) * w - 0.5 * dsq
    return float(
        abs(ds1) / (2.0 * np.sqrt(abs(s1) + 1.0)) + abs(ds2) / (2.0 * np.sqrt(abs(s2) + 1.0))
    )


def _find_roots(
    func: Callable[[float], float],
    rate: Callable[[float], float],
    count: int,
    omega_start: float,
) -> np.ndarray:
    """The first ``count`` zeros of ``func`` on (omega_start, inf), with multiplicity.

    The scan steps omega so that the phase sqrt(|s1|+1) + sqrt(|s2|+1) advances by
    pi / _POINTS_PER_PI per step. A sign change is refined by brentq. A local minimum of |D|
    without a sign change is examined: if D crosses zero at the minimiser there are two close
    roots (both refined), and if it only touches zero there it is a double root.
    """
    roots: list[float] = []
    dphi = np.pi / _POINTS_PER_PI
    ws = [omega_start]
    ds = [func(omega_start)]

    def refine(lo: float, hi: float) -> float:
        return float(scipy.optimize.brentq(func, lo, hi, xtol=_XTOL, rtol=_RTOL, maxiter=500))

    max_steps = 2_000_000
    for _ in range(max_steps):
        w = ws[-1]
        w_next = w + dphi / rate(w)
        d_next = func(w_next)
        ws.append(w_next)
        ds.append(d_next)
        d_prev, d_cur = ds[-2], ds[-1]
        if d_prev == 0.0:
            roots.append(ws[-2])
        elif d_prev * d_cur < 0:
            roots.append(refine(ws[-2], ws[-1]))
        elif len(ds) >= 3:
            d0 = ds[-3]
            if (
                d0 * d_prev > 0
                and d_prev * d_cur > 0
                and abs(d_prev) < abs(d0)
                and abs(d_prev) <= abs(d_cur)
            ):
                sgn = float(np.sign(d_prev))
                res = scipy.optimize.minimize_scalar(
                    lambda x, sgn=sgn: sgn * func(x),
                    bounds=(ws[-3], ws[-1]),
                    method="bounded",
                    options={"xatol": _XTOL},
                )
                w_min, d_min = float(res.x), float(func(res.x))
                if d_min * sgn < 0:
                    roots.extend([refine(ws[-3], w_min), refine(w_min, ws[-1])])
                elif abs(d_min) <= _TOUCH_TOL * max(abs(d0), abs(d_cur)):
                    roots.extend([w_min, w_min])
        if len(roots) >= count:
            break
    else:  # pragma: no cover - only for absurd parameters
        raise RuntimeError(f"found only {len(roots)} of {count} roots")
    return np.sort(np.asarray(roots))[:count]


def _omega_start(eps: float, mu: float, b2: float) -> float:
    """Where the scan starts: far below the first mode, but away from omega = 0.

    The first frequency is of the order of the smallest of the Euler–Bernoulli 3.5/sqrt(a),
    the shear-string pi/(2 sqrt(eps)) and the rotation sqrt(b2/mu) scales; three decades
    below that there is no root. Starting nearer to 0 would, for the hinged root, sample the
    rigid-body zero at omega = 0, where D ~ omega^2 drowns in rounding (a false sign change).
    """
    scale = min(1.0 / np.sqrt(eps * b2), 1.0 / np.sqrt(eps), np.sqrt(b2 / mu) if mu > 0 else np.inf)
    return 1e-3 * scale


def frequencies(
    eps: float, mu: float, b2: float, root: Root = "clamped", count: int = 6
) -> np.ndarray:
    """The first ``count`` positive natural angular frequencies omega, closed-form method.

    Zeros of :func:`characteristic_determinant` (tip conditions imposed on the closed-form
    fundamental solution, root conditions give a 2 x 2 determinant), bracketed on a scan and
    refined by brentq to xtol 1e-14 (about 1e-12 relative or better). ``mu = 0`` is allowed.
    For ``root="hinged"`` the rigid-body rotation at omega = 0 is excluded.
    """
    _check(eps, mu, b2, root, count)
    return _find_roots(
        lambda w: characteristic_determinant(eps, mu, b2, w, root),
        lambda w: _phase_rate(eps, mu, b2, w),
        count,
        _omega_start(eps, mu, b2),
    )


def system_matrix(eps: float, mu: float, b2: float, omega: float) -> np.ndarray:
    """M(omega) of the first-order form y' = M y, y = (W, W', P, P'), of (*)."""
    w2 = omega * omega
    return np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [-eps * w2, 0.0, 0.0, 1.0],
            [0.0, 0.0, 0.0, 1.0],
            [0.0, -b2, b2 - mu * w2, 0.0],
        ]
    )


# Tip subspace {W'(0) = P(0), P'(0) = 0}, spanned by (1, 0, 0, 0) and (0, 1, 1, 0).
_TIP_BASIS = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 1.0], [0.0, 0.0]])
_ROOT_ROWS: dict[str, tuple[int, int]] = {"clamped": (0, 2), "hinged": (0, 3)}
# Index pairs (i < j) of the 2 x 2 minors m_ij = u_i v_j - u_j v_i of a 4 x 2 matrix [u, v].
_PAIRS = [(i, j) for i in range(4) for j in range(i + 1, 4)]
_PAIR_INDEX = {p: n for n, p in enumerate(_PAIRS)}


def _minors(y: np.ndarray) -> np.ndarray:
    """The six 2 x 2 minors (Plücker coordinates) of a 4 x 2 matrix, ordered as _PAIRS."""
    return np.array([y[i, 0] * y[j, 1] - y[j, 0] * y[i, 1] for i, j in _PAIRS])


def additive_compound(m: np.ndarray) -> np.ndarray:
    """The 6 x 6 second additive compound of a 4 x 4 matrix.

    If Y' = M Y then the minors obey m_ij' = sum_k (M_ik m_kj + M_jk m_ik), so
    expm(additive_compound(M)) is the exterior square of expm(M): it maps the minors of the
    tip basis straight to those of T Y without forming the exponentially large T Y itself.
    """
    out = np.zeros((6, 6))
    for row, (i, j) in enumerate(_PAIRS):
        for k in range(4):
            # M_ik m_kj and M_jk m_ik, with m antisymmetric (m_kk = 0, m_ba = -m_ab).
            for coeff, (p, q) in ((m[i, k], (k, j)), (m[j, k], (i, k))):
                if p != q and coeff != 0.0:
                    sign = 1.0 if p < q else -1.0
                    out[row, _PAIR_INDEX[(min(p, q), max(p, q))]] += sign * coeff
    return out


def shear_system_matrix(eps: float, mu: float, b2: float, omega: float) -> np.ndarray:
    """M(omega) in the variables z = (W, P, P', Q), Q = b2 (W' - P) the shear force.

    From (*): W' = P + Q / b2, P'' = -Q - mu w^2 P, Q' = b2 (W'' - P') = -a w^2 W. This is the
    constant similarity z = S^{-1} y of :func:`system_matrix`, whose entry b2 makes M highly
    non-normal (and expm inaccurate) for slender beams; here every entry stays bounded.
    """
    w2 = omega * omega
    return np.array(
        [
            [0.0, 1.0, 0.0, 1.0 / b2],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, -mu * w2, 0.0, -1.0],
            [-eps * b2 * w2, 0.0, 0.0, 0.0],
        ]
    )


# In z = (W, P, P', Q): the tip {Q(0) = 0, P'(0) = 0} is spanned by (1,0,0,0), (0,1,0,0).
_SHEAR_TIP_BASIS = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0]])
_SHEAR_ROOT_ROWS: dict[str, tuple[int, int]] = {"clamped": (0, 1), "hinged": (0, 2)}


def transfer_determinant(
    eps: float, mu: float, b2: float, omega: float, root: Root = "clamped", robust: bool = False
) -> float:
    """The transfer-matrix characteristic determinant, normalised (in [-1, 1], no poles).

    ``robust=False``: with T = expm(M(omega)) for y = (W, W', P, P') and Y the tip basis,
    the minor of the root rows of T Y divided by ||T Y||_F^2 > 0 (T invertible, Y of rank 2;
    |value| <= 1/2). The minor is a difference of products of size ~cosh(alpha)^2, so it
    loses accuracy like 1e-16 * cosh(alpha) where the real wavenumber alpha (below the
    cut-off) is large, and expm itself loses accuracy when b2 is large (slender beams).

    ``robust=True``: the same minor in the shear-force variables of
    :func:`shear_system_matrix`, taken from expm of the 6 x 6 additive compound applied to
    the minors of the tip basis (compound-matrix method), divided by the norm of the minor
    vector. Neither cancellation nor large entries: accurate to rounding.
    """
    if robust:
        m = shear_system_matrix(eps, mu, b2, omega)
        r0, r1 = _SHEAR_ROOT_ROWS[root]
        minors = scipy.linalg.expm(additive_compound(m)) @ _minors(_SHEAR_TIP_BASIS)
        return float(minors[_PAIR_INDEX[(r0, r1)]] / np.linalg.norm(minors))
    r0, r1 = _ROOT_ROWS[root]
    ty = scipy.linalg.expm(system_matrix(eps, mu, b2, omega)) @ _TIP_BASIS
    d = ty[r0, 0] * ty[r1, 1] - ty[r0, 1] * ty[r1, 0]
    return float(d / np.sum(ty * ty))


def frequencies_transfer_matrix(
    eps: float,
    mu: float,
    b2: float,
    root: Root = "clamped",
    count: int = 6,
    robust: bool = False,
) -> np.ndarray:
    """The first ``count`` positive natural frequencies from the transfer matrix expm(M).

    Independent of the closed-form solution: the boundary matrix is the root rows of
    expm(M(omega)) applied to the tip subspace (see :func:`transfer_determinant`). The plain
    form (``robust=False``) is accurate to ~1e-15 for moderate parameters such as the paper
    blade but degrades far below the cut-off and for slender beams (1e-10 at lam = 1e-2,
    1e-6 at lam = 1e-3 in the slender scaling); ``robust=True`` (shear-force variables and
    compound matrices) stays at rounding level. For ``root="hinged"`` omega = 0 is excluded.
    """
    _check(eps, mu, b2, root, count)
    return _find_roots(
        lambda w: transfer_determinant(eps, mu, b2, w, root, robust),
        lambda w: _phase_rate(eps, mu, b2, w),
        count,
        _omega_start(eps, mu, b2),
    )


def mode_shape(
    eps: float, mu: float, b2: float, omega: float, x: np.ndarray, root: Root = "clamped"
) -> tuple[np.ndarray, np.ndarray]:
    """(W(x), P(x)) of the mode at a natural frequency ``omega`` (closed form, unnormalised).

    The coefficients (c_u, c_v) are the null vector of the 2 x 2 boundary matrix, taken from
    its larger row.
    """
    s1, s2 = wavenumbers(eps, mu, b2, omega)
    q1, q2 = _q_pair(eps, mu, b2, omega)

    def fields(xx: np.ndarray | float) -> tuple[np.ndarray, ...]:
        c1, c2, z1, z2 = _C(s1, xx), _C(s2, xx), _S(s1, xx), _S(s2, xx)
        wu, wv = q2 * c1 - q1 * c2, s1 * z1 - s2 * z2
        pu, pv = q1 * q2 * (z1 - z2), q1 * c1 - q2 * c2
        dpu, dpv = q1 * q2 * (c1 - c2), q1 * s1 * z1 - q2 * s2 * z2
        return wu, wv, pu, pv, dpu, dpv

    wu, wv, pu, pv, dpu, dpv = (float(f) for f in fields(1.0))
    rows = np.array([[wu, wv], [pu, pv] if root == "clamped" else [dpu, dpv]])
    r = rows[int(np.argmax(np.linalg.norm(rows, axis=1)))]
    cu, cv = r[1], -r[0]
    wu_x, wv_x, pu_x, pv_x, _, _ = fields(np.asarray(x, dtype=float))
    return cu * wu_x + cv * wv_x, cu * pu_x + cv * pv_x


def _eb_clamped_free(beta: float) -> float:
    # cos(b) cosh(b) + 1 divided by cosh(b): bounded, one root in each [(n-1) pi, n pi].
    return float(np.cos(beta) + 1.0 / np.cosh(beta))


def _eb_hinged_free(beta: float) -> float:
    # (sin(b) cosh(b) - cos(b) sinh(b)) / cosh(b), i.e. tan(b) = tanh(b): one root in
    # each [n pi, n pi + pi/2], n >= 1 (the root b = 0 is the rigid rotation, excluded).
    return float(np.sin(beta) - np.cos(beta) * np.tanh(beta))


def euler_bernoulli_betas(root: Root = "clamped", count: int = 6) -> np.ndarray:
    """The roots beta_n > 0 of cos(b) cosh(b) = -1 (clamped-free) or tan(b) = tanh(b)."""
    _check(1.0, 0.0, 1.0, root, count)
    out = []
    for n in range(1, count + 1):
        if root == "clamped":
            lo, hi, f = (n - 1) * np.pi, n * np.pi, _eb_clamped_free
        else:
            lo, hi, f = n * np.pi, n * np.pi + 0.5 * np.pi, _eb_hinged_free
        out.append(scipy.optimize.brentq(f, lo, hi, xtol=_XTOL, rtol=_RTOL))
    return np.asarray(out)


def euler_bernoulli_frequencies(a: float, root: Root = "clamped", count: int = 6) -> np.ndarray:
    """Euler–Bernoulli frequencies omega_n = beta_n^2 / sqrt(a) of a w_tt + w_xxxx = 0.

    Clamped-free: cos(beta) cosh(beta) = -1; hinged-free (w = w_xx = 0 at the root):
    tan(beta) = tanh(beta), beta > 0 (the rigid rotation at omega = 0 is excluded).
    """
    if not a > 0:
        raise ValueError(f"need a > 0, got {a=}")
    return euler_bernoulli_betas(root, count) ** 2 / np.sqrt(a)


if __name__ == "__main__":  # pragma: no cover - a table for humans
    EPS, MU, B2 = 1.66843, 0.343080, 2.72205**2
    np.set_printoptions(precision=15)
    for r in ("clamped", "hinged"):
        for m in (MU, 0.0):
            print(r, f"mu={m}", frequencies(EPS, m, B2, r))  # type: ignore[arg-type]
        print(r, "EB", euler_bernoulli_frequencies(EPS * B2, r))  # type: ignore[arg-type]
