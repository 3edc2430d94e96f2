"""``fcm-post FILE... [--depths D...] [--distances D...] [--out DIR]``: analyse solver output files.

For every file with loads: responses on horizontal planes at the depths (width against depth with
Flamant's beside it) and, for a single tilted load, on planes normal to the force at the distances;
the force balance of every row.  Across files: superposition (a joint run, its single-load runs and
optionally a run without loads), the base of layers of increasing depth, and the change between a
domain and one twice as deep and wide.  Writes PNG figures and summary.json into DIR and prints a
short table.  Bad input: one line on stderr, exit status 2.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fcm_petsc.files.layout import plain

from .comparisons import WidthSeries, domain_size_change, layer_bases, superposition, width_series
from .figures import response_figure, superposition_figure
from .force_balance import ForceBalance, force_balance
from .output_file import OutputFile, OutputFileError, read_output
from .planes import Profile, force_plane_response, horizontal_response

PROG = "fcm-post"
#: Default levels, as fractions of the domain's depth (clear of the surface and of the bottom).
DEFAULT_FRACTIONS = np.linspace(0.1, 0.75, 6)
SUMMARY = "summary.json"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, not usage + message
        self.exit(2, f"{self.prog}: error: {message}\n")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``fcm-post``; returns the exit status."""
    parser = _Parser(prog=PROG, description=__doc__.split("\n\n")[1].replace("\n", " "))
    parser.add_argument("files", nargs="+", type=Path, metavar="FILE", help="solver output (HDF5)")
    parser.add_argument("--depths", nargs="+", type=float, metavar="D",
                        help="depths of the horizontal planes, λ (default: 6 from 0.1 to 0.75 of "
                             "each file's depth)")
    parser.add_argument("--distances", nargs="+", type=float, metavar="D",
                        help="distances of the planes normal to a tilted load, λ (default: 6 whose "
                             "centres lie at 0.1 to 0.75 of the depth)")
    parser.add_argument("--out", type=Path, default=Path("fcm-post-out"), metavar="DIR",
                        help="directory for the figures and summary.json (default: %(default)s)")
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        outs = [read_output(path) for path in args.files]
        args.out.mkdir(parents=True, exist_ok=True)
        summary = _analyse(outs, _labels(args.files), args.depths, args.distances, args.out)
        # Monte-Carlo files (fcm-mc): error bands, force distributions, against the continuum
        from .montecarlo import analyse as monte_carlo
        summary["monte_carlo"] = monte_carlo(outs, _labels(args.files), args.depths, args.out,
                                             summary["figures"])
        (args.out / SUMMARY).write_text(json.dumps(plain(summary, strict_json=True), indent=1) + "\n")
    except (OutputFileError, OSError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    print(f"figures and {SUMMARY} in {args.out}")
    return 0


def _analyse(outs: list[OutputFile], labels: list[str], depths: list[float] | None,
             distances: list[float] | None, out_dir: Path) -> dict[str, Any]:
    figures: list[str] = []
    name_of = dict(zip(outs, labels))
    summary: dict[str, Any] = {
        "files": {label: _file_summary(out, label, depths, distances, out_dir, figures)
                  for out, label in zip(outs, labels)},
        "superposition": [_superposition_summary(joint, singles, background, name_of, depths,
                                                 out_dir, figures)
                          for joint, singles, background in _superposition_sets(outs)],
        "layers": [], "domain_size": [], "figures": figures}
    for group in _similar_groups(outs):
        bases: list[OutputFile] = []
        for out in sorted(group, key=lambda o: o.bottom):
            if not bases or not math.isclose(out.bottom, bases[-1].bottom):
                bases.append(out)
        if len(bases) >= 2:
            summary["layers"].append(_layers_summary(bases, name_of, out_dir, figures))
        for small, large in _doubled_pairs(group):
            changes = [domain_size_change(small, large, d) for d in _levels(small, depths)]
            print(f"\ndomain size {name_of[small]} → {name_of[large]} (twice as deep and wide):")
            for c in changes:
                print(f"  z {c.depth:7.3f}   relative L2 {c.relative_l2:.3e}   relative max "
                      f"{c.relative_max:.3e}")
            summary["domain_size"].append({"small": name_of[small], "large": name_of[large],
                                           "changes": changes})
    return summary


def _superposition_summary(joint: OutputFile, singles: list[OutputFile],
                           background: OutputFile | None, name_of: dict[OutputFile, str],
                           depths: list[float] | None, out_dir: Path,
                           figures: list[str]) -> dict[str, Any]:
    label = name_of[joint]
    checks = superposition(joint, singles, _levels(joint, depths), background)
    subtracted = ""
    if background is not None:
        count = len(singles) - 1
        subtracted = f" − {'' if count == 1 else f'{count}·'}{name_of[background]}"
    print(f"\nsuperposition {label} − ({' + '.join(name_of[s] for s in singles)}{subtracted}):")
    for check in checks:
        print(f"  z {check.depth:7.3f}   max|joint − sum| / max|joint| = {check.ratio:.3e}")
    figures.append(superposition_figure(checks, out_dir / f"{label}_superposition.png",
                                        title=f"{label}: joint and summed responses").name)
    return {"joint": label, "singles": [name_of[s] for s in singles],
            "background": name_of[background] if background is not None else None,
            "checks": [{"depth": c.depth, "ratio": c.ratio,
                        "max_difference": float(np.abs(c.difference).max())} for c in checks]}


def _layers_summary(bases: list[OutputFile], name_of: dict[OutputFile, str], out_dir: Path,
                    figures: list[str]) -> dict[str, Any]:
    series = layer_bases(bases)
    names = [name_of[o] for o in bases]
    print(f"\nbase of layers ({', '.join(names)}):")
    _print_series(series, "H", [force_balance(o) for o in bases])
    figures.append(response_figure(
        series, out_dir / f"layers_{names[0]}.png", title=f"base of layers: {', '.join(names)}",
        level_symbol="H", coord_symbol="x − x₀", response_label="σ_zz − σ_zz,bg at the base",
        centres=[o.load_centre for o in bases]).name)
    return {"files": names, **_series_summary(series)}


def _file_summary(out: OutputFile, label: str, depths: list[float] | None,
                  distances: list[float] | None, out_dir: Path, figures: list[str]) -> dict[str, Any]:
    balance = force_balance(out)
    loads = out.loads
    domain = out.scene["domain"]
    entry: dict[str, Any] = {
        "path": str(out.path), "nx": out.nx, "nz": out.nz, "spacing": out.spacing,
        "depth": out.bottom, "width": domain.get("width"), "lateral": domain["lateral"],
        "loads": loads, "solver": out.solver, "provenance": out.provenance,
        "force_balance": {
            "depth": balance.depth, "normal": balance.normal, "shear": balance.shear,
            "applied_normal": balance.applied_normal, "applied_shear": balance.applied_shear,
            "normal_deviation": balance.normal_deviation, "shear_deviation": balance.shear_deviation,
            "max_normal_deviation": float(np.max(np.abs(balance.normal_deviation))),
            "max_shear_deviation": float(np.max(np.abs(balance.shear_deviation)))},
        "depth_planes": None, "force_planes": None}
    state = ("converged" if out.solver["converged"] else "NOT CONVERGED") + (
        ", physical" if out.solver["physical"] else ", NEGATIVE DENSITIES")
    described = "; ".join(f"F {ld.force:g} at x {ld.x:g}, α {ld.angle:g}°" for ld in loads) or "none"
    print(f"\n{label}: {out.nx} × {out.nz} nodes, h {out.spacing:g}, depth {out.bottom:.4g}, "
          f"{domain['lateral']} sides; loads: {described}; solver {state}")
    print(f"  force balance over all rows: max |Σσ_zz h − ΣF sin α| "
          f"{entry['force_balance']['max_normal_deviation']:.3e}, max |Σσ_xz h − ΣF cos α| "
          f"{entry['force_balance']['max_shear_deviation']:.3e}  (applied {balance.applied_normal:.4g}, "
          f"{balance.applied_shear:.4g})")
    if not loads:
        return entry
    series = width_series(_sampled(lambda d: horizontal_response(out, d), _levels(out, depths),
                                   label, "depths"))
    if series.profiles:
        print("  horizontal planes" + (" (several loads: peak and widths are those of the highest "
                                        "peak)" if len(loads) > 1 else "") + ":")
        _print_series(series, "z", [balance] * len(series.profiles))
        entry["depth_planes"] = _series_summary(series, balance)
        figures.append(response_figure(
            series, out_dir / f"{label}_depths.png", title=f"{label}: response on horizontal planes",
            level_symbol="z", coord_symbol="x − x₀", response_label="σ_zz − σ_zz,bg",
            centres=[out.load_centre] * len(series.profiles)).name)
    if len(loads) == 1 and loads[0].angle != 90:
        load = loads[0]
        levels = distances or list(np.round(DEFAULT_FRACTIONS * out.bottom / load.direction[1], 2))
        series = width_series(_sampled(lambda d: force_plane_response(out, d, load), levels, label,
                                       "distances"))
        if series.profiles:
            print(f"  planes normal to the force (α {load.angle:g}°), s along the plane:")
            _print_series(series, "d", None)
            entry["force_planes"] = {"angle": load.angle, **_series_summary(series)}
            figures.append(response_figure(
                series, out_dir / f"{label}_force_planes.png",
                title=f"{label}: normal stress on planes normal to the force (α = {load.angle:g}°)",
                level_symbol="d", coord_symbol="s", response_label="f·σ·f − f·σ_bg·f",
                centres=[0.0] * len(series.profiles)).name)
    return entry


def _levels(out: OutputFile, depths: list[float] | None) -> list[float]:
    """The requested depths within ``out`` (notes the others), or the defaults."""
    if depths is None:
        return list(np.round(DEFAULT_FRACTIONS * out.bottom, 2))
    kept = [d for d in depths if 0 <= d <= out.bottom]
    if len(kept) < len(depths):
        print(f"{PROG}: note: {out.path}: depths outside [0, {out.bottom:.4g}] skipped", file=sys.stderr)
    return kept


def _sampled(make: Callable[[float], Profile], levels: Sequence[float], label: str,
             what: str) -> list[Profile]:
    profiles, skipped = [], []
    for level in levels:
        try:
            profiles.append(make(level))
        except ValueError:
            skipped.append(level)
    if skipped:
        print(f"{PROG}: note: {label}: {what} {', '.join(f'{s:g}' for s in skipped)} outside the "
              f"lattice, skipped", file=sys.stderr)
    return profiles


def _print_series(series: WidthSeries, symbol: str, balances: list[ForceBalance] | None) -> None:
    head = (f"    {symbol:>7} {'peak':>9} {'position':>9} {'w½':>7} {'left':>7} {'right':>7} "
            f"{'skew':>7} {'∫resp':>8} {'w½ Flam':>8}")
    print(head + ("  row Σσzz·h row Σσxz·h" if balances else ""))
    for n, (profile, s, e) in enumerate(zip(series.profiles, series.stats, series.elastic_stats)):
        line = (f"    {profile.level:7.3f} {s.peak:9.4g} {s.position:9.4f} {s.fwhm:7.3f} {s.left:7.3f} "
                f"{s.right:7.3f} {s.skewness:7.3f} {s.force:8.4f} {e.fwhm:8.3f}")
        if balances:
            row = balances[n].nearest_row(profile.level)
            line += f"  {balances[n].normal[row]:10.4f} {balances[n].shear[row]:10.4f}"
        print(line)
    f, e = series.fit, series.elastic_fit
    print(f"    width fit: {f.slope:.4f} {symbol} + {f.intercept:.4f} (R² {f.r2:.4f});  Flamant: "
          f"{e.slope:.4f} {symbol} + {e.intercept:.4f} (R² {e.r2:.4f})")


def _series_summary(series: WidthSeries, balance: ForceBalance | None = None) -> dict[str, Any]:
    summary = {"levels": series.levels, "stats": series.stats, "fit": series.fit,
               "elastic_stats": series.elastic_stats, "elastic_fit": series.elastic_fit}
    if balance is not None:
        rows = [balance.nearest_row(level) for level in series.levels]
        summary["row_force"] = {"row_depth": balance.depth[rows], "normal": balance.normal[rows],
                                "shear": balance.shear[rows]}
    return summary


def _physics(out: OutputFile) -> str:
    """What must agree for two runs to be compared: model, numerics, surface, sides, spacing."""
    domain = out.scene["domain"]
    return json.dumps({"model": out.scene.get("model"), "numerics": out.scene.get("numerics"),
                       "surface": domain.get("surface"), "lateral": domain["lateral"],
                       "spacing": out.spacing, "background": out.background.tolist()}, sort_keys=True)


def _same_lattice(a: OutputFile, b: OutputFile) -> bool:
    return _physics(a) == _physics(b) and (a.nz, a.nx) == (b.nz, b.nx)


def _superposition_sets(outs: list[OutputFile]):
    """(joint, singles, background or None) for each run with several loads whose single-load runs
    on the same lattice are all present."""
    for joint in outs:
        if len(joint.loads) < 2:
            continue
        pool = [o for o in outs if o is not joint and _same_lattice(o, joint)]
        singles = []
        for load in joint.loads:
            match = next((o for o in pool if o.loads == [load] and o not in singles), None)
            if match is None:
                break
            singles.append(match)
        else:
            yield joint, singles, next((o for o in pool if not o.loads), None)


def _similar_groups(outs: list[OutputFile]) -> list[list[OutputFile]]:
    """Runs with loads grouped by physics and by the loads relative to their centre."""
    groups: dict[str, list[OutputFile]] = {}
    for out in outs:
        if out.loads:
            centre = out.load_centre
            loads = [(round(ld.x - centre, 9), ld.force, ld.angle, ld.width) for ld in out.loads]
            groups.setdefault(_physics(out) + json.dumps(loads), []).append(out)
    return list(groups.values())


def _doubled_pairs(group: list[OutputFile]) -> list[tuple[OutputFile, OutputFile]]:
    def size(o: OutputFile) -> tuple[float, float]:
        return float(o.scene["domain"]["width"]), float(o.scene["domain"]["depth"])
    return [(a, b) for a in group for b in group
            if all(math.isclose(2 * sa, sb, rel_tol=1e-6) for sa, sb in zip(size(a), size(b)))]


def _labels(paths: Sequence[Path]) -> list[str]:
    """File stems, made unique with a numeric suffix."""
    labels: list[str] = []
    for path in paths:
        label, n = path.stem, 1
        while label in labels:
            n += 1
            label = f"{path.stem}_{n}"
        labels.append(label)
    return labels
