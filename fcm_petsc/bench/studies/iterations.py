"""Study ``iterations``: linear iterations per Newton step of the default solver against
spacing and depth (the solver targets)."""
from __future__ import annotations

import math

from .. import analysis, figures
from ..cases import ITERATION_MODES, scene_dict, unknowns
from ..measure import describe_run
from ..tables import markdown_table, num, secs
from .context import Bench, predicted_skip, skipped_row, without

NOTE = """\
Normal-load scene, open sides, default multigrid. Modes: `ew` = the default Newton (l2 line \
search, Eisenstat-Walker); `linear-1e-8` = the linearised scene (the Jacobian at the \
background, Newton's first operator), one FGMRES solve to a true relative residual of 1e-8; \
`newton-1e-8` = Newton with `-snes_ksp_ew false -ksp_rtol 1e-8`; `-v` = the same with \
`-fcm_mg_galerkin_cycles 1` (V-cycles instead of the default W-cycle below the rediscretised \
levels). The default solver solves on coarser lattices first (grid sequencing: \
`-fcm_grid_sequence`, `-fcm_grid_sequence_nodes`): 'fine' columns count the fine-lattice Newton, \
'all levels' the coarser solves too (`SolveStats.levels`). 'per step' = fine linear iterations / fine Newton steps; \
'growth' = the per-step mean over that of the previous (coarser or shallower) row of the mode; \
'whole solve / linear solve' = linear iterations of the default nonlinear solve (all levels) \
over those of the one linear solve ('fine level' counts the fine Newton only).

**Spacing series** (fixed domain)

{spacing}

**Depth series** (width = 2 × depth)

{depth}"""


def run(b: Bench) -> list[dict]:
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
            row = without(row, "py_", "n_", "ev_")
            rows.append(row)
            prev.append(row)
            b.echo(f"  {name:7s} h={h:<7g} depth={d:<7.4g} {mode:12s} {describe_run(row)}")
    add_iteration_growth(rows)
    b.save("iterations", rows, markdown(b, rows), lambda p: figures.iterations(p, rows))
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


def markdown(b: Bench, rows: list[dict]) -> str:
    cols = [("spacing", "h", num), ("depth", "depth", num), ("width", "width", num),
            ("unknowns", "N", num), ("mode", "mode", str), ("newton_its", "Newton (fine)", num),
            ("linear_its", "linear its (fine)", num), ("lin_per_step_mean", "per step (mean)", num),
            ("lin_per_step_max", "max", num), ("lin_per_step", "per step", str),
            ("growth", "growth", num), ("newton_its_all", "Newton (all levels)", num),
            ("linear_its_all", "linear its (all levels)", num),
            ("inexact_ratio", "whole solve / linear solve", num),
            ("inexact_ratio_fine", "fine level / linear solve", num),
            ("wall_s", "wall (s)", secs), ("status", "status", str)]
    return b.header("Linear iterations of the default solver") + NOTE.format(
        spacing=markdown_table([r for r in rows if r.get("series") == "spacing"], cols),
        depth=markdown_table([r for r in rows if r.get("series") == "depth"], cols))
