"""The Gymnasium environments of the blade (thermobeam.gym), against independent truths.

* The exact step against a Radau solve of the continuous plant with the delayed, held input.
* The trajectories under the baseline policies against the library's simulation of the same
  loop with the same sampling: ``thermobeam simulate --control-period`` (its entry
  ``thermobeam.robustness.implemented.simulate_implemented``, through
  ``thermobeam.robustness.loops.simulate_loop``)
  and ``thermobeam.digital.lqg.simulate`` for the digital LQG, to 1e-10 relative.
* Gymnasium's ``check_env`` on every registered id; seeding; fresh arrays; the vector
  environment against single environments; option errors naming the option; ``gym-eval``.
"""

from __future__ import annotations

import subprocess
import sys
import warnings
from dataclasses import replace

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy.integrate import solve_ivp

import thermobeam as tb
import thermobeam.gym as tg
from thermobeam.cli import main
from thermobeam.design.observer import measurement_map
from thermobeam.digital import lqg as dg
from thermobeam.digital import robust as rb
from thermobeam.errors import ParameterError
from thermobeam.gym.env import BladeEnv, StepInfo
from thermobeam.gym.evaluate import evaluate
from thermobeam.gym.policies import make_policy, robust_digital
from thermobeam.gym.search import ARSSettings, augmented_random_search
from thermobeam.gym.vector import BladeVectorEnv
from thermobeam.plant.physics import Reconstruction
from thermobeam.robustness.implemented import loop_implementation, simulate_implemented
from thermobeam.robustness.loops import Implementation, LinearLoop, simulate_loop
from thermobeam.runs.run import design_loop, initial_loop_state

H_SLENDER = 1e-4
STEPS = 200


def small_paper(nx: int = 32, t_final: float = STEPS * H_SLENDER):
    return tb.load_preset("paper").with_overrides({
        "design": {"kernel_nx": 48, "observer_nx": 8},
        "simulation": {"nx": nx, "t_final": t_final, "dt_out": 10 * H_SLENDER,
                       "method": "expm"}})


@pytest.fixture(scope="module")
def paper():
    sc = small_paper()
    model = tg.build_model(tg.env_config(scenario=sc, control_period=H_SLENDER,
                                         horizon=STEPS * H_SLENDER, observation="state",
                                         blow_up=1e12))
    return sc, model


@pytest.fixture(scope="module")
def real():
    return tg.make_model("thermobeam/RealBlade-v0", nx=24, horizon=4.0)


def with_observation(model, kind: str):
    return replace(model, config=replace(model.config, observation=tg.ObservationKind(kind)))


def run_policy(model, policy, x0, steps, every=1):
    """Plant states x_0, x_every, ... of an episode from x0 under ``policy``, and the inputs."""
    env = BladeEnv(sampled=model)
    obs, _ = env.reset(seed=0, options={"state": x0})
    policy.reset(1)
    xs, us = [env.state], []
    for k in range(steps):
        u = policy(obs)
        obs, _, terminated, _, _ = env.step(u)
        us.append(u)
        if (k + 1) % every == 0:
            xs.append(env.state)
        assert not terminated
    return np.array(xs), np.array(us)


def relative_error(a: np.ndarray, b: np.ndarray) -> float:
    """max over times of max|a - b| / max|b|."""
    return float((np.abs(a - b).max(axis=1) / np.abs(b).max(axis=1)).max())


# --- the exact step ---------------------------------------------------------------------------


def test_step_is_the_held_delayed_input_of_the_continuous_plant():
    # Truth: Radau on x' = A x + B u with u = m_k on [0, du) and u_k on [du, h), the sample
    # taken at h - dy (a switch inside the period, a sample after it).
    h, du, dy = 0.1, 0.04, 0.03
    m = tg.make_model("thermobeam/RealBlade-v0", nx=16, input_delay=du, measurement_delay=dy,
                      noise_std=0.0)
    A, B, C = m.nominal.A, m.nominal.B, m.nominal.C
    env = BladeEnv(sampled=m)
    env.reset(seed=4)
    rng = np.random.default_rng(1)
    x = env.state
    prev = np.zeros(m.n_u)
    for _ in range(3):
        u = 0.01 * rng.standard_normal(m.n_u)
        _, _, _, _, info = env.step(u)

        def rhs(t, s, w):
            return A @ s + B @ w

        opts = {"method": "Radau", "jac": A, "rtol": 1e-11, "atol": 1e-15}
        a = solve_ivp(rhs, (0, du), x, args=(prev,), **opts).y[:, -1]
        b = solve_ivp(rhs, (du, h), a, args=(u,), dense_output=True, **opts)
        x_true, y_true = b.y[:, -1], C @ b.sol(h - dy)
        assert np.abs(env.state - x_true).max() <= 1e-7 * np.abs(x_true).max()
        assert np.abs(info["measurement"] - y_true).max() <= 1e-7 * np.abs(y_true).max()
        x, prev = x_true, u


def test_energy_and_physical_info_are_the_library_quantities(paper):
    sc, model = paper
    env = BladeEnv(sampled=model)
    obs, info = env.reset(seed=2)
    Q = Reconstruction(sc.blade, model.plant).energy_matrix  # E_model = S^T M S
    u = np.array([3.0])
    obs, r, _, _, info = env.step(u)
    x = env.state
    E = float(x @ Q @ x)
    assert info["energy"] == pytest.approx(E, rel=1e-10)
    w = model.reward
    assert r == pytest.approx(-H_SLENDER * (w.energy * E + w.effort * 9.0), rel=1e-10)
    assert w.energy == pytest.approx(1.0 / model.initial_energy)
    b = sc.blade
    assert info["energy_J"] == pytest.approx(E * b.EI / b.params.L, rel=1e-12)
    assert info["input_Nm"][0] == pytest.approx(3.0 * 0.5 * b.params.J * b.omega0**2)
    assert info["tip_displacement"] == pytest.approx(float(model.plant.E_X[0] @ x), rel=1e-10)
    np.testing.assert_allclose(obs, x, rtol=0, atol=0)  # the state observation: exact
    assert sorted(info) == sorted(StepInfo.__dataclass_fields__)


# --- Gymnasium's conventions ------------------------------------------------------------------


@pytest.mark.parametrize("env_id", sorted(tg.ENV_IDS))
def test_check_env_passes_for_every_registered_id(env_id):
    env = gymnasium.make(env_id, render_mode="rgb_array")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    # Gymnasium's one recommendation for a Box action space of physical bounds other than
    # [-1, 1] (the slender blade's U_g limit): a hint, not a failed check (docs/gym.md:
    # gymnasium.wrappers.RescaleAction normalises it).
    hint = "we recommend using a symmetric and normalized space"
    assert not [str(w.message) for w in caught if hint not in str(w.message)]
    assert env.unwrapped.observation_space.dtype == np.float64
    assert np.all(np.isfinite(env.unwrapped.action_space.high))


def test_seeded_resets_are_deterministic_and_arrays_fresh(real):
    env = BladeEnv(sampled=real)
    o1, _ = env.reset(seed=7)
    ep1 = env.episode
    o1_kept = o1.copy()
    o1[:] = 1e9  # the caller's array: the environment must not see it
    a = np.array([0.01, -0.02])
    s1 = [env.step(a)[0] for _ in range(3)]
    o2, _ = env.reset(seed=7)
    np.testing.assert_array_equal(o2, o1_kept)
    np.testing.assert_array_equal(env.episode.x0, ep1.x0)
    np.testing.assert_array_equal(env.episode.noise, ep1.noise)
    assert ep1.noise.shape == (41, 3)  # the whole episode's noise (one block)
    s2 = [env.step(a)[0] for _ in range(3)]
    np.testing.assert_array_equal(np.array(s1), np.array(s2))
    o3, _ = env.reset(seed=8)
    assert not np.array_equal(o3, o1_kept)
    # state observations are copies, not views of the environment's state
    envs = BladeEnv(sampled=with_observation(real, "state"))
    obs, info = envs.reset(seed=1)
    assert not np.shares_memory(obs, envs._v)
    obs[:] = 0.0
    assert np.any(envs.state != 0.0)
    assert not np.shares_memory(info["input"], envs._v)


def test_vector_env_equals_single_envs_and_autoresets_next_step(real):
    m = replace(real, config=replace(real.config, horizon_steps=3))
    venv = BladeVectorEnv(4, sampled=m)
    assert venv.metadata["autoreset_mode"] is gymnasium.vector.AutoresetMode.NEXT_STEP
    singles = [BladeEnv(sampled=m) for _ in range(4)]
    obs, _ = venv.reset(seed=10)
    first = [e.reset(seed=10 + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_array_equal(obs, np.array(first))
    rng = np.random.default_rng(0)
    for _ in range(3):
        act = 0.01 * rng.standard_normal((4, m.n_u))
        obs, rew, term, trunc, _ = venv.step(act)
        ref = [e.step(a) for e, a in zip(singles, act, strict=True)]
        np.testing.assert_allclose(obs, np.array([r[0] for r in ref]), rtol=1e-12, atol=0)
        np.testing.assert_allclose(rew, [r[1] for r in ref], rtol=1e-12)
    assert trunc.all() and not term.any()
    obs, rew, term, trunc, _ = venv.step(np.zeros((4, m.n_u)))  # the autoreset step
    np.testing.assert_array_equal(rew, 0.0)
    assert not (term.any() or trunc.any())
    np.testing.assert_array_equal(obs, np.array([e.reset()[0] for e in singles]))


def test_make_vec_uses_the_vector_entry_point():
    venv = gymnasium.make_vec("thermobeam/RealBlade-v0", num_envs=2,
                              vectorization_mode="vector_entry_point", nx=16)
    assert isinstance(venv.unwrapped, BladeVectorEnv)
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (2, 3) and venv.action_space.shape == (2, 2)


def test_render_draws_the_beam_and_the_tip_history(real):
    env = BladeEnv(render_mode="rgb_array", sampled=real)
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.zeros(2))
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert img.std() > 10  # not a blank canvas
    assert real.shape_map is not None
    # the drawn displacement is the tip displacement at x = 0
    x = env.state
    assert (real.shape_map @ x)[0] == pytest.approx(float(real.nominal.readout[0] @ x))


def test_termination_on_blow_up_truncation_at_the_horizon(real):
    env = BladeEnv(sampled=real)
    env.reset(seed=0)
    flags = [env.step(np.zeros(2))[2:4] for _ in range(40)]
    assert flags[-1] == (False, True) and not any(t for t, _ in flags)
    with pytest.raises(ParameterError, match="reset"):
        env.step(np.zeros(2))
    short = BladeEnv(sampled=replace(real, config=replace(real.config, blow_up=3.0,
                                                        horizon_steps=10**4)))
    short.reset(seed=0)
    steps = 0
    while True:
        _, r, terminated, truncated, _ = short.step(np.zeros(2))
        steps += 1
        if terminated or truncated:
            break
    assert terminated and not truncated and steps < 10**4
    # the blow-up penalty: the energy held at the limit for the rest of the horizon
    w = real.reward
    assert r == pytest.approx(-0.1 * w.energy * 9.0 * real.initial_energy * (10**4 - steps + 1))


def test_measurement_noise_has_the_given_std_over_blocks():
    from thermobeam.gym.env import NOISE_BLOCK

    std = np.array([1e-4, 2e-4, 3e-4])
    m = tg.make_model("thermobeam/RealBlade-v0", nx=16, noise_std=std, horizon=250.0,
                      blow_up=1e30)
    env = BladeEnv(sampled=m)
    venv = BladeVectorEnv(2, sampled=m)
    env.reset(seed=5)
    vobs, _ = venv.reset(seed=[5, 6])
    d = []
    for k in range(2 * NOISE_BLOCK + 10):  # past the first blocks of noise
        obs, _, _, _, info = env.step(np.zeros(2))
        vobs, *_ = venv.step(np.zeros((2, 2)))
        np.testing.assert_allclose(vobs[0], obs, rtol=1e-9, atol=0)
        if k < 400:  # before the open loop's growth swamps the noise in the rounding
            d.append(obs - info["measurement"])
    ratio = np.std(d, axis=0) / std
    assert np.all((ratio > 0.85) & (ratio < 1.15))


def test_mismatch_draws_one_precomputed_plant_per_episode():
    m = tg.make_model("thermobeam/RealBlade-v0", nx=16, mismatch={"E": 0.05, "rho": 0.05},
                      mismatch_samples=3, mismatch_seed=2)
    assert len(m.samples) == 3
    for s in m.samples:
        assert set(s.deltas) == {"E", "rho"} and max(map(abs, s.deltas.values())) <= 0.05
    assert not np.allclose(m.samples[0].step, m.samples[1].step)
    # the first sample is the changed blade, sampled at the period in its own time
    s0 = m.samples[0]
    b = m.config.scenario.blade.params
    changed = m.config.scenario.with_overrides({"blade": {
        "E": b.E * (1 + s0.deltas["E"]), "rho": b.rho * (1 + s0.deltas["rho"])}})
    p, factor = dg.plant_in_units_of(changed, m.config.scenario, 16,
                                     inputs=m.config.inputs, sensors=m.config.sensors)
    Phi = dg.sample(p, 0.1 * factor).Phi
    assert np.abs(s0.step[: m.n, : m.n] - Phi).max() <= 1e-9 * np.abs(Phi).max()
    env = BladeEnv(sampled=m)
    drawn = {env.reset(seed=s)[1]["plant_sample"] for s in range(12)}
    assert drawn == {0, 1, 2}
    assert env.reset(seed=3, options={"sample": 1})[1]["mismatch"] == m.samples[1].deltas


@pytest.mark.parametrize(("options", "name"), [
    ({"control_period": -1.0}, "control_period"),
    ({"input_delay": 0.2}, "input_delay"),
    ({"measurement_delay": "x"}, "measurement_delay"),
    ({"noise_std": [1e-5, 1e-5]}, "noise_std"),
    ({"u_max": 0.0}, "u_max"),
    ({"observation": "pixels"}, "observation"),
    ({"mismatch": {"Q9": 0.1}}, "mismatch.Q9"),
    ({"mismatch": {"E": 0.9}}, "mismatch.E"),
    ({"blow_up": 1.0}, "blow_up"),
    ({"horizn": 3.0}, "horizn"),
    ({"sensors": ["tip", "tip"]}, "sensors"),
])
def test_bad_options_name_the_option(options, name):
    with pytest.raises(ParameterError) as exc:
        tg.env_config(**{**tg.ENV_IDS["thermobeam/RealBlade-v0"], **options})
    assert exc.value.parameter == name
    assert "\n" not in str(exc.value)
    if name == "horizn":
        assert "did you mean 'horizon'" in str(exc.value)


# --- the consistency test ---------------------------------------------------------------------


@pytest.mark.parametrize("loop", ["state-feedback", "output-feedback"])
def test_trajectory_equals_thermobeam_simulate(paper, loop):
    # thermobeam simulate --loop LOOP --control-period 1e-4 (simulate_implemented: the law
    # held, the measurements sampled on the same clock, the paper's zero-order hold).
    sc, model = paper
    res = simulate_implemented(sc, loop, loop_implementation(loop, control_period=H_SLENDER))
    design = design_loop(sc, loop)
    z0 = initial_loop_state(sc, design)
    n = model.n
    if loop == "state-feedback":
        policy, m = make_policy("state-feedback", model), model
    else:
        m = with_observation(model, "measurements")
        policy = make_policy("output-feedback", m, hold="zero-order", initial=z0[:n] + z0[n:])
    xs, us = run_policy(m, policy, z0[:n], STEPS, every=10)
    S = res.trajectory.S
    assert S.shape == xs.shape
    assert relative_error(xs, S) < 1e-10
    assert np.max(np.abs(us[9::10, 0] - res.trajectory.U[1:])) < 1e-10 * np.abs(us).max()


def test_trajectory_equals_thermobeam_simulate_on_the_default_grid():
    # the paper's preset on its own grid, nx 160 (the heat rows of the loop matrix reach
    # 7e12 there: both propagators take the exponential of the balanced matrix)
    sc = tb.load_preset("paper").with_overrides({"simulation": {
        "t_final": STEPS * H_SLENDER, "dt_out": 10 * H_SLENDER, "method": "expm"}})
    model = tg.build_model(tg.env_config(scenario=sc, control_period=H_SLENDER,
                                         horizon=STEPS * H_SLENDER, observation="state",
                                         blow_up=1e12))
    assert model.config.nx == 160
    res = simulate_implemented(sc, "state-feedback",
                               loop_implementation("state-feedback", control_period=H_SLENDER))
    z0 = initial_loop_state(sc, design_loop(sc, "state-feedback"))
    xs, _ = run_policy(model, make_policy("state-feedback", model), z0[:model.n], STEPS,
                       every=10)
    error = relative_error(xs, res.trajectory.S)
    print(f"environment against simulate on nx 160: {error:.2e} relative")  # docs/gym.md
    assert error < 1e-10


@pytest.mark.parametrize("kind", ["output-feedback-predictor", "lqr", "lqg"])
def test_baseline_trajectories_equal_the_library_loop(paper, kind):
    # The same loops as thermobeam.robustness.loops.LinearLoop (the atlas's baselines; the predictor
    # hold of docs/robustness.md §4) through simulate_loop, the engine of thermobeam simulate.
    from thermobeam.robustness.baselines import kalman_observer, lqr_feedback

    sc, model = paper
    plant = model.plant
    C = measurement_map(plant)
    z0 = initial_loop_state(sc, design_loop(sc, "state-feedback"))
    n = model.n
    m = with_observation(model, "measurements")
    if kind == "output-feedback-predictor":
        d = design_loop(sc, "output-feedback")
        lp = LinearLoop.from_design(d).with_options(measurement_hold="predictor")
        z0 = initial_loop_state(sc, d)
        policy = make_policy("output-feedback", m, hold="predictor", initial=z0[:n] + z0[n:])
    else:
        law = lqr_feedback(plant, decay_rate=1.0)
        keep = np.r_[0: plant.layout.d.start]
        if kind == "lqr":
            lp = LinearLoop("lqr", plant.A, plant.B, C, law.F, keep)
            policy, m = make_policy("lqr", model), model
        else:
            p2 = float(np.asarray(plant.system.p2)[0, 0])
            obs = kalman_observer(plant, decay_rate=2.0, V=[1.0, 1.0, p2**2])
            lp = LinearLoop("lqg", plant.A, plant.B, C, law.F, keep, L=obs.L,
                            A_o=plant.A - obs.L @ C).with_options(measurement_hold="predictor")
            z0 = np.r_[z0, np.zeros(n)]  # the estimate starts at the true state
            policy = make_policy("lqg", m, initial=z0[:n])
    impl = Implementation(control_period=H_SLENDER,
                          measurement_period=H_SLENDER if lp.has_observer else None)
    tr = simulate_loop(lp, impl, z0, STEPS * H_SLENDER, step=H_SLENDER, outputs=STEPS)
    xs, _ = run_policy(m, policy, z0[:n], STEPS)
    assert relative_error(xs, tr.z[:, :n]) < 1e-10


def test_digital_lqg_trajectory_equals_digital_simulate(real):
    m = replace(real, config=replace(real.config, noise_std=(0.0,) * 3))
    policy = make_policy("lqg", m)
    x0 = dg.low_mode_state(real.plant)
    tr = dg.simulate(policy.ctrl, x0, 4.0, substeps=2)
    xs, us = run_policy(m, policy, x0, 40)
    X = xs @ real.nominal.readout[0]
    ref = tr.X[::2]
    assert np.abs(X - ref).max() < 1e-10 * np.abs(ref).max()
    assert np.abs(us - tr.u[2::2]).max() < 1e-10 * np.abs(us).max()


def test_best_policy_on_the_real_blade_is_the_robust_controller_and_equals_digital_simulate(
        real):
    # independent truth: digital.simulate's loop (the plant between samples by sub-step
    # exponentials, the measurement read from the simulated state) with the stored controller
    m = replace(real, config=replace(real.config, noise_std=(0.0,) * 3))
    policy = make_policy("best", m)
    stored = rb.load_design(m.config.scenario).controller
    np.testing.assert_array_equal(policy.ctrl.F, stored.F)
    x0 = dg.low_mode_state(real.plant)
    tr = dg.simulate(policy.ctrl, x0, 4.0, plant=real.plant, substeps=2)
    xs, us = run_policy(m, policy, x0, 40)
    X = xs @ real.nominal.readout[0]
    ref = tr.X[::2]
    assert np.abs(X - ref).max() < 1e-10 * np.abs(ref).max()
    assert np.abs(us - tr.u[2::2]).max() < 1e-10 * np.abs(us).max()


def test_best_policy_off_the_stored_clock_is_the_digital_lqg(real):
    m = replace(real, config=replace(real.config, control_period=0.09, input_delay=0.04,
                                     measurement_delay=0.04))
    assert robust_digital(m) is None
    policy = make_policy("best", m)
    np.testing.assert_array_equal(policy.ctrl.F, make_policy("lqg", m).ctrl.F)


# --- evaluation, learning, command line -------------------------------------------------------


def test_evaluation_on_the_same_episodes(real):
    m = replace(real, config=replace(real.config, horizon_steps=300))
    pols = [make_policy(k, m) for k in ("zero", "lqr", "lqg")]
    ev = evaluate(pols, m, 3, seed=0)
    by = {s.policy: s for s in ev.summaries}
    assert by["lqg"].fraction_stable == 1.0 and by["lqr"].fraction_stable == 1.0
    assert by["lqg"].mean_return > by["zero"].mean_return
    assert by["zero"].peak_input == (0.0, 0.0)
    # the same initial energy in every policy's episodes (the same draws)
    e0 = {name: ro.energy[0] for name, ro in ev.rollouts.items()}
    np.testing.assert_array_equal(e0["zero"], e0["lqg"])
    assert "| lqg |" in ev.table_markdown() and ev.table_csv().count("\n") == 10


def test_random_search_is_deterministic_and_returns_a_linear_policy(real):
    s = ARSSettings(iterations=3, directions=2, top=1)
    a = augmented_random_search(real, s, seed=3)
    b = augmented_random_search(real, s, seed=3)
    np.testing.assert_array_equal(a.K, b.K)
    assert a.K.shape == (2, 3) and np.all(np.isfinite(a.history)) and np.any(a.K != 0)
    u = a.policy(np.ones(3))
    np.testing.assert_allclose(u, (a.K @ (1.0 / real.measurement_scale)) * 1.0)


def test_gym_eval_writes_the_table_and_figure(tmp_path, capsys):
    out = tmp_path / "ev"
    code = main(["gym-eval", "--env", "thermobeam/RealBlade-v0", "--nx", "16", "--episodes",
                 "2", "--horizon", "1", "--policies", "zero", "lqg", "--out", str(out)])
    assert code == 0
    assert {p.name for p in out.iterdir()} == {"table.md", "episodes.csv", "evaluation.json",
                                               "evaluation.png"}
    assert "| lqg |" in capsys.readouterr().out
    code = main(["gym-eval", "--nx", "16", "--input-delay", "0.5", "--out",
                 str(tmp_path / "bad")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "--input-delay" in err and len(err.splitlines()) == 1
    code = main(["gym-eval", "--policies", "state-feedback", "--nx", "16", "--out",
                 str(tmp_path / "bad2")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "--policies" in err


def test_the_library_imports_without_gymnasium(tmp_path):
    code = (
        "import sys; sys.modules['gymnasium'] = None\n"
        "import thermobeam, thermobeam.gym\n"
        "from thermobeam.cli import build_parser, main\n"
        "build_parser()\n"
        "try:\n    thermobeam.gym.BladeEnv\nexcept ModuleNotFoundError as e:\n    print(e)\n"
        "print(main(['gym-eval', '--out', sys.argv[1]]))\n")
    r = subprocess.run([sys.executable, "-c", code, "unused-out"], capture_output=True,
                       text=True, timeout=120, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "thermobeam[gym]" in r.stdout and r.stdout.strip().endswith("2")
    assert "thermobeam[gym]" in r.stderr and len(r.stderr.strip().splitlines()) == 1
