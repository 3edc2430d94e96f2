"""The ladder of halved spacings of the accuracy and work-precision studies: one point per
(scene, scheme, solver, spacing), its response at the common points, errors and orders.

Points are cached in ``Bench.cache``, so work-precision reuses accuracy's runs and only adds
repeats.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...chains.geometry import ROW_FACTOR
from ...physics import model
from ...verification import exact
from .. import analysis
from ..cases import scene_dict, unknowns
from ..measure import Run, allmax, describe_run, gather_field, response_field
from .context import Bench, predicted_skip, skipped_row, timing_summary


@dataclass
class Point:
    """One (scene, scheme, solver, spacing) of the ladder: its runs and what the first gave."""
    kind: str
    scheme: str
    solver: str
    spacing: float
    runs: list[dict]
    samples: list[np.ndarray] | None = None      # response at the common points (rank 0)
    err_nodal: float = math.nan                  # periodic only, relative max over all nodes

    @property
    def ok(self) -> bool:
        return any(r.get("status") == "ok" for r in self.runs)


def _points(b: Bench, kind: str) -> list[tuple[float, np.ndarray]]:
    return analysis.common_points(b.plan.width, b.plan.h0, b.plan.response_rows,
                                  kind == "periodic")


def _central(b: Bench) -> list[np.ndarray]:
    """The normal scene's compared points: the central half of the width (see accuracy.md)."""
    return analysis.central_masks(_points(b, "normal"), b.plan.width, 0.5)


def _exact_response(b: Bench) -> list[np.ndarray]:
    """σ_zz of the exact periodic solution at the common points (every rank)."""
    key = ("exact",)
    if key not in b.cache:
        loads = [scene_dict("periodic", b.plan, b.plan.h0)["loads"][0]]
        ld = [(l["x"], l["force"], l["angle"], l["width"]) for l in loads]
        out = []
        nzz = model.DIRECTIONS[:, 1] ** 2
        for z, x in _points(b, "periodic"):
            p = exact.periodic_response(x, np.full_like(x, z), width=b.plan.width,
                                        depth=b.plan.depth, background=np.ones(6),
                                        merge_weight=1.0, merging=True, surface="traction",
                                        loads=ld)
            out.append(p @ nzz)
        b.cache[key] = out
    return b.cache[key]


def _nodal_error(run: Run) -> float:
    """Relative max error of all six densities at every node against the exact solution."""
    lat, sol = run.lattice, run.solution
    problem = sol.equations.problem
    x, z = lat.owned_coordinates()
    depth = (lat.nz - 1) * lat.h * ROW_FACTOR            # the lattice's actual depth
    p_exact = exact.periodic_response(
        x, z, width=lat.nx * lat.h, depth=depth, background=np.asarray(problem.background),
        merge_weight=problem.merge_weight, merging=problem.merging, surface=problem.surface,
        loads=problem.loads)
    U = lat.owned_array(sol.U)
    err = float(np.max(np.abs(U - p_exact))) if U.size else 0.0
    ref = float(np.max(np.abs(p_exact))) if U.size else 0.0
    comm = lat.da.getComm()
    return allmax(comm, err) / max(allmax(comm, ref), 1e-300)


def ladder_point(b: Bench, kind: str, scheme: str, solver: str, h: float, repeats: int,
                 previous: list[dict], study: str) -> Point:
    """Run (or top up the repeats of) one ladder point."""
    key = (kind, scheme, solver, h)
    labels = {"study": study, "scene": kind}
    scene = scene_dict(kind, b.plan, h, scheme)
    pt = b.cache.get(key)
    if pt is None:
        n = unknowns(kind, b.plan, h)
        why = predicted_skip(b, previous, n)
        if why:
            b.echo(f"  {kind:8s} {scheme:12s} {solver:12s} h={h:<8g} {why}")
            pt = Point(kind, scheme, solver, h, [skipped_row({**labels, "scheme": scheme,
                                                               "solver": solver, "spacing": h},
                                                              n, why, b.comm.getSize())])
            b.cache[key] = pt
            return pt
        run = b.run(scene, solver, keep=True, labels=labels)
        pt = Point(kind, scheme, solver, h, [dict(run.row, repeat=0)])
        if run.ok:
            field_full = gather_field(run.lattice, response_field(run.solution))
            if b.rank0:
                pt.samples = analysis.sample(field_full, h, _points(b, kind), kind == "periodic")
            if kind == "periodic":
                pt.err_nodal = _nodal_error(run)
        run.release()
        b.cache[key] = pt
        b.echo(f"  {kind:8s} {scheme:12s} {solver:12s} h={h:<8g} {describe_run(run.row)}")
    first_ok = pt.runs[0].get("status") == "ok"
    while (first_ok and len(pt.runs) < repeats
           and analysis.summary([r["wall_s"] for r in pt.runs])[0] < b.repeat_below):
        r = b.run(scene, solver, labels=labels)
        pt.runs.append(dict(r.row, repeat=len(pt.runs)))
        b.echo(f"  {kind:8s} {scheme:12s} {solver:12s} h={h:<8g} repeat {len(pt.runs) - 1}: "
               f"{describe_run(r.row)}")
        if not r.ok:
            break
    return pt


def run_ladder(b: Bench, curves: list[tuple[str, str]], repeats: int, study: str) -> dict:
    """Every point of every curve, both scenes; returns ``{key: Point}``."""
    points = {}
    for kind in ("periodic", "normal"):
        for scheme, solver in curves:
            spacings = list(b.plan.ladder)
            if scheme == "second-order" and solver == "mg":
                spacings += list(b.plan.finest)
            previous: list[dict] = []
            for h in spacings:
                pt = ladder_point(b, kind, scheme, solver, h, repeats, previous, study)
                points[(kind, scheme, solver, h)] = pt
                previous += pt.runs[:1]
    return points


def ladder_rows(b: Bench, points: dict) -> list[dict]:
    """One row per point with its errors and orders (rank 0 computes, then broadcasts)."""
    rows = None
    if b.rank0:
        rows = _ladder_rows(b, points)
    return b.comm.tompi4py().bcast(rows, root=0)


def reference_levels(b: Bench, points: dict) -> tuple[float, float] | None:
    """The two finest converged second-order multigrid spacings of the normal scene."""
    hs = sorted((h for (k, s, v, h), p in points.items()
                 if k == "normal" and s == "second-order" and v == "mg" and p.ok
                 and p.samples is not None), reverse=True)
    return (hs[-2], hs[-1]) if len(hs) >= 2 else None


def _ladder_rows(b: Bench, points: dict) -> list[dict]:
    exact_resp = _exact_response(b)
    ref_levels = reference_levels(b, points)
    reference = None
    if ref_levels:
        coarse, fine = (points[("normal", "second-order", "mg", h)].samples for h in ref_levels)
        reference = analysis.richardson(coarse, fine, order=2.0)
        b.cache["reference"] = (ref_levels, reference)
    rows = []
    curves = sorted({(k, s, v) for (k, s, v, _) in points})
    for kind, scheme, solver in curves:
        pts = sorted((p for (k, s, v, _), p in points.items() if (k, s, v) == (kind, scheme, solver)),
                     key=lambda p: -p.spacing)
        ref = exact_resp if kind == "periodic" else reference
        masks = None if kind == "periodic" else _central(b)
        curve_rows = []
        for p in pts:
            first = p.runs[0]
            row = {"scene": kind, "scheme": scheme, "solver": solver, "spacing": p.spacing,
                   "unknowns": first.get("unknowns"), "status": first.get("status"),
                   "reason": first.get("reason", ""), "newton_its": first.get("newton_its"),
                   "lin_per_step_mean": first.get("lin_per_step_mean"),
                   **timing_summary(p.runs)}
            if p.samples is not None and ref is not None:
                e = analysis.relative_error(p.samples, ref, masks)
                row["err_resp"] = e["max"]
                for m, v in zip(b.plan.response_rows, e["per_depth"]):
                    row[f"err_z{m}"] = v
                if kind == "normal":
                    row["err_resp_full"] = analysis.relative_error(p.samples, ref)["max"]
            if kind == "periodic":
                row["err_nodal"] = p.err_nodal
            row["is_reference"] = bool(kind == "normal" and ref_levels
                                       and scheme == "second-order" and solver == "mg"
                                       and p.spacing == ref_levels[1])
            curve_rows.append(row)
        hs = [r["spacing"] for r in curve_rows]
        for key in ("err_nodal", "err_resp"):
            orders = analysis.observed_orders(hs, [r.get(key, math.nan) for r in curve_rows])
            for r, o in zip(curve_rows[1:], orders):
                r[f"order_{key[4:]}"] = o
        samples = [p.samples for p in pts]
        if all(s is not None for s in samples) and len(samples) >= 3:
            for r, o in zip(curve_rows[2:], analysis.three_level_orders(hs, samples, masks)):
                r["order_3level"] = o
            if kind == "normal":
                for r, o in zip(curve_rows[2:], analysis.three_level_orders(hs, samples)):
                    r["order_3level_full"] = o
        for r in curve_rows:
            if r["is_reference"]:
                # |r_h - ref| = |r_h - r_2h| / 3 and |r_2h - ref| = 4 |r_h - r_2h| / 3 by
                # construction: that "order" is 2 whatever the scheme does
                r["order_resp"] = math.nan
        rows += curve_rows
    return rows


def save_samples(b: Bench, points: dict, name: str) -> None:
    """The responses at the common points, the exact and the reference ones, into ``name``."""
    if not b.rank0:
        return
    arrays = {}
    for (kind, scheme, solver, h), p in points.items():
        if p.samples is not None:
            for (z, x), v in zip(_points(b, kind), p.samples):
                arrays[f"{kind}/{scheme}/{solver}/h={h:g}/z={z:.6f}"] = v
    for (z, x), v in zip(_points(b, "periodic"), _exact_response(b)):
        arrays[f"periodic/exact/z={z:.6f}"] = v
        arrays[f"periodic/x/z={z:.6f}"] = x
    if "reference" in b.cache:
        levels, ref = b.cache["reference"]
        for (z, x), v in zip(_points(b, "normal"), ref):
            arrays[f"normal/richardson/z={z:.6f}"] = v
            arrays[f"normal/x/z={z:.6f}"] = x
    np.savez_compressed(b.path(name), **arrays)
