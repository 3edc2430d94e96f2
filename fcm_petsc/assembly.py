"""Residual and Jacobian of the lattice scheme, whole-array numpy on local arrays.

Every upstream point ``r - h n_k`` of a node ``r`` is a lattice node ``u``, so transport
along each chain is exact and only the source is integrated, by the trapezoidal rule
(second order, no cross-wind diffusion).  Row ``k`` of node ``r`` is

    F_k(r) = (U_k(r) - U_k(u)) / h - θ S_k(U(r)) - (1 - θ) S_k(U(u))   (upstream node inside)
    F_k(r) = (U_k(r) - inflow_k) / h                               (enters through bottom / side)
    F_k(r) = (U_k(r) + γ U_m(r) - b_k(x)) / h                      (k = 4, 5 on the surface)

(surface rows: see :mod:`fcm_petsc.problem`).  Rigid frictionless walls reflect chains
specularly, ``k → k'`` with ``k' = MIRROR_X[k]`` at a side wall and ``MIRROR_Z[k]`` at the
bottom (:mod:`fcm_petsc.model`): the box is the fundamental domain of its mirror extension,
and the rows are that extension's scheme restricted to the box.  On a wall node (the
bottom row; the even rows' first and last nodes) a chain entering through the wall takes
the value of its outgoing mirror image there,

    F_k(r) = (U_k(r) - U_k'(r)) / h,

which the extension's transport row implies once the node's state is mirror-symmetric.  At
the odd rows' ends, h/2 from a side wall, chain 0 (3) enters from the mirror image of the
node itself: the transport row with the upstream state ``G = U(r)[MIRROR_X]``,

    F_k(r) = (U_k(r) - G_k) / h - θ S_k(U(r)) - (1 - θ) S_k(G).

A surface node on a side wall gets the mirror-symmetric part of its data, ``b_4 = b_5 =
(b_4 + b_5)/2`` (σ_xz = 0 there: the wall takes the corner's share of a shear load), and the
loads are normalised with the row-sum weights of :func:`fcm_petsc.geometry.row_weights`.
The inactive nodes past the right wall get inflow rows (unit diagonal); no other row reads
them.  At a corner the surface and the bottom take precedence over a side.

The scheme (scene key ``[numerics] scheme``) fixes θ along each characteristic:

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

from . import events, geometry
from .lattice import Lattice
from .model import MIRROR_X, MIRROR_Z, NDIR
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
        self.surface_rows = {k: np.flatnonzero(L.surface) for k in SURFACE_CHAINS}
        self.interior_rows = {k: np.flatnonzero(L.interior[k]) for k in range(NDIR)}
        #: (k, k', rows): wall rows F_k = (U_k - U_k') / h; {k: rows}: image rows
        self.mirror_rows: list[tuple[int, int, np.ndarray]] = []
        self.image_rows: dict[int, np.ndarray] = {}
        inflow = {k: L.inactive.copy() for k in range(NDIR)}
        for k in range(NDIR):
            # through the top (k = 4, 5: surface rows) or the bottom (k = 1, 2)
            ends = ~L.interior[k] & ~L.enters_side[k] & ~L.inactive & ~L.surface
            if L.bottom_wall:
                self.mirror_rows.append((k, MIRROR_Z[k], np.flatnonzero(ends)))
            else:
                inflow[k] |= ends
            if L.side_walls:
                wall = L.enters_side[k] & L.on_side_wall
                self.mirror_rows.append((k, MIRROR_X[k], np.flatnonzero(wall)))
                self.image_rows[k] = np.flatnonzero(L.enters_side[k] & ~wall)
            else:
                inflow[k] |= L.enters_side[k]
        self.inflow_rows = {k: np.flatnonzero(inflow[k]) for k in range(NDIR)}
        x_surface = (np.arange(L.nx)) * L.h           # row 0 is unshifted
        period = L.nx * L.h if L.periodic else None
        weights = geometry.row_weights(0, np.arange(L.nx), L.nx, L.side_walls)
        loaded = problem.surface_rhs(x_surface, L.h, period, weights)
        unloaded = replace(problem, loads=()).surface_rhs(x_surface, L.h, period, weights)
        if L.side_walls:
            for b in (loaded, unloaded):
                b[4], b[5] = np.array(b[4], dtype=float), np.array(b[5], dtype=float)
                b[4][[0, -1]] = b[5][[0, -1]] = 0.5 * (b[4][[0, -1]] + b[5][[0, -1]])
        cols = L.cols[L.surface]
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
        for k, m, rows in self.mirror_rows:
            F[rows, k] = (U[own[rows], k] - U[own[rows], m]) / h
        for k, rows in self.image_rows.items():
            Ur = U[own[rows]]
            G = Ur[:, MIRROR_X]
            theta = self.theta(U, k, upstream=G)[0]
            F[rows, k] = ((Ur[:, k] - G[:, k]) / h - theta * S[own[rows], k]
                          - (1 - theta) * pb.source(G)[:, k])
        return F

    def surface_rhs(self, k: int) -> np.ndarray:
        """``b_k`` at this rank's surface nodes for the current load factor."""
        return self._rhs_unloaded[k] + self.load_factor * self._rhs_loads[k]

    def theta(self, U: np.ndarray, k: int, upstream: np.ndarray | None = None
              ) -> tuple[np.ndarray | float, np.ndarray | float]:
        """θ of chain ``k`` at every owned node, and ``∂θ/∂r`` (r the upstream loss rate).

        ``upstream`` gives the upstream states instead (rows), for rows of those only.
        """
        if self.scheme == "second-order":
            return 0.5, 0.0
        if self.scheme == "first-order":
            return 1.0, 0.0
        if upstream is None:
            upstream = U[self.lattice.upstream[k]]
        hr = self.lattice.h * self.problem.loss_rate(upstream, k)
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
        for k, m, r in self.mirror_rows:
            rows.append(L.global_dof(own[r], k))
            cols.append(_pad(L.global_dof(own[r][:, None], np.array([k, m])[None, :]), width))
        self._image_columns = {}
        for k, r in self.image_rows.items():
            # S_k at the node and, through G = U[MIRROR_X], the mirrored upstream offsets
            m = sorted({(k + o) % NDIR for o in offsets}
                       | {int(MIRROR_X[(k + o) % NDIR]) for o in up_offsets})
            self._image_columns[k] = np.array(m)
            rows.append(L.global_dof(own[r], k))
            cols.append(_pad(L.global_dof(own[r][:, None], np.array(m)[None, :]), width))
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
        """Entries matching the pattern of :meth:`_build_pattern`, for state ``U``."""
        L, h, pb = self.lattice, self.lattice.h, self.problem
        A = pb.source_jacobian(U)
        S = pb.source(U) if self.scheme == "positive" else None
        own = L.owned
        width = self._width
        vals = []
        for k in range(NDIR):
            r = self.interior_rows[k]
            up = L.upstream[k][r]
            m = np.array([(k + o) % NDIR for o in self._offsets])
            m_up = np.array([(k + o) % NDIR for o in self._up_offsets])
            theta, dtheta_dr = (np.broadcast_to(t, own.shape)[r] for t in self.theta(U, k))
            v_here = (m == k)[None, :] / h - theta[:, None] * A[own[r], k][:, m]
            v_up = -1.0 * (m_up == k)[None, :] / h - (1 - theta)[:, None] * A[up, k][:, m_up]
            if S is not None:
                # θ depends on the upstream loss rate: ∂F/∂U_m(u) += (S(u) - S(r)) ∂θ/∂r ∂r/∂U_m
                dr = pb.loss_rate_jacobian(U[up], k)[:, m_up]
                v_up += ((S[up, k] - S[own[r], k]) * dtheta_dr)[:, None] * dr
            vals.append(np.hstack([v_here, v_up]))
            vals.append(_pad(np.full((self.inflow_rows[k].size, 1), 1.0 / h), width, 0.0))
        for k in SURFACE_CHAINS:
            n = self.surface_rows[k].size
            v = [np.full(n, 1.0 / h)]
            if pb.surface_coupling:
                v.append(np.full(n, pb.surface_coupling / h))
            vals.append(_pad(np.stack(v, axis=1), width, 0.0))
        for k, m, r in self.mirror_rows:
            vals.append(_pad(np.tile([1.0 / h, -1.0 / h], (r.size, 1)), width, 0.0))
        eye = np.eye(NDIR)
        for k, r in self.image_rows.items():
            Ur = U[own[r]]
            G = Ur[:, MIRROR_X]
            theta, dtheta_dr = (np.broadcast_to(t, r.shape)[:, None]
                                for t in self.theta(U, k, upstream=G))
            # dF_k/dU_m, with dG_j/dU_m = 1 for j = MIRROR_X[m]
            dense = ((eye[k] - eye[MIRROR_X[k]]) / h - theta * A[own[r], k]
                     - (1 - theta) * pb.source_jacobian(G)[:, k][:, MIRROR_X])
            if S is not None:
                dr = pb.loss_rate_jacobian(G, k)[:, MIRROR_X]
                dense += (pb.source(G)[:, k:k + 1] - S[own[r], k:k + 1]) * dtheta_dr * dr
            vals.append(_pad(dense[:, self._image_columns[k]], width, 0.0))
        return np.concatenate(vals)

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


def _pad(a: np.ndarray, width: int, fill: float = -1) -> np.ndarray:
    """Pad the columns of ``a`` to ``width`` with ``fill`` (-1: an index PETSc ignores)."""
    out = np.full((a.shape[0], width), fill, dtype=a.dtype if fill == -1 else float)
    out[:, :a.shape[1]] = a
    return out
