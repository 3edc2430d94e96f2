"""fcm-petsc: stress in static granular matter with the six-direction Force Chain Model.

The solver modules import petsc4py, which must be initialised first; :func:`run` imports
them on first use, so ``import fcm_petsc`` stays cheap and never initialises PETSc.
"""
from __future__ import annotations

from .version import __version__

__all__ = ["__version__", "run"]


def run(*args, **kwargs):
    """Solve a scene and write its files: see :func:`fcm_petsc.app.runner.run`."""
    from .app.runner import run as _run
    return _run(*args, **kwargs)
