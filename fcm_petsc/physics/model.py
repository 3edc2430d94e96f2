"""The six-direction force chain model: directions, source terms, stress.

Pure numpy, no PETSc.  Conventions are those of ``docs/model.md``:

* chain ``k = 0..5`` travels along ``n_k = (cos θ_k, -sin θ_k)`` in the (x, z) frame with
  ``θ_k = k·60°`` and ``z`` the depth below the free surface (positive downwards);
* lengths are in units of the splitting mean free path λ;
* ``S_k = -P_k + P_{k+1} + P_{k-1} + φ0 [P_{k+1} P_{k-1} - P_k (P_{k+2} + P_{k-2})]``,
  indices mod 6, the bracket present only when merging is on;
* ``σ_ab = Σ_k n_ka n_kb P_k`` (compression positive, units with a·D·f* = 1).

Every function takes densities with the six directions on the last axis.
"""
from __future__ import annotations

import numpy as np

NDIR = 6
_S = np.sqrt(3.0) / 2.0   # sin 60°, correctly rounded (a square root is, on every IEEE machine)
#: (6, 2) array of unit vectors (n_x, n_z) = (cos k·60°, −sin k·60°), z pointing down: the
#: exact values 0, ±1/2, ±1, ±√3/2 rounded once, the same bits on every machine (numpy's
#: vectorised cos and sin differ by an ulp between CPUs).
DIRECTIONS = np.array([[1.0, 0.0], [0.5, -_S], [-0.5, -_S], [-1.0, 0.0], [-0.5, _S], [0.5, _S]])
#: Mirror images of the chains, ``n_{MIRROR[k]}`` being ``n_k`` reflected: in a vertical wall
#: (x → -x) n_k becomes n_{3-k} (0↔3, 1↔2, 4↔5), in the horizontal bottom (z → -z) n_{-k}
#: (1↔5, 2↔4).  The source is equivariant: ``S(P[MIRROR])  = S(P)[MIRROR]``.
MIRROR_X = np.array([3, 2, 1, 0, 5, 4])
MIRROR_Z = np.array([0, 5, 4, 3, 2, 1])


def source(P: np.ndarray, merge_weight: float, merging: bool) -> np.ndarray:
    """Source terms ``S_k(P)`` (splitting, plus merging when ``merging``).

    Computed chain by chain on contiguous copies of the columns of ``P`` (one transposed
    copy, where shifting the last axis copies the whole array four times); the result is a
    view of shape ``P.shape``, each chain's values contiguous.
    """
    Pt = np.ascontiguousarray(np.moveaxis(np.asarray(P, dtype=float), -1, 0))
    St = np.empty_like(Pt)
    for k in range(NDIR):
        p, p1, m1 = Pt[k], Pt[(k + 1) % NDIR], Pt[(k - 1) % NDIR]
        s = -p + p1 + m1
        if merging:
            s = s + merge_weight * (p1 * m1 - p * (Pt[(k + 2) % NDIR] + Pt[(k - 2) % NDIR]))
        St[k] = s
    return np.moveaxis(St, 0, -1)


#: offsets ``m - k`` (mod 6) at which ``dS_k/dP_m`` can be non-zero, in the order of
#: :func:`source_bands`: splitting couples neighbours, merging the next-but-one as well
COUPLED_OFFSETS = {False: (0, 1, -1), True: (0, 1, -1, 2, -2)}


def source_jacobian(P: np.ndarray, merge_weight: float, merging: bool) -> np.ndarray:
    """``A[..., k, m] = dS_k / dP_m`` at ``P``; shape ``P.shape + (6,)`` (the bands of
    :func:`source_bands` in their places)."""
    P = np.asarray(P, dtype=float)
    A = np.zeros(P.shape + (NDIR,))
    for k in range(NDIR):
        B = source_bands(P, k, merge_weight, merging)
        for j, o in enumerate(COUPLED_OFFSETS[merging]):
            A[..., k, (k + o) % NDIR] = B[..., j]
    return A


def source_bands(P: np.ndarray, k: int, merge_weight: float, merging: bool) -> np.ndarray:
    """The non-zero entries of row ``k`` of :func:`source_jacobian` by offset: ``B[..., j] =
    dS_k / dP_{k + o_j}`` with ``o = COUPLED_OFFSETS[merging]``; shape ``P.shape[:-1] +
    (len(o),)``, each band ``B[..., j]`` contiguous.  Whole-array arithmetic on columns of
    ``P`` (the assembly's form: it passes ``P`` with contiguous columns too).
    """
    P = np.asarray(P, dtype=float)
    B = np.moveaxis(np.empty((len(COUPLED_OFFSETS[merging]),) + P.shape[:-1]), 0, -1)
    B[..., 0], B[..., 1], B[..., 2] = -1.0, 1.0, 1.0
    if merging:
        phi = merge_weight
        B[..., 0] -= phi * (P[..., (k + 2) % NDIR] + P[..., (k - 2) % NDIR])
        B[..., 1] += phi * P[..., (k - 1) % NDIR]
        B[..., 2] += phi * P[..., (k + 1) % NDIR]
        np.multiply(-phi, P[..., k], out=B[..., 3])
        B[..., 4] = B[..., 3]
    return B


def stress(P: np.ndarray) -> dict[str, np.ndarray]:
    """Stress components ``{"xx", "xz", "zz"}`` of densities ``P`` (last axis 6)."""
    nx, nz = DIRECTIONS[:, 0], DIRECTIONS[:, 1]
    return {"xx": P @ (nx * nx), "xz": P @ (nx * nz), "zz": P @ (nz * nz)}


def isotropic_background(merge_weight: float) -> np.ndarray:
    """The isotropic uniform state ``P_k = 1/φ0`` (a solution only with merging)."""
    return np.full(NDIR, 1.0 / merge_weight)


def family_background(family: str, q: float) -> np.ndarray:
    """Anisotropic uniform states of the paper (solutions for φ0 = 1 only).

    ``A = {q, q², q, 1/q, 1/q², 1/q}`` (mirror-symmetric about the 60° line) and
    ``B = {1, q, q, 1, 1/q, 1/q}`` (mirror-symmetric about the vertical).
    """
    if family == "A":
        return np.array([q, q * q, q, 1 / q, 1 / (q * q), 1 / q], dtype=float)
    if family == "B":
        return np.array([1.0, q, q, 1.0, 1 / q, 1 / q], dtype=float)
    raise ValueError(f"unknown background family {family!r} (expected 'A' or 'B')")


def is_mirror_symmetric(P: np.ndarray, mirror: np.ndarray, tol: float = 1e-9) -> bool:
    """True when ``P`` equals its mirror image ``P[mirror]`` to ``tol`` relative to ``max(1, max P)``."""
    P = np.asarray(P, dtype=float)
    return bool(np.max(np.abs(P - P[mirror])) <= tol * max(1.0, float(np.max(np.abs(P)))))


def is_uniform_solution(P: np.ndarray, merge_weight: float, merging: bool,
                        tol: float = 1e-9) -> bool:
    """True when ``S(P) = 0`` to ``tol`` relative to ``max(1, max P)``."""
    P = np.asarray(P, dtype=float)
    scale = max(1.0, float(np.max(np.abs(P)))) ** 2
    return bool(np.max(np.abs(source(P, merge_weight, merging))) <= tol * scale)
