# SPDX-License-Identifier: Apache-2.0
"""A new user's first hour (issue 19): the CLI answers at once, says what is wrong with a file in one line,
reads the defaults the docs promise, refuses misplaced fluid before stepping, stays quiet, tells why a
particle count was rounded, and writes frame 0's densities."""

import os
import subprocess
import sys
import time

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdPhysics

from sphere_newton.catalog import SCENE_CATALOG
from sphere_newton.cli import main
from sphere_newton.scene.usd_reader import UsdFileError, UsdSchemaError, check_usd_file, load_usd, read_stage

FAST = 0.5  # [s] what --help, a bad argument and `scenes` may take on top of a bare interpreter's start


# ---------------------------------------------------------------------------------------------- speed
def _timed(code: str) -> tuple[float, str]:
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    return r, r.stdout.strip().splitlines()[-1] if r.stdout.strip() else ""


@pytest.mark.parametrize("argv", [["--help"], ["run", "--frames", "x", "cube"], ["scenes"]],
                         ids=["help", "bad-argument", "scenes"])
def test_cli_answers_without_loading_warp(argv):
    """In a fresh interpreter: the command's own time (imports included) stays under 0.5 s, and neither Warp
    nor Newton is imported."""
    code = ("import sys, time, io, contextlib\n"
            "t = time.perf_counter()\n"
            "from sphere_newton.cli import main\n"
            "out = io.StringIO()\n"
            "with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):\n"
            "    try:\n"
            f"        main({argv!r})\n"
            "    except SystemExit:\n"
            "        pass\n"
            "dt = time.perf_counter() - t\n"
            "print(dt, 'warp' in sys.modules, 'newton' in sys.modules)\n")
    best = None
    for _ in range(3):  # the machine is shared: the best of three
        r, last = _timed(code)
        assert r.returncode == 0, r.stderr
        dt, warp, newton = last.split()
        assert warp == "False" and newton == "False", last
        best = float(dt) if best is None else min(best, float(dt))
    assert best < FAST, f"{argv}: {best:.3f} s"


def test_help_wall_time_over_a_bare_interpreter():
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", "pass"], check=True)
    bare = time.perf_counter() - start
    start = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "sphere_newton.cli", "--help"], capture_output=True, text=True)
    wall = time.perf_counter() - start
    assert r.returncode == 0 and "usage: sphere-newton" in r.stdout
    assert wall - bare < FAST + 0.5, f"--help {wall:.2f} s, bare interpreter {bare:.2f} s"


def test_catalogue_matches_the_registered_scenes():
    from sphere_newton.scene.scenes import SCENES

    assert {n: (s.default_particles, s.description) for n, s in SCENES.items()} == SCENE_CATALOG


# ---------------------------------------------------------------------------------------------- bad files
def _bad_file(tmp_path, kind):
    p = tmp_path / "scene.usda"
    if kind == "empty":
        p.write_bytes(b"")
    elif kind == "garbage":
        p.write_bytes(b"\x00\x01 not usd at all\n" * 10)
    elif kind == "text":
        p.write_text("hello, world\n")
    elif kind == "syntax":
        p.write_text('#usda 1.0\n(\n    upAxis = "Z"\n)\n\ndef Xform "A" {\n    float x = \n}\n')
    elif kind == "truncated-usdc":
        p = tmp_path / "scene.usdc"
        p.write_bytes(b"PXR-USDC" + b"\x00" * 8)
    elif kind == "directory":
        p.mkdir()
    elif kind == "missing":
        pass
    return p


BAD = {"empty": "empty", "garbage": "not a USD file", "text": "not a USD file", "syntax": "line 7, column",
       "truncated-usdc": "not a valid USD file", "directory": "directory", "missing": "no such file"}


@pytest.mark.parametrize("command", ["run", "usdcheck"])
@pytest.mark.parametrize("kind", list(BAD))
def test_bad_file_is_one_line_exit_2(tmp_path, capfd, command, kind):
    path = _bad_file(tmp_path, kind)
    argv = [command, str(path)] + (["--frames", "1", "--device", "cpu"] if command == "run" else [])
    assert main(argv) == 2
    out, err = capfd.readouterr()
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"sphere-newton: {path}: ") and BAD[kind] in lines[0], lines[0]
    for internal in ("Traceback", "pxrInternal", "Error in", ".cpp", ".h :"):
        assert internal not in err


def test_check_usd_file_accepts_the_shipped_assets():
    from sphere_newton.catalog import ASSET_DIR

    for p in ASSET_DIR.glob("*.usda"):
        assert check_usd_file(p) == p
    with pytest.raises(UsdFileError, match="no such file"):
        check_usd_file(ASSET_DIR / "nothing.usda")


def test_schema_error_is_one_line_naming_file_and_prim(tmp_path, capfd):
    st = _stage(tmp_path / "s.usda")
    p = _water(st, "/World/Water", 0.1, (0.5, 0.5, 0.3))
    p.CreateAttribute("newton:sph:spacing", Sdf.ValueTypeNames.Double).Set(-1.0)
    st.Save()
    assert main(["run", str(tmp_path / "s.usda"), "--frames", "1", "--device", "cpu"]) == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"sphere-newton: {tmp_path / 's.usda'}: /World/Water."), err


# ---------------------------------------------------------------------------------------------- stages
def _stage(path, up=None, mpu=None):
    st = Usd.Stage.CreateNew(str(path))
    if up is not None:
        UsdGeom.SetStageUpAxis(st, up)
    if mpu is not None:
        UsdGeom.SetStageMetersPerUnit(st, mpu)
    world = UsdGeom.Xform.Define(st, "/World")
    st.SetDefaultPrim(world.GetPrim())
    phys = UsdPhysics.Scene.Define(st, "/World/PhysicsScene")
    phys.CreateGravityDirectionAttr(Gf.Vec3f(0.0, 0.0, -1.0))
    phys.CreateGravityMagnitudeAttr(9.81)
    return st


def _water(st, path, size, center, spacing=0.025):
    water = UsdGeom.Cube.Define(st, path)
    water.CreateSizeAttr(size)
    water.AddTranslateOp().Set(Gf.Vec3d(*center))
    p = water.GetPrim()
    p.CreateAttribute("newton:sph:role", Sdf.ValueTypeNames.Token).Set("fluid")
    p.CreateAttribute("newton:sph:spacing", Sdf.ValueTypeNames.Double).Set(spacing)
    return p


def _tank(st, path="/World/Tank", size=1.0, center=(0.5, 0.5, 0.5)):
    tank = UsdGeom.Cube.Define(st, path)
    tank.CreateSizeAttr(size)
    tank.AddTranslateOp().Set(Gf.Vec3d(*center))
    UsdPhysics.CollisionAPI.Apply(tank.GetPrim())
    tank.GetPrim().CreateAttribute("newton:sph:container", Sdf.ValueTypeNames.Int).Set(1)
    return tank.GetPrim()


def test_unauthored_metadata_reads_as_documented_and_is_written_back(tmp_path):
    """No metersPerUnit, no upAxis: 1 and Z (docs/usd.md); the written file says what was read."""
    from sphere_newton.viz.usd import UsdRecorder

    st = _stage(tmp_path / "bare.usda")
    _tank(st)
    _water(st, "/World/Water", 0.15, (0.5, 0.5, 0.3))
    st.Save()
    text = (tmp_path / "bare.usda").read_text()
    assert "metersPerUnit" not in text and "upAxis" not in text
    desc = read_stage(tmp_path / "bare.usda")
    assert desc.up_axis == "Z"
    scene = load_usd(tmp_path / "bare.usda", device="cpu")
    assert int(scene.model.up_axis) == 2
    with UsdRecorder(tmp_path / "out.usda", scene) as rec:
        rec.log_frame(0, 0.0, scene)
    out = Usd.Stage.Open(str(tmp_path / "out.usda"))
    assert UsdGeom.GetStageUpAxis(out) == "Z" and UsdGeom.GetStageMetersPerUnit(out) == 1.0

    st = _stage(tmp_path / "cm.usda", mpu=0.01)
    _water(st, "/World/Water", 0.15, (0.5, 0.5, 0.3))
    st.Save()
    with pytest.raises(UsdSchemaError, match="metersPerUnit: must be 1 .*got 0.01"):
        read_stage(tmp_path / "cm.usda")


def test_frame_zero_has_the_initial_densities(tmp_path):
    from sphere_newton.viz.usd import UsdRecorder

    st = _stage(tmp_path / "s.usda", up="Z", mpu=1.0)
    _tank(st)
    _water(st, "/World/Water", 0.2, (0.5, 0.5, 0.3))
    st.Save()
    scene = load_usd(tmp_path / "s.usda", device="cpu")
    with UsdRecorder(tmp_path / "out.usda", scene) as rec:
        rec.log_frame(0, 0.0, scene)
    out = Usd.Stage.Open(str(tmp_path / "out.usda"))
    density = np.asarray(UsdGeom.PrimvarsAPI(out.GetPrimAtPath("/World/Fluid")).GetPrimvar("density").Get(0))
    assert len(density) == 512 and density.min() > 0.0
    # the inner lattice (no free surface within the support) is at rest density
    assert np.isclose(np.max(density), 1000.0, rtol=1e-3)


# ---------------------------------------------------------------------------------------------- load checks
def test_fluid_outside_every_container_is_refused_naming_it(tmp_path):
    st = _stage(tmp_path / "s.usda", up="Z", mpu=1.0)
    _tank(st)
    _water(st, "/World/Water", 0.2, (0.5, 0.5, 1.5))  # above the tank
    st.Save()
    with pytest.raises(UsdSchemaError, match=r"^/World/Water: 512 of its 512 particles lie outside every "
                                             r"container \(/World/Tank\)"):
        load_usd(tmp_path / "s.usda", device="cpu")


def test_overlapping_fluid_volumes_are_refused(tmp_path):
    st = _stage(tmp_path / "s.usda", up="Z", mpu=1.0)
    _tank(st)
    _water(st, "/World/A", 0.2, (0.4, 0.5, 0.3))
    _water(st, "/World/B", 0.2, (0.55, 0.5, 0.3))
    _water(st, "/World/C", 0.2, (0.5, 0.5, 0.7))  # apart from both
    st.Save()
    with pytest.raises(UsdSchemaError, match=r"^/World/B: overlaps the fluid /World/A"):
        load_usd(tmp_path / "s.usda", device="cpu")


def test_touching_fluid_volumes_load(tmp_path):
    st = _stage(tmp_path / "s.usda", up="Z", mpu=1.0)
    _tank(st)
    _water(st, "/World/A", 0.2, (0.4, 0.5, 0.3))
    _water(st, "/World/B", 0.2, (0.6, 0.5, 0.3))  # shares a face with A
    st.Save()
    scene = load_usd(tmp_path / "s.usda", device="cpu")
    assert scene.fluid.fluid_count == 1024


@pytest.mark.parametrize("mass", [-1.0, float("nan")])
def test_body_with_bad_mass_is_refused_naming_the_prim(tmp_path, capfd, mass):
    st = _stage(tmp_path / "s.usda", up="Z", mpu=1.0)
    _tank(st)
    _water(st, "/World/Water", 0.2, (0.5, 0.5, 0.3))
    box = UsdGeom.Cube.Define(st, "/World/Box")
    box.CreateSizeAttr(0.1)
    box.AddTranslateOp().Set(Gf.Vec3d(0.5, 0.5, 0.7))
    UsdPhysics.RigidBodyAPI.Apply(box.GetPrim())
    UsdPhysics.CollisionAPI.Apply(box.GetPrim())
    UsdPhysics.MassAPI.Apply(box.GetPrim()).CreateMassAttr(mass)
    st.Save()
    with pytest.raises(UsdSchemaError, match=r"^/World/Box.physics:mass: must be a positive number"):
        read_stage(tmp_path / "s.usda")
    assert main(["run", str(tmp_path / "s.usda"), "--frames", "1", "--device", "cpu"]) == 2
    err = capfd.readouterr().err
    assert "/World/Box.physics:mass" in err and "site-packages" not in err


# ---------------------------------------------------------------------------------------------- quiet, counts
def _cli(*args):
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    return subprocess.run([sys.executable, "-m", "sphere_newton.cli", *args], capture_output=True, text=True,
                          env=env, timeout=600)


def test_quiet_by_default_verbose_on_request():
    args = ("run", "cube", "--particles", "700", "--frames", "1", "--device", "cpu")
    quiet = _cli(*args)
    assert quiet.returncode == 0, quiet.stderr
    for noise in ("CUDA driver", "Warp 1.", "Module ", "took "):
        assert noise not in quiet.stdout + quiet.stderr, noise
    # --particles 700: the closest whole-layer lattice of the 0.5 m cube is 9^3 = 729, and the CLI says so
    assert "cube: 729 fluid particles for --particles 700: a 9 x 9 x 9 lattice" in quiet.stdout
    loud = _cli(*args, "--verbose")
    assert loud.returncode == 0 and "Warp 1." in loud.stdout + loud.stderr


def test_particles_picks_the_closest_lattice():
    from sphere_newton.catalog import ASSET_DIR
    from sphere_newton.scene.usd_reader import closest_lattice

    fluids = read_stage(ASSET_DIR / "cube.usda").fluids
    for n, expected in ((4000, 4096), (3500, 3375), (125_000, 125_000), (1, 1)):
        spacing, why = closest_lattice(fluids, n, (0.125 / n) ** (1.0 / 3.0))
        k = round(expected ** (1.0 / 3.0))
        assert int(np.floor(0.5 / spacing + 1e-6)) == k and f"a {k} x {k} x {k} lattice" in why, (n, spacing, why)
