"""Residual and Jacobian on a lattice split between ranks: the Jacobian against finite
differences of the residual, and both against the same lattice held by one rank."""
from types import SimpleNamespace

import numpy as np
import pytest
from petsc4py import PETSc

from collective import (assert_on_every_rank, global_vec, owned_part, random_field,
                        serial_twin, split_lattice)
from fcm_petsc.assembly import Discretisation
from fcm_petsc.problem import Problem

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
    # the parallel matrix is preallocated exactly, with the one-rank pattern
    info, info_serial = A.getInfo(), As.getInfo()
    assert info["nz_allocated"] == info["nz_used"] == info_serial["nz_used"], (info, info_serial)
