"""Run a scenario: grid -> semi-discrete plant -> loop design -> propagation -> Results.

:func:`design_loop` does the design once (state-feedback law of Sec. III, observer of Sec. IV)
and :func:`simulate_scenario` runs it from the scenario's initial data; a
:class:`LoopDesign` can be reused for several initial data (the d = 0 scenario of
``thermobeam reproduce``) since nothing in the design depends on them.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .control import c1bar_sufficient_bound, design_K, direct_state_feedback
from .errors import ParameterError, SimulationBlowUp
from .fingerprint import design_key
from .grid import make_grid
from .kernels import solve_controller_kernels
from .observer import ObserverDynamics, measurement_map
from .resolution import grid_warnings
from .resources import closed_loop_bytes, layout_size, require_memory
from .results import Results
from .scenario import Scenario
from .semidiscrete import SemiDiscretePlant, SparseOperator
from .simulate import (
    SparseRadau,
    as_sparse_operator,
    expm_propagator,
    propagate,
    propagate_sampled,
    radau_propagator,
)

LOOPS = ("open", "state-feedback", "output-feedback")


def build_plant(scenario: Scenario, nx: int | None = None,
                discretisation: str | None = None) -> SemiDiscretePlant:
    """The scenario's semi-discrete plant on its (or the given) grid: dense on Chebyshev,
    sparse on upwind (``plant.operator``); memory-guarded before assembly."""
    sim = scenario.simulation
    grid = make_grid(discretisation or sim.discretisation, nx if nx is not None else sim.nx)
    return SemiDiscretePlant(scenario.system, grid)


def rightmost_eigenvalue(A: np.ndarray | SparseOperator) -> float:
    """Real part of the rightmost eigenvalue of ``A``: ``np.linalg.eigvals`` for a dense
    ndarray, shift-invert ARPACK with a refined residual for a sparse operator
    (:func:`thermobeam.spectra.rightmost_eigenvalues`)."""
    if as_sparse_operator(A) is None:
        return float(np.linalg.eigvals(A).real.max())
    from .spectra import rightmost_eigenvalues

    return float(rightmost_eigenvalues(A, 1).eigenvalues[0].real)


@dataclass
class LoopDesign:
    """A designed loop on one plant: the closed-loop operator and what the summary reports.

    ``operator`` acts on the plant state (open, state feedback) or on ``[S; S_hat]`` (output
    feedback); ``keep`` are the indices of the d-off spectrum (the plant's exosystem d, with
    eigenvalues on the imaginary axis, left out); ``info`` the design figures.
    """

    loop: str
    plant: SemiDiscretePlant
    operator: np.ndarray
    B: np.ndarray
    keep: np.ndarray
    info: dict
    law: Any = None
    observer: Any = None
    design_time_s: float = 0.0
    _propagators: dict = field(default_factory=dict, repr=False)
    _rightmost: float | None = field(default=None, repr=False)

    @property
    def rightmost_eigenvalue(self) -> float:
        """Rightmost eigenvalue of the d-off operator (computed once; for output feedback from
        the two diagonal blocks of the error-coordinate operator)."""
        if self._rightmost is None:
            if "rightmost_eigenvalue_error_coordinates" in self.info:
                self._rightmost = float(self.info["rightmost_eigenvalue_error_coordinates"])
            else:
                self._rightmost = rightmost_eigenvalue(self.operator[np.ix_(self.keep,
                                                                            self.keep)])
        return self._rightmost

    def composite_operator(self) -> np.ndarray:
        """Output feedback: the same loop in the coordinates (S, S_hat), the textbook form.
        Not used to simulate, and not for spectra of stiff plants: on the blade its computed
        eigenvalues are off by ~0.2 (-1.17 and spurious pairs against the blocks' -1.0008)."""
        if self.observer is None:
            raise ParameterError("design", "has no observer")
        A_c, B_c = self.observer.composite()
        return A_c + B_c @ np.hstack([np.zeros((1, self.size)), self.law.F])

    def propagator(self, dt_out: float, method: str = "expm") -> np.ndarray | SparseRadau:
        """The one-step propagator over dt_out (``expm`` or ``radau``), built once per cadence:
        a dense matrix (memory-guarded), or for a sparse operator and ``radau`` a
        :class:`~thermobeam.simulate.SparseRadau` (its LU factorisations, with the input
        weights of ``B``)."""
        key = (method, dt_out)
        if key not in self._propagators:
            if method == "radau" and as_sparse_operator(self.operator) is not None:
                P = SparseRadau(self.operator, dt_out, B=self.B)
            elif method == "radau":
                P = radau_propagator(self.operator, dt_out)
            else:
                P = expm_propagator(self.operator, dt_out)
            self._propagators[key] = P
        return self._propagators[key]

    @property
    def size(self) -> int:
        return self.plant.layout.size


def design_loop(scenario: Scenario, loop: str, plant: SemiDiscretePlant | None = None, *,
                cache: dict | None = None) -> LoopDesign:
    """Design ``loop`` for ``scenario`` on ``plant`` (default: the scenario's grid).

    ``cache``: a dict shared between designs (the design study) in which the controller
    kernels (keyed by K and the kernel grid) and the observer (keyed by its parameters and the
    plant) are kept, so that a change of c1bar reuses the kernels and a change of an observer
    gain reuses the controller."""
    if loop not in LOOPS:
        raise ParameterError("loop", f"must be one of {LOOPS}", loop)
    start = time.perf_counter()
    plant = plant if plant is not None else build_plant(scenario)
    size = plant.layout.size
    keep = np.r_[0: plant.layout.d.start]
    if loop == "open":
        # plant.operator: the sparse form on an upwind grid, the dense matrix on Chebyshev.
        return LoopDesign(loop, plant, plant.operator, plant.B, keep, {},
                          design_time_s=time.perf_counter() - start)
    d = scenario.design
    cache = {} if cache is None else cache
    K = design_K(plant.system, K=d.K, poles=d.K_poles, poles_key="K_poles")
    # Keyed on content: the system's coefficients and every parameter the object depends on.
    kkey = ("kernels", design_key(plant.system, K=K, nx=d.kernel_nx, method=d.kernel_method))
    if kkey not in cache:
        cache[kkey] = solve_controller_kernels(plant.system, K, nx=d.kernel_nx,
                                               method=d.kernel_method)
    law = direct_state_feedback(plant, cache[kkey], K, d.c1bar, route=d.law_route)
    info = {"design_rate": law.design_rate, "K": law.K.tolist(), "c1bar": law.c1bar,
            "c1bar_sufficient_bound": c1bar_sufficient_bound(plant.system, law.K),
            "law_route": d.law_route, "kernel_nx": d.kernel_nx,
            "kernel_method": d.kernel_method,
            "kernel_iterations": int(law.kernels.iterations),
            "kernel_change": float(law.kernels.change)}
    if loop == "state-feedback":
        return LoopDesign(loop, plant, law.A_cl, plant.B, keep, info, law=law,
                          design_time_s=time.perf_counter() - start)
    okey = ("observer", design_key(plant.system, L_z=plant.system.c0 + d.L_z_margin,
                                   L_x_poles=d.L_x_poles, L_d_poles=d.L_d_poles,
                                   nx=d.observer_nx, grid_kind=plant.grid.kind.value,
                                   grid_N=plant.grid.N))
    if okey not in cache:
        cache[okey] = _observer(scenario, plant)
    obs, obs_info = cache[okey]
    # Simulated in error coordinates (S, e = S_hat - S): with the ideal measurement the
    # observer copies the plant (A_o + B_y C_y = A, checked below), so
    #   S' = (A + B F) S + B F e,   e' = A_o e.
    # The same loop in (S, S_hat) subtracts two huge nearly equal states (the heat rows of A
    # reach 7e12 on the blade) and loses every digit of e at late times (docs/observer.md).
    BF = plant.B @ law.F
    copy_defect = np.abs(obs.A_o + obs.B_y @ measurement_map(plant) - plant.A).max()
    if not copy_defect <= 1e-12 * np.abs(plant.A).max():
        raise ParameterError("observer", f"is not a copy of the plant: max|A_o + B_y C_y - A| = "
                             f"{copy_defect:.3g}")
    operator = np.block([[plant.A + BF, BF], [np.zeros((size, size)), obs.A_o]])
    B = np.vstack([plant.B, np.zeros_like(plant.B)])
    block = rightmost_eigenvalue((plant.A + BF)[np.ix_(keep, keep)])
    info.update(obs_info)
    info["observer_copy_defect"] = float(copy_defect)
    info["rightmost_eigenvalue_state_feedback_block"] = block
    # Block triangular: the spectrum is eig(A + B F) with eig(A_o), computed on the blocks.
    info["rightmost_eigenvalue_error_coordinates"] = max(
        block, obs_info["rightmost_eigenvalue_observer_error"])
    keep = np.r_[keep, size + np.arange(size)]  # d off in the plant; the d_hat error stays
    return LoopDesign(loop, plant, operator, B, keep, info, law=law, observer=obs,
                      design_time_s=time.perf_counter() - start)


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
    design: LoopDesign | None = None,
    measurement=None,
) -> Results:
    """Simulate ``scenario``.

    ``loop='open'`` applies U = 0 unless an input signal ``U(t)`` (general-form units, U_g) is
    given; ``loop='state-feedback'`` closes the loop with the backstepping law of Sec. III
    designed from ``scenario.design``; ``loop='output-feedback'`` with that law on the states of
    the observer of Sec. IV.  Unspecified settings come from ``scenario.simulation``.

    ``design``: a :class:`LoopDesign` from :func:`design_loop` to reuse (its plant's grid is
    used).  ``measurement``: a :class:`~thermobeam.observer.MeasurementModel` (sampling,
    noise) that feeds the observer instead of the ideal continuous measurements
    (output feedback only).

    Memory: the open loop on the upwind grid stays sparse (``plant.operator``, propagated by
    the sparse Radau map, with or without ``U``); the closed loops are dense (the law adds a
    dense row, the observer a dense block) and their estimated peak is checked against the
    available memory before anything is designed (:class:`~thermobeam.errors.ResourceError`
    naming ``nx``).
    """
    if loop not in LOOPS:
        raise ParameterError("loop", f"must be one of {LOOPS}", loop)
    if loop != "open" and U is not None:
        raise ParameterError("U", "an input signal is only for the open loop")
    if measurement is not None and loop != "output-feedback":
        raise ParameterError("measurement", "feeds the observer: only for loop='output-feedback'")
    sim = replace(
        scenario.simulation,
        **{k: v for k, v in {"t_final": t_final, "dt_out": dt_out, "nx": nx,
                             "discretisation": discretisation, "method": method}.items()
           if v is not None},
    )
    if design is not None:
        if design.loop != loop:
            raise ParameterError("design", f"is for loop '{design.loop}', not '{loop}'")
        grid = design.plant.grid
        if nx is not None and nx != grid.N or (discretisation is not None
                                               and discretisation != grid.kind.value):
            raise ParameterError("nx", "differs from the grid of the given design")
        sim = replace(sim, nx=grid.N, discretisation=grid.kind.value)
    elif loop != "open":
        sy = scenario.system
        states = layout_size(sim.nx, sy.n, sy.m) * (1 if loop == "state-feedback" else 2)
        require_memory(f"the dense {loop} loop ({states} states: plant, law, operator and "
                       f"its {sim.method} propagator)",
                       closed_loop_bytes(sim.nx, sy.n, sy.m, loop, sim.method,
                                         sim.discretisation))
    scenario = replace(scenario, simulation=sim)
    start = time.perf_counter()
    if design is None:
        design = design_loop(scenario, loop)
    sparse = as_sparse_operator(design.operator) is not None
    if sim.method == "radau" and (measurement is not None or U is not None and not sparse):
        # Held samples, or an input signal on a dense operator, need the exponential with
        # zero-order / first-order hold (Van Loan); the dense rational propagator is for the
        # autonomous loop (the sparse Radau map takes U through its stage equations).
        sim = replace(sim, method="expm")
        scenario = replace(scenario, simulation=sim)
    plant, law, obs, size = design.plant, design.law, design.observer, design.size
    ini = scenario.initial_values()
    S0 = plant.initial_state(ini["xi0"], ini["eta0"], ini["u0"], ini["z0"], ini["X0"], ini["d0"])
    if obs is not None:
        S0 = np.concatenate([S0, _observer_initial_state(scenario, plant, ini) - S0])
    extra = dict(design.info)
    extra["design_time_s"] = design.design_time_s
    d = scenario.design
    extra["grid_warnings"] = [str(w) for w in grid_warnings(
        plant.grid.kind.value, plant.grid.N, loop, d.kernel_nx, d.observer_nx)]
    samples = None

    def results(traj) -> Results:
        extra_data = {}
        if obs is not None:
            Se = traj.S[:, size:]
            Sh = traj.S[:, :size] + Se
            traj = replace(traj, S=traj.S[:, :size])
            extra_data = _observer_fields(scenario, plant, traj.S, Se)
            traj.U = Sh @ law.F[0]
        elif law is not None:
            traj.U = traj.S @ law.F[0]
        summary = dict(extra)
        summary["simulation_time_s"] = time.perf_counter() - sim_start
        return Results(scenario=scenario, plant=plant, trajectory=traj, loop=loop,
                       operator=design.operator, wall_time_s=time.perf_counter() - start,
                       rightmost_eigenvalue=design.rightmost_eigenvalue,
                       extra_summary=summary, law=law, extra_data=extra_data)

    def name_of(i: int) -> str:
        if i >= size:
            return "observer error " + plant.layout.name_of(i - size, plant.grid.x)
        return plant.layout.name_of(i, plant.grid.x)

    design.rightmost_eigenvalue  # noqa: B018 - part of the design cost, not the simulation
    sim_start = time.perf_counter()
    try:
        if measurement is not None:
            traj = _propagate_measured(design, S0, sim, measurement, name_of, progress)
            samples = traj.info
            extra["measurement"] = {"model": type(measurement).__name__,
                                    "period": float(measurement.period),
                                    "noise_std": np.ravel(getattr(measurement, "noise_std",
                                                                  0.0)).tolist()}
        else:
            reuse = sim.method in ("expm", "radau") and (U is None or sparse
                                                         and sim.method == "radau")
            P = design.propagator(sim.dt_out, sim.method) if reuse else None
            traj = propagate(design.operator, design.B, S0, sim.t_final, sim.dt_out, U=U,
                             method=sim.method, name_of=name_of, progress=progress,
                             propagator=P)
    except SimulationBlowUp as exc:
        # Keep what was computed: the caller (e.g. the CLI) saves it before reporting.
        exc.results = results(exc.partial) if exc.partial is not None else None
        raise
    out = results(traj)
    if samples is not None:
        out.trajectory.info.update(samples)
    return out


def _propagate_measured(design: LoopDesign, S0, sim, measurement, name_of, progress):
    """Plant + observer with the observer fed by ``measurement`` (sampled, held).

    In error coordinates: e' = A_o e + B_y (y_k - C_y S), so the operator gains -B_y C_y in
    its lower-left block and y_k enters through G = [0; B_y]."""
    from .observer import MeasurementModel

    if not isinstance(measurement, MeasurementModel):
        raise ParameterError("measurement", "must have a 'period' and be callable as "
                             "measurement(t, y_ideal) -> y")
    if sim.method != "expm":
        raise ParameterError("method", "a sampled measurement is integrated exactly with "
                             "'expm' (zero-order hold)", sim.method)
    plant, obs, size = design.plant, design.observer, design.size
    if callable(getattr(measurement, "reset", None)):
        measurement.reset()  # a reused model repeats its noise sequence
    C_y = measurement_map(plant)
    A = design.operator.copy()
    A[size:, :size] -= obs.B_y @ C_y
    G = np.vstack([np.zeros((size, C_y.shape[0])), obs.B_y])

    def measure(t, x):
        return measurement(t, C_y @ x[:size])

    return propagate_sampled(A, G, measure, S0, sim.t_final, sim.dt_out,
                             float(measurement.period), name_of=name_of, progress=progress)


def _observer(scenario: Scenario, plant: SemiDiscretePlant):
    """Observer design (kernels, gains) and its dynamics on the plant's grid (Sec. IV)."""
    from .kernels.observer import design_observer

    sy, d = plant.system, scenario.design
    _, gains = design_observer(sy, L_z=sy.c0 + d.L_z_margin, L_x_poles=d.L_x_poles,
                               L_d_poles=d.L_d_poles, nx=d.observer_nx)
    obs = ObserverDynamics(plant, gains)
    info = {"L_z": sy.c0 + d.L_z_margin, "L_x": np.ravel(gains.L_x).tolist(),
            "L_d": np.ravel(gains.L_d).tolist(), "Gamma_z": float(gains.Gamma_z),
            "observer_nx": d.observer_nx,
            "observer_design_rate": float(max(
                sy.c0 - (sy.c0 + d.L_z_margin),
                np.linalg.eigvals(sy.A - np.asarray(gains.L_x).reshape(-1, 1) @ sy.C).real.max(),
                np.linalg.eigvals(sy.Ad - np.asarray(gains.L_d).reshape(-1, 1) @ sy.q).real.max())),
            "rightmost_eigenvalue_observer_error": rightmost_eigenvalue(obs.A_o)}
    return obs, info


def _observer_initial_state(scenario: Scenario, plant: SemiDiscretePlant, ini: dict) -> np.ndarray:
    """Observer initial data: the plant's plus the offsets of Sec. VI (InitialData)."""
    from .scenario import _vector_or_S0, profile

    i, sy = scenario.initial, plant.system
    S0 = scenario.blade.params.S0 if scenario.blade is not None else 1.0
    dxi = profile("initial.xi_hat_offset", i.xi_hat_offset)
    deta = profile("initial.eta_hat_offset", i.eta_hat_offset)
    du = profile("initial.u_hat_offset", i.u_hat_offset)
    scale = scenario.eta_scale
    return plant.initial_state(
        lambda x: ini["xi0"](x) + dxi(x), lambda x: ini["eta0"](x) + deta(x) / scale,
        lambda x: ini["u0"](x) + du(x), ini["z0"] + float(i.z_hat_offset),
        ini["X0"] + np.asarray(i.X_hat_offset, dtype=float).ravel(),
        ini["d0"] + _vector_or_S0("initial.d_hat_offset", i.d_hat_offset, sy.m, S0))


def _observer_fields(scenario: Scenario, plant: SemiDiscretePlant, S: np.ndarray,
                     Se: np.ndarray) -> dict:
    """Observer errors (hat minus true, (widSt)) and estimates for the results dataset.

    The errors are mapped from the error state ``Se = S_hat - S`` itself (not as the
    difference of two large fields, which would lose them below eps |S|).  The observer's
    eta_hat(0) is the measured xi(0) + C X, so the eta error vanishes at x = 0."""
    f, fe = plant.fields(S), plant.fields(Se)
    fe["eta"][:, 0] = 0.0
    scale = scenario.eta_scale
    out = {}
    for name, dims, k in (("xi", ("t", "x"), 1.0), ("eta", ("t", "x"), scale),
                          ("u", ("t", "x"), 1.0), ("z", ("t",), 1.0), ("d", ("t", "m"), 1.0)):
        out[f"{name}_hat"] = (dims, k * (f[name] + fe[name]),
                              {"long_name": f"observer estimate of {name}", "units": "1"})
        out[f"{name}_err"] = (dims, k * fe[name],
                              {"long_name": f"observer error {name}_hat - {name}", "units": "1"})
    one = plant.system.n == 1
    dims = ("t",) if one else ("t", "n")
    Xh, Xe = f["X"] + fe["X"], fe["X"]
    out["X_hat"] = (dims, Xh[:, 0] if one else Xh, {"units": "1"})
    out["X_err"] = (dims, Xe[:, 0] if one else Xe, {"units": "1"})
    return out
