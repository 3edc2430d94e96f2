"""What a scene costs before it is solved: the solver's memory per node of its grid."""
from __future__ import annotations

from ..largescale.geometry import grid_shape
from .schema import Scene

#: Peak memory of the chains' solver per lattice node (measured), see `estimate_memory_bytes`.
BYTES_PER_NODE = 5760
#: Peak memory of the large-scale solver per grid node (measured), see `estimate_memory_bytes`.
LARGE_SCALE_BYTES_PER_NODE = 2700


def estimate_memory_bytes(scene: Scene) -> int:
    """Estimate of the solver's peak memory in bytes, per node of the scene's grid.

    The chains (`BYTES_PER_NODE`): the peak resident memory summed over the ranks, less a tiny
    scene's, was measured on two scenes that bracket the kinds of solve
    (docs/measurements/cost.md): 40 x 20 at spacing 0.0625 (1.4 M unknowns) and 400 x 200 at
    0.5 (2.2 M unknowns, grid sequencing on a deep domain, the peak in the Galerkin products).
    It holds the Jacobian and Galerkin operators on every multigrid level, ILU factors on the
    Galerkin levels, Krylov and Newton vectors and numpy temporaries.  5.625 KiB lies within
    25 % of both, so that a scene is refused only where it would not fit.  The large-scale
    equations (`LARGE_SCALE_BYTES_PER_NODE`, two unknowns a node): PETSc's -memory_view peak on
    400 x 200 at spacing 0.25 (1.28 M nodes, 2 ranks) less a tiny scene's, 2.39 KiB per node
    (the estimate 2.64 KiB, 10 % above it).
    """
    if scene.model.equations == "large-scale":
        d = scene.domain
        nz, nx = grid_shape(d.width, d.depth, d.spacing, d.periodic)
        return nz * nx * LARGE_SCALE_BYTES_PER_NODE
    nz, nx = scene.domain.shape
    return nz * nx * BYTES_PER_NODE
