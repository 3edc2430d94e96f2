"""Study ``parallel``: the largest solver-study case on 1 rank and on all ranks of the job,
with PETSc's log saved.  Started on one rank it runs itself again under ``mpirun -n 2``."""
from __future__ import annotations

import time

from petsc4py import PETSc

from ...files.csv_rows import read_csv
from ...solve import events
from .. import figures
from ..cases import scene_dict, unknowns
from ..measure import breakdown, describe_run
from ..mpirun import relaunch
from ..tables import markdown_table, num, pct, secs
from .context import Bench, timing_summary

LOG_VIEW = "parallel_log_view.txt"

NOTE = """\
The largest solver-study case of the normal-load scene, default solver, on 1 rank (rank 0 \
alone, the others idle in a sleeping barrier) and on all ranks, alternating. Times are of the \
median run (means over the ranks), split as in the work-units table; 'Python outside PETSc' = \
time outside every SNESSolve (mostly numpy: index arrays, DMDA and hierarchy construction, \
grid-sequencing interpolation) + numpy in the residual and Jacobian callbacks, over the wall \
time. PETSc's log is in `{log_view}` (`-log_view` format): one stage per rank count, the \
core's callbacks as events `FCM*`; the grid-sequencing solves of both rank counts are in the \
stage `{stage}`.

{table}"""


def _idle_wait(comm) -> None:
    """Wait for the other ranks without spinning a core (Ibarrier polled with sleeps)."""
    req = comm.tompi4py().Ibarrier()
    while not req.Test():
        time.sleep(0.05)


def run(b: Bench) -> list[dict]:
    size = b.comm.getSize()
    if size == 1:
        return _on_two_ranks(b)
    h = b.plan.parallel_spacing
    if b.max_unknowns is not None and unknowns("normal", b.plan, h) > b.max_unknowns:
        allowed = [s for s in b.plan.solver_spacings
                   if unknowns("normal", b.plan, s) <= b.max_unknowns]
        h = min(allowed) if allowed else max(b.plan.solver_spacings)   # the largest allowed
    scene = scene_dict("normal", b.plan, h)
    n = unknowns("normal", b.plan, h)
    b.echo(f"parallel: normal scene h={h:g} ({n:,} unknowns), default solver, 1 and {size} ranks, "
           f"{b.repeats} runs each")
    stage_1 = PETSc.Log.Stage("fcm-bench parallel: 1 rank")
    stage_n = PETSc.Log.Stage(f"fcm-bench parallel: {size} ranks")
    runs: dict[int, list[dict]] = {1: [], size: []}
    labels = {"study": "parallel", "scene": "normal"}
    for rep in range(b.repeats):
        with stage_n:
            r = b.run(scene, "mg", labels=labels)
        runs[size].append(r.row)
        b.echo(f"  {size} ranks, run {rep}: {describe_run(r.row)}")
        if b.rank0:
            with stage_1:
                r1 = b.run(scene, "mg", comm=PETSc.COMM_SELF, labels=labels)
            runs[1].append(r1.row)
            b.echo(f"  1 rank,  run {rep}: {describe_run(r1.row)}")
        _idle_wait(b.comm)
        if max(r.row["wall_s"], runs[1][-1]["wall_s"] if b.rank0 else 0) > b.repeat_below:
            break
    viewer = PETSc.Viewer().createASCII(str(b.path(LOG_VIEW)), comm=b.comm)
    PETSc.Log.view(viewer)
    viewer.destroy()
    rows = []
    if b.rank0:
        for ranks in (1, size):
            rs = runs[ranks]
            ok = [r for r in rs if r.get("status") == "ok"] or rs
            med = sorted(ok, key=lambda r: r["wall_s"])[len(ok) // 2]
            row = {"scene": "normal", "spacing": h, "unknowns": n, "ranks": ranks,
                   "status": med.get("status"), "newton_its": med.get("newton_its"),
                   "linear_its": med.get("linear_its"), **timing_summary(rs)}
            row.update(breakdown(med))
            rows.append(row)
        t1 = rows[0]["wall_median_s"]
        for row in rows:
            row["speedup"] = t1 / row["wall_median_s"]
            row["efficiency"] = row["speedup"] / row["ranks"]
            row["log_view"] = LOG_VIEW
    rows = b.comm.tompi4py().bcast(rows, root=0)
    b.save("parallel", rows, markdown(b, rows), lambda p: figures.parallel(p, rows))
    return rows


def _on_two_ranks(b: Bench) -> list[dict]:
    """On one rank: run this study again under ``mpirun -n 2``; its rows."""
    rc = relaunch("parallel", 2, b.argv, b.petsc_argv, b.echo)
    if rc is None:
        b.echo("parallel: needs 2 ranks and no mpirun was found; skipped")
        rows = [{"scene": "normal", "ranks": 1, "status": "skipped",
                 "reason": "needs at least 2 ranks (run under mpirun -n 2)"}]
        b.save("parallel", rows, "### Parallel\n\nskipped: needs at least 2 ranks")
        return rows
    rows = read_csv(b.path("parallel.csv"))
    if rc != 0 or not rows:
        b.echo(f"parallel: the 2-rank run failed (exit status {rc})")
        rows = [{"scene": "normal", "ranks": 2, "status": "failed",
                 "reason": f"mpirun -n 2 exited with status {rc}"}]
        b.save("parallel", rows, f"### Parallel\n\nfailed: mpirun -n 2 exited with status {rc}")
    return rows


def markdown(b: Bench, rows: list[dict]) -> str:
    cols = [("ranks", "ranks", num), ("unknowns", "N", num), ("wall_median_s", "wall (s)", secs),
            ("wall_min_s", "min", secs), ("wall_max_s", "max", secs), ("speedup", "speed-up", num),
            ("efficiency", "efficiency", pct), ("newton_its", "Newton", num),
            ("linear_its", "linear its", num), ("t_outside", "outside SNESSolve (s)", secs),
            ("t_residual_py", "residual numpy (s)", secs), ("t_jacobian_py", "Jacobian numpy (s)", secs),
            ("t_petsc_callbacks", "PETSc in callbacks (s)", secs),
            ("t_pcsetup", "PCSetUp (s)", secs), ("t_ksp", "KSPSolve (s)", secs),
            ("t_other", "other SNES (s)", secs),
            ("share_python", "Python outside PETSc", pct), ("peak_rss_mb", "peak RSS (MB)", num),
            ("load_max", "load", num)]
    return b.header("Parallel") + NOTE.format(log_view=LOG_VIEW,
                                              stage=events.GRID_SEQUENCING.getName(),
                                              table=markdown_table(rows, cols))
