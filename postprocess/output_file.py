"""Read and check one solver output file (HDF5, schema 1), serially.

Layout (``docs/output.md``): datasets ``P`` (nz, nx, 6), ``x``, ``z``, ``stress/xx``, ``stress/xz``,
``stress/zz`` (nz, nx); root attributes ``schema_version``, ``complete``, ``scene`` (TOML text with
every default filled in), ``background`` (6,), ``directions`` (6, 2), ``spacing``, ``nx``, ``nz`` and
provenance; group ``solver`` with its attributes and dataset ``residual_history``.  Lengths are in
units of the mean free path λ, ``z`` is the depth below the surface (down), stresses in units with
a·D·f* = 1, compression positive.  Any problem with a file raises :class:`OutputFileError`.
"""
from __future__ import annotations

import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from fcm_petsc.geometry import ROW_FACTOR, node_coordinates
from fcm_petsc.model import DIRECTIONS, NDIR, stress

SCHEMA_VERSIONS = (1,)
ROOT_ATTRIBUTES = ("schema_version", "complete", "scene", "background", "directions", "spacing",
                   "nx", "nz", "mpi_size", "fcm_petsc_version", "petsc_version", "git_commit",
                   "petsc_options", "command_line")
SOLVER_ATTRIBUTES = ("converged", "reason", "physical", "newton_iterations", "linear_iterations",
                     "setup_seconds", "solve_seconds", "unknowns", "min_density")
FIELD_DATASETS = ("x", "z", "stress/xx", "stress/xz", "stress/zz")
DATASETS = ("P",) + FIELD_DATASETS + ("solver/residual_history",)
LOAD_KEYS = ("x", "force", "angle", "width")


class OutputFileError(Exception):
    """A solver output file is missing, unreadable, incomplete or not in the expected layout."""


@dataclass(frozen=True)
class Load:
    """One surface load: position ``x`` (λ), force ``force`` per unit length, ``angle`` α in degrees
    from the surface (90 normal, 60 pushing towards +x), Gaussian ``width`` (λ)."""
    x: float
    force: float
    angle: float
    width: float

    @property
    def direction(self) -> tuple[float, float]:
        """Unit vector of the force, (cos α, sin α) in (x, z)."""
        a = math.radians(self.angle)
        return tuple(0.0 if abs(c) < 1e-15 else c for c in (math.cos(a), math.sin(a)))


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
    def bottom(self) -> float:
        """Depth of the last row, ``(nz − 1)·h·√3/2``."""
        return (self.nz - 1) * self.spacing * ROW_FACTOR

    @property
    def row_depths(self) -> np.ndarray:
        return self.z[:, 0].copy()

    @property
    def loads(self) -> list[Load]:
        return [Load(*(float(entry[key]) for key in LOAD_KEYS))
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
    def error(problem: str) -> OutputFileError:
        return OutputFileError(f"{path}: {problem}")

    attrs = handle.attrs
    complete = attrs.get("complete")
    if not (isinstance(complete, (bool, np.bool_)) and complete):
        state = "missing" if complete is None else f"{complete!r}"
        raise error(f"incomplete: root attribute 'complete' is {state}, not true "
                   f"(run interrupted or still writing?)")
    version = attrs.get("schema_version")
    if not isinstance(version, (int, np.integer)) or int(version) not in SCHEMA_VERSIONS:
        raise error(f"unknown schema_version {version!r} (this reader knows {SCHEMA_VERSIONS})")
    missing = [name for name in ROOT_ATTRIBUTES if name not in attrs]
    if missing:
        raise error(f"missing root attribute(s) {', '.join(missing)}")
    missing = [name for name in DATASETS if not isinstance(handle.get(name), h5py.Dataset)]
    if missing:
        raise error(f"missing dataset(s) {', '.join(missing)}")
    solver_attrs = handle["solver"].attrs
    missing = [name for name in SOLVER_ATTRIBUTES if name not in solver_attrs]
    if missing:
        raise error(f"missing solver attribute(s) {', '.join(missing)}")

    nz, nx, spacing = int(attrs["nz"]), int(attrs["nx"]), float(attrs["spacing"])
    if nz < 2 or nx < 2 or not spacing > 0:
        raise error(f"lattice too small or spacing not positive (nz={nz}, nx={nx}, spacing={spacing})")
    expected = {"P": (nz, nx, NDIR), **{name: (nz, nx) for name in FIELD_DATASETS}}
    for name, shape in expected.items():
        if handle[name].shape != shape:
            raise error(f"dataset {name} has shape {handle[name].shape}, expected {shape}")
    background = np.asarray(attrs["background"], dtype=float)
    directions = np.asarray(attrs["directions"], dtype=float)
    if background.shape != (NDIR,) or directions.shape != (NDIR, 2):
        raise error(f"background shape {background.shape} / directions shape {directions.shape}, "
                   f"expected (6,) / (6, 2)")
    if not np.allclose(directions, DIRECTIONS, atol=1e-12):
        raise error("directions differ from the model's n_k = (cos θ_k, -sin θ_k)")

    scene = _parse_scene(_text(attrs["scene"]), error)
    x, z = handle["x"][()].astype(float), handle["z"][()].astype(float)
    x_lattice, z_lattice = node_coordinates(nz, nx, spacing)
    if max(np.max(np.abs(x - x_lattice)), np.max(np.abs(z - z_lattice))) > 1e-9 * spacing * (nx + nz):
        raise error(f"x, z are not the triangular lattice of spacing {spacing}")

    solver = {name: _plain(solver_attrs[name]) for name in solver_attrs}
    solver["residual_history"] = handle["solver/residual_history"][()].astype(float).tolist()
    provenance = {name: _plain(attrs[name]) for name in attrs
                  if name not in ("scene", "background", "directions")}
    return OutputFile(
        path=path, P=handle["P"][()].astype(float), x=x, z=z,
        stress={key: handle[f"stress/{key}"][()].astype(float) for key in ("xx", "xz", "zz")},
        background=background, spacing=spacing, scene=scene, provenance=provenance, solver=solver)


def _parse_scene(text: str, error: Callable[[str], OutputFileError]) -> dict[str, Any]:
    try:
        scene = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"scene attribute is not valid TOML ({exc})") from None
    lateral = scene.get("domain", {}).get("lateral")
    if lateral not in ("open", "periodic"):
        raise error(f"scene domain.lateral is {lateral!r}, expected 'open' or 'periodic'")
    for number, entry in enumerate(scene.get("loads", []), start=1):
        absent = [key for key in LOAD_KEYS if not isinstance(entry.get(key), (int, float))]
        if absent:
            raise error(f"scene load {number} lacks numeric {', '.join(absent)}")
    return scene


def _text(value: Any) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def _plain(value: Any) -> Any:
    """An attribute value as a JSON-friendly Python object."""
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value
