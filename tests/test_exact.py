"""Tests of the exact periodic-slab solutions of the linearised model (fcm_petsc.verification.exact)."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg   # the independent checks below: installed by make test, never skipped

from fcm_petsc.verification import exact
from fcm_petsc.physics.model import DIRECTIONS, family_background, source_jacobian, stress

NX, NZ = DIRECTIONS[:, 0], DIRECTIONS[:, 1]
ISO = np.ones(6)
SQRT3 = math.sqrt(3.0)

BACKGROUNDS = {
    "isotropic": ISO,
    "B1.5": family_background("B", 1.5),
    "A1.3": family_background("A", 1.3),
    "B0.7": family_background("B", 0.7),
}


def top_data(p0: np.ndarray, surface: str) -> np.ndarray:
    if surface == "inflow":
        return p0[[4, 5]]
    return np.array([p0 @ NZ**2, p0 @ (NX * NZ)])


def residuals(kappa, depth, background, surface, tv, zmax=None, n=1201):
    """Max residuals (ODE by 6th-order central differences, algebraic rows, top, bottom).

    ODE and bottom residuals are relative to max|p̂| over the sampled range."""
    A = source_jacobian(background, 1.0, True)
    zmax = depth if zmax is None else zmax
    z = np.linspace(0.0, zmax, n)
    hz = z[1] - z[0]
    p = exact.mode_solution(kappa, z, background, 1.0, True, surface, tv, depth=depth)
    scale = np.abs(p).max()
    dp = (p[6:] - 9 * p[5:-1] + 45 * p[4:-2] - 45 * p[2:-4] + 9 * p[1:-5] - p[:-6]) / (60 * hz)
    rhs = p[3:-3] @ A.T - 1j * kappa * NX * p[3:-3]
    ode = np.abs(NZ * dp - rhs)
    alg = np.abs(rhs[:, [0, 3]]).max() / scale          # horizontal rows: 0 = (A - iκN_x)p
    ode = ode[:, [1, 2, 4, 5]].max() / scale
    top = np.abs(top_data(p[0], surface) - np.asarray(tv)).max() / max(1.0, np.abs(tv).max())
    pb = exact.mode_solution(kappa, [depth], background, 1.0, True, surface, tv, depth=depth)
    bottom = np.abs(pb[0, [1, 2]]).max() / scale
    return ode, alg, top, bottom


@pytest.mark.parametrize("surface", ["inflow", "traction"])
@pytest.mark.parametrize("kappa,depth,zmax", [
    (0.0, 3.0, None), (0.0, 30.0, None), (1e-3, 30.0, None), (0.3, 8.0, None),
    (2.0, 30.0, 3.0), (40.0, 30.0, 0.5), (-2.5, 6.0, None),
])
def test_mode_satisfies_ode_and_bcs_isotropic(surface, kappa, depth, zmax):
    tv = np.array([1.0 + 0.3j, -0.7 + 0.2j])
    # sampled range shortened for large κ so that the 6th-order differences resolve the
    # oscillation (wavelength 2π√3/κ); tolerance 1e-8 is well above their truncation error
    # (measured <= 1.1e-11)
    ode, alg, top, bottom = residuals(kappa, depth, ISO, surface, tv, zmax=zmax)
    assert ode < 1e-8
    assert alg < 1e-12   # algebraic elimination is exact up to round-off (measured 1e-15)
    # the surface and bottom conditions are imposed by a well-conditioned solve (condition
    # number < 120 here, see test_condition_numbers): round-off, measured 7e-15 and 5e-37
    assert top < 1e-12
    assert bottom < 1e-12


@pytest.mark.parametrize("name", ["B1.5", "A1.3", "B0.7"])
@pytest.mark.parametrize("surface", ["inflow", "traction"])
@pytest.mark.parametrize("kappa,depth", [(0.0, 2.0), (0.7, 5.0), (3.0, 10.0)])
def test_mode_satisfies_ode_and_bcs_anisotropic(name, surface, kappa, depth):
    tv = np.array([0.5, 0.25 - 0.4j])
    ode, alg, top, bottom = residuals(kappa, depth, BACKGROUNDS[name], surface, tv, n=2001)
    assert ode < 1e-8     # truncation of the differences, as above (measured 1.7e-12)
    assert alg < 1e-12    # round-off (measured 1.1e-15)
    # round-off times the condition number of the boundary-value problem, which reaches
    # 2.2e3 (B1.5, traction, κ = 0.7, depth 5): measured top 8.6e-14, bottom 0
    assert top < 1e-10
    assert bottom < 1e-10


def test_large_kappa_deep_slab_is_finite_and_decays():
    for surface in ("inflow", "traction"):
        z = np.linspace(0, 30, 61)
        p = exact.mode_solution(300.0, z, ISO, 1.0, True, surface, (1.0, 1.0))
        assert np.all(np.isfinite(p))
        # large κ: each oblique chain decays along its characteristic at rate 3/(√3/2) = 2√3
        # per unit depth: e^{-2√3·30} = 7e-46 at the bottom (measured 1.4e-45) ...
        assert np.abs(p[-1]).max() < 1e-40
        # ... and e^{-2√3} = 0.031 at z = 1 (measured 0.031); the bound asks for at least
        # half that rate, with 10 % for the modes' prefactors
        assert np.abs(p[2]).max() < np.exp(-2 * SQRT3 * 0.5) * 1.1 * np.abs(p[0]).max()


def test_kappa_zero_isotropic_is_linear_in_depth_along_stress_free_tangent_states():
    A = source_jacobian(ISO, 1.0, True)
    D = 12.0
    z = np.linspace(0, D, 7)
    # 1e-11 below: round-off of values up to |p| = 65 (the drift over depth 12) differenced
    # over Δz = 2; measured <= 1.6e-12 (slopes), 1.5e-13 (A s, stress), 6.9e-13 (closed form)
    for tv in [(1.0, 0.0), (0.0, 1.0)]:
        p = exact.mode_solution(0.0, z, ISO, 1.0, True, "traction", tv).real
        slope = np.diff(p, axis=0) / np.diff(z)[:, None]
        np.testing.assert_allclose(slope, np.broadcast_to(slope[0], slope.shape), atol=1e-11)
        s = slope[0]
        assert np.abs(A @ s).max() < 1e-11      # uniform states of the linearisation
        st = stress(s)
        assert max(abs(st["zz"]), abs(st["xz"]), abs(st["xx"])) < 1e-11   # carry no stress
    # closed form found by this module: dp/dz = -(16/27) σ_zz n_z - (16/3) σ_xz n_x
    pz = exact.mode_solution(0.0, z, ISO, 1.0, True, "traction", (1.0, 0.0)).real
    px = exact.mode_solution(0.0, z, ISO, 1.0, True, "traction", (0.0, 1.0)).real
    np.testing.assert_allclose((pz[1] - pz[0]) / z[1], -16 / 27 * NZ, atol=1e-11)
    np.testing.assert_allclose((px[1] - px[0]) / z[1], -16 / 3 * NX, atol=1e-11)


def test_cross_check_solve_bvp():
    """One mode against scipy's collocation BVP solver on the full 6-chain system, with the
    horizontal chains eliminated independently at every z."""
    kappa, D = 1.3, 4.0
    tv = np.array([0.8 - 0.1j, 0.3 + 0.5j])
    A = source_jacobian(ISO, 1.0, True)
    L = A - 1j * kappa * np.diag(NX)                  # N_z p' = L p
    o, h = [1, 2, 4, 5], [0, 3]

    def full(y):
        po = y[:4] + 1j * y[4:]
        ph = np.linalg.solve(-L[np.ix_(h, h)], L[np.ix_(h, o)] @ po)
        p = np.zeros((6,) + po.shape[1:], dtype=complex)
        p[o], p[h] = po, ph
        return p

    def f(z, y):
        p = full(y)
        d = (L[o] @ p) / NZ[o][:, None]
        return np.vstack([d.real, d.imag])

    def bc(ya, yb):
        pa, pb = ya[:4] + 1j * ya[4:], yb[:4] + 1j * yb[4:]
        top = [pa @ NZ[o] ** 2 - tv[0], pa @ (NX[o] * NZ[o]) - tv[1]]
        res = np.array(top + [pb[0], pb[1]])
        return np.concatenate([res.real, res.imag])

    z = np.linspace(0, D, 201)
    sol = scipy.integrate.solve_bvp(f, bc, z, np.zeros((8, z.size)), tol=1e-10, max_nodes=100000)
    assert sol.success
    ref = full(sol.sol(z)).T
    p = exact.mode_solution(kappa, z, ISO, 1.0, True, "traction", tv)
    # solve_bvp's tol bounds the collocation residual, not the error: 1e-7 leaves a factor
    # 1e3 for the conditioning of the BVP (condition number ~5 here); measured 1.7e-14
    assert np.abs(p - ref).max() < 1e-7 * np.abs(ref).max()


def test_cross_check_expm_shooting():
    """κ = 0 and a small κ against plain shooting with scipy's expm (shallow slab)."""
    D = 2.5
    A = source_jacobian(ISO, 1.0, True)
    for kappa in (0.0, 0.9):
        M = exact.ode_matrix(kappa, A)
        # unknown p_o(0); rows: top (inflow: p4, p5), bottom p1, p2 of expm(M D) p_o(0)
        E = scipy.linalg.expm(M * D)
        Bsys = np.vstack([np.eye(4)[2:], E[:2]])
        po0 = np.linalg.solve(Bsys, np.array([1.0, 2.0, 0, 0], dtype=complex))
        z = np.linspace(0, D, 11)
        ref = np.array([scipy.linalg.expm(M * zz) @ po0 for zz in z])
        p = exact.mode_solution(kappa, z, ISO, 1.0, True, "inflow", (1.0, 2.0))
        # two exact methods, a shallow slab (expm of norm < 10): round-off of |p| <= 2,
        # measured 2.3e-14
        np.testing.assert_allclose(p[:, [1, 2, 4, 5]], ref, atol=1e-11)


SLAB = dict(width=20.0, depth=6.0, background=ISO, merge_weight=1.0, merging=True)


def test_linearity_in_loads_and_attribute_loads():
    x = np.linspace(0, 20, 41)[None, :]
    z = np.array([0.0, 1.0, 6.0])[:, None]
    l1, l2 = (5.0, 1.0, 75.0, 0.8), (12.0, -0.4, 110.0, 1.5)
    # 1e-13: round-off of Fourier sums of ~50 modes with |p| <= 2.4 (measured 4.7e-15); a
    # load given as an object is the same arithmetic as the tuple, hence 1e-15 (measured 0)
    for surface in ("inflow", "traction"):
        r1 = exact.periodic_response(x, z, surface=surface, loads=[l1], **SLAB)
        r2 = exact.periodic_response(x, z, surface=surface, loads=[l2], **SLAB)
        r12 = exact.periodic_response(x, z, surface=surface, loads=[l1, l2], **SLAB)
        assert r12.shape == (3, 41, 6)
        np.testing.assert_allclose(r12, r1 + r2, atol=1e-13)
        l3 = (5.0, 2.5, 75.0, 0.8)
        np.testing.assert_allclose(exact.periodic_response(x, z, surface=surface, loads=[l3],
                                                           **SLAB), 2.5 * r1, atol=1e-13)
        obj = SimpleNamespace(x=5.0, force=1.0, angle=75.0, width=0.8)
        np.testing.assert_allclose(exact.periodic_response(x, z, surface=surface, loads=[obj],
                                                           **SLAB), r1, atol=1e-15)


def test_normal_load_is_mirror_symmetric():
    x0 = 7.3
    xi = np.linspace(0, 9, 37)
    z = np.linspace(0, 6, 5)[:, None]
    mirror = [3, 2, 1, 0, 5, 4]            # reflection x → -x maps chain k to 3 - k (mod 6)
    # the Fourier sums at mirrored points: round-off of |p| <= 1.9, measured 1.4e-14
    for surface in ("inflow", "traction"):
        kw = dict(surface=surface, loads=[(x0, 1.0, 90.0, 0.7)], **SLAB)
        right = exact.periodic_response(x0 + xi, z, **kw)
        left = exact.periodic_response(x0 - xi, z, **kw)
        np.testing.assert_allclose(right, left[..., mirror], atol=1e-13)


def periodised_gaussian(x, x0, sigma, period):
    images = np.arange(-5, 6) * period
    d = x[..., None] - x0 - images
    return np.exp(-0.5 * (d / sigma) ** 2).sum(-1) / (sigma * math.sqrt(2 * math.pi))


@pytest.mark.parametrize("surface", ["inflow", "traction"])
def test_surface_data_reproduce_the_periodised_gaussian(surface):
    x = np.linspace(0, 20, 201)
    loads = [(3.0, 1.0, 60.0, 0.5), (18.0, 0.5, 100.0, 2.0)]
    p = exact.periodic_response(x, 0.0, surface=surface, loads=loads, **SLAB)
    want = sum(np.outer(periodised_gaussian(x, x0, s, 20.0),
                        exact.load_coefficients(F, a, surface)) for x0, F, a, s in loads)
    have = p[:, [4, 5]] if surface == "inflow" else np.stack(
        [stress(p)["zz"], stress(p)["xz"]], axis=1)
    # the modes kept carry all but 1e-15 of each Gaussian (fourier_cutoff): measured 1.9e-15
    np.testing.assert_allclose(have, want, atol=1e-13)


def period_integrals(p, width):
    """∫σ_zz dx, ∫σ_xz dx over one period from samples at x = i W / n (spectrally exact)."""
    st = stress(p)
    return st["zz"].mean(-1) * width, st["xz"].mean(-1) * width


def test_force_balance_traction():
    W, D = 20.0, 6.0
    x = np.arange(200) * W / 200
    z = np.array([0.0, 0.3, 1.0, 3.0, 6.0])[:, None]
    loads = [(4.0, 1.0, 60.0, 0.5), (11.0, 0.7, 90.0, 1.0), (15.0, 0.3, 120.0, 0.4)]
    p = exact.periodic_response(x[None, :], z, surface="traction", loads=loads, **SLAB)
    izz, ixz = period_integrals(p, W)
    fz = sum(F * math.sin(math.radians(a)) for _, F, a, _ in loads)
    fx = sum(F * math.cos(math.radians(a)) for _, F, a, _ in loads)
    # the κ = 0 mode carries the force exactly: round-off of the 200-point mean of
    # stresses up to ~2 (measured 2.1e-14)
    np.testing.assert_allclose(izz, fz, atol=1e-12)
    np.testing.assert_allclose(ixz, fx, atol=1e-12)


def test_inflow_transmitted_force_matches_model_md():
    """Inflow: the period integrals are conserved with depth and equal F·9/(9 + 4√3 D)
    for a normal load on the isotropic background (docs/model.md)."""
    W = 20.0
    x = np.arange(100) * W / 100
    for D in (1.0, 10.0, 30.0):
        z = np.array([0.0, D / 2, D])[:, None]
        p = exact.periodic_response(x[None, :], z, width=W, depth=D, background=ISO,
                                    surface="inflow", loads=[(5.0, 1.0, 90.0, 0.6)])
        izz, ixz = period_integrals(p, W)
        # round-off of the period mean, as above (measured 3.9e-15)
        np.testing.assert_allclose(izz, 9 / (9 + 4 * SQRT3 * D), atol=1e-12)
        np.testing.assert_allclose(ixz, 0.0, atol=1e-12)


def test_condition_numbers():
    cond = exact.bvp_condition_number
    # inflow: uniformly well conditioned (measured 1.0 .. 1.15)
    for k in (0.0, 0.1, 1.0, 100.0):
        assert cond(k, 30.0, ISO, 1.0, True, "inflow") < 2.0
    # traction, isotropic, κ = 0: well posed but the condition number grows linearly in depth
    # (measured 38.5 at depth 10, 114 at 30: ratio 2.96 for a depth ratio of 3)
    c10, c30 = (cond(0.0, d, ISO, 1.0, True, "traction") for d in (10.0, 30.0))
    assert 10 < c10 < 100 and 2.5 < c30 / c10 < 3.5
    assert cond(1.0, 30.0, ISO, 1.0, True, "traction") < 10      # κ > 0 decays: measured 4.9
    # traction, κ = 0, on the family B with q = 1.5: exponentially ill conditioned (6e15)
    assert cond(0.0, 30.0, BACKGROUNDS["B1.5"], 1.0, True, "traction") > 1e12


def test_fourier_cutoff_and_validation():
    # the cutoff's definition: the modes beyond M carry < 1e-15 of the total (measured
    # 4.1e-16), mode M itself more than 1e-16 of it (measured 1.5e-15), so M is not larger
    # than needed
    M = exact.fourier_cutoff(20.0, 0.5)
    kap = 2 * math.pi * (M + 1) / 20.0
    total = 20.0 / (0.5 * math.sqrt(2 * math.pi))      # Σ_m exp(-κ_m² σ²/2) for W ≫ σ
    assert 2 * math.exp(-0.5 * (kap * 0.5) ** 2) < 1e-15 * total
    kap = 2 * math.pi * M / 20.0
    assert 2 * math.exp(-0.5 * (kap * 0.5) ** 2) > 1e-16 * total   # and not far beyond
    with pytest.raises(ValueError, match="positive"):
        exact.periodic_response(1.0, 1.0, surface="inflow", loads=[(1.0, 1.0, 90.0, 0.0)], **SLAB)
    with pytest.raises(ValueError, match="uniform solution"):
        exact.mode_solution(1.0, [0, 1], np.array([1, 2, 1, 1, 1, 1.0]), 1.0, True, "inflow",
                            (1, 0))
    with pytest.raises(ValueError, match="surface"):
        exact.mode_solution(1.0, [0, 1], ISO, 1.0, True, "free", (1, 0))


def test_scattered_points_agree_with_grid_evaluation():
    rng = np.random.default_rng(1)
    x, z = rng.uniform(-20, 40, 300), rng.uniform(0, 6, 300)   # x outside one period too
    kw = dict(surface="traction", loads=[(5.0, 1.0, 70.0, 0.8)], **SLAB)
    scattered = exact.periodic_response(x, z, **kw)             # per-point summation path
    few = exact.periodic_response(x[:10], z[:10], **kw)          # unique-x × unique-z path
    assert scattered.shape == (300, 6)
    # two summation orders of the same modes: round-off of |p| <= 0.7 (measured 5.6e-16)
    np.testing.assert_allclose(scattered[:10], few, atol=1e-13)
