# SPDX-License-Identifier: Apache-2.0
"""Read a USD stage into a ready :class:`~sphere_newton.scene.base.Scene` (the schema: docs/usd.md).

Two passes. :func:`read_stage` parses and validates everything of ours on the stage (fluid volumes, fluid
points, emitters, cloth meshes; ``newton:sph:*`` and ``newton:cloth:*`` attributes) into a
:class:`SceneDescription` and raises :class:`UsdSchemaError` naming the prim and the attribute for anything
missing, ill-typed or out of range, before a single particle exists. :func:`load_usd` then builds one world:
Newton's ``ModelBuilder.add_usd`` imports what UsdPhysics describes (physics scene, colliders, rigid bodies,
joints; ``newton:sph:container`` on a collider through Newton's custom-attribute reader), our prims add the
fluid particles and the cloth, ``replicate`` makes the worlds, and the solvers and the stepper are configured
from the stage.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import warp as wp

import newton

from ..cloth import ClothConfig, SolverClothXPBD
from ..cloth.config import MATERIALS
from ..coupling.stepper import SceneStepper
from ..sph.boundary_models import BOUNDARY_MODELS
from ..sph.config import BOUNDARY_MODES, KERNELS, METHODS, VISCOSITY_MODELS, SPHConfig
from ..sph.methods import all_methods, get_method
from ..sph.solver import SolverSPH
from .base import Container, Scene
from .emitter import Emitter
from .fluid import add_fluid_particles, lattice_points, spacing_for_count
from .usd_emitters import build_usd_emitter, replicate_emitter
from .usd_schema import (
    CLOTH_NS,
    EMITTER_SHAPES,
    FLUID_GEOMETRY,
    ROLES,
    SPH_NS,
    ClothSpec,
    EmitterSpec,
    FluidSpec,
    SceneDescription,
    UsdSchemaError,
)

ASSET_DIR = Path(__file__).resolve().parent.parent / "assets"
"""The USD scenes shipped with the package (``cube.usda``, ``sphere.usda``, ``bunny_cloak.usda``)."""

class UsdFileError(ValueError):
    """A file that cannot be read as a USD stage at all (missing, empty, not USD, unparsable); ``message`` says
    what is wrong in one line, without USD's internals."""

    def __init__(self, path, message: str):
        self.path = str(path)
        self.message = message
        super().__init__(f"{self.path}: {message}")


class UsdFileNotFoundError(UsdFileError, FileNotFoundError):
    """The USD file does not exist."""


USD_MAGIC = {b"#usda": "usda", b"PXR-USDC": "usdc", b"PK\x03\x04": "usdz"}


def check_usd_file(path: str | Path) -> Path:
    """Raise :class:`UsdFileError` unless ``path`` is a file that starts as a USD file does (``#usda``,
    ``PXR-USDC`` or a ``.usdz`` zip); returns it as a ``Path``."""
    path = Path(path)
    if not path.exists():
        raise UsdFileNotFoundError(path, "no such file")
    if path.is_dir():
        raise UsdFileError(path, "is a directory, not a USD file")
    try:
        with open(path, "rb") as f:
            head = f.read(16)
    except OSError as e:
        raise UsdFileError(path, f"cannot be read ({e.strerror or e})") from None
    if not head:
        raise UsdFileError(path, "the file is empty, not a USD file")
    if not any(head.startswith(m) for m in USD_MAGIC):
        raise UsdFileError(path, "not a USD file (a .usda file starts with '#usda 1.0', a .usdc file with "
                                 "'PXR-USDC')")
    return path


def _usd_failure(path, messages: list[str]) -> UsdFileError:
    """One line from USD's error messages: the parser's ``file:line:column: what`` without USD's C++ function
    and source-file names."""
    for line in "\n".join(messages).splitlines():
        found = re.search(r"\.usd[ac]?:(\d+):(\d+): (.*)$", line)
        if found:
            what = found.group(3).rstrip().rstrip("'")
            return UsdFileError(path, f"not a valid USD file: line {found.group(1)}, column {found.group(2)}: {what}")
    return UsdFileError(path, "not a valid USD file: USD cannot read it")


EmitterBuilder = Callable[[Any, EmitterSpec, Any], Any]
"""``build(builder, spec, sph_config) -> handle``: pre-allocates the emitter's particles in ``builder`` (one
world) and returns what the stepper needs to switch them on; the handles are in ``scene.info["emitters"]``.
:func:`load_usd` takes one (``emitter_builder``; the default :func:`~.usd_emitters.build_usd_emitter`)."""

BOUND_ROUNDING = 12  # lattice corners are rounded to 1e-12 m: transforms must not shift a lattice by 1e-17 m

# ---------------------------------------------------------------------------------------------- attribute access
_FLOAT_TYPES = ("float", "double", "half")
_INT_TYPES = ("int", "uint", "int64", "uint64")
_VEC3_TYPES = ("float3", "double3", "half3", "vector3f", "vector3d", "point3f", "point3d", "normal3f", "normal3d")
_VEC2_TYPES = ("float2", "double2", "half2")

_KINDS = {
    "float": _FLOAT_TYPES + _INT_TYPES,
    "int": _INT_TYPES,
    "bool": ("bool",),
    "token": ("token", "string"),
    "vec3": _VEC3_TYPES,
    "vec2": _VEC2_TYPES,
    "int[]": ("int[]", "uint[]", "int64[]"),
    "vec3[]": tuple(t + "[]" for t in _VEC3_TYPES),
    "float[]": ("float[]", "double[]", "half[]"),
}
_MISSING = object()


class _Reader:
    """Reads one prim's attributes with type checks; remembers which of a namespace it has read."""

    def __init__(self, prim, namespace: str, time):
        self.prim = prim
        self.path = str(prim.GetPath())
        self.namespace = namespace
        self.time = time
        self.used: set[str] = set()

    def get(self, name: str, kind: str, default=_MISSING, full: bool = False):
        attr_name = name if full else self.namespace + name
        self.used.add(attr_name)
        attr = self.prim.GetAttribute(attr_name)
        if not attr or not attr.HasAuthoredValue():
            if default is _MISSING:
                raise UsdSchemaError(self.path, attr_name, f"required attribute is missing (type {kind})")
            return default
        type_name = str(attr.GetTypeName())
        if type_name not in _KINDS[kind]:
            raise UsdSchemaError(self.path, attr_name,
                                 f"has type {type_name}; expected {kind} ({' or '.join(_KINDS[kind])})")
        value = attr.Get(self.time)
        if value is None and attr.GetNumTimeSamples():
            from pxr import Usd  # noqa: PLC0415

            value = attr.Get(Usd.TimeCode.EarliestTime())
        if value is None:
            raise UsdSchemaError(self.path, attr_name, "has no value at the time read")
        return _convert(value, kind)

    def positive(self, name: str, default=_MISSING, allow_zero: bool = False) -> float:
        value = self.get(name, "float", default)
        if not math.isfinite(value) or value < 0.0 or (value == 0.0 and not allow_zero):
            what = "non-negative" if allow_zero else "positive"
            raise UsdSchemaError(self.path, self.namespace + name, f"must be a {what} finite number; got {value!r}")
        return float(value)

    def choice(self, name: str, allowed: tuple[str, ...], default=_MISSING) -> str:
        value = self.get(name, "token", default)
        if value is None and default is None:
            return None
        if value not in allowed:
            raise UsdSchemaError(self.path, self.namespace + name,
                                 f"unknown value {value!r}; allowed: {', '.join(allowed)}")
        return value

    def check_unknown(self) -> None:
        for attr in self.prim.GetAuthoredPropertiesInNamespace(self.namespace.rstrip(":")):
            if attr.GetName() not in self.used:
                raise UsdSchemaError(self.path, attr.GetName(), "unknown attribute of the schema (docs/usd.md)")


def _convert(value, kind: str):
    if kind == "float":
        return float(value)
    if kind == "int":
        return int(value)
    if kind == "bool":
        return bool(value)
    if kind == "token":
        return str(value)
    if kind in ("vec3", "vec2"):
        return np.asarray(list(value), dtype=np.float64)
    if kind == "int[]":
        return np.asarray(list(value), dtype=np.int64)
    if kind == "vec3[]":
        return np.asarray(value, dtype=np.float64).reshape(-1, 3)
    if kind == "float[]":
        return np.asarray(value, dtype=np.float64).reshape(-1)
    raise AssertionError(kind)


def _finite_vec(r: _Reader, name: str, kind: str, default) -> np.ndarray:
    value = r.get(name, kind, default)
    value = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(value)):
        raise UsdSchemaError(r.path, r.namespace + name, f"must be finite; got {value.tolist()}")
    return value


# ---------------------------------------------------------------------------------------------- geometry helpers
def _matrix(prim, time) -> np.ndarray:
    from pxr import UsdGeom  # noqa: PLC0415

    m = UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(time)
    return np.array([[m[i][j] for j in range(4)] for i in range(4)], dtype=np.float64)


def _transform_points(points: np.ndarray, m: np.ndarray) -> np.ndarray:
    if np.array_equal(m, np.eye(4)):
        return np.array(points, dtype=np.float64)
    return points @ m[:3, :3] + m[3, :3]


def _triangulate(counts: np.ndarray, indices: np.ndarray, path: str) -> np.ndarray:
    tris = []
    k = 0
    for c in counts:
        if c < 3:
            raise UsdSchemaError(path, "faceVertexCounts", f"a face has {c} vertices; at least 3 are needed")
        face = indices[k:k + c]
        for a in range(1, c - 1):
            tris.append((face[0], face[a], face[a + 1]))
        k += c
    if k != len(indices):
        raise UsdSchemaError(path, "faceVertexIndices",
                             f"has {len(indices)} entries but faceVertexCounts sums to {k}")
    return np.asarray(tris, dtype=np.int64).reshape(-1, 3)


def _read_mesh(prim, time) -> tuple[np.ndarray, np.ndarray]:
    from pxr import UsdGeom  # noqa: PLC0415

    path = str(prim.GetPath())
    mesh = UsdGeom.Mesh(prim)
    points = mesh.GetPointsAttr().Get(time)
    counts = mesh.GetFaceVertexCountsAttr().Get(time)
    indices = mesh.GetFaceVertexIndicesAttr().Get(time)
    if points is None or len(points) == 0:
        raise UsdSchemaError(path, "points", "the mesh has no points")
    if counts is None or indices is None or len(counts) == 0:
        raise UsdSchemaError(path, "faceVertexIndices", "the mesh has no faces")
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    tris = _triangulate(np.asarray(counts, dtype=np.int64), np.asarray(indices, dtype=np.int64), path)
    if tris.min() < 0 or tris.max() >= len(pts):
        raise UsdSchemaError(path, "faceVertexIndices", f"refers to a vertex outside 0..{len(pts) - 1}")
    orientation = mesh.GetOrientationAttr().Get()
    if orientation == "leftHanded":
        tris = tris[:, ::-1].copy()
    return pts, tris


def boundary_edges(triangles: np.ndarray) -> tuple[int, int]:
    """(edges not shared by exactly two triangles, edges traversed twice the same way) of a triangle mesh:
    both are 0 for a closed, consistently oriented (watertight) surface."""
    directed = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    undirected = np.sort(directed, axis=1)
    _, counts = np.unique(undirected, axis=0, return_counts=True)
    _, dcounts = np.unique(directed, axis=0, return_counts=True)
    return int(np.sum(counts != 2)), int(np.sum(dcounts > 1))


def mesh_volume(points: np.ndarray, triangles: np.ndarray) -> float:
    """Enclosed volume of a closed, outward-oriented triangle mesh (divergence theorem) [units^3]."""
    a, b, c = points[triangles[:, 0]], points[triangles[:, 1]], points[triangles[:, 2]]
    return float(np.sum(np.einsum("ij,ij->i", a, np.cross(b, c))) / 6.0)


def winding_numbers(points: np.ndarray, triangles: np.ndarray, queries: np.ndarray, chunk: int = 256) -> np.ndarray:
    """Generalised winding number of a closed triangle mesh at each query point (1 inside, 0 outside;
    van Oosterom and Strackee's solid angle per triangle), NumPy in chunks of queries."""
    a0, b0, c0 = points[triangles[:, 0]], points[triangles[:, 1]], points[triangles[:, 2]]
    out = np.empty(len(queries))
    for s in range(0, len(queries), chunk):
        q = queries[s:s + chunk, None, :]
        a, b, c = a0[None] - q, b0[None] - q, c0[None] - q
        la, lb, lc = (np.linalg.norm(v, axis=2) for v in (a, b, c))
        det = np.einsum("qtk,qtk->qt", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("qtk,qtk->qt", a, b) * lc + np.einsum("qtk,qtk->qt", b, c) * la
               + np.einsum("qtk,qtk->qt", c, a) * lb)
        out[s:s + chunk] = np.sum(2.0 * np.arctan2(det, den), axis=1) / (4.0 * np.pi)
    return out


def fill_positions(spec: FluidSpec, spacing: float | None = None) -> np.ndarray:
    """World positions of the particles of a fluid spec at ``spacing`` (default: the spec's).

    A volume is filled with the lattice of its world bounding box (cell centres, as ``add_fluid_block``)
    and the lattice points inside the shape are kept; an axis-aligned ``Cube`` gives exactly the block."""
    s = spec.spacing if spacing is None else spacing
    m = spec.local_to_world
    if spec.geometry == "Points":
        return spec.mesh_points.copy()
    if spec.geometry == "Cube":
        h = 0.5 * spec.size
        local = np.array([[x, y, z] for x in (-h, h) for y in (-h, h) for z in (-h, h)])
    elif spec.geometry == "Sphere":
        r = spec.radius
        local = np.array([[x, y, z] for x in (-r, r) for y in (-r, r) for z in (-r, r)])
    else:
        local = spec.mesh_points
    corners = _transform_points(local, m)
    lower = np.round(corners.min(axis=0), BOUND_ROUNDING)
    upper = np.round(corners.max(axis=0), BOUND_ROUNDING)
    pos = lattice_points(lower, upper, s)
    if len(pos) == 0:
        return pos
    if not _is_translation_scale(m) or spec.geometry != "Cube":
        pos = pos[contains(spec, pos)]
    if spec.jitter > 0.0 and len(pos):
        rng = np.random.default_rng(spec.seed)
        pos = pos + rng.uniform(-spec.jitter, spec.jitter, pos.shape) * s
    return pos


def contains(spec: FluidSpec, points: np.ndarray, tolerance: float = 1e-9) -> np.ndarray:
    """Which world ``points`` lie inside the volume of a fluid spec (``Cube``, ``Sphere``, ``Mesh``; a
    ``Points`` spec contains nothing)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if spec.geometry == "Points" or len(points) == 0:
        return np.zeros(len(points), dtype=bool)
    inv = np.linalg.inv(spec.local_to_world)
    p = points @ inv[:3, :3] + inv[3, :3]
    if spec.geometry == "Cube":
        return np.all(np.abs(p) <= 0.5 * spec.size * (1.0 + tolerance), axis=1)
    if spec.geometry == "Sphere":
        return np.linalg.norm(p, axis=1) <= spec.radius
    return winding_numbers(spec.mesh_points, spec.mesh_triangles, p) > 0.5


def _is_translation_scale(m: np.ndarray) -> bool:
    lin = m[:3, :3]
    return bool(np.allclose(lin, np.diag(np.diag(lin)), atol=0.0) and np.all(np.diag(lin) > 0.0))


# ---------------------------------------------------------------------------------------------- parsing
def newton_search_path() -> str:
    """The folder that holds the installed ``newton`` package (a resolver search path for ``@newton/...@``)."""
    return str(Path(newton.__file__).resolve().parent.parent)


def open_stage(path: str | Path):
    """Open a USD file with the Newton package's parent directory as a resolver search path, so that an
    asset path such as ``@newton/examples/assets/bunny.usd@`` finds the file inside the installed Newton."""
    import newton_usd_schemas  # noqa: F401, PLC0415 - registers Newton's API schemas (NewtonSceneAPI, ...)
    from pxr import Ar, Usd  # noqa: PLC0415

    from pxr import Tf  # noqa: PLC0415

    path = check_usd_file(path)
    context = Ar.DefaultResolverContext([newton_search_path()])
    mark = Tf.Error.Mark()  # USD's errors are collected here instead of printed with their C++ function names
    try:
        with Ar.ResolverContextBinder(context):
            stage = Usd.Stage.Open(str(path), pathResolverContext=context)
    except Tf.ErrorException as e:
        messages = [str(e)] + [err.commentary for err in mark.GetErrors()]
        mark.Clear()
        raise _usd_failure(path, messages) from None
    if stage is None:
        messages = [err.commentary for err in mark.GetErrors()]
        mark.Clear()
        raise _usd_failure(path, messages)
    return stage


def resolve_scene_path(name: str | Path) -> Path:
    """``name`` if it is a file, else the shipped asset of that file name (``cube.usda``, ``assets/cube.usda``)."""
    p = Path(name)
    if p.exists():  # a directory or an unreadable file is refused by open_stage, naming it
        return p
    shipped = ASSET_DIR / p.name
    if shipped.is_file():
        return shipped
    raise UsdFileNotFoundError(name, "no such file (shipped scenes: "
                               f"{', '.join(sorted(q.name for q in ASSET_DIR.glob('*.usda')))})")


def read_stage(source, time=None) -> SceneDescription:
    """Parse and validate our prims of a stage (a path or an open ``Usd.Stage``) into a
    :class:`SceneDescription`; raises :class:`UsdSchemaError` naming the prim and attribute on bad input.

    ``time``: the time code to read points and attributes at (default: the authored default value, or the
    earliest time sample where only samples exist, as in a file written by the recorder)."""
    from pxr import Usd, UsdGeom, UsdPhysics  # noqa: PLC0415

    stage = source if isinstance(source, Usd.Stage) else open_stage(source)
    tc = Usd.TimeCode.Default() if time is None else Usd.TimeCode(float(time))
    # not authored: 1 and Z as docs/usd.md says (USD's own fallbacks, 0.01 and Y, are not what our files mean)
    mpu = UsdGeom.GetStageMetersPerUnit(stage) if UsdGeom.StageHasAuthoredMetersPerUnit(stage) else 1.0
    if not math.isclose(mpu, 1.0):
        raise UsdSchemaError("/", "metersPerUnit", f"must be 1 (lengths in metres); got {mpu}")
    up_axis = str(UsdGeom.GetStageUpAxis(stage)) if stage.HasAuthoredMetadata("upAxis") else "Z"
    if not stage.HasAuthoredMetadata("upAxis"):
        # say so in the session layer (memory only, the file is not touched): Newton's add_usd then reads Z too
        # instead of USD's fallback Y, and turns nothing
        with Usd.EditContext(stage, stage.GetSessionLayer()):
            UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    root = stage.GetRootLayer()
    fps = stage.GetFramesPerSecond() if root.HasFramesPerSecond() else (
        stage.GetTimeCodesPerSecond() if root.HasTimeCodesPerSecond() else 60.0)
    if not (math.isfinite(fps) and fps > 0.0):
        raise UsdSchemaError("/", "framesPerSecond", f"must be positive; got {fps}")
    tsps = None
    desc = SceneDescription(path=str(root.realPath or root.identifier), stage=stage,
                            up_axis=up_axis, frame_rate=float(fps),
                            time_steps_per_second=None)
    for prim in stage.Traverse():
        if prim.IsA(UsdPhysics.Scene) and tsps is None:
            for name in ("newton:timeStepsPerSecond", "physxScene:timeStepsPerSecond"):
                attr = prim.GetAttribute(name)
                if attr and attr.HasAuthoredValue():
                    value = attr.Get()
                    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                        raise UsdSchemaError(str(prim.GetPath()), name, f"must be a positive number; got {value!r}")
                    tsps = float(value)
                    break
            continue
        if prim.HasAPI(UsdPhysics.MassAPI):
            _check_mass(prim)
        sph = prim.GetAuthoredPropertiesInNamespace("newton:sph")
        cloth = prim.GetAuthoredPropertiesInNamespace("newton:cloth")
        if sph and cloth:
            raise UsdSchemaError(str(prim.GetPath()), None, "has both newton:sph:* and newton:cloth:* attributes")
        names = {a.GetName() for a in sph}
        if names and SPH_NS + "role" not in names:
            if _check_collider(prim, names):
                desc.fluid_ignored.append(str(prim.GetPath()))
            continue
        if sph:
            r = _Reader(prim, SPH_NS, tc)
            role = r.choice("role", ROLES)
            if role == "fluid":
                desc.fluids.append(_parse_fluid(prim, r, desc))
            elif role == "surface":
                pass  # written by UsdRecorder(surface=True): a picture of the fluid, not part of the scene
            else:
                desc.emitters.append(_parse_emitter(prim, r, desc))
            r.check_unknown()
            desc.ignore_paths.append(re.escape(str(prim.GetPath())) + "(/.*)?$")
        elif cloth:
            r = _Reader(prim, CLOTH_NS, tc)
            desc.cloths.append(_parse_cloth(prim, r))
            r.check_unknown()
            desc.ignore_paths.append(re.escape(str(prim.GetPath())) + "(/.*)?$")
    desc.time_steps_per_second = tsps
    spacings = {f.path: f.spacing for f in desc.fluids if f.geometry != "Points"}
    spacings.update({e.path: e.spacing for e in desc.emitters})
    if len(set(spacings.values())) > 1:
        first = next(iter(spacings))
        other = next(p for p, s in spacings.items() if s != spacings[first])
        raise UsdSchemaError(other, SPH_NS + "spacing",
                             f"is {spacings[other]} but {first} has {spacings[first]}: one fluid has one spacing")
    return desc


COLLIDER_ATTRIBUTES = (SPH_NS + "container", SPH_NS + "particle_collision")


def _check_mass(prim) -> None:
    """``physics:mass`` and ``physics:density`` of a ``PhysicsMassAPI`` prim: finite and not negative (0 is
    UsdPhysics' "not set": Newton then computes the mass from the shapes)."""
    for name, unit in (("physics:mass", "kg"), ("physics:density", "kg/m^3")):
        attr = prim.GetAttribute(name)
        if not attr or not attr.HasAuthoredValue():
            continue
        value = attr.Get()
        if value is None or not math.isfinite(float(value)) or float(value) < 0.0:
            raise UsdSchemaError(str(prim.GetPath()), name, f"must be a positive number [{unit}] (0: computed from "
                                 f"the collision shapes); got {value!r}")


def _check_collider(prim, names: set[str]) -> bool:
    """Checks ``newton:sph:container`` / ``newton:sph:particle_collision`` on a collider; True when the
    fluid and cloth must ignore it (``particle_collision = 0``: a collider for rigid bodies only)."""
    from pxr import UsdPhysics  # noqa: PLC0415

    path = str(prim.GetPath())
    extra = sorted(names - set(COLLIDER_ATTRIBUTES))
    if extra:
        raise UsdSchemaError(path, SPH_NS + "role", f"required attribute is missing (prim has {', '.join(extra)})")
    values = {}
    for name in sorted(names):
        attr = prim.GetAttribute(name)
        type_name = str(attr.GetTypeName())
        if type_name not in ("int", "bool"):
            raise UsdSchemaError(path, name, f"has type {type_name}; expected int (0 or 1) or bool")
        value = int(attr.Get())
        if value not in (0, 1):
            raise UsdSchemaError(path, name, f"must be 0 or 1; got {value}")
        if not prim.HasAPI(UsdPhysics.CollisionAPI):
            raise UsdSchemaError(path, name, "is set on a prim without PhysicsCollisionAPI")
        values[name] = value
    ignored = values.get(SPH_NS + "particle_collision", 1) == 0
    if ignored and values.get(SPH_NS + "container", 0) == 1:
        raise UsdSchemaError(path, SPH_NS + "particle_collision", "is 0 on a container (the fluid lives in it)")
    return ignored


def _sph_settings(r: _Reader, desc: SceneDescription) -> None:
    """Solver-wide settings on a fluid or emitter prim; every prim that sets one must agree."""
    for name, allowed in (("method", METHODS), ("kernel", KERNELS), ("viscosity", VISCOSITY_MODELS),
                          ("boundary", BOUNDARY_MODES)):
        value = r.choice(name, allowed, None)
        if value is not None:
            _agree(desc, r, name, name, value)
    c0 = r.get("speed_of_sound", "float", None)
    if c0 is not None:
        if not (math.isfinite(c0) and c0 > 0.0):
            raise UsdSchemaError(r.path, SPH_NS + "speed_of_sound", f"must be a positive finite number; got {c0}")
        _agree(desc, r, "speed_of_sound", "speed_of_sound", float(c0))
    coef = r.get("viscosity_coefficient", "float", None)
    if coef is not None:
        if not (math.isfinite(coef) and coef >= 0.0):
            raise UsdSchemaError(r.path, SPH_NS + "viscosity_coefficient", f"must be >= 0; got {coef}")
        _agree(desc, r, "viscosity_coefficient", "viscosity_coefficient", coef)


def _agree(desc: SceneDescription, r: _Reader, key: str, attr: str, value) -> None:
    if key in desc.sph_settings and desc.sph_settings[key] != value:
        raise UsdSchemaError(r.path, SPH_NS + attr, f"is {value!r} but {desc.sph_settings_source[key]} set "
                             f"{desc.sph_settings[key]!r}: the fluid has one solver")
    desc.sph_settings[key] = value
    desc.sph_settings_source[key] = r.path


def _parse_fluid(prim, r: _Reader, desc: SceneDescription) -> FluidSpec:
    geometry = prim.GetTypeName()
    if geometry not in FLUID_GEOMETRY:
        raise UsdSchemaError(r.path, SPH_NS + "role", f"a fluid must be a {', '.join(FLUID_GEOMETRY)} prim; "
                             f"this is a {geometry or 'typeless'} prim")
    spacing = r.positive("spacing")
    density = r.positive("rest_density", 1000.0)
    support_ratio = r.get("support_ratio", "float", 2.0)
    if not 1.5 <= support_ratio <= 6.0:
        raise UsdSchemaError(r.path, SPH_NS + "support_ratio", f"must be in [1.5, 6]; got {support_ratio}")
    jitter = r.get("jitter", "float", 0.0)
    if not 0.0 <= jitter < 0.5:
        raise UsdSchemaError(r.path, SPH_NS + "jitter", f"must be in [0, 0.5); got {jitter}")
    seed = r.get("seed", "int", 0)
    _sph_settings(r, desc)
    m = _matrix(prim, r.time)
    det = abs(float(np.linalg.det(m[:3, :3])))
    spec = FluidSpec(path=r.path, geometry=geometry, spacing=spacing, rest_density=density,
                     support_ratio=float(support_ratio), velocity=np.zeros(3), jitter=float(jitter), seed=seed,
                     local_to_world=m, volume=0.0)
    if geometry == "Points":
        pts = r.get("points", "vec3[]", full=True)
        if len(pts) == 0:
            raise UsdSchemaError(r.path, "points", "the fluid points prim has no points")
        spec.mesh_points = _transform_points(pts, m)
        vel = r.get("velocities", "vec3[]", None, full=True)
        if vel is not None:
            if len(vel) != len(pts):
                raise UsdSchemaError(r.path, "velocities", f"has {len(vel)} entries for {len(pts)} points")
            spec.point_velocities = vel @ m[:3, :3] if not np.array_equal(m, np.eye(4)) else vel
        widths = r.get("widths", "float[]", None, full=True)
        if widths is not None:
            if len(widths) not in (1, len(pts)) or np.any(~(widths > 0.0)):
                raise UsdSchemaError(r.path, "widths", "must be positive, one per point (or one for all)")
            spec.point_widths = widths
        for name in ("velocity", "jitter"):
            if prim.GetAttribute(SPH_NS + name).HasAuthoredValue():
                raise UsdSchemaError(r.path, SPH_NS + name, "does not apply to a Points prim (use velocities)")
        return spec
    spec.velocity = _finite_vec(r, "velocity", "vec3", np.zeros(3))
    if geometry == "Cube":
        spec.size = _geom_positive(prim, "size", r.time)
        spec.volume = spec.size**3 * det
    elif geometry == "Sphere":
        spec.radius = _geom_positive(prim, "radius", r.time)
        spec.volume = 4.0 / 3.0 * math.pi * spec.radius**3 * det
    else:
        pts, tris = _read_mesh(prim, r.time)
        open_edges, flipped = boundary_edges(tris)
        if open_edges or flipped:
            what = (f"{open_edges} edges not shared by exactly two faces" if open_edges
                    else f"{flipped} edges with inconsistent face orientation")
            raise UsdSchemaError(r.path, "faceVertexIndices", f"a fluid mesh must be watertight; it has {what}")
        vol = mesh_volume(pts, tris)
        if vol <= 0.0:
            raise UsdSchemaError(r.path, "faceVertexIndices",
                                 "the mesh's faces point inwards (negative enclosed volume); flip its orientation")
        spec.mesh_points, spec.mesh_triangles = pts, tris
        spec.volume = vol * det
    return spec


def _geom_positive(prim, name: str, time) -> float:
    attr = prim.GetAttribute(name)
    value = attr.Get(time) if attr else None
    if value is None or not math.isfinite(value) or value <= 0.0:
        raise UsdSchemaError(str(prim.GetPath()), name, f"must be positive; got {value!r}")
    return float(value)


def _parse_emitter(prim, r: _Reader, desc: SceneDescription) -> EmitterSpec:
    from pxr import UsdGeom  # noqa: PLC0415

    if not prim.IsA(UsdGeom.Xformable):
        raise UsdSchemaError(r.path, SPH_NS + "role", "an emitter must be an Xformable prim (e.g. an Xform)")
    shape = r.choice("shape", EMITTER_SHAPES, "circle")
    rate = r.positive("rate") if prim.GetAttribute(SPH_NS + "rate").HasAuthoredValue() else None
    velocity = _finite_vec(r, "velocity", "vec3", _MISSING)
    if not np.linalg.norm(velocity) > 0.0:
        raise UsdSchemaError(r.path, SPH_NS + "velocity", "must be non-zero (the emission direction)")
    spacing = r.positive("spacing")
    density = r.positive("rest_density", 1000.0)
    support_ratio = r.get("support_ratio", "float", 2.0)
    if not 1.5 <= support_ratio <= 6.0:
        raise UsdSchemaError(r.path, SPH_NS + "support_ratio", f"must be in [1.5, 6]; got {support_ratio}")
    start = r.positive("start_time", 0.0, allow_zero=True)
    end = r.get("end_time", "float", math.inf)
    if not end > start:
        raise UsdSchemaError(r.path, SPH_NS + "end_time", f"must be after start_time ({start}); got {end}")
    radius = half = None
    if shape == "circle":
        radius = r.positive("radius")
        if prim.GetAttribute(SPH_NS + "half_extents").HasAuthoredValue():
            raise UsdSchemaError(r.path, SPH_NS + "half_extents", "is for shape 'rectangle', not 'circle'")
    else:
        half = _finite_vec(r, "half_extents", "vec2", _MISSING)
        if np.any(half <= 0.0):
            raise UsdSchemaError(r.path, SPH_NS + "half_extents", f"must be positive; got {half.tolist()}")
        if prim.GetAttribute(SPH_NS + "radius").HasAuthoredValue():
            raise UsdSchemaError(r.path, SPH_NS + "radius", "is for shape 'circle', not 'rectangle'")
    max_particles = r.get("max_particles", "int", None)
    if max_particles is None and not math.isfinite(end):
        raise UsdSchemaError(r.path, SPH_NS + "max_particles",
                             "required attribute is missing (or give a finite end_time to derive it)")
    if max_particles is not None and max_particles < 1:
        raise UsdSchemaError(r.path, SPH_NS + "max_particles", f"must be at least 1; got {max_particles}")
    _sph_settings(r, desc)
    m = _matrix(prim, r.time)
    lin = m[:3, :3]
    rot = lin / np.cbrt(abs(np.linalg.det(lin)) or 1.0)
    scales = np.linalg.norm(lin, axis=1)
    if not np.all(scales > 0.0):
        raise UsdSchemaError(r.path, "xformOpOrder", "the emitter's transform is singular")
    axes = lin / scales[:, None]
    if not np.allclose(axes @ axes.T, np.eye(3), atol=1e-6):
        raise UsdSchemaError(r.path, "xformOpOrder", "the emitter's transform must be a rotation with a scale "
                             "along its own axes (no shear)")
    if shape == "circle" and not math.isclose(scales[0], scales[1], rel_tol=1e-6):
        raise UsdSchemaError(r.path, "xformOpOrder", "a circle nozzle needs the same scale along local X and Y; "
                             f"got {scales[0]:g} and {scales[1]:g}")
    world_velocity = velocity @ rot
    normal_speed = abs(float(world_velocity @ axes[2]))
    if not normal_speed > 1.0e-6 * float(np.linalg.norm(world_velocity)):
        raise UsdSchemaError(r.path, SPH_NS + "velocity", "must leave the nozzle (it lies in the nozzle's local "
                             "XY plane)")
    spec = EmitterSpec(path=r.path, shape=shape, rate=rate, velocity=velocity, world_velocity=world_velocity,
                       spacing=spacing, rest_density=density, support_ratio=float(support_ratio), start_time=start,
                       end_time=float(end), capacity=0, local_to_world=m, radius=radius, half_extents=half,
                       max_particles=None if max_particles is None else int(max_particles))
    spec.capacity = spec.expected_count(spacing)
    return spec


CLOTH_CONFIG_FIELDS = {
    # attribute -> (ClothConfig field, kind)
    "substeps": ("substeps", "int"),
    "iterations": ("iterations", "int"),
    "thickness": ("thickness", "float"),
    "friction": ("friction", "float"),
    "damping": ("damping", "float"),
    "self_collision": ("self_collision", "bool"),
    "bending_compliance": ("bending_compliance", "float"),
    "stretch_compliance": ("stretch_compliance", "float"),
}


def _parse_cloth(prim, r: _Reader) -> ClothSpec:
    if prim.GetTypeName() != "Mesh":
        raise UsdSchemaError(r.path, CLOTH_NS + "material",
                             f"cloth must be a Mesh prim; this is a {prim.GetTypeName() or 'typeless'} prim")
    material = r.choice("material", tuple(MATERIALS))
    areal_density = r.positive("areal_density", MATERIALS[material].areal_density)
    radius = r.positive("particle_radius", 0.005)
    velocity = _finite_vec(r, "velocity", "vec3", np.zeros(3))
    pinned = r.get("pinned", "int[]", np.zeros(0, np.int64))
    overrides = {}
    for name, (fld, kind) in CLOTH_CONFIG_FIELDS.items():
        value = r.get(name, kind, None)
        if value is not None:
            overrides[fld] = value
    try:
        ClothConfig.from_material(material, **overrides)
    except ValueError as e:
        bad = next((n for n, (f, _) in CLOTH_CONFIG_FIELDS.items() if f"ClothConfig.{f} " in str(e)), "material")
        raise UsdSchemaError(r.path, CLOTH_NS + bad, str(e)) from None
    pts, tris = _read_mesh(prim, r.time)
    if len(pinned) and (pinned.min() < 0 or pinned.max() >= len(pts)):
        raise UsdSchemaError(r.path, CLOTH_NS + "pinned", f"refers to a vertex outside 0..{len(pts) - 1}")
    m = _matrix(prim, r.time)
    return ClothSpec(path=r.path, points=_transform_points(pts, m), triangles=tris, material=material,
                     areal_density=areal_density, pinned=np.unique(pinned), velocity=velocity,
                     particle_radius=radius, config_overrides=overrides)


# ---------------------------------------------------------------------------------------------- building
def load_usd(
    source,
    *,
    device=None,
    worlds: int = 1,
    particles: int | None = None,
    method: str | None = None,
    capture: bool = False,
    fixed_dt: float | None = None,
    time=None,
    emitters: str = "build",
    name: str | None = None,
    config=None,
    emitter_builder: EmitterBuilder | None = build_usd_emitter,
    body_force: str = "surface",
    **config_overrides,
):
    """Build a ready :class:`~sphere_newton.scene.base.Scene` from a USD stage (path or ``Usd.Stage``).

    Args:
        source: The ``.usda``/``.usd`` file (a shipped asset name such as ``"cube.usda"`` works too) or a stage.
        device: Warp device.
        worlds: Copies of the stage's content, each its own Newton world (``ModelBuilder.replicate``).
        particles: Fluid particles per world instead of the authored spacing: every fluid volume is filled at
            the spacing that puts about this many particles into their total volume (``Points`` fluids keep
            their points). This is the reduced-resolution switch for CPU runs.
        method: Pressure solver, overriding the stage's ``newton:sph:method``.
        capture: Capture each frame in a graph (rigid bodies then step on MuJoCo-Warp, on the CPU too).
        fixed_dt: A fixed fluid time step [s] instead of the adaptive one (as :func:`make_scene`).
        time: Time code to read the stage at (see :func:`read_stage`).
        emitters: ``"build"`` (emitter prims go to ``emitter_builder``) or ``"skip"`` (they are parsed and
            validated, and left out of the model).
        name: The scene's name (default: the file's stem).
        config: A complete :class:`~sphere_newton.sph.SPHConfig` to use instead of the stage's settings
            (``method``, ``fixed_dt`` and ``config_overrides`` are then not allowed).
        emitter_builder: Builds each emitter prim (:data:`EmitterBuilder`; default
            :func:`~sphere_newton.scene.usd_emitters.build_usd_emitter`, whose :class:`~.emitter.Emitter`
            handles the stepper runs); ``None`` refuses a stage with emitter prims unless ``emitters="skip"``.
        body_force: How rigid bodies feel the fluid (:class:`~sphere_newton.coupling.FluidRigidCoupling`):
            ``"surface"`` (default) or ``"reaction"``.
        **config_overrides: :class:`~sphere_newton.sph.SPHConfig` fields, overriding the stage.
    """
    if not isinstance(worlds, int) or isinstance(worlds, bool) or worlds < 1:
        raise ValueError(f"worlds must be a positive integer; got {worlds!r}")
    if emitters not in ("build", "skip"):
        raise ValueError(f"emitters must be 'build' or 'skip'; got {emitters!r}")
    if isinstance(source, (str, Path)):
        source = resolve_scene_path(source)
    desc = read_stage(source, time=time)
    if desc.emitters and emitters == "build" and emitter_builder is None:
        raise UsdSchemaError(desc.emitters[0].path, SPH_NS + "role",
                             "emitter prims need an emitter builder and load_usd got emitter_builder=None; "
                             "load with emitters='skip' to build the rest of the stage")

    # --- the SPH configuration: stage, then the caller's overrides
    settings = dict(desc.sph_settings)
    fields = {k: v for k, v in settings.items()
              if k in ("method", "kernel", "viscosity", "boundary", "speed_of_sound")}
    if "viscosity_coefficient" in settings:
        model_name = fields.get("viscosity", SPHConfig().viscosity)
        if model_name == "xsph":
            fields["xsph_epsilon"] = settings["viscosity_coefficient"]
        elif model_name == "artificial":
            fields["viscosity_alpha"] = settings["viscosity_coefficient"]
    if desc.time_steps_per_second is not None:
        fields["dt_max"] = 1.0 / desc.time_steps_per_second
    if method is not None:
        fields["method"] = method
    if fixed_dt is not None:
        if isinstance(fixed_dt, bool) or not isinstance(fixed_dt, (int, float)) or not fixed_dt > 0.0:
            raise ValueError(f"fixed_dt must be a positive number of seconds; got {fixed_dt!r}")
        fields["adaptive_dt"] = False
        fields.pop("dt_max", None)
    fields.update(config_overrides)
    has_fluid = bool(desc.fluids) or (bool(desc.emitters) and emitters == "build")
    if config is not None:
        if method is not None or fixed_dt is not None or config_overrides:
            raise ValueError("give either config or method/fixed_dt/config overrides, not both")
        if not isinstance(config, SPHConfig):
            raise ValueError(f"config must be an SPHConfig; got {type(config).__name__}")
        if config.speed_of_sound is None and "speed_of_sound" in settings:
            config = config.replace(speed_of_sound=settings["speed_of_sound"])  # a property of the scene
    elif has_fluid:
        config = SPHConfig(**fields)
    if not has_fluid:
        config = None

    # --- resolution
    volumes = [f for f in desc.fluids if f.geometry != "Points"]
    built_emitters = desc.emitters if emitters == "build" else []
    spacing = desc.spacing
    resolution = None
    if particles is not None:
        if isinstance(particles, bool) or not isinstance(particles, int) or particles < 1:
            raise ValueError(f"particles must be a positive integer; got {particles!r}")
        if not volumes and not any(math.isfinite(e.end_time) for e in built_emitters):
            raise ValueError(f"{desc.path}: particles={particles} given but the stage has no fluid volume to fill "
                             "and no emitter with a finite end_time")
        spacing = _spacing_for_particles(sum(f.volume for f in volumes), built_emitters, particles,
                                         spacing_for_count)
        if volumes and not built_emitters and all(f.geometry in ("Cube", "Sphere") for f in volumes):
            spacing, resolution = closest_lattice(desc.fluids, particles, spacing)

    # --- two-way rigid coupling is WCSPH/DFSPH-only (coupling/fluid_rigid.py): refuse other methods up front
    coupled_method = config is not None and get_method(config.method).two_way_rigid
    two_way_boundary = config is not None and BOUNDARY_MODELS[config.boundary].two_way
    if has_fluid and _stage_has_bodies(desc.stage) and (not coupled_method or not two_way_boundary):
        key, value = ("method", config.method) if not coupled_method else ("boundary", config.boundary)
        where = desc.sph_settings_source.get(key) or (desc.fluids or desc.emitters)[0].path
        origin = "set on this prim" if desc.sph_settings_source.get(key) == where and desc.sph_settings.get(
            key) == value else "given by the caller (method/config)"
        raise UsdSchemaError(where, SPH_NS + key, f"is {value!r} ({origin}), but the stage has rigid bodies "
                             "(PhysicsRigidBodyAPI) and two-way fluid-rigid coupling needs one of the methods "
                             f"{', '.join(m.name for m in all_methods() if m.two_way_rigid)} with one of the "
                             f"boundaries {', '.join(b for b, m in BOUNDARY_MODELS.items() if m.two_way)} "
                             "(docs/coupling.md)")

    # --- one world
    up = {"X": newton.Axis.X, "Y": newton.Axis.Y, "Z": newton.Axis.Z}[desc.up_axis]
    world = newton.ModelBuilder(up_axis=up)
    SolverSPH.register_custom_attributes(world)
    result = world.add_usd(desc.stage, ignore_paths=list(desc.ignore_paths), apply_up_axis_from_stage=True)
    containers = _containers(world, result)
    _ignore_for_particles(world, result, desc.fluid_ignored)
    fluid_ranges = {}
    filled = {}
    for f in desc.fluids:
        s = spacing if f.geometry != "Points" else f.spacing
        pos = fill_positions(f, s)
        if len(pos) == 0:
            raise UsdSchemaError(f.path, SPH_NS + "spacing", f"spacing {s:g} m leaves no particle inside the volume")
        filled[f.path] = pos
    check_fluid_placement(desc.fluids, filled, world, result)
    for f in desc.fluids:
        s = spacing if f.geometry != "Points" else f.spacing
        pos = filled[f.path]
        if f.geometry == "Points":
            vel = f.point_velocities if f.point_velocities is not None else np.zeros(3)
            radii = 0.5 * f.point_widths if f.point_widths is not None else None
        else:
            vel, radii = f.velocity, None
        kernel = config.kernel
        fluid_ranges[f.path] = add_fluid_particles(world, pos, s, f.rest_density, vel, radii=radii, kernel=kernel,
                                                   support_ratio=f.support_ratio)
    cloth_ranges = {}
    for c in desc.cloths:
        cloth_ranges[c.path] = _add_cloth(world, c)
    emitter_handles = []  # after the cloth: the particle order of the named scenes built in Python before
    for e in built_emitters:
        if spacing is not None and spacing != e.spacing:
            e = dataclasses.replace(e, spacing=spacing)
            e.capacity = e.expected_count(spacing)
        emitter_handles.append(emitter_builder(world, e, config))
    cloth_overrides = _agreed_cloth_settings(desc.cloths)

    builder = newton.ModelBuilder(up_axis=up)
    SolverSPH.register_custom_attributes(builder)
    builder.gravity = world.gravity
    builder.replicate(world, worlds)
    model = builder.finalize(device=device)
    # world 0 steps the builder's own handle (one object: a rate set on scene.info["emitters"] takes effect);
    # each emitter is labelled with its prim path (the viewer's rate controls)
    stepper_emitters = []
    for k in range(worlds):
        for h, e in zip(emitter_handles, built_emitters, strict=True):
            if not isinstance(h, Emitter):
                continue
            copy = h if k == 0 else replicate_emitter(h, k * world.particle_count)
            copy.name = e.path if worlds == 1 else f"{e.path} (world {k})"
            stepper_emitters.append(copy)

    # --- solvers
    frame_dt = 1.0 / desc.frame_rate
    fluid = SolverSPH(model, config) if has_fluid else None
    cloth = None
    if desc.cloths:
        material, overrides = cloth_overrides
        if "substeps" not in overrides and desc.time_steps_per_second is not None:
            overrides["substeps"] = max(1, math.ceil(frame_dt * desc.time_steps_per_second - 1e-9))
        cloth = SolverClothXPBD(model, ClothConfig.from_material(material, **overrides))
    rigid = None
    rigid_substeps = 1
    if model.joint_dof_count > 0:
        # MuJoCo's C library for one world on CPU; MuJoCo-Warp (on Warp's CPU device too) for several worlds,
        # which the C path cannot step (it simulates the template world only), and for a captured frame (the C
        # library runs on the host, outside any graph)
        mujoco_cpu = not model.device.is_cuda and model.world_count == 1 and not capture
        rigid = newton.solvers.SolverMuJoCo(model, use_mujoco_cpu=mujoco_cpu)
        physics_dt = result.get("physics_dt") or (1.0 / desc.time_steps_per_second if desc.time_steps_per_second
                                                  else None)
        rigid_substeps = max(1, math.ceil(frame_dt / physics_dt - 1e-9)) if physics_dt else 1
    # fluid and bodies are coupled once per coupled step: step them together at the physics time step (a body's
    # move per coupled step must stay small against the spacing, docs/coupling.md)
    substeps = rigid_substeps if (fluid is not None and rigid is not None and model.body_count) else 1
    stepper = SceneStepper(model, fluid=fluid, frame_dt=frame_dt, capture=capture, substeps=substeps, cloth=cloth,
                           rigid=rigid, rigid_substeps=rigid_substeps, emitters=stepper_emitters, body_force=body_force)
    if fixed_dt is not None:
        stepper.substeps = max(1, round(frame_dt / fixed_dt))
        stepper.frame_dt = stepper.substeps * float(fixed_dt)
    info = {
        "usd": desc, "path": desc.path, "fluid_ranges": fluid_ranges, "cloth_ranges": cloth_ranges,
        "emitters": emitter_handles, "path_body_map": dict(result.get("path_body_map", {})),
        "path_shape_map": dict(result.get("path_shape_map", {})),
        "time_steps_per_second": desc.time_steps_per_second,
        "world_particle_count": world.particle_count, "world_tri_count": world.tri_count,
    }
    if fixed_dt is not None:
        info["dt"] = float(fixed_dt)
    if particles is not None and resolution:
        info["resolution"] = resolution
    return Scene(name or Path(desc.path).stem, model, fluid, stepper, spacing or 0.0, containers, info,
                 cloth=cloth, rigid=rigid)


def check_fluid_placement(fluids: list[FluidSpec], positions: dict, builder, result) -> None:
    """Refuse, before any step, fluid that starts where it cannot: inside another fluid volume (the overlap
    would start at twice the rest density) or outside every container of the stage (it would fall away or be
    pushed in at once). ``positions``: fluid path -> world positions; ``builder``/``result``: after ``add_usd``."""
    for k, a in enumerate(fluids):
        for b in fluids[k + 1:]:
            for inner, outer in ((b, a), (a, b)):
                inside = int(np.count_nonzero(contains(outer, positions[inner.path], tolerance=-1e-9)))
                if inside:
                    raise UsdSchemaError(inner.path, None, f"overlaps the fluid {outer.path}: {inside} of its "
                                         f"{len(positions[inner.path])} particles lie inside it (fluid volumes must "
                                         "not overlap: the shared part would start at twice the rest density)")
    shapes = _container_shapes(builder)
    if not shapes:
        return
    names = {s: str(p) for p, s in result.get("path_shape_map", {}).items()}
    for f in fluids:
        pos = positions[f.path]
        inside = np.zeros(len(pos), dtype=bool)
        for _, test in shapes:
            inside |= test(pos)
        if not inside.all():
            lo, hi = pos.min(axis=0), pos.max(axis=0)
            where = ", ".join(names.get(s, f"shape {s}") for s, _ in shapes)
            raise UsdSchemaError(f.path, None, f"{len(pos) - int(inside.sum())} of its {len(pos)} particles lie "
                                 f"outside every container ({where}); the fluid spans {np.round(lo, 4).tolist()} .. "
                                 f"{np.round(hi, 4).tolist()} m: move it inside (or drop newton:sph:container)")


def _container_shapes(builder) -> list:
    """(shape, inside test) of the static box and sphere containers of ``builder``; empty when a container is
    of another kind or on a body (the placement check then does not apply)."""
    import newton  # noqa: PLC0415

    values = builder.custom_attributes["sph:container"].values
    out = []
    for s in range(builder.shape_count):
        if int(values.get(s, 0)) != 1:
            continue
        geo = int(builder.shape_type[s])
        if int(builder.shape_body[s]) >= 0 or geo not in (int(newton.GeoType.BOX), int(newton.GeoType.SPHERE)):
            return []
        tf = np.asarray(builder.shape_transform[s], dtype=np.float64)
        center, (x, y, z, w) = tf[:3], tf[3:]
        rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        size = np.asarray(builder.shape_scale[s], dtype=np.float64)
        if geo == int(newton.GeoType.BOX):
            out.append((s, lambda p, c=center, r=rot, h=size: np.all(np.abs((p - c) @ r) <= h * (1 + 1e-9), axis=1)))
        else:
            out.append((s, lambda p, c=center, r=size[0]: np.linalg.norm(p - c, axis=1) <= r * (1 + 1e-9)))
    return out


def _ignore_for_particles(builder, result, paths: list[str]) -> None:
    """Clear ``COLLIDE_PARTICLES`` on the shapes of ``paths`` (and beneath): rigid-body-only colliders."""
    if not paths:
        return
    shape_map = result.get("path_shape_map", {})
    for path in paths:
        hits = [s for p, s in shape_map.items() if p == path or str(p).startswith(path + "/")]
        if not hits:
            raise UsdSchemaError(path, SPH_NS + "particle_collision", "no Newton shape was imported for this prim")
        for s in hits:
            builder.shape_flags[s] &= ~int(newton.ShapeFlags.COLLIDE_PARTICLES)


def _stage_has_bodies(stage) -> bool:
    from pxr import UsdPhysics  # noqa: PLC0415

    return any(p.HasAPI(UsdPhysics.RigidBodyAPI) for p in stage.Traverse())


def _spacing_for_particles(volume: float, emitters: list, particles: int, spacing_for_count) -> float:
    """The spacing that puts about ``particles`` into the fluid volumes plus what the emitters emit
    (:meth:`EmitterSpec.expected_count`); the volumes' own formula when there is no emitter."""
    finite = [e for e in emitters if math.isfinite(e.end_time) and e.max_particles is None]
    capped = [e for e in emitters if e not in finite]
    if not capped:
        return spacing_for_count(volume + sum(e.flow * (e.end_time - e.start_time) for e in finite), particles)

    def count(s):
        return volume / s**3 + sum(e.expected_count(s) for e in emitters)

    lo, hi = 1.0e-6, 1.0e3
    if count(hi) >= particles:
        return hi
    for _ in range(200):  # bisection in log space: count(s) falls as s grows
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if count(mid) > particles else (lo, mid)
    return hi


def closest_lattice(fluids: list[FluidSpec], particles: int, guess: float) -> tuple[float, str]:
    """The lattice spacing, near ``guess``, whose fill of the fluid volumes gives the particle count closest to
    ``particles`` (a lattice holds whole layers: a 0.5 m cube holds n^3 particles, 15^3 = 3,375 or
    16^3 = 4,096, never 4,000), and a line that says so. Candidates: the spacings that fit a whole number of
    layers across an axis of a volume's bounding box."""
    def count(s):
        return sum(len(fill_positions(f, s)) if f.geometry != "Points" else len(f.mesh_points) for f in fluids)

    candidates = {guess}
    volumes = [f for f in fluids if f.geometry != "Points"]
    for f in volumes:
        lo, hi = _bounds(f)
        for extent in hi - lo:
            k0 = extent / guess
            for k in range(max(1, math.floor(k0) - 2), math.ceil(k0) + 3):
                candidates.add(float(extent / k))
    counted = sorted((count(s), s) for s in candidates if s > 0.0)
    best_count, best = min(counted, key=lambda c: (abs(c[0] - particles), c[1] != guess, -c[1]))
    below = max((c for c in counted if c[0] < best_count), default=None)
    above = min((c for c in counted if c[0] > best_count), default=None)
    shape = ""
    if len(volumes) == 1 and volumes[0].geometry == "Cube" and _is_translation_scale(volumes[0].local_to_world):
        lo, hi = _bounds(volumes[0])
        dims = np.floor((hi - lo) / best + 1e-6).astype(int)
        shape = f"a {' x '.join(str(d) for d in dims)} lattice, "
    near = ", ".join(f"{c[0]:,d} at {c[1]:.4g} m" for c in (below, above) if c is not None)
    return best, (f"{shape}whole layers at spacing {best:.4g} m, the count closest to {particles:,d} that the "
                  f"volume{'s' if len(volumes) > 1 else ''} hold{'' if len(volumes) > 1 else 's'}"
                  + (f" (next: {near})" if near else ""))


def _bounds(spec: FluidSpec) -> tuple[np.ndarray, np.ndarray]:
    """World bounding box of a Cube or Sphere fluid volume (what :func:`fill_positions` fills)."""
    r = 0.5 * spec.size if spec.geometry == "Cube" else spec.radius
    local = np.array([[x, y, z] for x in (-r, r) for y in (-r, r) for z in (-r, r)])
    corners = _transform_points(local, spec.local_to_world)
    return np.round(corners.min(axis=0), BOUND_ROUNDING), np.round(corners.max(axis=0), BOUND_ROUNDING)


def _add_cloth(builder, c: ClothSpec) -> range:
    start = builder.particle_count
    builder.add_cloth_mesh(pos=wp.vec3(0.0, 0.0, 0.0), rot=wp.quat_identity(), scale=1.0, vel=wp.vec3(*c.velocity),
                           vertices=[wp.vec3(*p) for p in c.points], indices=c.triangles.ravel().tolist(),
                           density=c.areal_density, particle_radius=c.particle_radius, label=c.path)
    for i in c.pinned:
        builder.particle_mass[start + int(i)] = 0.0
    return range(start, builder.particle_count)


def _agreed_cloth_settings(cloths: list[ClothSpec]) -> tuple[str, dict] | None:
    if not cloths:
        return None
    first = cloths[0]
    for c in cloths[1:]:
        if c.material != first.material:
            raise UsdSchemaError(c.path, CLOTH_NS + "material", f"is {c.material!r} but {first.path} is "
                                 f"{first.material!r}: all cloth of a stage shares one solver configuration")
        if c.config_overrides != first.config_overrides:
            key = next(k for k in set(c.config_overrides) | set(first.config_overrides)
                       if c.config_overrides.get(k) != first.config_overrides.get(k))
            attr = next(n for n, (f, _) in CLOTH_CONFIG_FIELDS.items() if f == key)
            raise UsdSchemaError(c.path, CLOTH_NS + attr, f"differs from {first.path}: all cloth of a stage "
                                 "shares one solver configuration")
    return first.material, dict(first.config_overrides)


def _containers(builder, result) -> list:
    """Containers (``newton:sph:container = 1``) collide with particles only, as ``add_box_container`` makes
    them: rigid bodies inside a container need walls of their own. Returns the viewers' Container list."""
    values = builder.custom_attributes["sph:container"].values
    out = []
    for s in range(builder.shape_count):
        if int(values.get(s, 0)) != 1:
            continue
        builder.shape_flags[s] &= ~int(newton.ShapeFlags.COLLIDE_SHAPES)
        geo = int(builder.shape_type[s])
        tf = builder.shape_transform[s]
        center = tuple(float(v) for v in tf[:3])
        sc = builder.shape_scale[s]
        if geo == int(newton.GeoType.BOX):
            out.append(Container("box", center, tuple(float(v) for v in sc)))
        elif geo == int(newton.GeoType.SPHERE):
            out.append(Container("sphere", center, float(sc[0])))
    return out
