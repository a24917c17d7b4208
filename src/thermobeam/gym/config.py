"""The options of a blade environment, validated once, as one typed record.

:func:`env_config` turns keyword options (what ``gymnasium.make(id, **options)`` passes) into an
:class:`EnvConfig`; every bad value is a :class:`~thermobeam.errors.ParameterError` that names
the option (``parameter 'control_period': must be > 0 (got -1)``).  Units are the project's:
time in 1/omega0 of the scenario's blade (t = omega0 t*), lengths in L* (the blade's length, 1 m
for both presets), the disk-torque input U_g in the general form's unit (disk torque
``J* omega0^2 U_g / 2`` N m), the root moment u1 in E I/L, energies in E I/L (J).
"""

from __future__ import annotations

import difflib
import enum
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from thermobeam._core import validation as check
from thermobeam.digital.lqg import INPUTS, SENSORS
from thermobeam.errors import ParameterError
from thermobeam.robustness.mismatch import BLADE_PARAMETERS, GENERAL_COEFFICIENTS
from thermobeam.runs.scenario import Scenario, load_config, load_preset


class PlantKind(enum.Enum):
    """The plant an environment simulates."""

    #: The paper's slender plant (rotary inertia neglected), :class:`~thermobeam.plant.semidiscrete.
    #: SemiDiscretePlant`: state S (xi, eta, u, z, X, d), input U_g, measurements xi(0), C X,
    #: u(0).
    SLENDER = "slender"
    #: The full Timoshenko blade (Kelvin–Voigt damping), :func:`thermobeam.digital.lqg.
    #: continuous_plant`: the design state zeta, inputs U_g (and u1), sensors tip, speed, root.
    TIMOSHENKO = "timoshenko"


class ObservationKind(enum.Enum):
    """What the agent observes."""

    #: The boundary measurements (slender: xi(0), C X, u(0), the paper's observer's; full:
    #: the sensors), sampled at the step's end, plus noise.
    MEASUREMENTS = "measurements"
    #: The full plant state (slender: S; full: zeta), and the previous input m when the input
    #: is delayed; exact (no noise).
    STATE = "state"


class InitialKind(enum.Enum):
    """How an episode's initial state is drawn (docs/gym.md, "Initial data")."""

    #: x0 = V c / (energy normalisation), c ~ N(0, I): a random combination of the open
    #: loop's lowest modes, scaled to the energy ``initial_energy``.
    MODES = "modes"
    #: The scenario's own initial data (slender: its ``[initial]`` section; full: the digital
    #: study's four lowest modes at 1 mm tip displacement), scaled to ``initial_energy``.
    SCENARIO = "scenario"


#: Defaults that depend on the plant: (control period, horizon, nx) per plant kind; None: the
#: scenario's (``[simulation] t_final``, ``nx``).  The slender blade's designs amplify the
#: energy about 1e7 within t = 1 and decay below the initial energy by t = 10.
PLANT_DEFAULTS = {PlantKind.SLENDER: (1e-4, None, None), PlantKind.TIMOSHENKO: (0.1, 40.0, 48)}
#: Default input limits per plant kind (U_g; U_g and u1 in E I/L).
DEFAULT_U_MAX = {PlantKind.SLENDER: 1e9, PlantKind.TIMOSHENKO: 1.0}
#: Default blow-up factors per plant kind: the slender blade's designs amplify the paper's
#: initial data about 1e5 before they decay (docs/robustness.md, "Saturation").
DEFAULT_BLOW_UP = {PlantKind.SLENDER: 1e6, PlantKind.TIMOSHENKO: 1e3}
#: Parameters a full-plant mismatch may scale (Table I of the blade, SI).
FULL_MISMATCH_PARAMETERS = ("E", "G", "rho", "k_shear", "J")


@dataclass(frozen=True)
class RewardWeights:
    """The weights of the reward ``r_k = -h (energy * E(t_{k+1}) + effort * |u_k|^2)``.

    Parameters
    ----------
    energy : float
        Weight of the mechanical energy E [E I/L] at the end of the step, >= 0.
    effort : float
        Weight of the squared held input |u_k|^2 (U_g^2, plus u1^2 in (E I/L)^2), >= 0.
    """

    energy: float
    effort: float


@dataclass(frozen=True)
class EnvConfig:
    """An environment's configuration (validated; module docstring for the units).

    Parameters
    ----------
    scenario : Scenario
        The scenario (preset or config file), its ``[simulation] nx`` set to ``nx``.
    plant : PlantKind
        Slender or full Timoshenko plant.
    nx : int
        Grid intervals (Chebyshev for the full plant).
    control_period : float
        h > 0, the environment's step: the action is held (zero-order hold) for h.
    input_delay : float
        delta_u in [0, h]: the plant receives the action delta_u late.
    measurement_delay : float
        delta_y in [0, h]: the measurement returned after a step was taken delta_y before
        its end.
    horizon_steps : int
        Steps per episode (truncation).
    observation : ObservationKind
        Measurements or full state.
    inputs : str
        Full plant: one of :data:`thermobeam.digital.lqg.INPUTS`; slender: ``"disk-torque"``.
    sensors : tuple of str
        Full plant: a subset of :data:`thermobeam.digital.lqg.SENSORS`; slender: ``("xi0",
        "CX", "u0")``.
    noise_std : tuple of float
        Standard deviation of the Gaussian noise on each measurement (its unit), >= 0.
    u_max : tuple of float
        Saturation |u_i| <= u_max_i of each input (the action Box's bounds).
    reward : RewardWeights
        The reward's weights.
    initial : InitialKind
        The initial-data distribution.
    initial_modes : int
        Columns of the modal basis of :attr:`InitialKind.MODES`.
    initial_energy : float or None
        Energy of every initial state [E I/L]; None: that of the scenario's initial data.
    mismatch : dict of str to float
        Parameter -> relative half-width w: each mismatched plant scales the parameter by
        1 + delta, delta ~ U(-w, w) (docs/gym.md, "Domain randomisation").
    mismatch_samples : int
        How many mismatched plants are precomputed; one is drawn per episode.
    mismatch_seed : int
        Seed of the draw of the mismatched plants (fixed per configuration).
    blow_up : float
        Termination factor > 1: an episode ends (terminated) when the energy exceeds
        ``blow_up^2`` times the initial energy, a measurement exceeds its bound (``blow_up``
        times its scale) or the state is not finite.
    """

    scenario: Scenario
    plant: PlantKind
    nx: int
    control_period: float
    input_delay: float
    measurement_delay: float
    horizon_steps: int
    observation: ObservationKind
    inputs: str
    sensors: tuple[str, ...]
    noise_std: tuple[float, ...]
    u_max: tuple[float, ...]
    reward: RewardWeights
    initial: InitialKind
    initial_modes: int
    initial_energy: float | None
    mismatch: dict[str, float] = field(default_factory=dict)
    mismatch_samples: int = 4
    mismatch_seed: int = 0
    blow_up: float = 1e3
    effort_weight_given: bool = False
    energy_weight_given: bool = False

    @property
    def horizon(self) -> float:
        """The episode's length in time units (``horizon_steps * control_period``)."""
        return self.horizon_steps * self.control_period

    @property
    def n_inputs(self) -> int:
        return len(self.u_max)

    @property
    def n_measurements(self) -> int:
        return len(self.sensors)


#: The slender plant's measurement names (thermobeam.design.observer.measurement_map).
SLENDER_SENSORS = ("xi0", "CX", "u0")

#: Every option :func:`env_config` accepts (gymnasium.make keyword arguments).
OPTIONS = ("scenario", "model", "nx", "control_period", "input_delay", "measurement_delay",
           "horizon", "observation", "inputs", "sensors", "noise_std", "u_max",
           "energy_weight", "effort_weight", "initial", "initial_modes", "initial_energy",
           "mismatch", "mismatch_samples", "mismatch_seed", "blow_up")


def _scenario(value: Any) -> Scenario:
    if isinstance(value, Scenario):
        return value
    if isinstance(value, Path) or (isinstance(value, str) and value.endswith(".toml")):
        return load_config(value)
    if isinstance(value, str):
        return load_preset(value)
    raise ParameterError("scenario", "must be a preset name, a TOML config file or a Scenario",
                         value)


def _enum(key: str, value: Any, cls: type[enum.Enum]) -> Any:
    if isinstance(value, cls):
        return value
    allowed = [m.value for m in cls]
    return cls(check.one_of(key, value, allowed))


def _per_channel(key: str, value: Any, count: int, *, positive: bool) -> tuple[float, ...]:
    if np.ndim(value) == 0:
        v = check.real(key, value, positive=positive, nonnegative=not positive)
        return (v,) * count
    arr = check.real_array(key, value)
    if arr.shape != (count,):
        raise ParameterError(key, f"must be one number or {count} (one per channel)", value)
    return tuple(check.real(key, float(a), positive=positive, nonnegative=not positive)
                 for a in arr)


def env_config(**options: Any) -> EnvConfig:
    """Validate the options of a blade environment (:data:`OPTIONS`) into an :class:`EnvConfig`.

    Parameters
    ----------
    **options
        ``scenario`` (preset name, ``.toml`` config file or Scenario; default ``"paper"``),
        ``model`` (``"slender"`` or ``"timoshenko"``; default the scenario's ``[model] kind``),
        ``nx`` (default: the scenario's for the slender plant, 48 for the full one),
        ``control_period`` (h > 0; default 1e-4 slender, 0.1 full), ``input_delay`` and
        ``measurement_delay`` (in [0, h], default 0), ``horizon`` (episode length in time
        units; default the scenario's ``t_final`` slender (10 for ``paper``), 40 full; rounded
        to whole steps), ``observation``
        (``"measurements"`` or ``"state"``), ``inputs`` and ``sensors`` (full plant: as
        :func:`thermobeam.digital.lqg.continuous_plant`; default ``"disk-torque+root-moment"`` and
        all three sensors), ``noise_std`` (one number or one per measurement, >= 0; default
        0), ``u_max`` (one or one per input, > 0; default 1e9 slender, 1 full),
        ``energy_weight`` and ``effort_weight`` (>= 0; default 1 / E0 and 5e-3 / E0 with E0
        the initial energy), ``initial`` (``"modes"`` or ``"scenario"``), ``initial_modes``
        (>= 1, default 8), ``initial_energy`` (> 0 [E I/L]; default that of the scenario's
        initial data), ``mismatch`` (mapping parameter -> relative half-width in [0, 0.5]),
        ``mismatch_samples`` (>= 1, default 4), ``mismatch_seed`` (>= 0), ``blow_up`` (> 1,
        default 1e6 slender, 1e3 full).

    Returns
    -------
    EnvConfig

    Raises
    ------
    ParameterError
        naming the option at fault (an unknown option names the closest valid one).
    """
    unknown = [k for k in options if k not in OPTIONS]
    if unknown:

        close = difflib.get_close_matches(unknown[0], OPTIONS, n=1)
        hint = f"; did you mean '{close[0]}'?" if close else f"; valid: {', '.join(OPTIONS)}"
        raise ParameterError(unknown[0], f"is not an option of the blade environment{hint}")
    scenario = _scenario(options.get("scenario", "paper"))
    kind = options.get("model")
    plant = _enum("model", scenario.model.kind if kind is None else kind, PlantKind)
    if plant is PlantKind.TIMOSHENKO and scenario.blade is None:
        raise ParameterError("model", "the full Timoshenko plant needs a blade scenario", kind)
    if plant is PlantKind.TIMOSHENKO and scenario.model.kind != "timoshenko":
        scenario = scenario.with_overrides({"model": {"kind": "timoshenko"}})
    if plant is PlantKind.SLENDER and scenario.model.kind != "slender":
        scenario = scenario.with_overrides({"model": {"kind": "slender"}})
    h0, horizon0, nx0 = PLANT_DEFAULTS[plant]
    nx = options.get("nx")
    nx = (scenario.simulation.nx if nx0 is None else nx0) if nx is None else nx
    nx = check.integer("nx", nx, minimum=8)
    if plant is PlantKind.SLENDER and nx != scenario.simulation.nx:
        scenario = scenario.with_overrides({"simulation": {"nx": nx}})
    h = check.real("control_period", options.get("control_period", h0), positive=True)
    du = check.real("input_delay", options.get("input_delay", 0.0), nonnegative=True)
    dy = check.real("measurement_delay", options.get("measurement_delay", 0.0),
                    nonnegative=True)
    for key, v in (("input_delay", du), ("measurement_delay", dy)):
        if v > h * (1 + 1e-12):
            raise ParameterError(key, f"must be <= control_period = {h:.6g} (a longer delay "
                                 "needs more memory states than the sampled model carries)", v)
    du, dy = min(du, h), min(dy, h)
    horizon0 = scenario.simulation.t_final if horizon0 is None else horizon0
    horizon = check.real("horizon", options.get("horizon", horizon0), positive=True)
    steps = round(horizon / h)
    if steps < 1 or steps > 10**8:
        raise ParameterError("horizon", f"must be between one step ({h:.3g}) and 1e8 steps",
                             horizon)
    observation = _enum("observation", options.get("observation", "measurements"),
                        ObservationKind)
    if plant is PlantKind.SLENDER:
        inputs = check.one_of("inputs", options.get("inputs", "disk-torque"), ("disk-torque",))
        sensors = options.get("sensors", SLENDER_SENSORS)
        if tuple(sensors) != SLENDER_SENSORS:
            raise ParameterError("sensors", "the slender plant measures xi(0), C X, u(0) "
                                 "(the paper's observer's): leave it out", sensors)
        sensors = SLENDER_SENSORS
        if scenario.system.n != 1 and plant is PlantKind.SLENDER:
            sensors = tuple(["xi0", *[f"CX{i}" for i in range(scenario.system.C.shape[0])],
                             "u0"])
    else:
        inputs = check.one_of("inputs", options.get("inputs", "disk-torque+root-moment"),
                              INPUTS)
        sensors = options.get("sensors", SENSORS)
        if isinstance(sensors, str) or not isinstance(sensors, (list, tuple)) or not sensors \
                or len(set(sensors)) != len(sensors) or any(s not in SENSORS for s in sensors):
            raise ParameterError("sensors", f"must be a non-empty subset of {list(SENSORS)} "
                                 "without repetition", sensors)
        sensors = tuple(s for s in SENSORS if s in sensors)
        if inputs != "disk-torque" and scenario.model.root == "clamped":
            raise ParameterError("inputs", "a clamped root takes no root moment", inputs)
    n_u = 1 if inputs == "disk-torque" else 2
    noise = _per_channel("noise_std", options.get("noise_std", 0.0), len(sensors),
                         positive=False)
    u_max = _per_channel("u_max", options.get("u_max", DEFAULT_U_MAX[plant]), n_u,
                         positive=True)
    ew, uw = options.get("energy_weight"), options.get("effort_weight")
    energy_w = 0.0 if ew is None else check.real("energy_weight", ew, nonnegative=True)
    effort_w = 0.0 if uw is None else check.real("effort_weight", uw, nonnegative=True)
    initial = _enum("initial", options.get("initial", "modes"), InitialKind)
    modes = check.integer("initial_modes", options.get("initial_modes", 8), minimum=1)
    e0 = options.get("initial_energy")
    e0 = None if e0 is None else check.real("initial_energy", e0, positive=True)
    mismatch = options.get("mismatch") or {}
    if not isinstance(mismatch, Mapping):
        raise ParameterError("mismatch", "must be a mapping parameter -> relative half-width",
                             mismatch)
    allowed = (FULL_MISMATCH_PARAMETERS if plant is PlantKind.TIMOSHENKO
               else BLADE_PARAMETERS if scenario.blade is not None else GENERAL_COEFFICIENTS)
    mm = {}
    for name, w in mismatch.items():
        if name not in allowed:
            raise ParameterError(f"mismatch.{name}", "is not a parameter this plant can "
                                 f"perturb; choose from {', '.join(allowed)}")
        w = check.real(f"mismatch.{name}", w, nonnegative=True)
        if w > 0.5:
            raise ParameterError(f"mismatch.{name}", "must be <= 0.5 (a relative half-width)",
                                 w)
        mm[str(name)] = w
    samples = check.integer("mismatch_samples", options.get("mismatch_samples", 4), minimum=1)
    seed = check.integer("mismatch_seed", options.get("mismatch_seed", 0), minimum=0)
    blow_up = check.real("blow_up", options.get("blow_up", DEFAULT_BLOW_UP[plant]),
                         positive=True)
    if not blow_up > 1.0:
        raise ParameterError("blow_up", "must be > 1 (a growth factor)", blow_up)
    return EnvConfig(scenario, plant, nx, h, du, dy, steps, observation, inputs, sensors,
                     noise, u_max, RewardWeights(energy_w, effort_w), initial, modes, e0, mm,
                     samples, seed, blow_up, effort_weight_given=uw is not None,
                     energy_weight_given=ew is not None)


__all__ = [
    "DEFAULT_BLOW_UP",
    "DEFAULT_U_MAX",
    "FULL_MISMATCH_PARAMETERS",
    "OPTIONS",
    "PLANT_DEFAULTS",
    "SLENDER_SENSORS",
    "EnvConfig",
    "InitialKind",
    "ObservationKind",
    "PlantKind",
    "RewardWeights",
    "env_config",
]
