"""One solve of discretised equations: grid sequencing down to coarser grids, Newton and
load continuation on each, the loading path handed from one grid to the next.

:func:`solve_equations` is the driver's entry: the solver options in force
(:func:`~fcm_petsc.solve.options.solver_options`), the grid-sequencing solves first (each a
solve of the same equations on the grid of twice the spacing, options under
:data:`~fcm_petsc.solve.config.COARSE_PREFIX`), then the Newton solve of the equations
themselves from what those left.  It raises :class:`~fcm_petsc.errors.SolveError` (with the
point its loading path left) where the solve does not converge.
"""
from __future__ import annotations

import gc
import time
from functools import partial
from typing import Callable

from petsc4py import PETSc

from ..errors import SolveError, UnphysicalPathError
from . import events
from .config import SolverConfig
from .continuation import PathPoint
from .equations import Equations
from .newton import NewtonSolver, Solution
from .options import coarse_options, options_in_force, solver_options, unused_options
from .stats import SolveStats


def grid_sequence_levels(equations: Equations, config: SolverConfig) -> int:
    """How many grid-sequencing grids to solve on below ``equations``' own: at least
    ``grid_sequence`` (0: none), and more while the coarsest of them has more than
    ``grid_sequence_nodes`` nodes (0: no more) and the next one would have a spacing of at
    most ``grid_sequence_max_spacing``, as far as the grid coarsens.

    Newton from the background takes its damped steps on the coarsest grid, and on deep
    domains they are many (depth 160, spacing 0.25: 13 on the spacing-0.5 lattice; down to
    spacing 2, 94 x 161 nodes, 10 there, each on a sixteenth of the spacing-0.5 unknowns).
    A node count, because on a small domain a lattice coarser than the load needs more of them
    (force 3 on 60 x 15 at spacing 0.5 started on spacing 2: 487 Newton steps against 150);
    a spacing, because one too coarse for the chains' mean free path does not give a start
    (depth 200 from spacing 4: the background's Newton diverged there, 134 steps in all
    against 22 from spacing 2).
    """
    levels, most = config.grid_sequence, config.grid_sequence_nodes
    if levels == 0:
        return 0
    space = equations.space
    nodes = [space.nz * space.nx, *equations.coarse_node_counts()]
    count = 0
    while count < len(nodes) - 1 and (count < levels or (
            most and nodes[count] > most
            and space.h * 2 ** (count + 1) <= config.grid_sequence_max_spacing)):
        count += 1
    return max(count, levels)


def solve_equations(equations: Equations, scene_options: dict[str, str], config: SolverConfig,
                    initial: Callable[[PETSc.Vec], None] | None = None,
                    log: Callable[[str], None] = lambda line: None, *,
                    grid_sequence: int | None = None,
                    on_step: Callable[[int, float], None] | None = None,
                    path: PathPoint | None = None) -> Solution:
    """Solve ``equations``; raise :class:`~fcm_petsc.errors.SolveError` (with the point its
    load continuation left) if they do not converge.

    ``initial(X)`` may fill the initial guess; the default is the inflow state (the
    background, or zero when linearised), reached through ``grid_sequence`` levels of grid
    sequencing (default :func:`grid_sequence_levels`).  A ``path`` point (on the same grid)
    of a failed solve replaces both: this solve continues that loading path from it
    (:meth:`~fcm_petsc.solve.newton.NewtonSolver.solve`), as the fine grid does from a
    failed grid-sequencing solve's, unless ``continuation_resume`` is 0; this call closes
    it.  ``scene_options`` are the scene's PETSc options, ``config`` the resolved fcm ones;
    ``log`` and ``on_step``: as for :class:`~fcm_petsc.solve.newton.NewtonSolver` (every
    solve of the grid sequencing gets them).
    """
    started = time.perf_counter()
    with solver_options(scene_options, equations.linear, equations.space.parallel,
                        equations.solver_defaults(equations.space.parallel),
                        config.options_prefix if config.private else "") as defaults:
        coarser: list[SolveStats] = []
        path = _continued(path, config, log)
        if path is None and initial is None and not equations.linear:
            path = _continued(_grid_sequence(equations, scene_options, config, log, coarser,
                                             grid_sequence, on_step), config, log)
        initial_load, first_step, previous, below = 1.0, None, None, None
        if path is not None:
            initial_load, first_step = path.load, path.first_step
            if path.load < 1.0:
                space = path.equations.space
                log(f"load continuation: continuing the failed solve's loading path from its "
                    f"state at {100 * path.load:.3g} % of the load (on the {space.nx} × "
                    f"{space.nz} lattice)")
            # a grid-sequencing solve's hierarchy: taken over, or closed
            below, path.kept = path.kept, None
        with NewtonSolver(equations, config, log=log, on_step=on_step, below=below) as newton:
            if path is not None:    # its states interpolated by the new multigrid's top transfer
                initial = partial(path.fill, equations, through=newton.mg)
                previous = path.previous_on(equations, newton.mg)
            solution = newton.solve(initial, initial_load, first_step, previous)
        if path is not None:
            path.close()
        del below, newton, initial      # (else they outlive the cleanup below)
        solution.stats.coarser = coarser
        free_dropped_objects(equations.space.da.getComm())
        unused = unused_options()
        solution.stats.options = {**options_in_force(), **config.given}
        solution.stats.unused_options = sorted(set(unused or []) - defaults)
    solution.stats.wall_seconds = time.perf_counter() - started
    if not solution.stats.converged:
        _raise_failure(solution)
    return solution


def _grid_sequence(equations: Equations, scene_options: dict[str, str], config: SolverConfig,
                   log: Callable[[str], None], coarser: list[SolveStats], levels: int | None,
                   on_step: Callable[[int, float], None] | None) -> PathPoint | None:
    """Grid sequencing: solve on the grid of spacing 2h first, for the fine solve to start
    from (:meth:`~fcm_petsc.solve.continuation.PathPoint.fill` interpolates).

    The statistics of the coarse solves (also a failed one) are appended to ``coarser``,
    coarsest first.  They run in the PETSc log stage ``events.GRID_SEQUENCING``, read their
    SNES/KSP/PC options with the prefix ``fcm_coarse_`` (defaults: the fine solve's) and
    nest this ``levels`` times (default :func:`grid_sequence_levels`; 0 switches it off).

    Returns the coarse solution at the full load; where the coarse solve failed, the point
    its load continuation left (the fine grid continues that path), or None (the fine
    solve starts from the inflow state); None too without a coarse grid.
    """
    if levels is None:
        levels = grid_sequence_levels(equations, config)
    coarse = equations.coarser() if levels > 0 else None
    if coarse is None:
        return None
    space = coarse.space
    log(f"grid sequencing: solving on the {space.nx} × {space.nz} lattice "
        f"(spacing {space.h:g}) first")
    try:
        with coarse_options(), events.GRID_SEQUENCING:
            solution = solve_equations(coarse, scene_options, config.for_grid_sequencing(),
                                       log=log, grid_sequence=levels - 1, on_step=on_step)
    except SolveError as exc:
        coarser += exc.stats.levels
        log(f"grid sequencing: the coarse solve failed ({exc})"
            + ("; starting from the background" if exc.path_point is None else ""))
        return exc.path_point
    coarser += solution.stats.levels
    fine = equations.space
    log(f"grid sequencing: back on the {fine.nx} × {fine.nz} lattice")
    return PathPoint(coarse, 1.0, solution.U, kept=solution.kept)


def _continued(path: PathPoint | None, config: SolverConfig,
               log: Callable[[str], None]) -> PathPoint | None:
    """``path``, or None (its states freed) where it is a failed solve's and
    ``continuation_resume`` is 0."""
    if path is None or path.load >= 1.0 or config.continuation_resume:
        return path
    log("load continuation: not continuing the failed solve's loading path "
        "(-fcm_continuation_resume 0): starting from the background")
    path.close()
    return None


def _raise_failure(solution: Solution) -> None:
    """The :class:`~fcm_petsc.errors.SolveError` of a solve that did not converge."""
    s = solution.stats
    why = ("the linear solver failed there" if s.reason == "DIVERGED_LINEAR_SOLVE" else
           "Newton finds no steady state beyond it")
    stalled = (f"; load continuation stalled at {100 * s.load_reached:.3g} % of the load "
               f"after {len(s.continuation)} steps ({why})"
               + (f": {s.path_end}" if s.path_end else "") if s.continuation else "")
    if s.unphysical:
        where = (f"continuation step {len(s.continuation)}" if s.continuation else
                 "the state a failed solve's loading path left")
        raise UnphysicalPathError(
            f"no physical solution on the loading path: at {100 * s.load_reached:.3g} % of "
            f"the load ({where}, {s.newton_iterations} Newton steps) the steady state "
            f"already has a {s.unphysical}", s, solution.path_point)
    fallback = "" if s.direct_fallback in ("", "MUMPS LU") else f"; {s.direct_fallback}"
    raise SolveError(
        f"solver did not converge: SNES {s.reason}, linear solver {s.linear_reason}, "
        f"{s.newton_iterations} Newton steps, {s.linear_iterations} linear "
        f"iterations, last residual {s.final_residual:.3e}{stalled}{fallback}", s,
        solution.path_point)


def free_dropped_objects(comm: PETSc.Comm) -> None:
    """Destroy the PETSc objects whose Python wrappers were collected (collective on ``comm``).

    Since petsc4py 3.18 an object dropped without ``destroy()`` is not freed with its wrapper
    but parked until ``PETSc.garbage_cleanup`` (destruction is collective, and collection
    order differs between ranks).  A solve drops the multigrid hierarchy and the coarse
    lattices: without this each solve in a process kept about 2 KB per fine node for good.
    """
    gc.collect()
    cleanup = getattr(PETSc, "garbage_cleanup", None)
    if cleanup is not None:
        cleanup(comm)
        cleanup(PETSc.COMM_SELF)        # ghosted (local) vectors live on COMM_SELF
