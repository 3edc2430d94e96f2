"""Where a result came from and what it ran on: the commit of the code, the memory free, the
ranks sharing a node."""
from __future__ import annotations

import subprocess
from pathlib import Path


def git_commit() -> str:
    """The commit of this checkout, with ``-dirty`` when the package's files differ from it;
    ``unknown`` outside a git checkout or without git."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=10)
        dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--", "."],
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    commit = out.stdout.strip()
    return (commit + ("-dirty" if dirty else "")) if out.returncode == 0 and commit else "unknown"


def available_memory_bytes() -> int | None:
    """Memory this machine can still give out (Linux ``MemAvailable``), or None if unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def ranks_on_node(comm) -> int:
    """How many ranks of the mpi4py communicator ``comm`` share this rank's node (collective)."""
    from mpi4py import MPI
    node = comm.Split_type(MPI.COMM_TYPE_SHARED)
    try:
        return node.size
    finally:
        node.Free()
