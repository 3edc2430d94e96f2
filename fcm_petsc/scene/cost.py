"""What a scene costs before it is solved: the solver's memory per lattice node."""
from __future__ import annotations

from .schema import Scene

#: Peak memory of the solver per lattice node (measured), see `estimate_memory_bytes`.
BYTES_PER_NODE = 5760


def estimate_memory_bytes(scene: Scene) -> int:
    """Estimate of the solver's peak memory in bytes: `BYTES_PER_NODE` per lattice node.

    The peak resident memory summed over the ranks, less a tiny scene's, was measured on two
    scenes that bracket the kinds of solve (docs/measurements/cost.md): 40 x 20 at spacing
    0.0625 (1.4 M unknowns) and 400 x 200 at 0.5 (2.2 M unknowns, grid sequencing on a deep
    domain, the peak in the Galerkin products).  It holds the Jacobian and Galerkin operators
    on every multigrid level, ILU factors on the Galerkin levels, Krylov and Newton vectors
    and numpy temporaries.  5.625 KiB lies within 25 % of both, so that a scene is refused
    only where it would not fit.
    """
    nz, nx = scene.domain.shape
    return nz * nx * BYTES_PER_NODE
