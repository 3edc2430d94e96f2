"""One run of one scene: check, solve, diagnose, write.  ``fcm-run`` is a thin layer on it.

Collective: every rank of the communicator calls :func:`run` with the same arguments.
"""
from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Callable

import numpy as np
import petsc4py
from petsc4py import PETSc

from ..chains.diagnostics import Diagnostics, check
from ..chains.initial import from_file
from ..chains.lattice import Lattice
from ..chains.problem import Problem
from ..chains.solver import solve
from ..errors import (EXIT_OK, EXIT_UNPHYSICAL, OutputError, ResourceError, SceneError,
                      UsageError)
from ..files.layout import RootAttributes, SolverAttributes, SolverSeries
from ..files.output import check_writable, sidecar_paths, write
from ..files.provenance import available_memory_bytes, git_commit, ranks_on_node
from ..largescale.geometry import grid_shape
from ..largescale import predict
from ..largescale.problem import LargeScaleProblem
from ..largescale.run import solve_scene
from ..scene import Scene, estimate_memory_bytes, load_scene
from ..solve.config import SolverConfig
from ..solve.stats import SolveStats
from ..version import __version__


@dataclass
class Solved:
    """A solved scene, ready to be written: its ``grid`` (lattice or Cartesian grid), the owned
    ``densities``, further ``fields`` by dataset name, the solve's ``stats``, the
    ``diagnostics``, the background and inflow states, a ``note`` for the summary line, and
    the layout's description of the grid's ``inactive_nodes``."""
    grid: object
    densities: np.ndarray
    fields: dict[str, np.ndarray]
    stats: SolveStats
    diagnostics: Diagnostics
    background: np.ndarray
    inflow_state: np.ndarray
    note: str
    inactive_nodes: str = "none"


@dataclass
class RunResult:
    """What a run produced: the file, the solver's statistics and the checks; ``cause`` what
    the large-scale equations predicted of the first vanishing density ("" where they did not
    predict it)."""
    scene: Scene
    path: Path
    stats: SolveStats
    diagnostics: Diagnostics
    cause: str = ""

    @property
    def status(self) -> int:
        return EXIT_OK if self.diagnostics.physical else EXIT_UNPHYSICAL


def rank0_print(line: str) -> None:
    """Print on rank 0 of PETSc's world communicator only."""
    PETSc.Sys.Print(line)


def output_path(scene: Scene, output: str | os.PathLike | None) -> Path:
    """The HDF5 file: ``output`` if given, else the scene's ``[output] file``, else the scene
    file's name with ``.h5`` in the working directory."""
    if output is not None:
        return Path(output)
    if scene.output.file is not None:
        return Path(scene.output.file)
    stem = Path(scene.source).stem if scene.source and not scene.source.startswith("<") else "fcm"
    return Path(f"{stem}.h5")


def check_memory(scene: Scene, comm: PETSc.Comm) -> None:
    """Refuse (:class:`~fcm_petsc.errors.ResourceError`) a scene whose estimated memory exceeds
    what this job's nodes have available."""
    mpi = comm.tompi4py()
    need_per_rank = estimate_memory_bytes(scene) / mpi.size
    ranks_here = ranks_on_node(mpi)
    available = available_memory_bytes()
    if available and need_per_rank * ranks_here > available:
        nz, nx = scene.domain.shape
        raise ResourceError(
            f"{scene.source}: [domain] {nx} × {nz} nodes (nx × nz, {scene.domain.unknowns:,} "
            f"unknowns) need about "
            f"{need_per_rank * ranks_here / 2**30:.1f} GiB per node with {mpi.size} ranks, but "
            f"only {available / 2**30:.1f} GiB are available: use more nodes or a coarser spacing")


def run(scene: Scene | str | os.PathLike, output: str | os.PathLike | None = None, *,
        overwrite: bool = False, initial_guess: str | os.PathLike | None = None,
        comm: PETSc.Comm | None = None,
        log: Callable[[str], None] = rank0_print) -> RunResult:
    """Solve ``scene`` (a Scene or a scene file) and write its output files.

    ``initial_guess`` names an earlier output whose densities start Newton (same lattice,
    or interpolated from another one); it is recorded in the output.

    Raises an :class:`~fcm_petsc.errors.FcmError`: ``SceneError`` or ``OptionError`` (bad
    scene or ``-fcm_`` option, before anything is allocated), ``OutputError`` (the file cannot
    or may not be written: checked before the solve), ``ResourceError`` (not enough memory),
    ``InitialGuessError``, ``SolveError`` (no convergence; nothing is written); PETSc's own
    errors propagate as ``petsc4py.PETSc.Error``.  An unphysical result is written with
    ``physical = false``: see ``RunResult.status``.
    """
    comm = comm or PETSc.COMM_WORLD
    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    config = SolverConfig.resolve(scene.solver)
    large_scale = scene.model.equations == "large-scale"
    problem = LargeScaleProblem.from_scene(scene) if large_scale else Problem.from_scene(scene)
    path = output_path(scene, output)
    check_writable(path, overwrite)
    check_memory(scene, comm)
    if large_scale and initial_guess is not None:
        raise UsageError("--initial-guess: the large-scale equations are linear and need none")
    fill = None if initial_guess is None else from_file(initial_guess, problem)
    d = scene.domain
    nz, nx = grid_shape(d.width, d.depth, d.spacing, d.periodic) if large_scale else d.shape
    kind, per_node = ("grid", 2) if large_scale else ("lattice", 6)
    log(f"fcm-petsc {__version__}: {scene.source}: {d.width:g} × {d.depth:g} λ (width × depth) "
        f"at spacing {d.spacing:g}: {nx} × {nz} nodes (nx × nz"
        f"{', a Cartesian grid' if large_scale else ''}), "
        f"{per_node * nz * nx:,} unknowns, {_count(comm.getSize(), 'rank')}")
    cause = ""
    if large_scale:
        r = solve_scene(scene, problem, comm, config, log)
        solved = Solved(r.grid, r.densities, {"J": r.current}, r.stats, r.diagnostics,
                        problem.background, problem.background, r.note)
        cause = predict.cause(r.vanishing)
    else:
        if predict.predictable(scene):
            cause = predict.cause(predict.predicted_vanishing(scene, comm))
            log(f"prediction: {cause}")
        lattice = Lattice.for_domain(scene.domain, comm)
        solution = solve(problem, lattice, scene.solver, log=log, scheme=scene.numerics.scheme,
                         config=config, initial=None if fill is None else partial(fill, lattice))
        P = solution.densities()
        solved = Solved(lattice, P, {}, solution.stats,
                        check(lattice, P, problem.background, problem.applied_force(),
                              problem.surface),
                        problem.background, problem.total_density(problem.inflow_state), "",
                        "last node of every odd row" if lattice.side_walls else "none")
    stats, diag, grid = solved.stats, solved.diagnostics, solved.grid
    log(stats.multigrid)
    write(path, grid, solved.densities,
          _root_attributes(scene, solved, stats.options, initial_guess),
          _solver_attributes(stats, diag),
          SolverSeries(residual_history=stats.residual_history,
                       residual_solve=stats.residual_solve,
                       linear_iterations_per_step=stats.linear_iterations_per_step,
                       row_force_z=diag.row_force_z, row_force_x=diag.row_force_x,
                       level_unknowns=[s.unknowns for s in stats.levels],
                       level_newton_iterations=[s.newton_iterations for s in stats.levels],
                       level_linear_iterations=[s.linear_iterations for s in stats.levels],
                       level_seconds=[s.own_seconds for s in stats.levels]),
          extra_fields=solved.fields)
    for line in summary_lines(stats, diag, path, kind, solved.note):
        log(line)
    return RunResult(scene, path, stats, diag, cause)


def _root_attributes(scene: Scene, solved: Solved, options: dict[str, str],
                     initial_guess) -> RootAttributes:
    import h5py
    import mpi4py
    lattice = solved.grid
    mpi = lattice.da.getComm().tompi4py()
    return RootAttributes(
        scene=scene.to_toml(),
        equations=scene.model.equations,
        grid="cartesian" if scene.model.equations == "large-scale" else "triangular",
        background=solved.background,
        inflow_state=solved.inflow_state,
        spacing=lattice.h, nx=lattice.nx, nz=lattice.nz,
        width=scene.domain.width, depth=scene.domain.depth,
        lateral=scene.domain.lateral, surface=scene.domain.surface,
        bottom=scene.domain.bottom,
        # with side walls the last node of every odd row lies h/2 past the right wall: its
        # P and stresses are NaN (its x, z are the lattice's)
        inactive_nodes=solved.inactive_nodes,
        linearized=scene.model.linearize,
        fcm_petsc_version=__version__,
        petsc_version=".".join(str(v) for v in PETSc.Sys.getVersion()),
        petsc4py_version=petsc4py.__version__,
        mpi4py_version=mpi4py.__version__,
        h5py_version=h5py.version.version,
        numpy_version=np.__version__,
        mpi_size=mpi.size,
        git_commit=mpi.bcast(git_commit() if mpi.rank == 0 else None, root=0),
        petsc_options=" ".join(f"-{k} {v}".rstrip() for k, v in sorted(options.items())),
        command_line=" ".join(sys.argv),
        initial_guess="" if initial_guess is None else str(Path(initial_guess).resolve()),
        created=time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    )


def _solver_attributes(stats: SolveStats, diag: Diagnostics) -> SolverAttributes:
    return SolverAttributes(
        converged=stats.converged, reason=stats.reason,
        linear_reason=stats.linear_reason, linear_problem=stats.linear_problem,
        physical=diag.physical, finite=diag.finite,
        newton_iterations=stats.newton_iterations,
        jacobian_evaluations=stats.jacobian_evaluations,
        linear_iterations=stats.linear_iterations,
        setup_seconds=stats.setup_seconds, solve_seconds=stats.solve_seconds,
        unknowns=stats.unknowns, final_residual=stats.final_residual,
        min_density=diag.min_density,
        min_density_location=diag.min_location,
        max_density=diag.max_density,
        force_balance_deviation=diag.force_balance_deviation,
        surface_force=np.asarray(diag.surface_force), wall_force=np.asarray(diag.wall_force),
        multigrid=stats.multigrid,
        levels=len(stats.levels),
        newton_iterations_all_levels=stats.newton_iterations_all_levels,
        linear_iterations_all_levels=stats.linear_iterations_all_levels,
        wall_seconds=stats.wall_seconds,
    )


def summary_lines(stats: SolveStats, diag: Diagnostics, path: Path, kind: str = "lattice",
                  note: str = "") -> list[str]:
    """The closing summary of a run: how the solve converged, on the fine ``kind`` (lattice
    or grid) and on all of them; the densities' range and the ``note`` on them (the
    large-scale prediction); the force balance in words; the files written."""
    x, z, k = diag.min_location
    head = f"{'converged' if stats.converged else 'not converged'} ({stats.reason})"
    if stats.linear_problem:
        fine = f"one linear solve of {_count(stats.linear_iterations, 'iteration')}"
    else:
        fine = (f"{_count(stats.newton_iterations, 'Newton step')} and "
                f"{_count(stats.linear_iterations, 'linear iteration')} on the fine {kind}")
    lines = [f"{head}: {fine} ({stats.unknowns:,} unknowns; set-up {stats.setup_seconds:.2f} s, "
             f"solve {stats.solve_seconds:.2f} s)"]
    if len(stats.levels) > 1:
        share = stats.own_seconds / stats.wall_seconds if stats.wall_seconds > 0 else math.nan
        lines.append(f"all {_count(len(stats.levels), kind)}: "
                     f"{_count(stats.newton_iterations_all_levels, 'Newton step')}, "
                     f"{_count(stats.linear_iterations_all_levels, 'linear iteration')}, "
                     f"{stats.wall_seconds:.2f} s (the fine {kind} {100 * share:.0f} % of it)")
    lines.append(f"densities from {diag.min_density:.4g} (chain {k} at x = {x:.4g}, z = "
                 f"{z:.4g}) to {diag.max_density:.4g}{note}")
    lines.append(f"force balance: {diag.force_summary()}")
    side = sidecar_paths(path)
    lines.append(f"wrote {path} (and {side['xmf'].name}, {side['json'].name} beside it)")
    return lines


def _count(n: int, noun: str) -> str:
    """``n`` and ``noun``, plural unless n is 1."""
    return f"{n:,} {noun}" + ("" if n == 1 else "s")



__all__ = ["run", "RunResult", "OutputError", "SceneError"]
