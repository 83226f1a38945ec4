# SPDX-License-Identifier: Apache-2.0
"""Small NumPy colormaps for particle colouring: scalar (e.g. speed) -> RGB ``uint8``.

Two ramps are provided, both defined on ``[0, 1]`` as 17 evenly spaced stops (matplotlib's tables sampled
at 0, 1/16, ..., 1) with linear interpolation in between (within 7/255 of matplotlib's 256-entry tables):

- ``"viridis"`` (default): perceptually uniform, dark purple (0) -> teal (0.5) -> yellow (1).
- ``"turbo"``: Google's Turbo rainbow, dark blue (0) -> green (0.5) -> dark red (1).

Values are mapped linearly from ``[vmin, vmax]`` to ``[0, 1]`` and clipped, so anything at or below ``vmin``
gets the first colour and anything at or above ``vmax`` the last; non-finite values get the first colour.
"""

from __future__ import annotations

import numpy as np

__all__ = ["COLORMAPS", "colormap", "reference_speed", "speed_colors"]

_VIRIDIS = (
    (68, 1, 84), (72, 24, 106), (71, 45, 123), (66, 64, 134), (59, 82, 139), (51, 99, 141), (44, 114, 142),
    (38, 130, 142), (33, 145, 140), (31, 160, 136), (40, 174, 128), (63, 188, 115), (94, 201, 98),
    (132, 212, 75), (173, 220, 48), (216, 226, 25), (253, 231, 37),
)  # fmt: skip

_TURBO = (
    (48, 18, 59), (64, 64, 162), (70, 107, 227), (66, 148, 255), (40, 188, 235), (24, 221, 194), (50, 242, 152),
    (109, 254, 98), (164, 252, 60), (205, 236, 52), (238, 207, 58), (253, 172, 52), (251, 126, 33),
    (235, 80, 14), (208, 47, 5), (169, 22, 1), (122, 4, 3),
)  # fmt: skip

COLORMAPS: dict[str, np.ndarray] = {
    "viridis": np.array(_VIRIDIS, dtype=np.float64),
    "turbo": np.array(_TURBO, dtype=np.float64),
}
"""Colormap name -> ``(K, 3)`` RGB stops (0-255) evenly spaced on ``[0, 1]``."""


def colormap(values: np.ndarray, vmin: float = 0.0, vmax: float = 1.0, name: str = "viridis") -> np.ndarray:
    """Map scalars to colours.

    Args:
        values: Array of any shape.
        vmin: Value mapped to the first colour of the ramp.
        vmax: Value mapped to the last colour (must be greater than ``vmin``).
        name: ``"viridis"`` or ``"turbo"``.

    Returns:
        ``uint8`` array of shape ``values.shape + (3,)``.
    """
    if name not in COLORMAPS:
        raise ValueError(f"unknown colormap {name!r}; available: {', '.join(COLORMAPS)}")
    if not vmax > vmin:
        raise ValueError(f"vmax must be greater than vmin; got vmin={vmin!r}, vmax={vmax!r}")
    stops = COLORMAPS[name]
    v = np.asarray(values, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        t = np.clip((v - vmin) / (vmax - vmin), 0.0, 1.0)
    t = np.where(np.isfinite(t), t, 0.0)
    x = t * (len(stops) - 1)
    i = np.minimum(x.astype(np.int64), len(stops) - 2)
    f = (x - i)[..., None]
    rgb = (1.0 - f) * stops[i] + f * stops[i + 1]
    return np.rint(rgb).astype(np.uint8)


def speed_colors(velocities: np.ndarray, vmax: float, vmin: float = 0.0, name: str = "viridis") -> np.ndarray:
    """Colour particles by speed.

    Args:
        velocities: ``(N, 3)`` velocities [m/s], or ``(N,)`` speeds.
        vmax: Speed [m/s] that gets the last colour of the ramp.
        vmin: Speed [m/s] that gets the first colour.
        name: Colormap name, see :func:`colormap`.

    Returns:
        ``(N, 3)`` ``uint8`` RGB.
    """
    v = np.asarray(velocities, dtype=np.float64)
    speed = np.linalg.norm(v, axis=-1) if v.ndim == 2 else v
    return colormap(speed, vmin, vmax, name)


def reference_speed(scene) -> float:
    """Default top of the speed colour range for a scene: the free-fall speed ``sqrt(2 g H)`` [m/s].

    ``H`` is the tallest container's height along the model's up axis (box: twice the half extent; sphere:
    the diameter), or the fluid's initial height where there is no container; ``g`` is the model's gravity
    magnitude. Returns 1 m/s where that is zero (no gravity).
    """
    model = scene.model
    up = int(model.up_axis)
    heights = [2.0 * (c.size if c.kind == "sphere" else c.size[up]) for c in getattr(scene, "containers", [])]
    if not heights and model.particle_count:
        z = model.particle_q.numpy()[:, up]
        heights = [float(z.max() - z.min())]
    g = float(np.linalg.norm(model.gravity.numpy()[0])) if model.gravity is not None else 0.0
    v = float(np.sqrt(2.0 * g * max(heights, default=0.0)))
    return v if v > 0.0 else 1.0
