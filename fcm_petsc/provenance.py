"""Where a result came from: the commit of the code that produced it."""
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
