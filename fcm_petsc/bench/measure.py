"""One measured solve: wall time, peak memory, load average, iteration counts, where time went.

What is measured (and said in the report):

* ``wall_s``: from before the lattice (DMDA) is created to the end of ``solver.solve``,
  between barriers, so it includes the set-up (index arrays, the multigrid hierarchy) and
  the SNES solve; ``setup_s`` / ``solve_s`` are the solver's own split.
* ``peak_rss_mb``: the peak resident set size of each process during the run, summed over
  the ranks.  Linux's high-water mark is reset before each run (``/proc/self/clear_refs``,
  value 5) after ``malloc_trim``, so a run is not charged for an earlier, larger one; it
  includes the interpreter, numpy and the PETSc libraries (``base_rss_mb``, the resident
  size just before the run, is recorded beside it).  Where the reset is refused the
  lifetime peak (``getrusage`` ``ru_maxrss``) is recorded and ``memory_note`` says so.
* ``load_start`` / ``load_end``: ``os.getloadavg()[0]`` (1-minute load) around the run; this
  job's own ranks count in it.
* Before each run :func:`fcm_petsc.solve.sequencing.free_dropped_objects` (which every solve also
  calls) frees what earlier runs left to Python's garbage collector, so runs do not inherit
  each other's memory.
* Where the time went (means over the ranks), read from PETSc's log
  (``PetscLogEventGetPerfInfo``) in the run's stage and in the grid-sequencing stage: PETSc's
  own events (``KSPSolve``, ``PCSetUp``, ...) and the core's (:mod:`fcm_petsc.solve.events`): the
  residual and the Jacobian's entries and assembly, ``_fine`` on the run's lattice and
  ``_coarse`` on every other (grid-sequencing lattices, multigrid levels), and the
  multigrid's coarse-operator update.
* The solve is :func:`fcm_petsc.chains.solver.solve` itself; the wall-clock limit is checked at
  every Newton step through its ``on_step`` hook.

A failing or diverging solver, a PETSc error or the wall-clock limit ends the run with a row
whose ``status`` / ``reason`` say why; nothing is raised.
"""
from __future__ import annotations

import ctypes
import gc
import math
import os
import resource
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from petsc4py import PETSc

from ..chains.lattice import Lattice
from ..chains.problem import Problem
from ..chains.solver import solve
from ..errors import SolveError
from ..physics import model
from ..scene import scene_from_dict
from ..solve import events as fcm_events
from ..solve.config import SolverConfig
from ..solve.sequencing import free_dropped_objects

#: PETSc events read after each run (inclusive times, this rank, every stage of a solve).
EVENTS = ("SNESSolve", "SNESFunctionEval", "SNESJacobianEval", "SNESLineSearch", "KSPSolve",
          "KSPSetUp", "PCSetUp", "PCApply", "MatMult", "MatLUFactorNum", "MatLUFactorSym",
          "MatILUFactorSym", "MatPtAPNumeric", "MatPtAPSymbolic", "MatAssemblyEnd",
          "VecScatterBegin", "VecScatterEnd")


class TimeLimit(Exception):
    """The run exceeded its wall-clock limit (checked collectively at every Newton step)."""


# -- memory --------------------------------------------------------------------------------------
def _libc():
    try:
        return ctypes.CDLL("libc.so.6")
    except OSError:
        return None


_LIBC = _libc()


def _status_kb(key: str) -> float:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(key + ":"):
                    return float(line.split()[1])
    except OSError:
        pass
    return float("nan")


def reset_peak_memory() -> bool:
    """Release freed heap memory and reset this process's RSS high-water mark."""
    gc.collect()
    if _LIBC is not None:
        try:
            _LIBC.malloc_trim(0)
        except AttributeError:
            pass
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def peak_memory_kb(reset_ok: bool) -> float:
    """Peak RSS in KiB since the last reset (or over the process lifetime)."""
    if reset_ok:
        hwm = _status_kb("VmHWM")
        if np.isfinite(hwm):
            return hwm
    return float(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)


# -- PETSc log -----------------------------------------------------------------------------------
_EVENT_OBJECTS: dict[str, Any] = {}
#: The stages a run's solves log into: the current one (getPerfInfo's None), where the run's
#: own solve logs, and the one of the grid-sequencing solves.
_RUN, _GRID_SEQUENCING = None, fcm_events.GRID_SEQUENCING.id


def _perf(event, stage: int | None) -> tuple[float, float]:
    """(count, time) of ``event`` in ``stage`` (an id, or the current one), this rank."""
    try:
        info = event.getPerfInfo(stage)
    except PETSc.Error:          # logging not active
        return math.nan, math.nan
    return float(info["count"]), float(info["time"])


def _sum(pairs) -> tuple[float, float]:
    """(count, time) summed over ``(event, stage)`` pairs."""
    counts, times = zip(*(_perf(e, st) for e, st in pairs))
    return sum(counts), sum(times)


def _callback_log() -> dict[str, tuple[float, float]]:
    """(count, time) of the core's callbacks: ``residual``, ``jacobian_values`` and
    ``assemble_jacobian`` (entries and insertion) ``_fine`` (the operator of the run's own solve)
    and ``_coarse`` (grid-sequencing solves and multigrid levels), and ``mg_update``."""
    def fine(kind: str):
        return [(getattr(fcm_events.SOLVE, kind), _RUN)]

    def coarse(kind: str):
        return [(getattr(fcm_events.SOLVE, kind), _GRID_SEQUENCING)] + [
            (getattr(fcm_events.MG_LEVEL, kind), st) for st in (_RUN, _GRID_SEQUENCING)]

    out = {}
    for level, which in (("fine", fine), ("coarse", coarse)):
        out[f"residual_{level}"] = _sum(which("residual"))
        values = _sum(which("jacobian_values"))
        insert = _sum(which("jacobian_insert"))
        out[f"jacobian_values_{level}"] = values
        out[f"assemble_jacobian_{level}"] = (insert[0], values[1] + insert[1])
    out["mg_update"] = _sum([(fcm_events.MG_UPDATE, st) for st in (_RUN, _GRID_SEQUENCING)])
    return out


def event_times() -> dict[str, float]:
    """Cumulative inclusive time of each of `EVENTS` over a solve's stages (this rank)."""
    out = {}
    for name in EVENTS:
        ev = _EVENT_OBJECTS.get(name)
        if ev is None:
            ev = _EVENT_OBJECTS[name] = PETSc.Log.Event(name)
        out[name] = _sum([(ev, _RUN), (ev, _GRID_SEQUENCING)])[1]
    return out


# -- MPI helpers ---------------------------------------------------------------------------------
def mpi(comm: PETSc.Comm):
    return comm.tompi4py()


def allmax(comm: PETSc.Comm, value: float) -> float:
    from mpi4py import MPI
    return float(mpi(comm).allreduce(value, op=MPI.MAX))


def allsum(comm: PETSc.Comm, value: float) -> float:
    from mpi4py import MPI
    return float(mpi(comm).allreduce(value, op=MPI.SUM))


def gather_field(lattice: Lattice, owned: np.ndarray) -> np.ndarray | None:
    """The whole ``(nz, nx, ...)`` field on rank 0 of the lattice's communicator (None elsewhere)."""
    comm = mpi(lattice.da.getComm())
    b = lattice.block
    parts = comm.gather(((b.ys, b.ye, b.xs, b.xe), np.ascontiguousarray(owned)), root=0)
    if comm.rank != 0:
        return None
    full = np.empty((lattice.nz, lattice.nx) + owned.shape[2:], dtype=owned.dtype)
    for (ys, ye, xs, xe), arr in parts:
        full[ys:ye, xs:xe] = arr
    return full


def response_field(solution) -> np.ndarray:
    """Owned ``σ_zz - σ_zz,bg`` (ny, nx) of a solution."""
    problem = solution.equations.problem
    P = solution.densities()
    return model.stress(P - np.asarray(problem.background))["zz"]


# -- one run -------------------------------------------------------------------------------------
@dataclass
class Run:
    """A measured solve: its CSV ``row`` and, when kept and converged, the solution."""
    row: dict
    solution: Any = None
    lattice: Lattice | None = None

    @property
    def ok(self) -> bool:
        return self.row.get("status") == "ok"

    def release(self) -> None:
        if self.solution is not None:
            self.solution.close()
        if self.lattice is not None:
            # (while the lattice lives: the communicator may go with its DMDA)
            free_dropped_objects(self.lattice.da.getComm())
            self.lattice.destroy()
        self.solution = self.lattice = None


def _load1() -> float:
    try:
        return float(os.getloadavg()[0])
    except OSError:
        return float("nan")


def run_case(scene: dict, solver: str, solver_options: dict[str, str], *,
             comm: PETSc.Comm | None = None, time_limit: float = float("inf"),
             keep: bool = False, echo: Callable[[str], None] | None = None,
             labels: dict | None = None) -> Run:
    """Solve the scene table ``scene`` with ``solver_options`` added to its ``[solver]``.

    Collective on ``comm`` (default ``PETSc.COMM_WORLD``).  ``keep`` keeps the solution (for
    error evaluation; call `Run.release` after).  ``echo`` receives Newton progress lines.
    """
    comm = comm or PETSc.COMM_WORLD
    d = dict(scene)
    d["solver"] = {**scene.get("solver", {}), **solver_options}
    sc = scene_from_dict(d, source=f"<bench {labels or ''}>")
    nz, nx = sc.domain.shape
    row: dict[str, Any] = dict(labels or {})
    row.update(solver=solver, scheme=sc.numerics.scheme, spacing=sc.domain.spacing,
               width=sc.domain.width, depth=round(sc.domain.depth, 6), nz=nz, nx=nx,
               unknowns=sc.domain.unknowns, ranks=comm.getSize(),
               linearized=sc.model.linearize, lateral=sc.domain.lateral)
    problem = Problem.from_scene(sc)
    config = SolverConfig.resolve(sc.solver)
    free_dropped_objects(comm)                  # what earlier runs left behind
    reset_ok = reset_peak_memory()
    base_kb = _status_kb("VmRSS")
    row["load_start"] = _load1()
    events0, callbacks0 = event_times(), _callback_log()
    comm.barrier()
    t0 = time.perf_counter()

    def log(line: str) -> None:
        if echo is not None and line.lstrip().startswith("step"):
            echo(line)

    def on_step(its: int, fnorm: float) -> None:
        elapsed = allmax(comm, time.perf_counter() - t0)
        if elapsed > time_limit:
            raise TimeLimit(f"wall-clock limit {time_limit:g} s exceeded after {elapsed:.0f} s")

    lattice = solution = stats = None
    status, reason = "ok", ""
    try:
        lattice = Lattice.for_domain(sc.domain, comm)
        solution = solve(problem, lattice, sc.solver, log=log, scheme=sc.numerics.scheme,
                         config=config, on_step=on_step)
        stats = solution.stats
        if not stats.converged:
            status, reason = "failed", f"SNES {stats.reason}, KSP {stats.linear_reason}"
    except SolveError as e:
        stats, status = e.stats, "failed"
        reason = f"SNES {e.stats.reason}, KSP {e.stats.linear_reason}"
    except TimeLimit as e:
        status, reason = "time limit", str(e)
    except PETSc.Error as e:
        status, reason = "PETSc error", f"PETSc error {e.ierr}: {_petsc_message(e)}"
    comm.barrier()
    wall = allmax(comm, time.perf_counter() - t0)
    peak_kb = peak_memory_kb(reset_ok)
    events1, callbacks1 = event_times(), _callback_log()
    row.update(status=status, reason=reason, wall_s=wall, load_end=_load1(),
               peak_rss_mb=allsum(comm, peak_kb) / 1024.0,
               base_rss_mb=allsum(comm, base_kb) / 1024.0,
               memory_note="" if reset_ok else "lifetime peak (ru_maxrss): reset refused")
    if stats is not None:
        row.update(newton_its_all=stats.newton_iterations_all_levels,
                   linear_its_all=stats.linear_iterations_all_levels,
                   snes_solves=sum(1 + len(s.continuation) for s in stats.levels),
                   grid_sequencing=bool(stats.coarser),
                   continuation_steps=sum(len(s.continuation) for s in stats.levels))
        per_step = list(stats.linear_iterations_per_step)
        row.update(newton_its=stats.newton_iterations, linear_its=stats.linear_iterations,
                   lin_per_step_mean=(stats.linear_iterations / stats.newton_iterations
                                      if stats.newton_iterations else float("nan")),
                   lin_per_step_max=max(per_step) if per_step else float("nan"),
                   lin_per_step=" ".join(map(str, per_step)),
                   jacobian_evals=stats.jacobian_evaluations,
                   setup_s=stats.setup_seconds, solve_s=stats.solve_seconds,
                   final_residual=stats.final_residual, snes_reason=stats.reason,
                   ksp_reason=stats.linear_reason,
                   mg_levels=len(stats.multigrid.splitlines()) if stats.multigrid else 0)
    # callback and PETSc events: the mean over the ranks, so that differences of nested
    # times stay consistent (a maximum of each could come from different ranks)
    size = comm.getSize()
    for key in sorted(callbacks1):
        (n0, s0), (n1, s1) = callbacks0[key], callbacks1[key]
        row[f"py_{key}_s"] = allsum(comm, s1 - s0) / size
        row[f"n_{key}"] = int(n1 - n0) if math.isfinite(n1 - n0) else math.nan
    for name in EVENTS:
        row[f"ev_{name}_s"] = allsum(comm, events1[name] - events0[name]) / size
    run = Run(row)
    if keep and status == "ok":
        run.solution, run.lattice = solution, lattice
    else:
        if solution is not None:
            solution.close()
        if lattice is not None:
            lattice.destroy()
    return run


def breakdown(r: dict) -> dict:
    """Where a run's wall time went, from the core's callback events and PETSc's own.

    ``t_outside``: wall time outside every ``SNESSolve`` (the solver builds lattices,
    discretisations, the multigrid hierarchy and, with grid sequencing, interpolates the
    coarse solution: Python and numpy with PETSc object creation).  Inside ``SNESSolve``
    (all solves of the run: the grid-sequencing solves on coarser lattices first) the disjoint
    parts measured so with PETSc 3.18 (the preconditioner set-up is logged outside
    ``KSPSolve``): function evaluations (the residual callback, line search included),
    Jacobian evaluations (the Jacobian callback, with the multigrid's coarse operators),
    ``PCSetUp`` (factorisations, smoother set-up), ``KSPSolve`` (Krylov iterations) and the
    rest (SNES vector work).  The numpy parts of the callbacks are the core's residual and
    Jacobian-entry events (all levels).  Times are means over the ranks; shares are of the
    wall time.
    """
    def g(k):
        v = r.get(k)
        return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan

    def total(*keys):
        return sum(v for v in map(g, keys) if np.isfinite(v))

    wall, snes = g("wall_s"), g("ev_SNESSolve_s")
    res_py = total("py_residual_fine_s", "py_residual_coarse_s")
    jac_py = total("py_jacobian_values_fine_s", "py_jacobian_values_coarse_s")
    fev, jev = g("ev_SNESFunctionEval_s"), g("ev_SNESJacobianEval_s")
    ksp, pcsetup = g("ev_KSPSolve_s"), g("ev_PCSetUp_s")
    other = snes - fev - jev - ksp - pcsetup
    if other < -0.05 * snes:           # PCSetUp nested in KSPSolve (another PETSc version)
        pcsetup, other = 0.0, snes - fev - jev - ksp
    out = {"t_outside": wall - snes, "t_residual_py": res_py, "t_jacobian_py": jac_py,
           "t_petsc_callbacks": (fev - res_py) + (jev - jac_py), "t_pcsetup": pcsetup,
           "t_ksp": ksp, "t_other": other, "t_mg_update": g("py_mg_update_s"),
           "t_snes": snes}
    out["t_python"] = out["t_outside"] + res_py + jac_py
    for k in ("outside", "residual_py", "jacobian_py", "petsc_callbacks", "pcsetup", "ksp",
              "other", "mg_update", "python"):
        out[f"share_{k}"] = out[f"t_{k}"] / wall if wall else math.nan
    return out


def _petsc_message(e: PETSc.Error) -> str:
    """PETSc's own message lines (petsc4py puts its traceback in the exception text)."""
    lines = [ln.strip() for ln in str(e).splitlines() if ln.strip()]
    detail = [ln for ln in lines[1:] if not ln.startswith("[0] P") or "()" not in ln]
    return " | ".join(detail[:3]) or (lines[0] if lines else "see PETSc's message on stderr")


# -- progress ------------------------------------------------------------------------------------
class Printer:
    """Progress lines on rank 0 of ``comm``, flushed, with the elapsed time of the bench."""

    def __init__(self, comm: PETSc.Comm, verbose: bool = False):
        self.rank = comm.getRank()
        self.t0 = time.perf_counter()
        self.verbose = verbose

    def __call__(self, text: str) -> None:
        if self.rank == 0:
            sys.stdout.write(f"[{time.perf_counter() - self.t0:7.1f} s] {text}\n")
            sys.stdout.flush()

    def newton(self, line: str) -> None:
        if self.verbose:
            self("      " + line.strip())


def describe_run(row: dict) -> str:
    """One progress line for a finished run."""
    if row.get("status") != "ok":
        extra = f"{row.get('status')}: {row.get('reason')}"
    else:
        extra = (f"Newton {row.get('newton_its')}, linear {row.get('linear_its')} "
                 f"({row.get('lin_per_step_mean', float('nan')):.2f}/step)")
    return (f"{row.get('unknowns', 0):>10,} unknowns  wall {row.get('wall_s', float('nan')):7.2f} s"
            f"  peak {row.get('peak_rss_mb', float('nan')):7.0f} MB  load "
            f"{row.get('load_end', float('nan')):4.2f}  {extra}")
