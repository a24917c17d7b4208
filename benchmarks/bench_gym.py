"""Throughput and memory of the Gymnasium environments of the blade, against their targets.

Usage::

    python benchmarks/bench_gym.py [--ids thermobeam/Blade-v0 thermobeam/RealBlade-v0]
                                   [--steps 20000] [--num-envs 64] [--threads 1 2]

For every id, on its default grid (the paper's slender blade: the scenario's nx 160; the real
blade: nx 48):

* the model's build time (the exact zero-order-hold step of the period, precomputed once),
  the step matrix's shape and size;
* one environment (:class:`thermobeam.gym.env.BladeEnv`, no wrappers), zero actions, reset at
  the end of each episode: steps per second, against the target of 1e4; also through
  ``gymnasium.make`` (its order-enforcing and passive-checker wrappers);
* a vector of ``--num-envs`` (64) environments (:class:`thermobeam.gym.vector.BladeVectorEnv`,
  one batched product per step, next-step autoreset): environment-steps per second, against
  the target of 1e5;
* the floor of each: the bare product of the step matrix with one state (``step @ v``) and with
  the batch (``V @ step.T``), timed alone, so that a missed target says whether the product
  (memory bandwidth: the matrix is read once per step) or the Python around it is the cost;
* memory per environment: the arrays an episode holds (state, input memory, the current block
  of measurement noise, buffers), computed from their sizes and measured by ``tracemalloc`` over the
  construction and reset of the vector; the shared step matrices separately.

``--threads 1 2`` reruns the figures in a child process per BLAS thread count
(``OPENBLAS_NUM_THREADS``, ``OMP_NUM_THREADS``); without it the process's own setting is used.
Timings depend on the machine and its load (the load average is printed); nothing is asserted.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import time
import tracemalloc

import numpy as np

TARGET_SINGLE = 1e4
TARGET_VECTOR = 1e5


def _rate(fn, count: int) -> float:
    t0 = time.perf_counter()
    fn(count)
    return count / (time.perf_counter() - t0)


def _dgemm_rate(n: int = 2000) -> float:
    """Flop/s of a large square matrix product (the machine's BLAS ceiling), best of 3."""
    rng = np.random.default_rng(0)
    A, B = rng.standard_normal((n, n)), rng.standard_normal((n, n))
    best = math.inf
    for _ in range(3):
        t = time.perf_counter()
        A @ B
        best = min(best, time.perf_counter() - t)
    return 2 * n**3 / best


def bench_id(env_id: str, steps: int, num_envs: int) -> None:
    import gymnasium

    import thermobeam.gym as tg
    from thermobeam.gym.env import NOISE_BLOCK, BladeEnv
    from thermobeam.gym.vector import BladeVectorEnv

    t0 = time.perf_counter()
    model = tg.make_model(env_id)
    build = time.perf_counter() - t0
    S = model.samples[0].step
    print(f"{env_id}: nx {model.config.nx}, {model.n} states, step matrix {S.shape[0]} x "
          f"{S.shape[1]} ({S.nbytes / 1e6:.2f} MB; {len(model.samples)} plant sample(s), "
          f"{model.matrix_bytes() / 1e6:.2f} MB shared), period {model.period:g}, built in "
          f"{build:.2f} s")
    env = BladeEnv(sampled=model)
    zero = np.zeros(model.n_u)

    def run_single(n: int, e=env) -> None:
        e.reset(seed=0)
        for _ in range(n):
            _, _, term, trunc, _ = e.step(zero)
            if term or trunc:
                e.reset()

    run_single(200)
    single = _rate(run_single, steps)
    wrapped = gymnasium.make(env_id)
    run_single(200, wrapped)
    through_make = _rate(lambda n: run_single(n, wrapped), steps // 2)
    v = np.random.default_rng(0).standard_normal(S.shape[1])
    floor_single = _rate(lambda n: [S @ v for _ in range(n)], steps)
    print(f"  one env:   {single:10.3g} steps/s (target {TARGET_SINGLE:.0e}: "
          f"{'met' if single >= TARGET_SINGLE else 'MISSED'}); through gymnasium.make "
          f"{through_make:.3g}; the bare product alone {floor_single:.3g} /s")

    tracemalloc.start()
    venv = BladeVectorEnv(num_envs, sampled=model)
    venv.reset(seed=0)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    actions = np.zeros((num_envs, model.n_u))

    def run_vector(n: int) -> None:
        for _ in range(n):
            venv.step(actions)

    run_vector(20)
    vsteps = max(steps // num_envs, 50)
    vec = _rate(run_vector, vsteps) * num_envs
    V = np.random.default_rng(0).standard_normal((num_envs, S.shape[1]))
    ST = model.samples[0].step_T
    floor_vec = _rate(lambda n: [V @ ST for _ in range(n)], vsteps) * num_envs
    print(f"  {num_envs} envs:  {vec:10.3g} env-steps/s (target {TARGET_VECTOR:.0e}: "
          f"{'met' if vec >= TARGET_VECTOR else 'MISSED'}); the bare batched product alone "
          f"{floor_vec:.3g} env-steps/s")
    cfg = model.config
    block = min(NOISE_BLOCK, cfg.horizon_steps + 1) if any(cfg.noise_std) else 0
    per_env = 8 * (model.n_v + S.shape[0] + model.n_y + model.n_y * block)
    print(f"  memory per env: {per_env / 1e3:.1f} kB of arrays (state, product buffer, "
          f"a block of {block} noise samples), {peak / num_envs / 1e3:.1f} kB "
          "measured (tracemalloc: construction and reset of the vector, per env); shared: "
          f"{model.matrix_bytes() / 1e6:.2f} MB")
    if single < TARGET_SINGLE:
        print(f"  why: one step is at least the bare product ({1e6 / floor_single:.0f} us: "
              f"the {S.nbytes / 1e6:.2f} MB matrix read from memory) plus "
              f"{1e6 / single - 1e6 / floor_single:.0f} us of Python around it")
    if vec < TARGET_VECTOR:
        flop = S.shape[0] * S.shape[1] * 2
        print(f"  why: the batched product alone gives {floor_vec:.3g} env-steps/s "
              f"({flop / 1e6:.2f} Mflop per env-step, {floor_vec * flop / 1e9:.1f} GFLOP/s); "
              f"the target needs {TARGET_VECTOR * flop / 1e9:.0f} GFLOP/s, this machine's "
              f"large DGEMM gives {_dgemm_rate() / 1e9:.1f} GFLOP/s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ids", nargs="+",
                    default=["thermobeam/Blade-v0", "thermobeam/RealBlade-v0"])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--num-envs", dest="num_envs", type=int, default=64)
    ap.add_argument("--threads", type=int, nargs="+",
                    help="BLAS thread counts, one child process each")
    args = ap.parse_args()
    if args.threads:
        for t in args.threads:
            env = {**os.environ, "OPENBLAS_NUM_THREADS": str(t), "OMP_NUM_THREADS": str(t)}
            print(f"=== BLAS threads {t} ===", flush=True)
            subprocess.run([sys.executable, __file__, "--ids", *args.ids, "--steps",
                            str(args.steps), "--num-envs", str(args.num_envs)], env=env,
                           check=True)
        return
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"load average {load:.2f}, {os.cpu_count()} CPUs, OPENBLAS_NUM_THREADS="
          f"{os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}")
    for env_id in args.ids:
        bench_id(env_id, args.steps, args.num_envs)


if __name__ == "__main__":
    main()
