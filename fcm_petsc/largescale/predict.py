"""The load at which a linearised chain scene's first density vanishes, predicted by the
large-scale equations before the chains are solved.

A linearised response is linear in the loads, so ``P = P_bg + f p``: the first density
vanishes at the smallest ``f = P_bg,k / (P_bg,k − P_k)`` over the nodes and chains that fall.
The large-scale equations give ``p`` at a third of the chains' unknowns (two a node, at a
spacing of at least :data:`SPACING`), and their densities agree with the chains' wherever the
response is smooth on the mean free path: under a load the outgoing chains 1 and 2 fall with
the logarithm of the box, ``Δp = −(√3/6)(9F/π) ln 2`` per doubling (``docs/constitutive.md``),
and the predicted fraction is within a few per cent of the chains' (``docs/large-scale.md``).
The nonlinear model's failures are not predicted: merging keeps its densities under a load
positive, and its top corners go negative at loads where the linearised corners are not.
"""
from __future__ import annotations

import dataclasses

import numpy as np
from petsc4py import PETSc

from ..solve.config import SolverConfig
from .problem import LargeScaleProblem, check
from .run import solve_scene

#: The coarsest spacing the prediction uses (λ): the chains' own where finer.  The predicted
#: fraction on a 64 x 32 box moves by 1.5 % from spacing 0.5 to 0.25.
SPACING = 0.5
#: The options prefix of the prediction's solve (the user's run's options do not reach it).
PREFIX = "fcm_predict_"


def predictable(scene) -> bool:
    """True for a linearised chain scene the large-scale equations serve (:func:`~.problem.check`)."""
    if scene.model.equations != "chains" or not scene.model.linearize or not scene.loads:
        return False
    try:
        check(scene)
    except Exception:
        return False
    return True


def predicted_vanishing(scene, comm: PETSc.Comm) -> tuple[float, tuple[float, float, int]]:
    """``(fraction, (x, z, chain))``: where and at which fraction of the loads the first
    density of the linearised ``scene`` vanishes, by the large-scale equations (inf: none
    falls).  Collective on ``comm``."""
    domain = dataclasses.replace(scene.domain, spacing=max(scene.domain.spacing, SPACING))
    model = dataclasses.replace(scene.model, equations="large-scale")
    large = dataclasses.replace(scene, domain=domain, model=model, solver={})
    config = SolverConfig(options_prefix=PREFIX, private=True)
    result = solve_scene(large, LargeScaleProblem.from_scene(large), comm, config,
                         lambda line: None)
    result.grid.destroy()
    return result.vanishing


def cause(vanishing: tuple[float, tuple[float, float, int]]) -> str:
    """The prediction in words."""
    fraction, (x, z, k) = vanishing
    if np.isnan(fraction):
        return ""
    if not np.isfinite(fraction):
        return "the large-scale equations predict no density to fall"
    return (f"the large-scale equations predict chain {k} at x = {x:.4g}, z = {z:.4g} to "
            f"vanish at {100 * fraction:.3g} % of the load (a linearised response grows "
            "with the logarithm of the box)")
