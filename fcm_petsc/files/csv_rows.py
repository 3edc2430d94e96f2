"""Rows of numbers as CSV files: the benchmark's tables and the packaged domain rule.

`write_csv` writes floats with ``repr`` (NaN as an empty cell) and sequences space-separated;
`read_csv` converts cells back to int, float (empty -> NaN) or bool, else leaves the text.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any, Sequence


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


