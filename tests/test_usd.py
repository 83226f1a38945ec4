# SPDX-License-Identifier: Apache-2.0
"""USD scenes: a stage authored with plain pxr loads and runs, written results read back exactly and pass the
checker, bad input names the prim and attribute, and the shipped assets build the named scenes."""

import math

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdPhysics, Vt

import newton
from sphere_newton.cli import main
from sphere_newton.scene import add_box_container, add_fluid_block, make_scene
from sphere_newton.scene.fluid import spacing_for_count
from sphere_newton.scene.usd_check import check_usd
from sphere_newton.scene.usd_reader import (
    ASSET_DIR,
    EmitterSpec,
    UsdSchemaError,
    load_usd,
    read_stage,
    winding_numbers,
)
from sphere_newton.scene.usd_emitters import build_usd_emitter
from sphere_newton.sph.solver import SolverSPH
from sphere_newton.viz.usd import UsdRecorder

N = 5  # cloth grid vertices per side


def new_stage(path, fps=60):
    st = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(st, "Z")
    UsdGeom.SetStageMetersPerUnit(st, 1.0)
    st.SetFramesPerSecond(fps)
    st.SetTimeCodesPerSecond(fps)
    world = UsdGeom.Xform.Define(st, "/World")
    st.SetDefaultPrim(world.GetPrim())
    scene = UsdPhysics.Scene.Define(st, "/World/PhysicsScene")
    scene.CreateGravityDirectionAttr(Gf.Vec3f(0.0, 0.0, -1.0))
    scene.CreateGravityMagnitudeAttr(9.81)
    return st


def attr(prim, name, vtype, value):
    prim.CreateAttribute(name, vtype).Set(value)


def add_water(st, path="/World/Water", size=0.1, center=(0.0, 0.0, 0.1), spacing=0.01):
    water = UsdGeom.Cube.Define(st, path)
    water.CreateSizeAttr(size)
    water.AddTranslateOp().Set(Gf.Vec3d(*center))
    p = water.GetPrim()
    attr(p, "newton:sph:role", Sdf.ValueTypeNames.Token, "fluid")
    attr(p, "newton:sph:spacing", Sdf.ValueTypeNames.Double, spacing)
    attr(p, "newton:sph:method", Sdf.ValueTypeNames.Token, "wcsph")
    return p


def author_mixed(path):
    """Fluid in a container, a pinned silk flag, a falling rigid box, a ground plane: plain pxr calls."""
    st = new_stage(path)
    ground = UsdGeom.Plane.Define(st, "/World/Ground")
    ground.CreateAxisAttr("Z")
    UsdPhysics.CollisionAPI.Apply(ground.GetPrim())
    tank = UsdGeom.Cube.Define(st, "/World/Tank")
    tank.CreateSizeAttr(0.4)
    tank.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.0, 0.2))
    UsdPhysics.CollisionAPI.Apply(tank.GetPrim())
    attr(tank.GetPrim(), "newton:sph:container", Sdf.ValueTypeNames.Int, 1)
    add_water(st)
    box = UsdGeom.Cube.Define(st, "/World/Box")
    box.CreateSizeAttr(0.1)
    box.AddTranslateOp().Set(Gf.Vec3d(0.5, 0.0, 0.3))
    UsdPhysics.RigidBodyAPI.Apply(box.GetPrim())
    UsdPhysics.CollisionAPI.Apply(box.GetPrim())
    UsdPhysics.MassAPI.Apply(box.GetPrim()).CreateMassAttr(1.0)
    pts = [Gf.Vec3f(-0.6 + 0.05 * i, -0.1 + 0.05 * j, 0.5) for j in range(N) for i in range(N)]
    idx = []
    for j in range(N - 1):
        for i in range(N - 1):
            a = j * N + i
            idx += [a, a + 1, a + N + 1, a + N]
    flag = UsdGeom.Mesh.Define(st, "/World/Flag")
    flag.CreatePointsAttr(pts)
    flag.CreateFaceVertexCountsAttr([4] * (N - 1) ** 2)
    flag.CreateFaceVertexIndicesAttr(idx)
    attr(flag.GetPrim(), "newton:cloth:material", Sdf.ValueTypeNames.Token, "silk")
    attr(flag.GetPrim(), "newton:cloth:pinned", Sdf.ValueTypeNames.IntArray, Vt.IntArray([0, N - 1]))
    st.GetRootLayer().Save()
    return path


@pytest.fixture(scope="module")
def mixed_run(tmp_path_factory):
    """The mixed stage loaded, stepped 10 frames and recorded (frames 0..10)."""
    d = tmp_path_factory.mktemp("usd")
    src = author_mixed(d / "mixed.usda")
    scene = load_usd(src, device="cpu")
    out = d / "mixed_out.usda"
    states = []
    with UsdRecorder(out, scene) as rec:
        for frame in range(11):
            if frame:
                scene.stepper.step()
            rec.log_frame(frame, frame * scene.frame_dt, scene)
            states.append((scene.state.particle_q.numpy().copy(), scene.state.particle_qd.numpy().copy(),
                           scene.state.body_q.numpy().copy()))
    return scene, out, states


def test_plain_pxr_stage_loads_and_runs(mixed_run):
    scene, _, states = mixed_run
    assert scene.fluid.fluid_count == 1000  # a 0.1 m cube at 0.01 m
    assert scene.cloth.cloth_count == N * N and scene.cloth.config.substeps == 10  # silk, ClothConfig default
    assert scene.model.body_count == 1 and scene.rigid is not None
    assert np.allclose(scene.model.gravity.numpy()[0], (0.0, 0.0, -9.81))
    q0, _, b0 = states[0]
    q, _, b = states[-1]
    fluid = scene.info["fluid_ranges"]["/World/Water"]
    cloth = scene.info["cloth_ranges"]["/World/Flag"]
    # the water fell (and stayed in the container), the pinned corners stayed, the box fell in free fall
    assert q[fluid.start:fluid.stop, 2].mean() < q0[fluid.start:fluid.stop, 2].mean() - 0.02
    assert np.all(np.abs(q[fluid.start:fluid.stop, :2]) <= 0.2 + 1e-6)
    assert np.array_equal(q[cloth.start], q0[cloth.start]) and np.array_equal(q[cloth.start + N - 1],
                                                                              q0[cloth.start + N - 1])
    assert q[cloth.start + N * N - 1, 2] < 0.5 - 0.01
    t = 10 * scene.frame_dt
    assert b[0, 2] == pytest.approx(0.3 - 0.5 * 9.81 * t * t, abs=2e-3)
    # containers collide with particles only (as add_box_container makes them)
    tank = scene.info["path_shape_map"]["/World/Tank"]
    assert not scene.model.shape_flags.numpy()[tank] & int(newton.ShapeFlags.COLLIDE_SHAPES)
    assert scene.model.sph.container.numpy()[tank] == 1


def test_written_result_reads_back_exactly(mixed_run):
    scene, out, states = mixed_run
    for frame in (0, 10):
        back = load_usd(out, device="cpu", time=frame)
        q, qd, _ = states[frame]
        fluid = scene.info["fluid_ranges"]["/World/Water"]
        bfluid = back.info["fluid_ranges"]["/World/Fluid"]
        assert np.array_equal(back.state.particle_q.numpy()[bfluid.start:bfluid.stop], q[fluid.start:fluid.stop])
        assert np.array_equal(back.state.particle_qd.numpy()[bfluid.start:bfluid.stop], qd[fluid.start:fluid.stop])
        assert np.array_equal(back.model.particle_mass.numpy()[bfluid.start:bfluid.stop],
                              scene.model.particle_mass.numpy()[fluid.start:fluid.stop])
        bcloth = back.info["cloth_ranges"]["/World/Cloth/Flag"]
        cloth = scene.info["cloth_ranges"]["/World/Flag"]
        assert np.array_equal(back.state.particle_q.numpy()[bcloth.start:bcloth.stop], q[cloth.start:cloth.stop])
    assert back.fluid.config.method == "wcsph" and back.cloth.config == scene.cloth.config


def test_written_file_layout_and_checker(mixed_run):
    scene, out, states = mixed_run
    assert check_usd(out) == []
    st = Usd.Stage.Open(str(out))
    assert st.GetEndTimeCode() == 10 and st.GetTimeCodesPerSecond() == 60
    fluid = UsdGeom.Points(st.GetPrimAtPath("/World/Fluid"))
    assert len(fluid.GetPointsAttr().Get(5)) == 1000
    assert len(fluid.GetVelocitiesAttr().Get(5)) == 1000 and len(fluid.GetWidthsAttr().Get(5)) == 1000
    density = UsdGeom.PrimvarsAPI(fluid).GetPrimvar("density")
    assert density.GetInterpolation() == UsdGeom.Tokens.vertex and len(density.Get(5)) == 1000
    assert np.all(np.asarray(density.Get(10)) > 0.0)
    cloth = UsdGeom.Mesh(st.GetPrimAtPath("/World/Cloth/Flag"))
    assert cloth.GetPointsAttr().GetNumTimeSamples() == 11
    body = UsdGeom.Xformable(st.GetPrimAtPath("/World/Bodies/Box"))
    z = [body.ComputeLocalToWorldTransform(Usd.TimeCode(f)).ExtractTranslation()[2] for f in (0, 10)]
    assert z[0] == pytest.approx(states[0][2][0, 2]) and z[1] == pytest.approx(float(states[10][2][0, 2]), abs=1e-6)


def test_checker_reports_problems(tmp_path):
    bad = tmp_path / "bad.usda"
    layer = Sdf.Layer.CreateNew(str(bad))
    Sdf.CreatePrimInLayer(layer, "/A").specifier = Sdf.SpecifierDef
    layer.Save()  # no defaultPrim, no upAxis, no metersPerUnit
    problems = check_usd(bad)
    assert any("defaultPrim" in p for p in problems) and any("upAxis" in p for p in problems)
    assert main(["usdcheck", str(bad)]) == 1


@pytest.mark.parametrize("name", ["cube", "sphere"])
def test_assets_build_the_named_scene(name):
    particles = 1000
    scene = make_scene(name, particles=particles, device="cpu")
    spacing = spacing_for_count(0.5**3, particles)
    ref = newton.ModelBuilder()
    SolverSPH.register_custom_attributes(ref)
    lower = (0.25, 0.25, 0.45) if name == "cube" else (0.25, 0.25, 0.25)
    upper = (0.75, 0.75, 0.95) if name == "cube" else (0.75, 0.75, 0.75)
    if name == "cube":
        add_box_container(ref, (0.5, 0.5, 0.5), (0.5, 0.5, 0.5))
    add_fluid_block(ref, lower, upper, spacing)
    model = ref.finalize(device="cpu")
    assert scene.spacing == spacing and scene.frame_dt == 1.0 / 60.0
    assert np.array_equal(scene.state.particle_q.numpy(), model.particle_q.numpy())
    assert np.array_equal(scene.model.particle_mass.numpy(), model.particle_mass.numpy())
    assert np.array_equal(scene.model.particle_radius.numpy(), model.particle_radius.numpy())
    assert scene.model.shape_count == 1 and scene.model.sph.container.numpy()[0] == 1
    geo = newton.GeoType.BOX if name == "cube" else newton.GeoType.SPHERE
    assert scene.model.shape_type.numpy()[0] == int(geo)
    expected = (0.5, 0.5, 0.5) if name == "cube" else (0.5, 0.0, 0.0)
    assert np.allclose(scene.model.shape_scale.numpy()[0], expected)
    assert scene.model.shape_flags.numpy()[0] == int(newton.ShapeFlags.VISIBLE | newton.ShapeFlags.COLLIDE_PARTICLES)
    assert scene.fluid.config.dt_max == 0.005  # the stage's 200 time steps per second
    assert check_usd(ASSET_DIR / f"{name}.usda") == []


def test_worlds_replicate(tmp_path):
    st = new_stage(tmp_path / "w.usda")
    add_water(st, size=0.06)
    st.GetRootLayer().Save()
    scene = load_usd(tmp_path / "w.usda", device="cpu", worlds=3)
    assert scene.fluid.fluid_count == 3 * 216
    assert np.array_equal(np.bincount(scene.model.particle_world.numpy()), [216, 216, 216])
    with UsdRecorder(tmp_path / "w_out.usda", scene) as rec:
        rec.log_frame(0, 0.0, scene)
    out = Usd.Stage.Open(str(tmp_path / "w_out.usda"))
    assert [len(UsdGeom.Points(out.GetPrimAtPath(f"/World/world_{k}/Fluid")).GetPointsAttr().Get(0))
            for k in range(3)] == [216] * 3
    assert check_usd(tmp_path / "w_out.usda") == []


def test_particles_override_and_mesh_fill(tmp_path):
    st = new_stage(tmp_path / "m.usda")
    # an octahedron |x| + |y| + |z| <= r, rotated and moved: a watertight mesh fluid
    r = 0.1
    pts = [(r, 0, 0), (-r, 0, 0), (0, r, 0), (0, -r, 0), (0, 0, r), (0, 0, -r)]
    faces = [(0, 2, 4), (2, 1, 4), (1, 3, 4), (3, 0, 4), (2, 0, 5), (1, 2, 5), (3, 1, 5), (0, 3, 5)]
    mesh = UsdGeom.Mesh.Define(st, "/World/Drop")
    mesh.CreatePointsAttr([Gf.Vec3f(*p) for p in pts])
    mesh.CreateFaceVertexCountsAttr([3] * 8)
    mesh.CreateFaceVertexIndicesAttr([i for f in faces for i in f])
    mesh.AddTranslateOp().Set(Gf.Vec3d(0.3, 0.2, 0.5))
    mesh.AddRotateZOp().Set(30.0)
    p = mesh.GetPrim()
    attr(p, "newton:sph:role", Sdf.ValueTypeNames.Token, "fluid")
    attr(p, "newton:sph:spacing", Sdf.ValueTypeNames.Float, 0.01)
    st.GetRootLayer().Save()
    volume = 4.0 / 3.0 * r**3
    scene = load_usd(tmp_path / "m.usda", device="cpu")
    q = scene.state.particle_q.numpy().astype(np.float64)
    assert abs(len(q) - volume / 0.01**3) < 0.15 * volume / 0.01**3
    c = np.array([0.3, 0.2, 0.5])
    a = np.radians(-30.0)
    rot = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    local = (q - c) @ rot.T
    assert np.all(np.abs(local).sum(axis=1) <= r + 1e-5)
    small = load_usd(tmp_path / "m.usda", device="cpu", particles=300)
    assert abs(small.fluid.fluid_count - 300) < 60 and small.spacing == pytest.approx((volume / 300) ** (1 / 3))
    # the winding number itself: 1 inside, 0 outside
    w = winding_numbers(np.asarray(pts, float), np.asarray(faces), np.array([[0, 0, 0], [0.2, 0, 0.0]]))
    assert w == pytest.approx([1.0, 0.0], abs=1e-9)


def test_emitter_parsed_and_hook(tmp_path):
    st = new_stage(tmp_path / "e.usda")
    add_water(st, size=0.05)
    tap = UsdGeom.Xform.Define(st, "/World/Tap")
    tap.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.0, 0.8))
    tap.AddRotateXOp().Set(180.0)  # local +Z points down
    p = tap.GetPrim()
    attr(p, "newton:sph:role", Sdf.ValueTypeNames.Token, "emitter")
    attr(p, "newton:sph:shape", Sdf.ValueTypeNames.Token, "circle")
    attr(p, "newton:sph:radius", Sdf.ValueTypeNames.Double, 0.03)
    attr(p, "newton:sph:rate", Sdf.ValueTypeNames.Double, 1.0e-3)
    attr(p, "newton:sph:velocity", Sdf.ValueTypeNames.Float3, Gf.Vec3f(0.0, 0.0, 2.0))
    attr(p, "newton:sph:spacing", Sdf.ValueTypeNames.Double, 0.01)
    attr(p, "newton:sph:end_time", Sdf.ValueTypeNames.Double, 2.0)
    st.GetRootLayer().Save()
    desc = read_stage(tmp_path / "e.usda")
    (e,) = desc.emitters
    assert isinstance(e, EmitterSpec) and e.shape == "circle" and e.radius == 0.03 and e.rate == 1.0e-3
    assert np.allclose(e.world_velocity, (0.0, 0.0, -2.0), atol=1e-12) and np.allclose(e.origin, (0.0, 0.0, 0.8))
    assert e.capacity == math.ceil(1.0e-3 * 2.0 / 0.01**3)
    assert load_usd.__kwdefaults__["emitter_builder"] is build_usd_emitter  # the default builder
    with pytest.raises(UsdSchemaError, match=r"/World/Tap.*emitter_builder=None"):
        load_usd(tmp_path / "e.usda", device="cpu", emitter_builder=None)
    skipped = load_usd(tmp_path / "e.usda", device="cpu", emitters="skip")
    assert skipped.fluid.fluid_count == 125 and not skipped.stepper.emitters
    calls = []

    def build(builder, spec, config):
        calls.append((spec.path, builder.particle_count, config.method))
        return spec.path

    scene = load_usd(tmp_path / "e.usda", device="cpu", worlds=2, emitter_builder=build)
    assert calls == [("/World/Tap", 125, "wcsph")] and scene.info["emitters"] == ["/World/Tap"]
    # the default builder: a round nozzle (radius 0.03 at spacing 0.01: 32 particles a layer) spanned by the
    # prim's local X and Y, one layer per layer volume / rate, for 2 s; one Emitter per world
    scene = load_usd(tmp_path / "e.usda", device="cpu", worlds=2)
    e0, e1 = scene.stepper.emitters
    assert e0.layer_size == 32 and e0.layer_dt == pytest.approx(32 * 0.01**3 / 1.0e-3)
    assert e0.layers == math.floor(2.0 / e0.layer_dt + 1e-6) + 1 and e0.velocity == pytest.approx((0, 0, -2.0))
    assert e1.first == e0.first + scene.info["world_particle_count"]
    assert np.allclose(e0.offsets[:, 2], 0.0, atol=1e-6)  # the nozzle lies in the prim's XY plane


def _emitter_stage(path, **extra):
    """A plain-pxr stage: a closed tank and a round tap pointing down, no fluid volume."""
    st = new_stage(path)
    tank = UsdGeom.Cube.Define(st, "/World/Tank")
    tank.CreateSizeAttr(0.4)
    tank.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.0, 0.2))
    UsdPhysics.CollisionAPI.Apply(tank.GetPrim())
    attr(tank.GetPrim(), "newton:sph:container", Sdf.ValueTypeNames.Int, 1)
    tap = UsdGeom.Xform.Define(st, "/World/Tap")
    tap.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.0, 0.3))
    tap.AddRotateXOp().Set(180.0)  # local +Z points down
    p = tap.GetPrim()
    values = {"role": (Sdf.ValueTypeNames.Token, "emitter"), "shape": (Sdf.ValueTypeNames.Token, "circle"),
              "radius": (Sdf.ValueTypeNames.Double, 0.03), "velocity": (Sdf.ValueTypeNames.Float3, Gf.Vec3f(0, 0, 1)),
              "spacing": (Sdf.ValueTypeNames.Double, 0.02), "end_time": (Sdf.ValueTypeNames.Double, 0.1)}
    values.update(extra)
    for name, (vtype, value) in values.items():
        attr(p, "newton:sph:" + name, vtype, value)
    st.GetRootLayer().Save()
    return path


def test_usd_emitter_emits_over_time_and_keeps_every_particle(tmp_path):
    """An emitter authored with plain pxr calls loads without emitters='skip'; the stepper runs it: the
    active count grows layer by layer while it emits, then stays; no particle is lost."""
    scene = load_usd(_emitter_stage(tmp_path / "tap.usda"), device="cpu")
    (e,) = scene.stepper.emitters
    # a solid jet (no rate): one layer per spacing / speed = 0.02 s for 0.1 s: 6 layers of 4
    assert (e.layer_size, e.layers) == (4, 6) and e.layer_dt == pytest.approx(0.02)
    assert scene.info["usd"].emitters[0].capacity == math.ceil(math.pi * 0.03**2 * 0.1 / 0.02**3)
    flags = scene.model.particle_flags
    counts = []
    for _ in range(12):
        scene.stepper.step()
        counts.append(int(np.sum(flags.numpy() & int(newton.ParticleFlags.ACTIVE) != 0)))
    assert counts[0] == 4 * 1 and counts[1] > counts[0]  # t = 1/60 s: layer 0; then more
    assert counts[-1] == counts[6] == 24 and all(np.diff(counts) >= 0)
    assert scene.fluid.particles_lost == 0
    x = scene.state.particle_q.numpy()
    assert np.all(np.isfinite(x)) and x[:, 2].max() < 0.3  # all below the nozzle, in the tank


def test_usd_emitter_bad_values(tmp_path):
    st = _emitter_stage(tmp_path / "b.usda", rate=(Sdf.ValueTypeNames.Double, 0.01))
    with pytest.raises(UsdSchemaError, match=r"/World/Tap\.newton:sph:rate: .*less than half a spacing"):
        load_usd(st, device="cpu")
    st = _emitter_stage(tmp_path / "c.usda", max_particles=(Sdf.ValueTypeNames.Int, 2))
    with pytest.raises(UsdSchemaError, match=r"/World/Tap\.newton:sph:max_particles: .*less than one layer"):
        load_usd(st, device="cpu")
    st = _emitter_stage(tmp_path / "d.usda", velocity=(Sdf.ValueTypeNames.Float3, Gf.Vec3f(1, 0, 0)))
    with pytest.raises(UsdSchemaError, match=r"/World/Tap\.newton:sph:velocity: must leave the nozzle"):
        read_stage(st)


# ------------------------------------------------------------------ bad input
def _bad(tmp_path, edit, match):
    """A valid water stage changed by ``edit``: load_usd raises before any model exists."""
    path = tmp_path / f"bad{len(list(tmp_path.glob('bad*.usda')))}.usda"
    st = new_stage(path)
    water = add_water(st)
    edit(st, water)
    st.GetRootLayer().Save()
    with pytest.raises(UsdSchemaError, match=match) as info:
        load_usd(path, device="cpu")
    return info.value


def test_missing_attribute(tmp_path):
    err = _bad(tmp_path, lambda st, w: w.RemoveProperty("newton:sph:spacing"), r"/World/Water\.newton:sph:spacing")
    assert err.prim_path == "/World/Water" and err.attribute == "newton:sph:spacing" and "missing" in str(err)


def test_ill_typed_attribute(tmp_path):
    def edit(st, w):
        w.RemoveProperty("newton:sph:spacing")
        w.CreateAttribute("newton:sph:spacing", Sdf.ValueTypeNames.String).Set("1cm")

    err = _bad(tmp_path, edit, r"/World/Water\.newton:sph:spacing: has type string")
    assert err.attribute == "newton:sph:spacing"


def test_zero_spacing(tmp_path):
    _bad(tmp_path, lambda st, w: w.GetAttribute("newton:sph:spacing").Set(0.0),
         r"/World/Water\.newton:sph:spacing: must be a positive")


def test_unknown_method(tmp_path):
    _bad(tmp_path, lambda st, w: w.GetAttribute("newton:sph:method").Set("lbm"),
         r"/World/Water\.newton:sph:method: unknown value 'lbm'")


def test_unknown_attribute_typo(tmp_path):
    _bad(tmp_path, lambda st, w: attr(w, "newton:sph:rest_densty", Sdf.ValueTypeNames.Float, 998.0),
         r"/World/Water\.newton:sph:rest_densty: unknown attribute")


def test_non_watertight_mesh(tmp_path):
    def edit(st, w):
        st.RemovePrim("/World/Water")
        mesh = UsdGeom.Mesh.Define(st, "/World/Sheet")  # a box with its lid missing
        mesh.CreatePointsAttr([Gf.Vec3f(x, y, z) for z in (0, 0.1) for y in (0, 0.1) for x in (0, 0.1)])
        quads = [(0, 2, 3, 1), (0, 1, 5, 4), (1, 3, 7, 5), (3, 2, 6, 7), (2, 0, 4, 6)]
        mesh.CreateFaceVertexCountsAttr([4] * len(quads))
        mesh.CreateFaceVertexIndicesAttr([i for q in quads for i in q])
        attr(mesh.GetPrim(), "newton:sph:role", Sdf.ValueTypeNames.Token, "fluid")
        attr(mesh.GetPrim(), "newton:sph:spacing", Sdf.ValueTypeNames.Double, 0.01)

    err = _bad(tmp_path, edit, r"/World/Sheet\.faceVertexIndices: a fluid mesh must be watertight")
    assert "4 edges" in str(err)


def test_bad_cloth_and_container(tmp_path):
    def cloth(st, w):
        mesh = UsdGeom.Mesh.Define(st, "/World/Rag")
        mesh.CreatePointsAttr([Gf.Vec3f(0, 0, 1), Gf.Vec3f(1, 0, 1), Gf.Vec3f(0, 1, 1)])
        mesh.CreateFaceVertexCountsAttr([3])
        mesh.CreateFaceVertexIndicesAttr([0, 1, 2])
        attr(mesh.GetPrim(), "newton:cloth:material", Sdf.ValueTypeNames.Token, "velvet")

    _bad(tmp_path, cloth, r"/World/Rag\.newton:cloth:material: unknown value 'velvet'")

    def pins(st, w):
        cloth(st, w)
        st.GetPrimAtPath("/World/Rag").GetAttribute("newton:cloth:material").Set("denim")
        attr(st.GetPrimAtPath("/World/Rag"), "newton:cloth:pinned", Sdf.ValueTypeNames.IntArray, Vt.IntArray([3]))

    _bad(tmp_path, pins, r"/World/Rag\.newton:cloth:pinned: refers to a vertex outside 0\.\.2")

    def container(st, w):
        box = UsdGeom.Cube.Define(st, "/World/Box")  # no PhysicsCollisionAPI
        attr(box.GetPrim(), "newton:sph:container", Sdf.ValueTypeNames.Int, 1)

    _bad(tmp_path, container, r"/World/Box\.newton:sph:container: is set on a prim without PhysicsCollisionAPI")


def test_cli_runs_a_usd_file(tmp_path, capsys):
    st = new_stage(tmp_path / "s.usda")
    add_water(st, size=0.08)
    st.GetRootLayer().Save()
    out = tmp_path / "s_out.usda"
    assert main(["run", str(tmp_path / "s.usda"), "--particles", "200", "--frames", "2", "--device", "cpu",
                 "--viewer", "usd", "--out", str(out)]) == 0
    assert "216 particles" in capsys.readouterr().out  # 6^3, the whole-layer lattice closest to 200 (5^3 = 125)
    assert main(["usdcheck", str(out)]) == 0
    st.GetPrimAtPath("/World/Water").GetAttribute("newton:sph:method").Set("sph2000")
    st.GetRootLayer().Save()
    assert main(["run", str(tmp_path / "s.usda"), "--frames", "1", "--device", "cpu"]) == 2
    assert "/World/Water.newton:sph:method" in capsys.readouterr().err


def test_bunny_cloak_asset(tmp_path):
    """The shipped cloak over Newton's bunny (referenced from the installed package) drapes without a vertex
    inside the bunny, and its recording passes the checker."""
    assert check_usd(ASSET_DIR / "bunny_cloak.usda") == []
    scene = load_usd("bunny_cloak.usda", device="cpu")  # a shipped asset by file name, from any directory
    assert scene.fluid is None and scene.rigid is None and scene.cloth.cloth_count == 17 * 17
    assert scene.cloth.config.substeps == 10  # 600 time steps per second at 60 frames per second
    out = tmp_path / "cloak.usda"
    with UsdRecorder(out, scene) as rec:
        rec.log_frame(0, 0.0, scene)
        for _ in range(30):
            scene.stepper.step()
        rec.log_frame(30, 30 * scene.frame_dt, scene)
    assert check_usd(out) == []
    st = Usd.Stage.Open(str(out))
    bunny = UsdGeom.Mesh(st.GetPrimAtPath("/World/Colliders/bunny"))
    m = np.array(UsdGeom.Xformable(bunny).ComputeLocalToWorldTransform(0))
    pts = np.array(bunny.GetPointsAttr().Get(), float) @ m[:3, :3] + m[3, :3]
    tris = np.array(bunny.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)
    cloak = np.array(UsdGeom.Mesh(st.GetPrimAtPath("/World/Cloth/Cloak")).GetPointsAttr().Get(30), float)
    assert np.all(np.isfinite(cloak)) and cloak[:, 2].min() > 0.0
    assert cloak[:, 2].max() < 0.5 - 0.05  # it fell
    assert np.sum(winding_numbers(pts, tris, cloak) > 0.5) == 0
    middle = cloak[8 * 17 + 8]
    assert 0.3 < middle[2] < pts[:, 2].max() + 0.02  # the middle rests on the bunny's back, not on the ground


def test_docs_example_loads_and_steps(tmp_path):
    """The full example of docs/usd.md: every prim kind, the emitter built by the default builder."""
    from pathlib import Path

    text = (Path(__file__).resolve().parent.parent / "docs" / "usd.md").read_text()
    block = text.split("```usda\n", 1)[1].split("```", 1)[0]
    (tmp_path / "example.usda").write_text(block)
    desc = read_stage(tmp_path / "example.usda")
    assert [len(desc.fluids), len(desc.emitters), len(desc.cloths)] == [1, 1, 1]
    assert desc.sph_settings == {"method": "wcsph", "viscosity": "xsph", "viscosity_coefficient": pytest.approx(0.05)}
    scene = load_usd(tmp_path / "example.usda", device="cpu")
    assert scene.fluid.config.method == "wcsph" and scene.fluid.config.xsph_epsilon == pytest.approx(0.05)
    assert scene.fluid.config.dt_max == pytest.approx(1.0 / 600.0) and scene.stepper.rigid_substeps == 10
    assert scene.stepper.substeps == 10  # fluid and bodies coupled at the physics time step
    (tap,) = scene.stepper.emitters
    assert tap.layer_size == 4 and tap.layer_dt == pytest.approx(4 * 0.02**3 / 0.0002)
    assert scene.fluid.fluid_count == 125 + tap.count and scene.cloth.cloth_count == 5 and scene.model.body_count == 1
    z0 = scene.state.body_q.numpy()[0, 2]
    scene.stepper.step()
    assert scene.state.body_q.numpy()[0, 2] < z0
    assert np.all(np.isfinite(scene.state.particle_q.numpy()))


def test_rigid_bodies_in_several_worlds(tmp_path):
    """A UsdPhysics box on a ground plane, replicated: every world's box falls and lands alike."""
    st = new_stage(tmp_path / "r.usda")
    ground = UsdGeom.Plane.Define(st, "/World/Ground")
    ground.CreateAxisAttr("Z")
    UsdPhysics.CollisionAPI.Apply(ground.GetPrim())
    box = UsdGeom.Cube.Define(st, "/World/Box")
    box.CreateSizeAttr(0.2)
    box.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.0, 0.15))
    UsdPhysics.RigidBodyAPI.Apply(box.GetPrim())
    UsdPhysics.CollisionAPI.Apply(box.GetPrim())
    UsdPhysics.MassAPI.Apply(box.GetPrim()).CreateMassAttr(1.0)
    st.GetRootLayer().Save()
    scene = load_usd(tmp_path / "r.usda", device="cpu", worlds=2)
    assert scene.fluid is None and scene.cloth is None and scene.model.body_count == 2
    for _ in range(12):
        scene.stepper.step()
    z = scene.state.body_q.numpy()[:, 2]
    assert z[0] == pytest.approx(z[1], abs=1e-6) and z[0] == pytest.approx(0.1, abs=5e-3)  # resting on the ground


def test_rigid_bodies_need_wcsph_or_dfsph(tmp_path):
    """Two-way rigid coupling takes WCSPH or DFSPH: a stage with a rigid body and pcisph fails at load, naming
    the prim that set newton:sph:method (or the first fluid prim when the caller chose the method)."""
    st = new_stage(tmp_path / "r.usda")
    add_water(st, size=0.06)
    crate = UsdGeom.Cube.Define(st, "/World/Crate")
    crate.CreateSizeAttr(0.05)
    crate.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.0, 0.3))
    for api in (UsdPhysics.RigidBodyAPI, UsdPhysics.CollisionAPI, UsdPhysics.MassAPI):
        api.Apply(crate.GetPrim())
    water = st.GetPrimAtPath("/World/Water")
    attr(water, "newton:sph:method", Sdf.ValueTypeNames.Token, "dfsph")
    st.GetRootLayer().Save()
    assert load_usd(tmp_path / "r.usda", device="cpu").stepper.fluid_rigid is not None  # dfsph from the prim
    with pytest.raises(UsdSchemaError, match=r"^/World/Water\.newton:sph:method: is 'pcisph' \(given by the caller"):
        load_usd(tmp_path / "r.usda", device="cpu", method="pcisph")
    water.GetAttribute("newton:sph:method").Set("pcisph")
    st.GetRootLayer().Save()
    with pytest.raises(UsdSchemaError, match=r"^/World/Water\.newton:sph:method: is 'pcisph' \(set on this prim\)"
                       r".*rigid bodies.*methods wcsph, dfsph, iisph"):
        load_usd(tmp_path / "r.usda", device="cpu")
    scene = load_usd(tmp_path / "r.usda", device="cpu", method="wcsph")
    assert scene.stepper.fluid_rigid is not None
    assert scene.stepper.fluid_rigid.body_force == "surface"  # the default body force
    scene = load_usd(tmp_path / "r.usda", device="cpu", method="wcsph", body_force="reaction")
    assert scene.stepper.fluid_rigid.body_force == "reaction"
    with pytest.raises(ValueError, match="body_force must be one of"):
        load_usd(tmp_path / "r.usda", device="cpu", method="wcsph", body_force="pressure")


@pytest.mark.parametrize("name", ["waterfall", "bunny", "float"])
def test_coupled_seed_assets(name):
    """The coupled seed scenes are USD assets that pass the checker; the named scenes are built from them."""
    assert check_usd(ASSET_DIR / f"{name}.usda") == []
    desc = read_stage(ASSET_DIR / f"{name}.usda")
    assert [len(desc.fluids), len(desc.emitters), len(desc.cloths)] == {
        "waterfall": [0, 1, 0], "bunny": [0, 1, 1], "float": [1, 0, 0]}[name]
    # the authored spacing is the named scene's default resolution (20,000 particles emitted or filled)
    count = desc.emitters[0].capacity if desc.emitters else round(desc.fluids[0].volume / desc.fluids[0].spacing**3)
    assert abs(count - 20_000) / 20_000 < 0.01
    if name == "float":
        assert desc.fluid_ignored == ["/World/RigidFloor"]


def test_bunny_asset_runs_from_the_cli_and_records(tmp_path, capsys):
    """issue 7's done-when at a few frames: sphere-newton run assets/bunny.usda --viewer usd writes a file that
    passes the checker with the fluid's points, the cloak's animated mesh and the bunny collider."""
    out = tmp_path / "bunny_out.usda"
    assert main(["run", "assets/bunny.usda", "--particles", "600", "--frames", "4", "--device", "cpu",
                 "--viewer", "usd", "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["usdcheck", str(out)]) == 0
    st = Usd.Stage.Open(str(out))
    fluid = UsdGeom.Points(st.GetPrimAtPath("/World/Fluid")).GetPointsAttr().Get(st.GetEndTimeCode())
    assert fluid is not None and len(fluid) > 0  # emitted layers
    cloak = UsdGeom.Mesh(st.GetPrimAtPath("/World/Cloth/Cloak"))
    assert cloak and cloak.GetPointsAttr().GetNumTimeSamples() >= 4 and len(cloak.GetPointsAttr().Get(0)) == 99
    bunny = st.GetPrimAtPath("/World/Colliders/bunny")
    assert bunny and bunny.IsA(UsdGeom.Mesh) and bunny.HasAPI(UsdPhysics.CollisionAPI)


def test_bunny_scene_is_the_asset():
    """The named scene ``bunny`` is bunny.usda: the same model and settings (before it was loaded from the asset,
    the Python builder it replaced was checked here to build this model bit for bit at 600 particles but for the
    bunny mesh's vertex order), with the seed's numbers: cloak pinned at 80% of the 0.3 m bunny, a 1 m/s jet
    from 0.55 m, speed of sound 10 x the jet's largest speed."""
    a = load_usd("bunny.usda", particles=600, method="dfsph", device="cpu")
    b = make_scene("bunny", particles=600, device="cpu")
    for name in ("particle_q", "particle_mass", "particle_radius", "particle_flags", "tri_indices", "tri_poses",
                 "edge_indices", "shape_type", "shape_transform", "shape_scale"):
        assert np.array_equal(getattr(a.model, name).numpy(), getattr(b.model, name).numpy()), name
    (ea,), (eb,) = a.stepper.emitters, b.stepper.emitters
    assert (ea.first, ea.layers, ea.layer_size, ea.layer_dt) == (eb.first, eb.layers, eb.layer_size, eb.layer_dt)
    assert np.array_equal(ea.origin, eb.origin) and np.array_equal(ea.velocity, eb.velocity)
    assert a.fluid.config == b.fluid.config and a.cloth.config == b.cloth.config
    assert b.fluid.config.method == "dfsph"
    assert b.info["cloak_top"] == pytest.approx(0.8 * 0.3, abs=1e-6)
    assert np.allclose(eb.velocity, (0.0, 0.0, -1.0)) and eb.origin[2] == pytest.approx(0.55, abs=1e-9)
    assert b.fluid.config.speed_of_sound == pytest.approx(10.0 * np.sqrt(1.0 + 2.0 * 9.81 * 0.55), rel=1e-12)
