"""A designed loop simulated as it is implemented: held command, sampled and noisy
measurements, delays, an actuator limit (``thermobeam simulate --control-period /
--sample-period / --noise-std / --input-delay / --measurement-delay / --u-max``).

:func:`simulate_implemented` designs the loop as :func:`thermobeam.runs.run.simulate_scenario`
does (or reuses a given design of it), then runs it through
:func:`thermobeam.robustness.loops.simulate_loop` (exact exponential steps; the held command
and samples updated every period; delays by the method of steps, the delayed signal
interpolated linearly in its stored history; ``|U| <= u_max`` by clipping the held command,
which the observer sees) from the scenario's initial data, d included.  The loop state
``z = [S; e]`` (``e = S_hat - S``, output feedback) becomes the usual
:class:`~thermobeam.runs.results.Results`: the plant's fields, the observer's estimates and errors
(:func:`thermobeam.runs.run.plant_trajectory`), the input the plant *received* (held, clipped,
delayed), the energies and the physical-unit series, written and summarised like any run. What the
implementation adds is :class:`ImplementationRecord` (``summary.json``'s ``"implementation"``,
results.nc's ``implementation_json``) and the series ``loop_state_norm``.  Units: dimensionless
(time t = omega0* t*, input U_g), except ``u_max_Nm``.

The outputs come every ``dt_out`` like an ideal run's, so the propagator's step divides both
``dt_out`` and the implementation's times (:func:`exact_step`).

**The full Timoshenko plant** (``thermobeam simulate --model timoshenko``,
:func:`simulate_full_plant`): the same path with the slender design's loop put on the full
plant of the scenario's ``[model]`` (:func:`thermobeam.robustness.full_plant.full_plant_loop`; the
open loop is the full plant alone, U = 0), ideal or implemented.  Its loop state is ``z = [P; e]``
with P the full state; its :class:`~thermobeam.runs.results.Results` hold the slender variables
of P (``Pi P``: xi, eta, u, z, X, d under their usual names) and, in ``full_plant``
(:class:`~thermobeam.runs.results.FullPlantRun`), the full model's energies (rotary kinetic
included, :class:`~thermobeam.plant.timoshenko_energy.TimoshenkoEnergy`) and its
:class:`~thermobeam.runs.results.ModelRecord` (``summary.json``'s ``"model"``: mu, root damping,
u1 source, the rightmost eigenvalue of the loop on the full plant).
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

from thermobeam._core.loop import CLOSED_LOOPS, Loop
from thermobeam._core.resources import (
    closed_loop_bytes,
    expm_propagator_bytes,
    layout_size,
    require_memory,
)
from thermobeam._core.validation import one_of, real
from thermobeam.design.observer import measurement_map
from thermobeam.errors import ParameterError, SimulationBlowUp
from thermobeam.numerics.resolution import grid_warnings
from thermobeam.numerics.simulate import (
    COMMON_OPTIONS,
    MethodSwitchWarning,
    Trajectory,
    output_times,
)
from thermobeam.plant.timoshenko import (
    TimoshenkoModel,
    full_timoshenko_plant,
    slender_u1_row,
)
from thermobeam.robustness.full_plant import full_plant_loop, full_state_from_slender
from thermobeam.robustness.loops import Implementation, LinearLoop, simulate_loop
from thermobeam.runs.results import FullPlantRun, ImplementationRecord, ModelRecord, Results
from thermobeam.runs.run import LoopDesign, design_loop, initial_loop_state, plant_trajectory
from thermobeam.runs.scenario import Scenario

#: The step may be at most this many times finer than the period (or than a twentieth of the
#: smallest delay) to fit the output cadence; a finer one is refused (its cost grows with it).
MAX_REFINEMENT = 100
#: At most this many exact steps in one run (each a dense matrix-vector product).
MAX_STEPS = 10_000_000


def input_unit_Nm(scenario: Scenario) -> float | None:
    """Disk torque in N m per unit of the general-form input U_g of the blade,
    ``J* omega0*^2 / 2``: U_g = U / J and U = 2 (tau_m + c omega_d) (st3), with omega_d = 0
    (the atlas's ``u_max_Nm``); None for a system that is not the blade.

    Parameters
    ----------
    scenario : Scenario
        The scenario: its blade's J and omega0.

    Returns
    -------
    float or None
    """
    if scenario.blade is None:
        return None
    b = scenario.blade
    return float(0.5 * b.params.J * b.omega0**2)


def loop_implementation(loop: str, *, control_period: float | None = None,
                        measurement_period: float | None = None,
                        input_delay: float = 0.0, measurement_delay: float = 0.0,
                        noise_std: float | tuple[float, ...] = 0.0, noise_seed: int = 0
                        ) -> Implementation:
    """The :class:`~thermobeam.robustness.loops.Implementation` of a digital controller of period
    ``control_period`` and of the delays: output feedback holds its command and samples its
    measurements on one clock (the atlas's ``"both"``), state feedback holds its command
    computed from the state sampled at the clock.  Without a ``control_period``, output
    feedback may sample its measurements alone (``measurement_period``), its command
    continuous.

    Parameters
    ----------
    loop : str
        The loop (:class:`~thermobeam._core.loop.Loop`); ``"output-feedback"`` also samples
        its measurements, any other loop only holds its command.
    control_period : float, optional
        The controller's period (time units, > 0); None: continuous.
    measurement_period : float, optional
        Output feedback: the period of the sampled measurements (> 0; equal to
        ``control_period`` when both are given); None: that of ``control_period``.
    input_delay, measurement_delay : float
        The delays (time units, >= 0; 0: none).
    noise_std : float or tuple of float
        Noise on the sampled measurements (output feedback with a period; one value or one
        per signal; 0: none).
    noise_seed : int
        Seed of that noise.

    Returns
    -------
    Implementation
    """
    return Implementation(
        control_period=control_period,
        measurement_period=(control_period if measurement_period is None else measurement_period)
        if loop == Loop.OUTPUT_FEEDBACK else measurement_period,
        input_delay=input_delay, measurement_delay=measurement_delay, noise_std=noise_std,
        noise_seed=noise_seed)


def _fraction(key: str, value: float, unit: float) -> Fraction:
    r = Fraction(value / unit).limit_denominator(10**6)
    if abs(float(r) * unit - value) > 1e-9 * value:
        raise ParameterError(key, f"and the output cadence dt_out = {unit:g} have no common "
                             "step: choose a dt_out that is a multiple of it", value)
    return r


def exact_step(impl: Implementation, dt_out: float, t_final: float) -> float:
    """The step of the exact propagator: the largest step that divides ``dt_out`` and the
    period (at most the period) or each delay (at most a twentieth of the smallest delay,
    the accuracy of the delayed signal's interpolation); ``dt_out`` for the continuous loop
    without delay.  Refused (ParameterError naming the period or delay) when that step is
    more than :data:`MAX_REFINEMENT` times finer than asked, or the run would take more than
    :data:`MAX_STEPS` steps.

    Parameters
    ----------
    impl : Implementation
        The implementation: its period or its delays.
    dt_out : float
        The output cadence (time units, > 0).
    t_final : float
        The run's final time (for the count of steps).

    Returns
    -------
    float
        The step (time units).
    """
    dt_out = real("dt_out", dt_out, positive=True)
    if impl.sampled:
        key = "control_period" if impl.control_period is not None else "measurement_period"
        times, target = {key: impl.period}, impl.period
    else:
        times = {k: v for k, v in (("input_delay", impl.input_delay),
                                   ("measurement_delay", impl.measurement_delay)) if v > 0}
        if not times:
            return dt_out
        key = min(times, key=times.get)
        target = times[key] / 20
    ratios = [Fraction(1)] + [_fraction(k, v, dt_out) for k, v in times.items()]
    common = math.lcm(*(r.denominator for r in ratios))
    base = dt_out * math.gcd(*(r.numerator * (common // r.denominator) for r in ratios)) / common
    step = base / math.ceil(base / target - 1e-9)
    if step < target / MAX_REFINEMENT * (1 - 1e-9):
        raise ParameterError(key, f"and the output cadence dt_out = {dt_out:g} have a common "
                             f"step of only {step:.3g}, more than {MAX_REFINEMENT} times "
                             f"finer than {target:.3g}: choose a dt_out that is a multiple "
                             "of it", times[key])
    steps = round(t_final / step)
    if steps > MAX_STEPS:
        raise ParameterError(key, f"needs {steps:.3g} exact steps of {step:.3g} to t_final = "
                             f"{t_final:g} (at most {MAX_STEPS:.0e})", times[key])
    return step


def _time_method(requested: str, impl: Implementation, what: str = "an implemented loop"
                 ) -> str:
    """The integrator used for ``what``: exact exponential steps (``'expm-zoh'`` with held
    signals, ``'expm-delay'`` with delays, else ``'expm'``); 'radau' is switched with a
    warning, any other request but 'expm' refused."""
    used = "expm-zoh" if impl.sampled else (
        "expm-delay" if impl.input_delay > 0 or impl.measurement_delay > 0 else "expm")
    if requested == "radau":
        warnings.warn(f"{what} is integrated exactly by exponential steps ('{used}'), not by "
                      "the requested 'radau'; pass method='expm' to choose it",
                      MethodSwitchWarning, stacklevel=3)
    elif requested != "expm":
        raise ParameterError("method", f"{what} is integrated exactly by exponential steps: "
                             "'expm'", requested)
    return used


def check_implemented(scenario: Scenario, loop: str, impl: Implementation,
                      u_max: float | None = None) -> float:
    """Check an implemented run of ``scenario`` (its ``simulation`` settings) before any work;
    the exact step (:func:`exact_step`).  ParameterError names the key at fault.

    Parameters
    ----------
    scenario : Scenario
        The scenario: its ``simulation`` settings (``t_final``, ``dt_out``).
    loop : str
        ``"state-feedback"`` or ``"output-feedback"`` (state feedback takes no measurement
        period or delay).
    impl : Implementation
        The implementation; no period or delay may exceed ``t_final``.
    u_max : float, optional
        The limit ``|U_g| <= u_max`` (> 0; needs ``impl.control_period``); None: none.

    Returns
    -------
    float
        The exact step (:func:`exact_step`).
    """
    if loop not in CLOSED_LOOPS:
        raise ParameterError("loop", "an implementation needs a designed law: one of "
                             f"{CLOSED_LOOPS}", loop)
    if loop == Loop.STATE_FEEDBACK:
        if impl.measurement_delay > 0:
            raise ParameterError("measurement_delay", "delays the measurements of the "
                                 "observer: only for loop='output-feedback' (state feedback "
                                 "uses the true state; its delay is an input delay)",
                                 impl.measurement_delay)
        if impl.measurement_period is not None:
            raise ParameterError("measurement_period", "samples the measurements of the "
                                 "observer: only for loop='output-feedback'",
                                 impl.measurement_period)
    if u_max is not None:
        real("u_max", u_max, positive=True)
        if impl.control_period is None:
            raise ParameterError("u_max", "limits the held command: needs a control_period")
    sim = scenario.simulation
    # Against the run's time scale: a period or a delay beyond t_final is no implementation
    # of the law at all (the command never changes or never arrives), and an extreme one
    # would reach the step arithmetic as an overflow.
    for key, value in (("control_period", impl.control_period),
                       ("measurement_period", impl.measurement_period),
                       ("input_delay", impl.input_delay),
                       ("measurement_delay", impl.measurement_delay)):
        if value is not None and value > sim.t_final:
            raise ParameterError(key, f"must not exceed t_final = {sim.t_final:g} (the run "
                                 "would never see the law act)", value)
    return exact_step(impl, sim.dt_out, sim.t_final)


def simulate_implemented(scenario: Scenario, loop: str, impl: Implementation, *,
                         u_max: float | None = None, design: LoopDesign | None = None
                         ) -> Results:
    """Simulate the ``loop`` of ``scenario`` (``'state-feedback'`` or ``'output-feedback'``,
    designed from ``scenario.design`` as an ideal run's) under ``impl``, the applied
    input limited to ``|U_g| <= u_max`` (needs ``impl.control_period``), from the scenario's
    initial data to its ``simulation.t_final`` with outputs every ``simulation.dt_out``
    (module docstring).

    Checked before any work (:func:`check_implemented`), with the memory of the dense loop.
    A run whose ||z|| passes the ideal run's blow-up threshold (1e150) stops there and raises
    :class:`~thermobeam.errors.SimulationBlowUp` with the part computed as ``exc.results``
    (``implementation.blew_up`` true), for the caller to save.

    Parameters
    ----------
    scenario : Scenario
        The scenario: design, initial data and ``simulation`` settings (its ``method``:
        ``"expm"``, or ``"radau"`` switched with a
        :class:`~thermobeam.numerics.simulate.MethodSwitchWarning`).
    loop : str
        ``"state-feedback"`` or ``"output-feedback"``.
    impl : Implementation
        The implementation (:func:`loop_implementation`).
    u_max : float, optional
        The limit ``|U_g| <= u_max`` of the applied input (> 0); None: none.
    design : LoopDesign, optional
        A design of this ``loop`` on the scenario's grid to reuse
        (:func:`~thermobeam.runs.run.design_loop`); None: designed here.

    Returns
    -------
    Results
        With its ``implementation`` (:class:`~thermobeam.runs.results.ImplementationRecord`).
    """
    step = check_implemented(scenario, loop, impl, u_max)
    sim = scenario.simulation
    if design is not None:
        grid = design.plant.grid
        if design.loop != loop:
            raise ParameterError("design", f"is for loop '{design.loop}', not '{loop}'")
        if (grid.N, grid.kind.value) != (sim.nx, sim.discretisation):
            raise ParameterError("design", f"is on the {grid.kind.value} grid with nx = "
                                 f"{grid.N}, the scenario's is {sim.discretisation} with nx = "
                                 f"{sim.nx}")
        if design.parameters != scenario.design:
            raise ParameterError("design", "was made with other [design] settings than the "
                                 "scenario's")
    used = _time_method(sim.method, impl)
    sy = scenario.system
    states = layout_size(sim.nx, sy.n, sy.m) * (1 if loop == Loop.STATE_FEEDBACK else 2)
    require_memory(f"the dense {loop} loop ({states} states: plant, law, operator and its "
                   "exact steps)",
                   closed_loop_bytes(sim.nx, sy.n, sy.m, loop, "expm", sim.discretisation))
    start = time.perf_counter()
    if design is None:
        design = design_loop(scenario, loop)
    lp = LinearLoop.from_design(design)
    run = _run_loop(lp, impl, initial_loop_state(scenario, design), sim, step, u_max)
    record = _implementation_record(scenario, impl, u_max, step, run, lp.rate(impl))
    traj, extra = _design_trajectory(scenario, design, impl, run, used, step, run.z)
    res = Results(scenario=scenario, design=design, trajectory=traj,
                  simulation_time_s=run.seconds, total_time_s=time.perf_counter() - start,
                  grid_warnings=_grid_warnings(design, scenario, loop), extra_data=extra,
                  error=None if run.blow_up is None else str(run.blow_up),
                  implementation=record)
    if run.blow_up is not None:
        run.blow_up.results = res
        raise run.blow_up
    return res


@dataclass(frozen=True, eq=False)
class _LoopRun:
    """A run of :func:`~thermobeam.robustness.loops.simulate_loop` cut at a blow-up: the output
    times
    ``t`` (exactly on the output grid), loop states ``z``, applied input ``U``, ``norm`` of the
    d-off loop state, the fitted ``rate``, ``saturated_fraction``, the ``blow_up`` that
    stopped it (None: it reached t_final) and its wall time ``seconds``."""

    t: np.ndarray
    z: np.ndarray
    U: np.ndarray
    norm: np.ndarray
    rate: float
    saturated_fraction: float
    blow_up: SimulationBlowUp | None
    seconds: float


def _run_loop(lp: LinearLoop, impl: Implementation, z0: np.ndarray, sim: Any, step: float,
              u_max: float | None) -> _LoopRun:
    """``lp`` under ``impl`` from ``z0`` to ``sim.t_final``, outputs every ``sim.dt_out``;
    past the ideal run's blow-up threshold (of ||z|| relative to its start) the last state is
    dropped and the blow-up recorded."""
    keep = lp.system().keep
    threshold = COMMON_OPTIONS["blowup_threshold"]
    norm0 = float(np.linalg.norm(z0[keep])) or 1.0  # from rest: the threshold absolute
    outputs = round(sim.t_final / sim.dt_out)
    t0 = time.perf_counter()
    tr = simulate_loop(lp, impl, z0, sim.t_final, step=step, u_max=u_max,
                       blow_up=threshold / norm0, outputs=outputs)
    seconds = time.perf_counter() - t0
    t, Z, U, norm = tr.t, tr.z, tr.U, tr.norm
    if tr.blow_up is not None:  # the last state passed the threshold: keep the rest
        t, Z, U, norm = t[:-1], Z[:-1], U[:-1], norm[:-1]
    grid = output_times(sim.t_final, sim.dt_out)[:t.size]  # the same times, exactly
    if grid.size != t.size or not np.allclose(grid, t, rtol=0, atol=1e-9 * sim.t_final):
        raise RuntimeError("the simulation's output times are not the dt_out grid")
    t = grid
    return _LoopRun(t, Z, U, norm, float(tr.rate), float(tr.saturated_fraction), tr.blow_up,
                    seconds)


def _implementation_record(scenario: Scenario, impl: Implementation, u_max: float | None,
                           step: float, run: _LoopRun, loop_rate: float
                           ) -> ImplementationRecord:
    unit = input_unit_Nm(scenario)
    return ImplementationRecord(
        control_period=impl.control_period, measurement_period=impl.measurement_period,
        input_delay=impl.input_delay, measurement_delay=impl.measurement_delay, u_max=u_max,
        u_max_Nm=None if u_max is None or unit is None else u_max * unit, step=step,
        saturated_fraction=run.saturated_fraction, rate_fit=run.rate, loop_rate=loop_rate,
        blew_up=run.blow_up is not None, noise_std=impl.noise_std, noise_seed=impl.noise_seed)


def _design_trajectory(scenario: Scenario, design: LoopDesign, impl: Implementation,
                       run: _LoopRun, used: str, step: float, z: np.ndarray
                       ) -> tuple[Trajectory, dict]:
    """The run as the design's :class:`~thermobeam.runs.results.Results` holds it, from ``z``:
    the loop state in the design's coordinates ``[S; e]``; adds ``loop_state_norm``."""
    sim = scenario.simulation
    traj = Trajectory(run.t, z, run.U, used, step,
                      info={"steps": round(float(run.t[-1]) / step)},
                      method_requested=sim.method)
    # simulate_loop's U at t_i is the input the plant receives there: the held command (its
    # left limit at t_i), the delayed command at t_i - tau; without either it is the law's
    # command F S_hat(t_i) itself (plant_trajectory's default, the same numbers).
    held_or_delayed = impl.control_period is not None or impl.input_delay > 0
    traj, extra = plant_trajectory(scenario, design, traj, U=run.U if held_or_delayed else None)
    extra["loop_state_norm"] = (("t",), run.norm, {
        "long_name": "norm of the loop state [S; e] without d (its fitted rate: "
                     "implementation.rate_fit)", "units": "1"})
    return traj, extra


def _grid_warnings(design: LoopDesign, scenario: Scenario, loop: str) -> tuple[str, ...]:
    grid, d = design.plant.grid, scenario.design
    return tuple(str(w) for w in grid_warnings(grid.kind.value, grid.N, loop, d.kernel_nx,
                                               d.observer_nx))


# --- the full Timoshenko plant under the slender design (--model timoshenko) ------------------

def full_model(scenario: Scenario) -> TimoshenkoModel:
    """The full Timoshenko model of the scenario's blade with its ``[model]`` settings (mu
    default: the blade's own; the root of ``[model] root``, default the paper's root moment,
    damped by ``root_damping``) and its structural damping (``[damping]``: alpha, tau).

    Parameters
    ----------
    scenario : Scenario
        A blade scenario with ``[model] kind = "timoshenko"`` (ParameterError otherwise).

    Returns
    -------
    TimoshenkoModel
    """
    if scenario.blade is None or scenario.model.kind != "timoshenko":
        raise ParameterError("[model] kind", 'the full plant needs a blade scenario with kind '
                             '= "timoshenko"', scenario.model.kind)
    ms, blade = scenario.model, scenario.blade
    return TimoshenkoModel.from_blade(blade, mu=ms.mu, root=ms.root).with_(
        root_damping=ms.root_damping)


def full_loop(design: LoopDesign, model: TimoshenkoModel, u1_source: str = "state"
              ) -> LinearLoop:
    """The loop of a slender ``design`` on the full plant of ``model`` on the design's grid:
    :func:`~thermobeam.robustness.full_plant.full_plant_loop` of its law (and observer), or for the
    open loop the full plant alone with U = 0 (a law F = 0).

    Parameters
    ----------
    design : LoopDesign
        The slender design of the open, state- or output-feedback loop.
    model : TimoshenkoModel
        The full model.
    u1_source : str
        Where the root moment u1 is computed from, ``"state"`` or ``"estimate"``
        (:func:`~thermobeam.robustness.full_plant.full_plant_loop`).

    Returns
    -------
    LinearLoop
    """
    if design.controller is None:
        p = design.plant
        lp = LinearLoop("open", p.A, p.B, measurement_map(p), np.zeros((1, p.layout.size)),
                        design.keep)
    else:
        lp = LinearLoop.from_design(design)
    return full_plant_loop(lp, design.plant, model, u1_source=u1_source)


def full_plant_bytes(scenario: Scenario, loop: str) -> float:
    """Peak memory of :func:`simulate_full_plant`, summed over its phases: the slender design
    (:func:`~thermobeam._core.resources.closed_loop_bytes`; the open loop's plant counted as a state
    feedback's), the dense full plant (its own estimate, 14 F^2 float64), the exact step of the
    loop (``expm`` of the loop with its held and delayed inputs) and the loop's eigenvalues.

    Parameters
    ----------
    scenario : Scenario
        The scenario: its ``simulation`` grid (``nx``, ``discretisation``) and system sizes.
    loop : str
        ``"open"``, ``"state-feedback"`` or ``"output-feedback"``.

    Returns
    -------
    float
        The estimate in bytes.
    """
    sim, sy = scenario.simulation, scenario.system
    S = layout_size(sim.nx, sy.n, sy.m)
    F = 5 * sim.nx + 2 + sy.m  # TimoshenkoLayout.size
    nz = F + (S if loop == Loop.OUTPUT_FEEDBACK else 0)
    design = closed_loop_bytes(sim.nx, sy.n, sy.m, "state-feedback" if loop == Loop.OPEN else loop,
                               "expm", sim.discretisation)
    return design + 8.0 * 14 * F * F + expm_propagator_bytes(nz + 8) + 8.0 * 4 * nz * nz


def simulate_full_plant(scenario: Scenario, loop: str, impl: Implementation | None = None,
                        *, u_max: float | None = None, design: LoopDesign | None = None,
                        cache: dict | None = None) -> Results:
    """The ``loop`` of ``scenario`` (designed on the slender model, as an ideal run's, or the
    given ``design`` of that loop) simulated on the full Timoshenko plant of its ``[model]``
    (:func:`full_model`, :func:`full_loop`) under ``impl`` (default: the ideal loop; held
    command, sampled and noisy measurements, delays and ``u_max`` as
    :func:`simulate_implemented`), by exact exponential steps
    (:func:`~thermobeam.robustness.loops.simulate_loop`).

    Initial data: the full state with the physical fields of the scenario's slender initial
    state (:func:`~thermobeam.robustness.full_plant.full_state_from_slender`: Phi_t = 0, Phi(0) =
    0, the slender model's quasi-static curvature), and the observer error of the slender run.  The
    loop state ``z = [P; e]`` becomes :class:`~thermobeam.runs.results.Results` (the slender
    variables ``Pi P``) with its ``full_plant`` (the full model's energies).  Checked before any
    work; a blow-up (||z|| past 1e150 times its start) stops the run and raises
    :class:`~thermobeam.errors.SimulationBlowUp` with the part computed as
    ``exc.results``, for the caller to save.

    ``cache``: a dict shared between runs of one ``design`` (reproduce's d = 0 run), in which
    the loop on the full plant and its rightmost eigenvalue are kept.

    Parameters
    ----------
    scenario : Scenario
        A blade scenario with ``[model] kind = "timoshenko"``: its design, initial data,
        ``simulation`` settings and ``[model]`` (``u1_source``).
    loop : str
        ``"open"``, ``"state-feedback"`` or ``"output-feedback"``.
    impl : Implementation, optional
        The implementation (default: the ideal loop; the open loop takes none).
    u_max : float, optional
        The limit ``|U_g| <= u_max`` of the applied input (> 0; needs
        ``impl.control_period``); None: none.
    design : LoopDesign, optional
        The slender design of ``loop`` (default: designed here).
    cache : dict, optional
        Shared between runs of one design (above); None: a new one.

    Returns
    -------
    Results
        With its ``implementation`` and ``full_plant``
        (:class:`~thermobeam.runs.results.FullPlantRun`).
    """
    one_of("loop", loop, ("open", *CLOSED_LOOPS))
    impl = Implementation() if impl is None else impl
    model = full_model(scenario)
    scenario.check_model(loop)
    if design is not None and design.loop != loop:
        raise ParameterError("design", f"is for loop '{design.loop}', not '{loop}'")
    sim = scenario.simulation
    if loop == Loop.OPEN:
        if impl != Implementation() or u_max is not None:
            raise ParameterError("impl", "the open loop has no law to implement")
        step = exact_step(impl, sim.dt_out, sim.t_final)
    else:
        step = check_implemented(scenario, loop, impl, u_max)
    used = _time_method(sim.method, impl, what="a loop on the full plant")
    F = 5 * sim.nx + 2 + scenario.system.m
    require_memory(f"the {loop} loop on the dense full Timoshenko plant ({F} states)",
                   full_plant_bytes(scenario, loop))
    start = time.perf_counter()
    design = design if design is not None else design_loop(scenario, loop)
    u1_source = scenario.model.u1_source
    cache = {} if cache is None else cache
    key = (design, model.mu, model.root_damping, u1_source)  # a design is keyed by identity
    if key not in cache:
        lp = full_loop(design, model, u1_source)
        cache[key] = lp, lp.rate()
    lp, rightmost = cache[key]
    fp = full_timoshenko_plant(model, design.plant.grid)
    z_s = initial_loop_state(scenario, design)  # [S0] or [S0; e0] of the slender run
    n, n_p = design.size, fp.layout.size
    P0 = full_state_from_slender(z_s[:n], design.plant, scenario.blade, fp)
    run = _run_loop(lp, impl, np.r_[P0, z_s[n:]], sim, step, u_max)
    # The ideal loop's rate is its rightmost eigenvalue: computed once.
    loop_rate = rightmost if impl == Implementation() else lp.rate(impl)
    record = _implementation_record(scenario, impl, u_max, step, run, loop_rate)
    P, e = run.z[:, :n_p], run.z[:, n_p:]
    Pi = fp.slender_projection(scenario.system.n)
    traj, extra = _design_trajectory(scenario, design, impl, run, used, step,
                                     np.hstack([P @ Pi.T, e]))
    extra["loop_state_norm"][2]["long_name"] = ("norm of the loop state [P; e] without d (P "
                                                "the full plant's state)")
    # What the plant received: dP/dt = A_p P + B_p U_a + G_e e (G_e: u1 from the estimate).
    plant = lp.plant
    dP = P @ plant.A.T + np.outer(run.U, plant.B[:, 0])
    if u1_source == "estimate":
        dP += e @ plant.from_error.T
        u1 = (P @ Pi.T + e) @ slender_u1_row(design.plant, model)
    else:
        u1 = P @ fp.u1_row
    ms = scenario.model
    model_record = ModelRecord(kind=ms.kind, mu=float(model.mu),
                               mu_physical=float(scenario.blade.mu_phys),
                               root_damping=float(model.root_damping), u1_source=u1_source,
                               rightmost_eigenvalue=float(rightmost))
    res = Results(scenario=scenario, design=design, trajectory=traj,
                  simulation_time_s=run.seconds, total_time_s=time.perf_counter() - start,
                  grid_warnings=_grid_warnings(design, scenario, loop), extra_data=extra,
                  error=None if run.blow_up is None else str(run.blow_up),
                  implementation=record, full_plant=FullPlantRun(model_record, fp, P, dP, u1))
    if run.blow_up is not None:
        run.blow_up.results = res
        raise run.blow_up
    return res
