"""The Q1 cells of the Cartesian grid: quadrature, shape functions, and the gathers between
the cells a rank integrates and its owned nodes.

A rank integrates every cell one of its owned nodes is a corner of; those cells' lower-left
nodes lie in its ghosted block (the DMDA's ghost width is one), and their corners are
ghosted-local nodes.  Corners are numbered as :data:`CORNERS` (``(di, dj)`` from the
lower-left node), the nine neighbours of a node as :data:`OFFSETS`.
"""
from __future__ import annotations

import math

import numpy as np

from .grid import NCOMP, CartesianGrid

#: The four nodes of a cell, (di, dj) from its lower-left node, in the element matrices' order.
CORNERS = ((0, 0), (1, 0), (0, 1), (1, 1))
#: The nine neighbour offsets (di, dj) of a node, in the order of a row's columns.
OFFSETS = tuple((di, dj) for dj in (-1, 0, 1) for di in (-1, 0, 1))


class Quadrature:
    """The 2 x 2 Gauss points of a cell of side ``h`` (exact for the products of bilinear
    functions the element integrals need): ``phi[l, q]`` and ``grad[a, l, q]`` (∂_a φ_l,
    a = x, z) at point ``q``, each point's ``weight``."""

    def __init__(self, h: float):
        g = 0.5 - 0.5 / math.sqrt(3.0)
        points = np.array([g, 1.0 - g])
        xi, zeta = (a.ravel() for a in np.meshgrid(points, points, indexing="ij"))
        corner = np.array(CORNERS, dtype=float)
        fx = np.where(corner[:, 0, None] == 1, xi, 1 - xi)
        fz = np.where(corner[:, 1, None] == 1, zeta, 1 - zeta)
        dfx = np.where(corner[:, 0, None] == 1, 1.0, -1.0) / h
        dfz = np.where(corner[:, 1, None] == 1, 1.0, -1.0) / h
        self.phi = fx * fz                                   # (4 corners, 4 points)
        self.grad = np.stack([dfx * fz, fx * dfz])           # (2, 4 corners, 4 points)
        self.weight = 0.25 * h * h


class GridCells:
    """The cells ``grid``'s rank integrates: ``corners`` (n_cells, 4), ghosted-local nodes,
    and for each owned node and corner position ``l`` the cell it is corner ``l`` of,
    ``cell_of`` (n_owned, 4; -1 where that cell is off the grid)."""

    def __init__(self, grid: CartesianGrid):
        g, gb = grid, grid.ghost
        width = gb.xe - gb.xs
        J, I = np.meshgrid(np.arange(gb.ys, gb.ye - 1), np.arange(gb.xs, gb.xe - 1),
                           indexing="ij")
        J, I = J.ravel(), I.ravel()
        physical = (J >= 0) & (J <= g.nz - 2)
        if not g.periodic:
            physical &= (I >= 0) & (I <= g.nx - 2)
        number = np.full(J.size, -1, dtype=np.int64)
        number[physical] = np.arange(int(physical.sum()))
        ll = g.local_index(J[physical], I[physical])
        self.corners = np.stack([ll + di + dj * width for di, dj in CORNERS], axis=1)
        self.cell_of = np.full((g.owned.size, len(CORNERS)), -1, dtype=np.int64)
        for l, (ai, aj) in enumerate(CORNERS):
            jj, ii = g.rows - aj, g.cols - ai
            inside = (jj >= gb.ys) & (jj < gb.ye - 1) & (ii >= gb.xs) & (ii < gb.xe - 1)
            where = (jj[inside] - gb.ys) * (width - 1) + (ii[inside] - gb.xs)
            self.cell_of[inside, l] = number[where]

    def stencil(self, E: np.ndarray) -> np.ndarray:
        """``-Σ`` of the cells' element matrices ``E[cell, l, b, m, c]`` into the owned nodes'
        rows ``S[node, b, offset, c]``."""
        S = np.zeros((self.cell_of.shape[0], NCOMP, len(OFFSETS), NCOMP))
        for l, (ai, aj) in enumerate(CORNERS):
            cells = self.cell_of[:, l]
            here = cells >= 0
            for m, (bi, bj) in enumerate(CORNERS):
                S[here, :, OFFSETS.index((bi - ai, bj - aj)), :] -= E[cells[here], l, :, m, :]
        return S

    def gather(self, r: np.ndarray) -> np.ndarray:
        """The owned nodes' sums ``Σ_cells r[cell, l, :]`` of per-corner cell values."""
        out = np.zeros((self.cell_of.shape[0],) + r.shape[2:])
        for l in range(len(CORNERS)):
            cells = self.cell_of[:, l]
            here = cells >= 0
            out[here] += r[cells[here], l]
        return out
