"""Exact controller kernels of the constant-coefficient test case, in rational arithmetic.

Independent reference for ``thermobeam.examples.CONSTANT_REFERENCE`` (used by
tests/test_kernels_controller.py, tests/test_kernels_power_series.py, scripts/kernel_tables.py).
Pure Python (``fractions``); nothing from thermobeam, numpy or the test suite is used.

Case (docs/theory/controller_kernels.md, section "A closed-form check"): eps1 = 4/5,
eps2 = 5/4, constant c1 = 3/2, c2 = -1, n = 1, A = 0, B = 1, C = 1/2, K = -2, every other
coefficient zero (so p = 0, Upsilon = 0).  With r = eps2/eps1 the kernel system reduces to

    k_x + k_y = r c1 l,   l_x - r l_y = c2 k          on 0 <= y <= x <= 1,
    l(x, x) = -c2/(1 + r),   k(x, 0) = r l(x, 0) - eps2 gamma(x) B,
    gamma'(x) = -r C l(x, 0),   gamma(0) = -K.

In the characteristic variables s = x - y, w = r x + y (x = (s + w)/(1 + r)):
k_x + k_y = (1 + r) k_w and l_x - r l_y = (1 + r) l_s, so

    l(s, w) = -c2/(1 + r) + (c2/(1 + r)) int_0^s k(s', w) ds'          (from the diagonal s = 0)
    gamma(x) = -K - r C int_0^x l(t, r t) dt                            (y = 0 is w = r s)
    k(s, w) = r l(s, r s) - eps2 gamma(s) B + (r c1/(1 + r)) int_{r s}^w l(s, w') dw'.

Successive approximations of this system map polynomials in (s, w) with rational coefficients
to polynomials with rational coefficients, so every iterate is computed exactly.  The
iteration is a Volterra map: the increments fall like C^m/m!; the script stops when the
evaluated quantities no longer change in 20 significant digits.

Run: ``python scripts/constant_case_exact.py`` (a few seconds).  Output (rounded to 10
decimals, as stored in thermobeam.examples.plants): k(1,0) = -0.7572883046, l(1,0) = 0.7260771314,
k(1,1) = -0.9756097561 (= -40/41 exactly), gamma(1) = 1.5134270579.
"""

from __future__ import annotations

from fractions import Fraction as Fr

EPS1, EPS2 = Fr(4, 5), Fr(5, 4)
C1, C2 = Fr(3, 2), Fr(-1)
B, C, K = Fr(1), Fr(1, 2), Fr(-2)
R = EPS2 / EPS1

Poly2 = dict  # {(i, j): coefficient of s^i w^j}
Poly1 = dict  # {i: coefficient of x^i}


def add2(a: Poly2, b: Poly2, scale: Fr = Fr(1)) -> Poly2:
    out = dict(a)
    for key, v in b.items():
        out[key] = out.get(key, Fr(0)) + scale * v
    return {key: v for key, v in out.items() if v != 0}


def int_s(a: Poly2) -> Poly2:
    """Antiderivative in s vanishing at s = 0."""
    return {(i + 1, j): v / (i + 1) for (i, j), v in a.items()}


def int_w(a: Poly2) -> Poly2:
    """Antiderivative in w vanishing at w = 0."""
    return {(i, j + 1): v / (j + 1) for (i, j), v in a.items()}


def on_wall(a: Poly2) -> Poly1:
    """a(s, r s) as a polynomial in s (the wall y = 0)."""
    out: Poly1 = {}
    for (i, j), v in a.items():
        out[i + j] = out.get(i + j, Fr(0)) + v * R**j
    return out


def lift(a: Poly1) -> Poly2:
    """A polynomial in s as a polynomial in (s, w)."""
    return {(i, 0): v for i, v in a.items() if v != 0}


def ev2(a: Poly2, s: Fr, w: Fr) -> Fr:
    return sum((v * s**i * w**j for (i, j), v in a.items()), Fr(0))


def ev1(a: Poly1, x: Fr) -> Fr:
    return sum((v * x**i for i, v in a.items()), Fr(0))


def sweep(k: Poly2) -> tuple[Poly2, Poly2, Poly1]:
    """One Gauss–Seidel sweep: l from k, gamma from the new l, k from the new l and gamma."""
    l = add2({(0, 0): -C2 / (1 + R)}, int_s(k), C2 / (1 + R))
    lw = on_wall(l)
    gamma: Poly1 = {i + 1: -R * C * v / (i + 1) for i, v in lw.items()}
    gamma[0] = gamma.get(0, Fr(0)) - K
    kb = {i: R * lw.get(i, Fr(0)) - EPS2 * gamma.get(i, Fr(0)) * B
          for i in set(lw) | set(gamma)}
    Lw = int_w(l)
    k_new = add2(lift(kb), Lw, R * C1 / (1 + R))
    k_new = add2(k_new, lift(on_wall(Lw)), -R * C1 / (1 + R))
    return k_new, l, gamma


def values(k: Poly2, l: Poly2, gamma: Poly1) -> dict[str, Fr]:
    # (x, y) = (1, 0): s = 1, w = r;  (1, 1): s = 0, w = 1 + r
    return {"k(1,0)": ev2(k, Fr(1), R), "l(1,0)": ev2(l, Fr(1), R),
            "k(1,1)": ev2(k, Fr(0), 1 + R), "gamma(1)": ev1(gamma, Fr(1))}


def solve(max_sweeps: int = 80, digits: int = 20) -> tuple[dict[str, Fr], int, float]:
    k: Poly2 = {}
    old = None
    tol = Fr(1, 10**digits)
    for m in range(1, max_sweeps + 1):
        k, l, gamma = sweep(k)
        new = values(k, l, gamma)
        if old is not None:
            change = max(abs(new[key] - old[key]) for key in new)
            if change < tol:
                return new, m, float(change)
        old = new
    raise RuntimeError("no convergence")


def main() -> None:
    vals, sweeps, change = solve()
    print(f"constant case, exact successive approximations: {sweeps} sweeps, "
          f"last change {change:.1e}")
    for key, v in vals.items():
        print(f"  {key:9s} = {float(v): .10f}   ({float(v):.16e})")
    assert vals["k(1,1)"] == Fr(-40, 41), vals["k(1,1)"]  # closed form, see the docstring
    print("  k(1,1) = -40/41 exactly")


if __name__ == "__main__":
    main()
