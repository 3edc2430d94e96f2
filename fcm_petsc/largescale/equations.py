"""The large-scale equations of one scene on one Cartesian grid, as the solve driver sees them
(the :class:`~fcm_petsc.solve.equations.Equations` protocol).

They are linear (the moduli of the background): the driver makes one linear solve
(``-snes_type ksponly``), FGMRES (right-preconditioned: it stops on the true residual).  The
preconditioner is PETSc's geometric multigrid on the DMDA hierarchy (``-pc_type mg``, coarse
operators R A P) where the grid halves at least twice, else PETSc's algebraic multigrid
(``-pc_type gamg``, the rigid motions of J its near null space).  Measured on a periodic
64 × 32 slab at spacings 1 to 0.125 (4 k to 263 k unknowns), to a relative 1e-10: the
geometric multigrid 9 to 10 iterations at every spacing about the isotropic state and 26 about
family B at q = 0.5; the algebraic one 33 to 37 about the isotropic state, and about B(0.5)
no convergence within 500 iterations (the advective zeroth-order term).  The densities the solution
implies are reconstructed from J and ∇J (:func:`~.expansion.reconstruct`), for the checks and
the output.
"""
from __future__ import annotations

import numpy as np
from petsc4py import PETSc

from ..solve.config import SolverConfig
from ..chains.diagnostics import first_zero, negative_density, path_end
from .assembly import LargeScaleDiscretisation, surface_traction
from .expansion import reconstruct
from .fields import current_and_gradient
from .grid import CartesianGrid
from .nonlinear import NonlinearLargeScaleDiscretisation
from .problem import LargeScaleProblem

#: PETSc defaults of a large-scale solve (the scene's [solver] table and the command line win);
#: ``pc_type`` is chosen by :meth:`LargeScaleEquations.solver_defaults`.
DEFAULTS = {"snes_type": "ksponly", "ksp_type": "fgmres", "ksp_rtol": "1e-10",
            "ksp_atol": "1e-14", "ksp_max_it": "500", "ksp_gmres_restart": "30",
            "pc_mg_galerkin": "both"}
#: ... of the linear equations: one set-up of the multigrid, whose Galerkin products need not
#: keep what a numeric-only redo would use;
LINEAR_DEFAULTS = {"mat_product_clear": "true"}
#: ... and of the nonlinear equations: Newton with a backtracking line search, each linear
#: solve to a relative 1e-8 (PCMG redoes its products numerically at every Newton step: they
#: keep their data, ``mat_product_clear`` would make the redo fail).
NONLINEAR_DEFAULTS = {"snes_type": "newtonls", "snes_linesearch_type": "bt",
                      "snes_rtol": "1e-10", "snes_atol": "1e-12", "snes_max_it": "50",
                      "ksp_rtol": "1e-8"}
#: The geometric multigrid needs at least this many levels to be the default.
MIN_MG_LEVELS = 3
#: Richardson sweeps of SOR on each level of the geometric multigrid.
SMOOTHING_SWEEPS = 3


class LargeScaleEquations:
    """The large-scale equations of ``problem`` on ``grid``: linear (the background's moduli)
    where the problem is linearised, else the local uniform state's (:mod:`.nonlinear`)."""

    absorbing = True

    def __init__(self, grid: CartesianGrid, problem: LargeScaleProblem):
        self.grid, self.problem = grid, problem
        e = problem.expansion
        linear = LargeScaleDiscretisation(grid, e.K, e.L, problem.boundaries,
                                          surface_traction(grid, problem.loads))
        self.discretisation = linear if problem.linearized else NonlinearLargeScaleDiscretisation(
            grid, problem.background, problem.merge_weight, problem.boundaries,
            surface_traction(grid, problem.loads), linear)

    @property
    def linear(self) -> bool:
        return self.problem.linearized

    @property
    def space(self) -> CartesianGrid:
        return self.grid

    @property
    def loaded(self) -> bool:
        return bool(self.problem.loads)

    @property
    def load_factor(self) -> float:
        return self.discretisation.load_factor

    @load_factor.setter
    def load_factor(self, value: float) -> None:
        self.discretisation.load_factor = value

    def solver_defaults(self, parallel: bool) -> dict[str, str]:
        """:data:`DEFAULTS`, with the geometric multigrid where the grid halves to at least
        :data:`MIN_MG_LEVELS` levels, else the algebraic one."""
        levels = DMDAMultigrid(self.grid).levels
        return dict(DEFAULTS, **(LINEAR_DEFAULTS if self.linear else NONLINEAR_DEFAULTS),
                    pc_type="mg" if levels >= MIN_MG_LEVELS else "gamg")

    def configure_snes(self, snes: PETSc.SNES) -> None:
        """Give the SNES the grid's DMDA (coordinates set), for ``-pc_type mg`` to coarsen
        and for the multigrids' view of the problem."""
        g = self.grid
        g.da.setUniformCoordinates(0.0, (g.nx - 1) * g.h, 0.0, (g.nz - 1) * g.h)
        snes.setDM(g.da)

    def residual(self, U_local: np.ndarray) -> np.ndarray:
        return self.discretisation.residual(U_local)

    def create_matrix(self) -> PETSc.Mat:
        """The operator, the rigid motions of J (translations, rotation) its near null space."""
        A = self.discretisation.create_matrix()
        self.grid.da.setUniformCoordinates(0.0, (self.grid.nx - 1) * self.grid.h,
                                           0.0, (self.grid.nz - 1) * self.grid.h)
        coordinates = self.grid.da.getCoordinates()
        A.setNearNullSpace(PETSc.NullSpace().createRigidBody(coordinates))
        return A

    def assemble_jacobian(self, U_local: np.ndarray, J: PETSc.Mat) -> None:
        self.discretisation.assemble_jacobian(U_local, J)

    def fill_inflow(self, X: PETSc.Vec) -> None:
        X.set(0.0)

    def densities_and_current(self, X: PETSc.Vec) -> tuple[np.ndarray, np.ndarray]:
        """The owned densities ``P`` (ny, nx, 6) the solution implies, and its current
        ``J − J̄`` (ny, nx, 2)."""
        j, grad = current_and_gradient(self.grid, X)
        if self.linear:
            P = self.problem.background + reconstruct(j, grad, self.problem.expansion)
        else:
            P = self.discretisation.densities(j, grad)
        return P, j

    def densities(self, X: PETSc.Vec) -> np.ndarray:
        return self.densities_and_current(X)[0]

    def unphysical(self, X: PETSc.Vec) -> str:
        """"" if the densities of ``X`` are finite and non-negative, else what and where."""
        return negative_density(self.grid, self.densities(X))

    def heading(self, before, last, f_before: float, f_last: float) -> str:
        """Where a stalled loading path is heading (:func:`~fcm_petsc.chains.diagnostics.path_end`)."""
        return path_end(self.grid, self.densities(before), self.densities(last), f_before,
                        f_last)

    def vanishing(self, states, fractions) -> float:
        """The load fraction where a density of the path vanishes
        (:func:`~fcm_petsc.chains.diagnostics.first_zero`)."""
        return first_zero(self.grid, [self.densities(x) for x in states], fractions)

    def multigrid(self, config: SolverConfig, below=None) -> "DMDAMultigrid":
        return DMDAMultigrid(self.grid)

    def coarse_node_counts(self) -> list[int]:
        return []

    def coarser(self) -> None:
        return None

    def transfer(self, source, U: PETSc.Vec, X: PETSc.Vec, through=None) -> None:
        U.copy(X)


class DMDAMultigrid:
    """PETSc's geometric multigrid on the grid's DMDA hierarchy (``-pc_type mg``): levels by
    coarsening the DMDA by two while its sizes allow, coarse operators R A P."""

    def __init__(self, grid: CartesianGrid):
        self.grid = grid
        self.levels = levels_of(grid.nz, grid.nx, grid.periodic)

    def configure(self, pc: PETSc.PC) -> None:
        """The levels, and on each three Richardson sweeps of SOR (``-mg_levels_`` options
        override them): the iterations of PETSc's Chebyshev smoother (10 and 26 on the
        isotropic and B(0.5) slabs) at half its set-up, which estimates eigenvalues.  R A P
        coarse operators: ``-pc_mg_galerkin``, a default.  (Set here, not as defaults in the
        options database, where GAMG's levels would read them too and diverge.)"""
        pc.setMGLevels(self.levels)
        for level in range(1, self.levels):
            smoother = pc.getMGSmoother(level)
            smoother.setType(PETSc.KSP.Type.RICHARDSON)
            smoother.setTolerances(max_it=SMOOTHING_SWEEPS)
            smoother.getPC().setType(PETSc.PC.Type.SOR)

    def update(self, X: PETSc.Vec, J: PETSc.Mat, pc: PETSc.PC) -> None:
        """Nothing: the coarse operators follow the fine one at the PC's set-up."""

    def describe(self) -> str:
        g = self.grid
        return f"geometric multigrid on the DMDA: {self.levels} levels from {g.nx} × {g.nz} nodes"

    def keep(self, J: PETSc.Mat) -> None:
        return None


def levels_of(nz: int, nx: int, periodic: bool) -> int:
    """Levels of the geometric multigrid of an ``nz`` x ``nx`` grid: one, and one more for
    every halving of both axes' intervals."""
    return 1 + min(_halvings(nx - (0 if periodic else 1)), _halvings(nz - 1))


def _halvings(n: int, smallest: int = 4) -> int:
    """How often ``n`` intervals halve to whole numbers of at least ``smallest``."""
    count = 0
    while n % 2 == 0 and n // 2 >= smallest:
        n //= 2
        count += 1
    return count
