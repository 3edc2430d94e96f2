"""The chain equations of one problem on one lattice, as the solve driver sees them.

:class:`ChainEquations` is what :mod:`fcm_petsc.solve` needs of a discretisation (the
:class:`~fcm_petsc.solve.equations.Equations` protocol): the residual and Jacobian of the
lattice scheme (:class:`~fcm_petsc.chains.assembly.Discretisation`), the state a solve starts
from, the checks of a state (negative densities, where a loading path is heading), the lattice
multigrid, and the coarser lattice and the interpolation of grid sequencing.
"""
from __future__ import annotations

import numpy as np
from petsc4py import PETSc

from ..solve.config import SolverConfig
from .assembly import Discretisation
from .diagnostics import first_zero, negative_density, path_end
from .geometry import coarse_shape
from .lattice import Lattice
from .multigrid import KeptHierarchy, LatticeMultigrid, coarse_lattice, interpolation
from .problem import Problem


class ChainEquations:
    """``problem`` discretised by ``scheme`` on ``lattice`` (θ of the positive scheme with the
    spacing ``limiter_spacing``, default the lattice's own: see
    :class:`~fcm_petsc.chains.assembly.Discretisation`)."""

    def __init__(self, lattice: Lattice, problem: Problem, scheme: str = "second-order",
                 limiter_spacing: float | None = None):
        self.lattice, self.problem, self.scheme = lattice, problem, scheme
        self.discretisation = Discretisation(lattice, problem, scheme,
                                             limiter_spacing=limiter_spacing)

    @property
    def space(self) -> Lattice:
        """The distributed grid of the unknowns."""
        return self.lattice

    @property
    def limiter_spacing(self) -> float:
        return self.discretisation.limiter_spacing

    def with_scheme(self, scheme: str) -> "ChainEquations":
        """The same problem on the same lattice with another scheme."""
        return ChainEquations(self.lattice, self.problem, scheme, self.limiter_spacing)

    # -- the equations ---------------------------------------------------------------------
    @property
    def linear(self) -> bool:
        """The discrete equations are linear in the unknown: one linear solve."""
        return self.problem.linear

    @property
    def loaded(self) -> bool:
        """There are loads for a load continuation to scale."""
        return bool(self.problem.loads)

    @property
    def absorbing(self) -> bool:
        """A uniform perturbation of the inflow state decays (else the multigrid cannot
        solve: :attr:`~fcm_petsc.chains.problem.Problem.background_grows`)."""
        return not self.problem.background_grows

    @property
    def load_factor(self) -> float:
        return self.discretisation.load_factor

    @load_factor.setter
    def load_factor(self, value: float) -> None:
        self.discretisation.load_factor = value

    def solver_defaults(self, parallel: bool) -> None:
        """None: the driver's tables of PETSc defaults are the chain equations'."""
        return None

    def configure_snes(self, snes: PETSc.SNES) -> None:
        """Nothing: the lattice multigrid is built by the equations, not from a DM."""

    def residual(self, U_local: np.ndarray) -> np.ndarray:
        return self.discretisation.residual(U_local)

    def create_matrix(self) -> PETSc.Mat:
        return self.discretisation.create_matrix()

    def assemble_jacobian(self, U_local: np.ndarray, J: PETSc.Mat) -> None:
        self.discretisation.assemble_jacobian(U_local, J)

    # -- states ----------------------------------------------------------------------------
    def fill_inflow(self, X: PETSc.Vec) -> None:
        """``X`` = the inflow state at every node (the background, or zero when linearised)."""
        self.lattice.owned_array(X, readonly=False)[...] = self.problem.inflow_state

    def densities(self, X: PETSc.Vec) -> np.ndarray:
        """The owned chain densities ``P`` of the unknown ``X``, shape ``(ny, nx, 6)`` (a copy)."""
        return self.problem.total_density(self.lattice.owned_array(X).copy())

    def _path_densities(self, X: PETSc.Vec) -> np.ndarray:
        return self.problem.total_density(self.lattice.owned_array(X))

    def unphysical(self, X: PETSc.Vec) -> str:
        """"" if the densities of ``X`` are finite and non-negative, else what and where."""
        return negative_density(self.lattice, self._path_densities(X))

    def heading(self, before: PETSc.Vec, last: PETSc.Vec, f_before: float,
                f_last: float) -> str:
        """Where a stalled loading path is heading (:func:`~.diagnostics.path_end`)."""
        return path_end(self.lattice, self._path_densities(before),
                        self._path_densities(last), f_before, f_last)

    def vanishing(self, states: list[PETSc.Vec], fractions: list[float]) -> float:
        """The load fraction where a density of the path vanishes (:func:`~.diagnostics.first_zero`)."""
        return first_zero(self.lattice, [self._path_densities(x) for x in states], fractions)

    # -- the multigrid and grid sequencing -------------------------------------------------
    def multigrid(self, config: SolverConfig, below: KeptHierarchy | None) -> LatticeMultigrid:
        """The lattice multigrid of these equations (taking over ``below``'s hierarchy)."""
        return LatticeMultigrid(self.discretisation, config.mg_max_levels,
                                config.mg_coarse_nodes, config.mg_rediscretize_spacing,
                                config.mg_galerkin_cycles, below)

    def coarse_node_counts(self) -> list[int]:
        """Node counts of the lattices of spacing 2h, 4h, ... down to the coarsest."""
        counts, shape = [], (self.lattice.nz, self.lattice.nx)
        while (shape := coarse_shape(*shape, self.lattice.periodic)) is not None:
            counts.append(shape[0] * shape[1])
        return counts

    def coarser(self) -> "ChainEquations | None":
        """The same problem on the lattice of spacing 2h, θ with this one's limiter spacing
        (None where the lattice does not coarsen)."""
        coarse = coarse_lattice(self.lattice)
        if coarse is None:
            return None
        return ChainEquations(coarse, self.problem, self.scheme, self.limiter_spacing)

    def transfer(self, source: "ChainEquations", U: PETSc.Vec, X: PETSc.Vec,
                 through: LatticeMultigrid | None = None) -> None:
        """Write the state ``U`` of ``source`` into ``X`` of these equations: a copy on the
        same lattice, else the lattice interpolation, through the top transfer of
        ``through`` (this lattice's multigrid) where that is from ``source``'s lattice."""
        if source.lattice is self.lattice:
            U.copy(X)
        elif through is None or not through.interpolate(source.lattice, U, X):
            P = interpolation(source.lattice, self.lattice)
            P.mult(U, X)
            P.destroy()
