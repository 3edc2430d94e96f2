"""A stalled linear solve fails within 25 iterations, not after ``-ksp_max_it``.

When the lattice multigrid cannot solve a Newton step's linear system (a lattice that does not
resolve the mean free path, far from the solution), FGMRES's residual stalls within a few
per cent of its start; without this test the solve would run all 200 iterations of
``-ksp_max_it``, each a cycle over every level, before the MUMPS fallback takes over.
:class:`StagnationTest`
is PETSc's default test (``KSPConvergedDefault``: relative and absolute tolerance against
the initial residual norm, divergence tolerance, NaN) plus one rule: at every multiple of
``window`` iterations (``-fcm_ksp_stagnation_its``, 25) the residual must be at most half
what it was ``window`` iterations before, else the solve ends as ``DIVERGED_MAX_IT`` (the
log of the MUMPS fallback gives the rule's numbers).  The converging solves measured were
well inside the rule: the slowest, 45 iterations to a relative 1e-2 on a wandering Newton
path (the spacing-1 lattice of a 400 x 100 layer), had fallen to 0.23 of its start at 25,
while the failed one after it stood at 0.93.

The same test ends the linear solve of a Newton step that can end the nonlinear solve at the
linear residual that lets it (:func:`finishing_goal`, ``-fcm_ksp_finish``), neither sooner nor
later: Eisenstat-Walker's tolerance, which knows nothing of the nonlinear target, can leave
such a step just above it (one more Newton step follows) or far below it (depth 200's last
Newton step: 16 iterations to 4e-13 where 1e-10 ended the solve).  The goal holds a step
whose quadratic prediction is within :data:`FINISH_PREDICTED` times the target, too: such a
step cannot end the solve unless its linear residual is below the target, and the few more
iterations to the goal (a multigrid iteration divides the residual by 4 or more) cost less
than the Newton step that would follow.
"""
from __future__ import annotations

import math

from petsc4py import PETSc

_REASON = PETSc.KSP.ConvergedReason


class StagnationTest:
    """Callable for ``KSP.setConvergenceTest`` (the stagnation rule every ``window``
    iterations, none for 0); ``stalled`` says why the last solve stopped early ("" if it did
    not)."""

    def __init__(self, window: int):
        self.window = window
        self.stalled = ""
        #: the absolute residual at which the solve ends, instead of the relative and
        #: absolute tolerances (0: none), for a Newton step that can finish the nonlinear
        #: solve (:func:`finishing_goal`)
        self.goal = 0.0
        self._r0 = self._mark = 0.0

    def __call__(self, ksp: PETSc.KSP, its: int, rnorm: float) -> int:
        rtol, atol, dtol, _ = ksp.getTolerances()
        if its == 0:
            self._r0 = self._mark = rnorm
            self.stalled = ""
        if not math.isfinite(rnorm):
            return _REASON.DIVERGED_NANORINF
        end = self.goal or rtol * self._r0
        if rnorm <= max(end, atol):
            return _REASON.CONVERGED_ATOL if rnorm <= atol else _REASON.CONVERGED_RTOL
        if rnorm >= dtol * self._r0 and its > 0:
            return _REASON.DIVERGED_DTOL
        if self.window > 0 and its > 0 and its % self.window == 0:
            if rnorm > 0.5 * self._mark:
                self.stalled = (f"its residual fell from {self._mark:.3e} to {rnorm:.3e} "
                                f"in iterations {its - self.window}-{its}, less than half")
                return _REASON.DIVERGED_MAX_IT
            self._mark = rnorm
        return _REASON.CONVERGED_ITERATING


#: A Newton step is given a finishing goal where its quadratic prediction is at most this
#: multiple of the nonlinear target; its linear residual must then reach
#: :data:`FINISH_LINEAR` of the target (the new nonlinear residual is about the sum of the
#: two).  Held to the goal, a step whose prediction is 20 times the target costs about
#: log₄(20 / 0.4) ≈ 3 multigrid iterations more, against the Newton step (a Jacobian, coarse
#: operators every third step, 6 or more iterations at depth 200) that follows when the
#: prediction was right.  With 100, the damped steps of depth 160's spacing-2 solve
#: (predictions 35 and 81 times their target) were held to it in vain: 18 more linear
#: iterations, the same Newton steps.
FINISH_PREDICTED = 20.0
FINISH_LINEAR = 0.4
#: ... unless that asks the linear solve for more than this reduction (a multigrid solve
#: reaches a relative 1e-8 in 5-9 cycles on the scenes measured)
FINISH_MAX_REDUCTION = 1e8


def finishing_goal(first: float, previous: float, last: float, rtol: float,
                   atol: float) -> float:
    """The linear residual that lets the next Newton step end the solve (0: none).

    ``first``, ``previous``, ``last``: the nonlinear residual norms at the solve's start and
    at its last two steps; the solve ends at ``max(atol, rtol · first)``.  Newton converging
    quadratically, ``|F_k+1| ≈ C |F_k|²`` with ``C`` from the last step, ``last³ /
    previous²``.  Where that prediction is at most :data:`FINISH_PREDICTED` times the
    target, the step's linear solve ends at :data:`FINISH_LINEAR` of it, whatever its own
    tolerance.  Eisenstat-Walker's tolerance, which knows nothing of the target, left the
    5.7 M-unknown scene's third step at 1.27 times it, and a fourth Newton step followed;
    depth 200's fifth it took 16 iterations to 4e-13 of a 2.5e-10 target; depth 200's fourth
    (prediction 6.4e-10, 2.5 times the target) it ended at 4.5e-9, the new residual was that
    linear one to 0.1 %, and a fifth step followed (again where the tolerance would have
    ended the solve just above 20 times the target, 4.8e-9 of 2.5e-10).
    """
    target = max(atol, rtol * first)
    goal = FINISH_LINEAR * target
    if last <= target or previous <= 0.0 or goal * FINISH_MAX_REDUCTION < last:
        return 0.0
    return goal if last ** 3 / previous ** 2 <= FINISH_PREDICTED * target else 0.0
