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


@dataclass(frozen=True)
class MergeTable:
    """Every merge of a lattice's node classes as flat indices ``k·n + node`` into a census
    (6, n): ``tri`` (3, t) the chains of each triangle, ``tri_products`` (3, t) the products
    of its pairs (0, 1), (0, 2), (1, 2); ``x``, ``y``, ``xy``, ``yy``, ``factor`` (w,) the
    pair-with-self samplers.  No index appears twice in one array, so a sampler's counts are
    added with plain fancy indexing."""
    n: int
    tri: np.ndarray
    tri_products: np.ndarray
    x: np.ndarray
    y: np.ndarray
    xy: np.ndarray
    yy: np.ndarray
    factor: np.ndarray

    @classmethod
    def for_classes(cls, node_class: np.ndarray) -> "MergeTable":
        """The table of nodes whose classes are ``node_class`` (n,) (other classes: none)."""
        n = node_class.size
        tri, prod, ws = [], [], []
        for c, merges in MERGES.items():
            nodes = np.flatnonzero(node_class == c)
            if not nodes.size:
                continue
            for m in merges:
                if isinstance(m, Triangle):
                    tri.append(np.array(m.kinds)[:, None] * n + nodes)
                    prod.append(np.array(m.products)[:, None] * n + nodes)
                else:
                    ws.append((m.x * n + nodes, m.y * n + nodes, m.xy * n + nodes,
                               m.yy * n + nodes, np.full(nodes.size, m.factor)))
        cat = lambda parts, shape: (np.concatenate(parts, axis=-1) if parts
                                    else np.zeros(shape, dtype=np.int64))
        w = [cat([p[i] for p in ws], (0,)) for i in range(5)]
        return cls(n, cat(tri, (3, 0)), cat(prod, (3, 0)), *w[:4], w[4].astype(float))

    @classmethod
    def of_class(cls, node_class: int, n: int) -> "MergeTable":
        """The table of ``n`` nodes all of class ``node_class``."""
        return cls.for_classes(np.full(n, node_class))


def expected_merges(A: np.ndarray, p: float, table: MergeTable,
                    exact: bool = False) -> np.ndarray:
    """``E[L − A − splits | A]`` (6, n): the merges' expected change of the census ``A`` (real
    counts allowed); a self pair counts ``A_y² / 2`` (the mean-field closure of ``A_y (A_y −
    1) / 2``, exact for Poisson counts), or with ``exact`` the integer census's ``A_y (A_y −
    1) / 2``: then it is the exact conditional mean."""
    a = np.asarray(A, dtype=float).ravel()
    out = np.zeros_like(a)
    t = table
    for (i, j), c in zip(_PAIRS, range(3)):
        rate = p * a[t.tri[i]] * a[t.tri[j]]
        out[t.tri[i]] -= rate
        out[t.tri[j]] -= rate
        out[t.tri_products[c]] += rate
    if t.x.size:
        rate = t.factor * p * a[t.x] * a[t.y]
        ay = a[t.y]
        self_rate = 0.5 * p * ay * (ay - 1.0 if exact else ay)
        out[t.x] -= rate
        out[t.y] -= rate + 2.0 * self_rate
        out[t.xy] += rate
        out[t.yy] += self_rate
    return out.reshape(np.shape(A))


def merge_usage(A: np.ndarray, p: float, table: MergeTable) -> np.ndarray:
    """``P(a chain k merges | A)`` (6, n) at counts ``A``."""
    a = np.asarray(A, dtype=float).ravel()
    used = np.zeros_like(a)
    t = table
    if t.tri.size:
        N = a[t.tri]
        used[t.tri] = p * (N.sum(axis=0) - N)
    if t.x.size:
        used[t.x] += t.factor * p * a[t.y]
        used[t.y] += t.factor * p * a[t.x] + p * np.maximum(a[t.y] - 1.0, 0.0)
    return used.reshape(np.shape(A))


def split_rates(A: np.ndarray, h: float) -> np.ndarray:
    """``h S_split(A)`` (6, n): every chain splits with probability h into k ± 1."""
    return h * (-A + np.roll(A, 1, axis=0) + np.roll(A, -1, axis=0))


def node_events(A: np.ndarray, h: float, p: float, table: MergeTable,
                rng: np.random.Generator) -> tuple[np.ndarray, int]:
    """The leaving census ``L`` (6, n) of the arrival census ``A`` (6, n, integers), and the
    number of node checks where a probability had to be clipped."""
    clipped = 0
    if p > 0.0:
        a = A.ravel()
        remain = a.copy()
        created = np.zeros_like(a)
        used = np.zeros(a.shape, dtype=float)      # P(a chain k takes part in a merge | A)
        if table.tri.size:
            clipped += _triangle(a, table, p, rng, remain, created, used)
        if table.x.size:
            clipped += _with_self(a, table, p, rng, remain, created, used)
        keep = 1.0 - used
        with np.errstate(divide="ignore", invalid="ignore"):
            q = np.where(keep > 0, h / np.where(keep > 0, keep, 1.0), np.inf)
        bad = (q > 1.0) & (remain > 0)
        clipped += int(np.count_nonzero(bad))
        q = np.minimum(q, 1.0).reshape(A.shape)
        remain, created = remain.reshape(A.shape), created.reshape(A.shape)
    else:
        remain, created, q = A, 0, h
    S = rng.binomial(remain, q)
    return remain - S + np.roll(S, 1, axis=0) + np.roll(S, -1, axis=0) + created, clipped


def _triangle(a, t: MergeTable, p, rng, remain, created, used) -> int:
    """Merges in every triangle with exact conditional means ``p A_x A_y`` for its pairs.

    Order the three counts ``N_s <= N_m <= N_l``.  The s-chains merge with m and l by a
    multinomial draw (probabilities ``p N_m``, ``p N_l`` each); of the ``R_m``, ``R_l`` chains
    left, ``Bin(min(R_m, R_l), c R_m R_l / min)`` merge with ``c = p / (1 − 2p N_s + p² N_s
    (N_s − 1))``, which makes ``E[c R_m R_l] = p N_m N_l``.  No chain is used twice.
    """
    N = a[t.tri]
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
    remain[t.tri] -= loss
    used[t.tri] += p * (N.sum(axis=0) - N)
    # a pair of positions (u, v) has code u + v - 1: (0, 1) 0, (0, 2) 1, (1, 2) 2
    codes = ((d_sm, s + mid - 1), (d_sl, s + l - 1), (d_ml, mid + l - 1))
    for cc in range(3):
        created[t.tri_products[cc]] += sum(np.where(code == cc, d, 0) for d, code in codes)
    return int(np.count_nonzero(bad))


def _with_self(a, t: MergeTable, p, rng, remain, created, used) -> int:
    """Merges (x, y) with conditional mean ``f p A_x A_y`` and (y, y) with ``p A_y (A_y − 1) /
    2``: the smaller of the x and y chains each merges with one of the other with probability
    ``f p`` times the other's count; of the ``R`` y-chains left, ``Bin(⌊R/2⌋, c R (R − 1) /
    (2⌊R/2⌋))`` pairs merge, with ``c = p A_y (A_y − 1) / E[R (R − 1) | A]``."""
    f = t.factor
    Nx, Ny = a[t.x], a[t.y]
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
    remain[t.x] -= d
    remain[t.y] -= d + 2 * D
    created[t.xy] += d
    created[t.yy] += D
    used[t.x] += f * p * Ny
    used[t.y] += f * p * Nx + p * np.maximum(Ny - 1.0, 0.0)
    return int(np.count_nonzero(bad))


def expected_leaving(A: np.ndarray, h: float, p: float, table: MergeTable) -> np.ndarray:
    """``E[L | A]`` at real-valued counts ``A`` (6, n) with self pairs closed as ``A²/2``:
    the mean-field node map ``A + h S(A)`` in counts (``docs/monte-carlo.md``)."""
    G = A + split_rates(A, h)
    if p > 0.0:
        G = G + expected_merges(A, p, table)
    return G


__all__ = ["MERGES", "MergeTable", "Triangle", "WithSelf", "expected_leaving",
           "expected_merges", "merge_usage", "node_events", "split_rates"]
