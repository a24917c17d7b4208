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

Initial profiles may be given as expressions in ``x`` (the whitelist grammar of
:mod:`thermobeam.expressions`: numbers, ``x``, arithmetic, comparisons, conditionals and a named
set of numpy functions; nothing is executed), e.g. ``xi0 = "2*sin(2*pi*x)"``, or, from Python,
as callables.  For the blade, ``xi0`` and ``eta0`` are in the beam's Riemann variables (eta,
not eta_g = eta/r0).

Every value is checked when the scenario is built, before any work, and an error names the key
as the user wrote it: ``[initial] X0``, ``[design] observer_nx``, ``[blade] E``.
"""

from __future__ import annotations

import difflib
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from . import validation as check
from .blade import Blade, BladeParameters, BladeScenario, OpenChoices
from .errors import ConfigError, ParameterError
from .expressions import compile_expression
from .grid import GridKind
from .simulate import METHODS
from .system import MixedSystem

#: Points on which a profile is evaluated when the scenario is built, so that an expression
#: that fails (log(x) at 0, a wrong shape) is reported before any work.
_PROBE_X = np.linspace(0.0, 1.0, 65)


def profile(name: str, spec: Any) -> Callable[[np.ndarray], np.ndarray]:
    """A vectorised real function of x from a number, a whitelisted expression string
    (:func:`thermobeam.expressions.compile_expression`) or a callable."""
    if callable(spec):
        return _CheckedProfile(name, spec)
    if isinstance(spec, str):
        return compile_expression(spec, name)
    value = check.real(name, spec)
    return lambda x: np.full(np.shape(x), value)


class _CheckedProfile:
    """A user callable of x whose values are checked: real, finite, of the shape of x."""

    def __init__(self, name: str, f: Callable):
        self.name, self._f = name, f

    def __call__(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        try:
            v = np.asarray(self._f(x))
        except ParameterError:
            raise
        except Exception as exc:  # the user's function failed: say which one
            raise ParameterError(self.name, f"the function raised {type(exc).__name__}: "
                                 f"{exc}") from exc
        if v.dtype.kind not in "iufb" or v.dtype.kind == "b":
            raise ParameterError(self.name, f"must return real numbers, returned dtype {v.dtype}")
        try:
            v = np.broadcast_to(v, x.shape).astype(float)
        except ValueError:
            raise ParameterError(self.name, f"must return an array of the shape of x {x.shape}, "
                                 f"returned {v.shape}") from None
        if not np.all(np.isfinite(v)):
            raise ParameterError(self.name, "must be finite on [0, 1]")
        return v


def _check_profile(key: str, spec: Any, *, keywords: tuple[str, ...] = ()) -> None:
    """A profile spec is a keyword of ``keywords``, a number, an expression or a callable that
    evaluates to finite reals on [0, 1]."""
    if isinstance(spec, str) and spec in keywords:
        return
    if not (callable(spec) or isinstance(spec, str)):
        check.real(key, spec)
        return
    profile(key, spec)(_PROBE_X)


def _check_vector(key: str, spec: Any, size: int | None, *, keywords: tuple[str, ...] = ()) -> None:
    if isinstance(spec, str) and spec in keywords:
        return
    if isinstance(spec, str):
        hint = f" or one of {list(keywords)}" if keywords else ""
        raise ParameterError(key, f"must be a list of numbers{hint}", spec)
    v = check.real_array(key, spec)
    if v.ndim > 1:
        raise ParameterError(key, "must be a list of numbers (a vector)", spec)
    if size is not None and v.size != size:
        raise ParameterError(key, f"must have {size} entries, has {v.size}", spec)


@dataclass(frozen=True)
class InitialData:
    """Initial data of plant and observer (Sec. VI).

    ``u0 = "compatible"`` is the linear profile (q d(0) + p2 X(0)) (1 - x), which satisfies both
    heat boundary conditions (the paper gives no u(x, 0); docs/theory/blade_model.md §6).
    ``d0 = "S0"`` means [S0, S0].  The observer's initial data are the plant's plus the
    ``*_hat_offset`` values (Sec. VI: d_hat(0) = d(0) + [S0, S0], X_hat(0) = X(0) + 1,
    xi_hat = xi + sin(2 pi x), ...).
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

    def __post_init__(self) -> None:
        for name in ("z0", "z_hat_offset"):
            check.real(f"[initial] {name}", getattr(self, name))
        for name in ("X0", "X_hat_offset"):
            _check_vector(f"[initial] {name}", getattr(self, name), None)
        for name in ("d0", "d_hat_offset"):
            _check_vector(f"[initial] {name}", getattr(self, name), None, keywords=("S0",))
        for name in ("xi0", "eta0", "xi_hat_offset", "eta_hat_offset", "u_hat_offset"):
            _check_profile(f"[initial] {name}", getattr(self, name))
        _check_profile("[initial] u0", self.u0, keywords=("compatible",))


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

    def __post_init__(self) -> None:
        check.real("[design] c1bar", self.c1bar, positive=True)
        if self.K is not None:
            check.real_array("[design] K", self.K)
        for name in ("K_poles", "L_x_poles", "L_d_poles"):
            value = getattr(self, name)
            if isinstance(value, (str, bytes)) or not np.iterable(value):
                raise ParameterError(f"[design] {name}", "must be a list of poles", value)
            p = check.poles(f"[design] {name}", value, len(value))
            # eig(A + B K) (target (gstx)), eig(A - L_x C), eig(A_d - L_d q): the design's
            # exponential stability needs each in the open left half plane.
            if np.any(np.real(p) >= 0):
                raise ParameterError(f"[design] {name}", "must have negative real parts (the "
                                     "design places these eigenvalues of a loop that must "
                                     "decay)", value)
        # The kernel grid needs 4 p + 4 = 24 intervals (order-5 stencils); its cost grows like
        # nx^3 (1 s at 96 on one core), so 1024 is already hours.
        check.integer("[design] kernel_nx", self.kernel_nx, minimum=24, maximum=1024)
        check.one_of("[design] kernel_method", self.kernel_method, ("grid", "power-series"))
        check.one_of("[design] law_route", self.law_route, ("pde", "exact-boundary"))
        check.real("[design] L_z_margin", self.L_z_margin, positive=True)  # (eq:Lz): L_z > c0
        # The observer kernels are solved densely: (2 (nx+1)^2)^2 doubles, 190 MB at 48.
        check.integer("[design] observer_nx", self.observer_nx, minimum=4, maximum=48)


@dataclass(frozen=True)
class SimulationSettings:
    """Discretisation and output cadence (the full internal history is not kept)."""

    discretisation: str = "chebyshev"
    nx: int = 160
    t_final: float = 10.0
    dt_out: float = 0.01
    method: str = "radau"

    def __post_init__(self) -> None:
        check.one_of("[simulation] discretisation", self.discretisation,
                     [k.value for k in GridKind])
        # The grids' own ranges (thermobeam.grid.make_grid).
        top = 400 if self.discretisation == GridKind.CHEBYSHEV.value else 20000
        check.integer("[simulation] nx", self.nx, minimum=4, maximum=top)
        t_final = check.real("[simulation] t_final", self.t_final, positive=True)
        dt_out = check.real("[simulation] dt_out", self.dt_out, positive=True)
        k = t_final / dt_out
        if k > 10_000_000:
            raise ParameterError("[simulation] dt_out", f"gives {k:.3g} output times for "
                                 f"t_final = {t_final:g} (at most 1e7)", self.dt_out)
        if k < 1 - 1e-9 or abs(k - round(k)) > 1e-9 * max(1.0, k):
            raise ParameterError("[simulation] dt_out", f"must divide t_final = {t_final:g} "
                                 "into whole steps", self.dt_out)
        check.one_of("[simulation] method", self.method, METHODS)


@dataclass(frozen=True)
class Scenario:
    """A complete, reproducible run description."""

    name: str
    blade: Blade | None = None
    general: MixedSystem | None = None
    initial: InitialData = field(default_factory=InitialData)
    design: DesignParameters = field(default_factory=DesignParameters)
    simulation: SimulationSettings = field(default_factory=SimulationSettings)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise ParameterError("name", "must be a string", self.name)
        if (self.blade is None) == (self.general is None):
            raise ParameterError("scenario", "needs exactly one of a blade and a general system")
        sy = self.system
        n, m = sy.n, sy.m
        ini, d = self.initial, self.design
        # Sizes that depend on the system: each names the key the user wrote.
        for name, size, keywords in (("X0", n, ()), ("X_hat_offset", n, ()),
                                     ("d0", m, ("S0",)), ("d_hat_offset", m, ("S0",))):
            _check_vector(f"[initial] {name}", getattr(ini, name), size, keywords=keywords)
        if d.K is not None:
            check.real_array("[design] K", d.K, (1, n))
        for name, size in (("K_poles", n), ("L_x_poles", n), ("L_d_poles", m)):
            check.poles(f"[design] {name}", getattr(d, name), size)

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
        d0 = _vector_or_S0("[initial] d0", ini.d0, sy.m, S0)
        X0 = np.asarray(ini.X0, dtype=float).ravel()
        if X0.size != sy.n:
            raise ParameterError("[initial] X0", f"must have n = {sy.n} entries", ini.X0)
        xi = profile("[initial] xi0", ini.xi0)
        eta = profile("[initial] eta0", ini.eta0)
        scale = self.eta_scale
        if isinstance(ini.u0, str) and ini.u0 == "compatible":
            u_left = float(sy.q[0] @ d0 + sy.p2[0] @ X0)
            u = lambda x: u_left * (1.0 - np.asarray(x, dtype=float))  # noqa: E731
        else:
            u = profile("[initial] u0", ini.u0)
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
    except IsADirectoryError:
        raise ConfigError(f"config file '{path}' is a directory, not a TOML file") from None
    except PermissionError:
        raise ConfigError(f"config file '{path}' is not readable (permission denied)") from None
    except UnicodeDecodeError:
        raise ConfigError(f"config file '{path}' is not text (binary or not UTF-8)") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config file '{path}' is not valid TOML: {exc}") from None
    except OSError as exc:
        raise ConfigError(f"config file '{path}' cannot be read: {exc.strerror or exc}") from None
    preset = data.pop("preset", "paper")
    name = data.pop("name", None)
    if not isinstance(preset, str):
        raise ConfigError(f"{path}: 'preset' must be a string (the name of a preset), "
                          f"got {type(preset).__name__}")
    if name is not None and not isinstance(name, str):
        raise ConfigError(f"{path}: 'name' must be a string, got {type(name).__name__}")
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
