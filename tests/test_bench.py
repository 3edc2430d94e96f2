"""``fcm-bench --quick``: every study writes its files, and the observed orders are right.

One ``python -m fcm_petsc.bench all --quick`` run (one process; the parallel study relaunches
itself under ``mpirun -n 2``) feeds the file checks, so the whole module stays well under a
minute.  No timing is asserted: the machine is shared.
"""
from __future__ import annotations

import csv
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from conftest import MPI_ENV, ROOT

STUDIES = ("accuracy", "workprecision", "solvers", "workunits", "iterations", "parallel",
           "domain")


@pytest.fixture(scope="module")
def quick_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    r = subprocess.run([sys.executable, "-m", "fcm_petsc.bench", "all", "--quick", "--out", str(out)],
                       cwd=ROOT, env=dict(os.environ, **MPI_ENV), capture_output=True,
                       text=True, timeout=240)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return out, r.stdout


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.mpi
@pytest.mark.parametrize("study", STUDIES)
def test_quick_study_writes_csv_table_and_figure(quick_out, study):
    out, stdout = quick_out
    assert f"{study}: wrote" in stdout
    for ext in ("csv", "md", "png"):
        p = out / f"{study}.{ext}"
        assert p.exists() and p.stat().st_size > 0, p
    table = rows(out / f"{study}.csv")
    assert table, study
    # every run converged at these sizes, except solvers that may fail by design
    if study != "solvers":
        assert all(r["status"] == "ok" for r in table), [(r.get("status"), r.get("reason"))
                                                         for r in table]
    assert (out / f"{study}.md").read_text().count("|") > 10


@pytest.mark.mpi
def test_parallel_study_ran_on_two_ranks_and_saved_the_log(quick_out):
    out, _ = quick_out
    ranks = sorted(int(r["ranks"]) for r in rows(out / "parallel.csv"))
    assert ranks == [1, 2]
    log = (out / "parallel_log_view.txt").read_text()
    assert "fcm-bench parallel: 2 ranks" in log and "FCMResidual" in log


@pytest.mark.mpi
def test_observed_orders_against_the_exact_solution(quick_out):
    out, _ = quick_out
    table = [r for r in rows(out / "accuracy.csv") if r["scene"] == "periodic"]

    def orders(scheme):
        c = sorted((r for r in table if r["scheme"] == scheme), key=lambda r: -float(r["spacing"]))
        return [float(r["order_nodal"]) for r in c[1:]]

    # Trapezoidal rule along exact characteristics: second order; measured 2.05, 2.22 on the
    # quick ladder (h = 0.25 -> 0.0625), so 1.8 leaves room for round-off in the exact solution
    # and is still far from first order.
    assert orders("second-order")[-1] >= 1.8
    # Backward Euler along the characteristics: first order, but its error ~ h r / 2 with a
    # loss rate r ≈ 3, so on the quick ladder (h r = 0.75 .. 0.19) the order still approaches
    # 1 from below (measured 0.73, 0.85).  Bounds: clearly above 1/2 and below second order,
    # and rising as h falls.
    o = orders("first-order")
    assert 0.7 <= o[-1] <= 1.2 and o[-1] > o[0], o
    # the positive scheme equals the trapezoidal one where h × loss rate <= 2 (all of it here):
    # the same equations, so their errors differ by the linear solver's tolerance (1e-12)
    # only, far below 1e-6 of the orders
    assert orders("positive") == pytest.approx(orders("second-order"), rel=1e-6)


@pytest.mark.mpi
def test_domain_study_errors_fall_with_the_box_and_the_rule_holds(quick_out):
    out, _ = quick_out
    table = rows(out / "domain.csv")

    def errors(series, key, column, plane=None):
        pts = sorted((float(r[key]), float(r[column])) for r in table
                     if r["series"] == series and r[column] and
                     (plane is None or float(r["plane"]) == plane))
        return [e for _, e in pts]

    # quick plan: planes z = 2, 4; reference box 32 x 16.  Each series ends at its reference,
    # whose error is 0 by construction; before it the error falls as the box grows (measured
    # z = 4: width 6.8 % -> 1.5 %, depth 2.2 % at depth 8, layer 11.8 % -> 0.82 %).
    for series, key, column, plane in (("width", "width", "err_z2", None),
                                       ("width", "width", "err_z4", None),
                                       ("depth", "depth", "err_z2", None),
                                       ("layer", "width", "err_z4", 4.0)):
        e = errors(series, key, column, plane)
        assert e[-1] == 0.0 and all(a > b for a, b in zip(e, e[1:])), (series, column, e)
    # the spacing series converges at second order: error ratio per halving 4 (measured 5.4,
    # 4.3 at z = 2 from h = 1 and 0.5; h r = 3 at h = 1 is far from asymptotic, hence >= 3)
    e = errors("spacing", "spacing", "err_z2")[::-1]            # coarsest first
    assert e[0] / e[1] >= 3.0 and e[1] / e[2] >= 3.0, e
    # the rule's claim, checked by the study's own verification run: the chosen box is within
    # its tolerance of the best estimate (reference box + the spacing series' correction)
    rule = [r for r in rows(out / "domain_rule.csv") if r["kind"] == "plane" and r["reached"] == "True"]
    assert rule
    for r in rule:
        assert float(r["bound"]) <= float(r["tolerance"])
        assert float(r["verified"]) <= float(r["tolerance"]), r


@pytest.mark.mpi
def test_report_lists_targets_with_measured_values(quick_out):
    out, _ = quick_out
    targets = rows(out / "targets.csv")
    text = " ".join(r["target"] for r in targets)
    for needle in ("per halving of spacing", "per doubling of depth", "N^p", "MUMPS",
                   "inexact Newton", "work units"):
        assert needle in text, needle
    assert all(r["measured"] for r in targets)
    assert (out / "report.md").exists()


def test_bad_usage_exits_2():
    r = subprocess.run([sys.executable, "-m", "fcm_petsc.bench", "nonsense-study"], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "unknown study nonsense-study" in r.stderr


def test_split_arguments_sends_unknown_options_to_petsc():
    from fcm_petsc.bench.cli import split_arguments
    own, petsc = split_arguments(["solvers", "--quick", "-pc_type", "gamg", "-log_view",
                                  "--out", "x", "accuracy"])
    assert own == ["solvers", "--quick", "--out", "x", "accuracy"]
    assert petsc == ["-pc_type", "gamg", "-log_view"]


# -- the numerics of the analysis (numpy only) --------------------------------------------------
def test_common_points_are_nodes_of_every_halved_lattice():
    from fcm_petsc.bench import analysis
    from fcm_petsc.chains.geometry import ROW_FACTOR
    width, h0 = 4.0, 1.0
    points = analysis.common_points(width, h0, (1, 2, 3), periodic=False)
    for h in (1.0, 0.5, 0.25):
        nz, nx = 3 * int(round(h0 / h)) + 1, int(round(width / h)) + 1
        j, i = np.mgrid[0:nz, 0:nx]
        x = (i + 0.5 * (j % 2)) * h
        field = np.sin(x) + (j * h * ROW_FACTOR) ** 2          # any field
        for (z, xs), v in zip(points, analysis.sample(field, h, points, periodic=False)):
            row = int(round(z / (h * ROW_FACTOR)))
            idx = np.rint(xs / h - 0.5 * (row % 2)).astype(int)
            assert np.array_equal(v, field[row, idx])           # read, not interpolated


def test_off_node_sampling_is_exact_for_cubics():
    from fcm_petsc.bench import analysis
    from fcm_petsc.chains.geometry import ROW_FACTOR
    h, nz, nx = 0.3, 12, 20
    j, i = np.mgrid[0:nz, 0:nx]
    x, z = (i + 0.5 * (j % 2)) * h, j * h * ROW_FACTOR
    f = lambda x, z: 1 + x - 2 * x ** 2 + 0.3 * x ** 3 + z ** 3 - x * z
    pts = [(1.234, np.array([0.05, 1.0, 2.71, 5.6])), (2.0, np.array([3.3]))]
    for (zq, xq), v in zip(pts, analysis.sample(f(x, z), h, pts, periodic=False)):
        # exact for cubics: round-off of values up to ~60 and of the interpolation weights
        assert np.allclose(v, f(xq, zq), rtol=1e-11, atol=1e-11)


def test_richardson_time_to_tolerance_and_fit():
    from fcm_petsc.bench import analysis
    exact = np.array([1.0, 2.0])
    coarse, fine = exact + 0.04, exact + 0.01                   # error ∝ h², ratio 4
    # exact data below: round-off only, within allclose's and approx's default tolerances
    assert np.allclose(analysis.richardson([coarse], [fine])[0], exact)
    t, note = analysis.time_to_tolerance([1.0, 10.0], [1e-2, 1e-4], 1e-3)
    assert note == "" and t == pytest.approx(math.sqrt(10.0))
    assert analysis.time_to_tolerance([1.0, 10.0], [1e-2, 1e-3], 1e-4)[1] == "not reached"
    assert analysis.time_to_tolerance([1.0, 10.0], [1e-5, 1e-6], 1e-4) == (1.0, "coarsest")
    assert analysis.fit_exponent([1e3, 1e4, 1e5], [1.0, 10 ** 1.1, 10 ** 2.2]) == pytest.approx(1.1)
