"""Triangular lattice geometry (pure numpy): sizes, node coordinates, neighbours.

Row ``j = 0..nz-1`` lies at depth ``z_j = j·h·√3/2``; node ``i = 0..nx-1`` of row ``j`` at
``x = (i + (j mod 2)/2)·h`` (odd rows shifted right by h/2).  ``nx = round(width/h) + 1`` for
open sides and ``round(width/h)`` for periodic ones (period = width);
``nz = round(depth/(h·√3/2)) + 1``.  Every upstream point ``r - h n_k`` is a lattice node.

With rigid side walls the walls stand on the even rows' first and last nodes (x = 0 and
x = (nx-1)·h), and the last node of every odd row, h/2 past the right wall, is *inactive*
(no point of the box): odd rows then span h/2 .. width - h/2 and the lattice is
mirror-symmetric about width/2.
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


def coarse_shape(nz: int, nx: int, periodic: bool) -> tuple[int, int] | None:
    """Rows and columns of the lattice of spacing ``2h`` covering an ``nz`` x ``nx`` one, or
    None where it cannot coarsen (an odd periodic width, or too few nodes left)."""
    if periodic:
        if nx % 2:
            return None
        nx = nx // 2
    else:
        nx = nx // 2 + 1               # ceil((nx - 1)/2) + 1
    nz = nz // 2 + 1
    return None if nx < 4 or nz < 3 else (nz, nx)


def node_coordinates(nz: int, nx: int, spacing: float,
                     rows: slice = slice(None), cols: slice = slice(None)) -> tuple[np.ndarray, np.ndarray]:
    """Node coordinates ``x, z`` of shape ``(nz, nx)`` (or of the ``rows, cols`` block)."""
    j = np.arange(nz)[rows][:, None]
    i = np.arange(nx)[cols][None, :]
    x = (i + 0.5 * (j % 2)) * spacing
    z = np.broadcast_to(j * spacing * ROW_FACTOR, x.shape)
    return np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(z, dtype=float)


def inactive(j: np.ndarray, i: np.ndarray, nx: int, side_walls: bool) -> np.ndarray:
    """True at the inactive nodes ``(j, i)``: with side walls the last node of every odd row."""
    return side_walls & (np.asarray(j) % 2 == 1) & (np.asarray(i) == nx - 1)


def on_side_wall(j: np.ndarray, i: np.ndarray, nx: int, side_walls: bool) -> np.ndarray:
    """True at the nodes ``(j, i)`` standing on a side wall: even rows' first and last."""
    return side_walls & (np.asarray(j) % 2 == 0) & ((np.asarray(i) == 0) | (np.asarray(i) == nx - 1))


def row_weights(j: np.ndarray, i: np.ndarray, nx: int, side_walls: bool) -> np.ndarray:
    """Weight ``w`` of node ``(j, i)`` in a row sum ``h Σ_i w f`` over the domain's width.

    1, except with side walls: ½ on a wall node (the trapezoidal rule; the box is half of
    its 2·width-periodic mirror extension) and 0 at the inactive nodes.
    """
    return np.where(inactive(j, i, nx, side_walls), 0.0,
                    np.where(on_side_wall(j, i, nx, side_walls), 0.5, 1.0))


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


_TOL = 1e-9


def lattice_interpolate(field: np.ndarray, x: np.ndarray, z: np.ndarray, spacing: float,
                        periodic: bool, first_row: int = 0) -> np.ndarray:
    """Piecewise-linear interpolation of a lattice field on the lattice triangles.

    ``field`` holds rows ``first_row .. first_row + len(field) - 1`` of the lattice (all
    ``nx`` nodes of each), with any trailing axes (e.g. the six chains).  Between rows j and
    j+1 the strip is cut into the lattice's equilateral triangles and the value is the
    barycentric combination of the triangle's three nodes (exact at nodes and for affine
    fields).  Points outside the rows held give NaN; with ``periodic`` x is wrapped with
    period ``nx·h``.
    """
    nz, nx = field.shape[:2]
    x = np.asarray(x, dtype=float)
    r = np.asarray(z, dtype=float) / (spacing * ROW_FACTOR) - first_row
    inside = (r >= -_TOL) & (r <= nz - 1 + _TOL)
    j = np.clip(np.floor(r).astype(int), 0, nz - 2)
    t = np.clip(r - j, 0.0, 1.0)
    parity = (j + first_row) % 2
    # Shear so that node i of both rows j and j+1 sits at column i: row j+1 is shifted by
    # +h/2 (j even) or -h/2 (j odd) relative to row j.
    shift = 0.5 - parity
    column = x / spacing - 0.5 * parity - shift * t
    if periodic:
        i = np.floor(column).astype(int)
        a = column - i
        i0, i1 = i % nx, (i + 1) % nx
    else:
        inside &= (column >= -_TOL) & (column <= nx - 1 + _TOL)
        i0 = np.clip(np.floor(column).astype(int), 0, nx - 2)
        a = np.clip(column - i0, 0.0, 1.0)
        i1 = i0 + 1
    f00, f10 = field[j, i0], field[j, i1]
    f01, f11 = field[j + 1, i0], field[j + 1, i1]
    extra = (np.newaxis,) * (field.ndim - 2)
    a, t, inside, parity = (v[(...,) + extra] for v in (a, t, inside, parity))
    # j even: the cell's diagonal joins (i+1, j) and (i, j+1); j odd: (i, j) and (i+1, j+1).
    even = np.where(a + t <= 1.0,
                    f00 + a * (f10 - f00) + t * (f01 - f00),
                    f11 + (1.0 - a) * (f01 - f11) + (1.0 - t) * (f10 - f11))
    odd = np.where(a >= t,
                   f00 + a * (f10 - f00) + t * (f11 - f10),
                   f00 + t * (f01 - f00) + a * (f11 - f01))
    return np.where(inside, np.where(parity == 0, even, odd), np.nan)
