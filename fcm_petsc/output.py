"""The run's files: one HDF5 file written in parallel, an XDMF sidecar, a JSON summary.

The HDF5 file is written with h5py's ``mpio`` driver, every rank writing its own block of
each dataset collectively (no gather onto one rank); with a serial h5py on one rank the
same code writes through the default driver.  It is written under a hidden temporary name
in the target directory and renamed only once complete (its ``complete`` attribute is the
last thing written), so a failed or killed run never leaves a file that looks finished.

Layout (``SCHEMA_VERSION`` 1): datasets ``P`` (nz, nx, 6), ``x`` and ``z`` (nz, nx) node
coordinates (z = depth, downwards), ``stress/xx``, ``stress/xz``, ``stress/zz`` (nz, nx);
root attributes with the scene as solved (TOML), the background, the directions and the
provenance; group ``solver`` with the solve's statistics and datasets
``residual_history`` and ``linear_iterations_per_step``.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from . import model
from .errors import OutputError, OutputExistsError

SCHEMA_VERSION = 1


def sidecar_paths(path: Path) -> dict[str, Path]:
    """The XDMF and JSON files written next to ``path``."""
    return {"xmf": path.with_suffix(".xmf"), "json": path.with_suffix(".json")}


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


def write(path: Path, lattice, P: np.ndarray, attributes: dict, solver_attributes: dict,
          series: dict[str, np.ndarray]) -> None:
    """Write the run's HDF5 file and its sidecars (collective over the lattice's ranks).

    ``P`` is this rank's owned block ``(ny, nx, 6)``; ``attributes`` go on the root,
    ``solver_attributes`` and the 1-D ``series`` into group ``solver``.
    """
    h5py = _h5py()
    mpi = lattice.da.getComm().tompi4py()
    tmp = path.with_name(f".{path.name}.partial-{os.getpid() if mpi.rank == 0 else 0}")
    tmp = Path(mpi.bcast(str(tmp), root=0))
    b = lattice.block
    shape = (lattice.nz, lattice.nx)
    sl = (slice(b.ys, b.ye), slice(b.xs, b.xe))
    x, z = lattice.owned_coordinates()
    stress = model.stress(P)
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
            blocks = {"P": P, "x": x, "z": z, "stress/xx": stress["xx"],
                      "stress/xz": stress["xz"], "stress/zz": stress["zz"]}
            for name, block in blocks.items():
                dset = f.create_dataset(name, shape=shape + block.shape[2:], dtype="f8")
                _write_block(dset, sl, np.ascontiguousarray(block, dtype="f8"), collective)
            for key, value in attributes.items():
                f.attrs[key] = value
            f.attrs["hdf5_driver"] = f.driver
            group = f.create_group("solver")
            for key, value in solver_attributes.items():
                group.attrs[key] = value
            for key, value in series.items():
                group.create_dataset(key, data=np.asarray(value))
            f.attrs["complete"] = True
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
        _atomic_text(side["xmf"], xdmf(path.name, lattice.nz, lattice.nx))
        summary = {"file": str(path), "nz": lattice.nz, "nx": lattice.nx,
                   **{k: _jsonable(v) for k, v in solver_attributes.items()}}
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


def _jsonable(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value


def xdmf(h5_name: str, nz: int, nx: int) -> str:
    """XDMF 2 text exposing ``P0..P5`` and the stresses on the 2DSMesh of ``x``, ``z``."""
    def data(path: str, dims: str) -> str:
        return (f'<DataItem Dimensions="{dims}" NumberType="Float" Precision="8" '
                f'Format="HDF">{h5_name}:{path}</DataItem>')

    attrs = []
    for k in range(model.NDIR):
        attrs.append(
            f'<Attribute Name="P{k}" AttributeType="Scalar" Center="Node">'
            f'<DataItem ItemType="HyperSlab" Dimensions="{nz} {nx}" Type="HyperSlab">'
            f'<DataItem Dimensions="3 3" Format="XML">0 0 {k} 1 1 1 {nz} {nx} 1</DataItem>'
            f'{data("/P", f"{nz} {nx} {model.NDIR}")}</DataItem></Attribute>')
    for c in ("xx", "xz", "zz"):
        attrs.append(f'<Attribute Name="stress_{c}" AttributeType="Scalar" Center="Node">'
                     f'{data(f"/stress/{c}", f"{nz} {nx}")}</Attribute>')
    body = "\n      ".join(attrs)
    return f"""<?xml version="1.0" ?>
<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>
<Xdmf Version="2.0">
  <Domain>
    <Grid Name="fcm" GridType="Uniform">
      <Topology TopologyType="2DSMesh" Dimensions="{nz} {nx}"/>
      <Geometry GeometryType="X_Y">
        {data("/x", f"{nz} {nx}")}
        {data("/z", f"{nz} {nx}")}
      </Geometry>
      {body}
    </Grid>
  </Domain>
</Xdmf>
"""
