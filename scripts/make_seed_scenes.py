# SPDX-License-Identifier: Apache-2.0
"""Write the coupled seed scenes as USD assets with plain pxr calls: sphere_newton/assets/waterfall.usda,
bunny.usda and float.usda (the named scenes ``waterfall``, ``bunny`` and ``float`` are loaded from them).

Their numbers are those of ``sphere_newton/scene/coupled.py`` before the scenes moved to USD; the nozzles are
fixed in metres (USD emitters are resolution independent): the waterfall's sheet is as thick as the old
scene's at its default 20,000 particles (3 layers), the bunny's as the old scene's at 600 (2 layers, the
resolution its test runs at). The bunny is referenced from the installed Newton package, not copied.

Run from the repository root: python scripts/make_seed_scenes.py
"""

import math
from pathlib import Path

import newton_usd_schemas  # noqa: F401 - registers NewtonSceneAPI
import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdPhysics, Vt

from sphere_newton.cloth.assets import read_obj
from sphere_newton.scene.colliders import bunny_mesh

OUT = Path(__file__).resolve().parent.parent / "sphere_newton" / "assets"
G = 9.81


def new_stage(name: str, doc: str, time_steps: int | None = None):
    stage = Usd.Stage.CreateNew(str(OUT / name))
    UsdGeom.SetStageUpAxis(stage, "Z")
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    UsdPhysics.SetStageKilogramsPerUnit(stage, 1.0)
    stage.SetFramesPerSecond(60)
    stage.SetTimeCodesPerSecond(60)
    stage.GetRootLayer().documentation = doc
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    scene = UsdPhysics.Scene.Define(stage, "/World/PhysicsScene")
    scene.CreateGravityDirectionAttr(Gf.Vec3f(0.0, 0.0, -1.0))
    scene.CreateGravityMagnitudeAttr(G)
    if time_steps:
        scene.GetPrim().ApplyAPI("NewtonSceneAPI")
        scene.GetPrim().CreateAttribute("newton:timeStepsPerSecond", Sdf.ValueTypeNames.Int).Set(time_steps)
    return stage


def box(stage, path, center, half, container=False, opacity=None, color=None):
    cube = UsdGeom.Cube.Define(stage, path)
    cube.CreateSizeAttr(2.0)
    cube.AddTranslateOp().Set(Gf.Vec3d(*center))
    cube.AddScaleOp().Set(Gf.Vec3f(*half))
    prim = cube.GetPrim()
    UsdPhysics.CollisionAPI.Apply(prim)
    if container:
        prim.CreateAttribute("newton:sph:container", Sdf.ValueTypeNames.Int).Set(1)
    if color:
        cube.CreateDisplayColorAttr(Vt.Vec3fArray([Gf.Vec3f(*color)]))
    if opacity is not None:
        cube.CreateDisplayOpacityAttr(Vt.FloatArray([opacity]))
    return cube


def sph(prim, name, vtype, value):
    prim.CreateAttribute("newton:sph:" + name, vtype).Set(value)


def emitter(stage, path, origin, axes, speed, half, spacing, end, method, c0):
    """A rectangle nozzle: local X and Y along ``axes[0]``, ``axes[1]``, the jet along local +Z."""
    tap = UsdGeom.Xform.Define(stage, path)
    x, y = (np.asarray(a, float) for a in axes)
    z = np.cross(x, y)
    m = Gf.Matrix4d(*x, 0.0, *y, 0.0, *z, 0.0, *origin, 1.0)
    tap.AddTransformOp().Set(m)
    p = tap.GetPrim()
    tok, dbl = Sdf.ValueTypeNames.Token, Sdf.ValueTypeNames.Double
    p.CreateAttribute("newton:sph:role", tok, variability=Sdf.VariabilityUniform).Set("emitter")
    p.CreateAttribute("newton:sph:shape", tok, variability=Sdf.VariabilityUniform).Set("rectangle")
    sph(p, "half_extents", Sdf.ValueTypeNames.Double2, Gf.Vec2d(*half))
    sph(p, "velocity", Sdf.ValueTypeNames.Float3, Gf.Vec3f(0.0, 0.0, speed))
    sph(p, "spacing", dbl, spacing)
    sph(p, "end_time", dbl, end)
    p.CreateAttribute("newton:sph:method", tok, variability=Sdf.VariabilityUniform).Set(method)
    sph(p, "speed_of_sound", dbl, c0)
    return tap


# ---------------------------------------------------------------------------------------------------- Waterfall
def waterfall():
    speed, width, duration = 1.5, 0.3, 3.0
    spacing = math.sqrt(duration * speed * width * 3 / 20_000)  # 3 layers thick at 20,000 particles
    ledge_c, ledge_h = (-0.4, 0.0, 0.25), (0.1, 0.25, 0.25)
    nozzle = (ledge_c[0] + ledge_h[0], 0.0, ledge_c[2] + ledge_h[2] + 2.0 * spacing)  # at the ledge's lip
    st = new_stage("waterfall.usda", "Waterfall (seed): a 0.3 m sheet of water leaves a ledge's lip at 1.5 m/s for 3 "
                   "s, falls about 0.4 m past a rock into a tank. The nozzle is a rectangle emitter (its sheet 3 "
                   f"particles thick at the authored spacing {spacing:.5f} m, 20,000 particles in all; --particles N "
                   "rescales). "
                   "Schema: docs/usd.md. Run: sphere-newton run assets/waterfall.usda --particles 2000 --frames 60")
    box(st, "/World/Tank", (0.0, 0.0, 0.4), (0.5, 0.25, 0.4), container=True, opacity=0.15, color=(0.6, 0.7, 0.8))
    box(st, "/World/Ledge", ledge_c, ledge_h, color=(0.45, 0.4, 0.35))
    box(st, "/World/Rock", (0.05, 0.0, 0.06), (0.06, 0.15, 0.06), color=(0.4, 0.38, 0.36))
    c0 = 10.0 * math.sqrt(speed**2 + 2.0 * G * nozzle[2])
    # local X along -y (the sheet's width), local Y along -z (its thickness), the jet along +x
    emitter(st, "/World/Nozzle", nozzle, ((0.0, -1.0, 0.0), (0.0, 0.0, -1.0)), speed, (0.5 * width, 1.5 * spacing),
            spacing, duration, "wcsph", c0)
    st.GetRootLayer().Save()


# ---------------------------------------------------------------------------------------------------- Bunny
def bunny():
    height, fall_speed, duration, sheet = 0.3, 1.0, 2.0, 0.12
    thick_spacing = math.sqrt(duration * fall_speed * sheet * 2 / 600)  # 2 layers thick at 600 particles
    flow_volume = duration * fall_speed * sheet * 2.0 * thick_spacing
    spacing = (flow_volume / 20_000) ** (1.0 / 3.0)
    mesh = bunny_mesh()
    v = np.asarray(mesh.vertices, np.float64)
    scale = height / float(v[:, 1].max() - v[:, 1].min())
    rot = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # +90 deg about x: y up -> z up
    w = (v * scale) @ rot.T
    centre = np.array([0.5 * (w[:, 0].min() + w[:, 0].max()), 0.5 * (w[:, 1].min() + w[:, 1].max()), w[:, 2].min()])
    verts = w - centre
    top = 0.8 * height
    band = verts[(verts[:, 2] > top - 0.16) & (verts[:, 2] < top + 0.01)]
    cxy = band[:, :2].mean(axis=0)
    reach = float(np.max(np.linalg.norm(band[:, :2] - cxy, axis=1)))
    cloak_scale = (reach + 0.015) / 0.06  # the cloak asset's arc radius is 0.06 m
    nozzle = (float(cxy[0]), float(cxy[1]), height + 0.25)
    st = new_stage("bunny.usda", "Bunny (seed): Newton's Stanford bunny (0.3 m tall, referenced from the installed "
                   "Newton package) wearing a cotton cloak pinned at the shoulders, under a falling sheet of water "
                   f"(0.12 m wide, {2 * thick_spacing:.4f} m thick, 1 m/s, for 2 s) in a tank. Authored spacing "
                   f"{spacing:.5f} m: about 20,000 emitted particles; --particles N rescales (600 gives 2-particle "
                   "layers). Schema: docs/usd.md. "
                   "Run: sphere-newton run assets/bunny.usda --particles 600 --frames 60 --viewer usd --out out.usda")
    box(st, "/World/Tank", (0.0, 0.0, 0.35), (0.35, 0.35, 0.35), container=True, opacity=0.15,
        color=(0.6, 0.7, 0.8))
    b = UsdGeom.Xform.Define(st, "/World/Bunny")
    b.GetPrim().GetReferences().AddReference("newton/examples/assets/bunny.usd")
    b.AddTranslateOp().Set(Gf.Vec3d(*(-centre)))
    b.AddRotateXOp().Set(90.0)  # the bunny file is Y-up
    b.AddScaleOp().Set(Gf.Vec3f(scale))
    over = st.OverridePrim("/World/Bunny/bunny")
    UsdPhysics.CollisionAPI.Apply(over)
    UsdPhysics.MeshCollisionAPI.Apply(over).CreateApproximationAttr("none")
    # the cloak (sphere_newton/cloth/assets/cloak.obj), placed and scaled around the bunny's back
    from sphere_newton.scene.coupled import cloak_asset  # noqa: PLC0415

    cv, faces = read_obj(cloak_asset())
    # in float32 as ModelBuilder.add_cloth_mesh(pos, scale) places it, so the loaded cloak is bit for bit the one
    # the Python scene made
    pts = np.asarray(cv, np.float32) * np.float32(cloak_scale) + np.asarray([cxy[0], cxy[1], top], np.float32)
    pinned = [i for i, p in enumerate(pts) if p[2] > top - 1.0e-4]
    cloak = UsdGeom.Mesh.Define(st, "/World/Cloak")
    points = Vt.Vec3fArray([Gf.Vec3f(*(float(c) for c in p)) for p in pts])
    cloak.CreatePointsAttr(points)
    cloak.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(faces)))
    cloak.CreateFaceVertexIndicesAttr(Vt.IntArray([int(i) for i in np.asarray(faces).ravel()]))
    cloak.CreateSubdivisionSchemeAttr("none")
    cloak.CreateDoubleSidedAttr(True)
    cloak.CreateDisplayColorAttr(Vt.Vec3fArray([Gf.Vec3f(0.75, 0.2, 0.2)]))
    cloak.CreateExtentAttr(UsdGeom.PointBased.ComputeExtent(points))
    p = cloak.GetPrim()
    p.CreateAttribute("newton:cloth:material", Sdf.ValueTypeNames.Token, variability=Sdf.VariabilityUniform).Set(
        "cotton")
    p.CreateAttribute("newton:cloth:pinned", Sdf.ValueTypeNames.IntArray).Set(Vt.IntArray(pinned))
    p.CreateAttribute("newton:cloth:particle_radius", Sdf.ValueTypeNames.Double).Set(0.005)
    p.CreateAttribute("newton:cloth:substeps", Sdf.ValueTypeNames.Int).Set(1)
    p.CreateAttribute("newton:cloth:iterations", Sdf.ValueTypeNames.Int).Set(8)
    c0 = 10.0 * math.sqrt(fall_speed**2 + 2.0 * G * nozzle[2])
    # local X along -y (the sheet's width), local Y along -x (its thickness), the jet down
    emitter(st, "/World/Nozzle", nozzle, ((0.0, -1.0, 0.0), (-1.0, 0.0, 0.0)), fall_speed,
            (0.5 * sheet, thick_spacing), spacing, duration, "dfsph", c0)
    st.GetRootLayer().Save()


# ---------------------------------------------------------------------------------------------------- Float
def float_scene():
    (cx, cy, cz), (hx, hy, hz) = (0.0, 0.0, 0.25), (0.3, 0.2, 0.25)
    depth = 0.15
    spacing = (4.0 * hx * hy * depth / 20_000) ** (1.0 / 3.0)
    st = new_stage("float.usda", "Float (seed): boxes of 250, 500 and 2000 kg/m^3 (UsdPhysics rigid bodies, stepped "
                   "by Newton's SolverMuJoCo, two-way coupled with the fluid) dropped into a tank of water 0.15 m "
                   f"deep. Authored spacing {spacing:.5f} m: 20,000 particles; --particles N rescales. WCSPH (two-way "
                   "rigid coupling takes WCSPH or DFSPH). Schema: docs/usd.md. "
                   "Run: sphere-newton run assets/float.usda --particles 2000 --frames 60", time_steps=600)
    box(st, "/World/Tank", (cx, cy, cz), (hx, hy, hz), container=True, opacity=0.15, color=(0.6, 0.7, 0.8))
    floor = UsdGeom.Plane.Define(st, "/World/RigidFloor")  # the bodies land on it; the fluid has the tank's floor
    floor.CreateAxisAttr("Z")
    floor.CreateWidthAttr(4.0)
    floor.CreateLengthAttr(4.0)
    UsdPhysics.CollisionAPI.Apply(floor.GetPrim())
    floor.GetPrim().CreateAttribute("newton:sph:particle_collision", Sdf.ValueTypeNames.Int).Set(0)
    water = UsdGeom.Cube.Define(st, "/World/Water")
    water.CreateSizeAttr(1.0)
    water.AddTranslateOp().Set(Gf.Vec3d(cx, cy, 0.5 * depth))
    water.AddScaleOp().Set(Gf.Vec3f(2 * hx, 2 * hy, depth))
    water.CreateDisplayColorAttr(Vt.Vec3fArray([Gf.Vec3f(0.2, 0.45, 0.9)]))
    p = water.GetPrim()
    p.CreateAttribute("newton:sph:role", Sdf.ValueTypeNames.Token, variability=Sdf.VariabilityUniform).Set("fluid")
    sph(p, "spacing", Sdf.ValueTypeNames.Double, spacing)
    p.CreateAttribute("newton:sph:method", Sdf.ValueTypeNames.Token, variability=Sdf.VariabilityUniform).Set("wcsph")
    sph(p, "speed_of_sound", Sdf.ValueTypeNames.Double, 10.0 * math.sqrt(2.0 * G * 0.1 + 2.0 * G * depth))
    half = (0.05, 0.05, 0.03)
    for rho, x in ((250.0, -0.17), (500.0, 0.0), (2000.0, 0.17)):
        b = box(st, f"/World/Box_{int(rho)}", (x, 0.0, depth + 0.1), half, color=(0.8, 0.6, 0.3))
        UsdPhysics.RigidBodyAPI.Apply(b.GetPrim())
        UsdPhysics.MassAPI.Apply(b.GetPrim()).CreateDensityAttr(rho)
    st.GetRootLayer().Save()


if __name__ == "__main__":
    for make in (waterfall, bunny, float_scene):
        make()
    print(f"wrote waterfall.usda, bunny.usda, float.usda under {OUT}")
