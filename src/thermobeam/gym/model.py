"""The sampled plant an environment steps: one precomputed matrix per plant, one product per step.

**The exact step.**  The continuous plant ``x' = A x + B u`` (slender: the semi-discrete
plant of :class:`~thermobeam.plant.semidiscrete.SemiDiscretePlant` on the scenario's grid; full: the
Kelvin–Voigt blade of :func:`thermobeam.digital.lqg.continuous_plant` on its design state zeta)
is sampled at the control period h with a zero-order hold, an input delay delta_u and a
measurement delay delta_y by :func:`thermobeam.digital.lqg.sampled_matrices` (the modified
z-transform, exponentials of the balanced matrices)::

    x_{k+1} = Phi x_k + Gamma1 m_k + Gamma0 u_k,   m_{k+1} = u_k      (m_k = u_{k-1})
    y_{k+1} = Cx x_k + Cm m_k + D u_k   (the sample taken delta_y before t_{k+1})

(``m`` is carried only when delta_u > 0; without delay Gamma1 = 0).  The rows of x_{k+1},
y_{k+1}, the read-outs (tip displacement X and disk speed z at t_{k+1}) and an energy factor
``r_{k+1} = R x_{k+1}`` (``R^T R = Q``, the energy ``E = x^T Q x`` [E I/L], R of the
the weighted field maps of the energy's integrand, so ``E = |r|^2``) are stacked into one matrix
:attr:`PlantSample.step`, applied to ``v_k = (x_k, m_k, u_k)``: one step is one
matrix-vector product (one matrix-matrix product for a batch of environments).

**The energy** Q: slender blade, ``E_model = S^T M S`` of :class:`thermobeam.plant.physics.
Reconstruction` (transverse kinetic, bending, shear and disk energy); a general system
(no blade), half the state-space norm ``S^T diag(w) S / 2`` (:func:`thermobeam.robustness.baselines.
energy_weights`); full blade, ``x^T Q_E x / 2`` of :class:`thermobeam.digital.lqg.ContinuousPlant`
(rotary kinetic energy included).  Units E I/L (multiply by :attr:`Units.energy_J` for J).

**Mismatch** (domain randomisation): a set of ``mismatch_samples`` plants, each with every
parameter of ``mismatch`` scaled by ``1 + delta``, ``delta ~ U(-w, w)`` (independent, drawn
once from ``mismatch_seed``), each sampled once when the environment is built; an episode
draws one of them uniformly.  Slender: :func:`thermobeam.robustness.mismatch.blade_plant` (the
blade's time and input units converted to the nominal's; the nominal energy and measurement rows);
full: :func:`thermobeam.digital.lqg.plant_in_units_of` (the period and delays converted to the
changed blade's time, inputs and measurements to the nominal's units, its own energy in the nominal
E I/L).  Without ``mismatch`` the one plant is the nominal one.

**Initial data** (:class:`~thermobeam.gym.config.InitialKind`).  ``modes``: ``x0 = V c``,
``c ~ N(0, I_K)``, scaled so that ``E(x0) = E0``; ``V``'s columns are the real and imaginary
parts of the open-loop eigenvectors of smallest ``|lambda|`` (``Im lambda >= 0``,
``|lambda| > 1e-8``, on the d-off states), each of unit energy, K = ``initial_modes`` of them.
``scenario``: the scenario's initial data (slender: ``[initial]`` with its d0; full:
:func:`thermobeam.digital.lqg.low_mode_state`, 1 mm of tip displacement) scaled to ``E0``.
``E0`` is ``initial_energy``, default the energy of the scenario's initial data.  The delayed
input starts at m_0 = 0.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from thermobeam._core.readonly import readonly
from thermobeam.design.observer import measurement_map
from thermobeam.digital import lqg as dg
from thermobeam.errors import ParameterError
from thermobeam.gym.config import (
    EnvConfig,
    InitialKind,
    ObservationKind,
    PlantKind,
    RewardWeights,
    env_config,
)
from thermobeam.numerics.grid import make_grid
from thermobeam.numerics.simulate import dense_operator
from thermobeam.plant.physics import Reconstruction
from thermobeam.plant.timoshenko import KelvinVoigtPlant
from thermobeam.robustness.baselines import energy_weights
from thermobeam.robustness.implemented import full_model, input_unit_Nm
from thermobeam.robustness.mismatch import blade_plant, general_plant
from thermobeam.runs.run import build_plant

#: Eigenvalues of the energy matrix below this fraction of its largest are dropped from R.
ENERGY_RANK_TOL = 1e-13


@dataclass(frozen=True)
class Units:
    """Physical units of the dimensionless quantities (None where the scenario is not a blade).

    Parameters
    ----------
    energy_J : float or None
        J per unit of energy (E I/L).
    input_Nm : tuple of float or None
        N m per unit of each input (disk torque per U_g: ``J* omega0^2 / 2``; root moment: E I/L).
    length_m : float or None
        m per unit of length (L*).
    time_s : float or None
        s per unit of time (1/omega0).
    """

    energy_J: float | None
    input_Nm: tuple[float | None, ...]
    length_m: float | None
    time_s: float | None


@dataclass(frozen=True, eq=False)
class PlantSample:
    """One sampled plant (module docstring), nominal or mismatched.

    Parameters
    ----------
    step : ndarray, (n + n_y + 2 + r, n + n_m + n_u)
        Rows of x_{k+1}, y_{k+1}, (X, z)(t_{k+1}) and the energy factor r_{k+1}, applied to
        ``(x_k, m_k, u_k)``.
    step_T : ndarray
        ``step.T`` (C-contiguous), for batched products ``V @ step_T``.
    measure : ndarray, (n_y, n)
        Measurements of a state at a sample (``y = measure @ x``: the first observation).
    readout : ndarray, (2, n)
        Tip displacement X [L*] and disk speed z [omega0] of a state.
    energy_factor : ndarray, (r, n)
        R with ``E = |R x|^2`` [E I/L].
    basis : ndarray, (n, K)
        The unit-energy modal basis of the initial data.
    scenario_state : ndarray, (n,)
        The scenario's initial state on this plant (zero on a mismatched full blade unless
        ``initial="scenario"``: it is not used).
    deltas : dict of str to float
        The relative parameter changes of this plant (empty: nominal).
    A, B, C : ndarray
        The continuous plant ``x' = A x + B u``, ``y = C x`` (in the nominal's units).
    period : float
        The step in this plant's own time units (h, converted for a mismatched full blade).
    """

    step: np.ndarray
    step_T: np.ndarray
    measure: np.ndarray
    readout: np.ndarray
    energy_factor: np.ndarray
    basis: np.ndarray
    scenario_state: np.ndarray
    deltas: dict[str, float]
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    period: float

    def energy(self, x: np.ndarray) -> np.ndarray:
        """E [E I/L] of state(s) ``x``.

        Parameters
        ----------
        x : ndarray, (..., n)
            Plant state(s), the state on the last axis.

        Returns
        -------
        ndarray, (...)
            ``|R x|^2``.
        """
        r = np.asarray(x) @ self.energy_factor.T
        return np.sum(r * r, axis=-1)


@dataclass(frozen=True, eq=False)
class SampledModel:
    """Everything an environment precomputes for one configuration (module docstring).

    Parameters
    ----------
    config : EnvConfig
        The configuration (its reward weights resolved: :attr:`reward`).
    n, n_m, n_u, n_y, n_r : int
        Sizes of the plant state, the input memory (n_u when delayed, else 0), the input,
        the measurements and the energy factor.
    nominal : PlantSample
        The nominal plant (what designs are made on).
    samples : tuple of PlantSample
        The plants an episode draws from (the nominal alone without mismatch).
    plant : SemiDiscretePlant or ContinuousPlant
        The nominal continuous plant object (slender or full).
    initial_energy : float
        E0 [E I/L].
    reward : RewardWeights
        The resolved weights (defaults 1 / E0 and 5e-3 / E0).
    measurement_scale : ndarray, (n_y,)
        The scale of each measurement on the initial data (observation bounds: ``blow_up``
        times it, times sqrt(K)).
    units : Units
        The physical units.
    x_nodes : ndarray, (N+1,)
        The grid's nodes on [0, 1] (x = 0 the tip, x = 1 the root).
    shape_map : ndarray or None, (N+1, n)
        The transverse displacement varpi at the nodes [L*] of a state (None where not
        reconstructed: the undamped full plant).
    designs : dict
        The designs made on the nominal plant (:func:`thermobeam.gym.policies.make_policy`),
        kept by what they depend on; shared by the models ``dataclasses.replace`` derives.
    """

    config: EnvConfig
    n: int
    n_m: int
    n_u: int
    n_y: int
    n_r: int
    nominal: PlantSample
    samples: tuple[PlantSample, ...]
    plant: Any
    initial_energy: float
    reward: RewardWeights
    measurement_scale: np.ndarray
    units: Units
    x_nodes: np.ndarray
    shape_map: np.ndarray | None
    designs: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def period(self) -> float:
        return self.config.control_period

    @property
    def n_v(self) -> int:
        """Length of the step's input vector ``(x, m, u)``."""
        return self.n + self.n_m + self.n_u

    def observation_size(self) -> int:
        """Length of the observation vector."""
        return self.n_y if self.config.observation is ObservationKind.MEASUREMENTS \
            else self.n + self.n_m

    def matrix_bytes(self) -> int:
        """Bytes of the precomputed step matrices (shared by every environment of a vector)."""
        return int(sum(s.step.nbytes + s.step_T.nbytes for s in self.samples))


def _eigen_factor(Q: np.ndarray) -> np.ndarray:
    """R with R^T R = Q (symmetric positive semi-definite) from its eigenvalues above
    :data:`ENERGY_RANK_TOL` of the largest (a fallback: the plants below have exact factors)."""
    Q = 0.5 * (Q + Q.T)
    lam, V = np.linalg.eigh(Q)
    keep = lam > ENERGY_RANK_TOL * max(float(lam.max()), 0.0)
    return np.sqrt(lam[keep])[:, None] * V[:, keep].T


def _diagonal_factor(d: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """R with ``|R x|^2 = sum_i d_i (rows_i x)^2`` (d >= 0; the rows with d_i = 0 dropped)."""
    nz = d > 0
    return np.sqrt(d[nz])[:, None] * rows[nz]


def modal_basis(A: np.ndarray, R: np.ndarray, count: int, keep: np.ndarray | None = None
                ) -> np.ndarray:
    """The unit-energy modal basis of the initial data (module docstring).

    Parameters
    ----------
    A : ndarray, (n, n)
        The open-loop plant.
    R : ndarray, (r, n)
        The energy factor (E = |R x|^2).
    count : int
        How many columns (real and imaginary parts of complex modes count one each).
    keep : ndarray of int, optional
        The states the modes are taken on (the others zero: the exosystem d of the slender
        plant); default all.

    Returns
    -------
    ndarray, (n, count)
        Columns of unit energy; fewer when the plant has fewer modes of positive energy.
    """
    n = A.shape[0]
    keep = np.arange(n) if keep is None else np.asarray(keep)
    lam, V = np.linalg.eig(A[np.ix_(keep, keep)])
    order = np.lexsort((-lam.imag, np.abs(lam)))
    scale = float(np.linalg.norm(R, 2)) ** 2 or 1.0
    cols: list[np.ndarray] = []
    for i in order:
        if lam[i].imag < 0 or abs(lam[i]) < 1e-8:
            continue
        parts = (V[:, i].real, V[:, i].imag) if lam[i].imag > 0 else (V[:, i].real,)
        for part in parts:
            v = np.zeros(n)
            v[keep] = part
            r = R @ v
            e = float(r @ r)
            if e > 1e-12 * scale * float(v @ v):
                v = v / np.sqrt(e)
                j = int(np.argmax(np.abs(v)))
                cols.append(v * np.sign(v[j]))  # a deterministic sign
        if len(cols) >= count:
            break
    return np.stack(cols[:count], axis=1) if cols else np.zeros((n, 0))


def _sample(cfg: EnvConfig, A: np.ndarray, B: np.ndarray, C: np.ndarray, readout: np.ndarray,
            Rf: np.ndarray, x_scn: np.ndarray, deltas: dict[str, float], scale: float = 1.0,
            keep: np.ndarray | None = None) -> PlantSample:
    """One :class:`PlantSample` of the continuous plant; ``scale`` converts the nominal's time
    to this plant's (the period and delays are multiplied by it)."""
    h, du, dy = (scale * v for v in (cfg.control_period, cfg.input_delay,
                                     cfg.measurement_delay))
    rows = np.vstack([C, readout])
    Phi, G0, G1, Cx, Cm, D, _ = dg.sampled_matrices(A, B, rows, h, min(du, h), min(dy, h))
    ny = C.shape[0]
    delayed = cfg.input_delay > 0
    top = np.hstack([Phi, G1, G0]) if delayed else np.hstack([Phi, G0])
    meas = np.hstack([Cx[:ny], Cm[:ny], D[:ny]]) if delayed else np.hstack([Cx[:ny], D[:ny]])
    step = np.vstack([top, meas, readout @ top, Rf @ top])
    step = np.ascontiguousarray(step)
    basis = modal_basis(A, Rf, cfg.initial_modes, keep)
    arrays = (step, np.ascontiguousarray(step.T), np.ascontiguousarray(C),
              np.ascontiguousarray(readout), Rf, basis, np.array(x_scn))
    readonly(arrays)  # shared by every environment of the configuration
    return PlantSample(*arrays, dict(deltas), *readonly((np.array(A), np.array(B),
                                                         np.array(C))), h)


def _draw_deltas(cfg: EnvConfig) -> list[dict[str, float]]:
    rng = np.random.default_rng(cfg.mismatch_seed)
    names = sorted(cfg.mismatch)
    out = []
    for _ in range(cfg.mismatch_samples):
        out.append({k: float(rng.uniform(-cfg.mismatch[k], cfg.mismatch[k])) for k in names})
    return out


def _slender(cfg: EnvConfig) -> SampledModel:
    sc = cfg.scenario
    plant = build_plant(sc)
    A, B = dense_operator(plant.A), np.asarray(plant.B, dtype=float)
    C = measurement_map(plant)
    L = plant.layout
    keep = np.r_[0: L.d.start]
    blade = sc.blade
    recon = Reconstruction(blade, plant) if blade is not None else None
    Rf = _slender_factor(recon, plant)
    readout = np.vstack([plant.E_X[0], plant.E_z[0]])
    ini = sc.initial_values()
    x_scn = plant.initial_state(ini["xi0"], ini["eta0"], ini["u0"], ini["z0"], ini["X0"],
                                ini["d0"])
    nominal = _sample(cfg, A, B, C, readout, Rf, x_scn, {}, keep=keep)
    samples: tuple[PlantSample, ...] = (nominal,)
    if cfg.mismatch:
        grid = plant.grid
        out = []
        for deltas in _draw_deltas(cfg):
            pm = (blade_plant(sc, grid, deltas) if blade is not None
                  else general_plant(sc.system, grid, deltas))
            out.append(_sample(cfg, dense_operator(pm.A), np.asarray(pm.B), C, readout, Rf,
                               x_scn, deltas, keep=keep))
        samples = tuple(out)
    if blade is not None:
        units = Units(float(recon.scales.energy_J), (input_unit_Nm(sc),),
                      float(recon.scales.length_m), float(recon.scales.time_s))
        shape = np.array(recon.maps["varpi"])
    else:
        units = Units(None, (None,), None, None)
        shape = np.array(plant.E_xi)
    return _finish(cfg, plant, nominal, samples, units, np.array(plant.grid.x), shape)


def _slender_factor(recon: Reconstruction | None, plant: Any) -> np.ndarray:
    """The exact energy factor of the slender plant: the weighted field maps of
    ``E_model = 1/2 int [a varpi_t^2 + Phi_x^2 + b^2 (varpi_x - Phi)^2] dx + 1/2 J z^2``
    (:class:`thermobeam.plant.physics.Reconstruction`, the grid's weights), or half the
    state-space norm for a general system."""
    if recon is None:
        return _diagonal_factor(0.5 * energy_weights(plant), np.eye(plant.layout.size))
    w, mp = np.asarray(plant.grid.w), recon.maps
    rows = np.vstack([mp["varpi_t"], mp["Phi_x"], mp["shear_strain"], plant.E_z])
    d = 0.5 * np.r_[recon.a * w, w, recon.b2 * w, recon.J]
    return _diagonal_factor(d, rows)


def _full_factor(p: dg.ContinuousPlant, scale: float = 1.0) -> np.ndarray:
    """The exact energy factor ``E = x^T Q_E x / 2`` of the full blade: Q_E is diagonal on
    the nodal states of the Kelvin–Voigt plant (rows of ``lift``); the eigenvalue factor
    otherwise."""
    QE = np.asarray(p.energy_x) * (0.5 * scale)
    if np.count_nonzero(QE - np.diag(np.diag(QE))) == 0:
        return _diagonal_factor(np.diag(QE), np.asarray(p.lift))
    return _eigen_factor(np.asarray(p.lift).T @ QE @ np.asarray(p.lift))


def _full_units(sc: Any) -> tuple[float, float, float]:
    b = sc.blade
    return float(0.5 * b.params.J * b.omega0**2), float(b.EI / b.params.L), float(b.omega0)


def _full_shape(p: dg.ContinuousPlant) -> np.ndarray | None:
    fp = p.full
    if not isinstance(fp, KelvinVoigtPlant):
        return None
    L, keep = fp.layout, np.asarray(fp.keep)
    M = np.zeros((L.size, p.n))
    M[keep] = p.lift
    Qv = np.asarray(fp.grid.Q)
    Phi = M[L.Y][None, :] + Qv @ M[L.kappa]
    return M[L.X][None, :] + Qv @ (M[L.S] + Phi)


def _full(cfg: EnvConfig) -> SampledModel:
    sc = cfg.scenario
    model = full_model(sc)
    p = dg.continuous_plant(model, make_grid("chebyshev", cfg.nx), inputs=cfg.inputs,
                            sensors=cfg.sensors)
    readout = np.vstack([p.lift[p.index["X"]], p.lift[p.index["z"]]])
    x_scn = dg.low_mode_state(p)
    nominal = _sample(cfg, np.array(p.A), np.array(p.B), np.array(p.C), readout,
                      _full_factor(p), x_scn, {})
    samples: tuple[PlantSample, ...] = (nominal,)
    torque, moment, omega0 = _full_units(sc)
    if cfg.mismatch:
        out = []
        b = sc.blade.params
        for deltas in _draw_deltas(cfg):
            changed = sc.with_overrides({"blade": {k: getattr(b, k) * (1.0 + d)
                                                   for k, d in deltas.items()}})
            pp, factor = dg.plant_in_units_of(changed, sc, cfg.nx, inputs=cfg.inputs,
                                              sensors=cfg.sensors)
            if pp.n != p.n:
                raise ParameterError("mismatch", f"a changed blade has {pp.n} design states "
                                     f"against the nominal's {p.n} (another number of first "
                                     "integrals); choose smaller half-widths", deltas)
            _, m_p, _ = _full_units(changed)
            ro = np.vstack([pp.lift[pp.index["X"]], pp.lift[pp.index["z"]]
                            * (changed.blade.omega0 / omega0)])
            # The scenario's initial data on this plant only where an episode starts from them.
            x_p = dg.low_mode_state(pp) if cfg.initial is InitialKind.SCENARIO \
                else np.zeros(pp.n)
            out.append(_sample(cfg, np.array(pp.A), np.array(pp.B), np.array(pp.C), ro,
                               _full_factor(pp, m_p / moment), x_p, deltas, scale=factor))
        samples = tuple(out)
    inputs = (torque,) if cfg.inputs == "disk-torque" else (torque, moment)
    units = Units(moment, inputs, float(sc.blade.params.L), 1.0 / omega0)
    return _finish(cfg, p, nominal, samples, units, np.array(p.full.grid.x), _full_shape(p))


def _finish(cfg: EnvConfig, plant: Any, nominal: PlantSample,
            samples: tuple[PlantSample, ...], units: Units, x_nodes: np.ndarray,
            shape: np.ndarray | None) -> SampledModel:
    e_scn = float(nominal.energy(nominal.scenario_state))
    e0 = cfg.initial_energy if cfg.initial_energy is not None else e_scn
    if not e0 > 0:
        raise ParameterError("initial_energy", "the scenario's initial data have no energy: "
                             "give initial_energy > 0", e0)
    if cfg.initial is InitialKind.MODES and nominal.basis.shape[1] == 0:
        raise ParameterError("initial", "the plant has no mode of positive energy; use "
                             "initial='scenario'", cfg.initial.value)
    reward = RewardWeights(cfg.reward.energy if cfg.energy_weight_given else 1.0 / e0,
                           cfg.reward.effort if cfg.effort_weight_given else 5e-3 / e0)
    n, ny = nominal.A.shape[0], nominal.measure.shape[0]
    n_u = nominal.B.shape[1]
    C = nominal.measure
    cols = np.hstack([nominal.basis, nominal.scenario_state[:, None]
                      * np.sqrt(1.0 / max(e_scn, 1e-300))])
    # The scale of each measurement: its largest value on the initial data, or on a state of
    # energy E0 (C R^+, R the energy factor) where that is larger (a measurement the low modes
    # barely excite, such as the disk speed of the full blade).
    scale = np.maximum(np.abs(C @ cols).max(axis=1),
                       np.linalg.norm(C @ np.linalg.pinv(nominal.energy_factor), axis=1))
    scale = np.where(scale > 0, scale, 1.0) * np.sqrt(e0)
    n_m = n_u if cfg.input_delay > 0 else 0
    n_r = nominal.energy_factor.shape[0]
    cfg = replace(cfg, reward=reward)
    readonly((scale, x_nodes) + (() if shape is None else (shape,)))
    return SampledModel(cfg, n, n_m, n_u, ny, n_r, nominal, samples, plant, float(e0), reward,
                        scale, units, x_nodes, shape)


#: How many models :func:`cached_model` keeps (the most recently used).
CACHE_SIZE = 4
_CACHE: OrderedDict[str, SampledModel] = OrderedDict()


def _plain(value: Any) -> Any:
    """``value`` as a canonical, printable form, or raise TypeError if it is not plain data."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, (np.integer, np.floating)):
        return value.item()
    if isinstance(value, (list, tuple, np.ndarray)):
        return tuple(_plain(v) for v in np.asarray(value, dtype=object).ravel().tolist())
    if isinstance(value, Mapping):
        return tuple(sorted((str(k), _plain(v)) for k, v in value.items()))
    raise TypeError(type(value).__name__)


def cached_model(options: Mapping[str, Any]) -> SampledModel:
    """The model of ``options`` (:func:`~thermobeam.gym.config.env_config`), built once per
    distinct set of plain options (a preset name, numbers, strings, sequences and mappings of
    them; the last :data:`CACHE_SIZE` kept): ``gymnasium.make`` of one id, and Gymnasium's
    checker re-making it, share the precomputed matrices (read-only).  Options with a config
    file or a Scenario object are built every time.

    Parameters
    ----------
    options : mapping
        The environment's options.

    Returns
    -------
    SampledModel
    """
    scenario = options.get("scenario", "paper")
    try:
        if not isinstance(scenario, str) or scenario.endswith(".toml"):
            raise TypeError("scenario")
        key = repr(_plain(dict(options)))
    except TypeError:
        return build_model(env_config(**options))
    if key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key]
    model = build_model(env_config(**options))
    _CACHE[key] = model
    while len(_CACHE) > CACHE_SIZE:
        _CACHE.popitem(last=False)
    return model


def build_model(cfg: EnvConfig) -> SampledModel:
    """The :class:`SampledModel` of a configuration (module docstring).

    Parameters
    ----------
    cfg : EnvConfig
        A validated configuration (:func:`~thermobeam.gym.config.env_config`).

    Returns
    -------
    SampledModel
    """
    return _slender(cfg) if cfg.plant is PlantKind.SLENDER else _full(cfg)


__all__ = ["CACHE_SIZE", "ENERGY_RANK_TOL", "PlantSample", "SampledModel", "Units", "build_model",
           "cached_model", "modal_basis"]
