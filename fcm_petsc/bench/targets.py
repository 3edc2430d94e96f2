"""The targets of issue 4 as data: what each asks, which study's rows and column it reads,
how they are reduced to a measured value, and the comparison that decides it.
:func:`fcm_petsc.bench.report.targets` evaluates them from the studies' CSVs.

``description`` is a :meth:`str.format` template: ``{threshold}`` (the threshold, ``g``
format), ``{excess}`` (a growth threshold as a percentage: 1.2 -> "20 %"), the values of
``where`` and what the reduction measured (``{depth_h}``, ``{ranks}``).  ``along`` orders the
rows before the reduction (a leading ``-``: descending).  A target whose study has no rows for
it is left out of the report; one with a comparison but no finite value is "not measured".
"""
from __future__ import annotations

from dataclasses import dataclass, field

from .cases import SCHEMES


@dataclass(frozen=True)
class Target:
    id: str
    description: str
    study: str                      # the CSV read: <study>.csv
    column: str                     # the column measured
    measure: str                    # the reduction: a key of report.MEASURES
    where: dict = field(default_factory=dict)   # the study's rows that count
    along: str | None = None        # order of the rows (a column, "-" for descending)
    comparison: str | None = None   # "<=", ">=", "increasing"; None: information only
    threshold: float | None = None
    ranks: int | None = None        # the rank count the target is stated for
    note: str = ""


_ORDER_NOTE = ("second order expected of second-order and positive where h × loss rate ≤ 2, "
               "1 of first-order")
_GROWTH_MODES = (("ew", "with EW (default Newton), mean per step"),
                 ("linear-1e-8", "one linear solve to rtol 1e-8 at the background"),
                 ("ew-v", "with EW, V-cycle (-fcm_mg_galerkin_cycles 1)"),
                 ("linear-1e-8-v", "one linear solve to rtol 1e-8, V-cycle"))
_GROWTH_SERIES = (("spacing", "-spacing", "per halving of spacing"),
                  ("depth", "depth", "per doubling of depth ({depth_h}width 2 × depth)"))

TARGETS: tuple[Target, ...] = (
    # observed orders on the accuracy ladder (per halving of the spacing)
    *(Target(f"order-{scene}-{column}-{scheme}",
             f"observed order, {{scheme}}, {label} (per halving, coarse → fine)",
             "accuracy", column, "values", {"scene": scene, "scheme": scheme, "solver": "mg"},
             along="-spacing", note=_ORDER_NOTE)
      for scene, column, label in (("periodic", "order_nodal", "(a) nodal vs exact"),
                                   ("normal", "order_resp", "(b) response vs Richardson"),
                                   ("normal", "order_3level", "(b) 3-level"))
      for scheme in SCHEMES),
    # linear iterations per Newton step against spacing and depth
    *(Target(f"growth-{series}-{mode}",
             f"linear its / Newton step grow ≤ {{excess}} {what}, {label}",
             "iterations", "growth", "growth", {"series": series, "mode": mode},
             along=along, comparison="<=", threshold=1.2)
      for series, along, what in _GROWTH_SERIES for mode, label in _GROWTH_MODES),
    # cost against size
    *(Target(f"time-exponent-{scene}",
             "default solve time ∝ N^p with p ≤ {threshold}, scene {scene}",
             "solvers", "wall_median_s", "exponent",
             {"scene": scene, "solver": "mg", "status": "ok"}, along="unknowns",
             comparison="<=", threshold=1.15,
             note="wall time of the whole solve() including grid sequencing")
      for scene in ("periodic", "normal")),
    # against a direct solver
    *(t for scene in ("normal", "periodic") for t in (
        Target(f"mumps-speed-{scene}",
               "default ≥ {threshold}× faster than MUMPS at 1.4 M unknowns (h = 0.0625, "
               "{ranks} rank(s)), scene {scene}",
               "solvers", "ratio_mumps", "at", {"scene": scene, "solver": "mg", "spacing": 0.0625},
               comparison=">=", threshold=5, ranks=2),
        Target(f"mumps-widening-{scene}", "gap to MUMPS widening with size, scene {scene}",
               "solvers", "ratio_mumps", "increasing", {"scene": scene, "solver": "mg"},
               along="unknowns", comparison="increasing"))),
    Target("inexact-newton",
           "inexact Newton: total linear its of the nonlinear solve ≤ {threshold} × one linear "
           "solve to rtol 1e-8 on the Jacobian at the background",
           "iterations", "inexact_ratio", "maximum", {"mode": "ew"},
           comparison="<=", threshold=3),
    # information without a target
    Target("work-units", "work units (no target): solve time in residual evaluations",
           "workunits", "wall_in_residuals", "work units"),
    Target("numpy-share", "share of the solve in residual / Jacobian numpy (no target)",
           "workunits", "share_residual_py", "shares"),
    Target("parallel-speed-up", "parallel speed-up, {ranks} ranks (no target)",
           "parallel", "speedup", "speed-up"),
)
