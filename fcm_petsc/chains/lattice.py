"""The distributed triangular lattice: the one serial/parallel seam of fcm-petsc.

A :class:`Lattice` owns a 2-D DMDA (x fastest, dof 6, box stencil of width 1) holding the
rows of the triangular lattice of :mod:`fcm_petsc.chains.geometry`, and precomputes, once, every
index array the residual, the Jacobian, the multigrid transfers and the output need:
owned nodes, their upstream nodes along each chain direction (as local ghosted indices),
which rows are boundary rows, and the local-to-global maps.  The discretisation, its
multigrid and its checks ask the lattice, never MPI, which nodes a rank holds; the solve
driver asks it (:attr:`Lattice.parallel`) whether there is more than one rank, for PETSc's
parallel defaults.  Only the run's entry point (the memory check, the provenance), the HDF5
writer and PETSc's matrix constructors ask MPI themselves.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from petsc4py import PETSc

from ..physics.model import NDIR
from . import geometry


@dataclass(frozen=True)
class Block:
    """This rank's owned block: rows ``ys:ye`` and columns ``xs:xe`` (global indices)."""
    xs: int
    xe: int
    ys: int
    ye: int

    @property
    def shape(self) -> tuple[int, int]:
        return self.ye - self.ys, self.xe - self.xs


class Lattice:
    """A triangular lattice of ``nz`` rows by ``nx`` nodes with spacing ``h``, distributed.

    ``ownership`` optionally fixes the DMDA ownership ranges ``(lx, ly)`` (used to keep a
    multigrid hierarchy aligned across levels).  ``side_walls`` puts rigid walls at x = 0
    and x = (nx-1)·h, with the inactive nodes of :func:`geometry.inactive`;
    ``bottom_wall`` a rigid bottom on the last row (the scheme reflects chains there, see
    :mod:`fcm_petsc.chains.assembly`).
    """

    def __init__(self, nz: int, nx: int, spacing: float, periodic: bool,
                 comm: PETSc.Comm, ownership: tuple[list[int], list[int]] | None = None,
                 *, side_walls: bool = False, bottom_wall: bool = False):
        if periodic and side_walls:
            raise ValueError("a lattice has periodic sides or side walls, not both")
        self.nz, self.nx, self.h, self.periodic = nz, nx, float(spacing), periodic
        self.side_walls, self.bottom_wall = side_walls, bottom_wall
        btype = PETSc.DM.BoundaryType
        da = PETSc.DMDA().create(
            dim=2, dof=NDIR, sizes=(nx, nz),
            boundary_type=(btype.PERIODIC if periodic else btype.NONE, btype.NONE),
            stencil_type=PETSc.DMDA.StencilType.BOX, stencil_width=1,
            ownership_ranges=ownership, comm=comm, setup=False)
        da.setUp()
        for k in range(NDIR):
            da.setFieldName(k, f"P{k}")
        self.da = da
        (xs, xe), (ys, ye) = da.getRanges()
        (gxs, gxe), (gys, gye) = da.getGhostRanges()
        self.block = Block(xs, xe, ys, ye)
        self.ghost = Block(gxs, gxe, gys, gye)
        #: ghosted-local node -> global (PETSc-ordered) node; dof k of node n is 6 n + k
        self.global_nodes = da.getLGMap().getIndices()[::NDIR] // NDIR
        probe = da.createGlobalVec()
        self.dof_range = probe.getOwnershipRange()
        probe.destroy()

        # node indices in PETSc's integer type (int32 unless PETSc has 64-bit indices)
        J, I = np.meshgrid(np.arange(ys, ye, dtype=PETSc.IntType),
                           np.arange(xs, xe, dtype=PETSc.IntType), indexing="ij")
        self.rows, self.cols = J.ravel(), I.ravel()
        self.owned = self.local_index(self.rows, self.cols)
        parity = self.rows % 2
        #: owned nodes outside the box (rows hold them fixed) and each node's row-sum weight
        self.inactive = geometry.inactive(self.rows, self.cols, nx, side_walls)
        self.row_weights = geometry.row_weights(self.rows, self.cols, nx, side_walls)
        self.on_side_wall = geometry.on_side_wall(self.rows, self.cols, nx, side_walls)
        self.upstream = np.empty((NDIR, self.owned.size), dtype=PETSc.IntType)
        #: chain k at an active node has its upstream node inside (interior), or enters
        #: through a side (the top and the bottom take precedence at the corners)
        self.interior = np.empty((NDIR, self.owned.size), dtype=bool)
        self.enters_side = np.empty((NDIR, self.owned.size), dtype=bool)
        for k in range(NDIR):
            dj, di = geometry.upstream_offsets(k, parity)
            uj, ui = self.rows + dj, self.cols + di
            in_rows = (uj >= 0) & (uj < nz)
            in_cols = np.ones_like(in_rows) if periodic else (ui >= 0) & (ui < nx)
            in_cols &= ~geometry.inactive(uj, ui, nx, side_walls)
            self.interior[k] = in_rows & in_cols & ~self.inactive
            self.enters_side[k] = in_rows & ~in_cols & ~self.inactive
            self.upstream[k] = np.where(self.interior[k], self.local_index(uj, ui),
                                        self.owned)
        self.surface = self.rows == 0

    @classmethod
    def for_domain(cls, domain, comm: PETSc.Comm) -> "Lattice":
        """The lattice of a scene's ``[domain]`` (a :class:`~fcm_petsc.scene.Domain`): its
        size, spacing, periodic sides, side walls and bottom wall.  Every run of a scene
        builds its lattice here."""
        nz, nx = domain.shape
        return cls(nz, nx, domain.spacing, domain.periodic, comm,
                   side_walls=domain.side_walls, bottom_wall=domain.bottom_wall)

    # -- indices -------------------------------------------------------------------------
    def local_index(self, j: np.ndarray, i: np.ndarray) -> np.ndarray:
        """Flat ghosted-local node index of global node ``(j, i)`` (must lie in the ghost region)."""
        g = self.ghost
        return (np.asarray(j) - g.ys) * (g.xe - g.xs) + (np.asarray(i) - g.xs)

    def global_dof(self, local_node: np.ndarray, k: np.ndarray | int) -> np.ndarray:
        """Global (PETSc-ordered) index of dof ``k`` at ghosted-local node ``local_node``."""
        return NDIR * self.global_nodes[np.asarray(local_node)] + k

    @property
    def parallel(self) -> bool:
        """True on more than one rank."""
        return self.da.getComm().getSize() > 1

    @property
    def n_owned(self) -> int:
        return self.owned.size

    @property
    def unknowns(self) -> int:
        return NDIR * self.nx * self.nz

    def ownership_ranges(self) -> tuple[list[int], list[int]]:
        """Number of nodes each rank owns along x and along z."""
        lx, ly = self.da.getOwnershipRanges()
        return list(lx), list(ly)

    # -- arrays --------------------------------------------------------------------------
    def owned_coordinates(self) -> tuple[np.ndarray, np.ndarray]:
        """``x, z`` of the owned nodes, each of shape ``block.shape``."""
        b = self.block
        return geometry.node_coordinates(self.nz, self.nx, self.h,
                                         slice(b.ys, b.ye), slice(b.xs, b.xe))

    def ghosted_array(self, local_vec: PETSc.Vec) -> np.ndarray:
        """View of a local (ghosted) vector as ``(n_ghosted_nodes, 6)``."""
        return local_vec.getArray(readonly=True).reshape(-1, NDIR)

    def owned_array(self, global_vec: PETSc.Vec, readonly: bool = True) -> np.ndarray:
        """View of a global vector's owned part as ``(ny_owned, nx_owned, 6)``."""
        return global_vec.getArray(readonly=readonly).reshape(self.block.shape + (NDIR,))

    def to_local(self, global_vec: PETSc.Vec, local_vec: PETSc.Vec) -> np.ndarray:
        """Scatter ``global_vec`` into ``local_vec`` (ghosts filled) and return its node view."""
        self.da.globalToLocal(global_vec, local_vec, addv=PETSc.InsertMode.INSERT_VALUES)
        return self.ghosted_array(local_vec)

    def destroy(self) -> None:
        self.da.destroy()
