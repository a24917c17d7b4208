"""The margins of a digital controller on the full blade, on several grids, cross-checked by
simulation: the atlas of a scenario whose output feedback is digital (``thermobeam atlas
--preset real-blade``).

**Margins** (:func:`margins`; each a :class:`StableRange` of a parameter around its nominal
value, one at a time, the rest nominal).  A range is found by scanning the points :data:`SCAN` from
the nominal value to the search limit on each side (geometric near nominal; the first unstable
point found from nominal bounds the range; a stable loop at every scanned point is reported as
stable to the limit) and bisecting between the last stable and the first unstable point to
:data:`TOL` of the end's deviation from nominal.  An unstable window narrower than the scan's
spacing can be missed: the cross-checks and the line scans of docs/real_blade.md §4 are the
test of that.  Stability is the spectral radius of the sampled loop of the
controller with the full plant (:func:`thermobeam.digital.reduced.reduced_closed_loop`):

* ``input_delay``, ``measurement_delay``: the extra delay (time units 1/omega0) on top of the
  design's, in [-delta, h - delta];
* ``clock``: the factor on every time the controller keeps (its clock's error: the period and
  both delays scale together), in [0.5, 2];
* ``E``, ``G``, ``rho``: factors on the blade's moduli and density, in [0.8, 1.25]
  (:func:`thermobeam.digital.robust.perturbed_plant`);
* ``flow_density``: factor on the flow's density, in [0.1, 10].

**Box corners.**  The 8 corners of the +-5 % box in (E, G, rho), all three changed together.

**Noise** (:func:`noise_response`).  The stationary response to white sensor noise of the
design's standard deviations (:class:`thermobeam.digital.lqg.SensorNoise`): the covariance X of
the loop state solves ``X = M X M^T + B_n V B_n^T`` (the noise enters the estimator through
L), and the RMS tip displacement and commands follow from it; checked against the empirical
covariance of a long noisy run of the same loop.

**Saturation** (:func:`saturation_amplitude`).  With the commands clipped at the actuator
limits (:data:`ACTUATOR_LIMITS_NM`, sources in docs/choices.md), the largest initial tip
displacement (the low-mode initial data of :func:`thermobeam.digital.lqg.low_mode_state`) that the
loop brings back: the energy at the end of the run below its start and below a tenth of the
peak; bisected on a logarithmic scale.  Against it, a bound for every controller
(:func:`recoverable_bound`): for an unstable mode lambda of the continuous plant with left
eigenvector w, the modal amplitude a = w^H x obeys ``d|a|/dt >= Re(lambda) |a| - sum_j |w^H
b_j| u_max_j`` whatever the inputs within the limits, so from ``|a(0)| > sum_j |w^H b_j|
u_max_j / Re(lambda)`` it grows for ever: no controller, at any period or delay, brings such
initial data back (the null-controllable region of a saturated unstable system; Hu & Lin,
*Control Systems with Actuator Saturation*, Birkhauser 2001, ch. 2).

**Cross-checks** (:func:`cross_check`).  Each bounded margin is simulated on a finer plant than
the design's (:func:`thermobeam.digital.lqg.simulate`, the exact sampled loop from the 1 mm data)
at 0.8 and 1.25 times its deviation from nominal (delays rounded to h/40 so that the run can
time them), for 300 time units, long enough for a weak instability to outgrow the decaying
modes: the energy's late growth (:func:`late_growth`, after the transient) must
be below 1 at 0.8 and above 1 at 1.25 (the margin is where it says).  Where the eigenvalues
say the loop is stable again at 1.25 (an unstable window narrower than a quarter of the
deviation), the outside run is taken at the least stable of :data:`WINDOW_FACTORS` instead.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg

from thermobeam._core import validation as check
from thermobeam.digital import lqg as dg
from thermobeam.digital import reduced as dr
from thermobeam.digital import robust as rb
from thermobeam.digital.run import run_digital
from thermobeam.errors import ParameterError
from thermobeam.io.output import atomic_write_text
from thermobeam.io.records import Record
from thermobeam.numerics.spectra import rightmost_eigenvalues
from thermobeam.robustness.implemented import full_loop, full_model
from thermobeam.runs.run import build_plant, design_loop

#: Points scanned on each side before bisecting, as fractions of the way from nominal to the
#: search limit: geometric close to nominal, so that an instability right next to the design
#: point is found (a timing error of 2e-4 destabilised one design), then evenly spaced at
#: 1/80 of the span (0.0025 in E below nominal): a scan with nine points missed unstable
#: windows 0.005 wide in G and rho that a line scan at that step found (docs/real_blade.md §4).
SCAN = (1e-3, 3e-3, *(k / 80 for k in range(1, 81)))
#: Bisection tolerance, relative to the range end's deviation from nominal (so that the
#: cross-checks at 1.25x lie beyond the bracket), with a floor of :data:`TOL_FLOOR` of the
#: search span for an end right at nominal.
TOL = 0.02
TOL_FLOOR = 1e-4
#: Search limits of each margin: (lowest, highest) value of the parameter.
LIMITS: dict[str, tuple[float, float]] = {
    "clock": (0.5, 2.0), "E": (0.8, 1.25), "G": (0.8, 1.25), "rho": (0.8, 1.25),
    "flow_density": (0.1, 10.0)}
#: Actuator limits [N m] for the saturation margin (docs/choices.md, "Actuator limits"): the
#: disk torque of a 1 MW electric machine on a fan shaft at 300 rad/s, and the root moment of
#: a 40 kN piezo stack on a 5 cm arm.
ACTUATOR_LIMITS_NM = (3.3e3, 2.0e3)


@dataclass(frozen=True)
class StableRange(Record):
    """The range of one parameter over which the loop is stable (module docstring).

    Parameters
    ----------
    parameter : str
    nominal : float
    lower, upper : float
        The ends of the stable range (the search limit where ``lower_bounded`` or
        ``upper_bounded`` is False: stable to there).
    lower_bounded, upper_bounded : bool
        Whether an unstable value was found on that side.
    """

    parameter: str
    nominal: float
    lower: float
    upper: float
    lower_bounded: bool
    upper_bounded: bool


def _side(stable: Callable[[float], bool], nominal: float, limit: float) -> tuple[float, bool]:
    """The stable end from ``nominal`` towards ``limit`` (module docstring)."""
    pts = nominal + (limit - nominal) * np.asarray(SCAN)
    good = nominal
    for p in pts:
        if not stable(float(p)):
            lo, hi = good, float(p)
            while abs(hi - lo) > max(TOL * abs(lo - nominal), TOL_FLOOR * abs(limit - nominal)):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if stable(mid) else (lo, mid)
            return lo, True
        good = float(p)
    return float(limit), False


def stable_range(parameter: str, stable: Callable[[float], bool], nominal: float,
                 limits: tuple[float, float]) -> StableRange:
    """The :class:`StableRange` of ``parameter`` given a stability test (module docstring).

    Parameters
    ----------
    parameter : str
        The parameter's name (recorded).
    stable : callable
        ``stable(value)``: whether the loop is stable at that value of the parameter.
    nominal : float
        The nominal value, where the scan of each side starts.
    limits : tuple of (float, float)
        The search limits, (lowest, highest).

    Returns
    -------
    StableRange
    """
    lo, lb = _side(stable, nominal, limits[0])
    hi, ub = _side(stable, nominal, limits[1])
    return StableRange(parameter, float(nominal), lo, hi, lb, ub)


def _radius(ctrl: dg.DigitalController, sampled: dg.SampledPlant) -> float:
    return dr.reduced_loop_rate(ctrl, sampled).radius


@dataclass(frozen=True)
class DigitalMargins(Record):
    """Every margin of a controller on one plant grid (module docstring).

    Parameters
    ----------
    nx : int
        The plant's grid.
    nominal_rate : float
        log(spectral radius)/h of the nominal loop.
    ranges : tuple of StableRange
        input_delay, measurement_delay, clock, E, G, rho, flow_density.
    corners_stable : int
        How many of the 8 corners of the +-5 % (E, G, rho) box are stable.
    corner_worst_rate : float
        The largest rate over the corners.
    """

    nx: int
    nominal_rate: float
    ranges: tuple[StableRange, ...]
    corners_stable: int
    corner_worst_rate: float

    def range(self, parameter: str) -> StableRange:
        """The :class:`StableRange` of ``parameter``.

        Parameters
        ----------
        parameter : str
            One of the ``ranges``' parameters (:data:`PARAMETERS`).

        Returns
        -------
        StableRange
        """
        return next(r for r in self.ranges if r.parameter == parameter)


#: The parameters of the one-at-a-time ranges, in the atlas's order.
#: The timing parameters (they change the clock, not the plant).
TIMING = ("input_delay", "measurement_delay", "clock")
PARAMETERS = (*TIMING, "E", "G", "rho", "flow_density")


def rate_function(ctrl: dg.DigitalController, scenario: Any, parameter: str, nx: int, *,
                  plant: dg.ContinuousPlant | None = None
                  ) -> tuple[Callable[[float], float], float, tuple[float, float]]:
    """The loop's rate as a function of one parameter (module docstring, "Margins").

    Parameters
    ----------
    ctrl : DigitalController
        The (reduced) controller; its period h, delays and inputs.
    scenario : Scenario
        The blade scenario of the full plant.
    parameter : str
        One of :data:`PARAMETERS`.
    nx : int
        The plant's grid.
    plant : ContinuousPlant, optional
        The full plant on that grid, for a timing parameter (default: built here).

    Returns
    -------
    (callable, float, (float, float))
        ``rate(value)``: log(spectral radius) / h of the sampled loop of ``ctrl`` with the
        full plant at that value of the parameter (delays: extra time units; the others:
        factors), the parameter's nominal value, and its search limits.
    """
    c = ctrl.model
    h, du, dy, inputs = c.period, c.input_delay, c.measurement_delay, c.plant.inputs

    def rate(sampled: dg.SampledPlant) -> float:
        return math.log(_radius(ctrl, sampled)) / h

    if parameter in TIMING:
        cp = plant or dg.continuous_plant(full_model(scenario), nx, inputs=inputs)
        if parameter == "input_delay":
            return (lambda e: rate(dg.sample(cp, h, input_delay=du + e, measurement_delay=dy)),
                    0.0, (-du, h - du))
        if parameter == "measurement_delay":
            return (lambda e: rate(dg.sample(cp, h, input_delay=du, measurement_delay=dy + e)),
                    0.0, (-dy, h - dy))
        return (lambda f: rate(dg.sample(cp, h * f, input_delay=du * f,
                                         measurement_delay=dy * f)), 1.0, LIMITS["clock"])
    check.one_of("parameter", parameter, PARAMETERS)
    return (lambda f: rate(rb.perturbed_plant(
        scenario, rb.Perturbation(**{parameter: f}), nx, period=h, input_delay=du,
        measurement_delay=dy, inputs=inputs)), 1.0, LIMITS[parameter])


def margins(ctrl: dg.DigitalController, scenario: Any, nx: int) -> DigitalMargins:
    """Every margin of the (reduced) controller ``ctrl`` on the full plant of ``scenario`` on
    grid ``nx`` (module docstring).

    Parameters
    ----------
    ctrl : DigitalController
        The (reduced) controller; its period h, delays and inputs.
    scenario : Scenario
        The blade scenario of the full plant.
    nx : int
        The plant's grid.

    Returns
    -------
    DigitalMargins
    """
    ranges, nominal_rate = [], math.nan
    c = ctrl.model
    plant = dg.continuous_plant(full_model(scenario), nx, inputs=c.plant.inputs)  # the timings'
    for name in PARAMETERS:
        rate, nominal, limits = rate_function(ctrl, scenario, name, nx, plant=plant)
        if not ranges:
            nominal_rate = rate(nominal)
        ranges.append(stable_range(name, lambda v, rate=rate: rate(v) < 0, nominal, limits))
    corners = [math.log(_radius(ctrl, rb.perturbed_plant(
        scenario, p, nx, period=c.period, input_delay=c.input_delay,
        measurement_delay=c.measurement_delay, inputs=c.plant.inputs))) / c.period
        for p in rb._corners()]
    return DigitalMargins(nx, nominal_rate, tuple(ranges), int(sum(r < 0 for r in corners)),
                          float(max(corners)))


@dataclass(frozen=True)
class NoiseResponse(Record):
    """Stationary RMS response to the sensor noise (module docstring): tip displacement [m],
    disk torque and root moment [N m], and the same from a simulated noisy run
    (``*_simulated``, ``steps`` samples)."""

    tip_rms_m: float
    torque_rms_Nm: float
    moment_rms_Nm: float
    tip_rms_simulated_m: float
    steps: int


def noise_response(ctrl: dg.DigitalController, scenario: Any, nx: int, *,
                   steps: int = 20000, seed: int = 0) -> NoiseResponse:
    """The stationary noise response of ``ctrl`` on the nominal plant of grid ``nx``
    (module docstring): by the discrete Lyapunov equation and by a simulated run.

    Parameters
    ----------
    ctrl : DigitalController
        The controller; its noise levels (``ctrl.noise``) and its clock.
    scenario : Scenario
        The blade scenario of the full plant.
    nx : int
        The plant's grid.
    steps : int
        Samples of the simulated run (its first tenth left out: the start-up transient).
    seed : int
        The seed of the simulated noise (``numpy.random.default_rng``).

    Returns
    -------
    NoiseResponse
    """
    c = ctrl.model
    cp = dg.continuous_plant(full_model(scenario), nx, inputs=c.plant.inputs)
    sp = dg.sample(cp, c.period, input_delay=c.input_delay,
                   measurement_delay=c.measurement_delay)
    M = dr.reduced_closed_loop(ctrl, sp)
    n, k, r = cp.n, cp.n_u, c.plant.n
    lev = {"tip": ctrl.noise.tip, "speed": ctrl.noise.speed, "root": ctrl.noise.root}
    sd = np.array([lev[s] for s in cp.sensors])
    Bn = np.zeros((M.shape[0], sd.size))
    Bn[n + k:] = ctrl.L * sd[None, :]          # unit-variance noise, scaled per sensor
    X = scipy.linalg.solve_discrete_lyapunov(M, Bn @ Bn.T)
    tip = np.zeros(M.shape[0])
    tip[:n] = cp.lift[cp.index["X"]]
    U = np.zeros((k, M.shape[0]))
    U[:, n:n + k] = ctrl.F[:, r:]
    U[:, n + k:] = ctrl.F[:, :r]
    units = dg._units(scenario)
    var_u = np.einsum("ij,jk,ik->i", U, X, U)
    z = np.zeros(M.shape[0])
    rng = np.random.default_rng(seed)
    acc, count = 0.0, 0
    for step in range(steps):
        z = M @ z + Bn @ rng.standard_normal(sd.size)
        if step >= steps // 10:  # past the start-up transient
            acc += float(tip @ z) ** 2
            count += 1
    moment = float(np.sqrt(var_u[1]) * units["moment"]) if k > 1 else float("nan")
    return NoiseResponse(float(np.sqrt(tip @ X @ tip)),
                         float(np.sqrt(var_u[0]) * units["torque"]), moment,
                         float(np.sqrt(acc / count)), steps)


@dataclass(frozen=True)
class Saturation(Record):
    """The saturation margin (module docstring): the limits [N m] (and in the controller's
    units), the largest initial tip displacement brought back [m], the unsaturated peaks
    per metre of initial tip displacement [N m / m] (the loop is linear without limits), and
    the largest any controller could bring back [m] (:func:`recoverable_bound`, on the same
    grid) with the unstable eigenvalue that sets it."""

    limits_Nm: tuple[float, ...]
    limits: tuple[float, ...]
    largest_tip_m: float
    peak_per_metre_Nm: tuple[float, ...]
    any_controller_m: float
    binding_eigenvalue: complex


def recoverable_bound(A: np.ndarray, B: np.ndarray, u_max: Sequence[float], x: np.ndarray
                      ) -> tuple[float, complex]:
    """The largest s for which the initial state ``s x`` of ``x' = A x + B u``,
    ``|u_j| <= u_max_j``, may be brought back by some input (module docstring): ``min`` over
    the unstable eigenvalues lambda (Re lambda > 0, left eigenvector w) of ``sum_j |w^H b_j|
    u_max_j / (Re(lambda) |w^H x|)``; above it no input keeps that mode's amplitude bounded.
    A necessary condition only: below it a controller may still fail.

    Parameters
    ----------
    A : ndarray, (n, n)
    B : ndarray, (n, m)
    u_max : sequence of float, (m,)
        The input limits (> 0).
    x : ndarray, (n,)
        The direction of the initial state.

    Returns
    -------
    (float, complex)
        The bound on s (inf without an unstable mode that x excites), and the eigenvalue that
        sets it.
    """
    A = check.real_array("A", A, ndim=2)
    n = A.shape[0]
    if A.shape != (n, n):
        raise ParameterError("A", f"must be square, has shape {A.shape}", A.shape)
    B = check.real_array("B", B, ndim=2)
    if B.shape[0] != n:
        raise ParameterError("B", f"must have {n} rows (A's), has {B.shape[0]}", B.shape)
    lim = check.vector("u_max", u_max, B.shape[1])
    if np.any(lim <= 0):
        raise ParameterError("u_max", "must be > 0 for every input", u_max)
    x = check.vector("x", x, n)
    lam, W = scipy.linalg.eig(A, left=True, right=False)
    best, which = math.inf, complex("nan")
    for i in np.flatnonzero(lam.real > 0):
        w = W[:, i]
        a = abs(np.vdot(w, x))
        if a == 0.0:
            continue
        s = float(np.abs(w.conj() @ B) @ lim / (lam[i].real * a))
        if s < best:
            best, which = s, complex(lam[i])
    return best, which


def _recovered(run: dg.Transient) -> bool:
    return bool(np.all(np.isfinite(run.E)) and run.E[-1] < run.E[0]
                and run.E[-1] < 0.1 * run.E.max())


def saturation_amplitude(ctrl: dg.DigitalController, scenario: Any, nx: int, *,
                         limits_Nm: Sequence[float] = ACTUATOR_LIMITS_NM,
                         t_final: float = 100.0) -> Saturation:
    """The saturation margin of ``ctrl`` on the nominal plant of grid ``nx`` (module
    docstring), bisected between 1 nm and 10 cm of initial tip displacement.

    Parameters
    ----------
    ctrl : DigitalController
        The controller.
    scenario : Scenario
        The blade scenario of the full plant.
    nx : int
        The plant's grid.
    limits_Nm : sequence of float
        The actuator limits [N m]: disk torque, then root moment (as many as the plant has
        inputs are used).
    t_final : float
        Length of each run (time units 1/omega0).

    Returns
    -------
    Saturation
    """
    c = ctrl.model
    cp = dg.continuous_plant(full_model(scenario), nx, inputs=c.plant.inputs)
    units = dg._units(scenario)
    scale = np.array([units["torque"], units["moment"]])[: cp.n_u]
    lim_nm = np.asarray(limits_Nm, dtype=float)[: cp.n_u]
    lim = lim_nm / scale
    unit = dg.low_mode_state(cp, tip=1.0)       # X = 1 m: scaled below
    free = dg.simulate(ctrl, unit * 1e-3, t_final, plant=cp)
    peak = np.abs(free.u).max(axis=0) * scale / 1e-3

    def ok(log_tip: float) -> bool:
        run = dg.simulate(ctrl, unit * 10.0 ** log_tip, t_final, plant=cp, u_max=lim)
        return _recovered(run)

    lo, hi = -9.0, -1.0                          # 1 nm .. 10 cm
    if not ok(lo):
        best = 0.0
    elif ok(hi):
        best = 10.0 ** hi
    else:
        while hi - lo > 0.01:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if ok(mid) else (lo, mid)
        best = 10.0 ** lo
    bound, which = recoverable_bound(cp.A, cp.B, lim, unit)
    return Saturation(tuple(float(x) for x in lim_nm), tuple(float(x) for x in lim),
                      float(best), tuple(float(x) for x in peak), bound, which)


@dataclass(frozen=True)
class CrossCheck(Record):
    """A margin simulated on a finer plant (module docstring): the parameter and side, the
    values inside (0.8 times the deviation) and outside (1.25 times, or the least stable
    point between 1 and 1.25 times where the loop is stable again at 1.25: an unstable
    window narrower than that), the outside factor, the eigenvalue rates there on the check
    grid, the late energy growth of the simulations (:func:`late_growth`), and whether the
    run decayed inside and grew outside (``agrees``)."""

    parameter: str
    side: str
    inside: float
    outside: float
    outside_factor: float
    rate_inside: float
    rate_outside: float
    growth_inside: float
    growth_outside: float
    agrees: bool


#: Factors of the deviation searched for an unstable window when the loop is stable again
#: at 1.25 (:class:`CrossCheck`).
WINDOW_FACTORS = tuple(1.0 + 0.025 * k for k in range(1, 10))


def cross_check(ctrl: dg.DigitalController, scenario: Any, rng: StableRange, nx: int, *,
                t_final: float = 300.0) -> list[CrossCheck]:
    """Simulate each bounded side of ``rng`` on the grid ``nx`` (module docstring,
    "Cross-checks").

    Parameters
    ----------
    ctrl : DigitalController
        The (reduced) controller whose margin ``rng`` is.
    scenario : Scenario
        The blade scenario of the full plant.
    rng : StableRange
        The range to check (its parameter, nominal value and ends).
    nx : int
        The plant's grid of the simulations and of the eigenvalue rates (finer than the
        design's).
    t_final : float
        Length of each run (time units 1/omega0).

    Returns
    -------
    list of CrossCheck
        One per bounded side.
    """
    c = ctrl.model
    h, du, dy, inputs = c.period, c.input_delay, c.measurement_delay, c.plant.inputs
    name = rng.parameter
    timing = name in TIMING
    # a timing error leaves the plant alone: one plant for every run
    nominal = dg.continuous_plant(full_model(scenario), nx, inputs=inputs) if timing else None
    rate = rate_function(ctrl, scenario, name, nx, plant=nominal)[0]
    out = []
    for side, end, bounded in (("lower", rng.lower, rng.lower_bounded),
                               ("upper", rng.upper, rng.upper_bounded)):
        if not bounded:
            continue

        def value(f: float, end: float = end) -> float:
            return _on_grid(name, rng.nominal + f * (end - rng.nominal), h, du)

        rates = {f: rate(value(f)) for f in (0.8, 1.25)}
        factor = 1.25
        if rates[factor] < 0:  # stable again: simulate inside the unstable window
            window = {f: rate(value(f)) for f in WINDOW_FACTORS}
            factor = max(window, key=window.get)
            rates[factor] = window[factor]
        values = (value(0.8), value(factor))
        ratios = []
        for v in values:
            if timing:
                plant = nominal
                h2, du2, dy2 = h, du, dy
                if name == "input_delay":
                    du2 = du + v
                elif name == "measurement_delay":
                    dy2 = dy + v
                else:
                    h2, du2, dy2 = h * v, du * v, dy * v
                # the controller's model is kept; only the plant's timing changes
                run_ctrl = _retimed(ctrl, h2, du2, dy2)
            else:
                plant, ratio = dg.plant_in_units_of(
                    _changed(scenario, name, v), scenario, nx, inputs=inputs)
                run_ctrl = _retimed(ctrl, h * ratio, du * ratio, dy * ratio)
            run = dg.simulate(run_ctrl, dg.low_mode_state(plant, tip=1e-3), t_final,
                              plant=plant, substeps=_substeps(run_ctrl))
            ratios.append(late_growth(run))
        out.append(CrossCheck(name, side, values[0], values[1], factor, rates[0.8],
                              rates[factor], ratios[0], ratios[1],
                              bool(ratios[0] < 1.0 < ratios[1])))
    return out


def late_growth(run: dg.Transient) -> float:
    """The energy's growth late in a run: its peak over the last tenth of the run over its
    peak over the tenth before (below 1: decaying once the transient has passed; the
    oscillation within a window is taken out by the peaks).

    Parameters
    ----------
    run : Transient
        A run (:func:`thermobeam.digital.lqg.simulate`): its times ``t`` and energy ``E``.

    Returns
    -------
    float
    """
    t = run.t
    last = t >= 0.9 * t[-1]
    before = (t >= 0.8 * t[-1]) & ~last
    return float(run.E[last].max() / run.E[before].max())


def _changed(scenario: Any, name: str, factor: float) -> Any:
    if name == "flow_density":
        return scenario.with_overrides({"flow": {"density": scenario.flow.density * factor}})
    b = scenario.blade.params
    return scenario.with_overrides({"blade": {name: getattr(b, name) * factor}})


def _retimed(ctrl: dg.DigitalController, h: float, du: float, dy: float
             ) -> dg.DigitalController:
    """``ctrl`` with the same matrices, run on a plant whose clock and delays are (h, du, dy)
    in the plant's time (what the simulation uses to time the samples)."""
    return replace(ctrl, model=replace(ctrl.model, period=h, input_delay=du,
                                       measurement_delay=dy))


#: Sub-steps per period of the cross-check runs: the delays are rounded to h / SUBSTEPS.
SUBSTEPS = 40


def _on_grid(name: str, value: float, h: float, du: float) -> float:
    """A cross-check value the exact simulation can time: an extra delay rounded to a
    multiple of h / SUBSTEPS (a clock factor scales every time of the controller, so its
    delays stay whole sub-steps; the other parameters leave the timing alone)."""
    if name in ("input_delay", "measurement_delay"):
        return round(value * SUBSTEPS / h) * h / SUBSTEPS
    return value


def _substeps(ctrl: dg.DigitalController) -> int:
    """Sub-steps per period of a run (the first of 10 and SUBSTEPS on which both delays
    fall)."""
    c = ctrl.model
    for ns in (10, SUBSTEPS):
        dt = c.period / ns
        if all(abs(v / dt - round(v / dt)) < 1e-6 for v in
               (c.input_delay, c.period - c.measurement_delay)):
            return ns
    return SUBSTEPS


# --- the atlas ----------------------------------------------------------------------------------

#: Plant grids of the margins (the design's and two finer) and of the cross-checks.
GRIDS = (32, 48, 72)
CHECK_NX = 64


@dataclass(frozen=True)
class LoopAtlas(Record):
    """One loop's atlas entry: its name and description, the margins on each grid, and (for
    the robust loop) the cross-checks, the noise response, the saturation margin and the
    transient; ``nominal_rates`` where a loop has nothing more (unstable nominal)."""

    name: str
    description: str
    margins: tuple[DigitalMargins, ...] = ()
    cross_checks: tuple[CrossCheck, ...] = ()
    noise: NoiseResponse | None = None
    saturation: Saturation | None = None
    transient: Any = None
    nominal_rates: tuple[float, ...] = ()


@dataclass(frozen=True)
class DigitalAtlas(Record):
    """The atlas of a digital scenario (module docstring): the scenario, the controller's
    clock, the grids, the loops, and the wall time."""

    scenario: str
    period: float
    input_delay: float
    measurement_delay: float
    period_us: float
    grids: tuple[int, ...]
    check_nx: int
    loops: tuple[LoopAtlas, ...]
    wall_time_s: float


def _slender_rates(scenario: Any, grids: Sequence[int]) -> tuple[float, ...]:
    """The rightmost eigenvalue of the paper's state feedback (designed on the slender
    model) on the full plant of each grid."""
    model, cache, out = full_model(scenario), {}, []
    for nx in grids:
        plant = build_plant(scenario, nx=nx)
        design = design_loop(scenario, "state-feedback", plant=plant, cache=cache)
        spec = rightmost_eigenvalues(full_loop(design, model).generator(), 1)
        out.append(float(spec.eigenvalues[0].real))
    return tuple(out)


def run_digital_atlas(scenario: Any, *, grids: Sequence[int] = GRIDS, check_nx: int = CHECK_NX,
                      log: Callable[[str], None] | None = None) -> DigitalAtlas:
    """The atlas of ``scenario`` (module docstring): the robust controller
    (:func:`thermobeam.digital.robust.preset_controller`), the reduced LQG it started from
    and the full-order LQG (both on the robust design's grid, inputs and clock), each
    measured on every grid of ``grids``; the robust loop also cross-checked on ``check_nx``,
    its noise and saturation margins and its transient (:func:`thermobeam.digital.run.
    run_digital`); and the paper's state feedback on the full plant (nominal rates).

    Parameters
    ----------
    scenario : Scenario
        A blade on the full model with Kelvin–Voigt damping (the ``real-blade`` preset).
    grids : sequence of int
        Plant grids of the margins.
    check_nx : int
        Plant grid of the cross-checks.
    log : callable, optional
        Called with one line per step.
    """
    t0 = time.perf_counter()

    def say(msg: str) -> None:
        if log is not None:
            log(msg)

    settings = rb.RobustSettings()
    robust = rb.preset_controller(scenario, settings, log=say)
    cp = dg.continuous_plant(full_model(scenario), settings.nx, inputs=settings.inputs)
    full_lqg = dg.design_lqg(dg.sample(cp, settings.period, input_delay=settings.input_delay,
                                       measurement_delay=settings.measurement_delay))
    loops = []
    for name, ctrl, what in (
            ("robust-digital", robust.controller, "reduced-order controller tuned over the "
             "training set (thermobeam.digital.robust)"),
            ("reduced-lqg", robust.start, "the reduced LQG it starts from "
             "(thermobeam.digital.reduced)"),
            ("full-lqg", full_lqg, "the full-order LQG (thermobeam.digital.lqg)")):
        ms = []
        # the robust loop on every grid; the baselines on the design grid (their grid
        # convergence is docs/digital_control.md's)
        for nx in grids if name == "robust-digital" else grids[:1]:
            ms.append(margins(ctrl, scenario, nx))
            say(f"{name}: margins on nx {nx}: nominal rate {ms[-1].nominal_rate:+.5f}")
        extra: dict[str, Any] = {}
        if name == "robust-digital":
            checks = []
            for r in ms[0].ranges:
                checks += cross_check(ctrl, scenario, r, check_nx)
            extra["cross_checks"] = tuple(checks)
            say(f"{name}: {len(checks)} cross-checks, "
                f"{sum(c.agrees for c in checks)} agree")
            extra["noise"] = noise_response(ctrl, scenario, grids[0])
            extra["saturation"] = saturation_amplitude(ctrl, scenario, grids[0])
            extra["transient"] = run_digital(scenario.with_overrides(
                {"simulation": {"nx": check_nx}}), settings).summary
            say(f"{name}: noise, saturation and transient done")
        loops.append(LoopAtlas(name, what, tuple(ms), **extra))
    slender = _slender_rates(scenario, grids)
    loops.append(LoopAtlas("paper-state-feedback", "the paper's state feedback, designed on "
                           "the slender model, on the full plant (its output feedback cannot "
                           "be designed here: Q1 = 0 leaves the tip force unmeasured)",
                           nominal_rates=slender))
    say("paper's state feedback on the full plant: " + ", ".join(f"{r:+.3f}" for r in slender))
    w0 = float(scenario.blade.omega0)
    return DigitalAtlas(scenario.name, settings.period, settings.input_delay,
                        settings.measurement_delay, settings.period / w0 * 1e6,
                        tuple(grids), check_nx, tuple(loops), time.perf_counter() - t0)


def _fmt_range(r: StableRange, unit: str = "") -> str:
    lo = f"{r.lower - r.nominal:+.4g}" if r.lower_bounded else f"beyond {r.lower - r.nominal:+.3g}"
    hi = f"{r.upper - r.nominal:+.4g}" if r.upper_bounded else f"beyond {r.upper - r.nominal:+.3g}"
    return f"{lo} / {hi}{unit}"


def report(atlas: DigitalAtlas) -> str:
    """The atlas as Markdown (``report.md``): one table of every loop's margins per grid (each
    range as the deviation from nominal, lower / upper), the cross-checks, noise, saturation
    and transient of the robust loop.

    Parameters
    ----------
    atlas : DigitalAtlas
        The atlas (:func:`run_digital_atlas`).

    Returns
    -------
    str
    """
    lines = [f"# Atlas of '{atlas.scenario}': digital output feedback on the full blade", "",
             f"Controller clock: period {atlas.period:g} ({atlas.period_us:.1f} us), input "
             f"delay {atlas.input_delay:g}, measurement delay {atlas.measurement_delay:g} "
             f"(time unit 1/omega0). Plant grids {list(atlas.grids)}; cross-checks on nx "
             f"{atlas.check_nx}. Ranges: the deviation from nominal over which the loop is "
             "stable, one parameter at a time (lower / upper; 'beyond' = stable to the search "
             "limit). Delays in time units 1/omega0; the others as factors.", "",
             "| loop | nx | nominal rate | input delay | measurement delay | clock | E | G | "
             "rho | flow density | corners of +-5 % (E, G, rho) stable |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for lp in atlas.loops:
        if not lp.margins:
            for nx, rate in zip(atlas.grids, lp.nominal_rates, strict=True):
                lines.append(f"| {lp.name} | {nx} | {rate:+.4f} | unstable | | | | | | | |")
            continue
        for m in lp.margins:
            cells = [_fmt_range(m.range(p)) for p in
                     PARAMETERS]
            lines.append(f"| {lp.name} | {m.nx} | {m.nominal_rate:+.5f} | " + " | ".join(cells)
                         + f" | {m.corners_stable}/8 (worst {m.corner_worst_rate:+.4f}) |")
    lines += ["", "Loops:"]
    lines += [f"* `{lp.name}`: {lp.description}" for lp in atlas.loops]
    for lp in atlas.loops:
        if lp.cross_checks:
            lines += ["", f"## Cross-checks of `{lp.name}` (simulated on nx {atlas.check_nx})",
                      "", "Inside: 0.8x the deviation; outside: 1.25x, or, where the loop is "
                      "stable again there (an unstable window), the least stable point between "
                      "1x and 1.25x. Rates: eigenvalues on the same grid; late growth: the "
                      "simulation's.", "",
                      "| parameter | side | inside | rate | late growth | outside (factor) | "
                      "rate | late growth | agrees |", "|---|---|---|---|---|---|---|---|---|"]
            lines += [f"| {c.parameter} | {c.side} | {c.inside:.5g} | {c.rate_inside:+.4f} | "
                      f"{c.growth_inside:.4f} | {c.outside:.5g} ({c.outside_factor:g}x) | "
                      f"{c.rate_outside:+.4f} | {c.growth_outside:.4f} | {c.agrees} |"
                      for c in lp.cross_checks]
        if lp.noise is not None:
            n = lp.noise
            lines += ["", f"## Noise (`{lp.name}`)", "",
                      f"Stationary RMS under the design's sensor noise: tip {n.tip_rms_m:.3g} m "
                      f"(simulated, {n.steps} samples: {n.tip_rms_simulated_m:.3g} m), disk "
                      f"torque {n.torque_rms_Nm:.3g} N m, root moment {n.moment_rms_Nm:.3g} N m."]
        if lp.saturation is not None:
            s = lp.saturation
            lines += ["", f"## Saturation (`{lp.name}`)", "",
                      f"Limits {', '.join(f'{x:.3g}' for x in s.limits_Nm)} N m (disk torque, "
                      f"root moment): the largest initial tip displacement brought back is "
                      f"{s.largest_tip_m:.3g} m. Unsaturated peaks per metre of initial tip "
                      f"displacement: {', '.join(f'{x:.3g}' for x in s.peak_per_metre_Nm)} "
                      f"N m/m. No controller brings back more than {s.any_controller_m:.3g} m "
                      "from the same initial data within these limits (the unstable mode "
                      f"{s.binding_eigenvalue.real:.4g} {s.binding_eigenvalue.imag:+.4g}i "
                      "outgrows them)."]
        if lp.transient is not None:
            t = lp.transient
            lines += ["", f"## Transient (`{lp.name}`, plant nx {t.plant_nx}, from "
                      f"{t.initial_tip_m * 1e3:g} mm)", "",
                      f"peak tip {t.peak_tip_ratio:.3g}x the initial; final tip "
                      f"{t.final_tip_m:.3g} m after {t.t_final_s * 1e3:.3g} ms; peak disk "
                      f"torque {t.peak_disk_torque_Nm:.3g} N m, root moment "
                      f"{t.peak_root_moment_Nm:.3g} N m; peak |DeltaT| "
                      f"{t.peak_temperature_change_K:.4g} K (initial "
                      f"{t.initial_temperature_change_K:.4g} K); loop rate {t.loop_rate:+.5f}."]
    lines += ["", f"Wall time {atlas.wall_time_s:.0f} s."]
    return "\n".join(lines) + "\n"


def write_atlas(atlas: DigitalAtlas, directory: Any) -> list[Any]:
    """``atlas.json`` and ``report.md`` in ``directory`` (each written atomically).

    Parameters
    ----------
    atlas : DigitalAtlas
        The atlas.
    directory : str or pathlib.Path
        An existing directory.

    Returns
    -------
    list of pathlib.Path
        The two files.
    """
    d = Path(directory)
    return [atomic_write_text(d / "atlas.json", json.dumps(atlas.to_dict(), indent=1) + "\n"),
            atomic_write_text(d / "report.md", report(atlas))]
