# SPDX-License-Identifier: Apache-2.0
"""Stable-Baselines3 throughput on Pour: ``make_vec_env`` (a DummyVecEnv of N single envs, N Newton models stepped
in turn) against :class:`sphere_envs.sb3.SB3VecEnv` (one model of N worlds), and the native vector env under it.
Random actions, 2 warm-up and 10 timed steps; env-steps/s = N x steps / wall s. Needs the ``rl`` extra.

    python benchmarks/bench_sb3.py --device cpu --worlds 2 4
"""

import argparse
import functools
import time

import numpy as np
from stable_baselines3.common.env_util import make_vec_env

from sphere_envs.env import SPHereVectorEnv
from sphere_envs.sb3 import SB3VecEnv


def env_steps_per_s(reset, step, n: int, steps: int = 10, warm: int = 2) -> float:
    rng = np.random.default_rng(0)
    reset()
    for _ in range(warm):
        step(np.zeros((n, 3), np.float32))
    t = time.perf_counter()
    for _ in range(steps):
        step(rng.uniform(-1, 1, (n, 3)).astype(np.float32))
    return n * steps / (time.perf_counter() - t)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--worlds", type=int, nargs="+", default=[2, 4])
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    for rep in range(args.repeats):
        for n in args.worlds:
            dummy = make_vec_env("SPHere/Pour-v0", n_envs=n, env_kwargs={"device": args.device})
            adapter = SB3VecEnv("Pour", num_envs=n, device=args.device)
            native = SPHereVectorEnv("Pour", num_envs=n, device=args.device)
            r_dummy = env_steps_per_s(dummy.reset, dummy.step, n)
            r_adapter = env_steps_per_s(adapter.reset, adapter.step, n)
            r_native = env_steps_per_s(functools.partial(native.reset, seed=0), native.step, n)
            for v in (dummy, adapter, native):
                v.close()
            print(f"repeat {rep}, Pour, {n} worlds: make_vec_env {r_dummy:.2f}, SB3VecEnv {r_adapter:.2f}, "
                  f"SPHereVectorEnv {r_native:.2f} env-steps/s (SB3VecEnv / make_vec_env {r_adapter / r_dummy:.2f})",
                  flush=True)


if __name__ == "__main__":
    main()
