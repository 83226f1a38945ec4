# SPDX-License-Identifier: Apache-2.0
"""The water surface (``--surface``): Newton's particle surface written as an animated mesh beside the points,
to USD and to Rerun, for the shipped scenes, on Warp's CPU device."""

import numpy as np
import pytest
from pxr import Usd, UsdGeom

from sphere_newton.cli import main
from sphere_newton.scene import make_scene
from sphere_newton.scene.usd_check import check_usd
from sphere_newton.scene.usd_reader import boundary_edges, load_usd
from sphere_newton.viz.rerun import RerunRecorder
from sphere_newton.viz.surface import FluidSurface
from sphere_newton.viz.usd import UsdRecorder

# scene -> (particles, frames): small, and long enough for the emitters' water to be out
SHIPPED = {"cube": (1000, 2), "sphere": (1000, 2), "waterfall": (1500, 8), "bunny": (1500, 8), "float": (1500, 2)}


def _record(scene, path, frames):
    with UsdRecorder(path, scene, num_frames=frames + 1, surface=True) as rec:
        rec.log_frame(0, 0.0, scene)
        for f in range(1, frames + 1):
            scene.stepper.step()
            rec.log_frame(f, f * scene.frame_dt, scene, scene.stepper.step_time)


@pytest.mark.parametrize("name", list(SHIPPED))
def test_shipped_scene_recording_has_a_closed_surface_around_the_fluid(name, tmp_path):
    particles, frames = SHIPPED[name]
    scene = make_scene(name, particles=particles, device="cpu")
    out = tmp_path / f"{name}.usda"
    _record(scene, out, frames)
    assert check_usd(out) == []
    stage = Usd.Stage.Open(str(out))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/FluidSurface"))
    points = UsdGeom.Points(stage.GetPrimAtPath("/World/Fluid"))
    assert mesh and points
    times = mesh.GetPointsAttr().GetTimeSamples()
    assert times == [float(f) for f in range(frames + 1)]
    with_fluid = 0
    for t in times:
        fluid = np.asarray(points.GetPointsAttr().Get(t) or [], dtype=np.float64).reshape(-1, 3)
        verts = np.asarray(mesh.GetPointsAttr().Get(t), dtype=np.float64).reshape(-1, 3)
        tris = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(t), dtype=np.int64).reshape(-1, 3)
        counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get(t))
        assert len(counts) == len(tris) and np.all(counts == 3)
        if len(fluid) == 0:
            continue
        with_fluid += 1
        assert len(verts) > 0 and len(tris) > 0, (name, t)
        assert boundary_edges(tris) == (0, 0), (name, t)  # closed and consistently oriented
        lo, hi = np.asarray(mesh.GetExtentAttr().Get(t), dtype=np.float64)
        assert np.all(fluid.min(axis=0) >= lo - 1e-6) and np.all(fluid.max(axis=0) <= hi + 1e-6), (name, t)
        assert np.allclose([lo, hi], [verts.min(axis=0), verts.max(axis=0)], atol=1e-6)
    assert with_fluid >= 1
    if len(points.GetPointsAttr().Get(0) or []):
        # the written file loads again as the first frame's scene; the surface is an output and is left out
        again = load_usd(out, device="cpu")
        assert again.fluid.fluid_count == len(points.GetPointsAttr().Get(0))


def test_cli_writes_the_surface_and_usdcheck_passes(tmp_path, capsys):
    out = tmp_path / "cube.usda"
    assert main(["run", "cube", "--particles", "1000", "--frames", "2", "--viewer", "usd", "--surface",
                 "--out", str(out), "--device", "cpu"]) == 0
    assert main(["usdcheck", str(out)]) == 0
    stage = Usd.Stage.Open(str(out))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/World/FluidSurface"))
    assert mesh.GetExtentAttr().GetTimeSamples() == [0.0, 1.0, 2.0]
    assert "a 10 x 10 x 10 lattice" in capsys.readouterr().out


def test_surface_needs_a_recording_viewer(capsys):
    assert main(["run", "cube", "--surface", "--frames", "1"]) == 2
    assert "--surface" in capsys.readouterr().err


def test_rerun_recording_has_the_surface_mesh(tmp_path):
    import rerun.chunk as rrc

    scene = make_scene("cube", particles=1000, device="cpu")
    path = tmp_path / "cube.rrd"
    with RerunRecorder(path, scene, surface=True) as rec:
        rec.log_frame(0, 0.0, scene)
        scene.stepper.step()
        rec.log_frame(1, scene.frame_dt, scene, scene.stepper.step_time)
    counts = []
    for chunk in rrc.RrdReader(path).store().stream():
        if chunk.entity_path == "/fluid_surface":
            batch = chunk.to_record_batch()
            column = next(n for n in batch.schema.names if n.endswith("vertex_positions"))
            counts += [len(v) for v in batch.column(column).to_pylist() if v is not None]
    assert len(counts) == 2 and min(counts) > 0, counts

def test_multi_world_surface_is_one_mesh_per_world():
    scene = make_scene("cube", particles=512, device="cpu", worlds=2)
    meshes = FluidSurface(scene).extract(scene)
    assert len(meshes) == 2
    (v0, t0), (v1, t1) = meshes
    assert len(t0) == len(t1) > 0 and np.allclose(np.sort(v0, axis=0), np.sort(v1, axis=0), atol=1e-5)
