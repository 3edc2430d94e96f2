"""Triangular lattice geometry (pure numpy): sizes, node coordinates, neighbours.

Row ``j = 0..nz-1`` lies at depth ``z_j = j·h·√3/2``; node ``i = 0..nx-1`` of row ``j`` at
``x = (i + (j mod 2)/2)·h`` (odd rows shifted right by h/2).  ``nx = round(width/h) + 1`` for
open sides and ``round(width/h)`` for periodic ones (period = width);
``nz = round(depth/(h·√3/2)) + 1``.  Every upstream point ``r - h n_k`` is a lattice node.
"""
from __future__ import annotations

import math

import numpy as np

ROW_FACTOR = math.sqrt(3.0) / 2.0


def lattice_shape(width: float, depth: float, spacing: float, periodic: bool) -> tuple[int, int]:
    """``(nz, nx)`` of the lattice covering the domain."""
    nx = int(round(width / spacing)) + (0 if periodic else 1)
    nz = int(round(depth / (spacing * ROW_FACTOR))) + 1
    return nz, nx


def node_coordinates(nz: int, nx: int, spacing: float,
                     rows: slice = slice(None), cols: slice = slice(None)) -> tuple[np.ndarray, np.ndarray]:
    """Node coordinates ``x, z`` of shape ``(nz, nx)`` (or of the ``rows, cols`` block)."""
    j = np.arange(nz)[rows][:, None]
    i = np.arange(nx)[cols][None, :]
    x = (i + 0.5 * (j % 2)) * spacing
    z = np.broadcast_to(j * spacing * ROW_FACTOR, x.shape)
    return np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(z, dtype=float)


def upstream_offsets(k: int, row_parity: np.ndarray) -> tuple[int, np.ndarray]:
    """Offsets ``(dj, di)`` of the upstream node ``r - h n_k`` from node ``r``.

    ``row_parity`` is ``j mod 2`` of the node's row (array); ``di`` has its shape.
    """
    p = np.asarray(row_parity)
    if k == 0:
        return 0, np.full_like(p, -1)
    if k == 3:
        return 0, np.full_like(p, 1)
    # oblique chains: 1, 2 travel up (their upstream is one row down), 4, 5 travel down
    dj = 1 if k in (1, 2) else -1
    di = p - 1 if k in (1, 5) else p
    return dj, di
