"""Read and check one solver output file (HDF5), serially.

The layout is `fcm_petsc.files.layout`'s (``docs/output.md``): fields ``P`` (nz, nx, 6), ``x``, ``z``
and ``stress/*`` (nz, nx), the scene and provenance as root attributes, the solve's statistics
in group ``solver``.  Lengths are in units of the mean free path λ, ``z`` is the depth below the
surface (down), stresses in units with a·D·f* = 1, compression positive.  Any problem with a
file raises :class:`~fcm_petsc.errors.OutputFileError`.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from fcm_petsc.errors import OutputFileError
from fcm_petsc.files import header, layout
from fcm_petsc.scene import Load
from fcm_petsc.chains.geometry import ROW_FACTOR, node_coordinates
from fcm_petsc.physics.model import stress


@dataclass(frozen=True, eq=False)
class OutputFile:
    """The contents of one output file; arrays are indexed ``[row j, node i]``.  Compared (and
    hashed) by identity."""
    path: Path
    P: np.ndarray
    x: np.ndarray
    z: np.ndarray
    stress: dict[str, np.ndarray]
    background: np.ndarray
    spacing: float
    scene: dict[str, Any]
    provenance: dict[str, Any]
    solver: dict[str, Any]

    @property
    def nz(self) -> int:
        return self.x.shape[0]

    @property
    def nx(self) -> int:
        return self.x.shape[1]

    @property
    def periodic(self) -> bool:
        return self.scene["domain"]["lateral"] == "periodic"

    @property
    def period(self) -> float:
        """Lateral period ``nx·h`` (meaningful for periodic sides)."""
        return self.nx * self.spacing

    @property
    def grid(self) -> str:
        """The nodes: ``triangular`` (the chains' lattice) or ``cartesian`` (a large-scale
        solution's grid)."""
        return self.provenance.get("grid", "triangular")

    @property
    def row_spacing(self) -> float:
        """Depth between rows: ``h·√3/2`` on the lattice, ``h`` on a Cartesian grid."""
        return self.spacing * (1.0 if self.grid == "cartesian" else ROW_FACTOR)

    @property
    def bottom(self) -> float:
        """Depth of the last row, ``(nz − 1)`` row spacings."""
        return (self.nz - 1) * self.row_spacing

    @property
    def row_depths(self) -> np.ndarray:
        return self.z[:, 0].copy()

    @property
    def loads(self) -> list[Load]:
        return [Load(**{f.name: float(entry[f.name]) for f in dataclasses.fields(Load)})
                for entry in self.scene.get("loads", [])]

    @property
    def load_centre(self) -> float:
        """Force-weighted mean position of the loads (λ); the load position for one load."""
        loads = self.loads
        if not loads:
            raise ValueError(f"{self.path}: the scene has no loads")
        return sum(ld.force * ld.x for ld in loads) / sum(ld.force for ld in loads)

    @property
    def background_stress(self) -> dict[str, float]:
        """``σ_ab,bg = Σ_k n_ka n_kb P_bg,k`` of the uniform background."""
        return {key: float(value) for key, value in stress(self.background).items()}

    def single_load(self) -> Load:
        """The scene's only load; ValueError when there is not exactly one."""
        loads = self.loads
        if len(loads) != 1:
            raise ValueError(f"{self.path}: expected one load, the scene has {len(loads)}")
        return loads[0]


def read_output(path: str | Path) -> OutputFile:
    """Read ``path`` and check its layout; raise :class:`OutputFileError` naming the file and problem."""
    path = Path(path)
    if not path.exists():
        raise OutputFileError(f"{path}: no such file")
    if not path.is_file():
        raise OutputFileError(f"{path}: not a regular file")
    try:
        with h5py.File(path, "r") as handle:
            return _read_checked(path, handle)
    except OSError as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise OutputFileError(f"{path}: not a readable HDF5 file ({reason})") from None


def _read_checked(path: Path, handle: h5py.File) -> OutputFile:
    try:
        stored = header.check(handle)
    except layout.LayoutError as exc:
        raise OutputFileError(f"{path}: {exc}") from None
    nz, nx, spacing = stored.nz, stored.nx, stored.spacing
    attrs = handle.attrs
    x, z = handle["x"][()].astype(float), handle["z"][()].astype(float)
    grid = layout.plain(attrs.get("grid", "triangular"))
    if grid == "cartesian":
        x_nodes, z_nodes = np.meshgrid(np.arange(nx) * spacing, np.arange(nz) * spacing)
    else:
        x_nodes, z_nodes = node_coordinates(nz, nx, spacing)
    if max(np.max(np.abs(x - x_nodes)), np.max(np.abs(z - z_nodes))) > 1e-9 * spacing * (nx + nz):
        kind = "Cartesian grid" if grid == "cartesian" else "triangular lattice"
        raise OutputFileError(f"{path}: x, z are not the {kind} of spacing {spacing}")

    solver_attrs = handle[layout.SOLVER].attrs
    solver = {name: layout.plain(solver_attrs[name]) for name in solver_attrs}
    solver["residual_history"] = handle["solver/residual_history"][()].astype(float).tolist()
    provenance = {name: layout.plain(attrs[name]) for name in attrs
                  if name not in ("scene", "background", "directions")}
    return OutputFile(
        path=path, P=handle["P"][()].astype(float), x=x, z=z,
        stress={key: handle[f"stress/{key}"][()].astype(float) for key in layout.STRESS_COMPONENTS},
        background=np.asarray(attrs["background"], dtype=float), spacing=spacing,
        scene=stored.scene_table, provenance=provenance, solver=solver)
