"""The targets table and its evaluation (plain Python: no PETSc, no runs)."""
from __future__ import annotations

import math

import pytest

from fcm_petsc.bench import report
from fcm_petsc.bench.targets import TARGETS

NAN = math.nan


def target(target_id):
    (t,) = [t for t in TARGETS if t.id == target_id]
    return t


def test_every_target_names_a_known_reduction_and_a_unique_id():
    assert len({t.id for t in TARGETS}) == len(TARGETS)
    assert all(t.measure in report.MEASURES for t in TARGETS)
    for t in TARGETS:        # a threshold exactly where the comparison needs one
        assert (t.threshold is not None) == (t.comparison in ("<=", ">=")), t.id


def growth_rows(growths, spacing=(0.25, 0.125, 0.0625)):
    rows = [{"series": "spacing", "mode": "ew", "spacing": h, "lin_per_step_mean": 2.0,
             "growth": g} for h, g in zip(spacing, [NAN, *growths])]
    return rows[::-1]                                # in any order: the target sorts them


@pytest.mark.parametrize("growths, verdict, incomplete", [
    ((1.0, 1.2), "met", False), ((1.0, 1.25), "missed", False),
    ((NAN, 1.0), "missed", True),           # a size failed: the growth is not known there
    ((), "not measured", True)])            # one size only
def test_growth_target_against_its_threshold(growths, verdict, incomplete):
    t = target("growth-spacing-ew")
    row = report.evaluate(t, growth_rows(growths, (0.25, 0.125, 0.0625)[:len(growths) + 1]))
    assert row["verdict"] == verdict
    assert "grow ≤ 20 % per halving of spacing" in row["target"]
    assert row["measured"].startswith("spacing 0.25")     # coarse to fine
    assert ("failed or were skipped" in row["note"]) == incomplete


@pytest.mark.parametrize("p, verdict", [(1.1, "met"), (1.3, "missed")])
def test_time_exponent_target_fits_the_median_wall_times(p, verdict):
    t = target("time-exponent-normal")
    ns = [1e3, 1e4, 1e5]
    rows = [{"scene": "normal", "solver": "mg", "status": "ok", "unknowns": n,
             "wall_median_s": (n / 1e3) ** p, "wall_min_s": (n / 1e3) ** p} for n in ns]
    rows.append({"scene": "normal", "solver": "mg", "status": "failed", "unknowns": 1e6,
                 "wall_median_s": 1.0, "wall_min_s": 1.0})     # not a converged size: left out
    row = report.evaluate(t, rows)
    assert row["verdict"] == verdict and f"p = {p:g}" in row["measured"]
    assert "p ≤ 1.15, scene normal" in row["target"]


def test_a_target_without_rows_is_left_out_and_a_widening_gap_is_met():
    assert report.evaluate(target("mumps-speed-normal"), []) is None
    rows = [{"scene": "normal", "solver": "mg", "unknowns": n, "ratio_mumps": r}
            for n, r in ((10, 1.5), (100, 3.0), (1000, NAN))]   # MUMPS failed at the largest
    row = report.evaluate(target("mumps-widening-normal"), rows)
    assert row["verdict"] == "met" and row["measured"] == "N = 10, 100: MUMPS / default = 1.5, 3"
    rows[1]["ratio_mumps"] = 1.0
    assert report.evaluate(target("mumps-widening-normal"), rows)["verdict"] == "missed"


def test_report_of_a_partial_run(tmp_path):
    """Only the iteration study ran: its targets are there, the others left out."""
    from fcm_petsc.files.csv_rows import write_csv
    write_csv(tmp_path / "iterations.csv",
              [dict(r, depth=5.0, width=10.0) for r in growth_rows((1.0, 1.1))])
    rows = report.report(tmp_path)
    assert {r["id"] for r in rows} == {t.id for t in TARGETS if t.measure == "growth"}
    assert (tmp_path / "targets.md").exists() and (tmp_path / "report.md").exists()
    assert {r["verdict"] for r in rows if r["id"] == "growth-spacing-ew"} == {"met"}
