"""Policies evaluated on the same seeded episodes: a table and a figure (``thermobeam gym-eval``).

Every policy runs the episodes of seeds ``seed, seed + 1, ..., seed + N - 1`` (the same plant
samples, initial states and measurement noise for every policy: an episode's draw does not
depend on the observation kind) in one :class:`~thermobeam.gym.vector.BladeVectorEnv` of N
sub-environments, for the horizon.  Per episode (:class:`EpisodeResult`): the return (sum of
rewards, the blow-up penalty included), the final energy over the initial one, the peak
|input| of each input, whether it terminated (blew up: the plant, or the policy's own
state, whose non-finite action ends the episode with the blow-up penalty), and whether it is
*stable*: not terminated and with a final energy below the initial one.  Per policy
(:class:`PolicySummary`): their means, the largest peak input and the fraction stable.
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from thermobeam._core.validation import integer
from thermobeam.errors import ParameterError
from thermobeam.gym.model import SampledModel
from thermobeam.gym.policies import Policy
from thermobeam.gym.vector import BladeVectorEnv
from thermobeam.io.records import Record


@dataclass(frozen=True)
class EpisodeResult(Record):
    """One episode of one policy (module docstring).

    Parameters
    ----------
    policy : str
        The policy's name.
    seed : int
        The episode's seed.
    episode_return : float
        Sum of the rewards.
    final_energy_ratio : float
        E at the episode's last step over E0.
    peak_input : tuple of float
        max |u_i| over the episode, per input (its unit).
    steps : int
        Steps taken.
    terminated : bool
        Whether it blew up.
    stable : bool
        Not terminated and final energy below the initial.
    """

    policy: str
    seed: int
    episode_return: float
    final_energy_ratio: float
    peak_input: tuple[float, ...]
    steps: int
    terminated: bool
    stable: bool


@dataclass(frozen=True)
class PolicySummary(Record):
    """A policy over the episodes (module docstring).

    Parameters
    ----------
    policy : str
        The policy's name.
    episodes : int
        How many.
    mean_return, std_return : float
        Of the returns.
    mean_final_energy_ratio : float
        Geometric mean of E_final / E0.
    peak_input : tuple of float
        The largest peak |u_i| over the episodes, per input.
    fraction_stable : float
        Fraction of stable episodes.
    """

    policy: str
    episodes: int
    mean_return: float
    std_return: float
    mean_final_energy_ratio: float
    peak_input: tuple[float, ...]
    fraction_stable: float


@dataclass(frozen=True, eq=False)
class Rollout:
    """A batch of episodes of one policy: per step ``t`` (steps,), ``tip`` and ``energy``
    (steps + 1, N) from the initial state on (NaN after an episode's end), and the
    :class:`EpisodeResult` of each."""

    t: np.ndarray
    tip: np.ndarray
    energy: np.ndarray
    results: tuple[EpisodeResult, ...]


@dataclass(frozen=True, eq=False)
class Evaluation:
    """Every policy on the same episodes (module docstring).

    Parameters
    ----------
    seeds : tuple of int
        The episodes' seeds.
    summaries : tuple of PolicySummary
        One per policy, in the order given.
    rollouts : dict of str to Rollout
        The episodes of each policy.
    initial_energy : float
        E0 [E I/L].
    """

    seeds: tuple[int, ...]
    summaries: tuple[PolicySummary, ...]
    rollouts: dict[str, Rollout]
    initial_energy: float

    def table_markdown(self) -> str:
        """The summary as a Markdown table."""
        head = ("| policy | mean return (std) | final E / E0 (geometric mean) | peak abs(u) "
                "| fraction stable |\n|---|---|---|---|---|\n")
        rows = [f"| {s.policy} | {s.mean_return:.4g} ({s.std_return:.2g}) | "
                f"{s.mean_final_energy_ratio:.3g} | "
                f"{', '.join(f'{p:.3g}' for p in s.peak_input)} | {s.fraction_stable:.2f} |"
                for s in self.summaries]
        return head + "\n".join(rows) + "\n"

    def table_csv(self) -> str:
        """The episodes as CSV (one row per policy and episode)."""
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(["policy", "seed", "return", "final_energy_ratio", "peak_input", "steps",
                    "terminated", "stable"])
        for ro in self.rollouts.values():
            for r in ro.results:
                w.writerow([r.policy, r.seed, f"{r.episode_return:.17g}",
                            f"{r.final_energy_ratio:.17g}",
                            " ".join(f"{p:.17g}" for p in r.peak_input), r.steps,
                            int(r.terminated), int(r.stable)])
        return buf.getvalue()

    def to_json(self) -> str:
        """Summaries and episodes as JSON."""
        return json.dumps({"seeds": list(self.seeds), "initial_energy": self.initial_energy,
                           "summaries": [s.to_dict() for s in self.summaries],
                           "episodes": [r.to_dict() for ro in self.rollouts.values()
                                        for r in ro.results]}, indent=2)

    def figure(self, path: str | Path) -> Path:
        """The tip displacement and energy of the first episode of every policy, and each
        policy's final energies (PNG, matplotlib Agg).

        Parameters
        ----------
        path : str or Path
            The ``.png`` file written.

        Returns
        -------
        Path
        """
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(figsize=(11, 3.4))
        FigureCanvasAgg(fig)
        ax1, ax2, ax3 = fig.subplots(1, 3)
        for i, (name, ro) in enumerate(self.rollouts.items()):
            t = np.r_[0.0, ro.t]
            ax1.plot(t, ro.tip[:, 0], label=name, color=f"C{i}")
            ax2.semilogy(t, ro.energy[:, 0] / self.initial_energy, color=f"C{i}")
            ratios = [r.final_energy_ratio for r in ro.results]
            ax3.semilogy(np.full(len(ratios), i), ratios, "o", color=f"C{i}", alpha=0.6)
        ax1.set(xlabel="t [1/omega0]", ylabel="tip X [L*]", title=f"seed {self.seeds[0]}")
        ax1.legend(fontsize=7)
        ax2.set(xlabel="t [1/omega0]", ylabel="E / E0")
        ax3.set(xticks=range(len(self.rollouts)), ylabel="final E / E0",
                title=f"{len(self.seeds)} episodes")
        ax3.set_xticklabels(list(self.rollouts), rotation=30, fontsize=7)
        fig.tight_layout()
        path = Path(path)
        fig.savefig(path, dpi=100)
        return path


def rollout(policy: Policy, model: SampledModel, seeds: list[int] | tuple[int, ...]) -> Rollout:
    """Run ``policy`` on the episodes of ``seeds`` (one sub-environment each) for the horizon.

    Parameters
    ----------
    policy : Policy
        The policy (reset here to ``len(seeds)`` environments).
    model : SampledModel
        The environment's model (its observation switched to what the policy reads).
    seeds : sequence of int
        One seed per episode.

    Returns
    -------
    Rollout
    """
    seeds = [integer("seeds", s, minimum=0) for s in seeds]
    if not seeds:
        raise ParameterError("episodes", "must be >= 1")
    if policy.n_u != model.n_u:
        raise ParameterError("policy", f"has {policy.n_u} inputs, the environment {model.n_u}",
                             policy.name)
    cfg = model.config
    if policy.observation is not cfg.observation:
        model = replace(model, config=replace(cfg, observation=policy.observation))
    venv = BladeVectorEnv(len(seeds), sampled=model)
    N, T = len(seeds), cfg.horizon_steps
    obs, info = venv.reset(seed=list(seeds))
    policy.reset(N)
    tip = np.full((T + 1, N), np.nan)
    energy = np.full((T + 1, N), np.nan)
    tip[0], energy[0] = info["tip_displacement"], info["energy"]
    ret = np.zeros(N)
    peak = np.zeros((N, model.n_u))
    alive = np.ones(N, dtype=bool)
    steps = np.zeros(N, dtype=np.int64)
    terminated_any = np.zeros(N, dtype=bool)
    last_E = energy[0].copy()
    for k in range(T):
        with np.errstate(over="ignore", invalid="ignore"):
            action = np.array(policy.act(obs), dtype=float)
        # A policy whose own state blew up (an unstable observer) ends its episode as a
        # blow-up; ended episodes get zero actions (their policy state is no longer used).
        broken = alive & ~np.isfinite(action).all(axis=1)
        action[~alive | broken] = 0.0
        obs, r, term, trunc, info = venv.step(action)
        term = term | broken
        if broken.any():
            r[broken] = -cfg.control_period * model.reward.energy * cfg.blow_up**2 \
                * model.initial_energy * (T - k)
        a = alive
        ret[a] += r[a]
        peak[a] = np.maximum(peak[a], np.abs(info["input"][a]))
        tip[k + 1, a] = info["tip_displacement"][a]
        energy[k + 1, a] = info["energy"][a]
        last_E[a] = info["energy"][a]
        steps[a] += 1
        terminated_any |= a & term
        alive = a & ~(term | trunc)
        if not alive.any():
            break
    E0 = model.initial_energy
    results = tuple(
        EpisodeResult(policy.name, s, float(ret[i]), float(last_E[i] / E0),
                      tuple(float(p) for p in peak[i]), int(steps[i]),
                      bool(terminated_any[i]),
                      bool(not terminated_any[i] and last_E[i] < energy[0, i]))
        for i, s in enumerate(seeds))
    return Rollout(np.arange(1, T + 1) * cfg.control_period, tip, energy, results)


def summarise(name: str, results: tuple[EpisodeResult, ...]) -> PolicySummary:
    """The :class:`PolicySummary` of a policy's episodes.

    Parameters
    ----------
    name : str
        The policy's name.
    results : tuple of EpisodeResult
        Its episodes.

    Returns
    -------
    PolicySummary
    """
    R = np.array([r.episode_return for r in results])
    ratios = np.array([r.final_energy_ratio for r in results])
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        gm = float(np.exp(np.mean(np.log(np.maximum(ratios, 1e-300)))))
    peak = tuple(float(p) for p in np.max([r.peak_input for r in results], axis=0))
    return PolicySummary(name, len(results), float(R.mean()), float(R.std()), gm, peak,
                         float(np.mean([r.stable for r in results])))


def evaluate(policies: list[Policy], model: SampledModel, episodes: int, seed: int = 0
             ) -> Evaluation:
    """Every policy on the same ``episodes`` seeded episodes (module docstring).

    Parameters
    ----------
    policies : list of Policy
        The policies (distinct names).
    model : SampledModel
        The environment's model.
    episodes : int
        N >= 1.
    seed : int
        The first seed (>= 0); episode i has seed ``seed + i``.

    Returns
    -------
    Evaluation
    """
    N = integer("episodes", episodes, minimum=1)
    s0 = integer("seed", seed, minimum=0)
    names = [p.name for p in policies]
    if len(set(names)) != len(names):
        raise ParameterError("policies", "must have distinct names", names)
    seeds = tuple(range(s0, s0 + N))
    rollouts = {p.name: rollout(p, model, seeds) for p in policies}
    summaries = tuple(summarise(n, ro.results) for n, ro in rollouts.items())
    return Evaluation(seeds, summaries, rollouts, model.initial_energy)


__all__ = ["EpisodeResult", "Evaluation", "PolicySummary", "Rollout", "evaluate", "rollout",
           "summarise"]
