"""Shared fixtures: scenes on disk, and running ``fcm-run`` as a user would (also under mpirun)."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
MPI_ENV = {"OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
           "OMPI_MCA_rmaps_base_oversubscribe": "1", "OMP_NUM_THREADS": "1"}
COLLECTIVE_TESTS = ROOT / "tests" / "mpi"


def pytest_ignore_collect(collection_path, config):
    """tests/mpi holds collective tests for several ranks; test_collective.py runs them under
    mpirun.  (Named on the command line, as mpirun's ranks do, the directory is collected.)"""
    return True if collection_path == COLLECTIVE_TESTS else None


def scene_text(width=10.0, depth=5.0, spacing=0.5, lateral="open", surface="traction",
               effects=("splitting", "merging"), linearize=False, background=None,
               loads=((5.0, 1.0, 90.0, 1.0),), solver=None, extra="") -> str:
    """TOML text of a scene (loads as (x, force, angle, width) tuples)."""
    lines = ["[domain]", f"width = {width}", f"depth = {depth}", f"spacing = {spacing}",
             f'lateral = "{lateral}"', f'surface = "{surface}"', "", "[model]",
             "effects = [" + ", ".join(f'"{e}"' for e in effects) + "]",
             f"linearize = {'true' if linearize else 'false'}"]
    if background is not None:
        lines.append(f"background = {background}")
    for x, f, a, w in loads:
        lines += ["", "[[loads]]", f"x = {x}", f"force = {f}", f"angle = {a}", f"width = {w}"]
    if solver:
        lines += ["", "[solver]"] + [f"{k} = {v}" for k, v in solver.items()]
    return "\n".join(lines) + "\n" + extra


@pytest.fixture
def write_scene(tmp_path):
    def write(name="scene.toml", **kw) -> Path:
        path = tmp_path / name
        path.write_text(scene_text(**kw))
        return path
    return write


def fcm_run(args, nprocs: int = 1, cwd=None, timeout=300) -> subprocess.CompletedProcess:
    """Run ``fcm-run`` (under ``mpirun -n nprocs`` when nprocs > 1); capture its output."""
    cmd = [sys.executable, "-m", "fcm_petsc.app.cli", *map(str, args)]
    if nprocs > 1:
        cmd = ["mpirun", "-n", str(nprocs), *cmd]
    env = dict(os.environ, **MPI_ENV)
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)


def section_paths(value, path: str, *, labelled=(), aliases=None, opaque=()) -> set[str]:
    """The key paths of a summary.json section in docs/fcm-post.md's notation: under a path in
    ``labelled`` the keys are ``<label>``, ``[]`` marks an element of a list, ``aliases`` names
    an object by its type as well (``{"x.bins": "<check>"}``: its keys are ``<check>.key``),
    and below a path in ``opaque`` nothing is walked."""
    aliases = aliases or {}
    found: set[str] = set()

    def walk(v, p: str) -> None:
        found.add(p)
        if p in aliases:
            p = aliases[p]
            found.add(p)
        if p in opaque:
            return
        if isinstance(v, list):
            for item in v:
                if isinstance(item, dict):
                    walk(item, p + "[]")
        elif isinstance(v, dict):
            for key, child in v.items():
                walk(child, f"{p}.<label>" if p in labelled else f"{p}.{key}")

    walk(value, path)
    return found


def assert_jacobian_matches_finite_differences(d) -> None:
    """The assembled Jacobian of discretisation ``d`` against central differences of its
    residual, at a random state with densities in [0.5, 4] (h × loss rate up to 4.5, so that
    the positive scheme limits θ somewhere), along a random direction."""
    L = d.lattice
    X, Xl = L.da.createGlobalVec(), L.da.createLocalVec()
    rng = np.random.default_rng(7)
    X.setArray(0.5 + 3.5 * rng.random(X.getLocalSize()))
    A = d.create_matrix()
    d.assemble_jacobian(L.to_local(X, Xl).copy(), A)
    dX = X.duplicate()
    dX.setArray(rng.standard_normal(X.getLocalSize()))
    eps = 1e-6

    def F(s):
        Y = X.copy()
        Y.axpy(s, dX)
        return d.residual(L.to_local(Y, Xl).copy()).ravel()

    fd = (F(eps) - F(-eps)) / (2 * eps)
    Jd = A.createVecLeft()
    A.mult(dX, Jd)
    # central differences of a quadratic residual are exact up to round-off ~ 1e-16/eps
    assert np.max(np.abs(Jd.getArray() - fd)) < 1e-7 * max(1.0, np.max(np.abs(fd)))
