"""The Monte-Carlo process of a scene: its boundary data, one step, and its mean-field map.

The state between steps is the integer census ``n`` (6, N) of chains that have just moved into
each node.  One step (:meth:`Process.step`):

1. **inject**: at every (chain, node) whose upstream point lies outside the box through an
   open boundary, Poisson(Ω b) chains, b the density entering there (the background, or the
   ``mean-load`` state, at the open bottom and sides; the inflow surface's ``b_4, b_5``).  At a
   traction surface each surface node keeps a debt account (:class:`Traction`);
2. the **arrival census** ``A = n + injected`` is what the densities are estimated from:
   ``P_k(r) = E[A_k(r)] / Ω`` (folded over mirror images on a wall);
3. **node events** on A (:mod:`.events`): merges, then splits;
4. **move**: every chain goes one edge along its direction (:mod:`.lattice`: reflected at
   walls, absorbed when it leaves through an open boundary).

Taking expectations, the stationary mean obeys ``U = B + Move(U + h S(U))`` with the merging
product closed as a product of means: the ``explicit`` lattice scheme (θ = 0) of the chain
equations, exactly for splitting alone.  :meth:`Process.mean_field` solves it by iterating the
map, which is also how the process's mean relaxes; the rate of that relaxation is the spectral
radius ρ of the linearised map, and ρ ≥ 1 means there is no stationary state.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..chains import geometry
from ..chains.problem import Problem
from ..physics.model import NDIR, source_jacobian
from . import events
from .lattice import (BOTTOM, INTERIOR, LEFT_WALL, MOMENTUM, OUTSIDE, RIGHT_WALL, SIDE, SURFACE,
                      WALL, MonteCarloLattice)


class NoStationaryState(Exception):
    """The mean-field map does not converge: the process has no stationary state."""

    def __init__(self, message: str, rho: float):
        super().__init__(message)
        self.rho = rho


@dataclass
class Traction:
    """The traction surface's debt accounts: one per surface (chain, node) that takes the load.

    Each step an account draws ``X ~ Poisson(Ω b)`` load quanta and owes its debt plus the
    partner chains (1 for 4, 2 for 5; both on a wall node, whose one chain stands for the
    mirror pair) that left its node through the surface in the previous step; it injects
    ``X − min(X, owed)`` and keeps the rest of what it owes as debt.  Per realisation, exactly,
    ``Σ injected + Σ partners − (D_end − D_start) = Σ X``: the force through the surface is
    the load's quanta up to the change of a bounded debt.
    """
    flat: np.ndarray          # (n,) k·N + node of the injected chain
    node: np.ndarray          # (n,) its node
    partners: np.ndarray      # (2, n) 0/1: chains 1, 2 charged against it
    lam: np.ndarray           # (n,) Ω b: load quanta per step


@dataclass
class Process:
    """What a step needs: lattice, probabilities, injection sites and means."""
    lattice: MonteCarloLattice
    problem: Problem
    omega: float
    b: np.ndarray                           # (6, N) density entering at each injection site
    inj_flat: np.ndarray                    # flat (k·N + node) Poisson injection sites
    lam_inj: np.ndarray                     # their means Ω b per step
    traction: Traction | None
    merges: events.MergeTable = field(repr=False)  # every node's merges (events.MERGES)
    dest: np.ndarray = field(repr=False)    # (6N,) flat destinations, 6N when leaving

    @property
    def h(self) -> float:
        return self.lattice.h

    @property
    def p(self) -> float:
        """Probability that a given pair of chains 120° apart merges in a step, h φ0 / Ω."""
        pb = self.problem
        return self.h * pb.merge_weight / self.omega if pb.merging else 0.0

    @classmethod
    def build(cls, lattice: MonteCarloLattice, problem: Problem, omega: float) -> "Process":
        """The process of ``problem`` on ``lattice`` with Ω = ``omega`` quanta per unit density."""
        L, N = lattice, lattice.n_nodes
        b = np.zeros((NDIR, N))
        inflow = np.asarray(problem.total_density(problem.inflow_state), dtype=float)
        for k in range(NDIR):
            sites = np.isin(L.entry[k], (BOTTOM, SIDE))
            b[k, sites] = inflow[k]
        top = np.flatnonzero((L.row == 0) & L.active)
        x_surface = np.arange(L.nx) * L.h
        weights = geometry.row_weights(0, np.arange(L.nx), L.nx, L.side_walls)
        period = L.nx * L.h if L.periodic else None
        rhs = problem.surface_rhs(x_surface, L.h, period, weights)
        rhs = {k: np.array(np.broadcast_to(v, x_surface.shape), dtype=float)
               for k, v in rhs.items()}
        if L.side_walls:       # the wall's mirror-symmetric part (as the continuum's rows)
            ends = 0.5 * (rhs[4][[0, -1]] + rhs[5][[0, -1]])
            rhs[4][[0, -1]] = rhs[5][[0, -1]] = ends
        for k in (4, 5):
            on = top[L.entry[k, top] == SURFACE]
            b[k, on] = rhs[k][L.col[on]]
        b *= L.injection_share
        traction = None
        surface_sites = np.zeros((NDIR, N), dtype=bool)
        if problem.surface == "traction":
            flat, node, partners = [], [], []
            for k, partner in ((4, 1), (5, 2)):
                on = top[L.entry[k, top] == SURFACE]
                wall = np.isin(L.node_class[on], (LEFT_WALL, RIGHT_WALL))
                flat.append(k * N + on)
                node.append(on)
                partners.append(np.stack([(partner == 1) | wall, (partner == 2) | wall]))
                surface_sites[k, on] = True
            flat, node = np.concatenate(flat), np.concatenate(node)
            traction = Traction(flat, node, np.concatenate(partners, axis=1).astype(np.int64),
                                omega * b.ravel()[flat])
        sites = np.isin(L.entry, (SURFACE, BOTTOM, SIDE)) & ~surface_sites
        inj_flat = np.flatnonzero(sites.ravel())
        return cls(L, problem, float(omega), b, inj_flat, omega * b.ravel()[inj_flat], traction,
                   events.MergeTable.for_classes(L.node_class), L.dest.ravel().copy())

    # -- the mean --------------------------------------------------------------------------
    def node_map(self, U: np.ndarray) -> np.ndarray:
        """The mean-field node events ``U + h S(U)`` (6, N) in density units (per class)."""
        phi = self.h * self.problem.merge_weight if self.problem.merging else 0.0
        G = events.expected_leaving(U, self.h, phi, self.merges)
        G[:, self.lattice.node_class == OUTSIDE] = 0.0
        return G

    def move(self, G: np.ndarray) -> np.ndarray:
        """Chains (or densities) ``G`` (6, N) leaving the nodes, where they arrive (6, N)."""
        N = self.lattice.n_nodes
        return np.bincount(self.dest, weights=G.ravel(), minlength=NDIR * N + 1)[:-1] \
            .reshape(NDIR, N)

    def mean_map(self, U: np.ndarray) -> np.ndarray:
        """One step of the mean-field process, ``B + Move(U + h S(U))`` (density units); at a
        traction surface the injection is ``b`` less the partners leaving after the events."""
        G = self.node_map(U)
        A = self.move(G)
        A.ravel()[self.inj_flat] += self.b.ravel()[self.inj_flat]
        t = self.traction
        if t is not None:
            owed = t.partners[0] * G[1, t.node] + t.partners[1] * G[2, t.node]
            A.ravel()[t.flat] += self.b.ravel()[t.flat] - owed
        return A

    def mean_field(self, tol: float = 1e-12, max_steps: int = 1_000_000,
                   start: np.ndarray | None = None) -> tuple[np.ndarray, float, int]:
        """The stationary mean-field state ``U`` (6, N) by iterating :meth:`mean_map` from
        ``start`` (default the background at every active entry), to ``max|ΔU| <= tol ·
        max(1, max U)``; also the spectral radius ρ of the linearised map (from the ratio of
        successive increments) and the iterations.  Raises :class:`NoStationaryState` when the
        increments grow (ρ ≥ 1)."""
        L = self.lattice
        if start is None:
            bg = np.asarray(self.problem.background, dtype=float)
            U = np.where(L.entry != -1, bg[:, None], 0.0)
        else:
            U = np.array(start, dtype=float)
        history: list[float] = []
        rho = 0.0
        for it in range(1, max_steps + 1):
            V = self.mean_map(U)
            delta = float(np.max(np.abs(V - U)))
            U = V
            if not np.isfinite(delta) or delta > 1e12:
                raise NoStationaryState("the mean of the process grows without bound", np.inf)
            history.append(delta)
            if delta <= tol * max(1.0, float(np.max(np.abs(U)))):
                return U, _rate(history), it
            if it % 200 == 0:
                rho = _rate(history)
                # growth sustained over the window and well above round-off: no fixed point
                if rho > 1.0 + 1e-9 and history[-1] > 10.0 * min(history) and it >= 400:
                    raise NoStationaryState(
                        f"the mean of the process grows by a factor {rho:.6f} per step", rho)
        raise NoStationaryState(f"the mean-field map did not reach its fixed point in "
                                f"{max_steps} steps (ρ ≈ {rho:.6f})", rho)

    def spectral_radius(self, U: np.ndarray, steps: int = 20000, tol: float = 1e-5,
                        seed: int = 0) -> float:
        """ρ of the mean-field map linearised at its fixed point ``U``, by power iteration on
        a small random perturbation: a deviation of the mean decays like ρ^steps.  Stops when
        the ratio of successive norms changes by less than ``tol`` over 100 iterations."""
        rng = np.random.default_rng(seed)
        L = self.lattice
        fed = np.isin(L.entry, (INTERIOR, WALL))
        scale = 1e-6 * max(1.0, float(np.max(np.abs(U))))
        base = self.mean_map(U)
        d = np.where(fed, rng.random(U.shape), 0.0)
        d *= scale / np.linalg.norm(d)
        ratios: list[float] = []
        for it in range(steps):
            nxt = self.mean_map(U + d) - base
            norm = float(np.linalg.norm(nxt))
            if norm == 0.0:
                return 0.0
            ratios.append(norm / scale)
            d = nxt * (scale / norm)
            if it >= 200 and it % 100 == 0:
                if abs(ratios[-1] - ratios[-101]) <= tol * ratios[-1]:
                    break
        # the geometric mean of the last ratios (a complex pair makes them oscillate)
        last = np.array(ratios[-50:])
        return float(np.exp(np.mean(np.log(last))))

    def loss_probability(self, U: np.ndarray) -> np.ndarray:
        """Probability (6, N) that a chain arriving at a node with the mean census ``Ω U``
        splits or merges in the step: ``h`` + its merge probability.  Must stay ≤ 1."""
        return self.h + events.merge_usage(self.omega * U, self.p, self.merges)

    def traction_margin(self, U: np.ndarray) -> tuple[float, int]:
        """The smallest mean injection density ``b − partners`` over the traction surface's
        accounts at the mean-field state ``U``, and its node (inf, -1 without traction)."""
        t = self.traction
        if t is None or t.flat.size == 0:
            return math.inf, -1
        G = self.node_map(U)
        incoming = self.b.ravel()[t.flat] - (t.partners[0] * G[1, t.node]
                                             + t.partners[1] * G[2, t.node])
        i = int(np.argmin(incoming))
        return float(incoming[i]), int(t.node[i])

    # -- a realisation's state and step -----------------------------------------------------
    def initial_state(self, U: np.ndarray, rng: np.random.Generator) -> "State":
        """A warm start: Poisson(Ω U) chains at every entry fed by moves (interior and
        reflections), none owed at the surface."""
        L = self.lattice
        n = np.zeros((NDIR, L.n_nodes), dtype=np.int64)
        fed = np.isin(L.entry, (INTERIOR, WALL))
        n[fed] = rng.poisson(np.maximum(self.omega * U[fed], 0.0))
        t = self.traction
        zeros = np.zeros(0 if t is None else t.flat.size, dtype=np.int64)
        return State(n, zeros.copy(), zeros.copy())

    def step(self, state: "State", rng: np.random.Generator) -> "Step":
        """One step of the process (module docstring); updates ``state``."""
        N = self.lattice.n_nodes
        inj = np.zeros(NDIR * N, dtype=np.int64)
        inj[self.inj_flat] = rng.poisson(self.lam_inj)
        quanta = owed = None
        t = self.traction
        if t is not None:
            quanta = rng.poisson(t.lam)
            owed = state.debt + state.partners_out
            cancel = np.minimum(quanta, owed)
            state.debt = owed - cancel
            inj[t.flat] += quanta - cancel
        inj = inj.reshape(NDIR, N)
        A = state.n + inj
        L, clipped = events.node_events(A, self.h, self.p, self.merges, rng)
        if t is not None:
            state_out = t.partners[0] * L[1, t.node] + t.partners[1] * L[2, t.node]
            charged = state.partners_out
            state.partners_out = state_out
        else:
            charged = None
        state.n = np.rint(self.move(L)).astype(np.int64)
        return Step(inj, A, L, clipped, quanta, charged)


@dataclass
class State:
    """The process between steps: ``n`` (6, N) chains just moved into each node; at a traction
    surface each account's ``debt`` and the partners that left its node in the last step."""
    n: np.ndarray
    debt: np.ndarray
    partners_out: np.ndarray


@dataclass
class Step:
    """One step's counts: injected, the arrival census A, the leaving census L, the clipped
    node checks; at a traction surface the load quanta drawn and the partners charged."""
    injected: np.ndarray
    A: np.ndarray
    L: np.ndarray
    clipped: int
    quanta: np.ndarray | None
    charged: np.ndarray | None


def _rate(history: list[float], window: int = 100) -> float:
    """Geometric mean ratio of successive increments over the last ``window`` iterations."""
    h = [d for d in history[-window - 1:] if d > 0]
    if len(h) < 2:
        return 0.0
    return float((h[-1] / h[0]) ** (1.0 / (len(h) - 1)))


def stability_limit(background: np.ndarray, merge_weight: float, merging: bool) -> float:
    """The largest spacing at which forward Euler along the characteristic is stable on the
    uniform ``background``: ``min(−2 Re λ / |λ|²)`` over the eigenvalues λ of dS/dP with
    negative real part (inf if none); 2/9 on the isotropic state (λ = −9)."""
    lam = np.linalg.eigvals(source_jacobian(np.asarray(background, float), merge_weight,
                                            merging))
    neg = lam[lam.real < -1e-12]
    return float(np.min(-2.0 * neg.real / np.abs(neg) ** 2)) if neg.size else math.inf


def momentum_rows(C: np.ndarray, lattice: MonteCarloLattice) -> np.ndarray:
    """Integer momentum (nz, 2) of the chains ``C`` (6, N) held in each row."""
    m = C.T @ MOMENTUM
    return m.reshape(lattice.nz, lattice.nx, 2).sum(axis=1)
