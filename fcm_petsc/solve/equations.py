"""What the solve driver needs of a discretisation: the :class:`Equations` protocol.

The driver (:mod:`fcm_petsc.solve.newton`, :mod:`.continuation`, :mod:`.sequencing`) solves
any discretised equations that provide these, and names no method: the six-direction chains
(:class:`fcm_petsc.chains.equations.ChainEquations`) are one.  The unknown is a PETSc vector of
``space.da``; residuals and Jacobians are computed on ghosted local arrays.
"""
from __future__ import annotations

from typing import Any, Protocol

import numpy as np
from petsc4py import PETSc

from .config import SolverConfig


class Space(Protocol):
    """The distributed grid of the unknowns."""
    da: PETSc.DM
    unknowns: int
    nz: int                 # rows and nodes per row (for the progress lines)
    nx: int
    h: float                # spacing (λ)
    parallel: bool          # more than one rank

    def to_local(self, global_vec: PETSc.Vec, local_vec: PETSc.Vec) -> np.ndarray: ...


class Multigrid(Protocol):
    """A geometric multigrid the equations build for PCMG."""

    def configure(self, pc: PETSc.PC) -> None: ...
    def update(self, X: PETSc.Vec, J: PETSc.Mat, pc: PETSc.PC) -> None: ...
    def describe(self) -> str: ...
    def keep(self, J: PETSc.Mat) -> Any: ...


class Equations(Protocol):
    """One problem discretised on one grid."""
    space: Space
    linear: bool            # linear in the unknown: one linear solve (SNES ksponly)
    loaded: bool            # has loads, which a load continuation scales by load_factor
    absorbing: bool         # a uniform perturbation decays (else MUMPS from the start)
    load_factor: float

    def residual(self, U_local: np.ndarray) -> np.ndarray: ...
    def create_matrix(self) -> PETSc.Mat: ...
    def assemble_jacobian(self, U_local: np.ndarray, J: PETSc.Mat) -> None: ...
    def fill_inflow(self, X: PETSc.Vec) -> None: ...
    def densities(self, X: PETSc.Vec) -> np.ndarray: ...
    def unphysical(self, X: PETSc.Vec) -> str: ...
    def heading(self, before: PETSc.Vec, last: PETSc.Vec, f_before: float,
                f_last: float) -> str: ...
    def vanishing(self, states: list[PETSc.Vec], fractions: list[float]) -> float: ...
    def multigrid(self, config: SolverConfig, below: Any) -> Multigrid: ...
    def coarse_node_counts(self) -> list[int]: ...
    def coarser(self) -> "Equations | None": ...
    def transfer(self, source: "Equations", U: PETSc.Vec, X: PETSc.Vec,
                 through: Multigrid | None = None) -> None: ...
