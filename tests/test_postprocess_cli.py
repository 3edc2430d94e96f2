"""The ``fcm-post`` command: figures and summary for good input, one line and status 2 for bad."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from postprocess import FLAMANT_WIDTH_FACTOR, Load, flamant_stress
from postprocess.cli import main
from postprocess.synthetic import write_response

REPO = Path(__file__).resolve().parents[1]
MAX_PNG_BYTES = 150_000


def flamant_from_above(load: Load):
    def response(x, z):
        return flamant_stress(x, z + 1.0, load.x, load.force, load.angle)
    return response


def gaussian(load: Load):
    def response(x, z):
        s = 1.0 + 0.3 * z
        g = load.force * np.exp(-0.5 * ((x - load.x) / s) ** 2) / (math.sqrt(2 * math.pi) * s)
        fx, fz = load.direction
        return {"xx": 0 * x, "xz": fx * g, "zz": fz * g}
    return response


def write(directory: Path, name: str, width: float, depth: float, loads, response=None) -> Path:
    return write_response(directory / f"{name}.h5", width=width, depth=depth, spacing=0.25,
                          loads=loads, response=response)


@pytest.fixture
def runs(tmp_path):
    """A deep run and one half as deep and wide (layers, domain size), a tilted run, and a joint run
    with its single-load runs and a run without loads (superposition)."""
    d = tmp_path / "runs"
    d.mkdir()
    deep, shallow = Load(20.0, 1.0, 90.0, 0.0), Load(10.0, 1.0, 90.0, 0.0)
    tilted = Load(15.0, 1.0, 60.0, 0.0)
    a, b = Load(8.0, 1.0, 90.0, 1.0), Load(14.0, 0.5, 90.0, 1.0)
    both = lambda x, z: {k: gaussian(a)(x, z)[k] + gaussian(b)(x, z)[k] for k in ("xx", "xz", "zz")}
    return [write(d, "deep", 40.0, 16.0, [deep], flamant_from_above(deep)),
            write(d, "shallow", 20.0, 8.0, [shallow], flamant_from_above(shallow)),
            write(d, "tilted", 30.0, 10.0, [tilted], flamant_from_above(tilted)),
            write(d, "joint", 22.0, 6.0, [a, b], both),
            write(d, "a", 22.0, 6.0, [a], gaussian(a)),
            write(d, "b", 22.0, 6.0, [b], gaussian(b)),
            write(d, "none", 22.0, 6.0, [])]


def _no_nan(text):
    raise AssertionError(f"{text} in summary.json")


def test_cli_writes_summary_and_figures(runs, tmp_path, capsys):
    out = tmp_path / "post"
    assert main([str(p) for p in runs] + ["--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text(), parse_constant=_no_nan)
    printed = capsys.readouterr().out
    assert "width fit" in printed and "superposition" in printed and "base of layers" in printed

    deep = summary["files"]["deep"]
    assert len(deep["depth_planes"]["levels"]) == 6 and max(deep["depth_planes"]["levels"]) < 16.0
    # Flamant fixture: slope 1.287 within 0.5 % (see test_postprocess_profiles)
    assert deep["depth_planes"]["fit"]["slope"] == pytest.approx(FLAMANT_WIDTH_FACTOR, rel=5e-3)
    assert deep["depth_planes"]["elastic_fit"]["slope"] == pytest.approx(FLAMANT_WIDTH_FACTOR, rel=5e-3)
    assert len(deep["force_balance"]["normal"]) == deep["nz"]
    assert deep["force_planes"] is None and summary["files"]["tilted"]["force_planes"]["angle"] == 60.0
    assert summary["files"]["none"]["depth_planes"] is None

    sup, = summary["superposition"]
    assert (sup["joint"], sup["singles"], sup["background"]) == ("joint", ["a", "b"], "none")
    assert all(check["ratio"] < 1e-12 for check in sup["checks"])  # linear fixture, round-off only
    layers, = summary["layers"]
    assert layers["files"] == ["shallow", "deep"]
    size, = summary["domain_size"]
    assert (size["small"], size["large"]) == ("shallow", "deep")
    # same Flamant shape relative to the load in both domains: only round-off differs
    assert all(change["relative_max"] < 1e-12 for change in size["changes"])

    assert set(summary["figures"]) == {
        "deep_depths.png", "shallow_depths.png", "tilted_depths.png", "tilted_force_planes.png",
        "joint_depths.png", "a_depths.png", "b_depths.png", "joint_superposition.png",
        "layers_shallow.png"}
    for name in summary["figures"]:
        assert 10_000 < (out / name).stat().st_size < MAX_PNG_BYTES


def test_cli_skips_depths_below_the_bottom_with_a_note(runs, tmp_path, capsys):
    assert main([str(runs[0]), "--depths", "3", "30", "--out", str(tmp_path / "post")]) == 0
    summary = json.loads((tmp_path / "post" / "summary.json").read_text())
    assert summary["files"]["deep"]["depth_planes"]["levels"] == [3.0]
    assert "depths outside" in capsys.readouterr().err


def _one_error_line(err: str, *fragments: str) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fcm-post: error: "), err
    assert all(f in lines[0] for f in fragments), err


def test_cli_missing_file_exits_2_with_one_line(tmp_path, capsys):
    missing = tmp_path / "absent.h5"
    assert main([str(missing), "--out", str(tmp_path / "post")]) == 2
    _one_error_line(capsys.readouterr().err, str(missing), "no such file")
    assert not (tmp_path / "post").exists()


def test_cli_bad_layout_exits_2_with_one_line(runs, tmp_path, capsys):
    with h5py.File(runs[0], "r+") as f:
        f.attrs["complete"] = False
    assert main([str(runs[0]), "--out", str(tmp_path / "post")]) == 2
    _one_error_line(capsys.readouterr().err, str(runs[0]), "incomplete")


def test_cli_bad_option_exits_2_with_one_line(capsys):
    assert main(["run.h5", "--depths", "deep"]) == 2
    _one_error_line(capsys.readouterr().err, "--depths")


def test_postprocessing_imports_no_petsc_mpi_or_scipy():
    code = ("import sys, postprocess, postprocess.cli, postprocess.figures; "
            "print(sorted({'petsc4py', 'mpi4py', 'scipy'} & set(sys.modules)))")
    done = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True,
                          timeout=60)
    assert done.stdout.strip() == "[]", done.stderr


def test_python_dash_m_runs_the_command(tmp_path):
    missing = tmp_path / "absent.h5"
    done = subprocess.run([sys.executable, "-m", "postprocess", str(missing)], cwd=REPO,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    _one_error_line(done.stderr, str(missing))
