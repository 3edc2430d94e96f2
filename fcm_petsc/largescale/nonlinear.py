"""The nonlinear large-scale equations: the local uniform state's stress and moduli.

About a uniform state the chain densities relax onto the uniform states themselves, labelled by
their current: the nonlinear relation is

    σ = T U(J̄ + j) + L(U(J̄ + j)) ∇j,

``U(J)`` the uniform state with current J (:func:`~.expansion.uniform_state_with_current`),
``T U`` its stress, ``L(U)`` the gradient term of the expansion about it, ``j`` the current less
the background's ``J̄``.  Fitted on the chains' nonlinear solutions (``docs/constitutive-check.md``)
this holds to about 1 % a few λ from a force-3 load and 0.1–0.5 % 20–40 λ away, where a linear
relation with any constant moduli misses by O(1) at a force of 0.1: the uniform state's own stress,
``(3/φ0) δ + (φ0/24)(|J|² δ + 2 J J) + O(J⁴)`` about the isotropic state, is not a gradient term.

The Q1 cells, the boundary terms and the sign of the rows are those of the linear equations
(:mod:`.assembly`), with the open boundaries' relations linearised about the background (they
clamp the current, which is small there); the stress is integrated at the cells' Gauss points,
where the uniform states are found by Newton from the background's tangent.  The
Jacobian is exact: ``∂(T U)/∂J = K(U)`` (the uniform family's tangent is the slow modes), and
``∂L/∂J`` by central differences of ``L(U(J))`` (step :data:`DL_STEP`).
"""
from __future__ import annotations

import numpy as np
from petsc4py import PETSc

from ..physics import model
from ..solve.matrices import matrix_on_arrays, value_writer
from .assembly import WIDTH, Boundaries
from .cells import GridCells, Quadrature
from .expansion import (DYADS, N_MATRIX, LocalExpansions, expansion, expansions,
                        uniform_state_with_current)
from .grid import NCOMP, CartesianGrid

#: Central-difference step of ∂L/∂J (L is smooth in J; the error is O(step²) ~ 1e-12).
DL_STEP = 1e-6


class NonlinearLargeScaleDiscretisation:
    """The nonlinear equations on ``grid`` about ``background`` (φ0 ``merge_weight``), with the
    linear ``boundaries`` and the surface ``traction`` (per top node)."""

    def __init__(self, grid: CartesianGrid, background: np.ndarray, merge_weight: float,
                 boundaries: Boundaries, traction: np.ndarray, linear):
        self.grid, self.merge_weight, self.boundaries = grid, float(merge_weight), boundaries
        self.background = np.asarray(background, dtype=float)
        self.current = N_MATRIX @ self.background                 # J̄
        self.stress = np.einsum("abk,k->ab", DYADS, self.background)
        self.cells, self.quadrature = GridCells(grid), Quadrature(grid.h)
        #: the linear equations' boundary terms, load, wall rows and pattern (shared)
        self._linear = linear
        self.load_factor = 1.0
        self._V0 = expansion(self.background, self.merge_weight).V0

    # -- the relation at the Gauss points ---------------------------------------------------
    def _at_points(self, U_local: np.ndarray):
        """``j`` (n_cells, 4 points, 2) and ``∇j`` (n_cells, 4, 2, 2; ``[..., a, c] = ∂_a j_c``)."""
        q = self.quadrature
        nodal = U_local[self.cells.corners]                      # (cells, 4 corners, 2)
        j = np.einsum("lq,nlc->nqc", q.phi, nodal)
        grad = np.einsum("alq,nlc->nqac", q.grad, nodal)
        return j, grad

    def _uniform(self, j: np.ndarray) -> np.ndarray:
        """The uniform states with the currents ``J̄ + j`` (…, 6), Newton from the background's
        tangent ``P̄ + V0 j`` (never from an earlier evaluation's states: the residual is a
        function of its argument alone, and a failed Newton's states could start another
        branch)."""
        flat = j.reshape(-1, NCOMP)
        return uniform_state_with_current(self.current + flat, self.merge_weight,
                                          start=self.background + flat @ self._V0.T)

    def _stress(self, U: np.ndarray, local: LocalExpansions, grad: np.ndarray) -> np.ndarray:
        """``σ − σ̄`` at the points: the uniform states' stress and the gradient term."""
        s0 = np.einsum("abk,nk->nab", DYADS, U) - self.stress
        return s0 + np.einsum("nabcd,ncd->nab", local.L, grad.reshape(-1, 2, 2))

    # -- residual and Jacobian ----------------------------------------------------------------
    def residual(self, U_local: np.ndarray) -> np.ndarray:
        """``F`` at the owned nodes (n_owned, 2), the linear equations' sign and boundary terms."""
        j, grad = self._at_points(U_local)
        U = self._uniform(j)
        local = expansions(U, self.merge_weight)
        sigma = self._stress(U, local, grad).reshape(j.shape[0], 4, 2, 2)
        q = self.quadrature
        r = q.weight * np.einsum("nqab,alq->nlb", sigma, q.grad, optimize=True)  # ∫ σ:∇φ_l
        F = -self.cells.gather(r) + self._linear.boundary_residual(U_local)
        F -= self.load_factor * self._linear.load
        return self._linear.wall_rows(F, U_local)

    def element_matrices(self, U_local: np.ndarray) -> np.ndarray:
        """``E[cell, l, b, m, c] = ∂(∫ σ_ab ∂_a φ_l)/∂j_{m,c}`` (the exact Jacobian's cells)."""
        j, grad = self._at_points(U_local)
        n = j.shape[0]
        U = self._uniform(j)
        local = expansions(U, self.merge_weight)
        K = local.K.reshape(n, 4, 2, 2, 2)
        L = local.L.reshape(n, 4, 2, 2, 2, 2)
        # ∂L/∂J_f ∇j: the gradient term's dependence on the current, by central differences
        flat = j.reshape(-1, NCOMP)
        dL = np.empty((n * 4, 2, 2, NCOMP))                          # [p, a, b, f]
        for f in range(NCOMP):
            step = np.zeros(NCOMP)
            step[f] = DL_STEP
            Lp, Lm = (expansions(uniform_state_with_current(self.current + flat + s,
                                                            self.merge_weight, start=U),
                                 self.merge_weight).L for s in (step, -step))
            dL[..., f] = np.einsum("nabcd,ncd->nab", (Lp - Lm) / (2 * DL_STEP),
                                   grad.reshape(-1, 2, 2))
        K = K + dL.reshape(n, 4, 2, 2, NCOMP)                         # ∂σ_ab/∂j_c at a point
        q = self.quadrature
        E = q.weight * (np.einsum("nqabc,mq,alq->nlbmc", K, q.phi, q.grad, optimize=True)
                        + np.einsum("nqabdc,dmq,alq->nlbmc", L, q.grad, q.grad,
                                    optimize=True))
        return E

    def create_matrix(self) -> PETSc.Mat:
        g = self.grid
        return matrix_on_arrays(self._linear._pattern, WIDTH, g.dof_range, g.dof_range,
                                g.da.getComm(), block_size=NCOMP)

    def assemble_jacobian(self, U_local: np.ndarray, A: PETSc.Mat) -> None:
        S = self.cells.stencil(self.element_matrices(U_local))
        self._linear.add_edges(S)
        value_writer(A)(0, self._linear.eliminate_walls(S).reshape(-1, WIDTH))
        A.assemble()

    # -- the densities -----------------------------------------------------------------------
    def densities(self, j: np.ndarray, grad: np.ndarray) -> np.ndarray:
        """``P = U(J̄ + j) + V1(U)·∇j`` at nodes (…, 6) from ``j`` (…, 2), ``∇j`` (…, 2, 2)."""
        shape = j.shape[:-1]
        U = self._uniform(j)
        V1 = expansions(U, self.merge_weight).V1
        P = U + np.einsum("nckd,ncd->nk", V1, grad.reshape(-1, 2, 2))
        return P.reshape(shape + (model.NDIR,))

