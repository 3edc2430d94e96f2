"""What a scene asks of the large-scale equations, checked: the moduli, the boundary matrices,
the loads' traction, and the scenes they cannot serve.

The large-scale equations are the chain equations' limit on scales large compared with the
mean free path (``docs/constitutive.md``), linearised about the background: a scene is
refused (:class:`~fcm_petsc.errors.SceneError`, one line naming the fix) where that limit
does not exist or has no counterpart of the scene's conditions.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import SceneError
from .assembly import Boundaries
from .boundaries import bottom_robin, side_condition, side_layers
from .constants import character
from .expansion import Expansion, expansion


@dataclass(frozen=True)
class LargeScaleProblem:
    """The expansion about the scene's background, its boundary matrices, the loads, and
    whether the equations are linearised (else the local uniform state's: :mod:`.nonlinear`)."""
    expansion: Expansion
    boundaries: Boundaries
    loads: tuple
    background: np.ndarray
    linearized: bool = True
    merge_weight: float = 1.0

    @classmethod
    def from_scene(cls, scene) -> "LargeScaleProblem":
        check(scene)
        m, d = scene.model, scene.domain
        P = np.asarray(m.background, dtype=float)
        e = expansion(P, m.merge_weight, m.merging)

        def side(name: str) -> np.ndarray:
            n = side_layers(P, m.merge_weight, m.merging, side=name)
            return side_condition(P, m.merge_weight, m.merging, side=name, n_fast=n)["robin"]

        open_sides = not (d.periodic or d.side_walls)
        return cls(e, Boundaries(None if d.bottom_wall else bottom_robin(P, m.merge_weight,
                                                                          m.merging),
                                 side("left") if open_sides else None,
                                 side("right") if open_sides else None),
                   tuple(scene.loads), P, bool(m.linearize), float(m.merge_weight))


def check(scene) -> None:
    """Refuse a scene the large-scale equations cannot serve (see the module docstring)."""
    m, d, where = scene.model, scene.domain, f"{scene.source}: [model] equations = \"large-scale\""
    if not m.linearize and d.periodic:
        raise SceneError(f"{where}: the nonlinear equations need open sides or walls (a loaded "
                         "periodic slab sits at the uniform state carrying the mean load, which "
                         "the open bottom's relation about the background does not hold): use "
                         "linearize = true, or lateral = \"open\" or \"wall\"")
    if d.boundary != "background":
        raise SceneError(f"{where}: needs boundary = \"background\" (the bottom's and sides' "
                         "relations are those of the background)")
    if not m.merging:
        raise SceneError(f"{where}: splitting alone has no physical large-scale limit (its "
                         "slow densities n_k·J/3 are negative in some direction wherever a "
                         "current flows, and its relation is not strongly elliptic): use "
                         "equations = \"chains\"")
    if d.surface != "traction":
        raise SceneError(f"{where}: needs surface = \"traction\" (the inflow surface has no "
                         "large-scale condition here)")
    P = np.asarray(m.background, dtype=float)
    nu = character(P, m.merge_weight, m.merging)["nu"]
    if np.size(nu) and np.max(nu) > 0:
        raise SceneError(f"{where}: about this background the large-scale rays carry stress "
                         "upwards (ν > 0: the traction problem is ill-posed downwards, as for "
                         "families A and B with q > 1): use equations = \"chains\" or q < 1")
