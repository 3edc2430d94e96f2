"""fcm-run's options checked before the solve: which ones no PETSc object of the solve reads.

PETSc marks an option used when an object queries it, and a solve's objects query theirs
while the solve runs: the multigrid's level smoothers at the first linear solve, the
Galerkin products at the first Jacobian, ``-snes_view`` at the end.  Asked after the solve,
the options database names a typo only once the hours are spent.  So
:func:`check_options` first builds the same objects on a throwaway lattice of a few hundred
nodes a rank: the scene's spacing, sides, bottom, surface, background, model and scheme,
the same equations (chains, or the large-scale equations on a small Cartesian grid), the same
``[solver]`` table and command line, the same defaults, the grid-sequencing solve
(prefix ``fcm_coarse_``) where the real solve has one, and the direct solver it can fall
back to.  Each takes one Newton step, its output captured, and then the database says which
options nothing read.

The same objects' ``-help`` listing, captured at the same time, names every option they
read: it gives the near misses of the report ("did you mean -ksp_rtol?") and covers the
multigrid's level prefixes, whose numbers depend on the lattice (``-mg_levels_5_ksp_type``
is an option of a level smoother whether the throwaway hierarchy has five levels or three:
:func:`normalised`).  With ``-help`` on the command line that listing is what fcm-run
prints (:func:`check_options` with ``listing=True`` sets the objects up without the step).

Collective: every rank calls it with the same arguments and gets the same ``unused`` list
(the options database is the same on every rank); the listing and the near misses are
rank 0's.  PETSc prints the listing of an options prefix once per process: fcm-run checks once;
a second check in one process has no listing of its own and uses the first's names.
"""
from __future__ import annotations

import ctypes
import dataclasses
import difflib
import math
import os
import re
import sys
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Iterator

from petsc4py import PETSc

from ..chains.equations import ChainEquations
from ..chains.lattice import Lattice
from ..chains.problem import Problem
from ..largescale.equations import MIN_MG_LEVELS, LargeScaleEquations, levels_of
from ..largescale.geometry import grid_shape
from ..largescale.grid import CartesianGrid, Sides
from ..largescale.problem import LargeScaleProblem
from ..scene import Scene
from ..solve.equations import Equations
from ..solve.config import COARSE_PREFIX, FCM_OPTIONS, SolverConfig
from ..solve.direct import switch_to_direct
from ..solve.newton import NewtonSolver
from ..solve.options import coarse_options, solver_options, unused_options
from ..solve.sequencing import free_dropped_objects

#: Nodes of the throwaway lattice per rank (a few hundred: its set-up costs a fraction of a
#: second, and every rank owns enough rows for the multigrid to coarsen) and at least.
PROBE_NODES_PER_RANK = 400
PROBE_NODES_MIN = 600
#: Intervals of the throwaway Cartesian grid along each axis where the real grid's geometric
#: multigrid has at least MIN_MG_LEVELS levels (16 halves twice to 4: three levels).
PROBE_GRID_INTERVALS = 16
#: The throwaway multigrid stops coarsening at this share of its nodes (instead of
#: ``-fcm_mg_coarse_nodes``), so that it has rediscretised and Galerkin levels like the
#: real hierarchy and their smoothers read their options.
PROBE_COARSE_SHARE = 1 / 20
#: Options PETSc reads only when a solve ends or a viewer is made, which a -help listing of
#: the set-up does not name: candidates for the near misses besides the listing's.
SOLVE_TIME_OPTIONS = ("snes_view", "snes_view_pre", "snes_converged_reason",
                      "snes_monitor", "ksp_view", "ksp_converged_reason", "ksp_monitor",
                      "ksp_monitor_true_residual", "pc_view", "mat_view", "log_view",
                      "memory_view", "malloc_debug", "options_left", "info", "help")
_LISTED = re.compile(r"^\s*-([A-Za-z][A-Za-z0-9_]*)", re.M)
_LEVEL = re.compile(r"(mg_levels_)[0-9]+_")
#: The option names the -help listings of this process named, normalised: PETSc lists an
#: options prefix and title once per process, so a second check adds to the first's.
_listed_names: set[str] = set()


@dataclass
class OptionCheck:
    """What the check found: ``unused`` the options no object of the solve read (without
    the defaults fcm-petsc inserts), ``hints`` a near miss for some of them, ``listing``
    PETSc's ``-help`` text of the solve's objects (rank 0), ``complete`` false where the
    throwaway solve stopped early (then ``unused`` is empty: the run's own check after the
    solve reports them)."""
    unused: list[str] = field(default_factory=list)
    hints: dict[str, str] = field(default_factory=dict)
    listing: str = ""
    complete: bool = True
    #: why an option is unused where that is known (the grid-sequencing prefix without grid
    #: sequencing)
    reasons: dict[str, str] = field(default_factory=dict)

    def messages(self) -> list[str]:
        """One phrase per unused option: its name and, where there is one, the near miss."""
        def why(name: str) -> str:
            if name in self.reasons:
                return f" ({self.reasons[name]})"
            if name in self.hints:
                return f" (did you mean -{self.hints[name]}?)"
            return " (a typo, or an option of a solver this scene does not use?)"
        return [f"-{name} is read by no PETSc object of this solve{why(name)}"
                for name in self.unused]


def normalised(name: str) -> str:
    """``name`` with a multigrid level's number left out (``mg_levels_3_ksp_type`` ->
    ``mg_levels_ksp_type``, which PETSc also reads for every level)."""
    return _LEVEL.sub(r"\1", name)


def check_options(scene: Scene, config: SolverConfig, comm: PETSc.Comm, *,
                  grid_sequencing: bool, listing: bool = False) -> OptionCheck:
    """The options of ``scene``'s solve (its ``[solver]`` table and the command line, with
    ``config`` the resolved fcm options) that no PETSc object of that solve reads, found on a
    throwaway lattice before the solve (see the module docstring).  ``grid_sequencing``: the
    real solve has grid-sequencing solves (their objects read ``fcm_coarse_`` options).
    ``listing``: set the objects up without their Newton step, for ``-help``.

    Raises ``petsc4py.PETSc.Error`` where PETSc refuses an option while the objects are set
    up (an unknown type, a bad value): the real solve would refuse it too, later.
    """
    db = PETSc.Options()
    asked = db.hasName("help")
    if scene.model.equations == "large-scale":
        equations, probe_config = _throwaway_grid(scene, comm), config
        defaults_of_solve = _large_scale_defaults(scene, equations)
        grid_sequencing = False     # (one grid: the large-scale solve has no coarser solves)
    else:
        problem, lattice, probe_config = _throwaway(scene, config, comm)
        equations, defaults_of_solve = ChainEquations(lattice, problem, scene.numerics.scheme), None
    space = equations.space
    complete = True
    if not asked:
        db.setValue("help", "")
    stage = PETSc.Log.Stage("fcm-run: options check")
    stage.push()
    try:
        with _captured_stdout() as captured, \
                solver_options(scene.solver, equations.linear, space.parallel,
                               defaults_of_solve) as defaults:
            if grid_sequencing and not equations.linear:
                with coarse_options():
                    complete &= _exercise(equations, probe_config.for_grid_sequencing(),
                                          listing)
            complete &= _exercise(equations, probe_config, listing)
            unused = unused_options()
    finally:
        stage.pop()
        if not asked:
            db.delValue("help")
        free_dropped_objects(comm)
        space.destroy()
    text = captured[0] if captured else ""
    _listed_names.update(normalised(n) for n in _LISTED.findall(text))
    mpi = comm.tompi4py()
    listed = mpi.bcast(_listed_names if mpi.rank == 0 else None, root=0)
    if unused is None or not complete:     # (no PetscOptionsUsed, or a throwaway step failed)
        return OptionCheck(listing=text, complete=False)
    unused = sorted(n for n in set(unused) - defaults
                    if normalised(n) not in listed and n != "help")
    candidates = sorted(listed | set(SOLVE_TIME_OPTIONS) | set(FCM_OPTIONS)
                        | {COARSE_PREFIX + n for n in listed if not n.startswith("fcm_")})
    hints, reasons = {}, {}
    for name in unused:
        if name.startswith(COARSE_PREFIX) and (not grid_sequencing or equations.linear):
            reasons[name] = ("this solve has no grid-sequencing solves: a linear scene, the "
                             "large-scale equations, an initial guess or -fcm_grid_sequence 0")
            continue
        near = difflib.get_close_matches(normalised(name), candidates, n=2, cutoff=0.75)
        near = [n for n in near if n != normalised(name)]
        if near:
            hints[name] = near[0]
    return OptionCheck(unused, hints, text, reasons=reasons)


def _throwaway(scene: Scene, config: SolverConfig,
               comm: PETSc.Comm) -> tuple[Problem, Lattice, SolverConfig]:
    """The problem, lattice and fcm options of the check: ``scene``'s own problem (its
    background, model, surface and inflow state) with its loads moved onto a lattice of
    :data:`PROBE_NODES_PER_RANK` nodes a rank (no larger than the scene's) of the same
    spacing, sides and bottom; a multigrid that coarsens as far as it can."""
    d = scene.domain
    nz_real, nx_real = d.shape
    nodes = max(PROBE_NODES_MIN, PROBE_NODES_PER_RANK * comm.getSize())
    nx = min(nx_real, max(4, math.ceil(math.sqrt(2 * nodes))))
    nz = min(nz_real, max(3, math.ceil(nodes / nx)))
    width = (nx if d.periodic else nx - 1) * d.spacing
    real = Problem.from_scene(scene)
    scale = width / d.width
    loads = tuple(dataclasses.replace(ld, x=ld.x * scale, width=min(ld.width, width / 8))
                  for ld in scene.loads)
    lattice = Lattice(nz, nx, d.spacing, d.periodic, comm, side_walls=d.side_walls,
                      bottom_wall=d.bottom_wall)
    probe = dataclasses.replace(config, mg_coarse_nodes=min(
        config.mg_coarse_nodes, max(20, int(PROBE_COARSE_SHARE * nx * nz))))
    return dataclasses.replace(real, loads=loads), lattice, probe


def _throwaway_grid(scene: Scene, comm: PETSc.Comm) -> LargeScaleEquations:
    """The large-scale equations of ``scene`` on a grid of :data:`PROBE_GRID_INTERVALS`
    intervals a side (fewer where the scene's grid is smaller), its loads moved onto it."""
    d = scene.domain
    nz_real, nx_real = grid_shape(d.width, d.depth, d.spacing, d.periodic)
    open_end = 0 if d.periodic else 1
    nx = min(nx_real, PROBE_GRID_INTERVALS + open_end)
    nz = min(nz_real, PROBE_GRID_INTERVALS + 1)
    scale = (nx - open_end) * d.spacing / d.width
    real = LargeScaleProblem.from_scene(scene)
    loads = tuple(dataclasses.replace(ld, x=ld.x * scale, width=ld.width * scale)
                  for ld in scene.loads)
    grid = CartesianGrid(nz, nx, d.spacing, Sides(d.periodic, d.side_walls, d.bottom_wall), comm)
    return LargeScaleEquations(grid, dataclasses.replace(real, loads=loads))


def _large_scale_defaults(scene: Scene, equations: LargeScaleEquations) -> dict[str, str]:
    """The throwaway's PETSc defaults with the real grid's preconditioner: geometric
    multigrid where the real grid halves to :data:`MIN_MG_LEVELS` levels, else algebraic."""
    d = scene.domain
    nz, nx = grid_shape(d.width, d.depth, d.spacing, d.periodic)
    real_mg = levels_of(nz, nx, d.periodic) >= MIN_MG_LEVELS
    return dict(equations.solver_defaults(equations.space.parallel),
                pc_type="mg" if real_mg else "gamg")


def _exercise(equations: Equations, config: SolverConfig, listing: bool) -> bool:
    """Build the solver of ``equations`` with ``config`` (its options read) and let it take
    one Newton step of at most a few linear iterations, then set up the direct solver it falls
    back to; with ``listing`` set it up without the step.  False where PETSc stopped the step.
    (One set-up per solver: a second one of the large-scale multigrid would redo Galerkin
    products that ``-mat_product_clear`` has emptied.)"""
    with NewtonSolver(equations, config) as newton:
        equations.fill_inflow(newton.X)
        if listing:     # (the SNES's own set-up, its line search, without a step)
            newton.jacobian(newton.snes, newton.X, newton.J, newton.J)
            newton.ksp.setOperators(newton.J, newton.J)
            newton.ksp.setUp()
            try:
                newton.snes.setUp()
            except PETSc.Error:     # (some types set up only with a solution vector)
                pass
            return True
        try:
            rtol, atol, dtol, max_it = newton.ksp.getTolerances()
            newton.ksp.setTolerances(max_it=min(max_it, 5))
            newton.snes.setTolerances(max_it=1)
            newton.snes.solve(None, newton.X)
            if newton.mg is not None and switch_to_direct(
                    newton.ksp, newton.J, "", lambda line: None, bool(config.direct_fallback)):
                newton.ksp.setUp()
        except PETSc.Error:
            return False
    return True


@contextmanager
def _captured_stdout() -> Iterator[list[str]]:
    """What this process writes to its standard output while the block runs (file
    descriptor 1: PETSc's C output too), as the yielded list's one item afterwards."""
    sys.stdout.flush()
    libc = ctypes.CDLL(None)
    saved = os.dup(1)
    out: list[str] = []
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 1)
        try:
            yield out
        finally:
            libc.fflush(None)
            sys.stdout.flush()
            os.dup2(saved, 1)
            os.close(saved)
            tmp.seek(0)
            out.append(tmp.read().decode(errors="replace"))
