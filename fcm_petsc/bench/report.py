"""The targets (:mod:`.targets`) evaluated on the studies' CSV files (no PETSc).

``targets.csv`` / ``targets.md``: one row per target: what was asked, what was measured, met or
not; ``report.md``: the targets followed by every study's table.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from ..files.csv_rows import read_csv, write_csv
from . import analysis
from .studies import STUDIES
from .tables import markdown_table, num, pct, write_text
from .targets import TARGETS, Target

#: Slack of the ≤ / ≥ comparisons: thresholds are decimal, measured ratios binary floats.
RELATIVE_SLACK = 1e-12


@dataclass
class Measured:
    """What a reduction found: the value compared (None: nothing to compare), the text, and
    the words it adds to the description and the note."""
    value: float | list[float] | None
    text: str
    fields: dict | None = None
    note: str = ""
    incomplete: bool = False        # some of the rows it needs failed: the target is missed


def _fmt_list(values, f=num) -> str:
    return ", ".join(f(v) for v in values) if values else "—"


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


# -- the reductions (Target.measure) -------------------------------------------------------------
def _values(t: Target, rows: list[dict]) -> Measured | None:
    o = [r[t.column] for r in rows if _finite(r.get(t.column))]
    return Measured(None, _fmt_list(o)) if o else None


def _growth(t: Target, rows: list[dict]) -> Measured:
    key = t.along.lstrip("-")
    g = [r.get(t.column) for r in rows[1:]]
    gf = [x for x in g if _finite(x)]
    complete = bool(gf) and len(gf) == len(g)
    text = (f"{key} {_fmt_list([r.get(key) for r in rows])}: its "
            f"{_fmt_list([r.get('lin_per_step_mean') for r in rows])}; growth {_fmt_list(g)}")
    return Measured(max(gf) if complete else None, text,
                    note="" if complete else "some sizes failed or were skipped",
                    incomplete=bool(g) and not complete)


def _exponent(t: Target, rows: list[dict]) -> Measured | None:
    """Time exponent from the median and from the fastest runs (contention only slows)."""
    if not rows:
        return None
    ns = [r["unknowns"] for r in rows]
    ts = [r.get(t.column) for r in rows]
    p = analysis.fit_exponent(ns, ts)
    p_min = analysis.fit_exponent(ns, [r.get("wall_min_s") for r in rows])
    slopes = analysis.observed_orders(ns, ts)          # local slopes log t / log N
    return Measured(p if math.isfinite(p) else None,
                    f"p = {num(p)} (median wall times {_fmt_list(ts, num)} s), {num(p_min)} from "
                    f"the fastest runs; N = {_fmt_list(ns)}; local slopes {_fmt_list(slopes)}")


def _at(t: Target, rows: list[dict]) -> Measured | None:
    rows = [r for r in rows if _finite(r.get(t.column))]
    if not rows:
        return None
    r = rows[0]
    note = "" if t.ranks is None or r.get("ranks") == t.ranks else \
        f"measured on a rank count other than {t.ranks}"
    return Measured(r[t.column], f"{num(r[t.column])}× whole solve, "
                    f"{num(r.get(t.column + '_per_step'))}× per Newton step "
                    f"({r['unknowns']:,} unknowns)", {"ranks": r.get("ranks")}, note)


def _increasing(t: Target, rows: list[dict]) -> Measured | None:
    rows = [r for r in rows if _finite(r.get(t.column))]
    if not rows:
        return None
    ratios = [r[t.column] for r in rows]
    return Measured(ratios, f"N = {_fmt_list([r['unknowns'] for r in rows])}: MUMPS / default = "
                            f"{_fmt_list(ratios)}")


def _maximum(t: Target, rows: list[dict]) -> Measured | None:
    rows = [r for r in rows if _finite(r.get(t.column))]
    if not rows:
        return None
    vals = [r[t.column] for r in rows]
    return Measured(max(vals), f"whole solve (grid-sequencing solves included): "
                               f"{_fmt_list(vals)} (max {num(max(vals))}); fine Newton only: "
                               f"{_fmt_list([r.get(t.column + '_fine') for r in rows])}")


def _work_units(t: Target, rows: list[dict]) -> Measured | None:
    return Measured(None, "; ".join(
        f"N {r['unknowns']:,}: residual {num(r['residual_s'] * 1e3)} ms, Jacobian "
        f"{num(r['jacobian_s'] * 1e3)} ms, solve = {num(r[t.column])} residuals"
        for r in rows)) if rows else None


def _shares(t: Target, rows: list[dict]) -> Measured | None:
    return Measured(None, "; ".join(
        f"N {r['unknowns']:,}: {pct(r.get(t.column))} / {pct(r.get('share_jacobian_py'))}, PETSc "
        f"in callbacks {pct(r.get('share_petsc_callbacks'))}, KSPSolve {pct(r.get('share_ksp'))}"
        for r in rows)) if rows else None


def _speed_up(t: Target, rows: list[dict]) -> Measured | None:
    if len(rows) < 2 or not all(t.column in r for r in rows):
        return None
    first, r = rows[0], rows[-1]
    return Measured(None, f"{num(r[t.column])} ({r['unknowns']:,} unknowns); Python outside "
                          f"PETSc {pct(first.get('share_python'))} (1 rank), "
                          f"{pct(r.get('share_python'))} ({r['ranks']} ranks)",
                    {"ranks": r["ranks"]})


MEASURES: dict[str, Callable[[Target, list[dict]], Measured | None]] = {
    "values": _values, "growth": _growth, "exponent": _exponent, "at": _at,
    "increasing": _increasing, "maximum": _maximum, "work units": _work_units,
    "shares": _shares, "speed-up": _speed_up}


# -- evaluation ----------------------------------------------------------------------------------
def _matches(row: dict, where: dict) -> bool:
    for k, v in where.items():
        got = row.get(k)
        if isinstance(v, float) and _finite(got):
            if not math.isclose(got, v, rel_tol=1e-12):
                return False
        elif got != v:
            return False
    return True


def _ordered(rows: list[dict], along: str | None) -> list[dict]:
    if along is None:
        return rows
    key = along.lstrip("-")
    return sorted(rows, key=lambda r: r[key], reverse=along.startswith("-"))


def verdict(t: Target, m: Measured) -> str:
    if t.comparison is None:
        return "(no target)"
    if m.incomplete:
        return "missed"
    if m.value is None:
        return "not measured"
    slack = RELATIVE_SLACK * abs(t.threshold or 0.0)
    ok = {"<=": lambda v: v <= t.threshold + slack,
          ">=": lambda v: v >= t.threshold - slack,
          "increasing": lambda v: all(b > a for a, b in zip(v, v[1:]))}[t.comparison](m.value)
    return "met" if ok else "missed"


def evaluate(t: Target, rows: list[dict], context: dict | None = None) -> dict | None:
    """The report's row of target ``t`` from its study's ``rows``, or None when the study has
    nothing for it.  ``context``: more fields of the description."""
    m = MEASURES[t.measure](t, _ordered([r for r in rows if _matches(r, t.where)], t.along))
    if m is None:
        return None
    fields = dict(context or {}, **t.where, **(m.fields or {}))
    if t.threshold is not None:
        fields.update(threshold=f"{t.threshold:g}", excess=f"{100 * (t.threshold - 1):g} %")
    return {"id": t.id, "target": t.description.format(**fields), "measured": m.text,
            "verdict": verdict(t, m), "note": "; ".join(n for n in (t.note, m.note) if n)}


def targets(out: Path) -> list[dict]:
    """Every target of :data:`~.targets.TARGETS` the studies in ``out`` measured."""
    data = {s: read_csv(out / f"{s}.csv") for s in {t.study for t in TARGETS}}
    depth_h = {r.get("spacing") for r in data["iterations"] if r.get("series") == "depth"}
    context = {"depth_h": f"h = {num(depth_h.pop())}, " if len(depth_h) == 1 else ""}
    rows = [evaluate(t, data[t.study], context) for t in TARGETS]
    return [r for r in rows if r is not None]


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
