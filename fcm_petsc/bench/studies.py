"""The studies.  Each is collective over the bench's communicator, prints its progress, and
writes ``<study>.csv`` (every number), ``<study>.md`` (the table) and ``<study>.png`` on rank 0.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from petsc4py import PETSc

from .. import exact, model
from ..assembly import Discretisation
from ..geometry import ROW_FACTOR
from ..lattice import Lattice
from ..problem import Problem
from ..scene import scene_from_dict
from . import analysis, figures
from .cases import ITERATION_MODES, SOLVER_LABELS, SOLVERS, Plan, scene_dict, unknowns
from .measure import (Printer, Run, available_memory_bytes, describe_run, gather_field,
                      response_field, run_case)
from .tables import markdown_table, num, pct, secs, write_csv, write_text

TOLERANCES = (1e-2, 1e-3, 1e-4)
#: Share of the available memory a run may be predicted to need before it is skipped.
MEMORY_SHARE = 0.7


@dataclass
class Bench:
    """What every study needs: the plan, the output folder, the communicator, the printer."""
    plan: Plan
    out: Path
    comm: PETSc.Comm
    echo: Printer
    schemes: tuple[str, ...]
    solvers: tuple[str, ...]
    repeats: int
    time_limit: float
    repeat_below: float
    argv: list[str] = field(default_factory=list)
    petsc_argv: list[str] = field(default_factory=list)
    figures: bool = True
    max_unknowns: int | None = None
    cache: dict = field(default_factory=dict)

    @property
    def rank0(self) -> bool:
        return self.comm.getRank() == 0

    def path(self, name: str) -> Path:
        return self.out / name

    def save(self, study: str, rows: list[dict], markdown: str, figure=None) -> None:
        """Write the study's CSV, Markdown and figure (rank 0)."""
        if not self.rank0:
            return
        write_csv(self.path(f"{study}.csv"), rows)
        write_text(self.path(f"{study}.md"), markdown)
        if figure is not None and self.figures:
            try:
                figure(self.path(f"{study}.png"))
            except Exception as e:          # a figure must not lose the numbers
                self.echo(f"{study}: figure not written: {type(e).__name__}: {e}")
        self.echo(f"{study}: wrote {self.path(study + '.csv')}, .md, .png")

    def run(self, scene: dict, solver: str, *, keep: bool = False, comm=None,
            labels: dict | None = None) -> Run:
        run = run_case(scene, solver, SOLVERS[solver], comm=comm or self.comm,
                       time_limit=self.time_limit, keep=keep, echo=self.echo.newton,
                       labels=labels)
        return run


def _header(b: Bench, title: str) -> str:
    load = os.getloadavg()
    return (f"<!-- fcm-bench {b.plan.name}, {b.comm.getSize()} rank(s), "
            f"{time.strftime('%Y-%m-%d %H:%M')}, load average at write "
            f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f} -->\n### {title}\n")


# ---------------------------------------------------------------------------------------------
# skipping runs predicted to exceed the limits
# ---------------------------------------------------------------------------------------------
def predicted_skip(b: Bench, previous: list[dict], n_new: int, after_failure: bool = False) -> str:
    """Why a run of ``n_new`` unknowns should be skipped, from earlier sizes of the same curve
    (and, with ``after_failure``, because a smaller size of it failed)."""
    if b.max_unknowns is not None and n_new > b.max_unknowns:
        return f"skipped: above --max-unknowns {b.max_unknowns:,}"
    ok = sorted((r for r in previous if r.get("status") == "ok"), key=lambda r: r["unknowns"])
    failed = [r for r in previous if r.get("status") not in ("ok", "skipped")]
    if failed and after_failure:
        r = failed[-1]
        return f"skipped: {r['status']} at {r['unknowns']:,} unknowns ({r.get('reason', '')})"
    if not ok:
        return ""
    last = ok[-1]
    ratio = n_new / last["unknowns"]
    if len(ok) >= 2:
        p_t = analysis.fit_exponent([r["unknowns"] for r in ok[-2:]],
                                    [r["wall_s"] for r in ok[-2:]])
        p_m = analysis.fit_exponent([r["unknowns"] for r in ok[-2:]],
                                    [max(r["peak_rss_mb"] - r["base_rss_mb"], 1.0) for r in ok[-2:]])
    else:
        p_t, p_m = 1.5, 1.3
    p_t = max(p_t if np.isfinite(p_t) else 1.5, 1.0)
    p_m = max(p_m if np.isfinite(p_m) else 1.3, 1.0)
    t_pred = last["wall_s"] * ratio ** p_t
    if t_pred > b.time_limit:
        return (f"skipped: predicted {t_pred:.0f} s (t ∝ N^{p_t:.2f} from smaller sizes) "
                f"> limit {b.time_limit:.0f} s")
    m_pred = (last["peak_rss_mb"] - last["base_rss_mb"]) * ratio ** p_m * 2 ** 20
    avail = available_memory_bytes()
    if np.isfinite(avail) and m_pred > MEMORY_SHARE * avail:
        return (f"skipped: predicted {m_pred / 2**30:.1f} GiB > {MEMORY_SHARE:.0%} of the "
                f"{avail / 2**30:.1f} GiB available")
    return ""


def skipped_row(labels: dict, n: int, reason: str, ranks: int) -> dict:
    return {**labels, "unknowns": n, "ranks": ranks, "status": "skipped", "reason": reason}


def repeat_runs(b: Bench, first: Run, scene: dict, solver: str, labels: dict,
                repeats: int) -> list[dict]:
    """The first run's row plus repeats (while a run stays under ``repeat_below`` seconds)."""
    rows = [dict(first.row, repeat=0)]
    while (len(rows) < repeats and first.ok and first.row["wall_s"] < b.repeat_below):
        r = b.run(scene, solver, labels=labels)
        rows.append(dict(r.row, repeat=len(rows)))
        if not r.ok:
            break
    return rows


def timing_summary(rows: list[dict]) -> dict:
    ok = [r for r in rows if r.get("status") == "ok"] or rows
    med, lo, hi = analysis.summary([r.get("wall_s", math.nan) for r in ok])
    smed = analysis.summary([r.get("solve_s", math.nan) for r in ok])[0]
    stmed = analysis.summary([r.get("setup_s", math.nan) for r in ok])[0]
    return {"wall_median_s": med, "wall_min_s": lo, "wall_max_s": hi, "n_runs": len(ok),
            "solve_median_s": smed, "setup_median_s": stmed,
            "peak_rss_mb": analysis.summary([r.get("peak_rss_mb", math.nan) for r in ok])[0],
            "base_rss_mb": analysis.summary([r.get("base_rss_mb", math.nan) for r in ok])[0],
            "delta_rss_mb": analysis.summary([r.get("peak_rss_mb", math.nan)
                                              - r.get("base_rss_mb", math.nan) for r in ok])[0],
            "load_max": max((r.get("load_end", math.nan) for r in rows), default=math.nan)}


# ---------------------------------------------------------------------------------------------
# the ladder of spacings (accuracy and work-precision)
# ---------------------------------------------------------------------------------------------
@dataclass
class Point:
    """One (scene, scheme, solver, spacing) of the ladder: its runs and what the first gave."""
    kind: str
    scheme: str
    solver: str
    spacing: float
    runs: list[dict]
    samples: list[np.ndarray] | None = None      # response at the common points (rank 0)
    err_nodal: float = math.nan                  # periodic only, relative max over all nodes

    @property
    def ok(self) -> bool:
        return any(r.get("status") == "ok" for r in self.runs)


def _points(b: Bench, kind: str) -> list[tuple[float, np.ndarray]]:
    return analysis.common_points(b.plan.width, b.plan.h0, b.plan.response_rows,
                                  kind == "periodic")


def _central(b: Bench) -> list[np.ndarray]:
    """The normal scene's compared points: the central half of the width (see accuracy.md)."""
    return analysis.central_masks(_points(b, "normal"), b.plan.width, 0.5)


def _exact_response(b: Bench) -> list[np.ndarray]:
    """σ_zz of the exact periodic solution at the common points (every rank)."""
    key = ("exact",)
    if key not in b.cache:
        loads = [scene_dict("periodic", b.plan, b.plan.h0)["loads"][0]]
        ld = [(l["x"], l["force"], l["angle"], l["width"]) for l in loads]
        out = []
        nzz = model.DIRECTIONS[:, 1] ** 2
        for z, x in _points(b, "periodic"):
            p = exact.periodic_response(x, np.full_like(x, z), width=b.plan.width,
                                        depth=b.plan.depth, background=np.ones(6),
                                        merge_weight=1.0, merging=True, surface="traction",
                                        loads=ld)
            out.append(p @ nzz)
        b.cache[key] = out
    return b.cache[key]


def _nodal_error(run: Run) -> float:
    """Relative max error of all six densities at every node against the exact solution."""
    lat, sol = run.lattice, run.solution
    problem = sol.discretisation.problem
    x, z = lat.owned_coordinates()
    depth = (lat.nz - 1) * lat.h * ROW_FACTOR            # the lattice's actual depth
    p_exact = exact.periodic_response(
        x, z, width=lat.nx * lat.h, depth=depth, background=np.asarray(problem.background),
        merge_weight=problem.merge_weight, merging=problem.merging, surface=problem.surface,
        loads=problem.loads)
    U = lat.owned_array(sol.U)
    err = float(np.max(np.abs(U - p_exact))) if U.size else 0.0
    ref = float(np.max(np.abs(p_exact))) if U.size else 0.0
    comm = lat.da.getComm()
    from .measure import allmax
    return allmax(comm, err) / max(allmax(comm, ref), 1e-300)


def ladder_point(b: Bench, kind: str, scheme: str, solver: str, h: float, repeats: int,
                 previous: list[dict], study: str) -> Point:
    """Run (or top up the repeats of) one ladder point."""
    key = (kind, scheme, solver, h)
    labels = {"study": study, "scene": kind}
    scene = scene_dict(kind, b.plan, h, scheme)
    pt = b.cache.get(key)
    if pt is None:
        n = unknowns(kind, b.plan, h)
        why = predicted_skip(b, previous, n)
        if why:
            b.echo(f"  {kind:8s} {scheme:12s} {solver:12s} h={h:<8g} {why}")
            pt = Point(kind, scheme, solver, h, [skipped_row({**labels, "scheme": scheme,
                                                               "solver": solver, "spacing": h},
                                                              n, why, b.comm.getSize())])
            b.cache[key] = pt
            return pt
        run = b.run(scene, solver, keep=True, labels=labels)
        pt = Point(kind, scheme, solver, h, [dict(run.row, repeat=0)])
        if run.ok:
            field_full = gather_field(run.lattice, response_field(run.solution))
            if b.rank0:
                pt.samples = analysis.sample(field_full, h, _points(b, kind), kind == "periodic")
            if kind == "periodic":
                pt.err_nodal = _nodal_error(run)
        run.release()
        b.cache[key] = pt
        b.echo(f"  {kind:8s} {scheme:12s} {solver:12s} h={h:<8g} {describe_run(run.row)}")
    first_ok = pt.runs[0].get("status") == "ok"
    while (first_ok and len(pt.runs) < repeats
           and analysis.summary([r["wall_s"] for r in pt.runs])[0] < b.repeat_below):
        r = b.run(scene, solver, labels=labels)
        pt.runs.append(dict(r.row, repeat=len(pt.runs)))
        b.echo(f"  {kind:8s} {scheme:12s} {solver:12s} h={h:<8g} repeat {len(pt.runs) - 1}: "
               f"{describe_run(r.row)}")
        if not r.ok:
            break
    return pt


def run_ladder(b: Bench, curves: list[tuple[str, str]], repeats: int, study: str) -> dict:
    """Every point of every curve, both scenes; returns ``{key: Point}``."""
    points = {}
    for kind in ("periodic", "normal"):
        for scheme, solver in curves:
            spacings = list(b.plan.ladder)
            if scheme == "second-order" and solver == "mg":
                spacings += list(b.plan.finest)
            previous: list[dict] = []
            for h in spacings:
                pt = ladder_point(b, kind, scheme, solver, h, repeats, previous, study)
                points[(kind, scheme, solver, h)] = pt
                previous += pt.runs[:1]
    return points


def ladder_rows(b: Bench, points: dict) -> list[dict]:
    """One row per point with its errors and orders (rank 0 computes, then broadcasts)."""
    rows = None
    if b.rank0:
        rows = _ladder_rows(b, points)
    return b.comm.tompi4py().bcast(rows, root=0)


def reference_levels(b: Bench, points: dict) -> tuple[float, float] | None:
    """The two finest converged second-order multigrid spacings of the normal scene."""
    hs = sorted((h for (k, s, v, h), p in points.items()
                 if k == "normal" and s == "second-order" and v == "mg" and p.ok
                 and p.samples is not None), reverse=True)
    return (hs[-2], hs[-1]) if len(hs) >= 2 else None


def _ladder_rows(b: Bench, points: dict) -> list[dict]:
    exact_resp = _exact_response(b)
    ref_levels = reference_levels(b, points)
    reference = None
    if ref_levels:
        coarse, fine = (points[("normal", "second-order", "mg", h)].samples for h in ref_levels)
        reference = analysis.richardson(coarse, fine, order=2.0)
        b.cache["reference"] = (ref_levels, reference)
    rows = []
    curves = sorted({(k, s, v) for (k, s, v, _) in points})
    for kind, scheme, solver in curves:
        pts = sorted((p for (k, s, v, _), p in points.items() if (k, s, v) == (kind, scheme, solver)),
                     key=lambda p: -p.spacing)
        ref = exact_resp if kind == "periodic" else reference
        masks = None if kind == "periodic" else _central(b)
        curve_rows = []
        for p in pts:
            first = p.runs[0]
            row = {"scene": kind, "scheme": scheme, "solver": solver, "spacing": p.spacing,
                   "unknowns": first.get("unknowns"), "status": first.get("status"),
                   "reason": first.get("reason", ""), "newton_its": first.get("newton_its"),
                   "lin_per_step_mean": first.get("lin_per_step_mean"),
                   **timing_summary(p.runs)}
            if p.samples is not None and ref is not None:
                e = analysis.relative_error(p.samples, ref, masks)
                row["err_resp"] = e["max"]
                for m, v in zip(b.plan.response_rows, e["per_depth"]):
                    row[f"err_z{m}"] = v
                if kind == "normal":
                    row["err_resp_full"] = analysis.relative_error(p.samples, ref)["max"]
            if kind == "periodic":
                row["err_nodal"] = p.err_nodal
            row["is_reference"] = bool(kind == "normal" and ref_levels
                                       and scheme == "second-order" and solver == "mg"
                                       and p.spacing == ref_levels[1])
            curve_rows.append(row)
        hs = [r["spacing"] for r in curve_rows]
        for key in ("err_nodal", "err_resp"):
            orders = analysis.observed_orders(hs, [r.get(key, math.nan) for r in curve_rows])
            for r, o in zip(curve_rows[1:], orders):
                r[f"order_{key[4:]}"] = o
        samples = [p.samples for p in pts]
        if all(s is not None for s in samples) and len(samples) >= 3:
            for r, o in zip(curve_rows[2:], analysis.three_level_orders(hs, samples, masks)):
                r["order_3level"] = o
            if kind == "normal":
                for r, o in zip(curve_rows[2:], analysis.three_level_orders(hs, samples)):
                    r["order_3level_full"] = o
        for r in curve_rows:
            if r["is_reference"]:
                # |r_h - ref| = |r_h - r_2h| / 3 and |r_2h - ref| = 4 |r_h - r_2h| / 3 by
                # construction: that "order" is 2 whatever the scheme does
                r["order_resp"] = math.nan
        rows += curve_rows
    return rows


def _save_samples(b: Bench, points: dict, name: str) -> None:
    if not b.rank0:
        return
    arrays = {}
    for (kind, scheme, solver, h), p in points.items():
        if p.samples is not None:
            for (z, x), v in zip(_points(b, kind), p.samples):
                arrays[f"{kind}/{scheme}/{solver}/h={h:g}/z={z:.6f}"] = v
    for (z, x), v in zip(_points(b, "periodic"), _exact_response(b)):
        arrays[f"periodic/exact/z={z:.6f}"] = v
        arrays[f"periodic/x/z={z:.6f}"] = x
    if "reference" in b.cache:
        levels, ref = b.cache["reference"]
        for (z, x), v in zip(_points(b, "normal"), ref):
            arrays[f"normal/richardson/z={z:.6f}"] = v
            arrays[f"normal/x/z={z:.6f}"] = x
    np.savez_compressed(b.path(name), **arrays)


# ---------------------------------------------------------------------------------------------
# 1. accuracy
# ---------------------------------------------------------------------------------------------
def accuracy(b: Bench) -> list[dict]:
    b.echo(f"accuracy: spacings {', '.join(map(str, b.plan.ladder))} "
           f"(+{', '.join(map(str, b.plan.finest)) or 'none'} second-order), schemes "
           f"{', '.join(b.schemes)}, default solver")
    points = run_ladder(b, [(s, "mg") for s in b.schemes], 1, "accuracy")
    rows = ladder_rows(b, points)
    _save_samples(b, points, "accuracy_samples.npz")
    b.save("accuracy", rows, accuracy_markdown(b, rows),
           lambda p: figures.accuracy(p, rows, b.schemes))
    return rows


def accuracy_markdown(b: Bench, rows: list[dict]) -> str:
    plan = b.plan
    depths = ", ".join(f"{z:.3g}" for z in plan.response_depths)
    ref = b.cache.get("reference")
    ref_text = (f"Richardson extrapolation (order 2) of the second-order scheme at h = "
                f"{ref[0][0]:g} and {ref[0][1]:g}" if ref else "no reference (too few levels)")
    per = [(f"err_z{m}", f"z={z:.3g}", pct) for m, z in zip(plan.response_rows, plan.response_depths)]
    a = [r for r in rows if r["scene"] == "periodic"]
    n = [r for r in rows if r["scene"] == "normal"]
    cols_a = [("scheme", "scheme", str), ("spacing", "h", num), ("unknowns", "N", num),
              ("err_nodal", "nodal max error", pct), ("order_nodal", "order", num),
              ("err_resp", "σzz error at fixed depths", pct), ("order_resp", "order", num),
              ("wall_median_s", "wall (s)", secs), ("status", "status", str)]
    cols_b = [("scheme", "scheme", str), ("spacing", "h", num), ("unknowns", "N", num),
              ("err_resp", "σzz error, central half", pct), ("order_resp", "order", num),
              ("order_3level", "3-level order", num), *per,
              ("err_resp_full", "error, full width", pct),
              ("order_3level_full", "3-level order, full width", num),
              ("newton_its", "Newton (fine)", num), ("wall_median_s", "wall (s)", secs),
              ("status", "status", str)]
    return "\n".join([
        _header(b, "Accuracy ladder"),
        f"Domain {plan.width:g} × {plan.depth:.4g} λ (depth = {plan.depth_rows} rows of the "
        f"h = {plan.h0:g} lattice, so every lattice of the ladder ends at the same depth), one "
        "normal Gaussian load (F = 1, standard deviation 1 λ) at the centre, traction surface, "
        "isotropic background, default solver. Errors are relative max norms: "
        "max|error| / max|reference|.",
        "",
        "**(a) x-periodic slab, linearised**, against the exact Fourier-sum solution "
        "(`fcm_petsc.exact.periodic_response` at the lattice's actual depth). Nodal error: all six "
        f"densities at every node. σzz error: the response σzz − bg at depths {depths}, "
        "per depth relative to that depth's maximum, then the maximum over depths.",
        "",
        markdown_table(a, cols_a),
        "",
        f"**(b) nonlinear scene, open sides**: the response σzz − bg at depths {depths} "
        f"against the {ref_text}. The compared points are rows of every lattice of the ladder "
        "and, on each row, the nodes of the coarsest lattice, which are nodes of every finer "
        "one: no interpolation enters (see `fcm_petsc/bench/analysis.py`). Errors and orders "
        f"are taken over the central half of the width ({plan.width / 4:g} ≤ x ≤ "
        f"{3 * plan.width / 4:g}): next to the open sides the response converges at first "
        "order only ('full width' columns), so a second-order Richardson reference is not "
        "valid there. Per-depth columns: central half. The reference level's own error is "
        "|r_h − r_2h|/3 by construction (an estimate, not a measurement; its order is left "
        "blank). '3-level order' = log2(|r_4h − r_2h| / |r_2h − r_h|) needs no reference.",
        "",
        markdown_table(n, cols_b),
    ])


# ---------------------------------------------------------------------------------------------
# 2. work-precision
# ---------------------------------------------------------------------------------------------
def workprecision(b: Bench) -> list[dict]:
    curves = [(s, "mg") for s in b.schemes]
    for extra in ("mumps",):
        if extra in b.solvers:
            curves.append(("second-order", extra))
    b.echo(f"workprecision: curves {curves}, {b.repeats} runs per point while a run takes "
           f"< {b.repeat_below:g} s")
    points = run_ladder(b, curves, b.repeats, "workprecision")
    rows = ladder_rows(b, points)
    _save_samples(b, points, "workprecision_samples.npz")
    tol_rows = tolerance_rows(rows)
    runs = [dict(r, scene=k) for (k, *_), p in points.items() for r in p.runs]
    if b.rank0:
        write_csv(b.path("workprecision_runs.csv"), runs)
        write_csv(b.path("workprecision_tolerance.csv"), tol_rows)
    b.save("workprecision", rows, workprecision_markdown(b, rows, tol_rows),
           lambda p: figures.workprecision(p, rows))
    return rows


def tolerance_rows(rows: list[dict]) -> list[dict]:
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


def workprecision_markdown(b: Bench, rows: list[dict], tol_rows: list[dict]) -> str:
    cols = [("scene", "scene", str), ("scheme", "scheme", str), ("solver", "solver", str),
            ("spacing", "h", num), ("unknowns", "N", num), ("err_resp", "σzz error", pct),
            ("wall_median_s", "wall median (s)", secs), ("wall_min_s", "min", secs),
            ("wall_max_s", "max", secs), ("n_runs", "runs", num),
            ("peak_rss_mb", "peak RSS (MB)", num), ("delta_rss_mb", "Δ RSS (MB)", num),
            ("load_max", "load", num), ("status", "status", str)]
    tcols = [("scene", "scene", str), ("scheme", "scheme", str), ("solver", "solver", str)]
    tol_table = "\n".join(
        ["| scene | scheme | solver | " + " | ".join(f"{100 * t:g} %" for t in TOLERANCES) + " |",
         "|---|---|---|" + "---|" * len(TOLERANCES)]
        + [f"| {r['scene']} | {r['scheme']} | {r['solver']} | "
           + " | ".join(_tol_cell(r, t) for t in TOLERANCES) + " |" for r in tol_rows])
    return "\n".join([
        _header(b, "Work-precision"),
        "Error of the response σzz − bg (as in the accuracy table: (a) against the exact "
        "solution, (b) against the Richardson reference) against the wall time of the whole "
        f"solve (lattice, set-up and SNES; median of up to {b.repeats} runs, a run repeated "
        f"only while it takes under {b.repeat_below:g} s, min and max beside it) and the "
        "peak resident memory (high-water mark of each process during the run, summed over "
        f"the {b.comm.getSize()} rank(s), interpreter and libraries included; 'Δ RSS' = that "
        "minus the resident size just before the run, what the figure plots, so that the "
        "order of the runs in one process does not matter). 'load' is the "
        "highest 1-minute load average seen at the end of a run (this job's ranks included).",
        "",
        "Time to reach a relative error of the response (log-log interpolation between "
        "ladder points):",
        "",
        tol_table,
        "",
        markdown_table(rows, cols),
    ])


# ---------------------------------------------------------------------------------------------
# 3. solvers
# ---------------------------------------------------------------------------------------------
def solvers(b: Bench) -> list[dict]:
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
                row = {k: v for k, v in first.row.items() if not k.startswith(("py_", "n_"))}
                row.update(timing_summary(runs))
                row["per_newton_step_s"] = (row["solve_median_s"] / row["newton_its"]
                                            if row.get("newton_its") else math.nan)
                rows.append(row)
                previous.append(first.row)
    fits = solver_fits(rows)
    for r in rows:
        r["fit_p"] = fits.get((r["scene"], r["solver"]), math.nan)
    add_direct_ratios(rows)
    b.save("solvers", rows, solvers_markdown(b, rows, fits),
           lambda p: figures.solvers(p, rows, fits))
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


def solvers_markdown(b: Bench, rows: list[dict], fits: dict) -> str:
    cols = [("solver", "solver", str), ("spacing", "h", num), ("unknowns", "N", num),
            ("newton_its", "Newton its (fine)", num), ("newton_its_all", "(all levels)", num),
            ("lin_per_step_mean", "linear its / step", num),
            ("setup_median_s", "set-up (s)", secs), ("solve_median_s", "fine solve (s)", secs),
            ("per_newton_step_s", "per fine Newton step (s)", secs),
            ("wall_median_s", "wall (s)", secs), ("n_runs", "runs", num),
            ("peak_rss_mb", "peak RSS (MB)", num), ("delta_rss_mb", "Δ RSS (MB)", num),
            ("fit_p", "p (t ∝ N^p)", num),
            ("status", "status", str), ("reason", "failure / note", str)]
    parts = [_header(b, "Solvers"),
             f"Both scenes at spacings {', '.join(map(str, b.plan.solver_spacings))} "
             f"({b.comm.getSize()} rank(s)). Solver options (added to the defaults: FGMRES, "
             "Newton with l2 line search and Eisenstat-Walker; `ksp_max_it` 200, one failed "
             "linear solve ends the Newton iteration; the nonlinear scene is first solved on "
             "the 2h lattice, grid sequencing, whose steps are in '(all levels)'). 'set-up' and "
             "'fine solve' are the solver's own split of the fine-lattice solve; 'wall' is the "
             "whole `solve()` including grid sequencing:", ""]
    for name in b.solvers:
        opts = " ".join(f"-{k} {v}" for k, v in SOLVERS[name].items()) or "(defaults: -pc_type mg)"
        parts.append(f"- `{name}`: {SOLVER_LABELS[name]}: `{opts}`")
    parts += ["", f"A run is capped at {b.time_limit:g} s of wall clock (checked at every "
              "Newton step); after a failure larger sizes of that solver are skipped, and so "
              "is a size predicted (from the two sizes below it) to exceed the time limit or "
              f"{MEMORY_SHARE:.0%} of the available memory. p is the least-squares exponent of "
              "the median wall time over the converged sizes."]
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


# ---------------------------------------------------------------------------------------------
# 4. work units
# ---------------------------------------------------------------------------------------------
def _median_time(f, min_reps: int = 5, min_seconds: float = 0.5, comm=None) -> float:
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
    from .measure import allmax
    return allmax(comm, float(np.median(times)))


def workunits(b: Bench) -> list[dict]:
    b.echo(f"workunits: normal scene, second-order, spacings "
           f"{', '.join(map(str, b.plan.solver_spacings))}")
    rows = []
    for h in b.plan.solver_spacings:
        if b.max_unknowns is not None and unknowns("normal", b.plan, h) > b.max_unknowns:
            continue
        d = scene_dict("normal", b.plan, h)
        sc = scene_from_dict(d, "<bench workunits>")
        nz, nx = sc.domain.shape
        lattice = Lattice(nz, nx, h, sc.domain.periodic, b.comm)
        problem = Problem.from_scene(sc)
        disc = Discretisation(lattice, problem, "second-order")
        X = lattice.da.createGlobalVec()
        F = X.duplicate()
        X_local = lattice.da.createLocalVec()
        rng = np.random.default_rng(1)
        lattice.owned_array(X, readonly=False)[...] = (
            problem.background + 0.05 * rng.random(lattice.block.shape + (6,)))
        A = disc.create_matrix()

        def residual():
            F.setArray(disc.residual(lattice.to_local(X, X_local)).ravel())

        def jacobian():
            disc.assemble_jacobian(lattice.to_local(X, X_local), A)

        t_res = _median_time(residual, comm=b.comm)
        t_jac = _median_time(jacobian, min_reps=3, comm=b.comm)
        for obj in (A, X, F, X_local):
            obj.destroy()
        lattice.destroy()
        run = b.run(d, "mg", labels={"study": "workunits", "scene": "normal"})
        r = run.row
        row = {"scene": "normal", "spacing": h, "unknowns": 6 * nz * nx, "ranks": b.comm.getSize(),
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
    b.save("workunits", rows, workunits_markdown(b, rows), lambda p: figures.workunits(p, rows))
    return rows


def breakdown(r: dict) -> dict:
    """Where a run's wall time went, from the callback timers and PETSc's events.

    ``t_outside``: wall time outside every ``SNESSolve`` (the solver builds lattices,
    discretisations, the multigrid hierarchy and, with grid sequencing, interpolates the
    coarse solution: Python and numpy with PETSc object creation).  Inside ``SNESSolve``
    (all solves of the run: grid sequencing solves on the 2h lattice first) the disjoint
    parts measured so with PETSc 3.18 (the preconditioner set-up is logged outside
    ``KSPSolve``): function evaluations (the residual callback, line search included),
    Jacobian evaluations (the Jacobian callback, with the multigrid's coarse operators),
    ``PCSetUp`` (factorisations, smoother set-up), ``KSPSolve`` (Krylov iterations) and the
    rest (SNES vector work).  Of the callbacks the numpy parts are timed directly.  Times
    are means over the ranks; shares are of the wall time.
    """
    def g(k):
        v = r.get(k)
        return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan

    def total(*keys):
        return sum(v for v in map(g, keys) if np.isfinite(v))

    wall, snes = g("wall_s"), g("ev_SNESSolve_s")
    res_py = total("py_residual_fine_s", "py_residual_coarse_s")
    jac_py = total("py_jacobian_values_fine_s", "py_jacobian_values_coarse_s")
    fev, jev = g("ev_SNESFunctionEval_s"), g("ev_SNESJacobianEval_s")
    ksp, pcsetup = g("ev_KSPSolve_s"), g("ev_PCSetUp_s")
    other = snes - fev - jev - ksp - pcsetup
    if other < -0.05 * snes:           # PCSetUp nested in KSPSolve (another PETSc version)
        pcsetup, other = 0.0, snes - fev - jev - ksp
    out = {"t_outside": wall - snes, "t_residual_py": res_py, "t_jacobian_py": jac_py,
           "t_petsc_callbacks": (fev - res_py) + (jev - jac_py), "t_pcsetup": pcsetup,
           "t_ksp": ksp, "t_other": other, "t_mg_update": g("py_mg_update_s"),
           "t_snes": snes}
    out["t_python"] = out["t_outside"] + res_py + jac_py
    for k in ("outside", "residual_py", "jacobian_py", "petsc_callbacks", "pcsetup", "ksp",
              "other", "mg_update", "python"):
        out[f"share_{k}"] = out[f"t_{k}"] / wall if wall else math.nan
    return out


def workunits_markdown(b: Bench, rows: list[dict]) -> str:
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
    return "\n".join([
        _header(b, "Work units"),
        f"Normal-load scene, second-order scheme, default solver, {b.comm.getSize()} rank(s). "
        "'residual' is one evaluation as the solver's callback does it (ghost update, numpy "
        "residual, copy into the PETSc vector) and 'Jacobian' one assembly (ghost update, numpy "
        "entries, MatSetValues, assembly), each the median of repeated calls at a perturbed "
        "background state. 'solve / residual' is the wall time of the whole `solve()` (grid "
        "sequencing on the 2h lattice included) in residual evaluations. Shares are of that "
        "wall time: outside every SNESSolve (lattices, discretisations, hierarchy, "
        "interpolation of the coarse solution), numpy time inside the callbacks (timed by "
        "wrappers; all levels), PETSc work inside the callbacks (ghost scatters, "
        "MatSetValues/assembly, Galerkin products, state restriction), the preconditioner "
        "set-up (`PCSetUp`: ILU and coarse LU factorisations), the Krylov iterations "
        "(`KSPSolve`) and the rest (line search vector work).",
        "",
        markdown_table(rows, cols),
    ])


# ---------------------------------------------------------------------------------------------
# 5. parallel
# ---------------------------------------------------------------------------------------------
def _idle_wait(comm) -> None:
    """Wait for the other ranks without spinning a core (Ibarrier polled with sleeps)."""
    req = comm.tompi4py().Ibarrier()
    while not req.Test():
        time.sleep(0.05)


def parallel(b: Bench) -> list[dict]:
    size = b.comm.getSize()
    if size == 1:
        return _parallel_relaunch(b)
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
        stage_n.push()
        r = b.run(scene, "mg", labels=labels)
        stage_n.pop()
        runs[size].append(r.row)
        b.echo(f"  {size} ranks, run {rep}: {describe_run(r.row)}")
        if b.rank0:
            stage_1.push()
            r1 = b.run(scene, "mg", comm=PETSc.COMM_SELF, labels=labels)
            stage_1.pop()
            runs[1].append(r1.row)
            b.echo(f"  1 rank,  run {rep}: {describe_run(r1.row)}")
        _idle_wait(b.comm)
        if max(r.row["wall_s"], runs[1][-1]["wall_s"] if b.rank0 else 0) > b.repeat_below:
            break
    log_path = b.path("parallel_log_view.txt")
    viewer = PETSc.Viewer().createASCII(str(log_path), comm=b.comm)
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
        rows[0]["log_view"] = rows[1]["log_view"] = log_path.name
    rows = b.comm.tompi4py().bcast(rows, root=0)
    b.save("parallel", rows, parallel_markdown(b, rows), lambda p: figures.parallel(p, rows))
    return rows


def _parallel_relaunch(b: Bench) -> list[dict]:
    """On one rank: run this study again under ``mpirun -n 2`` (it needs two ranks)."""
    mpirun = shutil.which("mpirun") or shutil.which("mpiexec")
    if mpirun is None:
        b.echo("parallel: needs 2 ranks and no mpirun was found; skipped")
        rows = [{"scene": "normal", "ranks": 1, "status": "skipped",
                 "reason": "needs at least 2 ranks (run under mpirun -n 2)"}]
        b.save("parallel", rows, "### Parallel\n\nskipped: needs at least 2 ranks")
        return rows
    cmd = [mpirun, "-n", "2", sys.executable, "-m", "fcm_petsc.bench", "parallel",
           *_child_flags(b), *b.petsc_argv]
    env = dict(os.environ)
    for k, v in (("OMPI_ALLOW_RUN_AS_ROOT", "1"), ("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1"),
                 ("OMPI_MCA_rmaps_base_oversubscribe", "1"), ("OMP_NUM_THREADS", "1")):
        env.setdefault(k, v)
    b.echo("parallel: this process has 1 rank; running the study under: " + " ".join(cmd))
    sys.stdout.flush()
    rc = subprocess.run(cmd, env=env).returncode
    from .tables import read_csv
    rows = read_csv(b.path("parallel.csv"))
    if rc != 0 or not rows:
        b.echo(f"parallel: the 2-rank run failed (exit status {rc})")
        rows = [{"scene": "normal", "ranks": 2, "status": "failed",
                 "reason": f"mpirun -n 2 exited with status {rc}"}]
        b.save("parallel", rows, f"### Parallel\n\nfailed: mpirun -n 2 exited with status {rc}")
    return rows


def _child_flags(b: Bench) -> list[str]:
    """This invocation's own flags, for the relaunched study."""
    flags, skip = [], False
    for a in b.argv:
        if skip:
            flags.append(a)
            skip = False
        elif a.startswith("--"):
            flags.append(a)
            skip = "=" not in a and a in ("--out", "--repeats", "--time-limit", "--repeat-below",
                                          "--schemes", "--solvers", "--max-unknowns")
    return flags


def parallel_markdown(b: Bench, rows: list[dict]) -> str:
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
    return "\n".join([
        _header(b, "Parallel"),
        "The largest solver-study case of the normal-load scene with the default solver on 1 rank "
        "(rank 0 alone, the other rank idle in a sleeping barrier) and on all ranks of the job, "
        "alternating. Times are of the median run (means over the ranks), split as in the "
        "work-units table. 'Python outside PETSc' = time outside every SNESSolve (index arrays, "
        "DMDA and hierarchy construction, grid-sequencing interpolation: mostly numpy) + numpy "
        "time in the residual and Jacobian callbacks, over the wall time. PETSc's log (`-log_view` "
        "format, one stage per rank count, the callbacks as events `FCMBench_*`) is in "
        f"`{rows[0].get('log_view', 'parallel_log_view.txt')}`.",
        "",
        markdown_table(rows, cols),
    ])


# ---------------------------------------------------------------------------------------------
# 6. iterations (the solver targets)
# ---------------------------------------------------------------------------------------------
def iterations(b: Bench) -> list[dict]:
    plan = b.plan
    modes = [(name, lin, opts) for name, (lin, opts) in ITERATION_MODES.items()]
    series = [("spacing", h, plan.width, plan.depth) for h in plan.ladder]
    series += [("depth", plan.depth_spacing, 2 * d, d) for d in plan.depths]
    b.echo(f"iterations: spacings {plan.ladder} at {plan.width:g} × {plan.depth:.4g}; depths "
           f"{plan.depths} at h={plan.depth_spacing:g}; modes {[m[0] for m in modes]}")
    rows = []
    previous: dict[tuple, list[dict]] = {}
    for name, h, w, d in series:
        for mode, linearize, opts in modes:
            scene = scene_dict("normal", plan, h, width=w, depth=d, linearize=linearize,
                               solver=opts)
            labels = {"study": "iterations", "series": name, "mode": mode, "scene": "normal"}
            n = unknowns("normal", plan, h, w, d)
            prev = previous.setdefault((name, mode), [])
            why = predicted_skip(b, prev, n)
            if why:
                row = skipped_row({**labels, "spacing": h, "width": w, "depth": d}, n, why,
                                  b.comm.getSize())
            else:
                row = b.run(scene, "mg", labels=labels).row
            row = {k: v for k, v in row.items() if not k.startswith(("py_", "n_", "ev_"))}
            rows.append(row)
            prev.append(row)
            b.echo(f"  {name:7s} h={h:<7g} depth={d:<7.4g} {mode:12s} {describe_run(row)}")
    add_iteration_growth(rows)
    b.save("iterations", rows, iterations_markdown(b, rows), lambda p: figures.iterations(p, rows))
    return rows


def add_iteration_growth(rows: list[dict]) -> None:
    """Growth of per-step counts along each series, and the inexact-Newton ratio."""
    for name, key in (("spacing", "spacing"), ("depth", "depth")):
        for mode in ITERATION_MODES:
            c = [r for r in rows if r.get("series") == name and r.get("mode") == mode]
            c.sort(key=lambda r: -r[key] if name == "spacing" else r[key])
            vals = [r.get("lin_per_step_mean", math.nan) if r.get("status") == "ok" else math.nan
                    for r in c]
            for r, g in zip(c[1:], analysis.growth(vals)):
                r["growth"] = g
    for r in rows:
        if r.get("mode") not in ("ew", "ew-v") or r.get("status") != "ok":
            continue
        linear_mode = r["mode"].replace("ew", "linear-1e-8")
        lin = [x for x in rows if x.get("mode") == linear_mode and x.get("series") == r["series"]
               and x.get("spacing") == r["spacing"] and x.get("depth") == r["depth"]
               and x.get("status") == "ok"]
        if lin and lin[0].get("linear_its"):
            # the whole nonlinear solve: every Newton step of every level (grid sequencing)
            r["inexact_ratio"] = r["linear_its_all"] / lin[0]["linear_its"]
            r["inexact_ratio_fine"] = r["linear_its"] / lin[0]["linear_its"]
        fixed = [x for x in rows if r["mode"] == "ew" and x.get("mode") == "newton-1e-8"
                 and x.get("series") == r["series"]
                 and x.get("spacing") == r["spacing"] and x.get("depth") == r["depth"]
                 and x.get("status") == "ok"]
        if fixed and fixed[0].get("linear_its"):
            r["ew_over_fixed"] = r["linear_its"] / fixed[0]["linear_its"]


def iterations_markdown(b: Bench, rows: list[dict]) -> str:
    cols = [("spacing", "h", num), ("depth", "depth", num), ("width", "width", num),
            ("unknowns", "N", num), ("mode", "mode", str), ("newton_its", "Newton (fine)", num),
            ("linear_its", "linear its (fine)", num), ("lin_per_step_mean", "per step (mean)", num),
            ("lin_per_step_max", "max", num), ("lin_per_step", "per step", str),
            ("growth", "growth", num), ("newton_its_all", "Newton (all levels)", num),
            ("linear_its_all", "linear its (all levels)", num),
            ("inexact_ratio", "whole solve / linear solve", num),
            ("inexact_ratio_fine", "fine level / linear solve", num),
            ("wall_s", "wall (s)", secs), ("status", "status", str)]
    return "\n".join([
        _header(b, "Linear iterations of the default solver"),
        "Normal-load scene, open sides, default multigrid. Modes: `ew` = the default Newton "
        "(l2 line search, Eisenstat-Walker); `linear-1e-8` = the linearised scene (Jacobian at "
        "the background, the first Newton step's operator), one FGMRES solve to a true relative "
        "residual of 1e-8 (`-ksp_rtol 1e-8`); `newton-1e-8` = Newton with `-snes_ksp_ew false "
        "-ksp_rtol 1e-8`; `-v` = the same with `-fcm_mg_galerkin_cycles 1` (V-cycles instead "
        "of the default W-cycle below the rediscretised levels). The default solver first solves on the 2h lattice (grid "
        "sequencing, `-fcm_grid_sequence 1`) and starts the fine Newton from its "
        "interpolation: 'fine' columns are the fine-lattice Newton (the solver's statistics), "
        "'all levels' also count the 2h solve (from the solver's progress lines). 'per "
        "step' = fine linear iterations / fine Newton steps; 'growth' = per-step mean over "
        "that of the previous (coarser / shallower) row of the same mode. 'whole solve / "
        "linear solve' = linear iterations of the whole default nonlinear solve (all levels) "
        "over those of the one linear solve; 'fine level / linear solve' counts the fine "
        "Newton only.",
        "",
        "**Spacing series** (fixed domain)",
        "",
        markdown_table([r for r in rows if r.get("series") == "spacing"], cols),
        "",
        "**Depth series** (width = 2 × depth)",
        "",
        markdown_table([r for r in rows if r.get("series") == "depth"], cols),
    ])
