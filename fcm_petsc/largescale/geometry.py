"""The size of the large-scale equations' Cartesian grid (no PETSc): node ``(j, i)`` at
``x = i h``, ``z = j h``."""
from __future__ import annotations


def grid_shape(width: float, depth: float, spacing: float, periodic: bool) -> tuple[int, int]:
    """``(nz, nx)`` of the grid covering the domain: ``nx = round(width/h) + 1`` for open sides
    and walls, ``round(width/h)`` for periodic ones (period = width), ``nz = round(depth/h) + 1``."""
    nx = int(round(width / spacing)) + (0 if periodic else 1)
    nz = int(round(depth / spacing)) + 1
    return nz, nx
