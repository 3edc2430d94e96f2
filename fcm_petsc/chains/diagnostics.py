"""Checks of a solution: finiteness, the minimum density, force balance row by row.

Force balance is reported against what the surface row actually transmits, not the applied
force: with the traction surface the two agree to round-off, with the inflow surface the
outgoing chains cancel much of the load, so only the transmitted force is a reference for
the rows below.  On a periodic slab and between side walls every row carries its vertical
part (round-off, for the trapezoidal scheme); with open sides force crosses the sides, where
the background's chains enter, and the difference between the surface and the bottom row is
reported as ``wall_force``.

Each function works on this rank's owned block and reduces over the communicator, so every
rank gets the same answer.  Inactive nodes (:func:`fcm_petsc.chains.geometry.inactive`) are left
out, whatever they hold; row sums use the lattice's row weights (½ on side walls).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from mpi4py import MPI

from ..physics import model
from .lattice import Lattice

#: A density below ``-NEGATIVE_TOLERANCE · max(1, max P)`` is negative beyond round-off.
NEGATIVE_TOLERANCE = 1e-9
#: The traction surface row carries the applied vertical force to this fraction of it (the
#: surface rows prescribe it; round-off of the row sum).
SURFACE_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Diagnostics:
    """What the checks found (recorded in the output and the summary)."""
    finite: bool
    min_density: float
    min_location: tuple[float, float, int]  # x, z, chain k
    max_density: float
    physical: bool
    row_force_z: np.ndarray          # h Σ_i w_i (σ_zz - σ_zz,bg) per row, shape (nz,)
    row_force_x: np.ndarray          # h Σ_i w_i (σ_xz - σ_xz,bg) per row
    force_balance_deviation: float   # max over rows of |row force - surface row force|
    applied_force: tuple[float, float]   # (F_x, F_z) of the loads
    surface_force: tuple[float, float]   # (x, z) force the surface row transmits
    wall_force: tuple[float, float]      # surface row force - bottom row force
    periodic: bool
    side_walls: bool = False
    surface: str = "traction"            # the surface condition: "traction" or "inflow"
    #: the balance holds in the weak form only (the large-scale finite elements): row sums of
    #: nodal stresses carry the force to the discretisation error, not round-off
    weak: bool = False

    def message(self) -> str:
        return _negative(self.min_density, self.min_location) + ": the solution is unphysical"

    def force_summary(self) -> str:
        """The force balance in words, relative to the applied vertical force: what the
        surface row, the rows below and the bottom carry, and why.  Only a surface row that
        does not carry the applied force under the traction surface is called unexpected;
        the rest is what the boundary conditions make of it (``docs/model.md``)."""
        (ax, az), (sx, sz) = self.applied_force, self.surface_force
        fz, fx = np.asarray(self.row_force_z), np.asarray(self.row_force_x)
        if not az > 0:
            return (f"no load applied; the rows carry at most "
                    f"{max(np.abs(fz).max(), np.abs(fx).max()):.1e} (round-off)")

        def share(value: float, of: float = az) -> str:
            return f"{100 * value / of:.4g} %"

        tilted = abs(ax) > 1e-12 * az
        weak = ("the finite elements balance forces in the weak form; row sums of nodal "
                "stresses carry them to the discretisation error")
        if abs(sz - az) <= SURFACE_TOLERANCE * az:
            text = "the surface row carries the applied force"
        elif self.weak:
            text = f"the surface row carries {share(sz)} of the applied vertical force ({weak})"
        elif self.surface == "inflow":
            text = (f"the surface row carries {share(sz)} of the applied vertical force (the "
                    "inflow surface prescribes densities: the chains coming back up carry the "
                    "rest away)")
        else:
            text = (f"the surface row carries {share(sz)} of the applied vertical force, where "
                    "the traction surface should carry all of it: unexpected")
        below = fz[1:] if fz.size > 1 else fz
        drift = float(np.max(np.abs(below - sz)) / az)
        if self.periodic or self.side_walls:
            sides = "periodic sides" if self.periodic else "side walls"
            exact = "round-off" if drift <= 1e-9 else "the discretisation error" if self.weak \
                else ("the discretisation error: the positive scheme limits there; "
                      "[numerics] scheme = \"second-order\" conserves rows to round-off")
            text += (f"; every row below carries the same vertical force, to {drift:.1e} of "
                     f"it ({sides}: {exact})")
            if self.side_walls and tilted:
                text += (f"; the bottom row carries {share(fx[-1], ax)} of the horizontal "
                         "force, the side walls take the rest")
            return text
        text += (f"; the rows below carry {share(below.min())} to {share(below.max())} of "
                 f"it vertically, {share(fz[-1])} at the bottom")
        if tilted:
            text += f" (horizontally {share(fx[-1], ax)} at the bottom)"
        return text + (": force crosses the open sides, where the background's chains enter "
                       "(by design, docs/model.md)")


def _extremes(lattice: Lattice, P: np.ndarray):
    """Finiteness, the minimum density with its place ``(x, z, k)``, the maximum density."""
    mpi = lattice.da.getComm().tompi4py()
    active = ~lattice.inactive
    flat = P.reshape(-1, model.NDIR)[active]
    finite = bool(mpi.allreduce(bool(np.isfinite(flat).all()), op=MPI.LAND))
    where = int(np.nanargmin(flat)) if flat.size and not np.isnan(flat).all() else 0
    local_min = float(flat.flat[where]) if flat.size else np.inf
    x, z = (c.ravel()[active] for c in lattice.owned_coordinates())
    node, k = divmod(where, model.NDIR)
    loc = (float(x[node]), float(z[node]), int(k)) if flat.size else (np.nan, np.nan, 0)
    all_min = mpi.allgather((local_min, loc))
    min_density, min_location = min(all_min, key=lambda t: t[0])
    max_density = float(mpi.allreduce(float(np.nanmax(flat)) if flat.size else -np.inf,
                                      op=MPI.MAX))
    physical = finite and min_density >= -NEGATIVE_TOLERANCE * max(1.0, max_density)
    return finite, min_density, min_location, max_density, physical


def negative_density(lattice: Lattice, P: np.ndarray) -> str:
    """"" if owned densities ``P`` are finite and non-negative, else what and where."""
    finite, min_density, min_location, _, physical = _extremes(lattice, P)
    if physical:
        return ""
    return _negative(min_density, min_location) if finite else "non-finite chain densities"


def path_end(lattice: Lattice, P_before: np.ndarray, P_last: np.ndarray, f_before: float,
             f_last: float) -> str:
    """Where a loading path that stalls at load fraction ``f_last`` is heading, from its last
    two converged states (owned densities ``P_before`` at ``f_before``, ``P_last``).

    Continued linearly in the load, the chain density that reaches zero first: its chain,
    place, value, rate and the load fraction where it would vanish.  If no density falls, the
    one that changes fastest.  One phrase, the same on every rank.
    """
    mpi = lattice.da.getComm().tompi4py()
    (_, now), rate, zero_at = _continued_linearly(lattice, [P_before, P_last],
                                                  [f_before, f_last])
    falling = rate < 0
    key = zero_at if falling.any() else -np.abs(rate)
    active = ~lattice.inactive
    x, z = (c.ravel()[active] for c in lattice.owned_coordinates())
    local = (np.inf, None)
    if now.size:
        i = int(np.argmin(key))
        node, k = divmod(i, model.NDIR)
        local = (float(key.flat[i]), (float(x[node]), float(z[node]), int(k),
                                       float(now.flat[i]), float(rate.flat[i]),
                                       bool(falling.any())))
    found = [t for t in mpi.allgather(local) if t[1] is not None]
    any_falling = any(t[1][5] for t in found)
    _, (xx, zz, k, value, r, _) = min((t for t in found if t[1][5] or not any_falling),
                                      key=lambda t: t[0])
    where = f"chain {k} at x = {xx:.4g}, z = {zz:.4g}"
    per_percent = f"{r / 100:+.3g} per 1 % of the load"
    if any_falling:
        return (f"continued from the last two converged states, the density of {where} "
                f"({value:.3g}, {per_percent}) reaches zero first, at about "
                f"{100 * (f_last + value / -r):.3g} % of the load")
    return f"no density falls along the path; the fastest change is {where} ({per_percent})"


def _continued_linearly(lattice: Lattice, P: list[np.ndarray], f: list[float]):
    """The active nodes' densities of each state ``P[i]`` (flat, chains last), the rate of
    change between the last two (per unit load fraction), and the fraction where each
    falling density would vanish continued linearly (inf where it does not fall)."""
    active = ~lattice.inactive
    flat = [p.reshape(-1, model.NDIR)[active] for p in P]
    rate = (flat[-1] - flat[-2]) / (f[-1] - f[-2])
    falling = rate < 0
    zero_at = np.where(falling, f[-1] + flat[-1] / np.where(falling, -rate, 1.0), np.inf)
    return flat, rate, zero_at


def first_zero(lattice: Lattice, P: list[np.ndarray], f: list[float]) -> float:
    """The load fraction at which a loading path's first chain density vanishes, predicted
    from its last two or three converged states (owned densities ``P`` at increasing
    fractions ``f``); inf if no density falls.  The same on every rank.

    The density that, continued linearly from the last two states, vanishes first is
    followed through all three by inverse quadratic interpolation (the fraction a quadratic
    in that density), which is exact for a density falling like the square root of the
    distance to a fold of the path, where the linear continuation arrives late.  Where the
    three values do not fall monotonically, or the quadratic has turned back before zero,
    the linear fraction stands.
    """
    flat, _, zero_at = _continued_linearly(lattice, P, f)
    local = (np.inf, np.inf)
    if zero_at.size and np.isfinite(zero_at).any():
        i = int(np.argmin(zero_at))
        linear = guess = float(zero_at.flat[i])
        if len(P) == 3:
            d0, d1, d2 = (float(p.flat[i]) for p in flat)
            if d0 > d1 > d2 > 0.0:
                f0, f1, f2 = f
                quadratic = (f0 * d1 * d2 / ((d0 - d1) * (d0 - d2))
                             + f1 * d0 * d2 / ((d1 - d0) * (d1 - d2))
                             + f2 * d0 * d1 / ((d2 - d0) * (d2 - d1)))
                guess = quadratic if quadratic > f2 else linear
        local = (linear, guess)
    return min(lattice.da.getComm().tompi4py().allgather(local))[1]


def _negative(min_density: float, location: tuple[float, float, int]) -> str:
    x, z, k = location
    return f"negative chain density {min_density:.3e} (chain {k} at x = {x:.4g}, z = {z:.4g})"


def check(lattice: Lattice, P: np.ndarray, background: np.ndarray,
          applied: tuple[float, float], surface: str = "traction") -> Diagnostics:
    """Diagnostics of owned densities ``P`` ``(ny, nx, 6)``; ``applied = (F_x, F_z)``;
    ``surface`` the surface condition (for the force-balance summary's words)."""
    mpi = lattice.da.getComm().tompi4py()
    finite, min_density, min_location, max_density, physical = _extremes(lattice, P)

    s, s_bg = model.stress(P), model.stress(background)
    w = lattice.row_weights.reshape(lattice.block.shape)
    fz, fx = np.zeros(lattice.nz), np.zeros(lattice.nz)
    b = lattice.block
    for f, c in ((fz, "zz"), (fx, "xz")):
        f[b.ys:b.ye] = lattice.h * np.where(w > 0, w * (s[c] - s_bg[c]), 0.0).sum(axis=1)
    fz, fx = mpi.allreduce(fz), mpi.allreduce(fx)
    deviation = float(max(np.max(np.abs(fz - fz[0])), np.max(np.abs(fx - fx[0]))))
    return Diagnostics(finite, min_density, min_location, max_density, physical, fz, fx,
                       deviation, (float(applied[0]), float(applied[1])),
                       (float(fx[0]), float(fz[0])),
                       (float(fx[0] - fx[-1]), float(fz[0] - fz[-1])), lattice.periodic,
                       lattice.side_walls, surface)

