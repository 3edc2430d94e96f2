"""Exact solutions of the linearised force chain model on an x-periodic slab (numpy only).

Conventions are those of ``docs/model.md``: chain ``k`` travels along ``n_k = (n_kx, n_kz)``
(:data:`fcm_petsc.physics.model.DIRECTIONS`), ``z`` is the depth below the free surface (positive
downwards), lengths are in mean free paths λ, stresses in units with a·D·f* = 1.

The perturbation ``p = P - P_bg`` of a uniform background ``P_bg`` solves

    n_k · ∇p_k = (A p)_k,      A = dS/dP at P_bg  (:func:`fcm_petsc.physics.model.source_jacobian`)

on ``0 <= x < W`` (periodic), ``0 <= z <= D``, with

* bottom ``z = D``: ``p_1 = p_2 = 0`` (the incoming chains enter with background values);
* top ``z = 0``, ``surface="inflow"``: ``p_4``, ``p_5`` prescribed;
* top ``z = 0``, ``surface="traction"``: ``σ_zz = Σ_k n_kz² p_k`` and ``σ_xz = Σ_k n_kx n_kz p_k``
  prescribed (only chains 1, 2, 4, 5 contribute).

Method.  One Fourier mode ``p = p̂(z) e^{iκx}`` gives ``N_z p̂' = (A - iκ N_x) p̂``.  The two
horizontal chains (``k = 0, 3``, ``n_kz = 0``) obey ``(iκ n_kx - A_hh) p̂_h = A_ho p̂_o`` and are
eliminated, leaving ``p̂_o' = M(κ) p̂_o`` for the oblique chains ``o = (1, 2, 4, 5)``.  The
two-point problem is solved by *orthonormalised marching* (a Riccati-type method): the
two-dimensional subspace of solutions that satisfy the bottom condition is carried from
``z = D`` up to ``z = 0`` with matrix exponentials over steps whose exponential growth is at
most ``e^2``, re-orthonormalised (QR) after every step.  The top condition then fixes the two
coefficients, which are carried back down through the stored triangular factors (a stable,
decaying recursion).  Only matrix exponentials are used (Padé 13 with scaling and squaring),
so κ = 0, where ``M`` is nilpotent for the isotropic background (the zero eigenvalue has
Jordan blocks: the background-family tangent states carry no stress), needs no special case,
and large κ and deep slabs produce neither overflow nor loss of the decaying modes.

Gaussian loads of standard deviation ``w`` at ``x0`` are periodised and normalised to unit
integral over one period, ``g(x) = (1/W) Σ_m exp(-κ_m² w²/2) exp(iκ_m (x - x0))`` with
``κ_m = 2πm/W``; the sum is truncated where the omitted weight is below 1e-15 relative.
"""
from __future__ import annotations

import math
from typing import Any, Iterable, Sequence

import numpy as np

from ..chains.numerics import SURFACES
from ..physics.loads import inflow_coefficient
from ..physics.model import DIRECTIONS, NDIR, is_uniform_solution, source_jacobian

__all__ = [
    "HORIZONTAL",
    "OBLIQUE",
    "load_coefficients",
    "ode_matrix",
    "horizontal_matrix",
    "mode_solution",
    "periodic_response",
    "bvp_condition_number",
    "fourier_cutoff",
]

#: Horizontal chains (n_kz = 0), eliminated algebraically.
HORIZONTAL = (0, 3)
#: Oblique chains, the unknowns of the 4 × 4 ODE (in this order).
OBLIQUE = (1, 2, 4, 5)

_NX = DIRECTIONS[:, 0]
_NZ = DIRECTIONS[:, 1]
_H = list(HORIZONTAL)
_O = list(OBLIQUE)
#: Largest exponential growth factor (as a rate × step) allowed in one marching step.
_STEP_GROWTH = 2.0
#: Relative Gaussian weight that the Fourier sum may omit.
_FOURIER_TOL = 1e-15


# ---------------------------------------------------------------------------------------------
# matrices of the mode problem
# ---------------------------------------------------------------------------------------------
def _jacobian(background: Any, merge_weight: float, merging: bool) -> np.ndarray:
    P = np.asarray(background, dtype=float)
    if P.shape != (NDIR,):
        raise ValueError(f"background must be a 6-vector, got shape {P.shape}")
    if not is_uniform_solution(P, merge_weight, merging):
        raise ValueError(f"background {P.tolist()} is not a uniform solution S(P) = 0 "
                         f"(merge_weight={merge_weight}, merging={merging})")
    return source_jacobian(P, merge_weight, merging)


def horizontal_matrix(kappa: Any, A: np.ndarray) -> np.ndarray:
    """``G(κ)`` with ``p̂_h = G p̂_o`` (shape ``κ.shape + (2, 4)``), from
    ``(iκ n_hx - A_hh) p̂_h = A_ho p̂_o``; ``A`` is the 6 × 6 Jacobian."""
    k = np.asarray(kappa, dtype=float)[..., None, None]
    lhs = 1j * k * np.diag(_NX[_H]) - A[np.ix_(_H, _H)]
    rhs = np.broadcast_to(A[np.ix_(_H, _O)].astype(complex), lhs.shape[:-2] + (2, 4))
    return np.linalg.solve(lhs, rhs)


def ode_matrix(kappa: Any, A: np.ndarray) -> np.ndarray:
    """``M(κ)`` of ``p̂_o' = M p̂_o`` for the oblique chains (1, 2, 4, 5); shape
    ``κ.shape + (4, 4)``, complex.  ``A`` is the 6 × 6 Jacobian ``dS/dP``."""
    k = np.asarray(kappa, dtype=float)
    G = horizontal_matrix(k, A)
    k = k[..., None, None]
    red = A[np.ix_(_O, _O)] - 1j * k * np.diag(_NX[_O]) + A[np.ix_(_O, _H)] @ G
    return red / _NZ[_O][:, None]


def _top_rows(surface: str) -> np.ndarray:
    """Rows ``B`` (2 × 4, on the oblique unknowns) of the top condition ``B p̂_o = data``."""
    if surface == "inflow":
        return np.array([[0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)
    if surface == "traction":
        return np.stack([_NZ[_O] ** 2, _NX[_O] * _NZ[_O]])
    raise ValueError(f"surface must be one of {SURFACES}, got {surface!r}")


_BOTTOM_ROWS = np.array([[1, 0, 0, 0], [0, 1, 0, 0]], dtype=float)


# ---------------------------------------------------------------------------------------------
# batched matrix exponential (Higham 2005, Padé 13 with scaling and squaring)
# ---------------------------------------------------------------------------------------------
_PADE13 = (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
           129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
           40840800.0, 960960.0, 16380.0, 182.0, 1.0)
_THETA13 = 5.371920351148152


def expm(X: np.ndarray) -> np.ndarray:
    """Matrix exponential of a stack of square matrices (last two axes)."""
    X = np.asarray(X)
    norm = np.max(np.sum(np.abs(X), axis=-2), axis=-1)
    with np.errstate(divide="ignore"):
        s = np.where(norm > _THETA13, np.ceil(np.log2(np.maximum(norm, 1e-300) / _THETA13)), 0)
    s = s.astype(int)
    Xs = X / (2.0 ** s)[..., None, None]
    b = _PADE13
    eye = np.broadcast_to(np.eye(X.shape[-1]), X.shape)
    X2 = Xs @ Xs
    X4 = X2 @ X2
    X6 = X4 @ X2
    U = Xs @ (X6 @ (b[13] * X6 + b[11] * X4 + b[9] * X2)
              + b[7] * X6 + b[5] * X4 + b[3] * X2 + b[1] * eye)
    V = X6 @ (b[12] * X6 + b[10] * X4 + b[8] * X2) + b[6] * X6 + b[4] * X4 + b[2] * X2 + b[0] * eye
    R = np.linalg.solve(V - U, V + U)
    for i in range(int(s.max(initial=0))):
        R = np.where((s > i)[..., None, None], R @ R, R)
    return R


# ---------------------------------------------------------------------------------------------
# orthonormalised marching
# ---------------------------------------------------------------------------------------------
def _n_steps(M: np.ndarray, depth: float) -> int:
    """Number of equal steps over ``depth`` so that no mode grows by more than e^2 per step."""
    rates = np.abs(np.linalg.eigvals(M).real)
    rho = float(np.max(rates, initial=0.0))
    return max(1, int(math.ceil(rho * depth / _STEP_GROWTH)))


def _march(M: np.ndarray, depth: float, start: np.ndarray, upward: bool, n: int):
    """Carry the 2-dim solution subspace spanned by ``start`` (B, 4, 2) across the slab.

    ``upward``: from z = D to z = 0, else from 0 to D.  Returns ``(Y, R, h)`` with ``Y[j]``
    (n+1, B, 4, 2) the orthonormal bases at the nodes ``z_j = j h`` (index in depth order) and
    ``R[j]`` (n, B, 2, 2) the triangular factors: a solution ``p = Y[j] c_j`` satisfies
    ``c_j = R[j] c_{j+1}`` (upward) or ``c_{j+1} = R[j] c_j`` (downward).
    """
    h = depth / n
    step = expm(M * (-h if upward else h))
    B = M.shape[0]
    Y = np.empty((n + 1, B, 4, 2), dtype=complex)
    R = np.empty((n, B, 2, 2), dtype=complex)
    q, r = np.linalg.qr(start.astype(complex))
    cur = q
    order = range(n - 1, -1, -1) if upward else range(n)
    Y[n if upward else 0] = cur
    for j in order:
        q, r = np.linalg.qr(step @ cur)
        Y[j if upward else j + 1] = q
        R[j] = r
        cur = q
    return Y, R, h


def _solve_modes(kappa: np.ndarray, z: np.ndarray, depth: float, A: np.ndarray, surface: str,
                 top_values: np.ndarray) -> np.ndarray:
    """Mode solutions for a batch of κ (B,), at depths z (Nz,), top data (B, 2) → (B, Nz, 6)."""
    kappa = np.asarray(kappa, dtype=float)
    z = np.asarray(z, dtype=float)
    if depth <= 0:
        raise ValueError(f"depth must be positive, got {depth}")
    if z.size and (z.min() < -1e-12 * depth or z.max() > depth * (1 + 1e-12)):
        raise ValueError(f"z must lie in [0, depth={depth}], got [{z.min()}, {z.max()}]")
    M = ode_matrix(kappa, A)
    G = horizontal_matrix(kappa, A)
    n = _n_steps(M, depth)
    Bn = kappa.shape[0]
    start = np.broadcast_to(_BOTTOM_NULL, (Bn, 4, 2))
    Y, R, h = _march(M, depth, start, upward=True, n=n)
    # top condition: (B_top Y_0) c_0 = data
    c = np.empty((n + 1, Bn, 2), dtype=complex)
    c[0] = np.linalg.solve(_top_rows(surface) @ Y[0], np.asarray(top_values, dtype=complex)[..., None])[..., 0]
    for j in range(n):  # c_{j+1} = R_j^{-1} c_j, a decaying recursion
        c[j + 1] = np.linalg.solve(R[j], c[j][..., None])[..., 0]
    # each z from the node just below it (j+1), marching upward over at most one step
    jn = np.clip(np.ceil(z / h - 1e-12).astype(int), 0, n)
    dz = z - jn * h                                   # in [-h, 0]
    base = np.einsum("jbik,jbk->bji", Y[jn], c[jn])   # (B, Nz, 4) state at node jn
    prop = expm(M[:, None] * dz[None, :, None, None])  # (B, Nz, 4, 4)
    po = np.einsum("bzik,bzk->bzi", prop, base)
    out = np.empty(po.shape[:2] + (NDIR,), dtype=complex)
    out[..., _O] = po
    out[..., _H] = np.einsum("bik,bzk->bzi", G, po)
    return out


# oblique basis of the subspace allowed by the bottom condition (p_1 = p_2 = 0)
_BOTTOM_NULL = np.array([[0, 0], [0, 0], [1, 0], [0, 1]], dtype=float)


def _check_surface(surface: str) -> None:
    if surface not in SURFACES:
        raise ValueError(f"surface must be one of {SURFACES}, got {surface!r}")


def mode_solution(kappa: float, z: Any, background: Any, merge_weight: float, merging: bool,
                  surface: str, top_values: Sequence[complex], *,
                  depth: float | None = None) -> np.ndarray:
    """Exact solution ``p̂(z)`` of one Fourier mode ``p = p̂(z) e^{iκx}``.

    Parameters
    ----------
    kappa : wavenumber κ (1/λ), any real value (κ = 0 included).
    z : depths (λ, downward) where the solution is wanted, in ``[0, depth]``.
    background, merge_weight, merging : the uniform state ``P_bg`` (must satisfy S = 0) and the
        source-term switches of :mod:`fcm_petsc.physics.model`.
    surface : ``"inflow"`` (``top_values = (p̂_4, p̂_5)`` at z = 0) or ``"traction"``
        (``top_values = (σ̂_zz, σ̂_xz)`` at z = 0, ``σ_ab = Σ_k n_ka n_kb p_k``).
    top_values : the two complex top data.
    depth : slab depth ``D`` where ``p̂_1 = p̂_2 = 0``; default ``max(z)``.

    Returns
    -------
    Complex array of shape ``(len(z), 6)``: ``p̂_k(z)`` for ``k = 0..5``.
    """
    _check_surface(surface)
    z = np.atleast_1d(np.asarray(z, dtype=float))
    D = float(np.max(z)) if depth is None else float(depth)
    A = _jacobian(background, merge_weight, merging)
    tv = np.asarray(top_values, dtype=complex).reshape(1, 2)
    return _solve_modes(np.array([float(kappa)]), z, D, A, surface, tv)[0]


# ---------------------------------------------------------------------------------------------
# loads and the Fourier sum
# ---------------------------------------------------------------------------------------------
def _load_tuple(load: Any) -> tuple[float, float, float, float]:
    if hasattr(load, "force"):
        return float(load.x), float(load.force), float(load.angle), float(load.width)
    x0, force, angle, sigma = load
    return float(x0), float(force), float(angle), float(sigma)


def load_coefficients(force: float, angle_deg: float, surface: str) -> tuple[float, float]:
    """Top data per unit profile of a load of ``force`` F at ``angle_deg`` α (degrees).

    ``inflow``: ``(c_4, c_5) = (2F/3)(sin α ∓ √3 cos α)``; ``traction``:
    ``(σ_zz, σ_xz) = (F sin α, F cos α)``.
    """
    a = math.radians(angle_deg)
    if surface == "inflow":
        return inflow_coefficient(4, force, angle_deg), inflow_coefficient(5, force, angle_deg)
    if surface == "traction":
        return force * math.sin(a), force * math.cos(a)
    raise ValueError(f"surface must be one of {SURFACES}, got {surface!r}")


def fourier_cutoff(width: float, sigma: float, tol: float = _FOURIER_TOL) -> int:
    """Smallest ``M`` such that the modes ``|m| > M`` of the periodised Gaussian of standard
    deviation ``sigma`` (period ``width``) carry less than ``tol`` of its total weight."""
    if sigma <= 0:
        raise ValueError(f"load width (sigma) must be positive for the Fourier sum, got {sigma}")
    a = 0.5 * (2 * math.pi * sigma / width) ** 2
    mcap = int(math.ceil(math.sqrt(45.0 / a))) + 2        # e^{-45} ≈ 3e-20
    t = np.exp(-a * np.arange(mcap + 1) ** 2)
    total = t[0] + 2 * t[1:].sum()
    tail = 2 * (np.cumsum(t[::-1])[::-1])                 # tail[m] = 2 Σ_{m' >= m} t
    ok = np.nonzero(tail[1:] <= tol * total)[0]           # tail[M+1] small → cutoff M
    return int(ok[0]) if ok.size else mcap


def periodic_response(x: Any, z: Any, *, width: float, depth: float, background: Any = None,
                      merge_weight: float = 1.0, merging: bool = True,
                      surface: str = "traction", loads: Iterable[Any],
                      chunk: int = 4096) -> np.ndarray:
    """Exact linearised response ``p(x, z)`` to Gaussian surface loads on an x-periodic slab.

    Parameters
    ----------
    x, z : broadcastable arrays of positions (λ); ``0 <= z <= depth``, x taken mod ``width``.
    width, depth : period ``W`` and depth ``D`` of the slab (λ).
    background : uniform state ``P_bg`` (6-vector, ``S(P_bg) = 0``); default the isotropic
        state ``1/merge_weight`` with merging, the zero state without.
    surface : ``"traction"`` or ``"inflow"`` (see the module docstring).
    loads : ``(x0, force, angle_deg, sigma)`` tuples or objects with attributes ``x``, ``force``,
        ``angle`` (degrees from the surface, 90 = normal) and ``width`` (the standard deviation,
        > 0).  Each profile is the periodised Gaussian of unit integral over one period.

    Returns
    -------
    Real array of shape ``broadcast(x, z).shape + (6,)``: the perturbation ``p_k`` (add the
    background for ``P``).
    """
    _check_surface(surface)
    if background is None:
        background = np.full(NDIR, 1.0 / merge_weight) if merging else np.zeros(NDIR)
    A = _jacobian(background, merge_weight, merging)
    loads = [_load_tuple(ld) for ld in loads]
    xb, zb = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(z, dtype=float))
    shape = xb.shape
    if not loads:
        return np.zeros(shape + (NDIR,))
    mmax = max(fourier_cutoff(width, s) for (_, _, _, s) in loads)
    m = np.arange(mmax + 1)
    kappa = 2 * np.pi * m / width
    data = np.zeros((m.size, 2), dtype=complex)
    for x0, force, angle, sigma in loads:
        coef = np.exp(-0.5 * (kappa * sigma) ** 2 - 1j * kappa * x0) / width
        data += coef[:, None] * np.asarray(load_coefficients(force, angle, surface))[None, :]
    data[1:] *= 2.0                                       # m and -m together: 2 Re(...)
    zu, zi = np.unique(zb.ravel(), return_inverse=True)
    modes = np.empty((m.size, zu.size, NDIR), dtype=complex)
    for s in range(0, m.size, 256):                       # bound the memory of the batch
        modes[s:s + 256] = _solve_modes(kappa[s:s + 256], zu, float(depth), A, surface,
                                        data[s:s + 256])
    xu, xi = np.unique(np.mod(xb.ravel(), width), return_inverse=True)
    if xu.size * zu.size <= max(4 * xb.size, 1 << 16):
        # the points lie on (or near) a grid: one matrix product over the unique x and z
        ph = np.exp(1j * np.outer(xu, kappa))                        # (Nxu, modes)
        grid = (ph @ modes.reshape(m.size, -1)).real.reshape(xu.size, zu.size, NDIR)
        out = grid[xi, zi]
    else:
        out = np.empty((xb.size, NDIR))
        for s in range(0, xb.size, chunk):
            ph = np.exp(1j * np.outer(xu[xi[s:s + chunk]], kappa))   # (n, modes)
            sel = modes[:, zi[s:s + chunk], :]                       # (modes, n, 6)
            out[s:s + chunk] = np.einsum("pb,bpk->pk", ph, sel).real
    return out.reshape(shape + (NDIR,))


# ---------------------------------------------------------------------------------------------
# conditioning
# ---------------------------------------------------------------------------------------------
def bvp_condition_number(kappa: float, depth: float, background: Any, merge_weight: float,
                         merging: bool, surface: str) -> float:
    """2-norm condition number of one mode's 4 × 4 boundary-condition system.

    The solution is written ``p̂_o(z) = Y(z) a + Z(z) b`` in the marching formulation: ``Y``
    spans the solutions satisfying the bottom condition, marched up from z = D and orthonormal
    at z = 0; ``Z`` spans those satisfying the homogeneous top condition, marched down from
    z = 0 and orthonormal at z = D.  The four boundary conditions then read
    ``[[B_top Y(0), B_top Z(0)], [B_bot Y(D), B_bot Z(D)]] (a, b) = data`` with vanishing
    off-diagonal blocks; its condition number is returned (``inf`` when singular, i.e. when a
    nonzero solution with zero data exists: the problem is ill-posed).
    """
    _check_surface(surface)
    A = _jacobian(background, merge_weight, merging)
    M = ode_matrix(np.array([float(kappa)]), A)
    n = _n_steps(M, float(depth))
    top = _top_rows(surface)
    Y, _, _ = _march(M, float(depth), _BOTTOM_NULL[None], upward=True, n=n)
    # orthonormal basis of ker(B_top)
    ker = np.linalg.svd(top)[2][2:].conj().T
    Z, _, _ = _march(M, float(depth), ker[None], upward=False, n=n)
    G = np.zeros((4, 4), dtype=complex)
    G[:2, :2] = top @ Y[0, 0]
    G[2:, 2:] = _BOTTOM_ROWS @ Z[n, 0]
    sv = np.linalg.svd(G, compute_uv=False)
    return float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
