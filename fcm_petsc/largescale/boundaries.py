"""Boundary conditions of the large-scale equations, derived from the chain equations' ones.

* traction surface: the same two stresses, ``(σ_zx, σ_zz)`` (:func:`top_rows` per Fourier mode);
* open bottom (chains 1, 2 enter with the background's densities): the exact relation of
  x-independent fields between the current and the traction (:func:`bottom_condition`,
  :func:`bottom_robin`);
* open sides (chains 0, 1, 5 enter at x = 0, chains 2, 3, 4 at x = W): a half-space (Milne)
  problem absorbs one condition in the boundary layer and leaves two relations between the
  current and the traction on the side (:func:`side_condition`);
* walls (specular reflection): the normal current and the tangential traction vanish.

numpy only; conventions of :mod:`.expansion`.  The derivation: ``docs/constitutive.md``.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from ..physics import model
from .expansion import DYADS, HORIZONTAL, N_MATRIX, OBLIQUE, Expansion, expansion


def top_rows(exp: Expansion, kappa: float) -> np.ndarray:
    """2×4 rows giving (σ_zx, σ_zz) = rows @ (J, dJ/dz) for a mode e^{iκx} (traction surface)."""
    ik = 1j * kappa
    return np.hstack([exp.K[1] + ik * exp.L[1, :, 0, :], exp.L[1, :, 1, :].astype(complex)])


def _kappa0_oblique_map(exp: Expansion) -> np.ndarray:
    """E (6, 4): p = E p_o for x-independent fields (p_0, p_3 from (M p)_{0,3} = 0)."""
    M = exp.M
    H, O = list(HORIZONTAL), list(OBLIQUE)
    G = np.linalg.solve(-M[np.ix_(H, H)], M[np.ix_(H, O)])
    E = np.zeros((6, 4))
    E[O, :] = np.eye(4)
    E[H, :] = G
    return E


def bottom_spectrum(
    background: np.ndarray, merge_weight: float = 1.0, merging: bool = True
) -> np.ndarray:
    """Eigenvalues of the exact x-independent problem ``diag(n_z) p' = M p`` (4 of them, sorted by
    real part; equal to those of exact.ode_matrix(0, M)).  Non-zero ones carry σ_zx = σ_zz = 0 and
    are boundary layers: at the bottom those with Re > 0 decay upwards."""
    e = expansion(background, merge_weight, merging)
    E = _kappa0_oblique_map(e)
    O = list(OBLIQUE)
    C = (e.M @ E)[O] / model.DIRECTIONS[O, 1][:, None]
    return np.sort_complex(np.linalg.eigvals(C))


def bottom_condition(
    background: np.ndarray,
    merge_weight: float = 1.0,
    merging: bool = True,
    form: Literal["exact", "reconstruct"] = "exact",
):
    """Open bottom (p_1 = p_2 = 0) as two conditions on the large-scale fields at z = depth:

        B_J @ J + B_s @ (σ_zx, σ_zz) + B_x @ ∂_x J = 0        (each B is 2×2; rows: chains 1, 2).

    ``form="exact"``: the exact relation for x-independent fields (any solution of the κ = 0
    problem: its four oblique densities are a linear bijection of (J, σ_zx, σ_zz)); B_x = 0.
    ``form="reconstruct"``: p_{1,2} of :func:`reconstruct` with ∂_z J eliminated through
    σ_z· = K_z J + L_z·x· ∂_x J + L_z·z· ∂_z J (first order in gradients, includes ∂_x J).
    For an isotropic-type state (K = 0) the two agree exactly in B_J, B_s.
    """
    e = expansion(background, merge_weight, merging)
    if form == "exact":
        E = _kappa0_oblique_map(e)
        Q = np.vstack([N_MATRIX @ E, DYADS[1] @ E])  # (J_x, J_z, σ_zx, σ_zz) = Q p_o
        Qi = np.linalg.inv(Q)
        return Qi[:2, :2], Qi[:2, 2:], np.zeros((2, 2))
    if form != "reconstruct":
        raise ValueError(form)
    Lz = e.L[1, :, 1, :]
    Lzi = np.linalg.inv(Lz)
    Kz = e.K[1]
    Lx = e.L[1, :, 0, :]
    rows = [1, 2]
    BJ = (e.V0 - e.V1[1] @ Lzi @ Kz)[rows]
    Bs = (e.V1[1] @ Lzi)[rows]
    Bx = (e.V1[0] - e.V1[1] @ Lzi @ Lx)[rows]
    return BJ, Bs, Bx


def side_spectrum(
    background: np.ndarray, merge_weight: float = 1.0, merging: bool = True
) -> np.ndarray:
    """Eigenvalues (sorted by modulus) of the exact z-independent problem ``p' = diag(n_x)^{-1} M p``.
    Non-zero ones carry σ_xx = σ_xz = 0; the two largest in modulus are the fast boundary layer."""
    e = expansion(background, merge_weight, merging)
    ev = np.linalg.eigvals(e.M / model.DIRECTIONS[:, 0][:, None])
    return ev[np.argsort(np.abs(ev), kind="stable")]


def side_condition(
    background: np.ndarray,
    merge_weight: float = 1.0,
    merging: bool = True,
    side: Literal["left", "right"] = "left",
    n_fast: int = 2,
) -> dict:
    """Open side as relations on the large-scale fields: ``C @ (J_x, J_z, σ_xx, σ_xz) = 0``.

    Half-space (Milne) problem of the z-independent model ``diag(n_x) p' = M p`` with the incoming
    chains at background values (left side x = 0, domain x > 0: chains 0, 1, 5; right side x = W,
    domain x < W: chains 2, 3, 4).  The six exact modes split into ``n_fast`` fast ones (largest
    |rate|; the boundary layer) and ``6 − n_fast`` large-scale ones (for ``n_fast = 2`` and an
    isotropic-type state: the generalised kernel, J linear in x).  A general solution at the wall
    is ``p = U a + V_f b`` with only the fast modes that decay into the domain kept in ``V_f``;
    eliminating ``b`` from the three inflow conditions leaves relations on ``a``, i.e. on the fields
    ``(J, σ_x·) = Q a`` of the large-scale part at the wall.  Returns ``C`` (rows orthonormal, real;
    two rows for the isotropic state and family B), ``fast_rates`` (decay rates, 1/λ, of the fast
    modes kept), ``rates`` (all six, sorted by modulus), ``fast_modes`` (6, n) and ``U`` (6, m).
    Valid for fields varying slowly along the wall (no ∂_z J terms).
    """
    e = expansion(background, merge_weight, merging)
    G = e.M / model.DIRECTIONS[:, 0][:, None]
    ev, V = np.linalg.eig(G)
    order = np.argsort(np.abs(ev), kind="stable")
    ev, V = ev[order], V[:, order]
    m = 6 - n_fast
    # large-scale invariant subspace = range of the product that annihilates the fast eigenvectors
    Pf = np.eye(6, dtype=complex)
    for j in range(m, 6):
        Pf = Pf @ (G - ev[j] * np.eye(6))
    U = np.linalg.svd(Pf)[0][:, :m]
    if side == "left":
        inc, keep = [0, 1, 5], [j for j in range(m, 6) if ev[j].real < 0]
    elif side == "right":
        inc, keep = [2, 3, 4], [j for j in range(m, 6) if ev[j].real > 0]
    else:
        raise ValueError(side)
    Vf = V[:, keep]
    if Vf.shape[1]:
        Y = np.linalg.svd(Vf[inc].conj().T)[2][Vf.shape[1] :].conj()  # Y @ Vf[inc] = 0
    else:
        Y = np.eye(3)
    Gm = Y @ U[inc]  # conditions on a
    nul = np.linalg.svd(Gm)[2][np.linalg.matrix_rank(Gm, tol=1e-10) :].conj().T
    Q = np.vstack([N_MATRIX @ U, DYADS[0] @ U])  # (J_x, J_z, σ_xx, σ_xz) = Q a
    Wsub = Q @ nul  # admissible wall states
    Wr = np.hstack([Wsub.real, Wsub.imag])
    u, sv, _ = np.linalg.svd(Wr)
    r = int(np.sum(sv > 1e-10 * max(1.0, sv[0] if sv.size else 1.0)))
    C = u[:, r:].T
    out = dict(C=C, fast_rates=np.abs(ev[keep].real), rates=ev, fast_modes=Vf, U=U, robin=None)
    if C.shape[0] == 2 and abs(np.linalg.det(C[:, 2:])) > 1e-10:
        out["robin"] = -np.linalg.solve(C[:, 2:], C[:, :2])  # (σ_xx, σ_xz) = robin @ J
    return out


def bottom_robin(
    background: np.ndarray, merge_weight: float = 1.0, merging: bool = True
) -> np.ndarray:
    """The exact open-bottom relation solved for the traction: ``(σ_zx, σ_zz) = Z @ J`` (2×2).

    For the isotropic state Z = diag(√3/6, √3/2) (any φ0).  Exact for x-independent fields.
    """
    BJ, Bs, _ = bottom_condition(background, merge_weight, merging, form="exact")
    return -np.linalg.solve(Bs, BJ)


#: A mode of the exact side problem, besides the fastest one of each sign, counts as a boundary
#: layer where it has no partner of the opposite rate and the large-scale equations' nearest root
#: of its sign is off by more than this factor: they then do not carry it (family A at q <= 0.6:
#: the exact 4.45 of q = 0.5 against the large-scale 11.7; at q = 0.7, 2.00 against 2.67 is
#: carried).  Paired modes (family B, mirror-symmetric) are carried: a pair taken as layers
#: would leave one relation on a side, not two.
LAYER_RATIO = 1.5


def side_layers(background: np.ndarray, merge_weight: float = 1.0, merging: bool = True,
                side: Literal["left", "right"] = "left") -> int:
    """How many modes of the exact side problem to treat as boundary layers on ``side``
    (``n_fast`` of :func:`side_condition`): the fastest pair, and one more where a mode that
    decays into the domain from this side is not carried by the large-scale equations
    (:data:`LAYER_RATIO`)."""
    e = expansion(background, merge_weight, merging)
    rates = side_spectrum(background, merge_weight, merging)
    scale = float(np.max(np.abs(rates)))
    nonzero = [r for r in rates[:-2] if abs(r) > 1e-6 * scale]
    unpaired = [r for r in nonzero if min(abs(r + q) for q in rates) > 1e-6 * scale]
    into = [r for r in unpaired if (r.real < 0) == (side == "left")]
    if not into:
        return 2
    third = max(into, key=abs)
    # roots s of det(L_xbxd s + K_xbc) = 0: the large-scale equations' own x-rates
    carried = [r for r in np.linalg.eigvals(np.linalg.solve(e.L[0, :, 0, :], -e.K[0]))
               if abs(r) > 1e-12 and np.sign(r.real) == np.sign(third.real)]
    if not carried:
        return 3
    nearest = min(carried, key=lambda r: abs(np.log(abs(r) / abs(third))))
    ratio = max(abs(nearest), abs(third)) / min(abs(nearest), abs(third))
    return 3 if ratio > LAYER_RATIO else 2
