"""Records that add up: the residual history holds every Newton step of every SNES solve
once, with the solve it belongs to; the force-balance figures refer to what the surface row
transmits, and with open sides say what the walls take."""
from types import SimpleNamespace

import h5py
import numpy as np
import pytest
from petsc4py import PETSc

from conftest import fcm_run
from fcm_petsc.chains import geometry
from fcm_petsc.chains.diagnostics import check
from fcm_petsc.chains.lattice import Lattice
from fcm_petsc.chains.problem import Problem
from fcm_petsc.chains.solver import solve


def solved(width, depth, h, periodic, surface, force, angle=90.0, linearized=False,
           scheme="second-order", options=None):
    loads = (SimpleNamespace(x=width / 2, force=force, angle=angle, width=1.0),)
    nz, nx = geometry.lattice_shape(width, depth, h, periodic)
    lattice = Lattice(nz, nx, h, periodic, PETSc.COMM_WORLD)
    problem = Problem(np.ones(6), 1.0, True, linearized, surface, loads)
    solution = solve(problem, lattice, options or {}, scheme=scheme)
    return solution, check(lattice, solution.densities(), problem.background,
                           problem.applied_force(), surface)


def test_residual_history_holds_each_solve_once():
    """Force 1000 on the inflow surface fails at the full load and goes through load
    continuation (grid sequencing off, so all of it happens on this lattice; measured: 4
    continuation steps, 29 Newton steps, 34 entries, where 101 were recorded before; with
    linear solves to at least 1e-2 the multigrid fails one at the full load, where Newton's
    residual had grown from 1.4e3 to 1.7e4: continuation follows with MUMPS, and the full
    load is not tried again, which a converging Newton would be: one solve more)."""
    sol, _ = solved(20.0, 10.0, 0.5, False, "inflow", 1000.0, scheme="positive",
                    options={"fcm_grid_sequence": "0"})
    s = sol.stats
    assert s.converged and len(s.continuation) >= 2
    assert s.direct_fallback == "MUMPS LU" and not s.direct_retry
    assert s.solves == 1 + s.direct_retry + len(s.continuation)
    assert len(s.residual_history) == s.newton_iterations + s.solves
    assert len(s.residual_solve) == len(s.residual_history)
    # solve i holds its own steps 0..its_i: indices run 0, 0, ..., 1, 1, ... without gaps
    assert s.residual_solve == sorted(s.residual_solve)
    assert sorted(set(s.residual_solve)) == list(range(s.solves))
    # the last solve converged: its final residual is below snes_rtol (1e-10) of its first
    last = [r for r, i in zip(s.residual_history, s.residual_solve) if i == s.solves - 1]
    assert last[-1] <= 1e-10 * last[0]


def test_written_history_and_solve_index(write_scene, tmp_path):
    scene = write_scene(width=20.0, depth=10.0, surface="inflow",
                        loads=((10.0, 1000.0, 90.0, 1.0),))
    r = fcm_run([scene, "-o", tmp_path / "out.h5", "-fcm_grid_sequence", "0"])
    assert r.returncode == 0, r.stderr
    with h5py.File(tmp_path / "out.h5") as f:
        g = f["solver"]
        solves = g["residual_solve"][...]
        history = g["residual_history"][...]
        # the file's solver group is the positive scheme's solve, after the trapezoidal
        # attempt (which goes negative under this load)
        assert "solving with the limiter" in r.stdout
        positive = r.stdout.split("solving with the limiter")[-1]
        continuation_steps = positive.count("load continuation: load factor")
        assert continuation_steps >= 2
        # the full-load attempt, its MUMPS retry where the multigrid failed (unless Newton
        # was diverging), then continuation
        retried = "direct solve: the multigrid failed" in positive and \
            "no second Newton solve at the full load" not in positive
        assert solves.max() + 1 == 1 + retried + continuation_steps
        assert len(history) == g.attrs["newton_iterations"] + solves.max() + 1


def test_inflow_surface_reports_the_transmitted_force():
    """The inflow surface prescribes densities: the outgoing chains at the surface cancel part
    of the load, so the rows carry what the surface row transmits, not the applied force."""
    sol, d = solved(20.0, 6.0, 0.5, True, "inflow", 1.0)
    fx, fz = d.surface_force
    assert (fx, fz) == (d.row_force_x[0], d.row_force_z[0])
    assert abs(fz - 1.0) > 0.05          # measured: far from the applied force ...
    # ... and every row of the periodic slab carries exactly it (trapezoidal scheme: the
    # bond fluxes telescope, round-off only)
    assert d.force_balance_deviation < 1e-9
    assert max(abs(w) for w in d.wall_force) < 1e-9
    summary = d.force_summary()
    assert "the surface row carries" in summary and "of the applied vertical force" in summary
    assert "inflow surface prescribes densities" in summary and "unexpected" not in summary
    assert "every row below carries the same vertical force" in summary


def test_open_sides_report_what_the_walls_take():
    """A 60° load's horizontal force reaches the side walls (tests/test_force_balance.py)."""
    sol, d = solved(20.0, 5.0, 0.5, False, "traction", 1.0, angle=60.0, linearized=True)
    # traction: the surface row transmits the applied force to round-off
    assert np.allclose(d.surface_force, d.applied_force, atol=1e-9)
    wx, wz = d.wall_force
    assert wx == pytest.approx(d.row_force_x[0] - d.row_force_x[-1], abs=1e-14)
    assert 0.05 < wx < d.applied_force[0]    # the walls take a share of the shear, not all
    assert d.force_balance_deviation >= wx - 1e-12
    summary = d.force_summary()
    assert summary.startswith("the surface row carries the applied force;")
    assert "force crosses the open sides" in summary and "horizontally" in summary
