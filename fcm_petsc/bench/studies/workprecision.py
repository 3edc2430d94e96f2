"""Study ``workprecision``: error against wall time and peak memory along the ladder."""
from __future__ import annotations

import math

import numpy as np

from ...files.csv_rows import write_csv
from .. import analysis, figures
from ..tables import markdown_table, num, pct, secs
from .context import Bench
from .ladder import ladder_rows, run_ladder, save_samples

#: Relative errors of the response whose time to reach is tabulated.
TOLERANCES = (1e-2, 1e-3, 1e-4)

NOTE = """\
Error of the response σzz − bg (as in the accuracy table) against the wall time of the whole \
solve (lattice, set-up and SNES; median of up to {repeats} runs, repeated only while a run takes \
under {repeat_below:g} s) and against the peak resident memory (each process's high-water mark \
during the run, summed over the {ranks} rank(s), interpreter and libraries included; 'Δ RSS' = \
that minus the resident size just before the run, what the figure plots). 'load': the highest \
1-minute load average at the end of a run (this job's ranks included).

Time to reach a relative error of the response (log-log interpolation between ladder points):

{tolerance_table}

{table}"""


def run(b: Bench) -> list[dict]:
    curves = [(s, "mg") for s in b.schemes]
    if "mumps" in b.solvers:
        curves.append(("second-order", "mumps"))
    b.echo(f"workprecision: curves {curves}, {b.repeats} runs per point while a run takes "
           f"< {b.repeat_below:g} s")
    points = run_ladder(b, curves, b.repeats, "workprecision")
    rows = ladder_rows(b, points)
    save_samples(b, points, "workprecision_samples.npz")
    tol_rows = tolerance_rows(rows)
    runs = [dict(r, scene=k) for (k, *_), p in points.items() for r in p.runs]
    if b.rank0:
        write_csv(b.path("workprecision_runs.csv"), runs)
        write_csv(b.path("workprecision_tolerance.csv"), tol_rows)
    b.save("workprecision", rows, markdown(b, rows, tol_rows),
           lambda p: figures.workprecision(p, rows))
    return rows


def tolerance_rows(rows: list[dict]) -> list[dict]:
    """Per curve: the time to reach each of `TOLERANCES`, and the best error reached."""
    out = []
    for kind, scheme, solver in sorted({(r["scene"], r["scheme"], r["solver"]) for r in rows}):
        c = [r for r in rows if (r["scene"], r["scheme"], r["solver"]) == (kind, scheme, solver)
             and r.get("status") == "ok" and not r.get("is_reference")]
        t = [r.get("wall_median_s", math.nan) for r in c]
        e = [r.get("err_resp", math.nan) for r in c]
        row = {"scene": kind, "scheme": scheme, "solver": solver}
        for tol in TOLERANCES:
            v, note = analysis.time_to_tolerance(t, e, tol)
            row[f"t_{tol:g}"] = v
            row[f"note_{tol:g}"] = note
        best = min(((ee, tt) for ee, tt in zip(e, t) if np.isfinite(ee)), default=(math.nan, math.nan))
        row["best_err"], row["best_time"] = best
        out.append(row)
    return out


def _tol_cell(r: dict, tol: float) -> str:
    v, note = r.get(f"t_{tol:g}"), r.get(f"note_{tol:g}")
    if note == "not reached" or not (isinstance(v, (int, float)) and np.isfinite(v)):
        return f"not reached within the ladder (best {pct(r.get('best_err'))})"
    if note == "coarsest":
        return f"≤ {secs(v)} s (coarsest level)"
    return f"{secs(v)} s"


def markdown(b: Bench, rows: list[dict], tol_rows: list[dict]) -> str:
    cols = [("scene", "scene", str), ("scheme", "scheme", str), ("solver", "solver", str),
            ("spacing", "h", num), ("unknowns", "N", num), ("err_resp", "σzz error", pct),
            ("wall_median_s", "wall median (s)", secs), ("wall_min_s", "min", secs),
            ("wall_max_s", "max", secs), ("n_runs", "runs", num),
            ("peak_rss_mb", "peak RSS (MB)", num), ("delta_rss_mb", "Δ RSS (MB)", num),
            ("load_max", "load", num), ("status", "status", str)]
    tolerance_table = "\n".join(
        ["| scene | scheme | solver | " + " | ".join(f"{100 * t:g} %" for t in TOLERANCES) + " |",
         "|---|---|---|" + "---|" * len(TOLERANCES)]
        + [f"| {r['scene']} | {r['scheme']} | {r['solver']} | "
           + " | ".join(_tol_cell(r, t) for t in TOLERANCES) + " |" for r in tol_rows])
    return b.header("Work-precision") + NOTE.format(
        repeats=b.repeats, repeat_below=b.repeat_below, ranks=b.comm.getSize(),
        tolerance_table=tolerance_table, table=markdown_table(rows, cols))
