# SPDX-License-Identifier: Apache-2.0
"""The Gymnasium ids of the tasks and their registration: the one place that defines them.

Light on purpose (no numpy, warp, newton, nor the rest of :mod:`sphere_envs`): the startup hook
(``envs/_sphere_envs_gym.py``, installed into site-packages with a ``.pth`` file) loads this file alone when
``gymnasium`` is imported, so ``gymnasium.make("SPHere/Pour-v0")`` works without ``import sphere_envs``.
Use only the standard library here and no relative imports.
"""

from __future__ import annotations

NAMESPACE = "SPHere"
# the keys of sphere_envs.tasks.TASKS (tests/test_envs_registration.py checks they agree)
TASK_NAMES = ("ClothCatch", "ClothTransport", "Pour")
ENTRY_POINT = "sphere_envs.env:SPHereEnv"
VECTOR_ENTRY_POINT = "sphere_envs.env:SPHereVectorEnv"
# each task's episode limit in control steps, its ``Task.max_steps`` (tests/test_envs_registration.py checks they
# agree): the spec's ``max_episode_steps``, so ``gym.make``'s ``TimeLimit`` truncates at the step the env does
MAX_EPISODE_STEPS = {"ClothCatch": 40, "ClothTransport": 60, "Pour": 60}


def env_id(task: str) -> str:
    return f"{NAMESPACE}/{task}-v0"


def register_envs() -> None:
    """Register the tasks with Gymnasium (idempotent: ids already in the registry are left alone)."""
    import gymnasium as gym

    for name in TASK_NAMES:
        if env_id(name) in gym.registry:
            continue
        gym.register(id=env_id(name), entry_point=ENTRY_POINT, vector_entry_point=VECTOR_ENTRY_POINT,
                     kwargs={"task": name}, max_episode_steps=MAX_EPISODE_STEPS[name], disable_env_checker=False)
