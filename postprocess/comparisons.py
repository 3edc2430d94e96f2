"""Analyses built on profiles: width against depth (model and Flamant), planes inside one deep domain,
the base of layers of increasing depth, sensitivity to the domain size, and superposition.

Lengths in λ; responses are normal stress minus background (see :mod:`postprocess.planes`).
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .output_file import OutputFile
from .planes import SAMPLES_PER_SPACING, Profile, horizontal_response
from .profile_shape import LineFit, ProfileStats, fit_line, profile_stats


@dataclass(frozen=True)
class WidthSeries:
    """Profiles at increasing ``levels`` (depth or distance), the shape of each (``stats``) and of
    the Flamant profile at the same points (``elastic_stats``), and straight-line fits of the width
    at half maximum against the level (``fit``, ``elastic_fit``)."""
    profiles: list[Profile]
    stats: list[ProfileStats]
    elastic_stats: list[ProfileStats]
    fit: LineFit
    elastic_fit: LineFit

    @property
    def levels(self) -> np.ndarray:
        return np.array([p.level for p in self.profiles])


def width_series(profiles: Sequence[Profile]) -> WidthSeries:
    """Shape statistics and width-against-level fits of ``profiles``, model and Flamant side by side."""
    profiles = list(profiles)
    levels = [p.level for p in profiles]
    stats = [profile_stats(p.coord, p.response, SAMPLES_PER_SPACING) for p in profiles]
    elastic = [profile_stats(p.coord, p.elastic, SAMPLES_PER_SPACING) for p in profiles]
    return WidthSeries(profiles, stats, elastic, fit_line(levels, [s.fwhm for s in stats]),
                       fit_line(levels, [s.fwhm for s in elastic]))


def layer_bases(outs: Sequence[OutputFile]) -> WidthSeries:
    """The response at the bottom row of each file (layers of depth H), ordered by H."""
    return width_series(horizontal_response(o, o.bottom) for o in sorted(outs, key=lambda o: o.bottom))


@dataclass(frozen=True)
class DomainSizeChange:
    """Difference of the responses at ``depth`` in a domain and in a larger one, on the smaller one's
    grid with x measured from each file's load centre: ``relative_l2 = ‖a − b‖₂/‖b‖₂``,
    ``relative_max = max|a − b| / max|b|`` (b the larger domain), ``max_difference = max|a − b|``."""
    depth: float
    relative_l2: float
    relative_max: float
    max_difference: float


def domain_size_change(small: OutputFile, large: OutputFile, depth: float) -> DomainSizeChange:
    """How much the response at ``depth`` changes from ``small`` to ``large`` (e.g. twice as deep and
    wide), aligned on the load position; the larger profile is linearly interpolated."""
    a, b = horizontal_response(small, depth), horizontal_response(large, depth)
    xa, xb = a.coord - small.load_centre, b.coord - large.load_centre
    keep = (xa >= xb[0]) & (xa <= xb[-1])
    reference = np.interp(xa[keep], xb, b.response)
    difference = np.abs(a.response[keep] - reference)
    return DomainSizeChange(float(depth), float(np.linalg.norm(difference) / np.linalg.norm(reference)),
                            float(difference.max() / np.abs(reference).max()), float(difference.max()))


@dataclass(frozen=True)
class SuperpositionCheck:
    """At ``depth``: ``joint`` response, ``summed`` responses of the single-load runs, their
    ``difference`` (joint − (A + B + … − (n−1)·background)) and ``ratio = max|difference| / max|joint|``;
    responses are relative to the background run (or the uniform background)."""
    depth: float
    coord: np.ndarray
    joint: np.ndarray
    summed: np.ndarray
    difference: np.ndarray
    ratio: float


def superposition(joint: OutputFile, singles: Sequence[OutputFile], depths: Sequence[float],
                  background: OutputFile | None = None) -> list[SuperpositionCheck]:
    """Compare the joint run with the sum of the single-load runs on horizontal planes at ``depths``.

    All files must share the lattice and the background (ValueError otherwise).  ``background`` is a
    run without loads; when omitted the uniform background state is used.
    """
    others = list(singles) + ([background] if background is not None else [])
    for other in others:
        if ((other.nz, other.nx, other.spacing, other.periodic)
                != (joint.nz, joint.nx, joint.spacing, joint.periodic)
                or not np.allclose(other.background, joint.background)):
            raise ValueError(f"{other.path} and {joint.path} differ in lattice or background")
    checks = []
    for depth in depths:
        base = horizontal_response(background, depth).response if background is not None else 0.0
        total = horizontal_response(joint, depth)
        joint_response = total.response - base
        summed = sum(horizontal_response(s, depth).response - base for s in singles)
        difference = joint_response - summed
        checks.append(SuperpositionCheck(float(depth), total.coord, joint_response, summed, difference,
                                         float(np.abs(difference).max() / np.abs(joint_response).max())))
    return checks
