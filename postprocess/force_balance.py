"""Force carried across each lattice row, against the force applied at the surface.

Per row j: ``normal_j = h·Σ_i w_i (σ_zz − σ_zz,bg)[j, i]`` and ``shear_j = h·Σ_i w_i (σ_xz −
σ_xz,bg)[j, i]``, the sum running over the row's own nodes (h the spacing; for periodic sides
this is the exact integral over one period) with the solver's row weights ``w_i``: 1, and with
side walls ½ on a wall's node and 0 at the inactive node past the right wall (NaN in the file).  Applied: ``Σ F sin α`` and ``Σ F cos α`` over the scene's loads.
In the continuum both row sums equal the applied force at every depth while the response stays
clear of the side walls (``docs/model.md``).  Forces per unit length, stress units × λ.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fcm_petsc.chains.geometry import row_weights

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

    def describe(self, lateral: str) -> str:
        """The rows' vertical force relative to the applied one, in words (as fcm-run's
        summary): conserved between periodic sides or walls, crossing open sides by design."""
        applied = self.applied_normal
        if not applied > 0:
            return f"no load; the rows carry at most {np.max(np.abs(self.normal)):.1e}"
        share = self.normal / applied
        lo, hi = float(np.min(share)), float(np.max(share))
        if lateral != "open" and hi - lo < 1e-6:
            drift = float(np.max(np.abs(share - 1)))
            return (f"every row carries the applied vertical force, to {drift:.1e} of it "
                    f"({lateral} sides conserve it)")
        text = (f"the rows carry {100 * lo:.4g} % to {100 * hi:.4g} % of the applied vertical "
                f"force ({100 * share[0]:.4g} % the surface row, {100 * share[-1]:.4g} % the bottom)")
        if lateral == "open":
            return text + ": force crosses the open sides, where the background's chains enter"
        return text + f" ({lateral} sides conserve it)"


def force_balance(out: OutputFile) -> ForceBalance:
    """Row sums of the normal and shear response of ``out`` and the scene's applied force."""
    bg = out.background_stress
    loads = out.loads
    j, i = np.indices((out.nz, out.nx))
    w = row_weights(j, i, out.nx, out.scene["domain"]["lateral"] == "wall")

    def rows(field: np.ndarray) -> np.ndarray:
        return out.spacing * np.sum(np.where(w > 0, w * field, 0.0), axis=1)

    return ForceBalance(
        depth=out.row_depths,
        normal=rows(out.stress["zz"] - bg["zz"]),
        shear=rows(out.stress["xz"] - bg["xz"]),
        applied_normal=sum(ld.force * ld.direction[1] for ld in loads),
        applied_shear=sum(ld.force * ld.direction[0] for ld in loads))
