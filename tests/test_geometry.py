"""Lattice geometry (numpy only): sizes, coordinates, upstream nodes."""
import numpy as np
import pytest

from fcm_petsc.chains import geometry
from fcm_petsc.physics import model


def test_sizes_follow_the_conventions():
    assert geometry.lattice_shape(60.0, 30.0, 0.25, False) == (140, 241)
    assert geometry.lattice_shape(60.0, 30.0, 0.25, True) == (140, 240)


@pytest.mark.parametrize("k", range(6))
def test_upstream_node_is_one_spacing_back_along_the_chain(k):
    h = 0.5
    nz, nx = 7, 9
    x, z = geometry.node_coordinates(nz, nx, h)
    j, i = np.meshgrid(np.arange(1, nz - 1), np.arange(1, nx - 1), indexing="ij")
    dj, di = geometry.upstream_offsets(k, j % 2)
    ux, uz = x[j + dj, i + di], z[j + dj, i + di]
    n = model.DIRECTIONS[k]
    # coordinates up to 4: round-off only (measured 4.4e-16)
    assert np.allclose(ux, x[j, i] - h * n[0], rtol=0, atol=1e-13)
    assert np.allclose(uz, z[j, i] - h * n[1], rtol=0, atol=1e-13)


def test_lattice_interpolation_of_a_row_slab_with_six_chains_is_exact_for_affine_fields():
    h, nz, nx = 0.5, 9, 11
    x, z = geometry.node_coordinates(nz, nx, h)
    field = np.stack([2 * x - 3 * z + k for k in range(6)], axis=-1)
    rows = slice(3, 7)
    rng = np.random.default_rng(0)
    px = rng.uniform(0.5, 4.5, 40)
    pz = rng.uniform(3, 6, 40) * h * geometry.ROW_FACTOR
    got = geometry.lattice_interpolate(field[rows], px, pz, h, False, first_row=3)
    want = np.stack([2 * px - 3 * pz + k for k in range(6)], axis=-1)
    # barycentric weights summing to one: round-off of values up to 10 (measured 1.8e-15)
    assert np.allclose(got, want, rtol=0, atol=1e-12)
    outside = geometry.lattice_interpolate(field[rows], np.array([1.0]), np.array([0.0]), h, False,
                                           first_row=3)
    assert np.isnan(outside).all()
