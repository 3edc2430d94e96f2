"""The domain rule applied to an output file: how large an error its box (width, depth, spacing)
makes on a plane, and the planes ``fcm-post`` analyses when none are named.

The rule (:mod:`fcm_petsc.scene.domain_rule`, ``docs/domain-rule.md``) was measured for a normal
load of force 1 on the isotropic background with the traction surface, open sides and an open
bottom.  For a file of that kind :func:`box_error` is the rule's estimate of the relative error
of σ_zz − σ_zz,bg on the plane at depth z (the measured width, depth and spacing errors added:
a bound); for any other kind (periodic sides, walls, the inflow surface, an anisotropic
background, a mean-load boundary) there is no estimate (None) and :func:`default_levels` falls
back to the upper third of the depth, the rule's advice where it cannot be applied.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from fcm_petsc.scene import domain_rule

from .output_file import OutputFile

#: The box error fcm-post's default planes stay below (a relative max error, the rule's unit).
DEFAULT_TOLERANCE = 0.01
#: How many planes fcm-post analyses by default, evenly spaced from the deepest / PLANES down to
#: the deepest the tolerance allows.
PLANES = 6
#: Where the rule does not apply: planes down to this fraction of the depth.
UPPER_FRACTION = 1 / 3


def rule_kind(out: OutputFile) -> str:
    """"" where the domain rule covers ``out``'s kind of scene, else why not (a phrase)."""
    domain, model = out.scene["domain"], out.scene.get("model", {})
    reasons = []
    if domain.get("lateral") != "open":
        reasons.append(f"{domain.get('lateral')} sides")
    if domain.get("bottom", "open") != "open":
        reasons.append(f"a {domain.get('bottom')} bottom")
    if domain.get("surface", "traction") != "traction":
        reasons.append(f"the {domain.get('surface')} surface")
    if domain.get("boundary", "background") != "background":
        reasons.append(f"the {domain.get('boundary')} boundary")
    if not np.allclose(out.background, out.background[0]):
        reasons.append("an anisotropic background")
    return ", ".join(reasons)


def box_error(out: OutputFile, z: float, *, base: bool = False) -> float | None:
    """The rule's estimate of the box error on the plane at depth ``z`` of ``out`` (``base``:
    the bottom row of a layer of depth ``z``); ``inf`` for a box smaller or a spacing coarser
    than the rule measured; None where the rule does not cover the file (:func:`rule_kind`)."""
    if rule_kind(out):
        return None
    domain = out.scene["domain"]
    return _estimate(float(domain["width"]), float(domain["depth"]), out.spacing,
                     round(float(z), 9), base)


@lru_cache(maxsize=4096)
def _estimate(width: float, depth: float, spacing: float, z: float, base: bool) -> float:
    return domain_rule.estimate(width, depth, spacing, z, base=base)


def suggested_box(z: float, tolerance: float) -> str:
    """The rule's box for the plane at depth ``z`` to ``tolerance``, as a phrase ("" where the
    rule has no row for that tolerance)."""
    try:
        box = domain_rule.plane_box(z, tolerance)
    except domain_rule.RuleNotMeasured:
        return ""
    return f"{box.width:.4g} × {box.depth:.4g} λ at spacing {box.spacing:g}"


@dataclass(frozen=True)
class Levels:
    """The planes of a file fcm-post analyses: their depths (or distances), the rule's box
    error at each (None where it does not apply), and a note for the user ("" if none)."""
    levels: list[float]
    errors: list[float | None]
    note: str = ""


def default_levels(out: OutputFile, tolerance: float = DEFAULT_TOLERANCE) -> Levels:
    """:data:`PLANES` depths evenly spaced down to the deepest row whose box error is below
    ``tolerance``; where no row is, or the rule does not apply, down to
    :data:`UPPER_FRACTION` of the depth, with a note saying why."""
    rows = [float(z) for z in out.row_depths if z > 0]
    kind = rule_kind(out)
    deepest, note = None, ""
    if kind:
        note = (f"the domain rule does not cover {kind} (docs/domain-rule.md): planes in the "
                f"upper third of the depth")
    else:
        within = [z for z in rows if box_error(out, z) < tolerance]
        if within:
            deepest = max(within)
        else:
            best = min(rows, key=lambda z: box_error(out, z)) if rows else 0.0
            least = box_error(out, best)
            said = (f"estimates a box error of at least {_percent(least)} on every plane"
                    if math.isfinite(least) else "has no estimate for this box on any plane (a "
                    "box narrower or shallower, or a spacing coarser, than it measured)")
            box_ = suggested_box(best, tolerance)
            note = (f"the domain rule {said}" + (f" ({box_} would reach {_percent(tolerance)} "
                                                  f"at z = {best:.3g})" if box_ else "")
                    + ": planes in the upper third of the depth")
    if deepest is None:
        deepest = UPPER_FRACTION * out.bottom
    levels = [round(v, 2) for v in np.linspace(deepest / PLANES, deepest, PLANES)]
    return Levels(levels, [box_error(out, z) for z in levels], note)


def checked_levels(out: OutputFile, levels: list[float],
                   tolerance: float = DEFAULT_TOLERANCE) -> tuple[list[float | None], list[str]]:
    """The rule's box error at each of the named depths ``levels`` and a warning for each
    at or above ``tolerance`` (naming the estimate and the box that would reach it)."""
    errors = [box_error(out, z) for z in levels]
    warnings = []
    for z, e in zip(levels, errors):
        if e is not None and not e < tolerance:
            box = suggested_box(z, tolerance)
            said = (f"estimates the box error at {_percent(e)} (over {_percent(tolerance)})"
                    if math.isfinite(e) else "has no estimate for this box (narrower or "
                    "shallower, or coarser, than it measured)")
            warnings.append(f"z = {z:g}: the domain rule {said}"
                            + (f"; {box} would reach {_percent(tolerance)}" if box else ""))
    return errors, warnings


def _percent(value: float | None) -> str:
    return "—" if value is None else f"{100 * value:.2g} %"


def percent_cell(value: float | None) -> str:
    """A table cell for a box error: ``0.94 %``, ``> rule`` or ``—`` (no estimate)."""
    if value is None:
        return "—"
    return "> rule" if math.isinf(value) else f"{100 * value:.2g} %"
