"""The blade's derived numbers from Table I, by the closed forms of docs/theory/blade_model.md.

Independent reference for the numbers asserted in tests/test_blade.py
(``test_numbers_match_independent_closed_forms``, ``test_si_reading_of_disk_damping_uses_omega0``),
tests/test_scenario.py (the compatible heat profile) and docs/choices.md.  The numbers part is
pure Python (``math`` only); nothing from thermobeam is imported.  Each formula is the one
derived in docs/theory/blade_model.md, section named in the comment.

Run: ``python scripts/blade_numbers.py`` (prints every number; ``--omega0 W`` for another time
scale, e.g. 2253.43 or 2307.37 rad/s, next to the singular value c_s/L* = 2291.37 rad/s).
``blade_plant()`` returns the general-form coefficients as plain callables (numpy) for
scripts/independent_controller.py.
"""

from __future__ import annotations

import math

# Table I (SI) and the Sec. VI constants
E, G, RHO, A_STAR, I_STAR, K_SHEAR = 200e9, 77.5e9, 7833.0, 0.005, 0.00013876, 0.53066
L, R_STAR, J_STAR, ALPHA0, S0, BETA = 1.0, 0.5, 23.4375, 1.18e-5, 7400.0, 0.0897
KAPPA, Q = 1.0, (1.0, 1.0)
Q1, Q2, K1, K2, C_STAR = 1.0, 1.0, 1.0, 1.0, 5.0
X0_PAPER, D0_PAPER = 2.0, (S0, S0)  # initial data of Sec. VI


def eb_cantilever_root() -> float:
    """First root of cos(b) cosh(b) = -1 (bisection on [1.5, 2.5])."""
    f = lambda b: math.cos(b) * math.cosh(b) + 1.0
    lo, hi = 1.5, 2.5
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if f(lo) * f(mid) <= 0:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


def numbers(c_reading: str = "dimensionless", omega0: float | None = None) -> dict[str, float]:
    """Every derived number; ``omega0`` [rad/s] defaults to the Euler-Bernoulli cantilever one."""
    EI = E * I_STAR
    beta1 = eb_cantilever_root()
    if omega0 is None:
        omega0 = beta1**2 * math.sqrt(EI / (RHO * A_STAR * L**4))  # "open choices"
    rho = RHO * L**6 * omega0**2 / EI  # "Non-dimensionalisation" (same omega0 as t)
    Gnd = G * L**4 / EI
    A = A_STAR / L**2
    eps = rho / (K_SHEAR * Gnd)
    s = math.sqrt(eps)
    a = rho * A
    b = math.sqrt(a / eps)  # = sqrt(k' G A)
    J = J_STAR * omega0**2 * L / EI
    c = C_STAR if c_reading == "dimensionless" else C_STAR * omega0 * L / EI
    depth = math.sqrt(12.0 * I_STAR / A_STAR)  # rectangle with the given A*, I*
    I0_star = ALPHA0 * A_STAR * depth / 2.0
    I0 = I0_star * L / I_STAR
    Gamma = S0 / BETA
    a_r = (K1 + s * K2) / (2.0 * s)  # "Riemann variables"
    a_s = (K1 - s * K2) / (2.0 * s)
    phi1_1, phi2_1 = math.exp(a_s), math.exp(-a_r)
    r0 = (s + Q2) / (s - Q2)
    R = R_STAR / L
    out = {
        "omega0": omega0, "c_s": math.sqrt(K_SHEAR * G / RHO), "eps": eps, "sqrt_eps": s,
        "a": a, "b": b, "J": J, "c": c,
        "I0": I0, "Gamma": Gamma, "a_r": a_r, "a_s": a_s, "phi1(1)": phi1_1,
        "phi2(1)": phi2_1, "r0": r0,
        # "Mapping onto the general form" (scaling eta_g = eta/r0, U_g = U/J)
        "q1": r0 * phi1_1 / phi2_1, "q0": 2.0 * s * R / phi2_1,
        "A": Q1 / (s - Q2), "B": 1.0 / (s - Q2), "C": 2.0 * s * Q1 / (s + Q2),
        "c0": 2.0 * c / J, "p2": -Gamma, "I0*Gamma": I0 * Gamma,
        "c1(0)*c2(0)": (a_r / r0) * (r0 * a_s),
        # "Initial data": u(x, 0) = (q d(0) + p2 X(0)) (1 - x)
        "u0(0)": Q[0] * D0_PAPER[0] + Q[1] * D0_PAPER[1] - Gamma * X0_PAPER,
    }
    return out


def blade_plant():
    """The blade's general-form coefficients (scaling (b)) as plain callables, and K with
    A + B K = -2, for scripts/independent_controller.py (imports numpy and the script's Plant)."""
    import numpy as np
    from independent_common import Plant

    v = numbers()
    s, b, r0, I0, Gam = v["sqrt_eps"], v["b"], v["r0"], v["I0"], v["Gamma"]
    ar, as_ = v["a_r"], v["a_s"]
    phi1 = lambda x: np.exp(as_ * np.asarray(x, float))
    phi2 = lambda x: np.exp(-ar * np.asarray(x, float))
    q = np.array([Q])
    bh = 0.5 * b * b
    P = Plant(
        name="blade", eps1=s, eps2=s, kappa0=KAPPA, q0=v["q0"], q1=v["q1"], c0=v["c0"], cz=0.0,
        A=np.array([[v["A"]]]), B=np.array([[v["B"]]]), C=np.array([[v["C"]]]),
        p2=np.array([[-Gam]]), q=q, Ad=np.array([[0.0, np.pi], [-np.pi, 0.0]]),
        c1=lambda x: ar * phi2(x) / (r0 * phi1(x)),
        c2=lambda x: r0 * as_ * phi1(x) / phi2(x),
        mu1=lambda x: I0 / (r0 * phi1(x)),
        mu2=lambda x: I0 / phi2(x),
        D1=lambda x: (2 * I0 * Gam * np.cosh(b * x) / (r0 * phi1(x)))[..., None],
        D2=lambda x: (2 * I0 * Gam * np.cosh(b * x) / phi2(x))[..., None],
        G1=lambda x: (-2 * I0 * np.cosh(b * x) / (r0 * phi1(x)))[..., None] * q[0],
        G2=lambda x: (-2 * I0 * np.cosh(b * x) / phi2(x))[..., None] * q[0],
        f11=lambda x, y: -bh * np.cosh(b * (x - y)) * phi1(y) / phi1(x),
        f12=lambda x, y: bh * np.cosh(b * (x - y)) * phi2(y) / (r0 * phi1(x)),
        f13=lambda x, y: b * I0 * np.sinh(b * (x - y)) / (r0 * phi1(x)),
        f21=lambda x, y: -r0 * bh * np.cosh(b * (x - y)) * phi1(y) / phi2(x),
        f22=lambda x, y: bh * np.cosh(b * (x - y)) * phi2(y) / phi2(x),
        f23=lambda x, y: b * I0 * np.sinh(b * (x - y)) / phi2(x),
    )
    K = np.array([[(-2.0 - v["A"]) / v["B"]]])
    return P, K


def main() -> None:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--omega0", type=float, help="time scale omega0* in rad/s (default: the "
                    "Euler-Bernoulli cantilever frequency)")
    a = ap.parse_args()
    v = numbers(omega0=a.omega0)
    print("Blade, open choices: omega0 = " + ("Euler-Bernoulli" if a.omega0 is None else
          f"{a.omega0} rad/s") + ", c = 5 dimensionless:")
    for key, val in v.items():
        print(f"  {key:12s} = {val:.7g}")
    si = numbers("si", a.omega0)
    print("SI reading of c* = 5 N m s/rad:")
    print(f"  c            = {si['c']:.6g}")
    print(f"  c0           = {si['c0']:.6g}")


if __name__ == "__main__":
    main()
