"""Load continuation's bookkeeping (``fcm_petsc.solve.continuation.continue_in_load``) on a model
path.

The state is a density ``d(f) = 1 - f / zero`` at load fraction f (in every entry of a
small vector); Newton "converges" exactly when the target is at most ``fold`` (no steady
state beyond it).  Asserted: the fractions tried, where the path ends, and the state it
hands on for another solve to continue from.  The default -fcm_continuation_first_step
(0.1) applies.
"""
import numpy as np
import pytest
from petsc4py import PETSc

from fcm_petsc.chains.diagnostics import first_zero
from fcm_petsc.chains.lattice import Lattice
from fcm_petsc.solve.config import SolverConfig
from fcm_petsc.solve.continuation import continue_in_load
from fcm_petsc.solve.stats import SolveStats


class Checks:
    """The path checks of the model: negative below zero, a fixed heading, the predictor
    ``vanishing`` (None: none, NaN)."""

    def __init__(self, vanishing):
        self._vanishing = vanishing

    def unphysical(self, x):
        return "negative" if x.min()[1] < 0.0 else ""

    def heading(self, a, b, fa, fb):
        return f"heading from {fa:g} to {fb:g}"

    def vanishing(self, states, fractions):
        return np.nan if self._vanishing is None else self._vanishing(states, fractions)


def run(fold: float, zero: float, done: float = 0.0, min_step: float = 1e-4,
        vanishing=None, first_step=None, previous=None, secant=False, starts=None):
    """``previous``: the fraction of a state on the path before ``done``; ``starts``
    collects the state each attempt starts from."""
    tried: list[float] = []

    def attempt(target: float, X: PETSc.Vec) -> bool:
        tried.append(target)
        if starts is not None:
            starts.append(X.max()[1])
        if target > fold:
            X.set(float("nan"))           # a failed Newton leaves garbage behind
            return False
        X.set(1.0 - target / zero)
        return True

    start, X = PETSc.Vec().createSeq(3), PETSc.Vec().createSeq(3)
    start.set(1.0 - done / zero)
    stats = SolveStats()
    if previous is not None:
        before = PETSc.Vec().createSeq(3)
        before.set(1.0 - previous / zero)
        previous = (previous, before)
    point = continue_in_load(attempt, Checks(vanishing), start, X, stats,
                             SolverConfig(continuation_min_step=min_step), lambda line: None,
                             done=done, first_step=first_step, previous=previous, secant=secant)
    if point is None:
        return tried, stats, X.max()[1], None
    # (load, state, first increment, the state before it) as the point holds them
    return tried, stats, X.max()[1], (point.load, point.U, point.first_step, point.previous)


def test_a_path_that_turns_negative_hands_on_its_last_physical_state():
    tried, stats, x, point = run(fold=1.0, zero=0.5)
    assert tried == pytest.approx([0.1, 0.3, 0.7])
    assert stats.unphysical == "negative" and stats.load_reached == pytest.approx(0.7)
    assert x == pytest.approx(1.0 - 0.7 / 0.5)              # X: the last converged state
    load, state, first_step, (before_load, before) = point
    assert load == pytest.approx(0.3) and state.max()[1] == pytest.approx(1.0 - 0.3 / 0.5)
    assert first_step is None                 # no predictor given: the option's
    # and the state before it on the path, for the continuing solve's secant
    assert before_load == pytest.approx(0.1) and before.max()[1] == pytest.approx(0.8)


def test_a_stalled_path_hands_on_the_state_two_before_its_last():
    # each failure retries a quarter of the increment it tried, each success doubles it,
    # until the increment would fall below min_step (0.01 after 0.3625 fails)
    tried, stats, x, point = run(fold=0.35, zero=10.0, min_step=0.01)
    assert tried == pytest.approx([0.1, 0.3, 0.7, 0.4, 0.325, 0.375, 0.3375, 0.3625])
    assert stats.load_reached == pytest.approx(0.3375) and not stats.unphysical
    assert stats.path_end == "heading from 0.325 to 0.3375"
    load, state, first_step, before = point
    assert load == pytest.approx(0.3) and state.max()[1] == pytest.approx(1 - 0.3 / 10)
    assert first_step is None and before is None    # (its predecessor is not kept)


def test_a_failed_step_capped_at_the_full_load_is_not_tried_again():
    # from 0.9 the doubled increment 0.4 is capped at 1; after that fails the next target is
    # a quarter of the 0.1 tried (0.925), not 0.9 + 0.4 / 4 (the full load once more)
    tried, stats, _, _ = run(fold=0.9, zero=10.0, done=0.3)
    assert tried[:7] == pytest.approx([0.4, 0.6, 1.0, 0.7, 0.9, 1.0, 0.925])
    assert stats.load_reached == pytest.approx(0.9)


def test_a_path_that_reaches_the_full_load_hands_on_nothing():
    tried, stats, x, point = run(fold=2.0, zero=10.0)
    assert tried == pytest.approx([0.1, 0.3, 0.7, 1.0]) and stats.load_reached == 1.0
    assert point is None and x == pytest.approx(0.9)


def test_a_continued_path_whose_start_is_negative_stops_there():
    tried, stats, x, point = run(fold=1.0, zero=0.5, done=0.6)
    assert tried == [] and stats.unphysical == "negative"
    assert stats.load_reached == 0.6 and x == pytest.approx(1.0 - 0.6 / 0.5)
    assert point is None
    # with the state before it on the path, that one is handed on: the last physical state
    _, _, _, point = run(fold=1.0, zero=0.5, done=0.6, previous=0.4)
    load, state, first_step, before = point
    assert load == pytest.approx(0.4) and state.max()[1] == pytest.approx(0.2)
    assert before is None and first_step is None      # (no predictor given)


def test_a_density_predicted_to_vanish_sets_the_next_target_just_past_it():
    # the predictor (asked once three states are known) says the density vanishes at 0.6:
    # from 0.3 the doubled increment (0.4) would pass it; the next target is 1.1 times the
    # distance, 0.63, where the state is negative
    tried, stats, _, point = run(fold=1.0, zero=0.6, vanishing=lambda states, f: 0.6)
    assert tried == pytest.approx([0.1, 0.3, 0.63]) and stats.unphysical == "negative"
    load, _, first_step, _ = point
    # the state at 0.3 handed on, with the increment to just past the zero (here the same
    # prediction between 0.3 and 0.63)
    assert load == pytest.approx(0.3) and first_step == pytest.approx(0.33)
    # a solve that continues from it tries that increment first
    tried, stats, _, _ = run(fold=1.0, zero=0.6, done=0.3, first_step=first_step)
    assert tried == pytest.approx([0.63])


def test_the_vanishing_density_is_followed_through_a_fold():
    """Near a fold of the path a density falls like the square root of the distance to it:
    here λ = 0.6 - (d + 0.2)², so d vanishes at λ = 0.56.  From three states (d = 0.3, 0.2,
    0.1) the inverse quadratic finds 0.56 (to round-off), where the linear continuation from
    the last two says 0.58.  Every other density stays 1."""
    lattice = Lattice(4, 5, 0.5, True, PETSc.COMM_WORLD)
    d = np.array([0.3, 0.2, 0.1])
    fractions = list(0.6 - (d + 0.2) ** 2)
    states = []
    for value in d:
        P = np.ones(lattice.block.shape + (6,))
        if lattice.da.getComm().getRank() == 0:
            P[0, 0, 3] = value
        states.append(P)
    assert first_zero(lattice, states, fractions) == pytest.approx(0.56, abs=1e-12)
    assert first_zero(lattice, states[1:], fractions[1:]) == pytest.approx(0.58, abs=1e-12)
    assert first_zero(lattice, [states[0]] * 2, [0.1, 0.2]) == np.inf   # nothing falls
    lattice.destroy()


def test_a_continued_path_starts_newton_on_the_secant_through_its_last_two_states():
    # the model path's state is linear in the load, so the secant through two converged
    # states is the next state exactly; without it each solve starts at the last state
    starts: list[float] = []
    tried, stats, _, _ = run(fold=2.0, zero=10.0, done=0.3, previous=0.1, secant=True,
                             starts=starts)
    assert tried == pytest.approx([0.4, 0.6, 1.0]) and stats.load_reached == 1.0
    assert starts == pytest.approx([1.0 - t / 10.0 for t in tried])
    starts.clear()
    run(fold=2.0, zero=10.0, done=0.3, previous=0.1, starts=starts)
    assert starts == pytest.approx([0.97, 0.96, 0.94])
    # the previous state also counts as one of the path's, for the vanishing prediction
    # (asked with three states once a second solve has converged: here after 0.4)
    asked: list[list[float]] = []
    run(fold=2.0, zero=10.0, done=0.3, previous=0.1, secant=True,
        vanishing=lambda states, f: asked.append(list(f)) or np.inf)
    assert asked[0] == pytest.approx([0.1, 0.3, 0.4])
