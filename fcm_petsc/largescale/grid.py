"""The Cartesian grid of the large-scale equations: a DMDA with the two components of the chain
current J at each node (the serial/parallel seam of the large-scale method, as
:class:`~fcm_petsc.chains.lattice.Lattice` is the chains').

Node ``(j, i)`` sits at ``x = i h``, ``z = j h`` (z the depth): ``nx = round(width/h) + 1`` for
open sides and walls, ``round(width/h)`` for periodic ones (period = width), ``nz =
round(depth/h) + 1``.  The grid's cells are the Q1 elements of :mod:`.assembly`; a rank's
elements are those whose lower-left node lies in its ghosted block (each owned node's four
cells are there).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from petsc4py import PETSc

from ..chains.lattice import Block
from .geometry import grid_shape

#: Components of the unknown at a node: J_x, J_z.
NCOMP = 2


@dataclass(frozen=True)
class Sides:
    """Which boundary conditions the grid's edges carry: the sides ``periodic``, rigid walls
    (``side_walls``) or open; the bottom a wall (``bottom_wall``) or open."""
    periodic: bool = False
    side_walls: bool = False
    bottom_wall: bool = False


class CartesianGrid:
    """An ``nz`` x ``nx`` grid of spacing ``h`` (λ), distributed over ``comm``."""

    def __init__(self, nz: int, nx: int, spacing: float, sides: Sides, comm: PETSc.Comm):
        if sides.periodic and sides.side_walls:
            raise ValueError("a grid has periodic sides or side walls, not both")
        self.nz, self.nx, self.h, self.sides = nz, nx, float(spacing), sides
        btype = PETSc.DM.BoundaryType
        da = PETSc.DMDA().create(
            dim=2, dof=NCOMP, sizes=(nx, nz),
            boundary_type=(btype.PERIODIC if sides.periodic else btype.NONE, btype.NONE),
            stencil_type=PETSc.DMDA.StencilType.BOX, stencil_width=1, comm=comm, setup=False)
        da.setUp()
        da.setFieldName(0, "Jx")
        da.setFieldName(1, "Jz")
        self.da = da
        (xs, xe), (ys, ye) = da.getRanges()
        (gxs, gxe), (gys, gye) = da.getGhostRanges()
        self.block, self.ghost = Block(xs, xe, ys, ye), Block(gxs, gxe, gys, gye)
        #: ghosted-local node -> global (PETSc-ordered) node
        self.global_nodes = da.getLGMap().getIndices()[::NCOMP] // NCOMP
        probe = da.createGlobalVec()
        self.dof_range = probe.getOwnershipRange()
        probe.destroy()
        J, I = np.meshgrid(np.arange(ys, ye, dtype=PETSc.IntType),
                           np.arange(xs, xe, dtype=PETSc.IntType), indexing="ij")
        self.rows, self.cols = J.ravel(), I.ravel()
        self.owned = self.local_index(self.rows, self.cols)

    @classmethod
    def for_domain(cls, domain, comm: PETSc.Comm) -> "CartesianGrid":
        """The grid of a scene's ``[domain]``: its size, spacing and sides."""
        nz, nx = grid_shape(domain.width, domain.depth, domain.spacing, domain.periodic)
        return cls(nz, nx, domain.spacing, Sides(domain.periodic, domain.side_walls,
                                                 domain.bottom_wall), comm)

    # -- indices -------------------------------------------------------------------------
    def local_index(self, j: np.ndarray, i: np.ndarray) -> np.ndarray:
        """Flat ghosted-local index of node ``(j, i)`` (global indices; in the ghost region)."""
        g = self.ghost
        return (np.asarray(j) - g.ys) * (g.xe - g.xs) + (np.asarray(i) - g.xs)

    @property
    def periodic(self) -> bool:
        return self.sides.periodic

    @property
    def parallel(self) -> bool:
        """True on more than one rank."""
        return self.da.getComm().getSize() > 1

    @property
    def unknowns(self) -> int:
        return NCOMP * self.nx * self.nz

    @property
    def inactive(self) -> np.ndarray:
        """No node of a Cartesian grid lies outside the box (for the output writer)."""
        return np.zeros(self.owned.size, dtype=bool)

    # -- arrays --------------------------------------------------------------------------
    def owned_coordinates(self) -> tuple[np.ndarray, np.ndarray]:
        """``x, z`` of the owned nodes, each of shape ``block.shape``."""
        x = self.cols.reshape(self.block.shape) * self.h
        z = self.rows.reshape(self.block.shape) * self.h
        return x.astype(float), z.astype(float)

    def owned_array(self, global_vec: PETSc.Vec, readonly: bool = True) -> np.ndarray:
        """View of a global vector's owned part as ``(ny_owned, nx_owned, 2)``."""
        return global_vec.getArray(readonly=readonly).reshape(self.block.shape + (NCOMP,))

    def to_local(self, global_vec: PETSc.Vec, local_vec: PETSc.Vec) -> np.ndarray:
        """Scatter ``global_vec`` into ``local_vec`` (ghosts filled); ``(n_ghosted_nodes, 2)``."""
        self.da.globalToLocal(global_vec, local_vec, addv=PETSc.InsertMode.INSERT_VALUES)
        return local_vec.getArray(readonly=True).reshape(-1, NCOMP)

    def destroy(self) -> None:
        self.da.destroy()
