"""fcm-run's exit statuses: one table (fcm_petsc.errors), every status reached by a run, one
line on standard error for each error, and the generated page docs/exit-codes.md."""
import pytest
from petsc4py import PETSc

from conftest import ROOT, fcm_run, scene_text
from fcm_petsc import errors
from fcm_petsc.errors import EXIT_STATUSES, FcmError, PetscError

SMALL = scene_text(width=10.0, depth=5.0)
#: (status, scene text, extra arguments, words of the error line).  A scene of 10 x 5 λ
#: at spacing 0.5 solves in well under a second.
SCENARIOS = [
    (0, SMALL, [], []),
    (2, SMALL, ["-fcm_grid_sequence", "-1"], ["-fcm_grid_sequence -1", "integer >= 0"]),
    (2, SMALL, ["-fcm_mg_max_levels", "two"], ["-fcm_mg_max_levels two", "integer >= 1"]),
    (2, scene_text(spacing=-1.0), [], ["spacing = -1.0", "must be > 0"]),
    (2, scene_text(width=2000.0, depth=1000.0, spacing=0.0005), [], ["GiB", "available"]),
    (2, SMALL, ["@exists"], ["exists", "--overwrite"]),
    (3, scene_text(width=10.0, depth=5.0, effects=("splitting",)), [],
     ["negative chain density", "physical = false"]),
    (4, SMALL, ["-snes_max_it", "1"], ["did not converge", "DIVERGED_MAX_IT"]),
    (5, SMALL, ["@no-directory"], ["does not exist"]),
    (6, SMALL, ["-ksp_type", "preonly", "-pc_type", "lu", "-pc_factor_mat_solver_type", "bogus"],
     ["PETSc error 92 in MatGetFactor()", "Could not locate solver type bogus",
      "no output written"]),
]


def test_every_status_in_the_table_has_a_scenario():
    assert sorted({s[0] for s in SCENARIOS}) == sorted(EXIT_STATUSES)


def test_every_error_class_has_a_status_in_the_table():
    classes = errors.error_classes()
    assert {c.__name__ for c in classes} >= {"SceneError", "OptionError", "InitialGuessError",
                                              "ResourceError", "SolveError", "OutputError",
                                              "OutputExistsError", "PetscError"}
    for cls in classes:
        assert issubclass(cls, FcmError) and cls.exit_status in EXIT_STATUSES, cls


@pytest.mark.parametrize("status, text, args, words", SCENARIOS,
                         ids=[f"{s[0]}-{i}" for i, s in enumerate(SCENARIOS)])
def test_scenario_exits_with_its_status_and_one_line(tmp_path, status, text, args, words):
    scene = tmp_path / "s.toml"
    scene.write_text(text)
    out = tmp_path / "out.h5"
    if "@exists" in args:
        out.write_bytes(b"precious")
    elif "@no-directory" in args:
        out = tmp_path / "nowhere" / "out.h5"
    r = fcm_run([scene, "-o", out, *[a for a in args if not a.startswith("@")]])
    assert r.returncode == status, r.stdout[-2000:] + r.stderr
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    if status == 0:
        assert lines == [] and out.exists()
        return
    assert len(lines) == 1 and lines[0].startswith("fcm-run: error: "), r.stderr
    for word in words:
        assert word in lines[0], lines[0]
    written = sorted(p.name for p in tmp_path.rglob("*") if p.is_file())
    if status == 3:        # a result, not an error: the files are kept, marked
        assert written == ["out.h5", "out.json", "out.xmf", "s.toml"]
    else:
        assert written == sorted(["s.toml"] + (["out.h5"] if "@exists" in args else []))


def test_petsc_error_is_one_line_with_its_code():
    """From a real PETSc.Error: a missing factorisation package (code 92)."""
    A = PETSc.Mat().createAIJ([4, 4], comm=PETSc.COMM_SELF)
    A.setUp()
    A.assemble()
    ksp = PETSc.KSP().create(PETSc.COMM_SELF)
    ksp.setOperators(A)
    ksp.getPC().setType("lu")
    ksp.getPC().setFactorSolverType("bogus")
    with pytest.raises(PETSc.Error) as info:
        ksp.setUp()
    error = PetscError.from_petsc(info.value)
    assert error.code == info.value.ierr == 92 and error.exit_status == 6
    assert str(error).startswith("PETSc error 92 in MatGetFactor(): ")
    assert "Could not locate solver type bogus" in str(error) and "\n" not in str(error)
    ksp.destroy()
    A.destroy()


def test_messages_are_one_line():
    assert str(errors.SceneError("a\nb")) == "a\\x0ab"


def test_exit_codes_page_matches_the_code():
    page = (ROOT / "docs" / "exit-codes.md").read_text()
    assert page == errors.markdown(), "regenerate: python -m fcm_petsc.errors --markdown"
