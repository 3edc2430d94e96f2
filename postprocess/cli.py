"""``fcm-post FILE... [--depths D...] [--distances D...] [--tolerance T] [--constitutive] [--out DIR]``: analyse solver output files.

For every file with loads: responses on horizontal planes at the depths (width against depth with
Flamant's beside it) and, for a single tilted load, on planes normal to the force at the distances;
the force balance of every row.  Across files: superposition (a joint run, its single-load runs and
optionally a run without loads), the base of layers of increasing depth, and the change between a
domain and one twice as deep and wide.  Monte-Carlo files (fcm-mc) also get error bands, widths
with standard errors, force distributions and their difference from a continuum file of the same
scene (``postprocess.montecarlo``); with ``--constitutive`` every file gets the large-scale
relation fitted in windows (``postprocess.constitutive``).  Writes PNG figures and summary.json into DIR and prints a
short table.  Bad input: one line on stderr, exit status 2.

Without ``--depths`` the planes are those the domain rule trusts (:mod:`.box`).  Every column,
figure and key of summary.json is described in :mod:`.reference` (``docs/fcm-post.md``).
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

from . import box, constitutive, montecarlo, reference
from .comparisons import WidthSeries, domain_size_change, layer_bases, superposition, width_series
from .figures import describe_box, describe_loads, response_figure, superposition_figure
from .force_balance import ForceBalance, force_balance
from .output_file import OutputFile, OutputFileError, read_output
from .planes import Profile, force_plane_response, horizontal_response

PROG = "fcm-post"
SUMMARY = "summary.json"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, not usage + message
        self.exit(2, f"{self.prog}: error: {message}\n")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``fcm-post``; returns the exit status."""
    parser = _Parser(prog=PROG, description=__doc__.split("\n\n")[1].replace("\n", " "),
                     formatter_class=argparse.RawDescriptionHelpFormatter,
                     epilog=reference.epilog())
    parser.add_argument("files", nargs="+", type=Path, metavar="FILE", help="solver output (HDF5)")
    parser.add_argument("--depths", nargs="+", type=float, metavar="Z",
                        help="depths of the horizontal planes, λ (default: six down to the deepest "
                             "row whose box error is below --tolerance)")
    parser.add_argument("--distances", nargs="+", type=float, metavar="D",
                        help="distances of the planes normal to a tilted load, λ (default: six whose "
                             "centres lie at the default depths)")
    parser.add_argument("--tolerance", type=_fraction, default=box.DEFAULT_TOLERANCE, metavar="T",
                        help="the box error (relative, the domain rule's estimate) the default planes "
                             "stay below and named ones are warned about (default: %(default)g)")
    parser.add_argument("--constitutive", action="store_true",
                        help="also fit the large-scale relation σ = K J + L ∇J in windows "
                             "(postprocess.constitutive): table, JSON section, map figure")
    parser.add_argument("--version", action="version", version=f"{PROG} {_version()}")
    parser.add_argument("--out", type=Path, default=Path("fcm-post-out"), metavar="DIR",
                        help="directory for the figures and summary.json (default: %(default)s)")
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        outs = [read_output(path) for path in args.files]
        args.out.mkdir(parents=True, exist_ok=True)
        summary = _analyse(outs, _labels(args.files), args.depths, args.distances, args.out,
                           args.tolerance)
        # Monte-Carlo files (fcm-mc): error bands, force distributions, against the continuum
        summary["monte_carlo"] = montecarlo.analyse(outs, _labels(args.files), args.depths,
                                                    args.out, summary["figures"])
        if args.constitutive:
            summary["constitutive"] = constitutive.post(outs, _labels(args.files), args.out,
                                                        summary["figures"])
        summary["analysis"] = {"program": PROG, "version": _version(), "tolerance": args.tolerance,
                               "constitutive": args.constitutive,
                               "command": " ".join([PROG, *map(str, sys.argv[1:] if argv is None
                                                                else argv)])}
        (args.out / SUMMARY).write_text(json.dumps(plain(summary, strict_json=True), indent=1) + "\n")
    except (OutputFileError, OSError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    figures = summary["figures"]
    print(f"\nwrote {args.out / SUMMARY}" + (f" and {len(figures)} figure{'' if len(figures) == 1 else 's'}: "
                                             f"{', '.join(figures)}" if figures else ""))
    return 0


def _analyse(outs: list[OutputFile], labels: list[str], depths: list[float] | None,
             distances: list[float] | None, out_dir: Path,
             tolerance: float = box.DEFAULT_TOLERANCE) -> dict[str, Any]:
    figures: list[str] = []
    name_of = dict(zip(outs, labels))
    levels = {out: _levels(out, name_of[out], depths, tolerance) for out in outs}
    summary: dict[str, Any] = {
        "files": {label: _file_summary(out, label, levels[out], distances, tolerance, out_dir,
                                       figures)
                  for out, label in zip(outs, labels)},
        "superposition": [_superposition_summary(joint, singles, background, name_of,
                                                 levels[joint].levels, out_dir, figures)
                          for joint, singles, background in _superposition_sets(outs)],
        "layers": [], "domain_size": [], "figures": figures}
    for group in _similar_groups(outs):
        bases: list[OutputFile] = []
        for out in sorted(group, key=lambda o: o.bottom):
            if not bases or not math.isclose(out.bottom, bases[-1].bottom):
                bases.append(out)
        if len(bases) >= 2:
            summary["layers"].append(_layers_summary(bases, name_of, tolerance, out_dir, figures))
        for small, large in _doubled_pairs(group):
            changes = [domain_size_change(small, large, d) for d in levels[small].levels]
            print(f"\ndomain size {name_of[small]} → {name_of[large]} (twice as deep and wide):")
            print(f"    {'z':>7} {'relative L2':>12} {'relative max':>13}")
            for c in changes:
                print(f"    {c.depth:7.3f} {c.relative_l2:12.3e} {c.relative_max:13.3e}")
            summary["domain_size"].append({"small": name_of[small], "large": name_of[large],
                                           "changes": changes})
    return summary


def _superposition_summary(joint: OutputFile, singles: list[OutputFile],
                           background: OutputFile | None, name_of: dict[OutputFile, str],
                           depths: list[float], out_dir: Path,
                           figures: list[str]) -> dict[str, Any]:
    label = name_of[joint]
    checks = superposition(joint, singles, depths, background)
    subtracted = ""
    if background is not None:
        count = len(singles) - 1
        subtracted = f" − {'' if count == 1 else f'{count}·'}{name_of[background]}"
    print(f"\nsuperposition {label} − ({' + '.join(name_of[s] for s in singles)}{subtracted}):")
    print(f"    {'z':>7} {'max|joint − sum| / max|joint|':>30}")
    for check in checks:
        print(f"    {check.depth:7.3f} {check.ratio:30.3e}")
    title = (f"{label}: joint response and the sum of its single-load runs "
             f"({', '.join(name_of[s] for s in singles)})\n"
             f"{describe_loads(joint.loads)}; {describe_box(joint)}")
    figures.append(superposition_figure(checks, out_dir / f"{label}_superposition.png",
                                        title=title).name)
    return {"joint": label, "singles": [name_of[s] for s in singles],
            "background": name_of[background] if background is not None else None,
            "checks": [{"depth": c.depth, "ratio": c.ratio,
                        "max_difference": float(np.abs(c.difference).max())} for c in checks]}


def _layers_summary(bases: list[OutputFile], name_of: dict[OutputFile, str], tolerance: float,
                    out_dir: Path, figures: list[str]) -> dict[str, Any]:
    series = layer_bases(bases)
    names = [name_of[o] for o in bases]
    errors = [box.box_error(o, o.bottom, base=True) for o in bases]
    for o, e in zip(bases, errors):
        if e is not None and not e < tolerance:
            said = (f"estimates its box error at {box.percent_cell(e)} (over {100 * tolerance:g} %)"
                    if math.isfinite(e) else "has no estimate for so narrow a box")
            _say("warning", name_of[o], f"the base at H = {o.bottom:.4g}: the domain rule {said}; "
                 "domain_rule.layer_box gives the width that reaches it (docs/domain-rule.md)")
    print(f"\nbase of layers ({', '.join(names)}):")
    _print_series(series, "H", [force_balance(o) for o in bases], errors)
    widths = ", ".join(f"{float(o.scene['domain']['width']):g}" for o in bases)
    title = (f"σ_zz − σ_zz,bg at the base of layers of depth H ({', '.join(names)})\n"
             f"{describe_loads(bases[0].loads)}; widths {widths} λ, spacing {bases[0].spacing:g} λ")
    figures.append(response_figure(
        series, out_dir / f"layers_{names[0]}.png", title=title,
        level_symbol="H", coord_symbol="x − x₀", response_label="σ_zz − σ_zz,bg at the base",
        centres=[o.load_centre for o in bases]).name)
    return {"files": names, **_series_summary(series, errors=errors)}


def _file_summary(out: OutputFile, label: str, levels: box.Levels, distances: list[float] | None,
                  tolerance: float, out_dir: Path, figures: list[str]) -> dict[str, Any]:
    balance = force_balance(out)
    loads = out.loads
    domain = out.scene["domain"]
    entry: dict[str, Any] = {
        "path": str(out.path), "nx": out.nx, "nz": out.nz, "spacing": out.spacing,
        "depth": out.bottom, "width": domain.get("width"), "lateral": domain["lateral"],
        "domain_rule": box.rule_kind(out),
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
    print(f"\n{label}: {describe_box(out)}; {domain['lateral']} sides; "
          f"{describe_loads(loads)}; solver {state}")
    print(f"  force balance: {balance.describe(domain['lateral'])}")
    if not loads:
        return entry
    series = width_series(_sampled(lambda d: horizontal_response(out, d), levels.levels,
                                   label, "depths"))
    if series.profiles:
        errors = [box.box_error(out, p.level) for p in series.profiles]
        print("  horizontal planes" + (" (several loads: peak and widths are those of the highest "
                                        "peak)" if len(loads) > 1 else "") + ":")
        _print_series(series, "z", [balance] * len(series.profiles), errors)
        entry["depth_planes"] = _series_summary(series, balance, errors)
        title = (f"{label}: σ_zz − σ_zz,bg on horizontal planes\n"
                 f"{describe_loads(loads)}; {describe_box(out)}")
        figures.append(response_figure(
            series, out_dir / f"{label}_depths.png", title=title,
            level_symbol="z", coord_symbol="x − x₀", response_label="σ_zz − σ_zz,bg",
            centres=[out.load_centre] * len(series.profiles)).name)
    if len(loads) == 1 and loads[0].angle != 90:
        load = loads[0]
        sine = load.direction[1]
        chosen = distances or [round(z / sine, 2) for z in levels.levels]
        series = width_series(_sampled(lambda d: force_plane_response(out, d, load), chosen, label,
                                       "distances"))
        if series.profiles:
            errors = [box.box_error(out, p.level * sine) for p in series.profiles]
            print(f"  planes normal to the force (α {load.angle:g}°), s along the plane:")
            _print_series(series, "d", None, errors)
            entry["force_planes"] = {"angle": load.angle, **_series_summary(series, errors=errors)}
            title = (f"{label}: f·σ·f − f·σ_bg·f on planes normal to the force (α = {load.angle:g}°)\n"
                     f"{describe_loads(loads)}; {describe_box(out)}")
            figures.append(response_figure(
                series, out_dir / f"{label}_force_planes.png", title=title,
                level_symbol="d", coord_symbol="s", response_label="f·σ·f − f·σ_bg·f",
                centres=[0.0] * len(series.profiles)).name)
    return entry


def _levels(out: OutputFile, label: str, depths: list[float] | None,
            tolerance: float) -> box.Levels:
    """The planes of ``out``: the named depths within it (notes the others and warns about
    those the domain rule does not trust), or the rule's defaults (:func:`box.default_levels`)."""
    if depths is None:
        chosen = box.default_levels(out, tolerance)
        if chosen.note and out.loads:
            _say("note", label, chosen.note)
        return chosen
    kept = [d for d in depths if 0 <= d <= out.bottom]
    if len(kept) < len(depths):
        _say("note", label, f"depths outside [0, {out.bottom:.4g}] skipped")
    errors, warnings = box.checked_levels(out, kept, tolerance)
    for warning in warnings if out.loads else []:
        _say("warning", label, warning)
    return box.Levels(kept, errors)


def _say(kind: str, label: str, text: str) -> None:
    print(f"{PROG}: {kind}: {label}: {text}", file=sys.stderr)


def _sampled(make: Callable[[float], Profile], levels: Sequence[float], label: str,
             what: str) -> list[Profile]:
    profiles, skipped = [], []
    for level in levels:
        try:
            profiles.append(make(level))
        except ValueError:
            skipped.append(level)
    if skipped:
        _say("note", label, f"{what} {', '.join(f'{s:g}' for s in skipped)} outside the lattice, "
             "skipped")
    return profiles


#: The printed tables' headers: the names of reference.COLUMNS (the first is the level's symbol).
HEADERS = ("peak", "position", "w½", "left", "right", "skew", "∫resp", "w½ Flam", "box err")
ROW_HEADERS = ("row Σσzz·h", "row Σσxz·h")


def _print_series(series: WidthSeries, symbol: str, balances: list[ForceBalance] | None,
                  errors: Sequence[float | None]) -> None:
    widths = (9, 9, 7, 7, 7, 7, 8, 8, 8)
    head = f"    {symbol:>7} " + " ".join(f"{h:>{w}}" for h, w in zip(HEADERS, widths))
    print(head + ("  " + " ".join(f"{h:>10}" for h in ROW_HEADERS) if balances else ""))
    for n, (profile, s, e) in enumerate(zip(series.profiles, series.stats, series.elastic_stats)):
        line = (f"    {profile.level:7.3f} {s.peak:9.4g} {s.position:9.4f} {s.fwhm:7.3f} {s.left:7.3f} "
                f"{s.right:7.3f} {s.skewness:7.3f} {s.force:8.4f} {e.fwhm:8.3f} "
                f"{box.percent_cell(errors[n]):>8}")
        if balances:
            row = balances[n].nearest_row(profile.level)
            line += f"  {balances[n].normal[row]:10.4f} {balances[n].shear[row]:10.4f}"
        print(line)
    print(f"    width fit: {_fit(series.fit, symbol)};  Flamant: {_fit(series.elastic_fit, symbol)}")


def _fit(fit, symbol: str) -> str:
    """A fitted line in words: none from fewer than two points, no R² from fewer than three."""
    if not fit.points >= 2 or not math.isfinite(fit.slope):
        return f"no line ({fit.points} plane{'' if fit.points == 1 else 's'} with a width)"
    sign = "−" if fit.intercept < 0 else "+"
    line = f"w½ = {fit.slope:.4f} {symbol} {sign} {abs(fit.intercept):.4f}"
    if fit.points < 3:
        return line + " (through two planes: no R²)"
    return line + f" (R² {fit.r2:.4f}, {fit.points} planes)"


def _series_summary(series: WidthSeries, balance: ForceBalance | None = None,
                    errors: Sequence[float | None] | None = None) -> dict[str, Any]:
    summary = {"levels": series.levels, "box_error": list(errors or [None] * len(series.levels)),
               "stats": series.stats, "fit": series.fit,
               "elastic_stats": series.elastic_stats, "elastic_fit": series.elastic_fit}
    if balance is not None:
        rows = [balance.nearest_row(level) for level in series.levels]
        summary["row_force"] = {"row_depth": balance.depth[rows], "normal": balance.normal[rows],
                                "shear": balance.shear[rows]}
    return summary


def _fraction(text: str) -> float:
    value = float(text)
    if not 0 < value < 1:
        raise argparse.ArgumentTypeError(f"must be a number in (0, 1), not {text}")
    return value


def _version() -> str:
    from fcm_petsc.version import __version__
    return __version__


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
