"""``fcm-run`` as a user meets it: exit statuses, messages, files written or not."""
import json

import h5py
import numpy as np
import pytest

from conftest import fcm_run


def test_converged_run_writes_complete_files(write_scene, tmp_path):
    scene = write_scene(width=10.0, depth=5.0)
    r = fcm_run([scene, "-o", tmp_path / "out.h5"])
    assert r.returncode == 0, r.stderr
    assert "step  1" in r.stdout and "converged" in r.stdout
    with h5py.File(tmp_path / "out.h5") as f:
        nz, nx = f.attrs["nz"], f.attrs["nx"]
        assert f["P"].shape == (nz, nx, 6) and f["x"].shape == (nz, nx)
        for c in ("xx", "xz", "zz"):
            assert f[f"stress/{c}"].shape == (nz, nx)
        assert f.attrs["complete"] and f.attrs["schema_version"] == 1
        assert "[domain]" in f.attrs["scene"] and "snes_type" in f.attrs["petsc_options"]
        assert f.attrs["directions"].shape == (6, 2)
        g = f["solver"]
        assert g.attrs["converged"] and g.attrs["physical"]
        assert g.attrs["newton_iterations"] >= 2 and g.attrs["min_density"] > 0
        assert len(g["residual_history"]) == g.attrs["newton_iterations"] + 1
        P = f["P"][...]
        szz = f["stress/zz"][...]
    n = f_directions()
    # σ_zz = Σ_k P_k n_kz²: the same six-term sum, round-off only (measured 0)
    assert np.allclose(szz, P @ (n[:, 1] ** 2), rtol=1e-14, atol=0)
    summary = json.loads((tmp_path / "out.json").read_text())
    assert summary["converged"] and summary["unknowns"] == P.size
    assert not list(tmp_path.glob(".*partial*"))


def f_directions():
    from fcm_petsc.physics.model import DIRECTIONS
    return DIRECTIONS


@pytest.mark.parametrize("effects, linearize, status", [
    (("splitting", "merging"), True, 0),
    # splitting alone around the zero background has no non-negative steady state (see
    # test_negative_densities_exit_3_and_keep_the_file_marked): exit 3, the file kept
    (("splitting",), False, 3)])
def test_linear_scene_is_one_linear_solve(write_scene, tmp_path, effects, linearize, status):
    bg = "[0, 0, 0, 0, 0, 0]" if effects == ("splitting",) else None
    scene = write_scene(effects=effects, linearize=linearize, background=bg,
                        width=4.0, depth=1.0, loads=((2.0, 0.01, 90.0, 0.5),))
    r = fcm_run([scene, "-o", tmp_path / "lin.h5"])
    assert r.returncode == status, r.stderr
    assert "one linear solve" in r.stdout
    with h5py.File(tmp_path / "lin.h5") as f:
        g = f["solver"].attrs
        assert g["linear_problem"] and g["jacobian_evaluations"] == 1
        assert g["newton_iterations"] == 1


def test_bad_scene_exits_2_with_one_line_and_writes_nothing(write_scene, tmp_path):
    scene = write_scene(spacing=-1.0)
    r = fcm_run([scene, "-o", tmp_path / "bad.h5"])
    assert r.returncode == 2
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert len(lines) == 1 and "spacing" in lines[0] and "Traceback" not in r.stderr
    assert not list(tmp_path.glob("bad*"))


def test_existing_output_is_kept_without_overwrite(write_scene, tmp_path):
    scene = write_scene()
    out = tmp_path / "keep.h5"
    out.write_bytes(b"precious")
    r = fcm_run([scene, "-o", out])
    assert r.returncode == 2 and "--overwrite" in r.stderr
    assert out.read_bytes() == b"precious"


def test_missing_output_directory_exits_5(write_scene, tmp_path):
    r = fcm_run([write_scene(), "-o", tmp_path / "nowhere" / "x.h5"])
    assert r.returncode == 5 and "does not exist" in r.stderr


def test_not_converged_exits_4_and_leaves_no_file(write_scene, tmp_path):
    r = fcm_run([write_scene(), "-o", tmp_path / "nc.h5", "-snes_max_it", "1"])
    assert r.returncode == 4
    assert "DIVERGED_MAX_IT" in r.stderr and "last residual" in r.stderr
    assert not list(tmp_path.glob("nc*")) and not list(tmp_path.glob(".nc*"))


def test_negative_densities_exit_3_and_keep_the_file_marked(write_scene, tmp_path):
    """Splitting alone around the zero background has no non-negative steady state."""
    scene = write_scene(effects=("splitting",), width=10.0, depth=5.0)
    r = fcm_run([scene, "-o", tmp_path / "neg.h5"])
    assert r.returncode == 3
    assert "negative chain density" in r.stderr and "chain" in r.stderr
    with h5py.File(tmp_path / "neg.h5") as f:
        assert not f["solver"].attrs["physical"]
        assert f["solver"].attrs["min_density"] < 0
        assert f["P"][...].min() == f["solver"].attrs["min_density"]    # one of its values


def test_unused_option_is_named_and_the_run_goes_on(write_scene, tmp_path):
    r = fcm_run([write_scene(), "-o", tmp_path / "w.h5", "-ksp_rtoll", "1e-3"])
    assert r.returncode == 0
    assert "-ksp_rtoll" in r.stdout + r.stderr


def test_command_line_beats_scene_options(write_scene, tmp_path):
    scene = write_scene(solver={"snes_max_it": 1})
    assert fcm_run([scene, "-o", tmp_path / "a.h5"]).returncode == 4
    r = fcm_run([scene, "-o", tmp_path / "b.h5", "-snes_max_it", "50"])
    assert r.returncode == 0, r.stderr


def test_xdmf_sidecar_opens_in_vtk_with_the_fields(write_scene, tmp_path):
    import vtk   # the reader ParaView uses (XDMF2); installed by make setup
    from vtk.util.numpy_support import vtk_to_numpy
    assert fcm_run([write_scene(), "-o", tmp_path / "v.h5"]).returncode == 0
    reader = vtk.vtkXdmfReader()
    reader.SetFileName(str(tmp_path / "v.xmf"))
    reader.Update()
    grid = reader.GetOutputDataObject(0)
    with h5py.File(tmp_path / "v.h5") as f:
        P, x = f["P"][...], f["x"][...]
        szz = f["stress/zz"][...]
    assert grid.GetNumberOfPoints() == x.size
    pd = grid.GetPointData()
    # VTK reads the file's float64 datasets through the sidecar: the same numbers, bit for bit
    for k in range(6):
        assert np.array_equal(vtk_to_numpy(pd.GetArray(f"P{k}")), P[..., k].ravel())
    assert np.array_equal(vtk_to_numpy(pd.GetArray("stress_zz")), szz.ravel())
    pts = vtk_to_numpy(grid.GetPoints().GetData())
    assert np.array_equal(pts[:, 0], x.ravel())


def test_own_arguments_and_petsc_options_are_told_apart():
    from fcm_petsc.app.cli import split_arguments
    own, petsc = split_arguments(["-snes_monitor", "s.toml", "-o", "x.h5", "-ksp_type", "gmres",
                                  "--overwrite", "-options_left", "--initial-guess=a.h5"])
    assert own == ["s.toml", "-o", "x.h5", "--overwrite", "--initial-guess=a.h5"]
    assert petsc == ["-snes_monitor", "-ksp_type", "gmres", "-options_left"]
