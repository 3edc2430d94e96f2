"""The large-scale limit of the chain equations: a Chapman–Enskog expansion about a uniform state.

numpy only.  Conventions are those of ``docs/model.md`` (chain ``k`` along ``n_k = (cos kπ/3,
−sin kπ/3)`` in (x, z), z the depth; lengths in mean free paths λ; ``σ_ab = Σ_k n_ka n_kb P_k``,
compression positive); the chain current is ``J = N p = Σ_k n_k p_k`` (the paper's ``J = a∫nF``
is half of it in these units).  The derivation: ``docs/constitutive.md``.

The linearised model about a uniform state ``P̄`` (``S(P̄) = 0``) is ``D p = M p`` with
``(D p)_k = n_k·∇p_k`` and ``M = dS/dP(P̄)``.  Force conservation ``N S(P) ≡ 0`` gives ``N M = 0``.
With ``J = N p`` as the slow variable the densities are, to first order in gradients,

    p = V0 J + Σ_c V1[c] ∂_c J,      V0 = R (N R)^{-1},  R = ker M,
    V1[c] = (M|ker N)^{-1} Π diag(n_·c) V0,   Π = I − V0 N,

and the stress ``σ_ab = K_abc J_c + L_abcd ∂_c J_d`` with ``K = T V0``, ``L_abcd = (T V1[c])_abd``
(``T_ab,k = n_ka n_kb``).  ``∂_a σ_ab = 0`` is exact.  Index order of gradients: ``gradJ[..., c, d] =
∂_c J_d``; of ``K[a, b, c]`` and ``L[a, b, c, d]`` as in the formula.  Component index 0 is x,
1 is z throughout.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..physics import model

#: N (2, 6): J = N p.
N_MATRIX = model.DIRECTIONS.T.copy()
#: T (2, 2, 6): σ_ab = Σ_k T[a, b, k] p_k.
DYADS = np.einsum("ka,kb->abk", model.DIRECTIONS, model.DIRECTIONS)
#: chains with n_z ≠ 0 (in the order of the exact solutions' ODE) and with n_z = 0.
OBLIQUE = (1, 2, 4, 5)
HORIZONTAL = (0, 3)
_KER_N = np.linalg.svd(N_MATRIX)[2][2:].T  # (6, 4) orthonormal basis of ker N = range M


@dataclass(frozen=True)
class Expansion:
    """First-order Chapman–Enskog expansion about one uniform state (see the module docstring).

    ``M`` (6, 6) = dS/dP; ``V0`` (6, 2): slow densities per unit current (N V0 = I, M V0 = 0);
    ``V1`` (2, 6, 2): ``V1[c]`` fast densities per unit ∂_c J (N V1 = 0); ``X`` (6, 6): the inverse
    of M on ker N (zero on span V0); ``K`` (2, 2, 2) [stress / current], ``L`` (2, 2, 2, 2)
    [stress × λ / current].
    """

    background: np.ndarray
    merge_weight: float
    merging: bool
    M: np.ndarray
    V0: np.ndarray
    V1: np.ndarray
    X: np.ndarray
    K: np.ndarray
    L: np.ndarray


def expansion(
    background: np.ndarray, merge_weight: float = 1.0, merging: bool = True, tol: float = 1e-9
) -> Expansion:
    """The expansion about ``background`` (6-vector with ``S = 0`` to ``tol``·max(1, P²)).

    Raises ``ValueError`` if the state is not uniform, if ``M`` does not have rank 4 or if
    ``N R`` is singular (then J = N p is not a good slow variable).
    """
    P = np.asarray(background, dtype=float)
    if P.shape != (6,):
        raise ValueError(f"background must be a 6-vector, got {P.shape}")
    if (
        np.max(np.abs(model.source(P, merge_weight, merging)))
        > tol * max(1.0, float(np.max(np.abs(P)))) ** 2
    ):
        raise ValueError(f"{P.tolist()} is not a uniform state (S ≠ 0)")
    M = model.source_jacobian(P, merge_weight, merging)
    u, s, vt = np.linalg.svd(M)
    if s[3] <= 1e-10 * s[0] or s[4] > 1e-8 * s[0]:
        raise ValueError(f"dS/dP must have rank 4, singular values {s}")
    R = vt[4:].T
    NR = N_MATRIX @ R
    if abs(np.linalg.det(NR)) < 1e-10:
        raise ValueError("N R is singular: the current does not parameterise ker M")
    V0 = R @ np.linalg.inv(NR)
    Z = _KER_N
    X = Z @ np.linalg.inv(Z.T @ M @ Z) @ Z.T
    Pi = np.eye(6) - V0 @ N_MATRIX
    V1 = np.stack([X @ Pi @ (model.DIRECTIONS[:, c][:, None] * V0) for c in range(2)])
    K = np.einsum("abk,kc->abc", DYADS, V0)
    L = np.einsum("abk,ckd->abcd", DYADS, V1)
    return Expansion(P.copy(), float(merge_weight), bool(merging), M, V0, V1, X, K, L)


def slow_modes(
    background: np.ndarray, merge_weight: float = 1.0, merging: bool = True
) -> np.ndarray:
    """``V0`` (6, 2): the tangent of the uniform family per unit current (``p = V0 J``)."""
    return expansion(background, merge_weight, merging).V0


def zeroth_order(
    background: np.ndarray, merge_weight: float = 1.0, merging: bool = True
) -> np.ndarray:
    """``K`` (2, 2, 2): ``σ_ab = K_abc J_c`` at zeroth order in gradients (zero when P̄ is isotropic)."""
    return expansion(background, merge_weight, merging).K


def first_order(
    background: np.ndarray, merge_weight: float = 1.0, merging: bool = True
) -> np.ndarray:
    """``L`` (2, 2, 2, 2): the gradient term ``σ_ab ⊃ L_abcd ∂_c J_d`` (units of λ)."""
    return expansion(background, merge_weight, merging).L


def large_scale_stress(J: np.ndarray, gradJ: np.ndarray, exp: Expansion) -> np.ndarray:
    """Stress perturbation ``σ_ab = K_abc J_c + L_abcd ∂_c J_d``; J (..., 2), gradJ (..., 2, 2) → (..., 2, 2)."""
    return np.einsum("abc,...c->...ab", exp.K, J) + np.einsum("abcd,...cd->...ab", exp.L, gradJ)


def reconstruct(J: np.ndarray, gradJ: np.ndarray, exp: Expansion) -> np.ndarray:
    """Density perturbation from the large-scale fields: ``p = V0 J + Σ_c V1[c] ∂_c J`` (..., 6).

    ``J`` (..., 2), ``gradJ[..., c, d] = ∂_c J_d`` (..., 2, 2); add ``exp.background`` for P.
    """
    return np.einsum("kc,...c->...k", exp.V0, J) + np.einsum("ckd,...cd->...k", exp.V1, gradJ)


def uniform_state_with_current(
    J: np.ndarray,
    merge_weight: float = 1.0,
    start: np.ndarray | None = None,
    tol: float = 1e-13,
    max_steps: int = 50,
) -> np.ndarray:
    """Uniform states ``U(J)`` (S(U) = 0, N U = J), whole-array Newton; J (..., 2) → (..., 6).

    Since N S ≡ 0, S lies in ker N: the six equations ``Z^T S(U) = 0`` (Z an orthonormal basis of
    ker N) and ``N U = J`` are square and equivalent.  Start (default) from the isotropic state
    plus its tangent ``V0 J``; ``start`` (6-vector or (..., 6)) continues from another uniform
    state.  Raises ``RuntimeError`` where Newton does not converge to ``tol`` (relative).
    """
    J = np.asarray(J, dtype=float)
    if start is None:
        iso = model.isotropic_background(merge_weight)
        P = iso + np.einsum("kc,...c->...k", slow_modes(iso, merge_weight), J)
    else:
        P = np.broadcast_to(np.asarray(start, dtype=float), J.shape[:-1] + (6,)).copy()
    Z = _KER_N
    for _ in range(max_steps):
        r = np.concatenate(
            [
                np.einsum("km,...k->...m", Z, model.source(P, merge_weight, True)),
                np.einsum("ck,...k->...c", N_MATRIX, P) - J,
            ],
            axis=-1,
        )
        scale = np.maximum(1.0, np.max(np.abs(P), axis=-1))
        if np.all(np.max(np.abs(r), axis=-1) <= tol * scale**2):
            return P
        Jac = np.concatenate(
            [
                np.einsum("km,...kj->...mj", Z, model.source_jacobian(P, merge_weight, True)),
                np.broadcast_to(N_MATRIX, P.shape[:-1] + (2, 6)),
            ],
            axis=-2,
        )
        P = P - np.linalg.solve(Jac, r[..., None])[..., 0]
    raise RuntimeError("uniform_state_with_current: Newton did not converge")


@dataclass(frozen=True)
class LocalExpansions:
    """:func:`expansion`'s ``V0``, ``V1``, ``K`` and ``L`` about many uniform states at once
    (leading axis: the states)."""
    V0: np.ndarray      # (n, 6, 2)
    V1: np.ndarray      # (n, 2, 6, 2)
    K: np.ndarray       # (n, 2, 2, 2)
    L: np.ndarray       # (n, 2, 2, 2, 2)


def expansions(states: np.ndarray, merge_weight: float = 1.0) -> LocalExpansions:
    """The expansion about each of the uniform states ``states`` (n, 6) of splitting and
    merging, whole-array: the same algebra as :func:`expansion` (checked against it), without
    its checks of uniformity and rank.  The slow modes are the uniform family's tangent,
    ``V0 = [Zᵀ M; N]⁻¹ [0; I]``, and ``V1`` solves ``(Zᵀ M Z) y = Zᵀ Π diag(n_c) V0``: small
    batched eliminations (:func:`solve_small`) instead of an SVD and inverses per state."""
    M = model.source_jacobian(np.asarray(states, dtype=float), merge_weight, True)
    n = M.shape[0]
    Z = _KER_N
    ZM = np.einsum("km,nkj->nmj", Z, M)                                      # (n, 4, 6)
    tangent = np.concatenate([ZM, np.broadcast_to(N_MATRIX, (n, 2, 6))], axis=1)
    rhs = np.zeros((n, 6, 2))
    rhs[:, 4:, :] = np.eye(2)
    V0 = solve_small(tangent, rhs)                                           # (n, 6, 2)
    Pi = np.eye(6) - V0 @ N_MATRIX
    forcing = np.concatenate([Pi @ (model.DIRECTIONS[:, c][:, None] * V0) for c in range(2)],
                             axis=2)                                         # (n, 6, 4)
    y = solve_small(ZM @ Z, np.einsum("km,nkj->nmj", Z, forcing))             # (n, 4, 4)
    V1 = (Z @ y).reshape(n, 6, 2, 2).transpose(0, 2, 1, 3)                    # (n, 2, 6, 2)
    K = np.einsum("abk,nkc->nabc", DYADS, V0, optimize=True)
    L = np.einsum("abk,nckd->nabcd", DYADS, V1, optimize=True)
    return LocalExpansions(V0, V1, K, L)


def solve_small(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A⁻¹ B`` for a batch of small systems, ``A`` (n, m, m), ``B`` (n, m, k): Gaussian
    elimination with partial pivoting, each step whole-array over the batch (numpy's batched
    solve calls LAPACK once per system, which for m ≤ 6 costs ten times more)."""
    A, B = np.array(A, dtype=float), np.array(B, dtype=float)
    n, m, _ = A.shape
    rows = np.arange(n)
    for col in range(m):
        pivot = col + np.argmax(np.abs(A[:, col:, col]), axis=1)
        for T in (A, B):                                   # swap rows col and pivot
            top = T[rows, col].copy()
            T[rows, col] = T[rows, pivot]
            T[rows, pivot] = top
        factor = A[:, col + 1:, col] / A[:, col, col][:, None]
        A[:, col + 1:, col:] -= factor[:, :, None] * A[:, col, None, col:]
        B[:, col + 1:] -= factor[:, :, None] * B[:, col, None, :]
    X = np.empty_like(B)
    for col in range(m - 1, -1, -1):
        X[:, col] = (B[:, col] - np.einsum("nj,njk->nk", A[:, col, col + 1:], X[:, col + 1:])
                     ) / A[:, col, col][:, None]
    return X
