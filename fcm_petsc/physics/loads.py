"""Loads on the surface: their net force, their profile on the surface nodes, the inflow
surface's densities, and the uniform state that carries the mean load (numpy only).

A load has position ``x`` (λ), ``force`` F per unit length (units of σ), ``angle`` α in degrees
from the surface (90 normal, 60 pushing towards +x) and Gaussian standard deviation ``width``
(λ; 0 puts it on the nearest surface node): ``docs/model.md``.
"""
from __future__ import annotations

import math

import numpy as np

from .uniform import carrying_state

SQRT3 = math.sqrt(3.0)


def net_force(loads) -> tuple[float, float]:
    """Total force ``(Σ F cos α, Σ F sin α)`` in (x, z) of ``loads``, per unit length."""
    fx = sum(ld.force * math.cos(math.radians(ld.angle)) for ld in loads)
    fz = sum(ld.force * math.sin(math.radians(ld.angle)) for ld in loads)
    return fx, fz


def mean_load_state(background: np.ndarray, merge_weight: float, loads,
                    period: float) -> np.ndarray | None:
    """The uniform state carrying the background's stress plus the mean load ``F / period``
    (None if there is no non-negative one): `fcm_petsc.physics.uniform.carrying_state`."""
    fx, fz = net_force(loads)
    return carrying_state(background, merge_weight, fz / period, fx / period)


def load_profile(x_surface: np.ndarray, spacing: float, x0: float, width: float,
                 period: float | None, weights: np.ndarray | None = None) -> np.ndarray:
    """Gaussian of standard deviation ``width`` at ``x0`` sampled on the surface nodes.

    Scaled so that ``spacing · Σ w g = 1`` (the discrete force is exactly the load's), with
    the nodes' row-sum ``weights`` w (default 1; ½ on side walls).  ``width = 0`` puts the
    whole force on the nearest node.  With a ``period`` distances are taken to the nearest
    image.
    """
    d = x_surface - x0
    if period is not None:
        d = (d + 0.5 * period) % period - 0.5 * period
    if width == 0.0:
        g = np.zeros_like(x_surface)
        g[np.argmin(np.abs(d))] = 1.0
    else:
        g = np.exp(-0.5 * (d / width) ** 2)
    return g / (spacing * (g.sum() if weights is None else (weights * g).sum()))


def inflow_coefficient(k: int, force: float, angle: float) -> float:
    """``c_k`` of the inflow surface: ``(2F/3)(sin α ± √3 cos α)``, round-off clipped to 0."""
    a = math.radians(angle)
    sign = 1.0 if k == 5 else -1.0
    c = (2.0 * force / 3.0) * (math.sin(a) + sign * SQRT3 * math.cos(a))
    return 0.0 if abs(c) < 1e-12 * max(abs(force), 1e-300) else c

