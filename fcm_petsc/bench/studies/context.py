"""What every study shares: the :class:`Bench` context, skipping runs predicted to exceed the
limits, repeats and their timing summary."""
from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from petsc4py import PETSc

from ...files.csv_rows import write_csv
from ...files.provenance import available_memory_bytes
from .. import analysis
from ..cases import SOLVERS, Plan
from ..measure import Printer, Run, run_case
from ..tables import write_text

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
        return run_case(scene, solver, SOLVERS[solver], comm=comm or self.comm,
                        time_limit=self.time_limit, keep=keep, echo=self.echo.newton,
                        labels=labels)

    def header(self, title: str) -> str:
        """A table's title, after a comment saying when and how it was measured."""
        load = os.getloadavg()
        return (f"<!-- fcm-bench {self.plan.name}, {self.comm.getSize()} rank(s), "
                f"{time.strftime('%Y-%m-%d %H:%M')}, load average at write "
                f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f} -->\n### {title}\n\n")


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
    if avail is not None and m_pred > MEMORY_SHARE * avail:
        return (f"skipped: predicted {m_pred / 2**30:.1f} GiB > {MEMORY_SHARE:.0%} of the "
                f"{avail / 2**30:.1f} GiB available")
    return ""


def skipped_row(labels: dict, n: int, reason: str, ranks: int) -> dict:
    return {**labels, "unknowns": n, "ranks": ranks, "status": "skipped", "reason": reason}


def without(row: dict, *prefixes: str) -> dict:
    """``row`` without the columns whose names start with one of ``prefixes``."""
    return {k: v for k, v in row.items() if not k.startswith(prefixes)}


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
