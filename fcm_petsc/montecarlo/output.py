"""A Monte-Carlo run's files: the HDF5 file in the project's layout, its XDMF and JSON sidecars.

Rank 0 writes (the fields are the ensemble's, gathered there) under a hidden temporary name
in the target directory and renames the file once complete; its ``complete`` attribute is the
last thing written, so an interrupted run never leaves a file that looks finished.  The
fields are the ensemble means, group ``solver`` records what the sampling did and group
``monte_carlo`` the ensemble's statistics (:mod:`fcm_petsc.files.layout`).
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..errors import OutputError
from ..files import layout
from ..files.layout import (MONTE_CARLO, MonteCarloAttributes, MonteCarloSeries, RootAttributes,
                            SolverAttributes, SolverSeries, sidecar_paths)

#: What records the run rather than its result: these differ between two runs of one scene
#: with one seed (time, command, ranks, wall times); everything else is the same to the bit.
RUN_RECORD = {"attributes": ("created", "command_line", "mpi_size", "git_commit",
                             "setup_seconds", "solve_seconds", "wall_seconds", "seconds",
                             "realisations_per_second", "steps_per_second"),
              "datasets": (f"{MONTE_CARLO}/realisation_seconds",)}


def _h5py():
    os.environ.setdefault("H5PY_ALWAYS_USE_MPI", "1")  # Debian's h5py picks its MPI build
    import h5py
    return h5py


def write(path: Path, P: np.ndarray, x: np.ndarray, z: np.ndarray, root: RootAttributes,
          solver: SolverAttributes, series: SolverSeries, mc: MonteCarloAttributes,
          mc_series: MonteCarloSeries) -> None:
    """Write the file (rank 0 only): fields from the mean densities ``P`` (nz, nx, 6), NaN at
    inactive nodes, at nodes ``x, z`` (nz, nx)."""
    h5py = _h5py()
    tmp = path.with_name(f".{path.name}.partial-{os.getpid()}")
    nz, nx = x.shape
    try:
        with h5py.File(tmp, "w") as f:
            for name, value in layout.field_values(P, x, z).items():
                f.create_dataset(name, data=value)
            layout.write_metadata(f, root, solver, series)
            group = f.create_group(MONTE_CARLO)
            _attributes(group.attrs, mc)
            for e in layout.entries(MonteCarloSeries):
                value = np.asarray(getattr(mc_series, e.name), dtype=e.kind)
                big = value.size > 4096
                group.create_dataset(e.name, data=value, compression="gzip" if big else None,
                                     shuffle=big)
            layout.mark_complete(f)
    except OSError as exc:
        if tmp.exists():
            tmp.unlink()
        raise OutputError(f"{path}: could not write: {exc}") from None
    os.replace(tmp, path)
    side = sidecar_paths(path)
    _atomic_text(side["xmf"], layout.xdmf(path.name, nz, nx))
    summary = layout.summary(path, nz, nx, solver)
    summary[MONTE_CARLO] = layout.plain(mc, strict_json=True)
    _atomic_text(side["json"], json.dumps(summary, indent=2) + "\n")


def _attributes(attrs, record) -> None:
    for e in layout.entries(type(record)):
        value = getattr(record, e.name)
        attrs[e.name] = value if e.kind == "string" else np.asarray(value, dtype=e.kind)


def _atomic_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.partial-{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)


__all__ = ["RUN_RECORD", "write"]
