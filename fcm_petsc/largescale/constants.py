"""The constants of the large-scale relation: the paper's A, B (ν, E), C, D, and the character
of the large-scale equations (elliptic, parabolic, hyperbolic; their rays) state by state.

numpy only; conventions of :mod:`.expansion`.
"""

from __future__ import annotations

import math

import numpy as np

from .expansion import N_MATRIX, expansion

_D2 = np.eye(2)
_ISO_BASIS = np.stack(
    [
        np.einsum("ab,cd->abcd", _D2, _D2),
        np.einsum("ac,bd->abcd", _D2, _D2) + np.einsum("ad,bc->abcd", _D2, _D2),
    ]
)


def _paper_K_basis(nbar: np.ndarray) -> np.ndarray:
    """The two tensors of −C⟨n⟩·J δ − D(⟨n⟩_a J_b + ⟨n⟩_b J_a) per unit −C, −D: (2, 2, 2, 2)."""
    return np.stack(
        [
            np.einsum("ab,c->abc", _D2, nbar),
            np.einsum("a,bc->abc", nbar, _D2) + np.einsum("b,ac->abc", nbar, _D2),
        ]
    )


def paper_constants(
    background: np.ndarray, merge_weight: float = 1.0, merging: bool = True
) -> dict:
    """The paper's constants from the expansion.

    Gradient term: least-squares fit of ``L`` by ``A[B ∇·J δ_ab + sym ∇J]`` (Lamé λ = AB, μ = A/2,
    ``nu = B/(1+2B)``, ``E = A(1+ν)``), with ``L_residual`` = |L − fit| / |L| (0 for an
    isotropic-type state) and ``strongly_elliptic`` = μ(λ+2μ) > 0.
    Zeroth-order term: fit of ``K`` by ``−C⟨n⟩·J δ − D(⟨n⟩J + J⟨n⟩)`` with ⟨n⟩ = N P̄ (the
    background's current), ``K_residual`` = |K − fit| / |K| (nan when K = 0: C, D are then the
    nonlinear constants of :func:`nonlinear_constants`).
    """
    e = expansion(background, merge_weight, merging)
    Bm = _ISO_BASIS.reshape(2, -1).T
    (lam, mu), *_ = np.linalg.lstsq(Bm, e.L.ravel(), rcond=None)
    fitL = (Bm @ np.array([lam, mu])).reshape(e.L.shape)
    A = 2.0 * mu
    B = lam / A
    nu = B / (1.0 + 2.0 * B)
    out = dict(
        A=A,
        B=B,
        nu=nu,
        E=A * (1.0 + nu),
        lame_lambda=lam,
        lame_mu=mu,
        L_residual=float(np.linalg.norm(e.L - fitL) / np.linalg.norm(e.L)),
        strongly_elliptic=bool(mu * (lam + 2 * mu) > 0),
    )
    nbar = N_MATRIX @ e.background
    normK = np.linalg.norm(e.K)
    if normK < 1e-12 or np.linalg.norm(nbar) < 1e-12:
        out.update(C=np.nan, D=np.nan, K_residual=np.nan, nbar=nbar)
    else:
        Bk = _paper_K_basis(nbar).reshape(2, -1).T
        (mc, md), *_ = np.linalg.lstsq(Bk, e.K.ravel(), rcond=None)
        fitK = (Bk @ np.array([mc, md])).reshape(e.K.shape)
        out.update(C=-mc, D=-md, K_residual=float(np.linalg.norm(e.K - fitK) / normK), nbar=nbar)
    return out


def nonlinear_constants(merge_weight: float = 1.0) -> dict:
    """Quadratic terms of the stress of the uniform family about the isotropic state.

    ``σ⁰(J) = (3/φ0) δ + α |J|² δ + β J J + O(|J|⁴)`` with α = φ0/24, β = φ0/12 (derived exactly;
    checked by :func:`uniform_state_with_current`).  In the paper's form with ⟨n⟩ = J,
    ``−C ⟨n⟩·J δ − D(⟨n⟩J + J⟨n⟩)``: C = −α, D = −β/2 (both −φ0/24).  The two-constant form is
    exact at this order (hexagonal symmetry makes every rank-4 tensor isotropic).
    """
    phi = float(merge_weight)
    return dict(alpha=phi / 24.0, beta=phi / 12.0, C=-phi / 24.0, D=-phi / 24.0)


# ---------------------------------------------------------------------------------------------
# character of the large-scale equations
# ---------------------------------------------------------------------------------------------
def _pencil_polynomial(K: np.ndarray) -> np.ndarray:
    """Coefficients (c0, c1, c2) of det(K_x + μ K_z) = c0 + c1 μ + c2 μ² ((K_a)_bc = K_abc)."""
    Kx, Kz = K[0], K[1]
    c0, c2 = np.linalg.det(Kx), np.linalg.det(Kz)
    c1 = Kx[0, 0] * Kz[1, 1] + Kz[0, 0] * Kx[1, 1] - Kx[0, 1] * Kz[1, 0] - Kz[0, 1] * Kx[1, 0]
    return np.array([c0, c1, c2])


def character(
    background: np.ndarray, merge_weight: float = 1.0, merging: bool = True, rtol: float = 1e-9
) -> dict:
    """Type of the zeroth-order system ``∂_a(K_abc J_c) = 0`` and its characteristics.

    Plane waves ``J = r f(x + μ z)`` need ``det(K_x + μ K_z) = 0``.  Returns ``kind``
    ('hyperbolic', 'parabolic', 'elliptic', or 'degenerate' when K = 0: then the system is
    ``∂_a L_abcd ∂_c J_d = 0``), the roots ``mu``, the ray directions ``rays`` (unit vectors
    (x, z) along x + μz = const, pointing down), their angles from the vertical in degrees
    (positive towards +x), the right null vectors ``r`` (columns), and for real roots the
    second-order coefficients ``nu`` of the slow roots ``s = iκμ + ν κ² + O(κ³)`` of
    ``J ~ e^{iκx + s z}``: along each ray the field spreads like a Gaussian of variance
    ``2|ν| z`` when ν < 0 (information travels down) and is ill-posed downwards when ν > 0.
    """
    e = expansion(background, merge_weight, merging)
    K, L = e.K, e.L
    scale = np.max(np.abs(K))
    if scale < 1e-12:
        # second-order system: det(ξξL) = q(θ)|ξ|⁴; elliptic when q never vanishes, strongly
        # elliptic (Legendre–Hadamard) when η·(ξξL)η has one sign for all real ξ, η
        th = np.linspace(0.0, np.pi, 181)
        xi = np.stack([np.cos(th), np.sin(th)], axis=-1)
        Q = np.einsum("ta,tc,abcd->tbd", xi, xi, L)
        w = np.linalg.eigvalsh(0.5 * (Q + Q.transpose(0, 2, 1)))
        ell = bool(np.all(np.abs(np.linalg.det(Q)) > 1e-12))
        strong = bool(np.all(w > 0) or np.all(w < 0))
        return dict(
            kind="degenerate",
            mu=np.array([]),
            rays=np.zeros((0, 2)),
            angles_deg=np.array([]),
            r=np.zeros((2, 0)),
            nu=np.array([]),
            discriminant=0.0,
            second_order_elliptic=ell,
            strongly_elliptic=strong,
        )
    c0, c1, c2 = _pencil_polynomial(K)
    disc = c1 * c1 - 4 * c0 * c2
    if abs(disc) <= rtol * (c1 * c1 + abs(4 * c0 * c2)):
        kind = "parabolic"
    else:
        kind = "hyperbolic" if disc > 0 else "elliptic"
    mu = np.roots([c2, c1, c0]) if abs(c2) > 1e-14 * scale**2 else np.array([-c0 / c1, np.inf])
    mu = np.sort_complex(mu.astype(complex))
    rays, ang, rs, nus = [], [], [], []
    for m in mu:
        A = K[0] + m * K[1]
        _, _, vt = np.linalg.svd(A)
        r = vt[-1].conj()
        _, _, vtl = np.linalg.svd(A.T)
        lvec = vtl[-1].conj()
        rs.append(r)
        if kind != "elliptic":
            m = m.real
            t = np.array([-m, 1.0]) / math.hypot(m, 1.0)
            rays.append(t)
            ang.append(math.degrees(math.atan2(t[0], t[1])))
            Lmu = L[0, :, 0, :] + m * (L[0, :, 1, :] + L[1, :, 0, :]) + m * m * L[1, :, 1, :]
            nus.append(float(np.real(lvec @ Lmu @ r / (lvec @ K[1] @ r))))
    return dict(
        kind=kind,
        mu=mu if kind == "elliptic" else mu.real,
        rays=np.array(rays),
        angles_deg=np.array(ang),
        r=np.array(rs).T,
        nu=np.array(nus),
        discriminant=float(disc),
    )


def symbol(K: np.ndarray, L: np.ndarray, kappa: complex, s: complex) -> np.ndarray:
    """2×2 matrix ``ξ_a K_abc + ξ_a ξ_c L_abcd`` (rows b, columns c/d), ξ = (iκ, s): the large-scale
    operator on ``J ~ e^{iκx + s z}``."""
    xi = np.array([1j * kappa, s])
    return np.einsum("a,abc->bc", xi, K) + np.einsum("a,c,abcd->bd", xi, xi, L)


def companion(K: np.ndarray, L: np.ndarray, kappa: float) -> np.ndarray:
    """4×4 matrix C(κ) of ``Y' = C Y``, Y = (J, dJ/dz), for one Fourier mode e^{iκx} of the
    large-scale system ``∂_a(K_abc J_c + L_abcd ∂_c J_d) = 0`` (needs L_zbzd invertible)."""
    ik = 1j * kappa
    S0 = ik * K[0] + ik * ik * L[0, :, 0, :]
    S1 = K[1] + ik * (L[0, :, 1, :] + L[1, :, 0, :])
    S2i = np.linalg.inv(L[1, :, 1, :])
    return np.block([[np.zeros((2, 2)), np.eye(2)], [-S2i @ S0, -S2i @ S1]])


def dispersion(K: np.ndarray, L: np.ndarray, kappa: float) -> np.ndarray:
    """The four roots s (sorted by real part) of det(symbol) = 0: z-rates of ``J ~ e^{iκx + s z}``."""
    return np.sort_complex(np.linalg.eigvals(companion(K, L, kappa)))
