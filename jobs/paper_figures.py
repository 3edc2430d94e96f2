"""Figures of ``jobs/paper`` (matplotlib, Agg, small PNGs): the paper's Figs. 1-3 and the
inflow-versus-traction comparison.  Lengths in units of the mean free path λ; stresses in units
with a·D·f* = 1; responses are normal stress minus the background's.
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from postprocess import FLAMANT_WIDTH_FACTOR, Profile, ProfileStats, SuperpositionCheck

DPI = 90
COLOURS = ["#1b5e9e", "#d9541e", "#2a9d3f", "#8e44ad", "#b8860b", "#c2185b"]


def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, dpi=DPI, pil_kwargs={"optimize": True})
    return path


def _small(ax, size: int = 7) -> None:
    ax.tick_params(labelsize=size)
    ax.grid(alpha=0.3)


def _width_inset(ax, levels, widths, fit, symbol: str, rect) -> None:
    """Width at half maximum against the level, the fitted line and Flamant's 1.287·level."""
    inset = ax.inset_axes(rect)
    levels = np.asarray(levels)
    line = np.array([0.0, levels.max() * 1.05])
    inset.plot(levels, widths, "o", color="k", ms=3.5, label="FCM")
    inset.plot(line, fit.slope * line + fit.intercept, "-", color="k", lw=1,
               label=f"fit {fit.slope:.3f} {symbol} {fit.intercept:+.2f}")
    inset.plot(line, FLAMANT_WIDTH_FACTOR * line, "--", color="0.45", lw=1.2,
               label=f"Flamant {FLAMANT_WIDTH_FACTOR:.3f} {symbol}")
    inset.set_xlim(0, line[-1])
    inset.set_ylim(0, FLAMANT_WIDTH_FACTOR * line[-1] * 1.05)
    inset.set_xlabel(f"{symbol}  [λ]", fontsize=7, labelpad=1)
    inset.set_ylabel("width at half max  [λ]", fontsize=7)
    inset.legend(fontsize=6.5, loc="upper left", frameon=False, handlelength=1.6)
    _small(inset)


def _collapse_inset(ax, profiles, stats, centres, symbol: str, coord: str, rect,
                    elastic: np.ndarray | None, elastic_coord: np.ndarray | None) -> None:
    """Curves divided by their peak height against position / level (linear scaling)."""
    inset = ax.inset_axes(rect)
    for n, (p, s, c) in enumerate(zip(profiles, stats, centres)):
        inset.plot((p.coord - c) / p.level, p.response / s.peak, color=COLOURS[n % 6], lw=1.1)
    if elastic is not None:
        inset.plot(elastic_coord, elastic, "--", color="0.3", lw=1, label="Flamant")
        inset.legend(fontsize=6.5, loc="upper right", frameon=False, handlelength=1.6)
    inset.set_xlim(-2.2, 2.2)
    inset.set_ylim(-0.05, 1.08)
    inset.set_xlabel(f"{coord} / {symbol}", fontsize=7, labelpad=1)
    inset.set_ylabel("response / peak", fontsize=7)
    _small(inset)


def response_with_insets(profiles: Sequence[Profile], stats: Sequence[ProfileStats],
                         centres: Sequence[float], fit_levels, fit_widths, fit, path: Path, *,
                         title: str, symbol: str, coord: str, ylabel: str, flamant_shape) -> Path:
    """Fig. 1 / 2 style: responses at several levels, inset (left) of the curves scaled by their
    peak against position/level with Flamant's shape, inset (right) of the width against level."""
    fig = _figure(8.0, 5.4)
    ax = fig.add_subplot()
    for n, (p, c) in enumerate(zip(profiles, centres)):
        ax.plot(p.coord - c, p.response, color=COLOURS[n % 6], lw=1.6,
                label=f"{symbol} = {p.level:g} λ")
    reach = 2.2 * max(p.level for p in profiles)
    ax.set_xlim(-reach, reach)
    top = max(s.peak for s in stats)
    ax.set_ylim(-0.02 * top, 2.05 * top)
    ax.set_xlabel(f"{coord}  [λ]")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.legend(loc="lower left", bbox_to_anchor=(0.0, 0.08), fontsize=8, frameon=True,
              framealpha=0.9, title="FCM", title_fontsize=8)
    ax.grid(alpha=0.3)
    u = np.linspace(-2.2, 2.2, 441)
    _collapse_inset(ax, profiles, stats, centres, symbol, coord, [0.065, 0.56, 0.33, 0.4],
                    flamant_shape(u), u)
    _width_inset(ax, fit_levels, fit_widths, fit, symbol, [0.655, 0.56, 0.33, 0.4])
    fig.tight_layout()
    return save(fig, path)


def flamant_normal_shape(u: np.ndarray) -> np.ndarray:
    """Flamant's σ_zz under a normal point force, divided by its peak, at x/z = u."""
    return 1.0 / (1.0 + u * u) ** 2


def flamant_plane_shape(u: np.ndarray) -> np.ndarray:
    """Flamant's normal stress on a plane normal to the force, divided by its peak, at s/d = u
    (cos⁴ φ with tan φ = u): symmetric about the force line."""
    return 1.0 / (1.0 + u * u) ** 2


def tilted_figure(profiles, stats, fit_levels, fit_widths, fit, asym: dict, horizontal: dict,
                  path: Path, *, title: str) -> Path:
    """Fig. 2: left, the responses on planes normal to the force with the two insets; right,
    the asymmetry against distance on both grids, and the peak position on horizontal planes."""
    fig = _figure(11.5, 5.2)
    grid = fig.add_gridspec(2, 2, width_ratios=[1.9, 1.0], hspace=0.42, wspace=0.2)
    ax = fig.add_subplot(grid[:, 0])
    for n, p in enumerate(profiles):
        ax.plot(p.coord, p.response, color=COLOURS[n % 6], lw=1.6, label=f"d = {p.level:g} λ")
    reach = 2.2 * max(p.level for p in profiles)
    ax.set_xlim(-reach, reach)
    top = max(s.peak for s in stats)
    ax.set_ylim(-0.02 * top, 2.05 * top)
    ax.axvline(0.0, color="0.5", lw=0.8, ls=":")
    ax.set_xlabel("s, along the plane normal to the force (+s: up and towards +x)  [λ]")
    ax.text(0.98, 0.4, "curves end where the plane\nmeets the surface, s = 1.73 d",
            transform=ax.transAxes, ha="right", va="center", fontsize=7.5, color="0.35")
    ax.set_ylabel("f·σ·f − f·σ_bg·f   (normal stress on the plane)")
    ax.set_title(title, fontsize=10)
    ax.legend(loc="lower left", bbox_to_anchor=(0.0, 0.08), fontsize=8, framealpha=0.9,
              title="FCM, plane at distance d", title_fontsize=8)
    ax.grid(alpha=0.3)
    u = np.linspace(-2.2, 2.2, 441)
    _collapse_inset(ax, profiles, stats, [0.0] * len(profiles), "d", "s", [0.07, 0.56, 0.33, 0.4],
                    flamant_plane_shape(u), u)
    _width_inset(ax, fit_levels, fit_widths, fit, "d", [0.655, 0.56, 0.33, 0.4])

    top_right = fig.add_subplot(grid[0, 1])
    d = np.asarray(asym["distance"])
    for key, label, colour, marker in (("left_minus_right", "left − right half-width [λ]",
                                        COLOURS[0], "o"),
                                       ("skewness", "skewness", COLOURS[1], "s")):
        fine, coarse = np.asarray(asym[key]["fine"]), np.asarray(asym[key]["coarse"])
        top_right.errorbar(d, fine, yerr=np.abs(fine - coarse), fmt=marker + "-", color=colour,
                           ms=4, lw=1.2, capsize=2.5, label=label)
        top_right.plot(d, coarse, marker, color=colour, ms=5, mfc="none")
    top_right.plot([], [], "o", color="0.3", ms=4, label=f"filled: h = {asym['fine_spacing']:g}")
    top_right.plot([], [], "o", color="0.3", ms=5, mfc="none",
                   label=f"open: h = {asym['coarse_spacing']:g} (bars: difference)")
    top_right.axhline(0.0, color="k", lw=0.8)
    top_right.set_xlabel("distance d  [λ]", fontsize=8, labelpad=1)
    top_right.set_title("asymmetry about the force line (Flamant: 0)", fontsize=9)
    top_right.legend(fontsize=6.5, loc="lower right", framealpha=0.9)
    _small(top_right)

    bottom_right = fig.add_subplot(grid[1, 1])
    z = np.asarray(horizontal["depth"])
    bottom_right.plot(z, horizontal["peak_shift"], "o-", color=COLOURS[2], ms=4, lw=1.2,
                      label="FCM: peak of σ_zz on horizontal planes")
    bottom_right.plot(z, z / np.tan(np.radians(60.0)), "--", color="0.45", lw=1,
                      label="force line, z·cot 60°")
    bottom_right.set_xlabel("depth z  [λ]", fontsize=8, labelpad=1)
    bottom_right.set_ylabel("x_peak − x₀  [λ]", fontsize=8)
    bottom_right.legend(fontsize=6.5, loc="upper left", framealpha=0.9)
    _small(bottom_right)
    fig.subplots_adjust(left=0.06, right=0.985, top=0.93, bottom=0.1)
    return save(fig, path)


def superposition_figure(panels: Sequence[tuple[str, Sequence[SuperpositionCheck], Sequence[float]]],
                         path: Path) -> Path:
    """Fig. 3: for each pair, joint (dashed) and summed single-load (solid) responses at several
    depths, and joint − sum below; ``panels`` holds (title, checks, load positions)."""
    fig = _figure(11.5, 5.6)
    grid = fig.add_gridspec(2, len(panels), height_ratios=[3, 1.25], hspace=0.08, wspace=0.18)
    for column, (title, checks, positions) in enumerate(panels):
        top = fig.add_subplot(grid[0, column])
        bottom = fig.add_subplot(grid[1, column], sharex=top)
        for n, check in enumerate(checks):
            colour = COLOURS[n % 6]
            top.plot(check.coord, check.summed, "-", color=colour, lw=1.6,
                     label=f"z = {check.depth:g} λ")
            top.plot(check.coord, check.joint, "--", color="k", lw=1.0, dashes=(3, 2))
            bottom.plot(check.coord, 100 * check.difference / np.abs(check.joint).max(), "-",
                        color=colour, lw=1.2,
                        label=f"z = {check.depth:g}: max {100 * check.ratio:.1f} %")
        top.plot([], [], "k--", lw=1.0, dashes=(3, 2), label="applied together")
        top.plot([], [], "-", color="0.5", lw=1.6, label="applied separately, summed")
        ceiling = 1.12 * max(float(np.max(c.joint)) for c in checks)
        top.plot(positions, [ceiling] * len(positions), "v", color="0.25", ms=7,
                 label="load positions")
        top.set_ylim(top.get_ylim()[0], 1.18 * ceiling)
        top.set_title(title, fontsize=10)
        middle = 0.5 * (checks[0].coord[0] + checks[0].coord[-1])
        loads_in_middle = all(abs(x - middle) < 8.0 for x in positions)
        top.legend(fontsize=7.5, loc="upper right" if loads_in_middle else "upper center",
                   framealpha=0.9)
        top.grid(alpha=0.3)
        top.tick_params(labelbottom=False)
        if column == 0:
            top.set_ylabel("σ_zz − σ_zz,bg")
            bottom.set_ylabel("joint − sum\n[% of joint peak]", fontsize=8)
        bottom.axhline(0.0, color="k", lw=0.6)
        bottom.set_xlabel("x  [λ]")
        bottom.legend(fontsize=6.5, loc="lower left", ncol=len(checks), framealpha=0.9)
        _small(bottom, 8)
    fig.subplots_adjust(left=0.07, right=0.985, top=0.93, bottom=0.1)
    return save(fig, path)


def inflow_figure(traction: Sequence[Profile], inflow: Sequence[Profile], centre: float,
                  forces: dict, path: Path) -> Path:
    """The Fig. 1 scene with the traction and the inflow surface: responses at a few depths, and
    the force carried across each row against depth."""
    fig = _figure(11.5, 4.8)
    grid = fig.add_gridspec(1, 2, width_ratios=[1.6, 1.0], wspace=0.22)
    ax = fig.add_subplot(grid[0, 0])
    for n, (a, b) in enumerate(zip(traction, inflow)):
        colour = COLOURS[n % 6]
        ax.plot(a.coord - centre, a.response, "-", color=colour, lw=1.6, label=f"z = {a.level:g} λ")
        ax.plot(b.coord - centre, 10 * b.response, "--", color=colour, lw=1.4)
    ax.plot([], [], "k-", label="traction surface (σ prescribed)")
    ax.plot([], [], "k--", label="inflow surface (P₄, P₅ prescribed), × 10")
    reach = 2.2 * max(p.level for p in traction)
    ax.set_xlim(-reach, reach)
    ax.set_xlabel("x − x₀  [λ]")
    ax.set_ylabel("σ_zz − σ_zz,bg")
    ax.set_title("normal load, force 1: traction versus inflow surface", fontsize=10)
    ax.legend(fontsize=8, framealpha=0.9)
    ax.grid(alpha=0.3)
    right = fig.add_subplot(grid[0, 1])
    right.plot(forces["depth"], forces["traction"], "-", color=COLOURS[0], lw=1.6,
               label="traction: h Σ (σ_zz − σ_zz,bg)")
    right.plot(forces["depth"], forces["inflow"], "-", color=COLOURS[1], lw=1.6,
               label="inflow: h Σ (σ_zz − σ_zz,bg)")
    right.axhline(forces["applied"], color="k", lw=0.8, ls=":", label="applied force")
    right.axhline(forces["inflow_linear_estimate"], color=COLOURS[1], lw=0.9, ls=":",
                  label=f"inflow, linear estimate 9F/(9+4√3·D) = "
                        f"{forces['inflow_linear_estimate']:.3f}")
    right.set_xlabel("depth z  [λ]")
    right.set_ylabel("force carried across the row")
    right.set_ylim(0, 1.25 * max(max(forces["traction"]), forces["applied"]))
    right.legend(fontsize=7, loc="center right", framealpha=0.9)
    _small(right, 8)
    fig.subplots_adjust(left=0.07, right=0.985, top=0.92, bottom=0.12)
    return save(fig, path)
