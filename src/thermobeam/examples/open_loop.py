"""The blade's open loop: its rightmost eigenvalues and the growth of a simulated trajectory.

The oracles of the open-loop rows of docs/convergence.md (spectrum against nx, growth rate of
log|X(t)| against the rightmost eigenvalue: two different computations of the same number) and
of tests/test_convergence.py; the blade is the paper's (docs/theory/blade_model.md §5), its
initial data those of Sec. VI (:func:`~thermobeam.examples.plants.blade_paper_initial_state`).
"""

from __future__ import annotations

import numpy as np

from thermobeam.examples.plants import blade_paper_initial_state
from thermobeam.model.blade import Blade
from thermobeam.numerics.grid import make_grid
from thermobeam.numerics.simulate import propagate
from thermobeam.plant.semidiscrete import SemiDiscretePlant


def blade_rightmost(kind: str, nx: int, k: int = 3) -> np.ndarray:
    """The k rightmost eigenvalues of the blade's open loop without d (upper half-plane members
    of complex pairs only), sorted by decreasing real part."""
    plant = SemiDiscretePlant(Blade().mixed_system(), make_grid(kind, nx))
    ev = np.linalg.eigvals(plant.without_d())
    ev = ev[ev.imag >= -1e-9 * np.abs(ev).max()]
    return ev[np.argsort(-ev.real)][:k]


def blade_open_loop_growth(kind: str, nx: int, T: float = 10.0, dt_out: float = 0.05) -> dict:
    """Simulate the blade's open loop from the paper's data with the exact propagator and fit
    log|X(t)| on [T/2, T]; compare with the rightmost eigenvalue of the full operator."""
    blade = Blade()
    plant = SemiDiscretePlant(blade.mixed_system(), make_grid(kind, nx))
    S0 = blade_paper_initial_state(plant, blade)
    traj = propagate(plant.A, plant.B, S0, T, dt_out, method="expm")
    X = traj.S[:, plant.layout.X][:, 0]
    late = traj.t >= T / 2 - 1e-12
    slope = float(np.polyfit(traj.t[late], np.log(np.abs(X[late])), 1)[0])
    ev = np.linalg.eigvals(plant.A)
    lam = float(ev[np.argmax(ev.real)].real)
    return {"kind": kind, "nx": nx, "T": T, "rate": slope, "eigenvalue": lam,
            "rel_diff": (slope - lam) / lam, "X_T": float(X[-1]), "X": X, "t": traj.t}
