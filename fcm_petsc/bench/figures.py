"""The studies' figures (matplotlib, Agg backend; rank 0 only).  Each takes the study's rows."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

_MARKERS = "osd^v<>ph*"
_SCHEME_STYLE = {"second-order": "-", "first-order": "--", "positive": ":"}


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _finite(*arrays):
    m = np.ones(len(arrays[0]), dtype=bool)
    for a in arrays:
        m &= np.isfinite(np.asarray(a, dtype=float))
    return [np.asarray(a, dtype=float)[m] for a in arrays]


def _curve(rows, **match):
    return [r for r in rows if all(r.get(k) == v for k, v in match.items())]


def _slope_guides(ax, x, y, orders=(1, 2)):
    if len(x) < 2:
        return
    x0, x1 = min(x), max(x)
    y1 = max(y)
    for p in orders:
        xs = np.array([x0, x1])
        ax.plot(xs, y1 * (xs / x1) ** p, color="0.7", lw=0.8, zorder=0)
        ax.text(x0, y1 * (x0 / x1) ** p, f" $h^{p}$", color="0.5", fontsize=8, va="center")


def accuracy(path: Path, rows: Sequence[dict], schemes: Sequence[str]) -> None:
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    panels = [("periodic", "err_nodal", "(a) periodic slab, linearised: nodal max error vs exact"),
              ("normal", "err_resp", "(b) nonlinear normal load: σzz response vs Richardson")]
    for ax, (kind, key, title) in zip(axes, panels):
        allx, ally = [], []
        for i, s in enumerate(schemes):
            c = sorted(_curve(rows, scene=kind, scheme=s), key=lambda r: -r["spacing"])
            h, e = _finite([r["spacing"] for r in c], [r.get(key, math.nan) for r in c])
            if kind == "normal":
                h, e = _finite([r["spacing"] for r in c if not r.get("is_reference")],
                               [r.get(key, math.nan) for r in c if not r.get("is_reference")])
            if len(h):
                ax.loglog(h, e, _SCHEME_STYLE.get(s, "-") + _MARKERS[i], label=s)
                allx += list(h)
                ally += list(e)
            if kind == "periodic":
                h2, e2 = _finite([r["spacing"] for r in c], [r.get("err_resp", math.nan) for r in c])
                if len(h2):
                    ax.loglog(h2, e2, _MARKERS[i], mfc="none", color=ax.lines[-1].get_color(),
                              alpha=0.6, label=f"{s}: σzz at fixed depths")
        _slope_guides(ax, allx, ally)
        ax.set_xlabel("spacing h (λ)")
        ax.set_ylabel("relative max error")
        ax.set_title(title, fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def workprecision(path: Path, rows: Sequence[dict]) -> None:
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(10, 7.5), constrained_layout=True)
    for j, kind in enumerate(("periodic", "normal")):
        curves = sorted({(r["scheme"], r["solver"]) for r in rows if r["scene"] == kind})
        for i, (s, solver) in enumerate(curves):
            c = sorted(_curve(rows, scene=kind, scheme=s, solver=solver), key=lambda r: -r["spacing"])
            c = [r for r in c if not r.get("is_reference")]
            t, tmin, tmax, mem, e = _finite([r.get("wall_median_s", math.nan) for r in c],
                                            [r.get("wall_min_s", math.nan) for r in c],
                                            [r.get("wall_max_s", math.nan) for r in c],
                                            [r.get("peak_rss_mb", math.nan) - r.get("base_rss_mb", 0.0)
                                             for r in c],
                                            [r.get("err_resp", math.nan) for r in c])
            if not len(t):
                continue
            style = _SCHEME_STYLE.get(s, "-") + _MARKERS[i % len(_MARKERS)]
            lab = f"{s}, {solver}"
            axes[j, 0].errorbar(t, e, xerr=[t - tmin, tmax - t], fmt=style, label=lab, capsize=2)
            axes[j, 1].plot(mem, e, style, label=lab)
        for ax, xl in zip(axes[j], ("wall time (s): median, min-max bars", "peak RSS − RSS before the run, summed over ranks (MB)")):
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel(xl)
            ax.set_ylabel("relative max error of σzz − bg")
            ax.grid(True, which="both", alpha=0.3)
            for tol in (1e-2, 1e-3, 1e-4):
                ax.axhline(tol, color="0.8", lw=0.8, zorder=0)
            ax.set_title(("(a) periodic slab vs exact" if kind == "periodic"
                          else "(b) nonlinear normal load vs Richardson"), fontsize=9)
        axes[j, 0].legend(fontsize=7)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def solvers(path: Path, rows: Sequence[dict], fits: dict) -> None:
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), constrained_layout=True)
    for ax, kind in zip(axes, ("periodic", "normal")):
        names = []
        for r in rows:
            if r["scene"] == kind and r["solver"] not in names:
                names.append(r["solver"])
        for i, name in enumerate(names):
            c = sorted(_curve(rows, scene=kind, solver=name), key=lambda r: r["unknowns"])
            ok = [r for r in c if r.get("status") == "ok"]
            bad = [r for r in c if r.get("status") not in ("ok", "skipped")]
            n, t = _finite([r["unknowns"] for r in ok], [r.get("wall_median_s", math.nan) for r in ok])
            p = fits.get((kind, name), math.nan)
            line, = ax.loglog(n, t, "-" + _MARKERS[i % len(_MARKERS)],
                              label=f"{name} (p = {p:.2f})" if np.isfinite(p) else name)
            nb, tb = _finite([r["unknowns"] for r in bad], [r.get("wall_median_s", math.nan) for r in bad])
            if len(nb):
                ax.loglog(nb, tb, "x", color=line.get_color(), ms=9)
        ax.set_xlabel("unknowns N")
        ax.set_ylabel("wall time of the solve (s)")
        ax.set_title(("(a) periodic slab, linearised (one linear solve)" if kind == "periodic"
                      else "(b) nonlinear normal load (Newton)") + "; x = failed", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def workunits(path: Path, rows: Sequence[dict]) -> None:
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    rows = sorted(rows, key=lambda r: r["unknowns"])
    n = np.array([r["unknowns"] for r in rows], dtype=float)
    for key, lab in (("residual_s", "one residual evaluation"),
                     ("jacobian_s", "one Jacobian assembly"),
                     ("wall_s", "whole solve")):
        axes[0].loglog(n, [r.get(key, math.nan) for r in rows], "o-", label=lab)
    axes[0].set_xlabel("unknowns N")
    axes[0].set_ylabel("time (s)")
    axes[0].grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8)
    parts = [("share_outside", "outside SNESSolve"), ("share_residual_py", "residual (numpy)"),
             ("share_jacobian_py", "Jacobian entries (numpy)"),
             ("share_petsc_callbacks", "PETSc in callbacks"), ("share_pcsetup", "PCSetUp (factorisations)"),
             ("share_ksp", "Krylov iterations (KSPSolve)"),
             ("share_other", "other")]
    bottom = np.zeros(len(rows))
    x = np.arange(len(rows))
    for key, lab in parts:
        v = np.nan_to_num(np.array([r.get(key, math.nan) for r in rows], dtype=float))
        axes[1].bar(x, v, bottom=bottom, label=lab)
        bottom += v
    axes[1].set_xticks(x, [f"{int(v):,}" for v in n], rotation=20, fontsize=7)
    axes[1].set_ylabel("share of the solve's wall time")
    axes[1].set_xlabel("unknowns N")
    axes[1].legend(fontsize=7)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def parallel(path: Path, rows: Sequence[dict]) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 4), constrained_layout=True)
    parts = [("t_outside", "outside SNESSolve"), ("t_residual_py", "residual (numpy)"),
             ("t_jacobian_py", "Jacobian entries (numpy)"), ("t_petsc_callbacks", "PETSc in callbacks"),
             ("t_pcsetup", "PCSetUp (factorisations)"), ("t_ksp", "Krylov iterations (KSPSolve)"),
             ("t_other", "other")]
    x = np.arange(len(rows))
    bottom = np.zeros(len(rows))
    for key, lab in parts:
        v = np.nan_to_num(np.array([r.get(key, math.nan) for r in rows], dtype=float))
        ax.bar(x, v, bottom=bottom, label=lab)
        bottom += v
    ax.set_xticks(x, [f"{r['ranks']} rank(s)" for r in rows])
    ax.set_ylabel("wall time (s), median run")
    ax.legend(fontsize=7)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def iterations(path: Path, rows: Sequence[dict]) -> None:
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    modes = [("ew", "Newton + EW (default): per step"), ("linear-1e-8", "one linear solve, rtol 1e-8"),
             ("newton-1e-8", "Newton, fixed rtol 1e-8: per step"),
             ("ew-v", "Newton + EW, V-cycle: per step"), ("linear-1e-8-v", "one linear solve, V-cycle")]
    for ax, (series, xkey, xl) in zip(axes, (("spacing", "spacing", "spacing h (λ)"),
                                            ("depth", "depth", "depth (λ), width 2 × depth"))):
        for i, (mode, lab) in enumerate(modes):
            c = sorted(_curve(rows, series=series, mode=mode), key=lambda r: r[xkey])
            x, y = _finite([r[xkey] for r in c], [r.get("lin_per_step_mean", math.nan) for r in c])
            ax.semilogx(x, y, "-" + _MARKERS[i], label=lab)
        ax.set_xlabel(xl)
        ax.set_ylabel("linear iterations per Newton step")
        ax.set_ylim(bottom=0)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.savefig(path, dpi=110)
    plt.close(fig)
