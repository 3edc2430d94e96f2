"""The problem a scene poses, apart from any numerics: source terms and boundary data.

A :class:`Problem` knows which terms enter the equations (splitting, merging, or their
linearisation about the background), what enters through the bottom and the sides, and
what the surface prescribes.  The discretisation (:mod:`fcm_petsc.chains.assembly`) asks it for
numbers and never names a scene.

Surface rows are written in one form for both surface conditions: for the incoming chain
``k ∈ {4, 5}`` with outgoing partner ``m = k - 3`` (1 for 4, 2 for 5),

    P_k + γ P_m = b_k(x)

``inflow``: ``γ = 0`` and ``b_k`` the prescribed density.  ``traction``: ``γ = 1`` and
``b_4 = (2/3) σ_zz - (2/√3) σ_xz``, ``b_5 = (2/3) σ_zz + (2/√3) σ_xz`` with the prescribed
stresses, which is exactly ``σ_zz = (3/4)(P1+P2+P4+P5)``, ``σ_xz = (√3/4)(P5-P4+P2-P1)``
solved for ``P4, P5``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..physics import model
from ..physics.loads import SQRT3, inflow_coefficient, load_profile, mean_load_state, net_force

SURFACE_CHAINS = (4, 5)
SURFACE_PARTNER = {4: 1, 5: 2}


@dataclass(frozen=True)
class Problem:
    """Source terms and boundary data of one scene (see the module docstring).

    ``background`` is the uniform state; when ``linearized`` the unknown is the
    perturbation ``p = P - background`` and the source is ``A p`` with ``A = dS/dP`` there.
    ``boundary``, if given, is the uniform state whose densities enter through the bottom
    and the open sides (scene ``boundary = "mean-load"``); otherwise the background's do.
    """
    background: np.ndarray
    merge_weight: float
    merging: bool
    linearized: bool
    surface: str
    loads: tuple  # of objects with x, force, angle (degrees), width
    boundary: np.ndarray | None = None

    @classmethod
    def from_scene(cls, scene) -> "Problem":
        m, d = scene.model, scene.domain
        background = np.asarray(m.background, dtype=float)
        boundary = (mean_load_state(background, float(m.merge_weight), scene.loads, d.period)
                    if d.boundary == "mean-load" else None)
        return cls(background, float(m.merge_weight), m.merging, bool(m.linearize), d.surface,
                   tuple(scene.loads), boundary)

    # -- equations -----------------------------------------------------------------------
    @property
    def linear(self) -> bool:
        """True when the discrete equations are linear in the unknown."""
        return self.linearized or not self.merging

    def source(self, U: np.ndarray) -> np.ndarray:
        if self.linearized:
            return U @ self._A_background.T
        return model.source(U, self.merge_weight, self.merging)

    def source_jacobian(self, U: np.ndarray) -> np.ndarray:
        if self.linearized:
            return np.broadcast_to(self._A_background, U.shape + (model.NDIR,))
        return model.source_jacobian(U, self.merge_weight, self.merging)

    def loss_rate(self, U: np.ndarray, k: int) -> np.ndarray:
        """``r_k = -∂S_k/∂P_k`` at states ``U`` (rows): the rate at which chain ``k`` is lost."""
        if self.linearized:
            return np.full(U.shape[0], -self._A_background[k, k])
        r = 1.0 + (self.merge_weight * (U[:, (k + 2) % 6] + U[:, (k - 2) % 6])
                   if self.merging else 0.0)
        return np.broadcast_to(r, U.shape[:1])

    def loss_rate_gradient(self, k: int) -> np.ndarray:
        """``∂r_k/∂U_m`` for m = 0..5: the loss rate is affine in the state, so this is one
        vector for every node."""
        d = np.zeros(model.NDIR)
        if self.merging and not self.linearized:
            d[[(k + 2) % 6, (k - 2) % 6]] = self.merge_weight
        return d

    def source_bands(self, U: np.ndarray, k: int) -> np.ndarray:
        """``dS_k/dP_{k+o}`` for the offsets ``o`` of :meth:`coupled_offsets`, shape
        ``U.shape[:-1] + (len(o),)`` (:func:`fcm_petsc.physics.model.source_bands`)."""
        if self.linearized:
            bands = model.source_bands(self.background, k, self.merge_weight, self.merging)
            return np.broadcast_to(bands, U.shape[:-1] + bands.shape)
        return model.source_bands(U, k, self.merge_weight, self.merging)

    def coupled_offsets(self) -> tuple[int, ...]:
        """Offsets ``m - k`` (mod 6) for which ``dS_k/dP_m`` can be non-zero."""
        return model.COUPLED_OFFSETS[self.merging]

    @property
    def background_grows(self) -> bool:
        """True when a uniform perturbation of the background grows: ``dS/dP`` there has an
        eigenvalue with positive real part (the zero background: +1, splitting alone; every
        stressed background of the model: 0, with all others negative).  Nothing then
        absorbs, and the lattice multigrid cannot solve (:mod:`fcm_petsc.solve.direct`)."""
        return bool(np.max(np.linalg.eigvals(self._A_background).real) > 1e-9)

    @property
    def _A_background(self) -> np.ndarray:
        return model.source_jacobian(self.background, self.merge_weight, self.merging)

    # -- boundary data -------------------------------------------------------------------
    @property
    def unloaded_state(self) -> np.ndarray:
        """The background in the unknown's terms (zero when linearised)."""
        return np.zeros(model.NDIR) if self.linearized else self.background

    @property
    def inflow_state(self) -> np.ndarray:
        """What enters through the bottom and the sides (in the unknown's terms): the
        background, or the ``boundary`` state."""
        return self.unloaded_state if self.boundary is None else self.boundary

    @property
    def surface_coupling(self) -> float:
        """``γ`` of the surface rows: 1 for traction, 0 for inflow."""
        return 1.0 if self.surface == "traction" else 0.0

    def applied_force(self) -> tuple[float, float]:
        """Total applied force ``(Σ F cos α, Σ F sin α)`` in (x, z), per unit length."""
        return net_force(self.loads)

    def surface_rhs(self, x_surface: np.ndarray, spacing: float, period: float | None,
                    weights: np.ndarray | None = None) -> dict[int, np.ndarray]:
        """``b_4, b_5`` at every surface node ``x_surface`` (the whole row, on every rank);
        ``weights`` are the nodes' row-sum weights (see :func:`load_profile`)."""
        base = self.unloaded_state
        g = [load_profile(x_surface, spacing, ld.x, ld.width, period, weights)
             for ld in self.loads]
        if self.surface == "traction":
            s = model.stress(base)
            szz = s["zz"] + sum(ld.force * math.sin(math.radians(ld.angle)) * gi
                                for ld, gi in zip(self.loads, g))
            sxz = s["xz"] + sum(ld.force * math.cos(math.radians(ld.angle)) * gi
                                for ld, gi in zip(self.loads, g))
            szz, sxz = np.broadcast_to(szz, x_surface.shape), np.broadcast_to(sxz, x_surface.shape)
            return {4: (2 / 3) * szz - (2 / SQRT3) * sxz, 5: (2 / 3) * szz + (2 / SQRT3) * sxz}
        rhs = {}
        for k in SURFACE_CHAINS:
            rhs[k] = np.full_like(x_surface, base[k])
            for ld, gi in zip(self.loads, g):
                rhs[k] = rhs[k] + inflow_coefficient(k, ld.force, ld.angle) * gi
        return rhs

    def total_density(self, U: np.ndarray) -> np.ndarray:
        """Chain densities ``P`` from the unknown (adds the background when linearised)."""
        return U + self.background if self.linearized else U
