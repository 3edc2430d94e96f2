"""What happens to the chains at a node in one step: merges, then splits (numpy, vectorised
over the nodes of a class).

Given the census ``A`` (6, n) of chains that have just arrived at n nodes, the chains that
leave them are drawn so that, exactly,

    E[L | A] = A + h S_split(A) + p Σ_merges (e_product − e_x − e_y) A_x A_y,

with ``p = h φ0 / Ω`` the probability that a given pair of chains 120° apart merges in a step
(a self pair, two chains of one type at a wall, counts ``A_x (A_x − 1) / 2``).  A chain takes
part in at most one event; what an event produces takes no part in that step's other events.
Splits: a chain that did not merge splits into its two neighbours at ±60° with probability
``h / (1 − P(merged | A))``, so that the expected number of splits is exactly ``h A_k``.

The merges of a node class (`MERGES`): in the bulk the two triangles of chains 120° apart,
{0, 2, 4} and {1, 3, 5}.  A node on a wall is the fold of the mirror extension's node
(:mod:`.lattice`): it holds the wall-bound chains only, and the extension's merges of a chain
with a mirror image become merges with the wall taking the difference of momentum (a side
wall horizontal, the bottom vertical).  ``docs/monte-carlo.md`` derives each table.  Where a
probability exceeds 1 (a rare large census at small Ω) it is clipped and counted: the
conditional mean is then not exact there.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..physics.model import NDIR
from .lattice import BOTTOM_LEFT, BOTTOM_RIGHT, BOTTOM_ROW, BULK, LEFT_WALL, RIGHT_WALL


@dataclass(frozen=True)
class Triangle:
    """Three chain types ``kinds`` and the product of each pair (0, 1), (0, 2), (1, 2), every
    pair merging with probability p per pair of chains."""
    kinds: tuple[int, int, int]
    products: tuple[int, int, int]


@dataclass(frozen=True)
class WithSelf:
    """Chains ``x`` and ``y``: a pair (x, y) merges into ``xy`` with probability
    ``factor · p``, a pair of two y into ``yy`` with probability p (expected ``p A_y (A_y −
    1) / 2`` such merges)."""
    x: int
    y: int
    xy: int
    yy: int
    factor: float = 2.0


#: The merges of each node class (``docs/monte-carlo.md``, "Walls").
MERGES: dict[int, tuple[Triangle | WithSelf, ...]] = {
    BULK: (Triangle((0, 2, 4), (1, 5, 3)), Triangle((1, 3, 5), (2, 0, 4))),
    LEFT_WALL: (Triangle((2, 3, 4), (2, 3, 4)),),      # (2, 3) → 2, (2, 4) → 3, (3, 4) → 4
    RIGHT_WALL: (Triangle((0, 1, 5), (1, 5, 0)),),     # (0, 1) → 1, (0, 5) → 5, (1, 5) → 0
    BOTTOM_ROW: (WithSelf(0, 4, 5, 3), WithSelf(3, 5, 4, 0)),
    BOTTOM_LEFT: (WithSelf(3, 4, 4, 3),),
    BOTTOM_RIGHT: (WithSelf(0, 5, 5, 0),),
}
_PAIRS = ((0, 1), (0, 2), (1, 2))


def expected_merges(A: np.ndarray, p: float, node_class: int) -> np.ndarray:
    """``E[L − A − splits | A]`` (6, n): the merges' expected change of the census ``A`` (real
    counts allowed) at nodes of ``node_class``; a self pair counts ``A_y² / 2`` (the mean-field
    closure of ``A_y (A_y − 1) / 2``, exact for Poisson counts)."""
    out = np.zeros_like(A, dtype=float)
    for m in MERGES[node_class]:
        if isinstance(m, Triangle):
            for (a, b), c in zip(_PAIRS, m.products):
                x, y = m.kinds[a], m.kinds[b]
                rate = p * A[x] * A[y]
                out[x] -= rate
                out[y] -= rate
                out[c] += rate
        else:
            rate = m.factor * p * A[m.x] * A[m.y]
            out[m.x] -= rate
            out[m.y] -= rate
            out[m.xy] += rate
            self_rate = 0.5 * p * A[m.y] ** 2
            out[m.y] -= 2.0 * self_rate
            out[m.yy] += self_rate
    return out


def split_rates(A: np.ndarray, h: float) -> np.ndarray:
    """``h S_split(A)`` (6, n): every chain splits with probability h into k ± 1."""
    return h * (-A + np.roll(A, 1, axis=0) + np.roll(A, -1, axis=0))


def node_events(A: np.ndarray, h: float, p: float, node_class: int,
                rng: np.random.Generator) -> tuple[np.ndarray, int]:
    """The leaving census ``L`` (6, n) of the arrival census ``A`` (6, n, integers) at nodes of
    ``node_class``, and the number of node checks where a probability had to be clipped."""
    clipped = 0
    if p > 0.0:
        remain = A.copy()
        created = np.zeros_like(A)
        used = np.zeros(A.shape, dtype=float)      # P(a chain k takes part in a merge | A)
        for m in MERGES[node_class]:
            if isinstance(m, Triangle):
                clipped += _triangle(A, m, p, rng, remain, created, used)
            else:
                clipped += _with_self(A, m, p, rng, remain, created, used)
        keep = 1.0 - used
        with np.errstate(divide="ignore", invalid="ignore"):
            q = np.where(keep > 0, h / np.where(keep > 0, keep, 1.0), np.inf)
        bad = (q > 1.0) & (remain > 0)
        clipped += int(np.count_nonzero(bad))
        q = np.minimum(q, 1.0)
    else:
        remain, created, q = A, 0, h
    S = rng.binomial(remain, q)
    return remain - S + np.roll(S, 1, axis=0) + np.roll(S, -1, axis=0) + created, clipped


def _triangle(A, m: Triangle, p, rng, remain, created, used) -> int:
    """Merges in one triangle with exact conditional means ``p A_x A_y`` for its three pairs.

    Order the three counts ``N_s <= N_m <= N_l``.  The s-chains merge with m and l by a
    multinomial draw (probabilities ``p N_m``, ``p N_l`` each); of the ``R_m``, ``R_l`` chains
    left, ``Bin(min(R_m, R_l), c R_m R_l / min)`` merge with ``c = p / (1 − 2p N_s + p² N_s
    (N_s − 1))``, which makes ``E[c R_m R_l] = p N_m N_l``.  No chain is used twice.
    """
    kinds = list(m.kinds)
    N = A[kinds]
    order = np.argsort(N, axis=0, kind="stable")
    Ns, Nm, Nl = np.take_along_axis(N, order, axis=0)
    pm, pl = p * Nm, p * Nl
    bad = pm + pl > 1.0
    q1 = np.minimum(pm, 1.0)
    d_sm = rng.binomial(Ns, q1)
    q2 = np.where(q1 < 1.0, pl / np.where(q1 < 1.0, 1.0 - q1, 1.0), 0.0)
    d_sl = rng.binomial(Ns - d_sm, np.minimum(q2, 1.0))
    Rm, Rl = Nm - d_sm, Nl - d_sl
    den = 1.0 - 2.0 * p * Ns + p * p * Ns * (Ns - 1.0)
    c = np.where(den > 0, p / np.where(den > 0, den, 1.0), np.inf)
    bad |= c * Nl > 1.0
    nmin = np.minimum(Rm, Rl)
    q3 = np.where(nmin > 0, c * Rm * Rl / np.maximum(nmin, 1), 0.0)
    d_ml = rng.binomial(nmin, np.minimum(q3, 1.0))
    s, mid, l = order
    loss_sorted = np.stack([d_sm + d_sl, d_sm + d_ml, d_sl + d_ml])
    loss = np.empty_like(loss_sorted)
    np.put_along_axis(loss, order, loss_sorted, axis=0)
    for pos, k in enumerate(kinds):
        remain[k] -= loss[pos]
        used[k] += p * (N.sum(axis=0) - N[pos])
    for d, (u, v) in ((d_sm, (s, mid)), (d_sl, (s, l)), (d_ml, (mid, l))):
        # pair (u, v) of positions: code 0 (0, 1), 1 (0, 2), 2 (1, 2)
        code = u + v - 1
        for cc in range(3):
            created[m.products[cc]] += np.where(code == cc, d, 0)
    return int(np.count_nonzero(bad))


def _with_self(A, m: WithSelf, p, rng, remain, created, used) -> int:
    """Merges (x, y) with conditional mean ``f p A_x A_y`` and (y, y) with ``p A_y (A_y − 1) /
    2``: the smaller of the x and y chains each merges with one of the other with probability
    ``f p`` times the other's count; of the ``R`` y-chains left, ``Bin(⌊R/2⌋, c R (R − 1) /
    (2⌊R/2⌋))`` pairs merge, with ``c = p A_y (A_y − 1) / E[R (R − 1) | A]``."""
    f = m.factor
    Nx, Ny = A[m.x], A[m.y]
    x_first = Nx <= Ny
    n = np.where(x_first, Nx, Ny)
    q = f * p * np.where(x_first, Ny, Nx)
    bad = q > 1.0
    q = np.minimum(q, 1.0)
    d = rng.binomial(n, q)
    R = Ny - d
    ed, ed2 = n * q, n * q * (1.0 - q) + (n * q) ** 2
    eRR = Ny * (Ny - 1.0) - (2.0 * Ny - 1.0) * ed + ed2
    c = np.where(eRR > 0, p * Ny * (Ny - 1.0) / np.where(eRR > 0, eRR, 1.0), 0.0)
    half = R // 2
    q_self = np.where(half > 0, c * R * (R - 1.0) / (2.0 * np.maximum(half, 1)), 0.0)
    bad |= q_self > 1.0
    D = rng.binomial(half, np.minimum(q_self, 1.0))
    remain[m.x] -= d
    remain[m.y] -= d + 2 * D
    created[m.xy] += d
    created[m.yy] += D
    used[m.x] += f * p * Ny
    used[m.y] += f * p * Nx + p * np.maximum(Ny - 1.0, 0.0)
    return int(np.count_nonzero(bad))


def merge_usage(A: np.ndarray, p: float, node_class: int) -> np.ndarray:
    """``P(a chain k merges | A)`` (6, n) at counts ``A`` of nodes of ``node_class``."""
    used = np.zeros(A.shape, dtype=float)
    for m in MERGES[node_class]:
        if isinstance(m, Triangle):
            N = A[list(m.kinds)]
            for pos, k in enumerate(m.kinds):
                used[k] += p * (N.sum(axis=0) - N[pos])
        else:
            used[m.x] += m.factor * p * A[m.y]
            used[m.y] += m.factor * p * A[m.x] + p * np.maximum(A[m.y] - 1.0, 0.0)
    return used


def expected_leaving(A: np.ndarray, h: float, p: float, node_class: int) -> np.ndarray:
    """``E[L | A]`` at real-valued counts ``A`` (6, n) with self pairs closed as ``A²/2``:
    the mean-field node map ``A + h S(A)`` in counts (``docs/monte-carlo.md``)."""
    G = A + split_rates(A, h)
    if p > 0.0:
        G = G + expected_merges(A, p, node_class)
    return G


__all__ = ["MERGES", "NDIR", "Triangle", "WithSelf", "expected_leaving", "expected_merges",
           "merge_usage", "node_events", "split_rates"]
