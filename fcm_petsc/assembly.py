"""Residual and Jacobian of the lattice scheme, whole-array numpy on local arrays.

Every upstream point ``r - h n_k`` of a node ``r`` is a lattice node ``u``, so transport
along each chain is exact and only the source is integrated, by the trapezoidal rule
(second order, no cross-wind diffusion).  Row ``k`` of node ``r`` is

    F_k(r) = (U_k(r) - U_k(u)) / h - θ S_k(U(r)) - (1 - θ) S_k(U(u))   (upstream node inside)
    F_k(r) = (U_k(r) - inflow_k) / h                               (enters through bottom / side)
    F_k(r) = (U_k(r) + γ U_m(r) - b_k(x)) / h                      (k = 4, 5 on the surface)

(surface rows: see :mod:`fcm_petsc.problem`).  The scheme (scene key ``[numerics] scheme``)
fixes θ along each characteristic:

* ``second-order``: θ = ½, the trapezoidal rule: second order, no cross-wind diffusion;
* ``first-order``: θ = 1, backward Euler: every loss is implicit and every gain
  non-negative, so the update never turns a non-negative upstream state negative;
* ``positive``: θ = max(½, 1 - 1/(h r_k(u))) with ``r_k = -∂S_k/∂P_k`` the local loss
  rate at the upstream node.  The coefficient of ``P_k(u)``, ``1/h - (1 - θ) r_k(u)``, is
  then never negative; where ``h r ≤ 2`` (the mean free path resolved) θ = ½ and the scheme
  is the trapezoidal one, so second order survives wherever the solution is resolved.

Every row is scaled by ``1/h`` so the
operator's rows have one scale on every level of a multigrid hierarchy.  The Jacobian is
preallocated exactly, with the sparsity of the scene's effects.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
from petsc4py import PETSc

from . import events
from .lattice import Lattice
from .model import NDIR
from .problem import SURFACE_CHAINS, SURFACE_PARTNER, Problem
from .numerics import SCHEMES


class Discretisation:
    """The scheme of the module docstring for one ``problem`` on one ``lattice``.

    ``log_events``: the PETSc log events of its residual and Jacobian (:mod:`fcm_petsc.events`),
    those of a solve's own operator by default, ``events.MG_LEVEL`` for a multigrid level.
    """

    def __init__(self, lattice: Lattice, problem: Problem, scheme: str = "second-order",
                 log_events: events.OperatorEvents = events.SOLVE):
        if scheme not in SCHEMES:
            raise ValueError(f"unknown scheme {scheme!r}; expected one of {SCHEMES}")
        self.lattice, self.problem, self.scheme = lattice, problem, scheme
        self.log_events = log_events
        L = lattice
        self.surface_rows = {k: _indices(L.surface) for k in SURFACE_CHAINS}
        inflow = {k: ~L.interior[k] for k in range(NDIR)}
        for k in SURFACE_CHAINS:
            inflow[k] &= ~L.surface
        self.inflow_rows = {k: _indices(inflow[k]) for k in range(NDIR)}
        self.interior_rows = {k: _indices(L.interior[k]) for k in range(NDIR)}
        x_surface = (np.arange(L.nx)) * L.h           # row 0 is unshifted
        period = L.nx * L.h if L.periodic else None
        cols = L.cols[L.surface]
        loaded = problem.surface_rhs(x_surface, L.h, period)
        unloaded = replace(problem, loads=()).surface_rhs(x_surface, L.h, period)
        self._rhs_unloaded = {k: unloaded[k][cols] for k in SURFACE_CHAINS}
        self._rhs_loads = {k: (loaded[k] - unloaded[k])[cols] for k in SURFACE_CHAINS}
        #: fraction of the scene's loads applied (load continuation steps it up to 1)
        self.load_factor = 1.0
        self._build_pattern()

    # -- residual ------------------------------------------------------------------------
    @events.logged("residual")
    def residual(self, U: np.ndarray) -> np.ndarray:
        """``F`` of shape ``(n_owned, 6)`` from the ghosted node array ``U`` ``(n_local, 6)``."""
        L, h, pb = self.lattice, self.lattice.h, self.problem
        S = pb.source(U)
        own = L.owned
        F = np.empty((own.size, NDIR))
        for k in range(NDIR):
            up = L.upstream[k]
            theta = self.theta(U, k)[0]
            F[:, k] = (U[own, k] - U[up, k]) / h - theta * S[own, k] - (1 - theta) * S[up, k]
            rows = self.inflow_rows[k]
            F[rows, k] = (U[own[rows], k] - pb.inflow_state[k]) / h
        gamma = pb.surface_coupling
        for k in SURFACE_CHAINS:
            rows = self.surface_rows[k]
            m = SURFACE_PARTNER[k]
            F[rows, k] = (U[own[rows], k] + gamma * U[own[rows], m] - self.surface_rhs(k)) / h
        return F

    def surface_rhs(self, k: int) -> np.ndarray:
        """``b_k`` at this rank's surface nodes for the current load factor."""
        return self._rhs_unloaded[k] + self.load_factor * self._rhs_loads[k]

    def theta(self, U: np.ndarray, k: int) -> tuple[np.ndarray | float, np.ndarray | float]:
        """θ of chain ``k`` at every owned node, and ``∂θ/∂r`` (r the upstream loss rate)."""
        if self.scheme == "second-order":
            return 0.5, 0.0
        if self.scheme == "first-order":
            return 1.0, 0.0
        hr = self.lattice.h * self.problem.loss_rate(U[self.lattice.upstream[k]], k)
        limited = hr > 2.0
        theta = np.where(limited, 1.0 - 1.0 / np.where(limited, hr, 1.0), 0.5)
        dtheta_dr = np.where(limited, self.lattice.h / np.where(limited, hr, 1.0) ** 2, 0.0)
        return theta, dtheta_dr

    # -- Jacobian ------------------------------------------------------------------------
    def _build_pattern(self) -> None:
        """Row/column global indices of every Jacobian entry, padded to one width with -1."""
        L, pb = self.lattice, self.problem
        offsets = pb.coupled_offsets()
        up_offsets = (0,) if self.scheme == "first-order" else offsets
        width = len(offsets) + len(up_offsets)
        own = L.owned
        rows, cols = [], []
        for k in range(NDIR):
            r = self.interior_rows[k]
            m = [(k + o) % NDIR for o in offsets]
            m_up = [(k + o) % NDIR for o in up_offsets]
            c_here = L.global_dof(own[r][:, None], np.array(m)[None, :])
            c_up = L.global_dof(L.upstream[k][r][:, None], np.array(m_up)[None, :])
            rows.append(L.global_dof(own[r], k))
            cols.append(np.hstack([c_here, c_up]))
            r = self.inflow_rows[k]
            rows.append(L.global_dof(own[r], k))
            cols.append(_pad(L.global_dof(own[r], k)[:, None], width))
        for k in SURFACE_CHAINS:
            r = self.surface_rows[k]
            c = [L.global_dof(own[r], k)]
            if pb.surface_coupling:
                c.append(L.global_dof(own[r], SURFACE_PARTNER[k]))
            rows.append(L.global_dof(own[r], k))
            cols.append(_pad(np.stack(c, axis=1), width))
        self._rows = np.concatenate(rows).astype(PETSc.IntType)
        self._cols = np.concatenate(cols).astype(PETSc.IntType)
        self._offsets, self._up_offsets, self._width = offsets, up_offsets, width

    def create_matrix(self) -> PETSc.Mat:
        """An AIJ matrix preallocated exactly for this Jacobian."""
        L = self.lattice
        A = preallocated_aij(self._rows, self._cols, L.dof_range, L.dof_range, L.da.getComm())
        A.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, True)
        return A

    @events.logged("jacobian_values")
    def jacobian_values(self, U: np.ndarray) -> np.ndarray:
        """Entries matching the pattern of :meth:`_build_pattern`, for state ``U``.

        Written block by block into one array (the padding stays 0): the entries exist once,
        beside one block's temporaries.
        """
        L, h, pb = self.lattice, self.lattice.h, self.problem
        A = pb.source_jacobian(U)
        S = pb.source(U) if self.scheme == "positive" else None
        own = L.owned
        V = np.zeros(self._cols.shape)
        at = 0

        def rows(n: int) -> np.ndarray:
            """The next ``n`` rows of ``V`` (a view)."""
            nonlocal at
            at += n
            return V[at - n:at]

        for k in range(NDIR):
            r = self.interior_rows[k]
            up = L.upstream[k][r]
            m = np.array([(k + o) % NDIR for o in self._offsets])
            m_up = np.array([(k + o) % NDIR for o in self._up_offsets])
            theta, dtheta_dr = (np.broadcast_to(t, own.shape)[r] for t in self.theta(U, k))
            v = rows(r.size)
            v_here, v_up = v[:, :m.size], v[:, m.size:]
            np.multiply(-theta[:, None], A[own[r][:, None], k, m], out=v_here)
            v_here += (m == k) / h
            np.multiply(-(1 - theta)[:, None], A[up[:, None], k, m_up], out=v_up)
            v_up -= (m_up == k) / h
            if S is not None:
                # θ depends on the upstream loss rate: ∂F/∂U_m(u) += (S(u) - S(r)) ∂θ/∂r ∂r/∂U_m
                dr = pb.loss_rate_jacobian(U[up], k)[:, m_up]
                v_up += ((S[up, k] - S[own[r], k]) * dtheta_dr)[:, None] * dr
            rows(self.inflow_rows[k].size)[:, 0] = 1.0 / h
        for k in SURFACE_CHAINS:
            v = rows(self.surface_rows[k].size)
            v[:, 0] = 1.0 / h
            if pb.surface_coupling:
                v[:, 1] = pb.surface_coupling / h
        return V

    def assemble_jacobian(self, U: np.ndarray, A: PETSc.Mat) -> None:
        """Assemble the Jacobian at ghosted state ``U`` into ``A`` (pattern of create_matrix)."""
        V = self.jacobian_values(U)
        with self.log_events.jacobian_insert:
            A.zeroEntries()
            A.setValuesRCV(self._rows[:, None], self._cols, V[:, None, :])
            A.assemble()


def preallocated_aij(rows: np.ndarray, cols: np.ndarray, row_range: tuple[int, int],
                     col_range: tuple[int, int], comm: PETSc.Comm) -> PETSc.Mat:
    """An AIJ matrix with exactly the nonzeros ``(rows[i], cols[i, :])`` (cols < 0 ignored).

    ``rows`` are this rank's global rows (each once), ``row_range`` / ``col_range`` the
    rank's ownership ranges of rows and of columns.
    """
    n_rows, n_cols = row_range[1] - row_range[0], col_range[1] - col_range[0]
    valid = cols >= 0
    local = (cols >= col_range[0]) & (cols < col_range[1])
    r = rows - row_range[0]
    d_nnz = np.bincount(r, weights=(valid & local).sum(axis=1), minlength=n_rows)
    o_nnz = np.bincount(r, weights=(valid & ~local).sum(axis=1), minlength=n_rows)
    return PETSc.Mat().createAIJ(size=((n_rows, None), (n_cols, None)),
                                 nnz=(d_nnz.astype(PETSc.IntType), o_nnz.astype(PETSc.IntType)),
                                 comm=comm)


def _indices(mask: np.ndarray) -> np.ndarray:
    """Indices of the true entries of ``mask``, in PETSc's integer type (int32 by default)."""
    return np.flatnonzero(mask).astype(PETSc.IntType)


def _pad(a: np.ndarray, width: int) -> np.ndarray:
    """Pad the columns of ``a`` (indices) to ``width`` with -1, an index PETSc ignores."""
    out = np.full((a.shape[0], width), -1, dtype=a.dtype)
    out[:, :a.shape[1]] = a
    return out
