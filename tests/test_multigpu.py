# SPDX-License-Identifier: Apache-2.0
"""The vector env over several devices (envs/sphere_envs/multi.py), run on the CPU as devices=["cpu", "cpu"]
(two Newton models on one device, stepped from two threads): the vector-env contract, equality with the
single-device vector env of the same total worlds and seed, per-world reset and divergence across devices,
the split of worlds, the benchmark's fallback and the distributed (one process per device) example."""

import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.passive_env_checker import check_obs
from gymnasium.vector import AutoresetMode

import sphere_envs
from sphere_envs.env import SPHereVectorEnv
from sphere_envs.multi import MultiDeviceVectorEnv, split_worlds
from sphere_envs.tasks import ClothCatch

DEVICES = ["cpu", "cpu"]
ROOT = Path(__file__).resolve().parents[1]


class FixedClothCatch(ClothCatch):
    """ClothCatch with a fixed pressure-solver iteration count: no model-wide stopping test, so a world's
    result cannot depend on which other worlds share its model."""

    name = "ClothCatch"

    def fluid_config(self):
        return super().fluid_config().replace(dfsph_min_iterations=6, dfsph_max_iterations=6,
                                              dfsph_divergence_min_iterations=2, dfsph_divergence_max_iterations=2)


def test_split_worlds():
    assert split_worlds(5, 2) == [3, 2]
    assert split_worlds(8, 4) == [2, 2, 2, 2]
    assert split_worlds(10, 2, weights=[3, 1]) == [7, 3]
    assert sum(split_worlds(9, 3, weights=[1, 2, 3])) == 9
    with pytest.raises(ValueError):
        split_worlds(1, 2)
    with pytest.raises(ValueError):
        MultiDeviceVectorEnv("Pour", num_envs=3, devices=DEVICES, worlds_per_device=[1, 1])
    assert sphere_envs.MultiDeviceVectorEnv is MultiDeviceVectorEnv


def test_contract_and_equals_single_device():
    """Spaces, autoreset mode, info layout and seeding as the single-device env; the same seed and actions
    over 3 worlds (2 on the first model, 1 on the second) give the same rollout as one model of 3 worlds."""
    n, steps = 3, 4
    ref = SPHereVectorEnv("Pour", num_envs=n, device="cpu")
    env = MultiDeviceVectorEnv("Pour", num_envs=n, devices=DEVICES)
    assert env.worlds_per_device == [2, 1] and env.locate(2) == (1, 0)
    assert isinstance(env, gym.vector.VectorEnv)
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP == ref.metadata["autoreset_mode"]
    assert env.single_observation_space == ref.single_observation_space
    assert env.observation_space == ref.observation_space and env.action_space == ref.action_space
    o_ref, i_ref = ref.reset(seed=11)
    obs, info = env.reset(seed=11)
    assert env.observation_space.contains(obs)
    for w in range(n):
        check_obs(obs[w], env.single_observation_space, "reset")
    np.testing.assert_array_equal(obs, o_ref)  # world i seeded 11 + i across devices
    assert set(i_ref) <= set(info) and info["device"].tolist() == ["cpu"] * 3
    assert all(info[f"_{k}"].all() for k in i_ref if not k.startswith("_"))
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, n, 3)).astype(np.float32)
    for a in actions:
        o_ref, r_ref, t_ref, tr_ref, i_ref = ref.step(a)
        o, r, t, tr, i = env.step(a)
        assert r.shape == (n,) and r.dtype == np.float64 and t.dtype == tr.dtype == np.bool_
        np.testing.assert_array_equal(t, t_ref)
        np.testing.assert_array_equal(tr, tr_ref)
        # cup pose: the water pushes the cup (two-way), so it agrees to the pressure solver's tolerance too
        np.testing.assert_allclose(o[:, :4], o_ref[:, :4], atol=2e-3)
        np.testing.assert_array_equal(o[:, -1], o_ref[:, -1])  # episode clock: exact
        np.testing.assert_allclose(o, o_ref, atol=0.05)  # fluid fractions: the pressure solver's tolerance
        np.testing.assert_allclose(r, r_ref, atol=0.05)
        assert set(i_ref) <= set(i)
    # a re-run with the same seed repeats bit for bit (threads do not make it nondeterministic)
    again = [env.reset(seed=11)[0]] + [env.step(a)[0] for a in actions]
    first = [env.reset(seed=11)[0]] + [env.step(a)[0] for a in actions]
    np.testing.assert_array_equal(np.stack(again), np.stack(first))
    env.close()
    ref.close()


def test_bit_equal_with_fixed_solver_iterations():
    """Without the pressure solver's model-wide stopping test the split changes nothing: fluid, cloth and
    point clouds equal the single-device env's bit for bit (ClothCatch, 3 worlds over two models)."""
    n = 3
    ref = SPHereVectorEnv(FixedClothCatch, num_envs=n, obs_mode="state+points", device="cpu")
    env = MultiDeviceVectorEnv(FixedClothCatch, num_envs=n, devices=DEVICES, obs_mode="state+points")
    o_ref, _ = ref.reset(seed=4)
    o, _ = env.reset(seed=4)
    rng = np.random.default_rng(1)
    for _ in range(5):
        a = rng.uniform(-1, 1, (n, 12)).astype(np.float32)
        o_ref, r_ref, *_ = ref.step(a)
        o, r, *_ = env.step(a)
        for k in ("state", "points"):
            np.testing.assert_array_equal(o[k], o_ref[k])
        np.testing.assert_array_equal(r, r_ref)
    ref.close()
    env.close()


def test_autoreset_and_partial_reset_across_devices():
    n = 4
    env = MultiDeviceVectorEnv("Pour", num_envs=n, devices=DEVICES)
    for t in env.tasks:
        t.max_steps = 2
    obs0, _ = env.reset(seed=5)
    zero = np.zeros((n, 3), np.float32)
    env.step(zero)
    obs, r, term, trunc, _ = env.step(zero)
    assert trunc.all() and np.allclose(obs[:, -1], 1.0)
    obs, r, term, trunc, info = env.step(np.ones((n, 3), np.float32))  # NEXT_STEP: every world resets
    assert np.all(r == 0.0) and not (term | trunc).any() and np.allclose(info["sim_time"], 0.0)
    np.testing.assert_allclose(obs[:, 1], obs0[:, 1])
    env.step(zero)
    # reset_mask spanning both devices: worlds 1 (device 0) and 2 (device 1) restart, 0 and 3 go on
    env.reset(options={"reset_mask": [False, True, True, False]})
    times = np.concatenate([t.sim.time() for t in env.tasks])
    assert times[1] == times[2] == 0.0 and times[0] > 0.0 and times[3] > 0.0
    env.close()


def test_divergence_resets_only_its_world():
    """A NaN in world 2 (the first world of the second model): only it resets; world 3 on the same model goes
    on (to the solver's tolerance), and the first model's worlds are not even rolled back: bit for bit the
    run without the blow-up."""
    n = 4
    env = MultiDeviceVectorEnv("Pour", num_envs=n, devices=DEVICES)
    ref = MultiDeviceVectorEnv("Pour", num_envs=n, devices=DEVICES)
    a = np.tile(np.array([[0.5, 0.5, 0.3]], np.float32), (n, 1))
    start, _ = env.reset(seed=7)
    ref.reset(seed=7)
    for _ in range(2):
        env.step(a)
        ref.step(a)
    d, w = env.locate(2)
    sim = env.tasks[d].sim
    q = sim.state.particle_q.numpy()
    q[sim.particles_per_world * w + int(sim.fluid_local[5])] = np.nan
    sim.state.particle_q.assign(q)
    obs, r, term, trunc, info = env.step(a)
    obs_ref, r_ref, *_ = ref.step(a)
    assert info["diverged"].tolist() == [False, False, True, False], info["divergence_cause"]
    assert "fluid solver" in info["divergence_cause"][2]
    assert trunc.tolist() == [False, False, True, False] and r[2] == 0.0
    np.testing.assert_allclose(obs[2], start[2], atol=1e-6)
    np.testing.assert_array_equal(obs[:2], obs_ref[:2])  # the other device: untouched
    np.testing.assert_allclose(obs[3, :4], obs_ref[3, :4], atol=2e-3)  # the cup feels its water
    np.testing.assert_allclose(obs[3], obs_ref[3], atol=0.05)
    assert [t.sim.divergences.tolist() for t in env.tasks] == [[0, 0], [1, 0]]
    obs, r, term, trunc, info = env.step(a)  # NEXT_STEP does not apply: the world already restarted
    assert np.all(np.isfinite(obs)) and not info["diverged"].any()
    env.close()
    ref.close()


def test_benchmark_falls_back_and_runs(tmp_path, capsys):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import bench_multigpu
    finally:
        sys.path.pop(0)
    rows = bench_multigpu.main(["--devices", "cpu", "cuda:7", "cpu", "--counts", "1", "2", "4",
                                "--worlds-per-device", "1", "--steps", "1", "--warmup", "1", "--particles", "300",
                                "--frames", "1", "--warmup-frames", "1", "--out", str(tmp_path / "s.csv"),
                                "--png", str(tmp_path / "s.png")])
    text = capsys.readouterr().out
    assert "'cuda:7' not present" in text and "[4] skipped" in text and "no speed-up is expected" in text
    assert [(r["part"], r["devices"]) for r in rows] == [("envs", 1), ("envs", 2), ("scene", 1), ("scene", 2)]
    assert all(r["kind"] == "CPU" and r["rate"] > 0 for r in rows)
    assert (tmp_path / "s.csv").read_text().count("\n") == 5 and (tmp_path / "s.png").stat().st_size > 0


def test_distributed_example_runs():
    """One spawned process per device, each its own vector env; the gathered batch equals one vector env of
    all the worlds under the same seeds (the actions exactly, the cup poses to the solver's tolerance)."""
    sys.path.insert(0, str(ROOT / "envs" / "examples"))  # kept while the children spawn (they import it)
    try:
        import distributed_rollout

        batch = distributed_rollout.main(["--devices", "cpu", "cpu", "--worlds", "1", "--steps", "2"])
    finally:
        sys.path.remove(str(ROOT / "envs" / "examples"))
    assert batch["obs"].shape == (2, 3, 11) and batch["rewards"].shape == (2, 2)
    ref = distributed_rollout.worker(0, "cpu", "Pour", 2, 2, 0)
    np.testing.assert_array_equal(batch["actions"], ref["actions"])
    np.testing.assert_allclose(batch["obs"][:, :, :4], ref["obs"][:, :, :4], atol=2e-3)
    np.testing.assert_allclose(batch["obs"], ref["obs"], atol=0.05)
