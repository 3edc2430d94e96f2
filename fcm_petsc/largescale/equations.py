"""The large-scale equations of one scene on one Cartesian grid, as the solve driver sees them
(the :class:`~fcm_petsc.solve.equations.Equations` protocol).

They are linear (the moduli of the background): the driver makes one linear solve
(``-snes_type ksponly``), FGMRES (right-preconditioned: it stops on the true residual).  The
preconditioner is PETSc's geometric multigrid on the DMDA hierarchy (``-pc_type mg``, coarse
operators R A P) where the grid halves at least twice, else PETSc's algebraic multigrid
(``-pc_type gamg``, the rigid motions of J its near null space).  Measured on a periodic
64 × 32 slab at spacings 1 to 0.125 (4 k to 263 k unknowns), to a relative 1e-10: the
geometric multigrid 9 to 10 iterations at every spacing about the isotropic state and 26 about
family B at q = 0.5; the algebraic one 33 to 38 about the isotropic state, and about B(0.5)
no convergence in 500 iterations at spacings 1 and 0.5 (the advective zeroth-order term).  The densities the solution
implies are reconstructed from J and ∇J (:func:`~.expansion.reconstruct`), for the checks and
the output.
"""
from __future__ import annotations

import numpy as np
from petsc4py import PETSc

from ..solve.config import SolverConfig
from .assembly import LargeScaleDiscretisation, surface_traction
from .fields import densities_and_current
from .grid import CartesianGrid
from .problem import LargeScaleProblem

#: PETSc defaults of a large-scale solve (the scene's [solver] table and the command line win);
#: ``pc_type`` is chosen by :meth:`LargeScaleEquations.solver_defaults`.
DEFAULTS = {"snes_type": "ksponly", "ksp_type": "fgmres", "ksp_rtol": "1e-10",
            "ksp_atol": "1e-14", "ksp_max_it": "500", "ksp_gmres_restart": "30",
            "pc_mg_galerkin": "both", "mat_product_clear": "true",
            # three SOR sweeps a level: the iterations of PETSc's Chebyshev smoother (10 and 26
            # on the isotropic and B(0.5) slabs) at half its set-up (no eigenvalue estimates)
            "mg_levels_ksp_type": "richardson", "mg_levels_pc_type": "sor",
            "mg_levels_ksp_max_it": "3"}
#: The geometric multigrid needs at least this many levels to be the default.
MIN_MG_LEVELS = 3


class LargeScaleEquations:
    """The large-scale equations of ``problem`` on ``grid``."""

    linear = True
    absorbing = True

    def __init__(self, grid: CartesianGrid, problem: LargeScaleProblem):
        self.grid, self.problem = grid, problem
        e = problem.expansion
        self.discretisation = LargeScaleDiscretisation(
            grid, e.K, e.L, problem.boundaries, surface_traction(grid, problem.loads))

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
        return dict(DEFAULTS, pc_type="mg" if levels >= MIN_MG_LEVELS else "gamg")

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

    def densities(self, X: PETSc.Vec) -> np.ndarray:
        """The owned densities ``P`` the solution implies, ``(ny, nx, 6)``."""
        return densities_and_current(self.grid, X, self.problem)[0]

    def unphysical(self, X: PETSc.Vec) -> str:
        return ""

    def heading(self, before, last, f_before: float, f_last: float) -> str:
        return ""

    def vanishing(self, states, fractions) -> float:
        return np.nan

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
        self.levels = 1 + min(_halvings(grid.nx - (0 if grid.periodic else 1)),
                              _halvings(grid.nz - 1))

    def configure(self, pc: PETSc.PC) -> None:
        pc.setMGLevels(self.levels)     # (R A P coarse operators: -pc_mg_galerkin, a default)

    def update(self, X: PETSc.Vec, J: PETSc.Mat, pc: PETSc.PC) -> None:
        """Nothing: the coarse operators follow the fine one at the PC's set-up."""

    def describe(self) -> str:
        g = self.grid
        return f"geometric multigrid on the DMDA: {self.levels} levels from {g.nz} x {g.nx} nodes"

    def keep(self, J: PETSc.Mat) -> None:
        return None


def _halvings(n: int, smallest: int = 4) -> int:
    """How often ``n`` intervals halve to whole numbers of at least ``smallest``."""
    count = 0
    while n % 2 == 0 and n // 2 >= smallest:
        n //= 2
        count += 1
    return count
