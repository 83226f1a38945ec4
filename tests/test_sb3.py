# SPDX-License-Identifier: Apache-2.0
"""Stable-Baselines3 on the batched vector env (envs/sphere_envs/sb3.py): SB3's VecEnv contract and autoreset, and a
tiny PPO run (train, save, load, predict). Needs the `rl` extra (stable-baselines3, torch); skipped without it."""

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.vec_env import VecEnv, VecMonitor  # noqa: E402

from sphere_envs.sb3 import SB3VecEnv  # noqa: E402

DEVICE = "cpu"


def test_vec_env_contract_and_autoreset():
    venv = SB3VecEnv("Pour", num_envs=2, device=DEVICE, max_episode_steps=2)
    assert isinstance(venv, VecEnv) and venv.num_envs == 2
    assert venv.observation_space == venv.venv.single_observation_space
    assert venv.get_attr("render_mode") == [None, None] and venv.env_is_wrapped(VecMonitor) == [False, False]
    assert venv.get_attr("num_envs", indices=[1]) == [2]
    assert venv.env_method("render") == [None, None]
    with pytest.raises(ValueError, match="all of them"):
        venv.set_attr("foo", 1, indices=[0])
    zero = np.zeros((2, 3), np.float32)
    venv.seed(7)  # applies at the next reset: world i seeded 7 + i, as the vector env's reset(seed=7)
    first = venv.reset()
    assert first.shape == (2, 11) and venv.reset_infos[0]["fraction_in_target"] == 0.0
    assert first[0, 0] != first[1, 0]  # each world its own cup start
    venv.step(zero)
    venv.seed(7)
    obs = venv.reset()
    np.testing.assert_array_equal(obs, first)
    obs, rew, done, infos = venv.step(zero)
    assert not done.any() and rew.shape == (2,) and len(infos) == 2 and np.allclose(obs[:, -1], 0.5)
    assert "terminal_observation" not in infos[0] and infos[0]["TimeLimit.truncated"] is False
    # SB3's autoreset: the step that ends the episodes returns the new ones' first observations, the last ones
    # in the infos; no step (nor action) is spent on the reset
    obs, rew, done, infos = venv.step(zero)
    assert done.all() and all(i["TimeLimit.truncated"] for i in infos)
    assert np.allclose(obs[:, -1], 0.0) and np.allclose([i["terminal_observation"][-1] for i in infos], 1.0)
    assert np.allclose(venv.venv.task.sim.time(), 0.0)
    obs, rew, done, infos = venv.step(zero)
    assert not done.any() and np.allclose(obs[:, -1], 0.5)
    venv.close()


def test_ppo_trains_saves_loads_predicts(tmp_path):
    # 8 substeps of 6.25 ms a control step (the tasks' default is 20 of 2.5 ms): the plumbing, not the physics
    venv = VecMonitor(SB3VecEnv("Pour", num_envs=4, device=DEVICE, substeps=8, max_episode_steps=8))
    spaces = venv.observation_space, venv.action_space
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, n_epochs=2, seed=0, device="cpu",
                policy_kwargs={"net_arch": [16]})
    model.learn(total_timesteps=256)  # 4 rollouts of 4 worlds x 16 steps
    assert model.num_timesteps == 256
    lengths = [e["l"] for e in model.ep_info_buffer]  # every world ended 8 episodes, each seen by VecMonitor
    assert lengths == [8] * 32, lengths
    path = tmp_path / "ppo_pour.zip"
    model.save(path)
    loaded = PPO.load(path, device="cpu")
    assert (loaded.observation_space, loaded.action_space) == spaces
    obs = venv.reset()
    a, _ = model.predict(obs, deterministic=True)
    b, _ = loaded.predict(obs, deterministic=True)
    assert a.shape == (4, 3) and venv.action_space.contains(a[0])
    np.testing.assert_array_equal(a, b)
    venv.close()
