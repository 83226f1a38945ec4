# SPDX-License-Identifier: Apache-2.0
"""Record a fluid rollout to a USD file (``.usda`` / ``.usd``) as time samples, through Newton's ``ViewerUSD``."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import warp as wp

import newton
from newton.viewer import ViewerUSD

from .colors import reference_speed, speed_colors

OTHER_PARTICLE_COLOR = (0.7, 0.6, 0.4)  # Newton's default particle colour, for active non-fluid particles


class _FluidViewerUSD(ViewerUSD):
    """``ViewerUSD`` that colours particles by speed and draws the fluid containers translucent.

    Both are done through ``ViewerBase`` hooks of Newton 1.8 (``_log_particles``,
    ``_sync_shape_opacities_from_model``); without them it behaves like a plain ``ViewerUSD``.
    """

    def __init__(self, *args, speed_range: float, colormap: str, container_opacity: float | None, **kwargs):
        self.speed_range = speed_range
        self.colormap = colormap
        self.container_opacity = container_opacity
        self._display_opacity = None
        super().__init__(*args, **kwargs)

    def set_model(self, model: newton.Model | None):
        super().set_model(model)
        self._display_opacity = None
        if model is None or self.container_opacity is None or model.shape_opacity is None:
            return
        container = getattr(getattr(model, "sph", None), "container", None)
        if container is None or model.shape_count == 0:
            return
        opacity = model.shape_opacity.numpy().copy()
        inside = container.numpy() == 1
        opacity[inside] = np.minimum(opacity[inside], self.container_opacity)
        self._display_opacity = wp.array(opacity, dtype=wp.float32, device=model.device)

    def _sync_shape_opacities_from_model(self):
        # the viewer repacks model.shape_opacity every frame; feed it the translucent copy instead
        if self._display_opacity is None:
            return super()._sync_shape_opacities_from_model()
        original = self.model.shape_opacity
        self.model.shape_opacity = self._display_opacity
        try:
            super()._sync_shape_opacities_from_model()
        finally:
            self.model.shape_opacity = original

    def _log_particles(self, state: newton.State):
        model = self.model
        if not model.particle_count:
            return
        active = np.ones(model.particle_count, dtype=bool)
        if model.particle_flags is not None:
            active = (model.particle_flags.numpy() & int(newton.ParticleFlags.ACTIVE)) != 0
        q = state.particle_q.numpy()[active]
        if self.world_offsets is not None and model.particle_world is not None:
            world = model.particle_world.numpy()[active]
            offsets = self.world_offsets.numpy()
            inside = world >= 0
            q[inside] += offsets[world[inside]]
        colors = np.tile(np.asarray(OTHER_PARTICLE_COLOR, dtype=np.float32), (len(q), 1))
        rest = getattr(getattr(model, "sph", None), "rest_density", None)
        fluid = rest.numpy()[active] > 0.0 if rest is not None else np.zeros(len(q), dtype=bool)
        qd = state.particle_qd.numpy()[active][fluid]
        colors[fluid] = speed_colors(qd, self.speed_range, name=self.colormap).astype(np.float32) / 255.0
        radii = model.particle_radius.numpy()[active]
        points = wp.array(q, dtype=wp.vec3, device=self.device)
        self.log_points(
            name=self._qualify("/model/particles"),
            points=self._apply_layer_transform_to_points(points),
            radii=wp.array(radii, dtype=wp.float32, device=self.device),
            colors=colors,
            hidden=not self.show_particles or self._layer_force_hidden(),
        )


class UsdRecorder:
    """Writes a scene's rollout to a USD stage, one time code per frame (``timeCodesPerSecond = 1 / frame_dt``).

    The scene's shapes are written by Newton's ``ViewerUSD`` (``set_model`` / ``log_state``); containers are
    made translucent (``container_opacity``) so the fluid stays visible. Particles are sphere instances of
    their model radius, fluid coloured by speed over ``[0, speed_range]`` (see
    :func:`~sphere_newton.viz.colors.speed_colors`). Several worlds are laid out side by side as Newton's
    viewers do.

    Args:
        path: Output file (``.usda`` for text, ``.usd`` / ``.usdc`` for binary); parent directories are created.
        scene: The :class:`~sphere_newton.scene.scenes.Scene` to record.
        num_frames: Frames the stage is sized for (``None``: unlimited).
        speed_range: Speed [m/s] at the top of the colour ramp; ``None`` uses
            :func:`~sphere_newton.viz.colors.reference_speed`.
        colormap: ``"viridis"`` or ``"turbo"``.
        container_opacity: Display opacity of the container shapes (``None`` keeps the model's).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        scene,
        *,
        num_frames: int | None = None,
        speed_range: float | None = None,
        colormap: str = "viridis",
        container_opacity: float | None = 0.15,
    ):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fps = 1.0 / float(scene.frame_dt)
        self.fps = round(fps) if math.isclose(fps, round(fps), rel_tol=1.0e-6) else fps
        up_axis = "XYZ"[int(scene.model.up_axis)]
        self.viewer = _FluidViewerUSD(
            str(self.path),
            fps=self.fps,
            up_axis=up_axis,
            num_frames=num_frames,
            speed_range=float(speed_range) if speed_range is not None else reference_speed(scene),
            colormap=colormap,
            container_opacity=container_opacity,
        )
        self.viewer.show_particles = True
        self.viewer.set_model(scene.model)
        self._closed = False

    def log_frame(self, frame: int, sim_time: float, scene, step_time: float | None = None) -> None:
        """Write the scene's current state at time code ``frame``.

        Args:
            frame: Frame index (the USD time code).
            sim_time: Simulated time [s]; the time code is taken from ``frame`` so that every frame gets its own
                sample (``sim_time`` is ``frame * frame_dt`` for a rollout stepped frame by frame).
            scene: The scene (its current ``state`` is logged).
            step_time: Unused (USD has no scalar plots); accepted for parity with :class:`RerunRecorder`.
        """
        if self._closed:
            raise RuntimeError("UsdRecorder is closed")
        self.viewer.begin_frame(int(frame) / self.fps)
        self.viewer.log_state(scene.state)
        self.viewer.end_frame()

    def close(self) -> None:
        """Save the stage to the file (safe to call twice)."""
        if self._closed:
            return
        self._closed = True
        self.viewer.close()

    def __enter__(self) -> UsdRecorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
