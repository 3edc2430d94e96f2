"""A run killed in the middle of a solve leaves nothing that looks complete and keeps what
the user had (a real signal to a real mpirun process group)."""
import os
import signal
import subprocess
import sys

import pytest

from conftest import MPI_ENV
from fcm_petsc.scene import load_scene


@pytest.mark.mpi
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_killed_run_leaves_the_old_file_untouched(write_scene, tmp_path, sig):
    # 1.4 M unknowns; the signal goes when the run's log says the fine lattice's solve has
    # begun (its output is written only after that solve, seconds later), not after a fixed
    # wait, which a fast machine outruns
    scene = write_scene(width=80.0, depth=40.0, spacing=0.125, loads=((40.0, 1.0, 90.0, 1.0),))
    out = tmp_path / "run.h5"
    out.write_bytes(b"the user's earlier result")
    cmd = ["mpirun", "-n", "2", sys.executable, "-m", "fcm_petsc.app.cli", str(scene), "-o", str(out),
           "--overwrite"]
    proc = subprocess.Popen(cmd, env=dict(os.environ, **MPI_ENV), stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True, start_new_session=True)
    nz, nx = load_scene(scene).domain.shape
    began = any(f"back on the {nx} × {nz} lattice" in line for line in proc.stdout)
    assert began and proc.poll() is None, "the run ended before its fine solve began"
    os.killpg(proc.pid, sig)
    proc.stdout.close()
    proc.wait(timeout=60)
    assert proc.returncode != 0
    assert out.read_bytes() == b"the user's earlier result"
    assert not out.with_suffix(".xmf").exists() and not out.with_suffix(".json").exists()
    leftovers = [p.name for p in tmp_path.iterdir() if p.name not in ("scene.toml", "run.h5")]
    assert all(".partial-" in name for name in leftovers), leftovers
