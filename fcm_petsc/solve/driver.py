"""SNES / KSP / PC set-up and the solve of one scene.

Defaults are set in code (:mod:`fcm_petsc.solve.options`), then ``setFromOptions`` so the scene's
``[solver]`` table and the command line win.  With ``-pc_type mg`` (the default) the
preconditioner is geometric multigrid on the lattice hierarchy
(:mod:`fcm_petsc.chains.multigrid`).  A linear scene (no merging, or linearised) is solved by one
linear solve with the operator assembled once (``-snes_type ksponly``).
"""
from __future__ import annotations

import gc
from functools import partial
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from petsc4py import PETSc

from . import events
from ..chains.assembly import Discretisation
from ..chains.diagnostics import first_zero, negative_density, path_end
from .direct import background_grows, direct_failure, switch_to_direct
from ..chains.lattice import Lattice
from ..chains.multigrid import (KeptHierarchy, LatticeMultigrid, coarse_lattice, coarse_shape,
                        interpolation)
from ..errors import SolveError, UnphysicalPathError
from .options import (COARSE_PREFIX, coarse_options, fcm_option, options_in_force,
                      solver_options, unused_options)
from ..chains.problem import Problem
from .stagnation import StagnationTest, finishing_goal

SNES_REASONS = {v: k for k, v in vars(PETSc.SNES.ConvergedReason).items() if k.isupper()}
#: A SNES that stops on a small step (CONVERGED_SNORM_RELATIVE) has converged only if the
#: residual fell too: by this factor, or below the floor.  The trust-region Newton stopped so
#: at |F| = 1.4 (from 1.5) on scenes that have no solution; converged solves end far below
#: (snes_rtol 1e-10, snes_atol 1e-12).
SNORM_RESIDUAL_DROP = 1e-6
SNORM_RESIDUAL_FLOOR = 1e-9
#: A Newton step with a finishing goal (:func:`finishing_goal`) keeps the multigrid's coarse
#: operators where the solve's residual is below this fraction of its start: the state is
#: then within the last Newton steps of the solution and a rebuild only costs (depth 200, h =
#: 0.5: 3.6 s of all-at-once Galerkin products, about 2 s of today's nonscalable ones; its
#: fourth and last fine step took 7 linear iterations with the operators of step 0, 13 with
#: rebuilt ones).  Above it, as in a grid-sequencing
#: solve to 1e-2, a step with a goal can follow a large move (the 1.4 M scene's spacing-0.25
#: solve: |F| 3.7 -> 0.17 of a 4e-3 target), and a kept operator cost 7 more iterations.
KEEP_COARSE_RESIDUAL = 1e-3
KSP_REASONS = {v: k for k, v in vars(PETSc.KSP.ConvergedReason).items() if k.isupper()}


def grid_sequence_levels(lattice: Lattice) -> int:
    """How many grid-sequencing lattices to solve on below ``lattice``: ``-fcm_grid_sequence``
    (0: none), and more while the coarsest of them has more than ``-fcm_grid_sequence_nodes``
    nodes (0: no more) and the next one would have a spacing of at most
    ``-fcm_grid_sequence_max_spacing``, as far as the lattice coarsens.

    Newton from the background takes its damped steps on the coarsest lattice, and on deep
    domains they are many (depth 160, spacing 0.25: 13 on the spacing-0.5 lattice, 60 % of the
    run; down to spacing 2, 94 x 161 nodes: 10 steps there and 26 % of a run 43 % shorter).
    A node count, because on a small domain a lattice coarser than the load needs more of them
    (force 3 on 60 x 15 at spacing 0.5 started on spacing 2: 487 Newton steps against 150);
    a spacing, because one too coarse for the chains' mean free path does not give a start
    (depth 200 from spacing 4: the background's Newton diverged there, 134 steps in all
    against 22 from spacing 2).
    """
    levels = int(fcm_option("fcm_grid_sequence"))
    most = int(fcm_option("fcm_grid_sequence_nodes"))
    widest = float(fcm_option("fcm_grid_sequence_max_spacing"))
    if levels == 0:
        return 0
    shape, count = (lattice.nz, lattice.nx), 0
    while shape is not None and (count < levels or (
            most and shape[0] * shape[1] > most and lattice.h * 2 ** (count + 1) <= widest)):
        shape = coarse_shape(*shape, lattice.periodic)
        count += shape is not None
    return max(count, levels)


def _grid_sequence(problem: Problem, lattice: Lattice, scene_options: dict[str, str], log,
                   scheme: str, coarser: list["SolveStats"], levels: int | None,
                   on_step=None, limiter_spacing: float | None = None) -> "PathPoint | None":
    """Grid sequencing: solve on the lattice of spacing 2h first, for the fine solve to start
    from (:meth:`PathPoint.fill` interpolates).

    The statistics of the coarse solves (also a failed one) are appended to ``coarser``,
    coarsest first.  They run in the PETSc log stage ``events.GRID_SEQUENCING``.

    ``levels`` (default :func:`grid_sequence_levels`) nests this that many times; 0 switches
    it off.  Newton on the fine lattice then starts close to its solution, which on deep domains
    saves most of the damped steps from the background.  The coarse solves read their
    SNES/KSP/PC options with the prefix ``fcm_coarse_`` (defaults: the fine solve's).
    The coarse solves keep the fine lattice's ``limiter_spacing`` (default ``lattice.h``).

    Returns the coarse solution at the full load; where the coarse solve failed, the point
    its load continuation left (the fine lattice continues that path), or None (the fine
    solve starts from the inflow state); None too without a coarse lattice.
    """
    if levels is None:
        levels = grid_sequence_levels(lattice)
    coarse = coarse_lattice(lattice) if levels > 0 else None
    if coarse is None:
        return None
    log(f"grid sequencing: solving on the {coarse.nz} x {coarse.nx} lattice "
        f"(spacing {coarse.h:g}) first")
    try:
        with coarse_options(), events.GRID_SEQUENCING:
            coarse_solution = solve_scheme(problem, coarse, scene_options, log=log,
                                           scheme=scheme, grid_sequence=levels - 1,
                                           options_prefix=COARSE_PREFIX, on_step=on_step,
                                           limiter_spacing=limiter_spacing or lattice.h)
    except SolveError as exc:
        coarser += exc.stats.levels
        log(f"grid sequencing: the coarse solve failed ({exc})"
            + ("; starting from the background" if exc.path_point is None else ""))
        return exc.path_point
    coarser += coarse_solution.stats.levels
    log(f"grid sequencing: back on the {lattice.nz} x {lattice.nx} lattice")
    return PathPoint(coarse, 1.0, coarse_solution.U, kept=coarse_solution.kept)


def _continued(path: "PathPoint | None", log) -> "PathPoint | None":
    """``path``, or None (its state freed) where it is a failed solve's and
    ``-fcm_continuation_resume`` is 0."""
    if path is None or path.load >= 1.0 or int(fcm_option("fcm_continuation_resume")):
        return path
    log("load continuation: not continuing the failed solve's loading path "
        "(-fcm_continuation_resume 0): starting from the background")
    path.free()
    return None


#: Where the loading path's states predict a density to vanish within the next increment,
#: the increment is cut to this multiple of the distance to it (a little past it, so that
#: the next converged state is negative rather than one more short of it).
AIM_PAST_ZERO = 1.1


def _continue_in_load(attempt, start: PETSc.Vec, X: PETSc.Vec, stats: "SolveStats",
                      log, unphysical: Callable[[PETSc.Vec], str],
                      heading: Callable[[PETSc.Vec, PETSc.Vec, float, float], str],
                      min_step: float, done: float = 0.0,
                      vanishing: Callable[[list[PETSc.Vec], list[float]], float] | None = None,
                      first_step: float | None = None,
                      previous: tuple[float, PETSc.Vec] | None = None, secant: bool = False
                      ) -> tuple[float, PETSc.Vec, float | None,
                                 tuple[float, PETSc.Vec] | None] | None:
    """Load continuation: reach the full load through solved fractions of it.

    ``start`` is the converged state at the fraction ``done`` (0: the inflow state; at a
    larger fraction it is checked as the steps' states are).  Each
    step starts Newton from the last converged state; a failed step is retried with a
    quarter of the increment it tried, a successful one doubles it, unless
    ``vanishing(states, fractions)``, from the last three converged states (or two, once a
    solve of this path, or of the one it continues, has failed), predicts a density to
    vanish before the next target: then the next target is just past that fraction
    (:data:`AIM_PAST_ZERO`).  ``-fcm_continuation_steps`` bounds the number of
    attempts, ``min_step`` the smallest increment.
    A converged fraction whose state is unphysical (``unphysical(X)`` says why) ends it: the
    loading path has left the physical states.  Where it stalls instead,
    ``heading(before, last, f_before, f_last)`` says where the path was going (recorded as
    ``stats.path_end``).  ``X`` ends as the last converged state.  ``previous``: the
    converged state before ``start`` on its path, with its fraction (a path continued from
    a failed solve's; freed here).  With ``secant`` a Newton solve with two converged
    states behind it (``previous`` counts) starts on the line through them, extrapolated to
    its target, instead of at the last (a handed-on path lies near a fold of the loading
    path, where from the last state Newton's steps are damped to a fifth for ten steps and
    more).

    Returns, when the path ended short of the full load, a converged state on it with its
    fraction, for another solve to continue from, and the first increment to try from it
    (None: ``-fcm_continuation_first_step``): the last physical state where the path ended
    unphysical, with the increment to just past the fraction where, interpolated between it
    and the negative state, a density crossed zero; the state two before its last where it
    stalled.  None when it reached the full load or has no such state
    (other than the inflow state).  ``first_step`` overrides the first increment.  The
    fourth element is the converged state before the one handed on, with its fraction,
    where there is one (else None).
    """
    first = done
    step = first_step or float(fcm_option("fcm_continuation_first_step"))
    failed = done > 0.0         # a Newton solve of this path failed (or of the one it continues)
    earlier, before, last = start.copy(), start.copy(), start.copy()
    fractions = [done]          # of the converged states, the last three kept
    if previous is not None:
        fractions = [previous[0], done]
        previous[1].copy(before)
        previous[1].destroy()
    stats.unphysical = unphysical(start) if done > 0.0 else ""
    for _ in range(int(fcm_option("fcm_continuation_steps")) if not stats.unphysical else 0):
        target = min(1.0, done + step)
        last.copy(X)
        if secant and len(fractions) > 1:   # X = last + (target - done) (last - before) / Δ
            slope = (target - done) / (done - fractions[-2])
            X.axpby(-slope, 1.0 + slope, before)
        log(f"load continuation: load factor {target:.4g} (last converged {done:.4g})")
        ok = attempt(target, X)
        stats.continuation.append((target, ok))
        if ok:
            earlier, before, last = before, last, earlier
            X.copy(last)
            fractions = [*fractions[-2:], target]
            done, step = target, 2.0 * step
            if done >= 1.0:
                break
            stats.unphysical = unphysical(X)
            if stats.unphysical:
                break
            if vanishing is not None and (len(fractions) == 3 or failed and len(fractions) == 2):
                zero = vanishing([earlier, before, last][-len(fractions):], fractions)
                if done < zero < done + step:
                    step = AIM_PAST_ZERO * (zero - done)
        else:   # a quarter of the increment tried (less than the step where capped at 1)
            failed = True
            step = 0.25 * (target - done)
            if step < min_step:
                break
    last.copy(X)
    stats.load_reached = done
    if first < done < 1.0 and not stats.unphysical:
        stats.path_end = heading(before, last, fractions[-2], done)
    # a path that stalled is handed on two states back: the last ones lie close to its
    # fold, which a finer lattice may have at a smaller load
    back = 2 if not stats.unphysical and len(fractions) == 3 else 1
    kept, other = (earlier, before) if back == 2 else (before, earlier)
    # (one back: the state before the kept one, on a path of three states, goes with it)
    behind = (fractions[-3], other) if back == 1 and len(fractions) == 3 else None
    if behind is None:
        other.destroy()
    if len(fractions) > back and 0.0 < fractions[-1 - back] and done < 1.0:
        handed, hint = fractions[-1 - back], None
        if stats.unphysical and vanishing is not None:
            # between the last physical state and the negative one: where it crossed zero
            zero = vanishing([before, last], fractions[-2:])
            if handed < zero:
                hint = min(AIM_PAST_ZERO * (zero - handed), done - handed)
        last.destroy()
        return handed, kept, hint, behind
    for v in (last, kept, *(behind[1:] if behind else ())):
        v.destroy()
    return None


@dataclass
class SolveStats:
    """What the solve did (recorded in the output's ``solver`` group)."""
    converged: bool = False
    reason: str = ""
    linear_reason: str = ""
    linear_problem: bool = False
    newton_iterations: int = 0
    jacobian_evaluations: int = 0
    linear_iterations: int = 0
    linear_iterations_per_step: list[int] = field(default_factory=list)
    residual_history: list[float] = field(default_factory=list)
    residual_solve: list[int] = field(default_factory=list)  # the solve of each entry
    solves: int = 0              # SNES solves: the full-load attempt, then continuation steps
    final_residual: float = float("nan")
    setup_seconds: float = 0.0
    solve_seconds: float = 0.0
    wall_seconds: float = 0.0    # the whole solve() call, its grid-sequencing solves included
    unknowns: int = 0
    multigrid: str = ""
    unused_options: list[str] = field(default_factory=list)
    options: dict[str, str] = field(default_factory=dict)   # every option in force
    continuation: list[tuple[float, bool]] = field(default_factory=list)  # (load factor, ok)
    load_reached: float = 1.0    # fraction of the load solved when continuation gave up
    unphysical: str = ""         # why the state at load_reached is unphysical (if it is)
    path_end: str = ""           # where a stalled loading path was heading (diagnostics)
    direct_fallback: str = ""    # "MUMPS LU" where the multigrid was replaced, or why LU failed
    direct_retry: bool = False   # the full load solved again with MUMPS after the multigrid failed
    coarser: list["SolveStats"] = field(default_factory=list)  # grid sequencing, coarsest first

    @property
    def levels(self) -> list["SolveStats"]:
        """The statistics of every solve made: the grid-sequencing ones, then this one."""
        return [*self.coarser, self]

    @property
    def newton_iterations_all_levels(self) -> int:
        return sum(s.newton_iterations for s in self.levels)

    @property
    def linear_iterations_all_levels(self) -> int:
        return sum(s.linear_iterations for s in self.levels)

    @property
    def own_seconds(self) -> float:
        """Set-up and solve of this level's own Newton solver (its coarser levels excluded)."""
        return self.setup_seconds + self.solve_seconds


@dataclass
class PathPoint:
    """A converged state ``U`` on ``lattice`` at the fraction ``load`` of the loads: a
    solution (load 1), or a state on a loading path that ended short of the full load,
    for another solve to continue from."""
    lattice: Lattice
    load: float
    U: PETSc.Vec
    first_step: float | None = None   # the increment to try first from it (None: the option's)
    #: the converged state before ``U`` on its path, with its fraction (where there is one)
    previous: tuple[float, PETSc.Vec] | None = None
    #: the multigrid hierarchy of the solve that reached it, for the finer lattice's solve
    kept: KeptHierarchy | None = None

    def fill(self, lattice: Lattice, X: PETSc.Vec,
             through: LatticeMultigrid | None = None) -> None:
        """Write this state into ``X`` on ``lattice`` (this point's, or the next finer one:
        interpolated, through the top transfer of ``lattice``'s multigrid ``through`` where
        that is from this point's lattice), as an initial guess; used once: it frees ``U``."""
        self._write(self.U, lattice, X, through)
        self.U.destroy()

    def previous_on(self, lattice: Lattice, through: LatticeMultigrid | None = None
                    ) -> tuple[float, PETSc.Vec] | None:
        """:attr:`previous`, on ``lattice`` as :meth:`fill` writes ``U`` (a new vector; the
        point's own is freed)."""
        if self.previous is None:
            return None
        load, U = self.previous
        X = lattice.da.createGlobalVec()
        self._write(U, lattice, X, through)
        U.destroy()
        self.previous = None
        return load, X

    def free(self) -> None:
        """Free the states of a point that is not continued."""
        self.U.destroy()
        if self.previous is not None:
            self.previous[1].destroy()
            self.previous = None

    def _write(self, U: PETSc.Vec, lattice: Lattice, X: PETSc.Vec,
               through: LatticeMultigrid | None) -> None:
        if self.lattice is lattice:
            U.copy(X)
        elif through is None or not through.interpolate(self.lattice, U, X):
            P = interpolation(self.lattice, lattice)
            P.mult(U, X)
            P.destroy()


@dataclass
class Solution:
    """The unknown ``U`` (``P``, or ``P - background`` when linearised) on ``lattice``.
    A failed solve's load continuation leaves ``path_point`` (:func:`_continue_in_load`)."""
    lattice: Lattice
    discretisation: Discretisation
    U: PETSc.Vec
    stats: SolveStats
    path_point: PathPoint | None = None
    #: a grid-sequencing solve's multigrid hierarchy, for the next finer lattice's
    kept: KeptHierarchy | None = None

    def densities(self) -> np.ndarray:
        """Owned chain densities ``P``, shape ``(ny_owned, nx_owned, 6)`` (a copy)."""
        return self.discretisation.problem.total_density(self.lattice.owned_array(self.U).copy())


def solve(problem: Problem, lattice: Lattice, scene_options: dict[str, str],
          initial: Callable[[Lattice, PETSc.Vec], None] | None = None,
          log: Callable[[str], None] = lambda line: None,
          scheme: str = "second-order", *, grid_sequence: int | None = None,
          options_prefix: str = "",
          on_step: Callable[[int, float], None] | None = None) -> Solution:
    """Solve ``problem`` on ``lattice`` with ``scheme``; raise :class:`SolveError` if it does
    not converge.  Arguments as for :func:`solve_scheme`.

    The ``positive`` scheme of a nonlinear problem is the trapezoidal rule's solution where
    that is non-negative (second order, rows conserved to round-off), and the limited scheme's
    (θ = max(½, 1 - 1/(h r))) only where it is not: the trapezoidal rule is solved first, and
    its solves are recorded before the limited scheme's (``stats.coarser``) when that follows.
    Solving the limited scheme directly costs Newton its smoothness (θ has a kink at h r = 2:
    on a depth-200 scene Newton from the background on the spacing-1 grid-sequencing lattice
    diverged, where the trapezoidal rule converges in 39 steps) and can end
    at an extra, limited solution (a 60° load on a periodic 40 x 20 slab: min density 0.22,
    row forces 2 % off, where the trapezoidal solution has 0.40, rows to round-off).
    """
    args = dict(initial=initial, log=log, grid_sequence=grid_sequence,
                options_prefix=options_prefix, on_step=on_step)
    if scheme != "positive" or problem.linear:
        return solve_scheme(problem, lattice, scene_options, scheme=scheme, **args)
    log("positive scheme: the trapezoidal rule first")
    point = None
    try:
        first = solve_scheme(problem, lattice, scene_options, scheme="second-order", **args)
    except SolveError as exc:
        spent, why, point = exc.stats.levels, str(exc), exc.path_point
    else:
        why = negative_density(lattice, first.densities())
        if not why:
            log("positive scheme: the trapezoidal solution is non-negative: kept")
            return first
        why = f"a {why}"
        spent = first.stats.levels
        first.U.destroy()
    log(f"positive scheme: the trapezoidal rule's solve is not the answer ({why}); solving "
        "with the limiter")
    try:
        solution = solve_scheme(problem, lattice, scene_options, scheme="positive",
                                path=point, **args)
    except SolveError as exc:
        exc.stats.coarser = spent + exc.stats.coarser
        raise
    solution.stats.coarser = spent + solution.stats.coarser
    return solution


def solve_scheme(problem: Problem, lattice: Lattice, scene_options: dict[str, str],
                 initial: Callable[[Lattice, PETSc.Vec], None] | None = None,
                 log: Callable[[str], None] = lambda line: None,
                 scheme: str = "second-order", *, grid_sequence: int | None = None,
                 options_prefix: str = "",
                 on_step: Callable[[int, float], None] | None = None,
                 limiter_spacing: float | None = None,
                 path: PathPoint | None = None) -> Solution:
    """Solve ``problem`` on ``lattice`` with ``scheme`` as it is; raise :class:`SolveError`
    (with the path point its load continuation left) if it does not converge.

    ``initial(lattice, U)`` may fill the initial guess; the default is the inflow state
    (the background, or zero when linearised), reached through ``grid_sequence`` levels of
    grid sequencing (default ``-fcm_grid_sequence``).  A ``path`` point (on ``lattice``) of
    a failed solve replaces both: this solve continues that loading path from it
    (:meth:`NewtonSolver.solve`), as the fine lattice does from a failed grid-sequencing
    solve's, unless ``-fcm_continuation_resume`` is 0.  The SNES, KSP and PC read their options
    with ``options_prefix``.  ``log`` and ``on_step``: as for :class:`NewtonSolver` (every
    solve of the grid sequencing gets them); ``limiter_spacing``: the h of the positive
    scheme's θ (:class:`~fcm_petsc.chains.assembly.Discretisation`), for a lattice standing in for
    a finer one.
    """
    started = time.perf_counter()
    parallel = lattice.da.getComm().getSize() > 1
    with solver_options(scene_options, problem.linear, parallel) as defaults:
        coarser: list[SolveStats] = []
        path = _continued(path, log)
        if path is None and initial is None and not problem.linear:
            path = _continued(_grid_sequence(problem, lattice, scene_options, log, scheme,
                                             coarser, grid_sequence, on_step,
                                             limiter_spacing), log)
        initial_load, first_step, previous, below = 1.0, None, None, None
        if path is not None:
            initial_load, first_step = path.load, path.first_step
            if path.load < 1.0:
                log(f"load continuation: continuing the failed solve's loading path from its "
                    f"state at {100 * path.load:.3g} % of the load (on the {path.lattice.nz} "
                    f"x {path.lattice.nx} lattice)")
            # a grid-sequencing solve's hierarchy: taken over, or freed
            below, path.kept = path.kept, None
        newton = NewtonSolver(problem, lattice, scheme, options_prefix, log=log,
                              on_step=on_step, limiter_spacing=limiter_spacing, below=below)
        if path is not None:    # its states interpolated by the new multigrid's top transfer
            initial = partial(path.fill, through=newton.mg)
            previous = path.previous_on(lattice, newton.mg)
        solution = newton.solve(initial, initial_load, first_step, previous)
        # (else they outlive the free_dropped_objects below)
        del below, newton, initial
        solution.stats.coarser = coarser
        free_dropped_objects(lattice.da.getComm())
        unused = unused_options()
        solution.stats.options = options_in_force()
        solution.stats.unused_options = sorted(set(unused or []) - defaults)
    solution.stats.wall_seconds = time.perf_counter() - started
    if not solution.stats.converged:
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
                f"already has a {s.unphysical}", s,
                solution.path_point)
        fallback = "" if s.direct_fallback in ("", "MUMPS LU") else f"; {s.direct_fallback}"
        raise SolveError(
            f"solver did not converge: SNES {s.reason}, linear solver {s.linear_reason}, "
            f"{s.newton_iterations} Newton steps, {s.linear_iterations} linear "
            f"iterations, last residual {s.final_residual:.3e}{stalled}{fallback}", s,
            solution.path_point)
    return solution


def free_dropped_objects(comm: PETSc.Comm) -> None:
    """Destroy the PETSc objects whose Python wrappers were collected (collective on ``comm``).

    Since petsc4py 3.18 an object dropped without ``destroy()`` is not freed with its wrapper
    but parked until ``PETSc.garbage_cleanup`` (destruction is collective, and collection
    order differs between ranks).  A solve drops its residual and ghost vectors, the
    grid-sequencing solution and the whole multigrid hierarchy: without this each solve in
    a process kept about 2 KB per fine node for good.
    """
    gc.collect()
    cleanup = getattr(PETSc, "garbage_cleanup", None)
    if cleanup is not None:
        cleanup(comm)
        cleanup(PETSc.COMM_SELF)        # ghosted (local) vectors live on COMM_SELF


class NewtonSolver:
    """SNES on one lattice: the discretisation, its Jacobian, the multigrid and the callbacks.

    Build it while the solver options are in force (:func:`solve` does, inside
    :func:`~fcm_petsc.solve.options.solver_options`): ``setFromOptions`` reads them, under the
    options ``prefix``.  :meth:`solve` runs Newton, with load continuation where it fails at the
    full load, and returns the :class:`Solution`.

    ``log(line)`` receives the progress lines; ``on_step(its, fnorm)``, if given, is called at
    every Newton step after its line, on every rank (it may raise to end the solve: the
    exception leaves ``snes.solve``).  ``stats`` fills as the solve goes.  ``below``: the
    hierarchy a grid-sequencing solve on the lattice of twice the spacing kept
    (:meth:`~fcm_petsc.chains.multigrid.LatticeMultigrid.keep`), which the multigrid takes over;
    a grid-sequencing solve that converged keeps its own so (``Solution.kept``,
    ``-fcm_mg_keep_hierarchy``).
    """

    def __init__(self, problem: Problem, lattice: Lattice, scheme: str = "second-order",
                 prefix: str = "", *, log: Callable[[str], None] = lambda line: None,
                 on_step: Callable[[int, float], None] | None = None,
                 limiter_spacing: float | None = None, below: KeptHierarchy | None = None):
        t0 = time.perf_counter()
        self.problem, self.lattice, self.log, self.on_step = problem, lattice, log, on_step
        self.grid_sequencing = prefix == COARSE_PREFIX   # a coarse solve giving a start
        self.stats = SolveStats(linear_problem=problem.linear, unknowns=lattice.unknowns)
        self.disc = Discretisation(lattice, problem, scheme, limiter_spacing=limiter_spacing)
        self.J = self.disc.create_matrix()
        self.X = lattice.da.createGlobalVec()
        self.F = self.X.duplicate()
        self._local = lattice.da.createLocalVec()
        self.snes = PETSc.SNES().create(comm=lattice.da.getComm())
        if prefix:
            self.snes.setOptionsPrefix(prefix)
        self.snes.setFunction(self.function, self.F)
        self.snes.setFromOptions()
        self.ksp = self.snes.getKSP()
        self.pc = self.ksp.getPC()
        self.mg = None
        self.stagnation: StagnationTest | None = None
        self._finish = False
        #: this step keeps the coarse operators: it has a finishing goal and the solve's
        #: residual is below KEEP_COARSE_RESIDUAL of its start
        self._keep_coarse = False
        if self.pc.getType() == PETSc.PC.Type.MG and background_grows(problem) and \
                switch_to_direct(self.ksp, self.J, "the background does not absorb, which "
                                 "the multigrid cannot handle", log):
            self.stats.direct_fallback = self.stats.multigrid = "MUMPS LU"
        if self.pc.getType() == PETSc.PC.Type.MG:
            self.mg = LatticeMultigrid(self.disc, int(fcm_option("fcm_mg_max_levels")),
                                       int(fcm_option("fcm_mg_coarse_nodes")),
                                       float(fcm_option("fcm_mg_rediscretize_spacing")),
                                       int(fcm_option("fcm_mg_galerkin_cycles")), below)
            below = None
            self.mg.configure(self.pc)
            self._coarse_lag = int(fcm_option("fcm_mg_coarse_lag"))
            self.pc.setFromOptions()
            self.stats.multigrid = self.mg.describe()
            window = int(fcm_option("fcm_ksp_stagnation_its"))
            self._finish = bool(int(fcm_option("fcm_ksp_finish")))
            if window > 0 or self._finish:
                self.stagnation = StagnationTest(window)
                self.ksp.setConvergenceTest(self.stagnation)
        if below is not None:     # a coarser solve's hierarchy this solve does not use
            below.jacobian.destroy()
        self.snes.setJacobian(self.jacobian, self.J, self.J)
        self.snes.setConvergenceHistory(length=1000, reset=True)   # each solve its own
        self.snes.setMonitor(self.monitor)
        self._setup_seconds = time.perf_counter() - t0
        self._started = time.perf_counter()

    # -- what the callbacks compute ------------------------------------------------------
    def residual(self, x: PETSc.Vec, f: PETSc.Vec) -> None:
        """``f = F(x)`` at the current load factor: ghost update, numpy residual, copy."""
        f.setArray(self.disc.residual(self.lattice.to_local(x, self._local)).ravel())

    def assemble_jacobian(self, x: PETSc.Vec, P: PETSc.Mat) -> None:
        """The Jacobian at ``x`` into ``P``: ghost update, numpy entries, insertion, assembly."""
        self.disc.assemble_jacobian(self.lattice.to_local(x, self._local), P)

    # -- SNES callbacks --------------------------------------------------------------------
    def function(self, snes: PETSc.SNES, x: PETSc.Vec, f: PETSc.Vec) -> None:
        self.residual(x, f)

    def jacobian(self, snes: PETSc.SNES, x: PETSc.Vec, A: PETSc.Mat, P: PETSc.Mat) -> None:
        """The Jacobian, then, at every ``-fcm_mg_coarse_lag``-th Newton step of a solve (the
        first included), the multigrid's coarse operators at the same state, except at a
        finishing step (:attr:`_keep_coarse`).  Between, the coarse levels keep their
        operators and factors (PETSc sets up a level's smoother again only when its matrix
        changed); the fine level smooths with the new Jacobian."""
        self.stats.jacobian_evaluations += 1
        self.assemble_jacobian(x, P)
        if self.mg is not None and snes.getIterationNumber() % self._coarse_lag == 0 and \
                not self._keep_coarse:
            self.mg.update(x, P, self.pc)

    def monitor(self, snes: PETSc.SNES, its: int, fnorm: float) -> None:
        stats = self.stats
        if its > 0:
            stats.linear_iterations_per_step.append(snes.getKSP().getIterationNumber())
        lin = stats.linear_iterations_per_step[-1] if its > 0 else 0
        self.log(f"  step {its:2d}  |F| = {fnorm:.3e}  linear its {lin:3d}  "
                 f"{time.perf_counter() - self._started:7.2f} s")
        if self._finish:
            rtol, atol, _, _ = snes.getTolerances()
            # this solve's residual norms up to this step's (none for a linear scene's ksponly)
            f = snes.getConvergenceHistory()[0]
            self.stagnation.goal = (finishing_goal(f[0], f[-2], f[-1], rtol, atol)
                                    if len(f) > 1 else 0.0)
            self._keep_coarse = bool(self.stagnation.goal) and \
                f[-1] <= KEEP_COARSE_RESIDUAL * f[0]
        if self.on_step is not None:
            self.on_step(its, fnorm)

    # -- the solve -------------------------------------------------------------------------
    def attempt(self, load_factor: float, x: PETSc.Vec) -> bool:
        """One SNES solve from ``x`` at ``load_factor`` of the loads; True if it converged."""
        snes, stats = self.snes, self.stats
        self.disc.load_factor = load_factor
        snes.solve(None, x)
        stats.newton_iterations += snes.getIterationNumber()
        stats.linear_iterations += snes.getLinearSolveIterations()
        history = [float(r) for r in snes.getConvergenceHistory()[0]]
        stats.residual_solve += [stats.solves] * len(history)
        stats.residual_history += history
        stats.solves += 1
        reason = snes.getConvergedReason()
        stats.reason = SNES_REASONS.get(reason, str(reason))
        kr = self.ksp.getConvergedReason()
        stats.linear_reason = KSP_REASONS.get(kr, str(kr))
        if reason == PETSc.SNES.ConvergedReason.CONVERGED_SNORM_RELATIVE and history and \
                history[-1] > max(SNORM_RESIDUAL_DROP * history[0], SNORM_RESIDUAL_FLOOR):
            stats.reason += f" at |F| = {history[-1]:.3e} of {history[0]:.3e}: not a solution"
            return False
        return reason > 0 and (not self.problem.linear or kr > 0)

    def solve(self, initial: Callable[[Lattice, PETSc.Vec], None] | None = None,
              initial_load: float = 1.0, first_step: float | None = None,
              previous: tuple[float, PETSc.Vec] | None = None) -> Solution:
        """Newton from ``initial(lattice, X)`` (default: the inflow state) at the full load,
        then load continuation from the inflow state if that fails.  With ``initial_load``
        < 1, ``initial`` is a converged state at that fraction on a loading path a failed
        solve left: Newton solves there first and load continuation goes on from it, its
        first increment ``first_step`` if given, ``previous`` the converged state before
        ``initial``'s on that path with its fraction (for the secant predictor,
        ``-fcm_continuation_secant``; freed here); from the inflow state, as above, if
        that fails.  The SNES and the Jacobian are destroyed
        after it, the solution vector goes with the result."""
        t0 = time.perf_counter()
        problem, lattice, stats, X = self.problem, self.lattice, self.stats, self.X
        if initial is None:
            lattice.owned_array(X, readonly=False)[...] = problem.inflow_state
        else:
            initial(lattice, X)
        if problem.linear:
            self.log("linear scene: one linear solve (SNES ksponly), operator assembled once")
        stats.setup_seconds = self._setup_seconds + time.perf_counter() - t0
        self._started = time.perf_counter()
        continuation = not problem.linear and bool(problem.loads)   # follows a failed solve
        resumed = initial_load < 1.0 and continuation
        max_it = self.snes.getTolerances()[3]
        continuation_max_it = min(max_it, int(fcm_option("fcm_continuation_newton_steps")))
        start = X.copy()    # where Newton starts again, then where continuation starts
        if resumed:   # a continuation step: its Newton steps capped as theirs
            self.snes.setTolerances(max_it=continuation_max_it)
            resumed = self._first_solve(initial_load, X, start, continuation)
            self.snes.setTolerances(max_it=max_it)
            if not resumed:
                self.log(f"load continuation: Newton failed at {100 * initial_load:.3g} % of "
                         "the load from the path's state: starting from the background")
                lattice.owned_array(X, readonly=False)[...] = problem.inflow_state
            X.copy(start)
        converged = False if resumed else self._first_solve(1.0, X, start, continuation)
        path = None
        if not converged and continuation:
            # each continuation step starts near its solution: cap its Newton steps
            self.snes.setTolerances(max_it=continuation_max_it)
            def densities(x: PETSc.Vec) -> np.ndarray:
                return problem.total_density(lattice.owned_array(x))
            path = _continue_in_load(
                self.attempt, start, X, stats, self.log,
                lambda x: negative_density(lattice, densities(x)),
                lambda a, b, fa, fb: path_end(lattice, densities(a), densities(b), fa, fb),
                float(fcm_option("fcm_grid_sequence_min_step" if self.grid_sequencing
                                 else "fcm_continuation_min_step")),
                initial_load if resumed else 0.0,
                lambda xs, fs: first_zero(lattice, [densities(x) for x in xs], fs),
                first_step if resumed else None, previous if resumed else None,
                secant=resumed and bool(fcm_option("fcm_continuation_secant")))
            converged = stats.load_reached >= 1.0
            self.snes.setTolerances(max_it=max_it)
        start.destroy()
        if previous is not None and not resumed:    # (a continued path's frees it)
            previous[1].destroy()
        if not converged and stats.direct_fallback:
            stats.direct_fallback = direct_failure(self.ksp) or stats.direct_fallback
        stats.solve_seconds = time.perf_counter() - self._started
        if problem.linear:
            stats.linear_iterations_per_step = [self.ksp.getIterationNumber()]
        self.disc.load_factor = 1.0
        self.residual(X, self.F)
        stats.final_residual = self.F.norm()
        if problem.linear:   # ksponly records no history: its one entry is the final residual
            stats.residual_history.append(stats.final_residual)
            stats.residual_solve.append(0)
        stats.converged = converged and np.isfinite(stats.final_residual)
        self.snes.destroy()
        kept = None
        if self.grid_sequencing and stats.converged and self.mg is not None and \
                int(fcm_option("fcm_mg_keep_hierarchy")):
            kept = self.mg.keep(self.J)
        if kept is None:
            self.J.destroy()
        point = None if path is None else PathPoint(lattice, *path)
        return Solution(lattice, self.disc, X, stats, point, kept)

    def _first_solve(self, load: float, X: PETSc.Vec, start: PETSc.Vec,
                     continuation: bool) -> bool:
        """Newton at ``load`` from ``X`` (a copy of it in ``start``); where the multigrid fails
        on a linear solve, MUMPS LU takes over and Newton starts again from ``start``, unless
        load continuation follows and this Newton was diverging.  True if it converged."""
        converged = self.attempt(load, X)
        if not converged and self.stats.reason == "DIVERGED_LINEAR_SOLVE" and \
                self.mg is not None and switch_to_direct(
                    self.ksp, self.J, "the lattice multigrid failed on a linear solve "
                    f"({self._linear_failure()})", self.log):
            stats = self.stats
            self.mg, stats.direct_fallback = None, "MUMPS LU"  # the Jacobian no longer feeds it
            stats.multigrid += "\n(the multigrid failed: replaced by MUMPS LU)"
            start.copy(X)
            # this solve's residuals (a linear scene's ksponly records none)
            history = self.snes.getConvergenceHistory()[0] if continuation else []
            stats.direct_retry = not continuation or history[-1] <= history[0]
            if stats.direct_retry:
                converged = self.attempt(load, X)
            else:   # measured on the hard cases: such a retry never converged
                where = "the full load" if load >= 1.0 else f"{100 * load:.3g} % of the load"
                self.log(f"direct solve: no second Newton solve at {where}: its residual had "
                         f"grown from {history[0]:.3e} to "
                         f"{history[-1]:.3e} (Newton was diverging); load continuation follows")
        return converged

    def _linear_failure(self) -> str:
        """Why the last linear solve failed, in words."""
        if self.stagnation is not None and self.stagnation.stalled:
            return self.stagnation.stalled
        return f"{self.stats.linear_reason} after {self.ksp.getIterationNumber()} iterations"

    def destroy(self) -> None:
        """Free the PETSc objects of a solver whose :meth:`solve` was not called."""
        for obj in (self.snes, self.J, self.X, self.F, self._local):
            obj.destroy()
