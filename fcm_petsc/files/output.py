"""The run's files: one HDF5 file written in parallel, an XDMF sidecar, a JSON summary.

The HDF5 file is written with h5py's ``mpio`` driver, every rank writing its own block of
each dataset collectively (no gather onto one rank); with a serial h5py on one rank the
same code writes through the default driver.  It is written under a hidden temporary name
in the target directory and renamed only once complete (its ``complete`` attribute is the
last thing written), so a failed or killed run never leaves a file that looks finished.
What the files hold is `fcm_petsc.files.layout`'s.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..errors import OutputError, OutputExistsError
from . import layout
from .layout import RootAttributes, SolverAttributes, SolverSeries, sidecar_paths


def check_writable(path: Path, overwrite: bool) -> None:
    """Refuse, before any solve, an output that cannot be written or would clobber a file."""
    directory = path.parent if str(path.parent) else Path(".")
    if not directory.is_dir():
        raise OutputError(f"{path}: output directory {directory} does not exist")
    if not os.access(directory, os.W_OK | os.X_OK):
        raise OutputError(f"{path}: output directory {directory} is not writable")
    if path.is_dir():
        raise OutputError(f"{path}: is a directory")
    if not overwrite:
        for p in [path, *sidecar_paths(path).values()]:
            if p.exists():
                raise OutputExistsError(f"{p} exists; pass --overwrite to replace it")


def _h5py():
    os.environ.setdefault("H5PY_ALWAYS_USE_MPI", "1")  # Debian's h5py picks its MPI build
    import h5py
    return h5py


def write(path: Path, lattice, P: np.ndarray, root: RootAttributes, solver: SolverAttributes,
          series: SolverSeries, extra_fields: dict[str, np.ndarray] | None = None) -> None:
    """Write the run's HDF5 file and its sidecars (collective over the lattice's ranks).

    ``P`` is this rank's owned block ``(ny, nx, 6)`` (written NaN at the lattice's inactive
    nodes, which are no point of the box); ``root`` goes on the root, ``solver`` and
    ``series`` into group ``solver``; ``extra_fields`` are owned blocks of
    `~fcm_petsc.files.layout.OPTIONAL_FIELDS` by name.  ``lattice`` is the solution's grid
    (``da``, ``block``, ``nz``, ``nx``, ``inactive``, ``owned_coordinates``).  Rank 0's records are written (HDF5 metadata must be the
    same on every rank; timings differ slightly between ranks).
    """
    h5py = _h5py()
    mpi = lattice.da.getComm().tompi4py()
    tmp = path.with_name(f".{path.name}.partial-{os.getpid() if mpi.rank == 0 else 0}")
    tmp = Path(mpi.bcast(str(tmp), root=0))
    root, solver, series = mpi.bcast((root, solver, series), root=0)
    b = lattice.block
    sl = (slice(b.ys, b.ye), slice(b.xs, b.xe))
    inactive = lattice.inactive.reshape(b.shape)
    blocks = layout.field_values(np.where(inactive[..., None], np.nan, P),
                                 *lattice.owned_coordinates())
    extra = {name: np.ascontiguousarray(v, dtype=float) for name, v in (extra_fields or {}).items()}
    error = None
    try:
        collective = bool(h5py.get_config().mpi)
        if collective:
            f = h5py.File(tmp, "w", driver="mpio", comm=mpi)
        elif mpi.size == 1:
            f = h5py.File(tmp, "w")
        else:
            raise OutputError("this h5py has no MPI support: cannot write from several ranks")
        with f:
            for name, dset in layout.create_fields(f, lattice.nz, lattice.nx,
                                                   tuple(extra)).items():
                _write_block(dset, sl, {**blocks, **extra}[name], collective)
            layout.write_metadata(f, root, solver, series)
            layout.mark_complete(f)
    except (OSError, OutputError) as exc:
        error = exc
    errors = mpi.allgather(None if error is None else f"{error}")
    failed = [e for e in errors if e]
    if failed:
        if mpi.rank == 0 and tmp.exists():
            tmp.unlink()
        raise OutputError(f"{path}: could not write: {failed[0]}")
    if mpi.rank == 0:
        os.replace(tmp, path)
        side = sidecar_paths(path)
        _atomic_text(side["xmf"], layout.xdmf(path.name, lattice.nz, lattice.nx, tuple(extra)))
        summary = layout.summary(path, lattice.nz, lattice.nx, solver)
        _atomic_text(side["json"], json.dumps(summary, indent=2) + "\n")
    mpi.Barrier()


def _write_block(dset, sl, block: np.ndarray, collective: bool) -> None:
    if collective:
        with dset.collective:
            dset[sl] = block
    else:
        dset[sl] = block


def _atomic_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.partial-{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)
