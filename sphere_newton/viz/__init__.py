# SPDX-License-Identifier: Apache-2.0
"""Recorders for fluid rollouts: :class:`RerunRecorder` (``.rrd``), :class:`UsdRecorder` (USD time samples).

Both have the same interface: ``Recorder(path, scene)``, ``log_frame(frame, sim_time, scene, step_time)``
per frame, ``close()`` at the end. They are imported lazily, so ``import sphere_newton.viz`` does not load
Rerun or USD.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .colors import COLORMAPS, colormap, reference_speed, speed_colors

if TYPE_CHECKING:
    from .rerun import RerunRecorder
    from .usd import UsdRecorder

__all__ = ["COLORMAPS", "RerunRecorder", "UsdRecorder", "colormap", "reference_speed", "speed_colors"]


def __getattr__(name: str):
    if name == "RerunRecorder":
        from .rerun import RerunRecorder

        return RerunRecorder
    if name == "UsdRecorder":
        from .usd import UsdRecorder

        return UsdRecorder
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
