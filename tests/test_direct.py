"""The direct (MUMPS LU) solve where the lattice multigrid cannot solve a linear system."""
from types import SimpleNamespace

import numpy as np
import pytest
from petsc4py import PETSc

from fcm_petsc.solve import direct
from fcm_petsc.chains import geometry
from fcm_petsc.physics import model
from fcm_petsc.files import provenance
from fcm_petsc.chains.lattice import Lattice
from fcm_petsc.chains.problem import Problem
from fcm_petsc.errors import SolveError
from fcm_petsc.chains.solver import solve

LOAD = (SimpleNamespace(x=8.0, force=1.0, angle=90.0, width=1.0),)


def lattice(width, depth, h, periodic):
    nz, nx = geometry.lattice_shape(width, depth, h, periodic)
    return Lattice(nz, nx, h, periodic, PETSc.COMM_WORLD)


def test_only_the_zero_background_grows():
    zero = Problem(np.zeros(6), 1.0, False, False, "traction", ())
    assert zero.background_grows                     # splitting alone: eigenvalue +1
    assert Problem(np.zeros(6), 1.0, True, False, "traction", ()).background_grows
    for bg in (np.ones(6), model.family_background("A", 0.5), model.family_background("B", 2.0)):
        assert not Problem(bg, 1.0, True, False, "traction", ()).background_grows


def test_a_failed_multigrid_solve_is_redone_with_lu():
    """One FGMRES iteration cannot reach ksp_rtol 1e-12: the linear solve fails, and the
    fallback solves the same system directly."""
    lat = lattice(16.0, 4.0, 0.25, True)
    problem = Problem(np.ones(6), 1.0, True, True, "traction", LOAD)
    reference = solve(problem, lat, {})
    lines = []
    fallback = solve(problem, lat, {"ksp_max_it": "1"}, log=lines.append)
    assert fallback.stats.converged and fallback.stats.direct_fallback == "MUMPS LU"
    assert any(line.startswith("direct solve: the multigrid failed") for line in lines)
    U, U_ref = (lat.owned_array(s.U) for s in (fallback, reference))
    # both solve the same linear system, the multigrid to ksp_rtol 1e-12
    assert np.max(np.abs(U - U_ref)) < 1e-10 * np.max(np.abs(U_ref))


def test_a_converging_newton_solve_is_redone_with_lu_at_the_full_load():
    """The multigrid's first linear solve fails (one iteration cannot reach ksp_rtol 1e-12)
    before Newton's residual has grown: Newton starts again at the full load with MUMPS LU
    and converges there, without load continuation, to the multigrid's solution."""
    lat = lattice(16.0, 4.0, 0.25, True)
    problem = Problem(np.ones(6), 1.0, True, False, "traction", LOAD)
    reference = solve(problem, lat, {})
    retried = solve(problem, lat, {"ksp_max_it": "1", "ksp_rtol": "1e-12",
                                   "fcm_grid_sequence": "0"})
    s = retried.stats
    assert s.converged and s.direct_fallback == "MUMPS LU" and s.direct_retry
    assert s.solves == 2 and not s.continuation
    U, U_ref = (lat.owned_array(x.U) for x in (retried, reference))
    # both converge to |F| <= snes_atol 1e-12 on a well-conditioned Jacobian
    assert np.max(np.abs(U - U_ref)) < 1e-10 * np.max(np.abs(U_ref))


def test_the_fallback_can_be_switched_off():
    lat = lattice(16.0, 4.0, 0.25, True)
    problem = Problem(np.ones(6), 1.0, True, True, "traction", LOAD)
    with pytest.raises(SolveError, match="DIVERGED_LINEAR_SOLVE"):
        solve(problem, lat, {"ksp_max_it": "1", "fcm_direct_fallback": "0"})


def test_a_factorisation_larger_than_memory_is_refused_with_its_size(monkeypatch):
    """MUMPS needs about 45 MB for the zero background on 20 x 10 at spacing 0.25; with 8 MB
    'available' it refuses after its analysis, and the message says how much it wanted."""
    monkeypatch.setattr(provenance, "available_memory_bytes", lambda: 8 * 2**20)
    loads = (SimpleNamespace(x=10.0, force=0.5, angle=90.0, width=1.0),)
    problem = Problem(np.zeros(6), 1.0, False, False, "traction", loads)
    with pytest.raises(SolveError, match=r"needs about \d+ MB per rank"):
        solve(problem, lattice(20.0, 10.0, 0.25, False), {})
