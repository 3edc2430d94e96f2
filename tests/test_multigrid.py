"""The lattice hierarchy: coarse lattices, interpolation exact for linear fields."""
import numpy as np
import pytest
from petsc4py import PETSc

from fcm_petsc.lattice import Lattice
from fcm_petsc.multigrid import coarse_lattice, interpolation


def interpolate(fine: Lattice, func):
    coarse = coarse_lattice(fine)
    P = interpolation(coarse, fine)
    vc = coarse.da.createGlobalVec()
    xc, zc = coarse.owned_coordinates()
    vc.setArray(np.repeat(func(xc, zc).ravel(), 6))
    vf = fine.da.createGlobalVec()
    P.mult(vc, vf)
    xf, zf = fine.owned_coordinates()
    return vf.getArray().reshape(-1, 6), func(xf, zf).ravel()


@pytest.mark.parametrize("shape", [(13, 17), (14, 18), (12, 21)])
def test_interpolation_is_exact_for_linear_fields(shape):
    fine = Lattice(*shape, 0.25, False, PETSc.COMM_WORLD)
    got, want = interpolate(fine, lambda x, z: 2 * x - 3 * z + 1)
    assert np.allclose(got, want[:, None], atol=1e-12)


def test_periodic_interpolation_keeps_depth_profiles_and_constants():
    fine = Lattice(13, 24, 0.25, True, PETSc.COMM_WORLD)
    got, want = interpolate(fine, lambda x, z: 1 + 2 * z + 0 * x)
    assert np.allclose(got, want[:, None], atol=1e-12)


def test_coarse_lattice_keeps_the_triangular_layout():
    fine = Lattice(13, 17, 0.25, False, PETSc.COMM_WORLD)
    coarse = coarse_lattice(fine)
    assert (coarse.nz, coarse.nx, coarse.h) == (7, 9, 0.5)
    assert coarse_lattice(Lattice(5, 9, 0.25, True, PETSc.COMM_WORLD)) is None  # odd period
