"""The blade as a Gymnasium environment: exact sampled-data steps of the slender or full plant.

One step holds the action for the control period h (zero-order hold), delayed by delta_u,
and returns the measurement taken delta_y before the step's end: one product of the
precomputed step matrix (:mod:`thermobeam.gym.model`) with ``(x_k, m_k, u_k)``.

**Spaces.**  Action: ``Box(-u_max, u_max, (n_u,), float64)``: the disk-torque input U_g (and
the root moment u1 [E I/L] for the full plant with ``inputs="disk-torque+root-moment"``); an
action outside the box is clipped (actuator saturation; ``info["saturated"]``).  Observation
(``observation="measurements"``, default): the boundary measurements (slender: xi(0), C X,
u(0), the paper's observer's; full: the sensors tip X [L*], speed z [omega0], root strain
Phi_x(1) [E I/L]) plus Gaussian noise of ``noise_std``, in
``Box(-b, b, (n_y,), float64)`` with ``b = blow_up sqrt(K)`` times each measurement's scale on
the initial data (a returned measurement is clipped into the box); ``observation="state"``:
the plant state (and the delayed input m), exact, unbounded Box.

**Reward.**  ``r_k = -h (w_E E(t_{k+1}) + w_u |u_k|^2)``: E the energy [E I/L] at the step's
end, u_k the applied (clipped) input; weights ``energy_weight`` (default 1 / E0) and
``effort_weight`` (default 5e-3 / E0), E0 the initial energy.  The return is minus a
rectangle-rule quadrature of ``int (w_E E + w_u |u|^2) dt`` over the episode.

**Episode end.**  Terminated (blow-up) when the state or a measurement is not finite, the
energy exceeds ``blow_up^2 E0`` or a measurement exceeds its bound; truncated after
``horizon_steps`` steps.

**Reset.**  ``reset(seed=...)`` seeds the environment's generator (``np_random``), which
draws, in this order, the plant sample (domain randomisation), the initial state and the
episode's measurement noise (drawn in blocks of :data:`NOISE_BLOCK` samples as the episode
reaches them, one stream per environment): a seeded reset is deterministic.  ``options``:
``{"state": x0}`` sets the initial plant state (its length: ``model.n``; the plant sample is
still drawn), ``{"sample": i}`` the plant sample.

**Info** (:class:`StepInfo`, as a dict): time, energy (E I/L and J), tip displacement (L* and
m), disk speed, the applied input (and in N m), whether it saturated, the noise-free
measurement, the plant sample and its parameter changes.

Every returned array is a fresh copy.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, ClassVar

import numpy as np

from thermobeam.errors import ParameterError
from thermobeam.gym._gymnasium import gymnasium, spaces
from thermobeam.gym.config import EnvConfig, InitialKind, ObservationKind
from thermobeam.gym.model import SampledModel, cached_model


@dataclass(frozen=True)
class StepInfo:
    """The physical quantities of a step (``info``; units of :class:`~thermobeam.gym.model.
    Units`, None where the scenario is not a blade).

    Parameters
    ----------
    t : float
        Time at the step's end [1/omega0].
    energy : float
        Energy E [E I/L].
    energy_J : float or None
        Energy [J].
    tip_displacement : float
        X [L*] (the first component for a general system).
    tip_displacement_m : float or None
        X [m].
    disk_speed : float
        z = Delta omega [omega0 rad/s].
    input : ndarray
        The input the step applied (after saturation).
    input_Nm : ndarray or None
        The same in N m (disk torque, root moment).
    saturated : bool
        Whether the action was clipped.
    measurement : ndarray
        The noise-free measurement.
    plant_sample : int
        Which precomputed plant the episode runs on.
    mismatch : dict of str to float
        Its relative parameter changes (empty: nominal).
    """

    t: float
    energy: float
    energy_J: float | None
    tip_displacement: float
    tip_displacement_m: float | None
    disk_speed: float
    input: np.ndarray
    input_Nm: np.ndarray | None
    saturated: bool
    measurement: np.ndarray
    plant_sample: int
    mismatch: dict[str, float]

    def as_dict(self) -> dict[str, Any]:
        """The fields as a dict (Gymnasium's ``info``)."""
        return asdict(self)


#: Measurement-noise samples drawn at a time (the noise of a long episode is not held whole).
NOISE_BLOCK = 1024


@dataclass(frozen=True, eq=False)
class Episode:
    """What a reset draws (module docstring): the plant sample, the initial state and the
    first block of the measurement noise ((min(NOISE_BLOCK, horizon_steps + 1), n_y), or None
    without noise); :func:`noise_block` draws the next blocks from the same generator."""

    sample: int
    x0: np.ndarray
    noise: np.ndarray | None


def noise_block(model: SampledModel, rng: np.random.Generator, start: int) -> np.ndarray:
    """The measurement noise of the samples ``start, start + 1, ...`` (at most
    :data:`NOISE_BLOCK`, up to the horizon), drawn from ``rng``: (rows, n_y).

    Parameters
    ----------
    model : SampledModel
        The environment's model (``noise_std``, the horizon).
    rng : numpy.random.Generator
        The environment's generator.
    start : int
        The first sample's index (0: the reset's observation).

    Returns
    -------
    ndarray
    """
    cfg = model.config
    rows = max(1, min(NOISE_BLOCK, cfg.horizon_steps + 1 - start))
    return rng.standard_normal((rows, model.n_y)) * np.asarray(cfg.noise_std)


def draw_episode(model: SampledModel, rng: np.random.Generator,
                 options: dict[str, Any] | None = None) -> Episode:
    """Draw an episode (module docstring) with ``rng``: the plant sample, the initial state,
    the noise, in this order.

    Parameters
    ----------
    model : SampledModel
        The environment's model.
    rng : numpy.random.Generator
        The environment's generator.
    options : dict, optional
        ``"state"``: the initial plant state (length ``model.n``); ``"sample"``: the plant
        sample's index.

    Returns
    -------
    Episode
    """
    cfg = model.config
    options = dict(options or {})
    unknown = set(options) - {"state", "sample"}
    if unknown:
        raise ParameterError(f"options.{sorted(unknown)[0]}", "is not a reset option "
                             "(valid: 'state', 'sample')")
    K = len(model.samples)
    s = int(rng.integers(K))
    if options.get("sample") is not None:
        s = options["sample"]
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or not 0 <= s < K:
            raise ParameterError("options.sample", f"must be an integer in [0, {K})", s)
        s = int(s)
    ps = model.samples[s]
    if cfg.initial is InitialKind.MODES:
        c = rng.standard_normal(ps.basis.shape[1])
        x0 = ps.basis @ c
    else:
        x0 = np.array(ps.scenario_state, dtype=float)
    e = float(ps.energy(x0))
    x0 = x0 * np.sqrt(model.initial_energy / e) if e > 0 else x0
    if options.get("state") is not None:
        x0 = np.array(options["state"], dtype=float).ravel()
        if x0.shape != (model.n,) or not np.all(np.isfinite(x0)):
            raise ParameterError("options.state", f"must be {model.n} finite numbers (the "
                                 "plant state)", np.shape(options["state"]))
    noise = noise_block(model, rng, 0) if any(v > 0 for v in cfg.noise_std) else None
    return Episode(s, x0, noise)


def observation_space(model: SampledModel) -> spaces.Box:
    """The observation Box of ``model`` (module docstring).

    Parameters
    ----------
    model : SampledModel
        The environment's model.

    Returns
    -------
    gymnasium.spaces.Box
        float64; the measurement bounds, or unbounded for the state.
    """
    cfg = model.config
    if cfg.observation is ObservationKind.STATE:
        size = model.n + model.n_m
        return spaces.Box(-np.inf, np.inf, (size,), dtype=np.float64)
    b = measurement_bound(model)
    return spaces.Box(-b, b, (model.n_y,), dtype=np.float64)


def measurement_bound(model: SampledModel) -> np.ndarray:
    """``blow_up sqrt(K)`` times each measurement's scale (module docstring).

    Parameters
    ----------
    model : SampledModel
        The environment's model.

    Returns
    -------
    ndarray, (n_y,)
        The bound of each measurement, in its unit.
    """
    K = max(model.nominal.basis.shape[1], 1)
    return model.config.blow_up * np.sqrt(K) * model.measurement_scale


def action_space(model: SampledModel) -> spaces.Box:
    """The action Box: ``[-u_max, u_max]`` per input, float64.

    Parameters
    ----------
    model : SampledModel
        The environment's model.

    Returns
    -------
    gymnasium.spaces.Box
    """
    u = np.asarray(model.config.u_max, dtype=np.float64)
    return spaces.Box(-u, u, (model.n_u,), dtype=np.float64)


class BladeEnv(gymnasium.Env):
    """The blade under boundary control, one exact sampled-data step per control period
    (module docstring for spaces, reward, episode end, reset and info).

    Parameters
    ----------
    render_mode : str, optional
        ``"rgb_array"``: :meth:`render` returns an image of the beam's displacement and the
        tip history (matplotlib, Agg).
    sampled : SampledModel, optional
        A model built before (shared between environments of one configuration); the
        ``options`` must then be empty.
    **options
        The configuration (:func:`thermobeam.gym.config.env_config`).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, render_mode: str | None = None, sampled: SampledModel | None = None,
                 **options: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ParameterError("render_mode", "must be None or 'rgb_array'", render_mode)
        if sampled is not None and options:
            raise ParameterError("sampled", "a prebuilt model carries its configuration: give "
                                 "no other options", sorted(options))
        self.model = sampled if sampled is not None else cached_model(options)
        self.render_mode = render_mode
        m = self.model
        self.observation_space = observation_space(m)
        self.action_space = action_space(m)
        self._u_max = np.asarray(m.config.u_max, dtype=float)
        self._bound = measurement_bound(m)
        self._state_obs = m.config.observation is ObservationKind.STATE
        self._limit = m.config.blow_up**2 * m.initial_energy
        self._h = m.config.control_period
        self._v = np.zeros(m.n_v)
        self._k = 0
        self._episode: Episode | None = None
        self._sample = m.nominal
        self._done = True
        self._noise: np.ndarray | None = None
        self._noise_start = 0
        self._history: list[tuple[float, float]] = []
        un = m.units
        self._input_Nm = None if un.input_Nm[0] is None else np.asarray(un.input_Nm, float)

    @property
    def config(self) -> EnvConfig:
        """The validated configuration."""
        return self.model.config

    @property
    def state(self) -> np.ndarray:
        """A copy of the plant state x_k (without the input memory)."""
        return self._v[: self.model.n].copy()

    @property
    def episode(self) -> Episode | None:
        """The current episode's draw."""
        return self._episode

    def _observe(self, y: np.ndarray) -> np.ndarray:
        m = self.model
        if self._state_obs:
            return self._v[: m.n + m.n_m].copy()
        if self._noise is not None:
            i = self._k - self._noise_start
            if i >= self._noise.shape[0]:
                self._noise, self._noise_start, i = noise_block(m, self.np_random, self._k), \
                    self._k, 0
            y = y + self._noise[i]
        return np.minimum(np.maximum(y, -self._bound), self._bound)

    def _info(self, y: np.ndarray, E: float, X: float, z: float, u: np.ndarray,
              saturated: bool) -> dict[str, Any]:
        """:class:`StepInfo` as a dict, built directly (a step's cost matters)."""
        un = self.model.units
        return {
            "t": self._k * self._h, "energy": E,
            "energy_J": None if un.energy_J is None else E * un.energy_J,
            "tip_displacement": X,
            "tip_displacement_m": None if un.length_m is None else X * un.length_m,
            "disk_speed": z, "input": u.copy(),
            "input_Nm": None if self._input_Nm is None else u * self._input_Nm,
            "saturated": saturated, "measurement": y.copy(),
            "plant_sample": self._episode.sample, "mismatch": dict(self._sample.deltas)}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode (module docstring).

        Parameters
        ----------
        seed : int, optional
            Seeds ``np_random`` (a seeded reset is deterministic).
        options : dict, optional
            ``"state"`` (initial plant state), ``"sample"`` (plant sample index).

        Returns
        -------
        observation : ndarray
        info : dict
        """
        super().reset(seed=seed)
        m = self.model
        ep = draw_episode(m, self.np_random, options)
        self._episode = ep
        self._noise, self._noise_start = ep.noise, 0
        self._sample = m.samples[ep.sample]
        self._v[:] = 0.0
        self._v[: m.n] = ep.x0
        self._k = 0
        self._done = False
        ps = self._sample
        y = ps.measure @ ep.x0
        X, z = ps.readout @ ep.x0
        E = float(ps.energy(ep.x0))
        self._history = [(0.0, float(X))]
        return self._observe(y), self._info(y, E, float(X), float(z), np.zeros(m.n_u), False)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Hold ``action`` for one control period (module docstring).

        Parameters
        ----------
        action : array_like, (n_u,)
            The input (clipped to the action box).

        Returns
        -------
        observation, reward, terminated, truncated, info
        """
        if self._done:
            raise ParameterError("reset", "the episode has not started or has ended "
                                 "(terminated or truncated): call reset() before step()")
        m = self.model
        a = np.asarray(action, dtype=float).reshape(-1)
        if a.shape != (m.n_u,) or not np.all(np.isfinite(a)):
            raise ParameterError("action", f"must be {m.n_u} finite numbers", action)
        u = np.minimum(np.maximum(a, -self._u_max), self._u_max)
        saturated = bool((u != a).any())
        n, nm, ny = m.n, m.n_m, m.n_y
        v = self._v
        v[n + nm:] = u
        out = self._sample.step @ v
        v[:n] = out[:n]
        if nm:
            v[n:n + nm] = u
        y = out[n:n + ny]
        X, z = out[n + ny], out[n + ny + 1]
        r = out[n + ny + 2:]
        E = float(r @ r)
        self._k += 1
        w = m.reward
        reward = -self._h * (w.energy * E + w.effort * float(u @ u))
        terminated = not (self._limit >= E and (np.abs(y) <= self._bound).all())
        truncated = (not terminated) and self._k >= m.config.horizon_steps
        self._done = terminated or truncated
        if terminated:  # the energy held at the blow-up limit for the rest of the horizon
            reward = -self._h * w.energy * self._limit * (m.config.horizon_steps
                                                          - self._k + 1)
        self._history.append((self._k * self._h, float(X)))
        obs = self._observe(y)
        if terminated and not np.isfinite(obs).all():
            obs = np.nan_to_num(obs, nan=0.0, posinf=np.finfo(float).max,
                                neginf=-np.finfo(float).max)
        reward = reward if np.isfinite(reward) else -np.finfo(float).max
        return (obs, float(reward), bool(terminated), bool(truncated),
                self._info(y, E, float(X), float(z), u, saturated))

    def render(self) -> np.ndarray | None:
        """The beam's transverse displacement along x and the tip history, as an RGB image
        ((H, W, 3) uint8), for ``render_mode="rgb_array"``; None otherwise."""
        if self.render_mode != "rgb_array":
            return None
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        m = self.model
        fig = Figure(figsize=(6.4, 2.8), dpi=80)
        FigureCanvasAgg(fig)
        ax1, ax2 = fig.subplots(1, 2)
        x = self._v[: m.n]
        if m.shape_map is not None:
            ax1.plot(m.x_nodes, m.shape_map @ x, color="C0")
            ax1.set_ylabel("displacement varpi [L*]" if m.units.length_m is not None
                           else "xi")
        ax1.set_xlabel("x (0 tip, 1 root)")
        ax1.set_title(f"t = {self._k * self._h:.4g}")
        if self._history:
            t, X = np.array(self._history).T
            ax2.plot(t, X, color="C1")
        ax2.set_xlabel("t [1/omega0]")
        ax2.set_ylabel("tip X [L*]")
        fig.tight_layout()
        fig.canvas.draw()
        img = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
        return img


__all__ = ["NOISE_BLOCK", "BladeEnv", "Episode", "StepInfo", "action_space", "draw_episode",
           "measurement_bound", "noise_block", "observation_space"]
