"""Delay margins of full- and partial-reflection-cancellation laws on a 2x2 transport loop.

The plant (built here with numpy, independent of thermobeam's beam):

    u_t + u_x = 0,  v_t - v_x = 0  on x in [0, 1],  u(0, t) = q v(0, t),
    v(1, t) = rho u(1, t) + U(t),

with round-trip time T = 2.  Along the characteristics, a(t) = u(1, t) obeys
a(t) = u(0, t - 1) = q v(1, t - 2) = q rho a(t - T) + q U(t - T).

**The laws and their closed forms.**  With ``U(t) = -(rho - kappa) a(t - tau)`` (an input
delay tau) the reflection kept at x = 1 is kappa and

    a(t) = q rho a(t - T) - q (rho - kappa) a(t - T - tau),
    characteristic equation  1 = q e^{-sT} (rho - (rho - kappa) e^{-s tau}).

*Full cancellation* (kappa = 0, ``U = -rho u(1)``).  At tau = 0, v(1) = 0 and a(t) = 0 for
t >= T: finite-time stable, no spectrum at all.  For tau > 0, ``1 = q rho e^{-sT}(1 - e^{-s
tau})``.  A root with sigma = Re s > 0 has 1 <= |q rho| e^{-sigma T} (1 + e^{-sigma tau}) <
2 |q rho| e^{-sigma T}, so sigma < ln(2 |q rho|) / T.  That supremum is reached as tau -> 0:
for tau = T/m, z = e^{-s tau} solves the polynomial q rho z^m (1 - z) = 1 (exact roots), and
for m even and q rho > 1/2 it has a negative root z = -y, q rho y^m (1 + y) = 1 with y -> 1,
so sigma_m = -ln(y) / tau -> ln(2 q rho) / T > 0 (with Im s = pi / tau).  The exact delay
margin is 0.  From the loop transfer of the input channel, ``G(s) = -q rho e^{-sT}``, the
crossings e^{-i w tau} = 1 + 1/G(i w) sit at cos(w T) = 1 / (2 q rho), i.e. at
w_k = (theta + 2 pi k) / T (theta = arccos(1 / (2 q rho))) with tau_k = phi / w_k,
phi = -arg(1 - e^{i theta} / (q rho)) = 1.3503 (q rho = 0.8): tau_k -> 0 as k grows.

*Partial cancellation* (``U = -(rho - kappa) u(1)``, |q| (|rho| + |rho - kappa|) < 1).  On
Re s >= 0 the right side has modulus <= |q| (|rho| + |rho - kappa|) < 1: no root for any
tau, delay-independent stability, unbounded margin.  For the decay rate, a root satisfies
e^{sigma T} <= |q| (|rho| + |rho - kappa| e^{-sigma tau}); the rate bound sigma_b(tau) solving
this with equality lies in (ln(|q| (|rho| + |rho - kappa|)) / T, 0) and is *attained* at
every tau = T/m with m even (for q, rho, rho - kappa > 0: z = e^{-s tau} = -y gives
q y^m (rho + (rho - kappa) y) = 1, the same equation).  So ln(|q| (|rho| + |rho - kappa|)) / T
bounds the rate only as tau -> 0, not at a delay tau > 0: for q = 1, rho = 0.8, kappa = 0.7
it is -0.05268 while the exact rightmost root is -0.05253 at tau = 0.05, -0.05210 at 0.2,
-0.05124 at 0.5 and -0.04985 at tau = 1 (tested below against sigma_b instead).  The loop
transfer is ``G = -q (rho - kappa) e^{-sT} / (1 - q kappa e^{-sT})``, |G(i w)| <= 1/3 < 1/2,
so |1 + 1/G| >= 2 > 1: no Nyquist crossing at any frequency.

**The discretisation.**  Each equation is collocated on its own Chebyshev grid
(x_j = (1 - cos(pi j / N)) / 2) with its inflow condition imposed strongly (u_0 = q v_0
eliminated from the u-rows, v_N = rho u_N + U from the v-rows): 2N states.  Chosen because it
transports the band it resolves with no numerical damping at all (the transfer H(i w) of one
line equals e^{-i w} to 2e-6 for w <= 0.75 N at N = 16, to 1e-13 for w <= N from N = 64 on,
measured) and cuts off sharply above it (|H(i w)| < 0.3 at w = 2.5 N): the open-loop
reflection chain ln(q rho)/T + i pi k is exact on that band and the resolved part of the
loop behaves like the PDE.  The computed delay margin on grid N is then, to about 2 %, the
exact crossing delay tau_k = phi / w_k at the highest crossing frequency the grid transports
(w ~ 1.6..1.8 N), which -> 0 like 1/N.  Upwind differences would
damp like e^{-w^2 / (2N)} (resolved band ~ sqrt(N), a smeared cutoff); an all-pass shift
(diagonal Padé) keeps |e^{-i w}| = 1 at every frequency with the wrong phase, so its margin
would be decided by the delay line's resolution instead of the plant's.  The one measured
artefact: near its cutoff the Chebyshev line overshoots (max |H| = 1.0056, 1.0107, 1.0071,
1.0006, 1.0041 at N = 16, 24, 32, 36, 64), which puts the top of each chain up to 7.3e-3 to
the right of the exact line (5.4e-3, 7.3e-3, 3.9e-3 at N = 16, 24, 32; CUTOFF_SLACK below).

Independent truths: the closed forms above (polynomial roots for tau = T/m, the rate bound
sigma_b, the crossings tau_k), the resolvent-based Nyquist margin against the Chebyshev
delay-line spectrum, and the method-of-steps simulation (thermobeam.robustness.loops.simulate_loop,
which does not use the delay line).
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
import scipy.optimize

from thermobeam.robustness.loops import Implementation, LinearLoop, simulate_loop
from thermobeam.robustness.margins import (
    SEARCH_TO,
    cross_check,
    delay_implementation,
    delay_margin,
    delay_margin_nyquist,
)

Q, RHO, KAPPA = 1.0, 0.8, 0.7
T = 2.0
#: Plant grids of the margin scans (2N + 24 states: kept below ~100, where OpenBLAS starts
#: threading a dense eig and a loaded 2-core machine slows it 10-100x).
GRIDS = (16, 24, 32)
#: Full cancellation: the tau -> 0 limit of the rightmost root, ln(2 |q rho|) / T = 0.23500.
SIGMA_LIMIT = np.log(2 * abs(Q * RHO)) / T
#: Partial cancellation: the tau -> 0 rate bound ln(|q| (|rho| + |rho - kappa|)) / T.
SIGMA_SMALL_TAU = np.log(abs(Q) * (abs(RHO) + abs(RHO - KAPPA))) / T
#: Measured overshoot of the discrete chains near their cutoff (module docstring).
CUTOFF_SLACK = 1e-2


def cheb(N: int) -> tuple[np.ndarray, np.ndarray]:
    """Chebyshev points x_0 = 0 .. x_N = 1 and the differentiation matrix on [0, 1]."""
    j = np.arange(N + 1)
    x = (1 - np.cos(np.pi * j / N)) / 2
    c = np.where((j == 0) | (j == N), 2.0, 1.0) * (-1.0) ** j
    X = x[:, None] - x[None, :]
    D = np.outer(c, 1 / c) / (X + np.eye(N + 1))
    return x, D - np.diag(D.sum(axis=1))


def transport_plant(N: int, q: float = Q, rho: float = RHO) -> tuple[np.ndarray, np.ndarray]:
    """``S' = A S + B U`` on S = [u_1..u_N, v_0..v_{N-1}] (the inflow values eliminated)."""
    _, D = cheb(N)
    A = np.zeros((2 * N, 2 * N))
    B = np.zeros((2 * N, 1))
    u, v = slice(0, N), slice(N, 2 * N)
    A[u, u] = -D[1:, 1:]
    A[u, N] -= q * D[1:, 0]  # u_0 = q v_0
    A[v, v] = D[:-1, :-1]
    A[v, N - 1] += rho * D[:-1, -1]  # v_N = rho u_N + U
    B[v, 0] = D[:-1, -1]
    return A, B


@cache
def transport_loop(N: int, kappa: float = 0.0) -> LinearLoop:
    """State feedback ``U = -(rho - kappa) u_N`` (kappa = 0: full cancellation)."""
    A, B = transport_plant(N)
    F = np.zeros((1, 2 * N))
    F[0, N - 1] = -(RHO - kappa)
    return LinearLoop(f"transport-{N}-{kappa}", A, B, np.eye(2 * N), F, np.arange(2 * N))


def exact_rightmost(kappa: float, m: int) -> float:
    """Closed form: the largest Re s of 1 = q e^{-sT}(rho - (rho - kappa) e^{-s tau}) at
    tau = T/m, from the roots z = e^{-s tau} of q z^m (rho - (rho - kappa) z) = 1."""
    c = np.zeros(m + 2)
    c[0], c[1], c[-1] = -Q * (RHO - kappa), Q * RHO, -1.0
    z = np.roots(c).astype(complex)
    return float(np.max(-np.log(np.abs(z))) / (T / m))


def rate_bound(kappa: float, tau: float) -> float:
    """sigma_b(tau): e^{sigma T} = |q| (|rho| + |rho - kappa| e^{-sigma tau}) (< 0 when
    |q| (|rho| + |rho - kappa|) < 1); every root has Re s <= sigma_b."""
    f = lambda s: np.exp(s * T) - abs(Q) * (abs(RHO) + abs(RHO - kappa) * np.exp(-s * tau))
    return float(scipy.optimize.brentq(f, -1.0, 0.0, xtol=1e-14))


def rate(N: int, kappa: float, tau: float) -> float:
    return transport_loop(N, kappa).rate(Implementation(input_delay=tau))


def test_semidiscrete_plant_is_a_clean_neutral_chain():
    """Closed form: with U = 0 the spectrum is ln(q rho)/T + i pi k.  The discrete chain is
    exact on |Im s| < 0.75 N and nothing lies right of it beyond the cutoff overshoot; one
    transport line passes e^{-i w} undamped below 0.75 N and cuts off above 2.5 N."""
    sigma0 = np.log(Q * RHO) / T
    for N in GRIDS:
        A, _ = transport_plant(N)
        lam = np.linalg.eigvals(A)
        band = lam[(np.abs(lam.imag) < 0.75 * N) & (lam.real > -1.0)]
        k = np.round(band.imag / np.pi)
        assert band.size == 2 * int(0.75 * N / np.pi) + 1
        # measured: 3.7e-8, 2e-10, 1e-12 (N = 16, 24, 32)
        assert np.max(np.abs(band - (sigma0 + 1j * np.pi * k))) < 1e-6
        assert sigma0 < lam.real.max() < sigma0 + CUTOFF_SLACK
        _, D = cheb(N)
        H = lambda w, D=D, N=N: np.linalg.solve(1j * w * np.eye(N) + D[1:, 1:], -D[1:, 0])[-1]
        for w in (1.0, N / 2, 0.75 * N):
            assert abs(H(w) - np.exp(-1j * w)) < 1e-5
        assert abs(H(2.5 * N)) < 0.3  # measured 0.26, 0.24, 0.24


def test_full_cancellation_margin_is_the_highest_resolved_crossing_and_shrinks_to_zero():
    """Closed form: the exact margin is 0 (crossings tau_k = phi / w_k -> 0).  On each grid
    the spectral margin (Chebyshev delay line) and the Nyquist margin (resolvent) agree, sit
    at an exact crossing frequency w_k with tau* w* = phi, and shrink ~1/N (Nyquist alone
    also on N = 64, whose spectral scan is slow on a loaded machine)."""
    r = Q * RHO
    theta = np.arccos(1 / (2 * r))
    phi = -np.angle(1 - np.exp(1j * theta) / r)
    assert phi == pytest.approx(1.35026, abs=1e-5)
    margins = []
    for N in (*GRIDS, 64):
        lp = transport_loop(N)
        assert lp.rate() < -3.0  # finite-time stable: no chain (exact: no spectrum)
        ny = delay_margin_nyquist(lp)
        if N in GRIDS:
            b = delay_margin(lp)
            assert b.status == "found"
            assert ny.value == pytest.approx(b.value, rel=0.02)  # measured <= 0.22 %
        # measured: tau* w* / phi - 1 = -1.2 %, -2.2 %, +2.0 %, -1.0 %
        assert ny.value * ny.frequency == pytest.approx(phi, rel=0.04)
        k = round((T * ny.frequency - theta) / (2 * np.pi))
        assert ny.frequency == pytest.approx((theta + 2 * np.pi * k) / T, rel=0.01)
        margins.append(ny.value)
    # measured: 0.0521, 0.0346, 0.0256, 0.0118 at N = 16, 24, 32, 64 (~1/N)
    ratios = np.array(margins[:-1]) / np.array(margins[1:])
    assert np.all(ratios > 1.25), margins
    assert margins[0] / margins[-1] > 3.5, margins


def test_full_cancellation_rightmost_root_tends_to_ln_2qrho_over_T():
    """Closed form: the rightmost root at tau = T/m (polynomial roots), which is below
    ln(2 |q rho|)/T by O(tau).  At tau = 0.05 the grids converge to it; refining tau and
    the grid together the rate tends to ln(2 |q rho|)/T = 0.23500."""
    m = 40
    exact = exact_rightmost(0.0, m)
    assert exact == pytest.approx(0.232109, abs=1e-6)
    assert 0 < SIGMA_LIMIT - exact < 3e-3
    errors = [abs(rate(N, 0.0, T / m) - exact) for N in (16, 32, 64)]
    # measured: 0.249, 0.0175, 7e-14 (the root's frequency pi/tau = 63 is resolved at N = 64)
    assert errors[0] > errors[1] > errors[2]
    assert errors[0] > 0.2 and errors[2] < 1e-5
    gaps = []
    for m, N in ((20, 32), (40, 64), (80, 128)):  # tau = 0.1, 0.05, 0.025
        sigma = rate(N, 0.0, T / m)
        assert sigma == pytest.approx(exact_rightmost(0.0, m), abs=1e-5)
        gaps.append(SIGMA_LIMIT - sigma)
    # measured: 5.7e-3, 2.9e-3, 1.5e-3 (O(tau))
    assert 0 < gaps[2] < gaps[1] < gaps[0] < 6e-3
    assert gaps[2] < 2e-3


def test_partial_cancellation_is_stable_for_every_delay():
    """Closed form: no root on Re s >= 0 for any tau, roots at Re s <= sigma_b(tau) (attained
    at tau = T/m, m even), |G| <= 1/3 (no Nyquist crossing).  The search finds no crossing up to
    tau = 1 on any grid, the Nyquist scan finds none, and the rightmost roots match the exact
    ones; the method of steps decays at the closed-form rate at tau = 1."""
    assert abs(Q) * (abs(RHO) + abs(RHO - KAPPA)) < 1
    assert np.isclose(SIGMA_SMALL_TAU, np.log(0.9) / 2)
    for N in GRIDS:
        lp = transport_loop(N, KAPPA)
        b = delay_margin(lp)
        assert b.status == "stable-throughout" and b.lower == SEARCH_TO, b.status
        taus, rates = np.array(b.rates).T
        assert np.all(rates < -0.04)
        excess = rates - np.array([rate_bound(KAPPA, t) for t in taus])
        assert np.max(excess) < CUTOFF_SLACK  # measured 4.5e-3, 2.0e-3, 3.2e-3 (cutoff overshoot)
        assert delay_margin_nyquist(lp).value is None
    for m in (10, 4, 2):  # tau = 0.2, 0.5, 1.0
        tau = T / m
        exact = exact_rightmost(KAPPA, m)
        # the rate bound is attained (m even), right of its small-tau value -0.05268
        assert exact == pytest.approx(rate_bound(KAPPA, tau), abs=1e-9)
        assert SIGMA_SMALL_TAU < exact < 0
        # measured: 2e-15, 9e-15, 4.2e-6 (the delay line's 24 nodes at tau = 1)
        assert rate(GRIDS[-1], KAPPA, tau) == pytest.approx(exact, abs=1e-5)
    assert exact_rightmost(KAPPA, 2) > SIGMA_SMALL_TAU + 2e-3
    x, _ = cheb(16)
    z0 = np.r_[np.sin(np.pi * x[1:]), np.cos(np.pi * x[:-1])]
    tr = simulate_loop(transport_loop(16, KAPPA), Implementation(input_delay=1.0), z0, 120.0)
    assert tr.rate == pytest.approx(rate_bound(KAPPA, 1.0), abs=2e-3)  # measured: 6e-5


def test_simulation_brackets_the_full_cancellation_margin():
    """Second method: the method of steps (no delay line) decays at 0.8x the spectral margin
    and grows at 1.25x, at the rates of the delay-line spectrum, on a fixed grid (N = 16)."""
    lp = transport_loop(16)
    b = delay_margin(lp, rtol=1e-3)
    assert b.status == "found"
    x, _ = cheb(16)
    z0 = np.r_[np.sin(np.pi * x[1:]), np.cos(np.pi * x[:-1])]
    c = cross_check(lp, lambda t: delay_implementation("input", t, 24), b.value, z0, 60.0,
                    substeps=20)
    assert c.passed
    # measured: -0.0952 and +0.0870, equal to the spectral rates to 1.1e-4
    assert c.below_rate < -0.05 and c.above_rate > 0.05
    assert c.below_rate == pytest.approx(lp.rate(Implementation(input_delay=c.below)), abs=2e-3)
    assert c.above_rate == pytest.approx(lp.rate(Implementation(input_delay=c.above)), abs=2e-3)
