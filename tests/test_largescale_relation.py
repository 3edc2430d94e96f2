"""The large-scale relation (fcm_petsc.largescale): null vectors, symmetries, the isotropic
state in exact fractions, finite differences, the dispersion relation and the slab response
against the exact Fourier-mode solutions of the linearised model (fcm_petsc.verification.exact),
the boundary conditions against direct half-space solves.  Every tolerance says why it is what
it is; the file takes a few seconds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fcm_petsc.largescale import boundaries as lsb
from fcm_petsc.largescale import constants as lsc
from fcm_petsc.largescale import expansion as lsx
from fcm_petsc.physics import model
from fcm_petsc.verification import exact
from fcm_petsc.verification import largescale_fourier as lsf

S3 = math.sqrt(3.0)
ISO = model.isotropic_background(1.0)
ZERO = np.zeros(6)

# (label, background, merge_weight, merging)
STATES = [
    ("iso", ISO, 1.0, True),
    ("iso phi=0.5", model.isotropic_background(0.5), 0.5, True),
    ("iso phi=0.1", model.isotropic_background(0.1), 0.1, True),
    ("zero split", ZERO, 1.0, False),
] + [
    (f"{f}{q}", model.family_background(f, q), 1.0, True)
    for f in "AB"
    for q in (0.2, 0.5, 0.9, 1.5, 2.0)
]
IDS = [s[0] for s in STATES]


def exp_of(state):
    _, P, phi, mg = state
    return lsx.expansion(P, phi, mg)


# ---------------------------------------------------------------------------------------------
# the model and the null vectors
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("merging", [True, False])
@pytest.mark.parametrize("phi", [1.0, 0.3])
def test_the_model_conserves_force_for_every_state(phi, merging):
    """N S(P) = 0 for every P, the fact the expansion rests on (term by term, so to round-off
    of S ~ 10)."""
    rng = np.random.default_rng(1)
    P = rng.uniform(-1, 3, size=(4, 5, 6))
    assert (
        np.max(np.abs(np.einsum("ck,...k->...c", lsx.N_MATRIX, model.source(P, phi, merging))))
        < 1e-12
    )


@pytest.mark.parametrize("state", STATES, ids=IDS)
def test_null_vectors_and_defining_equations(state):
    e = exp_of(state)
    scale = max(1.0, np.max(np.abs(e.M)))
    tol = 1e-12 * scale**2  # products of O(scale) matrices, round-off only
    assert np.max(np.abs(lsx.N_MATRIX @ e.M)) < tol  # N M = 0
    assert np.max(np.abs(e.M @ e.V0)) < tol  # M R = 0
    np.testing.assert_allclose(lsx.N_MATRIX @ e.V0, np.eye(2), atol=tol)  # N V0 = I: J = N p
    Pi = np.eye(6) - e.V0 @ lsx.N_MATRIX
    for c in range(2):
        assert np.max(np.abs(lsx.N_MATRIX @ e.V1[c])) < tol  # w in ker N
        rhs = Pi @ (model.DIRECTIONS[:, c][:, None] * e.V0)
        np.testing.assert_allclose(e.M @ e.V1[c], rhs, atol=tol)  # M w = Π D p0
    # symmetry of the stress in (a, b)
    np.testing.assert_array_equal(e.K, e.K.transpose(1, 0, 2))
    np.testing.assert_array_equal(e.L, e.L.transpose(1, 0, 2, 3))


def test_ker_M_is_the_tangent_of_the_families():
    # d/dq of family A and B at q = 1 lie in span V0 (the uniform family is 2-dimensional)
    e = lsx.expansion(ISO)
    for t in (np.array([1, 2, 1, -1, -2, -1.0]), np.array([0, 1, 1, 0, -1, -1.0])):
        assert np.max(np.abs(e.M @ t)) < 1e-14
        np.testing.assert_allclose(e.V0 @ (lsx.N_MATRIX @ t), t, atol=1e-14)


# ---------------------------------------------------------------------------------------------
# the isotropic state and splitting alone, in exact fractions
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("phi", [1.0, 0.5, 0.1])
def test_isotropic_constants_exact_fractions_any_phi(phi):
    e = lsx.expansion(model.isotropic_background(phi), phi, True)
    # M is the circulant [-3, 2, -1, 0, -1, 2] for every φ0 (values ~1, round-off 1e-15)
    np.testing.assert_allclose(e.M[0], [-3, 2, -1, 0, -1, 2], atol=1e-14)
    assert np.max(np.abs(e.K)) < 1e-14  # third moments vanish
    np.testing.assert_allclose(e.V0, model.DIRECTIONS / 3, atol=1e-14)  # p_k = n_k·J/3
    L = e.L
    expect = {
        (0, 0, 0, 0): -9 / 16,
        (1, 1, 1, 1): -9 / 16,
        (0, 0, 1, 1): -7 / 16,
        (1, 1, 0, 0): -7 / 16,
        (0, 1, 0, 1): -1 / 16,
        (0, 1, 1, 0): -1 / 16,
        (1, 0, 0, 1): -1 / 16,
        (1, 0, 1, 0): -1 / 16,
    }
    full = np.zeros((2, 2, 2, 2))
    for k, v in expect.items():
        full[k] = v
    np.testing.assert_allclose(L, full, atol=1e-14)
    pc = lsc.paper_constants(model.isotropic_background(phi), phi, True)
    assert pc["A"] == pytest.approx(-1 / 8, abs=1e-14)
    assert pc["B"] == pytest.approx(7 / 2, abs=1e-13)
    assert pc["nu"] == pytest.approx(7 / 16, abs=1e-14)
    assert pc["E"] == pytest.approx(-23 / 128, abs=1e-14)
    assert pc["L_residual"] < 1e-14 and pc["strongly_elliptic"]
    # fast part, fractions from the sympy derivation (derivation.md)
    V1x_dx = np.array([-5 / 24, -7 / 48, -7 / 48, -5 / 24, -7 / 48, -7 / 48])
    V1z_dz = np.array([-1 / 8, -3 / 16, -3 / 16, -1 / 8, -3 / 16, -3 / 16])
    odd = S3 / 48 * np.array([0, 1, -1, 0, 1, -1])
    np.testing.assert_allclose(e.V1[0][:, 0], V1x_dx, atol=1e-14)
    np.testing.assert_allclose(e.V1[1][:, 1], V1z_dz, atol=1e-14)
    np.testing.assert_allclose(e.V1[0][:, 1], odd, atol=1e-14)
    np.testing.assert_allclose(e.V1[1][:, 0], odd, atol=1e-14)


def test_splitting_only_is_not_strongly_elliptic_and_sign_indefinite():
    pc = lsc.paper_constants(ZERO, 1.0, False)
    assert pc["A"] == pytest.approx(-1 / 4, abs=1e-14)
    assert pc["B"] == pytest.approx(-5 / 2, abs=1e-13)
    assert pc["nu"] == pytest.approx(5 / 8, abs=1e-14)
    # μ = A/2 = −1/8 and λ + 2μ = A(1 + B) = +3/8: opposite signs
    assert pc["lame_mu"] == pytest.approx(-1 / 8, abs=1e-14)
    assert pc["lame_lambda"] + 2 * pc["lame_mu"] == pytest.approx(3 / 8, abs=1e-14)
    assert not pc["strongly_elliptic"]
    ch = lsc.character(ZERO, 1.0, False)
    assert (
        ch["kind"] == "degenerate" and ch["second_order_elliptic"] and not ch["strongly_elliptic"]
    )
    # the slow manifold p = n_k·J/3 has a negative entry for every J ≠ 0
    th = np.linspace(0, 2 * np.pi, 73)
    J = np.stack([np.cos(th), np.sin(th)], axis=-1)
    p = lsx.reconstruct(J, np.zeros((73, 2, 2)), lsx.expansion(ZERO, 1.0, False))
    assert np.all(p.min(axis=-1) <= -0.5 / 3 + 1e-12)  # min_k n_k·J ≤ −cos 60° for |J| = 1


# ---------------------------------------------------------------------------------------------
# symmetries
# ---------------------------------------------------------------------------------------------
def _covariance(e, perm, Rm):
    """residuals of K, L, V0, V1 under the reflection chain k -> perm[k], vectors v -> Rm v."""
    K2 = np.einsum("ai,bj,ck,ijk->abc", Rm, Rm, Rm, e.K)
    L2 = np.einsum("ai,bj,ck,dl,ijkl->abcd", Rm, Rm, Rm, Rm, e.L)
    # p'(r) = p[perm](R r): p' = V0 J' with J' = R J  <=>  V0[perm] = V0 R ... (R = R^-1 = R^T)
    rV0 = e.V0[perm] - e.V0 @ Rm
    rV1 = np.einsum("ck,kjd->cjd", Rm, e.V1[:, perm, :]) - np.einsum("cjd,de->cje", e.V1, Rm)
    return (
        np.max(np.abs(K2 - e.K)),
        np.max(np.abs(L2 - e.L)),
        np.max(np.abs(rV0)),
        np.max(np.abs(rV1)),
    )


@pytest.mark.parametrize("q", [0.2, 0.5, 0.9, 2.0])
def test_family_B_is_mirror_symmetric_in_x(q):
    P = model.family_background("B", q)
    assert model.is_mirror_symmetric(P, model.MIRROR_X)
    e = lsx.expansion(P)
    res = _covariance(e, model.MIRROR_X, np.diag([-1.0, 1.0]))
    assert max(res) < 1e-12 * max(1.0, np.max(np.abs(e.L)))  # round-off of O(1) entries
    # odd number of x indices vanish: K_xxx, K_xzz, K_zzx (and K_zxz) are zero
    for idx in [(0, 0, 0), (0, 1, 1), (1, 1, 0), (1, 0, 1)]:
        assert abs(e.K[idx]) < 1e-13
    # the family structure: along the family dσ_xx = dσ_zz / 3, so K_xxz = K_zzz / 3 exactly
    assert e.K[0, 0, 1] == pytest.approx(e.K[1, 1, 1] / 3, rel=1e-12)


@pytest.mark.parametrize("q", [0.2, 0.5, 2.0])
def test_family_A_is_mirror_symmetric_about_the_60_degree_line(q):
    perm = np.array([(2 - k) % 6 for k in range(6)])  # θ -> 120° − θ: 0↔2, 3↔5
    n1 = model.DIRECTIONS[1]
    Rm = 2 * np.outer(n1, n1) - np.eye(2)
    np.testing.assert_allclose(model.DIRECTIONS[perm], model.DIRECTIONS @ Rm.T, atol=1e-15)
    P = model.family_background("A", q)
    assert np.max(np.abs(P[perm] - P)) == 0
    e = lsx.expansion(P)
    assert max(_covariance(e, perm, Rm)) < 1e-11 * max(1.0, np.max(np.abs(e.L)))


def test_isotropic_state_is_invariant_under_60_degree_rotation_and_inversion():
    e = lsx.expansion(ISO)
    for shift in (1, 3):
        perm = (np.arange(6) + shift) % 6
        th = shift * math.pi / 3  # n_{k+s} = Rot(−θ) n_k in the (x, z) frame
        Rm = np.array([[math.cos(th), math.sin(th)], [-math.sin(th), math.cos(th)]])
        np.testing.assert_allclose(model.DIRECTIONS[perm], model.DIRECTIONS @ Rm.T, atol=1e-15)
        assert max(_covariance(e, perm, Rm.T)) < 1e-14  # R^T: J' = R^T J(R r)


# ---------------------------------------------------------------------------------------------
# K and the nonlinear uniform family
# ---------------------------------------------------------------------------------------------
def _sigma(P):
    s = lsx.DYADS @ P if P.ndim == 1 else np.einsum("abk,...k->...ab", lsx.DYADS, P)
    return s


@pytest.mark.parametrize("fam,q", [("B", 0.5), ("B", 2.0), ("A", 0.5), ("A", 0.3), ("I", 1.0)])
def test_K_is_the_derivative_of_the_stress_along_the_uniform_family(fam, q):
    P = ISO if fam == "I" else model.family_background(fam, q)
    e = lsx.expansion(P)
    Jb = lsx.N_MATRIX @ P
    h = 1e-4
    for c in range(2):
        d = np.zeros(2)
        d[c] = h
        Up = lsx.uniform_state_with_current(Jb + d, start=P)
        Um = lsx.uniform_state_with_current(Jb - d, start=P)
        fd = (_sigma(Up) - _sigma(Um)) / (2 * h)
        # central difference: error h² |σ'''| ~ 1e-8 for these states (|σ'''| ≲ 1e2 at A 0.3)
        np.testing.assert_allclose(fd, e.K[:, :, c], atol=2e-7)


def test_uniform_state_with_current_whole_array_and_family_B():
    qs = np.array([[0.8, 0.9], [1.1, 1.25]])
    J = np.stack([np.zeros_like(qs), S3 * (1 / qs - qs)], axis=-1)  # J of B(q)
    U = lsx.uniform_state_with_current(J)
    assert U.shape == (2, 2, 6)
    assert np.max(np.abs(model.source(U, 1.0, True))) < 1e-12
    np.testing.assert_allclose(np.einsum("ck,...k->...c", lsx.N_MATRIX, U), J, atol=1e-12)
    for i in range(2):
        for j in range(2):
            np.testing.assert_allclose(U[i, j], model.family_background("B", qs[i, j]), atol=1e-11)


@pytest.mark.parametrize("phi", [1.0, 0.5])
def test_nonlinear_quadratic_terms_alpha_beta(phi):
    nl = lsc.nonlinear_constants(phi)
    assert nl["alpha"] == pytest.approx(phi / 24) and nl["beta"] == pytest.approx(phi / 12)
    assert nl["C"] == pytest.approx(-phi / 24) and nl["D"] == pytest.approx(-phi / 24)
    th = np.linspace(0, 2 * np.pi, 7)[:-1] + 0.3
    errs = []
    for eps in (0.04, 0.02):
        J = eps * np.stack([np.cos(th), np.sin(th)], axis=-1)
        U = lsx.uniform_state_with_current(J, phi)
        s = _sigma(U) - 3 / phi * np.eye(2)
        model_q = nl["alpha"] * np.einsum("...c,...c->...", J, J)[..., None, None] * np.eye(2) + nl[
            "beta"
        ] * np.einsum("...a,...b->...ab", J, J)
        errs.append(np.max(np.abs(s - model_q)))
    # σ⁰ is even in J (inversion k -> k+3), so the remainder is O(|J|⁴): factor 16 per halving
    assert errs[0] / errs[1] == pytest.approx(16, rel=0.1)
    assert errs[0] < 1e-3 * 0.04**2  # and small against the quadratic terms themselves


def test_paper_form_of_K_fits_only_near_isotropy():
    rB = [
        lsc.paper_constants(model.family_background("B", q))["K_residual"] for q in (0.5, 0.9, 0.99)
    ]
    # B has 3 independent K components, the form 2 constants: the misfit is O((1−q)²) relative
    assert rB[0] > 0.04 and rB[1] < 2e-3 and rB[2] < 2e-5
    for q in (0.99,):
        pc = lsc.paper_constants(model.family_background("B", q))
        # near q = 1 both constants tend to the linearised nonlinear ones: 2α = β = φ0/12
        assert pc["C"] == pytest.approx(-1 / 12, rel=2e-2) and pc["D"] == pytest.approx(
            -1 / 12, rel=2e-2
        )
    e = lsx.expansion(model.family_background("B", 0.5))
    # the two-constant form would need K_zzz = K_xxz + 2 K_xzx
    assert abs(e.K[1, 1, 1] - e.K[0, 0, 1] - 2 * e.K[0, 1, 0]) > 0.05 * abs(e.K[1, 1, 1])


# ---------------------------------------------------------------------------------------------
# L by a numerical Chapman–Enskog (spectral projection)
# ---------------------------------------------------------------------------------------------
def _ce_numeric(e, xi, eps):
    """σ per unit J on the slow invariant subspace of M − iε diag(n·ξ) (normalised N V = I)."""
    A = e.M - 1j * eps * np.diag(model.DIRECTIONS @ xi)
    w, V = np.linalg.eig(A)
    Vs = V[:, np.argsort(np.abs(w))[:2]]
    Vn = Vs @ np.linalg.inv(lsx.N_MATRIX @ Vs)
    return np.einsum("abk,kd->abd", lsx.DYADS, Vn)


@pytest.mark.parametrize(
    "state",
    [STATES[0], STATES[3], STATES[5], STATES[6], STATES[10], STATES[11]],
    ids=[IDS[i] for i in (0, 3, 5, 6, 10, 11)],
)
def test_L_against_numerical_chapman_enskog(state):
    e = exp_of(state)
    for xi in (np.array([1.0, 0.0]), np.array([0.0, 1.0]), np.array([0.6, -0.8])):
        errs = []
        for eps in (4e-3, 2e-3):
            p, m = _ce_numeric(e, xi, eps), _ce_numeric(e, xi, -eps)
            Lnum = (p - m) / (2j * eps)
            errs.append(np.max(np.abs(Lnum - np.einsum("c,abcd->abd", xi, e.L))))
            np.testing.assert_allclose((p + m) / 2, e.K, atol=1e-4)  # K + O(ε²)
        # central difference in ε: error O(ε²) (≤ 1e-5 observed at ε = 4e-3); allow round-off
        # of the eigen-solve (~1e-13/ε) by not testing the ratio when both are tiny
        assert errs[1] < 2e-5
        if errs[1] > 1e-9:
            assert errs[0] / errs[1] == pytest.approx(4, rel=0.15)


# ---------------------------------------------------------------------------------------------
# character
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("q", [0.2, 0.5, 0.9, 1.5, 2.0])
def test_family_B_rays_along_n4_n5(q):
    ch = lsc.character(model.family_background("B", q))
    assert ch["kind"] == "hyperbolic"
    np.testing.assert_allclose(np.sort(ch["angles_deg"]), [-30, 30], atol=1e-9)
    np.testing.assert_allclose(np.sort(ch["mu"]), [-1 / S3, 1 / S3], atol=1e-12)
    # diffusive spreading downwards for q < 1 (well posed from the top), upwards for q > 1
    assert np.all(np.array(ch["nu"]) < 0) if q < 1 else np.all(np.array(ch["nu"]) > 0)


@pytest.mark.parametrize("q", [0.2, 0.5, 0.9, 2.0])
def test_family_A_rays_symmetric_about_n4(q):
    ch = lsc.character(model.family_background("A", q))
    assert ch["kind"] == "hyperbolic"
    assert np.mean(ch["angles_deg"]) == pytest.approx(-30.0, abs=1e-9)  # mirror axis n_4
    assert 0 < -max(ch["angles_deg"]) < 10  # one ray near vertical
    assert np.all(np.array(ch["nu"]) < 0) if q < 1 else np.all(np.array(ch["nu"]) > 0)


def test_nu_matches_the_slow_roots():
    for P in (model.family_background("B", 0.5), model.family_background("A", 0.4)):
        e = lsx.expansion(P)
        ch = lsc.character(P)
        k = 1e-3
        s = lsc.dispersion(e.K, e.L, k)
        slow = s[np.argsort(np.abs(s))[:2]]
        pred = 1j * k * ch["mu"] + ch["nu"] * k * k
        for p in pred:
            # s = iκμ + νκ² + O(κ³): residual ~ κ³ (1e-9) against νκ² ~ 1e-7
            assert np.min(np.abs(slow - p)) < 1e-2 * abs(ch["nu"]).max() * k * k


# ---------------------------------------------------------------------------------------------
# dispersion relation against the exact 4x4 ODE matrix
# ---------------------------------------------------------------------------------------------
def _slow_root_error(e, k):
    ns = 4 if np.max(np.abs(e.K)) < 1e-12 else 2
    ex = np.linalg.eigvals(exact.ode_matrix(k, e.M))
    ls = lsc.dispersion(e.K, e.L, k)
    exs, lss = ex[np.argsort(np.abs(ex))[:ns]], ls[np.argsort(np.abs(ls))[:ns]]
    return max(np.min(np.abs(lss - a)) for a in exs), max(
        np.min(np.abs(lss - a)) / abs(a) for a in exs
    )


@pytest.mark.parametrize(
    "state,order",
    [
        (STATES[0], 2),
        (STATES[3], 2),
        (STATES[4 + 5 + 1], 3),
        (STATES[4 + 5 + 2], 3),
        (STATES[4 + 1], 3),
        (STATES[4 + 2], 3),
    ],
    ids=["iso", "zero", "B0.5", "B0.9", "A0.5", "A0.9"],
)
def test_dispersion_relation_converges_to_exact(state, order):
    e = exp_of(state)
    ks = [0.01, 0.005, 0.0025]
    errs = [_slow_root_error(e, k) for k in ks]
    ab = np.array([a for a, _ in errs])
    orders = np.log2(ab[:-1] / ab[1:])
    # isotropic: double root ±|κ| split at O(κ²) (abs; relative O(κ)); anisotropic: iκμ + νκ²
    # exact, error O(κ³).  Observed orders are within 0.15 of these at κ ≤ 0.01 (A0.5 is
    # pre-asymptotic above: 3.7 at κ = 0.04).
    np.testing.assert_allclose(orders, order, atol=0.2)
    rel = errs[-1][1]
    assert rel < (ks[-1] if order == 2 else 2e-4)
    if order == 2:  # exact roots ±κ ± i c κ²: c = 2/9 (isotropic), 2/3 (zero), as measured
        ex = np.linalg.eigvals(exact.ode_matrix(0.0025, e.M))
        c = 2 / 9 if state[0] == "iso" else 2 / 3
        np.testing.assert_allclose(np.sort(np.abs(ex.imag)), c * 0.0025**2, rtol=2e-2)
        np.testing.assert_allclose(np.sort(np.abs(ex.real)), 0.0025, rtol=1e-3)


def test_bottom_spectrum_is_that_of_exact_ode_matrix():
    for P in (
        model.family_background("B", 0.5),
        model.family_background("A", 0.5),
        model.family_background("B", 2.0),
    ):
        e = lsx.expansion(P)
        a = np.sort_complex(np.linalg.eigvals(exact.ode_matrix(0.0, e.M)))
        np.testing.assert_allclose(np.sort_complex(lsb.bottom_spectrum(P)), a, atol=1e-10)


# ---------------------------------------------------------------------------------------------
# boundary conditions
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "state",
    [STATES[0], STATES[3], STATES[5], STATES[10], STATES[11]],
    ids=[IDS[i] for i in (0, 3, 5, 10, 11)],
)
def test_bottom_condition_exact_at_kappa0_first_order_in_kappa(state):
    _, P, phi, mg = state
    BJ, Bs, Bx = lsb.bottom_condition(P, phi, mg, form="exact")
    res = []
    for k in (0.0, 0.02, 0.01):
        D = 20.0
        p = exact.mode_solution(k, [D], P, phi, mg, "traction", [1.0, 0.3], depth=D)[0]
        J = lsx.N_MATRIX @ p
        sig = lsx.DYADS[1] @ p
        r = BJ @ J + Bs @ sig + Bx @ (1j * k * J)
        res.append(np.linalg.norm(r) / (np.linalg.norm(BJ @ J) + np.linalg.norm(Bs @ sig)))
    assert res[0] < 1e-12  # exact at κ = 0 (round-off)
    # O(κ): the condition is first order (the leading term V0 J ≈ 0 there, so the neglected
    # O(∂²J) is relative O(κ)); measured at κ = 0.01: 4e-4 (iso) .. 2.7e-3 (zero background)
    assert res[2] < 5e-3 and res[1] / res[2] == pytest.approx(2, rel=0.25)


def test_bottom_condition_isotropic_robin_and_forms_agree():
    Z = lsb.bottom_robin(ISO)
    np.testing.assert_allclose(Z, np.diag([S3 / 6, S3 / 2]), atol=1e-14)
    np.testing.assert_allclose(
        lsb.bottom_robin(model.isotropic_background(0.5), 0.5), Z, atol=1e-14
    )
    a, b = lsb.bottom_condition(ISO, form="exact"), lsb.bottom_condition(ISO, form="reconstruct")
    for x, y in zip(a, b):
        np.testing.assert_allclose(x, y, atol=1e-14)  # K = 0: the κ = 0 solutions are J0 + z J1


def _halfspace_fd(P, side, X=60.0, h=0.002, merging=True, far=(1.0, 0.5, -0.3)):
    """Trapezoidal finite differences of diag(n_x) p' = M p on [0, X] (independent of the
    eigen-analysis): zero inflow at the wall, arbitrary inflow data at the far end."""
    sps = pytest.importorskip("scipy.sparse")
    spl = pytest.importorskip("scipy.sparse.linalg")
    M = model.source_jacobian(P, 1.0, merging)
    nx = model.DIRECTIONS[:, 0]
    m = int(round(X / h))
    x = np.linspace(0, X, m + 1)
    Al, Ar = np.diag(nx) / h + M / 2, np.diag(nx) / h - M / 2
    A = (sps.kron(sps.eye(m, m + 1, 0), -Al) + sps.kron(sps.eye(m, m + 1, 1), Ar)).tocsr()
    wall, far_node = (0, m) if side == "left" else (m, 0)
    inc_w, inc_f = ([0, 1, 5], [2, 3, 4]) if side == "left" else ([2, 3, 4], [0, 1, 5])
    B = sps.lil_matrix((6, 6 * (m + 1)))
    rhs = np.zeros(6 * m + 6)
    for i, k in enumerate(inc_w):
        B[i, 6 * wall + k] = 1.0
    for i, k in enumerate(inc_f):
        B[3 + i, 6 * far_node + k] = 1.0
        rhs[6 * m + 3 + i] = far[i]
    p = spl.spsolve(sps.vstack([A, B.tocsr()]).tocsc(), rhs).reshape(m + 1, 6)
    return x, p


@pytest.mark.parametrize(
    "label,P,merging,side,n_fast",
    [
        ("iso", ISO, True, "left", 2),
        ("iso", ISO, True, "right", 2),
        ("zero", ZERO, False, "left", 2),
        ("B0.5", model.family_background("B", 0.5), True, "left", 2),
        ("B0.5", model.family_background("B", 0.5), True, "right", 2),
        ("A0.5", model.family_background("A", 0.5), True, "right", 2),
        ("A0.5", model.family_background("A", 0.5), True, "left", 3),
        ("A0.9", model.family_background("A", 0.9), True, "left", 2),
    ],
)
def test_side_condition_against_direct_half_space_solve(label, P, merging, side, n_fast):
    sc = lsb.side_condition(P, 1.0, merging, side=side, n_fast=n_fast)
    X, h, win = 60.0, 0.002, 6.0
    x, p = _halfspace_fd(P, side, X=X, h=h, merging=merging)
    J = p @ model.DIRECTIONS
    sxx, sxz = p @ lsx.DYADS[0, 0], p @ lsx.DYADS[0, 1]
    # σ_x· is conserved exactly by the trapezoidal scheme (N M = 0)
    assert np.ptp(sxx) < 1e-10 and np.ptp(sxz) < 1e-10
    # large-scale part in the window [win, X − win], where the fast layers (rates ≥ 4.4) are
    # below e^{-26}: fit 1, x and the scheme's own discrete exponentials, extrapolate to the wall
    rates = [r.real for r in sc["rates"][: 6 - n_fast] if abs(r) > 1e-8]
    lam = [(2 / h) * np.arctanh(r * h / 2) for r in rates]
    ref = [0.0 if l < 0 else X for l in lam]
    sel = (x > win) & (x < X - win)
    xw = 0.0 if side == "left" else X
    Bm = np.vstack(
        [np.ones(sel.sum()), x[sel]] + [np.exp(l * (x[sel] - r)) for l, r in zip(lam, ref)]
    ).T
    Bw = np.array([1.0, xw] + [np.exp(l * (xw - r)) for l, r in zip(lam, ref)])
    J0 = [Bw @ np.linalg.lstsq(Bm, J[sel, c], rcond=None)[0] for c in range(2)]
    v = np.array([J0[0], J0[1], sxx.mean(), sxz.mean()])
    # observed 1e-11 .. 5e-9: sparse LU round-off amplified by the extrapolation
    assert np.max(np.abs(sc["C"] @ v)) < 1e-7 * np.linalg.norm(v)


def test_side_condition_isotropic_exact_fractions():
    left, right = lsb.side_condition(ISO, side="left"), lsb.side_condition(ISO, side="right")
    np.testing.assert_allclose(left["robin"], np.diag([-81 / 98, -1 / 2]), atol=1e-12)
    np.testing.assert_allclose(right["robin"], np.diag([81 / 98, 1 / 2]), atol=1e-12)
    assert left["fast_rates"] == pytest.approx([9.0])
    z = lsb.side_condition(ZERO, 1.0, False)
    np.testing.assert_allclose(z["robin"], np.diag([-9 / 14, -1 / 2]), atol=1e-12)
    assert z["fast_rates"] == pytest.approx([3.0])


# ---------------------------------------------------------------------------------------------
# against exact solutions of the slab
# ---------------------------------------------------------------------------------------------
def test_growth_per_doubling_of_outgoing_density_under_the_load():
    pred = -(S3 / 6) * (9 / math.pi) * math.log(2)  # −0.5732: Flamant, p_1 = n_1·J/3
    vals = []
    for W in (64.0, 128.0, 256.0):
        p = exact.periodic_response(
            np.array([W / 2]),
            np.array([0.0]),
            width=W,
            depth=W / 2,
            background=ISO,
            loads=[(W / 2, 1.0, 90.0, 1.0)],
        )[0]
        vals.append(p[1])
    d = np.diff(vals)
    errs = d - pred
    # finite-size correction O(1/W): 0.0043 then 0.0020 (halves per doubling)
    assert abs(errs[-1]) < 3e-3 and errs[0] / errs[1] == pytest.approx(2.0, rel=0.3)
    # the large-scale reconstruction gives p_1 at the load (fast part included) within 0.02
    e = lsx.expansion(ISO)
    W = 64.0
    kap = 2 * np.pi * np.arange(exact.fourier_cutoff(W, 1.0) + 1) / W
    coef = np.exp(-0.5 * kap**2 - 1j * kap * W / 2) / W
    coef[1:] *= 2
    Y = lsf.slab_modes(e, kap, np.array([0.0]), W / 2, np.stack([0 * coef, coef], axis=-1))[:, 0]
    ph = np.exp(1j * kap * W / 2)
    J = np.real(ph @ Y[:, :2])
    grad = np.stack([np.real(ph @ (1j * kap[:, None] * Y[:, :2])), np.real(ph @ Y[:, 2:])])
    assert lsx.reconstruct(J, grad, e)[1] == pytest.approx(vals[0], abs=0.02)


def _slab_errors(P, W, D, zs):
    e = lsx.expansion(P)
    x = np.arange(0, W, 0.5)
    kap = 2 * np.pi * np.arange(exact.fourier_cutoff(W, 1.0) + 1) / W
    coef = np.exp(-0.5 * kap**2 - 1j * kap * W / 2) / W
    coef[1:] *= 2
    Y = np.concatenate(
        [
            lsf.slab_modes(
                e,
                kap[s : s + 256],
                np.array(zs),
                D,
                np.stack([0 * coef[s : s + 256], coef[s : s + 256]], axis=-1),
            )
            for s in range(0, kap.size, 256)
        ]
    )
    ph = np.exp(1j * np.outer(kap, x))
    J = np.real(np.einsum("bx,bzd->zxd", ph, Y[..., :2]))
    dz = np.real(np.einsum("bx,bzd->zxd", ph, Y[..., 2:]))
    dx = np.real(np.einsum("bx,bzd->zxd", 1j * kap[:, None] * ph, Y[..., :2]))
    szz = lsx.large_scale_stress(J, np.stack([dx, dz], axis=-2), e)[..., 1, 1]
    pe = exact.periodic_response(
        x[None, :],
        np.array(zs)[:, None],
        width=W,
        depth=D,
        background=P,
        loads=[(W / 2, 1.0, 90.0, 1.0)],
    )
    se = pe @ (model.DIRECTIONS[:, 1] ** 2)
    return np.max(np.abs(szz - se), axis=1) / np.max(np.abs(se), axis=1)


def test_slab_isotropic_large_scale_vs_exact():
    zs = [10.0, 20.0, 40.0]
    err = _slab_errors(ISO, 400.0, 100.0, zs)
    # measured on 2560 × 640: 1.5e-3, 4.6e-4, 1.2e-4 (z = 10, 20, 40), slope → 2
    assert np.all(err < [2e-3, 6e-4, 1.6e-4])
    assert np.log(err[1] / err[2]) / np.log(2) > 1.7


def test_slab_family_B_large_scale_vs_exact():
    zs = [20.0, 40.0, 80.0]
    err = _slab_errors(model.family_background("B", 0.5), 400.0, 120.0, zs)
    # measured 1.5e-2, 8.2e-3, 4.7e-3; the error falls more slowly (→ z^{-1/2}: the O(κ³) term
    # of the dispersion relation, i.e. the peak positions, is the first one not captured)
    assert np.all(err < [2e-2, 1.0e-2, 6e-3])
    assert 0.4 < np.log(err[1] / err[2]) / np.log(2) < 1.1


# ---------------------------------------------------------------------------------------------
# predictions for the double peak and the tilt
# ---------------------------------------------------------------------------------------------
def _split_depth(exp_or_P, q, zlo, zhi, W, use_exact=False):
    z = np.linspace(zlo, zhi, 57)
    x = np.arange(0, W, 0.05)
    if use_exact:
        P = model.family_background("B", q)
        szz = exact.periodic_response(
            x[None, :],
            z[:, None],
            width=W,
            depth=W / 2,
            background=P,
            loads=[(W / 2, 1.0, 90.0, 1.0)],
        ) @ (model.DIRECTIONS[:, 1] ** 2)
    else:
        szz = lsf.halfspace_stress(lsx.expansion(model.family_background("B", q)), x, z, W)[
            ..., 1, 1
        ]
    i0 = np.argmin(np.abs(x - W / 2))
    dip = (szz.max(axis=1) - szz[:, i0]) / szz.max(axis=1)
    k = np.nonzero(dip >= 0.01)[0][0]  # the project's 1 % prominence rule
    return z[k - 1] + (0.01 - dip[k - 1]) * (z[k] - z[k - 1]) / (dip[k] - dip[k - 1])


def test_split_depth_family_B():
    # exact continuum split depths (1 %): 6.89 (q = 0.5), 29.37 (q = 0.8); lattice h = 0.5: 7.20, 29.5
    z_ls_5, z_ex_5 = _split_depth(None, 0.5, 5, 9, 120.0), _split_depth(
        None, 0.5, 5, 9, 120.0, True
    )
    z_ls_8 = _split_depth(None, 0.8, 25, 33, 200.0)
    assert z_ex_5 == pytest.approx(6.89, abs=0.03)
    assert z_ls_5 == pytest.approx(7.78, abs=0.03)  # first-order theory: +13 % at q = 0.5
    assert z_ls_8 == pytest.approx(29.94, abs=0.1)  # +1.9 % at q = 0.8 (0.4 % at q = 0.9)


def test_family_A_tilt_is_the_near_vertical_characteristic():
    P = model.family_background("A", 0.2)
    e, ch = lsx.expansion(P), lsc.character(P)
    W = 240.0
    x = np.arange(0, W, 0.05)
    z = np.array([20.0, 40.0])
    s = lsf.halfspace_stress(e, x, z, W)[..., 1, 1]
    off = x[np.argmax(s, axis=1)] - W / 2
    # offset grows like −μ₁ z (μ₁ = 0.170: 9.65°); grid 0.05 on a difference over 20 λ
    assert (off[1] - off[0]) / 20 == pytest.approx(-ch["mu"][0], abs=0.006)
    # and matches the measured lattice offsets (−3.49, −6.90) to 0.1 λ
    np.testing.assert_allclose(off, [-3.49, -6.90], atol=0.1)


def test_reconstruct_and_stress_whole_array():
    e = lsx.expansion(model.family_background("B", 0.5))
    rng = np.random.default_rng(0)
    J = rng.normal(size=(3, 4, 2))
    G = rng.normal(size=(3, 4, 2, 2))
    p = lsx.reconstruct(J, G, e)
    s = lsx.large_scale_stress(J, G, e)
    assert p.shape == (3, 4, 6) and s.shape == (3, 4, 2, 2)
    i, j = 2, 1
    np.testing.assert_allclose(
        p[i, j], e.V0 @ J[i, j] + e.V1[0] @ G[i, j, 0] + e.V1[1] @ G[i, j, 1]
    )
    # σ of the reconstructed densities equals the constitutive stress (definition of K and L)
    np.testing.assert_allclose(np.einsum("abk,...k->...ab", lsx.DYADS, p), s, atol=1e-13)
    # and N p = J exactly (the fast part carries no current)
    np.testing.assert_allclose(np.einsum("ck,...k->...c", lsx.N_MATRIX, p), J, atol=1e-13)
