"""Study ``workunits``: the cost of one residual and one Jacobian, and the solve in residuals."""
from __future__ import annotations

import math
import time

import numpy as np

from ...chains.equations import ChainEquations
from ...chains.lattice import Lattice
from ...chains.problem import Problem
from ...scene import scene_from_dict
from ...solve.config import SolverConfig
from ...solve.newton import NewtonSolver
from ...solve.options import solver_options
from .. import figures
from ..cases import scene_dict, unknowns
from ..measure import allmax, breakdown
from ..tables import markdown_table, num, pct, secs
from .context import Bench

NOTE = """\
Normal-load scene, second-order scheme, default solver, {ranks} rank(s). 'residual' is one \
evaluation and 'Jacobian' one assembly as the solver's callbacks do them \
(`fcm_petsc.solve.newton.NewtonSolver.residual` and `.assemble_jacobian`: ghost update, numpy, copy \
or insertion and assembly), each the median of repeated calls at a perturbed background state. \
'solve / residual': the wall time of the whole `solve()` (grid sequencing included) in \
residuals. Shares of that wall time: outside every SNESSolve (lattices, discretisations, \
hierarchy, interpolation of the coarse solution), numpy inside the callbacks (all levels), \
PETSc inside the callbacks (ghost scatters, insertion and assembly, Galerkin products, state \
restriction), `PCSetUp` (ILU and coarse LU factorisations), `KSPSolve` and the rest (line \
search vector work).

{table}"""


def _median_time(f, comm, min_reps: int = 5, min_seconds: float = 0.5) -> float:
    """Median wall time of ``f()`` between barriers (the slowest rank's)."""
    times = []
    t_start = time.perf_counter()
    while len(times) < min_reps or time.perf_counter() - t_start < min_seconds:
        comm.barrier()
        t = time.perf_counter()
        f()
        comm.barrier()
        times.append(time.perf_counter() - t)
        if len(times) >= 200:
            break
    return allmax(comm, float(np.median(times)))


def _callback_times(b: Bench, d: dict, h: float) -> tuple[float, float]:
    """Median seconds of one residual and one Jacobian of the solver's own callbacks."""
    sc = scene_from_dict(d, "<bench workunits>")
    lattice = Lattice.for_domain(sc.domain, b.comm)
    problem = Problem.from_scene(sc)
    with solver_options(sc.solver, problem.linear):
        solver = NewtonSolver(ChainEquations(lattice, problem, "second-order"),
                              SolverConfig.resolve(sc.solver))
    rng = np.random.default_rng(1)
    lattice.owned_array(solver.X, readonly=False)[...] = (
        problem.background + 0.05 * rng.random(lattice.block.shape + (6,)))
    t_res = _median_time(lambda: solver.residual(solver.X, solver.F), b.comm)
    t_jac = _median_time(lambda: solver.assemble_jacobian(solver.X, solver.J), b.comm, min_reps=3)
    solver.close()
    lattice.destroy()
    return t_res, t_jac


def run(b: Bench) -> list[dict]:
    b.echo(f"workunits: normal scene, second-order, spacings "
           f"{', '.join(map(str, b.plan.solver_spacings))}")
    rows = []
    for h in b.plan.solver_spacings:
        n = unknowns("normal", b.plan, h)
        if b.max_unknowns is not None and n > b.max_unknowns:
            continue
        d = scene_dict("normal", b.plan, h)
        t_res, t_jac = _callback_times(b, d, h)
        r = b.run(d, "mg", labels={"study": "workunits", "scene": "normal"}).row
        row = {"scene": "normal", "spacing": h, "unknowns": n, "ranks": b.comm.getSize(),
               "residual_s": t_res, "jacobian_s": t_jac, "jacobian_over_residual": t_jac / t_res,
               "status": r.get("status"), "newton_its": r.get("newton_its"),
               "linear_its": r.get("linear_its"), "setup_s": r.get("setup_s"),
               "solve_s": r.get("solve_s"), "wall_s": r.get("wall_s"),
               "load_end": r.get("load_end")}
        row.update(breakdown(r))
        wall = r.get("wall_s", math.nan)
        row["newton_its_all"] = r.get("newton_its_all")
        row["wall_in_residuals"] = wall / t_res
        row["fine_solve_in_residuals"] = r.get("solve_s", math.nan) / t_res
        row["residual_evals"] = r.get("n_residual_fine", 0)
        row["residual_evals_coarse"] = r.get("n_residual_coarse", 0)
        row["jacobian_evals"] = r.get("n_assemble_jacobian_fine", 0)
        rows.append(row)
        b.echo(f"  h={h:<6g} N={row['unknowns']:>10,}  residual {t_res * 1e3:8.2f} ms  "
               f"Jacobian {t_jac * 1e3:8.2f} ms  solve {wall:7.2f} s = "
               f"{row['wall_in_residuals']:.0f} residuals")
    b.save("workunits", rows, markdown(b, rows), lambda p: figures.workunits(p, rows))
    return rows


def markdown(b: Bench, rows: list[dict]) -> str:
    cols = [("spacing", "h", num), ("unknowns", "N", num), ("residual_s", "residual (s)", num),
            ("jacobian_s", "Jacobian (s)", num), ("jacobian_over_residual", "Jac / res", num),
            ("newton_its", "Newton (fine)", num), ("newton_its_all", "Newton (all levels)", num),
            ("residual_evals", "residual evals (fine)", num),
            ("jacobian_evals", "Jacobians (fine)", num), ("wall_s", "solve wall (s)", secs),
            ("wall_in_residuals", "solve / residual", num),
            ("share_outside", "outside SNESSolve", pct),
            ("share_residual_py", "residual numpy", pct), ("share_jacobian_py", "Jacobian numpy", pct),
            ("share_petsc_callbacks", "PETSc in callbacks", pct),
            ("share_pcsetup", "PCSetUp", pct), ("share_ksp", "KSPSolve", pct),
            ("share_other", "other", pct)]
    return b.header("Work units") + NOTE.format(ranks=b.comm.getSize(),
                                                table=markdown_table(rows, cols))
