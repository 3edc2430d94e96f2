"""Initial guesses from an earlier output file (continuation across a campaign).

Newton may start from the fields of any earlier ``fcm-run`` output, written by any number of
ranks: on the same lattice the densities are taken node for node; on another one (a coarser
or smaller domain) they are interpolated piecewise-linearly on the old lattice's triangles,
and nodes the old lattice does not cover start from the background.  Each rank reads only
the rows it needs.
"""
from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np
from petsc4py import PETSc

from ..errors import InitialGuessError
from ..files import header, layout
from . import geometry
from .lattice import Lattice
from .problem import Problem


def from_file(path: str | Path, problem: Problem) -> Callable[[Lattice, PETSc.Vec], None]:
    """A callback filling the unknown from the densities stored in ``path``."""
    path = Path(path)
    _open(path)[0].close()   # fail early, on every rank, with a clear message

    def fill(lattice: Lattice, U: PETSc.Vec) -> None:
        f, stored = _open(path)
        with f:
            P = _densities_for(f, stored, lattice)
        missing = np.isnan(P)
        P = np.where(missing, np.broadcast_to(problem.background, P.shape), P)
        if problem.linearized:
            P = P - problem.background
        lattice.owned_array(U, readonly=False)[...] = P

    return fill


def _open(path: Path):
    """The open file and its `~fcm_petsc.files.header.Header`, once checked."""
    import h5py
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise InitialGuessError(f"{path}: cannot open as HDF5: {exc}") from exc
    try:
        return f, header.check(f)
    except layout.LayoutError as exc:
        f.close()
        raise InitialGuessError(f"{path}: not a complete fcm-run output file: {exc}") from None


def _densities_for(f, old: header.Header, lattice: Lattice) -> np.ndarray:
    """The old densities at this rank's owned nodes (NaN where the old lattice has none)."""
    b = lattice.block
    h_old, nz_old, nx_old = old.spacing, old.nz, old.nx
    periodic_old = old.scene.domain.periodic
    same = (nz_old, nx_old, periodic_old) == (lattice.nz, lattice.nx, lattice.periodic) \
        and abs(h_old - lattice.h) <= 1e-12 * lattice.h
    if same:
        return f["P"][b.ys:b.ye, b.xs:b.xe, :]
    x, z = lattice.owned_coordinates()
    dz_old = h_old * geometry.ROW_FACTOR
    first = max(0, int(np.floor(z.min() / dz_old)) - 1)
    last = min(nz_old, int(np.ceil(z.max() / dz_old)) + 2)
    if first >= last - 1:
        return np.full(x.shape + (6,), np.nan)
    rows = f["P"][first:last, :, :]
    return geometry.lattice_interpolate(rows, x, z, h_old, periodic_old, first_row=first)
