# SPDX-License-Identifier: Apache-2.0
"""Smoothing kernels (cubic spline, Wendland C2) and their wall integrals.

All kernels are written in terms of the *support radius* ``h`` (W = 0 for r >= h). The cubic spline is
the seed project's kernel with ``h = 2 x spacing``.

Besides W and its gradient, a static collider needs the part of the kernel's support that lies beyond a
wall (or two, or three: edges and corners of a box) and its derivatives. It is tabulated once in NumPy
(:func:`wall_fraction_table`) and interpolated on the device.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

KERNEL_CUBIC = wp.constant(0)
KERNEL_WENDLAND_C2 = wp.constant(1)
KERNEL_IDS = {"cubic": 0, "wendland_c2": 1}

WALL_TABLE_NODES = 41  # nodes per axis of the wall-fraction table over [-1, 1] (units of h)


@wp.func
def kernel_w(r: float, h: float, kind: int) -> float:
    """Kernel value W(r) for support radius ``h`` [1/m^3]."""
    q = r / h
    if q >= 1.0:
        return 0.0
    h3 = h * h * h
    if kind == KERNEL_WENDLAND_C2:
        t = 1.0 - q
        return 21.0 / (2.0 * wp.pi * h3) * t * t * t * t * (1.0 + 4.0 * q)
    sigma = 8.0 / (wp.pi * h3)
    if q <= 0.5:
        return sigma * (6.0 * q * q * q - 6.0 * q * q + 1.0)
    t = 1.0 - q
    return sigma * 2.0 * t * t * t


@wp.func
def kernel_dw(r: float, h: float, kind: int) -> float:
    """Radial derivative dW/dr [1/m^4]."""
    q = r / h
    if q >= 1.0:
        return 0.0
    h4 = h * h * h * h
    if kind == KERNEL_WENDLAND_C2:
        t = 1.0 - q
        return 21.0 / (2.0 * wp.pi * h4) * (-20.0 * q * t * t * t)
    sigma = 8.0 / (wp.pi * h4)
    if q <= 0.5:
        return sigma * (18.0 * q * q - 12.0 * q)
    t = 1.0 - q
    return sigma * (-6.0 * t * t)


@wp.func
def kernel_grad(xij: wp.vec3, h: float, kind: int) -> wp.vec3:
    """Gradient of W with respect to x_i, for xij = x_i - x_j [1/m^4]."""
    r = wp.length(xij)
    if r < 1.0e-9 * h:
        return wp.vec3(0.0)
    return xij * (kernel_dw(r, h, kind) / r)


def kernel_w_np(r: np.ndarray, h: float, kind: str) -> np.ndarray:
    """NumPy twin of :func:`kernel_w` (used for calibration and tables)."""
    q = np.asarray(r, dtype=np.float64) / h
    out = np.zeros_like(q)
    if kind == "wendland_c2":
        m = q < 1.0
        t = 1.0 - q[m]
        out[m] = 21.0 / (2.0 * math.pi * h**3) * t**4 * (1.0 + 4.0 * q[m])
        return out
    sigma = 8.0 / (math.pi * h**3)
    a = q <= 0.5
    b = (q > 0.5) & (q < 1.0)
    out[a] = sigma * (6.0 * q[a] ** 3 - 6.0 * q[a] ** 2 + 1.0)
    out[b] = sigma * 2.0 * (1.0 - q[b]) ** 3
    return out


def kernel_dw_np(r: np.ndarray, h: float, kind: str) -> np.ndarray:
    """NumPy twin of :func:`kernel_dw`."""
    q = np.asarray(r, dtype=np.float64) / h
    out = np.zeros_like(q)
    if kind == "wendland_c2":
        m = q < 1.0
        t = 1.0 - q[m]
        out[m] = 21.0 / (2.0 * math.pi * h**4) * (-20.0 * q[m] * t**3)
        return out
    sigma = 8.0 / (math.pi * h**4)
    a = q <= 0.5
    b = (q > 0.5) & (q < 1.0)
    out[a] = sigma * (18.0 * q[a] ** 2 - 12.0 * q[a])
    out[b] = sigma * (-6.0 * (1.0 - q[b]) ** 2)
    return out


def wall_fraction_table(kind: str, nodes: int = WALL_TABLE_NODES, cells: int = 160) -> np.ndarray:
    """Tabulate the fluid-side kernel fraction next to up to three orthogonal walls, for h = 1.

    ``C(a, b, c) = integral of W(y) over {y_x < a, y_y < b, y_z < c}`` for a particle at the origin and walls at
    signed distances a, b, c (the solid is the union of the half-spaces beyond them). One wall at distance d
    is ``C(d, 1, 1)``, an edge ``C(d1, d2, 1)``, a corner ``C(d1, d2, d3)``. Returns shape
    ``(nodes, nodes, nodes, 4)`` over a, b, c in ``linspace(-1, 1, nodes)``: C and its three partial
    derivatives, integrated on ``cells^3`` cells and normalised so that C(1, 1, 1) = 1.
    """
    if cells % (nodes - 1):
        raise ValueError("cells must be a multiple of nodes - 1")
    edges = np.linspace(-1.0, 1.0, cells + 1)
    centres = 0.5 * (edges[1:] + edges[:-1])
    dv = (2.0 / cells) ** 3
    x, y, z = np.meshgrid(centres, centres, centres, indexing="ij")
    w = kernel_w_np(np.sqrt(x * x + y * y + z * z), 1.0, kind) * dv
    total = w.sum()
    cum = np.zeros((cells + 1,) * 3)
    cum[1:, 1:, 1:] = w.cumsum(0).cumsum(1).cumsum(2) / total
    stride = cells // (nodes - 1)
    table = np.zeros((nodes, nodes, nodes, 4))
    table[..., 0] = cum[::stride, ::stride, ::stride]
    # dC/da = integral of W(a, y, z) over y < b, z < c
    da = 2.0 / cells
    yc, zc = np.meshgrid(centres, centres, indexing="ij")
    for k, a in enumerate(np.linspace(-1.0, 1.0, nodes)):
        sl = kernel_w_np(np.sqrt(a * a + yc * yc + zc * zc), 1.0, kind) * da * da / total
        c2 = np.zeros((cells + 1, cells + 1))
        c2[1:, 1:] = sl.cumsum(0).cumsum(1)
        table[k, :, :, 1] = c2[::stride, ::stride]
    table[..., 2] = np.transpose(table[..., 1], (1, 0, 2))
    table[..., 3] = np.transpose(table[..., 1], (1, 2, 0))
    return table


def wall_moment_table(kind: str, nodes: int = WALL_TABLE_NODES, cells: int = 200) -> np.ndarray:
    """Second moments of the kernel gradient over the half-space beyond a wall at distance q (h = 1).

    ``M(q) = integral over {y . n < -q} of (y y^T / |y|) |W'(|y|)| dy = a_n n n^T + a_t (I - n n^T)`` is the
    part of the SPH gradient normalisation (the identity in the bulk) that the wall takes away. Returns
    shape ``(nodes, 2)``: a_n and a_t for q in ``linspace(-1, 1, nodes)``.
    """
    edges = np.linspace(-1.0, 1.0, cells + 1)
    c = 0.5 * (edges[1:] + edges[:-1])
    dv = (2.0 / cells) ** 3
    x, y, z = np.meshgrid(c, c, c, indexing="ij")
    r = np.sqrt(x * x + y * y + z * z)
    dw = np.abs(kernel_dw_np(r, 1.0, kind)) * dv / np.where(r > 0.0, r, 1.0)
    zz = (z * z * dw).sum(axis=(0, 1))  # per z slice
    xx = (x * x * dw).sum(axis=(0, 1))
    out = np.zeros((nodes, 2))
    for k, q in enumerate(np.linspace(-1.0, 1.0, nodes)):
        m = c < -q
        out[k] = zz[m].sum(), xx[m].sum()
    return out


def wall_offset(kind: str, table: np.ndarray | None = None, ratio: float = 2.0) -> float:
    """Shift (in units of h) added to wall distances so a lattice resting on a wall is at rest density.

    The first particle layer sits half a spacing (q = 0.5 / ratio, a quarter of h for the usual support
    h = 2 x spacing) from the wall; its discrete fluid sum plus the wall integral must give exactly the bulk
    lattice sum. ``ratio`` is h / spacing.
    """
    spacing, h = 1.0, float(ratio)
    n = int(math.ceil(h)) + 2
    g = np.arange(-n, n + 1) * spacing
    x, y, z = np.meshgrid(g, g, g, indexing="ij")
    r = np.sqrt(x * x + y * y + z * z)
    bulk = kernel_w_np(r, h, kind).sum()
    half = kernel_w_np(r[z >= 0], h, kind).sum() / bulk  # fluid fraction of the wall layer
    table = wall_fraction_table(kind) if table is None else table
    q = np.linspace(-1.0, 1.0, table.shape[0])
    frac = table[:, -1, -1, 0]  # C(q, 1, 1), increasing in q
    # wall fraction 1 - C(q0 + s) must equal 1 - half, q0 = the first layer
    target = half
    q0 = 0.5 * spacing / h
    lo, hi = -0.5, 0.5
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if np.interp(q0 + mid, q, frac) < target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def wall_stretch(kind: str, table: np.ndarray, offset: float, ratio: float = 2.0) -> float:
    """Stretch beta of the wall distance about the first layer, so the wall holds that layer in place.

    The wall density is ``rho0 (1 - C(q*))`` with ``q* = q0 + offset + beta (d/h - q0)`` and q0 = 1/4 the
    first layer. The pressure force is its exact gradient (energy conserving), and holding the layer needs
    a wall gradient twice the one-sided fluid gradient (which the mirrored fluid would give), so
    ``beta = 2 grad_fluid / C'(q0 + offset)``: about 2.4 for the cubic spline, a stiffer, shorter wall.
    ``ratio`` is h / spacing.
    """
    spacing, h = 1.0, float(ratio)
    n = int(math.ceil(h)) + 2
    g = np.arange(-n, n + 1) * spacing
    x, y, z = np.meshgrid(g, g, g, indexing="ij")
    r = np.sqrt(x * x + y * y + z * z)
    bulk = kernel_w_np(r, h, kind).sum()
    m = (z >= 0) & (r > 0)
    discrete = float((-z[m] / r[m] * kernel_dw_np(r[m], h, kind)).sum() / bulk) * h
    q = np.linspace(-1.0, 1.0, table.shape[0])
    continuum = float(np.interp(0.5 * spacing / h + offset, q, table[:, -1, -1, 1]))
    return 2.0 * discrete / continuum


def lattice_sums(spacing: float, h: float, kind: str) -> tuple[float, float]:
    """Sum of W and of |grad W|^2 over a full cubic lattice neighbourhood at ``spacing``.

    Used to calibrate the particle mass (so a lattice is exactly at rest density) and for the PCISPH
    stiffness factor (Solenthaler and Pajarola 2009).
    """
    n = int(math.ceil(h / spacing)) + 1
    g = np.arange(-n, n + 1) * spacing
    x, y, z = np.meshgrid(g, g, g, indexing="ij")
    r = np.sqrt(x**2 + y**2 + z**2).ravel()
    sum_w = float(kernel_w_np(r, h, kind).sum())
    dw = kernel_dw_np(r, h, kind)
    sum_grad2 = float((dw**2).sum())
    return sum_w, sum_grad2
