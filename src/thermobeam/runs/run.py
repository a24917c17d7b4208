"""Run a scenario: grid -> semi-discrete plant -> loop design -> propagation -> Results.

:func:`design_loop` does the design once (state-feedback law of Sec. III, observer of Sec. IV)
and returns a :class:`LoopDesign`; :func:`simulate_scenario` runs it from the scenario's
initial data.  A :class:`LoopDesign` can be reused for several initial data (the d = 0
scenario of ``thermobeam reproduce``) since nothing in the design depends on them.

What a design reports (``summary.json``'s ``"design"``) is its :class:`DesignRecord`: the
controller (:class:`ControllerRecord`), the observer (:class:`ObserverRecord`) and the
spectrum of the loop (:class:`LoopSpectrum`), all dimensionless (rates and eigenvalues in
1/time, t = omega0* t*).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from thermobeam._core.loop import LOOPS, Loop
from thermobeam._core.resources import closed_loop_bytes, layout_size, require_memory
from thermobeam.design.control import (
    LAW_ROWS,
    StateFeedback,
    c1bar_sufficient_bound,
    design_K,
    direct_state_feedback,
    kernel_integrals,
)
from thermobeam.design.kernels import solve_controller_kernels
from thermobeam.design.kernels.observer import ObserverDesign, design_observer
from thermobeam.design.observer import ObserverDynamics, measurement_map
from thermobeam.errors import ParameterError, SimulationBlowUp
from thermobeam.io.records import Record
from thermobeam.model.fingerprint import design_key
from thermobeam.numerics.grid import make_grid
from thermobeam.numerics.operator import SparseOperator
from thermobeam.numerics.resolution import grid_warnings
from thermobeam.numerics.simulate import (
    DEFAULT_METHOD,
    SparseRadau,
    Trajectory,
    as_sparse_operator,
    expm_propagator,
    propagate,
    radau_propagator,
)
from thermobeam.numerics.spectra import rightmost_eigenvalues
from thermobeam.plant.semidiscrete import SemiDiscretePlant
from thermobeam.runs.results import Results
from thermobeam.runs.scenario import DesignParameters, Scenario, _vector_or_S0, profile


def build_plant(scenario: Scenario, nx: int | None = None,
                discretisation: str | None = None) -> SemiDiscretePlant:
    """The scenario's semi-discrete plant on its (or the given) grid: dense on Chebyshev,
    sparse on upwind (``plant.operator``); memory-guarded before assembly.

    Parameters
    ----------
    scenario
        The scenario (its slender model: ``[model] kind = "slender"``).
    nx
        Grid intervals (default: ``scenario.simulation.nx``).
    discretisation
        ``"chebyshev"`` or ``"upwind"`` (default: the scenario's).

    Returns
    -------
    SemiDiscretePlant
        The plant's operator, input map and state layout on that grid.
    """
    sim = scenario.simulation
    grid = make_grid(discretisation or sim.discretisation, nx if nx is not None else sim.nx)
    return SemiDiscretePlant(scenario.system, grid)


def rightmost_eigenvalue(A: np.ndarray | SparseOperator) -> float:
    """Real part of the rightmost eigenvalue of ``A``.

    By :func:`thermobeam.numerics.spectra.rightmost_eigenvalues`: for a dense ``A`` eigvals
    refined by inverse iteration, because the blade's closed loops are so non-normal
    (eigenvalue condition numbers ~1e10) that eigvals alone is off by ~5e-4 at nx = 160, more
    on finer grids, and varies with the BLAS thread count; shift-invert ARPACK for a sparse
    one.

    Parameters
    ----------
    A : numpy.ndarray or SparseOperator
        The square operator (dense, or sparse: a SparseOperator or a scipy.sparse matrix).

    Returns
    -------
    float
        The largest real part of an eigenvalue (1/time).
    """
    dense = as_sparse_operator(A) is None
    limit = A.shape[0] if dense else 0
    return float(rightmost_eigenvalues(A, 1, dense_limit=limit).eigenvalues[0].real)


# --- the records of a design -------------------------------------------------------------------

@dataclass(frozen=True)
class ControllerRecord(Record):
    """The state-feedback law of Sec. III as designed: the gain ``K`` (1, n) with A + B K
    Hurwitz (gamma(0) = -K), the target rate ``c1bar`` and the paper's sufficient bound on it
    (eq:conditionbarc1; reported, not needed), the law's discrete route, and the controller
    kernels' grid, solver, iterations and last change."""

    K: list[list[float]]
    c1bar: float
    c1bar_sufficient_bound: float
    law_route: str
    kernel_nx: int
    kernel_method: str
    kernel_iterations: int
    kernel_change: float


@dataclass(frozen=True)
class ObserverRecord(Record):
    """The observer of Sec. IV as designed: ``L_z`` (> c0, eq:Lz), ``L_x`` (n entries),
    ``L_d`` (m entries), ``Gamma_z`` (Gamz) and the observer kernels' grid ``observer_nx``."""

    L_z: float
    L_x: list[float]
    L_d: list[float]
    Gamma_z: float
    observer_nx: int


@dataclass(frozen=True)
class LoopSpectrum(Record):
    """The spectrum of a designed loop with the disturbance d switched off (its eigenvalues lie
    on the imaginary axis, Assumption 1), real parts in 1/time.

    ``rightmost_eigenvalue``: of the loop's operator (output feedback: the slower of its two
    diagonal blocks in error coordinates, the separation principle);
    ``state_feedback_rightmost``: of A + B F (state and output feedback);
    ``observer_error_rightmost``: of the observer-error operator A_o (output feedback);
    ``controller_design_rate``: max(eig(A + B K), -c1bar); ``observer_design_rate``:
    max(c0 - L_z, eig(A - L_x C), eig(A_d - L_d q)); ``design_rate``: the slower of the two
    present (None in the open loop); ``observer_copy_defect``: max|A_o + B_y C_y - A| (the
    observer is a copy of the plant: round-off size).
    """

    rightmost_eigenvalue: float
    state_feedback_rightmost: float | None = None
    observer_error_rightmost: float | None = None
    controller_design_rate: float | None = None
    observer_design_rate: float | None = None
    observer_copy_defect: float | None = None
    design_rate: float | None = field(init=False)

    def __post_init__(self) -> None:
        rates = [r for r in (self.controller_design_rate, self.observer_design_rate)
                 if r is not None]
        object.__setattr__(self, "design_rate", max(rates) if rates else None)


@dataclass(frozen=True)
class DesignRecord(Record):
    """What ``summary.json`` reports of a :class:`LoopDesign` (``"design"``): the loop, its
    controller and observer (None where the loop has none), its spectrum and the design's
    wall time (s)."""

    loop: str
    controller: ControllerRecord | None
    observer: ObserverRecord | None
    spectrum: LoopSpectrum
    design_time_s: float


@dataclass(frozen=True, eq=False)
class LoopDesign:
    """A designed loop on one plant.

    ``operator`` acts on the plant state (open, state feedback) or on ``[S; e]`` with
    ``e = S_hat - S`` the observer error (output feedback, error coordinates), ``B`` is its
    input column; ``keep`` are the indices of the d-off spectrum (the plant's exosystem d
    left out).  ``controller`` is the law of Sec. III (:class:`~thermobeam.design.control
    .StateFeedback`, ``U = F S``), ``observer`` the observer of Sec. IV (kernels and gains,
    :class:`~thermobeam.design.kernels.observer.ObserverDesign`) and ``observer_dynamics`` its
    matrices on the plant's grid; ``parameters`` the design parameters used; ``spectrum`` the
    loop's spectrum (computed with the design); ``design_time_s`` the wall time of the design
    (s).  :attr:`record` is what a summary reports.
    """

    loop: str
    plant: SemiDiscretePlant
    operator: np.ndarray | SparseOperator
    B: np.ndarray
    keep: np.ndarray
    spectrum: LoopSpectrum
    parameters: DesignParameters | None = None
    controller: StateFeedback | None = None
    observer: ObserverDesign | None = None
    observer_dynamics: ObserverDynamics | None = None
    design_time_s: float = 0.0
    _propagators: dict = field(default_factory=dict, init=False, repr=False)

    @property
    def rightmost_eigenvalue(self) -> float:
        """``spectrum.rightmost_eigenvalue``: of the d-off loop."""
        return self.spectrum.rightmost_eigenvalue

    @property
    def size(self) -> int:
        """Number of plant states."""
        return self.plant.layout.size

    @cached_property
    def record(self) -> DesignRecord:
        """The design as :class:`DesignRecord` (``summary.json``'s ``"design"``)."""
        controller = observer = None
        p, law = self.parameters, self.controller
        if law is not None:
            controller = ControllerRecord(
                K=np.asarray(law.K, dtype=float).tolist(), c1bar=float(law.c1bar),
                c1bar_sufficient_bound=float(c1bar_sufficient_bound(self.plant.system, law.K)),
                law_route=p.law_route, kernel_nx=int(p.kernel_nx),
                kernel_method=p.kernel_method, kernel_iterations=int(law.kernels.iterations),
                kernel_change=float(law.kernels.change))
        if self.observer is not None:
            o = self.observer
            observer = ObserverRecord(L_z=float(o.L_z), L_x=np.ravel(o.L_x).tolist(),
                                      L_d=np.ravel(o.L_d).tolist(), Gamma_z=o.Gamma_z,
                                      observer_nx=int(o.nx))
        return DesignRecord(self.loop, controller, observer, self.spectrum,
                            float(self.design_time_s))

    def composite_operator(self) -> np.ndarray:
        """Output feedback: the same loop in the coordinates (S, S_hat), the textbook form.
        Not used to simulate, and not for spectra of stiff plants: on the blade its computed
        eigenvalues are off by ~0.2 (-1.17 and spurious pairs against the blocks' -1.0010)."""
        if self.observer_dynamics is None:
            raise ParameterError("design", "has no observer")
        A_c, B_c = self.observer_dynamics.composite()
        return A_c + B_c @ np.hstack([np.zeros((1, self.size)), self.controller.F])

    def propagator(self, dt_out: float, method: str = DEFAULT_METHOD) -> np.ndarray | SparseRadau:
        """The one-step propagator over dt_out (``radau`` or ``expm``, default options).

        Built once per cadence: a dense matrix (memory-guarded), or for a sparse operator and
        ``radau`` a :class:`~thermobeam.numerics.simulate.SparseRadau` (its LU factorisations,
        with the input weights of ``B``).

        Parameters
        ----------
        dt_out : float
            The step (dimensionless time).
        method : str
            ``"radau"`` or ``"expm"``.

        Returns
        -------
        numpy.ndarray or SparseRadau
            The propagator (cached per ``(method, dt_out)``).

        Raises
        ------
        ParameterError
            Naming ``method``, if it is neither.
        """
        key = (method, dt_out)
        if key not in self._propagators:
            if method == "radau" and as_sparse_operator(self.operator) is not None:
                P = SparseRadau(self.operator, dt_out, B=self.B)
            elif method == "radau":
                P = radau_propagator(self.operator, dt_out)
            elif method == "expm":
                P = expm_propagator(self.operator, dt_out)
            else:
                raise ParameterError("method", "a one-step propagator is 'radau' or 'expm'",
                                     method)
            self._propagators[key] = P
        return self._propagators[key]


def state_feedback_design(design: LoopDesign) -> LoopDesign:
    """The state-feedback loop of an output-feedback (or state-feedback) design.

    The same law on the true state, no observer; its spectrum is the A + B F block's, already
    computed.

    Parameters
    ----------
    design : LoopDesign
        A state-feedback design (returned as it is) or an output-feedback one.

    Returns
    -------
    LoopDesign
        The state-feedback loop.

    Raises
    ------
    ParameterError
        Naming ``design``, if it has no controller (the open loop).
    """
    if design.controller is None:
        raise ParameterError("design", f"of the {design.loop} loop has no controller")
    if design.loop == Loop.STATE_FEEDBACK:
        return design
    p, sp = design.plant, design.spectrum
    spectrum = LoopSpectrum(sp.state_feedback_rightmost, sp.state_feedback_rightmost,
                            controller_design_rate=sp.controller_design_rate)
    return LoopDesign("state-feedback", p, design.controller.A_cl, p.B,
                      np.r_[0: p.layout.d.start], spectrum, parameters=design.parameters,
                      controller=design.controller, design_time_s=design.design_time_s)


def design_loop(scenario: Scenario, loop: str, plant: SemiDiscretePlant | None = None, *,
                cache: dict | None = None) -> LoopDesign:
    """Design ``loop`` for ``scenario`` on ``plant`` (default: the scenario's grid), with its
    spectrum.

    Parameters
    ----------
    scenario
        The scenario; its ``design`` section holds the design parameters.
    loop
        ``"open"``, ``"state-feedback"`` (the law of Sec. III) or ``"output-feedback"`` (the
        law on the observer of Sec. IV); a :class:`~thermobeam._core.loop.Loop` or its name.
    plant
        The plant to design on (default: :func:`build_plant` of the scenario).
    cache
        A dict shared between designs (the design study) in which the controller kernels
        (keyed by K and the kernel grid), their integral matrices on the plant's grid and the
        observer (keyed by its parameters and the plant) are kept, so that a change of c1bar
        reuses the kernels and their integrals and a change of an observer gain reuses the
        controller.

    Returns
    -------
    LoopDesign
        The plant, the controller and observer (None where the loop has none) and the loop's
        spectrum.
    """
    if loop not in LOOPS:
        raise ParameterError("loop", f"must be one of {LOOPS}", loop)
    loop = str(loop)  # a Loop as its name
    scenario.check_design(loop)  # assumptions first, named by the user's keys
    start = time.perf_counter()
    plant = plant if plant is not None else build_plant(scenario)
    size = plant.layout.size
    keep = np.r_[0: plant.layout.d.start]
    d = scenario.design
    if loop == Loop.OPEN:
        # plant.operator: the sparse form on an upwind grid, the dense matrix on Chebyshev.
        op = plant.operator
        spectrum = LoopSpectrum(rightmost_eigenvalue(op[np.ix_(keep, keep)]))
        return LoopDesign(loop, plant, op, plant.B, keep, spectrum, parameters=d,
                          design_time_s=time.perf_counter() - start)
    cache = {} if cache is None else cache
    K = design_K(plant.system, K=d.K, poles=d.K_poles, poles_key="K_poles")
    # Keyed on content: the system's coefficients and every parameter the object depends on.
    kkey = ("kernels", design_key(plant.system, K=K, nx=d.kernel_nx, method=d.kernel_method))
    if kkey not in cache:
        cache[kkey] = solve_controller_kernels(plant.system, K, nx=d.kernel_nx,
                                               method=d.kernel_method)
    # The kernels' integrals on this grid: shared by designs that differ in c1bar only.
    ikey = ("integrals", kkey, plant.grid.kind.value, plant.grid.N)
    if ikey not in cache:
        cache[ikey] = kernel_integrals(plant, cache[kkey], rows=LAW_ROWS)
    law = direct_state_feedback(plant, cache[kkey], K, d.c1bar, route=d.law_route,
                                integrals=cache[ikey])
    block = rightmost_eigenvalue(law.A_cl[np.ix_(keep, keep)])
    if loop == Loop.STATE_FEEDBACK:
        spectrum = LoopSpectrum(block, block, controller_design_rate=law.design_rate)
        return LoopDesign(loop, plant, law.A_cl, plant.B, keep, spectrum, parameters=d,
                          controller=law, design_time_s=time.perf_counter() - start)
    okey = ("observer", design_key(plant.system, L_z=plant.system.c0 + d.L_z_margin,
                                   L_x_poles=d.L_x_poles, L_d_poles=d.L_d_poles,
                                   nx=d.observer_nx, grid_kind=plant.grid.kind.value,
                                   grid_N=plant.grid.N))
    if okey not in cache:
        cache[okey] = _observer(scenario, plant)
    obs, dyn, obs_rightmost = cache[okey]
    # Simulated in error coordinates (S, e = S_hat - S): with the ideal measurement the
    # observer copies the plant (A_o + B_y C_y = A, checked below), so
    #   S' = (A + B F) S + B F e,   e' = A_o e.
    # The same loop in (S, S_hat) subtracts two huge nearly equal states (the heat rows of A
    # reach 7e12 on the blade) and loses every digit of e at late times (docs/observer.md).
    BF = plant.B @ law.F
    copy_defect = float(np.abs(dyn.A_o + dyn.B_y @ measurement_map(plant) - plant.A).max())
    if not copy_defect <= 1e-12 * np.abs(plant.A).max():
        raise ParameterError("observer", f"is not a copy of the plant: max|A_o + B_y C_y - A| = "
                             f"{copy_defect:.3g}")
    operator = np.block([[law.A_cl, BF], [np.zeros((size, size)), dyn.A_o]])
    B = np.vstack([plant.B, np.zeros_like(plant.B)])
    # Block triangular: the spectrum is eig(A + B F) with eig(A_o), computed on the blocks.
    spectrum = LoopSpectrum(max(block, obs_rightmost), block, obs_rightmost,
                            controller_design_rate=law.design_rate,
                            observer_design_rate=obs.design_rate,
                            observer_copy_defect=copy_defect)
    keep = np.r_[keep, size + np.arange(size)]  # d off in the plant; the d_hat error stays
    return LoopDesign(loop, plant, operator, B, keep, spectrum, parameters=d, controller=law,
                      observer=obs, observer_dynamics=dyn,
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
) -> Results:
    """Simulate ``scenario``.

    ``loop='open'`` applies U = 0 unless an input signal ``U(t)`` (general-form units, U_g) is
    given; ``loop='state-feedback'`` closes the loop with the backstepping law of Sec. III
    designed from ``scenario.design``; ``loop='output-feedback'`` with that law on the states of
    the observer of Sec. IV.  Unspecified settings come from ``scenario.simulation``.

    ``design``: a :class:`LoopDesign` from :func:`design_loop` to reuse (its plant's grid is
    used).  Sampled, noisy or delayed measurements, a held command and an actuator limit are
    the implemented loops of :mod:`thermobeam.robustness.implemented`.

    The time integrator is ``method`` (default: the scenario's, ``'radau'``); where it cannot
    do what the run needs, another is used with a :class:`~thermobeam.numerics.simulate
    .MethodSwitchWarning` (an input signal on a dense operator: ``'expm'``), and the results
    record both (``summary.time_method``,
    ``summary.time_method_requested``).

    Memory: the open loop on the upwind grid stays sparse (``plant.operator``, propagated by
    the sparse Radau map, with or without ``U``); the closed loops are dense (the law adds a
    dense row, the observer a dense block) and their estimated peak is checked against the
    available memory before anything is designed (:class:`~thermobeam.errors.ResourceError`
    naming ``nx``).

    A blow-up raises :class:`~thermobeam.errors.SimulationBlowUp` with the part of the run
    computed before it as ``exc.results`` (marked with the error), for the caller to save.

    Parameters
    ----------
    scenario
        The scenario (its slender model; the full blade runs by
        :func:`thermobeam.robustness.implemented.simulate_full_plant`).
    loop
        ``"open"``, ``"state-feedback"`` or ``"output-feedback"`` (or a
        :class:`~thermobeam._core.loop.Loop`).
    t_final, dt_out
        Final time and output cadence (dimensionless; default: the scenario's).
    nx, discretisation
        The plant's grid (default: the scenario's).
    method
        The time integrator (:data:`thermobeam.numerics.simulate.METHODS`).
    U
        Open loop only: the input signal U(t), general-form units.
    progress
        ``progress(k, K)`` after each of the K output steps.
    design
        A :class:`LoopDesign` of this loop to reuse.

    Returns
    -------
    Results
        The run's trajectory, fields, energies and summary.
    """
    if loop not in LOOPS:
        raise ParameterError("loop", f"must be one of {LOOPS}", loop)
    loop = str(loop)  # a Loop as its name
    if scenario.model.kind != "slender":  # never the slender run of a full-model scenario
        raise ParameterError("[model] kind", f"'{scenario.model.kind}': simulate_scenario runs "
                             "the slender model; the full plant runs by "
                             "thermobeam.robustness.implemented.simulate_full_plant",
                             scenario.model.kind)
    scenario.require_slender_plant()
    if loop != Loop.OPEN and U is not None:
        raise ParameterError("U", "an input signal is only for the open loop")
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
        if (nx is not None and nx != grid.N) or (discretisation is not None
                                               and discretisation != grid.kind.value):
            raise ParameterError("nx", "differs from the grid of the given design")
        sim = replace(sim, nx=grid.N, discretisation=grid.kind.value)
    used = sim.method
    if design is None and loop != Loop.OPEN:
        sy = scenario.system
        states = layout_size(sim.nx, sy.n, sy.m) * (1 if loop == Loop.STATE_FEEDBACK else 2)
        require_memory(f"the dense {loop} loop ({states} states: plant, law, operator and "
                       f"its {sim.method} propagator)",
                       closed_loop_bytes(sim.nx, sy.n, sy.m, loop, sim.method,
                                         sim.discretisation))
    scenario = replace(scenario, simulation=sim)
    start = time.perf_counter()
    if design is None:
        design = design_loop(scenario, loop)
    sparse = as_sparse_operator(design.operator) is not None
    plant, size = design.plant, design.size
    S0 = initial_loop_state(scenario, design)
    d = scenario.design
    warned = tuple(str(w) for w in grid_warnings(
        plant.grid.kind.value, plant.grid.N, loop, d.kernel_nx, d.observer_nx))

    def results(traj: Trajectory, error: str | None = None) -> Results:
        traj, extra_data = plant_trajectory(scenario, design, traj)
        now = time.perf_counter()
        return Results(scenario=scenario, design=design, trajectory=traj,
                       simulation_time_s=now - sim_start, total_time_s=now - start,
                       grid_warnings=warned, extra_data=extra_data,
                       error=error)

    def name_of(i: int) -> str:
        if i >= size:
            return "observer error " + plant.layout.name_of(i - size, plant.grid.x)
        return plant.layout.name_of(i, plant.grid.x)

    sim_start = time.perf_counter()
    try:
        reuse = used in ("expm", "radau") and (U is None or (sparse and used == "radau"))
        P = design.propagator(sim.dt_out, used) if reuse else None
        traj = propagate(design.operator, design.B, S0, sim.t_final, sim.dt_out, U=U,
                         method=used, name_of=name_of, progress=progress, propagator=P)
    except SimulationBlowUp as exc:
        # Keep what was computed: the caller (e.g. the CLI) saves it before reporting.
        if exc.partial is not None:
            exc.results = results(exc.partial, error=str(exc))
        raise
    return results(traj)


def initial_loop_state(scenario: Scenario, design: LoopDesign) -> np.ndarray:
    """The scenario's initial data as a state of the designed loop.

    The plant state ``S0`` (open loop, state feedback), or ``[S0; e0]`` with
    ``e0 = S_hat0 - S0`` the observer's initial error (the offsets of
    ``[initial] *_hat_offset``; output feedback).

    Parameters
    ----------
    scenario : Scenario
        The scenario (its ``[initial]`` data).
    design : LoopDesign
        The designed loop (its plant, and whether it has an observer).

    Returns
    -------
    numpy.ndarray
        ``S0`` (size,) or ``[S0; e0]`` (2 size,).
    """
    plant = design.plant
    ini = scenario.initial_values()
    S0 = plant.initial_state(ini["xi0"], ini["eta0"], ini["u0"], ini["z0"], ini["X0"], ini["d0"])
    if design.observer is not None:
        S0 = np.concatenate([S0, _observer_initial_state(scenario, plant, ini) - S0])
    return S0


def plant_trajectory(scenario: Scenario, design: LoopDesign, traj: Trajectory,
                     U: np.ndarray | None = None) -> tuple[Trajectory, dict]:
    """A trajectory of the designed loop as :class:`~thermobeam.runs.results.Results` holds it.

    The plant state S (the first ``design.size`` columns of ``[S; e]``) with the input ``U``
    (the input the plant received; default: the law's command, ``F S_hat = F (S + e)`` or
    ``F S``, the open loop's own ``traj.U``), and the observer's dataset fields (its estimates
    and errors, from ``e`` itself; none without an observer).

    Parameters
    ----------
    scenario : Scenario
        The scenario (for the observer's fields).
    design : LoopDesign
        The designed loop the trajectory is of.
    traj : Trajectory
        The loop's trajectory (states ``[S; e]`` or ``S`` per output time).
    U : numpy.ndarray, optional
        The input the plant received at each output time; default the law's command.

    Returns
    -------
    trajectory : Trajectory
        The plant-state trajectory with its input.
    extra_data : dict
        The observer's dataset fields (empty without an observer).
    """
    law, size = design.controller, design.size
    S = traj.S[:, :size]
    extra_data = {}
    if design.observer is not None:
        Se = traj.S[:, size:]
        extra_data = _observer_fields(scenario, design.plant, S, Se)
        if U is None:
            U = (S + Se) @ law.F[0]
    elif law is not None and U is None:
        U = S @ law.F[0]
    return replace(traj, S=S, U=traj.U if U is None else U), extra_data


def _observer(scenario: Scenario, plant: SemiDiscretePlant
              ) -> tuple[ObserverDesign, ObserverDynamics, float]:
    """Observer design (kernels, gains), its dynamics on the plant's grid (Sec. IV) and the
    rightmost eigenvalue of the error operator A_o."""
    sy, d = plant.system, scenario.design
    design = design_observer(sy, L_z=sy.c0 + d.L_z_margin, L_x_poles=d.L_x_poles,
                             L_d_poles=d.L_d_poles, nx=d.observer_nx)
    dyn = ObserverDynamics(plant, design.gains)
    return design, dyn, rightmost_eigenvalue(dyn.A_o)


def _observer_initial_state(scenario: Scenario, plant: SemiDiscretePlant, ini: dict) -> np.ndarray:
    """Observer initial data: the plant's plus the offsets of Sec. VI (InitialData)."""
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
