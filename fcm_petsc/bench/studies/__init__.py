"""The studies, one module each.  Each ``run(bench)`` is collective over the bench's
communicator, prints its progress, and writes ``<study>.csv`` (every number), ``<study>.md``
(the table) and ``<study>.png`` on rank 0.  Shared code: :mod:`.context` (the bench context,
skips, repeats) and :mod:`.ladder` (the ladder of spacings).

Importing this package does not load PETSc; :func:`run` imports the study's module.
"""
from __future__ import annotations

import importlib

#: The studies in the order ``fcm-bench all`` runs them.
STUDIES = ("accuracy", "workprecision", "solvers", "workunits", "iterations", "parallel",
           "domain")


def run(study: str, bench) -> list[dict]:
    """Run ``study`` (one of `STUDIES`) with the bench context ``bench``; its rows."""
    if study not in STUDIES:
        raise ValueError(f"unknown study {study!r}; expected one of {', '.join(STUDIES)}")
    return importlib.import_module(f".{study}", __name__).run(bench)
