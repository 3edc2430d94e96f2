"""Residual and Jacobian of the lattice scheme: the Jacobian against finite differences,
its exact pattern, and the residual of a uniform state."""
from types import SimpleNamespace

import numpy as np
import pytest
from petsc4py import PETSc

from conftest import assert_jacobian_matches_finite_differences
from fcm_petsc.chains.assembly import Discretisation
from fcm_petsc.solve.matrices import CHUNK_ROWS, _sorted_rows, matrix_on_arrays, value_writer
from fcm_petsc.chains.lattice import Lattice
from fcm_petsc.chains.problem import Problem

LOAD = SimpleNamespace(x=2.0, force=1.0, angle=70.0, width=0.6)
CASES = [  # (surface, periodic, merging, linearized, scheme), on a 7 x 10 lattice
    ("traction", False, True, False, "second-order"), ("inflow", False, True, False, "second-order"),
    ("traction", True, True, False, "second-order"), ("inflow", True, False, False, "second-order"),
    ("traction", False, True, True, "second-order"), ("traction", False, False, False, "second-order"),
    ("traction", False, True, False, "first-order"), ("inflow", True, True, False, "positive"),
    ("traction", False, True, False, "positive"), ("traction", False, True, True, "positive"),
]


def discretisation(surface, periodic, merging, linearized, scheme="second-order", nz=7, nx=10,
                   loads=(LOAD,)):
    lattice = Lattice(nz, nx, 0.5, periodic, PETSc.COMM_WORLD)
    bg = np.ones(6) if merging else np.zeros(6)
    return Discretisation(lattice, Problem(bg, 1.0, merging, linearized, surface, loads), scheme)


@pytest.mark.parametrize("case", CASES)
def test_jacobian_matches_finite_differences(case):
    assert_jacobian_matches_finite_differences(discretisation(*case))


@pytest.mark.parametrize("merging, scheme, per_row", [(True, "second-order", 10),
                                                      (False, "second-order", 6),
                                                      (True, "first-order", 6)])
def test_jacobian_holds_exactly_its_pattern(merging, scheme, per_row):
    d = discretisation("traction", False, merging, False, scheme, nz=9, nx=12)
    A = d.create_matrix()
    L = d.lattice
    X = L.da.createGlobalVec()
    X.set(1.0)
    d.assemble_jacobian(L.to_local(X, L.da.createLocalVec()).copy(), A)
    info = A.getInfo()
    # the matrix holds exactly the pattern's entries (its value arrays are made to measure)
    assert info["nz_used"] == sum(cols.size for _, cols in d._pattern())
    # interior rows couple to the scheme's offsets at the node and at one upstream node
    assert info["nz_used"] <= per_row * A.getSize()[0]
    assert info["nz_used"] < 0.2 * (6 * 9) * A.getSize()[0]   # DMDA box pattern: 54 per row


def test_background_without_loads_is_an_exact_discrete_solution():
    for surface in ("traction", "inflow"):
        d = discretisation(surface, False, True, False, loads=())
        L = d.lattice
        X = L.da.createGlobalVec()
        X.set(1.0)
        F = d.residual(L.to_local(X, L.da.createLocalVec()).copy())
        # S(background) = 0 and the surface data are the background's: round-off of terms
        # ~ 3/h = 6 (measured 2.7e-15)
        assert np.max(np.abs(F)) < 1e-13


def test_matrix_on_arrays_refuses_a_column_named_twice():
    """Two entries of one row in one place would need an addition a scatter cannot do."""
    rows = np.array([0], dtype=PETSc.IntType)
    cols = np.array([[0, 0]], dtype=PETSc.IntType)
    with pytest.raises(ValueError, match="one column twice"):
        matrix_on_arrays(lambda: [(rows, cols)], 2, (0, 1), (0, 1), PETSc.COMM_SELF)


@pytest.mark.parametrize("seed", range(3))
def test_matrix_on_arrays_puts_every_entry_of_its_blocks_in_its_place(seed):
    """Blocks of several widths, most rows sharing one column order, some shuffled, some with
    unused entries (-1), one block longer than a chunk: the assembled matrix holds exactly
    each block's entries, copied (so equal to the bit)."""
    rng = np.random.default_rng(seed)
    n, width = CHUNK_ROWS + 9000, 6
    order = rng.permutation(n).astype(PETSc.IntType)
    blocks = []
    for rows, w in ((order[:CHUNK_ROWS + 5000], 6), (order[CHUNK_ROWS + 5000:], 3)):
        cols = (rows[:, None] + rng.permutation(7)[:w] * 11) % n      # a shared order
        shuffled = rng.random(rows.size) < 0.1
        cols[shuffled] = rng.permuted(cols[shuffled], axis=1)
        cols[rng.random(cols.shape) < 0.05] = -1
        blocks.append((rows, cols.astype(PETSc.IntType)))
    V = rng.random((n, width))
    A = matrix_on_arrays(lambda: blocks, width, (0, n), (0, n), PETSc.COMM_SELF)
    value_writer(A)(0, V)
    A.assemble()
    rows = np.concatenate([np.repeat(r, c.shape[1]) for r, c in blocks])
    cols = np.concatenate([c.ravel() for _, c in blocks])
    values = np.concatenate([V[:blocks[0][0].size, :6].ravel(), V[blocks[0][0].size:, :3].ravel()])
    used = cols >= 0
    rows, cols, values = rows[used], cols[used], values[used]
    by_row_then_column = np.lexsort((cols, rows))
    indptr, indices, data = A.getValuesCSR()
    assert np.array_equal(np.diff(indptr), np.bincount(rows, minlength=n))
    assert np.array_equal(indices, cols[by_row_then_column])
    assert np.array_equal(data, values[by_row_then_column])


def test_a_matrix_made_with_its_values_holds_them_and_is_not_written_again():
    """The transfers are made with their values and keep no value positions: asking for a
    writer fails in a statement, not with an index error."""
    rows = np.array([0, 1], dtype=PETSc.IntType)
    cols = np.array([[1, -1], [0, 1]], dtype=PETSc.IntType)
    A = matrix_on_arrays(lambda: [(rows, cols)], 2, (0, 2), (0, 2), PETSc.COMM_SELF,
                         values=np.array([[2.0, 9.0], [3.0, 4.0]]))
    assert np.array_equal(A.getValues([0, 1], [0, 1]), [[0.0, 2.0], [3.0, 4.0]])
    with pytest.raises(ValueError, match="not written again"):
        value_writer(A)


@pytest.mark.parametrize("seed", range(5))
def test_rows_sorted_by_the_first_rows_order_are_those_of_a_stable_argsort(seed):
    """Rows that share the first row's column order (most of a pattern block), rows that do
    not (a periodic seam, another rank's ghost), rows with repeated unused entries (-1):
    the order and the sorted rows are exactly ``np.argsort(kind="stable")``'s."""
    rng = np.random.default_rng(seed)
    n, w = 500, 7
    base = rng.permutation(100)[:w]
    cols = base + 1000 * rng.integers(0, 50, size=(n, 1))      # the shared order
    odd = rng.random(n) < 0.1
    cols[odd] = rng.permutation(cols[odd].T).T                  # others
    unused = rng.random((n, w)) < 0.05
    cols[unused] = -1                                           # ties
    cols = cols.astype(PETSc.IntType)
    first, ordered, bad, bad_order = _sorted_rows(cols)
    order = np.tile(first, (n, 1))
    order[bad] = bad_order
    expected = np.argsort(cols, axis=1, kind="stable")
    assert np.array_equal(order, expected)
    assert np.array_equal(ordered, np.take_along_axis(cols, expected, axis=1))
    # only the rows the shared order leaves unsorted are sorted apart
    assert set(bad) == set(np.flatnonzero((expected != first).any(axis=1)
                                          | (np.diff(ordered, axis=1) <= 0).any(axis=1)))
    _, empty, empty_bad, _ = _sorted_rows(cols[:0])
    assert empty.shape == (0, w) and empty_bad.size == 0
