"""fcm-petsc's own options (typed, range-checked, listed by -help), the fcm_coarse_ prefix of
the grid-sequencing solves, and the generated options page."""

import numpy as np
import pytest
from petsc4py import PETSc

from conftest import ROOT, fcm_run
from fcm_petsc.solve import options
from fcm_petsc.errors import OptionError, SolveError
from fcm_petsc.chains.equations import ChainEquations
from fcm_petsc.chains.lattice import Lattice
from fcm_petsc.solve.config import FCM_OPTIONS, SolverConfig
from fcm_petsc.chains.problem import Problem
from fcm_petsc.scene import SceneError, parse_scene, scene_from_dict
from fcm_petsc.chains.solver import solve
from fcm_petsc.solve.sequencing import grid_sequence_levels


@pytest.mark.parametrize("name, text, allowed", [
    ("fcm_mg_galerkin_cycles", "3", "1 or 2"),
    ("fcm_mg_galerkin_cycles", "2.0", "1 or 2"),
    ("fcm_grid_sequence", "-1", "an integer >= 0"),
    ("fcm_grid_sequence", "1.5", "an integer >= 0"),
    ("fcm_grid_sequence", "", "an integer >= 0"),
    ("fcm_mg_max_levels", "0", "an integer >= 1"),
    ("fcm_mg_rediscretize_spacing", "-0.5", "a number >= 0"),
    ("fcm_mg_rediscretize_spacing", "nan", "a number >= 0"),
    ("fcm_mg_rediscretize_spacing", "wide", "a number >= 0"),
    ("fcm_continuation_first_step", "0", "a number in (0, 1]"),
    ("fcm_continuation_first_step", "1.5", "a number in (0, 1]"),
    ("fcm_continuation_min_step", "inf", "a number in (0, 1]"),
])
def test_bad_values_are_refused_naming_what_is_allowed(name, text, allowed):
    with pytest.raises(ValueError, match=rf"^must be {allowed.replace('(', r'[(]')}$"):
        FCM_OPTIONS[name].parse(text)


@pytest.mark.parametrize("name, text, value", [
    ("fcm_mg_galerkin_cycles", "1", 1), ("fcm_grid_sequence", "0", 0),
    ("fcm_grid_sequence", " +3 ", 3), ("fcm_continuation_first_step", "1", 1.0),
    ("fcm_mg_rediscretize_spacing", "0", 0.0), ("fcm_continuation_min_step", "1e-6", 1e-6),
])
def test_good_values_are_read_with_their_type(name, text, value):
    got = FCM_OPTIONS[name].parse(text)
    assert got == value and type(got) is FCM_OPTIONS[name].kind


def test_every_default_is_allowed_by_its_own_range():
    for o in FCM_OPTIONS.values():
        assert type(o.default) is o.kind and o.parse(str(o.default)) == o.default, o.name


def test_resolving_the_options_checks_them_and_names_option_value_and_range():
    db = PETSc.Options()
    assert SolverConfig.resolve().grid_sequence == 1          # the table's default
    db.setValue("fcm_grid_sequence", "-1")
    try:
        with pytest.raises(OptionError) as info:
            SolverConfig.resolve()
        assert str(info.value) == "option -fcm_grid_sequence -1: must be an integer >= 0"
        assert info.value.exit_status == 2
        db.setValue("fcm_grid_sequence", "3")
        assert SolverConfig.resolve().grid_sequence == 3
    finally:
        db.delValue("fcm_grid_sequence")


def test_the_command_line_wins_over_the_scene_and_the_scene_over_the_default():
    db = PETSc.Options()
    scene = {"fcm_grid_sequence": "2", "fcm_mg_coarse_lag": "5"}
    db.setValue("fcm_grid_sequence", "3")
    try:
        config = SolverConfig.resolve(scene)
    finally:
        db.delValue("fcm_grid_sequence")
    assert (config.grid_sequence, config.mg_coarse_lag, config.mg_max_levels) == (3, 5, 20)
    assert config.given == {"fcm_grid_sequence": "3", "fcm_mg_coarse_lag": "5"}
    # a grid-sequencing solve: its own prefix and continuation floor, the same values
    coarse = config.for_grid_sequencing()
    assert coarse.options_prefix == "fcm_coarse_" and coarse.grid_sequencing
    assert (coarse.continuation_floor, config.continuation_floor) == (0.01, 1e-4)
    assert coarse.grid_sequence == 3 and coarse.for_grid_sequencing() == coarse


def test_the_configuration_fields_are_the_option_table():
    """One place for each option: a field of SolverConfig for every -fcm_ option, with its
    type and default, and nothing else an option."""
    defaults = SolverConfig()
    for name, option in FCM_OPTIONS.items():
        value = getattr(defaults, name.removeprefix("fcm_"))
        assert value == option.default and type(value) is option.kind, name
    assert "fcm_options_prefix" not in FCM_OPTIONS and "fcm_given" not in FCM_OPTIONS


GOOD = ('[domain]\nwidth = 10.0\ndepth = 5.0\nspacing = 0.5\n'
        '[model]\neffects = ["splitting", "merging"]\n')


@pytest.mark.parametrize("solver, message", [
    ("[solver]\nfcm_mg_galerkin_cycles = 3\n",
     "s.toml: [solver] fcm_mg_galerkin_cycles = 3: must be 1 or 2"),
    ("[solver]\nfcm_grid_sequence = -1\n",
     "s.toml: [solver] fcm_grid_sequence = -1: must be an integer >= 0"),
    ("[solver]\nfcm_grid_sequence = 1.0\n",
     "s.toml: [solver] fcm_grid_sequence = 1.0: must be an integer >= 0"),
    ('[solver.fcm]\ncontinuation_first_step = "big"\n',
     's.toml: [solver] fcm_continuation_first_step = "big": must be a number in (0, 1]'),
    ("[solver]\nfcm_continuation_steps = true\n",
     "s.toml: [solver] fcm_continuation_steps = true: must be an integer >= 0"),
])
def test_scene_values_are_checked_when_the_scene_is_loaded(solver, message):
    with pytest.raises(SceneError) as info:
        parse_scene(GOOD + solver, "s.toml")
    assert str(info.value) == message


def test_scene_keeps_good_fcm_values_and_other_options_as_given():
    scene = parse_scene(GOOD + "[solver]\nfcm_grid_sequence = 2\nfcm_coarse_snes_max_it = 3\n")
    assert scene.solver == {"fcm_grid_sequence": "2", "fcm_coarse_snes_max_it": "3"}


@pytest.mark.parametrize("args, line", [
    (["-fcm_mg_galerkin_cycles", "3"], "option -fcm_mg_galerkin_cycles 3: must be 1 or 2"),
    (["-fcm_grid_sequence", "1.5"], "option -fcm_grid_sequence 1.5: must be an integer >= 0"),
])
def test_bad_command_line_value_exits_2_with_one_line(write_scene, tmp_path, args, line):
    r = fcm_run([write_scene(), "-o", tmp_path / "o.h5", *args])
    assert r.returncode == 2, r.stderr
    assert r.stderr.splitlines() == [f"fcm-run: error: {line}"]
    assert not list(tmp_path.glob("o*")) and "Traceback" not in r.stderr


def test_bad_scene_value_exits_2_with_one_line(write_scene, tmp_path):
    r = fcm_run([write_scene(solver={"fcm_mg_max_levels": 0}), "-o", tmp_path / "o.h5"])
    assert r.returncode == 2
    assert r.stderr.splitlines() == [f"fcm-run: error: {tmp_path / 'scene.toml'}: [solver] "
                                     "fcm_mg_max_levels = 0: must be an integer >= 1"]


def test_help_lists_petsc_options_and_ours(write_scene, tmp_path):
    r = fcm_run([write_scene(), "-o", tmp_path / "h.h5", "-help", "-fcm_grid_sequence", "2"])
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    ours = lines.index("fcm-petsc options:")
    listed = [line.split()[0] for line in lines[ours + 1:ours + 1 + len(FCM_OPTIONS)]]
    assert listed == [f"-{name}" for name in FCM_OPTIONS]
    assert "  -fcm_grid_sequence <now 2 : default 1>: " in r.stdout
    assert "  -snes_max_it <" in r.stdout                  # PETSc's own listing, fine solve
    assert "  -fcm_coarse_snes_max_it <" in r.stdout       # and the coarse solves'


def test_usage_help_points_to_the_option_listing_and_the_exit_statuses():
    r = fcm_run(["--help"])
    assert r.returncode == 0
    assert "fcm-run SCENE.toml -help" in r.stdout and "docs/options.md" in r.stdout
    assert "6  PETSc reported an error" in r.stdout


def test_options_page_matches_the_code():
    page = (ROOT / "docs" / "options.md").read_text()
    assert page == options.markdown(), "regenerate: python -m fcm_petsc.solve.options --markdown"


# --- the grid-sequencing solves: depth as an argument, prefix fcm_coarse_ ------------------

def grid_sequenced(scene_options: dict[str, str]):
    """Statistics of a 24 x 41 normal-load solve (one grid-sequencing level by default)."""
    scene = scene_from_dict({"domain": {"width": 10.0, "depth": 5.0, "spacing": 0.25},
                             "model": {"effects": ["splitting", "merging"]},
                             "loads": [{"x": 5.0, "force": 1.0, "angle": 90.0, "width": 1.0}]})
    nz, nx = scene.domain.shape
    lattice = Lattice(nz, nx, 0.25, False, PETSc.COMM_WORLD)
    before = options.options_in_force()
    try:
        return solve(Problem.from_scene(scene), lattice, scene_options).stats
    except SolveError as exc:
        return exc.stats
    finally:   # nothing written into the database stays behind
        assert options.options_in_force() == before


def test_coarse_snes_option_changes_the_coarse_solve_only():
    default = grid_sequenced({})
    background = grid_sequenced({"fcm_grid_sequence": "0"})
    assert len(default.coarser) == 1 and default.coarser[0].converged and not background.coarser
    assert default.coarser[0].newton_iterations > 1
    capped = grid_sequenced({"fcm_coarse_snes_max_it": "1", "fcm_continuation_steps": "0"})
    (coarse,) = capped.coarser
    assert coarse.newton_iterations == 1 and coarse.reason == "DIVERGED_MAX_IT"
    # the fine solve starts from the background (the coarse one failed) with its own options
    assert capped.converged and capped.newton_iterations == background.newton_iterations > 1


@pytest.mark.parametrize("values, levels", [
    ({}, 1),                                                   # 13 x 21 is small enough
    ({"fcm_grid_sequence_nodes": "273"}, 1),                   # 13 x 21 = 273 nodes: at most
    ({"fcm_grid_sequence_nodes": "272"}, 2),                   # ... then 7 x 11
    ({"fcm_grid_sequence_nodes": "50"}, 3),                    # 7 x 11 = 77, 4 x 6 = 24
    ({"fcm_grid_sequence_nodes": "1"}, 4),                     # down to 3 x 4, the coarsest
    ({"fcm_grid_sequence_nodes": "1", "fcm_grid_sequence_max_spacing": "1.99"}, 3),
    ({"fcm_grid_sequence_nodes": "1", "fcm_grid_sequence_max_spacing": "0.5"}, 2),
    ({"fcm_grid_sequence_nodes": "1", "fcm_grid_sequence_max_spacing": "0.1"}, 1),
    ({"fcm_grid_sequence_nodes": "1", "fcm_grid_sequence": "6"}, 6),   # the nesting stops
    ({"fcm_grid_sequence_nodes": "0", "fcm_grid_sequence": "2"}, 2),
    ({"fcm_grid_sequence_nodes": "1", "fcm_grid_sequence": "0"}, 0),   # 0 is off
])
def test_grid_sequencing_goes_down_to_a_lattice_of_at_most_the_node_count(values, levels):
    """A 24 x 41 lattice at spacing 0.125: its grid-sequencing lattices have spacings 0.25,
    0.5, 1, 2 (13 x 21, 7 x 11, 4 x 6, 3 x 4 nodes)."""
    db = PETSc.Options()
    for name, value in values.items():
        db.setValue(name, value)
    try:
        lattice = Lattice(24, 41, 0.125, False, PETSc.COMM_WORLD)
        equations = ChainEquations(lattice, Problem(np.ones(6), 1.0, True, False, "traction", ()))
        assert grid_sequence_levels(equations, SolverConfig.resolve()) == levels
    finally:
        for name in values:
            db.delValue(name)


def test_grid_sequencing_to_a_node_count_solves_on_each_lattice_coarsest_first():
    stats = grid_sequenced({"fcm_grid_sequence_nodes": "50"})
    assert stats.converged
    # 4 x 6, 7 x 11 and 13 x 21 nodes, six unknowns each, coarsest first
    assert [c.unknowns for c in stats.coarser] == [6 * 24, 6 * 77, 6 * 273]
    assert all(c.converged for c in stats.coarser)


def test_coarse_ksp_and_pc_options_change_the_coarse_solve_only():
    default = grid_sequenced({})
    lu = grid_sequenced({"fcm_coarse_ksp_type": "preonly", "fcm_coarse_pc_type": "lu"})
    (coarse,) = lu.coarser
    assert coarse.converged and coarse.multigrid == "" and default.coarser[0].multigrid
    assert set(coarse.linear_iterations_per_step) == {1}
    assert max(default.coarser[0].linear_iterations_per_step) > 1
    assert lu.multigrid == default.multigrid != ""
    assert lu.newton_iterations == default.newton_iterations


def test_coarse_options_default_to_the_fine_solves():
    capped = grid_sequenced({"snes_max_it": "1", "fcm_continuation_steps": "0"})
    assert capped.coarser[0].newton_iterations == 1 and capped.newton_iterations == 1
    free = grid_sequenced({"snes_max_it": "1", "fcm_coarse_snes_max_it": "50",
                           "fcm_continuation_steps": "0"})
    assert free.coarser[0].converged and free.coarser[0].newton_iterations > 1
    assert not free.converged and free.newton_iterations == 1


def _stopped_at(stats) -> float:
    """The relative residual below which a one-solve Newton stopped: between the last two
    residuals' ratios to the first."""
    first, *_, before, last = stats.residual_history
    return before / first, last / first


def test_grid_sequencing_solves_stop_at_their_own_relative_residual():
    default = grid_sequenced({})
    before, last = _stopped_at(default.coarser[0])
    assert last <= options.COARSE_SNES_RTOL < before      # the first step below it ends it
    assert default.residual_history[-1] <= 1e-10 * default.residual_history[0]
    tight = grid_sequenced({"fcm_coarse_snes_rtol": "1e-10"})
    assert _stopped_at(tight.coarser[0])[1] <= 1e-10
    assert tight.coarser[0].newton_iterations > default.coarser[0].newton_iterations
    # the looser coarse solution starts the fine Newton as well: same steps, first residuals
    # alike to the coarse solves' difference (both far below it)
    assert tight.newton_iterations == default.newton_iterations
    assert default.residual_history[0] == pytest.approx(tight.residual_history[0], rel=1e-2)
    loose = grid_sequenced({"snes_rtol": "1e-2"})       # a looser fine tolerance is kept
    before, last = _stopped_at(loose.coarser[0])
    assert last <= 1e-2 < before


def test_grid_sequencing_depth_is_an_argument():
    scene = scene_from_dict({"domain": {"width": 10.0, "depth": 5.0, "spacing": 0.25},
                             "model": {"effects": ["splitting", "merging"]}, "loads": []})
    nz, nx = scene.domain.shape
    lattice = Lattice(nz, nx, 0.25, False, PETSc.COMM_WORLD)
    problem = Problem.from_scene(scene)
    assert len(solve(problem, lattice, {}, grid_sequence=2).stats.coarser) == 2
    assert solve(problem, lattice, {"fcm_grid_sequence": "2"}, grid_sequence=0).stats.coarser == []
