"""Markdown files of the studies, and their CSV rows (`fcm_petsc.files.csv_rows`); plain Python,
written by rank 0 only."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

Column = tuple[str, str, Callable[[Any], str] | str]   # key, header, format


def num(v: Any, digits: int = 3) -> str:
    """A number with ``digits`` significant digits; '—' for missing."""
    if v is None or v == "" or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, int):
        return f"{v:,}" if abs(v) >= 10000 else str(v)
    if isinstance(v, float):
        if v == 0:
            return "0"
        if 1e-3 <= abs(v) < 1e5:
            return f"{v:.{digits}g}" if abs(v) < 10 ** digits else f"{v:.0f}"
        return f"{v:.{max(digits - 1, 1)}e}"
    return str(v)


def pct(v: Any) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    return f"{100 * v:.3g} %"


def secs(v: Any) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    return f"{v:.3g}" if v < 100 else f"{v:.0f}"


def markdown_table(rows: Iterable[dict], columns: Sequence[Column]) -> str:
    """A GitHub Markdown table of ``rows`` with ``columns`` (key, header, formatter)."""
    rows = list(rows)
    head = "| " + " | ".join(h for _, h, _ in columns) + " |"
    sep = "|" + "|".join("---" for _ in columns) + "|"
    body = []
    for r in rows:
        cells = []
        for key, _, f in columns:
            v = r.get(key, float("nan"))
            if isinstance(f, str):
                cells.append(f.format(v) if v == v else "—")
            else:
                cells.append(f(v))
        body.append("| " + " | ".join(c.replace("|", "/") for c in cells) + " |")
    return "\n".join([head, sep, *body])


def write_text(path: Path, text: str) -> None:
    Path(path).write_text(text.rstrip() + "\n")
