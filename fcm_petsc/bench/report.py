"""The targets of issue 4 with their measured values, from the studies' CSV files (no PETSc).

``targets.csv`` / ``targets.md``: one row per target: what was asked, what was measured, met or
not; ``report.md``: the targets followed by every study's table.
"""
from __future__ import annotations

import math
from pathlib import Path

from . import analysis
from .tables import markdown_table, num, pct, read_csv, write_csv, write_text

STUDIES = ("accuracy", "workprecision", "solvers", "workunits", "iterations", "parallel")


def _fmt_list(values, f=num) -> str:
    return ", ".join(f(v) for v in values) if values else "—"


def _verdict(ok) -> str:
    return {True: "met", False: "missed", None: "not measured", "info": "(no target)"}[ok]


def targets(out: Path) -> list[dict]:
    acc = read_csv(out / "accuracy.csv")
    sol = read_csv(out / "solvers.csv")
    its = read_csv(out / "iterations.csv")
    wu = read_csv(out / "workunits.csv")
    par = read_csv(out / "parallel.csv")
    rows: list[dict] = []

    def add(target, measured, ok, note=""):
        rows.append({"target": target, "measured": measured, "verdict": _verdict(ok), "note": note})

    # observed orders (accuracy ladder, finest step)
    for kind, key, label in (("periodic", "order_nodal", "(a) nodal vs exact"),
                             ("normal", "order_resp", "(b) response vs Richardson"),
                             ("normal", "order_3level", "(b) 3-level")):
        for scheme in ("second-order", "first-order", "positive"):
            c = sorted((r for r in acc if r["scene"] == kind and r["scheme"] == scheme
                        and r.get("solver", "mg") == "mg"), key=lambda r: -r["spacing"])
            if kind == "normal" and key == "order_resp":
                c = [r for r in c if not r.get("is_reference")]
            o = [r.get(key) for r in c if isinstance(r.get(key), float) and math.isfinite(r[key])]
            if o:
                add(f"observed order, {scheme}, {label} (per halving, coarse → fine)",
                    _fmt_list(o), "info", "second order expected of second-order "
                                        "and positive where h × loss rate ≤ 2, 1 of first-order")

    # iteration growth
    depth_h = {r.get("spacing") for r in its if r.get("series") == "depth"}
    depth_h = f"h = {num(depth_h.pop())}, " if len(depth_h) == 1 else ""
    for series, what, limit_key in (("spacing", "per halving of spacing", "spacing"),
                                    ("depth", f"per doubling of depth ({depth_h}width 2 × depth)",
                                     "depth")):
        for mode, label in (("ew", "with EW (default Newton), mean per step"),
                            ("linear-1e-8", "one linear solve to rtol 1e-8 at the background"),
                            ("ew-v", "with EW, V-cycle (-fcm_mg_galerkin_cycles 1)"),
                            ("linear-1e-8-v", "one linear solve to rtol 1e-8, V-cycle")):
            c = [r for r in its if r.get("series") == series and r.get("mode") == mode]
            c.sort(key=lambda r: -r["spacing"] if series == "spacing" else r["depth"])
            g = [r.get("growth") for r in c[1:]]
            per = [r.get("lin_per_step_mean") for r in c]
            xs = [r.get(limit_key) for r in c]
            gf = [x for x in g if isinstance(x, float) and math.isfinite(x)]
            ok = (max(gf) <= 1.2 + 1e-12) if gf and len(gf) == len(g) else (None if not g else False)
            add(f"linear its / Newton step grow ≤ 20 % {what}, {label}",
                f"{limit_key} {_fmt_list(xs)}: its {_fmt_list(per)}; growth {_fmt_list(g)}", ok,
                "" if gf and len(gf) == len(g) else "some sizes failed or were skipped")

    # time exponent (median of the runs, and the fastest run: contention only slows a run)
    for kind in ("periodic", "normal"):
        mg = [r for r in sol
              if r["scene"] == kind and r["solver"] == "mg" and r.get("status") == "ok"]
        if mg:
            ns = [r["unknowns"] for r in mg]
            ts = [r.get("wall_median_s") for r in mg]
            tmin = [r.get("wall_min_s") for r in mg]
            p = analysis.fit_exponent(ns, ts)
            p_min = analysis.fit_exponent(ns, tmin)
            loc = analysis.observed_orders(ns, ts)   # local slopes log t / log N
            add(f"default solve time ∝ N^p with p ≤ 1.15, scene {kind}",
                f"p = {num(p)} (median wall times {_fmt_list(ts, num)} s), {num(p_min)} from the "
                f"fastest runs; N = {_fmt_list(ns)}; local slopes {_fmt_list(loc)}",
                (p <= 1.15) if math.isfinite(p) else None,
                "wall time of the whole solve() including grid sequencing")

    # direct solver comparison
    for kind in ("normal", "periodic"):
        mg = sorted((r for r in sol if r["scene"] == kind and r["solver"] == "mg"
                     and isinstance(r.get("ratio_mumps"), float) and math.isfinite(r["ratio_mumps"])),
                    key=lambda r: r["unknowns"])
        if not mg:
            continue
        big = [r for r in mg if abs(r["spacing"] - 0.0625) < 1e-12]
        ranks = mg[0].get("ranks")
        ratios = [r["ratio_mumps"] for r in mg]
        widening = all(b > a for a, b in zip(ratios, ratios[1:]))
        if big:
            r = big[0]
            add(f"default ≥ 5× faster than MUMPS at 1.4 M unknowns (h = 0.0625, {ranks} rank(s)), "
                f"scene {kind}",
                f"{num(r['ratio_mumps'])}× whole solve, {num(r.get('ratio_mumps_per_step'))}× per "
                f"Newton step ({r['unknowns']:,} unknowns)", r["ratio_mumps"] >= 5,
                "" if ranks == 2 else "measured on a rank count other than 2")
        add(f"gap to MUMPS widening with size, scene {kind}",
            f"N = {_fmt_list([r['unknowns'] for r in mg])}: MUMPS / default = {_fmt_list(ratios)}",
            widening)

    # inexact Newton
    ew = [r for r in its if r.get("mode") == "ew" and isinstance(r.get("inexact_ratio"), float)]
    if ew:
        vals = [r["inexact_ratio"] for r in ew]
        fine = [r.get("inexact_ratio_fine") for r in ew]
        add("inexact Newton: total linear its of the nonlinear solve ≤ 3 × one linear solve "
            "to rtol 1e-8 on the Jacobian at the background",
            f"whole solve (2h grid-sequencing solve included): {_fmt_list(vals)} (max "
            f"{num(max(vals))}); fine Newton only: {_fmt_list(fine)}", max(vals) <= 3)

    # work units (no target)
    if wu:
        add("work units (no target): solve time in residual evaluations",
            "; ".join(f"N {r['unknowns']:,}: residual {num(r['residual_s'] * 1e3)} ms, Jacobian "
                      f"{num(r['jacobian_s'] * 1e3)} ms, solve = {num(r['wall_in_residuals'])} "
                      f"residuals" for r in wu), "info")
        add("share of the solve in residual / Jacobian numpy (no target)",
            "; ".join(f"N {r['unknowns']:,}: {pct(r.get('share_residual_py'))} / "
                      f"{pct(r.get('share_jacobian_py'))}, PETSc in callbacks "
                      f"{pct(r.get('share_petsc_callbacks'))}, KSPSolve {pct(r.get('share_ksp'))}"
                      for r in wu), "info")
    if len(par) >= 2 and all("speedup" in r for r in par):
        r = par[-1]
        add(f"parallel speed-up, {r['ranks']} ranks (no target)",
            f"{num(r['speedup'])} ({r['unknowns']:,} unknowns); Python outside PETSc "
            f"{pct(par[0].get('share_python'))} (1 rank), "
            f"{pct(r.get('share_python'))} ({r['ranks']} ranks)", "info")
    return rows


def report(out: Path) -> list[dict]:
    rows = targets(out)
    write_csv(out / "targets.csv", rows)
    table = markdown_table(rows, [("target", "target", str), ("measured", "measured", str),
                                  ("verdict", "verdict", str), ("note", "note", str)])
    write_text(out / "targets.md", "### Targets\n\n" + table)
    parts = ["## Accuracy and cost (generated by `fcm-bench report`)", "", "### Targets", "", table]
    for s in STUDIES:
        p = out / f"{s}.md"
        if p.exists():
            parts += ["", p.read_text().strip(), "", f"![{s}]({s}.png)"]
    write_text(out / "report.md", "\n".join(parts))
    return rows
