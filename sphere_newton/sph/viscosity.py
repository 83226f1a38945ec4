# SPDX-License-Identifier: Apache-2.0
"""Viscosity models.

- ``artificial``: Monaghan (1992). For approaching pairs (v_ij . x_ij < 0),
  ``Pi_ij = -alpha c0 mu_ij / rho_ij`` with ``mu_ij = l (v_ij . x_ij) / (|x_ij|^2 + 0.01 l^2)``, ``l`` the
  particle spacing, ``rho_ij`` the mean density; acceleration ``a_i = -sum_j m_j Pi_ij grad W_ij``.
  Its kinematic viscosity is about ``alpha c0 l / 8``; it damps the acoustic noise of WCSPH.
- ``xsph``: velocity smoothing (Monaghan 1989 as used in position-based fluids):
  ``v_i <- v_i + eps sum_j 2 m_j / (rho_i + rho_j) (v_j - v_i) W_ij`` after the velocity update.
- ``none``: inviscid.
"""

from __future__ import annotations

import warp as wp

from .smoothing import kernel_grad, kernel_w

VISC_ARTIFICIAL = wp.constant(0)
VISCOSITY_IDS = {"artificial": 0, "xsph": 1, "none": 2}


@wp.func
def artificial_viscosity(
    xij: wp.vec3, vij: wp.vec3, rho_i: float, rho_j: float, m_j: float, h: float, spacing: float,
    alpha: float, c0: float, kind: int
) -> wp.vec3:
    """Monaghan artificial-viscosity acceleration on particle i from j."""
    vr = wp.dot(vij, xij)
    if vr >= 0.0:
        return wp.vec3(0.0)
    mu = spacing * vr / (wp.dot(xij, xij) + 0.01 * spacing * spacing)
    pi_ij = -alpha * c0 * mu / (0.5 * (rho_i + rho_j))
    return -m_j * pi_ij * kernel_grad(xij, h, kind)


@wp.func
def xsph_term(r: float, vij: wp.vec3, rho_i: float, rho_j: float, m_j: float, h: float, kind: int) -> wp.vec3:
    """XSPH contribution of j to the velocity correction of i (multiply by epsilon)."""
    return -(2.0 * m_j / (rho_i + rho_j)) * vij * kernel_w(r, h, kind)
