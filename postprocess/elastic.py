"""Flamant's solution: a point force on an isotropic elastic half-plane (the paper's comparison).

Compression positive, x to the right, z = depth (down), lengths in λ.  A force F per unit length at
``(x0, 0)`` along ``f = (cos α, sin α)`` gives a purely radial stress
``σ_rr = (2F/π) cos(θ − θ_F)/r`` (zero where the cosine is negative and above the surface).  Hence
``σ_zz = 2F z³/(π (x² + z²)²)`` for a normal force (width at half maximum ``FLAMANT_WIDTH_FACTOR·z``)
and ``2F cos⁴φ/(π d)`` on a plane normal to the force at distance d (φ the angle from the force line).
"""
from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from .output_file import Load

#: Width at half maximum of ``cos⁴φ`` profiles over the depth / distance: ``2·sqrt(sqrt(2) − 1)``.
FLAMANT_WIDTH_FACTOR = 2.0 * math.sqrt(math.sqrt(2.0) - 1.0)


def flamant_stress(x: np.ndarray, z: np.ndarray, x0: float, force: float,
                   angle: float) -> dict[str, np.ndarray]:
    """Stress ``{"xx", "xz", "zz"}`` at points ``(x, z)`` of a point force at ``(x0, 0)``.

    ``angle`` is α in degrees from the surface.  NaN at the load point itself.
    """
    dx = np.asarray(x, dtype=float) - x0
    z = np.asarray(z, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.hypot(dx, z)
        ex, ez = dx / r, z / r
        a = math.radians(angle)
        cosine = ex * math.cos(a) + ez * math.sin(a)
        radial = np.where((cosine > 0) & (z >= 0), 2.0 * force * cosine / (math.pi * r), 0.0)
    radial = np.where(r > 0, radial, np.nan)
    return {"xx": radial * ex * ex, "xz": radial * ex * ez, "zz": radial * ez * ez}


def elastic_normal_stress(x: np.ndarray, z: np.ndarray, normal: tuple[float, float],
                          loads: Iterable[Load]) -> np.ndarray:
    """``n·σ·n`` of the Flamant stresses of ``loads`` (superposed) at points ``(x, z)``."""
    nx, nz = normal
    total = np.zeros(np.broadcast(np.asarray(x), np.asarray(z)).shape)
    for load in loads:
        s = flamant_stress(x, z, load.x, load.force, load.angle)
        total = total + nx * nx * s["xx"] + 2.0 * nx * nz * s["xz"] + nz * nz * s["zz"]
    return total
