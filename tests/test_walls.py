"""Rigid frictionless walls (``lateral = "wall"``, ``bottom = "wall"``): exact states, the mirror
extension, frictionlessness, force balance, symmetry, the Jacobian, the multigrid, 1 against 2
ranks, and the scenes refused.

The walled box is the fundamental domain of its mirror extension: the scheme's wall rows are the
extension's rows restricted to the box.  So a box of width W is, node for node, the x-periodic
slab of width 2W loaded by the loads and their mirror images; that slab conserves every row's
force to round-off, hence so does the box, and the bottom carries the applied vertical force to
round-off.  Solves use tight tolerances (``TIGHT``): "round-off" below means 1e-10 relative to the
largest density, well above the ~1e-13 the linear solves reach and far below any
discretisation error.
"""
from types import SimpleNamespace

import h5py
import numpy as np
import pytest
from petsc4py import PETSc

from conftest import assert_jacobian_matches_finite_differences, fcm_run
from fcm_petsc.bench.measure import run_case
from fcm_petsc.chains import geometry
from fcm_petsc.physics import model
from fcm_petsc.chains.assembly import Discretisation
from fcm_petsc.chains.diagnostics import check
from fcm_petsc.chains.lattice import Lattice
from fcm_petsc.chains.multigrid import coarse_lattice, interpolation
from fcm_petsc.chains.problem import Problem
from fcm_petsc.physics.loads import load_profile
from fcm_petsc.scene import SceneError, parse_scene
from fcm_petsc.chains.solver import solve

TIGHT = {"snes_rtol": "1e-12", "snes_atol": "1e-13", "ksp_rtol": "1e-12"}
ROUND_OFF = 1e-10
WALLS = [(True, False), (False, True), (True, True)]   # (side walls, bottom wall)


def box(width, depth, h, side_walls=True, bottom_wall=True, periodic=False):
    nz, nx = geometry.lattice_shape(width, depth, h, periodic)
    return Lattice(nz, nx, h, periodic, PETSc.COMM_WORLD, side_walls=side_walls,
                   bottom_wall=bottom_wall)


def problem(loads=(), linearized=False, surface="traction", merging=True):
    loads = tuple(SimpleNamespace(x=x, force=f, angle=a, width=w) for x, f, a, w in loads)
    bg = np.ones(6) if merging else np.zeros(6)
    return Problem(bg, 1.0, merging, linearized, surface, loads)


def densities(lattice, pb, options=TIGHT, **kw):
    """Owned densities (a 1-rank test: the whole lattice) and the solution."""
    solution = solve(pb, lattice, dict(options), **kw)
    return solution.densities(), solution


def stress_response(P, pb):
    s, bg = model.stress(P), model.stress(pb.background)
    return {c: s[c] - bg[c] for c in s}


# -- exact states ----------------------------------------------------------------------------
@pytest.mark.parametrize("side_walls, bottom_wall", WALLS)
@pytest.mark.parametrize("surface", ["traction", "inflow"])
@pytest.mark.parametrize("depth", [4.0, 4.2])        # the last row even (19 rows) or odd (20)
def test_isotropic_background_is_an_exact_solution_with_walls(side_walls, bottom_wall, surface,
                                                              depth):
    L = box(8.0, depth, 0.25, side_walls, bottom_wall)
    assert L.nz % 2 == (1 if depth == 4.0 else 0)
    d = Discretisation(L, problem(surface=surface))
    X = L.da.createGlobalVec()
    X.set(1.0)
    F = d.residual(L.to_local(X, L.da.createLocalVec()).copy())
    assert np.max(np.abs(F)) < 1e-13      # every row is exact: a sum of O(1) terms

    rng = np.random.default_rng(3)

    def perturbed(U):          # Newton must find its way back from here
        L.owned_array(U, readonly=False)[...] = 1.0 + 0.2 * rng.random(L.block.shape + (6,))
    P, solution = densities(L, problem(surface=surface), initial=perturbed)
    assert solution.stats.newton_iterations > 0
    assert np.max(np.abs(P - 1.0)) < ROUND_OFF


# -- the mirror extension --------------------------------------------------------------------
@pytest.mark.parametrize("linearized, force, scheme", [(True, 1.0, "second-order"),
                                                       (False, 0.3, "second-order"),
                                                       (False, 0.3, "positive")])
def test_walled_box_is_the_periodic_slab_of_its_mirror_extension(linearized, force, scheme):
    """A tilted load 8 from the left wall of a 16-wide box and, on a 32-periodic slab, the same
    load plus its mirror image: the fields agree at every node of the box.  The Gaussians'
    tails beyond the walls (e^-32) are below round-off."""
    h, depth = 0.25, 4.0
    P, _ = densities(box(16.0, depth, h, bottom_wall=False),
                     problem([(8.0, force, 70.0, 1.0)], linearized), scheme=scheme)
    Pp, _ = densities(box(32.0, depth, h, False, False, periodic=True),
                      problem([(8.0, force, 70.0, 1.0), (24.0, force, 110.0, 1.0)], linearized),
                      scheme=scheme)
    n = P.shape[1] - 1                   # spacings across the box
    scale = np.max(np.abs(Pp))
    assert np.max(np.abs(P[0::2] - Pp[0::2, :n + 1])) < ROUND_OFF * scale    # even rows 0..W
    assert np.max(np.abs(P[1::2, :n] - Pp[1::2, :n])) < ROUND_OFF * scale    # odd h/2..W-h/2


@pytest.mark.parametrize("linearized, force", [(True, 1.0), (False, 0.3)])
@pytest.mark.parametrize("width, depth", [(12.0, 4.0), (12.25, 4.2)])  # even/odd columns, rows
def test_centred_load_in_a_walled_box_is_mirror_symmetric(linearized, force, width, depth):
    L = box(width, depth, 0.25)
    P, _ = densities(L, problem([(width / 2, force, 90.0, 1.0)], linearized))
    n = L.nx - 1
    image = P[..., model.MIRROR_X]          # the field seen in the vertical mirror x = W/2
    scale = np.max(np.abs(P))
    assert np.max(np.abs(P[0::2] - image[0::2, ::-1])) < ROUND_OFF * scale
    assert np.max(np.abs(P[1::2, :n] - image[1::2, n - 1::-1])) < ROUND_OFF * scale


# -- frictionless walls and force balance -----------------------------------------------------
@pytest.mark.parametrize("linearized, force", [(True, 1.0), (False, 0.3)])
@pytest.mark.parametrize("angle", [90.0, 70.0])
def test_walls_take_normal_force_only_and_balance_the_load(linearized, force, angle):
    L = box(12.0, 4.0, 0.25)
    pb = problem([(6.0, force, angle, 1.0)], linearized)
    P, _ = densities(L, pb)
    s = stress_response(P, pb)
    n = L.nx - 1
    scale = np.max(np.abs(P))
    # σ_xz = (√3/4)(P5 - P4 + P2 - P1) vanishes on the side walls' nodes and on the bottom
    assert np.max(np.abs(s["xz"][0::2, [0, n]])) < ROUND_OFF * scale
    assert np.max(np.abs(s["xz"][-1, :n])) < ROUND_OFF * scale
    d = check(L, P, pb.background, pb.applied_force())
    Fx, Fz = pb.applied_force()
    # vertical: every row, the bottom's included, carries the applied force (conservation)
    assert np.max(np.abs(d.row_force_z - Fz)) < ROUND_OFF * Fz
    # horizontal: the top carries F_x but the share of the two corner nodes (the wall takes it
    # there: σ_xz = 0), the frictionless bottom nothing, the side walls the rest
    x = np.arange(L.nx) * L.h
    g = load_profile(x, L.h, 6.0, 1.0, None, geometry.row_weights(0, np.arange(L.nx), L.nx, True))
    assert abs(d.row_force_x[0] - Fx * (1 - 0.5 * L.h * (g[0] + g[-1]))) < ROUND_OFF * force
    assert abs(d.row_force_x[-1]) < ROUND_OFF * force


def side_wall_force(L, P, pb) -> float:
    """∫ (σ_xx(W, z) - σ_xx(0, z)) dz - background, by the trapezoidal rule over the rows.

    On odd rows the node h/2 inside the wall stands in for the wall: σ_xx is mirror-even across
    the wall, so the two differ by O(h²), the order of the quadrature itself.
    """
    sxx = stress_response(P, pb)["xx"]
    n = L.nx - 1
    right = np.where(np.arange(L.nz) % 2 == 0, sxx[:, n], sxx[:, n - 1])
    f = right - sxx[:, 0]
    return L.h * geometry.ROW_FACTOR * (f.sum() - 0.5 * (f[0] + f[-1]))


def test_side_walls_push_back_the_applied_horizontal_force():
    """The wall forces are a quadrature of σ_xx along the walls, second order: measured
    relative errors 2.6e-4 at h = 0.5 and 6.4e-5 at h = 0.25.  Asserted: below 1e-3 and
    falling by more than 3 when h halves."""
    errors = []
    for h in (0.5, 0.25):
        L = box(12.0, 4.0, h)
        pb = problem([(6.0, 1.0, 70.0, 1.0)], linearized=True)
        P, _ = densities(L, pb)
        Fx = pb.applied_force()[0]
        errors.append(abs(side_wall_force(L, P, pb) - Fx) / Fx)
    assert errors[0] < 1e-3 and errors[1] < errors[0] / 3, errors


# -- Jacobian ----------------------------------------------------------------------------------
@pytest.mark.parametrize("side_walls, bottom_wall", WALLS)
@pytest.mark.parametrize("nz", [7, 8])
@pytest.mark.parametrize("scheme, merging, linearized, surface", [
    ("second-order", True, False, "traction"), ("second-order", True, False, "inflow"),
    ("first-order", True, False, "traction"), ("positive", True, False, "traction"),
    ("second-order", False, False, "traction"), ("second-order", True, True, "traction"),
    ("first-order", False, False, "inflow")])
def test_walled_jacobian_matches_finite_differences(side_walls, bottom_wall, nz, scheme, merging,
                                                    linearized, surface):
    L = Lattice(nz, 10, 0.5, False, PETSc.COMM_WORLD, side_walls=side_walls,
                bottom_wall=bottom_wall)
    d = Discretisation(L, problem([(2.0, 1.0, 70.0, 0.6)], linearized, surface, merging), scheme)
    assert_jacobian_matches_finite_differences(d)
    A = d.create_matrix()
    X = L.da.createGlobalVec()
    X.set(1.0)
    d.assemble_jacobian(L.to_local(X, L.da.createLocalVec()).copy(), A)
    info = A.getInfo()
    # the matrix holds exactly the pattern's entries (its value arrays are made to measure)
    assert info["nz_used"] == sum(cols.size for _, cols in d._pattern())


# -- multigrid ---------------------------------------------------------------------------------
@pytest.mark.parametrize("shape", [(13, 17), (14, 18), (12, 21), (15, 17)])
def test_walled_interpolation_keeps_inactive_nodes_apart(shape):
    """Inactive fine nodes take an inactive coarse node's value (weight 1), no active fine node
    reads an inactive coarse one, and active nodes get linear fields exactly (but for the right
    wall node of the last row when nz = 3 mod 4: its coarse row has no row below, so it copies
    the wall node of the row above)."""
    fine = Lattice(*shape, 0.25, False, PETSc.COMM_WORLD, side_walls=True, bottom_wall=True)
    coarse = coarse_lattice(fine)
    P = interpolation(coarse, fine)
    ai, aj, av = P.getValuesCSR()
    dead_coarse = np.zeros(P.getSize()[1], dtype=bool)
    dead_coarse[coarse.global_dof(coarse.owned[coarse.inactive][:, None], np.arange(6))] = True
    dead_fine = np.zeros(P.getSize()[0], dtype=bool)
    dead_fine[fine.global_dof(fine.owned[fine.inactive][:, None], np.arange(6))] = True
    for r in range(P.getSize()[0]):
        cols, vals = aj[ai[r]:ai[r + 1]], av[ai[r]:ai[r + 1]]
        if dead_fine[r]:
            assert len(cols) == 1 and dead_coarse[cols[0]] and vals[0] == 1.0
        else:
            assert not dead_coarse[cols].any()
    vc = coarse.da.createGlobalVec()
    xc, zc = coarse.owned_coordinates()
    vc.setArray(np.repeat((2 * xc - 3 * zc + 1).ravel(), 6))
    vf = fine.da.createGlobalVec()
    P.mult(vc, vf)
    xf, zf = fine.owned_coordinates()
    active = ~fine.inactive
    if fine.nz % 4 == 3:
        active &= ~((fine.rows == fine.nz - 1) & (fine.cols == fine.nx - 1))
    got = vf.getArray().reshape(-1, 6)[active]
    # weights 1, ½ + ½ or 3/2 - ½ summing to one: round-off of values up to 20
    assert np.allclose(got, (2 * xf - 3 * zf + 1).ravel()[active, None], rtol=0, atol=1e-12)


@pytest.mark.parametrize("bottom_wall", [False, True])
def test_walled_linear_iterations_do_not_grow_with_refinement(bottom_wall):
    """Measured (tilted load, rtol 1e-8): 5, 5, 4 iterations at h = 0.5, 0.25, 0.125, as with
    open sides (5, 5, 5)."""
    its = []
    for h in (0.5, 0.25, 0.125):
        L = box(20.0, 10.0, h, bottom_wall=bottom_wall)
        solution = solve(problem([(10.0, 1.0, 70.0, 1.0)], linearized=True), L,
                         {"ksp_rtol": "1e-8"})
        its += solution.stats.linear_iterations_per_step
    assert max(its) <= 6 and max(its) - min(its) <= 1, its


# -- parallel, output --------------------------------------------------------------------------
@pytest.mark.mpi
def test_one_and_two_ranks_agree_in_a_walled_box(write_scene, tmp_path):
    scene = write_scene(width=12.0, depth=4.0, spacing=0.25, lateral="wall",
                        loads=((6.0, 0.3, 70.0, 1.0),))
    scene.write_text(scene.read_text().replace("[model]", 'bottom = "wall"\n[model]', 1))
    fields = []
    for n in (1, 2):
        out = tmp_path / f"r{n}.h5"
        r = fcm_run([scene, "-o", out, "-snes_rtol", "1e-12", "-snes_atol", "1e-13"], nprocs=n)
        assert r.returncode == 0, r.stderr
        with h5py.File(out) as f:
            assert f.attrs["mpi_size"] == n
            assert (f.attrs["lateral"], f.attrs["bottom"]) == ("wall", "wall")
            assert f.attrs["inactive_nodes"] == "last node of every odd row"
            P, szz = f["P"][...], f["stress/zz"][...]
        # inactive nodes, and only they, hold NaN
        assert np.isnan(P[1::2, -1]).all() and np.isnan(szz[1::2, -1]).all()
        assert np.isfinite(P[0::2]).all() and np.isfinite(P[1::2, :-1]).all()
        fields.append(P)
    # the two runs differ by round-off and the block-Jacobi smoothing (test_parallel.py)
    assert np.allclose(fields[0], fields[1], rtol=0, atol=1e-10 * np.nanmax(fields[0]),
                       equal_nan=True)


# -- scenes refused ----------------------------------------------------------------------------
WALLED = '[domain]\nwidth = 12.0\ndepth = 4.0\nspacing = 0.25\nlateral = "{lateral}"\n' \
         'bottom = "{bottom}"\nsurface = "{surface}"\n[model]\n{model}\n'


def walled(lateral="wall", bottom="open", surface="traction", model=""):
    return parse_scene(WALLED.format(lateral=lateral, bottom=bottom, surface=surface,
                                     model=model), "box.toml")


@pytest.mark.parametrize("kw, words", [
    (dict(model='background = {family = "A", q = 1.5}'),
     ['background = {family = "A", q = 1.5}', "side walls", "P0 = P3"]),
    (dict(lateral="open", bottom="wall", model='background = {family = "B", q = 1.5}'),
     ["bottom wall", "P1 = P5"]),
    (dict(model="background = [2, 4, 2, 0.5, 0.25, 0.5]"), ["side walls", "P4 = P5"]),  # A, q = 2
    (dict(lateral="periodic", bottom="wall"), ['bottom = "wall"', "singular"]),
    (dict(bottom="closed"), ['bottom = "closed"', '"open", "wall"']),
])
def test_walls_refuse_what_they_cannot_hold(kw, words):
    with pytest.raises(SceneError) as err:
        walled(**kw)
    message = str(err.value)
    assert "\n" not in message and message.startswith("box.toml: ")
    for word in words:
        assert word in message


def test_walls_off_the_lattice_are_refused():
    with pytest.raises(SceneError, match="multiple of spacing"):
        parse_scene('[domain]\nwidth = 12.1\ndepth = 4\nspacing = 0.25\nlateral = "wall"\n')


def test_walls_accept_mirror_symmetric_states():
    assert walled(model='background = {family = "B", q = 1.5}').domain.side_walls
    assert walled(bottom="wall", model='background = {family = "A", q = 1.0}').domain.bottom_wall
    assert walled(lateral="periodic", bottom="wall", surface="inflow").domain.bottom == "wall"
    assert walled(model='effects = ["splitting"]').domain.lateral == "wall"


def test_a_walled_scene_is_the_same_through_fcm_run_and_the_benchmark(tmp_path):
    """One lattice constructor for every run of a scene: the benchmark's runner solves a walled
    box as fcm-run does, not as an open one.  Both one rank, the same arithmetic in two
    processes: equal to round-off (numpy's vectorised sums depend on the arrays' alignment,
    measured 1.4e-15 apart); the open box's densities differ from the walled one's by 0.18."""
    scene = {"domain": {"width": 12.0, "depth": 5.0, "spacing": 0.5, "lateral": "wall",
                        "bottom": "wall"},
             "loads": [{"x": 4.0, "force": 0.3, "angle": 90.0, "width": 1.0}]}
    path = tmp_path / "walls.toml"
    path.write_text('[domain]\nwidth = 12.0\ndepth = 5.0\nspacing = 0.5\nlateral = "wall"\n'
                    'bottom = "wall"\n[[loads]]\nx = 4.0\nforce = 0.3\nangle = 90.0\nwidth = 1.0\n')
    r = fcm_run([path, "-o", tmp_path / "walls.h5"])
    assert r.returncode == 0, r.stderr
    with h5py.File(tmp_path / "walls.h5") as f:
        written = f["P"][...]
    run = run_case(scene, "mg", {}, keep=True)
    try:
        assert run.ok and run.lattice.side_walls and run.lattice.bottom_wall
        P = run.solution.densities()
        inactive = run.lattice.inactive.reshape(run.lattice.block.shape)
        assert np.isnan(written[inactive]).all()           # no point of the box
        assert np.max(np.abs(P - written)[~inactive]) < 1e-12
    finally:
        run.release()
