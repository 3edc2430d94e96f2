"""Study ``solvers``: the default lattice multigrid against direct and algebraic solvers."""
from __future__ import annotations

import math

from .. import analysis, figures
from ..cases import SOLVER_LABELS, SOLVERS, scene_dict, unknowns
from ..measure import describe_run
from ..tables import markdown_table, num, secs
from .context import MEMORY_SHARE, Bench, predicted_skip, repeat_runs, skipped_row, \
    timing_summary, without

NOTE = """\
Both scenes at spacings {spacings} ({ranks} rank(s)). Each solver's options are added to the \
defaults (FGMRES, Newton with l2 line search and Eisenstat-Walker, `ksp_max_it` 200: one failed \
linear solve ends Newton). The nonlinear scene is solved on coarser lattices first (grid \
sequencing), counted in '(all levels)'; 'set-up' and 'fine solve' split the fine-lattice solve, \
'wall' is the whole `solve()`:

{solvers}

A run is capped at {time_limit:g} s of wall clock (checked at every Newton step); after a failure \
the larger sizes of that solver are skipped, and so is a size predicted (from the two below it) \
to exceed the time limit or {memory_share:.0%} of the available memory. p: least-squares \
exponent of the median wall time over the converged sizes."""


def run(b: Bench) -> list[dict]:
    b.echo(f"solvers: {', '.join(b.solvers)} at spacings "
           f"{', '.join(map(str, b.plan.solver_spacings))}, both scenes")
    rows = []
    for kind in ("periodic", "normal"):
        for solver in b.solvers:
            previous: list[dict] = []
            for h in b.plan.solver_spacings:
                labels = {"study": "solvers", "scene": kind}
                scene = scene_dict(kind, b.plan, h)
                n = unknowns(kind, b.plan, h)
                why = predicted_skip(b, previous, n, after_failure=True)
                if why:
                    b.echo(f"  {kind:8s} {solver:12s} h={h:<6g} {why}")
                    row = skipped_row({**labels, "solver": solver, "spacing": h}, n, why,
                                      b.comm.getSize())
                    rows.append(row)
                    previous.append(row)
                    continue
                first = b.run(scene, solver, labels=labels)
                b.echo(f"  {kind:8s} {solver:12s} h={h:<6g} {describe_run(first.row)}")
                runs = repeat_runs(b, first, scene, solver, labels, b.repeats)
                row = without(first.row, "py_", "n_")
                row.update(timing_summary(runs))
                row["per_newton_step_s"] = (row["solve_median_s"] / row["newton_its"]
                                            if row.get("newton_its") else math.nan)
                rows.append(row)
                previous.append(first.row)
    fits = solver_fits(rows)
    for r in rows:
        r["fit_p"] = fits.get((r["scene"], r["solver"]), math.nan)
    add_direct_ratios(rows)
    b.save("solvers", rows, markdown(b, rows), lambda p: figures.solvers(p, rows, fits))
    return rows


def solver_fits(rows: list[dict]) -> dict:
    """Exponent p of wall time ∝ N^p over the converged sizes of each (scene, solver)."""
    fits = {}
    for key in {(r["scene"], r["solver"]) for r in rows}:
        ok = [r for r in rows if (r["scene"], r["solver"]) == key and r.get("status") == "ok"]
        fits[key] = analysis.fit_exponent([r["unknowns"] for r in ok],
                                          [r["wall_median_s"] for r in ok])
    return fits


def add_direct_ratios(rows: list[dict]) -> None:
    """``t(direct) / t(mg)`` beside each default row: whole solve and per Newton step."""
    for r in rows:
        if r["solver"] != "mg" or r.get("status") != "ok":
            continue
        for direct in ("mumps", "superlu_dist"):
            d = [x for x in rows if x["solver"] == direct and x["scene"] == r["scene"]
                 and x["spacing"] == r["spacing"] and x.get("status") == "ok"]
            if d:
                r[f"ratio_{direct}"] = d[0]["wall_median_s"] / r["wall_median_s"]
                r[f"ratio_{direct}_per_step"] = (d[0]["per_newton_step_s"]
                                                 / r["per_newton_step_s"])


def markdown(b: Bench, rows: list[dict]) -> str:
    cols = [("solver", "solver", str), ("spacing", "h", num), ("unknowns", "N", num),
            ("newton_its", "Newton its (fine)", num), ("newton_its_all", "(all levels)", num),
            ("lin_per_step_mean", "linear its / step", num),
            ("setup_median_s", "set-up (s)", secs), ("solve_median_s", "fine solve (s)", secs),
            ("per_newton_step_s", "per fine Newton step (s)", secs),
            ("wall_median_s", "wall (s)", secs), ("n_runs", "runs", num),
            ("peak_rss_mb", "peak RSS (MB)", num), ("delta_rss_mb", "Δ RSS (MB)", num),
            ("fit_p", "p (t ∝ N^p)", num),
            ("status", "status", str), ("reason", "failure / note", str)]
    solvers = "\n".join(
        f"- `{name}`: {SOLVER_LABELS[name]}: "
        f"`{' '.join(f'-{k} {v}' for k, v in SOLVERS[name].items()) or '(defaults: -pc_type mg)'}`"
        for name in b.solvers)
    parts = [b.header("Solvers") + NOTE.format(
        spacings=", ".join(map(str, b.plan.solver_spacings)), ranks=b.comm.getSize(),
        solvers=solvers, time_limit=b.time_limit, memory_share=MEMORY_SHARE)]
    for kind, title in (("periodic", "(a) x-periodic slab, linearised: one linear solve"),
                        ("normal", "(b) nonlinear normal load, open sides: Newton")):
        parts += ["", f"**{title}**", "", markdown_table([r for r in rows if r["scene"] == kind], cols)]
    ratio_rows = [r for r in rows if r["solver"] == "mg" and any(k.startswith("ratio_") for k in r)]
    if ratio_rows:
        parts += ["", "Direct solver time over default time (same scene and size):", "",
                  markdown_table(ratio_rows, [("scene", "scene", str), ("unknowns", "N", num),
                                              ("ratio_mumps", "MUMPS / mg (whole solve)", num),
                                              ("ratio_mumps_per_step", "per Newton step", num),
                                              ("ratio_superlu_dist", "SuperLU_dist / mg", num)])]
    return "\n".join(parts)
