"""Small plants of the general class (gsz)–(gxd) with the design data used with them.

Each plant exists to exercise something the paper's blade cannot show, and the tests, the
scripts under ``scripts/`` and the benchmarks share these definitions (one place):

* :func:`generic_test_plant` — the generic test plant of docs/theory/numerical_methods.md §5:
  eps1 != eps2, c_z != 0, q1 != 1, n = 2, m = 2 and every coefficient function non-zero, so
  that every eps1/eps2 placement and every term of the kernel equations (K1)–(K7)
  (docs/theory/controller_kernels.md §4) and of the observer kernels (O1)–(O6)
  (docs/theory/observer.md §3) is exercised (the blade has eps1 = eps2, c_z = 0, g_i = 0, so
  several errata are invisible on it).  :data:`GENERIC_K` (eig(A + B K) = -1, -2) and
  :data:`GENERIC_C1BAR` are its design data; :func:`generic_output_feedback_scenario` its
  output-feedback scenario.
* :func:`constant_plant` — constant c1, c2 and nothing else (n = 1): the closed-form case of
  docs/theory/controller_kernels.md §7, with :data:`CONSTANT_K` and the exact values
  :data:`CONSTANT_REFERENCE` (``python scripts/constant_case_exact.py``).
* :func:`mu2_only_plant`, :func:`f23_only_plant` — only the point source mu2 (or only f23) and
  the X-path switched off (:func:`mu2_only_K`: K = 0, A Hurwitz, p2 = 0), so k = l = 0 and p is
  the response to that source alone (docs/theory/controller_kernels.md §7).
* :func:`blade_plant` — the paper's blade (docs/theory/blade_model.md §5) with K placing
  A + B K at -2, and :func:`blade_paper_initial_state`, the initial data of Sec. VI.
"""

from __future__ import annotations

import numpy as np

from thermobeam.model.blade import Blade
from thermobeam.model.system import MixedSystem
from thermobeam.runs.scenario import DesignParameters, InitialData, Scenario, SimulationSettings

#: Gain of the generic test plant, eig(A + B K) = -1, -2 (docs/theory/numerical_methods.md §5).
GENERIC_K = np.array([[-3.0, -2.5]])
#: c1bar of the generic test plant's state-feedback law (docs/theory/numerical_methods.md §5).
GENERIC_C1BAR = 3.0

#: Gain of the constant case (docs/theory/controller_kernels.md §7).
CONSTANT_K = np.array([[-2.0]])
#: Exact successive approximations in rational arithmetic, rounded to 10 decimals:
#: ``python scripts/constant_case_exact.py`` (20 sweeps, last change 5e-21; k(1,1) = -40/41
#: exactly, docs/theory/controller_kernels.md §7).
CONSTANT_REFERENCE = {"k(1,0)": -0.7572883046, "l(1,0)": 0.7260771314,
                      "k(1,1)": -0.9756097561, "gamma(1)": 1.5134270579}


def generic_test_plant_coefficients() -> dict:
    """The generic test plant of docs/theory/numerical_methods.md §5 as numbers and callables.

    eps1 != eps2 and every coefficient function non-zero on purpose (n = 2, m = 2).  ``cz`` is
    the scalar ``c_1`` of (gsz).  The gains used with it (:data:`GENERIC_K`,
    :data:`GENERIC_C1BAR`) are design data, not part of the plant.  The callables are the
    plant's own, independent of the :class:`MixedSystem` wrappers (the manufactured solution of
    :mod:`thermobeam.examples.manufactured` uses them).
    """
    return dict(
        eps1=0.8, eps2=1.25, kappa0=0.4, q0=1.1, q1=0.9, c0=0.6, cz=0.4,
        A=np.array([[0.0, 1.0], [1.0, -0.5]]), B=np.array([[0.0], [1.0]]),
        C=np.array([[1.0, 0.5]]), p2=np.array([[0.7, -0.3]]),
        Ad=np.array([[0.0, np.pi], [-np.pi, 0.0]]), q=np.array([[1.0, 0.5]]),
        c1=lambda x: 0.8 + 0.4 * x,
        c2=lambda x: -0.6 + 0.5 * np.sin(2 * x),
        g1=lambda x: 0.3 * np.cos(x),
        g2=lambda x: -0.2 + 0.3 * x,
        mu1=lambda x: 0.5 + 0.2 * x,
        mu2=lambda x: 0.7 - 0.3 * x**2,
        D1=lambda x: np.stack([0.2 * x, np.full_like(x, -0.1)], axis=-1),
        D2=lambda x: np.stack([np.full_like(x, 0.3), 0.2 * np.cos(x)], axis=-1),
        G1=lambda x: np.stack([np.full_like(x, 0.1), 0.2 * x], axis=-1),
        G2=lambda x: np.stack([0.25 - 0.1 * x, np.full_like(x, 0.15)], axis=-1),
        f11=lambda x, y: 0.3 * np.sin(x + y),
        f12=lambda x, y: 0.4 * (x - y) + 0.1,
        f13=lambda x, y: 0.2 * np.cos(x * y),
        f21=lambda x, y: -0.3 + 0.2 * x * y,
        f22=lambda x, y: 0.25 * np.exp(-(x - y)),
        f23=lambda x, y: 0.3 * np.sin(x - 2 * y),
    )


def generic_test_plant() -> MixedSystem:
    """The generic test plant (docs/theory/numerical_methods.md §5) as a :class:`MixedSystem`."""
    return MixedSystem(name="generic test plant",
                       **generic_test_plant_coefficients())


def generic_output_feedback_scenario(t_final: float = 24.0, dt_out: float = 0.05, **initial):
    """The generic test plant as an output-feedback :class:`~thermobeam.runs.scenario.Scenario`
    (Sec. IV-V on a plant where every term is active; docs/theory/observer.md): plant grid
    nx = 24, kernels on 48, eig(A + B K) = -1, -2, c1bar = 3; Y~ at c0 - L_z = -3;
    eig(A - L_x C) = -3, -4; eig(A_d - L_d q) = -2, -3.  ``initial`` overrides
    :class:`~thermobeam.runs.scenario.InitialData` (default: d(0) = 0, observer offsets on X and
    d)."""
    ini = dict(X0=(1.0, -0.5), d0=(0.0, 0.0), X_hat_offset=(0.5, 0.2),
               d_hat_offset=(0.3, -0.2))
    ini.update(initial)
    return Scenario(
        name="generic output feedback", general=generic_test_plant(),
        initial=InitialData(**ini),
        design=DesignParameters(c1bar=3.0, K_poles=(-1.0, -2.0), kernel_nx=48,
                                L_x_poles=(-3.0, -4.0), L_d_poles=(-2.0, -3.0), L_z_margin=3.0),
        simulation=SimulationSettings(nx=24, t_final=t_final, dt_out=dt_out))


def constant_plant(c1: float = 1.5, c2: float = -1.0) -> MixedSystem:
    """The constant case of docs/theory/controller_kernels.md §7: eps1 = 4/5, eps2 = 5/4, constant
    c1, c2, A = 0, B = 1, C = 1/2, nothing else (use :data:`CONSTANT_K`)."""
    return MixedSystem(name="constant c1, c2", eps1=0.8, eps2=1.25, kappa0=1.0, q0=1.0, q1=1.0,
                       A=[[0.0]], B=[[1.0]], C=[[0.5]], p2=[[0.0]], q=[[1.0]], Ad=[[0.0]],
                       c1=c1, c2=c2)


def mu2_only_K() -> np.ndarray:
    """K = 0: with A = -1 Hurwitz and p2 = 0 the X-path is off (gamma = 0, k = l = 0)."""
    return np.array([[0.0]])


def mu2_only_plant(mu2: float = 0.7, Dh: float = 0.5) -> MixedSystem:
    """Only mu2 != 0 (constant), eps2 kappa0 = Dh, the X-path off (use :func:`mu2_only_K`): p is
    the response to the moving point source of (kerP) alone (docs/theory/controller_kernels.md
    §7, where its series solution is derived)."""
    return MixedSystem(name="mu2 only", eps1=0.8, eps2=1.25, kappa0=Dh / 1.25, q0=1.0, q1=1.0,
                       A=[[-1.0]], B=[[1.0]], C=[[0.0]], p2=[[0.0]], q=[[1.0]], Ad=[[0.0]],
                       mu2=mu2)


def f23_only_plant(f23: float = 0.3, Dh: float = 0.5) -> MixedSystem:
    """Only f23 != 0 (constant) and the X-path off (K = 0, :func:`mu2_only_K`): k = l = 0,
    H = -f23 on y < x, the step source of docs/theory/controller_kernels.md §7."""
    return MixedSystem(name="f23 only", eps1=0.8, eps2=1.25, kappa0=Dh / 1.25, q0=1.0, q1=1.0,
                       A=[[-1.0]], B=[[1.0]], C=[[0.0]], p2=[[0.0]], q=[[1.0]], Ad=[[0.0]],
                       f23=f23)


def blade_plant() -> tuple[MixedSystem, np.ndarray]:
    """The paper's blade in general form (docs/theory/blade_model.md §5) and K with A + B K = -2
    (n = 1): K = (-2 - A)/B."""
    ms = Blade().mixed_system()
    K = np.array([[(-2.0 - ms.A[0, 0]) / ms.B[0, 0]]])
    return ms, K


def blade_paper_initial_state(plant, blade) -> np.ndarray:
    """The paper's Sec. VI initial data packed for ``plant`` (the blade in scaling (b),
    docs/theory/blade_model.md §5).

    z(0) = 1, X(0) = 2, xi(x,0) = 2 sin(2 pi x), eta(x,0) = 2 sin(2 pi x) in beam variables, i.e.
    eta_g(x,0) = eta/r0, d(0) = [S0, S0] (S0 = 7400), u(x,0) = (q d(0) + p2 X(0))(1 - x).  xi and
    eta violate (gsxib), (gsetab) at t = 0 (the boundary nodes take the boundary-condition values).
    """
    sy = plant.system
    S0 = 7400.0
    d0 = np.array([S0, S0])
    X0 = np.array([2.0])
    u0 = float(sy.q[0] @ d0 + sy.p2[0] @ X0)
    r0 = blade.r0
    return plant.initial_state(lambda x: 2 * np.sin(2 * np.pi * x),
                               lambda x: 2 * np.sin(2 * np.pi * x) / r0,
                               lambda x: u0 * (1 - x), 1.0, X0, d0)
