"""A stalled multigrid linear solve fails after -fcm_ksp_stagnation_its, not -ksp_max_it."""
from types import SimpleNamespace

import numpy as np
import pytest
from petsc4py import PETSc

from fcm_petsc.chains import geometry, multigrid
from fcm_petsc.solve import newton
from fcm_petsc.chains.lattice import Lattice
from fcm_petsc.chains.problem import Problem
from fcm_petsc.errors import SolveError
from fcm_petsc.chains.solver import solve
from fcm_petsc.solve.stagnation import (FINISH_LINEAR, FINISH_PREDICTED, StagnationTest,
                                  finishing_goal)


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
    ours, petscs = (solve(problem, lat, {"fcm_ksp_stagnation_its": w, "fcm_ksp_finish": "0"})
                    for w in ("25", "0"))
    assert ours.stats.converged and petscs.stats.converged
    assert ours.stats.linear_iterations_per_step == petscs.stats.linear_iterations_per_step
    U, V = (lat.owned_array(s.U) for s in (ours, petscs))
    assert np.array_equal(U, V)      # the same iterations in the same order: bit for bit


def previous_for(last: float, predicted: float) -> float:
    """The residual before ``last`` for which the quadratic prediction is ``predicted``."""
    return (last ** 3 / predicted) ** 0.5


def test_a_finishing_goal_only_where_the_quadratic_prediction_ends_the_solve():
    target = 1e-10                      # rtol 1e-10 of a first residual 1
    goal = FINISH_LINEAR * target
    # |F| 1e-2 -> 1e-5: C = 0.1, next ~1e-11, below the target: held to 0.4 of it
    assert finishing_goal(1.0, 1e-2, 1e-5, 1e-10, 1e-12) == pytest.approx(goal)
    # 1e-2 -> 1e-4 (C = 1): next ~1e-8, far above: Eisenstat-Walker alone
    assert finishing_goal(1.0, 1e-2, 1e-4, 1e-10, 1e-12) == 0.0
    # at the edge: predicted = FINISH_PREDICTED x target just below and just above it
    last = 1e-5
    previous = previous_for(last, FINISH_PREDICTED * target)
    assert finishing_goal(1.0, previous * (1 + 1e-9), last, 1e-10, 1e-12) == pytest.approx(goal)
    assert finishing_goal(1.0, previous * (1 - 1e-9), last, 1e-10, 1e-12) == 0.0
    assert finishing_goal(1.0, 1e-2, 1e-11, 1e-10, 1e-12) == 0.0     # already converged
    # a goal more than 1e8 below the residual is not asked of a linear solve
    assert finishing_goal(1.0, 1e-12, 1e-1, 1e-10, 1e-12) == 0.0
    assert finishing_goal(1e-6, 1e-9, 1e-12, 1e-10, 1e-13) == pytest.approx(0.4e-13)  # atol


class _Tolerances:
    """What the KSP test reads of a KSP: rtol, atol, dtol, max_it."""
    def __init__(self, rtol: float):
        self.rtol = rtol

    def getTolerances(self):
        return self.rtol, 1e-50, 1e5, 200


@pytest.mark.parametrize("window", [25, 0])
def test_a_goal_ends_a_linear_solve_at_it_neither_sooner_nor_later(window):
    reason = PETSc.KSP.ConvergedReason
    test = StagnationTest(window)
    loose, tight = _Tolerances(1e-2), _Tolerances(1e-8)
    assert test(loose, 0, 1.0) == reason.CONVERGED_ITERATING
    assert test(loose, 1, 5e-3) == reason.CONVERGED_RTOL      # rtol 1e-2 met
    test.goal = 1e-4
    for ksp in (loose, tight):
        assert test(ksp, 0, 1.0) == reason.CONVERGED_ITERATING
        assert test(ksp, 1, 5e-3) == reason.CONVERGED_ITERATING   # held past a loose rtol
        assert test(ksp, 2, 5e-5) == reason.CONVERGED_RTOL        # ended before a tight one


def test_the_finishing_goal_keeps_the_solution_and_never_adds_newton_steps(monkeypatch):
    """Nonlinear normal-load scenes: with the goal the same solution (both to the solver's
    tolerance) in no more Newton steps; the goal is set at some step of each."""
    loads = (SimpleNamespace(x=8.0, force=3.0, angle=70.0, width=1.0),)
    problem = Problem(np.ones(6), 1.0, True, False, "traction", loads)
    goals = []

    def recorded(*args):
        goals.append(finishing_goal(*args))
        return goals[-1]
    monkeypatch.setattr(newton, "finishing_goal", recorded)
    for h in (0.25, 0.125):
        lat = lattice(16.0, 8.0, h)
        goals.clear()
        on = solve(problem, lat, {"fcm_ksp_finish": "1"})
        assert any(goals)
        off = solve(problem, lat, {"fcm_ksp_finish": "0"})
        assert on.stats.converged and off.stats.converged
        assert on.stats.newton_iterations <= off.stats.newton_iterations
        U, V = (lat.owned_array(s.U) for s in (on, off))
        # both within rtol 1e-10 of the residual: densities ~1 agree far below 1e-7
        assert np.max(np.abs(U - V)) < 1e-7


def test_a_finishing_step_keeps_the_coarse_operators(monkeypatch):
    """With ``-fcm_mg_coarse_lag 2`` a solve's coarse operators are due at Newton steps 0, 2,
    ...; the fine solve's step 2 has a finishing goal at a residual far below 1e-3 of its
    start (KEEP_COARSE_RESIDUAL), so it keeps step 0's: one rebuild on the fine lattice with
    the goal, two without (``-fcm_ksp_finish 0``, which takes a fourth Newton step), to the
    same solution."""
    loads = (SimpleNamespace(x=32.0, force=1.0, angle=90.0, width=1.0),)
    problem = Problem(np.ones(6), 1.0, True, False, "traction", loads)
    lat = lattice(64.0, 32.0, 0.5)
    rebuilds = []
    update = multigrid.LatticeMultigrid.update

    def counted(self, X, J, pc):
        rebuilds.append(self.levels[-1].lattice.unknowns)
        update(self, X, J, pc)
    monkeypatch.setattr(multigrid.LatticeMultigrid, "update", counted)
    runs, fine_rebuilds = {}, {}
    for finish in ("1", "0"):
        rebuilds.clear()
        runs[finish] = solve(problem, lat, {"fcm_ksp_finish": finish, "fcm_mg_coarse_lag": "2"})
        assert runs[finish].stats.converged
        fine_rebuilds[finish] = rebuilds.count(lat.unknowns)
    on, off = runs["1"], runs["0"]
    assert (on.stats.newton_iterations, off.stats.newton_iterations) == (3, 4)
    assert (fine_rebuilds["1"], fine_rebuilds["0"]) == (1, 2)
    U, V = (lat.owned_array(s.U) for s in (on, off))
    assert np.max(np.abs(U - V)) < 1e-7     # both within rtol 1e-10 of the residual
