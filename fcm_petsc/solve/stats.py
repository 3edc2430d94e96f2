"""What a solve did: PETSc's reasons, the counts, the times and the loading path's end.

Recorded in the output's ``solver`` group (:mod:`fcm_petsc.files.layout`) and in the messages
of :class:`~fcm_petsc.errors.SolveError`.
"""
from __future__ import annotations

from dataclasses import dataclass, field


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
