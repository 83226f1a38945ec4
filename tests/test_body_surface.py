# SPDX-License-Identifier: Apache-2.0
"""The body surface quadrature (sph/body_surface.py) and the force it gives a held body in still water."""

from __future__ import annotations

import math

import numpy as np
import pytest
import warp as wp

import newton
from sphere_newton.sph.body_surface import build_body_surface
from sphere_newton.sph.solver import SolverSPH
from sphere_newton.validation.buoyancy import held_body_force

RHO_G = 1000.0 * 9.81


def _body_model(add_shapes) -> newton.Model:
    builder = newton.ModelBuilder(up_axis=newton.Axis.Z, gravity=(0.0, 0.0, -9.81))
    SolverSPH.register_custom_attributes(builder)
    body = builder.add_body(xform=wp.transform(wp.vec3(0.0, 0.0, 0.0), wp.quat_identity()), mass=1.0,
                            inertia=wp.mat33(np.eye(3) * 1.0e-3))
    add_shapes(builder, body, newton.ModelBuilder.ShapeConfig(density=0.0))
    return builder.finalize(device="cpu")


def _hydrostatic_wrench(model: newton.Model, step: float, level: float = 0.3) -> tuple[np.ndarray, np.ndarray, float]:
    """Force and torque (about the origin) of the pressure ``rho g (level - z)`` on the body's surface points, and
    their total area."""
    s = build_body_surface(model, np.arange(model.shape_count), step)
    xf = model.shape_transform.numpy()
    pts, nrm, area = [], [], []
    rows = s.points.collider.numpy()
    local, normal, a = s.points.point.numpy(), s.points.normal.numpy(), s.points.area.numpy()
    for k in range(len(rows)):
        t = xf[rows[k]]
        q = wp.quat(*t[3:7])
        pts.append(np.asarray(wp.quat_rotate(q, wp.vec3(*local[k]))) + t[:3])
        nrm.append(np.asarray(wp.quat_rotate(q, wp.vec3(*normal[k]))))
        area.append(a[k])
    pts, nrm, area = np.array(pts), np.array(nrm), np.array(area)
    f = -(RHO_G * (level - pts[:, 2]) * area)[:, None] * nrm
    return f.sum(axis=0), np.cross(pts, f).sum(axis=0), float(area.sum())


@pytest.mark.parametrize("shape", ["box", "sphere", "capsule", "mesh", "compound"])
def test_surface_points_give_archimedes_force_of_a_hydrostatic_field(shape):
    """The quadrature integrates a linear pressure exactly enough: force rho g V up, no side force, no torque
    about the centroid, the surface's area (a compound body's shared faces left out)."""
    hx, hy, hz, r, hh = 0.05, 0.03, 0.02, 0.04, 0.03
    adders = {
        "box": (lambda b, body, cfg: b.add_shape_box(body, hx=hx, hy=hy, hz=hz, cfg=cfg),
                8 * hx * hy * hz, 8 * (hx * hy + hy * hz + hx * hz)),
        "sphere": (lambda b, body, cfg: b.add_shape_sphere(body, radius=r, cfg=cfg),
                   4 / 3 * math.pi * r**3, 4 * math.pi * r * r),
        "capsule": (lambda b, body, cfg: b.add_shape_capsule(body, radius=r, half_height=hh, cfg=cfg),
                    4 / 3 * math.pi * r**3 + math.pi * r * r * 2 * hh, 4 * math.pi * r * r + 2 * math.pi * r * 2 * hh),
        "mesh": (lambda b, body, cfg: b.add_shape_mesh(body, mesh=newton.Mesh.create_box(hx, hy, hz,
                                                                                          compute_inertia=False),
                                                       cfg=cfg),
                 8 * hx * hy * hz, 8 * (hx * hy + hy * hz + hx * hz)),
        # two boxes overlapping by half: a 0.15 x 0.06 x 0.04 bar
        "compound": (lambda b, body, cfg: [b.add_shape_box(body, xform=wp.transform(wp.vec3(dx, 0.0, 0.0),
                                                                                    wp.quat_identity()),
                                                           hx=hx, hy=hy, hz=hz, cfg=cfg) for dx in (-0.025, 0.025)],
                     0.15 * 2 * hy * 2 * hz, 2 * (0.15 * 2 * hy + 2 * hy * 2 * hz + 0.15 * 2 * hz)),
    }
    add, volume, area = adders[shape]
    model = _body_model(add)
    force, torque, total_area = _hydrostatic_wrench(model, 0.005)
    tol = 0.02 if shape in ("sphere", "capsule") else 1e-3  # a curved surface on a point lattice
    assert force[2] == pytest.approx(RHO_G * volume, rel=tol)
    assert np.all(np.abs(force[:2]) < tol * RHO_G * volume)
    assert np.all(np.abs(torque) < tol * RHO_G * volume * 0.05)
    assert total_area == pytest.approx(area, rel=1e-4 if shape != "sphere" else 1e-6)


def test_held_submerged_body_feels_archimedes_force():
    """A box and a sphere held under water (no water-level ruler involved): the surface pressure gives the box
    rho g V within 3% (the wall reaction alone 13.5% too much at this spacing, docs/validation.md) and the sphere
    within 7% (its curved wall's first layer reads high)."""
    box = held_body_force("box", 0.02, "surface", settle=1.2, average=0.4, device="cpu")
    assert box["particles_lost"] == 0
    assert abs(box["error"]) < 0.03, box
    assert box["force_side_N"] < 0.03 * box["archimedes_N"], box
    sphere = held_body_force("sphere", 0.02, "surface", settle=1.2, average=0.4, device="cpu")
    assert abs(sphere["error"]) < 0.07, sphere


def test_held_body_force_rejects_bad_input():
    with pytest.raises(ValueError, match="shape"):
        held_body_force("cone")
    with pytest.raises(ValueError, match="spacing"):
        held_body_force("box", 0.05)
    with pytest.raises(ValueError, match="body_force"):
        held_body_force("box", 0.02, "pressure", device="cpu")
