"""CSV and Markdown files of the studies (plain Python; written by rank 0 only)."""
from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

Column = tuple[str, str, Callable[[Any], str] | str]   # key, header, format


def columns_of(rows: Sequence[dict]) -> list[str]:
    """Keys of all rows, in order of first appearance."""
    seen: dict[str, None] = {}
    for r in rows:
        for k in r:
            seen.setdefault(k, None)
    return list(seen)


def write_csv(path: Path, rows: Sequence[dict]) -> None:
    cols = columns_of(rows)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: _csv_value(r.get(k, "")) for k in cols})


def _csv_value(v: Any) -> Any:
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    if isinstance(v, (list, tuple)):
        return " ".join(map(str, v))
    return v


def read_csv(path: Path) -> list[dict]:
    """Rows of a CSV written by `write_csv`, numbers converted back (empty -> nan)."""
    if not Path(path).exists():
        return []
    with open(path, newline="") as f:
        return [{k: _parse(v) for k, v in r.items()} for r in csv.DictReader(f)]


def _parse(v: str) -> Any:
    if v == "":
        return float("nan")
    if v in ("True", "False"):
        return v == "True"
    try:
        return int(v)
    except ValueError:
        pass
    try:
        return float(v)
    except ValueError:
        return v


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
