"""Residual and Jacobian of the lattice scheme, whole-array numpy on local arrays.

Every upstream point ``r - h n_k`` of a node ``r`` is a lattice node ``u``, so transport
along each chain is exact and only the source is integrated, by the trapezoidal rule
(second order, no cross-wind diffusion).  Row ``k`` of node ``r`` is

    F_k(r) = (U_k(r) - U_k(u)) / h - θ S_k(U(r)) - (1 - θ) S_k(U(u))   (upstream node inside)
    F_k(r) = (U_k(r) - inflow_k) / h                               (enters through bottom / side)
    F_k(r) = (U_k(r) + γ U_m(r) - b_k(x)) / h                      (k = 4, 5 on the surface)

(surface rows: see :mod:`fcm_petsc.chains.problem`).  Rigid frictionless walls reflect chains
specularly, ``k → k'`` with ``k' = MIRROR_X[k]`` at a side wall and ``MIRROR_Z[k]`` at the
bottom (:mod:`fcm_petsc.physics.model`): the box is the fundamental domain of its mirror extension,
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
loads are normalised with the row-sum weights of :func:`fcm_petsc.chains.geometry.row_weights`.
The inactive nodes past the right wall get inflow rows (unit diagonal); no other row reads
them.  At a corner the surface and the bottom take precedence over a side.

The scheme (scene key ``[numerics] scheme``) fixes θ along each characteristic:

* ``second-order``: θ = ½, the trapezoidal rule: second order, no cross-wind diffusion;
* ``first-order``: θ = 1, backward Euler: every loss is implicit and every gain
  non-negative, so the update never turns a non-negative upstream state negative;
* ``explicit``: θ = 0, forward Euler along the characteristic, ``U_k(r) = U_k(u) + h
  S_k(U(u))``: first order, the scheme the ensemble mean of the Monte-Carlo process obeys
  (:mod:`fcm_petsc.montecarlo`).  ``U`` is then the value a chain arrives with, before its
  node's source acts, and a traction row counts the partner as it leaves the node, after
  that source: ``F_k(r) = (U_k(r) + U_m(r) + h S_m(U(r)) - b_k(x)) / h``;
* ``positive``: θ = max(½, 1 - 1/(h r_k(u))) with ``r_k = -∂S_k/∂P_k`` the local loss
  rate at the upstream node.  The coefficient of ``P_k(u)``, ``1/h - (1 - θ) r_k(u)``, is
  then never negative; where ``h r ≤ 2`` (the mean free path resolved) θ = ½ and the scheme
  is the trapezoidal one, so second order survives wherever the solution is resolved.
  Coarser lattices that stand in for a fine one (rediscretised multigrid levels, the
  grid-sequencing solves) use the fine lattice's h in θ (``limiter_spacing``): the same
  θ(r) as the fine operator.  With their own h the isotropic background (r = 3) is limited
  everywhere at spacing 1, and Newton from the background diverges there (measured: depth
  100, width 200, where the trapezoidal rule converges in 13 steps).

Every row is scaled by ``1/h`` so the
operator's rows have one scale on every level of a multigrid hierarchy.  The Jacobian holds
exactly the sparsity of the scene's effects, in compressed rows built once per lattice
(:func:`matrix_on_arrays`); an assembly scatters the numpy entries into them, block by block.
"""
from __future__ import annotations

from contextlib import contextmanager
from dataclasses import replace
from typing import Callable, Iterator

import numpy as np
from petsc4py import PETSc

from ..physics.model import MIRROR_X, MIRROR_Z, NDIR
from ..solve import events
from ..solve.matrices import CHUNK_ROWS, matrix_on_arrays, value_writer
from . import geometry
from .lattice import Lattice
from .numerics import SCHEMES
from .problem import SURFACE_CHAINS, SURFACE_PARTNER, Problem


class Discretisation:
    """The scheme of the module docstring for one ``problem`` on one ``lattice``.

    ``log_events``: the PETSc log events of its residual and Jacobian (:mod:`fcm_petsc.solve.events`),
    those of a solve's own operator by default, ``events.MG_LEVEL`` for a multigrid level.
    """

    def __init__(self, lattice: Lattice, problem: Problem, scheme: str = "second-order",
                 log_events: events.OperatorEvents = events.SOLVE,
                 limiter_spacing: float | None = None):
        if scheme not in SCHEMES:
            raise ValueError(f"unknown scheme {scheme!r}; expected one of {SCHEMES}")
        self.lattice, self.problem, self.scheme = lattice, problem, scheme
        #: the spacing h of the positive scheme's θ(h r) (default: the lattice's own)
        self.limiter_spacing = lattice.h if limiter_spacing is None else float(limiter_spacing)
        #: the rows assembled: a coarser lattice standing in for an explicit fine one (a
        #: multigrid level, a grid-sequencing solve) is first-order, since θ = 0 is unstable
        #: at a larger spacing (h > 2/9 on the isotropic state: docs/monte-carlo.md)
        self.rows_scheme = ("first-order" if scheme == "explicit"
                            and lattice.h > self.limiter_spacing * (1 + 1e-9) else scheme)
        self.log_events = log_events
        L = lattice
        self.surface_rows = {k: _indices(L.surface) for k in SURFACE_CHAINS}
        self.interior_rows = {k: _indices(L.interior[k]) for k in range(NDIR)}
        #: (k, k', rows): wall rows F_k = (U_k - U_k') / h; {k: rows}: image rows
        self.mirror_rows: list[tuple[int, int, np.ndarray]] = []
        self.image_rows: dict[int, np.ndarray] = {}
        inflow = {k: L.inactive.copy() for k in range(NDIR)}
        for k in range(NDIR):
            # through the top (k = 4, 5: surface rows) or the bottom (k = 1, 2)
            ends = ~L.interior[k] & ~L.enters_side[k] & ~L.inactive & ~L.surface
            if L.bottom_wall:
                self.mirror_rows.append((k, MIRROR_Z[k], _indices(ends)))
            else:
                inflow[k] |= ends
            if L.side_walls:
                wall = L.enters_side[k] & L.on_side_wall
                self.mirror_rows.append((k, MIRROR_X[k], _indices(wall)))
                self.image_rows[k] = _indices(L.enters_side[k] & ~wall)
            else:
                inflow[k] |= L.enters_side[k]
        self.inflow_rows = {k: _indices(inflow[k]) for k in range(NDIR)}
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
        #: chain offsets m - k of the couplings at a node and at its upstream node
        self._offsets = problem.coupled_offsets()
        self._here_offsets = (0,) if self.rows_scheme == "explicit" else self._offsets
        self._up_offsets = (0,) if self.rows_scheme == "first-order" else self._offsets
        #: per chain k: the chains coupled at the node and at the upstream node; the width of
        #: jacobian_values' array (both, side by side)
        self._chains = {k: tuple(np.array([(k + o) % NDIR for o in offsets], dtype=PETSc.IntType)
                                 for offsets in (self._here_offsets, self._up_offsets))
                        for k in range(NDIR)}
        self._width = len(self._here_offsets) + len(self._up_offsets)
        #: explicit traction rows hold the partner's source: columns k, then m's couplings
        self._explicit_surface = (self.rows_scheme == "explicit"
                                  and problem.surface_coupling != 0.0)
        #: image rows couple S_k at the node and, through G = U[MIRROR_X], the mirrored
        #: upstream offsets
        self._image_columns = {
            k: np.array(sorted({(k + o) % NDIR for o in self._here_offsets}
                               | {int(MIRROR_X[(k + o) % NDIR]) for o in self._up_offsets}),
                        dtype=PETSc.IntType)
            for k in self.image_rows}

    # -- residual ------------------------------------------------------------------------
    @events.logged("residual")
    def residual(self, U: np.ndarray) -> np.ndarray:
        """``F`` of shape ``(n_owned, 6)`` from the ghosted node array ``U`` ``(n_local, 6)``."""
        L, h, pb = self.lattice, self.lattice.h, self.problem
        S = pb.source(U)
        own = L.owned
        # chain by chain on contiguous columns (S's are, model.source): one copy, then 1-D
        # gathers of contiguous values instead of strided ones from the interleaved array
        Ut, St = np.ascontiguousarray(U.T), S.T
        F = np.empty((NDIR, own.size)).T
        for k in range(NDIR):
            up = L.upstream[k]
            theta = self.theta(U, k)[0]
            u, s = Ut[k], St[k]
            F[:, k] = (u[own] - u[up]) / h - theta * s[own] - (1 - theta) * s[up]
            rows = self.inflow_rows[k]
            F[rows, k] = (U[own[rows], k] - pb.inflow_state[k]) / h
        gamma = pb.surface_coupling
        for k in SURFACE_CHAINS:
            rows = self.surface_rows[k]
            m = SURFACE_PARTNER[k]
            F[rows, k] = (U[own[rows], k] + gamma * U[own[rows], m] - self.surface_rhs(k)) / h
            if self._explicit_surface:
                F[rows, k] += gamma * S[own[rows], m]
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
        if self.rows_scheme == "second-order":
            return 0.5, 0.0
        if self.rows_scheme == "first-order":
            return 1.0, 0.0
        if self.rows_scheme == "explicit":
            return 0.0, 0.0
        if upstream is None:
            upstream = U[self.lattice.upstream[k]]
        h = self.limiter_spacing
        hr = h * self.problem.loss_rate(upstream, k)
        limited = hr > 2.0
        theta = np.where(limited, 1.0 - 1.0 / np.where(limited, hr, 1.0), 0.5)
        dtheta_dr = np.where(limited, h / np.where(limited, hr, 1.0) ** 2, 0.0)
        return theta, dtheta_dr

    # -- Jacobian ------------------------------------------------------------------------
    def _pattern(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """The Jacobian's nonzeros block by block, in the row order of :meth:`jacobian_values`:
        ``(rows, cols)`` of shapes ``(n,)`` and ``(n, w)``, global dof indices ``6 · node +
        chain`` (:attr:`~fcm_petsc.chains.lattice.Lattice.global_nodes`: the nodes are numbered
        first, 1/6 of the work of mapping every entry).  Made when needed and never stored
        (the columns alone are 40 bytes per row); every owned dof has one row.
        """
        L, pb = self.lattice, self.problem
        nodes = L.global_nodes
        own = nodes[L.owned]
        for k in range(NDIR):
            r = self.interior_rows[k]
            m, m_up = self._chains[k]
            yield _dof(own[r], k), _dofs((own[r], m), (nodes[L.upstream[k][r]], m_up))
            r = self.inflow_rows[k]
            yield _dof(own[r], k), _dof(own[r], k)[:, None]
        for k in SURFACE_CHAINS:
            r = self.surface_rows[k]
            m = SURFACE_PARTNER[k]
            chains = [k, m] if pb.surface_coupling else [k]
            if self._explicit_surface:
                chains = [k] + [(m + o) % NDIR for o in self._offsets]
            yield _dof(own[r], k), _dofs((own[r], np.array(chains, dtype=PETSc.IntType)))
        for k, m, r in self.mirror_rows:
            yield _dof(own[r], k), _dofs((own[r], np.array([k, m], dtype=PETSc.IntType)))
        for k, r in self.image_rows.items():
            yield _dof(own[r], k), _dofs((own[r], self._image_columns[k]))

    def create_matrix(self) -> PETSc.Mat:
        """An AIJ matrix on exactly this Jacobian's nonzeros, its values in arrays that
        :meth:`assemble_jacobian` fills from :meth:`jacobian_values` by a scatter."""
        L = self.lattice
        return matrix_on_arrays(self._pattern, self._width, L.dof_range, L.dof_range,
                                L.da.getComm())

    @events.logged("jacobian_values")
    def jacobian_values(self, U: np.ndarray, write: Callable[[int, np.ndarray], None]) -> None:
        """The entries of :meth:`_pattern` for state ``U``, handed block by block to
        ``write(at, V)``: ``V`` of shape ``(n, w)`` holds pattern rows ``at`` to ``at + n - 1``
        (a block of ``b`` columns in the first ``b`` of the ``w``).

        One block (the interior rows in pieces of ``CHUNK_ROWS``) exists at a time: the
        whole array (80 bytes per unknown) would sit at the memory peak of a Newton step.
        """
        L, h, pb = self.lattice, self.lattice.h, self.problem
        n_up = len(self._up_offsets)     # (a leading part of the offsets)
        S = pb.source(U) if self.rows_scheme == "positive" else None
        own = L.owned
        at = 0

        @contextmanager
        def rows(n: int, every_column: bool = False) -> Iterator[np.ndarray]:
            """The next ``n`` rows' block (zeros, or unset where the block sets
            ``every_column``), written once filled."""
            nonlocal at
            v = (np.empty if every_column else np.zeros)((n, self._width))
            yield v
            write(at, v)
            at += n

        Ut = np.ascontiguousarray(U.T)      # (chains on contiguous rows)
        for k in range(NDIR):
            m, m_up = self._chains[k]
            dr = pb.loss_rate_gradient(k)[m_up]
            thetas = [np.broadcast_to(t, own.shape) for t in self.theta(U, k)]
            block = self.interior_rows[k]
            for part in range(0, block.size, CHUNK_ROWS):     # (bounded temporaries)
                r = block[part:part + CHUNK_ROWS]
                up = L.upstream[k][r]
                theta, dtheta_dr = (t[r] for t in thetas)
                # column-major first (each entry a contiguous pass), then one copy into the
                # row-major rows the scatter writes (a column-major scatter is slower)
                Vt = np.empty((self._width, r.size))
                here, there = Vt[:m.size], Vt[m.size:]
                # dS_k/dP_{k+o}, in the order of self._offsets (offset 0 first: chain k)
                B = pb.source_bands(np.take(Ut, own[r], axis=1).T, k)[:, :m.size]
                np.multiply(B.T, -theta, out=here)
                here[0] += 1.0 / h
                B = pb.source_bands(np.take(Ut, up, axis=1).T, k)[:, :n_up]
                np.multiply(B.T, -(1 - theta), out=there)
                there[0] -= 1.0 / h
                if S is not None and dr.any():
                    # θ depends on the upstream loss rate:
                    # ∂F/∂U_m(u) += (S(u) - S(r)) ∂θ/∂r ∂r/∂U_m
                    there += dr[:, None] * ((S[up, k] - S[own[r], k]) * dtheta_dr)
                with rows(r.size, every_column=True) as v:
                    v[...] = Vt.T
            with rows(self.inflow_rows[k].size) as v:
                v[:, 0] = 1.0 / h
        for k in SURFACE_CHAINS:
            r = self.surface_rows[k]
            with rows(r.size) as v:
                v[:, 0] = 1.0 / h
                if self._explicit_surface:
                    # d(U_m + h S_m)/dU_{m+o} / h, offset 0 (chain m) first
                    bands = pb.source_bands(U[own[r]], SURFACE_PARTNER[k])
                    v[:, 1:1 + bands.shape[1]] = pb.surface_coupling * bands
                    v[:, 1] += pb.surface_coupling / h
                elif pb.surface_coupling:
                    v[:, 1] = pb.surface_coupling / h
        for k, m, r in self.mirror_rows:
            with rows(r.size) as v:
                v[:, :2] = [1.0 / h, -1.0 / h]
        eye = np.eye(NDIR)
        for k, r in self.image_rows.items():
            Ur = U[own[r]]
            G = Ur[:, MIRROR_X]
            theta, dtheta_dr = (np.broadcast_to(t, r.shape)[:, None]
                                for t in self.theta(U, k, upstream=G))
            # dF_k/dU_m, with dG_j/dU_m = 1 for j = MIRROR_X[m]
            dense = ((eye[k] - eye[MIRROR_X[k]]) / h - theta * pb.source_jacobian(Ur)[:, k]
                     - (1 - theta) * pb.source_jacobian(G)[:, k][:, MIRROR_X])
            if S is not None:
                dr = pb.loss_rate_gradient(k)[MIRROR_X]
                dense += (pb.source(G)[:, k:k + 1] - S[own[r], k:k + 1]) * dtheta_dr * dr
            columns = self._image_columns[k]
            with rows(r.size) as v:
                v[:, :columns.size] = dense[:, columns]

    def assemble_jacobian(self, U: np.ndarray, A: PETSc.Mat) -> None:
        """Assemble the Jacobian at ghosted state ``U`` into ``A`` (made by :meth:`create_matrix`)."""
        self.jacobian_values(U, value_writer(A))
        with self.log_events.jacobian_insert:
            A.assemble()          # (bumps the matrix's state: preconditioners refactor)


def _indices(mask: np.ndarray) -> np.ndarray:
    """Indices of the true entries of ``mask``, in PETSc's integer type (int32 by default)."""
    return np.flatnonzero(mask).astype(PETSc.IntType)


def _dof(node: np.ndarray, k: np.ndarray | int) -> np.ndarray:
    """Dof index of chain ``k`` at ``node`` (both numberings, local and global)."""
    return NDIR * node + k


def _dofs(*parts: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """The dofs (:func:`_dof`) of ``chains`` at ``nodes`` for each part ``(nodes, chains)``
    (nodes of shape ``(n,)``), the parts' columns side by side: shape ``(n, Σ chains)``,
    column-major (each column contiguous: the pattern's work is column by column)."""
    out = np.empty((sum(c.size for _, c in parts), parts[0][0].size), dtype=PETSc.IntType)
    at = 0
    for nodes, chains in parts:
        base = np.multiply(nodes, NDIR)
        for c in chains:
            np.add(base, c, out=out[at])
            at += 1
    return out.T
