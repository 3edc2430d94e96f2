"""Geometric multigrid on the triangular-lattice hierarchy, for PCMG.

Coarsening a triangular lattice by two gives a triangular lattice again: coarse row ``J``
is fine row ``2J`` and coarse node ``I`` of it is fine node ``2I + (J mod 2)`` (so coarse
rows keep alternating their shift, which a DMDA's own coarsening would not).  Every other
fine node is the midpoint of exactly one coarse-lattice edge.  Hence

* interpolation ``P``: weight 1 from a coinciding coarse node, ½ + ½ from the ends of the
  coarse edge a fine node bisects (the same for all six chains); at x = 0 on a shifted
  coarse row, where that edge would reach past the side, from the rows above and below, and
  on the bottom corner of a shifted last row by linear extrapolation along it: exact for
  linear fields everywhere;
* restriction ``R = Pᵀ/4`` (each coarse node collects total weight 4 from the interior).
  PCMG gets one matrix per level for both, ``P/2`` or its transpose (``P/2`` interpolates,
  ``(P/2)ᵀ = 2R`` restricts: the coarse correction ``(P/2) A_c⁻¹ (2R) = P A_c⁻¹ R``, and the
  Galerkin product ``(P/2)ᵀ A (P/2)`` is ``R A P``), so that no level stores P and R both;
* coarse operators: the scheme rediscretised on the coarse lattice at the restricted state
  while the coarse spacing is at most ``-fcm_mg_rediscretize_spacing`` (default 0.5 λ,
  where the trapezoidal transport scheme still resolves the mean free path), and the
  Galerkin product ``R A P`` below that, made afresh at every rebuild and copied into the
  level's own matrix (PETSc then frees what a product keeps for a numeric-only redo:
  ``-mat_product_clear``);
* cycle: a W-cycle (``-fcm_mg_galerkin_cycles 2``, the default; 1 = V) from every level whose
  coarser neighbour is a Galerkin level, when the fine lattice itself resolves the mean free
  path (spacing at most ``-fcm_mg_rediscretize_spacing``); V-cycles otherwise.  Deep domains
  add Galerkin levels of spacing 2, 4, 8 λ, through which the V-cycle's coarse correction
  loses its depth independence (one linear solve to 1e-8 at depth 160, h = 0.25: 9 V-cycles
  against 6 at depth 40, and 6 W-cycles); the extra visits are to levels of at most 1/16 of
  the fine one's nodes.  On a fine lattice of spacing 1 (a grid-sequencing solve of a deep,
  strongly nonlinear scene) the W-cycle made Newton worse (up to 144 iterations per step
  against 36), hence the V-cycle there;
* smoothers: Richardson sweeps of SOR, each rank's block symmetric Gauss-Seidel
  (``-mg_levels_*``), except on the Galerkin levels below a fine lattice that resolves the
  mean free path, GMRES(3) with block-Jacobi ILU(0) (``-mg_galerkin_*``): with Richardson
  (of ILU(0)) there a seven-level hierarchy took 8 W-cycles where two levels take 5 (with
  GMRES 5), while on the V-cycle hierarchy of a spacing-1 lattice (depth 200's
  grid-sequencing solve) GMRES there took 200 linear iterations where Richardson takes 120.

Coarse lattices cover the fine one (a coarse lattice may reach up to one coarse spacing
past the fine domain's right side and bottom), and their ownership ranges are derived from
the fine ones so that each rank's interpolation stencil lies in its ghost region.  Walls
carry over: a coarse lattice has the fine one's side walls and bottom wall, at the fine
positions when the fine lattice has an even number of spacings across (rows down), else
one fine spacing further out.  An inactive fine node interpolates from an inactive coarse
node only (weight 1), so that the inactive nodes' unit rows add nothing to ``R A P`` but
their own diagonal, and no active fine node interpolates from an inactive coarse one.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from petsc4py import PETSc

from ..errors import OptionError
from ..physics.model import NDIR
from ..solve import events
from ..solve.matrices import matrix_on_arrays
from ..solve.options import GALERKIN_SMOOTHER_PREFIX
from .assembly import Discretisation
from .geometry import coarse_shape
from .lattice import Lattice


def coarse_lattice(fine: Lattice, min_owned: int = 3) -> Lattice | None:
    """The lattice of spacing ``2h`` covering ``fine``, or None where it cannot coarsen
    (:func:`coarse_shape`, or fewer than ``min_owned`` rows or columns left on a rank)."""
    shape = coarse_shape(fine.nz, fine.nx, fine.periodic)
    if shape is None:
        return None
    nz, nx = shape
    lx, ly = fine.ownership_ranges()
    lxc, lyc = _coarse_counts(lx, nx), _coarse_counts(ly, nz)
    if min(lxc) < min_owned or min(lyc) < min_owned:
        return None
    return Lattice(nz, nx, 2.0 * fine.h, fine.periodic, fine.da.getComm(), (lxc, lyc),
                   side_walls=fine.side_walls, bottom_wall=fine.bottom_wall)


def _coarse_counts(fine_counts: list[int], n_coarse: int) -> list[int]:
    starts = np.concatenate([[0], np.cumsum(fine_counts)[:-1]])
    cstarts = np.concatenate([-(-starts // 2), [n_coarse]])
    cstarts[0] = 0
    return [int(c) for c in np.diff(cstarts)]


def interpolation(coarse: Lattice, fine: Lattice) -> PETSc.Mat:
    """The lattice interpolation ``P`` (fine × coarse, all six chains) of the module docstring."""
    j, i = fine.rows, fine.cols
    J = j // 2
    even = j % 2 == 0
    s = J % 2
    # even fine rows: on coarse row J, coinciding node or midpoint of a horizontal edge
    t = i - s
    ja = J
    jb = np.where(even, J, J + 1)
    ia = np.where(even, np.where(t % 2 == 0, t // 2, (t - 1) // 2), 0)
    ib = np.where(even, np.where(t % 2 == 0, t // 2, (t + 1) // 2), 0)
    # odd fine rows: midpoint of the oblique edge between coarse rows J and J + 1
    odd_i = i % 2 == 1
    ia = np.where(even, ia, np.where(odd_i, (i + 1 - 2 * s) // 2, i // 2))
    ib = np.where(even, ib, np.where(odd_i, (i - 1 + 2 * s) // 2, i // 2))
    single = even & (t % 2 == 0)
    corner = np.zeros_like(single)
    if not fine.periodic:
        # x = 0 on a shifted coarse row: the left end of its edge is off the lattice, so
        # average the nodes (x = 0) of the rows above and below instead; on the last row
        # (nz = 3 mod 4) there is none below: extrapolate along the row from its nodes at
        # x = h and 3h (weights 3/2, -1/2).  Both are exact for linear fields.
        left = even & (t == -1)
        pair = left & (J + 1 < coarse.nz)
        corner = left & ~pair
        ja, ia = np.where(pair, J - 1, ja), np.where(left, 0, ia)
        jb, ib = np.where(pair, J + 1, jb), np.where(pair, 0, np.where(corner, 1, ib))
    if fine.side_walls:
        # the right wall of a shifted coarse row: the right end of the edge is inactive, so
        # average the wall nodes of the rows above and below, as at x = 0; on the last row
        # there is none below: take the wall node of the row above
        right = even & (J % 2 == 1) & (ib == coarse.nx - 1)
        pair = right & (J + 1 < coarse.nz)
        ja, ia = np.where(right, J - 1, ja), np.where(right, coarse.nx - 1, ia)
        jb, ib = np.where(pair, J + 1, jb), np.where(right, coarse.nx - 1, ib)
        single = single | (right & ~pair)
        # inactive fine nodes (odd rows) from the inactive node of the odd coarse row beside
        dead = fine.inactive
        ja = np.where(dead, np.where(J % 2 == 1, J, J + 1), ja)
        ia = np.where(dead, coarse.nx - 1, ia)
        single = single | dead
    wa = np.where(single, 1.0, np.where(corner, 1.5, 0.5))
    wb = np.where(single, 0.0, np.where(corner, -0.5, 0.5))
    # the rows that take one coarse node, then those that take two (no unused entries)
    a, b = coarse.local_index(ja, ia), coarse.local_index(jb, ib)
    one, two = np.flatnonzero(single), np.flatnonzero(~single)
    blocks, values = [], []
    for rows, nodes in ((one, [a[one]]), (two, [a[two], b[two]])):
        weights = np.stack([wa[rows], wb[rows]], axis=1)    # (a one-node row's b: unused)
        for k in range(NDIR):
            blocks.append((fine.global_dof(fine.owned[rows], k),
                           np.stack([coarse.global_dof(n, k) for n in nodes], axis=1)))
            values.append(weights)
    return matrix_on_arrays(lambda: blocks, 2, fine.dof_range, coarse.dof_range,
                            fine.da.getComm(), values=np.concatenate(values))


class LatticeMultigrid:
    """The hierarchy below ``fine`` and the PCMG configuration that uses it.

    ``levels[0]`` is the coarsest discretisation, ``levels[-1]`` the fine one.
    """

    @events.timed(events.MG_SETUP)
    def __init__(self, fine: Discretisation, max_levels: int, coarse_nodes: int,
                 rediscretize_spacing: float, galerkin_cycles: int,
                 below: "KeptHierarchy | None" = None):
        self.galerkin_cycles = galerkin_cycles
        self._limits = (max_levels, coarse_nodes)
        if below is not None:
            self._adopt(fine, below, rediscretize_spacing)
            return
        self.levels = [fine]
        while len(self.levels) < max_levels:
            lat = self.levels[0].lattice
            if lat.nx * lat.nz <= coarse_nodes and len(self.levels) > 1:
                break   # (a small fine grid still gets one coarse level, solved directly)
            coarse = coarse_lattice(lat)
            if coarse is None:
                break
            self.levels.insert(0, Discretisation(coarse, fine.problem, fine.scheme,
                                                 log_events=events.MG_LEVEL,
                                                 limiter_spacing=fine.limiter_spacing))
        n = len(self.levels)
        self.rediscretized = [_rediscretised(d.lattice, rediscretize_spacing)
                              for d in self.levels]
        #: transfer between levels l - 1 and l (:func:`_transfer`)
        self.transfers: list[PETSc.Mat | None] = [None] + [
            _transfer(self.levels[l - 1].lattice, self.levels[l].lattice,
                      self.rediscretized[l - 1]) for l in range(1, n)]
        #: the state restriction's weights onto rediscretised level l (at l) and the dead
        #: nodes of Galerkin level l (at l): :func:`_restriction_weights`
        self.state_weights: list[PETSc.Vec | None] = [None] * n
        self.dead: list[PETSc.Vec | None] = [None] * n
        for l in range(n - 1):
            self.state_weights[l + 1], self.dead[l] = _restriction_weights(
                self.transfers[l + 1], self.rediscretized[l])
        self.operators: list[PETSc.Mat | None] = [None] * n
        self._states = [d.lattice.da.createGlobalVec() for d in self.levels]
        self._locals = [d.lattice.da.createLocalVec() for d in self.levels]

    def keep(self, J: PETSc.Mat) -> "KeptHierarchy | None":
        """This hierarchy and its fine Jacobian ``J``, for the multigrid of the lattice of
        half the spacing to take over (``below``, :meth:`_adopt`), where that one would build
        the same levels below it (with the same options): this fine level rediscretised
        there, and not where its coarsening stops.  None where it would not."""
        max_levels, coarse_nodes = self._limits
        lat = self.levels[-1].lattice
        if not self.rediscretized[-1] or lat.nx * lat.nz <= coarse_nodes \
                or self.nlevels + 1 > max_levels:
            return None
        return KeptHierarchy(self, J)

    def _adopt(self, fine: Discretisation, below: "KeptHierarchy",
               rediscretize_spacing: float) -> None:
        """Become ``below``'s hierarchy with ``fine`` on top: its levels, transfers, weights,
        and operators (its fine Jacobian the operator of its top level, rediscretised here)
        are this one's below ``fine``."""
        mg = below.multigrid
        top = mg.levels[-1]
        top.log_events = events.MG_LEVEL     # a level now, not a solve's own operator
        self.levels = mg.levels + [fine]
        self.rediscretized = mg.rediscretized + [_rediscretised(fine.lattice,
                                                                rediscretize_spacing)]
        T = _transfer(top.lattice, fine.lattice, True)
        w, dead = _restriction_weights(T, True)
        self.transfers = mg.transfers + [T]
        self.state_weights = mg.state_weights + [w]
        self.dead = mg.dead + [dead]
        self.operators = mg.operators[:-1] + [below.jacobian, None]
        # the top's state was its solve's iterate: a vector of its own now
        self._states = mg._states[:-1] + [top.lattice.da.createGlobalVec(),
                                           fine.lattice.da.createGlobalVec()]
        self._locals = mg._locals + [fine.lattice.da.createLocalVec()]

    @property
    def nlevels(self) -> int:
        return len(self.levels)

    def interpolate(self, coarse: Lattice, U: PETSc.Vec, X: PETSc.Vec) -> bool:
        """``X = P U``, the lattice interpolation (:func:`interpolation`) of ``U`` on
        ``coarse`` to the fine level, through the top transfer (``2 (P/2)``: the same
        numbers), where the level below the fine one lies on ``coarse``'s layout; False (and
        ``X`` untouched) where it does not."""
        def layout(lat: Lattice) -> tuple:
            return lat.nz, lat.nx, lat.h, lat.periodic, lat.side_walls, lat.dof_range
        if self.nlevels < 2 or layout(self.levels[-2].lattice) != layout(coarse):
            return False
        if self.rediscretized[-2]:
            self.transfers[-1].multTranspose(U, X)
        else:
            self.transfers[-1].mult(U, X)
        X.scale(2.0)
        return True

    def _resolved_galerkin(self, l: int) -> bool:
        """Whether level ``l`` is a Galerkin level below a fine lattice that resolves the mean
        free path (what both its cycle and its smoother depend on)."""
        return self.rediscretized[-1] and not self.rediscretized[l]

    def cycles(self, l: int) -> int:
        """Visits of level ``l - 1`` per visit of level ``l`` (1: V-cycle, 2: W-cycle)."""
        return self.galerkin_cycles if self._resolved_galerkin(l - 1) else 1

    def describe(self) -> str:
        """One line per level: lattice size, spacing, how its operator is made, its cycle."""
        out = []
        for l, d in enumerate(self.levels):
            lat = d.lattice
            how = ("fine Jacobian" if l == self.nlevels - 1 else
                   "rediscretised" if self.rediscretized[l] else "Galerkin RAP")
            w = l > 0 and self.cycles(l) > 1
            visits = f", {self.cycles(l)} visits of level {l - 1}" if w else ""
            out.append(f"level {l}: {lat.nx} × {lat.nz} nodes, spacing {lat.h:g}, {how}{visits}")
        return "\n".join(out)

    def configure(self, pc: PETSc.PC) -> None:
        """Give the hierarchy's levels and transfers to a PC of type ``mg`` (before its
        ``setFromOptions``).  The smoothers of the levels :meth:`galerkin_smoother` names read
        their options with the prefix ``mg_galerkin_`` (after the PC's own) instead of
        ``mg_levels_``.  Raises :class:`~fcm_petsc.errors.OptionError` for ``-pc_mg_levels``,
        which would make PCMG rebuild levels this hierarchy has no transfers for."""
        db, prefix = PETSc.Options(), pc.getOptionsPrefix() or ""
        if db.hasName(prefix + "pc_mg_levels"):     # (named as given: a coarse solve's copy)
            given = "pc_mg_levels" if db.hasName("pc_mg_levels") else prefix + "pc_mg_levels"
            raise OptionError(f"-{given}: the lattice multigrid coarsens the "
                              "lattice itself: set its coarsest level's size with "
                              "-fcm_mg_coarse_nodes instead")
        pc.setMGLevels(self.nlevels)
        for l in range(1, self.nlevels):
            pc.setMGInterpolation(l, self.transfers[l])     # (PCMG transposes as needed)
            pc.setMGRestriction(l, self.transfers[l])
            pc.setMGCycleTypeOnLevel(l, self.cycles(l))
            if self.galerkin_smoother(l):
                pc.getMGSmoother(l).setOptionsPrefix((pc.getOptionsPrefix() or "")
                                                     + GALERKIN_SMOOTHER_PREFIX)

    def galerkin_smoother(self, l: int) -> bool:
        """Whether level ``l``'s smoother reads the ``mg_galerkin_`` options: a Galerkin level
        of a hierarchy whose fine lattice resolves the mean free path (W-cycles)."""
        return 0 < l and self._resolved_galerkin(l)

    @events.timed(events.MG_UPDATE)
    def update(self, X: PETSc.Vec, J: PETSc.Mat, pc: PETSc.PC) -> None:
        """Recompute the coarse operators for fine state ``X`` and fine Jacobian ``J``."""
        self._states[-1] = X
        finer_op = J
        for l in range(self.nlevels - 2, -1, -1):
            if self.rediscretized[l]:
                state = self._states[l]
                self.transfers[l + 1].mult(self._states[l + 1], state)
                state.pointwiseMult(state, self.state_weights[l + 1])
                disc = self.levels[l]
                U = disc.lattice.to_local(state, self._locals[l])
                if self.operators[l] is None:
                    self.operators[l] = disc.create_matrix()
                disc.assemble_jacobian(U, self.operators[l])
            else:
                self.operators[l] = self._galerkin(l, finer_op)
            finer_op = self.operators[l]
            ksp = pc.getMGSmoother(l) if l > 0 else pc.getMGCoarseSolve()
            ksp.setOperators(self.operators[l], self.operators[l])

    def _galerkin(self, l: int, finer_op: PETSc.Mat) -> PETSc.Mat:
        """Level ``l``'s operator ``R A P = (P/2)ᵀ A (P/2)`` of the finer level's ``A``, plus
        1 on dead diagonals.  The product is made afresh (symbolic and numeric) and copied
        into the level's matrix, the same object at every rebuild: a kept product would keep
        its intermediate data for a numeric-only redo (``-matptap_via nonscalable``: the
        whole ``A P``, 0.55 GB a rank at depth 200), and the symbolic phase costs less than
        the all-at-once algorithm's numeric phase alone (docs/measurements/cost.md)."""
        prod, dead, op = finer_op.ptap(self.transfers[l + 1]), self.dead[l], self.operators[l]
        if op is None:              # the first: the product itself, the dead diagonal added
            if dead is not None:
                prod.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, False)
                prod.setDiagonal(dead, PETSc.InsertMode.ADD_VALUES)
            return prod
        if dead is None:
            prod.copy(op, PETSc.Mat.Structure.SAME_NONZERO_PATTERN)
            op.assemble()   # (MatCopy keeps SOR's cached inverse diagonal; assembly drops it)
        else:               # (the product lacks the dead diagonal entries op has)
            op.zeroEntries()
            op.axpy(1.0, prod, PETSc.Mat.Structure.SUBSET_NONZERO_PATTERN)
            op.setDiagonal(dead, PETSc.InsertMode.ADD_VALUES)
        return op


def _rediscretised(lattice: Lattice, rediscretize_spacing: float) -> bool:
    """Whether a hierarchy level on ``lattice`` is rediscretised (else Galerkin)."""
    return lattice.h <= rediscretize_spacing * (1 + 1e-12)


def _transfer(coarse: Lattice, fine: Lattice, rediscretised: bool) -> PETSc.Mat:
    """The transfer between two levels (module docstring): P/2 (fine × coarse) above a
    Galerkin level, whose product needs it, else (P/2)ᵀ (coarse × fine: a quarter of the
    rows, half the memory)."""
    P = interpolation(coarse, fine)
    P.scale(0.5)
    if rediscretised:
        P, T = P.transpose(PETSc.Mat()), P
        T.destroy()
    return P


def _restriction_weights(T: PETSc.Mat, rediscretised: bool
                         ) -> tuple[PETSc.Vec | None, PETSc.Vec | None]:
    """``(weights, None)`` onto a rediscretised coarse level through its transfer ``T``: the
    state restriction is (P/2)ᵀ scaled so that its rows sum to one (normalised full
    weighting); ``(None, dead)`` for a Galerkin one: the coarse nodes no fine node
    interpolates from (where a lattice has an even number of columns, the last node of every
    odd coarse row), whose Galerkin rows are empty, so they get a unit diagonal (see
    :meth:`LatticeMultigrid._galerkin`; None where there are none)."""
    w = _collected_weights(T)
    if rediscretised:
        w.reciprocal()        # (zero sums stay zero)
        return w, None
    dead = w.duplicate()
    dead.setArray(w.getArray(readonly=True) == 0.0)
    w.destroy()
    return None, (dead if dead.max()[1] > 0 else None)


@dataclass
class KeptHierarchy:
    """A grid-sequencing solve's multigrid and fine Jacobian, handed to the next finer
    lattice's (:meth:`LatticeMultigrid.keep`)."""
    multigrid: LatticeMultigrid
    jacobian: PETSc.Mat

    def close(self) -> None:
        """Free the Jacobian of a hierarchy no finer solve takes over (its levels' objects
        go with the multigrid)."""
        self.jacobian.destroy()


def _collected_weights(T: PETSc.Mat) -> PETSc.Vec:
    """The total weight each coarse node receives through the transfer ``T`` (P/2 or its
    transpose): the row sums of ``(P/2)ᵀ``, zero at nodes no fine node interpolates from."""
    rows, cols = T.getSize()
    if rows < cols:
        w = T.createVecLeft()
        T.getRowSum(w)
        return w
    ones, w = T.createVecLeft(), T.createVecRight()
    ones.set(1.0)
    T.multTranspose(ones, w)
    ones.destroy()
    return w
