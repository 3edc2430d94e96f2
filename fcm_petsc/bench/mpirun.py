"""Running ``fcm-bench`` again under ``mpirun`` (a study that needs more ranks than it has)."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from typing import Callable

from .cli import OWN_WITH_VALUE

#: Open MPI refuses root and oversubscription without these; one thread per rank.
MPI_ENV = {"OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
           "OMPI_MCA_rmaps_base_oversubscribe": "1", "OMP_NUM_THREADS": "1"}


def relaunch(study: str, ranks: int, argv: list[str], petsc_argv: list[str],
             echo: Callable[[str], None]) -> int | None:
    """Run ``fcm-bench STUDY`` under ``mpirun -n RANKS`` with this invocation's own flags and
    PETSc options; its exit status, or None when there is no ``mpirun``."""
    mpirun = shutil.which("mpirun") or shutil.which("mpiexec")
    if mpirun is None:
        return None
    cmd = [mpirun, "-n", str(ranks), sys.executable, "-m", "fcm_petsc.bench", study,
           *own_flags(argv), *petsc_argv]
    env = dict(os.environ)
    for k, v in MPI_ENV.items():
        env.setdefault(k, v)
    echo(f"{study}: this process has 1 rank; running the study under: " + " ".join(cmd))
    sys.stdout.flush()
    return subprocess.run(cmd, env=env).returncode


def own_flags(argv: list[str]) -> list[str]:
    """The ``--`` flags of ``argv`` with their values (no study names, no PETSc options)."""
    flags, value_next = [], False
    for a in argv:
        if value_next:
            flags.append(a)
            value_next = False
        elif a.startswith("--"):
            flags.append(a)
            value_next = "=" not in a and a in OWN_WITH_VALUE
    return flags
