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


# --- the reference (docs/fcm-post.md), the default planes, warnings, fits --------------------

def _documented_paths(summary: dict) -> set[str]:
    """The key paths of a summary.json in docs/fcm-post.md's notation (<label>, [], <series>,
    <stats>, <fit>), children of the file's own records (solver, provenance) left out."""
    from postprocess.reference import OPAQUE, SERIES_AT, SUMMARY_KEYS
    documented = {k for k, _ in SUMMARY_KEYS}
    found: set[str] = set()

    def walk(value, path: str) -> None:
        found.add(path)
        if path in OPAQUE:
            return
        if isinstance(value, list):
            for item in value:
                if isinstance(item, dict):
                    walk(item, path + "[]")
            return
        if not isinstance(value, dict):
            return
        for key, child in value.items():
            if path == "files":
                name = "files.<label>"
            elif path in SERIES_AT and f"{path}.{key}" not in documented:
                name = f"<series>.{key}"
            elif path in ("<series>.stats[]", "<series>.elastic_stats[]"):
                name = f"<stats>.{key}"
            elif path in ("<series>.fit", "<series>.elastic_fit"):
                name = f"<fit>.{key}"
            else:
                name = f"{path}.{key}" if path else key
            walk(child, name)

    walk(summary, "")
    found.discard("")
    found = {"<stats>" if p in ("<series>.stats[]", "<series>.elastic_stats[]") else p
             for p in found}
    return found


def test_every_summary_key_is_documented_and_every_documented_key_written(runs, tmp_path):
    from postprocess.reference import SUMMARY_KEYS
    out = tmp_path / "post"
    assert main([str(p) for p in runs] + ["--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    written = _documented_paths(summary) - {"<stats>", "layers[]", "superposition[]",
                                            "domain_size[]", "superposition[].checks[]",
                                            "domain_size[].changes[]", "files.<label>.loads[]"}
    documented = {k for k, _ in SUMMARY_KEYS}
    assert written - documented == set(), "keys fcm-post writes that docs/fcm-post.md leaves out"
    assert documented - written == set(), "keys docs/fcm-post.md names that fcm-post did not write"


def test_fcm_post_page_matches_the_code():
    from postprocess.reference import markdown
    page = (REPO / "docs" / "fcm-post.md").read_text()
    assert page == markdown(), "regenerate: python -m postprocess.reference --markdown > docs/fcm-post.md"


def test_printed_headers_are_the_documented_columns(runs, tmp_path, capsys):
    from postprocess.cli import HEADERS, ROW_HEADERS
    from postprocess.reference import COLUMNS
    documented = {c for c, _ in COLUMNS}
    assert set(HEADERS + ROW_HEADERS) <= documented
    assert main([str(runs[0]), "--out", str(tmp_path / "post")]) == 0
    printed = capsys.readouterr().out
    assert all(h in printed for h in HEADERS + ROW_HEADERS)


def test_help_has_an_example_and_the_grouping_rules_and_version_prints():
    done = subprocess.run([sys.executable, "-m", "postprocess", "--help"], cwd=REPO,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0
    for needle in ("examples:", "fcm-post runs/normal.h5", "superposition:", "layers:",
                   "domain size:", "--tolerance", "docs/fcm-post.md"):
        assert needle in done.stdout, needle
    from fcm_petsc.version import __version__
    done = subprocess.run([sys.executable, "-m", "postprocess", "--version"], cwd=REPO,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and done.stdout.strip() == f"fcm-post {__version__}"


def test_default_planes_follow_the_domain_rule(tmp_path):
    """The fixture's 40 x 16 box at spacing 0.25 (open sides, traction, isotropic): the rule
    trusts planes to 1 % down to the deepest row below that, and the default planes stop there."""
    from postprocess import read_output
    from postprocess.box import box_error, default_levels
    path = runs_one(tmp_path, 40.0, 16.0)
    out = read_output(path)
    chosen = default_levels(out)
    assert len(chosen.levels) == 6 and chosen.note == ""
    assert all(e < 0.01 for e in chosen.errors)
    deeper = [z for z in out.row_depths if z > max(chosen.levels) + 1e-9]
    assert deeper and box_error(out, deeper[0]) >= 0.01     # the next row is not trusted


def runs_one(directory: Path, width: float, depth: float, **kw) -> Path:
    load = Load(width / 2, 1.0, 90.0, 0.0)
    return write_response(directory / "one.h5", width=width, depth=depth, spacing=0.25,
                          loads=[load], response=flamant_from_above(load), **kw)


def test_a_named_plane_the_rule_does_not_trust_is_warned_about(tmp_path, capsys):
    path = runs_one(tmp_path, 40.0, 16.0)
    assert main([str(path), "--depths", "2", "14", "--out", str(tmp_path / "post")]) == 0
    err = capsys.readouterr().err
    warnings = [line for line in err.splitlines() if "warning" in line]
    # z = 14 in a 40 x 16 box: the rule estimates several per cent (depth 16 < 2 z)
    assert len(warnings) == 1 and "z = 14:" in warnings[0] and "box error at" in warnings[0]
    assert "would reach 1 %" in warnings[0]
    summary = json.loads((tmp_path / "post" / "summary.json").read_text())
    errors = summary["files"]["one"]["depth_planes"]["box_error"]
    assert errors[0] < 0.01 <= errors[1]


def test_without_the_rule_the_planes_lie_in_the_upper_third_with_a_note(tmp_path, capsys):
    path = runs_one(tmp_path, 40.0, 16.0, lateral="periodic")
    assert main([str(path), "--out", str(tmp_path / "post")]) == 0
    assert "the domain rule does not cover periodic sides" in capsys.readouterr().err
    summary = json.loads((tmp_path / "post" / "summary.json").read_text())
    planes = summary["files"]["one"]["depth_planes"]
    assert max(planes["levels"]) <= summary["files"]["one"]["depth"] / 3 + 0.01
    assert planes["box_error"] == [None] * 6


def test_fits_from_two_planes_report_no_r2_and_from_one_no_line(tmp_path, capsys):
    path = runs_one(tmp_path, 40.0, 16.0)
    assert main([str(path), "--depths", "2", "4", "--out", str(tmp_path / "two")]) == 0
    printed = capsys.readouterr().out
    assert "(through two planes: no R²)" in printed and "R² 1.0000" not in printed
    summary = json.loads((tmp_path / "two" / "summary.json").read_text())
    assert summary["files"]["one"]["depth_planes"]["fit"]["r2"] is None
    assert main([str(path), "--depths", "3", "--out", str(tmp_path / "one")]) == 0
    printed = capsys.readouterr().out
    assert "no line (1 plane with a width)" in printed and "nan" not in printed


def test_negative_intercepts_print_with_one_sign():
    from postprocess.cli import _fit
    from postprocess.profile_shape import fit_line
    text = _fit(fit_line([1.0, 2.0, 3.0], [-1.0, 0.0, 1.0]), "z")
    assert text.startswith("w½ = 1.0000 z − 2.0000") and "+ -" not in text


def test_figure_titles_name_the_load_the_box_and_the_spacing(tmp_path):
    from postprocess import read_output
    from postprocess.figures import describe_box, describe_loads
    out = read_output(runs_one(tmp_path, 40.0, 16.0))
    assert describe_loads(out.loads) == "load F = 1 at x = 20, α = 90°, width 0 λ"
    assert describe_box(out) == (f"40 × 16 λ (width × depth) at spacing 0.25: {out.nx} × "
                                 f"{out.nz} nodes (nx × nz)")
