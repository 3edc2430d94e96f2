"""Every flag of fcm-run honoured or refused before the solve: double-dash PETSc options,
``-name=value``, near misses of fcm-run's own flags, options no PETSc object of the solve reads
(named with a near miss, refused with --strict), ``-help`` without solving."""
from __future__ import annotations

import re

import h5py
import pytest

from conftest import fcm_run, scene_text
from fcm_petsc.errors import UsageError
from fcm_petsc.solve.options import split_arguments


def _split(argv):
    return split_arguments(argv, ("-o", "--output", "--initial-guess"),
                           ("--overwrite", "--strict", "-h", "--help"),
                           lambda word: word.endswith(".toml"))


def test_double_dash_petsc_options_become_petscs_single_dash_form():
    own, petsc = _split(["s.toml", "--snes_rtol", "1e-8", "--ksp_view", "-o", "x.h5"])
    assert own == ["s.toml", "-o", "x.h5"] and petsc == ["-snes_rtol", "1e-8", "-ksp_view"]


def test_abbreviations_of_own_flags_are_the_flags():
    own, petsc = _split(["s.toml", "--over", "--out=x.h5", "--str"])
    assert own == ["s.toml", "--overwrite", "--output=x.h5", "--strict"] and petsc == []


@pytest.mark.parametrize("argv, message", [
    (["s.toml", "-snes_rtol=1e-8"],
     "-snes_rtol=1e-8: PETSc takes an option's value from the next word: write -snes_rtol 1e-8"),
    (["s.toml", "--snes_rtol=1e-8"],
     "--snes_rtol=1e-8: PETSc takes an option's value from the next word: write -snes_rtol 1e-8"),
    (["s.toml", "--overwite"], "unknown option --overwite: did you mean --overwrite?"),
    (["s.toml", "--initial_guess", "a.h5"],
     "unknown option --initial_guess: did you mean --initial-guess?"),
])
def test_what_petsc_would_keep_silently_is_refused_with_the_fix(argv, message):
    with pytest.raises(UsageError) as info:
        _split(argv)
    assert str(info.value) == message


def test_negative_numbers_are_values_not_options():
    assert _split(["s.toml", "-fcm_x", "-1"]) == (["s.toml"], ["-fcm_x", "-1"])


def _options_in(path) -> str:
    with h5py.File(path) as f:
        return f.attrs["petsc_options"]


def test_a_double_dash_option_is_honoured(write_scene, tmp_path):
    r = fcm_run([write_scene(), "-o", tmp_path / "d.h5", "--snes_rtol", "1e-7"])
    assert r.returncode == 0, r.stderr
    assert re.search(r"(^| )-snes_rtol 1e-7( |$)", _options_in(tmp_path / "d.h5"))
    assert "warning" not in r.stderr


def test_name_equals_value_exits_2_before_anything(write_scene, tmp_path):
    r = fcm_run([write_scene(), "-o", tmp_path / "e.h5", "-snes_rtol=1e-8"])
    assert r.returncode == 2
    assert r.stderr.splitlines() == ["fcm-run: error: -snes_rtol=1e-8: PETSc takes an option's "
                                     "value from the next word: write -snes_rtol 1e-8"]
    assert r.stdout == "" and not list(tmp_path.glob("e*"))


def test_an_unused_option_is_named_with_its_near_miss_before_the_solve(write_scene, tmp_path):
    r = fcm_run([write_scene(), "-o", tmp_path / "u.h5", "-ksp_rtoll", "1e-3"])
    assert r.returncode == 0, r.stderr
    lines = r.stderr.splitlines()
    assert lines == ["fcm-run: warning: -ksp_rtoll is read by no PETSc object of this solve "
                     "(did you mean -ksp_rtol?)"]


def test_strict_refuses_an_unused_option_before_the_solve(write_scene, tmp_path):
    r = fcm_run([write_scene(), "-o", tmp_path / "s.h5", "--strict", "-snes_max_itt", "3"])
    assert r.returncode == 2
    assert r.stderr.splitlines() == [
        "fcm-run: error: options no PETSc object of the solve reads (--strict): -snes_max_itt "
        "is read by no PETSc object of this solve (did you mean -snes_max_it?)"]
    assert "step" not in r.stdout and not list(tmp_path.glob("s.*"))


@pytest.mark.mpi
def test_strict_refuses_on_every_rank_alike(write_scene, tmp_path):
    r = fcm_run([write_scene(), "-o", tmp_path / "s.h5", "--strict", "-ksp_rtoll", "3"],
                nprocs=2)
    assert r.returncode == 2
    assert len([l for l in r.stderr.splitlines() if l.startswith("fcm-run: error:")]) == 1
    assert not list(tmp_path.glob("s.*"))


def test_options_the_solve_reads_late_or_under_prefixes_are_not_reported(write_scene, tmp_path):
    """Read only inside a solve (the multigrid's level smoothers, its Galerkin products, the
    grid-sequencing solves' fcm_coarse_ options, -snes_converged_reason at the end), or under a
    level number the throwaway hierarchy lacks: none of them is a typo."""
    scene = write_scene(width=20.0, depth=10.0, spacing=0.25)
    r = fcm_run([scene, "-o", tmp_path / "q.h5", "--strict", "-mg_levels_ksp_max_it", "3",
                 "-mg_levels_1_pc_sor_omega", "1.0", "-fcm_coarse_ksp_rtol", "1e-3",
                 "-matptap_via", "scalable", "-snes_converged_reason",
                 "-mg_coarse_pc_factor_mat_ordering_type", "nd"])
    assert r.returncode == 0, r.stderr
    assert "warning" not in r.stderr


def test_help_prints_the_listing_and_exits_without_solving(write_scene, tmp_path):
    r = fcm_run([write_scene(), "-o", tmp_path / "h.h5", "-help"])
    assert r.returncode == 0, r.stderr
    assert "  -snes_rtol <" in r.stdout and "fcm-petsc options:" in r.stdout
    assert "  step " not in r.stdout and not list(tmp_path.glob("h*"))


def test_help_without_a_scene_lists_the_readme_scenes_options(tmp_path):
    r = fcm_run(["-help"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "usage: fcm-run SCENE.toml" in r.stdout and "PETSc's options of the README's scene" \
        in r.stdout
    assert "  -ksp_type <now fgmres" in r.stdout and "  -fcm_coarse_snes_max_it <" in r.stdout
    assert "  -fcm_grid_sequence <now 1 : default 1>" in r.stdout
    assert list(tmp_path.iterdir()) == []


def test_no_scene_and_no_help_is_a_usage_error():
    r = fcm_run([])
    assert r.returncode == 2 and "the following argument is required: SCENE" in r.stderr
    assert len(r.stderr.splitlines()) == 1


def test_a_bad_petsc_type_is_refused_before_the_solve(write_scene, tmp_path):
    r = fcm_run([write_scene(), "-o", tmp_path / "t.h5", "-ksp_type", "fgmress"])
    assert r.returncode == 6
    assert "Unable to find requested KSP type fgmress" in r.stderr
    assert "step" not in r.stdout and not list(tmp_path.glob("t*"))


def test_a_coarse_option_without_grid_sequencing_says_why(write_scene, tmp_path):
    r = fcm_run([write_scene(), "-o", tmp_path / "g.h5", "-fcm_grid_sequence", "0",
                 "-fcm_coarse_snes_max_it", "3"])
    assert r.returncode == 0, r.stderr
    assert r.stderr.splitlines() == [
        "fcm-run: warning: -fcm_coarse_snes_max_it is read by no PETSc object of this solve "
        "(this solve has no grid-sequencing solves: a linear scene, the large-scale equations, "
        "an initial guess or "
        "-fcm_grid_sequence 0)"]


@pytest.mark.parametrize("options", [["-snes_type", "newtontr"], ["-pc_type", "gamg"],
                                     ["-ksp_type", "preonly", "-pc_type", "lu",
                                      "-pc_factor_mat_solver_type", "mumps"]])
def test_other_petsc_solvers_pass_the_check(write_scene, tmp_path, options):
    r = fcm_run([write_scene(), "-o", tmp_path / "o.h5", "--strict", *options])
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("width, read", [
    (16.0, ["-mg_levels_ksp_max_it", "2"]),      # 32 intervals halve to 3 levels: PCMG
    (15.0, ["-pc_gamg_threshold", "0.01"]),      # 30 do not: GAMG
])
def test_large_scale_options_are_checked_on_the_large_scale_solver(tmp_path, width, read):
    """The check builds the large-scale equations' solver, with the preconditioner the real
    grid gets: an option of that preconditioner passes, a misspelt one is named."""
    scene = tmp_path / "ls.toml"
    scene.write_text(scene_text(width=width, depth=8.0, linearize=True,
                                loads=((width / 2, 1.0, 90.0, 1.0),))
                     .replace("[model]\n", '[model]\nequations = "large-scale"\n'))
    r = fcm_run([scene, "-o", tmp_path / "ls.h5", *read, "-ksp_rtoll", "1e-8"])
    assert r.returncode in (0, 3), r.stderr     # (3: a density vanishes at this unit load)
    warnings = [line for line in r.stderr.splitlines() if "warning" in line]
    assert warnings == ["fcm-run: warning: -ksp_rtoll is read by no PETSc object of this solve "
                        "(did you mean -ksp_rtol?)"]


@pytest.mark.parametrize("where", ["command line", "scene"])
def test_pc_mg_levels_is_refused_for_the_lattice_multigrid(write_scene, tmp_path, where):
    """PCMG would rebuild levels the lattice hierarchy has no transfers for (a crash, once):
    refused before the solve with the option that sets the hierarchy's depth."""
    scene = write_scene(solver={"pc_mg_levels": 3} if where == "scene" else None)
    extra = ["-pc_mg_levels", "3"] if where == "command line" else []
    r = fcm_run([scene, "-o", tmp_path / "m.h5", *extra])
    assert r.returncode == 2, r.stderr
    assert r.stderr.splitlines() == [
        "fcm-run: error: -pc_mg_levels: the lattice multigrid coarsens the lattice itself: set "
        "its coarsest level's size with -fcm_mg_coarse_nodes instead"]
    assert "step" not in r.stdout and not list(tmp_path.glob("m*"))
