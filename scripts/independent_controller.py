"""Independent second-order solver for the controller kernels, and the values the tests assert.

Run: ``python scripts/independent_controller.py`` (generic plant, about a minute on two cores)
or ``python scripts/independent_controller.py --blade`` (the paper's blade, coefficients from
scripts/blade_numbers.py).  Nothing from thermobeam or the test suite is imported.

What it reproduces (tests that cite this script):

* the direct law (U-dir) on the probe state of the generic test plant with K = [-3, -2.5],
  c1bar = 3: U = -24.90292 (tests/test_gains.py, `assert ud == approx(-24.90292, abs=2e-5)`);
* the three parts of the printed Appendix C error that need kernels, and the identity
  h2 + h4 = -g2(1)/eps2 (docs/theory/control_law.md); with the closed-form parts the printed
  n-route misses U-dir by -0.301 (tests/test_gains.py);
* the blade's kernel magnitudes gamma(1) ~ 2.1e4, k(1,0) ~ -7.2e4, l(1,0) ~ 2.0e4 for
  A + B K = -2 (tests/test_kernels_controller.py::test_blade_kernels_magnitudes_and_convergence).

Method (docs/theory/numerical_methods.md, "The independent second-order solvers"): uniform grid
x_i = y_i = i/N; the corrected kernel system (docs/theory/controller_kernels.md, (K1)-(K7))
solved by successive approximations:

* k along the grid diagonals, l along dy/dx = -eps2/eps1 from the diagonal (trapezoid rule,
  linear interpolation of the right-hand side between grid nodes);
* Volterra integrals by the trapezoid rule;
* p by discrete sine modes of the three-point Laplacian in y, each mode integrated exactly in x
  for a source that is linear in x over a step; the point source -mu2(x) delta(y - x) is the
  moving discrete delta (value -mu2/h at the node it passes); p_y(x, 0) by the one-sided
  second-order difference, with the right limit -mu2(0)/(eps2 kappa0) at x = 0;
* gamma, Upsilon by the trapezoid rule with the exact propagator expm(eps2 A h);
* inverse kernels at x = 1 from the resolvent identity
  rho(1,y) = k(1,y) + int_y^1 rho(1,s) k(s,y) ds.

Results on N = 50, 100, 200 and the Richardson value (order 2) are printed.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import scipy.linalg

sys.path.insert(0, str(Path(__file__).resolve().parent))
from independent_common import (
    GENERIC_C1BAR,
    GENERIC_K,
    Plant,
    characteristic_operator,
    generic_plant,
    plant_rates,
    probe_state,
    richardson,
    trapezoid_rows,
)


def volterra_kz(g: np.ndarray, F: np.ndarray, h: float) -> np.ndarray:
    """V[i, j] = int_{y_j}^{x_i} F(z, y_j) g(x_i, z) dz (trapezoid), F[m, j] = f(x_m, y_j)."""
    Fl = np.tril(F)  # F[m, j] for j <= m
    S = h * (np.tril(g) @ Fl)
    i = np.arange(g.shape[0])
    S -= 0.5 * h * (g * np.diag(F)[None, :] + g[i, i][:, None] * F)
    return np.tril(S)


class HeatSolver:
    """p_x = Dh p_yy + s(x, y), p = 0 at y = 0, 1 and x = 0, by discrete sine modes."""

    def __init__(self, N: int, Dh: float):
        self.N, self.h, self.Dh = N, 1.0 / N, Dh
        n = np.arange(1, N)
        j = np.arange(1, N)
        self.S = np.sin(np.pi * np.outer(n, j) / N)  # S[n, j]
        lam = Dh * (2.0 / self.h * np.sin(n * np.pi * self.h / 2.0)) ** 2
        e = np.exp(-lam * self.h)
        self.e = e
        self.phi1 = (1.0 - e) / lam
        self.phi2 = (self.h * self.phi1 - (1.0 - e * (1.0 + lam * self.h)) / lam**2) / self.h

    def solve(self, src: np.ndarray) -> np.ndarray:
        """src[i, j]: nodal source at (x_i, y_j), linear in x over each step."""
        N = self.N
        b = (2.0 / N) * src[:, 1:N] @ self.S.T  # modal sources, (N+1, N-1)
        a = np.zeros((N + 1, N - 1))
        for i in range(N):
            a[i + 1] = self.e * a[i] + b[i] * self.phi1 + (b[i + 1] - b[i]) * self.phi2
        p = np.zeros((N + 1, N + 1))
        p[:, 1:N] = a @ self.S
        return p


def solve_kernels(P: Plant, K: np.ndarray, N: int, tol: float = 1e-12, max_iter: int = 300):
    h = 1.0 / N
    x = np.linspace(0.0, 1.0, N + 1)
    X, Y = np.meshgrid(x, x, indexing="ij")
    low = Y <= X
    r, Dh = P.eps2 / P.eps1, P.eps2 * P.kappa0
    c1, c2, g1, g2, mu1, mu2 = (f(x) for f in (P.c1, P.c2, P.g1, P.g2, P.mu1, P.mu2))
    D1, D2, G1, G2 = (P.row(nm, x) for nm in ("D1", "D2", "G1", "G2"))
    f = {nm: getattr(P, nm)(X, Y) for nm in ("f11", "f12", "f13", "f21", "f22", "f23")}
    Lop = characteristic_operator(N, r)
    heat = HeatSolver(N, Dh)
    E = scipy.linalg.expm(P.eps2 * P.A * h)
    Ed = scipy.linalg.expm(P.eps2 * P.Ad * h)
    diag = np.arange(N + 1)

    def ode(F, M, start):
        """Row-vector ODE g' = g eps2 M + F(x), g(0) = start, trapezoid with expm."""
        out = np.zeros((N + 1, start.size))
        out[0] = start
        for i in range(N):
            out[i + 1] = out[i] @ M + 0.5 * h * (F[i] @ M + F[i + 1])
        return out

    k = np.zeros((N + 1, N + 1))
    l = np.zeros((N + 1, N + 1))
    change, it = np.inf, 0
    for it in range(1, max_iter + 1):  # noqa: B007 (the sweep count, returned)
        Rk = -f["f22"] + volterra_kz(k, f["f22"], h) + r * volterra_kz(l, f["f12"], h) \
            + r * c1[None, :] * l
        Rl = -f["f21"] + volterra_kz(k, f["f21"], h) + r * volterra_kz(l, f["f11"], h) \
            + c2[None, :] * k
        H = r * l * mu1[None, :] + k * mu2[None, :] - f["f23"] + volterra_kz(k, f["f23"], h) \
            + r * volterra_kz(l, f["f13"], h)
        Rk, Rl, H = (np.where(low, v, 0.0) for v in (Rk, Rl, H))
        # heat kernel: source 1_{y<x} H (half weight on the diagonal) - mu2 delta(y - x)
        src = np.where(Y < X, H, 0.0)
        src[diag, diag] = 0.5 * H[diag, diag] - mu2 / h
        p = heat.solve(src)
        py0 = (4.0 * p[:, 1] - p[:, 2]) / (2.0 * h)
        py0[0] = -mu2[0] / Dh  # right limit at x = 0
        # flux of p at the wall through the moment M = int (1 - y) p dy (exact identity
        # Dh p_y(x, 0) = Q(x) - M'(x), Q = int (1 - y) src dy); the M' part integrated by parts
        wy = np.full(N + 1, h)
        wy[[0, -1]] *= 0.5
        Mom = p @ (wy * (1.0 - x))
        Q = (src @ (wy * (1.0 - x)))
        Q += mu2 / h * (1.0 - x) * wy - mu2 * (1.0 - x)  # the delta exactly: -mu2 (1 - x)
        Fg = D2 - trapezoid_rows(k, D2, h) - r * trapezoid_rows(l, D1, h) \
            - r * l[:, [0]] * P.C[0][None, :] - Q[:, None] * P.p2[0][None, :] \
            + Mom[:, None] * (P.p2[0] @ (P.eps2 * P.A))[None, :]
        gamma = ode(Fg, E, -K[0]) + Mom[:, None] * P.p2[0][None, :]
        FU = G2 - trapezoid_rows(k, G2, h) - r * trapezoid_rows(l, G1, h) \
            - Q[:, None] * P.q[0][None, :] + Mom[:, None] * (P.q[0] @ (P.eps2 * P.Ad))[None, :]
        Ups = ode(FU, Ed, np.zeros(P.m)) + Mom[:, None] * P.q[0][None, :]
        k0 = r * l[:, 0] - P.eps2 * (gamma @ P.B)[:, 0] + trapezoid_rows(k, g2, h) \
            + r * trapezoid_rows(l, g1, h) - g2
        # l along its characteristics from the diagonal
        l_new = (Lop @ Rl.ravel()).reshape(N + 1, N + 1)
        foot = (r * X + Y) / (1.0 + r)
        l_new = np.where(low, l_new - P.eps1 * P.c2(foot) / (P.eps1 + P.eps2), 0.0)
        # k along the diagonals from y = 0
        k_new = np.zeros_like(k)
        for dd in range(N + 1):
            m = np.arange(N + 1 - dd)
            vals = Rk[dd + m, m]
            cum = np.concatenate([[0.0], np.cumsum(0.5 * h * (vals[1:] + vals[:-1]))])
            k_new[dd + m, m] = k0[dd] + cum
        scale = max(np.abs(k_new).max(), np.abs(l_new).max(), 1.0)
        change = max(np.abs(k_new - k).max(), np.abs(l_new - l).max()) / scale
        k, l = k_new, l_new
        if change < tol:
            break
    return dict(N=N, x=x, k=k, l=l, p=p, py0=py0, gamma=gamma, Ups=Ups, sweeps=it, change=change)


def trap(v: np.ndarray, h: float) -> float:
    return float(h * (v.sum(axis=0) - 0.5 * (v[0] + v[-1])))


def row_resolvent(k: np.ndarray, h: float) -> np.ndarray:
    """rho(1, y_j) from rho(1, y) = k(1, y) + int_y^1 rho(1, s) k(s, y) ds (trapezoid, backward)."""
    N = k.shape[0] - 1
    rho = np.zeros(N + 1)
    rho[N] = k[N, N]
    for j in range(N - 1, -1, -1):
        s = np.arange(j + 1, N)
        rhs = k[N, j] + h * (np.dot(rho[s], k[s, j]) + 0.5 * rho[N] * k[N, j])
        rho[j] = rhs / (1.0 - 0.5 * h * k[j, j])
    return rho


def law_values(P: Plant, K: np.ndarray, c1bar: float, sol: dict) -> dict:
    """(U-dir) on the probe state and the kernel-dependent parts of the Appendix C erratum."""
    N, x = sol["N"], sol["x"]
    h = 1.0 / N
    s = probe_state(P)
    xi_t, eta_t = plant_rates(P, s, x)
    k1, l1, p1 = sol["k"][N], sol["l"][N], sol["p"][N]
    g1, U1 = sol["gamma"][N], sol["Ups"][N]
    xi, eta, u = s.xi(x), s.eta(x), s.u(x)
    beta1 = xi[-1] + g1 @ s.X - trap(k1 * xi, h) - trap(l1 * eta, h) - trap(p1 * u, h) + U1 @ s.d
    xi0 = float(s.xi(np.array(0.0)))
    q0U = (-c1bar * beta1 + P.q1 * eta_t[-1] - (P.c0 + P.q0 * P.cz) * xi[-1]
           - P.c0 * P.q1 * eta[-1] - g1 @ (P.A @ s.X + P.B[:, 0] * xi0)
           + trap(k1 * xi_t, h) + trap(l1 * eta_t, h) + P.kappa0 * trap(p1 * s.u_yy(x), h)
           - U1 @ P.Ad @ s.d)
    out = {"U_dir": q0U / P.q0, "beta(1)": beta1, "gamma(1)": g1.copy(),
           "k(1,0)": k1[0], "l(1,0)": l1[0], "Upsilon(1)": U1.copy()}
    # inverse kernels at x = 1 (resolvent of k)
    k, l, p = sol["k"], sol["l"], sol["p"]
    rho1 = row_resolvent(k, h)
    w = np.full(N + 1, h)
    w[[0, -1]] *= 0.5
    lam1 = sol["gamma"][N] + (w * rho1) @ sol["gamma"]
    sigma1 = np.array([l[N, j] + trap(rho1[j:] * l[j:, j], h) if j < N else l[N, N]
                       for j in range(N + 1)])
    varrho1 = p[N] + (w * rho1) @ p
    h2 = rho1[0] / P.eps2 + lam1 @ P.B[:, 0] - trap(sigma1 * P.g1(x), h) / P.eps1
    h4 = -sigma1[0] / P.eps1
    out["h2+h4"] = h2 + h4
    out["dU_N10"] = -(2.0 * P.kappa0 / P.q0) * trap(varrho1 * s.u_yy(x), h)
    return out


def closed_form_parts(P: Plant) -> dict:
    """The parts of the printed-Appendix errors that need no kernel (docs/theory/control_law.md)."""
    s = probe_state(P)
    one = np.array([1.0])
    eta1 = float(s.eta(one)[0])
    xi0 = float(s.xi(np.array(0.0)))
    g2_1 = float(P.g2(one)[0])
    return {
        "dU_h3": -P.c0 * (1.0 - P.q1) * eta1 / P.q0,
        "dU_n4": -(P.q1 / (P.eps1 * P.q0)) * float(P.row("G1", one)[0] @ s.d),
        "dU_n5": (-g2_1 / P.eps2) * (1.0 - P.q1 / P.eps1) * xi0 / P.q0,
        "h2+h4 (closed form)": -g2_1 / P.eps2,
    }


def generic(Ns=(50, 100, 200)) -> None:
    P = generic_plant()
    res = {}
    for N in Ns:
        t0 = time.time()
        sol = solve_kernels(P, GENERIC_K, N)
        res[N] = law_values(P, GENERIC_K, GENERIC_C1BAR, sol)
        print(f"N = {N:4d}: {sol['sweeps']} sweeps, last change {sol['change']:.1e}, "
              f"{time.time() - t0:.1f} s", flush=True)
    keys = ["U_dir", "k(1,0)", "l(1,0)", "gamma(1)", "Upsilon(1)", "h2+h4", "dU_N10"]
    print(f"\n{'quantity':12s}" + "".join(f"{'N = ' + str(N):>28s}" for N in Ns)
          + f"{'Richardson':>28s}")
    for key in keys:
        vals = [np.atleast_1d(res[N][key]) for N in Ns]
        rich = richardson(vals[-2], vals[-1])
        print(f"{key:12s}" + "".join(f"{np.array2string(v, precision=7):>28s}" for v in vals)
              + f"{np.array2string(rich, precision=7):>28s}")
    cf = closed_form_parts(P)
    print("\nclosed-form parts of the printed Appendix errors:")
    for key, v in cf.items():
        print(f"  {key:22s} = {v:+.6f}")
    rich = {key: richardson(res[Ns[-2]][key], res[Ns[-1]][key]) for key in ("U_dir", "dU_N10")}
    total_n = cf["dU_h3"] + cf["dU_n4"] + cf["dU_n5"] + rich["dU_N10"]
    print(f"\nU-dir (Richardson)                       = {rich['U_dir']:.6f}")
    print(f"printed h-route - U-dir (h3 only)        = {cf['dU_h3']:+.5f}")
    print(f"printed n-route - U-dir (h3+n4+n5+N10)   = {total_n:+.5f}")


def blade(Ns=(48, 96, 192)) -> None:
    from blade_numbers import blade_plant

    P, K = blade_plant()
    res = {}
    for N in Ns:
        t0 = time.time()
        sol = solve_kernels(P, K, N)
        res[N] = np.array([sol["gamma"][N, 0], sol["k"][N, 0], sol["l"][N, 0]])
        print(f"N = {N:4d}: gamma(1) = {res[N][0]:.6e}, k(1,0) = {res[N][1]:.6e}, "
              f"l(1,0) = {res[N][2]:.6e} ({sol['sweeps']} sweeps, {time.time() - t0:.1f} s)",
              flush=True)
    rich = richardson(res[Ns[-2]], res[Ns[-1]])
    print(f"Richardson: gamma(1) = {rich[0]:.5e}, k(1,0) = {rich[1]:.5e}, l(1,0) = {rich[2]:.5e}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--blade", action="store_true", help="the paper's blade instead")
    ap.add_argument("--N", type=int, nargs="+", help="grids (default 50 100 200; blade 48 96 192)")
    a = ap.parse_args()
    if a.blade:
        blade(tuple(a.N) if a.N else (48, 96, 192))
    else:
        generic(tuple(a.N) if a.N else (50, 100, 200))
