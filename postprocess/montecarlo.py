"""Monte-Carlo files (``fcm-mc``): standard errors, error bands, force distributions, and the
comparison with a continuum file of the same scene.

A Monte-Carlo file is an output file like any other (its fields are the ensemble means, so
:func:`read_output` and the responses, widths and force balance work on it) with a group
``monte_carlo`` of statistics (``docs/output.md``).  Here: the standard error of a response on
a horizontal plane (an error band), the width at half maximum with its standard error (a
jackknife over the batch means), the distribution of the vertical force on a node, and the
difference from a continuum file in units of the standard error.  Lengths in λ, stresses in
units with a·D·f* = 1.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from fcm_petsc.chains.geometry import ROW_FACTOR, lattice_interpolate
from fcm_petsc.files.layout import MONTE_CARLO, plain

from .figures import DPI, FIGSIZE, _save
from .output_file import OutputFile, OutputFileError, read_output
from .planes import SAMPLES_PER_SPACING, horizontal_response
from .profile_shape import profile_stats


@dataclass(frozen=True, eq=False)
class MonteCarloFile:
    """A Monte-Carlo file: ``out`` its :class:`OutputFile` (the means), ``se`` the standard
    errors of ``stress`` (xx, xz, zz; nz × nx) and ``P_se`` of the densities, ``mean_field``
    the explicit scheme's densities it started from, ``attrs`` group ``monte_carlo``'s
    attributes, ``batch_zz`` σ_zz of every batch (n, nz, nx; empty when not kept),
    ``cut_force``/``cut_force_se`` (nz − 1, 2), and the force planes: ``plane_depths``,
    ``force_counts`` (planes, nx, bins), ``force_nodes`` (planes, nx)."""
    out: OutputFile
    se: dict[str, np.ndarray]
    P_se: np.ndarray
    mean_field: np.ndarray
    attrs: dict[str, Any]
    batch_zz: np.ndarray
    cut_force: np.ndarray
    cut_force_se: np.ndarray
    plane_depths: np.ndarray
    force_counts: np.ndarray
    force_nodes: np.ndarray

    @property
    def omega(self) -> float:
        return float(self.attrs["omega"])

    @property
    def path(self) -> Path:
        return self.out.path


def is_monte_carlo(path: str | Path) -> bool:
    """True for a readable HDF5 file with group ``monte_carlo``."""
    try:
        with h5py.File(path, "r") as f:
            return MONTE_CARLO in f
    except OSError:
        return False


def read_monte_carlo(path: str | Path, out: OutputFile | None = None) -> MonteCarloFile:
    """Read a Monte-Carlo file (``out``: its :class:`OutputFile`, if already read);
    :class:`OutputFileError` when it is not one."""
    out = read_output(path) if out is None else out
    try:
        with h5py.File(path, "r") as f:
            if MONTE_CARLO not in f:
                raise OutputFileError(f"{path}: not a Monte-Carlo file (no group {MONTE_CARLO})")
            g = f[MONTE_CARLO]
            get = lambda name: g[name][()]
            return MonteCarloFile(
                out=out, se={c: get(f"stress_se_{c}") for c in ("xx", "xz", "zz")},
                P_se=get("P_se"), mean_field=get("P_mean_field"),
                attrs={k: plain(v) for k, v in g.attrs.items()}, batch_zz=get("batch_stress_zz"),
                cut_force=get("cut_force"), cut_force_se=get("cut_force_se"),
                plane_depths=get("plane_depths"), force_counts=get("force_counts"),
                force_nodes=get("force_nodes").astype(bool))
    except (OSError, KeyError) as exc:
        raise OutputFileError(f"{path}: group {MONTE_CARLO} unreadable ({exc})") from None


# -- responses with error bands ----------------------------------------------------------------

@dataclass(frozen=True)
class Band:
    """A response on a horizontal plane at ``depth``: ``coord`` (x), ``response`` (σ_zz − σ_zz,bg)
    and its standard error ``se``, sampled as :func:`horizontal_response` samples."""
    depth: float
    coord: np.ndarray
    response: np.ndarray
    se: np.ndarray


def _row_interpolation(out: OutputFile, depth: float, field: np.ndarray):
    """``field`` (nz, nx) on the plane at ``depth``, sampled as :func:`horizontal_response`."""
    profile = horizontal_response(out, depth)
    r = depth / (out.spacing * ROW_FACTOR)
    j = min(max(int(math.floor(r)), 0), out.nz - 2)
    t = min(max(r - j, 0.0), 1.0)
    if out.periodic:
        rows = [np.interp(profile.coord, out.x[k], field[k], period=out.period) for k in (j, j + 1)]
    else:
        rows = [np.interp(profile.coord, out.x[k], field[k]) for k in (j, j + 1)]
    return profile, (1.0 - t) * rows[0] + t * rows[1]


def response_band(mc: MonteCarloFile, depth: float) -> Band:
    """The response on the plane at ``depth`` with its standard error (interpolated linearly
    between nodes like the response: exact for errors correlated between neighbours, an upper
    bound otherwise)."""
    profile, se = _row_interpolation(mc.out, depth, mc.se["zz"])
    return Band(float(depth), profile.coord, profile.response, se)


def width_with_error(mc: MonteCarloFile, depth: float) -> tuple[float, float]:
    """The width at half maximum of the mean response at ``depth`` and its standard error, by
    a jackknife over the batch means (NaN without stored batches)."""
    out = mc.out
    stride = SAMPLES_PER_SPACING
    width = profile_stats(*_coord_response(out, depth, out.stress["zz"]), stride).fwhm
    n = mc.batch_zz.shape[0]
    if n < 3:
        return width, math.nan
    total = mc.batch_zz.sum(axis=0)
    widths = np.array([profile_stats(*_coord_response(out, depth, (total - b) / (n - 1)),
                                     stride).fwhm for b in mc.batch_zz])
    widths = widths[np.isfinite(widths)]
    if widths.size < 3:
        return width, math.nan
    return width, float(math.sqrt((widths.size - 1) / widths.size
                                  * np.sum((widths - widths.mean()) ** 2)))


def _coord_response(out: OutputFile, depth: float, szz: np.ndarray):
    profile, values = _row_interpolation(out, depth, szz - out.background_stress["zz"])
    return profile.coord, values


# -- against a continuum file -----------------------------------------------------------------

@dataclass(frozen=True)
class Comparison:
    """A Monte-Carlo file against a continuum file of the same scene, node by node on the
    Monte-Carlo lattice (the continuum interpolated when its lattice differs).

    ``z`` (nz, nx): (σ_zz,MC − σ_zz,continuum) / SE; ``max_z``, ``rms_z`` over the nodes with
    a standard error, ``chi2_dof`` = mean z², ``beyond_2`` the fraction with |z| > 2 (4.6 %
    for independent normal z); ``bias`` the box mean of the σ_zz difference and ``bias_se`` its
    standard error (from the batches; NaN without); ``distance`` the rms difference of the
    densities debiased by their standard errors, ``√mean((P − P_c)² − SE²)`` (0 when below the
    noise)."""
    omega: float
    spacing: float
    continuum_spacing: float
    z: np.ndarray
    max_z: float
    rms_z: float
    chi2_dof: float
    beyond_2: float
    bias: float
    bias_se: float
    distance: float


def same_scene(a: OutputFile, b: OutputFile) -> bool:
    """The same domain (but the spacing), model and loads."""
    da, db = dict(a.scene["domain"]), dict(b.scene["domain"])
    da.pop("spacing", None), db.pop("spacing", None)
    return (da == db and a.scene.get("model") == b.scene.get("model")
            and a.scene.get("loads", []) == b.scene.get("loads", []))


def compare(mc: MonteCarloFile, continuum: OutputFile) -> Comparison:
    """:class:`Comparison` of ``mc`` with ``continuum`` (a file of the same scene)."""
    out = mc.out
    if (continuum.nz, continuum.nx) == (out.nz, out.nx) and continuum.spacing == out.spacing:
        P_c, szz_c = continuum.P, continuum.stress["zz"]
    else:
        P_c = lattice_interpolate(continuum.P, out.x, out.z, continuum.spacing, continuum.periodic)
        szz_c = lattice_interpolate(continuum.stress["zz"], out.x, out.z, continuum.spacing,
                                    continuum.periodic)
    d = out.stress["zz"] - szz_c
    se = mc.se["zz"]
    ok = np.isfinite(d) & (se > 0)
    z = np.where(ok, d / np.where(ok, se, 1.0), np.nan)
    bias, bias_se = float(np.mean(d[ok])), math.nan
    if mc.batch_zz.shape[0] >= 2:
        per_batch = np.array([np.mean((b - szz_c)[ok]) for b in mc.batch_zz])
        bias = float(per_batch.mean())
        bias_se = float(per_batch.std(ddof=1) / math.sqrt(per_batch.size))
    dP = out.P - P_c
    okP = np.isfinite(dP) & np.isfinite(mc.P_se)
    d2 = float(np.mean(dP[okP] ** 2 - mc.P_se[okP] ** 2))
    zz = z[ok]
    return Comparison(mc.omega, out.spacing, continuum.spacing, z, float(np.max(np.abs(zz))),
                      float(np.sqrt(np.mean(zz ** 2))), float(np.mean(zz ** 2)),
                      float(np.mean(np.abs(zz) > 2)), bias, bias_se, math.sqrt(max(d2, 0.0)))


# -- force distributions ----------------------------------------------------------------------

@dataclass(frozen=True)
class ForceDistribution:
    """The vertical force on a node at one plane: ``f`` the bin values over each node's mean
    force (v = f/⟨f⟩) and ``density`` P(v) pooled over the plane's nodes (integrates to 1);
    ``mean_count`` the mean number of oblique chains on a node; the moments of v (mean 1);
    ``tail2``, ``tail3`` the fractions with v > 2 and v > 3, beside those of Poisson counts of
    the same means (``poisson2``, ``poisson3``) and of the q-model's P(v) = 4 v e^(−2v)
    (0.0916, 0.0174)."""
    depth: float
    v: np.ndarray
    density: np.ndarray
    mean_count: float
    variance: float
    skewness: float
    tail2: float
    tail3: float
    poisson2: float
    poisson3: float


#: The q-model's mean-field force distribution with uniform q and two supporting neighbours
#: (Coppersmith et al. 1996), P(v) = 4 v e^(−2v): its tails P(v > 2), P(v > 3).
Q_MODEL_TAIL = {2: 5.0 * math.exp(-4.0), 3: 7.0 * math.exp(-6.0)}


def q_model(v: np.ndarray) -> np.ndarray:
    """P(v) = 4 v e^(−2v), the q-model's mean-field force distribution (v = f/⟨f⟩)."""
    return 4.0 * v * np.exp(-2.0 * v)


def force_distribution(mc: MonteCarloFile, plane: int) -> ForceDistribution:
    """P(v), v = f/⟨f⟩ per node, pooled over the plane's nodes, with its tails."""
    counts = mc.force_counts[plane][mc.force_nodes[plane]]          # (nodes, bins)
    w = int(mc.attrs["force_bin_width"])
    n = np.arange(counts.shape[1]) * w + 0.5 * (w - 1)              # chains per bin
    total = counts.sum(axis=1)
    means = (counts * n).sum(axis=1) / np.maximum(total, 1)
    keep = means > 0
    counts, means = counts[keep], means[keep]
    v = (n[None, :] / means[:, None]).ravel()
    weights = counts.ravel().astype(float)
    order = np.argsort(v)
    v, weights = v[order], weights[order]
    weights /= weights.sum()
    mean = float((v * weights).sum())
    var = float(((v - mean) ** 2 * weights).sum())
    skew = float(((v - mean) ** 3 * weights).sum()) / var ** 1.5 if var > 0 else math.nan
    edges = np.linspace(0.0, max(4.0, float(v.max()) + 1e-9), 81)
    hist, _ = np.histogram(v, bins=edges, weights=weights, density=True)
    tails = {t: float(weights[v > t].sum()) for t in (2, 3)}
    poisson = {t: float(np.mean([_poisson_tail(m, t * m) for m in means])) for t in (2, 3)}
    return ForceDistribution(float(mc.plane_depths[plane]), 0.5 * (edges[1:] + edges[:-1]),
                             hist, float(means.mean()), var, skew, tails[2], tails[3],
                             poisson[2], poisson[3])


def _poisson_tail(mean: float, above: float) -> float:
    """P(N > above) for N ~ Poisson(mean) (summed in logs)."""
    k = np.arange(0, int(above) + 1)
    logp = -mean + k * math.log(mean) - np.array([math.lgamma(i + 1) for i in k])
    return float(max(0.0, 1.0 - np.exp(logp).sum()))


# -- figures ----------------------------------------------------------------------------------

def band_figure(mc: MonteCarloFile, depths: Sequence[float], path: Path, *, title: str,
                continuum: OutputFile | None = None) -> Path:
    """The mean response on each plane with its ±2 SE band, and a continuum file's dashed."""
    fig = Figure(figsize=FIGSIZE, dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    centre = mc.out.load_centre if mc.out.loads else 0.5 * float(mc.out.x[0, -1])
    for n, depth in enumerate(depths):
        b = response_band(mc, depth)
        colour = f"C{n % 10}"
        ax.fill_between(b.coord - centre, b.response - 2 * b.se, b.response + 2 * b.se,
                        color=colour, alpha=0.25, lw=0)
        ax.plot(b.coord - centre, b.response, color=colour, lw=1.2, label=f"z = {depth:.3g} λ")
        if continuum is not None:
            c = horizontal_response(continuum, depth)
            ax.plot(c.coord - centre, c.response, "--", color=colour, lw=1)
    if continuum is not None:
        ax.plot([], [], "k--", lw=1, label="continuum")
    ax.set_xlabel("x − x₀  [λ]")
    ax.set_ylabel("σ_zz − σ_zz,bg  (band: ±2 standard errors)")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    _save(fig, path)
    return path


def force_figure(distributions: Sequence[tuple[str, ForceDistribution]], path: Path, *,
                 title: str) -> Path:
    """P(v) on a log scale for each (label, distribution), with the q-model's 4 v e^(−2v)."""
    fig = Figure(figsize=FIGSIZE, dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for n, (label, d) in enumerate(distributions):
        keep = d.density > 0
        ax.semilogy(d.v[keep], d.density[keep], "o-", ms=2.5, lw=0.8, color=f"C{n % 10}",
                    label=f"{label}: ⟨N⟩ {d.mean_count:.3g}, var(v) {d.variance:.3g}")
    v = np.linspace(0.01, 4.0, 200)
    ax.semilogy(v, q_model(v), "k--", lw=1, label="q-model 4v e^(−2v)")
    ax.set_xlim(0, 4)
    ax.set_ylim(1e-5, None)
    ax.set_xlabel("v = f / ⟨f⟩ (each node's mean)")
    ax.set_ylabel("P(v)")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    _save(fig, path)
    return path


# -- fcm-post's Monte-Carlo part ---------------------------------------------------------------

def analyse(outs: Sequence[OutputFile], labels: Sequence[str], depths: Sequence[float] | None,
            out_dir: Path, figures: list[str]) -> dict[str, Any]:
    """fcm-post's Monte-Carlo summary: for each Monte-Carlo file its statistics, its response
    with error bands, its force distributions; against each continuum file of the same scene
    the difference in standard errors; and over several Monte-Carlo files of one scene, how
    the difference changes with Ω and the spacing.  Prints a short table."""
    mcs = {label: read_monte_carlo(o.path, o) for o, label in zip(outs, labels)
           if is_monte_carlo(o.path)}
    if not mcs:
        return {}
    continua = {label: o for o, label in zip(outs, labels) if label not in mcs}
    summary: dict[str, Any] = {"files": {}, "comparisons": []}
    for label, mc in mcs.items():
        a = mc.attrs
        levels = [d for d in (depths or list(np.round(np.linspace(0.2, 0.7, 4) * mc.out.bottom, 2)))
                  if 0 <= d <= mc.out.bottom]
        print(f"\n{label}: Monte-Carlo, Ω {a['omega']:g}, {a['realisations']} realisations × "
              f"{a['batches']} batches of {a['batch_steps']} steps, seed {a['seed']}; "
              f"stationary {a['stationary']}, force ledger residual {a['ledger_residual']}, "
              f"clipped {a['clipped']} of {a['checks']} node checks")
        entry: dict[str, Any] = {"attributes": a, "widths": []}
        if mc.out.loads:
            for d in levels:
                w, se = width_with_error(mc, d)
                entry["widths"].append({"depth": d, "fwhm": w, "fwhm_se": se})
                print(f"  z {d:7.3f}   w½ {w:.4f} ± {se:.4f}")
            match = next((c for c in continua.values() if same_scene(mc.out, c)), None)
            figures.append(band_figure(mc, levels, out_dir / f"{label}_bands.png",
                                       title=f"{label}: mean response ± 2 standard errors",
                                       continuum=match).name)
        dists = [(f"z = {mc.plane_depths[p]:.3g} λ", force_distribution(mc, p))
                 for p in range(mc.plane_depths.size) if mc.force_nodes[p].any()]
        entry["force_distributions"] = [{"depth": d.depth, "mean_count": d.mean_count,
                                         "variance": d.variance, "skewness": d.skewness,
                                         "tail2": d.tail2, "tail3": d.tail3,
                                         "poisson_tail2": d.poisson2,
                                         "poisson_tail3": d.poisson3} for _, d in dists]
        for name, d in dists:
            print(f"  P(f) at {name}: ⟨N⟩ {d.mean_count:.3g}, var(f/⟨f⟩) {d.variance:.3g}, "
                  f"P(f > 2⟨f⟩) {d.tail2:.3g} (Poisson {d.poisson2:.3g}, q-model "
                  f"{Q_MODEL_TAIL[2]:.3g})")
        if dists:
            figures.append(force_figure(dists, out_dir / f"{label}_forces.png",
                                        title=f"{label}: force on a node, Ω = {a['omega']:g}").name)
        summary["files"][label] = entry
        for clabel, cont in continua.items():
            if same_scene(mc.out, cont):
                c = compare(mc, cont)
                print(f"  against {clabel} (h {cont.spacing:g}): max |z| {c.max_z:.3g}, rms z "
                      f"{c.rms_z:.3g}, |z| > 2 at {c.beyond_2:.1%} of the nodes, box-mean σ_zz "
                      f"difference {c.bias:.3g} ± {c.bias_se:.2g}, rms density difference "
                      f"(debiased) {c.distance:.3g}")
                summary["comparisons"].append({"monte_carlo": label, "continuum": clabel,
                                               **{k: v for k, v in vars(c).items() if k != "z"}})
    if len(summary["comparisons"]) > 1:
        print("\nconvergence (Monte-Carlo against continuum):")
        print(f"  {'Ω':>8} {'h':>7} {'rms z':>7} {'bias':>10} {'± se':>9} {'distance':>9}")
        for c in sorted(summary["comparisons"], key=lambda c: (c["spacing"], c["omega"])):
            print(f"  {c['omega']:8g} {c['spacing']:7g} {c['rms_z']:7.3g} {c['bias']:10.3g} "
                  f"{c['bias_se']:9.2g} {c['distance']:9.3g}")
    return summary
