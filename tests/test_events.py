"""The core's PETSc log events count what the solver did, ``-log_view`` shows them, and the
solver object's ``on_step`` hook sees every Newton step (and can stop the solve)."""
from __future__ import annotations

import pytest
from petsc4py import PETSc

from conftest import fcm_run
from fcm_petsc.solve import events, options
from fcm_petsc.chains.lattice import Lattice
from fcm_petsc.chains.problem import Problem
from fcm_petsc.scene import scene_from_dict
from fcm_petsc.chains.solver import solve

SCENE = {"domain": {"width": 10.0, "depth": 5.0, "spacing": 0.25},
         "model": {"effects": ["splitting", "merging"]},
         "loads": [{"x": 5.0, "force": 1.0, "angle": 90.0, "width": 1.0}]}
NAMES = ("FCMResidual", "FCMJacValues", "FCMJacInsert", "FCMMGJacValues", "FCMMGJacInsert",
         "FCMMGSetUp", "FCMMGUpdate")


def counts(stage: int | None) -> dict[str, int]:
    """Call counts of the core's events in ``stage`` (None: the current one), this rank."""
    evs = {"residual": events.SOLVE.residual, "values": events.SOLVE.jacobian_values,
           "insert": events.SOLVE.jacobian_insert, "mg_values": events.MG_LEVEL.jacobian_values,
           "mg_setup": events.MG_SETUP, "mg_update": events.MG_UPDATE}
    return {k: int(e.getPerfInfo(stage)["count"]) for k, e in evs.items()}


def problem_and_lattice():
    scene = scene_from_dict(SCENE)
    nz, nx = scene.domain.shape
    return Problem.from_scene(scene), Lattice(nz, nx, 0.25, False, PETSc.COMM_WORLD)


def test_events_count_the_solves_own_calls_and_the_grid_sequencing_stage():
    PETSc.Log.begin()                  # (idempotent) logging on, as -log_view would
    problem, lattice = problem_and_lattice()
    gs = events.GRID_SEQUENCING.id
    here0, gs0 = counts(None), counts(gs)
    stats = solve(problem, lattice, {}).stats
    lag = int(options.FCM_OPTIONS["fcm_mg_coarse_lag"].default)
    here = {k: v - here0[k] for k, v in counts(None).items()}
    coarse = {k: v - gs0[k] for k, v in counts(gs).items()}
    (coarser,) = stats.coarser                      # one grid-sequencing solve on 2h
    for got, s in ((here, stats), (coarse, coarser)):
        # one assembly of the solve's operator and one coarse update per Jacobian; one
        # hierarchy; a residual per Newton step at least, and the final one after the solve
        assert got["insert"] == got["values"] == s.jacobian_evaluations > 0
        # (one SNES solve each: the coarse operators at its steps 0, lag, 2 lag, ...)
        assert s.solves == 1 and got["mg_setup"] == 1
        assert got["mg_update"] == -(-s.jacobian_evaluations // lag)
        assert got["residual"] >= s.newton_iterations + 1
        rediscretised = sum("rediscretised" in line for line in s.multigrid.splitlines())
        assert got["mg_values"] == rediscretised * got["mg_update"]
    assert here["mg_values"] > 0                    # the fine hierarchy has such a level
    lattice.destroy()


@pytest.mark.parametrize("lag", [2, 3])
def test_a_coarse_lag_rebuilds_the_coarse_operators_at_every_lag_th_newton_step(lag):
    PETSc.Log.begin()
    problem, lattice = problem_and_lattice()
    every = solve(problem, lattice, {"fcm_mg_coarse_lag": "1"}, grid_sequence=0)
    before = counts(None)
    lagged = solve(problem, lattice, {"fcm_mg_coarse_lag": str(lag)}, grid_sequence=0)
    got = {k: v - before[k] for k, v in counts(None).items()}
    steps = lagged.stats.newton_iterations
    assert steps > lag and lagged.stats.jacobian_evaluations == steps   # one solve
    assert got["mg_update"] == -(-steps // lag)        # steps 0, lag, 2 lag, ...
    assert got["values"] == steps                      # the fine Jacobian at every step
    # the same solution to the solver's tolerance (|F| <= 1e-10 |F0|: differences of that
    # relative size, times the Jacobian's inverse, well below 1e-8)
    assert lagged.stats.converged and every.stats.converged
    diff = lagged.U.copy()
    diff.axpy(-1.0, every.U)
    assert diff.norm(PETSc.NormType.INFINITY) <= 1e-8 * every.U.norm(PETSc.NormType.INFINITY)
    lattice.destroy()


def test_on_step_sees_every_newton_step_of_every_level():
    problem, lattice = problem_and_lattice()
    steps: list[tuple[int, float]] = []
    stats = solve(problem, lattice, {}, on_step=lambda its, fnorm: steps.append((its, fnorm))).stats
    # the monitor's step 0 and one call per Newton step, in each SNES solve (no continuation)
    assert len(steps) == sum(s.newton_iterations + 1 for s in stats.levels)
    assert [its for its, _ in steps].count(0) == len(stats.levels)
    assert steps[-1][1] == pytest.approx(stats.residual_history[-1])
    lattice.destroy()


class Stop(Exception):
    pass


def test_an_exception_from_on_step_ends_the_solve():
    problem, lattice = problem_and_lattice()
    seen = []

    def on_step(its, fnorm):
        seen.append(its)
        if its == 2:
            raise Stop

    with pytest.raises(Stop):
        solve(problem, lattice, {}, on_step=on_step)
    assert seen == [0, 1, 2]                        # stopped in the first (coarse) solve
    lattice.destroy()


@pytest.mark.mpi
@pytest.mark.parametrize("nprocs", [1, 2])
def test_log_view_of_fcm_run_shows_the_events_and_the_stage(write_scene, tmp_path, nprocs):
    r = fcm_run([write_scene(spacing=0.25), "-o", tmp_path / "out.h5", "-log_view"], nprocs)
    assert r.returncode == 0, r.stderr[-2000:]
    for name in NAMES:
        assert f"\n{name} " in r.stdout, name
    assert f": {events.GRID_SEQUENCING.getName()}:" in r.stdout   # the summary of stages
