# SPDX-License-Identifier: Apache-2.0
"""Lock-step pieces: how many equal pieces a coupled frame is cut into, so the fluid takes one CFL substep per
piece and the cloth steps after each, with no host read inside a frame.

A frame's pieces all have the same length, known when the frame is recorded (the cloth and the emitters take
it as a plain float, so the frame can be captured); each piece is one coupled step (fluid, cloth, bodies). There
are at least as many pieces as the scene's coupled steps a frame (``min_pieces``: the rigid bodies' or the
physics scene's step is a longest step, not a step count), and otherwise as few as the fluid needs: a frame of
10 coupled steps whose fluid needs 12 substeps takes 12 pieces, not 20. Inside a piece the fluid still decides
its substeps on the device (``SolverSPH.step``: a device loop, or on CUDA one unrolled substep per piece): a
piece longer than the CFL bound is split there, never taken whole. After each piece a one-thread kernel records
the smallest CFL bound and the most fluid substeps a piece took (or, unrolled, asked for); after the frame
:meth:`LockStep.update` reads those two numbers (one host read, between frames) and picks the next frame's
count: the fewest pieces each 10% shorter than the smallest CFL bound (a piece split in two steps the cloth
once for two fluid substeps, and on CUDA an unrolled piece cannot be split at all), at least one more if a
piece was split, and fewer only when the bound asks for less than 95% of them (a captured frame is recorded
again when the count changes, unless the stepper kept one of that count). The margin is for a bound that falls
within the frame; where the smallest bound was the fluid's ``dt_max`` (a cap the scene set, e.g. the USD
physics scene's step, not a CFL bound that can fall) the pieces are ``dt_max`` long, with no margin.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from ..sph.diagnostics import F_DT_CFL, S_NEEDED, S_STEP_SUBSTEPS

MARGIN = 1.1  # each piece this much shorter than the smallest CFL bound of the last frame
# fewer pieces only when the CFL bound asks for less than this fraction of them (0.8 until 2026-12-20 kept the
# Bunny at 2000 particles at 8.5 pieces a frame against 7.8 now and the fluid alone's 7.4 substeps)
SHRINK = 0.95
MAX_PIECES = 100_000


@wp.kernel
def reset_watch(watch: wp.array[float]):
    watch[0] = 1.0e30
    watch[1] = 0.0


@wp.kernel
def watch_piece(status: wp.array[wp.int32], stats: wp.array[wp.float32], watch: wp.array[float]):
    """After a piece: the smallest CFL bound (``watch[0]``) and the most substeps a piece took or asked for."""
    dt_cfl = stats[F_DT_CFL]
    if dt_cfl > 0.0:
        watch[0] = wp.min(watch[0], dt_cfl)
    watch[1] = wp.max(watch[1], float(wp.max(status[S_STEP_SUBSTEPS], status[S_NEEDED])))


class LockStep:
    """The piece count of a fluid-cloth coupled frame (see the module doc).

    Args:
        fluid: The fluid solver (its ``status`` / ``stats`` are read on the device after each piece).
        frame_dt: The time [s] the pieces divide (a frame).
        margin: Each piece this many times shorter than the smallest CFL bound of the last frame.
        min_pieces: The fewest pieces (the scene's coupled steps a frame).
    """

    def __init__(self, fluid, frame_dt: float, margin: float = MARGIN, min_pieces: int = 1):
        self.fluid = fluid
        self.frame_dt = float(frame_dt)
        self.margin = float(margin)
        self.min_pieces = int(min_pieces)
        cfg = fluid.config
        # before any substep the bound is the WCSPH step (the iteration cap of the incompressible methods starts
        # there too, SolverSPH)
        dt0 = min(cfg.dt_max, cfg.cfl * fluid.spacing / fluid.speed_of_sound)
        self.pieces = self._target(dt0)
        """Equal pieces per frame."""
        self.watch = wp.zeros(2, dtype=float, device=fluid.model.device)
        """Device: smallest CFL bound of the frame's pieces [s], most fluid substeps in one piece."""

    def _target(self, dt_cfl: float) -> int:
        """The fewest equal pieces, at least :attr:`min_pieces`, each at least ``margin`` times shorter than
        ``dt_cfl`` (or, where ``dt_cfl`` is the fluid's ``dt_max`` cap, at most ``dt_max`` long). (The margin is
        taken on the bound itself, not on the rounded-up count: a bound of 5 ms in a 16.7 ms frame asks for 3.33
        pieces, 3.67 with the margin, so 4 pieces of 4.2 ms, not 5.)"""
        dt_max = float(self.fluid.config.dt_max)
        need = self.frame_dt / dt_max
        if dt_cfl < dt_max * (1.0 - 1.0e-6):
            need = max(need, self.margin * self.frame_dt / dt_cfl)
        return int(min(MAX_PIECES, max(self.min_pieces, math.ceil(need - 1.0e-6))))

    @property
    def piece_dt(self) -> float:
        return self.frame_dt / self.pieces

    def begin_frame(self, frame_dt: float | None = None, min_pieces: int | None = None) -> None:
        """Before a frame's pieces: the frame and the fewest pieces as the stepper has them now (a viewer or a
        fixed step may change them between frames; the count rises to ``min_pieces`` at once), the watch reset."""
        if frame_dt is not None:
            self.frame_dt = float(frame_dt)
        if min_pieces is not None:
            self.min_pieces = int(min_pieces)
            self.pieces = max(self.pieces, self.min_pieces)
        wp.launch(reset_watch, dim=1, inputs=[self.watch], device=self.watch.device)

    def after_piece(self) -> None:
        wp.launch(watch_piece, dim=1, inputs=[self.fluid.status, self.fluid.stats, self.watch],
                  device=self.watch.device)

    def update(self) -> bool:
        """After a frame (host read): pick the next frame's piece count; True if it changed."""
        dt_cfl, most = (float(a) for a in self.watch.numpy())
        if not (np.isfinite(dt_cfl) and 0.0 < dt_cfl < 1.0e29):
            return False
        target = self._target(dt_cfl)
        if most > 1.0:  # a piece was split (or, unrolled, was too long): at least one more piece
            target = max(target, self.pieces + 1)
        if target > self.pieces or target < SHRINK * self.pieces:
            self.pieces = target
            return True
        return False
