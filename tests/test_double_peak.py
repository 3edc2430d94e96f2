"""Socolar's double peak on small scenes: the normal-load response of the model linearised about
family B splits into two peaks below a depth that grows with q, and stays one peak at q = 1
(the isotropic state); and jobs/double_peak end to end.  The map these assertions are taken
from is docs/double-peak.md (120 × 60 λ, spacing 0.5, checked on 240 × 120)."""
from __future__ import annotations

import csv
import json
import os
import subprocess
import sys

import numpy as np
import pytest

import postprocess as pp
from conftest import MPI_ENV, ROOT, fcm_run, scene_text

# 16 × 8 λ, spacing 0.5, load at the centre (3,762 unknowns).  Big enough for what is asserted:
# on family B at q = 0.3 the response stays inside the cone of the downward chains n_4, n_5
# (|x − x0| ≤ 0.58 z, 2.9 λ at z = 5, 8 λ from the walls), and the separation at z = 5 measured
# here, 4.6095, is the map's on 120 × 60 to 1e-5 (24 × 12 gives the same).  At q = 1 the walls
# do change the response (6 % near the load from 32 × 16 to 64 × 32, README), but the count is
# one at every row here, on 24 × 12 and on the map's domains.  Force 0.1: the response is linear
# in the load, and force 1 at q = 1 makes P_bg + p negative under the load (exit 3).
SMALL = dict(width=16.0, depth=8.0, spacing=0.5, linearize=True, loads=((8.0, 0.1, 90.0, 1.0),),
             extra='[numerics]\nscheme = "second-order"\n')    # the map's scheme
REACH = 0.45 * SMALL["width"]
#: The map's separation of the two peaks at z = 5 for family B, q = 0.3 (120 × 60, h 0.5).
MAP_SEPARATION_Q03_Z5 = 4.6095


def solve(tmp_path, name: str, q: float) -> pp.OutputFile:
    path = tmp_path / f"{name}.toml"
    path.write_text(scene_text(background=f'{{family = "B", q = {q}}}', **SMALL))
    result = fcm_run([path, "-o", tmp_path / f"{name}.h5"])
    assert result.returncode == 0, result.stderr
    return pp.read_output(tmp_path / f"{name}.h5")


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("double_peak")
    return {q: solve(tmp, f"B{q}", q) for q in (0.3, 1.0)}


def test_family_b_q03_splits_into_two_peaks_below_depth_3p3(outputs):
    out = outputs[0.3]
    rows = pp.plane_peaks(out, reach=REACH)
    counts = {round(r.depth, 3): r.peaks.count for r in rows if r.depth <= 2 / 3 * out.bottom}
    message = f"peaks by row depth: {counts}"
    # The map: one peak down to z = 3.03 (the last row above the split at 3.29), two below.
    assert all(n == 1 for z, n in counts.items() if z <= 3.1), message
    assert all(n == 2 for z, n in counts.items() if z >= 3.4), message
    peaks = pp.plane_peaks(out, [5.0], reach=REACH)[0].peaks
    print(f"\nB q 0.3, z 5: peaks at {peaks.positions - out.load_centre}, separation "
          f"{peaks.separation:.4f} (map {MAP_SEPARATION_Q03_Z5}), dip "
          f"{np.sort(peaks.prominences)[0] / peaks.maximum:.3f} of the maximum")
    # 0.01 λ: 1000 times the domain effect measured against 120 × 60, a sixth of the change to
    # spacing 0.25 (4.609 → 4.675), so a change of the scheme of that size fails here.
    assert peaks.separation == pytest.approx(MAP_SEPARATION_Q03_Z5, abs=0.01)
    # Mirror images about the load, up to the open-sided lattice's asymmetry at the walls
    # (measured: the pair's centre 8e-6 λ off the load).
    assert peaks.centre == pytest.approx(out.load_centre, abs=1e-3)
    # Both peaks stand far above the counting threshold: the dip is 34 % of the maximum.
    assert np.min(peaks.prominences) > 20 * pp.PROMINENCE_FRACTION * peaks.maximum


def test_isotropic_state_q1_has_one_peak_at_every_depth(outputs):
    out = outputs[1.0]
    rows = [r for r in pp.plane_peaks(out, reach=REACH) if r.depth <= 2 / 3 * out.bottom]
    counts = [r.peaks.count for r in rows]
    assert counts == [1] * len(rows), counts
    # Under the load: the open-sided lattice is mirror-symmetric only to the walls' small
    # response (1e-6 - 1e-2 of the peak, README), which moves the top by < 0.01 λ here.
    offsets = [abs(r.peaks.positions[0] - out.load_centre) for r in rows]
    assert max(offsets) < 0.01, offsets


def test_double_peak_job_end_to_end(tmp_path):
    out = tmp_path / "map"
    env = dict(os.environ, **MPI_ENV)
    r = subprocess.run([sys.executable, ROOT / "jobs" / "double_peak", "--q", "0.3", "1",
                        "--families", "B", "--width", "16", "--depth", "8", "--deep-q",
                        "--nonlinear-q", "--fine", "--np", "2", "--out", out],
                       capture_output=True, text=True, timeout=600, env=env, cwd=ROOT)
    assert r.returncode == 0, r.stdout + r.stderr
    result = json.loads((out / "double_peak.json").read_text())
    runs = {s["q"]: s for s in result["runs"]}
    assert sorted(runs) == [0.3, 1.0]
    assert runs[0.3]["split_depth"] == pytest.approx(3.29, abs=0.05)     # the map's, 120 × 60
    assert runs[1.0]["split_depth"] is None and runs[1.0]["intervals"][0][2] == 1
    assert [c["rows_count_differs"] for c in result["checks"]] == [[], []]   # 16×8 vs 32×16
    rows = list(csv.DictReader(open(out / "double_peak.csv")))
    assert {(row["q"], row["z"], row["peaks"]) for row in rows} == {("0.3", "5.0", "2"),
                                                                    ("1.0", "5.0", "1")}
    assert "| B | 0.3 | lin | 16 × 8, 0.5 |" in (out / "double_peak.md").read_text()
    for name in ("double_peak.png", "double_peak_profiles.png"):
        assert (out / name).stat().st_size > 10_000
    # The folder guard of the other jobs/ scripts.
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "keep.txt").write_text("mine")
    r = subprocess.run([sys.executable, ROOT / "jobs" / "double_peak", "--out", foreign],
                       capture_output=True, text=True, timeout=60, env=env, cwd=ROOT)
    assert r.returncode != 0 and "not empty" in r.stderr
    assert (foreign / "keep.txt").read_text() == "mine"
