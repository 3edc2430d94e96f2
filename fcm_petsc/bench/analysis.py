"""Numbers from measurements: sampling at common points, errors, orders, fits (numpy only).

Common points.  The response ``r = σ_zz - σ_zz,bg`` of every lattice is compared at the same
points ``(x, z)``: depths ``z = m · h0 · √3/2`` (rows of the coarsest lattice, spacing ``h0``)
and, on each of those rows, the ``x`` of the coarsest lattice's nodes (integers times ``h0``
on even rows, shifted by ``h0/2`` on odd ones).  On the halving ladder ``h0 / 2^k`` such a
point is a node of every lattice (row ``m 2^k`` is even for ``k ≥ 1`` and its nodes are the
multiples of ``h0 / 2^k``), so :func:`sample` reads node values and interpolates nothing.  For
points that are not nodes (a spacing off the ladder) it uses 4-point Lagrange interpolation,
along the rows at the wanted ``x`` and then across four neighbouring rows at the wanted ``z``:
error ``O(h^4)``, below the schemes' ``O(h^2)`` so an observed order is not spoilt.
"""
from __future__ import annotations

import math
from typing import Iterable, Sequence

import numpy as np

from ..chains.geometry import ROW_FACTOR

_ON_NODE = 1e-9     # a coordinate within this many spacings of a node is that node


def common_points(width: float, h0: float, rows: Sequence[int],
                  periodic: bool) -> list[tuple[float, np.ndarray]]:
    """``[(z, x-array)]``: the coarsest lattice's nodes on its rows ``rows`` (see the module)."""
    out = []
    for m in rows:
        shift = 0.5 * h0 * (m % 2)
        n = int(round(width / h0)) + (0 if periodic else 1)
        x = shift + h0 * np.arange(n)
        if not periodic:
            x = x[x <= width * (1 + 1e-12)]
        out.append((m * h0 * ROW_FACTOR, x))
    return out


def _lagrange_weights(t: float, nodes: np.ndarray) -> np.ndarray:
    """Weights of the Lagrange interpolant through ``nodes`` (in units of the spacing) at ``t``."""
    w = np.ones(nodes.size)
    for a in range(nodes.size):
        for b in range(nodes.size):
            if a != b:
                w[a] *= (t - nodes[b]) / (nodes[a] - nodes[b])
    return w


def _row_values(row: np.ndarray, shift: float, h: float, x: np.ndarray,
                periodic: bool) -> np.ndarray:
    """Values of a lattice row (nodes at ``shift + i h``) at positions ``x``."""
    n = row.size
    s = (np.asarray(x, dtype=float) - shift) / h
    out = np.empty(s.shape)
    for q, t in enumerate(s):
        i = int(round(t))
        if abs(t - i) < _ON_NODE and (periodic or 0 <= i < n):
            out[q] = row[i % n]
            continue
        i0 = int(math.floor(t)) - 1
        if not periodic:
            i0 = min(max(i0, 0), n - 4)
        idx = np.arange(i0, i0 + 4)
        out[q] = _lagrange_weights(t, idx.astype(float)) @ row[idx % n]
    return out


def sample(field: np.ndarray, h: float, points: Iterable[tuple[float, np.ndarray]],
           periodic: bool) -> list[np.ndarray]:
    """``field`` (nz, nx) of a lattice with spacing ``h`` at ``[(z, x-array)]`` points."""
    nz = field.shape[0]
    out = []
    for z, x in points:
        t = z / (h * ROW_FACTOR)
        j = int(round(t))
        if abs(t - j) < _ON_NODE and 0 <= j < nz:
            rows, weights = [j], np.ones(1)
        else:
            j0 = min(max(int(math.floor(t)) - 1, 0), nz - 4)
            rows = list(range(j0, j0 + 4))
            weights = _lagrange_weights(t, np.asarray(rows, dtype=float))
        vals = [_row_values(field[r], 0.5 * h * (r % 2), h, x, periodic) for r in rows]
        out.append(np.tensordot(weights, np.asarray(vals), axes=1))
    return out


def _masked(arrays: Sequence[np.ndarray], masks: Sequence[np.ndarray] | None) -> list[np.ndarray]:
    if masks is None:
        return [np.asarray(a) for a in arrays]
    return [np.asarray(a)[m] for a, m in zip(arrays, masks)]


def relative_error(values: Sequence[np.ndarray], reference: Sequence[np.ndarray],
                   masks: Sequence[np.ndarray] | None = None) -> dict:
    """Per-depth ``max|v - ref| / max|ref|`` (over the points ``masks`` select) and their
    maximum (key ``"max"``)."""
    values, reference = _masked(values, masks), _masked(reference, masks)
    per = [float(np.max(np.abs(v - r)) / max(np.max(np.abs(r)), 1e-300))
           for v, r in zip(values, reference)]
    return {"per_depth": per, "max": max(per) if per else float("nan")}


def richardson(coarse: Sequence[np.ndarray], fine: Sequence[np.ndarray],
               order: float = 2.0) -> list[np.ndarray]:
    """Richardson extrapolation from spacings ``2h`` (coarse) and ``h`` (fine)."""
    f = 2.0 ** order - 1.0
    return [b + (b - a) / f for a, b in zip(coarse, fine)]


def difference(a: Sequence[np.ndarray], b: Sequence[np.ndarray],
               masks: Sequence[np.ndarray] | None = None) -> float:
    """``max`` over depths of ``max|a - b| / max|b|`` (relative change between two levels)."""
    return relative_error(a, b, masks)["max"]


def observed_orders(spacings: Sequence[float], errors: Sequence[float]) -> list[float]:
    """``log(e_i / e_{i+1}) / log(h_i / h_{i+1})`` for consecutive levels (nan if undefined)."""
    out = []
    for (h1, e1), (h2, e2) in zip(zip(spacings, errors), zip(spacings[1:], errors[1:])):
        ok = e1 > 0 and e2 > 0 and np.isfinite(e1) and np.isfinite(e2)
        out.append(math.log(e1 / e2) / math.log(h1 / h2) if ok else float("nan"))
    return out


def three_level_orders(spacings: Sequence[float], samples: Sequence[Sequence[np.ndarray]],
                       masks: Sequence[np.ndarray] | None = None) -> list[float]:
    """Reference-free observed orders ``log2(|r_h - r_h/2| / |r_h/2 - r_h/4|)``."""
    diffs = [difference(a, b, masks) for a, b in zip(samples, samples[1:])]
    return observed_orders(spacings[1:], diffs)


def central_masks(points: Sequence[tuple[float, np.ndarray]], width: float,
                  fraction: float = 0.5) -> list[np.ndarray]:
    """Select the points in the central ``fraction`` of the width (away from open sides)."""
    lo, hi = 0.5 * width * (1 - fraction), 0.5 * width * (1 + fraction)
    return [(x >= lo - 1e-12) & (x <= hi + 1e-12) for _, x in points]


def fit_exponent(n: Sequence[float], t: Sequence[float]) -> float:
    """Least-squares ``p`` of ``t ∝ n^p`` (nan with fewer than two positive points)."""
    pts = [(a, b) for a, b in zip(n, t) if a > 0 and b > 0 and np.isfinite(b)]
    if len(pts) < 2:
        return float("nan")
    x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(x, y, 1)[0])


def time_to_tolerance(times: Sequence[float], errors: Sequence[float], tol: float) -> tuple[float, str]:
    """Time at which a work-precision curve reaches ``tol``, log-log interpolated.

    Returns ``(t, note)``: ``note`` is ``""`` (interpolated), ``"coarsest"`` (the cheapest run is
    already below ``tol``: ``t`` is its time, an upper bound) or ``"not reached"`` (``t`` nan).
    Points are taken in order of increasing time.
    """
    pts = sorted((t, e) for t, e in zip(times, errors) if np.isfinite(t) and np.isfinite(e))
    if not pts:
        return float("nan"), "not reached"
    if pts[0][1] <= tol:
        return pts[0][0], "coarsest"
    for (t1, e1), (t2, e2) in zip(pts, pts[1:]):
        if e2 <= tol < e1:
            if e2 <= 0 or t1 <= 0:
                return t2, ""
            a = (math.log(tol) - math.log(e1)) / (math.log(e2) - math.log(e1))
            return math.exp(math.log(t1) + a * (math.log(t2) - math.log(t1))), ""
    return float("nan"), "not reached"


def summary(values: Sequence[float]) -> tuple[float, float, float]:
    """``(median, min, max)`` of finite values (nans when none)."""
    v = [x for x in values if x is not None and np.isfinite(x)]
    if not v:
        return float("nan"), float("nan"), float("nan")
    return float(np.median(v)), float(min(v)), float(max(v))


def growth(values: Sequence[float]) -> list[float]:
    """Ratios ``v_{i+1} / v_i`` of consecutive values."""
    return [b / a if a else float("nan") for a, b in zip(values, values[1:])]
