"""Sparse matrices on numpy arrays: AIJ matrices whose values a scatter writes.

:func:`matrix_on_arrays` builds an AIJ matrix with exactly a pattern's nonzeros on value
arrays of its own, so that an assembly is one numpy scatter (:func:`value_writer`) rather than
an insertion; every matrix of the discretisations and their multigrid is made this way.
"""
from __future__ import annotations

from typing import Callable, Iterable

import numpy as np
from petsc4py import PETSc


#: the attribute of a :func:`matrix_on_arrays` matrix holding its arrays
_ARRAYS = "fcm_csr_arrays"


def matrix_on_arrays(blocks: Callable[[], Iterable[tuple[np.ndarray, np.ndarray]]], width: int,
                     row_range: tuple[int, int], col_range: tuple[int, int],
                     comm: PETSc.Comm, values: np.ndarray | None = None,
                     block_size: int | None = None) -> PETSc.Mat:
    """An AIJ matrix with exactly the nonzeros ``(rows[i], cols[i, :])`` of each block
    ``(rows, cols)`` that ``blocks()`` yields (global indices, each of this rank's rows in one
    block, cols < 0 ignored), built on value arrays of its own that :func:`value_writer`
    writes.  ``blocks`` is called twice (to count, then to fill), so that one block at a
    time exists.  Given ``values`` (the whole array ``V`` below), the matrix is written and
    assembled at once and keeps no value positions (it is not written again).

    The blocks are the rows of a value array ``V`` of ``width`` columns, in order (a block
    of ``w`` columns in ``V``'s first ``w``).  The matrix is MatCreateMPIAIJWithSplitArrays
    (MatCreateSeqAIJWithArrays on one rank) on compressed rows made here, its diagonal and
    off-diagonal values side by side in one buffer; each entry of ``V`` keeps the position
    of its nonzero in that buffer (one PETSc integer per entry; unused entries point past
    the nonzeros), so an assembly is a scatter, not an insertion, and ``V`` can be written
    a block at a time.  The matrix is marked MAT_NO_OFF_PROC_ENTRIES (each rank writes only
    its own rows, so an assembly sends no messages; PETSc refuses another rank's entries).
    ``block_size``: the unknowns per node, for the preconditioners that use it (GAMG).
    """
    n_rows = row_range[1] - row_range[0]
    c0, c1 = col_range
    starts = np.zeros((2, n_rows + 1), dtype=np.int64)
    counts = _row_counts(blocks(), row_range, col_range)
    np.cumsum(counts, axis=1, out=starts[:, 1:])
    del counts
    it = PETSc.IntType
    n_diag, n_off = starts[:, -1]
    index_type = np.int32 if n_diag + n_off < 2**31 else np.int64     # positions in buffer
    columns = [np.empty(n, dtype=it) for n in (n_diag, n_off)]
    scatter = np.full(n_rows * width, n_diag + n_off, dtype=index_type)   # unused: the end
    at = 0
    for rows, cols in blocks():
        for part in range(0, rows.size, CHUNK_ROWS):     # (bounded temporaries)
            _place(rows[part:part + CHUNK_ROWS] - row_range[0], cols[part:part + CHUNK_ROWS],
                   at + part, width, col_range, starts, columns, scatter)
        at += rows.size
    buffer = np.zeros(n_diag + n_off + 1)
    parts = (buffer[:n_diag], buffer[n_diag:n_diag + n_off])
    csr = [(starts[p].astype(it), columns[p], parts[p]) for p in (0, 1)]
    size = ((n_rows, None), (c1 - c0, None))
    A = PETSc.Mat().createAIJWithArrays(size, csr[0] if comm.getSize() == 1 else tuple(csr),
                                        comm=comm)
    if block_size is not None:          # (createAIJWithArrays leaves it 1 whatever it is told)
        A.setBlockSizes(block_size, block_size)
    A.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, True)
    A.setOption(PETSc.Mat.Option.NO_OFF_PROC_ENTRIES, True)
    if values is not None:
        _scatter(scatter, 0, values, buffer)
        scatter = None
        A.assemble()
    A.setAttr(_ARRAYS, (scatter, buffer, width, csr))    # PETSc holds pointers into them
    return A


#: rows of a block placed at a time by :func:`matrix_on_arrays` (and computed at a time by the
#: chains' Jacobian entries), entries scattered at a time by :func:`value_writer`
CHUNK_ROWS = 65536
_CHUNK_ENTRIES = 1 << 20


def _place(rows: np.ndarray, cols: np.ndarray, at: int, width: int,
           col_range: tuple[int, int], starts: np.ndarray, columns: list[np.ndarray],
           scatter: np.ndarray) -> None:
    """Put the nonzeros of local ``rows`` (global ``cols``, rows ``at, at + 1, ...`` of the
    value array) in their compressed-row slots: diagonal block (part 0, local columns) or
    off-diagonal block (part 1, global columns, after the diagonal ones in the value buffer),
    each row's columns ascending.

    Most rows share the first row's column order and have every column local: their slots
    are ``starts + 0, 1, ...``, placed by whole-block writes; the others (a periodic seam,
    another rank's columns, unused entries) one by one in array form."""
    c0, c1 = col_range
    n, w = cols.shape
    first, cols, bad, bad_order = _sorted_rows(cols)
    twice = (cols[bad, 1:] == cols[bad, :-1]) & (cols[bad, 1:] >= 0)   # (others ascend)
    if twice.any():
        raise ValueError("a block names one column twice in a row")
    here = _in_range(cols, c0, c1)
    shared = _every_column(here)
    shared[bad] = False
    other = np.flatnonzero(~shared)
    fast = np.flatnonzero(shared) if other.size else slice(None)
    slot = starts[0, rows[fast]][:, None] + np.arange(w)
    columns[0][slot] = np.ascontiguousarray(cols[fast]) - c0     # (a row-major scatter)
    # V[i, first[j]] goes to slot j of its row: the value positions in V's column order
    positions = scatter.reshape(-1, width)[at:at + n]
    positions[fast, :w] = slot[:, np.argsort(first)]
    if not other.size:
        return
    order = np.tile(first, (other.size, 1))
    order[np.searchsorted(other, bad)] = bad_order
    rows, cols, here = rows[other], cols[other], here[other]
    source = (at + other.astype(np.int64))[:, None] * width + order
    for part, mask, shift in ((0, here, c0), (1, (cols >= 0) & ~here, 0)):
        slot = starts[part, rows][:, None] + np.cumsum(mask, axis=1) - 1
        columns[part][slot[mask]] = cols[mask] - shift
        scatter[source[mask]] = slot[mask] + part * starts[0, -1]


def _sorted_rows(cols: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The rows of ``cols`` sorted as ``np.argsort(cols, axis=1, kind="stable")`` would,
    found by trying the first row's order on every row and sorting apart only the rows it
    leaves unsorted: ``(first, ordered, bad, bad_order)``, the first row's order ``(w,)``,
    the sorted rows, the indices of the rows sorted apart and their orders (a pattern
    block's rows share their columns' order except where the upstream node lies across a
    periodic seam or on another rank; rows with repeated entries, the unused -1s, are sorted
    apart too, so ties keep the stable sort's order)."""
    n, w = cols.shape
    if n == 0:
        return np.arange(w), cols, np.zeros(0, dtype=np.intp), np.zeros((0, w), dtype=np.intp)
    first = np.argsort(cols[0], kind="stable")
    ordered = cols[:, first]
    ascending = np.ones(n, dtype=bool)
    for j in range(w - 1):              # (column by column: no (n, w) temporaries)
        ascending &= ordered[:, j + 1] > ordered[:, j]
    bad = np.flatnonzero(~ascending)
    bad_order = np.argsort(cols[bad], axis=1, kind="stable")
    ordered[bad] = np.take_along_axis(cols[bad], bad_order, axis=1)
    return first, ordered, bad, bad_order


def _in_range(cols: np.ndarray, lo: int, hi: int) -> np.ndarray:
    """``lo <= cols < hi`` (``lo >= 0``) by one unsigned comparison: negative entries wrap
    past ``hi``."""
    unsigned = np.uint32 if cols.dtype.itemsize == 4 else np.uint64
    return (cols - cols.dtype.type(lo)).view(unsigned) < hi - lo


def _every_column(mask: np.ndarray) -> np.ndarray:
    """``mask.all(axis=1)``, column by column (a reduction along a short axis is slow)."""
    out = np.ones(mask.shape[0], dtype=bool)
    for j in range(mask.shape[1]):
        out &= mask[:, j]
    return out


def _count_columns(mask: np.ndarray) -> np.ndarray:
    """``mask.sum(axis=1)``, column by column."""
    out = np.zeros(mask.shape[0], dtype=np.int64)
    for j in range(mask.shape[1]):
        out += mask[:, j]
    return out


def value_writer(A: PETSc.Mat) -> Callable[[int, np.ndarray], None]:
    """``write(at, V)``: put the entries ``V`` (rows ``at`` on of the value array) into the
    values of ``A``, a :func:`matrix_on_arrays` matrix; ``A.assemble()`` after the last."""
    scatter, buffer, width, _ = A.getAttr(_ARRAYS)
    if scatter is None:
        raise ValueError("a matrix made with its values is not written again")

    def write(at: int, V: np.ndarray) -> None:
        _scatter(scatter, at * width, V, buffer)
    return write


def _scatter(positions: np.ndarray, start: int, V: np.ndarray, buffer: np.ndarray) -> None:
    """``buffer[positions[start:start + V.size]] = V`` (``V`` row-major), in chunks: the
    scatter converts its indices to intp, 8 bytes per entry."""
    flat = V.reshape(-1)
    for i in range(0, flat.size, _CHUNK_ENTRIES):
        part = flat[i:i + _CHUNK_ENTRIES]
        buffer[positions[start + i:start + i + part.size]] = part


def _row_counts(blocks: Iterable[tuple[np.ndarray, np.ndarray]], row_range: tuple[int, int],
                col_range: tuple[int, int]) -> np.ndarray:
    """Nonzeros per local row of blocks ``(rows, cols)`` (global indices, each row in one
    block, cols < 0 ignored): shape ``(2, n_rows)``, in the diagonal block (columns in
    ``col_range``) and in the off-diagonal one."""
    counts = np.zeros((2, row_range[1] - row_range[0]), dtype=np.int64)
    for rows, cols in blocks:
        rows = rows - row_range[0]
        here = _count_columns(_in_range(cols, *col_range))
        valid = cols.shape[1] if cols.size == 0 or cols.min() >= 0 else \
            _count_columns(cols >= 0)
        counts[0, rows] = here
        counts[1, rows] = valid - here
    return counts
