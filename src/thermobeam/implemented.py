"""A designed loop simulated as it is implemented: held command, sampled measurements, delays,
an actuator limit (``thermobeam simulate --control-period / --input-delay /
--measurement-delay / --u-max``).

:func:`simulate_implemented` designs the loop as :func:`thermobeam.runs.simulate_scenario`
does, then runs it through :func:`thermobeam.loops.simulate_loop` (exact exponential steps;
the held command and samples updated every period; delays by the method of steps, the delayed
signal interpolated linearly in its stored history; ``|U| <= u_max`` by clipping the held
command, which the observer sees) from the scenario's initial data, d included.  The loop
state ``z = [S; e]`` (``e = S_hat - S``, output feedback) becomes the usual
:class:`~thermobeam.results.Results`: the plant's fields, the observer's estimates and errors
(:func:`thermobeam.runs.plant_trajectory`), the input the plant *received* (held, clipped,
delayed), the energies and the physical-unit series, written and summarised like any run.
What the implementation adds is :class:`ImplementationRecord` (``summary.json``'s
``"implementation"``, results.nc's ``implementation_json``) and the series
``loop_state_norm``.  Units: dimensionless (time t = omega0* t*, input U_g), except
``u_max_Nm``.

The outputs come every ``dt_out`` like an ideal run's, so the propagator's step divides both
``dt_out`` and the implementation's times (:func:`exact_step`).
"""

from __future__ import annotations

import json
import math
import time
import warnings
from dataclasses import dataclass, fields
from fractions import Fraction
from functools import cached_property
from typing import Any

import numpy as np

from .errors import ParameterError, SimulationBlowUp
from .loops import Implementation, LinearLoop, simulate_loop
from .records import Record, jsonable
from .resolution import grid_warnings
from .resources import closed_loop_bytes, layout_size, require_memory
from .results import Results, RunSummary
from .runs import design_loop, initial_loop_state, plant_trajectory
from .scenario import Scenario
from .simulate import COMMON_OPTIONS, MethodSwitchWarning, Trajectory, output_times
from .validation import real

#: The loops an implementation applies to (the open loop has no law to implement).
IMPLEMENTED_LOOPS = ("state-feedback", "output-feedback")
#: The step may be at most this many times finer than the period (or than a twentieth of the
#: smallest delay) to fit the output cadence; a finer one is refused (its cost grows with it).
MAX_REFINEMENT = 100
#: At most this many exact steps in one run (each a dense matrix-vector product).
MAX_STEPS = 10_000_000


@dataclass(frozen=True)
class ImplementationRecord(Record):
    """How the law was implemented and what it did (``summary.json``'s ``"implementation"``).

    ``control_period``: the command held (zero-order hold) for this period, the state (state
    feedback) or the three measurements (output feedback) sampled at the same clock;
    ``measurement_period``: the measurements sampled at that clock (None for state feedback);
    ``input_delay``, ``measurement_delay``: the delays (0: none); ``u_max``: the limit
    ``|U_g| <= u_max`` of the applied input (None: none) and ``u_max_Nm`` the same limit on
    the blade's input ``J* omega0*^2 U_g`` in N m (:func:`input_unit_Nm`); ``step``: the exact
    propagator's step; ``saturated_fraction``: of the control updates, those clipped;
    ``rate_fit``: the fitted exponential rate (1/time, negative: decaying) of
    ``loop_state_norm`` = ||z|| on the d-off states over the second half of the run (after a
    blow-up: the mean growth rate up to it); ``loop_rate``: the exponential rate of the
    linear loop under this implementation, without the limit
    (:meth:`thermobeam.loops.LinearLoop.rate`: log(spectral radius)/h of the one-period map,
    or the rightmost root of the delay-line discretisation), a computation independent of the
    time stepping; ``blew_up``: the run stopped at the blow-up threshold.
    """

    control_period: float | None
    measurement_period: float | None
    input_delay: float
    measurement_delay: float
    u_max: float | None
    u_max_Nm: float | None
    step: float
    saturated_fraction: float
    rate_fit: float
    loop_rate: float
    blew_up: bool


@dataclass(frozen=True, kw_only=True)
class ImplementedRunSummary(RunSummary):
    """:class:`~thermobeam.results.RunSummary` with the ``implementation`` of the run."""

    implementation: ImplementationRecord


@dataclass(kw_only=True)
class ImplementedResults(Results):
    """:class:`~thermobeam.results.Results` of an implemented loop: the trajectory's ``U`` is
    the input the plant received; ``implementation`` is what the summary adds."""

    implementation: ImplementationRecord

    @cached_property
    def summary(self) -> ImplementedRunSummary:
        base = Results.summary.func(self)
        return ImplementedRunSummary(**{f.name: getattr(base, f.name) for f in fields(base)},
                                     implementation=self.implementation)

    def _attributes(self) -> dict[str, Any]:
        attrs = super()._attributes()
        attrs["implementation_json"] = json.dumps(jsonable(self.implementation))
        return attrs


def input_unit_Nm(scenario: Scenario) -> float | None:
    """N m per unit of the general-form input U_g of the blade, ``J* omega0*^2`` (U_g =
    torque / (J* omega0*^2), the atlas's ``u_max_Nm``); None for a system that is not the
    blade."""
    if scenario.blade is None:
        return None
    b = scenario.blade
    return float(b.params.J * b.omega0**2)


def loop_implementation(loop: str, *, control_period: float | None = None,
                        input_delay: float = 0.0, measurement_delay: float = 0.0
                        ) -> Implementation:
    """The :class:`~thermobeam.loops.Implementation` of a digital controller of period
    ``control_period`` and of the delays: output feedback holds its command and samples its
    measurements on one clock (the atlas's ``"both"``), state feedback holds its command
    computed from the state sampled at the clock."""
    return Implementation(
        control_period=control_period,
        measurement_period=control_period if loop == "output-feedback" else None,
        input_delay=input_delay, measurement_delay=measurement_delay)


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
    :data:`MAX_STEPS` steps."""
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


def _time_method(requested: str, impl: Implementation) -> str:
    """The integrator used: exact exponential steps (``'expm-zoh'`` with held signals,
    ``'expm-delay'`` with delays, else ``'expm'``); 'radau' is switched with a warning, any
    other request but 'expm' refused."""
    used = "expm-zoh" if impl.sampled else (
        "expm-delay" if impl.input_delay > 0 or impl.measurement_delay > 0 else "expm")
    if requested == "radau":
        warnings.warn(f"an implemented loop is integrated exactly by exponential steps "
                      f"('{used}'), not by the requested 'radau'; pass method='expm' to choose "
                      "it", MethodSwitchWarning, stacklevel=3)
    elif requested != "expm":
        raise ParameterError("method", "an implemented loop is integrated exactly by "
                             "exponential steps: 'expm'", requested)
    return used


def check_implemented(scenario: Scenario, loop: str, impl: Implementation,
                      u_max: float | None = None) -> float:
    """Check an implemented run of ``scenario`` (its ``simulation`` settings) before any work;
    the exact step (:func:`exact_step`).  ParameterError names the key at fault."""
    if loop not in IMPLEMENTED_LOOPS:
        raise ParameterError("loop", "an implementation needs a designed law: one of "
                             f"{IMPLEMENTED_LOOPS}", loop)
    if loop == "state-feedback":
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
    return exact_step(impl, sim.dt_out, sim.t_final)


def simulate_implemented(scenario: Scenario, loop: str, impl: Implementation, *,
                         u_max: float | None = None) -> ImplementedResults:
    """Simulate the ``loop`` of ``scenario`` (``'state-feedback'`` or ``'output-feedback'``,
    designed from ``scenario.design`` as an ideal run's) under ``impl``, the applied
    input limited to ``|U_g| <= u_max`` (needs ``impl.control_period``), from the scenario's
    initial data to its ``simulation.t_final`` with outputs every ``simulation.dt_out``
    (module docstring).

    Checked before any work (:func:`check_implemented`), with the memory of the dense loop.
    A run whose ||z|| passes the ideal run's blow-up threshold (1e150) stops there and raises
    :class:`~thermobeam.errors.SimulationBlowUp` with the part computed as ``exc.results``
    (``implementation.blew_up`` true), for the caller to save."""
    step = check_implemented(scenario, loop, impl, u_max)
    sim = scenario.simulation
    used = _time_method(sim.method, impl)
    sy = scenario.system
    states = layout_size(sim.nx, sy.n, sy.m) * (1 if loop == "state-feedback" else 2)
    require_memory(f"the dense {loop} loop ({states} states: plant, law, operator and its "
                   "exact steps)",
                   closed_loop_bytes(sim.nx, sy.n, sy.m, loop, "expm", sim.discretisation))
    start = time.perf_counter()
    design = design_loop(scenario, loop)
    grid, d = design.plant.grid, scenario.design
    warned = tuple(str(w) for w in grid_warnings(grid.kind.value, grid.N, loop, d.kernel_nx,
                                                 d.observer_nx))
    lp = LinearLoop.from_design(design)
    z0 = initial_loop_state(scenario, design)
    keep = lp.system().keep
    threshold = COMMON_OPTIONS["blowup_threshold"]
    norm0 = max(float(np.linalg.norm(z0[keep])), 1e-300)
    outputs = round(sim.t_final / sim.dt_out)
    sim_start = time.perf_counter()
    tr = simulate_loop(lp, impl, z0, sim.t_final, step=step, u_max=u_max,
                       blow_up=threshold / norm0, outputs=outputs)
    simulated = time.perf_counter() - sim_start
    t, Z, U, norm = tr.t, tr.z, tr.U, tr.norm
    blow_up = None
    if t[-1] < sim.t_final * (1 - 1e-9):  # the last state passed the threshold: keep the rest
        blow_up = SimulationBlowUp(float(t[-1]), "the loop state's norm ||z|| (without d)",
                                   float(norm[-1]), threshold)
        t, Z, U, norm = t[:-1], Z[:-1], U[:-1], norm[:-1]
    t = output_times(sim.t_final, sim.dt_out)[:t.size]  # the same times, exactly on the grid
    unit = input_unit_Nm(scenario)
    record = ImplementationRecord(
        control_period=impl.control_period, measurement_period=impl.measurement_period,
        input_delay=impl.input_delay, measurement_delay=impl.measurement_delay, u_max=u_max,
        u_max_Nm=None if u_max is None or unit is None else u_max * unit, step=step,
        saturated_fraction=float(tr.saturated_fraction), rate_fit=float(tr.rate),
        loop_rate=lp.rate(impl), blew_up=blow_up is not None)
    traj = Trajectory(t, Z, U, used, step, info={"steps": round(float(t[-1]) / step)},
                      method_requested=sim.method)
    # simulate_loop's U at t_i is the input over the step that ends there: the held command
    # (its left limit at t_i), the delayed one at t_i - step; without either the input at t_i
    # is the law's command F S_hat(t_i) itself (plant_trajectory's default).
    held_or_delayed = impl.control_period is not None or impl.input_delay > 0
    traj, extra = plant_trajectory(scenario, design, traj, U=U if held_or_delayed else None)
    extra["loop_state_norm"] = (("t",), norm, {
        "long_name": "norm of the loop state [S; e] without d (its fitted rate: "
                     "implementation.rate_fit)", "units": "1"})
    res = ImplementedResults(scenario=scenario, design=design, trajectory=traj,
                             simulation_time_s=simulated,
                             total_time_s=time.perf_counter() - start, grid_warnings=warned,
                             extra_data=extra, error=None if blow_up is None else str(blow_up),
                             implementation=record)
    if blow_up is not None:
        blow_up.results = res
        raise blow_up
    return res
