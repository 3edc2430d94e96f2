"""Figures (matplotlib, Agg, PNG): responses against position with insets, and superposition.

Lengths are in units of the mean free path λ; stresses in units with a·D·f* = 1.  Every title
names the loads, the box and the spacing (:func:`describe_loads`, :func:`describe_box`), and a
footnote states the units and how the insets are normalised.
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .comparisons import SuperpositionCheck, WidthSeries
from .output_file import Load, OutputFile

DPI = 90
FIGSIZE = (8.0, 5.6)  # inches: 720 × 504 pixels, < 150 kB per PNG
UNITS = "stress in units a·D·f* = 1, lengths in mean free paths λ"


def describe_box(out: OutputFile) -> str:
    """``60 × 30 λ (width × depth) at spacing 0.25: 241 × 140 nodes (nx × nz)``."""
    domain = out.scene["domain"]
    return (f"{float(domain['width']):g} × {float(domain['depth']):g} λ (width × depth) at spacing "
            f"{out.spacing:g}: {out.nx} × {out.nz} nodes (nx × nz)")


def describe_loads(loads: Sequence[Load]) -> str:
    """``load F = 1 at x = 30, α = 90°, width 1 λ``, or the loads listed."""
    if not loads:
        return "no loads"
    if len(loads) == 1:
        ld = loads[0]
        return f"load F = {ld.force:g} at x = {ld.x:g}, α = {ld.angle:g}°, width {ld.width:g} λ"
    return f"{len(loads)} loads: " + ", ".join(
        f"F = {ld.force:g} at x = {ld.x:g} (α {ld.angle:g}°, width {ld.width:g})" for ld in loads)


def response_figure(series: WidthSeries, path: Path, *, title: str, level_symbol: str,
                    coord_symbol: str, response_label: str, centres: Sequence[float]) -> Path:
    """Responses at each level against the position relative to ``centres`` (one per profile), with
    insets: the curves scaled by their peak height against position / level, and the width at half
    maximum against the level with the fitted line, and Flamant's widths and line."""
    fig = Figure(figsize=FIGSIZE, dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    peaks = [s.peak for s in series.stats if np.isfinite(s.peak)]
    widths = [s.fwhm for s in series.stats if np.isfinite(s.fwhm)]
    positions = [p.coord - c for p, c in zip(series.profiles, centres)]
    for n, (profile, position) in enumerate(zip(series.profiles, positions)):
        ax.plot(position, profile.response, color=f"C{n % 10}", lw=1.5,
                label=f"{level_symbol} = {profile.level:.3g} λ")
    if widths:
        span = 2.0 * max(widths)
        ax.set_xlim(max(min(p[0] for p in positions), -span), min(max(p[-1] for p in positions), span))
    if peaks:
        lowest = min(float(np.nanmin(p.response)) for p in series.profiles)
        ax.set_ylim(min(0.0, 1.1 * lowest), 1.9 * max(peaks))  # room for the insets above the curves
    ax.set_xlabel(f"{coord_symbol}  [λ]")
    ax.set_ylabel(response_label)
    ax.set_title(title, fontsize=9)
    fig.text(0.99, 0.005, f"{UNITS}; left inset: each curve / its peak against "
             f"{'(' + coord_symbol + ')' if ' ' in coord_symbol else coord_symbol} / {level_symbol}",
             ha="right", va="bottom", fontsize=6, color="0.35")
    ax.legend(loc="center right", fontsize=8, framealpha=0.9, bbox_to_anchor=(1.0, 0.32))
    ax.grid(alpha=0.3)

    scaled = ax.inset_axes([0.07, 0.56, 0.3, 0.38])
    for n, (profile, position, stats) in enumerate(zip(series.profiles, positions, series.stats)):
        if np.isfinite(stats.peak):
            scaled.plot(position / profile.level, profile.response / stats.peak, color=f"C{n % 10}",
                        lw=1)
    deepest = series.profiles[-1]
    scaled.plot(positions[-1] / deepest.level, deepest.elastic / np.nanmax(deepest.elastic), "k--",
                lw=1, label=f"Flamant, {level_symbol} = {deepest.level:.3g}")
    scaled.set_xlim(-2.5, 2.5)
    scaled.set_xlabel(f"{coord_symbol} / {level_symbol}" if " " not in coord_symbol
                      else f"({coord_symbol}) / {level_symbol}", fontsize=7)
    scaled.set_ylabel("response / peak", fontsize=7)
    scaled.legend(fontsize=6, loc="upper right")
    _small(scaled)

    width_ax = ax.inset_axes([0.66, 0.56, 0.3, 0.38])
    levels = series.levels
    line = np.array([0.0, levels.max()])
    for stats, fit, marker, dash, colour, name in (
            (series.stats, series.fit, "o", "-", "C0", "model"),
            (series.elastic_stats, series.elastic_fit, "s", "--", "0.4", "Flamant")):
        width_ax.plot(levels, [s.fwhm for s in stats], marker, color=colour, ms=3)
        width_ax.plot(line, fit.slope * line + fit.intercept, dash, color=colour, lw=1,
                      label=f"{name}: {fit.slope:.3g} {level_symbol} {fit.intercept:+.2g}")
    width_ax.set_xlabel(f"{level_symbol}  [λ]", fontsize=7)
    width_ax.set_ylabel("width at half max  [λ]", fontsize=7)
    width_ax.legend(fontsize=6, loc="upper left")
    _small(width_ax)
    _save(fig, path)
    return path


def superposition_figure(checks: Sequence[SuperpositionCheck], path: Path, *, title: str) -> Path:
    """Joint response (solid) and summed single-load responses (dashed) at each depth, and their
    difference below."""
    fig = Figure(figsize=FIGSIZE, dpi=DPI)
    FigureCanvasAgg(fig)
    top, bottom = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    for n, check in enumerate(checks):
        colour = f"C{n % 10}"
        top.plot(check.coord, check.joint, "-", color=colour, lw=1.5, label=f"z = {check.depth:.3g} λ")
        top.plot(check.coord, check.summed, "--", color=colour, lw=1.5)
        bottom.plot(check.coord, check.difference, "-", color=colour, lw=0.8)
    top.plot([], [], "k-", label="joint run")
    top.plot([], [], "k--", label="sum of single-load runs")
    top.set_ylabel("σ_zz − σ_zz,bg")
    top.set_title(title, fontsize=9)
    fig.text(0.99, 0.005, UNITS, ha="right", va="bottom", fontsize=6, color="0.35")
    top.legend(fontsize=7, ncol=2)
    top.grid(alpha=0.3)
    bottom.set_xlabel("x  [λ]")
    bottom.set_ylabel("joint − sum", fontsize=8)
    bottom.set_title(f"max |joint − sum| / max |joint| ≤ {max(c.ratio for c in checks):.2g}",
                     fontsize=8)
    bottom.grid(alpha=0.3)
    _save(fig, path)
    return path


def _save(fig: Figure, path: Path) -> None:
    fig.tight_layout(rect=(0, 0.02, 1, 1))
    fig.savefig(path, dpi=DPI, pil_kwargs={"optimize": True})


def _small(ax) -> None:
    ax.tick_params(labelsize=6)
    ax.grid(alpha=0.3)
