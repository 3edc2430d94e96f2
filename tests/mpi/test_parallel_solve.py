"""A nonlinear solve on a split lattice against the same solve on one rank, in one process.

The one-rank solve runs on ``COMM_SELF`` on rank 0, which sends its statistics and field to
the others.  The smoother is pointwise Jacobi
(``mg_levels_pc_type jacobi``), so the preconditioner is the same operator however the
lattice is split; with the default block-Jacobi ILU the smoother depends on the split and
so may the counts (measured on a 41 x 33 lattice: 3 fine Newton steps on one rank, 4 on
two).  Everything else is the default: grid sequencing, Eisenstat-Walker, multigrid.
"""
from types import SimpleNamespace

import numpy as np
import pytest
from petsc4py import PETSc

from collective import from_rank_zero, gather_blocks, serial_twin, split_lattice
from fcm_petsc.chains.problem import Problem
from fcm_petsc.chains.solver import solve

# (nz, nx) at spacing 0.25 and the scene per split; each rank owns >= 3 nodes of the lattice
# of spacing 1 (the grid-sequencing solve's coarse level), so both hierarchies are the same;
# a periodic lattice coarsens only with an even period
SHAPES = {"rows": (49, 25), "columns": (17, 64), "both": (41, 33)}
SCENES = {  # surface, periodic sides, load angle, scheme
    "rows": ("traction", False, 80.0, "second-order"),
    "columns": ("traction", True, 90.0, "second-order"),
    "both": ("inflow", False, 70.0, "positive"),
}
OPTIONS = {"mg_levels_pc_type": "jacobi"}


def solved(lattice, surface, angle, scheme):
    width = lattice.nx * lattice.h
    loads = (SimpleNamespace(x=0.45 * width, force=1.0, angle=angle, width=1.0),)
    problem = Problem(np.ones(6), 1.0, True, False, surface, loads)
    return solve(problem, lattice, OPTIONS, scheme=scheme)


def test_same_newton_and_linear_iterations_as_on_one_rank(split):
    surface, periodic, angle, scheme = SCENES[split]
    L = split_lattice(split, SHAPES, periodic=periodic)
    par = solved(L, surface, angle, scheme)

    def one_rank():
        solution = solved(serial_twin(L), surface, angle, scheme)
        return solution.stats, solution.densities()

    ser, P_serial = from_rank_zero(one_rank)
    assert par.stats.multigrid == ser.multigrid
    assert len(par.stats.levels) == len(ser.levels) == 2      # grid sequencing once
    for p, s in zip(par.stats.levels, ser.levels):
        assert p.converged and s.converged
        assert p.newton_iterations >= 2       # nonlinear: more than one Newton step
        assert (p.newton_iterations, p.linear_iterations_per_step) == \
            (s.newton_iterations, s.linear_iterations_per_step)
        # the same iterates up to round-off: the residual norms differ by round-off of |F_0|
        # (measured <= 1.6e-15 with |F_0| ~ 1.5), also where they fall to 1e-14
        diff = np.abs(np.subtract(p.residual_history, s.residual_history))
        assert np.max(diff) < 1e-13 * s.residual_history[0], diff
    # the same iterates give the same field up to round-off (measured <= 1.9e-15 relative;
    # far below the solver tolerance, so a parallel mistake cannot hide in it)
    P = gather_blocks(L, par.densities())
    assert np.max(np.abs(P - P_serial)) < 1e-12 * np.max(np.abs(P))
