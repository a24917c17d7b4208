"""The cases of a campaign: what one case is, how a worker evaluates it, by kind.

A campaign (:mod:`thermobeam.campaigns.engine`, ``docs/campaigns.md``) expands its spec into cases.
A :class:`Case` is one scenario (the spec's ``[base]`` with the case's scenario-axis values)
and one :class:`RunSettings` (its ``[run]`` and ``[measurement]`` values); a worker evaluates
it with :func:`evaluate_case`, which returns a :class:`CaseResult` holding the kind's typed
outcome record:

* ``"spectrum"`` (:class:`SpectrumOutcome`): the loop designed by
  :func:`thermobeam.runs.run.design_loop`, its :class:`~thermobeam.runs.run.LoopSpectrum` (the
  rightmost eigenvalue of the d-off loop, the design rates, ...);
* ``"simulate"`` (:class:`SimulateOutcome`): :func:`thermobeam.runs.run.simulate_scenario` on the
  designed loop (with ``run.sample_period`` or ``run.noise_std``,
  :func:`thermobeam.robustness.implemented.simulate_implemented`), every scalar of
  :class:`~thermobeam.runs.metrics.RunMetrics` (``X_peak``, ``observer.error_final``,
  ``physical.energy_final``, ...), the loop's spectrum, the time integrator used and, with
  ``run.series = N``, X(t) and U(t) at N equally spaced times;
* ``"rate"`` (:class:`RateOutcome`) and ``"margins"`` (:class:`MarginsOutcome`): the designed
  loop as a :class:`~thermobeam.robustness.loops.LinearLoop` on the case's plant (``run.model``: the
  slender plant, possibly in error by ``[mismatch]``, or the full Timoshenko blade of
  :func:`thermobeam.robustness.full_plant.full_plant_loop` with ``run.mu``, ``run.root_damping``,
  ``run.u1_source``), its rate under a hold or a delay, or its margins.

**Registries.**  :data:`KINDS` holds the kinds (:func:`register_kind` adds one: its
evaluator, its outcome record and the run settings it reads).  The run settings are the
fields of :class:`RunSettings`; each names its spec key in its metadata (``run.sample_period``
is ``[run] sample_period``, ``measurement.seed`` is ``[measurement] seed``): a perturbation
key is added as one more field, and the spec parser, the docs' key table and the store follow.

**Outcome records.**  An outcome is a frozen dataclass (:class:`Outcome`) whose fields are
numbers, strings or nested records; its scalars are the flattened fields with dotted names
(a nested record's fields prefixed by the field's name, unless the field's metadata says
``inline``), so the store's variables follow from the record's type alone
(:meth:`Outcome.scalar_types`): ``None`` (an absent record or value) is stored as NaN.

**Designs shared.**  Cases whose scenarios have the same design content (system, grid,
design parameters of the loop: :func:`design_keys`) share one
:class:`~thermobeam.runs.run.LoopDesign`.  Each worker process keeps a :class:`DesignCache`:
whole loop designs by content key (least recently used out), and the design parts
(controller kernels, observers) of :func:`~thermobeam.runs.run.design_loop`'s ``cache``, so that
a change of c1bar reuses the kernels.  The campaign computes the design of a group of cases
once (:func:`design_task`) and hands it to the group's cases (:class:`SharedDesign`).
"""

from __future__ import annotations

import os
import socket
import threading
import time
import warnings
from collections import OrderedDict
from collections.abc import Callable, Iterator, MutableMapping
from dataclasses import MISSING, dataclass, field, fields, is_dataclass, make_dataclass, replace
from types import NoneType, UnionType
from typing import Any, Union, get_args, get_origin, get_type_hints

import numpy as np

from thermobeam._core import validation as check
from thermobeam._core.loop import LOOPS, Loop
from thermobeam.design.observer import MEASUREMENTS
from thermobeam.errors import ParameterError, ThermobeamError, renamed_parameters
from thermobeam.io.records import Record
from thermobeam.model.fingerprint import design_key
from thermobeam.plant.timoshenko import TimoshenkoModel
from thermobeam.robustness.atlas_task import DESIGNS, AtlasTaskSettings, grid_task
from thermobeam.robustness.diagnostic import DiagnosticSummary, diagnose
from thermobeam.robustness.full_plant import U1_SOURCES, full_plant_loop
from thermobeam.robustness.implemented import check_implemented, simulate_implemented
from thermobeam.robustness.loop_margins import MarginSettings, compute_margins
from thermobeam.robustness.loops import Implementation, LinearLoop
from thermobeam.robustness.margins import Margin
from thermobeam.robustness.mismatch import BLADE_PARAMETERS, GENERAL_COEFFICIENTS, mismatched_loop
from thermobeam.runs.metrics import RunMetrics
from thermobeam.runs.run import LoopDesign, LoopSpectrum, design_loop, simulate_scenario
from thermobeam.runs.scenario import Scenario

# --- run settings: the [run] and [measurement] keys of a case ---------------------------------


def _key(spec_key: str, doc: str) -> dict[str, str]:
    """Field metadata of a run setting: its key in a spec and what it means."""
    return {"key": spec_key, "doc": doc}


def _mismatch_fields():
    """``mismatch_<name>``: the relative error delta of one parameter of the simulated plant
    (``[mismatch] <name>``; the blade's parameters, or a general system's coefficients)."""
    return [(f"mismatch_{name}", float, field(default=0.0, metadata=_key(
        f"mismatch.{name}", f"rate: the simulated plant's {name} scaled by 1 + delta "
        f"({'blade' if name in BLADE_PARAMETERS else 'general system'}; the design "
        "nominal)"))) for name in (*BLADE_PARAMETERS, *GENERAL_COEFFICIENTS)]


def _names(key: str, value: Any, allowed: tuple[str, ...], what: str) -> tuple[str, ...]:
    """``value``, a list of names each one of ``allowed``, as a tuple (errors name ``key``)."""
    if isinstance(value, str) or not isinstance(value, (list, tuple)):
        raise ParameterError(key, f"must be a list of {what}", value)
    for name in value:
        check.one_of(key, name, allowed)
    return tuple(value)


#: The mismatch settings, a base of :class:`RunSettings` (one field per parameter).
_MismatchSettings = make_dataclass("_MismatchSettings", _mismatch_fields(), frozen=True)

#: The plants a loop of kind "rate" or "margins" runs on: the slender model it was designed
#: on (mu = 0), or the full Timoshenko blade (:mod:`thermobeam.robustness.full_plant`).
MODELS = ("slender", "timoshenko")
#: The run settings of the full plant (besides ``model``), defaults meaning "not given".
_FULL_PLANT_FIELDS = ("mu", "root_damping", "u1_source")


@dataclass(frozen=True)
class RunSettings(_MismatchSettings):
    """What a case runs besides its scenario: the loop and the perturbation keys.

    Each field's metadata names its spec key (``run.<name>`` is ``[run] <name>``,
    ``measurement.<name>`` is ``[measurement] <name>``); errors name that key."""

    loop: str = field(default="open", metadata=_key(
        "run.loop", "the loop: 'open', 'state-feedback' or 'output-feedback'"))
    t_final: float | None = field(default=None, metadata=_key(
        "run.t_final", "simulate: final time (default: [base.simulation] t_final)"))
    sample_period: float | None = field(default=None, metadata=_key(
        "run.sample_period", "simulate, output feedback: the measurements are sampled with "
        "this period and held (zero-order hold); default: measured continuously"))
    noise_std: float | tuple[float, ...] = field(default=0.0, metadata=_key(
        "run.noise_std", "simulate, output feedback: standard deviation of the Gaussian noise "
        "on the samples, one value or three (xi(0), C X, u(0)); the period defaults to "
        "[base.simulation] dt_out"))
    seed: int = field(default=0, metadata=_key(
        "measurement.seed", "simulate: seed of the measurement noise"))
    series: int = field(default=0, metadata=_key(
        "run.series", "simulate: store X(t) and U(t) at this many equally spaced times from "
        "0 to t_final (0: none)"))
    control_period: float | None = field(default=None, metadata=_key(
        "run.control_period", "rate: the command held (zero-order hold) with this period, and "
        "the measurements sampled with it (output feedback)"))
    input_delay: float = field(default=0.0, metadata=_key(
        "run.input_delay", "rate: delay of the input (thermobeam.robustness.loops)"))
    measurement_delay: float = field(default=0.0, metadata=_key(
        "run.measurement_delay", "rate, output feedback: delay of the three measurements"))
    model: str = field(default="slender", metadata=_key(
        "run.model", "rate, margins, diagnostic: the plant the designed loop runs on: "
        "'slender' (the design model, mu = 0) or 'timoshenko' (the full blade, rotary inertia "
        "kept; thermobeam.robustness.full_plant)"))
    mu: float | None = field(default=None, metadata=_key(
        "run.mu", "rate, margins, diagnostic, model = 'timoshenko': the rotary inertia mu = "
        "rho I of the full plant (default: the blade's physical value, 0.343 for the paper's "
        "blade)"))
    root_damping: float = field(default=0.0, metadata=_key(
        "run.root_damping", "rate, margins, diagnostic, model = 'timoshenko': damping k of the "
        "root moment, Phi_x(1) = u1 - k Phi_t(1)"))
    u1_source: str = field(default="state", metadata=_key(
        "run.u1_source", "rate, margins, model = 'timoshenko': the root moment u1 from the "
        "plant's true state ('state') or from the observer's estimate ('estimate', output "
        "feedback)"))
    atlas_loop: str = field(default="state-feedback", metadata=_key(
        "atlas.loop", "atlas: the loop, one of thermobeam.robustness.atlas_task.DESIGNS "
        "(run.loop = 'open': the task designs its loop)"))
    atlas_nx: int = field(default=0, metadata=_key(
        "atlas.nx", "atlas: the plant's grid (intervals; 0: [base.simulation] nx)"))
    atlas_checks: bool = field(default=False, metadata=_key(
        "atlas.checks", "atlas: also the simulation cross-checks, the saturation amplitude and "
        "the Monte Carlo (the atlas's finest grid)"))
    atlas_mismatch: tuple[str, ...] = field(default=(), metadata=_key(
        "atlas.mismatch", "atlas: the parameters whose relative errors are searched (and drawn "
        "jointly by the Monte Carlo)"))
    atlas_t_check: float = field(default=30.0, metadata=_key(
        "atlas.t_check", "atlas: horizon of the simulation cross-checks"))
    atlas_quick: bool = field(default=False, metadata=_key(
        "atlas.quick", "atlas: a quick atlas (no saturation amplitude)"))
    atlas_mc_spread: float = field(default=0.01, metadata=_key(
        "atlas.mc_spread", "atlas: the Monte Carlo's relative errors, uniform in +-spread"))
    atlas_mc_samples: int = field(default=20, metadata=_key(
        "atlas.mc_samples", "atlas: the Monte Carlo's samples"))
    atlas_mc_seed: int = field(default=0, metadata=_key(
        "atlas.mc_seed", "atlas: the Monte Carlo's seed"))
    atlas_shared: tuple[str, ...] = field(default=(), metadata=_key(
        "atlas.shared", "atlas: the loops whose task leaves what they have in common with the "
        "loop they share margins with (thermobeam.robustness.atlas_task.SHARED_MARGINS, the "
        "mismatch margins, the Monte Carlo) to that loop's task (thermobeam atlas fills them "
        "in)"))

    def __post_init__(self) -> None:
        k = {f.name: f.metadata["key"] for f in fields(self)}
        check.one_of(k["loop"], self.loop, LOOPS)
        if self.t_final is not None:
            check.real(k["t_final"], self.t_final, positive=True)
        if self.sample_period is not None:
            check.real(k["sample_period"], self.sample_period, positive=True)
        std = self.noise_std
        if isinstance(std, (list, tuple)):
            if len(std) not in (1, len(MEASUREMENTS)):
                raise ParameterError(k["noise_std"], f"must be one value or {len(MEASUREMENTS)} "
                                     f"(one per signal {MEASUREMENTS})", std)
            std = tuple(check.real(k["noise_std"], v, nonnegative=True) for v in std)
        else:
            std = check.real(k["noise_std"], std, nonnegative=True)
        object.__setattr__(self, "noise_std", std)  # TOML arrays arrive as lists
        check.integer(k["seed"], self.seed, minimum=0)
        series = check.integer(k["series"], self.series, minimum=0, maximum=100_000)
        if series == 1:
            raise ParameterError(k["series"], "must be 0 (no series) or >= 2 (the times "
                                 "include 0 and t_final)", self.series)
        if self.control_period is not None:
            check.real(k["control_period"], self.control_period, positive=True)
        check.real(k["input_delay"], self.input_delay, nonnegative=True)
        check.real(k["measurement_delay"], self.measurement_delay, nonnegative=True)
        for name, delta in self.mismatch.items():
            if not check.real(f"mismatch.{name}", delta) > -1:
                raise ParameterError(f"mismatch.{name}", "must be > -1 (the parameter keeps "
                                     "its sign)", delta)
        if self.measured and self.loop != Loop.OUTPUT_FEEDBACK:
            name = k["sample_period"] if self.sample_period is not None else k["noise_std"]
            raise ParameterError(name, "feeds the observer: only with run.loop = "
                                 "'output-feedback'", self.loop)
        self._check_full_plant(k)
        self._check_atlas(k)

    def _check_atlas(self, k: dict[str, str]) -> None:
        """The atlas settings (kind "atlas"), each alone (``k``: field -> key)."""
        check.one_of(k["atlas_loop"], self.atlas_loop, tuple(DESIGNS))
        if self.atlas_nx:
            check.integer(k["atlas_nx"], self.atlas_nx, minimum=4)
        for name in ("atlas_checks", "atlas_quick"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(k[name], "must be true or false", getattr(self, name))
        # TOML arrays arrive as lists
        object.__setattr__(self, "atlas_mismatch", _names(
            k["atlas_mismatch"], self.atlas_mismatch, (*BLADE_PARAMETERS, *GENERAL_COEFFICIENTS),
            "parameter names"))
        object.__setattr__(self, "atlas_shared", _names(
            k["atlas_shared"], self.atlas_shared,
            tuple(n for n, v in DESIGNS.items() if v.shares_with is not None), "loop names"))
        check.real(k["atlas_t_check"], self.atlas_t_check, positive=True)
        spread = check.real(k["atlas_mc_spread"], self.atlas_mc_spread, positive=True)
        if not spread < 1:
            raise ParameterError(k["atlas_mc_spread"], "must be < 1 (a parameter keeps its "
                                 "sign)", spread)
        check.integer(k["atlas_mc_samples"], self.atlas_mc_samples, minimum=1)
        check.integer(k["atlas_mc_seed"], self.atlas_mc_seed, minimum=0)

    def _check_full_plant(self, k: dict[str, str]) -> None:
        """The full-plant settings: each value alone, then together (``k``: field -> key)."""
        check.one_of(k["model"], self.model, MODELS)
        if self.mu is not None:
            check.real(k["mu"], self.mu, positive=True)
        check.real(k["root_damping"], self.root_damping, nonnegative=True)
        check.one_of(k["u1_source"], self.u1_source, U1_SOURCES)
        if self.model == "slender":
            for name in _FULL_PLANT_FIELDS:
                f = next(f for f in fields(self) if f.name == name)
                if getattr(self, name) != f.default:
                    raise ParameterError(k[name], "is a setting of the full plant: only with "
                                         "run.model = 'timoshenko' (run.model is 'slender', "
                                         "the design model, mu = 0)", getattr(self, name))
            return
        if self.u1_source == "estimate" and self.loop != Loop.OUTPUT_FEEDBACK:
            raise ParameterError(k["u1_source"], "'estimate' computes u1 from the observer's "
                                 "estimate: only with run.loop = 'output-feedback'", self.loop)
        if self.mismatch:
            name = next(iter(self.mismatch))
            raise ParameterError(f"mismatch.{name}", "scales a parameter of the slender "
                                 "plant: not with run.model = 'timoshenko' (one plant at a "
                                 "time)", self.mismatch[name])

    @property
    def mismatch(self) -> dict[str, float]:
        """``{parameter: delta}`` of the non-zero mismatch settings."""
        return {f.name.removeprefix("mismatch_"): getattr(self, f.name) for f in fields(self)
                if f.name.startswith("mismatch_") and getattr(self, f.name) != 0.0}

    @property
    def measured(self) -> bool:
        """Whether the observer is fed sampled (or noisy) measurements instead of ideal ones."""
        return self.sample_period is not None or bool(np.any(np.asarray(self.noise_std)))

    def implementation(self, scenario: Scenario) -> Implementation | None:
        """The sampled, noisy measurements of these settings as an implementation of the
        output feedback (the period defaults to the output cadence ``dt_out``), checked
        against ``scenario`` before any work, or None for the ideal continuous measurement.

        Parameters
        ----------
        scenario : Scenario
            The case's scenario: its ``[simulation] dt_out`` (the sampling period when
            ``run.sample_period`` is not given) and ``t_final`` (with ``run.t_final``).

        Returns
        -------
        Implementation or None
            The period, the noise standard deviations (``run.noise_std``) and the seed
            (``measurement.seed``); None when neither ``run.sample_period`` nor a non-zero
            ``run.noise_std`` is given (:attr:`measured`).

        Raises
        ------
        ParameterError
            Naming ``run.sample_period`` when the period and the output cadence have no
            common exact step fine enough, or the period exceeds the horizon; naming
            ``run.t_final`` when the horizon is not a whole number of output steps
            (:func:`thermobeam.robustness.implemented.check_implemented`).
        """
        if not self.measured:
            return None
        sim = scenario.simulation
        period = self.sample_period if self.sample_period is not None else sim.dt_out
        names = {"measurement_period": "run.sample_period", "noise_std": "run.noise_std",
                 "noise_seed": "measurement.seed"}
        with renamed_parameters(names):
            impl = Implementation(measurement_period=period, noise_std=self.noise_std,
                                  noise_seed=self.seed)
            check_implemented(self._horizon_scenario(scenario), self.loop, impl)
        return impl

    def _horizon_scenario(self, scenario: Scenario) -> Scenario:
        """``scenario`` simulated to :meth:`horizon` (itself when ``run.t_final`` is not
        given)."""
        if self.t_final is None:
            return scenario
        return replace(scenario, simulation=replace(scenario.simulation, t_final=self.t_final))

    def horizon(self, scenario: Scenario) -> float:
        """The final time of a simulation of ``scenario`` with these settings.

        Parameters
        ----------
        scenario : Scenario
            The case's scenario; its ``[simulation] t_final`` is the horizon when
            ``run.t_final`` is not given.

        Returns
        -------
        float
            ``run.t_final`` if given, else the scenario's ``[simulation] t_final`` (time
            units).
        """
        return float(self.t_final if self.t_final is not None else scenario.simulation.t_final)


#: Spec key (``run.sample_period``) -> field of :class:`RunSettings`.
RUN_KEYS: dict[str, str] = {f.metadata["key"]: f.name for f in fields(RunSettings)}


def run_settings(values: dict[str, Any]) -> RunSettings:
    """The :class:`RunSettings` of ``{spec key: value}`` (``{"run.loop": "open", ...}``);
    keys left out keep their defaults.  Unknown keys raise ParameterError naming them.

    Parameters
    ----------
    values : dict
        Run settings by spec key (the keys of :data:`RUN_KEYS`, such as ``"run.loop"`` or
        ``"measurement.seed"``), each value as in a spec.

    Returns
    -------
    RunSettings
        The settings, each value checked (:class:`RunSettings`).

    Raises
    ------
    ParameterError
        Naming the first unknown key (in sorted order), or the key of a value that
        :class:`RunSettings` refuses.
    """
    unknown = sorted(set(values) - set(RUN_KEYS))
    if unknown:
        raise ParameterError(unknown[0], f"is not a run setting (valid: {sorted(RUN_KEYS)})")
    return RunSettings(**{RUN_KEYS[k]: v for k, v in values.items()})


def run_setting_default(spec_key: str) -> Any:
    """The default of the run setting ``spec_key``.

    Parameters
    ----------
    spec_key : str
        A run setting's spec key (a key of :data:`RUN_KEYS`, e.g. ``"run.sample_period"``).

    Returns
    -------
    Any
        The field's default in :class:`RunSettings` (None for a field without one).
    """
    f = next(f for f in fields(RunSettings) if f.metadata["key"] == spec_key)
    return None if f.default is MISSING else f.default


def run_setting_is_integer(spec_key: str) -> bool:
    """Whether the run setting ``spec_key`` takes an integer.

    Parameters
    ----------
    spec_key : str
        A run setting's spec key (a key of :data:`RUN_KEYS`, e.g. ``"measurement.seed"``).

    Returns
    -------
    bool
        Whether the field's type hint in :class:`RunSettings` is ``int``.
    """
    return get_type_hints(RunSettings)[RUN_KEYS[spec_key]] is int


def run_setting_is_real(spec_key: str) -> bool:
    """Whether the run setting ``spec_key`` takes one real number (``float`` or
    ``float | None``), i.e. whether a random axis may draw it.

    Parameters
    ----------
    spec_key : str
        A run setting's spec key (a key of :data:`RUN_KEYS`, e.g. ``"run.input_delay"``).

    Returns
    -------
    bool
        Whether the field's type hint in :class:`RunSettings` is ``float`` or
        ``float | None``.
    """
    hint = get_type_hints(RunSettings)[RUN_KEYS[spec_key]]
    return hint is float or set(get_args(hint)) == {float, NoneType}


# --- outcome records and their flattening -----------------------------------------------------

def _unoptional(hint: Any) -> Any:
    """``X`` of ``X | None`` (other hints unchanged)."""
    if get_origin(hint) in (Union, UnionType):
        args = [a for a in get_args(hint) if a is not NoneType]
        if len(args) == 1:
            return args[0]
    return hint


def _walk(cls: type, prefix: str = "") -> Iterator[tuple[str, str, Any]]:
    """``(dotted name, field name path, scalar type)`` of every scalar of record type ``cls``:
    numbers as ``float``, strings as ``str``; nested records recursed into."""
    hints = get_type_hints(cls)
    for f in fields(cls):
        if f.metadata.get("series"):
            continue
        hint = _unoptional(hints[f.name])
        if hint is Margin:  # its store form: <name>, <name>_status, _lower, _upper
            for suffix, _, kind in Margin.STORED:
                yield prefix + f.name + suffix, f.name, kind
        elif is_dataclass(hint):
            inner = prefix if f.metadata.get("inline") else f"{prefix}{f.name}."
            yield from _walk(hint, inner)
        elif hint is str:
            yield prefix + f.name, f.name, str
        elif hint in (float, int, bool):  # a bool is stored as 0 / 1
            yield prefix + f.name, f.name, float
        else:  # a list or an array is not one value per case
            raise TypeError(f"{cls.__name__}.{f.name}: an outcome holds numbers, strings and "
                            f"records, not {hint}")


def _values(record: Any, cls: type, prefix: str, out: dict[str, float | str]) -> None:
    hints = get_type_hints(cls)
    for f in fields(cls):
        if f.metadata.get("series"):
            continue
        hint = _unoptional(hints[f.name])
        value = None if record is None else getattr(record, f.name)
        if hint is Margin:
            for suffix, v in Margin.stored(value).items():
                out[prefix + f.name + suffix] = v
        elif is_dataclass(hint):
            inner = prefix if f.metadata.get("inline") else f"{prefix}{f.name}."
            _values(value, hint, inner, out)
        elif hint is str:
            out[prefix + f.name] = "" if value is None else str(value)
        else:
            out[prefix + f.name] = float("nan") if value is None else float(value)


class Outcome(Record):
    """Base of the kinds' outcome records (frozen dataclasses): numbers, strings and nested
    records, flattened to dotted scalar names (module docstring)."""

    @classmethod
    def scalar_types(cls) -> dict[str, type]:
        """``{dotted name: float or str}`` of every scalar this record type holds."""
        return {name: kind for name, _, kind in _walk(cls)}

    def scalars(self) -> dict[str, float | str]:
        """The record's scalars by dotted name (None as NaN, or "" for a string)."""
        out: dict[str, float | str] = {}
        _values(self, type(self), "", out)
        return out

    def series_values(self) -> dict[str, np.ndarray]:
        """The record's downsampled time series by name (none by default)."""
        return {}


@dataclass(frozen=True)
class SpectrumOutcome(Outcome):
    """The spectrum of a designed loop: the fields of
    :class:`~thermobeam.runs.run.LoopSpectrum` (``rightmost_eigenvalue``, ``design_rate``, ...)."""

    spectrum: LoopSpectrum = field(metadata={"inline": True})


@dataclass(frozen=True)
class Series(Record):
    """Downsampled time series of a run: ``X`` (N,) or (N, n) and ``U`` (N,) at ``times``."""

    times: np.ndarray
    X: np.ndarray
    U: np.ndarray


@dataclass(frozen=True)
class SimulateOutcome(Outcome):
    """A simulated run: every scalar of :class:`~thermobeam.runs.metrics.RunMetrics` (names as in
    summary.json's ``metrics``), the loop's spectrum, the time integrator used and the
    optional series."""

    metrics: RunMetrics = field(metadata={"inline": True})
    spectrum: LoopSpectrum = field(metadata={"inline": True})
    time_method: str
    series: Series | None = field(default=None, metadata={"series": True})

    def series_values(self) -> dict[str, np.ndarray]:
        if self.series is None:
            return {}
        return {"X": self.series.X, "U": self.series.U}


@dataclass(frozen=True)
class RateOutcome(Outcome):
    """The exponential rate (1/time) of the designed loop under the case's implementation
    on the case's plant (the slender one, in error by the mismatch settings, or the full
    Timoshenko blade: run.model) (:meth:`thermobeam.robustness.loops.LinearLoop.rate`: refined
    rightmost real part, or log(spectral radius)/h of the one-period map), and of the ideal
    loop on the same plant."""

    rate: float
    ideal_rate: float


@dataclass(frozen=True)
class MarginsOutcome(Outcome):
    """The margins of the designed loop on the case's plant (the slender one, or the full
    Timoshenko blade: run.model), by :func:`~thermobeam.robustness.loop_margins.compute_margins`:
    h* with command and measurements held (state feedback: the command), with measurements
    only, tau* of the input and of the measurements (loop transfer), and the ideal loop's
    rate.  Each margin is stored as ``<name>`` (NaN where not bracketed), ``<name>_status``,
    ``<name>_lower`` and ``<name>_upper`` (:meth:`~thermobeam.robustness.margins.Margin.stored`;
    status "not computed" for a measurement margin of state feedback)."""

    nominal_rightmost_eigenvalue: float
    max_control_period: Margin
    max_measurement_period: Margin | None
    input_delay_margin: Margin
    measurement_delay_margin: Margin | None


@dataclass(frozen=True)
class AtlasOutcome(Outcome):
    """One task of the robustness atlas (:func:`thermobeam.robustness.atlas_task.grid_task`):
    the loop's rate and each margin of
    :class:`~thermobeam.robustness.loop_margins.LoopMargins` but the mismatch ones, stored as
    a ``margins`` case stores them, and the whole task's result as ``result_json``
    (:meth:`~thermobeam.robustness.atlas_task.GridResult.to_json`: every margin with its
    search, the mismatch margins, the checks, the log), from which the atlas writes its
    report."""

    nominal_rightmost_eigenvalue: float
    max_control_period: Margin
    max_measurement_period: Margin | None
    max_control_only_period: Margin | None
    input_delay_margin: Margin | None
    input_delay_margin_spectrum: Margin | None
    measurement_delay_margin: Margin | None
    slenderness_margin: Margin | None
    slenderness_margin_damped: Margin | None
    task_seconds: float
    result_json: str


@dataclass(frozen=True)
class DiagnosticOutcome(Outcome):
    """Whether a delay-robust design can exist for the case's plant (run.model; the slender
    plant, or the full Timoshenko blade with run.mu, run.root_damping):
    :class:`~thermobeam.robustness.diagnostic.DiagnosticSummary`, its unstable spectrum checked on
    the grids 2/3 nx and nx of the case's ``[simulation] nx``."""

    diagnostic: DiagnosticSummary = field(metadata={"inline": True})


# --- cases and their design keys --------------------------------------------------------------

#: The design parameters each loop's design depends on (besides the system and the grid).
_DESIGN_FIELDS = {
    "open": (),
    "state-feedback": ("c1bar", "K", "K_poles", "kernel_nx", "kernel_method", "law_route"),
    "output-feedback": ("c1bar", "K", "K_poles", "kernel_nx", "kernel_method", "law_route",
                        "L_x_poles", "L_d_poles", "L_z_margin", "observer_nx"),
}
#: Design parameters that the design parts (controller kernels, observer) do not depend on:
#: only the law does (runs.design_loop).
_LAW_ONLY = ("c1bar", "law_route")


def design_keys(scenario: Scenario, loop: str) -> tuple[str, str]:
    """``(design, parts)``: content keys (:func:`thermobeam.model.fingerprint.design_key`) of the
    loop design of ``scenario`` (the system, the plant grid and every design parameter the
    loop depends on) and of its design parts (the same without c1bar and the law route).

    Parameters
    ----------
    scenario : Scenario
        The case's scenario: its system, ``[simulation]`` discretisation and nx, and
        ``[design]`` parameters.
    loop : str
        The loop designed: ``"open"`` (no design parameter), ``"state-feedback"`` or
        ``"output-feedback"``.

    Returns
    -------
    tuple of (str, str)
        The design's key and the design parts' key, each 64 hexadecimal digits.
    """
    d, sim = scenario.design, scenario.simulation
    params = {name: getattr(d, name) for name in _DESIGN_FIELDS[loop]}
    grid = {"loop": loop, "discretisation": sim.discretisation, "nx": sim.nx}
    system = scenario.system
    parts = {k: v for k, v in params.items() if k not in _LAW_ONLY}
    return design_key(system, **grid, **params), design_key(system, **grid, **parts)


@dataclass(frozen=True)
class CaseKind:
    """A kind of case: its ``name``, its ``evaluate(case, design) -> Outcome``, its outcome
    record type, the run settings (fields of :class:`RunSettings`, besides ``loop``) it reads
    (a setting it does not read must keep its default) and an optional ``check(scenario,
    settings)`` of a case before any work (raising ParameterError naming the key)."""

    name: str
    evaluate: Callable[[Case, LoopDesign], Outcome]
    outcome: type[Outcome]
    uses: frozenset[str]
    doc: str
    check: Callable[[Scenario, RunSettings], None] | None = None

    def series_components(self, settings: RunSettings, n: int) -> dict[str, int]:
        """``{series name: components}`` stored per case for these settings (n = dim X).

        Parameters
        ----------
        settings : RunSettings
            The case's run settings: series are stored only if this kind reads
            ``run.series`` and it is non-zero.
        n : int
            The dimension of the state X (the system's n).

        Returns
        -------
        dict of str to int
            ``{"X": n, "U": 1}``, or ``{}`` when no series is stored.
        """
        if not ("series" in self.uses and settings.series):
            return {}
        return {"X": n, "U": 1}


@dataclass(frozen=True)
class Case:
    """One case: its position ``index`` in the campaign, its kind, scenario and run settings,
    and the content keys of its loop design (:func:`design_keys`)."""

    index: int
    kind: CaseKind
    scenario: Scenario
    settings: RunSettings
    design_key: str
    parts_key: str


def make_case(index: int, kind: CaseKind, scenario: Scenario, settings: RunSettings) -> Case:
    """A :class:`Case`, its design keys computed; a run setting the kind does not read must
    keep its default (ParameterError naming its key).

    Parameters
    ----------
    index : int
        The case's position in the campaign (-1 for a case made only to be checked, or as a
        template).
    kind : CaseKind
        The case's kind; its ``check``, if any, is run on ``scenario`` and ``settings``.
    scenario : Scenario
        The case's scenario.
    settings : RunSettings
        The case's run settings; those the kind does not read (besides ``loop``) must keep
        their defaults.

    Returns
    -------
    Case
        The case, with the content keys of its loop design (:func:`design_keys`).

    Raises
    ------
    ParameterError
        Naming the spec key of a setting the kind does not read, or raised by the kind's
        check.
    """
    for f in fields(RunSettings):
        if f.name != "loop" and f.name not in kind.uses and getattr(settings, f.name) != f.default:
            raise ParameterError(f.metadata["key"], f"is not used by kind '{kind.name}' (it "
                                 f"reads: {sorted(_spec_keys(kind))})", getattr(settings, f.name))
    if kind.check is not None:
        kind.check(scenario, settings)
    design, parts = design_keys(scenario, settings.loop)
    return Case(index, kind, scenario, settings, design, parts)


def _spec_keys(kind: CaseKind) -> list[str]:
    return [f.metadata["key"] for f in fields(RunSettings) if f.name in {"loop", *kind.uses}]


# --- the kinds --------------------------------------------------------------------------------

def _spectrum(case: Case, design: LoopDesign) -> SpectrumOutcome:
    """The designed loop's spectrum (computed with the design)."""
    return SpectrumOutcome(design.spectrum)


def _check_simulate(scenario: Scenario, settings: RunSettings) -> None:
    """A simulation's horizon must be a whole number of output steps, and its sampled
    measurements must fit the output cadence."""
    if settings.t_final is not None:
        dt = scenario.simulation.dt_out
        steps = settings.t_final / dt
        if abs(steps - round(steps)) > 1e-9 * steps:
            raise ParameterError("run.t_final", f"must be a whole number of [base.simulation] "
                                 f"dt_out = {dt:g}", settings.t_final)
    settings.implementation(scenario)


def _simulate(case: Case, design: LoopDesign) -> SimulateOutcome:
    """simulate_scenario on the designed loop (simulate_implemented with sampled, noisy
    measurements); the series interpolated (linearly) from the output times onto
    ``run.series`` equally spaced times."""
    s, scenario = case.settings, case.scenario
    impl = s.implementation(scenario)
    if impl is None:
        res = simulate_scenario(scenario, s.loop, t_final=s.t_final, design=design)
    else:
        res = simulate_implemented(s._horizon_scenario(scenario), s.loop, impl, design=design)
    series = None
    if s.series:
        times = np.linspace(0.0, s.horizon(scenario), s.series)
        ds = res.dataset
        X = np.asarray(ds["X"].values, dtype=float)
        X = (np.interp(times, res.t, X) if X.ndim == 1 else
             np.stack([np.interp(times, res.t, X[:, j]) for j in range(X.shape[1])], axis=1))
        series = Series(times, X, np.interp(times, res.t, np.asarray(ds["U"].values, float)))
    return SimulateOutcome(res.metrics, design.spectrum, res.summary.time_method, series)


def _check_plant(scenario: Scenario, settings: RunSettings) -> None:
    """The full plant (run.model = 'timoshenko') exists only for the blade; the slender one
    cannot carry Kelvin–Voigt damping."""
    if settings.model == "timoshenko" and scenario.blade is None:
        raise ParameterError("run.model", "'timoshenko' is the full model of the blade: it "
                             "needs a blade base (a preset), not a [system]", settings.model)
    if settings.model == "slender":
        scenario.require_slender_plant("run.model")


def _diagnostic(case: Case, design: LoopDesign) -> DiagnosticOutcome:
    """The diagnostic of the case's plant (no design needed: the loop is the open one)."""
    s, sc = case.settings, case.scenario
    if s.model == "timoshenko":
        sc = sc.with_overrides({"model": {"kind": "timoshenko", "mu": s.mu,
                                          "root_damping": s.root_damping}})
    nx = sc.simulation.nx
    return DiagnosticOutcome(diagnose(sc, (max(4, (2 * nx) // 3), nx)).summary())


def full_plant_model(scenario: Scenario, settings: RunSettings):
    """The :class:`~thermobeam.plant.timoshenko.TimoshenkoModel` of a case with run.model =
    'timoshenko': the scenario's blade with the case's mu (default: the blade's physical
    value) and root damping.

    Parameters
    ----------
    scenario : Scenario
        The case's scenario: a blade (preset) base, not a ``[system]``.
    settings : RunSettings
        The case's run settings: ``run.mu`` (None: the blade's physical value) and
        ``run.root_damping`` (0: none).

    Returns
    -------
    TimoshenkoModel
        The full plant of the scenario's blade.

    Raises
    ------
    ParameterError
        Naming ``run.model`` when ``settings.model`` is 'timoshenko' and the scenario has no
        blade; with run.model = 'slender', naming ``[damping] loss_factor`` for a blade with
        Kelvin–Voigt damping (:meth:`~thermobeam.runs.scenario.Scenario.require_slender_plant`).
    """
    _check_plant(scenario, settings)
    model = TimoshenkoModel.from_blade(scenario.blade, mu=settings.mu)
    return model.with_(root_damping=settings.root_damping) if settings.root_damping else model


def _linear_loop(case: Case, design: LoopDesign):
    """The designed loop on the case's plant: the slender model in error by the case's
    mismatch settings, or the full Timoshenko plant (run.model = 'timoshenko')."""
    s = case.settings
    if s.loop == Loop.OPEN:
        raise ParameterError("run.loop", "rates and margins are of a closed loop", "open")
    lp = LinearLoop.from_design(design)
    if s.model == "timoshenko":
        return full_plant_loop(lp, design.plant, full_plant_model(case.scenario, s),
                               u1_source=s.u1_source)
    return mismatched_loop(lp, case.scenario, design.plant.grid, s.mismatch)


def _rate(case: Case, design: LoopDesign) -> RateOutcome:
    """The loop's rate under the case's hold or delays (one perturbation at a time)."""
    s, lp = case.settings, _linear_loop(case, design)
    h = s.control_period
    impl = Implementation(control_period=h,
                          measurement_period=h if lp.has_observer else None,
                          input_delay=s.input_delay, measurement_delay=s.measurement_delay)
    return RateOutcome(lp.rate(impl), lp.rate())


#: The margins of a ``margins`` case (the atlas's searches, without its second methods).
CASE_MARGINS = MarginSettings(control_only=False, spectrum_delay=False, slenderness=False)


def _margins(case: Case, design: LoopDesign) -> MarginsOutcome:
    """Sampling and delay margins of the designed loop (:data:`CASE_MARGINS`)."""
    m = compute_margins(_linear_loop(case, design), CASE_MARGINS)
    return MarginsOutcome(m.nominal_rightmost_eigenvalue, m.max_control_period,
                          m.max_measurement_period, m.input_delay_margin,
                          m.measurement_delay_margin)


def _check_atlas(scenario: Scenario, settings: RunSettings) -> None:
    """An atlas task designs its own loop (run.loop = 'open'), the one atlas.loop names, on
    the slender plant."""
    if settings.loop != Loop.OPEN:
        raise ParameterError("run.loop", "must be 'open' for kind 'atlas': the task designs "
                             "the loop that atlas.loop names", settings.loop)
    scenario.require_slender_plant("atlas.loop")


def _atlas(case: Case, design: LoopDesign) -> AtlasOutcome:
    """The atlas task of the case's loop on the case's grid."""
    s = case.settings
    nx = s.atlas_nx or case.scenario.simulation.nx
    res = grid_task(case.scenario, s.atlas_loop, nx, s.atlas_checks, AtlasTaskSettings(
        mismatch=s.atlas_mismatch, t_check=s.atlas_t_check, quick=s.atlas_quick,
        monte_carlo=(s.atlas_mc_spread, s.atlas_mc_samples, s.atlas_mc_seed),
        shared=s.atlas_loop in s.atlas_shared))
    m = res.margins
    return AtlasOutcome(m.nominal_rightmost_eigenvalue, m.max_control_period,
                        m.max_measurement_period, m.max_control_only_period,
                        m.input_delay_margin, m.input_delay_margin_spectrum,
                        m.measurement_delay_margin, m.slenderness_margin,
                        m.slenderness_margin_damped, res.seconds, res.to_json())


#: The kinds by name (:func:`register_kind`).
KINDS: dict[str, CaseKind] = {}


def register_kind(kind: CaseKind) -> CaseKind:
    """Add ``kind`` to :data:`KINDS` (its ``uses`` must be fields of :class:`RunSettings`).

    Parameters
    ----------
    kind : CaseKind
        The kind, registered under its ``name`` (replacing a kind of that name); its outcome
        record type must flatten to scalars (:meth:`Outcome.scalar_types`).

    Returns
    -------
    CaseKind
        ``kind`` itself.

    Raises
    ------
    ParameterError
        Naming ``kind.uses`` when it names a field that is not a run setting.
    TypeError
        When the outcome record holds a field that is not a number, a string or a record.
    """
    unknown = set(kind.uses) - {f.name for f in fields(RunSettings)}
    if unknown:
        raise ParameterError("kind.uses", f"names no run setting: {sorted(unknown)}")
    kind.outcome.scalar_types()  # a record that cannot be flattened fails here, not on a worker
    KINDS[kind.name] = kind
    return kind


register_kind(CaseKind(
    "spectrum", _spectrum, SpectrumOutcome, frozenset(),
    "design the loop (design_loop) and report its spectrum (LoopSpectrum)"))
register_kind(CaseKind(
    "simulate", _simulate, SimulateOutcome,
    frozenset({"t_final", "sample_period", "noise_std", "seed", "series"}),
    "simulate the designed loop (simulate_scenario; simulate_implemented with sampled or noisy "
    "measurements) and report RunMetrics, the spectrum and "
    "optional series X(t), U(t)", _check_simulate))
register_kind(CaseKind(
    "rate", _rate, RateOutcome,
    frozenset({"control_period", "input_delay", "measurement_delay", "model",
               *_FULL_PLANT_FIELDS, *(f.name for f in fields(_MismatchSettings))}),
    "the designed loop's exponential rate under a hold, a delay or a plant in error, on the "
    "slender plant or the full Timoshenko blade (thermobeam.robustness.loops, "
    "thermobeam.robustness.mismatch, thermobeam.robustness.full_plant)", _check_plant))
register_kind(CaseKind(
    "diagnostic", _diagnostic, DiagnosticOutcome, frozenset({"model", "mu", "root_damping"}),
    "whether a delay-robust design can exist for the case's plant: the chains, the open-loop "
    "unstable spectrum, the verdict (thermobeam.robustness.diagnostic; run.loop = 'open')",
    _check_plant))
register_kind(CaseKind(
    "atlas", _atlas, AtlasOutcome,
    frozenset({"atlas_loop", "atlas_nx", "atlas_checks", "atlas_mismatch", "atlas_t_check",
               "atlas_quick", "atlas_mc_spread", "atlas_mc_samples", "atlas_mc_seed",
               "atlas_shared"}),
    "one task of the robustness atlas: every margin of one loop on one grid and, with "
    "atlas.checks, its simulation checks (thermobeam.robustness.atlas_task; run.loop = "
    "'open'); thermobeam atlas runs its tasks as these cases", _check_atlas))
register_kind(CaseKind(
    "margins", _margins, MarginsOutcome, frozenset({"model", *_FULL_PLANT_FIELDS}),
    "sampling and delay margins of the designed loop, on the slender plant or the full "
    "Timoshenko blade (thermobeam.robustness.margins, thermobeam.robustness.full_plant)",
    _check_plant))


# --- the per-worker design cache --------------------------------------------------------------

class _Parts(MutableMapping):
    """The ``cache`` of :func:`~thermobeam.runs.run.design_loop` (controller kernels, observers by
    content key), bounded (least recently used out), counting the parts stored in it."""

    def __init__(self, size: int):
        self._items: OrderedDict[Any, Any] = OrderedDict()
        self._size = size
        self.stored = 0

    def __getitem__(self, key):
        value = self._items[key]
        self._items.move_to_end(key)
        return value

    def __setitem__(self, key, value) -> None:
        self._items[key] = value
        self._items.move_to_end(key)
        self.stored += 1
        while len(self._items) > self._size:
            self._items.popitem(last=False)

    def __delitem__(self, key) -> None:
        del self._items[key]

    def __iter__(self):
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)


@dataclass(frozen=True, eq=False)
class SharedDesign:
    """A loop design computed once for a group of cases (:func:`design_task`), with the
    content key (:func:`design_keys`) it was designed for."""

    key: str
    design: LoopDesign


class DesignCache:
    """A worker process's designs: whole loop designs by content key (the ``loops`` most
    recently used) and the design parts of :func:`~thermobeam.runs.run.design_loop` (the
    ``parts`` most recently used).  One design is computed at a time per process, so that
    two threads needing the same one do not both compute it."""

    def __init__(self, loops: int = 4, parts: int = 16):
        self._lock = threading.Lock()
        self._loops: OrderedDict[str, LoopDesign] = OrderedDict()
        self._size = loops
        self._parts = _Parts(parts)

    def design(self, case: Case, shared: SharedDesign | None = None
               ) -> tuple[LoopDesign, str, int]:
        """The loop design of ``case``, its source (``"cache"``: found here; ``"shared"``:
        ``shared``, the group's; ``"computed"``: designed here) and the number of design parts
        (controller kernels, observer) computed for it here.

        Parameters
        ----------
        case : Case
            The case whose loop (``case.settings.loop``) on its scenario is designed, looked
            up by its content key (``case.design_key``).
        shared : SharedDesign, optional
            The design of the case's group (:func:`design_task`), used when its ``key`` is
            the case's design key and this cache does not hold it; default None: designed
            here if not found.

        Returns
        -------
        tuple of (LoopDesign, str, int)
            This cache's copy of the design, its source (``"cache"``, ``"shared"`` or
            ``"computed"``) and the number of design parts computed here (0 unless
            ``"computed"``).
        """
        key = case.design_key
        with self._lock:
            if key in self._loops:
                self._loops.move_to_end(key)
                return self._loops[key], "cache", 0
            if shared is not None and shared.key == key:
                design, source, computed = shared.design, "shared", 0
            else:
                before = self._parts.stored
                design = design_loop(case.scenario, case.settings.loop, cache=self._parts)
                source, computed = "computed", self._parts.stored - before
            # A copy of its own (shallow: the arrays are shared): the propagators a run caches
            # in it never reach the object the scheduler holds and may send elsewhere.
            self._loops[key] = replace(design)
            while len(self._loops) > self._size:
                self._loops.popitem(last=False)
            return self._loops[key], source, computed


_cache: DesignCache | None = None
_cache_lock = threading.Lock()


def worker_cache() -> DesignCache:
    """This process's :class:`DesignCache` (made on first use)."""
    global _cache
    with _cache_lock:
        if _cache is None:
            _cache = DesignCache()
        return _cache


# --- what a worker runs -----------------------------------------------------------------------

@dataclass(frozen=True)
class CaseResult:
    """What a worker returns for one case: the outcome (None if it failed) or the error
    (one line) and its type, the warnings it raised, when and where it ran (its wall time and
    the CPU time of its thread), and where its design came from (:meth:`DesignCache.design`;
    ``design_parts_computed`` = -1 when it failed before)."""

    index: int
    outcome: Outcome | None
    error: str | None
    error_type: str | None
    warnings: tuple[str, ...]
    started_at: float
    finished_at: float
    wall_time_s: float
    cpu_time_s: float
    worker: str
    design_source: str
    design_parts_computed: int


def describe(exc: BaseException) -> str:
    """An exception as one line: thermobeam's errors by their message (they name the key),
    any other with its type.

    Parameters
    ----------
    exc : BaseException
        The exception.

    Returns
    -------
    str
        Its message (prefixed by ``TypeName: `` unless it is a
        :class:`~thermobeam.errors.ThermobeamError`), runs of whitespace and newlines joined
        into single spaces.
    """
    text = str(exc) if isinstance(exc, ThermobeamError) else f"{type(exc).__name__}: {exc}"
    return " ".join(text.split())


def _process() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def design_task(case: Case) -> SharedDesign:
    """Design ``case``'s loop in this worker's cache and return it for its group's cases.

    Parameters
    ----------
    case : Case
        A case of the group (any: the group's cases have the same design key).

    Returns
    -------
    SharedDesign
        A shallow copy of the design, with the case's design key.
    """
    design, _, _ = worker_cache().design(case)
    return SharedDesign(case.design_key, replace(design))


#: At most this many distinct warnings are kept per case, each cut to this many characters.
MAX_WARNINGS, WARNING_CHARS = 5, 300


def evaluate_case(case: Case, shared: SharedDesign | None = None) -> CaseResult:
    """Evaluate ``case`` by its kind, with the group's ``shared`` design if given.  An error
    is the case's result, not the worker's: the campaign goes on.

    Parameters
    ----------
    case : Case
        The case, evaluated by ``case.kind.evaluate`` on its loop design
        (:meth:`DesignCache.design` of this worker's cache).
    shared : SharedDesign, optional
        The design of the case's group (:func:`design_task`); default None: the design is
        found in this worker's cache or computed here.

    Returns
    -------
    CaseResult
        The outcome, or the error (one line, :func:`describe`) and its type; the distinct
        warnings raised (at most :data:`MAX_WARNINGS`, each cut to :data:`WARNING_CHARS`
        characters); when and where it ran; and where its design came from.
    """
    started, t0, cpu0 = time.time(), time.perf_counter(), time.thread_time()
    outcome = error = error_type = None
    source, computed = "", -1
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            design, source, computed = worker_cache().design(case, shared)
            outcome = case.kind.evaluate(case, design)
        except Exception as exc:  # any failure is this case's (recorded with its message)
            error, error_type = describe(exc), type(exc).__name__
    seen: list[str] = []
    for w in caught:
        text = " ".join(str(w.message).split())[:WARNING_CHARS]
        if text not in seen and len(seen) < MAX_WARNINGS:
            seen.append(text)
    return CaseResult(case.index, outcome, error, error_type, tuple(seen), started, time.time(),
                      time.perf_counter() - t0, time.thread_time() - cpu0, _process(), source,
                      computed)
