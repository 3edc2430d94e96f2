"""Helpers of the collective tests: lattices split as intended, fields by global index,
assertions that fail on every rank at once.

Every rank runs every test.  A plain ``assert`` that fails on one rank only would leave the
others waiting in the next collective call; :func:`assert_on_every_rank` gathers the
verdict first, so all ranks fail together and each names the ranks that failed and why.
Plain asserts are kept for what every rank holds alike (reduced values, solver counts).
"""
from __future__ import annotations

import numpy as np
from petsc4py import PETSc

from fcm_petsc.chains.lattice import Lattice
from fcm_petsc.physics.model import NDIR

COMM = PETSc.COMM_WORLD
MPI_COMM = COMM.tompi4py()
SIZE, RANK = COMM.getSize(), COMM.getRank()

#: The splits between ranks each test runs on: "rows" (every rank a band of whole rows,
#: one 1 x n process grid), "columns" (bands of whole columns, n x 1) and, where the number
#: of ranks factors, "both" (an m x n grid with m, n > 1, so a rank has neighbours in x, in z
#: and across corners).
COMPOSITE = any(SIZE % m == 0 for m in range(2, SIZE))
SPLITS = ("rows", "columns") + (("both",) if COMPOSITE else ())


def assert_on_every_rank(ok: bool, message: str = "") -> None:
    """Fail on all ranks if ``ok`` is false on any; name each failing rank's message."""
    verdicts = MPI_COMM.allgather((bool(ok), message))
    failed = [f"rank {r}: {m}" for r, (good, m) in enumerate(verdicts) if not good]
    assert not failed, "; ".join(failed)


def from_rank_zero(compute):
    """``compute()`` on rank 0 alone (a one-rank solve, say), its result sent to every rank.

    The other ranks wait; an exception on rank 0 fails the test on all of them.
    """
    result, error = None, None
    if RANK == 0:
        try:
            result = compute()
        except Exception as exc:        # re-raised below, after the others have heard
            error = exc
    result, message = MPI_COMM.bcast((result, None if error is None else repr(error)), root=0)
    if error is not None:
        raise error
    assert message is None, f"rank 0: {message}"
    return result


def split_lattice(split: str, shapes: dict[str, tuple[int, int]], spacing: float = 0.25,
                  periodic: bool = False) -> Lattice:
    """The lattice ``shapes[split]`` = ``(nz, nx)`` on all ranks, checked to be split as named.

    PETSc chooses the process grid from the lattice's aspect ratio; the check makes sure a
    change of shape (or of PETSc's heuristic) cannot quietly turn a row split into a
    column split.
    """
    nz, nx = shapes[split]
    lattice = Lattice(nz, nx, spacing, periodic, COMM)
    lx, ly = lattice.ownership_ranges()
    grid = (len(lx), len(ly))
    want = {"rows": grid == (1, SIZE), "columns": grid == (SIZE, 1),
            "both": grid[0] > 1 and grid[1] > 1}[split]
    assert want, f"{nz} x {nx} lattice on {SIZE} ranks: process grid {grid}, not a {split} split"
    return lattice


def owned_part(lattice: Lattice, field: np.ndarray) -> np.ndarray:
    """This rank's block of a global ``(nz, nx, ...)`` array."""
    b = lattice.block
    return field[b.ys:b.ye, b.xs:b.xe]


def global_vec(lattice: Lattice, field: np.ndarray) -> PETSc.Vec:
    """A global vector holding the global ``(nz, nx, 6)`` array ``field``."""
    v = lattice.da.createGlobalVec()
    lattice.owned_array(v, readonly=False)[...] = owned_part(lattice, field)
    return v


def gathered(lattice: Lattice, vec: PETSc.Vec) -> np.ndarray:
    """The whole ``(nz, nx, 6)`` field of a global vector, on every rank."""
    return gather_blocks(lattice, lattice.owned_array(vec))


def gather_blocks(lattice: Lattice, block: np.ndarray) -> np.ndarray:
    """The whole ``(nz, nx, ...)`` array from every rank's owned ``block``."""
    out = np.empty((lattice.nz, lattice.nx) + block.shape[2:], dtype=block.dtype)
    for b, part in MPI_COMM.allgather((lattice.block, np.ascontiguousarray(block))):
        out[b.ys:b.ye, b.xs:b.xe] = part
    return out


def random_field(lattice: Lattice, seed: int, low: float = -1.0, high: float = 1.0) -> np.ndarray:
    """The same random ``(nz, nx, 6)`` array on every rank, whatever the split."""
    return np.random.default_rng(seed).uniform(low, high, (lattice.nz, lattice.nx, NDIR))


def serial_twin(lattice: Lattice) -> Lattice:
    """The same lattice on ``COMM_SELF``: this rank alone holds all of it."""
    return Lattice(lattice.nz, lattice.nx, lattice.h, lattice.periodic, PETSc.COMM_SELF)
