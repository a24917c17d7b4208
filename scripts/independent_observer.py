"""Independent second-order solver for the observer kernels phi, psi, M and the gains.

Run: ``python scripts/independent_observer.py`` (a few seconds).  Nothing from thermobeam or
the test suite is imported.

What it reproduces (tests that cite this script), for the generic test plant with L_z = 2:

* Gamma^z = 6.9058, Gamma^eta(0) = 0.6122, Gamma^xi(1) = 6.2055 with the corrected diagonal
  phi(x, x) = eps2 c1/(eps1 + eps2), and 7.0386, 0.4998, 6.4317 with the printed (phib)
  (tests/test_kernels_observer.py::test_gains_test_plant_match_independent_solver,
  ::test_printed_diagonal_violates_corrected_O2);
* L_d for the paper's q = [1 1], A_d = [[0, pi], [-pi, 0]] and poles {-2, -3} in closed form,
  [(5 + pi - 6/pi)/2, (5 - pi + 6/pi)/2] = [3.115867, 1.884133]
  (tests/test_kernels_observer.py::test_blade_design_and_spectrum).

Method (docs/theory/observer.md, docs/theory/numerical_methods.md): uniform grid of
D = {0 <= y <= x <= 1}; phi along dy/dx = -eps1/eps2 from the diagonal, psi along x - y = const
from x = 1 with psi(1, y) = -q1 phi(1, y) + q0 M(y), M backwards from M(1) = eps2 (L_z/q0 + cz)
by M' = -eps2 (c0 + cz q0) M + eps2 cz q1 phi(1, x) (trapezoid with the exact exponential);
trapezoid rules and linear interpolation throughout; successive approximations; Richardson
extrapolation (order 2) of N = 50, 100, 200.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from independent_common import Plant, characteristic_operator, generic_plant, richardson


def volterra_xz(F: np.ndarray, g: np.ndarray, h: float) -> np.ndarray:
    """V[i, j] = int_{y_j}^{x_i} F(x_i, z) g(z, y_j) dz (trapezoid), F[i, m] = f(x_i, z_m)."""
    S = h * (np.tril(F) @ np.tril(g))
    S -= 0.5 * h * (F * np.diag(g)[None, :] + np.diag(F)[:, None] * g)
    return np.tril(S)


def solve(P: Plant, L_z: float, N: int, diagonal: str = "corrected", tol: float = 1e-13,
          max_iter: int = 500) -> dict:
    h = 1.0 / N
    x = np.linspace(0.0, 1.0, N + 1)
    X, Y = np.meshgrid(x, x, indexing="ij")
    low = Y <= X
    rp = P.eps1 / P.eps2
    num = P.eps2 if diagonal == "corrected" else P.eps1
    f = {nm: getattr(P, nm)(X, Y) for nm in ("f11", "f12", "f21", "f22")}
    c1, c2 = P.c1(x), P.c2(x)
    Lop = characteristic_operator(N, rp)
    a = -P.eps2 * (P.c0 + P.cz * P.q0)
    e = math.exp(-a * h)
    phi = np.zeros((N + 1, N + 1))
    psi = np.zeros((N + 1, N + 1))
    change, it = np.inf, 0
    for it in range(1, max_iter + 1):  # noqa: B007 (the sweep count, returned)
        # M from phi(1, .): M' = a M + b(x), b = eps2 cz q1 phi(1, x), backwards from x = 1
        bM = P.eps2 * P.cz * P.q1 * phi[N]
        M = np.zeros(N + 1)
        M[N] = P.eps2 * (L_z / P.q0 + P.cz)
        for i in range(N - 1, -1, -1):
            M[i] = e * M[i + 1] - 0.5 * h * (bM[i] + e * bM[i + 1])
        top = -P.q1 * phi[N] + P.q0 * M  # psi(1, y)
        Fpsi = -f["f22"] - c2[:, None] * phi - volterra_xz(f["f22"], psi, h) \
            - volterra_xz(f["f21"], phi, h)
        Fphi = f["f12"] + c1[:, None] * psi + volterra_xz(f["f12"], psi, h) \
            + volterra_xz(f["f11"], phi, h)
        Fpsi, Fphi = (np.where(low, v, 0.0) for v in (Fpsi, Fphi))
        psi_new = np.zeros_like(psi)
        for dd in range(N + 1):
            m = np.arange(N + 1 - dd)
            vals = Fpsi[dd + m, m]
            # int from node m to the top node (N, N - dd) along the diagonal
            seg = 0.5 * h * (vals[1:] + vals[:-1])
            tail = np.concatenate([np.cumsum(seg[::-1])[::-1], [0.0]])
            psi_new[dd + m, m] = top[N - dd] - tail
        foot = (rp * X + Y) / (1.0 + rp)
        phi_new = (Lop @ Fphi.ravel()).reshape(N + 1, N + 1) \
            + num * P.c1(foot) / (P.eps1 + P.eps2)
        phi_new = np.where(low, phi_new, 0.0)
        scale = max(np.abs(phi_new).max(), np.abs(psi_new).max(), 1.0)
        change = max(np.abs(phi_new - phi).max(), np.abs(psi_new - psi).max()) / scale
        phi, psi = phi_new, psi_new
        if change < tol:
            break
    # M consistent with the final phi
    bM = P.eps2 * P.cz * P.q1 * phi[N]
    M = np.zeros(N + 1)
    M[N] = P.eps2 * (L_z / P.q0 + P.cz)
    for i in range(N - 1, -1, -1):
        M[i] = e * M[i + 1] - 0.5 * h * (bM[i] + e * bM[i + 1])
    gains = np.array([M[0] / P.eps2, rp * phi[0, 0] + float(P.g1(np.array(0.0))),
                      psi[N, 0] + float(P.g2(np.array(1.0)))])
    return {"gains": gains, "sweeps": it, "change": change}


def L_d_closed_form(omega: float = math.pi, poles=(-2.0, -3.0)) -> tuple[float, float]:
    """L_d = [a, b]^T with eig(A_d - L_d q) = poles for A_d = [[0, w], [-w, 0]], q = [1 1]:
    trace -(a + b) = p1 + p2 and det w^2 + w (b - a) = p1 p2."""
    s, pr = -(poles[0] + poles[1]), poles[0] * poles[1]
    diff = (pr - omega**2) / omega  # b - a
    return (s - diff) / 2.0, (s + diff) / 2.0


def main() -> None:
    P = generic_plant()
    L_z = 2.0
    for diagonal in ("corrected", "printed"):
        res = {}
        for N in (50, 100, 200):
            t0 = time.time()
            out = solve(P, L_z, N, diagonal)
            res[N] = out["gains"]
            print(f"{diagonal:9s} N = {N:3d}: Gamma^z, Gamma^eta(0), Gamma^xi(1) = "
                  f"{np.array2string(out['gains'], precision=7)} ({out['sweeps']} sweeps, "
                  f"{time.time() - t0:.1f} s)", flush=True)
        rich = np.array2string(richardson(res[100], res[200]), precision=6)
        print(f"{diagonal:9s} Richardson:  {rich}")
    e1, e2, c10, g10 = P.eps1, P.eps2, float(P.c1(np.array(0.0))), float(P.g1(np.array(0.0)))
    print(f"closed form Gamma^eta(0) = eps1 c1(0)/(eps1 + eps2) + g1(0) = "
          f"{e1 * c10 / (e1 + e2) + g10:.6f}; printed (phib): "
          f"{(e1 / e2) * e1 * c10 / (e1 + e2) + g10:.6f}")
    a, b = L_d_closed_form()
    print(f"L_d (q = [1 1], A_d = [[0, pi], [-pi, 0]], poles -2, -3) = [{a:.6f}, {b:.6f}]")


if __name__ == "__main__":
    main()
