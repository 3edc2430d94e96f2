"""Solve the chain equations of a problem on a lattice: the scheme's passes over the driver.

:func:`solve` is the library's entry to the six-direction solve (``fcm-run`` and the
benchmark call it): it resolves the fcm options once where not given a configuration, and
for the ``positive`` scheme runs the trapezoidal rule first and the limiter only where that
is not physical.
"""
from __future__ import annotations

from typing import Callable

from petsc4py import PETSc

from ..errors import SolveError
from ..solve.config import SolverConfig
from ..solve.newton import Solution
from ..solve.sequencing import solve_equations
from .equations import ChainEquations
from .lattice import Lattice
from .problem import Problem


def solve(problem: Problem, lattice: Lattice, scene_options: dict[str, str],
          initial: Callable[[PETSc.Vec], None] | None = None,
          log: Callable[[str], None] = lambda line: None,
          scheme: str = "second-order", *, config: SolverConfig | None = None,
          grid_sequence: int | None = None,
          on_step: Callable[[int, float], None] | None = None) -> Solution:
    """Solve ``problem`` on ``lattice`` with ``scheme``; raise :class:`SolveError` if it does
    not converge.  ``scene_options``: the scene's ``[solver]`` table; ``config``: the resolved
    fcm options (default: resolved now from the database and ``scene_options``); the rest as
    for :func:`~fcm_petsc.solve.sequencing.solve_equations`.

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
    if config is None:
        config = SolverConfig.resolve(scene_options)
    equations = ChainEquations(lattice, problem, scheme)
    args = dict(initial=initial, log=log, grid_sequence=grid_sequence, on_step=on_step)
    if scheme != "positive" or problem.linear:
        return solve_equations(equations, scene_options, config, **args)
    log("positive scheme: the trapezoidal rule first")
    point = None
    try:
        first = solve_equations(equations.with_scheme("second-order"), scene_options, config,
                                **args)
    except SolveError as exc:
        spent, why, point = exc.stats.levels, str(exc), exc.path_point
    else:
        why = first.equations.unphysical(first.U)
        if not why:
            log("positive scheme: the trapezoidal solution is non-negative: kept")
            return first
        why = f"a {why}"
        spent = first.stats.levels
        first.close()
    log(f"positive scheme: the trapezoidal rule's solve is not the answer ({why}); solving "
        "with the limiter")
    try:
        solution = solve_equations(equations, scene_options, config, path=point, **args)
    except SolveError as exc:
        exc.stats.coarser = spent + exc.stats.coarser
        raise
    solution.stats.coarser = spent + solution.stats.coarser
    return solution
