"""What a large-scale solution says at the nodes: the current and its gradient, the densities
and stress they imply, and the checks of those (minimum density, force through each row, the
load at which a density would first vanish).

The gradient is taken by second-order differences of the nodal current (central inside,
three-point one-sided on the open edges), on a copy of the grid's DMDA with two ghost nodes.
The densities are ``P = P_bg + V0 J + V1·∇J`` (:func:`~.expansion.reconstruct`); their stress
``Σ_k n_k n_k P_k`` is the large-scale relation's ``σ_bg + K J + L ∇J`` exactly.
"""
from __future__ import annotations

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from ..chains.diagnostics import NEGATIVE_TOLERANCE, Diagnostics
from ..physics import model
from ..physics.loads import net_force
from .grid import NCOMP, CartesianGrid


def current_and_gradient(grid: CartesianGrid, X: PETSc.Vec) -> tuple[np.ndarray, np.ndarray]:
    """The owned ``J`` (ny, nx, 2) and ``∇J`` (ny, nx, 2, 2; ``[..., c, d] = ∂_c J_d``)."""
    wide = grid.da.duplicate(stencil_width=2)
    local = wide.createLocalVec()
    wide.globalToLocal(X, local, addv=PETSc.InsertMode.INSERT_VALUES)
    (gxs, gxe), (gys, gye) = wide.getGhostRanges()
    U = local.getArray(readonly=True).reshape(gye - gys, gxe - gxs, NCOMP)
    b, h = grid.block, grid.h
    rows, cols = np.arange(b.ys, b.ye), np.arange(b.xs, b.xe)
    J = U[b.ys - gys:b.ye - gys, b.xs - gxs:b.xe - gxs].copy()
    grad = np.empty(J.shape[:2] + (2, NCOMP))
    grad[..., 0, :] = _derivative(U, rows - gys, cols - gxs, 1, cols, grid.nx, h, grid.periodic)
    grad[..., 1, :] = _derivative(U, rows - gys, cols - gxs, 0, rows, grid.nz, h, False)
    local.destroy()
    wide.destroy()
    return J, grad


def _derivative(U: np.ndarray, r: np.ndarray, c: np.ndarray, axis: int, index: np.ndarray,
                n: int, h: float, periodic: bool) -> np.ndarray:
    """``∂ U / ∂(axis)`` at the local rows ``r`` x columns ``c`` of ``U`` (global ``index``
    along ``axis``, ``n`` nodes): central differences, three-point one-sided at the ends."""
    def at(shift: int) -> np.ndarray:      # (clipped: the ends' own formulas replace those)
        rr, cc = (r + shift, c) if axis == 0 else (r, c + shift)
        return U[np.ix_(np.clip(rr, 0, U.shape[0] - 1), np.clip(cc, 0, U.shape[1] - 1))]
    d = (at(1) - at(-1)) / (2 * h) if n > 2 else np.zeros_like(at(0))
    if not periodic:
        first, last = index == 0, index == n - 1
        start = (-3 * at(0) + 4 * at(1) - at(2)) / (2 * h) if first.any() else None
        end = (3 * at(0) - 4 * at(-1) + at(-2)) / (2 * h) if last.any() else None
        shape = (-1, 1, 1) if axis == 0 else (1, -1, 1)
        if start is not None:
            d = np.where(first.reshape(shape), start, d)
        if end is not None:
            d = np.where(last.reshape(shape), end, d)
    return d


def check(grid: CartesianGrid, P: np.ndarray, problem) -> tuple[Diagnostics, tuple]:
    """The checks of the chains' :class:`~fcm_petsc.chains.diagnostics.Diagnostics` (row sums
    by the trapezoidal rule along x) and the predicted end of physical loads: ``(fraction,
    (x, z, chain))`` where, the response being linear in the loads, the first density
    vanishes (inf: none falls; NaN for the nonlinear equations, whose response is not linear
    in the loads)."""
    mpi = grid.da.getComm().tompi4py()
    x, z = grid.owned_coordinates()
    flat = P.reshape(-1, model.NDIR)
    finite = bool(mpi.allreduce(bool(np.isfinite(flat).all()), op=MPI.LAND))
    where = int(np.argmin(flat))
    node, k = divmod(where, model.NDIR)
    low = (float(flat.flat[where]), (float(x.flat[node]), float(z.flat[node]), int(k)))
    min_density, min_location = min(mpi.allgather(low), key=lambda t: t[0])
    max_density = float(mpi.allreduce(float(np.max(flat)), op=MPI.MAX))
    physical = finite and min_density >= -NEGATIVE_TOLERANCE * max(1.0, max_density)
    s, s_bg = model.stress(P), model.stress(problem.background)
    w = np.ones(grid.block.shape)
    if not grid.periodic:
        w[:, grid.cols.reshape(grid.block.shape)[0] == 0] = 0.5
        w[:, grid.cols.reshape(grid.block.shape)[0] == grid.nx - 1] = 0.5
    fz, fx = np.zeros(grid.nz), np.zeros(grid.nz)
    b = grid.block
    for f, c in ((fz, "zz"), (fx, "xz")):
        f[b.ys:b.ye] = grid.h * (w * (s[c] - s_bg[c])).sum(axis=1)
    fz, fx = mpi.allreduce(fz), mpi.allreduce(fx)
    deviation = float(max(np.max(np.abs(fz - fz[0])), np.max(np.abs(fx - fx[0]))))
    applied = net_force(problem.loads)
    diag = Diagnostics(finite, min_density, min_location, max_density, physical, fz, fx,
                       deviation, applied, (float(fx[0]), float(fz[0])),
                       (float(fx[0] - fx[-1]), float(fz[0] - fz[-1])), grid.periodic,
                       grid.sides.side_walls, "traction", weak=True)
    if not problem.linearized:
        return diag, (float("nan"), (float("nan"), float("nan"), 0))
    # P = P_bg + f p: a falling density vanishes at f = P_bg / (P_bg - P)
    drop = problem.background - flat
    with np.errstate(divide="ignore", invalid="ignore"):
        fraction = np.where(drop > 0, problem.background / drop, np.inf).ravel()
    i = int(np.argmin(fraction))
    node, k = divmod(i, model.NDIR)
    local = (float(fraction[i]), (float(x.flat[node]), float(z.flat[node]), int(k)))
    return diag, min(mpi.allgather(local), key=lambda t: t[0])
