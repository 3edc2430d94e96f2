"""Study ``domain``: how large a box (width, depth) and how fine a lattice a plane's response
needs, and what that costs: the error of the box next to the error of the spacing.

The scene is the user's normal-load scene (nonlinear, isotropic background, traction surface,
open sides, force 1, load width 1 λ at the centre, default scheme and solver).  On each plane
``z`` of the plan the response ``r = σ_zz − σ_zz,bg`` is compared at ``x − x_load`` in
``[-window, window]`` (every ``spacing``), by ``max|r − r_ref| / max|r_ref|``:

* ``width`` series: the width varies at the reference depth; ``depth`` series: the depth varies
  at the reference width; both at the study spacing, against the reference domain;
* ``layer`` series: the plane is the base of the layer (depth = z) and the width varies, against
  the reference width at that depth (what the depth study's rungs need);
* ``spacing`` series: the spacing halves on a fixed moderate domain, against the Richardson
  extrapolation (order 2) of its two finest levels.

The rule: for each plane and tolerance, the (width, depth, spacing) of the series whose errors
add up (a bound, by the triangle inequality) to at most the tolerance at the least predicted
cost (wall time ∝ N^p fitted to every run of the study), then solved: its error against the
reference corrected by the spacing series' discretisation error (``best estimate``) is the
``verified`` column, and its wall time the cost.  A box as large as the reference itself means
the tolerance is not reached within the study (the reference's own error is not known).
"""
from __future__ import annotations

import itertools
import math

import numpy as np

from ...chains.geometry import ROW_FACTOR, lattice_shape
from ...chains.numerics import SCHEMES
from ...files.csv_rows import write_csv
from .. import analysis
from ..cases import DomainPlan, scene_dict, unknowns
from ..measure import describe_run, gather_field, response_field
from ..tables import markdown_table, num, pct, secs
from .context import Bench

NOTE = """\
Normal load (F = 1, width 1 λ) at the centre, nonlinear model on the isotropic background, \
traction surface, open sides, default scheme and solver, {ranks} rank(s). Error on the plane z: \
max|r − r_ref| / max|r_ref| of r = σzz − bg over |x − x_load| ≤ {window:g} λ. Width series at \
depth {dref:g}, depth series at width {wref:g}, against the {wref:g} × {dref:g} box at spacing \
{h:g}; layer series: the plane is the bottom (depth = z), against width {wref:g}; spacing series \
on {ws:g} × {ds:g} against the Richardson extrapolation of h = {h1:g} and {h2:g}. 'wall' is the \
whole solve (every lattice of the grid sequencing); 'load' the 1-minute load average at the end.

**The rule**: per plane and tolerance the cheapest (width, depth, spacing) of the series whose \
three errors add up to at most the tolerance (time predicted ∝ N^{p:.2f}, fitted to the runs \
below), then solved: 'verified' is its error against the reference box corrected by the \
spacing series' discretisation error. '≥' marks a box as large as the reference (the \
tolerance is not reached within the study).

{rule}

**Base of a layer** (the plane is the bottom row; what the depth study needs): the narrowest \
width of the layer series and the coarsest spacing whose errors add up to the tolerance.

{layer_rule}

**Every run**:

{table}"""


def _scene(b: Bench, width: float, depth: float, h: float) -> dict:
    """The study's scene: the bench's normal scene in this box, the default scheme."""
    return scene_dict("normal", b.plan, h, SCHEMES[0], width=width, depth=depth)


def _offsets(plan: DomainPlan) -> np.ndarray:
    n = int(round(plan.window / plan.spacing))
    return plan.spacing * np.arange(-n, n + 1)


def _bottom(width: float, depth: float, h: float) -> float:
    """Depth of the lattice's last row (the depth rounded to whole rows)."""
    nz, _ = lattice_shape(width, depth, h, False)
    return (nz - 1) * h * ROW_FACTOR


def _solve(b: Bench, series: str, width: float, depth: float,
           h: float) -> tuple[dict, dict[str, np.ndarray]]:
    """Solve one box (once per study); its row and (rank 0) its response at the study offsets
    on every plane above its bottom (keys ``"z<plane>"``) and on the bottom row (``"base"``)."""
    key = ("domain", width, depth, h)
    if key not in b.cache:
        run = b.run(_scene(b, width, depth, h), "mg", keep=True, labels={"study": "domain"})
        samples: dict[str, np.ndarray] = {}
        if run.ok:
            full = gather_field(run.lattice, response_field(run.solution))
            if b.rank0:
                x = 0.5 * width + _offsets(b.plan.domain)
                bottom = _bottom(width, depth, h)
                planes = {f"z{z:g}": z for z in b.plan.domain.planes if z <= bottom + 1e-9}
                planes["base"] = bottom
                values = analysis.sample(full, h, [(z, x) for z in planes.values()], False)
                samples = dict(zip(planes, values))
        run.release()
        b.echo(f"  {series:8s} {width:g} x {depth:g}, h = {h:g}: {describe_run(run.row)}")
        b.cache[key] = (run.row, samples)
    row, samples = b.cache[key]
    return dict(row, series=series), samples


def _error(samples: dict, reference: dict | None, key: str) -> float:
    """``max|r − r_ref| / max|r_ref|`` on one plane (nan where either lacks it)."""
    if reference is None or key not in samples or key not in reference:
        return math.nan
    return analysis.relative_error([samples[key]], [reference[key]])["max"]


def run(b: Bench) -> list[dict]:
    plan = b.plan.domain
    wref, dref = plan.reference
    keys = [f"z{z:g}" for z in plan.planes]
    b.echo(f"domain: planes z = {', '.join(f'{z:g}' for z in plan.planes)}, reference "
           f"{wref:g} x {dref:g} at h = {plan.spacing:g}")
    rows: list[dict] = []

    def add(row: dict, samples: dict, reference: dict | None, pairs) -> None:
        for column, key in pairs:
            row[column] = _error(samples, reference, key) if b.rank0 else math.nan
        rows.append(row)

    planes = [(f"err_{k}", k) for k in keys]
    ref_row, ref = _solve(b, "width", wref, dref, plan.spacing)
    for w in plan.widths:
        add(*_solve(b, "width", w, dref, plan.spacing), ref, planes)
    add(ref_row, ref, ref, planes)
    for d in plan.depths:
        add(*_solve(b, "depth", wref, d, plan.spacing), ref, planes)
    add(dict(ref_row, series="depth"), ref, ref, planes)
    for z, key in zip(plan.planes, keys):
        _, base = _solve(b, "layer", wref, z, plan.spacing)
        for w in (*plan.widths, wref):
            row, samples = _solve(b, "layer", w, z, plan.spacing)
            add(dict(row, plane=z), samples, base, [(f"err_{key}", "base")])
    ws, ds = plan.spacing_domain
    levels = [_solve(b, "spacing", ws, ds, h) for h in plan.spacings]
    best = None
    if b.rank0 and all(set(keys) <= set(s) for _, s in levels[-2:]):
        best = dict(zip(keys, analysis.richardson([levels[-2][1][k] for k in keys],
                                                  [levels[-1][1][k] for k in keys])))
    for row, samples in levels:
        add(row, samples, best, planes)
    correction = _discretisation_correction(plan, levels, best, keys)

    ok = [r for r in rows if r.get("status") == "ok"]
    p = analysis.fit_exponent([r["unknowns"] for r in ok], [r["wall_s"] for r in ok])
    rule = b.comm.tompi4py().bcast(_rule(b, rows, p) if b.rank0 else None, root=0)
    for r in rule:
        if not r["reached"]:
            continue
        row, samples = _solve(b, "verify", r["width"], r["depth"], r["spacing"])
        key = f"z{r['plane']:g}"
        if b.rank0 and correction is not None and key in samples and key in ref:
            truth = {key: ref[key] + correction[key]}
            r["verified"] = _error(samples, truth, key)
        r.update(wall_s=row.get("wall_s", math.nan), unknowns=row.get("unknowns"),
                 status=row.get("status"))
    layer_rule = _layer_rule(b, rows) if b.rank0 else []
    if b.rank0:
        write_csv(b.path("domain_rule.csv"), rule + layer_rule)
    b.save("domain", rows, markdown(b, rows, rule, layer_rule, p),
           lambda path: _figure(path, b, rows))
    return rows


def _discretisation_correction(plan: DomainPlan, levels, best: dict | None,
                               keys: list[str]) -> dict | None:
    """``best − r_h`` per plane at the study spacing on the spacing series' box (rank 0)."""
    at = [s for (_, s), h in zip(levels, plan.spacings) if math.isclose(h, plan.spacing)]
    if best is None or not at or not set(keys) <= set(at[0]):
        return None
    return {k: best[k] - at[0][k] for k in keys}


def _cost(p: float, rows: list[dict]):
    """Predicted wall time of N unknowns: the fit's exponent through the runs' median ratio."""
    ok = [r for r in rows if r.get("status") == "ok" and r.get("wall_s", 0) > 0]
    if not ok or not np.isfinite(p):
        return lambda n: float(n)
    c = float(np.median([r["wall_s"] / r["unknowns"] ** p for r in ok]))
    return lambda n: c * n ** p


def _series_errors(rows: list[dict], series: str, key: str, z: float,
                   plane: float | None = None) -> dict[float, float]:
    """``{row[key]: error on the plane z}`` of a series' converged runs (of one layer ``plane``)."""
    out = {}
    for r in rows:
        e = r.get(f"err_z{z:g}", math.nan)
        if r.get("series") == series and r.get("status") == "ok" and np.isfinite(e) \
                and (plane is None or r.get("plane") == plane):
            out[float(r[key])] = e
    return out


def _spacing_errors(plan: DomainPlan, rows: list[dict], z: float) -> dict[float, float]:
    """The spacing series' errors without its finest level (whose error is the Richardson
    reference's own by construction)."""
    return {h: e for h, e in _series_errors(rows, "spacing", "spacing", z).items()
            if h >= plan.spacings[-2]}


def _rule(b: Bench, rows: list[dict], p: float) -> list[dict]:
    plan = b.plan.domain
    wref, dref = plan.reference
    cost = _cost(p, rows)
    out = []
    for z, tol in itertools.product(plan.planes, plan.tolerances):
        ew = _series_errors(rows, "width", "width", z)
        ed = _series_errors(rows, "depth", "depth", z)
        eh = _spacing_errors(plan, rows, z)
        best = None
        for (w, a), (d, c), (h, e) in itertools.product(ew.items(), ed.items(), eh.items()):
            if a + c + e > tol:
                continue
            t = cost(unknowns("normal", b.plan, h, w, d))
            if best is None or t < best[0]:
                best = (t, w, d, h, a + c + e)
        if best is None:
            out.append({"kind": "plane", "plane": z, "tolerance": tol, "reached": False})
            continue
        t, w, d, h, bound = best
        out.append({"kind": "plane", "plane": z, "tolerance": tol, "reached": True,
                    "width": w, "depth": d, "spacing": h, "bound": bound, "predicted_s": t,
                    "width_at_reference": w >= wref, "depth_at_reference": d >= dref,
                    "width_over_z": w / z, "depth_over_z": d / z})
    return [r for r in out if r["reached"]] + [r for r in out if not r["reached"]]


def _layer_rule(b: Bench, rows: list[dict]) -> list[dict]:
    """Per layer depth and tolerance: the narrowest width and coarsest spacing (errors added)."""
    plan = b.plan.domain
    out = []
    for z, tol in itertools.product(plan.planes, plan.tolerances):
        ew = _series_errors(rows, "layer", "width", z, plane=z)
        eh = _spacing_errors(plan, rows, z)
        options = [(w, h, a + e) for (w, a), (h, e) in itertools.product(ew.items(), eh.items())
                   if np.isfinite(a + e) and a + e <= tol]
        if not options:
            out.append({"kind": "layer", "plane": z, "tolerance": tol, "reached": False})
            continue
        w, h, bound = min(options, key=lambda o: (o[0] / o[1] ** 2, o[0]))
        out.append({"kind": "layer", "plane": z, "tolerance": tol, "reached": True, "width": w,
                    "depth": z, "spacing": h, "bound": bound, "width_over_z": w / z,
                    "width_at_reference": w >= plan.reference[0]})
    return out


def markdown(b: Bench, rows: list[dict], rule: list[dict], layer_rule: list[dict],
             p: float) -> str:
    plan = b.plan.domain
    wref, dref = plan.reference
    ws, ds = plan.spacing_domain

    def ge(r, key, flag):
        return ("≥ " if r.get(flag) else "") + num(r.get(key))

    rule_rows = [dict(r, width_cell=ge(r, "width", "width_at_reference"),
                      depth_cell=ge(r, "depth", "depth_at_reference")) for r in rule]
    rule_cols = [("plane", "plane z", num), ("tolerance", "tolerance", pct),
                 ("width_cell", "width", str), ("depth_cell", "depth", str),
                 ("spacing", "h", num), ("bound", "errors added", pct),
                 ("verified", "verified", pct), ("unknowns", "N", num),
                 ("wall_s", "wall (s)", secs), ("predicted_s", "predicted (s)", secs)]
    layer_rows = [dict(r, width_cell=ge(r, "width", "width_at_reference")) for r in layer_rule]
    layer_cols = [("plane", "layer depth", num), ("tolerance", "tolerance", pct),
                  ("width_cell", "width", str), ("width_over_z", "width / depth", num),
                  ("spacing", "h", num), ("bound", "errors added", pct)]
    cols = [("series", "series", str), ("plane", "layer", num), ("width", "width", num),
            ("depth", "depth", num), ("spacing", "h", num), ("unknowns", "N", num),
            *[(f"err_z{z:g}", f"error z={z:g}", pct) for z in plan.planes],
            ("wall_s", "wall (s)", secs), ("load_end", "load", num), ("status", "status", str)]
    return b.header("Domain size and spacing: what a plane's accuracy costs") + NOTE.format(
        ranks=b.comm.getSize(), window=plan.window, dref=dref, wref=wref, h=plan.spacing,
        ws=ws, ds=ds, h1=plan.spacings[-2], h2=plan.spacings[-1], p=p,
        rule=markdown_table(rule_rows, rule_cols), layer_rule=markdown_table(layer_rows, layer_cols),
        table=markdown_table(rows, cols))


def _figure(path, b: Bench, rows: list[dict]) -> None:
    from ..figures import _plt
    plt = _plt()
    plan = b.plan.domain
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.8))
    panels = (("width", "width", "width (depth {d:g})".format(d=plan.reference[1])),
              ("depth", "depth", "depth (width {w:g})".format(w=plan.reference[0])),
              ("layer", "width", "width, plane = base of the layer"),
              ("spacing", "spacing", "spacing h"))
    for ax, (series, key, label) in zip(axes, panels):
        ticks: set[float] = set()
        for k, z in enumerate(plan.planes):
            pts = [(float(r[key]), r.get(f"err_z{z:g}", math.nan)) for r in rows
                   if r.get("series") == series and r.get("status") == "ok"
                   and (series != "layer" or r.get("plane") == z)]
            pts = sorted((x, e) for x, e in pts if np.isfinite(e) and e > 0)
            if pts:
                ax.loglog(*zip(*pts), "os^dv"[k % 5] + "-", label=f"z = {z:g}")
                ticks.update(x for x, _ in pts)
        for tol in plan.tolerances:
            ax.axhline(tol, color="0.7", lw=0.8, ls="--")
        ax.set_xlabel(label)
        ax.set_xticks(sorted(ticks), [f"{t:g}" for t in sorted(ticks)], fontsize=7)
        ax.minorticks_off()
        ax.grid(alpha=0.3, which="both")
    axes[0].set_ylabel("relative max error of σzz − bg")
    axes[0].legend(fontsize=8)
    fig.suptitle("Domain and spacing errors of the response on horizontal planes", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
