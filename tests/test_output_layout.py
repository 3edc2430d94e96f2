"""The output layout is one contract: files written before a change still read, files written
after it have the same layout, and ``docs/output.md`` states what the code writes."""
from __future__ import annotations

import dataclasses
import json
import math
import re
import shutil
import tomllib
from pathlib import Path

import h5py
import numpy as np
import pytest

from conftest import ROOT, fcm_run
from schema1_readback import DATA, FIXTURES, STRICTER, readback, reference

from fcm_petsc.files import header, layout
from fcm_petsc.scene import SceneError, scene_from_dict
from postprocess import read_output
from postprocess.synthetic import write_response

#: What the layout gained since the schema-1 fixtures were written (optional entries, so the
#: fixtures still read): the bottom and inactive nodes of walled boxes, and the whole-solve
#: record of every grid-sequencing lattice.
ADDED_SINCE_FIXTURES = {"@bottom", "@inactive_nodes",
                        "solver@levels", "solver@newton_iterations_all_levels",
                        "solver@linear_iterations_all_levels", "solver@wall_seconds",
                        "solver/level_unknowns", "solver/level_newton_iterations",
                        "solver/level_linear_iterations", "solver/level_seconds",
                        "@inflow_state", "solver@surface_force", "solver@wall_force",
                        "solver/residual_solve", "@equations", "@grid"}
#: Scene keys a scene as solved states since the fixtures were written: (table, key).
SCENE_KEYS_SINCE_FIXTURES = {("domain", "bottom"), ("domain", "boundary"), ("model", "equations")}
#: Root attributes that say when, how and by what the file was made, not what it holds.
PROVENANCE = {"created", "command_line", "git_commit", "initial_guess", "fcm_petsc_version",
              "petsc_version", "petsc4py_version", "mpi4py_version", "h5py_version",
              "numpy_version", "petsc_options", "hdf5_driver"}


def _tree(f: h5py.File) -> dict[str, tuple]:
    """Every dataset's shape and dtype, every attribute's Python type and array shape."""
    items: dict[str, tuple] = {}
    f.visititems(lambda name, obj: items.__setitem__(name, (obj.shape, obj.dtype.str))
                 if isinstance(obj, h5py.Dataset) else None)
    for where in ("", layout.SOLVER):
        for name, value in f[where or "/"].attrs.items():
            items[f"{where}@{name}"] = (type(layout.plain(value)), np.shape(value))
    return items


@pytest.mark.parametrize("name", FIXTURES)
def test_files_written_before_the_layout_module_read_as_they_did(name):
    """``read_output`` and ``initial.from_file`` give exactly what they gave at 57908a2."""
    arrays, values = readback(name)
    expected_arrays, expected_values = reference(name)
    assert arrays.keys() == expected_arrays.keys()
    for key, expected in expected_arrays.items():
        # the same bytes read by the same arithmetic: equal, not close
        assert np.array_equal(arrays[key], expected, equal_nan=True), key
    assert json.loads(json.dumps(values)) == expected_values
    nz, nx, _ = arrays["guess_same"].shape
    assert arrays["guess_finer"].shape[0] == 2 * nz - 1     # the twice-finer lattice


def test_a_stored_scene_is_read_without_todays_scene_checks():
    """A file whose stored scene today's reader refuses (unknown keys) reads as the file it
    was made from: the same arrays, statistics and provenance, its scene table as stored."""
    with h5py.File(DATA / f"{STRICTER}.h5") as f:
        table = tomllib.loads(layout.plain(f.attrs["scene"]))
    with pytest.raises(SceneError, match="unknown key"):
        scene_from_dict(table)
    arrays, values = readback(STRICTER)
    expected_arrays, expected_values = reference("schema1-normal")
    for key, expected in expected_arrays.items():
        assert np.array_equal(arrays[key], expected, equal_nan=True), key
    assert values["scene"] == table and values["loads"] == expected_values["loads"]
    assert {k: v for k, v in values.items() if k != "scene"} == \
        {k: v for k, v in expected_values.items() if k != "scene"}
    out = read_output(DATA / f"{STRICTER}.h5")
    assert out.loads[0].direction == (0.0, 1.0) and out.periodic is False


@pytest.mark.mpi
@pytest.mark.parametrize("name", FIXTURES)
def test_a_file_written_now_has_the_layout_of_one_written_before(name, tmp_path):
    """The same scene on the same two ranks: the same datasets and attributes, in the same
    types and shapes; the same lattice; the same solution to solver tolerance; the same
    sidecars."""
    out = tmp_path / f"{name}.h5"
    r = fcm_run([DATA / f"{name}.toml", "-o", out], nprocs=2)
    assert r.returncode == 0, r.stderr
    old_path = DATA / f"{name}.h5"
    with h5py.File(old_path) as old, h5py.File(out) as new:
        tree_new, tree_old = _tree(new), _tree(old)
        assert tree_new.keys() - tree_old.keys() == ADDED_SINCE_FIXTURES
        assert {k: tree_new[k] for k in tree_old} == tree_old
        for key in old.attrs.keys() - PROVENANCE - {"scene"}:
            if np.asarray(old.attrs[key]).dtype.kind == "f":
                # computed numbers: the fixtures' directions are numpy's cos and sin of k·60°
                # (vectorised kernels, an ulp off on some CPUs), the model's now the exact
                # values rounded once; they differ by at most 3.3e-16
                assert np.allclose(new.attrs[key], old.attrs[key], rtol=0.0, atol=4e-16), key
            else:
                assert np.array_equal(new.attrs[key], old.attrs[key]), key
        assert np.array_equal(new["x"], old["x"]) and np.array_equal(new["z"], old["z"])
    before, now = read_output(old_path), read_output(out)
    scene_now = {table: {k: v for k, v in keys.items()
                         if (table, k) not in SCENE_KEYS_SINCE_FIXTURES}
                 if isinstance(keys, dict) else keys for table, keys in now.scene.items()}
    assert scene_now == before.scene
    root_added = {k.lstrip("@") for k in ADDED_SINCE_FIXTURES if k.startswith("@")}
    assert now.provenance.keys() - root_added == before.provenance.keys()
    assert now.solver.keys() >= before.solver.keys()
    # Both solves converged to |F| < 1e-12 on a lattice of 1000 unknowns whose Jacobian is well
    # conditioned (an M-matrix-like transport operator): solutions agree far below 1e-9.
    scale = np.max(np.abs(before.P))
    assert np.max(np.abs(now.P - before.P)) <= 1e-9 * scale
    for key in layout.STRESS_COMPONENTS:
        assert np.max(np.abs(now.stress[key] - before.stress[key])) <= 1e-9 * scale
    side_old, side_new = layout.sidecar_paths(old_path), layout.sidecar_paths(out)
    assert side_new["xmf"].read_text() == side_old["xmf"].read_text()
    summary_old = json.loads(side_old["json"].read_text())
    summary_new = json.loads(side_new["json"].read_text())
    added = {k.split("@")[1] for k in ADDED_SINCE_FIXTURES if k.startswith("solver@")}
    assert [k for k in summary_new if k not in added] == list(summary_old)
    assert {k: type(summary_new[k]) for k in summary_old} == {k: type(v) for k, v in
                                                             summary_old.items()}


@pytest.mark.parametrize("name", FIXTURES)
def test_the_layout_tables_name_everything_fcm_run_writes(name):
    with h5py.File(DATA / f"{name}.h5") as f:
        datasets: list[str] = []
        f.visititems(lambda path, obj: datasets.append(path)
                     if isinstance(obj, h5py.Dataset) else None)
        # the fixtures predate ADDED_SINCE_FIXTURES; everything else they hold is in the tables
        # (but for the fields only the large-scale equations write)
        added = {k.replace("@", "/").split("/")[-1] for k in ADDED_SINCE_FIXTURES}
        optional = {e.name for e in layout.OPTIONAL_FIELDS}
        assert sorted(datasets) == sorted(e.name for e in layout.DATASETS
                                          if e.name.split("/")[-1] not in added
                                          and e.name not in optional)
        assert sorted(f.attrs) == sorted(e.name for e in layout.ROOT if e.name not in added)
        assert sorted(f[layout.SOLVER].attrs) == sorted(e.name for e in layout.SOLVER_ATTRIBUTES
                                                        if e.name not in added)
        nz, nx = int(f.attrs["nz"]), int(f.attrs["nx"])
        for e in (e for e in layout.DATASETS if e.name in f):
            assert e.expected_shape(nz, nx) in (None, f[e.name].shape), e.name
            assert f[e.name].dtype == np.dtype(e.kind), e.name


def test_synthetic_files_have_the_whole_layout(tmp_path):
    path = write_response(tmp_path / "s.h5", width=6.0, depth=3.0, spacing=0.5)
    with h5py.File(path) as synthetic, h5py.File(DATA / f"{FIXTURES[0]}.h5") as real:
        assert _tree(synthetic).keys() == _tree(real).keys() | ADDED_SINCE_FIXTURES
        stored = header.check(synthetic)
    assert (stored.nz, stored.nx) == (8, 13) and stored.scene.model.linearize


def test_initial_guess_reader_refuses_an_incomplete_file(tmp_path):
    from fcm_petsc.chains.initial import InitialGuessError, from_file
    path = tmp_path / "cut.h5"
    shutil.copy(DATA / f"{FIXTURES[0]}.h5", path)
    with h5py.File(path, "r+") as f:
        f.attrs[layout.COMPLETE] = False
    with pytest.raises(InitialGuessError, match=f"^{re.escape(str(path))}: .*incomplete: root"):
        from_file(path, problem=None)


def test_docs_page_has_the_tables_of_the_code():
    page = (ROOT / "docs" / "output.md").read_text()
    assert layout.replace_generated(page) == page, \
        "docs/output.md is stale: run python -m fcm_petsc.files.layout --markdown docs/output.md"


def test_plain_gives_builtin_values():
    @dataclasses.dataclass
    class Record:
        a: np.ndarray
        b: tuple

    value = {"r": Record(np.arange(3.0).reshape(1, 3), (np.int64(2), b"text")),
             1: np.float64(math.nan), "flag": np.bool_(True), "x": np.asarray(2.5)}
    expected = {"r": {"a": [[0.0, 1.0, 2.0]], "b": [2, "text"]}, "1": math.nan, "flag": True,
                "x": 2.5}
    got = layout.plain(value)
    assert json.dumps(got) == json.dumps(expected)   # same values and built-in types
    assert type(got["r"]["b"][0]) is int and type(got["flag"]) is bool
    assert layout.plain(value, strict_json=True)["1"] is None
    assert layout.plain([math.inf, -math.inf], strict_json=True) == [None, None]


@pytest.mark.mpi
def test_the_solver_record_accounts_for_every_lattice(write_scene, tmp_path):
    """With grid sequencing (two coarser lattices), the all-level counts are the sums over the
    per-lattice series, whose last entry is the fine lattice's own record."""
    out = tmp_path / "gs.h5"
    scene = write_scene(width=20.0, depth=10.0, spacing=0.25, loads=((10.0, 1.0, 90.0, 1.0),),
                        solver={"fcm_grid_sequence": 2})
    r = fcm_run([scene, "-o", out], nprocs=2)
    assert r.returncode == 0, r.stderr
    with h5py.File(out) as f:
        g = f[layout.SOLVER]
        unknowns, newton = g["level_unknowns"][()], g["level_newton_iterations"][()]
        linear, seconds = g["level_linear_iterations"][()], g["level_seconds"][()]
        assert int(g.attrs["levels"]) == len(unknowns) == 3
        assert list(unknowns) == sorted(unknowns) and unknowns[-1] == g.attrs["unknowns"]
        assert newton[-1] == g.attrs["newton_iterations"]
        assert linear[-1] == g.attrs["linear_iterations"]
        assert newton.sum() == g.attrs["newton_iterations_all_levels"]
        assert linear.sum() == g.attrs["linear_iterations_all_levels"]
        # the whole solve contains each lattice's own set-up and solve (plus the interpolation
        # and clean-up between them): an accounting identity, not a timing
        assert 0 < seconds.sum() <= g.attrs["wall_seconds"]
    assert "all 3 lattices: " in r.stdout
