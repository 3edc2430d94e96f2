"""Newton on one grid: SNES, its callbacks, the multigrid it updates, the direct fallback.

A :class:`NewtonSolver` is built while the solver options are in force
(:func:`~fcm_petsc.solve.options.solver_options`): ``setFromOptions`` reads them, under its
configuration's options prefix.  :meth:`NewtonSolver.solve` runs Newton, with load
continuation (:mod:`.continuation`) where it fails at the full load, and returns a
:class:`Solution`.  A linear problem is one linear solve with the operator assembled once
(``-snes_type ksponly``).  The solver owns its PETSc objects: the solution's vector goes with
the :class:`Solution`, everything else is freed by :meth:`NewtonSolver.close` (or the end of a
``with`` block).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from petsc4py import PETSc

from .config import SolverConfig
from .continuation import PathPoint, continue_in_load
from .direct import direct_failure, switch_to_direct
from .equations import Equations
from .stagnation import StagnationTest, finishing_goal
from .stats import SolveStats

SNES_REASONS = {v: k for k, v in vars(PETSc.SNES.ConvergedReason).items() if k.isupper()}
KSP_REASONS = {v: k for k, v in vars(PETSc.KSP.ConvergedReason).items() if k.isupper()}
#: A SNES that stops on a small step (CONVERGED_SNORM_RELATIVE) has converged only if the
#: residual fell too: by this factor, or below the floor.  The trust-region Newton stopped so
#: at |F| = 1.4 (from 1.5) on scenes that have no solution; converged solves end far below
#: (snes_rtol 1e-10, snes_atol 1e-12).
SNORM_RESIDUAL_DROP = 1e-6
SNORM_RESIDUAL_FLOOR = 1e-9
#: A Newton step with a finishing goal (:func:`finishing_goal`) keeps the multigrid's coarse
#: operators where the solve's residual is below this fraction of its start: the state is
#: then within the last Newton steps of the solution and a rebuild only costs (depth 200, h =
#: 0.5: its fourth and last fine step took 7 linear iterations with the operators of step 0,
#: 13 with rebuilt ones).  Above it, as in a grid-sequencing solve to 1e-2, a step with a
#: goal can follow a large move (the 1.4 M scene's spacing-0.25 solve: |F| 3.7 -> 0.17 of a
#: 4e-3 target), and a kept operator cost 7 more iterations.
KEEP_COARSE_RESIDUAL = 1e-3


@dataclass
class Solution:
    """The unknown ``U`` of ``equations`` and the solve's ``stats``.  A failed solve's load
    continuation leaves ``path_point``; a grid-sequencing solve may keep its multigrid
    hierarchy for the next finer grid (``kept``).  It owns ``U`` until :meth:`close`."""
    equations: Any
    U: PETSc.Vec
    stats: SolveStats
    path_point: PathPoint | None = None
    kept: Any = None

    def densities(self) -> np.ndarray:
        """The owned densities of the solution (a copy): ``equations.densities``."""
        return self.equations.densities(self.U)

    def close(self) -> None:
        self.U.destroy()


class NewtonSolver:
    """SNES on ``equations``, with their Jacobian and multigrid (see the module docstring).

    ``log(line)`` receives the progress lines; ``on_step(its, fnorm)``, if given, is called at
    every Newton step after its line, on every rank (it may raise to end the solve: the
    exception leaves ``snes.solve``).  ``stats`` fills as the solve goes.  ``below``: the
    hierarchy a grid-sequencing solve on the grid of twice the spacing kept, which the
    multigrid takes over (or closes, where this solve has none); a grid-sequencing solve that
    converged keeps its own so (``Solution.kept``, ``mg_keep_hierarchy``).
    """

    def __init__(self, equations: Equations, config: SolverConfig, *,
                 log: Callable[[str], None] = lambda line: None,
                 on_step: Callable[[int, float], None] | None = None, below: Any = None):
        t0 = time.perf_counter()
        space = equations.space
        self.equations, self.config, self.log, self.on_step = equations, config, log, on_step
        self.stats = SolveStats(linear_problem=equations.linear, unknowns=space.unknowns)
        self.J = equations.create_matrix()
        self.X = space.da.createGlobalVec()
        self.F = self.X.duplicate()
        self._local = space.da.createLocalVec()
        self.snes = PETSc.SNES().create(comm=space.da.getComm())
        equations.configure_snes(self.snes)
        if config.options_prefix:
            self.snes.setOptionsPrefix(config.options_prefix)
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
        if self.pc.getType() == PETSc.PC.Type.MG and not equations.absorbing and \
                switch_to_direct(self.ksp, self.J, "the background does not absorb, which "
                                 "the multigrid cannot handle", log, config.direct_fallback):
            self.stats.direct_fallback = self.stats.multigrid = "MUMPS LU"
        if self.pc.getType() == PETSc.PC.Type.MG:
            self.mg = equations.multigrid(config, below)
            below = None
            self.mg.configure(self.pc)
            self.pc.setFromOptions()
            self.stats.multigrid = self.mg.describe()
            self._finish = bool(config.ksp_finish)
            if config.ksp_stagnation_its > 0 or self._finish:
                self.stagnation = StagnationTest(config.ksp_stagnation_its)
                self.ksp.setConvergenceTest(self.stagnation)
        if below is not None:     # a coarser solve's hierarchy this solve does not use
            below.close()
        self.snes.setJacobian(self.jacobian, self.J, self.J)
        self.snes.setConvergenceHistory(length=1000, reset=True)   # each solve its own
        self.snes.setMonitor(self.monitor)
        self._setup_seconds = time.perf_counter() - t0
        self._started = time.perf_counter()

    # -- what the callbacks compute ------------------------------------------------------
    def residual(self, x: PETSc.Vec, f: PETSc.Vec) -> None:
        """``f = F(x)`` at the current load factor: ghost update, numpy residual, copy."""
        f.setArray(self.equations.residual(self.equations.space.to_local(x, self._local)).ravel())

    def assemble_jacobian(self, x: PETSc.Vec, P: PETSc.Mat) -> None:
        """The Jacobian at ``x`` into ``P``: ghost update, numpy entries, insertion, assembly."""
        self.equations.assemble_jacobian(self.equations.space.to_local(x, self._local), P)

    # -- SNES callbacks --------------------------------------------------------------------
    def function(self, snes: PETSc.SNES, x: PETSc.Vec, f: PETSc.Vec) -> None:
        self.residual(x, f)

    def jacobian(self, snes: PETSc.SNES, x: PETSc.Vec, A: PETSc.Mat, P: PETSc.Mat) -> None:
        """The Jacobian, then, at every ``mg_coarse_lag``-th Newton step of a solve (the first
        included), the multigrid's coarse operators at the same state, except at a finishing
        step (:attr:`_keep_coarse`).  Between, the coarse levels keep their operators and
        factors (PETSc sets up a level's smoother again only when its matrix changed); the
        fine level smooths with the new Jacobian."""
        self.stats.jacobian_evaluations += 1
        self.assemble_jacobian(x, P)
        if self.mg is not None and snes.getIterationNumber() % self.config.mg_coarse_lag == 0 \
                and not self._keep_coarse:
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
        self.equations.load_factor = load_factor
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
        return reason > 0 and (not self.equations.linear or kr > 0)

    def solve(self, initial: Callable[[PETSc.Vec], None] | None = None,
              initial_load: float = 1.0, first_step: float | None = None,
              previous: tuple[float, PETSc.Vec] | None = None) -> Solution:
        """Newton from ``initial(X)`` (default: the inflow state) at the full load, then load
        continuation from the inflow state if that fails.  With ``initial_load`` < 1,
        ``initial`` is a converged state at that fraction on a loading path a failed solve
        left: Newton solves there first and load continuation goes on from it, its first
        increment ``first_step`` if given, ``previous`` the converged state before
        ``initial``'s on that path with its fraction (for the secant predictor,
        ``continuation_secant``; this call frees it); from the inflow state, as above, if
        that fails.  The SNES and the Jacobian are freed after it (the Jacobian goes with a
        kept hierarchy), the solution vector goes with the result."""
        t0 = time.perf_counter()
        equations, stats, X, config = self.equations, self.stats, self.X, self.config
        if initial is None:
            equations.fill_inflow(X)
        else:
            initial(X)
        if equations.linear:
            self.log("linear scene: one linear solve (SNES ksponly), operator assembled once")
        stats.setup_seconds = self._setup_seconds + time.perf_counter() - t0
        self._started = time.perf_counter()
        continuation = not equations.linear and equations.loaded   # follows a failed solve
        resumed = initial_load < 1.0 and continuation
        max_it = self.snes.getTolerances()[3]
        continuation_max_it = min(max_it, config.continuation_newton_steps)
        start = X.copy()    # where Newton starts again, then where continuation starts
        if resumed:   # a continuation step: its Newton steps capped as theirs
            self.snes.setTolerances(max_it=continuation_max_it)
            resumed = self._first_solve(initial_load, X, start, continuation)
            self.snes.setTolerances(max_it=max_it)
            if not resumed:
                self.log(f"load continuation: Newton failed at {100 * initial_load:.3g} % of "
                         "the load from the path's state: starting from the background")
                equations.fill_inflow(X)
            X.copy(start)
        converged = False if resumed else self._first_solve(1.0, X, start, continuation)
        point = None
        if not converged and continuation:
            # each continuation step starts near its solution: cap its Newton steps
            self.snes.setTolerances(max_it=continuation_max_it)
            point = continue_in_load(
                self.attempt, equations, start, X, stats, config, self.log,
                done=initial_load if resumed else 0.0,
                first_step=first_step if resumed else None,
                previous=previous if resumed else None,
                secant=resumed and bool(config.continuation_secant))
            converged = stats.load_reached >= 1.0
            self.snes.setTolerances(max_it=max_it)
        start.destroy()
        if previous is not None:
            previous[1].destroy()
        if not converged and stats.direct_fallback:
            stats.direct_fallback = direct_failure(self.ksp) or stats.direct_fallback
        stats.solve_seconds = time.perf_counter() - self._started
        if equations.linear:
            stats.linear_iterations_per_step = [self.ksp.getIterationNumber()]
        equations.load_factor = 1.0
        self.residual(X, self.F)
        stats.final_residual = self.F.norm()
        if equations.linear:   # ksponly records no history: its one entry is the final residual
            stats.residual_history.append(stats.final_residual)
            stats.residual_solve.append(0)
        stats.converged = converged and np.isfinite(stats.final_residual)
        self.snes.destroy()
        kept = None
        if config.grid_sequencing and stats.converged and self.mg is not None and \
                config.mg_keep_hierarchy:
            kept = self.mg.keep(self.J)
        if kept is None:
            self.J.destroy()
        self.J = self.X = None      # (the kept hierarchy's and the solution's now)
        return Solution(equations, X, stats, point, kept)

    def _first_solve(self, load: float, X: PETSc.Vec, start: PETSc.Vec,
                     continuation: bool) -> bool:
        """Newton at ``load`` from ``X`` (a copy of it in ``start``); where the multigrid fails
        on a linear solve, MUMPS LU takes over and Newton starts again from ``start``, unless
        load continuation follows and this Newton was diverging.  True if it converged."""
        converged = self.attempt(load, X)
        if not converged and self.stats.reason == "DIVERGED_LINEAR_SOLVE" and \
                self.mg is not None and switch_to_direct(
                    self.ksp, self.J, "the multigrid failed on a linear solve "
                    f"({self._linear_failure()})", self.log, self.config.direct_fallback):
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

    def close(self) -> None:
        """Free the PETSc objects this solver still owns (all of them where :meth:`solve` was
        not called)."""
        for obj in (self.snes, self.J, self.X, self.F, self._local):
            if obj is not None:
                obj.destroy()

    def __enter__(self) -> "NewtonSolver":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
