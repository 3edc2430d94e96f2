"""Uniform states carrying a prescribed stress: what a periodic slab sits at far from its loads.

On an x-periodic slab with the traction surface every row carries the applied force
(``∫ σ dx`` is conserved), so far below the loads, where the response has spread over the
period, the field is a uniform state ``P`` with ``S(P) = 0`` and
``σ_zz(P) = σ_zz,bg + F_z / W``, ``σ_xz(P) = σ_xz,bg + F_x / W`` (W the period).  The
uniform states form a two-parameter family; with φ0 = 1 the mirror-symmetric ones are family
B, ``{1, a, a, 1, 1/a, 1/a}`` with ``σ_zz = (3/2)(a + 1/a)``, and every state scales with
``1/φ0``.  About the isotropic state the stress changes only at second order along the
family, so two branches carry a given extra normal stress: ``a < 1`` (downward chains
stronger, the side where the traction problem is well posed) and ``a > 1``.  The ``a < 1``
one is taken; an extra shear is then reached by continuation from it.
"""
from __future__ import annotations

import math

import numpy as np

from . import model

#: Residual of S(P) = 0 and of the two stresses accepted as a solution (densities ~ 1).
TOLERANCE = 1e-12
_SHEAR_STEPS = 8
_NEWTON_STEPS = 30


def carrying_state(background: np.ndarray, merge_weight: float, extra_zz: float,
                   extra_xz: float) -> np.ndarray | None:
    """The uniform state near ``background`` carrying its stress plus ``(extra_zz, extra_xz)``,
    or None if there is none on the branch followed (or it has a negative density).

    ``background`` must be a uniform state of splitting and merging with ``merge_weight``.
    """
    bg = np.asarray(background, dtype=float)
    s = model.stress(bg)
    target = np.array([s["zz"] + extra_zz, s["xz"] + extra_xz])
    q = 1.0 / merge_weight
    if np.allclose(bg, q):         # isotropic: the a < 1 member of family B, in closed form
        c = 2.0 + (2.0 / 3.0) * extra_zz / q        # a + 1/a
        if c < 2.0:
            return None
        a = 0.5 * (c - math.sqrt(c * c - 4.0))
        P = q * model.family_background("B", a)
        start, steps = np.array([target[0], s["xz"]]), _SHEAR_STEPS
    else:                          # the stress map is regular there: continue from bg
        P, start, steps = bg, np.array([s["zz"], s["xz"]]), 2 * _SHEAR_STEPS
    for t in np.linspace(0.0, 1.0, steps + 1)[1:]:
        P = _newton(P, merge_weight, start + t * (target - start))
        if P is None:
            return None
    return P if P.min() >= 0.0 else None


def _newton(P: np.ndarray, merge_weight: float, stress: np.ndarray) -> np.ndarray | None:
    """Gauss-Newton on ``S(P) = 0``, ``(σ_zz, σ_xz)(P) = stress`` (8 equations, rank 6)."""
    nx, nz = model.DIRECTIONS[:, 0], model.DIRECTIONS[:, 1]
    rows = np.vstack([nz * nz, nx * nz])
    for _ in range(_NEWTON_STEPS):
        r = np.concatenate([model.source(P, merge_weight, True), rows @ P - stress])
        if np.max(np.abs(r)) <= TOLERANCE * max(1.0, float(np.max(np.abs(P)))):
            return P
        J = np.vstack([model.source_jacobian(P, merge_weight, True), rows])
        P = P - np.linalg.lstsq(J, r, rcond=None)[0]
    return None
