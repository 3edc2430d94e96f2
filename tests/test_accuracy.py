"""Observed order of the scheme against the exact linearised solution (p4pdes style).

A ``linearize = true`` response on an x-periodic slab is compared, node by node, with the
Fourier-sum solution of :mod:`fcm_petsc.verification.exact` on three grids; the scheme is second-order
(trapezoidal integration along exact characteristics), so the order between the two finest
must be at least 1.8.  Traction is well posed on the periodic slab (the κ = 0 mode is a
linear-in-depth drift along stress-free uniform states, condition number ~3.8 × depth), so it
is tested the same way.
"""
from types import SimpleNamespace

import numpy as np
import pytest
from petsc4py import PETSc

from fcm_petsc.verification import exact
from fcm_petsc.chains import geometry
from fcm_petsc.chains.lattice import Lattice
from fcm_petsc.chains.problem import Problem
from fcm_petsc.chains.solver import solve

WIDTH, DEPTH = 16.0, 4.0


def max_error(surface, angle, h):
    loads = (SimpleNamespace(x=6.0, force=1.0, angle=angle, width=1.0),)
    nz, nx = geometry.lattice_shape(WIDTH, DEPTH, h, True)
    lattice = Lattice(nz, nx, h, True, PETSc.COMM_WORLD)
    problem = Problem(np.ones(6), 1.0, True, True, surface, loads)
    solution = solve(problem, lattice, {})
    x, z = lattice.owned_coordinates()
    p_exact = exact.periodic_response(
        x, z, width=WIDTH, depth=(nz - 1) * h * geometry.ROW_FACTOR, background=np.ones(6),
        merge_weight=1.0, merging=True, surface=surface, loads=loads)
    return np.max(np.abs(lattice.owned_array(solution.U) - p_exact))


@pytest.mark.parametrize("surface", ["inflow", "traction"])
@pytest.mark.parametrize("angle", [90.0, 60.0])
def test_second_order_against_exact_linearised_solution(surface, angle):
    e = [max_error(surface, angle, h) for h in (0.5, 0.25, 0.125)]
    orders = np.log2(np.array(e[:-1]) / np.array(e[1:]))
    assert orders[-1] >= 1.8, (e, orders)
    assert e[-1] < 3e-3      # measured 1.4e-4 .. 2.3e-3 (max |p| 0.27 .. 1.9)
