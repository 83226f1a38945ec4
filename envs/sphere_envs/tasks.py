# SPDX-License-Identifier: Apache-2.0
"""The three tasks: their scenes (one world), action mapping, observations, reward and termination.

Everything here works on all worlds at once (arrays with a leading world axis ``N``); the environments in
:mod:`sphere_envs.env` wrap it for one world (``gymnasium.Env``) or many (``gymnasium.vector.VectorEnv``).
Units: metres, seconds, radians; z is up, gravity 9.81 m/s^2.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from sphere_newton import SPHConfig
from sphere_newton.cloth import MATERIALS, ClothConfig

from .sim import BatchedSim, WorldBuilder


def _arc_angle(ratio: float) -> float:
    """Half-angle phi of a circular arc whose chord is ``ratio`` x its length (sin(phi) / phi = ratio)."""
    lo, hi = 1.0e-6, math.pi
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if math.sin(mid) / mid > ratio:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)

POINTS = 64  # fluid particles in the point-cloud observation tier
MAX_DENSITY_RATIO = 1.6  # a splash landing at 2.5 ms fixed DFSPH steps compresses a few particles to ~1.35


@dataclass
class Measures:
    """Per-world quantities after a step (arrays of length N)."""

    in_target: np.ndarray  # fraction of the task's fluid in the target region
    spilled: np.ndarray  # fraction spilled (left the domain or on the floor outside the target)
    extra: dict


class Task(ABC):
    """Base class. Subclasses set the class attributes and implement the scene and the task logic."""

    name = "task"
    spacing = 0.02
    control_dt = 0.05
    substeps = 20
    max_steps = 40
    action_dim = 0
    state_dim = 0
    domain = ((-0.5, -0.5, 0.0), (0.5, 0.5, 0.8))
    material = "denim"
    camera = dict(target=(0.0, 0.0, 0.2), distance=0.9, azimuth=-60.0, elevation=25.0)

    def __init__(self, num_worlds: int, device=None, substeps: int | None = None):
        self.num_worlds = num_worlds
        if substeps is not None:
            self.substeps = int(substeps)
        self.sim = BatchedSim(self.build_world, num_worlds, self.spacing, self.control_dt, self.substeps,
                              self.fluid_config(), self.cloth_config(), contact_iterations=3, device=device)
        fl = self.sim.fluid_per_world
        self.point_ids = self.sim.fluid_local[np.linspace(0, fl - 1, POINTS).round().astype(int)]
        self.steps = np.zeros(num_worlds, np.int64)
        self.randomization = np.zeros((num_worlds, 3), np.float32)

    # ------------------------------------------------------------------ configuration
    def fluid_config(self) -> SPHConfig:
        return SPHConfig(method="dfsph", speed_of_sound=30.0, max_density_ratio=MAX_DENSITY_RATIO,
                         domain_lower=self.domain[0], domain_upper=self.domain[1])

    def cloth_config(self) -> ClothConfig | None:
        # 8 Gauss-Seidel iterations, as the coupling's scenes (sphere_newton.scene.coupled): with 2 the cloth
        # stretched ~16% under ClothTransport's water (13 x the cloth's mass) and spilled it over its edge
        return ClothConfig.from_material(self.material, substeps=1, iterations=8, use_bending=False)

    @abstractmethod
    def build_world(self, w: WorldBuilder) -> None:
        """Add one world's fluid, cloth, bodies and colliders."""

    # ------------------------------------------------------------------ spaces
    def action_space(self) -> spaces.Box:
        return spaces.Box(-1.0, 1.0, (self.action_dim,), np.float32)

    def state_space(self) -> spaces.Box:
        low, high = self.state_bounds()
        return spaces.Box(low, high, (self.state_dim,), np.float32)

    @abstractmethod
    def state_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Finite (low, high) of each ``state`` component, from the task's geometry: positions inside the
        workspace or the domain, fractions and the episode time fraction in [0, 1]. The observation is clipped to
        them (:meth:`clip_state`)."""

    def clip_state(self, state: np.ndarray) -> np.ndarray:
        low, high = self.state_bounds()
        return np.clip(state, low, high).astype(np.float32)

    def points_space(self) -> spaces.Box:
        lo, hi = self.domain
        return spaces.Box(np.tile(np.asarray(lo, np.float32), (POINTS, 1)),
                          np.tile(np.asarray(hi, np.float32), (POINTS, 1)), (POINTS, 3), np.float32)

    # ------------------------------------------------------------------ per-task logic
    def randomize(self, rng: np.random.Generator) -> np.ndarray:
        """Draw one world's episode randomization (3 numbers)."""
        return np.zeros(3, np.float32)

    def reset_worlds(self, mask: np.ndarray, draws: np.ndarray) -> None:
        self.randomization[mask] = draws[mask]
        self.steps[mask] = 0
        self.sim.reset_worlds(mask)

    @abstractmethod
    def apply_actions(self, actions: np.ndarray) -> None:
        """Move the handles or the cup by the actions (one row per world)."""

    @abstractmethod
    def measure(self) -> Measures:
        """Per-world quantities of the current state (fractions in target, spilled, poses)."""

    @abstractmethod
    def state_obs(self, m: Measures) -> np.ndarray:
        """The state part of the observation, one row per world."""

    @abstractmethod
    def reward(self, m: Measures, actions: np.ndarray) -> np.ndarray:
        """Per-world reward for the step."""

    @abstractmethod
    def terminated(self, m: Measures) -> tuple[np.ndarray, np.ndarray]:
        """(terminated, is_success) per world."""

    def points_obs(self) -> np.ndarray:
        lo = np.asarray(self.domain[0], np.float32)
        pts = self.sim.gather(self.point_ids, fill=tuple(lo))
        return np.clip(pts, lo, np.asarray(self.domain[1], np.float32))

    def fluid_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """All fluid positions (N x F x 3) and whether each is active (N x F)."""
        far = (1.0e6, 1.0e6, 1.0e6)
        pts = self.sim.gather(self.sim.fluid_local, fill=far)
        return pts, pts[..., 0] < 1.0e5


def _clip_step(actions: np.ndarray, scale) -> np.ndarray:
    return np.clip(np.asarray(actions, np.float32), -1.0, 1.0) * np.asarray(scale, np.float32)


# ---------------------------------------------------------------------------------------------------- ClothCatch
class ClothCatch(Task):
    """Catch water falling from a nozzle with a square cloth held at its four corners.

    Scene (one world): a 0.24 m square denim cloth (8 x 8 cells) at z = 0.2 m, its corners held by four
    kinematic handles; a round nozzle (radius 3.5 cm) 0.12 m above the cloth's centre, offset at each reset by
    a random (dx, dy) in [-4, 4] cm, shoots water down at 0.5 m/s for 0.6 s (pre-allocated particles switched
    on layer by layer; spacing 2 cm, 144 particles). Water that misses or runs off falls out of the domain
    (z < 0) and counts as spilled.

    Action: ``Box(-1, 1, (12,))``: a displacement of each corner handle (x, y, z), times 1 cm per step
    (0.2 m/s). Handles stay within 8 cm inward of their start in x and y (never outward, so the cloth is
    never stretched by them) and within 5 cm of it in z.

    Observation ``state`` (18): the four handle positions (12), the fraction of the water resting on the
    cloth, the fraction emitted so far, the fraction spilled, the episode time fraction, and the nozzle's
    offset (dx, dy).

    Reward per step: fraction of the water resting on the cloth (particles above the cloth's lowest vertex
    and within its handles' xy extent + 2 cm) minus 0.01 |a|^2. Terminated when all water is emitted and none
    is left on the cloth; truncated after 40 steps (2 s); success: at least half the water on the cloth.
    """

    name = "ClothCatch"
    max_steps = 40
    action_dim = 12
    state_dim = 18
    domain = ((-0.4, -0.4, 0.0), (0.4, 0.4, 0.6))
    camera = dict(target=(0.0, 0.0, 0.2), distance=0.75, azimuth=-60.0, elevation=30.0)
    NOZZLE = (0.0, 0.0, 0.32)
    CLOTH_Z = 0.2
    SIZE = 0.24

    def build_world(self, w: WorldBuilder) -> None:
        ids = w.add_cloth((0.0, 0.0, self.CLOTH_Z), (self.SIZE, self.SIZE), (8, 8),
                          MATERIALS[self.material].areal_density, 0.015)
        nx, ny = w.cloth_shape
        for c in (0, nx - 1, nx * (ny - 1), nx * ny - 1):
            w.add_handle([ids[c]])
        w.add_emitter(self.NOZZLE, (0.0, 0.0, -0.5), 0.035, 0.6)

    def randomize(self, rng):
        return np.array([*rng.uniform(-0.04, 0.04, 2), 0.0], np.float32)

    def reset_worlds(self, mask, draws):
        self.randomization[mask] = draws[mask]
        self.steps[mask] = 0
        self.sim.reset_worlds(mask, fluid_shift=self.randomization)

    def apply_actions(self, actions):
        sim = self.sim
        home = sim.handle_home
        target = sim.handle_pos + _clip_step(actions, 0.01).reshape(-1, 4, 3)
        inward = -np.sign(home[..., :2])  # direction towards the centre, per handle and axis
        lo = np.where(inward > 0, home[..., :2], home[..., :2] - 0.08)
        hi = np.where(inward > 0, home[..., :2] + 0.08, home[..., :2])
        target[..., :2] = np.clip(target[..., :2], lo, hi)
        target[..., 2] = np.clip(target[..., 2], home[..., 2] - 0.05, home[..., 2] + 0.05)
        self._targets = target
        return target, None

    def measure(self):
        sim = self.sim
        pts, active = self.fluid_positions()
        cloth = sim.gather(sim.cloth_local)
        zmin = cloth[..., 2].min(axis=1)
        hp = sim.handle_pos
        lo = hp[..., :2].min(axis=1) - 0.02
        hi = hp[..., :2].max(axis=1) + 0.02
        on = active & (pts[..., 2] > zmin[:, None] - 0.5 * self.spacing) & (pts[..., 2] < zmin[:, None] + 0.25)
        on &= np.all((pts[..., :2] >= lo[:, None]) & (pts[..., :2] <= hi[:, None]), axis=-1)
        total = sim.fluid_per_world
        emitted = sim.emitted()
        spilled = emitted - active.sum(axis=1) + np.sum(active & (pts[..., 2] < zmin[:, None] - 0.05), axis=1)
        return Measures(on.sum(axis=1) / total, spilled / total, {"emitted": emitted / total})

    def state_bounds(self):
        # each handle within 8 cm inward of its corner in x and y and 5 cm of it in z (apply_actions)
        home = self.sim.handle_home[0]
        inward = -np.sign(home[:, :2])
        lo = np.concatenate([np.where(inward > 0, home[:, :2], home[:, :2] - 0.08), home[:, 2:] - 0.05], 1)
        hi = np.concatenate([np.where(inward > 0, home[:, :2] + 0.08, home[:, :2]), home[:, 2:] + 0.05], 1)
        return (np.concatenate([lo.reshape(-1), np.zeros(4), np.full(2, -0.04)]).astype(np.float32),
                np.concatenate([hi.reshape(-1), np.ones(4), np.full(2, 0.04)]).astype(np.float32))

    def state_obs(self, m):
        t = self.steps / self.max_steps
        return np.concatenate([self.sim.handle_pos.reshape(-1, 12), m.in_target[:, None],
                               m.extra["emitted"][:, None], m.spilled[:, None], t[:, None],
                               self.randomization[:, :2]], axis=1).astype(np.float32)

    def reward(self, m, actions):
        return (m.in_target - 0.01 * np.sum(np.square(np.clip(actions, -1, 1)), axis=1)).astype(np.float64)

    def terminated(self, m):
        done = (m.extra["emitted"] >= 1.0) & (m.in_target <= 0.0)
        return done, m.in_target >= 0.5


# ---------------------------------------------------------------------------------------------------- ClothTransport
class ClothTransport(Task):
    """Carry water in a cloth sling held by two handles to a target region without spilling it.

    Scene: a 0.24 m square denim cloth (8 x 8 cells) at z = 0.25 m held by two kinematic handles, each a bar
    holding the two corners of one edge (x = -/+ 0.12 m); it hangs as a bowl (relaxed under gravity before the
    first step). 48 water particles (an 8 x 8 x 6 cm block, spacing 2 cm) drop into it from 2 cm above its
    lowest point. The target
    region is a 24 x 20 x 24 cm box centred 0.2 m (+/- 5 cm at random, each reset) along +x and +/- 3 cm in
    y from the start, at the handles' height.

    Action: ``Box(-1, 1, (6,))``: a displacement (x, y, z) of each handle, times 1 cm per step. The handles
    stay in x in [-0.35, 0.55], y in [-0.2, 0.2], z in [0.15, 0.4] m, and their distance between 12 cm and
    the cloth's 24 cm rest length (the second handle is moved back along the line between them).

    Observation ``state`` (15): both handle positions (6), the target centre (3), the fraction of the water
    in the target, the fraction spilled, the water's centroid (3), the episode time fraction.

    Reward per step: fraction in the target - 2 x fraction spilled - 0.01 |a|^2. Terminated on success
    (>= 80% in the target) or failure (> 50% spilled); truncated after 60 steps (3 s).
    """

    name = "ClothTransport"
    max_steps = 60
    action_dim = 6
    state_dim = 15
    domain = ((-0.5, -0.4, 0.0), (0.7, 0.4, 0.6))
    camera = dict(target=(0.1, 0.0, 0.2), distance=0.9, azimuth=-70.0, elevation=25.0)
    CLOTH = (0.24, 0.24)  # rest size [m]
    HANDLE_GAP = 0.2  # initial distance of the handles [m]
    GATHER = 0.25  # each handle holds its edge gathered to this fraction of the cloth's width
    SAG = 0.08  # initial depth of the pouch [m]
    Z = 0.25
    TARGET_HALF = (0.12, 0.10, 0.12)

    def build_world(self, w: WorldBuilder) -> None:
        length, width = self.CLOTH
        ids = w.add_cloth((0.0, 0.0, self.Z), (length, width), (8, 8), MATERIALS[self.material].areal_density,
                          0.015)
        nx, ny = w.cloth_shape
        # each handle is a bar holding the two corners of one edge (x = -/+): the cloth hangs as a bowl
        w.add_handle([ids[0], ids[nx * (ny - 1)]])
        w.add_handle([ids[nx - 1], ids[nx * ny - 1]])
        w.relax_cloth(self.cloth_config())
        q = np.asarray([w.builder.particle_q[i] for i in ids])
        bottom = float(q[:, 2].min())
        w.add_fluid_lattice((-0.04, -0.04, bottom + 0.02), (0.04, 0.04, bottom + 0.08))

    def randomize(self, rng):
        return np.array([0.2 + rng.uniform(-0.05, 0.05), rng.uniform(-0.03, 0.03), self.Z], np.float32)

    def target_center(self):
        return self.randomization

    def target_region(self, w: int):
        """(centre, half extents) of world ``w``'s target region."""
        return self.randomization[w].copy(), np.asarray(self.TARGET_HALF, np.float32)

    def apply_actions(self, actions):
        sim = self.sim
        target = sim.handle_pos + _clip_step(actions, 0.01).reshape(-1, 2, 3)
        target = np.clip(target, np.array(self.WORKSPACE[0], np.float32), np.array(self.WORKSPACE[1], np.float32))
        d = target[:, 1] - target[:, 0]
        dist = np.linalg.norm(d, axis=1, keepdims=True)
        unit = np.where(dist > 1e-6, d / np.maximum(dist, 1e-6), np.array([1.0, 0.0, 0.0], np.float32))
        target[:, 1] = target[:, 0] + unit * np.clip(dist, 0.12, self.CLOTH[0])
        return target, None

    def measure(self):
        pts, active = self.fluid_positions()
        c = self.target_center()
        half = np.asarray(self.TARGET_HALF, np.float32)
        inside = active & np.all(np.abs(pts - c[:, None, :]) <= half, axis=-1)
        total = self.sim.fluid_per_world
        spilled = (~active).sum(axis=1) + np.sum(active & (pts[..., 2] < 0.1), axis=1)
        n = np.maximum(active.sum(axis=1), 1)
        centroid = np.where(active[..., None], pts, 0.0).sum(axis=1) / n[:, None]
        return Measures(inside.sum(axis=1) / total, spilled / total, {"centroid": centroid})

    WORKSPACE = ((-0.35, -0.2, 0.15), (0.55, 0.2, 0.4))  # the handles' box [m]

    def state_bounds(self):
        (wlo, whi), (dlo, dhi) = self.WORKSPACE, self.domain
        # the target centre: x 0.2 +/- 0.05, y +/- 0.03 (randomize), z the handles' start height, bounded by
        # their workspace (a Box with low == high in any component draws a warning from Gymnasium's checker);
        # the centroid of the active water, which stays inside the fluid's domain
        return (np.array([*wlo, *wlo, 0.15, -0.03, wlo[2], 0.0, 0.0, *dlo, 0.0], np.float32),
                np.array([*whi, *whi, 0.25, 0.03, whi[2], 1.0, 1.0, *dhi, 1.0], np.float32))

    def state_obs(self, m):
        t = self.steps / self.max_steps
        return np.concatenate([self.sim.handle_pos.reshape(-1, 6), self.target_center(), m.in_target[:, None],
                               m.spilled[:, None], m.extra["centroid"], t[:, None]], axis=1).astype(np.float32)

    def reward(self, m, actions):
        cost = 0.01 * np.sum(np.square(np.clip(actions, -1, 1)), axis=1)
        return (m.in_target - 2.0 * m.spilled - cost).astype(np.float64)

    def terminated(self, m):
        success = m.in_target >= 0.8
        return success | (m.spilled > 0.5), success


# ---------------------------------------------------------------------------------------------------- Pour
class Pour(Task):
    """Pour water from a cup into a target container.

    Scene: a 0.8 x 0.4 x 0.5 m tank (a static container); a 0.25 kg cup (inner 8 x 8 x 8 cm, walls 3 cm, five
    box shapes), its pivot at the top of the wall it pours over (+x); 80 water particles (spacing 1.5 cm,
    0.27 kg) in it; a target container (four 3 cm walls, inner 14 x 14 cm, 10 cm high) on the floor at
    x = 0.25 m. The cup starts at x = 0 (+/- 2 cm at random each reset, with its water), z = 0.2 m, upright.

    The cup is a MuJoCo body (Newton's ``SolverMuJoCo``) on a joint with three driven degrees of freedom (x, z,
    tilt about y), each with a position-velocity actuator (``STIFFNESS``, ``DAMPING``) that tracks the commanded
    pose; the fluid feels its walls, and it feels the fluid (``FluidRigidCoupling``: the water's weight and
    sloshing push it off its commanded pose).

    Action: ``Box(-1, 1, (3,))``: (dx, dz, dtilt) times (1 cm, 1 cm, 0.08 rad) per step, added to the commanded
    pose (the actuators' target, ramped over the step); commanded x in [-0.15, 0.3], z in [0.15, 0.35] m, tilt
    in [0, 2.2] rad.

    Observation ``state`` (11): the cup's actual x, z, sin and cos of its tilt, the target's centre (3), the
    fractions of the water in the cup, in the target and spilled, the episode time fraction.

    Reward per step: fraction in the target - fraction spilled - 0.01 |a|^2. Terminated on success (>= 80% in
    the target) or failure (> 50% spilled); truncated after 60 steps (3 s).
    """

    name = "Pour"
    spacing = 0.015
    max_steps = 60
    action_dim = 3
    state_dim = 11
    domain = ((-0.3, -0.2, 0.0), (0.5, 0.2, 0.5))
    camera = dict(target=(0.1, 0.0, 0.15), distance=0.8, azimuth=-90.0, elevation=15.0)
    TANK = ((0.1, 0.0, 0.25), (0.4, 0.2, 0.25))
    TARGET = ((0.25, 0.0, 0.05), (0.07, 0.07, 0.05))  # inner centre, inner half extents
    HOME = (0.0, 0.2, 0.0)
    WALL = 0.03
    CUP_MASS = 0.25  # [kg], spread over the cup's walls (the water in it is 0.27 kg)
    # the cup's actuators (x and z [N/m, N s/m], tilt [N m/rad, N m s/rad]): the full cup sags ~3 mm and
    # ~0.01 rad under its weight; about critically damped
    STIFFNESS = (2000.0, 30.0)
    DAMPING = (60.0, 0.5)

    def fluid_config(self):
        return SPHConfig(method="dfsph", speed_of_sound=30.0, max_density_ratio=MAX_DENSITY_RATIO)

    def cloth_config(self):
        return None

    def build_world(self, w: WorldBuilder) -> None:
        import warp as wp

        import newton
        from sphere_newton.scene import add_box_container, add_box_obstacle

        b = w.builder
        add_box_container(b, *self.TANK)
        w.boxes.append(("tank", self.TANK[0], self.TANK[1]))
        (tx, ty, tz), (thx, thy, thz) = self.TARGET
        t = self.WALL
        for name, c, h in (("target_-x", (tx - thx - 0.5 * t, ty, tz), (0.5 * t, thy + t, thz)),
                           ("target_+x", (tx + thx + 0.5 * t, ty, tz), (0.5 * t, thy + t, thz)),
                           ("target_-y", (tx, ty - thy - 0.5 * t, tz), (thx, 0.5 * t, thz)),
                           ("target_+y", (tx, ty + thy + 0.5 * t, tz), (thx, 0.5 * t, thz))):
            add_box_obstacle(b, c, h, label=name)
            w.boxes.append((name, c, h))
        x0, z0, _ = self.HOME
        inner = 0.08
        hi, ht = 0.5 * inner, 0.5 * t
        walls = (("cup_bottom", (-hi, 0.0, -inner - ht), (hi + t, hi + t, ht)),
                 ("cup_-x", (-inner - ht, 0.0, -hi), (ht, hi + t, hi)),
                 ("cup_+x", (ht, 0.0, -hi), (ht, hi + t, hi)),
                 ("cup_-y", (-hi, -hi - ht, -hi), (hi, ht, hi)),
                 ("cup_+y", (-hi, hi + ht, -hi), (hi, ht, hi)))
        volume = sum(8.0 * h[0] * h[1] * h[2] for _, _, h in walls)
        body = w.add_actuated_body(self.HOME, self.STIFFNESS, self.DAMPING, label="cup")
        cfg = newton.ModelBuilder.ShapeConfig(density=self.CUP_MASS / volume)
        cfg.has_particle_collision = True
        cfg.has_shape_collision = False
        self.cup_boxes = []
        for name, c, h in walls:
            b.add_shape_box(body, xform=wp.transform(wp.vec3(*c), wp.quat_identity()), hx=h[0], hy=h[1], hz=h[2],
                            cfg=cfg, label=name)
            self.cup_boxes.append((name, c, h))
        s = self.spacing
        w.add_fluid_lattice((x0 - inner, -hi + 0.005, z0 - inner), (x0, hi - 0.005, z0 - inner + 4 * s + 1e-4))

    def randomize(self, rng):
        return np.array([rng.uniform(-0.02, 0.02), 0.0, 0.0], np.float32)

    def reset_worlds(self, mask, draws):
        self.randomization[mask] = draws[mask]
        self.steps[mask] = 0
        shift = np.zeros((self.num_worlds, 3), np.float32)
        shift[:, 0] = self.randomization[:, 0]
        self.sim.reset_worlds(mask, fluid_shift=shift, body_shift=shift)

    def apply_actions(self, actions):
        pose = self.sim.body_pose + _clip_step(actions, (0.01, 0.01, 0.08)).reshape(-1, 3)
        pose = np.clip(pose, np.array([-0.15, 0.15, 0.0], np.float32), np.array([0.3, 0.35, 2.2], np.float32))
        return None, pose

    def _cup_fraction(self, pts, active):
        pose = self.sim.body_state()
        c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
        rel = pts - np.stack([pose[:, 0], np.zeros_like(pose[:, 0]), pose[:, 1]], axis=1)[:, None, :]
        # into the body frame: rotate by -angle about y
        lx = c[:, None] * rel[..., 0] - s[:, None] * rel[..., 2]
        lz = s[:, None] * rel[..., 0] + c[:, None] * rel[..., 2]
        inside = (lx >= -0.08) & (lx <= 0.0) & (np.abs(rel[..., 1]) <= 0.04) & (lz >= -0.08) & (lz <= 0.01)
        return active & inside

    def measure(self):
        pts, active = self.fluid_positions()
        (tx, ty, tz), (thx, thy, thz) = self.TARGET
        in_t = active & (np.abs(pts[..., 0] - tx) <= thx) & (np.abs(pts[..., 1] - ty) <= thy) & (pts[..., 2] <= 2 * thz)
        in_cup = self._cup_fraction(pts, active)
        total = self.sim.fluid_per_world
        low = active & (pts[..., 2] < 0.05) & ~in_t
        spilled = (~active).sum(axis=1) + low.sum(axis=1)
        return Measures(in_t.sum(axis=1) / total, spilled / total, {"in_cup": in_cup.sum(axis=1) / total})

    def state_bounds(self):
        # the cup's actual x and z lag or overshoot the commanded workspace (x [-0.15, 0.3], z [0.15, 0.35]) by
        # the actuators' error (a few mm at rest), so they are bounded by the fluid's domain; sin and cos of
        # the tilt in [-1, 1]; the target's centre is fixed, bounded by the tank (a Box with low == high in any
        # component draws a warning from Gymnasium's checker)
        dlo, dhi = self.domain
        return (np.array([dlo[0], dlo[2], -1.0, -1.0, *dlo, 0.0, 0.0, 0.0, 0.0], np.float32),
                np.array([dhi[0], dhi[2], 1.0, 1.0, *dhi, 1.0, 1.0, 1.0, 1.0], np.float32))

    def state_obs(self, m):
        pose = self.sim.body_state()
        t = self.steps / self.max_steps
        target = np.tile(np.asarray(self.TARGET[0], np.float32), (self.num_worlds, 1))
        return np.concatenate([pose[:, :2], np.sin(pose[:, 2:3]), np.cos(pose[:, 2:3]), target,
                               m.extra["in_cup"][:, None], m.in_target[:, None], m.spilled[:, None], t[:, None]],
                              axis=1).astype(np.float32)

    def reward(self, m, actions):
        cost = 0.01 * np.sum(np.square(np.clip(actions, -1, 1)), axis=1)
        return (m.in_target - m.spilled - cost).astype(np.float64)

    def terminated(self, m):
        success = m.in_target >= 0.8
        return success | (m.spilled > 0.5), success


TASKS = {cls.name: cls for cls in (ClothCatch, ClothTransport, Pour)}
