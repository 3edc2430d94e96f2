"""Peaks of a sampled response profile: how many, where (to sub-sample accuracy), how far apart.

A *peak* is an interior local maximum of the samples (a plateau counts once, at its middle; the
two end samples never count, since a maximum there is not resolved on both sides) whose
*prominence* is at least ``fraction`` times the profile's largest value.  The prominence of a
local maximum is the topographic one: walk from it to each side until the profile rises above
its height (or the profile ends), take the lowest value on each side, and subtract the higher of
those two minima from the peak's height (ties between equal maxima go to the left one).  A shallow dip between two bumps therefore gives the
lower bump a small prominence, and noise gives its wiggles small prominences: neither counts.

Positions are refined by the vertex of the parabola through the local maximum and the samples
``stride`` places either side (the same rule as the peak of :func:`profile_stats`).  Lengths in
the profile's coordinate (λ), heights in stress units.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .output_file import OutputFile
from .planes import SAMPLES_PER_SPACING, Profile, horizontal_response
from .profile_shape import parabola_vertex

#: A local maximum is a peak when its prominence is at least this fraction of the profile's
#: maximum.  Why 1 %: a dip shallower than the profile's own error is not resolved, and on the
#: double-peak map (docs/double-peak.md) halving the spacing from 0.5 changes the response by
#: up to 1.3 % of its maximum (pointwise, z = 5-40); round-off and the linear solve (1e-12) are far
#: below that and interpolation along a row adds no extrema.  The weakest real bump of the map, a
#: faint lobe of the family-A response, stays under 0.4 % and is left out.  The depth where a
#: bell splits depends on the fraction: by −3 to −8 % at 0.001 and +7 to +14 % at 0.05.
PROMINENCE_FRACTION = 0.01


@dataclass(frozen=True)
class Peaks:
    """The peaks of one profile, ordered by position: ``positions`` (parabola vertices, λ),
    ``heights`` (their values), ``prominences``, ``indices`` (the local-maximum samples), and the
    ``fraction`` of the profile's ``maximum`` that a prominence had to reach."""
    positions: np.ndarray
    heights: np.ndarray
    prominences: np.ndarray
    indices: np.ndarray
    maximum: float
    fraction: float

    @property
    def count(self) -> int:
        return int(self.positions.size)

    @property
    def separation(self) -> float:
        """Distance between the two most prominent peaks (λ); NaN with fewer than two."""
        if self.count < 2:
            return float("nan")
        two = np.sort(np.argsort(self.prominences, kind="stable")[-2:])
        return float(self.positions[two[1]] - self.positions[two[0]])

    @property
    def centre(self) -> float:
        """Mean position of the two most prominent peaks, or the only peak's position (λ); NaN
        without peaks.  For a load's response, its offset from the load measures a tilt."""
        if self.count == 0:
            return float("nan")
        two = np.argsort(self.prominences, kind="stable")[-2:]
        return float(np.mean(self.positions[two]))

    def above(self, fraction: float) -> Peaks:
        """The peaks whose prominence is at least ``fraction`` of the maximum (``fraction`` not
        below this one's: a search at fraction 0 gives every other fraction without a new pass)."""
        if not self.fraction <= fraction < 1.0:
            raise ValueError(f"prominence fraction {fraction} outside [{self.fraction}, 1)")
        keep = self.prominences >= fraction * self.maximum
        return Peaks(self.positions[keep], self.heights[keep], self.prominences[keep],
                     self.indices[keep], self.maximum, fraction)


@dataclass(frozen=True)
class PlanePeaks:
    """The peaks of the response ``σ_zz − σ_zz,bg`` on the horizontal plane at ``depth`` (λ)."""
    depth: float
    peaks: Peaks


def local_maxima(values: np.ndarray) -> np.ndarray:
    """Indices of the interior local maxima of ``values`` (a plateau gives its middle index)."""
    f = np.asarray(values, dtype=float)
    if f.size < 3:
        return np.zeros(0, dtype=int)
    starts = np.flatnonzero(np.r_[True, f[1:] != f[:-1]])      # first sample of each run
    ends = np.r_[starts[1:], f.size] - 1                        # last sample of each run
    g = f[starts]
    top = np.flatnonzero((g[1:-1] > g[:-2]) & (g[1:-1] > g[2:])) + 1
    return (starts[top] + ends[top]) // 2


def prominences(values: np.ndarray, maxima: np.ndarray) -> np.ndarray:
    """Topographic prominence of each local maximum ``maxima`` of ``values`` (see the module).

    Of two maxima of exactly equal height the left one counts as the higher, so that a shallow
    dip between two equal bumps (a mirror-symmetric response) gives one of them the depth of the
    dip as its prominence, not both their full height.
    """
    f = np.asarray(values, dtype=float)
    out = np.empty(len(maxima))
    for n, m in enumerate(maxima):                               # one pass per maximum, not per node
        h = f[m]
        other_left, other_right = np.flatnonzero(f[:m] != h), np.flatnonzero(f[m + 1:] != h)
        start = other_left[-1] + 1 if other_left.size else 0     # the plateau through m
        end = m + other_right[0] if other_right.size else f.size - 1
        higher_left = np.flatnonzero(f[:start] >= h)
        higher_right = np.flatnonzero(f[end + 1:] > h)
        lo = higher_left[-1] + 1 if higher_left.size else 0
        hi = end + 1 + higher_right[0] if higher_right.size else f.size
        out[n] = h - max(f[lo:end + 1].min(), f[start:hi].min())
    return out


def find_peaks(coord: np.ndarray, values: np.ndarray, fraction: float = PROMINENCE_FRACTION,
               stride: int = 1) -> Peaks:
    """The peaks of the profile ``values`` sampled at increasing ``coord``.

    ``fraction`` (0 ≤ fraction < 1) of the profile's maximum is the least prominence of a peak.
    ``stride``: the parabola for the position uses the samples ``stride`` places either side; for
    profiles interpolated from a lattice take the samples per lattice spacing, so that it passes
    through nodes only.  A profile whose maximum is not positive, or with non-finite values, has
    no peaks.
    """
    s, f = np.asarray(coord, dtype=float), np.asarray(values, dtype=float)
    if s.shape != f.shape or s.ndim != 1:
        raise ValueError(f"coord and values must be 1-d of one length, not {s.shape}, {f.shape}")
    maximum = float(np.max(f)) if f.size else float("nan")
    if f.size < 3 or not np.all(np.isfinite(f)) or not maximum > 0:
        maxima = np.zeros(0, dtype=int)
    else:
        maxima = local_maxima(f)
    vertices = np.array([parabola_vertex(s, f, int(m), stride) for m in maxima]).reshape(-1, 2)
    every = Peaks(vertices[:, 0], vertices[:, 1], prominences(f, maxima), maxima, maximum, 0.0)
    return every.above(fraction)


def profile_peaks(profile: Profile, fraction: float = PROMINENCE_FRACTION,
                  reach: float | None = None, centre: float | None = None) -> Peaks:
    """The peaks of a :class:`Profile` (sampled every h/2, so the parabola strides one spacing).

    With ``reach``, only the samples with ``|coord − centre| ≤ reach`` are searched (``centre``
    defaults to the middle of the profile), e.g. to keep the side walls' own response out.
    """
    coord, values = profile.coord, profile.response
    if reach is not None:
        middle = 0.5 * (coord[0] + coord[-1]) if centre is None else centre
        inside = np.abs(coord - middle) <= reach
        coord, values = coord[inside], values[inside]
    return find_peaks(coord, values, fraction, SAMPLES_PER_SPACING)


def plane_peaks(out: OutputFile, depths: Sequence[float] | None = None,
                fraction: float = PROMINENCE_FRACTION, reach: float | None = None) -> list[PlanePeaks]:
    """Peaks of ``σ_zz − σ_zz,bg`` on horizontal planes of ``out``: at ``depths`` (λ), by default
    at every lattice row.  Positions are x in the file's frame; ``reach`` limits the search to
    ``|x − load centre| ≤ reach`` (see :func:`profile_peaks`)."""
    levels = out.row_depths if depths is None else np.asarray(depths, dtype=float)
    centre = out.load_centre if reach is not None else None
    return [PlanePeaks(float(z), profile_peaks(horizontal_response(out, float(z)), fraction, reach,
                                               centre))
            for z in levels]
