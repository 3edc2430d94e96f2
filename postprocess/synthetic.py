"""Synthetic output files in the solver's layout (`fcm_petsc.files.layout`) with a prescribed response.

For tests and examples of the post-processing: the stresses are whatever the caller prescribes (for
instance Flamant's or a Gaussian), not solutions of the model.  Written serially with h5py.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from pathlib import Path

import h5py
import numpy as np

from fcm_petsc.files import layout
from fcm_petsc.chains.geometry import node_coordinates
from fcm_petsc.physics.model import DIRECTIONS, NDIR
from fcm_petsc.scene import EFFECTS, Scene, scene_from_dict

from .output_file import Load

#: ``response(x, z) -> {"xx": ..., "xz": ..., "zz": ...}``: stress minus background at the nodes.
StressField = Callable[[np.ndarray, np.ndarray], dict[str, np.ndarray]]


#: ``perturbation(x, z) -> p`` (..., 6): densities minus background at the nodes.
DensityField = Callable[[np.ndarray, np.ndarray], np.ndarray]


def write_response(path: str | Path, *, width: float, depth: float, spacing: float,
                   loads: Sequence[Load] = (), response: StressField | None = None,
                   background: Sequence[float] = (1.0,) * NDIR, lateral: str = "open") -> Path:
    """Write a complete output file: densities ``background + p`` on the domain's lattice, with
    ``p`` chosen so that its stress is ``response(x, z)`` (zero when omitted)."""
    def perturbation(x: np.ndarray, z: np.ndarray) -> np.ndarray:
        if response is None:
            return np.zeros(x.shape + (NDIR,))
        field = response(x, z)
        return _densities_from_stress(field["xx"], field["xz"], field["zz"])
    return write_densities(path, width=width, depth=depth, spacing=spacing, loads=loads,
                           perturbation=perturbation, background=background, lateral=lateral)


def write_densities(path: str | Path, *, width: float, depth: float, spacing: float,
                    perturbation: DensityField, loads: Sequence[Load] = (),
                    background: Sequence[float] = (1.0,) * NDIR, lateral: str = "open",
                    linearize: bool = True) -> Path:
    """Write a complete output file with densities ``background + perturbation(x, z)`` on the
    domain's lattice (for instance an exact continuum solution, or a large-scale field's
    ``largescale.expansion.reconstruct``); ``linearize`` is what the stored scene says."""
    scene = _scene(width, depth, spacing, loads, background, lateral, linearize)
    nz, nx = scene.domain.shape
    x, z = node_coordinates(nz, nx, spacing)
    P = np.broadcast_to(np.asarray(background, dtype=float), (nz, nx, NDIR)).copy()
    P += perturbation(x, z)
    root = layout.RootAttributes(
        scene=scene.to_toml(), background=np.asarray(background, dtype=float), spacing=spacing,
        nx=nx, nz=nz, width=width, depth=depth, lateral=lateral, surface=scene.domain.surface,
        linearized=scene.model.linearize, fcm_petsc_version="synthetic", petsc_version="none",
        petsc4py_version="none", mpi4py_version="none", h5py_version=h5py.version.version,
        numpy_version=np.__version__, mpi_size=1, git_commit="", petsc_options="",
        command_line="synthetic", initial_guess="", created="")
    solver = layout.SolverAttributes(
        converged=True, reason="synthetic", linear_reason="synthetic", linear_problem=True,
        physical=True, finite=True, newton_iterations=1, jacobian_evaluations=0,
        linear_iterations=1, setup_seconds=0.0, solve_seconds=0.0, unknowns=P.size,
        final_residual=1e-12, min_density=float(P.min()),
        min_density_location=_min_location(P, x, z), max_density=float(P.max()),
        force_balance_deviation=0.0, multigrid="")
    series = layout.SolverSeries(residual_history=[1.0, 1e-12], linear_iterations_per_step=[1],
                                 row_force_z=np.zeros(nz), row_force_x=np.zeros(nz))
    path = Path(path)
    with h5py.File(path, "w") as f:
        values = layout.field_values(P, x, z)
        for name, dataset in layout.create_fields(f, nz, nx).items():
            dataset[...] = values[name]
        layout.write_metadata(f, root, solver, series)
        layout.mark_complete(f)
    return path


def _scene(width: float, depth: float, spacing: float, loads: Sequence[Load],
           background: Sequence[float], lateral: str, linearize: bool = True) -> Scene:
    """The scene a (by default linearised) run of this domain, background and loads would have
    solved."""
    return scene_from_dict({
        "domain": {"width": width, "depth": depth, "spacing": spacing, "lateral": lateral},
        "model": {"effects": list(EFFECTS), "linearize": linearize,
                  "background": [float(p) for p in background]},
        "loads": [dataclasses.asdict(load) for load in loads]}, "synthetic")


def _min_location(P: np.ndarray, x: np.ndarray, z: np.ndarray) -> list[float]:
    """``x, z, k`` of the smallest density."""
    j, i, k = np.unravel_index(np.argmin(P), P.shape)
    return [float(x[j, i]), float(z[j, i]), float(k)]


def _densities_from_stress(sxx: np.ndarray, sxz: np.ndarray, szz: np.ndarray) -> np.ndarray:
    """Densities (…, 6) with the given stress: one value per axis, split equally between k, k + 3."""
    moments = np.array([[n[0] * n[0], n[0] * n[1], n[1] * n[1]] for n in DIRECTIONS[:3]]).T
    per_axis = np.linalg.solve(moments, np.stack([np.ravel(sxx), np.ravel(sxz), np.ravel(szz)]))
    return (np.concatenate([per_axis, per_axis]).T / 2.0).reshape(np.shape(szz) + (NDIR,))
