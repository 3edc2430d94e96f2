"""PETSc options: defaults in code, the scene's ``[solver]`` table above them, the command
line above both.

Solver choices are PETSc options (no prefix: ``-snes_rtol``, ``-ksp_type``, ``-pc_type``),
plus the lattice multigrid's own, prefixed ``fcm_`` (see :data:`FCM_OPTIONS`).
"""
from __future__ import annotations

import ctypes
from contextlib import contextmanager
from typing import Iterator

from petsc4py import PETSc

#: Defaults for every scene.  Linear ones (no merging, or linearised) replace the Newton
#: iteration by one linear solve (``snes_type ksponly``) to a tight tolerance.
COMMON_DEFAULTS = {
    "snes_max_it": "50",
    "snes_atol": "1e-12",
    "ksp_type": "fgmres",
    "ksp_max_it": "200",
    "ksp_gmres_restart": "50",
    "pc_type": "mg",
    "mg_levels_ksp_type": "gmres",
    "mg_levels_ksp_max_it": "3",
    "mg_levels_pc_type": "bjacobi",
    "mg_levels_sub_pc_type": "ilu",
}
#: Nonlinear ones use Newton with an l2 line search (bt needs ~50 % more steps on the
#: normal-load scenes) and Eisenstat-Walker inexact linear solves.
NONLINEAR_DEFAULTS = {"snes_type": "newtonls", "snes_linesearch_type": "l2",
                      "snes_ksp_ew": "true", "snes_rtol": "1e-10", "snes_stol": "1e-12",
                      "ksp_rtol": "1e-8"}
LINEAR_DEFAULTS = {"snes_type": "ksponly", "ksp_rtol": "1e-12", "ksp_atol": "1e-13"}

#: The lattice multigrid's options: name -> (default, meaning).
FCM_OPTIONS = {
    "fcm_mg_max_levels": (20, "most multigrid levels (1: no coarsening)"),
    "fcm_mg_coarse_nodes": (2000, "stop coarsening once a level has at most this many nodes"),
    "fcm_mg_rediscretize_spacing": (0.5, "rediscretise coarse levels up to this spacing, "
                                         "Galerkin R A P beyond"),
    "fcm_mg_galerkin_cycles": (2, "coarse-level visits per visit of a level above a Galerkin "
                                  "level when the fine spacing is at most the rediscretise "
                                  "spacing (2: W-cycle there, 1: V-cycle)"),
    "fcm_grid_sequence": (1, "solve on lattices 2^N h, ..., 2h first, each starting the next"),
    "fcm_continuation_first_step": (0.1, "first load fraction tried when Newton fails at "
                                         "the full load"),
    "fcm_continuation_min_step": (1e-4, "give up when the load increment falls below this"),
    "fcm_continuation_steps": (60, "most Newton solves in a load continuation"),
    "fcm_continuation_newton_steps": (20, "most Newton steps of one continuation solve"),
}


@contextmanager
def solver_options(scene_options: dict[str, str], linear: bool) -> Iterator[set[str]]:
    """Insert the scene's options, then the defaults, where not already set; remove them after.

    Yields the names of the defaults inserted (so that "unused" warnings can leave them out).
    The command line, already in the database, wins over both; nothing leaks into a later
    run in the same process.
    """
    db = PETSc.Options()
    inserted: dict[str, str] = {}
    defaults = dict(COMMON_DEFAULTS, **(LINEAR_DEFAULTS if linear else NONLINEAR_DEFAULTS))
    for source in (scene_options, defaults):
        for name, value in source.items():
            if not db.hasName(name):
                db.setValue(name, value)
                inserted[name] = value
    try:
        yield {name for name in inserted if name not in scene_options}
    finally:
        for name in inserted:
            db.delValue(name)


def fcm_option(name: str) -> float:
    """Value of one of :data:`FCM_OPTIONS` (from the database, else its default)."""
    default = FCM_OPTIONS[name][0]
    db = PETSc.Options()
    if isinstance(default, int):
        return db.getInt(name, default)
    return db.getReal(name, default)


def options_in_force() -> dict[str, str]:
    """Every option in the database now."""
    return {k: str(v) for k, v in PETSc.Options().getAll().items()}


def unused_options() -> list[str] | None:
    """Names of options in the database that nothing has queried, or None if unknown.

    petsc4py 3.18 does not wrap ``PetscOptionsUsed``; it is called through ctypes from the
    PETSc library this process has loaded (found in ``/proc/self/maps``).
    """
    used = _petsc_options_used()
    if used is None:
        return None
    flags = {}
    for name in PETSc.Options().getAll():
        flag = ctypes.c_int(0)
        used(None, name.encode(), ctypes.byref(flag))
        flags[name] = bool(flag.value)
    return sorted(name for name, was_used in flags.items() if not was_used)


def _petsc_options_used():
    try:
        with open("/proc/self/maps") as maps:
            paths = sorted({line.split()[-1] for line in maps if "libpetsc" in line})
        func = ctypes.CDLL(paths[0]).PetscOptionsUsed
    except (OSError, IndexError, AttributeError):
        return None
    func.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.POINTER(ctypes.c_int)]
    func.restype = ctypes.c_int
    return func
