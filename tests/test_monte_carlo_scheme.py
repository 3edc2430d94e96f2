"""The ``explicit`` scheme (θ = 0, forward Euler along the characteristic), the lattice scheme
the Monte-Carlo's ensemble mean obeys: its Jacobian against finite differences, its exact
pattern, and the uniform state as an exact discrete solution."""
from types import SimpleNamespace

import numpy as np
import pytest
from petsc4py import PETSc

from conftest import assert_jacobian_matches_finite_differences
from fcm_petsc.chains.assembly import Discretisation
from fcm_petsc.chains.lattice import Lattice
from fcm_petsc.chains.problem import Problem

LOAD = SimpleNamespace(x=2.0, force=1.0, angle=70.0, width=0.6)
CASES = [  # (surface, periodic, merging, side walls, bottom wall), on a 7 x 10 lattice
    ("traction", False, True, False, False), ("inflow", False, True, False, False),
    ("traction", True, True, False, False), ("inflow", True, False, False, False),
    ("traction", False, False, False, False), ("traction", False, True, True, True),
    ("inflow", False, True, True, False), ("traction", False, False, True, True),
]


def discretisation(surface, periodic, merging, side_walls=False, bottom_wall=False, nz=7,
                   nx=10, loads=(LOAD,), scheme="explicit"):
    lattice = Lattice(nz, nx, 0.5, periodic, PETSc.COMM_WORLD, side_walls=side_walls,
                      bottom_wall=bottom_wall)
    bg = np.ones(6) if merging else np.zeros(6)
    return Discretisation(lattice, Problem(bg, 1.0, merging, False, surface, loads), scheme)


@pytest.mark.parametrize("case", CASES)
def test_explicit_jacobian_matches_finite_differences(case):
    assert_jacobian_matches_finite_differences(discretisation(*case))


@pytest.mark.parametrize("merging, per_row", [(True, 6), (False, 4)])
def test_explicit_jacobian_holds_exactly_its_pattern(merging, per_row):
    """θ = 0: an interior row couples chain k at its node and the source's chains at the
    upstream node only (1 + 5 with merging, 1 + 3 without); a traction row k and its
    partner's couplings (1 + 5, 1 + 3)."""
    d = discretisation("traction", False, merging, nz=9, nx=12)
    A = d.create_matrix()
    L = d.lattice
    X = L.da.createGlobalVec()
    X.set(1.0)
    d.assemble_jacobian(L.to_local(X, L.da.createLocalVec()).copy(), A)
    info = A.getInfo()
    assert info["nz_used"] == sum(cols.size for _, cols in d._pattern())
    assert info["nz_used"] <= per_row * A.getSize()[0]


@pytest.mark.parametrize("surface", ["traction", "inflow"])
def test_explicit_background_without_loads_is_an_exact_discrete_solution(surface):
    d = discretisation(surface, False, True, loads=())
    L = d.lattice
    X = L.da.createGlobalVec()
    X.set(1.0)
    F = d.residual(L.to_local(X, L.da.createLocalVec()).copy())
    # S(background) = 0 and the surface data are the background's: round-off of terms ~ 3/h
    assert np.max(np.abs(F)) < 1e-13
