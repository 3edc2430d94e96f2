"""Force carried across each lattice row, against the force applied at the surface.

Per row j: ``normal_j = h·Σ_i (σ_zz − σ_zz,bg)[j, i]`` and ``shear_j = h·Σ_i (σ_xz − σ_xz,bg)[j, i]``,
the sum running over the row's own nodes (h the spacing; for periodic sides this is the exact
integral over one period).  Applied: ``Σ F sin α`` and ``Σ F cos α`` over the scene's loads.
In the continuum both row sums equal the applied force at every depth while the response stays
clear of the side walls (``docs/model.md``).  Forces per unit length, stress units × λ.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .output_file import OutputFile


@dataclass(frozen=True)
class ForceBalance:
    """Row depths (λ), row sums ``normal`` and ``shear``, and the applied totals."""
    depth: np.ndarray
    normal: np.ndarray
    shear: np.ndarray
    applied_normal: float
    applied_shear: float

    @property
    def normal_deviation(self) -> np.ndarray:
        return self.normal - self.applied_normal

    @property
    def shear_deviation(self) -> np.ndarray:
        return self.shear - self.applied_shear

    def nearest_row(self, depth: float) -> int:
        """Index of the row closest to ``depth``."""
        return int(np.argmin(np.abs(self.depth - depth)))


def force_balance(out: OutputFile) -> ForceBalance:
    """Row sums of the normal and shear response of ``out`` and the scene's applied force."""
    bg = out.background_stress
    loads = out.loads
    return ForceBalance(
        depth=out.row_depths,
        normal=out.spacing * np.sum(out.stress["zz"] - bg["zz"], axis=1),
        shear=out.spacing * np.sum(out.stress["xz"] - bg["xz"], axis=1),
        applied_normal=sum(ld.force * ld.direction[1] for ld in loads),
        applied_shear=sum(ld.force * ld.direction[0] for ld in loads))
