"""Response functions: the normal stress on a plane minus the background's, sampled along the plane.

Two kinds of plane (lines in the (x, z) section; lengths in λ, z = depth, down):

* horizontal, at depth z: ``σ_zz − σ_zz,bg`` along x;
* normal to a load's force ``f = (cos α, sin α)`` at distance d from the load point ``(x0, 0)``:
  ``f·σ·f − f·σ_bg·f`` along the plane, at points ``(x0, 0) + d f + s t`` with
  ``t = (sin α, −cos α)`` (``s`` grows towards +x; for α = 90 the plane is horizontal, ``s = x − x0``).

Samples are spaced h/2 (h the lattice spacing).  Each profile carries the Flamant (elastic) value of
the file's loads at the same points, for comparison.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fcm_petsc.chains.geometry import ROW_FACTOR, lattice_interpolate

from .elastic import elastic_normal_stress
from .output_file import Load, OutputFile

_TOL = 1e-9
#: Profiles are sampled every h/2: two samples per lattice spacing.
SAMPLES_PER_SPACING = 2


@dataclass(frozen=True)
class Profile:
    """A response sampled along one plane.

    ``level`` is the depth z (horizontal plane) or the distance d (plane normal to a force), λ;
    ``coord`` the position along the plane (x, or s), λ; ``x``, ``z`` the sample points;
    ``normal`` the plane's unit normal (n_x, n_z); ``response`` the model's normal stress minus the
    background's; ``elastic`` Flamant's normal stress at the same points.
    """
    level: float
    coord: np.ndarray
    x: np.ndarray
    z: np.ndarray
    normal: tuple[float, float]
    response: np.ndarray
    elastic: np.ndarray


def normal_stress_response(out: OutputFile, normal: tuple[float, float]) -> np.ndarray:
    """``n·σ·n − n·σ_bg·n`` at every node, shape (nz, nx)."""
    nx, nz = normal
    bg = out.background_stress
    s = out.stress
    return (nx * nx * (s["xx"] - bg["xx"]) + 2.0 * nx * nz * (s["xz"] - bg["xz"])
            + nz * nz * (s["zz"] - bg["zz"]))


def horizontal_response(out: OutputFile, depth: float) -> Profile:
    """``σ_zz − σ_zz,bg`` along x at ``depth`` (λ).

    Interpolation: each of the two rows bracketing the depth is interpolated linearly in x from its
    own nodes onto a common grid of spacing h/2, then the two are combined linearly in depth.  The
    grid covers the x range both rows share (open sides and walls, inactive nodes left out) or one
    full period, both ends included (periodic sides).  ValueError for a depth outside the
    lattice.
    """
    r = depth / out.row_spacing
    if not -_TOL <= r <= out.nz - 1 + _TOL:
        raise ValueError(f"{out.path}: depth {depth} outside the lattice [0, {out.bottom:.6g}]")
    j = min(max(int(math.floor(r)), 0), out.nz - 2)
    t = min(max(r - j, 0.0), 1.0)
    response = normal_stress_response(out, (0.0, 1.0))
    step = out.spacing / SAMPLES_PER_SPACING
    if out.periodic:
        coord = np.arange(SAMPLES_PER_SPACING * out.nx + 1) * step
        rows = [np.interp(coord, out.x[k], response[k], period=out.period) for k in (j, j + 1)]
    else:   # (a walled box's inactive node past the right wall is NaN: left out)
        active = [np.isfinite(response[k]) for k in (j, j + 1)]
        lo = max(out.x[k][a][0] for k, a in zip((j, j + 1), active))
        hi = min(out.x[k][a][-1] for k, a in zip((j, j + 1), active))
        coord = np.arange(math.ceil(lo / step - _TOL), math.floor(hi / step + _TOL) + 1) * step
        rows = [np.interp(coord, out.x[k][a], response[k][a]) for k, a in zip((j, j + 1), active)]
    z = np.full_like(coord, depth)
    return Profile(level=float(depth), coord=coord, x=coord, z=z, normal=(0.0, 1.0),
                   response=(1.0 - t) * rows[0] + t * rows[1],
                   elastic=elastic_normal_stress(coord, z, (0.0, 1.0), out.loads))


def force_plane_response(out: OutputFile, distance: float, load: Load | None = None) -> Profile:
    """Normal stress on the plane normal to ``load``'s force at ``distance`` from its point (λ).

    ``load`` defaults to the scene's only load.  Values come from :func:`lattice_interpolate`; the
    profile is the contiguous part of the plane inside the lattice around the force line, and with
    periodic sides at most one period in x, centred there.  ValueError when the plane's centre
    ``(x0, 0) + d f`` lies outside the lattice.
    """
    load = out.single_load() if load is None else load
    fx, fz = load.direction
    tx, tz = fz, -fx
    step = out.spacing / SAMPLES_PER_SPACING
    reach = math.ceil((out.period + out.bottom) / step) + 1
    s = np.arange(-reach, reach + 1) * step
    x = load.x + distance * fx + s * tx
    z = distance * fz + s * tz
    field = normal_stress_response(out, (fx, fz))
    values = (grid_interpolate(field, x, z, out.spacing, out.periodic) if out.grid == "cartesian"
              else lattice_interpolate(field, x, z, out.spacing, out.periodic))
    if out.periodic:
        values[np.abs(s * tx) > out.period / 2 + _TOL] = np.nan
    centre = reach
    if not np.isfinite(values[centre]):
        raise ValueError(f"{out.path}: the plane at distance {distance} from the load at "
                         f"x = {load.x} has its centre outside the lattice")
    outside = ~np.isfinite(values)
    left = np.flatnonzero(outside[:centre])
    right = np.flatnonzero(outside[centre:])
    keep = slice(left[-1] + 1 if left.size else 0, centre + right[0] if right.size else s.size)
    return Profile(level=float(distance), coord=s[keep], x=x[keep], z=z[keep], normal=(fx, fz),
                   response=values[keep],
                   elastic=elastic_normal_stress(x[keep], z[keep], (fx, fz), out.loads))


def grid_interpolate(field: np.ndarray, x: np.ndarray, z: np.ndarray, spacing: float,
                     periodic: bool) -> np.ndarray:
    """Bilinear interpolation of a field on a Cartesian grid (nodes at ``(i h, j h)``) at the
    points ``x``, ``z``; NaN outside the grid (x wrapped with period ``nx h`` when periodic)."""
    nz, nx = field.shape
    c, r = np.asarray(x, dtype=float) / spacing, np.asarray(z, dtype=float) / spacing
    inside = (r >= -_TOL) & (r <= nz - 1 + _TOL)
    if periodic:
        c = np.mod(c, nx)
    else:
        inside &= (c >= -_TOL) & (c <= nx - 1 + _TOL)
    j = np.clip(np.floor(r).astype(int), 0, nz - 2)
    i = np.clip(np.floor(c).astype(int), 0, nx - 1 if periodic else nx - 2)
    t, a = np.clip(r - j, 0.0, 1.0), np.clip(c - i, 0.0, 1.0)
    i1 = (i + 1) % nx if periodic else i + 1
    value = ((1 - a) * (1 - t) * field[j, i] + a * (1 - t) * field[j, i1]
             + (1 - a) * t * field[j + 1, i] + a * t * field[j + 1, i1])
    return np.where(inside, value, np.nan)
