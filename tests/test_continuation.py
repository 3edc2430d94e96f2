"""Continuation across a campaign: Newton started from an earlier output."""
import h5py
import numpy as np
import pytest

from conftest import fcm_run

LOAD = lambda f: ((5.0, f, 90.0, 1.0),)   # noqa: E731


def solve(write_scene, tmp_path, name, force, *args, nprocs=1, **kw):
    scene = write_scene(f"{name}.toml", loads=LOAD(force), **kw)
    out = tmp_path / f"{name}.h5"
    r = fcm_run([scene, "-o", out, "-snes_rtol", "1e-12", *args], nprocs=nprocs)
    assert r.returncode == 0, r.stderr
    with h5py.File(out) as f:
        return out, f["P"][...], int(f["solver"].attrs["newton_iterations"]), dict(f.attrs)


FROM_BACKGROUND = ["-fcm_grid_sequence", "0"]   # the baseline: Newton from the background
# Every solve here runs to -snes_rtol 1e-12, so two solves of one scene from different
# starts differ by that residual times the operator's condition number: measured 4e-16 ..
# 1.1e-14 of max P; the bound leaves five orders of magnitude for other machines.
SAME_SOLUTION = 1e-9


def test_nearby_load_needs_fewer_newton_steps(write_scene, tmp_path):
    a, _, _, _ = solve(write_scene, tmp_path, "a", 1.0)
    _, P_direct, n_direct, _ = solve(write_scene, tmp_path, "b", 1.2, *FROM_BACKGROUND)
    _, P_cont, n_cont, attrs = solve(write_scene, tmp_path, "c", 1.2, "--initial-guess", a)
    assert n_cont < n_direct, (n_cont, n_direct)      # measured 4 against 8
    assert np.max(np.abs(P_cont - P_direct)) < SAME_SOLUTION * np.max(P_direct)
    assert attrs["initial_guess"].endswith("a.h5")


def test_guess_from_a_coarser_lattice_written_on_two_ranks(write_scene, tmp_path):
    coarse, _, _, _ = solve(write_scene, tmp_path, "coarse", 1.0, spacing=0.5, nprocs=2)
    _, P_direct, n_direct, _ = solve(write_scene, tmp_path, "fine", 1.0, *FROM_BACKGROUND,
                                     spacing=0.25)
    _, P_cont, n_cont, _ = solve(write_scene, tmp_path, "fine2", 1.0, "--initial-guess", coarse,
                                 spacing=0.25)
    assert n_cont < n_direct, (n_cont, n_direct)      # measured 4 against 7
    assert np.max(np.abs(P_cont - P_direct)) < SAME_SOLUTION * np.max(P_direct)


def test_strong_load_through_a_ladder_matches_the_direct_solve(write_scene, tmp_path):
    """Inflow surface, positive scheme: force 100 directly and via 10 -> 40 -> 100."""
    kw = dict(surface="inflow", extra='[numerics]\nscheme = "positive"\n')
    _, P_direct, _, _ = solve(write_scene, tmp_path, "direct", 100.0, **kw)
    guess = None
    for f in (10.0, 40.0, 100.0):
        args = [] if guess is None else ["--initial-guess", guess]
        guess, P_ladder, _, _ = solve(write_scene, tmp_path, f"l{int(f)}", f, *args, **kw)
    assert np.max(np.abs(P_ladder - P_direct)) < SAME_SOLUTION * np.max(P_direct)
    assert P_direct.min() >= 0.0


def test_grid_sequencing_reaches_the_same_solution_in_fewer_fine_steps(write_scene, tmp_path):
    kw = dict(width=20.0, depth=10.0, spacing=0.25)
    _, P0, n0, _ = solve(write_scene, tmp_path, "gs0", 1.0, *FROM_BACKGROUND, **kw)
    _, P1, n1, _ = solve(write_scene, tmp_path, "gs1", 1.0, "-fcm_grid_sequence", "1", **kw)
    assert np.max(np.abs(P1 - P0)) < SAME_SOLUTION * np.max(P0)
    assert n1 < n0, (n1, n0)                          # measured 4 against 9
