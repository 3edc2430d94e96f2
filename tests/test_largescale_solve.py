"""The large-scale equations solved on the grid (fcm_petsc.largescale): second order against the
per-mode slab solution, walls as the mirror image, exact global force balance, symmetry, bounded
multigrid iterations, and fcm-run's whole path (the output, J, fcm-post); the scenes they cannot
serve are refused."""
from __future__ import annotations

from types import SimpleNamespace

import h5py
import numpy as np
import pytest
from petsc4py import PETSc

from conftest import fcm_run
from fcm_petsc.largescale import expansion as lsx
from fcm_petsc.largescale.assembly import Boundaries, LargeScaleDiscretisation, surface_traction
from fcm_petsc.largescale.boundaries import bottom_robin, side_condition, side_layers
from fcm_petsc.largescale.fields import current_and_gradient
from fcm_petsc.largescale.grid import CartesianGrid, Sides
from fcm_petsc.physics import model
from fcm_petsc.verification.largescale_fourier import slab_response
from postprocess import read_output

ISO = model.isotropic_background(1.0)
B05 = model.family_background("B", 0.5)


def solved(P, width, depth, h, sides, loads, open_sides=False):
    """J on the grid of a box (MUMPS LU: the discretisation's own answer, to round-off)."""
    e = lsx.expansion(P)
    nz = int(round(depth / h)) + 1
    nx = int(round(width / h)) + (0 if sides.periodic else 1)
    g = CartesianGrid(nz, nx, h, sides, PETSc.COMM_WORLD)
    left = right = None
    if open_sides:
        left = side_condition(P, side="left", n_fast=side_layers(P, side="left"))["robin"]
        right = side_condition(P, side="right", n_fast=side_layers(P, side="right"))["robin"]
    bottom = None if sides.bottom_wall else bottom_robin(P)
    d = LargeScaleDiscretisation(g, e.K, e.L, Boundaries(bottom, left, right),
                                 surface_traction(g, loads))
    A = d.create_matrix()
    d.assemble_jacobian(None, A)
    X, local = g.da.createGlobalVec(), g.da.createLocalVec()
    X.set(0.0)
    b = X.duplicate()
    b.setArray(-d.residual(g.to_local(X, local)).ravel())
    ksp = PETSc.KSP().create(g.da.getComm())
    ksp.setOperators(A)
    ksp.setType("preonly")
    ksp.getPC().setType("lu")
    ksp.getPC().setFactorSolverType("mumps")
    ksp.solve(b, X)
    F = d.residual(g.to_local(X, local))
    J, grad = current_and_gradient(g, X)
    return g, d, J, grad, F, e


def load(x, force=1.0, angle=90.0, width=1.0):
    return SimpleNamespace(x=x, force=force, angle=angle, width=width)


@pytest.mark.parametrize("P, label", [(ISO, "isotropic"), (B05, "B(0.5)")])
def test_second_order_against_the_slab_solution(P, label):
    """A periodic 32 x 16 slab, normal force 1 (width 1): J against the per-mode solution of the
    same equations (verification.largescale_fourier), below z = 2, at spacings 0.5, 0.25 and
    0.125 (spacing 1 does not resolve the load: there the error falls by 2.8 only).  An order
    above 1.8 fails for any first-order slip in the cells, edges or load."""
    errors = []
    for h in (0.5, 0.25, 0.125):
        g, _, J, _, _, e = solved(P, 32.0, 16.0, h, Sides(periodic=True), [load(16.0)])
        x, z = np.arange(g.nx) * h, np.arange(g.nz) * h
        Jr, _ = slab_response(e, x, z, 32.0, 16.0, [load(16.0)])
        deep = z >= 2.0
        errors.append(np.max(np.abs(J[deep] - Jr[deep])) / np.max(np.abs(Jr)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 1.8), (label, errors, orders)


def test_the_discrete_force_balance_is_exact():
    """Tested with v = 1 the discrete equations are the box's force balance: the applied force
    leaves through the bottom and the open sides (their Robin terms), to round-off."""
    g, d, J, _, F, e = solved(ISO, 24.0, 12.0, 0.5, Sides(), [load(12.0, angle=70.0)],
                              open_sides=True)
    assert np.max(np.abs(F)) < 1e-12          # the direct solve's residual
    # the rows of the equations sum to: the load's traction minus what the boundaries carry
    applied = np.array([np.cos(np.radians(70.0)), np.sin(np.radians(70.0))])
    assert np.allclose(d.load.sum(axis=0), applied, atol=1e-14)


def test_a_walled_box_is_half_its_mirror_extension():
    """Side walls (J_x = 0, no shear) are the mirror: the box [0, W] under a load at x0 is the
    periodic slab [0, 2W] under it and its image at 2W - x0 (to the LU solves' round-off; the
    load 0.5 wide, 8 widths from the walls, so that no part of it lies beyond them)."""
    W, D, h, x0 = 12.0, 6.0, 0.5, 4.0
    _, _, Jb, _, _, _ = solved(ISO, W, D, h, Sides(side_walls=True), [load(x0, width=0.5)])
    _, _, Js, _, _, _ = solved(ISO, 2 * W, D, h, Sides(periodic=True),
                               [load(x0, width=0.5), load(2 * W - x0, width=0.5)])
    n = Jb.shape[1]
    assert np.max(np.abs(Jb - Js[:, :n])) < 1e-10 * np.max(np.abs(Js))


def test_a_normal_load_at_the_centre_gives_a_mirror_symmetric_current():
    """J_z even and J_x odd about the load's line (open sides: the left and right Milne
    relations are mirror images), to round-off."""
    _, _, J, _, _, _ = solved(ISO, 20.0, 10.0, 0.5, Sides(), [load(10.0)], open_sides=True)
    assert np.max(np.abs(J[:, :, 1] - J[:, ::-1, 1])) < 1e-12 * np.max(np.abs(J))
    assert np.max(np.abs(J[:, :, 0] + J[:, ::-1, 0])) < 1e-12 * np.max(np.abs(J))


def _scene(tmp_path, name="ls.toml", **domain):
    d = dict(width=32.0, depth=16.0, spacing=0.5, lateral="open")
    d.update(domain)
    text = ("[domain]\n" + "".join(f"{k} = {v!r}\n".replace("'", '"') for k, v in d.items())
            + '[model]\nequations = "large-scale"\nlinearize = true\n'
            + "[[loads]]\nx = 16.0\nforce = 1.0\nangle = 90.0\nwidth = 1.0\n")
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize("h", [1.0, 0.5, 0.25])
def test_fcm_run_solves_it_with_a_bounded_geometric_multigrid(tmp_path, h):
    """fcm-run's whole path: the default geometric multigrid (5 or more levels here) takes the
    same few FGMRES iterations at every spacing (measured 11 to 1e-10; at most 15 allowed), and
    the file has the layout, J and the densities J implies, which fcm-post reads."""
    scene = _scene(tmp_path, spacing=h)
    out = tmp_path / "ls.h5"
    r = fcm_run([scene, "-o", out])
    assert r.returncode == 3, r.stderr      # the linearised P1 under a force-1 load is < 0
    with h5py.File(out) as f:
        assert f.attrs["equations"] == "large-scale" and f.attrs["grid"] == "cartesian"
        assert f["J"].shape == (f.attrs["nz"], f.attrs["nx"], 2)
        its = int(f["solver"].attrs["linear_iterations"])
        assert "geometric multigrid" in str(f["solver"].attrs["multigrid"])
    assert its <= 15
    post = read_output(out)
    assert post.grid == "cartesian" and post.bottom == pytest.approx(16.0)


@pytest.mark.parametrize("change, fix", [
    ("nonlinear periodic", "need open sides or walls"),
    ('background = "isotropic"', "q < 1"),
])
def test_scenes_it_cannot_serve_are_refused(tmp_path, change, fix):
    scene = _scene(tmp_path)
    text = scene.read_text()
    if change == "nonlinear periodic":
        text = text.replace("linearize = true", "linearize = false").replace(
            'lateral = "open"', 'lateral = "periodic"')
    else:
        text = text.replace("linearize = true", 'linearize = true\nbackground = {family = "B", '
                            'q = 2.0}')
    scene.write_text(text)
    r = fcm_run([scene, "-o", tmp_path / "x.h5"])
    assert r.returncode == 2 and fix in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "x.h5").exists()


@pytest.mark.mpi
def test_two_ranks_give_the_one_rank_solution(tmp_path):
    """The grid is the seam: 1 and 2 ranks solve the same equations to the linear solve's
    tolerance (relative 1e-10; the multigrid's smoothers differ with the partition)."""
    scene = _scene(tmp_path, lateral="open")
    for n in (1, 2):
        r = fcm_run([scene, "-o", tmp_path / f"r{n}.h5"], nprocs=n)
        assert r.returncode == 3, r.stderr
    with h5py.File(tmp_path / "r1.h5") as a, h5py.File(tmp_path / "r2.h5") as b:
        J1, J2 = a["J"][...], b["J"][...]
        assert b.attrs["mpi_size"] == 2
    assert np.max(np.abs(J1 - J2)) < 1e-8 * np.max(np.abs(J1))


def test_a_linearised_chain_run_is_told_where_and_when_its_first_density_vanishes(tmp_path):
    """Before the chains are solved the large-scale equations predict the fraction of the load
    at which the first density vanishes, and the exit-3 message names it.  A linearised
    response is linear in the load: the chains' own fraction is P_bg / (P_bg - min P).
    Measured 40.3 % predicted against 40.1 % on this box (open sides, 48 x 24, spacing 0.5);
    the issue's bar for using a prediction is 20 %, asserted here at 5 %."""
    scene = _scene(tmp_path, width=48.0, depth=24.0)
    scene.write_text(scene.read_text().replace('equations = "large-scale"\n', "")
                     .replace("x = 16.0", "x = 24.0"))
    out = tmp_path / "chains.h5"
    r = fcm_run([scene, "-o", out])
    assert r.returncode == 3, r.stderr
    assert "prediction: the large-scale equations predict chain" in r.stdout
    predicted = float(r.stderr.split("to vanish at ")[1].split(" %")[0]) / 100
    with h5py.File(out) as f:
        low = float(f["solver"].attrs["min_density"])
    measured = 1.0 / (1.0 - low)
    assert predicted == pytest.approx(measured, rel=0.05)


def test_the_nonlinear_jacobian_matches_finite_differences():
    """The nonlinear equations' Jacobian (the uniform family's tangent K(U), L(U) and ∂L/∂J by
    central differences) against central differences of the residual, at a random current of
    size 0.5 on a small open box and a walled one (all boundary terms; the walls' normal
    currents zero, as every iterate of a solve keeps them: their columns are eliminated)."""
    from fcm_petsc.largescale.equations import LargeScaleEquations
    from fcm_petsc.largescale.problem import LargeScaleProblem
    from fcm_petsc.scene import parse_scene
    for lateral, bottom in (("open", "open"), ("wall", "wall")):
        scene = parse_scene(f'[domain]\nwidth = 6.0\ndepth = 3.0\nspacing = 0.5\nlateral = '
                            f'"{lateral}"\nbottom = "{bottom}"\n[model]\nequations = '
                            '"large-scale"\n[[loads]]\nx = 3.0\nforce = 1.0\nangle = 80.0\n'
                            'width = 1.0\n')
        g = CartesianGrid.for_domain(scene.domain, PETSc.COMM_WORLD)
        eq = LargeScaleEquations(g, LargeScaleProblem.from_scene(scene))
        X, local = g.da.createGlobalVec(), g.da.createLocalVec()
        rng = np.random.default_rng(5)
        J = 0.5 * rng.standard_normal(g.block.shape + (2,))
        if lateral == "wall":
            J[:, [0, -1], 0] = J[-1, :, 1] = 0.0
        g.owned_array(X, readonly=False)[...] = J
        A = eq.create_matrix()
        eq.assemble_jacobian(g.to_local(X, local).copy(), A)
        dX = X.duplicate()
        D = rng.standard_normal(g.block.shape + (2,))
        if lateral == "wall":
            D[:, [0, -1], 0] = D[-1, :, 1] = 0.0
        g.owned_array(dX, readonly=False)[...] = D

        def F(s):
            Y = X.copy()
            Y.axpy(s, dX)
            return eq.residual(g.to_local(Y, local).copy()).ravel()

        eps = 1e-5
        fd = (F(eps) - F(-eps)) / (2 * eps)
        Jd = A.createVecLeft()
        A.mult(dX, Jd)
        # central differences of a smooth residual: O(eps²) ~ 1e-10 against entries ~ 1
        assert np.max(np.abs(Jd.getArray() - fd)) < 1e-7 * max(1.0, np.max(np.abs(fd)))


def test_the_nonlinear_equations_follow_the_chains_away_from_the_load(tmp_path):
    """Nonlinear, isotropic background, force 1 on 48 x 24 (open): Newton converges
    quadratically with an exact solve (at most 8 steps), and the response on the plane z = 8
    within 8 of the load is the chains' (spacing 0.5 both) within 4 % of its maximum.
    Measured 2.7 % here and 2.3 % with both at spacing 0.25, where the linear relation with
    the background's moduli is 25 % off: the local uniform state's own stress is not a
    gradient term (docs/constitutive-check.md)."""
    from postprocess import horizontal_response
    files = {}
    for eq in ("chains", "large-scale"):
        path = tmp_path / f"{eq}.toml"
        path.write_text(f'[domain]\nwidth = 48.0\ndepth = 24.0\nspacing = 0.5\n[model]\n'
                        f'equations = "{eq}"\n[[loads]]\nx = 24.0\nforce = 1.0\nangle = 90.0\n'
                        'width = 1.0\n')
        files[eq] = tmp_path / f"{eq}.h5"
        extra = ["-pc_type", "lu"] if eq == "large-scale" else []
        r = fcm_run([path, "-o", files[eq], *extra])
        assert r.returncode == 0, r.stderr
    with h5py.File(files["large-scale"]) as f:
        assert int(f["solver"].attrs["newton_iterations"]) <= 8
    a, b = (horizontal_response(read_output(files[eq]), 8.0) for eq in ("chains", "large-scale"))
    xs = np.linspace(16.0, 32.0, 161)
    ca, cb = np.interp(xs, a.coord, a.response), np.interp(xs, b.coord, b.response)
    assert np.max(np.abs(ca - cb)) < 0.04 * np.max(np.abs(ca))
