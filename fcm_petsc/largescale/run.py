"""One solve of a scene's large-scale equations: the grid, the linear solve, the fields.

The runner (:mod:`fcm_petsc.app.runner`) writes what :func:`solve_scene` returns in the
project's output layout: the densities the solution implies, the current J, the checks, and
the load at which the first density would vanish.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from petsc4py import PETSc

from ..chains.diagnostics import Diagnostics
from ..solve.config import SolverConfig
from ..solve.sequencing import solve_equations
from ..solve.stats import SolveStats
from .equations import LargeScaleEquations
from .fields import check
from .grid import CartesianGrid
from .problem import LargeScaleProblem


@dataclass
class LargeScaleResult:
    """A solved scene: its ``grid``, the owned ``densities`` (ny, nx, 6) and ``current``
    (ny, nx, 2), the solve's ``stats``, the ``diagnostics``, and ``vanishing``: the load
    fraction where the first density would vanish, with its place and chain (inf: none
    falls)."""
    grid: CartesianGrid
    densities: np.ndarray
    current: np.ndarray
    stats: SolveStats
    diagnostics: Diagnostics
    vanishing: tuple[float, tuple[float, float, int]]

    @property
    def note(self) -> str:
        """The prediction in words, for the run's summary line."""
        f, (x, z, k) = self.vanishing
        if np.isnan(f):
            return ""
        if not np.isfinite(f):
            return "; no density falls with the load"
        return (f"; chain {k} at x = {x:.4g}, z = {z:.4g} would vanish first, at "
                f"{100 * f:.3g} % of the load")


def solve_scene(scene, problem: LargeScaleProblem, comm: PETSc.Comm, config: SolverConfig,
                log: Callable[[str], None]) -> LargeScaleResult:
    """Solve the large-scale equations of ``scene`` (checked: ``problem``); raise
    :class:`~fcm_petsc.errors.SolveError` if the linear solve fails."""
    grid = CartesianGrid.for_domain(scene.domain, comm)
    equations = LargeScaleEquations(grid, problem)
    solution = solve_equations(equations, scene.solver, config, log=log)
    P, J = equations.densities_and_current(solution.U)
    solution.close()
    diag, vanishing = check(grid, P, problem)
    return LargeScaleResult(grid, P, J, solution.stats, diag, vanishing)
