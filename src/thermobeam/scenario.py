"""Scenarios: a model, its initial data, design parameters and simulation settings.

``load_preset("paper")`` is the application of Sec. VI: Table I, the printed constants, the open
choices of :class:`~thermobeam.blade.OpenChoices` at their recommended defaults, the printed
initial data, and the design parameters (c1bar = 10 printed; the others, which the paper does
not give, documented in ``docs/choices.md``).  ``load_config(path)`` reads the same from a TOML
file, either a full description or a preset plus overrides::

    preset = "paper"
    [scenario]      # Sec. VI constants (k1, k2, Q1, Q2, kappa, q, Ad, c, omega_d)
    k1 = 0.5
    [simulation]
    nx = 64

Sections: ``blade`` (Table I, SI), ``scenario``, ``choices``, ``initial``, ``design``,
``simulation``.  An unknown section or key is an error that names it (with the closest valid
name), never silently ignored.

Initial profiles may be given as expressions in ``x`` (numpy functions ``sin cos exp sqrt
sinh cosh tanh pi``), e.g. ``xi0 = "2*sin(2*pi*x)"``, or as Python callables.  For the blade,
``xi0`` and ``eta0`` are in the beam's Riemann variables (eta, not eta_g = eta/r0).
"""

from __future__ import annotations

import difflib
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .blade import Blade, BladeParameters, BladeScenario, OpenChoices
from .errors import ConfigError, ParameterError
from .grid import GridKind
from .system import MixedSystem

_EXPR_NAMESPACE = {
    name: getattr(np, name) for name in ("sin", "cos", "exp", "sqrt", "sinh", "cosh", "tanh", "log")
}
_EXPR_NAMESPACE["pi"] = np.pi


def profile(name: str, spec: Any) -> Callable[[np.ndarray], np.ndarray]:
    """A vectorised function of x from a number, an expression string or a callable."""
    if callable(spec):
        return spec
    if isinstance(spec, (int, float)) and not isinstance(spec, bool):
        value = float(spec)
        return lambda x: np.full(np.shape(x), value)
    if isinstance(spec, str):
        try:
            code = compile(spec, f"<{name}>", "eval")
        except SyntaxError as exc:
            raise ParameterError(name, f"is not a valid expression in x: {exc.msg}", spec) from None
        unknown = set(code.co_names) - set(_EXPR_NAMESPACE) - {"x"}
        if unknown:
            raise ParameterError(name, f"uses unknown names {sorted(unknown)}; allowed: x, "
                                 f"{', '.join(sorted(_EXPR_NAMESPACE))}", spec)

        def f(x, _code=code):
            return np.broadcast_to(eval(_code, {"__builtins__": {}}, {**_EXPR_NAMESPACE, "x": x}),
                                   np.shape(x)).astype(float)

        f(np.linspace(0, 1, 5))
        return f
    raise ParameterError(name, "must be a number, an expression in x, or a callable", spec)


@dataclass(frozen=True)
class InitialData:
    """Initial data of plant and observer (Sec. VI).

    ``u0 = "compatible"`` is the linear profile (q d(0) + p2 X(0)) (1 - x), which satisfies both
    heat boundary conditions (the paper gives no u(x, 0); model-audit O9).  ``d0 = "S0"`` means
    [S0, S0].  The observer's initial data are the plant's plus the ``*_hat_offset`` values
    (Sec. VI: d_hat(0) = d(0) + [S0, S0], X_hat(0) = X(0) + 1, xi_hat = xi + sin(2 pi x), ...).
    """

    z0: float = 1.0
    X0: tuple = (2.0,)
    xi0: Any = "2*sin(2*pi*x)"
    eta0: Any = "2*sin(2*pi*x)"
    u0: Any = "compatible"
    d0: Any = "S0"
    z_hat_offset: float = 0.0
    X_hat_offset: tuple = (1.0,)
    xi_hat_offset: Any = "sin(2*pi*x)"
    eta_hat_offset: Any = "sin(2*pi*x)"
    u_hat_offset: Any = 0.0
    d_hat_offset: Any = "S0"


@dataclass(frozen=True)
class DesignParameters:
    """Design parameters of Sec. III–IV.  Only ``c1bar = 10`` is printed in the paper.

    ``K_poles``: desired eig(A + B K) (pole placement; K may be given directly as ``K``);
    ``kernel_nx``, ``kernel_method``: the controller-kernel solver; ``law_route``: 'pde' or
    'exact-boundary' (thermobeam.control).  The blade's defaults (K at -1, c1bar = 10, kernel
    nx = 96, Chebyshev nx = 160) are the design that meets the closed-loop requirement
    (docs/control.md);
    ``L_x_poles``: eig(A - L_x C); ``L_d_poles``: eig(A_d - L_d q); ``L_z_margin``: L_z = c0 +
    margin (eq:Lz needs L_z > c0).  Conventions: U enters (gsz) with +, gamma(0) = -K.
    """

    c1bar: float = 10.0
    K: Any = None
    K_poles: tuple = (-1.0,)
    kernel_nx: int = 96
    kernel_method: str = "grid"
    law_route: str = "pde"
    L_x_poles: tuple = (-5.0,)
    L_d_poles: tuple = (-2.0, -3.0)
    L_z_margin: float = 5.0
    observer_nx: int = 24


@dataclass(frozen=True)
class SimulationSettings:
    """Discretisation and output cadence (the full internal history is not kept)."""

    discretisation: str = "chebyshev"
    nx: int = 160
    t_final: float = 10.0
    dt_out: float = 0.01
    method: str = "radau"

    def __post_init__(self) -> None:
        try:
            GridKind(self.discretisation)
        except ValueError:
            raise ParameterError("discretisation", f"must be one of {[k.value for k in GridKind]}",
                                 self.discretisation) from None


@dataclass(frozen=True)
class Scenario:
    """A complete, reproducible run description."""

    name: str
    blade: Blade | None = None
    general: MixedSystem | None = None
    initial: InitialData = field(default_factory=InitialData)
    design: DesignParameters = field(default_factory=DesignParameters)
    simulation: SimulationSettings = field(default_factory=SimulationSettings)

    @property
    def system(self) -> MixedSystem:
        """The general-form system (gsz)–(gxd) of this scenario."""
        if self.blade is not None:
            return self.blade.mixed_system()
        if self.general is None:
            raise ParameterError("scenario", "has neither a blade nor a general system")
        return self.general

    @property
    def eta_scale(self) -> float:
        """eta = eta_scale * eta_g (r0 for the blade, 1 for a general system)."""
        return self.blade.r0 if self.blade is not None else 1.0

    def initial_values(self) -> dict[str, Any]:
        """General-form initial data: callables xi0, eta0 (= eta_g), u0 and vectors z0, X0, d0."""
        sy = self.system
        ini = self.initial
        S0 = self.blade.params.S0 if self.blade is not None else 1.0
        d0 = _vector_or_S0("initial.d0", ini.d0, sy.m, S0)
        X0 = np.asarray(ini.X0, dtype=float).ravel()
        if X0.size != sy.n:
            raise ParameterError("initial.X0", f"must have n = {sy.n} entries", ini.X0)
        xi = profile("initial.xi0", ini.xi0)
        eta = profile("initial.eta0", ini.eta0)
        scale = self.eta_scale
        if isinstance(ini.u0, str) and ini.u0 == "compatible":
            u_left = float(sy.q[0] @ d0 + sy.p2[0] @ X0)
            u = lambda x: u_left * (1.0 - np.asarray(x, dtype=float))  # noqa: E731
        else:
            u = profile("initial.u0", ini.u0)
        return {"xi0": xi, "eta0": lambda x: eta(x) / scale, "u0": u,
                "z0": float(ini.z0), "X0": X0, "d0": d0}

    def with_overrides(self, overrides: dict[str, dict[str, Any]]) -> "Scenario":
        """Apply ``{section: {key: value}}`` overrides; unknown names raise ConfigError."""
        return _apply(self, overrides, source="overrides")


def _vector_or_S0(name: str, spec: Any, m: int, S0: float) -> np.ndarray:
    if isinstance(spec, str):
        if spec != "S0":
            raise ParameterError(name, "must be a vector or the string 'S0'", spec)
        return np.full(m, S0)
    v = np.asarray(spec, dtype=float).ravel()
    if v.size != m:
        raise ParameterError(name, f"must have m = {m} entries", spec)
    return v


def paper_scenario() -> Scenario:
    """Sec. VI: the paper's blade, initial data and c1bar = 10, recommended open choices."""
    return Scenario(name="paper", blade=Blade())


PRESETS: dict[str, Callable[[], Scenario]] = {"paper": paper_scenario}


def load_preset(name: str, **overrides: dict[str, Any]) -> Scenario:
    """A preset scenario by name, with optional section overrides, e.g.
    ``load_preset("paper", simulation={"nx": 64}, scenario={"k1": 0.5})``."""
    if name not in PRESETS:
        hint = difflib.get_close_matches(name, PRESETS, n=1)
        raise ConfigError(f"unknown preset '{name}'" + (f" (did you mean '{hint[0]}'?)" if hint else "")
                          + f"; available: {sorted(PRESETS)}")
    scenario = PRESETS[name]()
    return _apply(scenario, overrides, source="load_preset") if overrides else scenario


_SECTIONS = {
    "blade": BladeParameters, "scenario": BladeScenario, "choices": OpenChoices,
    "initial": InitialData, "design": DesignParameters, "simulation": SimulationSettings,
}


def _apply(scenario: Scenario, overrides: dict[str, Any], source: str) -> Scenario:
    groups: dict[str, dict[str, Any]] = {}
    for section, values in overrides.items():
        if section not in _SECTIONS:
            hint = difflib.get_close_matches(section, _SECTIONS, n=1)
            raise ConfigError(f"{source}: unknown section [{section}]"
                              + (f" (did you mean [{hint[0]}]?)" if hint else "")
                              + f"; valid sections: {sorted(_SECTIONS)}")
        if not isinstance(values, dict):
            raise ConfigError(f"{source}: section [{section}] must be a table of key = value")
        valid = [f.name for f in fields(_SECTIONS[section])]
        for key in values:
            if key not in valid:
                hint = difflib.get_close_matches(key, valid, n=3, cutoff=0.5)
                raise ConfigError(f"{source}: unknown key '{key}' in [{section}]"
                                  + (" (did you mean " + " or ".join(f"'{h}'" for h in hint)
                                     + "?)" if hint else "")
                                  + f"; valid keys: {valid}")
        groups[section] = {k: _freeze(v) for k, v in values.items()}
    blade_groups = {k: groups.pop(k) for k in ("blade", "scenario", "choices") if k in groups}
    blade = scenario.blade
    if blade_groups:
        if blade is None:
            raise ConfigError(f"{source}: sections {sorted(blade_groups)} need a blade scenario")
        try:
            blade = Blade(replace(blade.params, **blade_groups.get("blade", {})),
                          replace(blade.scenario, **blade_groups.get("scenario", {})),
                          replace(blade.choices, **blade_groups.get("choices", {})))
        except TypeError as exc:
            raise ConfigError(f"{source}: {exc}") from None
    try:
        return replace(
            scenario,
            blade=blade,
            initial=replace(scenario.initial, **groups.get("initial", {})),
            design=replace(scenario.design, **groups.get("design", {})),
            simulation=replace(scenario.simulation, **groups.get("simulation", {})),
        )
    except TypeError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def _freeze(v: Any) -> Any:
    """TOML arrays -> tuples (scenario dataclasses are frozen and hashable)."""
    if isinstance(v, list):
        return tuple(_freeze(e) for e in v)
    return v


def load_config(path: str | Path) -> Scenario:
    """Read a scenario from a TOML file (``preset = "..."`` plus sections, see module doc)."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"config file '{path}' does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config file '{path}' is not valid TOML: {exc}") from None
    preset = data.pop("preset", "paper")
    name = data.pop("name", None)
    for key, value in data.items():
        if not isinstance(value, dict):
            hint = difflib.get_close_matches(key, ["preset", "name", *_SECTIONS], n=1)
            raise ConfigError(f"{path}: unknown top-level key '{key}'"
                              + (f" (did you mean '{hint[0]}'?)" if hint else "")
                              + "; top-level keys are 'preset', 'name' and the sections "
                              f"{sorted(_SECTIONS)}")
    scenario = load_preset(preset)
    scenario = _apply(scenario, data, source=str(path))
    return replace(scenario, name=name) if name else scenario
