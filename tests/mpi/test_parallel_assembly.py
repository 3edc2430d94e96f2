"""Residual and Jacobian on a lattice split between ranks: the Jacobian against finite
differences of the residual, and both against the same lattice held by one rank."""
from types import SimpleNamespace

import numpy as np
import pytest
from petsc4py import PETSc

from collective import (assert_on_every_rank, global_vec, owned_part, random_field,
                        serial_twin, split_lattice)
from fcm_petsc.chains.assembly import Discretisation
from fcm_petsc.chains.problem import Problem

# (nz, nx) at spacing 0.5 per split; PETSc's process grid follows the aspect ratio (asserted)
SHAPES = {"rows": (25, 12), "columns": (9, 40), "both": (20, 20)}
CASES = [  # (surface, periodic, scheme): every case nonlinear (merging) and loaded
    ("traction", False, "second-order"), ("inflow", True, "positive"),
    ("traction", True, "positive"), ("traction", False, "first-order"),
]


def discretisation(lattice, surface, scheme):
    width = lattice.nx * lattice.h
    # one load near the left side, one on the right: on a column split they lie on
    # different ranks, and the Gaussians (width 0.6) reach across the rank boundaries
    loads = (SimpleNamespace(x=0.2 * width, force=1.0, angle=70.0, width=0.6),
             SimpleNamespace(x=0.6 * width, force=0.7, angle=100.0, width=0.6))
    return Discretisation(lattice, Problem(np.ones(6), 1.0, True, False, surface, loads), scheme)


@pytest.mark.parametrize("case", CASES, ids=["-".join(map(str, c)) for c in CASES])
def test_jacobian_matches_finite_differences_and_one_rank(split, case):
    surface, periodic, scheme = case
    L = split_lattice(split, SHAPES, spacing=0.5, periodic=periodic)
    d = discretisation(L, surface, scheme)
    # densities up to 4: h × loss rate reaches 4.5, so the positive scheme limits θ somewhere
    state = random_field(L, seed=7, low=0.5, high=4.0)
    direction = random_field(L, seed=8)
    X, dX, Xl = global_vec(L, state), global_vec(L, direction), L.da.createLocalVec()
    A = d.create_matrix()
    d.assemble_jacobian(L.to_local(X, Xl).copy(), A)
    Jd = A.createVecLeft()
    A.mult(dX, Jd)
    Jd = L.owned_array(Jd).reshape(-1, 6)
    eps = 1e-6

    def F(s):
        Y = X.copy()
        Y.axpy(s, dX)
        return d.residual(L.to_local(Y, Xl).copy())

    fd = (F(eps) - F(-eps)) / (2 * eps)
    scale = max(1.0, np.max(np.abs(fd)))
    # central differences of a quadratic residual are exact up to round-off ~ 1e-16/eps
    # (the positive scheme's θ has kinks; the random state keeps them away from ±eps)
    fd_error = np.max(np.abs(Jd - fd)) / scale
    assert_on_every_rank(fd_error < 1e-7, f"|J dX - finite differences| = {fd_error:.2e}")

    # one rank holding the whole lattice: the same numbers node by node
    S = serial_twin(L)
    ds = discretisation(S, surface, scheme)
    Xs = global_vec(S, state)
    Us = S.to_local(Xs, S.da.createLocalVec()).copy()
    F_serial = owned_part(L, ds.residual(Us).reshape(L.nz, L.nx, 6)).reshape(-1, 6)
    As = ds.create_matrix()
    ds.assemble_jacobian(Us, As)
    Jd_serial = As.createVecLeft()
    As.mult(global_vec(S, direction), Jd_serial)
    Jd_serial = owned_part(L, S.owned_array(Jd_serial)).reshape(-1, 6)
    F_par = d.residual(L.to_local(X, Xl).copy())
    # Every residual entry is the same arithmetic on the same (ghost-copied) values: equal to
    # the last bit.  A product row sums its entries in another order where they straddle
    # the diagonal and off-diagonal blocks of the parallel matrix: a few ulps of its terms
    # (measured <= 5e-16 relative).
    f_error = np.max(np.abs(F_par - F_serial))
    assert_on_every_rank(f_error == 0.0, f"residual differs from one rank's by {f_error:.2e}")
    jd_error = np.max(np.abs(Jd - Jd_serial)) / max(1.0, np.max(np.abs(Jd_serial)))
    assert_on_every_rank(jd_error < 1e-14, f"J dX differs from one rank's by {jd_error:.2e}")
    # the parallel matrix holds exactly this rank's pattern entries, the one-rank pattern in all
    local = A.getInfo(PETSc.Mat.InfoType.LOCAL)["nz_used"]
    assert_on_every_rank(local == sum(cols.size for _, cols in d._pattern()),
                         f"{local} entries stored for this rank's pattern")
    assert A.getInfo()["nz_used"] == As.getInfo()["nz_used"]


@pytest.mark.parametrize("periodic", [False, True])
def test_the_patterns_global_numbering_is_the_dmdas(split, periodic):
    """The patterns number dof k of node n as 6 n + k, n the node's global number
    (``Lattice.global_nodes``): PETSc's local-to-global map of the DMDA, ghosts and a
    periodic seam included."""
    L = split_lattice(split, SHAPES, spacing=0.5, periodic=periodic)
    dofs = L.global_dof(np.arange(L.global_nodes.size)[:, None], np.arange(6)).ravel()
    assert_on_every_rank(np.array_equal(dofs, L.da.getLGMap().getIndices()))


def test_reassembly_reaches_the_preconditioner(split):
    """The matrix holds its values in arrays that ``assemble_jacobian`` overwrites: a second
    assembly at another state must equal a fresh matrix there, and a block-Jacobi LU set up
    at the first state must be refactored (PETSc sees the values change)."""
    L = split_lattice(split, SHAPES, spacing=0.5, periodic=False)
    d = discretisation(L, "traction", "positive")
    Xl = L.da.createLocalVec()
    U1, U2 = (L.to_local(global_vec(L, random_field(L, seed=s, low=0.5, high=4.0)), Xl).copy()
              for s in (3, 4))
    A, fresh = d.create_matrix(), d.create_matrix()
    d.assemble_jacobian(U1, A)
    ksp = PETSc.KSP().create(comm=A.getComm())
    ksp.setOperators(A)
    ksp.setOptionsPrefix("reassembly_")
    opts = PETSc.Options()
    settings = {"reassembly_ksp_type": "preonly", "reassembly_pc_type": "bjacobi",
                "reassembly_sub_ksp_type": "preonly", "reassembly_sub_pc_type": "lu"}
    for key, value in settings.items():
        opts[key] = value
    ksp.setFromOptions()
    b = global_vec(L, random_field(L, seed=5))
    x = b.duplicate()
    ksp.solve(b, x)                                  # factorised at U1
    for key in settings:
        opts.delValue(key)
    d.assemble_jacobian(U2, A)
    d.assemble_jacobian(U2, fresh)
    Av, Fv = A.createVecLeft(), fresh.createVecLeft()
    A.mult(b, Av)
    fresh.mult(b, Fv)
    same = np.array_equal(L.owned_array(Av), L.owned_array(Fv))
    assert_on_every_rank(same, "the reassembled matrix differs from a fresh one")
    ksp.solve(b, x)
    # block Jacobi with exact blocks: D x = b on this rank's block, D the diagonal block at
    # U2.  The LU solve leaves round-off times the block's condition (measured 5e-10 and
    # 9e-13 on the two row-split ranks); a factorisation kept from U1 leaves 70-76
    # (measured by skipping the assembly's state change): 1e-6 lies between
    D = fresh.getDiagonalBlock()
    xl, r = PETSc.Vec().createWithArray(x.getArray(readonly=True), comm=PETSc.COMM_SELF), \
        D.createVecLeft()
    D.mult(xl, r)
    error = np.max(np.abs(r.getArray() - b.getArray(readonly=True))) / \
        max(1.0, np.max(np.abs(b.getArray(readonly=True))))
    assert_on_every_rank(error < 1e-6, f"block-Jacobi residual {error:.2e} after reassembly")
