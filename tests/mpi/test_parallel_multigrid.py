"""The lattice hierarchy on split lattices: interpolation exact for linear fields and at
coarse nodes, the same as on one rank, and the Galerkin operators ``Pᵀ A P / 4``."""
from types import SimpleNamespace

import numpy as np
import pytest
from petsc4py import PETSc

from collective import (assert_on_every_rank, global_vec, owned_part, random_field,
                        serial_twin, split_lattice)
from fcm_petsc.chains import geometry
from fcm_petsc.chains.assembly import Discretisation
from fcm_petsc.chains.multigrid import LatticeMultigrid, coarse_lattice, interpolation
from fcm_petsc.chains.problem import Problem

# (nz, nx) per split at spacing 0.25: an odd and an even number of columns (even: the last
# node of every odd coarse row is one no fine node interpolates from; periodic lattices
# need an even period to coarsen), rows split at odd rows (49 rows: 25 + 24, 13 + 3 × 12;
# 29: 15 + 14) and at even ones (48 and 32 rows), columns at odd and even columns; large
# enough that every rank owns >= 3 nodes of the coarse lattice.  "corner": nz = 3 mod 4, whose
# shifted last coarse row has no row below its node x = 0 (extrapolated along the row).
SHAPES = {
    "odd": {"rows": (49, 17), "columns": (13, 49), "both": (29, 29)},
    "even": {"rows": (48, 18), "columns": (13, 52), "both": (32, 30)},
    "corner": {"rows": (51, 17), "columns": (15, 49), "both": (31, 29)},
}


def hierarchy_pair(split, parity, periodic=False):
    fine = split_lattice(split, SHAPES[parity], periodic=periodic)
    coarse = coarse_lattice(fine)
    assert coarse is not None, fine.ownership_ranges()
    return fine, coarse


def interpolated(coarse, fine, field):
    """``P`` applied to the coarse vector of the global ``(nz, nx, 6)`` array ``field``."""
    vf = fine.da.createGlobalVec()
    interpolation(coarse, fine).mult(global_vec(coarse, field), vf)
    return fine.owned_array(vf)


@pytest.mark.parametrize("parity, periodic", [("odd", False), ("even", False), ("even", True),
                                              ("corner", False)])
def test_interpolation_is_exact_for_linear_fields(split, parity, periodic):
    fine, coarse = hierarchy_pair(split, parity, periodic)

    def linear(x, z):   # periodic: constant in x; a different constant for every chain
        return ((0.0 if periodic else 2.0) * x - 3.0 * z + 1.0)[..., None] + np.arange(6)

    got = interpolated(coarse, fine, linear(*geometry.node_coordinates(coarse.nz, coarse.nx,
                                                                       coarse.h)))
    # weights 1, ½ + ½ or 3/2 - ½ that sum to one: exact up to the round-off of the field's
    # values (|field| <= 35 here; measured <= 3.6e-15)
    err = np.max(np.abs(got - linear(*fine.owned_coordinates())))
    assert_on_every_rank(err < 1e-12, f"interpolation of a linear field off by {err:.2e}")


@pytest.mark.parametrize("parity", ["odd", "even"])
def test_interpolation_keeps_coarse_values_and_equals_one_rank(split, parity):
    fine, coarse = hierarchy_pair(split, parity)
    field = random_field(coarse, seed=3)
    got = interpolated(coarse, fine, field)
    # fine node (2J, 2I + J mod 2) is coarse node (J, I): its value is copied
    j, i = fine.rows.reshape(fine.block.shape), fine.cols.reshape(fine.block.shape)
    on = (j % 2 == 0) & ((i - (j // 2) % 2) % 2 == 0)
    J, I = j[on] // 2, (i[on] - (j[on] // 2) % 2) // 2
    assert_on_every_rank(np.array_equal(got[on], field[J, I]), "coarse node values changed")
    # the whole of P against the same lattices on one rank: every row sums at most two
    # terms, so the parallel and the serial product agree to the last bit
    serial = interpolated(serial_twin(coarse), serial_twin(fine), field)
    assert_on_every_rank(np.array_equal(got, owned_part(fine, serial)),
                         "P differs from one rank's")


def multigrid(lattice, rediscretize_spacing, state, max_levels=3, pc_too=False):
    """The hierarchy below ``lattice`` with its coarse operators at the global ``state``
    ``(nz, nx, 6)`` of a loaded nonlinear scene, and the fine Jacobian there (and the PCMG
    that uses them, ``pc_too``)."""
    width = (lattice.nx - 1) * lattice.h
    loads = (SimpleNamespace(x=0.4 * width, force=1.0, angle=80.0, width=1.0),)
    disc = Discretisation(lattice, Problem(np.ones(6), 1.0, True, False, "traction", loads))
    mg = LatticeMultigrid(disc, max_levels=max_levels, coarse_nodes=10,
                          rediscretize_spacing=rediscretize_spacing, galerkin_cycles=2)
    X = global_vec(lattice, state)
    A = jacobian(disc, X)
    pc = PETSc.PC().create(comm=lattice.da.getComm())
    pc.setType(PETSc.PC.Type.MG)
    mg.configure(pc)
    mg.update(X, A, pc)
    return (mg, A, pc) if pc_too else (mg, A)


def jacobian(disc, X, A=None):
    """``disc``'s Jacobian at the global state vector ``X`` (into ``A`` where given)."""
    if A is None:
        A = disc.create_matrix()
    disc.assemble_jacobian(disc.lattice.to_local(X, disc.lattice.da.createLocalVec()).copy(), A)
    return A


@pytest.mark.parametrize("parity", ["odd", "even"])
def test_galerkin_operators_are_restricted_products_and_equal_one_rank(split, parity):
    L = split_lattice(split, SHAPES[parity])
    state = random_field(L, seed=11, low=0.5, high=2.0)
    mg, A = multigrid(L, 0.0, state)       # every coarse level Galerkin
    assert mg.nlevels == 3, mg.describe()
    mg_serial, _ = multigrid(serial_twin(L), 0.0, state)
    assert mg_serial.describe() == mg.describe()
    finer = A
    for l in (1, 0):
        lat = mg.levels[l].lattice
        field = random_field(lat, seed=20 + l)
        v = global_vec(lat, field)
        # R A P v = Pᵀ (A (P v)) / 4, plus v on the nodes no fine node interpolates from
        P = interpolation(lat, mg.levels[l + 1].lattice)
        Pv, APv, want = P.createVecLeft(), P.createVecLeft(), P.createVecRight()
        P.mult(v, Pv)
        finer.mult(Pv, APv)
        P.multTranspose(APv, want)
        want.scale(0.25)
        dead = mg.dead[l]     # present below every lattice with an even number of columns
        assert (dead is not None) == (mg.levels[l + 1].lattice.nx % 2 == 0), (l, mg.describe())
        if dead is not None:
            want.axpy(1.0, v * dead)
        got = mg.operators[l].createVecLeft()
        mg.operators[l].mult(v, got)
        got_serial = mg_serial.operators[l].createVecLeft()
        mg_serial.operators[l].mult(global_vec(mg_serial.levels[l].lattice, field), got_serial)
        scale = max(1.0, want.norm(PETSc.NormType.INFINITY))
        got, want = lat.owned_array(got), lat.owned_array(want)
        # one product against three matrix-vector products (and against one rank's): the same
        # terms summed in other orders, a few ulps of the result; measured <= 7e-16
        err = np.max(np.abs(got - want)) / scale
        assert_on_every_rank(err < 1e-14, f"level {l}: |R A P v - Pᵀ A P v / 4| = {err:.2e}")
        serial = owned_part(lat, mg_serial.levels[l].lattice.owned_array(got_serial))
        err = np.max(np.abs(got - serial)) / scale
        assert_on_every_rank(err < 1e-14, f"level {l}: differs from one rank's by {err:.2e}")
        finer = mg.operators[l]


@pytest.mark.parametrize("parity", ["odd", "even"])
def test_a_rebuild_updates_the_galerkin_operators_in_place(split, parity):
    """A second update at another state: every Galerkin level keeps its matrix (the smoother
    and PCMG's residual hold it), whose values are the new state's R A P, and an SOR sweep
    with it is the sweep of a fresh copy (SOR caches its inverse diagonal on the matrix)."""
    L = split_lattice(split, SHAPES[parity])
    mg, A, pc = multigrid(L, 0.0, random_field(L, seed=11, low=0.5, high=2.0), pc_too=True)
    first = list(mg.operators[:-1])
    sweeps = []
    for l, op in enumerate(first):
        sor = sor_pc(op)
        b, x = op.createVecs()
        b.setRandom()
        sor.apply(b, x)                     # (computes and caches op's inverse diagonal)
        sweeps.append((sor, b, x))
    X = global_vec(L, random_field(L, seed=12, low=0.5, high=2.0))
    fine = mg.levels[-1]
    A = jacobian(fine, X, A)
    mg.update(X, A, pc)
    finer = A
    for l in (1, 0):
        op = mg.operators[l]
        assert op is first[l], f"level {l}: a new matrix"
        want = finer.ptap(mg.transfers[l + 1])
        if mg.dead[l] is not None:
            want.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, False)
            want.setDiagonal(mg.dead[l], PETSc.InsertMode.ADD_VALUES)
        diff = want.copy()
        diff.axpy(-1.0, op, PETSc.Mat.Structure.DIFFERENT_NONZERO_PATTERN)
        # the same product of the same matrices, its off-rank terms summed in the order they
        # arrive: a few ulps of the largest row sum (measured <= 7.8e-16 of 1 on 4 ranks)
        err = diff.norm(PETSc.NormType.INFINITY) / want.norm(PETSc.NormType.INFINITY)
        assert err < 1e-14, f"level {l}: differs from the new R A P by {err:.2e}"
        sor, b, x = sweeps[l]
        sor.apply(b, x)
        y = x.duplicate()
        sor_pc(op.duplicate(copy=True)).apply(b, y)
        # the same sweep of the same values: equal to the last bit
        assert_on_every_rank(np.array_equal(x.getArray(), y.getArray()),
                             f"level {l}: SOR sweeps with a stale diagonal")
        finer = op


def sor_pc(op):
    """PETSc's SOR preconditioner (one symmetric sweep of each rank's rows) with ``op``."""
    pc = PETSc.PC().create(comm=op.getComm())
    pc.setType(PETSc.PC.Type.SOR)
    pc.setOperators(op, op)
    return pc


def test_rediscretised_levels_see_the_restricted_state(split):
    """Normalised full weighting maps a uniform state to itself, so the rediscretised
    coarse operator of a uniform fine state is the coarse Jacobian at that state.  (An odd
    number of columns: with an even one the coarse nodes no fine node interpolates from get
    state 0, and the rows next to them differ.)"""
    L = split_lattice(split, SHAPES["odd"])
    mg, _ = multigrid(L, 10.0, np.full((L.nz, L.nx, 6), 1.3), max_levels=2)
    coarse = mg.levels[0]
    C = coarse.lattice
    Xc = C.da.createGlobalVec()
    Xc.set(1.3)
    want = coarse.create_matrix()
    coarse.assemble_jacobian(C.to_local(Xc, C.da.createLocalVec()).copy(), want)
    v = global_vec(C, random_field(C, seed=5))
    a, b = want.createVecLeft(), want.createVecLeft()
    want.mult(v, a)
    mg.operators[0].mult(v, b)
    # the restricted uniform state is 1.3 up to the round-off of weights summing to one;
    # measured <= 2.4e-16 of the largest entry
    scale = max(1.0, a.norm(PETSc.NormType.INFINITY))
    err = np.max(np.abs(C.owned_array(a) - C.owned_array(b))) / scale
    assert_on_every_rank(err < 1e-14, f"rediscretised operator off by {err:.2e}")
