"""What a scene costs before it is solved: the solver's memory per lattice node."""
from __future__ import annotations

from .schema import Scene

#: Peak memory of the solver per lattice node (measured), see `estimate_memory_bytes`.
BYTES_PER_NODE = 5760


def estimate_memory_bytes(scene: Scene) -> int:
    """Estimate of the solver's peak memory in bytes: `BYTES_PER_NODE` per lattice node.

    Measured peak resident memory summed over 2 ranks, less a tiny scene's (87 MiB per rank):
    4.66 KiB per node on 40 x 20 at spacing 0.0625 (1.4 M unknowns) and 6.35 KiB on 400 x 200
    at 0.5 (2.2 M unknowns, grid sequencing on a deep domain, the peak in the Galerkin
    products), for the Jacobian and Galerkin operators on every multigrid level, ILU factors
    on the Galerkin levels, Krylov and Newton vectors and numpy temporaries.  5.625 KiB is
    within 25 % of both (21 % above the first, 11 % below the second).
    """
    nz, nx = scene.domain.shape
    return nz * nx * BYTES_PER_NODE
