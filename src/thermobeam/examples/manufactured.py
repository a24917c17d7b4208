"""Method of manufactured solutions (MMS) for the full general form (gsz)–(gxd).

The oracle of the plant's convergence tests and of docs/convergence.md (measured orders,
docs/theory/numerical_methods.md §1 and §5).  The manufactured state
``(xi*, eta*, u*, z*, X*, d*)`` below is smooth (entire in x and t) and satisfies every boundary
condition of the paper *exactly*:

* (gxd)    ``d*(t) = expm(Ad t) d0``                         (no forcing needed in the d rows),
* (gsetab) ``eta*(0, t) = xi*(0, t) + C X*(t)``              (built into eta*, see below),
* (gxub)   ``u*(0, t) = q d*(t) + p2 X*(t)``, ``u*(1, t) = 0`` (built into u*),
* (gsxib)  ``xi*(1, t) = -q1 eta*(1, t) + q0 z*(t)``          (this *defines* z*).

Every field is a finite sum of separable terms ``phi_k(x) a_k(t)`` whose x- and t-derivatives are
coded by hand (checked against finite differences in tests/test_convergence.py).  Substituting
the manufactured state into (gsz)–(gsx), (gxu) gives the residual forcing ``F(x, t)`` that makes
it an exact solution of the forced plant

    dS/dt = A S + B U(t) + F(t)    (F restricted to the semi-discrete state nodes).

Independence from the library: the residual uses the analytic derivatives, the coefficient
callables of :func:`~thermobeam.examples.plants.generic_test_plant_coefficients` (not the
:class:`~thermobeam.model.system.MixedSystem` wrappers) and Volterra integrals
``int_0^{x_i} f(x_i, y) phi_k(y) dy`` computed by Gauss–Legendre quadrature of high order on
``[0, x_i]`` (cross-checked with ``scipy.integrate.quad`` in the tests); none of thermobeam's grid
matrices (``D_left``, ``D_right``, ``D2``, ``Q``) is used.  Because the integrands are entire, 40
Gauss points give the integrals to rounding.

The layout of the forcing vector is the one of :class:`thermobeam.plant.semidiscrete.StateLayout`
(xi at x_0..x_{N-1}, eta at x_1..x_N, u at x_1..x_{N-1}, z, X, d).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from thermobeam.examples.plants import generic_test_plant_coefficients
from thermobeam.model.system import MixedSystem
from thermobeam.numerics.grid import make_grid
from thermobeam.numerics.simulate import propagate
from thermobeam.plant.semidiscrete import SemiDiscretePlant

Fn = Callable[[np.ndarray], np.ndarray]


# --- separable building blocks ----------------------------------------------------------------
@dataclass(frozen=True)
class SpaceFn:
    """phi(x) with hand-coded phi' and phi''."""

    f: Fn
    df: Fn
    d2f: Fn


@dataclass(frozen=True)
class TimeFn:
    """a(t) with hand-coded a'(t); scalar t."""

    f: Callable[[float], float]
    df: Callable[[float], float]


def _const(v: float) -> Fn:
    return lambda x: np.full(np.shape(x), float(v))


ONE = SpaceFn(_const(1.0), _const(0.0), _const(0.0))
ONE_MINUS_X = SpaceFn(lambda x: 1.0 - x, _const(-1.0), _const(0.0))


def gauss_volterra(kernel, phi: Fn, x: np.ndarray, order: int = 40) -> np.ndarray:
    """``int_0^{x_i} kernel(x_i, y) phi(y) dy`` for every x_i, by Gauss–Legendre on [0, x_i]."""
    s, w = np.polynomial.legendre.leggauss(order)
    x = np.asarray(x, dtype=float)
    Y = 0.5 * x[:, None] * (s[None, :] + 1.0)  # nodes mapped to [0, x_i]
    Xb = np.broadcast_to(x[:, None], Y.shape)
    vals = np.asarray(kernel(Xb, Y), dtype=float) * phi(Y)
    return 0.5 * x * (vals @ w)


class _ExpmOrbit:
    """t -> expm(Ad t) d0, remembering the last evaluation (the forcing asks for it often)."""

    def __init__(self, Ad: np.ndarray, d0: np.ndarray):
        self.Ad, self.d0 = Ad, d0
        self._t, self._v = None, None

    def __call__(self, t: float) -> np.ndarray:
        if t != self._t:
            self._t, self._v = t, scipy.linalg.expm(self.Ad * t) @ self.d0
        return self._v.copy()


# --- the manufactured solution ----------------------------------------------------------------
class ManufacturedSolution:
    """A smooth exact solution of the forced general form on a given plant's coefficients.

    ``coeffs`` is a dict as returned by :func:`generic_test_plant_coefficients` (any plant with
    n = m = 2 and the same keys works).  Fields:

    * ``X*(t) = [0.5 + sin 1.3t, cos 0.7t - 0.2t]``,  ``d*(t) = expm(Ad t) [1, -0.5]``,
    * ``xi*  = cos(5x + 0.5)(1 + 0.5 sin t) + e^{1.5x} 0.4 cos 1.5t``,
    * ``eta* = (xi*(0,t) + C X*(t)) + sin(4.5x)(0.8 + 0.3 cos 2t) + x^2 0.5 sin 1.1t``,
    * ``u*   = (q d* + p2 X*)(1 - x) + sin(pi x)(0.6 + 0.2 sin 2t) + sin(3 pi x) 0.3 cos t``,
    * ``z*   = (xi*(1,t) + q1 eta*(1,t)) / q0``,
    * input ``U(t) = 0.2 + 0.7 sin 1.9t`` (used when the U channel is tested).
    """

    d0 = np.array([1.0, -0.5])

    def __init__(self, coeffs: dict, gauss_order: int = 40):
        self.c = c = coeffs
        self.gauss_order = gauss_order
        self.Xfn = TimeFn(lambda t: np.array([0.5 + np.sin(1.3 * t), np.cos(0.7 * t) - 0.2 * t]),
                          lambda t: np.array([1.3 * np.cos(1.3 * t), -0.7 * np.sin(0.7 * t) - 0.2]))
        Ad = np.asarray(c["Ad"], dtype=float)
        orbit = _ExpmOrbit(Ad, self.d0)
        self.dfn = TimeFn(orbit, lambda t: Ad @ orbit(t))
        self.Ufn = TimeFn(lambda t: 0.2 + 0.7 * np.sin(1.9 * t), lambda t: 1.33 * np.cos(1.9 * t))
        C, p2, q = (np.asarray(c[k], dtype=float)[0] for k in ("C", "p2", "q"))

        self.xi_terms = [
            (SpaceFn(lambda x: np.cos(5 * x + 0.5), lambda x: -5 * np.sin(5 * x + 0.5),
                     lambda x: -25 * np.cos(5 * x + 0.5)),
             TimeFn(lambda t: 1 + 0.5 * np.sin(t), lambda t: 0.5 * np.cos(t))),
            (SpaceFn(lambda x: np.exp(1.5 * x), lambda x: 1.5 * np.exp(1.5 * x),
                     lambda x: 2.25 * np.exp(1.5 * x)),
             TimeFn(lambda t: 0.4 * np.cos(1.5 * t), lambda t: -0.6 * np.sin(1.5 * t))),
        ]
        # (gsetab): the x-independent term carries xi*(0, t) + C X*(t); the others vanish at 0.
        eta_inflow = TimeFn(lambda t: self._at(self.xi_terms, 0.0, t) + C @ self.Xfn.f(t),
                            lambda t: self._at(self.xi_terms, 0.0, t, dt=True) + C @ self.Xfn.df(t))
        self.eta_terms = [
            (ONE, eta_inflow),
            (SpaceFn(lambda x: np.sin(4.5 * x), lambda x: 4.5 * np.cos(4.5 * x),
                     lambda x: -20.25 * np.sin(4.5 * x)),
             TimeFn(lambda t: 0.8 + 0.3 * np.cos(2 * t), lambda t: -0.6 * np.sin(2 * t))),
            (SpaceFn(lambda x: x**2, lambda x: 2 * x, _const(2.0)),
             TimeFn(lambda t: 0.5 * np.sin(1.1 * t), lambda t: 0.55 * np.cos(1.1 * t))),
        ]
        # (gxub): (1 - x) carries q d* + p2 X*; sin(k pi x) vanish at both ends.
        u_inflow = TimeFn(lambda t: q @ self.dfn.f(t) + p2 @ self.Xfn.f(t),
                          lambda t: q @ self.dfn.df(t) + p2 @ self.Xfn.df(t))
        pi = np.pi
        self.u_terms = [
            (ONE_MINUS_X, u_inflow),
            (SpaceFn(lambda x: np.sin(pi * x), lambda x: pi * np.cos(pi * x),
                     lambda x: -pi**2 * np.sin(pi * x)),
             TimeFn(lambda t: 0.6 + 0.2 * np.sin(2 * t), lambda t: 0.4 * np.cos(2 * t))),
            (SpaceFn(lambda x: np.sin(3 * pi * x), lambda x: 3 * pi * np.cos(3 * pi * x),
                     lambda x: -9 * pi**2 * np.sin(3 * pi * x)),
             TimeFn(lambda t: 0.3 * np.cos(t), lambda t: -0.3 * np.sin(t))),
        ]
        # (gsxib) defines z*.
        q0, q1 = c["q0"], c["q1"]
        self.zfn = TimeFn(
            lambda t: (self._at(self.xi_terms, 1.0, t)
                       + q1 * self._at(self.eta_terms, 1.0, t)) / q0,
            lambda t: (self._at(self.xi_terms, 1.0, t, dt=True)
                       + q1 * self._at(self.eta_terms, 1.0, t, dt=True)) / q0)

    # --- exact fields ---------------------------------------------------------------------------
    @staticmethod
    def _at(terms, x, t, *, dt: bool = False, dx: int = 0):
        x = np.asarray(x, dtype=float)
        out = np.zeros(x.shape)
        for phi, a in terms:
            sp = (phi.f, phi.df, phi.d2f)[dx](x)
            out = out + sp * (a.df(t) if dt else a.f(t))
        return out

    def xi(self, x, t):
        return self._at(self.xi_terms, x, t)

    def eta(self, x, t):
        return self._at(self.eta_terms, x, t)

    def u(self, x, t):
        return self._at(self.u_terms, x, t)

    def z(self, t) -> float:
        return float(self.zfn.f(t))

    def X(self, t) -> np.ndarray:
        return self.Xfn.f(t)

    def d(self, t) -> np.ndarray:
        return self.dfn.f(t)

    def U(self, t) -> float:
        return float(self.Ufn.f(t))

    def boundary_defects(self, t: float) -> dict[str, float]:
        """Residuals of the four boundary conditions at time t (zero to rounding)."""
        c = self.c
        C, p2, q = (np.asarray(c[k], dtype=float)[0] for k in ("C", "p2", "q"))
        return {
            "gsxib": float(self.xi(1.0, t) + c["q1"] * self.eta(1.0, t) - c["q0"] * self.z(t)),
            "gsetab": float(self.eta(0.0, t) - self.xi(0.0, t) - C @ self.X(t)),
            "gxub0": float(self.u(0.0, t) - q @ self.d(t) - p2 @ self.X(t)),
            "gxub1": float(self.u(1.0, t)),
        }

    def exact_state(self, layout, x: np.ndarray, t: float) -> np.ndarray:
        """The manufactured solution at time t packed like the semi-discrete state."""
        S = np.zeros(layout.size)
        S[layout.xi] = self.xi(x, t)[: layout.N]
        S[layout.eta] = self.eta(x, t)[1:]
        S[layout.u] = self.u(x, t)[1:-1]
        S[layout.z] = self.z(t)
        S[layout.X] = self.X(t)
        S[layout.d] = self.d(t)
        return S

    def exact_fields(self, x: np.ndarray, t: float) -> dict[str, np.ndarray]:
        """Full nodal fields (boundary nodes included) and ODE states at time t."""
        return {"xi": self.xi(x, t), "eta": self.eta(x, t), "u": self.u(x, t),
                "z": np.float64(self.z(t)), "X": self.X(t), "d": self.d(t)}

    # --- residual forcing -----------------------------------------------------------------------
    def forcing(self, layout, x: np.ndarray, *, with_U: bool = False
                ) -> Callable[[float], np.ndarray]:
        """Residual forcing ``F(t)`` on the state nodes of ``layout`` (nodes ``x``).

        ``with_U``: the run passes ``U=self.U`` to the simulator, so the z-row of F omits it
        (the input then enters through the plant's B column: the U channel is tested).
        """
        c, go = self.c, self.gauss_order
        x = np.asarray(x, dtype=float)
        N = layout.N
        if x.size != N + 1:
            raise ValueError("x must be the grid's N + 1 nodes")
        e1, e2, k0 = c["eps1"], c["eps2"], c["kappa0"]

        def stack(terms, kernels):
            """Per field: phi, phi', phi'' at the nodes and Volterra integrals, one row per term."""
            P = {"0": np.array([phi.f(x) for phi, _ in terms]),
                 "x": np.array([phi.df(x) for phi, _ in terms]),
                 "xx": np.array([phi.d2f(x) for phi, _ in terms])}
            for k in kernels:
                P[k] = np.array([gauss_volterra(c[k], phi.f, x, go) for phi, _ in terms])
            return P

        Pxi = stack(self.xi_terms, ("f12", "f22"))
        Peta = stack(self.eta_terms, ("f11", "f21"))
        Pu = stack(self.u_terms, ("f13", "f23"))
        xi0_row = np.array([phi.f(np.array(0.0)) for phi, _ in self.xi_terms])
        xi1_row = np.array([phi.f(np.array(1.0)) for phi, _ in self.xi_terms])
        c1, c2, g1, g2 = c["c1"](x), c["c2"](x), c["g1"](x), c["g2"](x)
        mu1, mu2 = c["mu1"](x), c["mu2"](x)
        D1, D2, G1, G2 = c["D1"](x), c["D2"](x), c["G1"](x), c["G2"](x)
        A, B = np.asarray(c["A"], float), np.asarray(c["B"], float)[:, 0]
        c0, cz = c["c0"], c["cz"]
        L = layout

        def coeffs_at(terms, t):
            return (np.array([float(a.f(t)) for _, a in terms]),
                    np.array([float(a.df(t)) for _, a in terms]))

        def F(t: float) -> np.ndarray:
            Xs, ds = self.X(t), self.d(t)
            a_xi, da_xi = coeffs_at(self.xi_terms, t)
            a_eta, da_eta = coeffs_at(self.eta_terms, t)
            a_u, da_u = coeffs_at(self.u_terms, t)
            xi, eta, u = a_xi @ Pxi["0"], a_eta @ Peta["0"], a_u @ Pu["0"]
            xi0, xi1 = float(a_xi @ xi0_row), float(a_xi @ xi1_row)
            # (gsxi): eps2 xi_t = xi_x + c2 eta + D2 X + V22 xi + g2 xi(0) + V21 eta + mu2 u
            #                     + V23 u + G2 d
            rhs_xi = (a_xi @ Pxi["x"] + c2 * eta + D2 @ Xs + a_xi @ Pxi["f22"] + g2 * xi0
                      + a_eta @ Peta["f21"] + mu2 * u + a_u @ Pu["f23"] + G2 @ ds)
            # (gseta): eps1 eta_t = -eta_x + c1 xi + D1 X + V12 xi + g1 xi(0) + V11 eta + mu1 u
            #                       + V13 u + G1 d
            rhs_eta = (-(a_eta @ Peta["x"]) + c1 * xi + D1 @ Xs + a_xi @ Pxi["f12"] + g1 * xi0
                       + a_eta @ Peta["f11"] + mu1 * u + a_u @ Pu["f13"] + G1 @ ds)
            r_xi = da_xi @ Pxi["0"] - rhs_xi / e2
            r_eta = da_eta @ Peta["0"] - rhs_eta / e1
            r_u = da_u @ Pu["0"] - k0 * (a_u @ Pu["xx"])  # (gxu)
            out = np.zeros(L.size)
            out[L.xi] = r_xi[:N]
            out[L.eta] = r_eta[1:]
            out[L.u] = r_u[1:-1]
            # (gsz): z' = c0 z + cz xi(1) + U
            rz = float(self.zfn.df(t)) - c0 * float(self.zfn.f(t)) - cz * xi1
            if with_U:
                rz -= self.U(t)
            out[L.z] = rz
            out[L.X] = self.Xfn.df(t) - A @ Xs - B * xi0  # (gsx)
            out[L.d] = 0.0  # (gxd) holds exactly for d* = expm(Ad t) d0
            return out

        return F


# --- one MMS run ------------------------------------------------------------------------------
def mms_error(kind: str, nx: int, *, T: float = 1.0, with_U: bool = True, rtol: float = 1e-12,
              atol: float = 1e-13, system: MixedSystem | None = None,
              coeffs: dict | None = None) -> dict:
    """Integrate the forced semi-discrete plant from the manufactured data to t = T.

    Returns the max-norm error at t = T against the manufactured solution at the nodes, over all
    full nodal fields (boundary nodes included) and the ODE states, and per field.
    """
    coeffs = coeffs or generic_test_plant_coefficients()
    system = system or MixedSystem(**coeffs)
    grid = make_grid(kind, nx)
    plant = SemiDiscretePlant(system, grid)
    ms = ManufacturedSolution(coeffs)
    S0 = ms.exact_state(plant.layout, grid.x, 0.0)
    F = ms.forcing(plant.layout, grid.x, with_U=with_U)
    traj = propagate(plant.A, plant.B, S0, T, T, U=ms.U if with_U else None, forcing=F,
                     method="ivp", options={"rtol": rtol, "atol": atol})
    num = plant.fields(traj.S[-1])
    ex = ms.exact_fields(grid.x, T)
    per = {k: float(np.max(np.abs(np.asarray(num[k]) - ex[k]))) for k in ex}
    return {"kind": kind, "nx": nx, "error": max(per.values()), "per_field": per}


def observed_orders(nxs, errors) -> list[float]:
    """log(e_k / e_{k+1}) / log(nx_{k+1} / nx_k) for consecutive pairs (nan where an error is 0)."""
    nxs, errors = np.asarray(nxs, float), np.asarray(errors, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        p = np.log(errors[:-1] / errors[1:]) / np.log(nxs[1:] / nxs[:-1])
    return [float(v) if np.isfinite(v) else float("nan") for v in p]
