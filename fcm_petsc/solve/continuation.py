"""Load continuation: reach the full load through solved fractions of it.

:func:`continue_in_load` steps the load factor of a Newton solver's equations from a
converged state towards 1, doubling a successful increment and retrying a quarter of a failed
one.  A :class:`LoadingPath` holds the path's last converged states (it owns their vectors);
where the path ends short of the full load it hands one of them on as a :class:`PathPoint`,
from which another solve (a finer lattice, another scheme) continues the same path.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Protocol

from petsc4py import PETSc

from .config import SolverConfig
from .stats import SolveStats

#: Where the loading path's states predict a density to vanish within the next increment,
#: the increment is cut to this multiple of the distance to it (a little past it, so that
#: the next converged state is negative rather than one more short of it).
AIM_PAST_ZERO = 1.1


class PathChecks(Protocol):
    """The checks of a loading path's states (the equations provide them)."""

    def unphysical(self, X: PETSc.Vec) -> str:
        """"" for a physical state, else why not."""

    def heading(self, before: PETSc.Vec, last: PETSc.Vec, f_before: float,
                f_last: float) -> str:
        """Where a path that stalled after these two states was heading."""

    def vanishing(self, states: list[PETSc.Vec], fractions: list[float]) -> float:
        """The load fraction where a density of the path is predicted to vanish (inf: none
        falls; NaN: no prediction)."""


@dataclass
class PathPoint:
    """A converged state ``U`` of ``equations`` at the fraction ``load`` of the loads: a
    solution (load 1), or a state on a loading path that ended short of the full load, for
    another solve to continue from.  It owns ``U`` and ``previous``'s vector until
    :meth:`close` (or the end of a ``with`` block)."""
    equations: Any
    load: float
    U: PETSc.Vec
    first_step: float | None = None   # the increment to try first from it (None: the option's)
    #: the converged state before ``U`` on its path, with its fraction (where there is one)
    previous: tuple[float, PETSc.Vec] | None = None
    #: the multigrid hierarchy of the solve that reached it, for the finer lattice's solve
    kept: Any = None

    def fill(self, equations: Any, X: PETSc.Vec, through: Any = None) -> None:
        """Write this state into ``X`` of ``equations`` (these, or those of the next finer
        lattice: interpolated, through the multigrid ``through`` where it can)."""
        equations.transfer(self.equations, self.U, X, through)

    def previous_on(self, equations: Any, through: Any = None
                    ) -> tuple[float, PETSc.Vec] | None:
        """:attr:`previous` on ``equations``, as :meth:`fill` writes ``U``, in a new vector
        the caller owns."""
        if self.previous is None:
            return None
        load, U = self.previous
        X = equations.space.da.createGlobalVec()
        equations.transfer(self.equations, U, X, through)
        return load, X

    def close(self) -> None:
        """Free the states (not :attr:`kept`, which a solve takes over or closes)."""
        self.U.destroy()
        if self.previous is not None:
            self.previous[1].destroy()
            self.previous = None

    def __enter__(self) -> "PathPoint":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class LoadingPath:
    """The last three converged states of a loading path (``earlier``, ``before``, ``last``)
    and their load ``fractions`` (up to three, the last one last): the path starts at
    ``start`` at fraction ``done``, with ``previous`` (fraction, state) before it where a
    failed solve's path is continued.  It owns the three vectors: :meth:`hand_on` gives one
    (or two) away, :meth:`close` frees the rest."""

    def __init__(self, start: PETSc.Vec, done: float,
                 previous: tuple[float, PETSc.Vec] | None):
        self.earlier, self.before, self.last = start.copy(), start.copy(), start.copy()
        self.fractions = [done]
        if previous is not None:
            self.fractions = [previous[0], done]
            previous[1].copy(self.before)
        self._owned = [self.earlier, self.before, self.last]

    @property
    def done(self) -> float:
        return self.fractions[-1]

    def states(self) -> list[PETSc.Vec]:
        """The converged states of :attr:`fractions`, in their order."""
        return [self.earlier, self.before, self.last][-len(self.fractions):]

    def advance(self, X: PETSc.Vec, target: float) -> None:
        """``X`` converged at ``target``: it becomes the last state."""
        self.earlier, self.before, self.last = self.before, self.last, self.earlier
        X.copy(self.last)
        self.fractions = [*self.fractions[-2:], target]

    def hand_on(self, stats: SolveStats, equations: PathChecks) -> PathPoint | None:
        """The state another solve continues from, where the path ended short of the full
        load: the last physical one where it ended unphysical (with the increment to just
        past where, interpolated between it and the negative one, a density crossed zero),
        the one two before its last where it stalled (its last ones lie close to its fold,
        which a finer lattice may have at a smaller load).  None where it reached the full
        load or has no such state (other than the inflow state)."""
        f = self.fractions
        back = 2 if not stats.unphysical and len(f) == 3 else 1
        kept, other = (self.earlier, self.before) if back == 2 else (self.before, self.earlier)
        if len(f) <= back or not 0.0 < f[-1 - back] or self.done >= 1.0:
            return None
        handed, hint = f[-1 - back], None
        if stats.unphysical:
            # between the last physical state and the negative one: where it crossed zero
            zero = equations.vanishing([self.before, self.last], f[-2:])
            if handed < zero:
                hint = min(AIM_PAST_ZERO * (zero - handed), self.done - handed)
        # (one back: the state before the kept one, on a path of three states, goes with it)
        behind = (f[-3], other) if back == 1 and len(f) == 3 else None
        for v in (kept, *([other] if behind else [])):
            self._owned.remove(v)
        return PathPoint(equations, handed, kept, hint, behind)

    def close(self) -> None:
        for v in self._owned:
            v.destroy()
        self._owned = []

    def __enter__(self) -> "LoadingPath":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def continue_in_load(attempt: Callable[[float, PETSc.Vec], bool], equations: PathChecks,
                     start: PETSc.Vec, X: PETSc.Vec, stats: SolveStats, config: SolverConfig,
                     log: Callable[[str], None], *, done: float = 0.0,
                     first_step: float | None = None,
                     previous: tuple[float, PETSc.Vec] | None = None,
                     secant: bool = False) -> PathPoint | None:
    """Load continuation from ``start``, the converged state at the fraction ``done`` (0:
    the inflow state; at a larger fraction it is checked as the steps' states are).

    Each step starts ``attempt(target, X)`` (a Newton solve; True if it converged) from the
    last converged state; a failed step is retried with a quarter of the increment it tried,
    a successful one doubles it, unless ``equations.vanishing``, from the last three
    converged states (or two, once a solve of this path, or of the one it continues, has
    failed), predicts a density to vanish before the next target: then the next target is
    just past that fraction (:data:`AIM_PAST_ZERO`).  ``config`` bounds the number of
    attempts (``continuation_steps``) and the smallest increment (``continuation_floor``),
    and gives the first increment unless ``first_step`` does.  A converged fraction whose
    state is unphysical (``equations.unphysical``) ends it: the path has left the physical
    states.  Where it stalls instead, ``equations.heading`` says where it was going
    (``stats.path_end``).  ``X`` ends as the last converged state.

    ``previous``: the converged state before ``start`` on its path, with its fraction (a
    path continued from a failed solve's; the caller keeps it).  With ``secant`` a Newton
    solve with two converged states behind it (``previous`` counts) starts on the line
    through them, extrapolated to its target, instead of at the last (a handed-on path lies
    near a fold of the loading path, where from the last state Newton's steps are damped to
    a fifth for ten steps and more).  Returns :meth:`LoadingPath.hand_on`'s point.
    """
    first = done
    step = first_step or config.continuation_first_step
    failed = done > 0.0         # a Newton solve of this path failed (or of the one it continues)
    with LoadingPath(start, done, previous) as path:
        stats.unphysical = equations.unphysical(start) if done > 0.0 else ""
        for _ in range(config.continuation_steps if not stats.unphysical else 0):
            target = min(1.0, path.done + step)
            path.last.copy(X)
            if secant and len(path.fractions) > 1:  # X = last + (target - done)(last - before)/Δ
                slope = (target - path.done) / (path.done - path.fractions[-2])
                X.axpby(-slope, 1.0 + slope, path.before)
            log(f"load continuation: load factor {target:.4g} (last converged {path.done:.4g})")
            ok = attempt(target, X)
            stats.continuation.append((target, ok))
            if ok:
                path.advance(X, target)
                step = 2.0 * step
                if path.done >= 1.0:
                    break
                stats.unphysical = equations.unphysical(X)
                if stats.unphysical:
                    break
                if len(path.fractions) == 3 or failed and len(path.fractions) == 2:
                    zero = equations.vanishing(path.states(), path.fractions)
                    if path.done < zero < path.done + step:
                        step = AIM_PAST_ZERO * (zero - path.done)
            else:   # a quarter of the increment tried (less than the step where capped at 1)
                failed = True
                step = 0.25 * (target - path.done)
                if step < config.continuation_floor:
                    break
        path.last.copy(X)
        stats.load_reached = path.done
        if first < path.done < 1.0 and not stats.unphysical:
            stats.path_end = equations.heading(path.before, path.last, path.fractions[-2],
                                               path.done)
        return path.hand_on(stats, equations)
