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
* Before each run :func:`fcm_petsc.solver.free_dropped_objects` (which every solve also
  calls) frees what earlier runs left to Python's garbage collector, so runs do not inherit
  each other's memory.
* Python callbacks (mean over the ranks): the residual and Jacobian methods of the discretisation and the
  multigrid's coarse-operator update are wrapped (in this process only) by timers that also
  open PETSc log events (``FCMBench_*``), so ``-log_view`` shows them; PETSc's own events
  (``KSPSolve``, ``PCSetUp``, ...) are read from its log (``PetscLogEventGetPerfInfo``).

A failing or diverging solver, a PETSc error or the wall-clock limit ends the run with a row
whose ``status`` / ``reason`` say why; nothing is raised.
"""
from __future__ import annotations

import ctypes
import functools
import gc
import os
import resource
import sys
import time
from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from petsc4py import PETSc

from .. import model
from ..lattice import Lattice
from ..problem import Problem
from ..scene import scene_from_dict
from ..solver import SolveError, free_dropped_objects, solve

#: PETSc events read after each run (inclusive times, this rank; the maximum over ranks is kept).
EVENTS = ("SNESSolve", "SNESFunctionEval", "SNESJacobianEval", "SNESLineSearch", "KSPSolve",
          "KSPSetUp", "PCSetUp", "PCApply", "MatMult", "MatLUFactorNum", "MatLUFactorSym",
          "MatILUFactorSym", "MatPtAPNumeric", "MatPtAPSymbolic", "MatAssemblyEnd",
          "VecScatterBegin", "VecScatterEnd")

# -- time spent in the Python callbacks (filled by the wrappers of `instrument`) ---------------
TIMES: dict[str, float] = defaultdict(float)
COUNTS: dict[str, int] = defaultdict(int)
_FINE: list[Lattice | None] = [None]       # the lattice of the run in progress
_INSTRUMENTED: list[str] = []


class TimeLimit(Exception):
    """The run exceeded its wall-clock limit (checked collectively at every Newton step)."""


def instrument() -> list[str]:
    """Wrap the discretisation's residual / Jacobian and the multigrid update with timers.

    Idempotent; returns the wrapped names.  Only this process is affected (no source edited);
    a method that no longer exists is skipped, so a changed core degrades to fewer numbers.
    """
    if _INSTRUMENTED:
        return list(_INSTRUMENTED)
    from .. import assembly, multigrid
    targets = [(getattr(assembly, "Discretisation", None), "residual"),
               (getattr(assembly, "Discretisation", None), "jacobian_values"),
               (getattr(assembly, "Discretisation", None), "assemble_jacobian"),
               (getattr(multigrid, "LatticeMultigrid", None), "update")]
    for cls, name in targets:
        f = getattr(cls, name, None) if cls is not None else None
        if f is None or getattr(f, "_fcm_bench", False):
            continue
        key = "mg_update" if name == "update" else name
        event = PETSc.Log.Event(f"FCMBench_{key}")

        def wrapper(self, *args, _f=f, _key=key, _event=event, **kwargs):
            level = "" if _key == "mg_update" else (
                "_fine" if getattr(self, "lattice", None) is _FINE[0] else "_coarse")
            _event.begin()
            t = time.perf_counter()
            try:
                return _f(self, *args, **kwargs)
            finally:
                TIMES[_key + level] += time.perf_counter() - t
                COUNTS[_key + level] += 1
                _event.end()

        functools.update_wrapper(wrapper, f)
        wrapper._fcm_bench = True
        setattr(cls, name, wrapper)
        _INSTRUMENTED.append(f"{cls.__name__}.{name}")
    return list(_INSTRUMENTED)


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


def available_memory_bytes() -> float:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024
    except OSError:
        pass
    return float("nan")


# -- PETSc log -----------------------------------------------------------------------------------
_EVENT_OBJECTS: dict[str, Any] = {}


def event_times() -> dict[str, float]:
    """Cumulative inclusive time of each of `EVENTS` in the current log stage (this rank)."""
    out = {}
    for name in EVENTS:
        ev = _EVENT_OBJECTS.get(name)
        if ev is None:
            ev = _EVENT_OBJECTS[name] = PETSc.Log.Event(name)
        try:
            out[name] = float(ev.getPerfInfo()["time"])
        except PETSc.Error:          # logging not active
            out[name] = float("nan")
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
    problem = solution.discretisation.problem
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
            self.solution.U.destroy()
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
               unknowns=6 * nz * nx, ranks=comm.getSize(),
               linearized=sc.model.linearize, lateral=sc.domain.lateral)
    problem = Problem.from_scene(sc)
    free_dropped_objects(comm)                  # what earlier runs left behind
    reset_ok = reset_peak_memory()
    base_kb = _status_kb("VmRSS")
    row["load_start"] = _load1()
    events0 = event_times()
    times0, counts0 = dict(TIMES), dict(COUNTS)
    comm.barrier()
    t0 = time.perf_counter()

    def log(line: str) -> None:
        if echo is not None and line.lstrip().startswith("step"):
            echo(line)
        elapsed = allmax(comm, time.perf_counter() - t0)
        if elapsed > time_limit:
            raise TimeLimit(f"wall-clock limit {time_limit:g} s exceeded after {elapsed:.0f} s")

    lattice = solution = stats = None
    status, reason = "ok", ""
    try:
        lattice = Lattice(nz, nx, sc.domain.spacing, sc.domain.periodic, comm)
        _FINE[0] = lattice
        solution = solve(problem, lattice, sc.solver, log=log, scheme=sc.numerics.scheme)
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
    _FINE[0] = None
    peak_kb = peak_memory_kb(reset_ok)
    events1 = event_times()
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
    # callback timers and PETSc events: the mean over the ranks, so that differences of
    # nested times stay consistent (a maximum of each could come from different ranks)
    size = comm.getSize()
    for key in sorted(set(TIMES) | set(times0)):
        row[f"py_{key}_s"] = allsum(comm, TIMES.get(key, 0.0) - times0.get(key, 0.0)) / size
        row[f"n_{key}"] = COUNTS.get(key, 0) - counts0.get(key, 0)
    for name in EVENTS:
        row[f"ev_{name}_s"] = allsum(comm, events1[name] - events0[name]) / size
    run = Run(row)
    if keep and status == "ok":
        run.solution, run.lattice = solution, lattice
    else:
        if solution is not None:
            solution.U.destroy()
        if lattice is not None:
            lattice.destroy()
    return run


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
