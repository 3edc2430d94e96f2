"""A stalled multigrid linear solve fails after -fcm_ksp_stagnation_its, not -ksp_max_it."""
from types import SimpleNamespace

import numpy as np
import pytest
from petsc4py import PETSc

from fcm_petsc import geometry
from fcm_petsc.lattice import Lattice
from fcm_petsc.problem import Problem
from fcm_petsc.solver import SolveError, solve


def lattice(width, depth, h):
    nz, nx = geometry.lattice_shape(width, depth, h, False)
    return Lattice(nz, nx, h, False, PETSc.COMM_WORLD)


def test_a_stalled_solve_stops_at_a_checkpoint():
    """The zero background (chains grow along their paths) with the direct fallback off: the
    multigrid cannot solve it, and its residual stalls.  PETSc's test runs -ksp_max_it (200)
    iterations; the stagnation rule stops it at the first multiple of 25 where the residual
    has not halved."""
    loads = (SimpleNamespace(x=10.0, force=0.5, angle=90.0, width=1.0),)
    problem = Problem(np.zeros(6), 1.0, False, False, "traction", loads)
    lat = lattice(20.0, 10.0, 0.25)
    its = {}
    for window in ("25", "0"):
        with pytest.raises(SolveError, match="DIVERGED_LINEAR_SOLVE") as failed:
            solve(problem, lat, {"fcm_direct_fallback": "0", "fcm_ksp_stagnation_its": window})
        its[window] = failed.value.stats.linear_iterations
    assert its["0"] == 200
    assert its["25"] < 200 and its["25"] % 25 == 0, its


@pytest.mark.parametrize("linearized", [True, False])
def test_converging_solves_are_those_of_petscs_own_test(linearized):
    """On a scene the multigrid solves, the rule never fires and the Python test is PETSc's
    default: the same linear iterations (the linearised scene's one solve to 1e-12, or every
    fine Newton step's to its Eisenstat-Walker tolerance) and the same solution, which also
    depends on the grid-sequencing solve before them."""
    loads = (SimpleNamespace(x=8.0, force=1.0, angle=90.0, width=1.0),)
    problem = Problem(np.ones(6), 1.0, True, linearized, "traction", loads)
    lat = lattice(16.0, 8.0, 0.25)
    ours, petscs = (solve(problem, lat, {"fcm_ksp_stagnation_its": w}) for w in ("25", "0"))
    assert ours.stats.converged and petscs.stats.converged
    assert ours.stats.linear_iterations_per_step == petscs.stats.linear_iterations_per_step
    U, V = (lat.owned_array(s.U) for s in (ours, petscs))
    assert np.array_equal(U, V)      # the same iterations in the same order: bit for bit
