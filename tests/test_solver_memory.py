"""Repeated solves in one process do not accumulate memory; what a solve records of its
grid-sequencing levels."""
from petsc4py import PETSc

from fcm_petsc.chains.lattice import Lattice
from fcm_petsc.chains.problem import Problem
from fcm_petsc.scene import scene_from_dict
from fcm_petsc.chains.solver import solve


def resident_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 2**20


def test_repeated_solves_free_their_petsc_objects():
    """Grid sequencing + three-level multigrid on 22 k unknowns: each solve used to keep
    about 7 MB (objects parked by petsc4py until ``garbage_cleanup``)."""
    scene = scene_from_dict({"domain": {"width": 20.0, "depth": 10.0, "spacing": 0.25},
                             "model": {"effects": ["splitting", "merging"]},
                             "loads": [{"x": 10.0, "force": 1.0, "angle": 90.0, "width": 1.0}]})
    nz, nx = scene.domain.shape
    problem = Problem.from_scene(scene)
    rss = []
    for _ in range(8):
        lattice = Lattice(nz, nx, 0.25, False, PETSc.COMM_WORLD)
        solution = solve(problem, lattice, {})
        solution.close()
        lattice.destroy()
        rss.append(resident_mb())
    # the leak kept ~7 MB per solve, 35 MB over the five solves compared; measured now: no
    # growth after the second solve (allocator pools settle there), so 6 MB is noise room
    assert rss[-1] - rss[2] < 6.0, [round(r, 1) for r in rss]


def test_statistics_of_every_grid_sequencing_level():
    """A scene's ``fcm_grid_sequence = 2``: the solves on 4h and 2h are kept, coarsest first.
    Solved after a solve with the defaults, which used to leave ``-fcm_grid_sequence 1`` in
    the options database, where it overrode every later scene's value."""
    scene = scene_from_dict({"domain": {"width": 20.0, "depth": 10.0, "spacing": 0.25},
                             "model": {"effects": ["splitting", "merging"]},
                             "loads": [{"x": 10.0, "force": 1.0, "angle": 90.0, "width": 1.0}]})
    nz, nx = scene.domain.shape
    lattice = Lattice(nz, nx, 0.25, False, PETSc.COMM_WORLD)
    problem = Problem.from_scene(scene)
    assert len(solve(problem, lattice, {}).stats.coarser) == 1
    stats = solve(problem, lattice, {"fcm_grid_sequence": "2"}).stats
    assert [s.unknowns for s in stats.levels] == sorted(s.unknowns for s in stats.levels)
    assert len(stats.coarser) == 2 and stats.levels[-1] is stats
    assert all(s.converged and s.newton_iterations > 0 for s in stats.levels)
    assert stats.newton_iterations_all_levels == sum(s.newton_iterations for s in stats.levels)
