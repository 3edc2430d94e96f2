"""Force balance row by row with the traction surface.

The lattice scheme is conservative: summing the residual of row j against n_k telescopes, so
on an x-periodic slab h Σ_i (σ - σ_bg) over every row equals the applied force up to a row
sum of the residual the solver leaves (snes_atol 1e-12, linear solves to 1e-12) and
round-off: asserted at 1e-9 (measured <= 1e-13), far below any discretisation error.  With
open sides the walls take force: the tangential load's σ_xx reaches them (a 1/x tail, as in
elasticity) and ∫σ_xz dx decays with depth.  That loss is a property of the finite domain, not of the scheme:
it does not shrink under refinement but falls as the walls move away, which is asserted.
"""
from types import SimpleNamespace

import numpy as np
import pytest
from petsc4py import PETSc

from fcm_petsc.chains import geometry
from fcm_petsc.chains.diagnostics import check
from fcm_petsc.chains.lattice import Lattice
from fcm_petsc.chains.problem import Problem
from fcm_petsc.chains.solver import solve


def row_forces(width, depth, h, periodic, angle, linearized=False):
    loads = (SimpleNamespace(x=width / 2, force=1.0, angle=angle, width=1.0),)
    nz, nx = geometry.lattice_shape(width, depth, h, periodic)
    lattice = Lattice(nz, nx, h, periodic, PETSc.COMM_WORLD)
    problem = Problem(np.ones(6), 1.0, True, linearized, "traction", loads)
    solution = solve(problem, lattice, {})
    d = check(lattice, solution.densities(), problem.background, problem.applied_force())
    return d.row_force_x, d.row_force_z, problem.applied_force()


@pytest.mark.parametrize("angle, linearized", [(90.0, False), (60.0, True), (90.0, True)])
def test_periodic_slab_conserves_force_to_round_off(angle, linearized):
    """(The nonlinear tilted load has no solution on a periodic slab: its net shear drives the
    uniform, κ = 0 part along the stress-free uniform states into the ill-posed q > 1 side.)"""
    fx, fz, (Fx, Fz) = row_forces(20.0, 6.0, 0.5, True, angle, linearized)
    assert np.max(np.abs(fz - Fz)) < 1e-9 and np.max(np.abs(fx - Fx)) < 1e-9


def test_open_sides_lose_horizontal_force_to_the_walls_not_to_the_scheme():
    depth_index = -1
    lost = {}
    for width, h in [(20.0, 0.5), (20.0, 0.25), (40.0, 0.5)]:
        fx, fz, (Fx, Fz) = row_forces(width, 5.0, h, False, 60.0, linearized=True)
        lost[width, h] = Fx - fx[depth_index]
    # refinement leaves the loss where it is (measured: 5.4 % apart; within 10 %) ...
    assert abs(lost[20.0, 0.25] - lost[20.0, 0.5]) < 0.1 * lost[20.0, 0.5]
    # ... while walls twice as far away take markedly less of it (measured 24 %)
    assert lost[40.0, 0.5] < 0.7 * lost[20.0, 0.5]
    assert 0.0 < lost[40.0, 0.5]
