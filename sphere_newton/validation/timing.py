# SPDX-License-Identifier: Apache-2.0
"""Wall-clock cost and solver counters of a validation run."""

from __future__ import annotations


class StepTimer:
    """Steps a scene frame by frame and keeps what the speed-accuracy chart needs: the wall-clock time of the
    steps (the first frame, which loads the kernels, is left out), the substeps taken, the pressure iterations
    (of the frame's last solver step, times the frame's solver steps) and the largest density error any
    substep saw."""

    def __init__(self, scene):
        self.scene = scene
        self.frames = 0
        self.wall = 0.0
        self.timed_sim_time = 0.0
        self.substeps = 0
        self.iterations = 0
        self.worst_density_error = 0.0

    def step(self) -> None:
        stepper = self.scene.stepper
        stepper.step()
        self.frames += 1
        if self.frames > 1:
            self.wall += stepper.step_time
            self.timed_sim_time += stepper.frame_dt
        d = self.scene.fluid.diagnostics()
        self.substeps = d["substeps_total"]
        self.iterations += d["iterations_step"] * stepper.substeps  # the last solver step's, for each
        self.worst_density_error = max(self.worst_density_error, d["density_error_mean"])

    def summary(self) -> dict:
        sim_time = self.frames * self.scene.stepper.frame_dt
        return {
            "sim_time": sim_time,
            "substeps_total": self.substeps,
            "dt_mean": sim_time / max(self.substeps, 1),
            "pressure_iterations_per_substep": self.iterations / max(self.substeps, 1),
            "substep_density_error_worst": self.worst_density_error,
            "seconds_per_sim_second": self.wall / self.timed_sim_time if self.timed_sim_time > 0 else float("nan"),
        }
