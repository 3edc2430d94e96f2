"""What the readers make of an output file, through their public entry points only.

`readback` is what ``tests/data/schema1-readback.*`` recorded at commit 57908a2, before the
output layout moved into ``fcm_petsc.files.layout``: ``postprocess.read_output`` (arrays, scene,
solver statistics, provenance) and the initial guess ``fcm_petsc.chains.initial.from_file`` fills in on
the file's own lattice and on one twice as fine (interpolated).  Run as a script it writes the
reference files again: ``python tests/schema1_readback.py``.
"""
from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parent / "data"
FIXTURES = ("schema1-normal", "schema1-linearized")
#: schema1-normal.h5 with keys no version knows in its stored scene ([domain] roughness,
#: [model] equations = "six-direction", a load's shape): today's scene reader refuses it,
#: a later version's file may hold such keys, and the readers must read it all the same.
STRICTER = "schema1-stricter"


def readback(name: str) -> tuple[dict[str, np.ndarray], dict]:
    """Arrays and plain values the readers return for the fixture ``name`` (on one rank)."""
    import petsc4py
    petsc4py.init([])
    from petsc4py import PETSc

    from fcm_petsc.chains.initial import from_file
    from fcm_petsc.chains.lattice import Lattice
    from fcm_petsc.chains.problem import Problem
    from fcm_petsc.scene import load_scene
    from postprocess import read_output

    path = DATA / f"{name}.h5"
    out = read_output(path)
    arrays = {"P": out.P, "x": out.x, "z": out.z, "background": out.background,
              **{f"stress_{key}": value for key, value in out.stress.items()}}
    values = {"scene": out.scene, "solver": out.solver, "provenance": out.provenance,
              "spacing": out.spacing, "loads": [dataclasses.asdict(ld) for ld in out.loads]}
    scene = load_scene(DATA / f"{'schema1-normal' if name == STRICTER else name}.toml")
    for label, spacing in (("guess_same", scene.domain.spacing),
                           ("guess_finer", scene.domain.spacing / 2)):
        domain = dataclasses.replace(scene.domain, spacing=spacing)
        lattice = Lattice(*domain.shape, spacing, domain.periodic, PETSc.COMM_SELF)
        U = lattice.da.createGlobalVec()
        from_file(path, Problem.from_scene(dataclasses.replace(scene, domain=domain)))(lattice, U)
        arrays[label] = lattice.owned_array(U).copy()
        U.destroy()
        lattice.destroy()
    return arrays, values


def reference(name: str) -> tuple[dict[str, np.ndarray], dict]:
    """The recorded `readback` of ``name``."""
    with np.load(DATA / f"{name}-readback.npz") as f:
        arrays = {key: f[key] for key in f.files}
    return arrays, json.loads((DATA / f"{name}-readback.json").read_text())


if __name__ == "__main__":
    sys.path.insert(0, str(DATA.parents[1]))
    for fixture in FIXTURES:
        arrays, values = readback(fixture)
        np.savez_compressed(DATA / f"{fixture}-readback.npz", **arrays)
        (DATA / f"{fixture}-readback.json").write_text(json.dumps(values, indent=1) + "\n")
