"""Checks of a solution: finiteness, the minimum density, force balance row by row.

Each function works on this rank's owned block and reduces over the communicator, so every
rank gets the same answer.  Inactive nodes (:func:`fcm_petsc.geometry.inactive`) are left
out, whatever they hold; row sums use the lattice's row weights (½ on side walls).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from mpi4py import MPI

from . import model
from .lattice import Lattice

#: A density below ``-NEGATIVE_TOLERANCE · max(1, max P)`` is negative beyond round-off.
NEGATIVE_TOLERANCE = 1e-9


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
    force_balance_deviation: float   # max over rows of |row force - applied force|

    def message(self) -> str:
        x, z, k = self.min_location
        return (f"negative chain density {self.min_density:.3e} (chain {k} at x = {x:.4g}, "
                f"z = {z:.4g}): the solution is unphysical")


def check(lattice: Lattice, P: np.ndarray, background: np.ndarray,
          applied: tuple[float, float]) -> Diagnostics:
    """Diagnostics of owned densities ``P`` ``(ny, nx, 6)``; ``applied = (F_x, F_z)``."""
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

    s, s_bg = model.stress(P), model.stress(background)
    w = lattice.row_weights.reshape(lattice.block.shape)
    fz, fx = np.zeros(lattice.nz), np.zeros(lattice.nz)
    b = lattice.block
    for f, c in ((fz, "zz"), (fx, "xz")):
        f[b.ys:b.ye] = lattice.h * np.where(w > 0, w * (s[c] - s_bg[c]), 0.0).sum(axis=1)
    fz, fx = mpi.allreduce(fz), mpi.allreduce(fx)
    deviation = float(max(np.max(np.abs(fz - applied[1])), np.max(np.abs(fx - applied[0]))))
    return Diagnostics(finite, min_density, min_location, max_density, physical, fz, fx,
                       deviation)

