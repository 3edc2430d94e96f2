"""The lattice hierarchy: coarse lattices, interpolation exact for linear fields, and the
multigrid's iteration counts."""
import numpy as np
import pytest
from petsc4py import PETSc

from fcm_petsc.solve import events
from fcm_petsc.chains import geometry
from fcm_petsc.chains.lattice import Lattice
from fcm_petsc.chains.assembly import Discretisation
from fcm_petsc.chains.multigrid import LatticeMultigrid, coarse_lattice, interpolation
from fcm_petsc.chains.problem import Problem
from fcm_petsc.scene import scene_from_dict
from fcm_petsc.chains.solver import solve


def interpolate(fine: Lattice, func):
    coarse = coarse_lattice(fine)
    P = interpolation(coarse, fine)
    vc = coarse.da.createGlobalVec()
    xc, zc = coarse.owned_coordinates()
    vc.setArray(np.repeat(func(xc, zc).ravel(), 6))
    vf = fine.da.createGlobalVec()
    P.mult(vc, vf)
    xf, zf = fine.owned_coordinates()
    return vf.getArray().reshape(-1, 6), func(xf, zf).ravel()


@pytest.mark.parametrize("shape", [(13, 17), (14, 18), (12, 21), (15, 17)])
def test_interpolation_is_exact_for_linear_fields(shape):
    """nz mod 4 = 1, 2, 0, 3: (15, 17) has a shifted last coarse row, whose corner node
    x = 0 is extrapolated along the row."""
    fine = Lattice(*shape, 0.25, False, PETSc.COMM_WORLD)
    got, want = interpolate(fine, lambda x, z: 2 * x - 3 * z + 1)
    # weights 1, ½ + ½ or 3/2 - ½ summing to one: round-off of values up to 11 (measured 8.9e-16)
    assert np.allclose(got, want[:, None], rtol=0, atol=1e-12)


def test_periodic_interpolation_keeps_depth_profiles_and_constants():
    fine = Lattice(13, 24, 0.25, True, PETSc.COMM_WORLD)
    got, want = interpolate(fine, lambda x, z: 1 + 2 * z + 0 * x)
    assert np.allclose(got, want[:, None], rtol=0, atol=1e-12)     # round-off, as above


def test_coarse_lattice_keeps_the_triangular_layout():
    fine = Lattice(13, 17, 0.25, False, PETSc.COMM_WORLD)
    coarse = coarse_lattice(fine)
    assert (coarse.nz, coarse.nx, coarse.h) == (7, 9, 0.5)
    assert coarse_lattice(Lattice(5, 9, 0.25, True, PETSc.COMM_WORLD)) is None  # odd period


def linear_solve_iterations(width, depth, h, **options):
    """Linear iterations of one solve to rtol 1e-8 of the linearised normal-load scene."""
    scene = scene_from_dict({
        "domain": {"width": width, "depth": depth, "spacing": h, "lateral": "open",
                   "surface": "traction"},
        "model": {"effects": ["splitting", "merging"], "linearize": True},
        "loads": [{"x": width / 2, "force": 1.0, "angle": 90.0, "width": 1.0}]})
    nz, nx = scene.domain.shape
    lattice = Lattice(nz, nx, h, False, PETSc.COMM_WORLD)
    opts = {"ksp_rtol": "1e-8", **{k: str(v) for k, v in options.items()}}
    solution = solve(Problem.from_scene(scene), lattice, opts)
    (its,) = solution.stats.linear_iterations_per_step
    return its, lattice.owned_array(solution.U)


def test_linear_iterations_do_not_grow_with_refinement():
    its = [linear_solve_iterations(20.0, 10.0, h)[0] for h in (0.5, 0.25, 0.125)]
    # measured 5, 5, 5: one more allowed for a convergence test that round-off can tip
    assert max(its) <= 6 and max(its) - min(its) <= 1, its


def test_lattice_with_an_even_number_of_columns():
    """Width 10.25 at h = 0.25 gives 42 columns: every odd row of each coarse lattice ends in
    a node no fine node interpolates from; its Galerkin row gets a unit diagonal."""
    fine = Lattice(*geometry.lattice_shape(10.25, 5.0, 0.25, False), 0.25, False,
                   PETSc.COMM_WORLD)
    assert fine.nx == 42
    its, u = linear_solve_iterations(10.25, 5.0, 0.25, fcm_mg_coarse_nodes=20)
    _, u_lu = linear_solve_iterations(10.25, 5.0, 0.25, pc_type="lu", ksp_type="preonly")
    assert its <= 7          # measured 5; as many as on odd lattices (<= 6), one to spare
    # ksp_rtol 1e-8 bounds the residual; the error may be larger by the operator's condition
    # number, hence 1e-6 (measured 5.6e-10)
    assert np.max(np.abs(u - u_lu)) < 1e-6 * np.max(np.abs(u_lu))


def test_w_cycle_on_galerkin_levels_keeps_deep_hierarchies_converging():
    """Seven levels down to spacing 32 (Galerkin from spacing 1): the V-cycle needs 17
    iterations there, the default W-cycle below the rediscretised levels as few as on two
    levels."""
    deep = dict(fcm_mg_coarse_nodes=20)
    v, _ = linear_solve_iterations(80.0, 40.0, 0.5, fcm_mg_galerkin_cycles=1, **deep)
    w, _ = linear_solve_iterations(80.0, 40.0, 0.5, **deep)
    two_levels, _ = linear_solve_iterations(80.0, 40.0, 0.5, fcm_mg_max_levels=2)
    # measured V 17 (16 before the corner of multigrid.interpolation was made exact: its
    # residual after 16 went from 0.96 to 1.01 times the tolerance), W 5, two levels 5: one
    # iteration to spare for round-off
    assert w <= two_levels + 1 and w < v, (v, w, two_levels)


@pytest.mark.parametrize("h, w_levels, gmres_levels", [(0.25, [1, 2, 3], [1, 2]), (1.0, [], [])])
def test_w_cycle_only_where_the_fine_lattice_resolves_the_mean_free_path(h, w_levels,
                                                                        gmres_levels):
    """W-cycles from the levels above Galerkin levels, and the Galerkin levels' smoothers on
    the mg_galerkin_ options (GMRES), only where the fine lattice resolves the mean free
    path."""
    fine = Lattice(*geometry.lattice_shape(40.0, 20.0, h, False), h, False, PETSc.COMM_WORLD)
    scene = scene_from_dict({"domain": {"width": 40.0, "depth": 20.0, "spacing": h},
                             "model": {"effects": ["splitting", "merging"]}, "loads": []})
    mg = LatticeMultigrid(Discretisation(fine, Problem.from_scene(scene), "second-order"),
                          max_levels=20, coarse_nodes=100, rediscretize_spacing=0.5,
                          galerkin_cycles=2)
    assert [l for l in range(1, mg.nlevels) if mg.cycles(l) == 2] == w_levels, mg.describe()
    assert [l for l in range(1, mg.nlevels) if mg.galerkin_smoother(l)] == gmres_levels
    pc = PETSc.PC().create(comm=PETSc.COMM_WORLD)
    pc.setType(PETSc.PC.Type.MG)
    mg.configure(pc)
    prefixes = [pc.getMGSmoother(l).getOptionsPrefix() for l in range(1, mg.nlevels)]
    assert [l for l, p in enumerate(prefixes, 1) if p == "mg_galerkin_"] == gmres_levels, prefixes
    pc.destroy()


# --- a grid-sequencing solve's hierarchy taken over by the finer lattice's -----------------

def _hierarchy(lattice, below=None, coarse_nodes=200):
    scene = scene_from_dict({"domain": {"width": 10.0, "depth": 5.0, "spacing": lattice.h},
                             "model": {"effects": ["splitting", "merging"]},
                             "loads": [{"x": 5.0, "force": 1.0, "angle": 90.0, "width": 1.0}]})
    disc = Discretisation(lattice, Problem.from_scene(scene), "second-order")
    return LatticeMultigrid(disc, 20, coarse_nodes, 0.5, 2, below)


def test_a_kept_hierarchy_is_the_one_the_finer_lattice_would_build():
    fine = Lattice(47, 81, 0.125, False, PETSc.COMM_WORLD)
    coarse = coarse_lattice(fine)
    below = _hierarchy(coarse)
    J = below.levels[-1].create_matrix()
    kept = below.keep(J)
    adopted, fresh = _hierarchy(fine, kept), _hierarchy(fine)
    assert adopted.levels[:-1] == below.levels          # the same objects, not copies
    assert adopted.operators[-2] is J
    assert adopted.nlevels == fresh.nlevels == 4
    assert adopted.describe() == fresh.describe()
    assert [adopted.cycles(l) for l in range(1, 4)] == [fresh.cycles(l) for l in range(1, 4)]
    for a, f in zip(adopted.transfers[1:], fresh.transfers[1:]):
        assert a.getSize() == f.getSize()
        d = a.copy()
        d.axpy(-1.0, f)
        assert d.norm() == 0.0                          # the same interpolation weights
    for a, f in zip(adopted.state_weights[1:], fresh.state_weights[1:]):
        assert (a is None) == (f is None) and (a is None or (a - f).norm() == 0.0)


@pytest.mark.parametrize("h", [0.125, 1.0])
def test_the_top_transfer_interpolates_states_as_the_interpolation_does(h):
    """A grid-sequencing state interpolated through the finer multigrid's top transfer,
    ``2 (P/2)``: (P/2)ᵀ transposed back below a rediscretised top (h = 0.125), P/2 above a
    Galerkin level (h = 1), equal bit for bit to ``P`` itself; refused (False) for a
    lattice that is not the level below."""
    fine = Lattice(47, 81, h, False, PETSc.COMM_WORLD)
    mg = _hierarchy(fine, coarse_nodes=20)
    coarse = coarse_lattice(fine)             # a lattice of its own, of the level's layout
    assert coarse is not mg.levels[-2].lattice
    assert mg.rediscretized[-2] == (h == 0.125)
    U, X, Y = coarse.da.createGlobalVec(), fine.da.createGlobalVec(), fine.da.createGlobalVec()
    U.setRandom()
    assert mg.interpolate(coarse, U, X)
    P = interpolation(coarse, fine)
    P.mult(U, Y)
    assert np.array_equal(X.getArray(), Y.getArray())
    other = coarse_lattice(coarse)
    assert not mg.interpolate(other, other.da.createGlobalVec(), X)
    for obj in (U, X, Y, P):
        obj.destroy()


def test_a_hierarchy_is_kept_only_where_the_finer_one_would_build_it():
    fine = Lattice(47, 81, 0.125, False, PETSc.COMM_WORLD)
    coarse = coarse_lattice(fine)
    J = coarse.da.createMatrix()
    # its top rediscretised in the finer hierarchy, more nodes than the coarsening's stop
    assert _hierarchy(coarse).keep(J) is not None
    assert _hierarchy(coarse, coarse_nodes=24 * 41).keep(J) is None    # 984 nodes: a stop
    wide = Lattice(24, 41, 1.0, False, PETSc.COMM_WORLD)             # spacing 1: Galerkin
    assert _hierarchy(wide, coarse_nodes=20).keep(J) is None


def test_keeping_grid_sequencing_hierarchies_changes_no_number():
    """Two grid-sequencing lattices (spacing 0.5 and 0.25, both kept with 200 coarse
    nodes) under a spacing-0.125 one: the same operators from the same states, so the same
    iterations and the same solution (equal here, the same arithmetic in the same order;
    1e-13 leaves room for round-off only)."""
    scene = scene_from_dict({"domain": {"width": 10.0, "depth": 5.0, "spacing": 0.125},
                             "model": {"effects": ["splitting", "merging"]},
                             "loads": [{"x": 5.0, "force": 1.0, "angle": 90.0, "width": 1.0}]})
    nz, nx = scene.domain.shape
    lattice = Lattice(nz, nx, 0.125, False, PETSc.COMM_WORLD)
    common = {"fcm_grid_sequence": "2", "fcm_mg_coarse_nodes": "200"}
    PETSc.Log.begin()                   # (idempotent) logging on, as -log_view would
    # one MatTranspose per transfer built above a rediscretised level, in the solve's stage
    # and the grid-sequencing one
    transposes = PETSc.Log.Event("MatTranspose")

    def count() -> int:
        return sum(int(transposes.getPerfInfo(stage)["count"])
                   for stage in (None, events.GRID_SEQUENCING.id))
    start = count()
    kept = solve(Problem.from_scene(scene), lattice, {**common, "fcm_mg_keep_hierarchy": "1"})
    middle = count()
    own = solve(Problem.from_scene(scene), lattice, {**common, "fcm_mg_keep_hierarchy": "0"})
    # hierarchies of spacing 1 (Galerkin) to 0.5, 0.25, 0.125: own 0 + 1 + 2 transfers above
    # rediscretised levels; kept only each new top's, 0 + 1 + 1
    assert (middle - start, count() - middle) == (2, 3)
    for s in (kept.stats, own.stats):
        assert s.converged and len(s.coarser) == 2
    assert [(s.newton_iterations, s.linear_iterations) for s in kept.stats.levels] == \
        [(s.newton_iterations, s.linear_iterations) for s in own.stats.levels]
    U, V = (lattice.owned_array(s.U) for s in (kept, own))
    assert np.max(np.abs(U - V)) <= 1e-13
