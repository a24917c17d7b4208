"""A gain schedule of a scenario over a box of operating parameters (``thermobeam schedule``):
built from direct designs at the nodes, checked on points it was not built on, written and
read back.

:func:`build_schedule` designs the loop (:func:`thermobeam.runs.run.design_loop`: kernels, law,
observer) at every node of the tensor Chebyshev grid of the axes
(:class:`~thermobeam.design.schedule.ScheduleAxis`) and returns a :class:`ScheduleTable` (the
:class:`~thermobeam.design.schedule.GainSchedule` and what the nodes' designs gave).
:func:`check_schedule` designs the loop directly at held-out points (random in the box,
:func:`held_out_points`) and compares: the relative error of the scheduled law ``F``, gain
``K`` and observer injection ``B_y`` against the direct design's, and the rightmost eigenvalue
of the loop on that point's plant with the scheduled gains against the direct design's; it
also times one evaluation of the schedule on one core (:func:`evaluation_time`).
:func:`write_schedule` writes ``schedule.nc`` (the table) and ``schedule.json`` (the
summary); :func:`open_schedule` reads the table back.

:func:`operating_ramp` runs the loop through a changing operating point: the plant's
parameters follow a path through the box, held over each of ``segments`` equal intervals
(the plant at the interval's midpoint), with the scheduled gains of each interval's point, or
with the gains frozen at the path's start.  Exact for the semi-discrete plant with a
piecewise-constant operating point whose parameters leave the state's coordinates and the
time unit unchanged (:data:`COORDINATE_FREE`: the blade's Q1 enters only the ODE's A and C,
and C only the eliminated boundary value eta(0) = xi(0) + C X).  Other keys (k1, k2, Q2 and
the moduli change the Riemann variables; the moduli, the density and the length also change
the time unit 1/omega0) make carrying the state across a change the frozen-coordinates
approximation of a slowly varying plant; :func:`operating_ramp` warns.
"""

from __future__ import annotations

import itertools
import json
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from thermobeam._core import validation as check
from thermobeam._core.loop import CLOSED_LOOPS, Loop
from thermobeam.design.observer import measurement_map
from thermobeam.design.schedule import GainSchedule, ScheduleAxis, ScheduledGains
from thermobeam.errors import ParameterError, ThermobeamError
from thermobeam.io.output import RunDirectory, atomic_write_netcdf, atomic_write_text
from thermobeam.io.records import Record
from thermobeam.numerics.simulate import COMMON_OPTIONS, expm_propagator
from thermobeam.runs import provenance
from thermobeam.runs.run import build_plant, design_loop, initial_loop_state, rightmost_eigenvalue
from thermobeam.runs.scenario import Scenario

#: The scenario sections whose numbers a plant or a design reads (what a schedule may vary).
SECTIONS = ("blade", "scenario", "damping", "flow", "design")
#: At most this many nodes' designs in one schedule (each a full design).
MAX_DESIGNS = 5000
#: The accuracy the schedule is asked for: the scheduled gains' relative error.
TARGET_ERROR = 1e-6
#: The time one evaluation is asked to take on one core (s).
TARGET_EVALUATION_S = 1e-3
#: Keys whose change leaves the blade's state coordinates and time unit as they are (the
#: ``design`` section changes no plant at all).
COORDINATE_FREE = ("scenario.Q1",)


def _base_value(scenario: Scenario, axis: ScheduleAxis) -> object:
    """The scenario's own value of the axis's key (None where the section has no such key:
    the scenario's loader names it)."""
    blade = scenario.blade
    owner = {"design": scenario.design, "flow": scenario.flow,
             "blade": None if blade is None else blade.params,
             "scenario": None if blade is None else blade.scenario,
             "damping": None if blade is None else blade.damping}[axis.section]
    if owner is None:
        what = "a [flow] table" if axis.section == "flow" else "a blade (a preset)"
        raise ParameterError("axis", f"'{axis.key}': the scenario has no [{axis.section}] "
                             f"section to vary: it needs {what}", axis.key)
    return getattr(owner, axis.name, None)


def scenario_at(scenario: Scenario, axes: Sequence[ScheduleAxis], point: Sequence[float]
                ) -> Scenario:
    """``scenario`` with each axis's key set to the point's value.

    Parameters
    ----------
    scenario : Scenario
        The base scenario.
    axes : sequence of ScheduleAxis
        The axes (their keys).
    point : sequence of float
        One value per axis.

    Returns
    -------
    Scenario
    """
    overrides: dict[str, dict[str, float]] = {}
    for a, v in zip(axes, point, strict=True):
        overrides.setdefault(a.section, {})[a.name] = float(v)
    return scenario.with_overrides(overrides)


def check_axes(scenario: Scenario, loop: str, axes: Sequence[ScheduleAxis]) -> tuple[
        ScheduleAxis, ...]:
    """Check a schedule before any work: the loop, the axes' keys (sections of
    :data:`SECTIONS`, real-valued, each key once), the number of designs (at most
    :data:`MAX_DESIGNS`), and every node of the box as a scenario whose model and design
    assumptions hold (errors name the key).

    Parameters
    ----------
    scenario : Scenario
        The base scenario.
    loop : str
        ``"state-feedback"`` or ``"output-feedback"``.
    axes : sequence of ScheduleAxis
        The axes.

    Returns
    -------
    tuple of ScheduleAxis
    """
    return _checked(scenario, loop, axes)[0]


def _checked(scenario: Scenario, loop: str, axes: Sequence[ScheduleAxis]
             ) -> tuple[tuple[ScheduleAxis, ...], list[tuple[tuple[float, ...], Scenario]]]:
    """:func:`check_axes`, and every node (C order of the node arrays) with its scenario."""
    check.one_of("loop", loop, CLOSED_LOOPS)
    axes = tuple(axes)
    if not axes:
        raise ParameterError("axis", "give at least one operating parameter")
    for a in axes:
        if not isinstance(a, ScheduleAxis):
            raise ParameterError("axis", "must be a ScheduleAxis", a)
        if a.section not in SECTIONS:
            raise ParameterError("axis", f"'{a.key}': a schedule varies what the plant or the "
                                 f"design reads: a key of {list(SECTIONS)}", a.key)
    keys = [a.key for a in axes]
    if len(set(keys)) != len(keys):
        raise ParameterError("axis", f"names a key twice: {keys}")
    designs = int(np.prod([a.nodes for a in axes]))
    if designs > MAX_DESIGNS:
        raise ParameterError("nodes", f"make {designs} designs, at most {MAX_DESIGNS}")
    for a in axes:
        value = _base_value(scenario, a)
        if value is not None and not isinstance(value, float):
            raise ParameterError("axis", f"'{a.key}' is not a real number in this scenario "
                                 f"(it is {value!r}): a schedule interpolates over real "
                                 "parameters", a.key)
    if scenario.model.kind != "slender":
        raise ParameterError("[model] kind", "a schedule is of the slender design",
                             scenario.model.kind)
    # Every node, not only the corners: a design's assumptions need not hold between them.
    nodes = []
    for point in itertools.product(*(a.points() for a in axes)):
        sc = scenario_at(scenario, axes, point)
        sc.check_model(loop)
        sc.check_design(loop)
        nodes.append((point, sc))
    return axes, nodes


@dataclass(frozen=True, eq=False)
class ScheduleTable:
    """A built schedule: the :class:`~thermobeam.design.schedule.GainSchedule`, the
    ``scenario`` it was built from, the loop's ``rightmost`` eigenvalue at each node (shape
    ``nodes``), the wall time of each node's ``design_seconds`` and of the whole
    ``build_seconds``, and the plant's grid (``grid_kind``, ``nx``)."""

    schedule: GainSchedule
    scenario: Scenario
    rightmost: np.ndarray
    design_seconds: np.ndarray
    build_seconds: float
    grid_kind: str
    nx: int

    @property
    def loop(self) -> str:
        return self.schedule.loop


def _gains(design) -> ScheduledGains:
    """The gains of a direct design."""
    law = design.controller
    B_y = None if design.observer_dynamics is None else design.observer_dynamics.B_y
    return ScheduledGains(np.asarray(law.F, float), np.asarray(law.K, float).reshape(1, -1),
                          None if B_y is None else np.asarray(B_y, float))


def build_schedule(scenario: Scenario, loop: str, axes: Sequence[ScheduleAxis], *,
                   progress: Callable[[int, int], None] | None = None) -> ScheduleTable:
    """Design ``loop`` at every node of the axes' grid (module docstring); checked first
    (:func:`check_axes`).

    Parameters
    ----------
    scenario : Scenario
        The base scenario (its design settings and grid are every node's).
    loop : str
        ``"state-feedback"`` or ``"output-feedback"``.
    axes : sequence of ScheduleAxis
        The operating parameters.
    progress : callable, optional
        ``progress(k, K)`` after each of the K designs.

    Returns
    -------
    ScheduleTable
    """
    axes, nodes = _checked(scenario, loop, axes)
    shape = tuple(a.nodes for a in axes)
    start = time.perf_counter()
    gains, rightmost, seconds, grid = [], [], [], None
    for k, (point, sc) in enumerate(nodes):
        t0 = time.perf_counter()
        try:
            design = design_loop(sc, loop)
        except ThermobeamError as exc:
            where = ", ".join(f"{a.key} = {v:.6g}" for a, v in zip(axes, point, strict=True))
            raise ParameterError("axis", f"the design at the node {where} failed: "
                                 f"{exc}") from exc
        seconds.append(time.perf_counter() - t0)
        g = design.plant.grid
        if grid is None:
            grid = (g.kind.value, int(g.N))
        gains.append(_gains(design))
        rightmost.append(design.spectrum.rightmost_eigenvalue)
        if progress is not None:
            progress(k + 1, len(nodes))

    def stack(name: str) -> np.ndarray | None:
        if getattr(gains[0], name) is None:
            return None
        v = np.stack([getattr(gi, name) for gi in gains])
        return v.reshape(*shape, *v.shape[1:])

    schedule = GainSchedule(axes, stack("F"), stack("K"), stack("B_y"), *grid)
    return ScheduleTable(schedule, scenario, np.reshape(rightmost, shape),
                         np.reshape(seconds, shape), time.perf_counter() - start, *grid)


def held_out_points(axes: Sequence[ScheduleAxis], count: int, seed: int = 0) -> np.ndarray:
    """``count`` points drawn uniformly in the box (``numpy.random.default_rng(seed)``), none
    on a node of an axis.

    Parameters
    ----------
    axes : sequence of ScheduleAxis
        The box.
    count : int
        How many points (>= 1).
    seed : int
        The seed.

    Returns
    -------
    numpy.ndarray
        Shape ``(count, len(axes))``.
    """
    count = check.integer("held_out", count, minimum=1, maximum=1000)
    rng = np.random.default_rng(check.integer("seed", seed, minimum=0))
    low = np.array([a.low for a in axes])
    high = np.array([a.high for a in axes])
    return low + (high - low) * rng.uniform(0.01, 0.99, size=(count, len(axes)))


def _relative(a: np.ndarray | None, b: np.ndarray | None) -> float | None:
    if a is None or b is None:
        return None
    scale = float(np.abs(b).max())
    return float(np.abs(a - b).max() / scale) if scale > 0 else float(np.abs(a).max())


def loop_rightmost(scenario: Scenario, gains: ScheduledGains) -> float:
    """The rightmost eigenvalue of the loop with ``gains`` on ``scenario``'s plant: of
    ``A + B F`` on the d-off states and, with an observer, of ``A_o = A - B_y C_y`` (the loop
    is block triangular in ``(S, e)``, as :func:`~thermobeam.runs.run.design_loop` computes
    it).

    Parameters
    ----------
    scenario : Scenario
        The operating point's scenario (its plant).
    gains : ScheduledGains
        The gains applied.

    Returns
    -------
    float
    """
    plant = build_plant(scenario)
    A = np.asarray(plant.A, dtype=float)
    keep = np.r_[0:plant.layout.d.start]
    A_cl = A + plant.B @ gains.F
    value = rightmost_eigenvalue(A_cl[np.ix_(keep, keep)])
    if gains.B_y is not None:
        value = max(value, rightmost_eigenvalue(A - gains.B_y @ measurement_map(plant)))
    return float(value)


@dataclass(frozen=True)
class HeldOutPoint(Record):
    """One point the schedule was not built on: its ``point`` (one value per axis), the
    relative errors of the scheduled gains against the direct design there (``F_error``,
    ``K_error``, ``B_y_error``: max |scheduled - direct| / max |direct|; None without an
    observer), the loop's rightmost eigenvalue with the direct design
    (``rightmost_direct``) and with the scheduled gains on the same plant
    (``rightmost_scheduled``), and the direct design's wall time (``design_seconds``)."""

    point: tuple[float, ...]
    F_error: float
    K_error: float
    B_y_error: float | None
    rightmost_direct: float
    rightmost_scheduled: float
    design_seconds: float


@dataclass(frozen=True)
class ScheduleCheck(Record):
    """The schedule against direct designs at held-out ``points``: ``max_error`` (the largest
    relative error of F and B_y over the points), the ``target`` it is asked for and whether
    it is ``met``; ``evaluation_seconds`` (the median wall time of one evaluation on one
    core) and its ``target_evaluation_seconds``; ``design_seconds`` (the median direct
    design's)."""

    points: tuple[HeldOutPoint, ...]
    max_error: float
    target: float
    met: bool
    evaluation_seconds: float
    target_evaluation_seconds: float
    design_seconds: float


def evaluation_time(schedule: GainSchedule, point: Sequence[float], repeats: int = 2000
                    ) -> float:
    """The median wall time of ``schedule.at(point)`` over ``repeats`` calls, with one BLAS
    thread (one core).

    Parameters
    ----------
    schedule : GainSchedule
        The schedule.
    point : sequence of float
        Where to evaluate it.
    repeats : int
        How many calls are timed (in 20 batches; the median batch's mean).

    Returns
    -------
    float
        Seconds per call.
    """
    batch = max(1, repeats // 20)
    times = []
    with threadpool_limits(limits=1):
        for _ in range(20):
            t0 = time.perf_counter()
            for _ in range(batch):
                schedule.at(point)
            times.append((time.perf_counter() - t0) / batch)
    return float(np.median(times))


def check_schedule(table: ScheduleTable, points: np.ndarray, *,
                   progress: Callable[[int, int], None] | None = None) -> ScheduleCheck:
    """Compare the schedule with direct designs at ``points`` (module docstring).

    Parameters
    ----------
    table : ScheduleTable
        The schedule and its scenario.
    points : numpy.ndarray
        The held-out points, shape ``(count, len(axes))`` (:func:`held_out_points`).
    progress : callable, optional
        ``progress(k, K)`` after each of the K points.

    Returns
    -------
    ScheduleCheck
    """
    schedule, axes = table.schedule, table.schedule.axes
    points = np.atleast_2d(np.asarray(points, dtype=float))
    rows = []
    for k, p in enumerate(points):
        g = schedule.at(p)  # checks the point lies in the box
        sc = scenario_at(table.scenario, axes, p)
        t0 = time.perf_counter()
        design = design_loop(sc, table.loop)
        seconds = time.perf_counter() - t0
        direct = _gains(design)
        rows.append(HeldOutPoint(
            tuple(float(v) for v in p), _relative(g.F, direct.F), _relative(g.K, direct.K),
            _relative(g.B_y, direct.B_y), float(design.spectrum.rightmost_eigenvalue),
            loop_rightmost(sc, g), seconds))
        if progress is not None:
            progress(k + 1, len(points))
    errors = [max(r.F_error, r.B_y_error or 0.0) for r in rows]
    worst = float(max(errors))
    return ScheduleCheck(tuple(rows), worst, TARGET_ERROR, worst <= TARGET_ERROR,
                         evaluation_time(schedule, points[0]), TARGET_EVALUATION_S,
                         float(np.median([r.design_seconds for r in rows])))


# --- files --------------------------------------------------------------------------------

def _axes_json(axes: Sequence[ScheduleAxis]) -> str:
    return json.dumps([{"key": a.key, "low": a.low, "high": a.high, "nodes": a.nodes}
                       for a in axes])


def schedule_summary(table: ScheduleTable, result: ScheduleCheck | None) -> dict[str, Any]:
    """``schedule.json``: the scenario, loop, axes, grid, designs and build time, and the
    check.

    Parameters
    ----------
    table : ScheduleTable
        The schedule.
    result : ScheduleCheck, optional
        Its check (None: not checked).

    Returns
    -------
    dict
    """
    return {
        "scenario": table.scenario.name, "loop": table.loop,
        "axes": json.loads(_axes_json(table.schedule.axes)),
        "grid": {"discretisation": table.grid_kind, "nx": table.nx},
        "designs": int(table.design_seconds.size),
        "build_seconds": table.build_seconds,
        "design_seconds_median": float(np.median(table.design_seconds)),
        "rightmost_eigenvalue_at_nodes": {"min": float(table.rightmost.min()),
                                          "max": float(table.rightmost.max())},
        "check": None if result is None else result.to_dict(),
        "configuration_sha256":
            provenance.configuration_attributes(table.scenario)["configuration_sha256"],
        "git_revision": provenance.git_revision(),
    }


def schedule_dataset(table: ScheduleTable, result: ScheduleCheck | None = None) -> Any:
    """The table as an xarray Dataset (``schedule.nc``): ``F``, ``K``, ``B_y`` (output
    feedback), ``rightmost_eigenvalue`` and ``design_time_s`` over the node dimensions
    ``axis0``, ``axis1``, ... (their coordinates the nodes, their ``key`` attribute the
    scenario key), with the axes (``axes_json``), the loop and the scenario's provenance.

    Parameters
    ----------
    table : ScheduleTable
        The schedule.
    result : ScheduleCheck, optional
        Its check, kept as the attribute ``check_json`` (with ``met`` and ``max_error``).

    Returns
    -------
    xarray.Dataset
    """
    import xarray as xr

    s = table.schedule
    dims = tuple(f"axis{i}" for i in range(len(s.axes)))
    one = {"units": "1"}
    data = {
        "F": ((*dims, "row", "state"), np.asarray(s.F),
              {"long_name": "the law U = F S at the node (general-form units)", **one}),
        "K": ((*dims, "row", "n"), np.asarray(s.K),
              {"long_name": "the ODE gain K at the node (gamma(0) = -K)", **one}),
        "rightmost_eigenvalue": (dims, table.rightmost,
                                 {"long_name": "the designed loop's rightmost eigenvalue",
                                  **one}),
        "design_time_s": (dims, table.design_seconds,
                          {"long_name": "wall time of the node's design", "units": "s"}),
    }
    if s.B_y is not None:
        data["B_y"] = ((*dims, "state", "measurement"), np.asarray(s.B_y),
                       {"long_name": "the observer's injection B_y at the node", **one})
    coords = {d: (d, a.points(), {"key": a.key, "long_name": f"{a.key} at the node"})
              for d, a in zip(dims, s.axes, strict=True)}
    ds = xr.Dataset(data, coords=coords)
    ds.attrs.update(provenance.global_attributes(
        f"thermobeam gain schedule: scenario '{table.scenario.name}', {table.loop}",
        "Gains of direct designs at the Chebyshev-Lobatto nodes of a box of operating "
        "parameters, interpolated in between (thermobeam.design.schedule)"))
    ds.attrs.update(provenance.configuration_attributes(table.scenario))
    ds.attrs.update({"loop": table.loop, "axes_json": _axes_json(s.axes),
                     "discretisation": table.grid_kind, "nx": table.nx,
                     "check_json": json.dumps(None if result is None else result.to_dict())})
    return ds


def write_schedule(table: ScheduleTable, result: ScheduleCheck | None, out: str | Path, *,
                   overwrite: bool = False, key: str = "out") -> list[Path]:
    """Write ``schedule.nc`` and ``schedule.json`` into the new run directory ``out``
    (published whole).

    Parameters
    ----------
    table : ScheduleTable
        The schedule.
    result : ScheduleCheck, optional
        Its check, for the summary.
    out : str or pathlib.Path
        The run directory: absent or empty, or replaced with ``overwrite``.
    overwrite : bool
        Replace an existing run.
    key : str
        How errors name ``out``.

    Returns
    -------
    list of pathlib.Path
        The files, at their final place.
    """
    ds = schedule_dataset(table, result)
    ds.attrs.update(provenance.creation_attributes("thermobeam schedule"))
    with RunDirectory(out, overwrite=overwrite, key=key) as run:
        files = [atomic_write_netcdf(ds, run.path / "schedule.nc"),
                 atomic_write_text(run.path / "schedule.json", json.dumps(
                     schedule_summary(table, result), indent=2) + "\n")]
    return [run.final(f) for f in files]


def open_schedule(path: str | Path) -> GainSchedule:
    """The :class:`~thermobeam.design.schedule.GainSchedule` of a ``schedule.nc``: its nodes
    must be those its axes define (to 1e-13 of each axis's width; the axes' own nodes are
    used), its gains those of its loop.  Anything else is a ParameterError naming the file.

    Parameters
    ----------
    path : str or pathlib.Path
        The file.

    Returns
    -------
    GainSchedule
    """
    import xarray as xr

    try:
        ds = xr.open_dataset(path)
    except (OSError, ValueError) as exc:
        raise ParameterError("schedule", f"{path}: cannot be read as netCDF ({exc})") from None
    with ds:
        try:
            axes = tuple(ScheduleAxis(**a) for a in json.loads(ds.attrs["axes_json"]))
            loop = ds.attrs["loop"]
            nodes = [ds[f"axis{i}"].values for i in range(len(axes))]
            F, K = ds["F"].values, ds["K"].values
            B_y = ds["B_y"].values if "B_y" in ds else None
            grid = (str(ds.attrs["discretisation"]), int(ds.attrs["nx"]))
        except (KeyError, TypeError, ValueError, ParameterError) as exc:
            raise ParameterError("schedule", f"{path}: not a thermobeam schedule "
                                 f"({type(exc).__name__}: {exc})") from None
    for a, x in zip(axes, nodes, strict=True):
        if x.shape != (a.nodes,) or not np.allclose(x, a.points(), rtol=0,
                                                    atol=1e-13 * (a.high - a.low)):
            raise ParameterError("schedule", f"{path}: the nodes of axis {a.key} are not its "
                                 "Chebyshev-Lobatto points")
    if loop not in CLOSED_LOOPS or (loop == Loop.OUTPUT_FEEDBACK) != (B_y is not None):
        raise ParameterError("schedule", f"{path}: its loop '{loop}' and its gains disagree "
                             "(an observer's injection B_y is output feedback's)")
    try:
        return GainSchedule(axes, F, K, B_y, *grid)
    except ParameterError as exc:
        raise ParameterError("schedule", f"{path}: {exc}") from None


# --- a changing operating point -----------------------------------------------------------

@dataclass(frozen=True)
class RampRun(Record):
    """The loop through a changing operating point (:func:`operating_ramp`): the output
    times ``t``, the operating ``point`` held over each segment (one row per segment), and for
    the scheduled gains and the gains frozen at the start: the norm of the d-off state
    ``norm_scheduled``, ``norm_frozen`` and the ODE state's first component ``X_scheduled``,
    ``X_frozen`` (the blade's tip displacement) at the output times, each segment's loop
    rightmost eigenvalue ``rightmost_scheduled``, ``rightmost_frozen``, and the time at which
    a run's norm passed the blow-up threshold (``blow_up_scheduled``, ``blow_up_frozen``;
    None: it did not; after it, the norm is inf and X NaN)."""

    t: tuple[float, ...]
    point: tuple[tuple[float, ...], ...]
    norm_scheduled: tuple[float, ...]
    norm_frozen: tuple[float, ...]
    X_scheduled: tuple[float, ...]
    X_frozen: tuple[float, ...]
    rightmost_scheduled: tuple[float, ...]
    rightmost_frozen: tuple[float, ...]
    blow_up_scheduled: float | None
    blow_up_frozen: float | None


def operating_ramp(table: ScheduleTable, start: Sequence[float], end: Sequence[float],
                   t_final: float, segments: int, *, outputs_per_segment: int = 4
                   ) -> RampRun:
    """State feedback through the straight path from ``start`` to ``end`` in ``t_final``
    (module docstring): over segment j the plant of the path's point at the segment's middle,
    and the law ``U = F S`` of the schedule there, or of ``start`` (frozen), from the
    scenario's initial state; each segment by the exact exponential of its loop.

    Parameters
    ----------
    table : ScheduleTable
        A state-feedback schedule and its scenario.
    start, end : sequence of float
        The path's ends (one value per axis, in the box).
    t_final : float
        The path's duration (time units, > 0).
    segments : int
        Equal intervals of a constant operating point (1 to 1000).
    outputs_per_segment : int
        Output times per segment (1 to 100).

    Returns
    -------
    RampRun
    """
    if table.loop != Loop.STATE_FEEDBACK:
        raise ParameterError("table", "operating_ramp runs a state-feedback schedule")
    schedule = table.schedule
    a, b = schedule.point(start), schedule.point(end)
    moving = [ax.key for ax, u, v in zip(schedule.axes, a, b, strict=True) if u != v]
    approximate = [k for k in moving if k not in COORDINATE_FREE and not k.startswith("design.")]
    if approximate:
        warnings.warn(f"operating_ramp: a change of {approximate} also changes the state's "
                      "coordinates or the time unit; carrying the state across it is the "
                      "frozen-coordinates approximation (module docstring)", UserWarning,
                      stacklevel=2)
    t_final = check.real("t_final", t_final, positive=True)
    segments = check.integer("segments", segments, minimum=1, maximum=1000)
    per = check.integer("outputs_per_segment", outputs_per_segment, minimum=1, maximum=100)
    frozen = schedule.at(a)
    h = t_final / segments / per
    sc0 = scenario_at(table.scenario, schedule.axes, a)
    open_loop = design_loop(sc0, "open")
    z0, keep = initial_loop_state(sc0, open_loop), open_loop.keep  # keep: the d-off states
    X = open_loop.plant.layout.X.start
    states = {"scheduled": z0.copy(), "frozen": z0.copy()}
    norms = {k: [float(np.linalg.norm(v[keep]))] for k, v in states.items()}
    tips = {k: [float(v[X])] for k, v in states.items()}
    # past the simulations' blow-up threshold a run stops: its state would overflow
    limit = COMMON_OPTIONS["blowup_threshold"]
    blown: dict[str, float | None] = {"scheduled": None, "frozen": None}
    right = {"scheduled": [], "frozen": []}
    ts, pts = [0.0], []
    for j in range(segments):
        p = a + (b - a) * (j + 0.5) / segments
        pts.append(tuple(float(v) for v in p))
        sc = scenario_at(table.scenario, schedule.axes, p)
        plant = build_plant(sc)
        A = np.asarray(plant.A, dtype=float)
        for name, gains in (("scheduled", schedule.at(p)), ("frozen", frozen)):
            A_cl = A + plant.B @ gains.F
            right[name].append(float(rightmost_eigenvalue(A_cl[np.ix_(keep, keep)])))
            if blown[name] is not None:
                norms[name].extend([np.inf] * per)
                tips[name].extend([np.nan] * per)
                continue
            step = expm_propagator(A_cl, h)
            z = states[name]
            for i in range(per):
                z = step @ z
                norm = float(np.linalg.norm(z[keep]))
                if not norm <= limit:
                    blown[name] = h * (j * per + i + 1)
                    norms[name].extend([np.inf] * (per - i))
                    tips[name].extend([np.nan] * (per - i))
                    break
                norms[name].append(norm)
                tips[name].append(float(z[X]))
            states[name] = z
        ts.extend(h * (j * per + np.arange(1, per + 1)))
    return RampRun(tuple(float(t) for t in ts), tuple(pts), tuple(norms["scheduled"]),
                   tuple(norms["frozen"]), tuple(tips["scheduled"]), tuple(tips["frozen"]),
                   tuple(right["scheduled"]), tuple(right["frozen"]), blown["scheduled"],
                   blown["frozen"])


__all__ = ["COORDINATE_FREE", "MAX_DESIGNS", "SECTIONS", "TARGET_ERROR", "TARGET_EVALUATION_S",
           "HeldOutPoint",
           "RampRun", "ScheduleCheck", "ScheduleTable", "build_schedule", "check_axes",
           "check_schedule", "evaluation_time", "held_out_points", "loop_rightmost",
           "open_schedule", "operating_ramp", "scenario_at", "schedule_dataset",
           "schedule_summary", "write_schedule"]
