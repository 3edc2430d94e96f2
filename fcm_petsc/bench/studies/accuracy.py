"""Study ``accuracy``: the observed order of the three schemes on the ladder of spacings."""
from __future__ import annotations

from .. import figures
from ..tables import markdown_table, num, pct, secs
from .context import Bench
from .ladder import ladder_rows, run_ladder, save_samples

NOTE = """\
Domain {width:g} × {depth:.4g} λ ({rows} rows of the h = {h0:g} lattice, so every lattice of the \
ladder ends at that depth), one normal Gaussian load (F = 1, standard deviation 1 λ) at the \
centre, traction surface, isotropic background, default solver. Errors are max|error| / \
max|reference|.

**(a) x-periodic slab, linearised**, against the exact solution \
(`fcm_petsc.verification.exact.periodic_response` at the lattice's depth). Nodal error: all six densities at \
every node; σzz error: the response σzz − bg at depths {depths}, each relative to its depth's \
maximum, then the largest.

{table_a}

**(b) nonlinear scene, open sides**: σzz − bg at depths {depths} against the {reference}, at the \
nodes of the coarsest lattice on rows of every lattice (no interpolation: \
`fcm_petsc/bench/analysis.py`), over the central half of the width ({left:g} ≤ x ≤ \
{right:g}): by the open sides the response converges at first order only ('full width'), \
where a second-order Richardson reference is not valid. The reference level's own error is \
|r_h − r_2h|/3 by construction (its order is left blank); '3-level order' = \
log2(|r_4h − r_2h| / |r_2h − r_h|) needs no reference.

{table_b}"""


def run(b: Bench) -> list[dict]:
    b.echo(f"accuracy: spacings {', '.join(map(str, b.plan.ladder))} "
           f"(+{', '.join(map(str, b.plan.finest)) or 'none'} second-order), schemes "
           f"{', '.join(b.schemes)}, default solver")
    points = run_ladder(b, [(s, "mg") for s in b.schemes], 1, "accuracy")
    rows = ladder_rows(b, points)
    save_samples(b, points, "accuracy_samples.npz")
    b.save("accuracy", rows, markdown(b, rows), lambda p: figures.accuracy(p, rows, b.schemes))
    return rows


def markdown(b: Bench, rows: list[dict]) -> str:
    plan = b.plan
    ref = b.cache.get("reference")
    per = [(f"err_z{m}", f"z={z:.3g}", pct) for m, z in zip(plan.response_rows, plan.response_depths)]
    cols_a = [("scheme", "scheme", str), ("spacing", "h", num), ("unknowns", "N", num),
              ("err_nodal", "nodal max error", pct), ("order_nodal", "order", num),
              ("err_resp", "σzz error at fixed depths", pct), ("order_resp", "order", num),
              ("wall_median_s", "wall (s)", secs), ("status", "status", str)]
    cols_b = [("scheme", "scheme", str), ("spacing", "h", num), ("unknowns", "N", num),
              ("err_resp", "σzz error, central half", pct), ("order_resp", "order", num),
              ("order_3level", "3-level order", num), *per,
              ("err_resp_full", "error, full width", pct),
              ("order_3level_full", "3-level order, full width", num),
              ("newton_its", "Newton (fine)", num), ("wall_median_s", "wall (s)", secs),
              ("status", "status", str)]
    return b.header("Accuracy ladder") + NOTE.format(
        width=plan.width, depth=plan.depth, rows=plan.depth_rows, h0=plan.h0,
        depths=", ".join(f"{z:.3g}" for z in plan.response_depths),
        reference=(f"Richardson extrapolation (order 2) of the second-order scheme at h = "
                   f"{ref[0][0]:g} and {ref[0][1]:g}" if ref else "no reference (too few levels)"),
        left=plan.width / 4, right=3 * plan.width / 4,
        table_a=markdown_table([r for r in rows if r["scene"] == "periodic"], cols_a),
        table_b=markdown_table([r for r in rows if r["scene"] == "normal"], cols_b))
