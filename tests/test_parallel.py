"""One code, serial and parallel: the same scene on 1 and 2 ranks gives the same fields.

Solved to tight tolerances (-snes_rtol 1e-12) the two runs differ only by round-off and the
different (block-Jacobi) smoothing on two ranks, i.e. by the solver tolerance times the
operator's condition number: asserted at 1e-10 relative (measured <= 1.5e-15).
tests/mpi compares the ranks in process, with lattices split between rows too.
"""
import h5py
import numpy as np
import pytest

from conftest import fcm_run

TIGHT = ["-snes_rtol", "1e-12", "-snes_atol", "1e-13"]


@pytest.mark.mpi
@pytest.mark.parametrize("lateral, angle", [("open", 90.0), ("open", 70.0), ("periodic", 90.0)])
def test_one_and_two_ranks_agree(write_scene, tmp_path, lateral, angle):
    scene = write_scene(width=12.0, depth=6.0, spacing=0.25, lateral=lateral,
                        loads=((5.0, 1.0, angle, 1.0),))
    fields = []
    for n in (1, 2):
        out = tmp_path / f"r{n}.h5"
        r = fcm_run([scene, "-o", out, *TIGHT], nprocs=n)
        assert r.returncode == 0, r.stderr
        with h5py.File(out) as f:
            assert f.attrs["mpi_size"] == n
            if n == 2:
                assert f.attrs["hdf5_driver"] == "mpio"   # parallel h5py, each rank its block
            fields.append(f["P"][...])
    assert np.max(np.abs(fields[0] - fields[1])) <= 1e-10 * np.max(np.abs(fields[0]))


@pytest.mark.mpi
def test_bad_scene_on_two_ranks_exits_2_once(write_scene, tmp_path):
    r = fcm_run([write_scene(spacing=0.0), "-o", tmp_path / "x.h5"], nprocs=2)
    assert r.returncode == 2
    assert r.stderr.count("fcm-run: error") == 1 and "Traceback" not in r.stderr
