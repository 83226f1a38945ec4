# SPDX-License-Identifier: Apache-2.0
"""Write a scene's rollout to a USD file (``.usda`` / ``.usd``) as time samples, one time code per frame.

What is written (the layout is in docs/usd.md, "Results"):

- fluid: one ``UsdGeom.Points`` per world with ``points``, ``velocities``, ``widths`` (2 x radius), ``ids``
  (particle indices), ``primvars:density`` and ``primvars:pressure`` (vertex primvars) and
  ``primvars:displayColor`` (speed colour ramp), only the active particles of each frame;
- water surface (``surface=True``): one ``UsdGeom.Mesh`` per world, ``FluidSurface`` beside ``Fluid``, with
  ``points``, ``faceVertexCounts``, ``faceVertexIndices`` and ``extent`` sampled every frame (the topology
  changes with the water; :mod:`sphere_newton.viz.surface`) and ``newton:sph:role = "surface"`` (an output:
  a reload leaves it out);
- cloth: one ``UsdGeom.Mesh`` per cloth prim of the source stage (or per world) with animated ``points``;
- rigid bodies: one ``UsdGeom.Xform`` per body with animated ``xformOp:translate`` / ``xformOp:orient`` and its
  shapes beneath;
- static colliders: typed gprims (``Cube``, ``Sphere``, ``Capsule``, ``Cylinder``, ``Cone``, ``Plane``,
  ``Mesh``) with ``PhysicsCollisionAPI`` and ``newton:sph:container`` where set, containers translucent.

The fluid and cloth prims carry the ``newton:sph:*`` / ``newton:cloth:*`` attributes of the schema, and the
first frame logged is also written as the attributes' default values, so a written file loads again with
:func:`~sphere_newton.scene.load_usd` as the first frame's scene, or with ``time=k`` the fluid and cloth of
frame ``k`` (a reloaded cloth takes that frame's points as its rest shape; rigid bodies load at the first frame).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

import newton

from .colors import reference_speed, speed_colors
from .fields import initial_densities

SURFACE_COLOR = (0.25, 0.5, 0.9)  # the GL viewer's water
SUPPORT_RATIO_DIGITS = 6  # the support ratio is written rounded: support radii are float32 in the model


def _name(text: str, used: set[str]) -> str:
    from pxr import Tf  # noqa: PLC0415

    base = Tf.MakeValidIdentifier(str(text).strip("/").split("/")[-1] or "prim")
    name, k = base, 1
    while name in used:
        name = f"{base}_{k}"
        k += 1
    used.add(name)
    return name


class UsdRecorder:
    """Writes a scene's rollout to a USD stage (``timeCodesPerSecond = 1 / frame_dt``; time code = frame).

    Args:
        path: Output file (``.usda`` for text, ``.usd`` / ``.usdc`` for binary); parent directories are created.
        scene: The :class:`~sphere_newton.scene.scenes.Scene` to record.
        num_frames: Frames expected (sets the stage's end time code up front; it grows with each frame logged).
        speed_range: Speed [m/s] at the top of the colour ramp; ``None`` uses
            :func:`~sphere_newton.viz.colors.reference_speed`.
        colormap: ``"viridis"`` or ``"turbo"``.
        container_opacity: Display opacity of the container shapes (``None`` keeps them opaque).
        surface: Also write the water surface each frame (:class:`~sphere_newton.viz.surface.FluidSurface`).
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
        surface: bool = False,
    ):
        from pxr import Usd, UsdGeom, UsdPhysics  # noqa: PLC0415

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fps = 1.0 / float(scene.frame_dt)
        self.fps = round(fps) if math.isclose(fps, round(fps), rel_tol=1.0e-6) else fps
        self.speed_range = float(speed_range) if speed_range is not None else reference_speed(scene)
        self.colormap = colormap
        self.container_opacity = container_opacity
        model = scene.model
        self.model = model
        if self.path.exists():
            self.path.unlink()
        stage = Usd.Stage.CreateNew(str(self.path))
        if stage is None:
            raise OSError(f"cannot create {self.path}")
        self.stage = stage
        UsdGeom.SetStageUpAxis(stage, "XYZ"[int(model.up_axis)])
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        UsdPhysics.SetStageKilogramsPerUnit(stage, 1.0)
        stage.SetTimeCodesPerSecond(self.fps)
        stage.SetFramesPerSecond(self.fps)
        stage.SetStartTimeCode(0)
        stage.SetEndTimeCode(max(0, (num_frames or 1) - 1))
        self._end = 0
        world = UsdGeom.Xform.Define(stage, "/World")
        stage.SetDefaultPrim(world.GetPrim())
        self._write_physics_scene(scene)
        self.worlds = max(1, int(model.world_count))
        self._flags = model.particle_flags.numpy() if model.particle_count else np.zeros(0, np.int32)
        self._particle_world = model.particle_world.numpy() if model.particle_count else np.zeros(0, np.int32)
        self._write_static_shapes(scene)
        self._bodies = self._define_bodies(scene)
        self._fluids = self._define_fluids(scene)
        self._cloths = self._define_cloths(scene)
        self._surface = None
        self._surfaces = []
        if surface and self._fluids:
            from .surface import FluidSurface  # noqa: PLC0415

            self._surface = FluidSurface(scene)
            self._surfaces = self._define_surfaces()
        self._wrote_default = False
        self._fluid_ids: dict[int, np.ndarray] = {}
        self._closed = False

    # ------------------------------------------------------------------ layout
    def _prefix(self, world: int) -> str:
        return "/World" if self.worlds == 1 or world < 0 else f"/World/world_{world}"

    def _group(self, path: str) -> str:
        """Define the grouping prims of ``path`` (``world_k`` Xforms, ``Colliders``/``Bodies``/``Cloth`` Scopes)."""
        from pxr import UsdGeom  # noqa: PLC0415

        parts = path.strip("/").split("/")
        for k in range(2, len(parts) + 1):
            sub = "/" + "/".join(parts[:k])
            if not self.stage.GetPrimAtPath(sub):
                (UsdGeom.Xform if parts[k - 1].startswith("world_") else UsdGeom.Scope).Define(self.stage, sub)
        return path

    def _write_physics_scene(self, scene) -> None:
        from pxr import Gf, UsdPhysics  # noqa: PLC0415

        phys = UsdPhysics.Scene.Define(self.stage, "/World/PhysicsScene")
        g = np.asarray(self.model.gravity.numpy(), dtype=np.float64).reshape(-1, 3)[0]
        mag = float(np.linalg.norm(g))
        if mag > 0.0:
            phys.CreateGravityDirectionAttr(Gf.Vec3f(*(g / mag)))
        phys.CreateGravityMagnitudeAttr(mag)
        tsps = scene.info.get("time_steps_per_second") if isinstance(scene.info, dict) else None
        if tsps:
            import newton_usd_schemas  # noqa: F401, PLC0415 - registers NewtonSceneAPI
            from pxr import Sdf  # noqa: PLC0415

            prim = phys.GetPrim()
            prim.ApplyAPI("NewtonSceneAPI")

            prim.CreateAttribute("newton:timeStepsPerSecond", Sdf.ValueTypeNames.Int).Set(int(round(tsps)))

    def _shape_prim(self, parent: str, s: int, used: set[str], container: np.ndarray):
        """Define the gprim of shape ``s`` under ``parent`` (static transform); ``None`` for unsupported types."""
        from pxr import Gf, Sdf, UsdGeom, UsdPhysics, Vt  # noqa: PLC0415

        m = self.model
        geo = newton.GeoType(int(self._shape_type[s]))
        sc = [float(v) for v in self._shape_scale[s]]
        label = m.shape_label[s] if getattr(m, "shape_label", None) else f"shape_{s}"
        path = f"{parent}/{_name(label, used)}"
        scale = None
        if geo == newton.GeoType.BOX:
            g = UsdGeom.Cube.Define(self.stage, path)
            g.CreateSizeAttr(2.0)
            scale = sc
        elif geo == newton.GeoType.SPHERE:
            g = UsdGeom.Sphere.Define(self.stage, path)
            g.CreateRadiusAttr(sc[0])
        elif geo in (newton.GeoType.CAPSULE, newton.GeoType.CYLINDER, newton.GeoType.CONE):
            cls = {newton.GeoType.CAPSULE: UsdGeom.Capsule, newton.GeoType.CYLINDER: UsdGeom.Cylinder,
                   newton.GeoType.CONE: UsdGeom.Cone}[geo]
            g = cls.Define(self.stage, path)
            g.CreateRadiusAttr(sc[0])
            g.CreateHeightAttr(2.0 * sc[1])
            g.CreateAxisAttr("Z")
        elif geo == newton.GeoType.PLANE:
            g = UsdGeom.Plane.Define(self.stage, path)
            g.CreateAxisAttr("Z")
            g.CreateWidthAttr(2.0 * sc[0] if sc[0] > 0.0 else 20.0)
            g.CreateLengthAttr(2.0 * sc[1] if sc[1] > 0.0 else 20.0)
        elif geo == newton.GeoType.MESH and m.shape_source[s] is not None:
            src = m.shape_source[s]
            g = UsdGeom.Mesh.Define(self.stage, path)
            pts = np.asarray(src.vertices, dtype=np.float32).reshape(-1, 3)
            idx = np.asarray(src.indices, dtype=np.int32).reshape(-1)
            g.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
            g.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(idx) // 3, 3, np.int32)))
            g.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(idx))
            g.CreateSubdivisionSchemeAttr("none")
            g.CreateExtentAttr(UsdGeom.PointBased.ComputeExtent(Vt.Vec3fArray.FromNumpy(pts)))
            scale = sc
        else:
            return None
        tf = self._shape_tf[s]
        g.AddTranslateOp().Set(Gf.Vec3d(*[float(v) for v in tf[:3]]))
        g.AddOrientOp().Set(Gf.Quatf(float(tf[6]), float(tf[3]), float(tf[4]), float(tf[5])))
        if scale is not None:
            g.AddScaleOp().Set(Gf.Vec3f(*scale))
        prim = g.GetPrim()
        flags = int(self._shape_flags[s])
        if flags & int(newton.ShapeFlags.COLLIDE_PARTICLES | newton.ShapeFlags.COLLIDE_SHAPES):
            UsdPhysics.CollisionAPI.Apply(prim)
            if geo == newton.GeoType.MESH:
                UsdPhysics.MeshCollisionAPI.Apply(prim).CreateApproximationAttr("none")
        if container is not None and int(container[s]) == 1:
            prim.CreateAttribute("newton:sph:container", Sdf.ValueTypeNames.Int).Set(1)
            if self.container_opacity is not None:
                g.CreateDisplayOpacityAttr(Vt.FloatArray([float(self.container_opacity)]))
        if not flags & int(newton.ShapeFlags.VISIBLE):
            g.CreateVisibilityAttr("invisible")
        return g

    def _write_static_shapes(self, scene) -> None:
        m = self.model
        if not m.shape_count:
            self._shape_type = self._shape_body = np.zeros(0, np.int32)
            return
        self._shape_type = m.shape_type.numpy()
        self._shape_scale = m.shape_scale.numpy()
        self._shape_tf = m.shape_transform.numpy()
        self._shape_body = m.shape_body.numpy()
        self._shape_flags = m.shape_flags.numpy()
        self._shape_world = m.shape_world.numpy()
        sph = getattr(m, "sph", None)
        self._container = sph.container.numpy() if sph is not None and hasattr(sph, "container") else None
        used: dict[str, set[str]] = {}
        for s in range(m.shape_count):
            if self._shape_body[s] >= 0:
                continue
            parent = self._group(f"{self._prefix(int(self._shape_world[s]))}/Colliders")
            self._shape_prim(parent, s, used.setdefault(parent, set()), self._container)

    def _define_bodies(self, scene) -> list:
        from pxr import UsdGeom, UsdPhysics  # noqa: PLC0415

        m = self.model
        out = []
        if not m.body_count:
            return out
        body_world = m.body_world.numpy()
        masses = m.body_mass.numpy()
        used: dict[str, set[str]] = {}
        for b in range(m.body_count):
            parent = self._group(f"{self._prefix(int(body_world[b]))}/Bodies")
            label = m.body_label[b] if getattr(m, "body_label", None) else f"body_{b}"
            path = f"{parent}/{_name(label, used.setdefault(parent, set()))}"
            xf = UsdGeom.Xform.Define(self.stage, path)
            t_op, r_op = xf.AddTranslateOp(), xf.AddOrientOp()
            prim = xf.GetPrim()
            if masses[b] > 0.0:
                UsdPhysics.RigidBodyAPI.Apply(prim)
                UsdPhysics.MassAPI.Apply(prim).CreateMassAttr(float(masses[b]))
            child_used: set[str] = set()
            for s in np.nonzero(self._shape_body == b)[0]:
                self._shape_prim(path, int(s), child_used, self._container)
            out.append((b, t_op, r_op))
        return out

    def _define_fluids(self, scene) -> list:
        from pxr import Sdf, UsdGeom  # noqa: PLC0415

        m = self.model
        sph = getattr(m, "sph", None)
        rest = getattr(sph, "rest_density", None) if sph is not None else None
        if rest is None or not m.particle_count:
            return []
        rest = rest.numpy()
        support = sph.support_radius.numpy()
        radius = m.particle_radius.numpy()
        out = []
        for w in range(self.worlds):
            ids = np.nonzero((rest > 0.0) & ((self._particle_world == w) | (self._particle_world < 0)))[0]
            if len(ids) == 0:
                continue
            self._group(self._prefix(w))
            pts = UsdGeom.Points.Define(self.stage, f"{self._prefix(w)}/Fluid")
            prim = pts.GetPrim()
            spacing = float(scene.spacing) if scene.spacing else float(2.0 * radius[ids[0]])
            fluid = scene.fluid
            attrs = {
                "newton:sph:role": (Sdf.ValueTypeNames.Token, "fluid"),
                "newton:sph:spacing": (Sdf.ValueTypeNames.Double, spacing),
                "newton:sph:rest_density": (Sdf.ValueTypeNames.Float, float(rest[ids[0]])),
                "newton:sph:support_ratio": (Sdf.ValueTypeNames.Double,
                                             round(float(support[ids[0]]) / spacing, SUPPORT_RATIO_DIGITS)),
            }
            if fluid is not None:
                cfg = fluid.config
                attrs.update({
                    "newton:sph:method": (Sdf.ValueTypeNames.Token, cfg.method),
                    "newton:sph:kernel": (Sdf.ValueTypeNames.Token, cfg.kernel),
                    "newton:sph:viscosity": (Sdf.ValueTypeNames.Token, cfg.viscosity),
                    "newton:sph:boundary": (Sdf.ValueTypeNames.Token, cfg.boundary),
                })
            for name, (vtype, value) in attrs.items():
                prim.CreateAttribute(name, vtype, variability=Sdf.VariabilityUniform
                                     if vtype == Sdf.ValueTypeNames.Token else Sdf.VariabilityVarying).Set(value)
            api = UsdGeom.PrimvarsAPI(prim)
            density = api.CreatePrimvar("density", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex)
            pressure = api.CreatePrimvar("pressure", Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex)
            color = pts.CreateDisplayColorPrimvar(UsdGeom.Tokens.vertex)
            out.append((ids, pts, density, pressure, color))
        return out

    def _define_surfaces(self) -> list:
        from pxr import Sdf, UsdGeom, Vt  # noqa: PLC0415

        out = []
        for w in range(self.worlds):
            mesh = UsdGeom.Mesh.Define(self.stage, f"{self._prefix(w)}/FluidSurface")
            mesh.CreateSubdivisionSchemeAttr("none")
            mesh.CreateDisplayColorAttr(Vt.Vec3fArray([SURFACE_COLOR]))
            mesh.CreateDisplayOpacityAttr(Vt.FloatArray([0.6]))
            mesh.GetPrim().CreateAttribute("newton:sph:role", Sdf.ValueTypeNames.Token,
                                           variability=Sdf.VariabilityUniform).Set("surface")
            out.append(mesh)
        return out

    def _define_cloths(self, scene) -> list:
        from pxr import Sdf, UsdGeom, Vt  # noqa: PLC0415

        m = self.model
        if not m.tri_count:
            return []
        tris = m.tri_indices.numpy().reshape(-1, 3)
        info = scene.info if isinstance(scene.info, dict) else {}
        groups = []  # (world, name, global particle ids, local triangles, spec or None)
        ranges = info.get("cloth_ranges") or {}
        per_world = info.get("world_particle_count")
        desc = info.get("usd")
        specs = {c.path: c for c in desc.cloths} if desc is not None else {}
        if ranges and per_world:
            for w in range(self.worlds):
                for path, r in ranges.items():
                    ids = np.arange(r.start, r.stop) + w * per_world
                    local = tris[(tris[:, 0] >= ids[0]) & (tris[:, 0] <= ids[-1])] - ids[0]
                    groups.append((w, path, ids, local, specs.get(path)))
        else:
            tri_world = self._particle_world[tris[:, 0]]
            for w in np.unique(tri_world):
                t = tris[tri_world == w]
                ids = np.unique(t)
                remap = np.full(m.particle_count, -1, np.int64)
                remap[ids] = np.arange(len(ids))
                groups.append((int(w), "Cloth", ids, remap[t], None))
        out = []
        used: dict[str, set[str]] = {}
        for w, path, ids, local, spec in groups:
            parent = self._group(f"{self._prefix(w)}/Cloth")
            mesh = UsdGeom.Mesh.Define(self.stage, f"{parent}/{_name(path, used.setdefault(parent, set()))}")
            mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(local), 3, np.int32)))
            mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(local.astype(np.int32).reshape(-1)))
            mesh.CreateSubdivisionSchemeAttr("none")
            mesh.CreateDoubleSidedAttr(True)
            prim = mesh.GetPrim()
            if spec is not None:
                prim.CreateAttribute("newton:cloth:material", Sdf.ValueTypeNames.Token,
                                     variability=Sdf.VariabilityUniform).Set(spec.material)
                prim.CreateAttribute("newton:cloth:areal_density", Sdf.ValueTypeNames.Double).Set(spec.areal_density)
                prim.CreateAttribute("newton:cloth:particle_radius", Sdf.ValueTypeNames.Double).Set(
                    spec.particle_radius)
                if len(spec.pinned):
                    prim.CreateAttribute("newton:cloth:pinned", Sdf.ValueTypeNames.IntArray).Set(
                        Vt.IntArray.FromNumpy(spec.pinned.astype(np.int32)))
                from ..scene.usd_reader import CLOTH_CONFIG_FIELDS  # noqa: PLC0415

                types = {"int": Sdf.ValueTypeNames.Int, "float": Sdf.ValueTypeNames.Double,
                         "bool": Sdf.ValueTypeNames.Bool}
                for attr, (fld, kind) in CLOTH_CONFIG_FIELDS.items():
                    if fld in spec.config_overrides:
                        prim.CreateAttribute(f"newton:cloth:{attr}", types[kind]).Set(spec.config_overrides[fld])
            out.append((ids, mesh))
        return out

    # ------------------------------------------------------------------ frames
    def log_frame(self, frame: int, sim_time: float, scene, step_time: float | None = None) -> None:
        """Write the scene's current state at time code ``frame``.

        Args:
            frame: Frame index (the USD time code).
            sim_time: Simulated time [s] (``frame * frame_dt`` for a rollout stepped frame by frame; the time code
                is ``frame`` so that every frame gets its own sample).
            scene: The scene (its current ``state`` is logged).
            step_time: Unused (USD has no scalar plots); accepted for parity with :class:`RerunRecorder`.
        """
        from pxr import Usd  # noqa: PLC0415

        if self._closed:
            raise RuntimeError("UsdRecorder is closed")
        state = scene.state
        if not self._wrote_default:
            initial_densities(scene)
        # the first frame is also written as the default value: the file then loads as that frame's scene
        for t in ([Usd.TimeCode(int(frame)), Usd.TimeCode.Default()] if not self._wrote_default
                  else [Usd.TimeCode(int(frame))]):
            self._write(t, scene, state)
        self._wrote_default = True
        if int(frame) > self._end:
            self._end = int(frame)
            self.stage.SetEndTimeCode(max(self._end, self.stage.GetEndTimeCode()))

    def _write(self, t, scene, state) -> None:
        from pxr import Gf, UsdGeom, Vt  # noqa: PLC0415

        if self._fluids or self._cloths:
            q = state.particle_q.numpy()
            qd = state.particle_qd.numpy()
        if self._fluids:
            flags = scene.model.particle_flags.numpy()
            sph = getattr(state, "sph", None)
            dens = sph.density.numpy() if sph is not None and hasattr(sph, "density") else None
            pres = sph.pressure.numpy() if sph is not None and hasattr(sph, "pressure") else None
            radius = scene.model.particle_radius.numpy()
            for k, (ids, pts, density, pressure, color) in enumerate(self._fluids):
                sel = ids[(flags[ids] & int(newton.ParticleFlags.ACTIVE)) != 0]
                p = q[sel].astype(np.float32)
                v = qd[sel].astype(np.float32)
                pts.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(p), t)
                pts.GetVelocitiesAttr().Set(Vt.Vec3fArray.FromNumpy(v), t)
                previous = self._fluid_ids.get(k)
                if t.IsDefault() or previous is None or not np.array_equal(previous, sel):
                    # ids and widths change only with the active set (emitters); USD holds them in between
                    pts.GetWidthsAttr().Set(Vt.FloatArray.FromNumpy((2.0 * radius[sel]).astype(np.float32)), t)
                    pts.GetIdsAttr().Set(Vt.Int64Array.FromNumpy(sel.astype(np.int64)), t)
                    if not t.IsDefault():
                        self._fluid_ids[k] = sel
                if dens is not None:
                    density.Set(Vt.FloatArray.FromNumpy(dens[sel].astype(np.float32)), t)
                if pres is not None:
                    pressure.Set(Vt.FloatArray.FromNumpy(pres[sel].astype(np.float32)), t)
                rgb = speed_colors(v, self.speed_range, name=self.colormap).astype(np.float32) / 255.0
                color.Set(Vt.Vec3fArray.FromNumpy(rgb.reshape(-1, 3)), t)
                extent = UsdGeom.PointBased.ComputeExtent(pts.GetPointsAttr().Get(t)) if len(p) else None
                if extent is not None:
                    pts.GetExtentAttr().Set(extent, t)
        if self._surface is not None:
            for mesh, (verts, tris) in zip(self._surfaces, self._surface.extract(scene), strict=True):
                pts = Vt.Vec3fArray.FromNumpy(verts)
                mesh.GetPointsAttr().Set(pts, t)
                mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray.FromNumpy(np.full(len(tris), 3, np.int32)), t)
                mesh.GetFaceVertexIndicesAttr().Set(Vt.IntArray.FromNumpy(tris.reshape(-1)), t)
                mesh.GetExtentAttr().Set(UsdGeom.PointBased.ComputeExtent(pts) if len(verts) else
                                         Vt.Vec3fArray([Gf.Vec3f(0.0), Gf.Vec3f(0.0)]), t)
        for ids, mesh in self._cloths:
            pts = Vt.Vec3fArray.FromNumpy(q[ids].astype(np.float32))
            mesh.GetPointsAttr().Set(pts, t)
            mesh.GetVelocitiesAttr().Set(Vt.Vec3fArray.FromNumpy(qd[ids].astype(np.float32)), t)
            mesh.GetExtentAttr().Set(UsdGeom.PointBased.ComputeExtent(pts), t)
        if self._bodies:
            body_q = state.body_q.numpy()
            for b, t_op, r_op in self._bodies:
                x = body_q[b]
                t_op.Set(Gf.Vec3d(*[float(v) for v in x[:3]]), t)
                r_op.Set(Gf.Quatf(float(x[6]), float(x[3]), float(x[4]), float(x[5])), t)

    def close(self) -> None:
        """Save the stage to the file (safe to call twice)."""
        if self._closed:
            return
        self._closed = True
        self.stage.SetEndTimeCode(self._end)
        self.stage.GetRootLayer().Save()

    def __enter__(self) -> UsdRecorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
