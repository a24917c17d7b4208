"""One task of the robustness atlas: every margin of one loop on one grid and, on the finest
grid, its simulation checks (:func:`grid_task`).

The atlas (:mod:`thermobeam.studies.atlas`) runs its tasks as the cases of a campaign of kind
``atlas`` (:mod:`thermobeam.campaigns.cases`), so that an interrupted atlas resumes without
recomputing a finished task; a task's :class:`GridResult` is stored as its JSON
(:meth:`GridResult.to_json`, read back by :meth:`GridResult.from_json`).

The loops (:data:`DESIGNS`): the paper's state and output feedback, the robustified
implementations (the estimate driven by the applied input with a predictor hold of the
measurements; a low-pass filter of the command), a faster design (c1bar = 2) and the LQR and
LQG baselines tuned to the backstepping design's rates.  The margins are those of
:func:`~thermobeam.robustness.loop_margins.compute_margins`; the checks are simulations at
0.8x and 1.25x each found margin, the saturation amplitude (state feedback) and a Monte Carlo
of joint parameter errors.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from thermobeam._core.loop import Loop
from thermobeam.design.observer import measurement_map
from thermobeam.errors import ParameterError
from thermobeam.plant.semidiscrete import SemiDiscretePlant
from thermobeam.plant.timoshenko import TimoshenkoModel
from thermobeam.robustness.baselines import kalman_observer, lqr_feedback
from thermobeam.robustness.full_plant import full_plant_loop, model_at
from thermobeam.robustness.loop_margins import (
    SLENDERNESS,
    LoopMargins,
    MarginSettings,
    compute_margins,
)
from thermobeam.robustness.loops import Implementation, LinearLoop, simulate_loop
from thermobeam.robustness.margins import (
    Margin,
    cross_check,
    delay_implementation,
    joint_mismatch,
    period_implementation,
    saturation_amplitude,
)
from thermobeam.robustness.mismatch import mismatched_loop
from thermobeam.runs.run import build_plant, design_loop, state_feedback_design
from thermobeam.runs.scenario import Scenario


@dataclass(frozen=True)
class Variant:
    """A loop of the atlas: the base loop, design overrides, and how it is implemented
    (:class:`~thermobeam.robustness.loops.LinearLoop` options).  ``shares_with``: the loop of
    :data:`DESIGNS` that differs from this one only in ``observer_input`` and
    ``measurement_hold``, whose task may supply the margins of :data:`SHARED_MARGINS`."""

    base: str
    overrides: dict[str, Any] = field(default_factory=dict)
    filter_bandwidth: float | None = None
    observer_input: str = "command"
    measurement_hold: str = "zero-order"
    shares_with: str | None = None


#: The paper's loops and the robustified ones.
DESIGNS: dict[str, Variant] = {
    "state-feedback": Variant("state-feedback"),
    "output-feedback": Variant("output-feedback"),
    "output-feedback-applied-predictor": Variant("output-feedback", observer_input="applied",
                                                 measurement_hold="predictor",
                                                 shares_with="output-feedback"),
    "output-feedback-filtered": Variant("output-feedback", filter_bandwidth=100.0),
    "state-feedback-c1bar-2": Variant("state-feedback", {"c1bar": 2.0}),
    "lqr": Variant("lqr"),
    "lqg": Variant("lqg"),
}
#: The margins that a loop with ``shares_with`` and that loop have in common: each is searched
#: on an implementation with no input delay and no sampled measurement, where the observer's
#: input (the applied input or the command) is the command and its measurement hold (a
#: predictor or zero order) holds nothing, so that the two loops are one system, on the
#: mismatched and the full plant too.  The mismatch margins, the Monte Carlo and these
#: margins' simulation checks are in common for the same reason.
SHARED_MARGINS = ("max_control_only_period", "measurement_delay_margin", "slenderness_margin",
                  "slenderness_margin_damped")
#: The baselines' tuning: the backstepping design's rates (law 1, observer error 2).
BASELINE_RATES = (1.0, 2.0)
#: The parameters whose errors the atlas searches (the blade's), and those of a quick atlas.
MISMATCH = ("E", "G", "rho", "J", "kappa", "k1", "Q2", "c")
MISMATCH_QUICK = ("c",)


@dataclass(frozen=True)
class AtlasTaskSettings:
    """What a task computes besides the margins of :func:`compute_margins`.

    Parameters
    ----------
    mismatch : tuple of str
        The parameters whose relative errors of each sign are searched.
    t_check : float
        Horizon of the simulation cross-checks (time units).
    quick : bool
        A quick atlas: no saturation amplitude.
    monte_carlo : (float, int, int)
        The joint mismatch: spread (uniform in +-spread), samples, seed.
    shared : bool
        Leave what the loop has in common with the loop it ``shares_with``
        (:data:`SHARED_MARGINS`, the mismatch margins, the Monte Carlo) to that loop's task
        (:func:`with_shared` completes the result from it).
    """

    mismatch: tuple[str, ...] = MISMATCH
    t_check: float = 30.0
    quick: bool = False
    monte_carlo: tuple[float, int, int] = (0.01, 20, 0)
    shared: bool = False


def atlas_loop(scenario: Scenario, name: str, nx: int, cache: dict | None = None
               ) -> tuple[LinearLoop, SemiDiscretePlant]:
    """The loop ``name`` of :data:`DESIGNS` on the scenario's plant at ``nx``, and the plant.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    name : str
        A key of :data:`DESIGNS`.
    nx : int
        The plant's grid (intervals).
    cache : dict, optional
        Design parts shared between calls (:func:`~thermobeam.runs.run.design_loop`'s).

    Returns
    -------
    (LinearLoop, SemiDiscretePlant)
        The loop, named ``name``, and the slender plant it runs on.
    """
    cache = {} if cache is None else cache
    v = DESIGNS[name]
    sc = scenario.with_overrides({"design": v.overrides}) if v.overrides else scenario
    plant = build_plant(sc, nx=nx)
    if v.base in ("lqr", "lqg"):
        return _baseline(v.base, plant, name, cache), plant
    d = design_loop(sc, "output-feedback", plant, cache=cache)
    if v.base == Loop.STATE_FEEDBACK:
        d = state_feedback_design(d)
    lp = LinearLoop.from_design(d, name=name, filter_bandwidth=v.filter_bandwidth)
    if lp.has_observer:
        lp = lp.with_options(observer_input=v.observer_input,
                             measurement_hold=v.measurement_hold)
    return lp, plant


def _baseline(kind: str, plant: Any, name: str, cache: dict) -> LinearLoop:
    """LQR (``"lqr"``) or LQR + Kalman (``"lqg"``) on the same plant and measurements, tuned
    to the backstepping design's rates (:data:`BASELINE_RATES`); the Kalman filter weighs the
    u(0) channel by p2^2 (u(0) = q d + p2 X is p2 times larger than the other channels)."""
    key = ("baseline-law", plant.grid.N, plant.system.fingerprint())
    if key not in cache:
        cache[key] = lqr_feedback(plant, decay_rate=BASELINE_RATES[0])
    law = cache[key]
    keep = np.r_[0: plant.layout.d.start]
    C = measurement_map(plant)
    if kind == "lqr":
        return LinearLoop(name, plant.A, plant.B, C, law.F, keep)
    p2 = float(np.asarray(plant.system.p2)[0, 0]) or 1.0
    obs = kalman_observer(plant, decay_rate=BASELINE_RATES[1], V=[1.0, 1.0, p2**2])
    return LinearLoop(name, plant.A, plant.B, C, law.F, keep, L=obs.L,
                      A_o=plant.A - obs.L @ C)


def _on_full_plant(scenario: Scenario, lp: LinearLoop, plant: Any, mu: float,
                   damped: bool) -> LinearLoop:
    """``lp`` on the full Timoshenko plant with rotary inertia ``mu`` (u1 from the state;
    ``damped``: the matched root damper sqrt(mu) Phi_t(1))."""
    model = TimoshenkoModel.from_blade(scenario.blade)
    return full_plant_loop(lp, plant, model_at(model, mu, matched_damper=damped))


def _initial(lp: LinearLoop, seed: int = 0) -> np.ndarray:
    """A seeded random loop state on the d-off states (d = 0): it excites every mode, so
    that a simulation shows the growth of an unstable mode that smooth initial data would
    leave at round-off level within the horizon."""
    s = lp.system()
    z = np.zeros(s.M.shape[0])
    z[s.keep] = np.random.default_rng(seed).standard_normal(s.keep.size)
    return z


@dataclass(frozen=True)
class GridResult:
    """What one task found: its loop ``name``, grid ``nx`` and whether it ran the ``checks``;
    the loop's ``rate``; its ``margins`` (all ``UNSTABLE_NOMINAL`` when the ideal loop is
    unstable); ``saturation`` / ``cross_checks`` / ``monte_carlo`` (the checks task only;
    None otherwise); its ``log`` lines and the ``seconds`` it took; ``shared_from``: the loop
    whose task computes what the two loops have in common (:data:`SHARED_MARGINS`, the
    mismatch margins, the Monte Carlo), which this task left out and :func:`with_shared`
    fills in (None: this task computed everything)."""

    name: str
    nx: int
    checks: bool
    rate: float
    margins: LoopMargins
    saturation: dict[str, Any] | None = None
    cross_checks: dict[str, Any] | None = None
    monte_carlo: dict[str, Any] | None = None
    log: tuple[str, ...] = ()
    seconds: float = 0.0
    shared_from: str | None = None

    def to_json(self) -> str:
        """The result as JSON text that :meth:`from_json` reads back exactly (non-finite
        numbers as JSON's ``NaN`` and ``Infinity``)."""
        return json.dumps(asdict(self), default=_plain, allow_nan=True)

    @classmethod
    def from_json(cls, text: str) -> GridResult:
        """The result written by :meth:`to_json`.

        Parameters
        ----------
        text : str
            The JSON text.
        """
        d = json.loads(text)
        return cls(**{**d, "margins": LoopMargins.from_dict(d["margins"]),
                      "log": tuple(d["log"])})


def _plain(value: Any) -> Any:
    """A numpy scalar or array as a plain Python value (json's ``default``)."""
    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    raise TypeError(f"not JSON data: {type(value).__name__}")


def grid_task(scenario: Scenario, name: str, nx: int, checks: bool,
              settings: AtlasTaskSettings = AtlasTaskSettings()) -> GridResult:
    """The margins of loop ``name`` on the scenario's grid and, with ``checks``, its
    simulation cross-checks, saturation and Monte Carlo.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    name : str
        The loop, a key of :data:`DESIGNS`.
    nx : int
        The plant's grid (intervals).
    checks : bool
        Whether this is the grid whose margins are cross-checked by simulation.
    settings : AtlasTaskSettings
        The mismatched parameters, the checks' horizon, quick or not, the Monte Carlo, and
        whether what the loop shares with another is left to that loop's task.

    Returns
    -------
    GridResult
        What the task found, with its log lines (each with the task's clock).
    """
    shared = settings.shared
    if shared and DESIGNS[name].shares_with is None:
        raise ParameterError("atlas.shared", f"loop {name!r} shares no margins with another")
    start = time.perf_counter()
    lines: list[str] = []

    def note(msg: str) -> None:  # the task's own clock: its log is printed when it is done
        lines.append(f"{time.perf_counter() - start:6.1f} s {msg}")

    lp, plant = atlas_loop(scenario, name, nx)
    r = lp.rate()
    note(f"rate {r:.5f}")
    own = not shared
    margins = compute_margins(lp, MarginSettings(mismatch=settings.mismatch if own else (),
                                                 control_only=own, slenderness=own,
                                                 measurement_delay=own),
                              scenario=scenario, plant=plant, log=note)
    sat = cc = mc = None
    if checks:
        h = margins.max_control_period
        if not lp.has_observer and h.found and not settings.quick:
            sat = _saturation(scenario, lp, plant, h.value / 4, note)
        stable = r < 0
        cc = (_cross_checks(lp, margins, settings.t_check, note,
                            full_plant=(scenario, plant)) if stable else {})
        if stable and settings.mismatch and own:
            mc = _monte_carlo(scenario, lp, plant, settings, note)
    return GridResult(name, nx, checks, r, margins, sat, cc, mc,
                      tuple(lines), time.perf_counter() - start,
                      DESIGNS[name].shares_with if shared else None)


def shared_loops(designs: tuple[str, ...]) -> tuple[str, ...]:
    """The loops of ``designs`` whose tasks leave what they share to the task of the loop they
    ``shares_with``: those whose loop is among ``designs`` too.

    Parameters
    ----------
    designs : tuple of str
        Keys of :data:`DESIGNS`, the loops of one atlas.
    """
    return tuple(n for n in designs if DESIGNS[n].shares_with in designs)


def with_shared(result: GridResult, base: GridResult) -> GridResult:
    """``result``, of a task run with ``shared``, completed by ``base``, the task of the loop
    it ``shares_with`` on the same grid: :data:`SHARED_MARGINS`, the mismatch margins, the
    Monte Carlo and these margins' simulation checks are taken from ``base``.  That the two
    loops are one system there is a property of the implementations (:data:`SHARED_MARGINS`),
    checked by tests on the assembled matrices, not at run time.

    Parameters
    ----------
    result : GridResult
        The task of the loop with ``shares_with`` (:func:`grid_task` with ``shared``).
    base : GridResult
        The task of the loop it shares with, on the same grid, with the same checks.

    Returns
    -------
    GridResult
        The result as if its task had computed everything (``shared_from`` still names
        ``base``'s loop); its ``seconds`` and ``log`` are its own task's.

    Raises
    ------
    ValueError
        If ``result`` did not leave its shared parts to ``base``'s loop, or ``base`` is of
        another grid or checks.
    """
    if result.shared_from != base.name or (result.nx, result.checks) != (base.nx, base.checks):
        raise ValueError(f"{base.name} nx={base.nx} is not the task that {result.name} "
                         f"nx={result.nx} left its shared margins to")
    m, b = result.margins, base.margins
    margins = replace(m, **{k: getattr(b, k) for k in SHARED_MARGINS},
                      mismatch_margins=b.mismatch_margins)
    checks = None
    if result.cross_checks is not None:
        # in the order of the margins, as a task that computed them all writes them
        source = {k: base.cross_checks if k in SHARED_MARGINS else result.cross_checks
                  for k, _ in margins.single()}
        checks = {k: d[k] for k, d in source.items() if k in d}
    return replace(result, margins=margins, cross_checks=checks, monte_carlo=base.monte_carlo)


def _initial_state(scenario: Scenario, plant: Any) -> np.ndarray:
    """The scenario's initial data on ``plant`` with d = 0 (the margins are of the d-off
    loop)."""
    ini = scenario.initial_values()
    return plant.initial_state(ini["xi0"], ini["eta0"], ini["u0"], ini["z0"], ini["X0"],
                               0 * np.asarray(ini["d0"], dtype=float))


def _saturation(scenario: Scenario, lp: LinearLoop, plant: Any, period: float,
                log: Callable[[str], None], t_final: float = 10.0) -> dict[str, Any]:
    """The largest multiple of the scenario's initial data (d = 0) that the state feedback,
    its command held at ``period`` (h*/4) and limited to half the unsaturated peak |U|,
    brings to rest within ``t_final``; the limit also as a disk torque in N m."""
    z0 = _initial_state(scenario, plant)
    impl = Implementation(control_period=period)
    peak = float(np.abs(simulate_loop(lp, impl, z0, t_final).U).max())
    u_max = 0.5 * peak
    res = saturation_amplitude(lp, impl, z0, u_max, t_final, start=0.5, rtol=0.05)
    out = {"amplitude": res.amplitude, "status": res.status, "u_max": u_max,
           "unsaturated_peak_U": peak, "control_period": period, "t_final": t_final,
           "tried": [list(a) for a in res.amplitudes]}
    if scenario.blade is not None:
        b = scenario.blade
        # U_g = U / J and U = 2 (tau_m + c omega_d) (st3), so a bound u_max on U_g bounds the
        # disk torque by u_max J* omega0*^2 / 2 N m (omega_d = 0, the paper's scenario).
        out["u_max_Nm"] = 0.5 * u_max * b.params.J * b.omega0**2
    log(f"  saturation: amplitude {res.amplitude} at u_max = {u_max:.4g}")
    return out


def _monte_carlo(scenario: Scenario, lp: LinearLoop, plant: Any, settings: AtlasTaskSettings,
                 log: Callable[[str], None]) -> dict[str, Any]:
    """Joint mismatch of the atlas's parameters (seeded, uniform in +-spread): the fraction
    stable and the quartiles of the rate, peak |X| and peak |U| from the scenario's data."""
    spread, n, seed = settings.monte_carlo
    S0 = _initial_state(scenario, plant)
    z0 = np.zeros(lp.system().M.shape[0])
    z0[:S0.size] = S0
    X = np.arange(plant.layout.X.start, plant.layout.X.stop)
    mc = joint_mismatch(lambda d: mismatched_loop(lp, scenario, plant.grid, d),
                        tuple(settings.mismatch), spread, n, seed, z0=z0, t_final=10.0,
                        X_index=X)

    def quartiles(v) -> list[float]:
        v = np.asarray(v, dtype=float)
        v = v[np.isfinite(v)]
        return np.quantile(v, [0.0, 0.25, 0.5, 0.75, 1.0]).tolist() if v.size else []

    log(f"  Monte Carlo: {mc.fraction_stable:.2f} of {n} stable at +-{spread:g}")
    return {"spread": spread, "n": n, "seed": seed, "parameters": list(mc.parameters),
            "fraction_stable": mc.fraction_stable, "rate_quartiles": quartiles(mc.rates),
            "X_peak_quartiles": quartiles(mc.X_peaks), "U_peak_quartiles": quartiles(mc.U_peaks),
            "samples": mc.to_dict()}


def _cross_checks(lp: LinearLoop, fine: LoopMargins, t_final: float,
                  log: Callable[[str], None], full_plant: tuple[Scenario, Any] | None = None
                  ) -> dict[str, Any]:
    """Simulations at 0.8x and 1.25x each found margin from a seeded random state, where the
    work (matrix-vector products x states^2: one per period or per delay, the blocks of
    :func:`~thermobeam.robustness.loops.simulate_loop`) stays below 2e11 (the others are named
    with the reason); a slenderness margin on the full plant at 0.8x and 1.25x its mu
    (``full_plant``: the scenario and the slender plant)."""
    z0 = _initial(lp)
    nz = lp.system().M.shape[0]
    out: dict[str, Any] = {}

    def found(m: Margin | None) -> float | None:
        return m.value if m is not None and m.found else None

    # The input delay margin by its two methods: one pair of simulations, at 0.8x the smaller
    # and 1.25x the larger, checks both when they agree within 5 %.
    pair = [found(fine.get(k)) for k in ("input_delay_margin", "input_delay_margin_spectrum")]
    shared = (None not in pair and max(pair) / min(pair) <= 1.05)
    for key, v in fine.single():
        if shared and key == "input_delay_margin_spectrum":
            continue
        value = found(v)
        if value is None:
            out[key] = {"skipped": "no bracketed margin to check"}
            continue
        if key in SLENDERNESS:
            def loop_at(mu, d=SLENDERNESS[key], sp=full_plant) -> LinearLoop:
                return _on_full_plant(sp[0], lp, sp[1], mu, d)

            mid = loop_at(value)
            c = cross_check(mid, lambda v: Implementation(), value, _initial(mid), t_final,
                            loop_at=loop_at)
            log(f"  check {key}: rates {c.below_rate:.3f} at 0.8x, {c.above_rate:.3f} at "
                "1.25x")
            out[key] = c.to_dict()
            continue
        if "period" in key:
            which = {"max_control_period": "both" if lp.has_observer else "control",
                     "max_measurement_period": "measurement",
                     "max_control_only_period": "control"}[key]

            def impl_at(h, which=which) -> Implementation:
                return period_implementation(which, h)
            products = t_final / (0.8 * value)  # a step per period
        else:
            channel = "measurement" if key.startswith("measurement") else "input"

            def impl_at(tau, channel=channel) -> Implementation:
                return delay_implementation(channel, tau, 24)
            products = t_final / (0.8 * value)  # a block of steps per delay
        if products * nz**2 > 2e11:
            out[key] = {"skipped": f"a simulation would need {products:.2g} products with "
                        f"the {nz}-state loop's matrix"}
            if shared and key == "input_delay_margin":
                out["input_delay_margin_spectrum"] = out[key]
            continue
        if shared and key == "input_delay_margin":
            c = cross_check(lp, impl_at, min(pair), z0, t_final,
                            factors=(0.8, 1.25 * max(pair) / min(pair)))
            log(f"  check input delay margins (both methods): rates {c.below_rate:.3f} at "
                f"{c.below:.4g}, {c.above_rate:.3f} at {c.above:.4g}")
            out[key] = c.to_dict()
            out["input_delay_margin_spectrum"] = {**c.to_dict(),
                                                  "shared_with": "input_delay_margin"}
            continue
        c = cross_check(lp, impl_at, value, z0, t_final)
        log(f"  check {key}: rates {c.below_rate:.3f} at 0.8x, {c.above_rate:.3f} at 1.25x")
        out[key] = c.to_dict()
    return out


__all__ = ["BASELINE_RATES", "DESIGNS", "MISMATCH", "MISMATCH_QUICK", "SHARED_MARGINS",
           "AtlasTaskSettings", "GridResult", "Variant", "atlas_loop", "grid_task",
           "shared_loops", "with_shared"]
