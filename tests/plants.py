"""Test plants shared by the kernel tests (tiny factories, no numerics of their own).

* :func:`generic_plant` — the generic test plant (docs/theory/numerical_methods.md §5):
  eps1 != eps2, n = 2, m = 2, every coefficient non-zero (so that every eps1/eps2 placement and
  every term of the kernel equations is exercised); :data:`GENERIC_K` its gain
  (eig(A + B K) = -1, -2).
* :func:`constant_plant` — constant c1, c2 and nothing else (n = 1), the closed-form case of
  docs/theory/controller_kernels.md §7, with :data:`CONSTANT_K` and the exact reference values of
  scripts/constant_case_exact.py.
* :func:`mu2_only_plant` — only mu2 != 0 and the X-path switched off (K = 0, A Hurwitz,
  p2 = 0), so k = l = 0 and p is the response to the moving point source alone
  (docs/theory/controller_kernels.md §7).
* :func:`blade_plant` — the paper's blade (Blade().mixed_system()) with K placing A + B K at -2.
"""

from __future__ import annotations

import numpy as np

from thermobeam.blade import Blade
from thermobeam.system import MixedSystem

GENERIC_K = np.array([[-3.0, -2.5]])

CONSTANT_K = np.array([[-2.0]])
#: Exact successive approximations in rational arithmetic, rounded to 10 decimals:
#: ``python scripts/constant_case_exact.py`` (20 sweeps, last change 5e-21; k(1,1) = -40/41
#: exactly, docs/theory/controller_kernels.md §7).
CONSTANT_REFERENCE = {"k(1,0)": -0.7572883046, "l(1,0)": 0.7260771314,
                      "k(1,1)": -0.9756097561, "gamma(1)": 1.5134270579}


def generic_plant() -> MixedSystem:
    """The generic test plant (docs/theory/numerical_methods.md §5; defined in tests/mms.py)."""
    from mms import generic_test_plant

    return generic_test_plant()


def constant_plant(c1: float = 1.5, c2: float = -1.0) -> MixedSystem:
    """eps1 = 4/5, eps2 = 5/4, constant c1, c2, A = 0, B = 1, C = 1/2, nothing else."""
    return MixedSystem(name="constant c1, c2", eps1=0.8, eps2=1.25, kappa0=1.0, q0=1.0, q1=1.0,
                       A=[[0.0]], B=[[1.0]], C=[[0.5]], p2=[[0.0]], q=[[1.0]], Ad=[[0.0]],
                       c1=c1, c2=c2)


def mu2_only_plant(mu2: float = 0.7, Dh: float = 0.5) -> MixedSystem:
    """Only mu2 != 0 (constant); eps2 kappa0 = Dh; X-path off (use K = 0)."""
    return MixedSystem(name="mu2 only", eps1=0.8, eps2=1.25, kappa0=Dh / 1.25, q0=1.0, q1=1.0,
                       A=[[-1.0]], B=[[1.0]], C=[[0.0]], p2=[[0.0]], q=[[1.0]], Ad=[[0.0]],
                       mu2=mu2)


def blade_plant() -> tuple[MixedSystem, np.ndarray]:
    """The blade in general form and K with A + B K = -2 (n = 1): K = (-2 - A)/B."""
    ms = Blade().mixed_system()
    K = np.array([[(-2.0 - ms.A[0, 0]) / ms.B[0, 0]]])
    return ms, K


def mu2_only_K() -> np.ndarray:
    """K = 0: with A = -1 Hurwitz and p2 = 0 the X-path is off (gamma = 0, k = l = 0)."""
    return np.array([[0.0]])


def f23_only_plant(f23: float = 0.3, Dh: float = 0.5) -> MixedSystem:
    """Only f23 != 0 (constant) and the X-path off (K = 0): k = l = 0, H = -f23 on y < x."""
    return MixedSystem(name="f23 only", eps1=0.8, eps2=1.25, kappa0=Dh / 1.25, q0=1.0, q1=1.0,
                       A=[[-1.0]], B=[[1.0]], C=[[0.0]], p2=[[0.0]], q=[[1.0]], Ad=[[0.0]],
                       f23=f23)


_CACHE: dict = {}


def solved(name: str, nx: int, **options):
    """Kernels of a named test plant, solved once per session (tests share the expensive solves)."""
    from thermobeam.kernels import solve_controller_kernels

    key = (name, nx, tuple(sorted(options.items())))
    if key not in _CACHE:
        system, K = {
            "generic": lambda: (generic_plant(), GENERIC_K),
            "constant": lambda: (constant_plant(), CONSTANT_K),
            "blade": blade_plant,
            "mu2": lambda: (mu2_only_plant(), mu2_only_K()),
            "f23": lambda: (f23_only_plant(), mu2_only_K()),
        }[name]()
        _CACHE[key] = solve_controller_kernels(system, K, nx=nx, **options)
    return _CACHE[key]


def generic_output_feedback_scenario(t_final: float = 24.0, dt_out: float = 0.05, **initial):
    """The generic plant as an output-feedback Scenario (nx = 24, kernels on 48): eig(A + B K)
    = -1, -2, c1bar = 3; Y~ at c0 - L_z = -3; eig(A - L_x C) = -3, -4; eig(A_d - L_d q) = -2, -3.
    ``initial`` overrides InitialData (default: d(0) = 0, observer offsets on X and d)."""
    from thermobeam.scenario import DesignParameters, InitialData, Scenario, SimulationSettings

    ini = dict(X0=(1.0, -0.5), d0=(0.0, 0.0), X_hat_offset=(0.5, 0.2),
               d_hat_offset=(0.3, -0.2))
    ini.update(initial)
    return Scenario(
        name="generic output feedback", general=generic_plant(),
        initial=InitialData(**ini),
        design=DesignParameters(c1bar=3.0, K_poles=(-1.0, -2.0), kernel_nx=48,
                                L_x_poles=(-3.0, -4.0), L_d_poles=(-2.0, -3.0), L_z_margin=3.0),
        simulation=SimulationSettings(nx=24, t_final=t_final, dt_out=dt_out))
