"""The domain rule: how wide, how deep and how fine a box a response needs for a given accuracy.

The numbers are those of ``fcm-bench domain`` (:mod:`.studies.domain`), packaged as
``data/domain_rule.csv`` (the boxes) and ``data/domain_errors.csv`` (every run's errors);
``docs/domain-rule.md`` says which commit and machine measured them.
They hold for a normal load of force 1 (nonlinear model, isotropic background, traction
surface, open sides).  Rows of kind ``plane``: the box for the response on a horizontal plane at
depth z inside the layer; kind ``layer``: the width for the response at the base of a layer of
depth z.  Lengths in λ; a tolerance is a relative max error of σ_zz − σ_zz,bg.

Deeper than the study measured, the box is scaled with depth from the deepest measured plane
(width/z and depth/z kept): the response widens no faster than z (width ∝ z^0.8-1), so the
scaled box is at least as large, relative to the response, as the measured one.  The spacing is
not scaled.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..files.csv_rows import read_csv

RULE_FILE = Path(__file__).with_name("data") / "domain_rule.csv"
ERRORS_FILE = Path(__file__).with_name("data") / "domain_errors.csv"


class RuleNotMeasured(ValueError):
    """The packaged rule has no row for that tolerance (or the study did not reach it)."""


@dataclass(frozen=True)
class Box:
    """A domain (width, depth) and lattice spacing, λ; ``error`` is the measured errors added
    (width + depth + spacing) at the measured plane it comes from, ``plane``."""
    width: float
    depth: float
    spacing: float
    error: float
    plane: float


def rows(path: Path = RULE_FILE) -> list[dict]:
    """The rule's rows (numbers as numbers, an empty cell nan, ``reached`` a bool)."""
    return read_csv(path)


def _measured(kind: str, tolerance: float, path: Path) -> list[dict]:
    found = [r for r in rows(path) if r["kind"] == kind and r["reached"]
             and abs(r["tolerance"] - tolerance) <= 1e-12 * tolerance]
    if not found:
        raise RuleNotMeasured(f"the domain rule has no {kind} box for tolerance {tolerance:g} "
                              f"(measured: {sorted({r['tolerance'] for r in rows(path)})})")
    return sorted(found, key=lambda r: r["plane"])


def _pick(found: list[dict], z: float) -> dict:
    """The measured row for depth ``z``: the shallowest plane at least as deep, else the
    deepest (then scaled)."""
    deeper = [r for r in found if r["plane"] >= z - 1e-9]
    return deeper[0] if deeper else found[-1]


def plane_box(z: float, tolerance: float = 0.01, path: Path = RULE_FILE) -> Box:
    """The box and spacing for the response on the plane at depth ``z`` to ``tolerance``."""
    r = _pick(_measured("plane", tolerance, path), z)
    scale = max(1.0, z / r["plane"])
    return Box(r["width"] * scale, r["depth"] * scale, r["spacing"], r["bound"], r["plane"])


def layer_box(depth: float, tolerance: float = 0.01, path: Path = RULE_FILE) -> Box:
    """The width and spacing for the response at the base of a layer of ``depth``."""
    r = _pick(_measured("layer", tolerance, path), depth)
    return Box(r["width_over_z"] * max(depth, r["plane"]), depth, r["spacing"], r["bound"],
               r["plane"])


def estimate(width: float, depth: float, spacing: float, z: float, *, base: bool = False,
             path: Path = ERRORS_FILE) -> float:
    """The measured errors of a box added (width + depth + spacing, a bound) for the response
    on the plane at depth ``z`` (``base``: at the bottom of a layer of depth ``z``; ``depth`` is
    then ignored).  ``inf`` for a box smaller or a spacing coarser than the study measured.

    Between measured boxes the errors are interpolated log-log; beyond the largest measured box
    short of the reference, that box's error (a bound); finer than the finest spacing whose error
    is measured, that error scaled by h² (the scheme's order).  A plane the study did not
    measure takes the next deeper one's errors, or beyond the deepest the box scaled by
    (deepest plane) / z.
    """
    table = rows(path)
    planes = _planes(table)
    deeper = [p for p in planes if p >= z - 1e-9]
    plane = deeper[0] if deeper else planes[-1]
    scale = min(1.0, plane / z)
    column = f"err_z{plane:g}"

    def series(name: str, key: str) -> list[tuple[float, float]]:
        return sorted((r[key], r[column]) for r in table
                      if r["series"] == name and r["status"] == "ok" and math.isfinite(r[column])
                      and (not base or name != "layer" or r["plane"] == plane))

    h_points = series("spacing", "spacing")[1:]          # the finest is the reference's
    e_h = _interpolate(h_points, spacing, larger_is_better=False)
    if base:
        return _interpolate(series("layer", "width"), width * scale, True) + e_h
    return (_interpolate(series("width", "width"), width * scale, True)
            + _interpolate(series("depth", "depth"), depth * scale, True) + e_h)


def _planes(table: list[dict]) -> list[float]:
    return sorted(float(k[len("err_z"):]) for k in table[0] if k.startswith("err_z"))


def _interpolate(points: list[tuple[float, float]], x: float, larger_is_better: bool) -> float:
    """Log-log interpolation of a measured error series (see `estimate` for the ends)."""
    pts = [(a, e) for a, e in points if e > 0]           # (the reference: 0 by construction)
    if not pts:
        return math.inf
    xs, es = [a for a, _ in pts], [e for _, e in pts]
    if larger_is_better:
        if x < xs[0] - 1e-12:
            return math.inf
        if x >= xs[-1]:
            return es[-1]
    else:
        if x > xs[-1] + 1e-12:
            return math.inf
        if x <= xs[0]:
            return es[0] * (x / xs[0]) ** 2
    return math.exp(float(np.interp(math.log(x), np.log(xs), np.log(es))))
