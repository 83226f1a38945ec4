# SPDX-License-Identifier: Apache-2.0
"""Stable-Baselines3 on the batched environments: :class:`SB3VecEnv` puts one :class:`~sphere_envs.env.
SPHereVectorEnv` (N worlds in one Newton model) behind SB3's ``VecEnv`` interface.

SB3 takes no Gymnasium ``VectorEnv``: ``make_vec_env`` would build one Newton model per env and step them in
turn. This adapter steps all worlds in one call and converts only the contract:

- **Autoreset**: SB3 resets a finished env inside the step that ends it and returns the new episode's first
  observation, the last one under ``infos[i]["terminal_observation"]`` (and ``infos[i]["TimeLimit.truncated"]``
  for a truncation that is not also a termination). The vector env's ``NEXT_STEP`` mode would spend the next
  step (and its action) on the reset; instead the adapter resets the finished worlds at once with
  ``reset(options={"reset_mask": done})``, which leaves the other worlds as they are.
- **Seeds and options** (``seed()``, ``set_options()``) apply at the next ``reset()``: world ``i`` gets
  ``seed + i``, as in the vector env; the options (one dict for all worlds) go to the vector env's ``reset``.
- **Attributes and methods**: the worlds share one environment object, so ``get_attr`` and ``env_method``
  read or call it once and give the result for each index asked; ``set_attr`` sets it for all worlds and
  refuses a subset.

Needs the ``rl`` extra (``pip install "sphere-newton[rl]"``: stable-baselines3 and torch).

```python
from stable_baselines3 import PPO
from sphere_envs.sb3 import SB3VecEnv

venv = SB3VecEnv("Pour", num_envs=16, device="cuda:0")
PPO("MlpPolicy", venv).learn(10_000)
```
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

from .env import SPHereVectorEnv


def _take(obs, mask):
    if isinstance(obs, dict):
        return {k: v[mask] for k, v in obs.items()}
    return obs[mask]


def _put(obs, mask, new):
    if isinstance(obs, dict):
        for k in obs:
            obs[k][mask] = new[k][mask]
    else:
        obs[mask] = new[mask]


def _per_env(info: dict, n: int) -> list[dict]:
    """Gymnasium's vector ``info`` (per-world arrays and ``_key`` masks) as SB3's list of per-env dicts."""
    out = [{} for _ in range(n)]
    for k, v in info.items():
        if k.startswith("_"):
            continue
        mask = info.get(f"_{k}", np.ones(n, bool))
        for i in np.nonzero(mask)[0]:
            x = v[i]
            out[i][k] = x.item() if isinstance(x, np.generic) else (x.copy() if isinstance(x, np.ndarray) else x)
    return out


class SB3VecEnv(VecEnv):
    """An :class:`~sphere_envs.env.SPHereVectorEnv` as a Stable-Baselines3 ``VecEnv`` (see the module docstring).

    Args:
        task: A task name (``"ClothCatch"``, ``"ClothTransport"``, ``"Pour"``), or an existing
            :class:`~sphere_envs.env.SPHereVectorEnv` (its NumPy observations; then give no other arguments).
        num_envs: Number of worlds (one Newton model holds them all).
        **kwargs: The vector env's keyword arguments (``obs_mode``, ``device``, ``substeps``,
            ``max_episode_steps``, ``render_mode``, ...).
    """

    def __init__(self, task: str | SPHereVectorEnv = "Pour", num_envs: int = 4, **kwargs):
        if isinstance(task, SPHereVectorEnv):
            if kwargs:
                raise ValueError("pass either an SPHereVectorEnv or the arguments to build one, not both")
            venv = task
        else:
            venv = SPHereVectorEnv(task, num_envs=num_envs, **kwargs)
        if getattr(venv, "obs_backend", "numpy") != "numpy":
            raise ValueError("Stable-Baselines3 takes NumPy observations: use obs_backend='numpy'")
        self.venv = venv
        self._actions: np.ndarray | None = None
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)

    # ------------------------------------------------------------------ stepping
    def reset(self) -> VecEnvObs:
        seed = None if all(s is None for s in self._seeds) else list(self._seeds)
        if any(o != self._options[0] for o in self._options):
            raise ValueError("the worlds reset through one call: set_options() takes one dict for all of them")
        options = self._options[0] or None
        obs, info = self.venv.reset(seed=seed, options=options)
        self.reset_infos = _per_env(info, self.num_envs)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, np.float32).reshape(self.num_envs, -1)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_async() must come before step_wait()")
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        self._actions = None
        done = terminated | truncated
        infos = _per_env(info, self.num_envs)
        for i in range(self.num_envs):
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        if done.any():
            last = _take(obs, done)
            new, reset_info = self.venv.reset(options={"reset_mask": done})
            for j, i in enumerate(np.nonzero(done)[0]):
                infos[i]["terminal_observation"] = ({k: v[j] for k, v in last.items()} if isinstance(last, dict)
                                                    else last[j])
            resets = _per_env(reset_info, self.num_envs)
            for i in np.nonzero(done)[0]:
                self.reset_infos[i] = resets[i]
            _put(obs, done, new)
        return obs, np.asarray(reward, np.float32), done, infos

    def close(self) -> None:
        self.venv.close()

    # ------------------------------------------------------------------ the shared environment object
    def _count(self, indices: VecEnvIndices) -> int:
        return len(list(self._get_indices(indices)))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self.venv, attr_name)] * self._count(indices)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        if self._count(indices) != self.num_envs:
            raise ValueError("the worlds share one environment object: set_attr applies to all of them or none")
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result] * self._count(indices)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False] * self._count(indices)  # the worlds are not gymnasium.Env objects: nothing wraps them

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.venv.render_mode != "rgb_array":
            return [None] * self.num_envs
        return list(self.venv.render())
