"""The model's terms (numpy only): Jacobian, force balance, uniform states, stress."""
import numpy as np
import pytest

from fcm_petsc.physics import model


@pytest.mark.parametrize("merging", [False, True])
def test_source_jacobian_matches_finite_differences(merging):
    rng = np.random.default_rng(1)
    P = rng.uniform(0.2, 2.0, size=(4, 6))
    A = model.source_jacobian(P, 0.7, merging)
    eps = 1e-6
    for m in range(6):
        dP = np.zeros(6)
        dP[m] = eps
        fd = (model.source(P + dP, 0.7, merging) - model.source(P - dP, 0.7, merging)) / (2 * eps)
        # S is quadratic in P, so central differences are exact but for round-off
        # ~ |S| 1e-16 / eps (measured 6e-10)
        assert np.allclose(A[:, :, m], fd, rtol=0, atol=1e-8)


@pytest.mark.parametrize("merging", [False, True])
def test_source_conserves_force_term_by_term(merging):
    """Σ_k n_k S_k = 0 for any P: the continuum force balance ∇·σ = 0."""
    P = np.random.default_rng(2).uniform(0, 3, size=(50, 6))
    total = model.source(P, 1.0, merging) @ model.DIRECTIONS
    assert np.max(np.abs(total)) < 1e-12     # cancellation of terms ~ 10: measured 7.9e-15


def test_splitting_alone_is_supercritical():
    P = np.random.default_rng(3).uniform(0, 1, size=(10, 6))
    # each chain is lost once and fed by both neighbours, Σ S = Σ P: round-off (measured 4.4e-16)
    assert np.allclose(model.source(P, 1.0, False).sum(axis=1), P.sum(axis=1), rtol=0, atol=1e-13)


@pytest.mark.parametrize("family", ["A", "B"])
@pytest.mark.parametrize("q", [0.5, 1.0, 2.0])
def test_paper_backgrounds_are_uniform_solutions(family, q):
    P = model.family_background(family, q)
    assert model.is_uniform_solution(P, 1.0, True)
    assert not model.is_uniform_solution(P, 1.0, False)


def test_isotropic_background_and_its_stress():
    for phi in (0.1, 0.5, 1.0):
        P = model.isotropic_background(phi)
        assert model.is_uniform_solution(P, phi, True)
        s = model.stress(P)
        # six-term sums: round-off, measured <= 3.6e-16 relative
        assert np.isclose(s["xx"], 3 / phi, rtol=1e-14, atol=0)
        assert np.isclose(s["zz"], 3 / phi, rtol=1e-14, atol=0)
        assert abs(s["xz"]) < 1e-14 * s["zz"]


def test_directions_point_down_for_chains_4_and_5():
    n = model.DIRECTIONS
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0, rtol=0, atol=1e-15)   # cos, sin of 60°
    assert n[4, 1] > 0 and n[5, 1] > 0 and n[1, 1] < 0 and n[2, 1] < 0
    assert n[0, 0] == 1.0 and n[3, 0] == -1.0


@pytest.mark.parametrize("merging", [False, True])
def test_source_bands_are_the_jacobians_entries(merging):
    """source_bands holds dS_k/dP_{k+o} for the coupled offsets, and the full Jacobian has no
    other non-zero entry."""
    P = np.random.default_rng(3).uniform(0.2, 2.0, size=(5, 6))
    A = model.source_jacobian(P, 0.7, merging)
    offsets = model.COUPLED_OFFSETS[merging]
    rest = A.copy()
    for k in range(6):
        B = model.source_bands(P, k, 0.7, merging)
        for j, o in enumerate(offsets):
            assert np.array_equal(B[:, j], A[:, k, (k + o) % 6])    # the same arithmetic
            rest[:, k, (k + o) % 6] = 0.0
    assert not rest.any()
