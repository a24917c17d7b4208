"""Run a scenario: grid -> semi-discrete plant -> initial state -> propagation -> Results."""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Callable

import numpy as np

from .errors import ParameterError, SimulationBlowUp
from .control import c1bar_sufficient_bound, design_state_feedback
from .grid import make_grid
from .results import Results
from .scenario import Scenario
from .semidiscrete import SemiDiscretePlant
from .simulate import propagate

LOOPS = ("open", "state-feedback")


def build_plant(scenario: Scenario, nx: int | None = None,
                discretisation: str | None = None) -> SemiDiscretePlant:
    """The scenario's semi-discrete plant on its (or the given) grid."""
    sim = scenario.simulation
    grid = make_grid(discretisation or sim.discretisation, nx if nx is not None else sim.nx)
    return SemiDiscretePlant(scenario.system, grid)


def rightmost_eigenvalue(A: np.ndarray) -> float:
    """Real part of the rightmost eigenvalue of ``A``."""
    return float(np.linalg.eigvals(A).real.max())


def simulate_scenario(
    scenario: Scenario,
    loop: str = "open",
    *,
    t_final: float | None = None,
    dt_out: float | None = None,
    nx: int | None = None,
    discretisation: str | None = None,
    method: str | None = None,
    U: Callable[[float], float] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Results:
    """Simulate ``scenario``.

    ``loop='open'`` applies U = 0 unless an input signal ``U(t)`` (general-form units, U_g) is
    given; ``loop='state-feedback'`` closes the loop with the backstepping law of Sec. III
    designed from ``scenario.design``.  Unspecified settings come from ``scenario.simulation``.
    """
    if loop not in LOOPS:
        raise ParameterError("loop", f"must be one of {LOOPS} in this version "
                             "(the output-feedback loop comes with the observer)", loop)
    if loop != "open" and U is not None:
        raise ParameterError("U", "an input signal is only for the open loop")
    sim = replace(
        scenario.simulation,
        **{k: v for k, v in dict(t_final=t_final, dt_out=dt_out, nx=nx,
                                 discretisation=discretisation, method=method).items()
           if v is not None},
    )
    scenario = replace(scenario, simulation=sim)
    start = time.perf_counter()
    plant = build_plant(scenario)
    ini = scenario.initial_values()
    S0 = plant.initial_state(ini["xi0"], ini["eta0"], ini["u0"], ini["z0"], ini["X0"], ini["d0"])
    operator, law, extra = plant.A, None, {}
    if loop == "state-feedback":
        d = scenario.design
        law = design_state_feedback(plant, K=d.K, K_poles=d.K_poles, c1bar=d.c1bar,
                                    kernel_nx=d.kernel_nx, kernel_method=d.kernel_method,
                                    route=d.law_route)
        operator = law.A_cl
        extra = {"design_rate": law.design_rate, "K": law.K.tolist(), "c1bar": law.c1bar,
                 "c1bar_sufficient_bound": c1bar_sufficient_bound(plant.system, law.K),
                 "law_route": d.law_route, "kernel_nx": d.kernel_nx,
                 "kernel_method": d.kernel_method,
                 "kernel_iterations": int(law.kernels.iterations),
                 "kernel_change": float(law.kernels.change)}
    keep = np.r_[0 : plant.layout.d.start]
    rightmost = rightmost_eigenvalue(operator[np.ix_(keep, keep)])

    def results(traj) -> Results:
        if law is not None:
            traj.U = traj.S @ law.F[0]
        return Results(scenario=scenario, plant=plant, trajectory=traj, loop=loop,
                       operator=operator, wall_time_s=time.perf_counter() - start,
                       rightmost_eigenvalue=rightmost, extra_summary=dict(extra), law=law)

    try:
        traj = propagate(operator, plant.B, S0, sim.t_final, sim.dt_out, U=U, method=sim.method,
                         name_of=lambda i: plant.layout.name_of(i, plant.grid.x),
                         progress=progress)
    except SimulationBlowUp as exc:
        # Keep what was computed: the caller (e.g. the CLI) saves it before reporting.
        exc.results = results(exc.partial) if exc.partial is not None else None
        raise
    return results(traj)
