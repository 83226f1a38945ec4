# SPDX-License-Identifier: Apache-2.0
"""The environments: :class:`SPHereEnv` (``gymnasium.Env``, one world) and :class:`SPHereVectorEnv`
(``gymnasium.vector.VectorEnv``, N worlds in one Newton model on one device).

Both run the same :class:`~sphere_envs.tasks.Task` code over a :class:`~sphere_envs.sim.BatchedSim`. The vector
env follows Gymnasium 1.x's ``AutoresetMode.NEXT_STEP`` (declared in ``metadata["autoreset_mode"]``): the step
in which a world terminates or truncates returns that episode's last observation; the next ``step`` resets
that world (ignoring its action) and returns the first observation of its new episode with reward 0 and
``terminated = truncated = False``.

A world that diverges (non-finite or runaway particles, or the fluid solver's divergence flag, see
:mod:`sphere_envs.sim`) is reset by the simulation during the step; the step reports it with
``info["diverged"]`` (and ``info["divergence_cause"]``), ``truncated = True``, and the observation of the reset
world. The other worlds go on.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import warp as wp
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

import newton

from .tasks import TASKS, Task

OBS_MODES = ("state", "state+points")
OBS_BACKENDS = ("numpy", "warp", "torch")
ACTIVE = wp.constant(int(newton.ParticleFlags.ACTIVE))


@wp.kernel
def gather_points_clipped(
    ids: wp.array2d[wp.int32],  # [N, K] global particle indices
    flags: wp.array[wp.int32],
    x: wp.array[wp.vec3],
    lower: wp.vec3,
    upper: wp.vec3,
    out: wp.array3d[float],  # [N, K, 3]
):
    w, k = wp.tid()
    i = ids[w, k]
    p = lower
    if (flags[i] & ACTIVE) != 0:
        p = wp.min(wp.max(x[i], lower), upper)
    out[w, k, 0] = p[0]
    out[w, k, 1] = p[1]
    out[w, k, 2] = p[2]


def _observation_space(task: Task, obs_mode: str) -> spaces.Space:
    if obs_mode == "state":
        return task.state_space()
    if obs_mode == "state+points":
        return spaces.Dict({"state": task.state_space(), "points": task.points_space()})
    raise ValueError(f"obs_mode must be one of {', '.join(OBS_MODES)}; got {obs_mode!r}")


class _Batch:
    """A task over N worlds with the episode bookkeeping both environments share."""

    def __init__(self, task: str | type[Task], num_worlds: int, obs_mode: str, device=None, substeps=None,
                 max_episode_steps=None):
        cls = TASKS[task] if isinstance(task, str) else task
        if isinstance(task, str) and task not in TASKS:
            raise ValueError(f"unknown task {task!r}; known: {', '.join(TASKS)}")
        if max_episode_steps is not None and (isinstance(max_episode_steps, bool)
                                              or int(max_episode_steps) != max_episode_steps
                                              or max_episode_steps < 1):
            raise ValueError(f"max_episode_steps must be a positive integer; got {max_episode_steps!r}")
        if obs_mode not in OBS_MODES:
            raise ValueError(f"obs_mode must be one of {', '.join(OBS_MODES)}; got {obs_mode!r}")
        self.task = cls(num_worlds, device=device, substeps=substeps)
        if max_episode_steps is not None:
            self.task.max_steps = int(max_episode_steps)
        self.obs_mode = obs_mode
        self.observation_space = _observation_space(self.task, obs_mode)
        self.action_space = self.task.action_space()
        self.num_worlds = num_worlds
        self.last_measures = None
        self.host_points = True  # False: the caller gathers the points on the device (obs_backend)

    def reset(self, mask: np.ndarray, rngs: list[np.random.Generator]) -> None:
        draws = np.zeros((self.num_worlds, 3), np.float32)
        for w in np.nonzero(mask)[0]:
            draws[w] = self.task.randomize(rngs[w])
        self.task.reset_worlds(mask, draws)

    def observe(self, m=None):
        task = self.task
        m = m if m is not None else task.measure()
        self.last_measures = m
        state = task.clip_state(task.state_obs(m))  # a cup overshooting its workspace stays in the space
        if self.obs_mode == "state":
            return state, m
        if not self.host_points:
            return {"state": state}, m
        return {"state": state, "points": task.points_obs()}, m

    def step(self, actions: np.ndarray):
        """Physics for all worlds; returns (obs, measures, reward, terminated, truncated, success, health)."""
        task = self.task
        actions = np.asarray(actions, np.float32).reshape(self.num_worlds, -1)
        if not np.all(np.isfinite(actions)):
            raise ValueError("actions must be finite")
        handles, bodies = task.apply_actions(actions)
        health = task.sim.step(handles, bodies)
        task.steps += 1
        task.steps[health.bad] = 0
        obs, m = self.observe()
        reward = task.reward(m, actions)
        terminated, success = task.terminated(m)
        truncated = task.steps >= task.max_steps
        reward[health.bad] = 0.0
        terminated = terminated & ~health.bad
        truncated = truncated | health.bad
        return obs, m, reward, terminated, truncated, success, health

    def info_arrays(self, m, success=None, health=None) -> dict:
        """Every world's ``info`` at once: arrays with a leading world axis (one host read per quantity)."""
        n = self.num_worlds
        d = {"fraction_in_target": np.asarray(m.in_target, np.float64),
             "spilled": np.asarray(m.spilled, np.float64),
             "sim_time": self.task.sim.time(),
             "diverged": np.zeros(n, bool),
             "divergence_cause": np.full(n, "", dtype=object)}
        for k, v in m.extra.items():
            d[k] = np.asarray(v, np.float64 if np.ndim(v) == 1 else np.float32)
        if success is not None:
            d["is_success"] = np.asarray(success, bool)
        if health is not None:
            d["diverged"] = np.asarray(health.bad, bool).copy()
            d["divergence_cause"] = np.asarray(health.cause, dtype=object)
            d["max_speed"] = np.asarray(health.fluid_speed, np.float64)
            d["max_density_ratio"] = np.asarray(health.density_ratio, np.float64)
        for k, v in self.task.sim.diagnostics().items():  # model-wide: the same for every world
            d[k] = np.full(n, v, dtype=object if isinstance(v, str) else type(v))
        return d

    def info(self, w: int, m, success=None, health=None) -> dict:
        """World ``w``'s ``info`` (Python scalars; vectors as arrays)."""
        out = {}
        for k, v in self.info_arrays(m, success, health).items():
            x = v[w]
            out[k] = x.item() if isinstance(x, np.generic) else (x.copy() if isinstance(x, np.ndarray) else x)
        return out


def _with_masks(info: dict) -> dict:
    """Gymnasium's vector ``info`` layout: each key's per-world array and a ``_key`` mask (every world set)."""
    out = {}
    for k, v in info.items():
        out[k] = v
        out[f"_{k}"] = np.ones(len(v), bool)
    return out


def _index(obs, w: int):
    if isinstance(obs, dict):
        return {k: v[w].copy() for k, v in obs.items()}
    return obs[w].copy()


class SPHereEnv(gym.Env):
    """One world of a task (``task``: ``"ClothCatch"``, ``"ClothTransport"`` or ``"Pour"``).

    Args:
        task: The task name (or a :class:`~sphere_envs.tasks.Task` subclass).
        obs_mode: ``"state"`` (a ``Box`` vector) or ``"state+points"`` (a ``Dict`` with ``"state"`` and a
            fixed-size ``"points"`` cloud of 64 subsampled fluid particles; inactive ones at the domain's
            lower corner).
        render_mode: ``None`` or ``"rgb_array"`` (a headless NumPy rasterizer, see :mod:`sphere_envs.render`).
        device: Warp device (``"cpu"``, ``"cuda:0"``; default Warp's).
        substeps: Fixed simulation substeps per control step (default the task's: 2.5 ms each).
        width, height: Image size of ``render()``.
        max_episode_steps: Truncate after this many steps (default the task's ``max_steps``, which is also the
            registered spec's ``max_episode_steps``: ``gym.make``'s ``TimeLimit`` then truncates at the same
            step, once). The episode time fraction in the observation is over this limit.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, task: str = "ClothCatch", obs_mode: str = "state", render_mode: str | None = None,
                 device=None, substeps: int | None = None, width: int = 320, height: int = 240,
                 max_episode_steps: int | None = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}")
        self._batch = _Batch(task, 1, obs_mode, device=device, substeps=substeps,
                             max_episode_steps=max_episode_steps)
        self.task = self._batch.task
        self.observation_space = self._batch.observation_space
        self.action_space = self._batch.action_space
        self.render_mode = render_mode
        self.width, self.height = int(width), int(height)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.task.control_dt)}
        self._needs_reset = True

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._batch.reset(np.ones(1, bool), [self.np_random])
        obs, m = self._batch.observe()
        self._needs_reset = False
        return _index(obs, 0), self._batch.info(0, m)

    def step(self, action):
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        obs, m, reward, terminated, truncated, success, health = self._batch.step(np.asarray(action)[None])
        info = self._batch.info(0, m, success, health)
        if terminated[0] or truncated[0]:
            self._needs_reset = True
        return _index(obs, 0), float(reward[0]), bool(terminated[0]), bool(truncated[0]), info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from .render import render_world

        return render_world(self.task, 0, self.width, self.height)

    def close(self):
        pass


class SPHereVectorEnv(VectorEnv):
    """``num_envs`` worlds of a task in one Newton model (see the module docstring for autoreset).

    ``reset(seed=s)`` seeds world ``i`` with ``s + i`` (a list seeds each); ``reset(options={"reset_mask":
    m})`` resets only the worlds where ``m`` is true (the others keep running). ``info`` holds per-world arrays
    with Gymnasium's ``_key`` masks.

    Keyword arguments are :class:`SPHereEnv`'s, plus ``num_envs`` and ``obs_backend``: ``"numpy"`` (default),
    ``"warp"`` (``wp.array`` on ``device``) or ``"torch"`` (``torch.Tensor`` on ``device``, ``wp.to_torch``, no
    copy) for training loops that stay on the GPU; shapes as the observation space's (rewards, flags and
    ``info`` stay NumPy).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, task: str = "ClothCatch", num_envs: int = 4, obs_mode: str = "state",
                 render_mode: str | None = None, device=None, substeps: int | None = None, width: int = 320,
                 height: int = 240, max_episode_steps: int | None = None, obs_backend: str = "numpy"):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}")
        if obs_backend not in OBS_BACKENDS:
            raise ValueError(f"obs_backend must be one of {', '.join(OBS_BACKENDS)}; got {obs_backend!r}")
        if obs_backend == "torch":
            import torch  # noqa: F401  (fail here, not at the first step)
        self._batch = _Batch(task, num_envs, obs_mode, device=device, substeps=substeps,
                             max_episode_steps=max_episode_steps)
        self.task = self._batch.task
        self.num_envs = num_envs
        self.single_observation_space = self._batch.observation_space
        self.single_action_space = self._batch.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.render_mode = render_mode
        self.width, self.height = int(width), int(height)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.task.control_dt)}
        self._rngs = [np.random.default_rng() for _ in range(num_envs)]
        self._autoreset = np.zeros(num_envs, bool)
        self._started = False
        self.obs_backend = obs_backend
        self._batch.host_points = obs_backend == "numpy"
        if obs_backend != "numpy" and obs_mode == "state+points":
            sim = self.task.sim
            ids = np.arange(num_envs)[:, None] * sim.particles_per_world + self.task.point_ids[None, :]
            self._point_ids = wp.array(ids.astype(np.int32), dtype=wp.int32, device=sim.device)

    def _on_device(self, obs):
        """``obs`` as arrays on the env's device (``obs_backend`` ``"warp"`` or ``"torch"``): the points gathered
        from the particle state by a kernel (no host copy), the state vector (which the reward's reductions
        produce on the host anyway) uploaded once. Fresh arrays each call: an observation kept by the caller is
        never overwritten by a later step."""
        if self.obs_backend == "numpy":
            return obs
        sim = self.task.sim
        dev = sim.device
        state = obs["state"] if isinstance(obs, dict) else obs
        out = {"state": wp.array(state, dtype=float, device=dev)}
        if isinstance(obs, dict):
            lo, hi = (wp.vec3(*map(float, b)) for b in self.task.domain)
            pts = wp.empty((self.num_envs, self._point_ids.shape[1], 3), dtype=float, device=dev)
            wp.launch(gather_points_clipped, dim=self._point_ids.shape,
                      inputs=[self._point_ids, sim.model.particle_flags, sim.state.particle_q, lo, hi, pts],
                      device=dev)
            out["points"] = pts
        if self.obs_backend == "torch":
            out = {k: wp.to_torch(v) for k, v in out.items()}
        return out if isinstance(obs, dict) else out["state"]

    def _seed(self, seed) -> None:
        if seed is None:
            return
        if isinstance(seed, (list, tuple, np.ndarray)):
            seeds = [int(x) for x in seed]
        else:
            seeds = [int(seed) + i for i in range(self.num_envs)]
        if len(seeds) != self.num_envs:
            raise ValueError(f"expected {self.num_envs} seeds; got {len(seeds)}")
        self._rngs = [np.random.default_rng(s) for s in seeds]
        self._np_random, self._np_random_seed = gym.utils.seeding.np_random(seeds[0])
        self.action_space.seed(seeds[0])

    def reset(self, *, seed=None, options: dict[str, Any] | None = None):
        self._seed(seed)
        mask = np.ones(self.num_envs, bool)
        if options and "reset_mask" in options:
            mask = np.asarray(options["reset_mask"], bool).reshape(self.num_envs)
        self._batch.reset(mask, self._rngs)
        self._autoreset[mask] = False
        self._started = True
        obs, m = self._batch.observe()
        return self._on_device(obs), _with_masks(self._batch.info_arrays(m))

    def step(self, actions):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        actions = np.asarray(actions, np.float32).reshape(self.num_envs, -1)
        pending = self._autoreset.copy()
        obs, m, reward, terminated, truncated, success, health = self._batch.step(actions)
        if pending.any():
            self._batch.reset(pending, self._rngs)
            obs, m = self._batch.observe()
            reward[pending] = 0.0
            terminated[pending] = False
            truncated[pending] = False
            health.bad[pending] = False
            for w in np.nonzero(pending)[0]:
                health.cause[w] = ""
        infos = _with_masks(self._batch.info_arrays(m, success, health))
        self._autoreset = terminated | truncated
        return self._on_device(obs), reward, terminated, truncated, infos

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from .render import render_world

        return tuple(render_world(self.task, w, self.width, self.height) for w in range(self.num_envs))

    def close_extras(self, **kwargs):
        pass
