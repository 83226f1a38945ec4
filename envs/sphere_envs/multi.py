# SPDX-License-Identifier: Apache-2.0
"""One vector environment over several devices of one host: :class:`MultiDeviceVectorEnv`.

``num_envs`` worlds are split into contiguous blocks, one per device; each block is an ordinary
:class:`~sphere_envs.env.SPHereVectorEnv` (one Newton model on that device). A ``step`` hands each block its
rows of the action batch and steps all blocks at once, one Python thread per block (Warp kernel launches,
CPU and CUDA, run outside the GIL; the host-side Python of each block's step does not, see docs/scaling.md),
then gathers the blocks' observations, rewards and infos into one batch on the host (NumPy, world ``i`` at row
``i``, in device order).

The blocks never exchange data: a world lives on one device for its whole life, so nothing crosses PCIe or
NVLink except each block's own observation read-back (which the single-device env does too). The contract is
the single-device env's, world for world:

- the same spaces (``single_*`` of one world, batched over ``num_envs``) and ``metadata["autoreset_mode"]``
  (``AutoresetMode.NEXT_STEP``): each block does its own worlds' autoreset;
- ``reset(seed=s)`` seeds world ``i`` (across devices) with ``s + i``; a list seeds each; ``reset(options=
  {"reset_mask": m})`` resets only the worlds where ``m`` is true;
- a world that diverges is reset by its own block during the step (``info["diverged"]``), the others go on;
  a divergence on one device does not even roll back the other devices' worlds;
- ``info`` keys as the single-device env, plus ``info["device"]`` (which device holds each world). The fluid
  solver's model-wide diagnostics (``fluid_iterations`` ...) are per block.

With the same seed, actions and total worlds it gives the single-device env's results: exactly for the
kinematics (handles, episode clocks) and, since each block's pressure solver stops on its own fluid
particles' mean density error, the fluid and Pour's cup (which the water pushes) to that solver's tolerance
(bit for bit when the solver runs a fixed iteration count; tested on the CPU with ``devices=["cpu", "cpu"]``).

Zero-copy: observations are gathered on the host, because the tasks compute them on the host (``measure``
reads the gathered particle positions back). A learner on the GPU that wants particle data without a host
round trip would take each block's Warp arrays (e.g. ``envs[d].task.sim.state.particle_q``, on device ``d``)
with ``wp.to_torch`` / ``wp.to_jax`` or DLPack (``torch.from_dlpack(array)``): no copy on the block's own
device; torch is not needed by this module.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .env import SPHereVectorEnv


def split_worlds(num_envs: int, num_devices: int, weights=None) -> list[int]:
    """Worlds per device: as even as possible (the first devices get one more), or proportional to
    ``weights`` (e.g. measured throughput of unlike cards); every device gets at least one world."""
    if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
        raise ValueError(f"num_envs must be a positive integer; got {num_envs!r}")
    if num_devices < 1:
        raise ValueError("at least one device is needed")
    if num_envs < num_devices:
        raise ValueError(f"{num_envs} worlds cannot be spread over {num_devices} devices (at least one each)")
    if weights is None:
        base, extra = divmod(int(num_envs), num_devices)
        return [base + (1 if d < extra else 0) for d in range(num_devices)]
    w = np.asarray(weights, np.float64)
    if w.shape != (num_devices,) or not np.all(w > 0):
        raise ValueError("weights: one positive number per device")
    share = 1 + (num_envs - num_devices) * w / w.sum()  # at least one each
    counts = np.floor(share).astype(int)
    for d in np.argsort(-(share - counts))[: num_envs - counts.sum()]:
        counts[d] += 1
    return counts.tolist()


def _concat(parts):
    if isinstance(parts[0], dict):
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    return np.concatenate(parts)


class MultiDeviceVectorEnv(VectorEnv):
    """``num_envs`` worlds of a task spread over ``devices`` (one Newton model per device), one batch.

    Args:
        task: The task name (``"ClothCatch"``, ``"ClothTransport"``, ``"Pour"``) or a ``Task`` subclass.
        num_envs: Total number of worlds.
        devices: Warp devices, e.g. ``["cuda:0", "cuda:1"]`` (a device may repeat: ``["cpu", "cpu"]`` makes two
            models on the CPU, which is how the tests run it). Default: every CUDA device, else ``["cpu"]``.
        worlds_per_device: Explicit split (a list summing to ``num_envs``); default :func:`split_worlds`.
        concurrency: ``"threads"`` (one thread per device, default) or ``"serial"`` (step the blocks one after
            the other in the calling thread: for debugging, and the baseline of the benchmark).
        obs_mode, render_mode, substeps, width, height: As :class:`~sphere_envs.env.SPHereVectorEnv`.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, task="ClothCatch", num_envs: int = 4, devices=None, obs_mode: str = "state",
                 render_mode: str | None = None, substeps: int | None = None, width: int = 320,
                 height: int = 240, worlds_per_device=None, concurrency: str = "threads"):
        import warp as wp

        if devices is None:
            devices = [f"cuda:{i}" for i in range(wp.get_cuda_device_count())] or ["cpu"]
        if isinstance(devices, str):
            devices = [devices]
        self.devices = [str(wp.get_device(d)) for d in devices]  # checks each exists
        if not self.devices:
            raise ValueError("devices must name at least one device")
        if concurrency not in ("threads", "serial"):
            raise ValueError(f"concurrency must be 'threads' or 'serial'; got {concurrency!r}")
        self.concurrency = concurrency
        if worlds_per_device is None:
            counts = split_worlds(num_envs, len(self.devices))
        else:
            counts = [int(c) for c in worlds_per_device]
            if len(counts) != len(self.devices) or sum(counts) != num_envs or min(counts) < 1:
                raise ValueError(f"worlds_per_device must give each of the {len(self.devices)} devices at least one "
                                 f"world and sum to num_envs={num_envs}; got {worlds_per_device!r}")
        self.worlds_per_device = counts
        self.offsets = np.concatenate([[0], np.cumsum(counts)]).astype(int)
        # build one after the other: model building is host work (and compiles kernels once per device)
        self.envs = [SPHereVectorEnv(task, num_envs=n, obs_mode=obs_mode, render_mode=render_mode, device=d,
                                     substeps=substeps, width=width, height=height)
                     for d, n in zip(self.devices, counts, strict=True)]
        first = self.envs[0]
        self.num_envs = int(num_envs)
        self.single_observation_space = first.single_observation_space
        self.single_action_space = first.single_action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": first.metadata["render_fps"]}
        self._device_of_world = np.repeat(np.asarray(self.devices, dtype=object), counts)
        self._pool = ThreadPoolExecutor(len(self.envs), thread_name_prefix="sphere-dev") \
            if concurrency == "threads" and len(self.envs) > 1 else None
        self._started = False

    # ------------------------------------------------------------------ helpers
    @property
    def tasks(self) -> list:
        """Each device's :class:`~sphere_envs.tasks.Task` (its worlds in order)."""
        return [e.task for e in self.envs]

    def locate(self, world: int) -> tuple[int, int]:
        """(device index, world index within that device's model) of world ``world``."""
        if not 0 <= world < self.num_envs:
            raise IndexError(world)
        d = int(np.searchsorted(self.offsets, world, side="right") - 1)
        return d, int(world - self.offsets[d])

    def _blocks(self, x):
        return [x[a:b] for a, b in zip(self.offsets[:-1], self.offsets[1:], strict=True)]

    def _map(self, fn, args):
        """``fn(env, arg)`` for every block, concurrently (one thread per device) or in turn."""
        import warp as wp

        def run(env_arg):
            env, arg = env_arg
            with wp.ScopedDevice(env.task.sim.device):
                return fn(env, arg)

        pairs = list(zip(self.envs, args, strict=True))
        if self._pool is None:
            return [run(p) for p in pairs]
        return list(self._pool.map(run, pairs))  # re-raises a block's exception here

    def _infos(self, parts: list[dict]) -> dict:
        out = {}
        keys = [k for k in parts[0] if not k.startswith("_")]
        for k in keys:
            out[k] = np.concatenate([np.asarray(p[k]) for p in parts])
            out[f"_{k}"] = np.ones(self.num_envs, bool)
        out["device"] = self._device_of_world.copy()
        out["_device"] = np.ones(self.num_envs, bool)
        return out

    # ------------------------------------------------------------------ VectorEnv API
    def reset(self, *, seed=None, options: dict[str, Any] | None = None):
        seeds = [None] * len(self.envs)
        if seed is not None:
            if isinstance(seed, (list, tuple, np.ndarray)):
                every = [int(x) for x in seed]
                if len(every) != self.num_envs:
                    raise ValueError(f"expected {self.num_envs} seeds; got {len(every)}")
            else:
                every = [int(seed) + i for i in range(self.num_envs)]
            seeds = [list(b) for b in self._blocks(every)]
            self._np_random, self._np_random_seed = gym.utils.seeding.np_random(every[0])
            self.action_space.seed(every[0])
        opts = [dict(options or {}) for _ in self.envs]
        if options and "reset_mask" in options:
            mask = np.asarray(options["reset_mask"], bool).reshape(self.num_envs)
            for o, m in zip(opts, self._blocks(mask), strict=True):
                o["reset_mask"] = m
        res = self._map(lambda env, a: env.reset(seed=a[0], options=a[1] or None), list(zip(seeds, opts, strict=True)))
        self._started = True
        return _concat([r[0] for r in res]), self._infos([r[1] for r in res])

    def step(self, actions):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        actions = np.asarray(actions, np.float32).reshape(self.num_envs, -1)
        res = self._map(lambda env, a: env.step(a), self._blocks(actions))
        obs = _concat([r[0] for r in res])
        reward = np.concatenate([r[1] for r in res])
        terminated = np.concatenate([r[2] for r in res])
        truncated = np.concatenate([r[3] for r in res])
        return obs, reward, terminated, truncated, self._infos([r[4] for r in res])

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return tuple(img for env in self.envs for img in env.render())

    def close_extras(self, **kwargs):
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
        for env in self.envs:
            env.close()
