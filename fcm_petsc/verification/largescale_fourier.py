"""The large-scale equations solved one Fourier mode at a time: reference solutions.

:func:`slab_modes` solves an x-periodic slab (traction top, open bottom) per mode, by the
orthonormalised marching of :mod:`.exact`; :func:`halfspace_stress` gives the stress under a
Gaussian load on a half-space from the modes that decay downwards.  They check the PETSc
solve of the large-scale equations and predict the double peak and the tilt of the
anisotropic families (``docs/constitutive.md``).  numpy only.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from ..largescale.boundaries import bottom_condition, top_rows
from ..largescale.constants import companion
from ..largescale.expansion import Expansion, large_scale_stress
from .exact import expm


def slab_modes(
    exp: Expansion,
    kappa: np.ndarray,
    z: np.ndarray,
    depth: float,
    top_values: np.ndarray,
    bottom: Literal["exact", "reconstruct"] = "exact",
) -> np.ndarray:
    """Large-scale solution of one slab per Fourier mode e^{iκx}: ``Y(z) = (J, dJ/dz)`` (B, Nz, 4).

    Top (z = 0): traction ``(σ_zx, σ_zz) = top_values`` (B, 2); bottom (z = depth): the open-bottom
    condition of :func:`bottom_condition` (``form=bottom``).  Two-point problem by orthonormalised
    marching of the bottom subspace (the method of fcm_petsc.exact), so decaying and growing modes
    and κ = 0 need no special case.
    """
    kappa = np.atleast_1d(np.asarray(kappa, dtype=float))
    z = np.asarray(z, dtype=float)
    BJ, Bs, Bx = bottom_condition(exp.background, exp.merge_weight, exp.merging, form=bottom)
    Cm = np.stack([companion(exp.K, exp.L, k) for k in kappa])  # (B, 4, 4)
    top = np.stack([top_rows(exp, k) for k in kappa])  # (B, 2, 4)
    bot = np.stack(
        [np.hstack([BJ + 1j * k * Bx, np.zeros((2, 2))]) + Bs @ top_rows(exp, k) for k in kappa]
    )
    rho = float(np.max(np.abs(np.linalg.eigvals(Cm).real), initial=0.0))
    n = max(1, int(math.ceil(rho * depth / 2.0)))
    h = depth / n
    step = expm(-h * Cm)
    Bn = kappa.size
    # start: null space of the bottom rows
    start = np.linalg.svd(bot)[2][:, 2:, :].conj().transpose(0, 2, 1)  # (B, 4, 2)
    Y = np.empty((n + 1, Bn, 4, 2), dtype=complex)
    R = np.empty((n, Bn, 2, 2), dtype=complex)
    cur = np.linalg.qr(start)[0]
    Y[n] = cur
    for j in range(n - 1, -1, -1):
        q, r = np.linalg.qr(step @ cur)
        Y[j], R[j] = q, r
        cur = q
    c = np.empty((n + 1, Bn, 2), dtype=complex)
    c[0] = np.linalg.solve(top @ Y[0], np.asarray(top_values, dtype=complex)[..., None])[..., 0]
    for j in range(n):
        c[j + 1] = np.linalg.solve(R[j], c[j][..., None])[..., 0]
    jn = np.clip(np.ceil(z / h - 1e-12).astype(int), 0, n)
    dz = z - jn * h
    base = np.einsum("jbik,jbk->bji", Y[jn], c[jn])
    prop = expm(Cm[:, None] * dz[None, :, None, None])
    return np.einsum("bzik,bzk->bzi", prop, base)


def halfspace_stress(
    exp: Expansion,
    x: np.ndarray,
    z: np.ndarray,
    width: float,
    load_width: float = 1.0,
    force: float = 1.0,
    angle_deg: float = 90.0,
    x0: float | None = None,
) -> np.ndarray:
    """Stress perturbation ``σ[iz, ix, a, b]`` of the large-scale system on an x-periodic half-space.

    Gaussian surface load (standard deviation ``load_width``, period ``width``, unit integral;
    ``angle_deg`` 90 = normal, force ``F (cos α, sin α)`` in (x, z)), traction surface, and per
    Fourier mode only the two roots decaying downwards (``Re s < 0``); raises ``ValueError`` where
    there are not two (the downward problem is ill-posed, e.g. families A, B with q > 1).  The κ = 0
    mode carries the mean traction (for K = 0 only its stress is defined).  For the double-peak and
    tilt predictions; the bottom is taken to be infinitely far.
    """
    x = np.asarray(x, dtype=float)
    z = np.asarray(z, dtype=float)
    x0 = width / 2 if x0 is None else x0
    a = math.radians(angle_deg)
    Fv = force * np.array([math.cos(a), math.sin(a)])
    mmax = int(math.ceil(math.sqrt(2 * 36.0) * width / (2 * math.pi * load_width)))  # e^{-36} cut
    kap = 2 * math.pi * np.arange(1, mmax + 1) / width
    coef = 2 * np.exp(-0.5 * (kap * load_width) ** 2 - 1j * kap * x0) / width
    Cm = np.stack([companion(exp.K, exp.L, k) for k in kap])
    s, V = np.linalg.eig(Cm)
    idx = np.argsort(s.real, axis=-1)[:, :2]
    s2 = np.take_along_axis(s, idx, axis=-1)  # (B, 2)
    V2 = np.take_along_axis(V, idx[:, None, :], axis=-1)  # (B, 4, 2)
    if np.any(s2.real >= 0):
        raise ValueError(
            "fewer than two modes decay downwards: the half-space problem is ill-posed"
        )
    T = np.stack([top_rows(exp, k) for k in kap])  # (B, 2, 4)
    amp = np.linalg.solve(T @ V2, coef[:, None] * Fv[None, :])  # (B, 2)
    Ez = np.exp(s2[:, :, None] * z[None, None, :])  # (B, 2, Nz)
    Y = np.einsum("bij,bj,bjz->bzi", V2, amp, Ez)  # (B, Nz, 4): J, J'
    ph = np.exp(1j * np.outer(kap, x))  # (B, Nx)
    Jx = np.real(np.einsum("bx,bzd->zxd", ph, Y[..., :2]))
    dz = np.real(np.einsum("bx,bzd->zxd", ph, Y[..., 2:]))
    dx = np.real(np.einsum("bx,bzd->zxd", 1j * kap[:, None] * ph, Y[..., :2]))
    sig = large_scale_stress(Jx, np.stack([dx, dz], axis=-2), exp)
    F0 = Fv / width  # mean (σ_zx, σ_zz)
    if np.max(np.abs(exp.K)) > 1e-12:
        J0 = np.linalg.solve(exp.K[1], F0)
        sig0 = np.einsum("abc,c->ab", exp.K, J0)
    else:
        dJ0 = np.linalg.solve(exp.L[1, :, 1, :], F0)
        sig0 = np.einsum("abd,d->ab", exp.L[:, :, 1, :], dJ0)
    return sig + sig0


def slab_response(exp: Expansion, x: np.ndarray, z: np.ndarray, width: float, depth: float,
                  loads, bottom: Literal["exact", "reconstruct"] = "exact"
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The large-scale solution ``J`` (Nz, Nx, 2) and ``∇J`` (Nz, Nx, 2, 2; ``[..., c, d] =
    ∂_c J_d``) at the points ``x`` × ``z`` of an x-periodic slab of ``width`` and ``depth``
    (traction surface, open bottom), summed over the Fourier modes of Gaussian ``loads``
    (objects with ``x``, ``force``, ``angle`` in degrees, ``width``; the sum cut where the
    omitted weight is below 1e-15, as :func:`.exact.fourier_cutoff`)."""
    from .exact import fourier_cutoff
    x, z = np.asarray(x, dtype=float), np.asarray(z, dtype=float)
    sigma = min((ld.width for ld in loads), default=1.0) or 1.0
    kap = 2 * np.pi * np.arange(fourier_cutoff(width, sigma) + 1) / width
    top = np.zeros((kap.size, 2), dtype=complex)
    for ld in loads:
        a = math.radians(ld.angle)
        coef = np.exp(-0.5 * (kap * ld.width) ** 2 - 1j * kap * ld.x) / width
        coef[1:] *= 2                              # the real part of ± κ together
        top += ld.force * coef[:, None] * np.array([math.cos(a), math.sin(a)])
    Y = np.concatenate([slab_modes(exp, kap[s:s + 256], z, depth, top[s:s + 256], bottom)
                        for s in range(0, kap.size, 256)])
    ph = np.exp(1j * np.outer(kap, x))
    J = np.real(np.einsum("bx,bzd->zxd", ph, Y[..., :2]))
    dz = np.real(np.einsum("bx,bzd->zxd", ph, Y[..., 2:]))
    dx = np.real(np.einsum("bx,bzd->zxd", 1j * kap[:, None] * ph, Y[..., :2]))
    return J, np.stack([dx, dz], axis=-2)
