"""The ensemble: realisations spread over MPI ranks, combined in realisation order on rank 0.

Realisation r runs on rank ``r mod size`` and draws from its own stream, so it is the same on
any number of ranks; rank 0 adds the realisations to an :class:`Ensemble` in the order
0, 1, 2, ..., so every sum is made in the same order whatever the rank count, and the results
are the same to the bit.  Standard errors come from the batch means of all realisations
(R × B of them, R · B − 1 degrees of freedom: batches much longer than the autocorrelation
time are close to independent); the spread of the R realisation means gives a second
estimate, kept as a check.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..physics import model
from .process import Process
from .realisation import Plan, Realisation, run_realisation

#: σ components a batch's densities give (``model.stress``).
COMPONENTS = ("xx", "xz", "zz")


def _stress(P: np.ndarray) -> np.ndarray:
    """(…, 6, N) densities → (…, 3, N) stress components xx, xz, zz."""
    s = model.stress(np.moveaxis(P, -2, -1))
    return np.stack([s[c] for c in COMPONENTS], axis=-2)


@dataclass
class _Moments:
    """Running first and second moments of samples about a fixed reference (exact order)."""
    ref: np.ndarray
    n: int = 0
    s1: np.ndarray | None = None
    s2: np.ndarray | None = None

    def add(self, x: np.ndarray) -> None:
        """Add samples ``x`` (k, ...) one after another."""
        d = x - self.ref
        if self.s1 is None:
            self.s1, self.s2 = np.zeros_like(self.ref), np.zeros_like(self.ref)
        for row in d:
            self.s1 += row
            self.s2 += row * row
        self.n += d.shape[0]

    @property
    def mean(self) -> np.ndarray:
        return self.ref + self.s1 / self.n

    @property
    def standard_error(self) -> np.ndarray:
        """Standard error of the mean (NaN with fewer than 2 samples)."""
        if self.n < 2:
            return np.full_like(self.ref, np.nan)
        var = (self.s2 - self.s1 * self.s1 / self.n) / (self.n - 1)
        return np.sqrt(np.maximum(var, 0.0) / self.n)


@dataclass
class Ensemble:
    """The realisations of one run, combined in realisation order (see the module docstring).

    ``reference`` (6, N): the mean-field densities (folded), the moments' reference.
    """
    process: Process
    plan: Plan
    reference: np.ndarray
    keep_batches: bool = True
    realisations: list[dict] = field(default_factory=list)
    hist: np.ndarray | None = None
    batch_stress_zz: list[np.ndarray] = field(default_factory=list)

    def __post_init__(self) -> None:
        L = self.process.lattice
        act = L.active
        ref = np.where(act, self.reference, 0.0)
        self._P = _Moments(ref)
        self._S = _Moments(_stress(ref))
        self._P_real = _Moments(ref)
        self._S_real = _Moments(_stress(ref))
        self._cuts = _Moments(np.zeros((L.nz - 1, 2)))

    @property
    def count(self) -> int:
        return len(self.realisations)

    def add(self, r: Realisation) -> None:
        """Add realisation ``r`` (the next in order)."""
        if r.index != self.count:
            raise ValueError(f"realisation {r.index} added as number {self.count}")
        proc, plan = self.process, self.plan
        L = proc.lattice
        scale = 1.0 / (plan.batch_steps * proc.omega)
        P = np.nan_to_num(L.fold(r.batch_sums * scale))           # (B, 6, N)
        S = _stress(P)
        self._P.add(P)
        self._S.add(S)
        self._P_real.add(P.mean(axis=0)[None])
        self._S_real.add(S.mean(axis=0)[None])
        self._cuts.add(r.batch_cuts * (cut_force_units(proc) / plan.batch_steps))
        if self.keep_batches:
            self.batch_stress_zz.extend(S[:, 2].reshape(-1, L.nz, L.nx))
        self.hist = r.hist.copy() if self.hist is None else self.hist + r.hist
        self.realisations.append({
            "index": r.index, "ledger": int(np.abs(r.ledger).max(initial=0)),
            "traction": int(r.traction), "bulk_events": int(r.bulk_events),
            "clipped": int(r.clipped), "checks": int(r.checks), "halves_z": r.halves_z,
            "debt_halves_z": r.debt_halves_z, "debt": r.debt, "tau": r.tau,
            "shortfall": r.shortfall,
            "seconds": r.seconds})

    # -- results ---------------------------------------------------------------------------
    @property
    def densities(self) -> tuple[np.ndarray, np.ndarray]:
        """Ensemble mean and standard error (6, N) of the densities (batch means)."""
        return self._masked(self._P.mean), self._masked(self._P.standard_error)

    @property
    def stress(self) -> tuple[np.ndarray, np.ndarray]:
        """Mean and standard error (3, N) of σ_xx, σ_xz, σ_zz."""
        return self._masked(self._S.mean), self._masked(self._S.standard_error)

    @property
    def realisation_stress_error(self) -> np.ndarray:
        """Standard error (3, N) of the stress from the spread of the realisation means."""
        return self._masked(self._S_real.standard_error)

    @property
    def cut_force(self) -> tuple[np.ndarray, np.ndarray]:
        """Mean and standard error (nz − 1, 2) of the force (x, z) through each row cut."""
        return self._cuts.mean, self._cuts.standard_error

    def _masked(self, a: np.ndarray) -> np.ndarray:
        return np.where(self.process.lattice.active, a, np.nan)

    def total(self, key: str) -> int:
        return int(sum(r[key] for r in self.realisations))


def cut_force_units(proc: Process) -> np.ndarray:
    """Force (x, z) per unit of chain momentum crossing a row cut in one step:
    ``(√3 h / 4Ω, 3 h / 4Ω)`` (a chain quantum carries density 1/Ω; docs/monte-carlo.md)."""
    h, om = proc.h, proc.omega
    return np.array([math.sqrt(3.0) * h / (4 * om), 3.0 * h / (4 * om)])


def run_ensemble(proc: Process, plan: Plan, start: np.ndarray, reference: np.ndarray,
                 schedule: Callable[["Ensemble"], int], comm=None,
                 report: Callable[[str], None] | None = None,
                 keep_batches: bool = True) -> Ensemble | None:
    """Run realisations until ``schedule(ensemble)`` (rank 0's decision, broadcast) asks for no
    more than there are; return the :class:`Ensemble` on rank 0, None elsewhere.  ``comm``:
    an mpi4py communicator (None: serial); ``report``: rank 0's progress lines."""
    rank, size = (0, 1) if comm is None else (comm.rank, comm.size)
    ens = Ensemble(proc, plan, reference, keep_batches) if rank == 0 else None
    done = 0
    clock = _Clock(plan, size, report) if rank == 0 else None
    while True:
        target = schedule(ens) if rank == 0 else None
        if comm is not None:
            target = comm.bcast(target, root=0)
        if target <= done:
            break
        if clock is not None:
            clock.target = target
        for r in range(done, target):
            owner = r % size
            if owner == rank:
                progress = clock.progress if clock is not None else None
                result = run_realisation(proc, plan, r, start, progress)
                if rank != 0:
                    comm.send(result, dest=0, tag=r)
            elif rank == 0:
                result = comm.recv(source=owner, tag=r)
            if rank == 0:
                ens.add(result)
                clock.finished(r + 1)
        done = target
    return ens


class _Clock:
    """Rank 0's progress line: realisations done, and an estimate of the time left from its own
    pace (every rank runs about the same number of realisations of the same length)."""

    def __init__(self, plan: Plan, size: int, report: Callable[[str], None] | None):
        self.plan, self.size, self.report = plan, size, report
        self.start = time.perf_counter()
        self.last = -math.inf
        self.target = 0
        self.done = 0
        self.own_steps = 0          # steps rank 0 has run, finished realisations included

    def progress(self, step: int, total: int) -> None:
        now = time.perf_counter()
        if self.report is None or now - self.last < 5.0 or self.own_steps + step == 0:
            return
        self.last = now
        per = total
        run = self.own_steps + step
        own_left = math.ceil(max(self.target - self.done, 0) / self.size) * per - step
        pace = (now - self.start) / run if run else math.nan
        self.report(f"fcm-mc: {self.done}/{self.target} realisations done, realisation "
                    f"{self.done + 1}: step {step}/{total}; about {_duration(own_left * pace)} "
                    f"left")

    def finished(self, done: int) -> None:
        self.done = done
        if done % self.size == 1 or self.size == 1:
            self.own_steps += self.plan.burn_in + self.plan.steps
        now = time.perf_counter()
        if self.report is not None and (now - self.last >= 5.0 or done == self.target):
            elapsed = now - self.start
            self.report(f"fcm-mc: {done}/{self.target} realisations done, "
                        f"{elapsed * self.size / done:.3g} s each per rank, about "
                        f"{_duration((self.target - done) * elapsed / done)} left")
            self.last = now


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "? s"
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


__all__ = ["COMPONENTS", "Ensemble", "cut_force_units", "run_ensemble"]
