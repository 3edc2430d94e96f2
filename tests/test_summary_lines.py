"""What fcm-run's closing summary says, in words: the force balance relative to the applied
force for every kind of side and surface (only an error is called unexpected), counts with
their plurals, and fcm-bench's bare invocation."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from conftest import ROOT
from fcm_petsc.app.runner import summary_lines
from fcm_petsc.chains.diagnostics import Diagnostics


def diagnostics(rows_z, rows_x=None, applied=(0.0, 1.0), periodic=False, side_walls=False,
                surface="traction") -> Diagnostics:
    fz = np.asarray(rows_z, dtype=float)
    fx = np.zeros_like(fz) if rows_x is None else np.asarray(rows_x, dtype=float)
    return Diagnostics(True, 0.5, (30.0, 0.2, 2), 1.7, True, fz, fx,
                       float(max(np.abs(fz - fz[0]).max(), np.abs(fx - fx[0]).max())),
                       applied, (float(fx[0]), float(fz[0])),
                       (float(fx[0] - fx[-1]), float(fz[0] - fz[-1])), periodic, side_walls,
                       surface)


def test_open_sides_say_the_force_crosses_them_by_design():
    text = diagnostics([1.0, 1.02, 1.13, 1.111]).force_summary()
    assert text == ("the surface row carries the applied force; the rows below carry 102 % to "
                    "113 % of it vertically, 111.1 % at the bottom: force crosses the open sides, "
                    "where the background's chains enter (by design, docs/model.md)")
    assert "unexpected" not in text and "wall" not in text


def test_periodic_sides_say_every_row_carries_the_same():
    text = diagnostics([1.0, 1.0 + 2e-15, 1.0], periodic=True).force_summary()
    assert text.startswith("the surface row carries the applied force; every row below carries "
                           "the same vertical force, to 2.0e-15 of it (periodic sides: round-off)")


def test_a_limited_scheme_on_a_periodic_slab_names_the_reason_not_an_error():
    text = diagnostics([1.0, 0.9937, 0.9937], periodic=True).force_summary()
    assert "the positive scheme limits there" in text and "unexpected" not in text


def test_side_walls_take_the_horizontal_force():
    text = diagnostics([1.0, 1.0, 1.0], rows_x=[0.5, 0.3, 0.1], applied=(0.5, 1.0),
                       side_walls=True).force_summary()
    assert "(side walls: round-off)" in text
    assert text.endswith("the bottom row carries 20 % of the horizontal force, the side walls "
                         "take the rest")


def test_the_inflow_surface_says_why_the_surface_row_carries_less():
    text = diagnostics([0.07, 0.072, 0.074], surface="inflow").force_summary()
    assert text.startswith("the surface row carries 7 % of the applied vertical force (the inflow "
                           "surface prescribes densities")
    assert "unexpected" not in text


def test_only_a_traction_surface_row_that_misses_the_load_is_unexpected():
    text = diagnostics([0.9, 0.9, 0.9]).force_summary()
    assert "should carry all of it: unexpected" in text


def test_no_load_says_so():
    assert diagnostics([0.0, 1e-16, 0.0], applied=(0.0, 0.0)).force_summary().startswith(
        "no load applied")


def _stats(**kw):
    base = dict(converged=True, reason="CONVERGED_FNORM_RELATIVE", linear_problem=False,
                newton_iterations=1, linear_iterations=1, unknowns=1638, setup_seconds=0.0,
                solve_seconds=0.0, levels=[object()], newton_iterations_all_levels=1,
                linear_iterations_all_levels=1, wall_seconds=0.0, own_seconds=0.0)
    return SimpleNamespace(**{**base, **kw})


def test_counts_are_singular_or_plural_and_a_linear_scene_is_one_solve():
    d = diagnostics([1.0, 1.0], periodic=True)
    lines = summary_lines(_stats(), d, Path("out.h5"))
    assert lines[0].startswith("converged (CONVERGED_FNORM_RELATIVE): 1 Newton step and 1 linear "
                               "iteration on the fine lattice (1,638 unknowns")
    assert not any("all 1 lattice" in line for line in lines)     # one lattice: no second line
    assert lines[-1] == "wrote out.h5 (and out.xmf, out.json beside it)"
    linear = summary_lines(_stats(linear_problem=True, linear_iterations=8), d, Path("o.h5"))
    assert "one linear solve of 8 iterations" in linear[0] and "Newton" not in linear[0]
    many = summary_lines(_stats(newton_iterations=3, levels=[1, 2],
                                newton_iterations_all_levels=7, linear_iterations_all_levels=22,
                                wall_seconds=1.0, own_seconds=0.5), d, Path("o.h5"))
    assert many[1].startswith("all 2 lattices: 7 Newton steps, 22 linear iterations, 1.00 s")
    assert lines[1] == "densities from 0.5 (chain 2 at x = 30, z = 0.2) to 1.7"


def test_fcm_bench_without_a_study_prints_its_help_and_runs_nothing(tmp_path):
    r = subprocess.run([sys.executable, "-m", "fcm_petsc.bench"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=60,
                       env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert r.returncode == 2 and "usage: fcm-bench" in r.stdout and "examples:" in r.stdout
    assert r.stderr.strip() == "fcm-bench: name a study, or all"
    assert list(tmp_path.iterdir()) == []
