"""Shape of one response profile (peak, widths, skewness, force) and straight-line fits.

Positions and widths in the profile's coordinate (λ); heights and forces in stress units
(force = ∫ response d(coord), per unit length out of plane).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: The skewness is taken over the contiguous window around the peak where the profile is at least
#: this fraction of the peak height (the tails of Flamant-like profiles make the third moment over
#: an unbounded line diverge).
SKEW_WINDOW_FRACTION = 0.05

_NAN = float("nan")


@dataclass(frozen=True)
class ProfileStats:
    """``peak`` height and its ``position`` (vertex of the parabola through the largest sample and
    the samples ``stride`` places either side); ``fwhm`` width at half maximum between the half-max
    crossings (linear interpolation between samples), ``left`` / ``right`` half-widths from the
    peak position; ``skewness`` third standardised moment of the profile as a distribution over
    ``skew_window``; ``force`` trapezoid integral over the whole profile.  Undefined: NaN."""
    peak: float
    position: float
    fwhm: float
    left: float
    right: float
    skewness: float
    skew_window: tuple[float, float]
    force: float


@dataclass(frozen=True)
class LineFit:
    """Least-squares line ``y = slope·x + intercept`` with coefficient of determination ``r2``
    over ``points`` finite points: no line (NaN) from fewer than two, and no ``r2`` (NaN) from
    fewer than three, where a line passes through every point whatever they are."""
    slope: float
    intercept: float
    r2: float
    points: int


def trapezoid(values: np.ndarray, coord: np.ndarray) -> float:
    """Trapezoid rule ∫ values d(coord)."""
    values, coord = np.asarray(values, dtype=float), np.asarray(coord, dtype=float)
    return float(np.sum(0.5 * (values[1:] + values[:-1]) * np.diff(coord)))


def profile_stats(coord: np.ndarray, values: np.ndarray, stride: int = 1) -> ProfileStats:
    """Peak, widths, skewness and force of a sampled profile (``coord`` increasing).

    For profiles interpolated from a lattice, a ``stride`` spanning one lattice spacing keeps the
    peak parabola off the interpolated in-between samples, which lie below the curve.
    """
    s, f = np.asarray(coord, dtype=float), np.asarray(values, dtype=float)
    force = trapezoid(f, s)
    if f.size < 3 or not np.all(np.isfinite(f)) or np.max(f) <= 0:
        return ProfileStats(_NAN, _NAN, _NAN, _NAN, _NAN, _NAN, (_NAN, _NAN), force)
    m = int(np.argmax(f))
    position, peak = parabola_vertex(s, f, m, stride)
    lo_x, hi_x = _crossings(s, f, m, 0.5 * peak)
    lo, hi = _window(f, m, SKEW_WINDOW_FRACTION * peak)
    return ProfileStats(peak=peak, position=position, fwhm=hi_x - lo_x, left=position - lo_x,
                        right=hi_x - position, skewness=_skewness(s[lo:hi + 1], f[lo:hi + 1]),
                        skew_window=(float(s[lo]), float(s[hi])), force=force)


def fit_line(x: np.ndarray, y: np.ndarray) -> LineFit:
    """Least-squares straight line through the finite points ``(x, y)``."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    keep = np.isfinite(x) & np.isfinite(y)
    x, y = x[keep], y[keep]
    if x.size < 2 or np.ptp(x) == 0:
        return LineFit(_NAN, _NAN, _NAN, int(x.size))
    slope, intercept = np.polyfit(x, y, 1)
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    ss_res = float(np.sum((y - (slope * x + intercept)) ** 2))
    r2 = 1.0 - ss_res / ss_tot if ss_tot > 0 and x.size >= 3 else _NAN
    return LineFit(float(slope), float(intercept), r2, int(x.size))


def parabola_vertex(s: np.ndarray, f: np.ndarray, m: int, stride: int = 1) -> tuple[float, float]:
    """Position and height of the vertex of the parabola through samples ``m − stride``, ``m``,
    ``m + stride``; the sample itself when a neighbour is missing or the parabola is not concave."""
    if m < stride or m + stride >= f.size:
        return float(s[m]), float(f[m])
    three = [m - stride, m, m + stride]
    a, b, c = np.polyfit(s[three] - s[m], f[three], 2)
    if a >= 0:
        return float(s[m]), float(f[m])
    return float(s[m] - b / (2 * a)), float(c - b * b / (4 * a))


def _crossings(s: np.ndarray, f: np.ndarray, m: int, level: float) -> tuple[float, float]:
    """Where the profile first falls below ``level`` on each side of sample ``m`` (NaN if never)."""
    below = f < level
    left = np.flatnonzero(below[:m])
    right = np.flatnonzero(below[m + 1:])
    lo = _cross(s, f, left[-1], left[-1] + 1, level) if left.size else _NAN
    hi = _cross(s, f, m + right[0], m + right[0] + 1, level) if right.size else _NAN
    return lo, hi


def _cross(s: np.ndarray, f: np.ndarray, i: int, k: int, level: float) -> float:
    return float(s[i] + (level - f[i]) * (s[k] - s[i]) / (f[k] - f[i]))


def _window(f: np.ndarray, m: int, floor: float) -> tuple[int, int]:
    below = f < floor
    left = np.flatnonzero(below[:m])
    right = np.flatnonzero(below[m + 1:])
    return (left[-1] + 1 if left.size else 0), (m + right[0] if right.size else f.size - 1)


def _skewness(s: np.ndarray, f: np.ndarray) -> float:
    if s.size < 3:
        return _NAN
    mass = trapezoid(f, s)
    mean = trapezoid(f * s, s) / mass
    variance = trapezoid(f * (s - mean) ** 2, s) / mass
    return trapezoid(f * (s - mean) ** 3, s) / mass / math.sqrt(variance) ** 3
