"""A batch of blade environments stepped by one matrix product (``gymnasium.vector.VectorEnv``).

:class:`BladeVectorEnv` holds ``num_envs`` episodes of one configuration in one array
``V = (x, m, u)`` (num_envs, n_v) and steps them all by ``V @ step.T``: one product of the
shared step matrix (:mod:`thermobeam.gym.model`) per step, or one per plant sample in use when
the episodes run on several mismatched plants.  Everything else (spaces, reward, termination,
the draw of an episode) is :class:`~thermobeam.gym.env.BladeEnv`'s: sub-environment ``i``
reset with seed ``s + i`` runs exactly the episode of a ``BladeEnv`` reset with ``s + i``
(the same generator, :func:`gymnasium.utils.seeding.np_random`, and the same draws).

Autoreset: :attr:`gymnasium.vector.AutoresetMode.NEXT_STEP` (declared in ``metadata``): after
a sub-environment terminates or truncates, its next ``step`` ignores the action, resets it and
returns its first observation with reward 0 and both flags false.

``info`` holds arrays over the sub-environments: ``t``, ``energy`` [E I/L],
``tip_displacement`` [L*], ``disk_speed`` [omega0], ``input`` (num_envs, n_u), ``saturated``,
``plant_sample`` (as :class:`~thermobeam.gym.env.StepInfo`, without the SI conversions).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from thermobeam._core.validation import integer
from thermobeam.errors import ParameterError
from thermobeam.gym._gymnasium import AutoresetMode, VectorEnv, batch_space, seeding
from thermobeam.gym.config import ObservationKind
from thermobeam.gym.env import (
    NOISE_BLOCK,
    Episode,
    action_space,
    draw_episode,
    measurement_bound,
    noise_block,
    observation_space,
)
from thermobeam.gym.model import SampledModel, cached_model


class BladeVectorEnv(VectorEnv):
    """``num_envs`` blade environments of one configuration (module docstring).

    Parameters
    ----------
    num_envs : int
        Number of sub-environments, >= 1.
    sampled : SampledModel, optional
        A model built before; the ``options`` must then be empty.
    **options
        The configuration (:func:`thermobeam.gym.config.env_config`).
    """

    metadata: ClassVar[dict[str, Any]] = {"autoreset_mode": AutoresetMode.NEXT_STEP,
                                          "render_modes": []}

    def __init__(self, num_envs: int = 1, sampled: SampledModel | None = None,
                 **options: Any) -> None:
        self.num_envs = integer("num_envs", num_envs, minimum=1)
        if sampled is not None and options:
            raise ParameterError("sampled", "a prebuilt model carries its configuration: give "
                                 "no other options", sorted(options))
        self.model = m = sampled if sampled is not None else cached_model(options)
        self.single_observation_space = observation_space(m)
        self.single_action_space = action_space(m)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        N = self.num_envs
        self._u_max = np.asarray(m.config.u_max, dtype=float)
        self._bound = measurement_bound(m)
        self._state_obs = m.config.observation is ObservationKind.STATE
        self._limit = m.config.blow_up**2 * m.initial_energy
        self._h = m.config.control_period
        self._V = np.zeros((N, m.n_v))
        self._out = np.zeros((N, m.samples[0].step.shape[0]))
        self._k = np.zeros(N, dtype=np.int64)
        self._sample = np.zeros(N, dtype=np.int64)
        self._noisy = bool(np.any(np.asarray(m.config.noise_std) > 0))
        rows = min(NOISE_BLOCK, m.config.horizon_steps + 1)
        self._noise = np.zeros((N, rows, m.n_y)) if self._noisy else None
        self._noise_start = np.zeros(N, dtype=np.int64)
        self._y = np.zeros((N, m.n_y))
        self._needs_reset = np.zeros(N, dtype=bool)
        self._rngs: list[np.random.Generator] = [seeding.np_random(None)[0] for _ in range(N)]
        self._started = False

    def _start(self, i: int, ep: Episode) -> None:
        m = self.model
        self._V[i] = 0.0
        self._V[i, : m.n] = ep.x0
        self._k[i] = 0
        self._sample[i] = ep.sample
        if self._noisy:
            self._noise[i, : ep.noise.shape[0]] = ep.noise
            self._noise_start[i] = 0
        self._y[i] = m.samples[ep.sample].measure @ ep.x0

    def _observe(self) -> np.ndarray:
        m = self.model
        if self._state_obs:
            return self._V[:, : m.n + m.n_m].copy()
        y = self._y
        if self._noisy:
            idx = self._k - self._noise_start
            for i in np.flatnonzero(idx >= self._noise.shape[1]):  # the next block
                block = noise_block(m, self._rngs[i], int(self._k[i]))
                self._noise[i, : block.shape[0]] = block
                self._noise_start[i] = self._k[i]
                idx[i] = 0
            y = y + self._noise[np.arange(self.num_envs), idx]
        return np.minimum(np.maximum(y, -self._bound), self._bound)

    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every sub-environment.

        Parameters
        ----------
        seed : int or list, optional
            An int s seeds sub-environment i with s + i; a list gives one seed (or None)
            per sub-environment.
        options : dict, optional
            As :meth:`BladeEnv.reset`, applied to every sub-environment.

        Returns
        -------
        observations : ndarray, (num_envs, ...)
        info : dict of arrays
        """
        N = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * N
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(N)]
        else:
            seeds = list(seed)
            if len(seeds) != N:
                raise ParameterError("seed", f"must be an int or {N} seeds", seed)
        for i, s in enumerate(seeds):
            if s is not None or not self._started:
                self._rngs[i] = seeding.np_random(s)[0]
            self._start(i, draw_episode(self.model, self._rngs[i], options))
        self._started = True
        self._needs_reset[:] = False
        return self._observe(), self._info(np.zeros((N, self.model.n_u)), np.zeros(N, bool))

    def _info(self, u: np.ndarray, saturated: np.ndarray) -> dict[str, Any]:
        m = self.model
        S = self._V[:, : m.n]
        E = np.empty(self.num_envs)
        X = np.empty(self.num_envs)
        z = np.empty(self.num_envs)
        for s in np.unique(self._sample):
            idx = self._sample == s
            ps = m.samples[s]
            E[idx] = ps.energy(S[idx])
            X[idx], z[idx] = (S[idx] @ ps.readout.T).T
        return {"t": self._k * self._h, "energy": E, "tip_displacement": X, "disk_speed": z,
                "input": u.copy(), "saturated": saturated.copy(),
                "plant_sample": self._sample.copy()}

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                          dict[str, Any]]:
        """Step every sub-environment by one control period (module docstring).

        Parameters
        ----------
        actions : array_like, (num_envs, n_u)
            The inputs (clipped to the action box).

        Returns
        -------
        observations, rewards, terminations, truncations, info
        """
        if not self._started:
            raise ParameterError("reset", "call reset() before step()")
        m = self.model
        N, n, nm, ny = self.num_envs, m.n, m.n_m, m.n_y
        a = np.asarray(actions, dtype=float).reshape(N, m.n_u)
        if not np.isfinite(a).all():
            raise ParameterError("actions", "must be finite", actions)
        u = np.minimum(np.maximum(a, -self._u_max), self._u_max)
        saturated = (u != a).any(axis=1)
        V, out = self._V, self._out
        V[:, n + nm:] = u
        if len(m.samples) == 1:
            np.dot(V, m.samples[0].step_T, out=out)
        else:
            for s in np.unique(self._sample):
                idx = np.flatnonzero(self._sample == s)
                out[idx] = V[idx] @ m.samples[s].step_T
        V[:, :n] = out[:, :n]
        if nm:
            V[:, n:n + nm] = u
        self._y[:] = out[:, n:n + ny]
        r = out[:, n + ny + 2:]
        E = np.einsum("ij,ij->i", r, r)
        self._k += 1
        w = m.reward
        rewards = -self._h * (w.energy * E + w.effort * np.einsum("ij,ij->i", u, u))
        terminated = ~((self._limit >= E) & (np.abs(self._y) <= self._bound).all(axis=1))
        truncated = ~terminated & (self._k >= m.config.horizon_steps)
        if terminated.any():  # the blow-up penalty (BladeEnv)
            left = m.config.horizon_steps - self._k[terminated] + 1
            rewards[terminated] = -self._h * w.energy * self._limit * left
        info = {"t": self._k * self._h, "energy": E, "tip_displacement": out[:, n + ny].copy(),
                "disk_speed": out[:, n + ny + 1].copy(), "input": u,
                "saturated": saturated, "plant_sample": self._sample.copy()}
        resets = np.flatnonzero(self._needs_reset)
        for i in resets:  # NEXT_STEP autoreset: the action is ignored
            self._start(i, draw_episode(m, self._rngs[i], None))
            rewards[i] = 0.0
            terminated[i] = truncated[i] = False
        obs = self._observe()
        if terminated.any():
            obs = np.nan_to_num(obs, nan=0.0, posinf=np.finfo(float).max,
                                neginf=-np.finfo(float).max)
            rewards = np.where(np.isfinite(rewards), rewards, -np.finfo(float).max)
        self._needs_reset = terminated | truncated
        return obs, rewards, terminated, truncated, info


__all__ = ["BladeVectorEnv"]
