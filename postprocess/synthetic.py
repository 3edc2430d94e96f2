"""Synthetic output files in the solver's layout (schema 1) with a prescribed response.

For tests and examples of the post-processing: the stresses are whatever the caller prescribes (for
instance Flamant's or a Gaussian), not solutions of the model.  Written serially with h5py.
"""
from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path

import h5py
import numpy as np

from fcm_petsc.geometry import lattice_shape, node_coordinates
from fcm_petsc.model import DIRECTIONS, NDIR, stress

from .output_file import Load

#: ``response(x, z) -> {"xx": ..., "xz": ..., "zz": ...}``: stress minus background at the nodes.
StressField = Callable[[np.ndarray, np.ndarray], dict[str, np.ndarray]]


def write_response(path: str | Path, *, width: float, depth: float, spacing: float,
                   loads: Sequence[Load] = (), response: StressField | None = None,
                   background: Sequence[float] = (1.0,) * NDIR, lateral: str = "open") -> Path:
    """Write a complete output file: densities ``background + p`` on the domain's lattice, with
    ``p`` chosen so that its stress is ``response(x, z)`` (zero when omitted)."""
    nz, nx = lattice_shape(width, depth, spacing, lateral == "periodic")
    x, z = node_coordinates(nz, nx, spacing)
    P = np.broadcast_to(np.asarray(background, dtype=float), (nz, nx, NDIR)).copy()
    if response is not None:
        field = response(x, z)
        P += _densities_from_stress(field["xx"], field["xz"], field["zz"])
    path = Path(path)
    with h5py.File(path, "w") as f:
        f["P"] = P
        f["x"], f["z"] = x, z
        for key, value in stress(P).items():
            f[f"stress/{key}"] = value
        f.attrs.update({
            "schema_version": 1, "scene": _scene_text(width, depth, spacing, loads, lateral),
            "background": np.asarray(background, dtype=float), "directions": DIRECTIONS,
            "spacing": spacing, "nx": nx, "nz": nz, "mpi_size": 1, "fcm_petsc_version": "synthetic",
            "petsc_version": "none", "git_commit": "", "petsc_options": "",
            "command_line": "synthetic"})
        solver = f.create_group("solver")
        solver["residual_history"] = np.array([1.0, 1e-12])
        solver.attrs.update({"converged": True, "reason": "synthetic", "physical": True,
                             "newton_iterations": 1, "linear_iterations": 1, "setup_seconds": 0.0,
                             "solve_seconds": 0.0, "unknowns": P.size, "min_density": float(P.min())})
        f.attrs["complete"] = True
    return path


def _densities_from_stress(sxx: np.ndarray, sxz: np.ndarray, szz: np.ndarray) -> np.ndarray:
    """Densities (…, 6) with the given stress: one value per axis, split equally between k, k + 3."""
    moments = np.array([[n[0] * n[0], n[0] * n[1], n[1] * n[1]] for n in DIRECTIONS[:3]]).T
    per_axis = np.linalg.solve(moments, np.stack([np.ravel(sxx), np.ravel(sxz), np.ravel(szz)]))
    return (np.concatenate([per_axis, per_axis]).T / 2.0).reshape(np.shape(szz) + (NDIR,))


def _scene_text(width: float, depth: float, spacing: float, loads: Sequence[Load],
                lateral: str) -> str:
    lines = ["[domain]", f"width = {width!r}", f"depth = {depth!r}", f"spacing = {spacing!r}",
             f"lateral = {json.dumps(lateral)}", 'surface = "traction"', "",
             "[model]", 'effects = ["splitting", "merging"]', "merge_weight = 1.0", "linearize = true",
             'background = "isotropic"', "", "[numerics]", "", "[solver]", "", "[output]", ""]
    for load in loads:
        lines += ["[[loads]]", f"x = {load.x!r}", f"force = {load.force!r}",
                  f"angle = {load.angle!r}", f"width = {load.width!r}", ""]
    return "\n".join(lines)
