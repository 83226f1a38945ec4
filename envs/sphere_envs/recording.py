# SPDX-License-Identifier: Apache-2.0
"""Record rollouts to a Rerun ``.rrd`` file (a file sink only: no viewer is spawned, no port is opened).

:class:`RecordRerun` wraps a single :class:`~sphere_envs.env.SPHereEnv`; every ``reset`` and ``step`` is logged
on the ``step`` (sequence) and ``sim_time`` (duration) timelines, episodes one after another:

- ``world/fluid``: the active fluid particles (``Points3D``);
- ``world/cloth``: the cloth (``Mesh3D``), if the task has one;
- ``world/boxes/{name}``: static boxes (walls, target container) once, ``world/body/...`` the actuated body's
  boxes under a ``Transform3D`` that follows its pose each step;
- ``action/{k}``, ``reward``, ``return``, ``info/fraction_in_target``, ``info/spilled``, ``info/diverged``,
  ``episode`` (``Scalars``).
"""

from __future__ import annotations

import os
from pathlib import Path

import gymnasium as gym
import numpy as np

FLUID_COLOR = (40, 110, 200, 255)
CLOTH_COLOR = (200, 80, 60, 255)
BOX_COLOR = (150, 160, 175, 255)
BODY_COLOR = (90, 120, 170, 255)


class RecordRerun(gym.Wrapper):
    """Write the wrapped environment's rollouts to ``path`` (``.rrd``).

    Args:
        env: A :class:`~sphere_envs.env.SPHereEnv` (or a wrapper around one).
        path: Output file; parent directories are created.
        application_id: Rerun application id.
    """

    def __init__(self, env: gym.Env, path: str | os.PathLike, application_id: str = "sphere-envs"):
        super().__init__(env)
        import rerun as rr

        self._rr = rr
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rec = rr.RecordingStream(application_id)
        self.rec.save(str(self.path))
        self.step_count = 0
        self.episode = -1
        self.episode_return = 0.0
        self._static_done = False
        self._closed = False

    @property
    def task(self):
        return self.env.unwrapped.task

    def _log_static(self) -> None:
        rr, rec, task = self._rr, self.rec, self.task
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for name, c, h in task.sim.world.boxes:
            fill = rr.components.FillMode.MajorWireframe if name == "tank" else rr.components.FillMode.Solid
            rec.log(f"world/boxes/{name}", rr.Boxes3D(centers=[c], half_sizes=[h], colors=[BOX_COLOR], fill_mode=fill),
                    static=True)
        for name, c, h in getattr(task, "cup_boxes", []):
            rec.log(f"world/body/{name}", rr.Boxes3D(centers=[c], half_sizes=[h], colors=[BODY_COLOR],
                                                    fill_mode=rr.components.FillMode.Solid), static=True)
        rec.log("info/task", rr.TextDocument(f"task: {task.name}\n{type(task).__doc__ or ''}"), static=True)
        self._static_done = True

    def _log_state(self) -> None:
        rr, rec, task = self._rr, self.rec, self.task
        sim = task.sim
        rec.set_time("step", sequence=self.step_count)
        rec.set_time("sim_time", duration=float(self.step_count * task.control_dt))
        q, flags = sim.world_particles(0)
        fl = sim.fluid_local
        active = (flags[fl] & 1) != 0
        rec.log("world/fluid", rr.Points3D(q[fl][active], radii=0.5 * task.spacing, colors=FLUID_COLOR))
        if sim.cloth is not None:
            tris = np.asarray(sim.world.builder.tri_indices, np.int32).reshape(-1, 3)
            cloth = sim.cloth_local
            remap = np.full(sim.particles_per_world, -1, np.int64)
            remap[cloth] = np.arange(len(cloth))
            rec.log("world/cloth", rr.Mesh3D(vertex_positions=q[cloth], triangle_indices=remap[tris],
                                             vertex_colors=np.tile(CLOTH_COLOR, (len(cloth), 1))))
        if sim.has_body:
            xf = sim.body_transform(0)
            rec.log("world/body", rr.Transform3D(translation=xf[:3], quaternion=rr.Quaternion(xyzw=xf[3:])))

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        if not self._static_done:
            self._log_static()
        self.episode += 1
        self.episode_return = 0.0
        self._log_state()
        self.rec.log("episode", self._rr.Scalars(float(self.episode)))
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.step_count += 1
        self.episode_return += float(reward)
        rr, rec = self._rr, self.rec
        self._log_state()
        for k, a in enumerate(np.asarray(action, np.float64).ravel()):
            rec.log(f"action/{k}", rr.Scalars(float(a)))
        rec.log("reward", rr.Scalars(float(reward)))
        rec.log("return", rr.Scalars(self.episode_return))
        for key in ("fraction_in_target", "spilled", "max_speed", "fluid_iterations"):
            if key in info:
                rec.log(f"info/{key}", rr.Scalars(float(info[key])))
        rec.log("info/diverged", rr.Scalars(float(bool(info.get("diverged", False)))))
        return obs, reward, terminated, truncated, info

    def close(self):
        if not self._closed:
            self._closed = True
            self.rec.flush()
            self.rec.disconnect()
        super().close()
