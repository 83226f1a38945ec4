# SPDX-License-Identifier: Apache-2.0
"""Gymnasium environments for fluid-cloth tasks on sphere-newton, batched over Newton worlds.

``SPHere/ClothCatch-v0``, ``SPHere/ClothTransport-v0`` and ``SPHere/Pour-v0`` (``gymnasium.make`` for one world,
``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")`` for N worlds in one model). An installed
distribution registers them as soon as ``gymnasium`` is imported, without importing this package (a ``.pth``
startup hook, ``envs/_sphere_envs_gym.py``, loads :mod:`sphere_envs._registry` alone). ``import sphere_envs``
registers them too, with the same :func:`register_envs` (idempotent), which is what counts where the hook
does not run (a checkout on ``PYTHONPATH`` without ``pip install``, ``python -S``).
"""

from __future__ import annotations

# `from . import` binds the attribute even where the startup hook loaded sphere_envs._registry before the package
from . import _registry  # noqa: F401
from ._registry import NAMESPACE, TASK_NAMES, register_envs
from .tasks import TASKS

__all__ = ["NAMESPACE", "TASKS", "TASK_NAMES", "register_envs"]


def __getattr__(name):
    if name in ("SPHereEnv", "SPHereVectorEnv"):
        from . import env

        return getattr(env, name)
    if name in ("MultiDeviceVectorEnv", "split_worlds"):  # several devices of one host (docs/scaling.md)
        from . import multi

        return getattr(multi, name)
    if name == "SB3VecEnv":  # Stable-Baselines3 on the batched env (the `rl` extra; docs/envs.md)
        from . import sb3

        return sb3.SB3VecEnv
    raise AttributeError(name)


register_envs()
