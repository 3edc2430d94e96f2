"""The default scheme is ``positive``, and where the solution is resolved it *is* the
trapezoidal (second-order) scheme.

``positive`` raises θ above ½ only on edges where h × (upstream loss rate) > 2.  On the
exact-solution and accuracy scenes (isotropic background, loss rate 3 linearised, at most
about 3.6 under a force-1 load) every spacing of those ladders up to 0.5 has h r ≤ 2, so the
limiter must be inactive there and the answers must be the second-order ones to round-off:
the accuracy tables and the observed orders cannot move with the default.
"""
from types import SimpleNamespace

import numpy as np
import pytest
from petsc4py import PETSc

from fcm_petsc.chains import geometry
from fcm_petsc.chains.lattice import Lattice
from fcm_petsc.physics.model import NDIR
from fcm_petsc.chains.problem import Problem
from fcm_petsc.chains.numerics import SCHEMES
from fcm_petsc.scene import parse_scene
from fcm_petsc.chains.solver import solve


def test_a_scene_without_numerics_gets_the_positive_scheme():
    s = parse_scene("[domain]\nwidth = 4.0\ndepth = 2.0\nspacing = 0.5\n")
    assert s.numerics.scheme == SCHEMES[0] == "positive"


def both_schemes(width, depth, h, periodic, surface, linearized, angle, x0):
    loads = (SimpleNamespace(x=x0, force=1.0, angle=angle, width=1.0),)
    nz, nx = geometry.lattice_shape(width, depth, h, periodic)
    lattice = Lattice(nz, nx, h, periodic, PETSc.COMM_WORLD)
    problem = Problem(np.ones(NDIR), 1.0, True, linearized, surface, loads)
    return lattice, {s: solve(problem, lattice, {}, scheme=s)
                     for s in ("second-order", "positive")}


def limiter_inactive(lattice, solution) -> bool:
    """θ = ½ on every edge at the converged state (on every rank)."""
    U = lattice.to_local(solution.U, lattice.da.createLocalVec())
    local = all(np.all(np.asarray(solution.equations.discretisation.theta(U, k)[0]) == 0.5)
                for k in range(NDIR))
    return bool(lattice.da.getComm().tompi4py().allreduce(local, op=min))


@pytest.mark.parametrize("surface, angle", [("inflow", 90.0), ("traction", 90.0),
                                            ("traction", 60.0)])
@pytest.mark.parametrize("h", [0.5, 0.25])
def test_resolved_linearised_slab_is_the_second_order_answer(surface, angle, h):
    """The exact-solution scene of tests/test_accuracy.py (16 x 4 periodic slab)."""
    lattice, sol = both_schemes(16.0, 4.0, h, True, surface, True, angle, 6.0)
    assert limiter_inactive(lattice, sol["positive"])
    P2, Pp = sol["second-order"].densities(), sol["positive"].densities()
    # the same linear system to the last bit (θ = ½ taken from np.where): measured 0
    assert np.max(np.abs(Pp - P2)) <= 1e-14 * np.max(np.abs(P2))


def test_resolved_nonlinear_normal_load_is_the_second_order_answer():
    """The bench's nonlinear scene (open sides, traction, force 1) at spacing 0.25: h r is
    at most 0.92 there and 1.8 on the grid-sequencing lattice (h = 0.5), so both solves
    take the same Newton steps."""
    lattice, sol = both_schemes(20.0, 10.0, 0.25, False, "traction", False, 90.0, 10.0)
    assert limiter_inactive(lattice, sol["positive"])
    P2, Pp = sol["second-order"].densities(), sol["positive"].densities()
    # same iterates up to the order of floating-point sums (measured 2e-15 on 40 x 20)
    assert np.max(np.abs(Pp - P2)) <= 1e-12 * np.max(np.abs(P2))
    assert sol["positive"].stats.newton_iterations == sol["second-order"].stats.newton_iterations


def test_coarser_lattices_standing_in_for_a_fine_one_keep_its_limiter():
    """On the isotropic background (loss rate 3) spacing 0.5 is unlimited (h r = 1.5) and
    spacing 1 limited everywhere (θ = 2/3).  The multigrid's rediscretised levels and the
    grid-sequencing solves of a spacing-0.5 scene use θ(0.5 r): θ = ½ on them too (with their
    own h Newton from the background diverged on the spacing-1 lattice of a depth-100 scene)."""
    from fcm_petsc.chains.assembly import Discretisation
    from fcm_petsc.chains.multigrid import LatticeMultigrid
    fine = Lattice(*geometry.lattice_shape(16.0, 8.0, 0.5, False), 0.5, False, PETSc.COMM_WORLD)
    problem = Problem(np.ones(NDIR), 1.0, True, False, "traction", ())
    U = np.ones((int(np.prod(fine.ghost.shape)), NDIR))
    d = Discretisation(fine, problem, "positive")
    assert d.limiter_spacing == 0.5 and np.all(d.theta(U, 0)[0] == 0.5)
    coarse_levels = LatticeMultigrid(d, 4, 1, 10.0, 1).levels[:-1]
    assert coarse_levels and all(c.limiter_spacing == 0.5 for c in coarse_levels)
    for c in coarse_levels:
        Uc = np.ones((int(np.prod(c.lattice.ghost.shape)), NDIR))
        assert np.all(c.theta(Uc, 0)[0] == 0.5)
        own = Discretisation(c.lattice, problem, "positive")
        assert np.allclose(own.theta(Uc, 0)[0], 1.0 - 1.0 / (3.0 * c.lattice.h))
