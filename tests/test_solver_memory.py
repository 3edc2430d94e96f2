"""Repeated solves in one process (sweeps, tests, the bench) do not accumulate memory."""
from petsc4py import PETSc

from fcm_petsc.lattice import Lattice
from fcm_petsc.problem import Problem
from fcm_petsc.scene import scene_from_dict
from fcm_petsc.solver import solve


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
        solution.U.destroy()
        lattice.destroy()
        rss.append(resident_mb())
    assert rss[-1] - rss[2] < 6.0, [round(r, 1) for r in rss]
