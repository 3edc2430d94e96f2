"""The large-scale equations on the Cartesian grid: Q1 finite elements, whole-array numpy.

The unknown is the chain current ``J`` (two components a node).  The equations are force
balance, ``∂_a σ_ab = 0``, with the constitutive relation ``σ_ab = K_abc J_c + L_abcd ∂_c J_d``
(:mod:`.expansion`; σ the stress less the background's).  Tested with the bilinear functions
``v`` of the grid's cells, force balance is ``∫ σ(J):∇v = ∮ σ_ab n_a v_b``, and the boundary
terms carry the boundary conditions (:class:`Boundaries`):

* surface ``z = 0``: the traction ``σ_z· = t`` of the loads (``t = Σ F (cos α, sin α) g``), the
  term ``−∫ t·v``, each node's share ``w h t(x)`` (``w`` the trapezoidal weight), so that the
  discrete force is the loads' exactly;
* open bottom: ``σ_z· = Z J`` (:func:`~.boundaries.bottom_robin`), the term ``∫ (Z J)·v``;
* open sides: ``σ_x· = R J`` (the Milne relations of :func:`~.boundaries.side_condition`),
  ``−∫ (R_left J)·v`` at ``x = 0`` and ``+∫ (R_right J)·v`` at ``x = W``;
* walls: the normal current vanishes (its rows are ``J_n = 0``, its columns removed) and the
  tangential traction too (no term); periodic sides: none.

Every row is written with the opposite sign, ``A J = b`` with ``A(J, v) = −∫ σ:∇v + ...`` and
``b = ∫_top t·v``: about the isotropic state ``−L`` is a positive elastic tensor and ``A`` is
symmetric positive definite.  Cells are integrated exactly (2 × 2 Gauss points), the Robin
terms with the edges' exact mass matrices.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from petsc4py import PETSc

from ..physics.loads import load_profile
from ..solve.matrices import matrix_on_arrays, value_writer
from .cells import CORNERS, OFFSETS, Quadrature
from .grid import NCOMP, CartesianGrid

#: Columns of a row: the nine neighbours' two components.
WIDTH = len(OFFSETS) * NCOMP


@dataclass(frozen=True)
class Boundaries:
    """The large-scale boundary conditions as matrices (2 × 2, acting on J = (J_x, J_z)):
    ``bottom`` Z of ``σ_z· = Z J`` (None: a bottom wall), ``left``, ``right`` R of ``σ_x· =
    R J`` (None: a wall or periodic sides)."""
    bottom: np.ndarray | None
    left: np.ndarray | None
    right: np.ndarray | None


def element_matrix(K: np.ndarray, L: np.ndarray, h: float) -> np.ndarray:
    """``E[l, b, m, c]``: the coefficient of ``J_c`` at corner ``m`` in ``∫_cell σ_ab ∂_a φ_l``
    (the cell of side ``h``, :data:`~.cells.CORNERS` order), for constant ``K``, ``L``."""
    q = Quadrature(h)
    G1 = q.weight * np.einsum("alq,mq->alm", q.grad, q.phi)        # ∫ ∂_a φ_l φ_m
    G2 = q.weight * np.einsum("alq,cmq->aclm", q.grad, q.grad)     # ∫ ∂_a φ_l ∂_c φ_m
    return (np.einsum("abc,alm->lbmc", K, G1) + np.einsum("abed,aelm->lbmd", L, G2))


#: ∫ φ_l φ_m over an edge of length h, per unit h: the 1-D mass matrix.
EDGE_MASS = np.array([[1.0 / 3.0, 1.0 / 6.0], [1.0 / 6.0, 1.0 / 3.0]])


class LargeScaleDiscretisation:
    """The equations of the module docstring for constant ``K``, ``L`` on ``grid``, with
    ``boundaries`` and the surface ``traction`` (per top node: (t_x, t_z), the whole row)."""

    def __init__(self, grid: CartesianGrid, K: np.ndarray, L: np.ndarray,
                 boundaries: Boundaries, traction: np.ndarray):
        self.grid, self.K, self.L, self.boundaries = grid, K, L, boundaries
        g, h = grid, grid.h
        E = element_matrix(K, L, h)
        # the stencil S[node, b, offset, c] of -∫ σ:∇v over the cells around each owned node
        S = np.zeros((g.owned.size, NCOMP, len(OFFSETS), NCOMP))
        j, i = g.rows, g.cols
        for l, (ai, aj) in enumerate(CORNERS):        # the cell in which the node is corner l
            cell = (j - aj >= 0) & (j - aj <= g.nz - 2)
            if not g.periodic:
                cell &= (i - ai >= 0) & (i - ai <= g.nx - 2)
            for m, (bi, bj) in enumerate(CORNERS):
                S[cell, :, OFFSETS.index((bi - ai, bj - aj)), :] -= E[l, :, m, :]
        self.add_edges(S)
        self.load_factor = 1.0
        #: the right-hand side at the owned nodes, (n_owned, 2)
        self.load = np.zeros((g.owned.size, NCOMP))
        top = j == 0
        w = np.where(g.periodic | ((i[top] > 0) & (i[top] < g.nx - 1)), 1.0, 0.5)
        self.load[top] = (w * h)[:, None] * traction[i[top]]
        self._dirichlet = self._wall_rows()
        self.load[self._dirichlet] = 0.0
        #: the diagonal of a wall row (the scale of the cells' own diagonal)
        self._wall_diagonal = float(np.max(np.abs(E[0, :, 0, :])))
        self._neighbours = self._neighbour_indices()
        #: the matrix rows (n_owned, 2, 9, 2): the stencil with the walls' rows and columns
        self.matrix_values = self.eliminate_walls(S)
        #: the Robin terms alone, for the nonlinear equations' residual
        self._edges_only = np.zeros_like(S)
        self.add_edges(self._edges_only)

    def add_edges(self, S: np.ndarray) -> None:
        """Add the Robin terms of the open bottom and open sides (module docstring) to ``S``."""
        g, b = self.grid, self.boundaries
        j, i = g.rows, g.cols
        edges = []
        if b.bottom is not None:       # +∫ (Z J)·v along z = depth, neighbours along x
            edges.append((j == g.nz - 1, b.bottom, (1, 0), i, g.nx, g.periodic))
        if b.left is not None:         # -∫ (R_left J)·v along x = 0, neighbours along z
            edges.append((i == 0, -b.left, (0, 1), j, g.nz, False))
        if b.right is not None:        # +∫ (R_right J)·v along x = W
            edges.append((i == g.nx - 1, b.right, (0, 1), j, g.nz, False))
        for on, R, (di, dj), along, n, wraps in edges:
            for step in (-1, 1):       # the edge before and after the node along the boundary
                exists = on & (wraps | ((along + step >= 0) & (along + step <= n - 1)))
                S[exists, :, OFFSETS.index((0, 0)), :] += g.h * EDGE_MASS[0, 0] * R
                S[exists, :, OFFSETS.index((step * di, step * dj)), :] += (
                    g.h * EDGE_MASS[0, 1] * R)

    def _wall_rows(self) -> np.ndarray:
        """``(n_owned, 2)`` mask of the rows ``J_n = 0`` of the walls."""
        g = self.grid
        mask = np.zeros((g.owned.size, NCOMP), dtype=bool)
        if g.sides.side_walls:
            mask[:, 0] = (g.cols == 0) | (g.cols == g.nx - 1)
        if g.sides.bottom_wall:
            mask[:, 1] |= g.rows == g.nz - 1
        return mask

    def _neighbour_indices(self) -> np.ndarray:
        """``(n_owned, 9)`` ghosted-local node of each neighbour offset, -1 where it is off
        the grid."""
        g = self.grid
        out = np.full((g.owned.size, len(OFFSETS)), -1, dtype=PETSc.IntType)
        for o, (di, dj) in enumerate(OFFSETS):
            jj, ii = g.rows + dj, g.cols + di
            inside = (jj >= 0) & (jj <= g.nz - 1)
            if not g.periodic:
                inside &= (ii >= 0) & (ii <= g.nx - 1)
            out[inside, o] = g.local_index(jj[inside], ii[inside])
        return out

    # -- residual and Jacobian -----------------------------------------------------------
    def eliminate_walls(self, S: np.ndarray) -> np.ndarray:
        """The stencil ``S`` (modified in place) with the walls' unknowns ``J_n = 0``
        eliminated: their columns removed, their rows a unit diagonal (A stays symmetric where
        it is)."""
        wall = self._wall_mask_ghosted()
        nbr = self._neighbours
        for o in range(len(OFFSETS)):
            here = nbr[:, o] >= 0
            columns = np.zeros((nbr.shape[0], NCOMP), dtype=bool)
            columns[here] = wall[nbr[here, o]]
            S[:, :, o, :] = np.where(columns[:, None, :], 0.0, S[:, :, o, :])
        rows, comps = np.nonzero(self._dirichlet)
        S[rows, comps] = 0.0
        S[rows, comps, OFFSETS.index((0, 0)), comps] = self._wall_diagonal
        return S

    def _wall_mask_ghosted(self) -> np.ndarray:
        """``(n_ghosted, 2)`` mask of the walls' unknowns at every ghosted-local node."""
        g = self.grid
        gb = g.ghost
        J, I = np.meshgrid(np.arange(gb.ys, gb.ye), np.arange(gb.xs, gb.xe), indexing="ij")
        J, I = J.ravel(), I.ravel()
        mask = np.zeros((J.size, NCOMP), dtype=bool)
        if g.sides.side_walls:
            mask[:, 0] = (I == 0) | (I == g.nx - 1)
        if g.sides.bottom_wall:
            mask[:, 1] = J == g.nz - 1
        return mask

    def residual(self, U: np.ndarray) -> np.ndarray:
        """``F = A J - b`` at the owned nodes ``(n_owned, 2)`` from the ghosted ``U`` (n, 2)."""
        return self._apply(self.matrix_values, U) - self.load_factor * self.load

    def _apply(self, S: np.ndarray, U: np.ndarray) -> np.ndarray:
        """Rows ``S`` applied to the ghosted ``U``: one gather of the nine neighbours (off the
        grid: a zero row) and one contraction."""
        padded = np.concatenate([U, np.zeros((1, NCOMP))])
        around = padded[self._neighbours]                  # (n, 9, 2); -1 is the zero row
        return np.einsum("nboc,noc->nb", S, around, optimize=True)

    def boundary_residual(self, U: np.ndarray) -> np.ndarray:
        """The Robin terms of the open bottom and sides at the ghosted ``U`` (n_owned, 2)."""
        return self._apply(self._edges_only, U)

    def wall_rows(self, F: np.ndarray, U: np.ndarray) -> np.ndarray:
        """``F`` with the walls' rows ``J_n = 0`` (scaled as in the matrix) put in."""
        rows, comps = np.nonzero(self._dirichlet)
        F[rows, comps] = self._wall_diagonal * U[self.grid.owned[rows], comps]
        return F

    def _pattern(self):
        """The one block ``(rows, cols)`` of the matrix: every owned dof, its 18 columns
        (global dofs, -1 off the grid)."""
        g = self.grid
        nodes = np.where(self._neighbours >= 0,
                         g.global_nodes[np.maximum(self._neighbours, 0)], -1)
        cols = np.empty((g.owned.size, NCOMP, len(OFFSETS), NCOMP), dtype=PETSc.IntType)
        for c in range(NCOMP):
            cols[:, :, :, c] = np.where(nodes >= 0, NCOMP * nodes + c, -1)[:, None, :]
        rows = np.arange(*g.dof_range, dtype=PETSc.IntType)
        yield rows, cols.reshape(rows.size, WIDTH)

    def create_matrix(self) -> PETSc.Mat:
        """The operator ``A`` on its pattern (with the rigid motions as its near null space,
        for algebraic multigrid)."""
        g = self.grid
        return matrix_on_arrays(self._pattern, WIDTH, g.dof_range, g.dof_range, g.da.getComm(),
                                block_size=NCOMP)

    def assemble_jacobian(self, U: np.ndarray, A: PETSc.Mat) -> None:
        """Write the (constant) operator into ``A``."""
        value_writer(A)(0, self.matrix_values.reshape(-1, WIDTH))
        A.assemble()


def surface_traction(grid: CartesianGrid, loads) -> np.ndarray:
    """``(nx, 2)``: the traction ``(t_x, t_z)`` of ``loads`` at every surface node, each load's
    Gaussian sampled and scaled so that ``h Σ w g = 1`` (``w`` the trapezoidal weights)."""
    x = np.arange(grid.nx) * grid.h
    period = grid.nx * grid.h if grid.periodic else None
    w = np.ones(grid.nx) if grid.periodic else np.r_[0.5, np.ones(grid.nx - 2), 0.5]
    t = np.zeros((grid.nx, NCOMP))
    for ld in loads:
        g = load_profile(x, grid.h, ld.x, ld.width, period, w)
        a = math.radians(ld.angle)
        t += ld.force * np.outer(g, [math.cos(a), math.sin(a)])
    return t
