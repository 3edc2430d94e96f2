"""One realisation of the process: burn-in, recorded steps in batches, and what is counted.

A realisation starts from the mean-field state (Poisson chains, :meth:`Process.initial_state`),
runs ``burn_in`` steps, then records ``batches × batch_steps`` steps.  What it counts is
integer and exact: the arrival census summed over each batch (the densities' batch means),
the momentum crossing each row cut per batch (the force through it), the histogram of the
oblique chains at the nodes of the force planes, and the momentum ledger of every region of
rows ``0..j``, whose residual must be zero in every realisation (:func:`ledger_residual`).

Realisation r draws from ``SeedSequence(seed, spawn_key=(r,))`` only, so a realisation is the
same whichever rank runs it and whatever else runs.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..physics.model import NDIR
from . import events
from .lattice import BULK, MOMENTUM, OUTSIDE
from .process import Process, momentum_rows


@dataclass(frozen=True)
class Plan:
    """What every realisation does: ``burn_in`` steps, then ``batches`` batches of
    ``batch_steps`` recorded steps; histograms of the rows ``plane_rows`` in bins of
    ``bin_width`` oblique chains, ``bins`` of them (the last one also counts the overflow);
    ``probe`` the node whose force series gives the autocorrelation time (-1: none);
    ``moments``: also sum the exact conditional mean of the merges (for the exact mean
    equation, :func:`moment_residual`)."""
    seed: int
    burn_in: int
    batches: int
    batch_steps: int
    plane_rows: tuple[int, ...]
    bins: int
    bin_width: int
    probe: int = -1
    moments: bool = False

    @property
    def steps(self) -> int:
        return self.batches * self.batch_steps


@dataclass
class Realisation:
    """The counts of one realisation (integers unless said otherwise).

    ``batch_sums`` (B, 6, N): the arrival census summed over each batch's steps;
    ``batch_cuts`` (B, nz − 1, 2): momentum (units of :data:`MOMENTUM`) crossing each cut
    between rows j and j + 1 downward, per batch; ``hist`` (planes, nx, bins): oblique chains
    at each node of the planes; ``ledger`` (nz, 2): the momentum ledger's residual;
    ``traction`` the traction count identity's residual; ``bulk_events``: |momentum| the
    node events changed at nodes off the walls (all must be 0); ``clipped`` of ``checks``
    node checks; ``halves_z`` (float) the stationarity statistic of the chain count, and of
    the traction debt (NaN without); ``debt`` the mean total debt; ``tau`` the integrated
    autocorrelation time of the probe node's force (steps); ``seconds`` the wall time;
    ``shortfall`` the traction debt's growth over the recorded window over the load quanta
    drawn: the share of the prescribed force the surface did not transmit.
    """
    index: int
    batch_sums: np.ndarray
    batch_cuts: np.ndarray
    hist: np.ndarray
    ledger: np.ndarray
    traction: int
    bulk_events: int
    clipped: int
    checks: int
    halves_z: float
    debt_halves_z: float
    debt: float
    tau: float
    seconds: float
    batch_merges: np.ndarray | None = None
    shortfall: float = 0.0


def realisation_rng(seed: int, index: int) -> np.random.Generator:
    """The stream of realisation ``index``: independent of how realisations are spread."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(index,))))


class _Ledger:
    """The momentum bookkeeping of a process, precomputed once (integer arrays)."""

    def __init__(self, proc: Process):
        L = proc.lattice
        N, nz, nx = L.n_nodes, L.nz, L.nx
        dest = proc.dest.reshape(NDIR, N)
        stays = dest < NDIR * N
        self.nz, self.nx = nz, nx
        self.leaves = (~stays & L.active[None, :]).astype(np.int64)
        final = L.final_type
        d_node = np.where(stays, dest % N, 0)
        src_row = np.broadcast_to(L.row, (NDIR, N))
        dst_row = L.row[d_node]
        m_final = MOMENTUM[final]                                   # (6, N, 2)
        down = (stays & (dst_row == src_row + 1))[..., None]
        up = (stays & (dst_row == src_row - 1))[..., None]
        self.down = np.where(down, m_final, 0)
        self.up = np.where(up, -m_final, 0)
        dm = m_final - MOMENTUM[np.arange(NDIR)][:, None, :]
        reflects = stays & (dm != 0).any(axis=-1)
        self.refl_flat = np.flatnonzero(reflects.ravel())
        self.refl_dm = dm.reshape(-1, 2)[self.refl_flat]
        self.refl_row = np.tile(L.row, NDIR)[self.refl_flat]
        self.wall_nodes = (L.node_class != BULK) & (L.node_class != OUTSIDE)
        self.bulk_nodes = np.flatnonzero(L.node_class == BULK)

    def rows(self, values: np.ndarray) -> np.ndarray:
        """(N, 2) per node → (nz, 2) per row."""
        return values.reshape(self.nz, self.nx, 2).sum(axis=1)

    def step(self, s, acc: dict[str, np.ndarray], lattice) -> int:
        """Book one step ``s`` into ``acc``; returns the |momentum| the node events changed off
        the walls (0) and the momentum (nz − 1, 2) crossing each cut downward."""
        acc["injected"] += momentum_rows(s.injected, lattice)
        events = (s.L - s.A).T @ MOMENTUM                          # (N, 2)
        acc["wall"] += self.rows(np.where(self.wall_nodes[:, None], events, 0))
        acc["absorbed"] += momentum_rows(s.L * self.leaves, lattice)
        if self.refl_flat.size:
            moved = s.L.ravel()[self.refl_flat][:, None] * self.refl_dm
            for c in range(2):
                acc["wall"][:, c] += np.bincount(self.refl_row, weights=moved[:, c],
                                                 minlength=self.nz).astype(np.int64)
        down = self.rows(np.einsum("kn,knc->nc", s.L, self.down))
        up = self.rows(np.einsum("kn,knc->nc", s.L, self.up))
        cut = down[:-1] + up[1:]
        acc["crossing"] += cut
        return int(np.abs(events[self.bulk_nodes]).sum()), cut


def run_realisation(proc: Process, plan: Plan, index: int, start: np.ndarray,
                    progress: Callable[[int, int], None] | None = None) -> Realisation:
    """Realisation ``index`` of ``proc`` from the mean-field state ``start`` (6, N) (densities);
    ``progress(step, total)`` is called now and then (rank 0's line)."""
    t0 = time.perf_counter()
    rng = realisation_rng(plan.seed, index)
    L = proc.lattice
    N, nz = L.n_nodes, L.nz
    ledger = _Ledger(proc)
    state = proc.initial_state(start, rng)
    B, T = plan.batches, plan.batch_steps
    batch_sums = np.zeros((B, NDIR, N), dtype=np.int64)
    batch_cuts = np.zeros((B, nz - 1, 2), dtype=np.int64)
    planes = [L.histogram_nodes(r) for r in plan.plane_rows]
    hist = np.zeros((len(planes), L.nx, plan.bins), dtype=np.int64)
    acc = {key: np.zeros((nz, 2), dtype=np.int64) for key in ("injected", "wall", "absorbed")}
    acc["crossing"] = np.zeros((nz - 1, 2), dtype=np.int64)
    total = np.zeros(plan.steps, dtype=np.int64)
    debt = np.zeros(plan.steps, dtype=np.int64)
    probe = np.zeros(plan.steps if plan.probe >= 0 else 0, dtype=np.int64)
    merges = np.zeros((B, NDIR, N)) if plan.moments else None
    tr = {"quanta": 0, "injected": 0, "charged": 0, "debt_start": 0, "debt_end": 0}
    traction = proc.traction
    clipped = bulk = 0
    start_state = None
    every = max(1, (plan.burn_in + plan.steps) // 50)
    for t in range(plan.burn_in + plan.steps):
        if progress is not None and t % every == 0:
            progress(t, plan.burn_in + plan.steps)
        tt = t - plan.burn_in
        if tt == 0:
            start_state = momentum_rows(state.n, L)
            if traction is not None:
                tr["debt_start"] = int(state.debt.sum())
        s = proc.step(state, rng)
        if tt < 0:
            continue
        clipped += s.clipped
        b = tt // T
        batch_sums[b] += s.A
        moved, cut = ledger.step(s, acc, L)
        bulk += moved
        batch_cuts[b] += cut
        total[tt] = s.A.sum()
        obl = s.A[1] + s.A[2] + s.A[4] + s.A[5]
        for p, nodes in enumerate(planes):
            bins = np.minimum(obl[nodes] // plan.bin_width, plan.bins - 1)
            hist[p] += np.bincount(L.col[nodes] * plan.bins + bins,
                                   minlength=L.nx * plan.bins).reshape(L.nx, plan.bins)
        if plan.probe >= 0:
            probe[tt] = obl[plan.probe]
        if merges is not None and proc.p > 0:
            merges[b] += events.expected_merges(s.A, proc.p, proc.merges, exact=True)
        if traction is not None:
            debt[tt] = state.debt.sum()
            tr["quanta"] += int(s.quanta.sum())
            tr["injected"] += int(s.injected.ravel()[traction.flat].sum())
            tr["charged"] += int(s.charged.sum())
    if traction is not None:
        tr["debt_end"] = int(state.debt.sum())
    end_state = momentum_rows(state.n, L)
    acc["start"], acc["end"] = start_state, end_state
    return Realisation(
        index=index, batch_sums=batch_sums, batch_cuts=batch_cuts, hist=hist,
        ledger=ledger_residual(acc), bulk_events=bulk,
        traction=(tr["injected"] + tr["charged"] - (tr["debt_end"] - tr["debt_start"])
                  - tr["quanta"]) if traction is not None else 0,
        clipped=clipped, checks=NDIR * int(L.active.sum()) * plan.steps,
        halves_z=halves_z(total, T),
        debt_halves_z=halves_z(debt, T) if traction is not None
        else math.nan, debt=float(debt.mean()) if traction is not None else math.nan,
        tau=batch_means(probe)[2] if probe.size else math.nan,
        seconds=time.perf_counter() - t0, batch_merges=merges,
        shortfall=((tr["debt_end"] - tr["debt_start"]) / tr["quanta"]
                   if traction is not None and tr["quanta"] else 0.0))


def ledger_residual(acc: dict[str, np.ndarray]) -> np.ndarray:
    """The force balance of a realisation, exact in integers, for every region of rows
    ``0..j`` over the recorded window:

        C_j(end) − C_j(start) = Σ_{rows ≤ j} (injected − absorbed + wall) − X_j,

    C_j the momentum held in rows ``0..j`` between steps, X_j the momentum carried down across
    the cut below row j (none below the last row), "wall" what reflections and the node
    events at wall nodes changed.  Returns the residual (nz, 2), zero in every realisation."""
    cum = lambda a: np.cumsum(a, axis=0)
    X = np.zeros_like(acc["end"])
    X[:-1] = acc["crossing"]
    return (cum(acc["end"]) - cum(acc["start"])
            - cum(acc["injected"]) + cum(acc["absorbed"]) - cum(acc["wall"]) + X)


def batch_means(series: np.ndarray, batches: int = 20) -> tuple[float, float, float]:
    """Mean, batch-means standard error and integrated autocorrelation time ``τ_int = b ·
    var(batch means) / (2 var(x))`` (steps) of a series."""
    x = np.asarray(series, dtype=float)
    b = x.size // batches
    if b < 1:
        return float(x.mean()) if x.size else math.nan, math.nan, math.nan
    bm = x[:b * batches].reshape(batches, b).mean(axis=1)
    se = bm.std(ddof=1) / math.sqrt(batches)
    var = x.var(ddof=1)
    tau = b * bm.var(ddof=1) / (2 * var) if var > 0 else math.nan
    return float(x.mean()), float(se), float(tau)


def halves_z(series: np.ndarray, batch: int) -> float:
    """Stationarity statistic of a series: (mean of its second half − mean of its first) over
    √2 × the first half's batch-means standard error, batches of ``batch`` steps (at least
    two relaxation times: their means are close to independent).  Student's t with
    :func:`halves_dof` degrees of freedom for a stationary series; a drift makes it grow like
    √T, and growth makes it huge since the first half's spread is the reference (the second
    half's when the first is constant, as a traction debt that is mostly zero)."""
    x = np.asarray(series, dtype=float)
    a, b = x[: x.size // 2], x[x.size // 2:]
    n = max(2, a.size // max(batch, 1))
    _, se, _ = batch_means(a, n)
    if not se > 0:          # a series constant in its first half (a debt mostly zero)
        _, se, _ = batch_means(b, n)
    if not se > 0:
        return 0.0 if a.mean() == b.mean() else math.inf
    return float((b.mean() - a.mean()) / (math.sqrt(2.0) * se))


def halves_dof(steps: int, batch: int) -> int:
    """Degrees of freedom of :func:`halves_z` for a series of ``steps``."""
    return max(2, (steps // 2) // max(batch, 1)) - 1


def moment_residual(proc: Process, r: Realisation, plan: Plan) -> np.ndarray:
    """The exact mean equation of the process evaluated batch by batch on a realisation
    recorded with ``plan.moments`` (B, 6, N), in density units:

        A − [B + Move(A + h S_split(A) + M)],

    ``A`` the batch mean of the arrival census, ``M`` that of the merges' exact conditional
    mean (second moments of the census, no closure); at a traction surface the injection is
    ``b`` less the batch mean of the partners leaving.  Its expectation is zero up to clipped
    events and the batch's two ends (a shift of one step: O(1 / batch_steps))."""
    om, T = proc.omega, plan.batch_steps
    out = np.empty(r.batch_sums.shape)
    t = proc.traction
    inj = np.zeros(proc.b.size)
    inj[proc.inj_flat] = proc.b.ravel()[proc.inj_flat]
    for b in range(r.batch_sums.shape[0]):
        A = r.batch_sums[b] / (T * om)
        G = A + events.split_rates(A, proc.h) + r.batch_merges[b] / (T * om)
        G[:, proc.lattice.node_class == OUTSIDE] = 0.0
        X = proc.move(G) + inj.reshape(A.shape)
        if t is not None:
            owed = t.partners[0] * G[1, t.node] + t.partners[1] * G[2, t.node]
            X.ravel()[t.flat] += proc.b.ravel()[t.flat] - owed
        out[b] = A - X
    return out
