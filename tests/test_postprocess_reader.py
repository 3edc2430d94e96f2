"""The output-file reader accepts the solver's layout and rejects broken files with one error type."""
from __future__ import annotations

import h5py
import numpy as np
import pytest

from postprocess import Load, OutputFileError, read_output
from postprocess.synthetic import write_response

LOAD = Load(x=5.0, force=1.0, angle=90.0, width=0.5)


@pytest.fixture
def good(tmp_path):
    return write_response(tmp_path / "run.h5", width=10.0, depth=4.0, spacing=0.5, loads=[LOAD])


def test_reads_a_good_file(good):
    out = read_output(good)
    assert (out.nz, out.nx) == (10, 21) == out.stress["zz"].shape
    assert out.P.shape == (10, 21, 6)
    assert out.loads == [LOAD]
    assert out.bottom == pytest.approx(9 * 0.5 * np.sqrt(3) / 2)   # arithmetic: round-off
    # isotropic background P_k = 1: σ_xx = σ_zz = 3, σ_xz = 0 (docs/model.md), to round-off
    assert out.background_stress == pytest.approx({"xx": 3.0, "xz": 0.0, "zz": 3.0})
    assert out.solver["converged"] and out.solver["residual_history"] == [1.0, 1e-12]


def _set_attr(name, value):
    def change(f):
        f.attrs[name] = value
    return change


def _delete(name, where=""):
    def change(f):
        del (f[where].attrs if where else f.attrs)[name]
    return change


def _delete_dataset(name):
    def change(f):
        del f[name]
    return change


def _replace_dataset(name, shape):
    def change(f):
        del f[name]
        f[name] = np.zeros(shape)
    return change


def _scene(edit):
    def change(f):
        f.attrs["scene"] = edit(f.attrs["scene"])
    return change


BREAKAGES = {
    "not complete": (_set_attr("complete", False), "incomplete"),
    "complete missing": (_delete("complete"), "incomplete"),
    "unknown schema": (_set_attr("schema_version", 2), "unknown schema_version 2"),
    "missing attribute": (_delete("spacing"), "missing root attribute(s) spacing"),
    "missing dataset": (_delete_dataset("stress/zz"), "missing dataset(s) stress/zz"),
    "missing residuals": (_delete_dataset("solver/residual_history"), "solver/residual_history"),
    "missing solver attribute": (_delete("converged", "solver"),
                                 "missing solver attribute(s) converged"),
    "P shape": (_replace_dataset("P", (10, 21, 5)), "dataset P has shape (10, 21, 5)"),
    "x shape": (_replace_dataset("x", (10, 20)), "dataset x has shape (10, 20)"),
    "nx disagrees": (_set_attr("nx", 22), "dataset P has shape (10, 21, 6), expected (10, 22, 6)"),
    "background shape": (_set_attr("background", np.ones(5)), "background shape (5,)"),
    "directions": (_set_attr("directions", -np.eye(6, 2)), "directions differ"),
    "scene not TOML": (_set_attr("scene", "[domain\nwidth = "), "scene attribute is not valid TOML"),
    "no lateral": (_scene(lambda s: s.replace('lateral = "open"', "")), "domain.lateral"),
    "load lacks angle": (_scene(lambda s: s.replace("angle = 90.0", "")), "load 1 lacks numeric angle"),
    "not the lattice": (_replace_dataset("z", (10, 21)), "not the triangular lattice"),
}


@pytest.mark.parametrize("change, message", BREAKAGES.values(), ids=BREAKAGES.keys())
def test_rejects_broken_layout(good, change, message):
    with h5py.File(good, "r+") as f:
        change(f)
    with pytest.raises(OutputFileError) as caught:
        read_output(good)
    text = str(caught.value)
    assert text.startswith(f"{good}: ") and message in text and "\n" not in text


def test_rejects_missing_and_non_hdf5_files(tmp_path):
    with pytest.raises(OutputFileError, match="no such file"):
        read_output(tmp_path / "absent.h5")
    text = tmp_path / "notes.h5"
    text.write_text("not HDF5\n")
    with pytest.raises(OutputFileError, match="not a readable HDF5 file"):
        read_output(text)


def test_the_readers_loads_and_errors_are_the_packages():
    """postprocess keeps no twin of the scene's Load, and a bad file is an FcmError (exit 2)."""
    import postprocess
    from fcm_petsc import scene
    from fcm_petsc.errors import FcmError, UsageError
    assert postprocess.Load is scene.Load
    assert issubclass(postprocess.OutputFileError, UsageError)
    assert issubclass(postprocess.OutputFileError, FcmError)
    assert postprocess.OutputFileError.exit_status == 2
