"""The packaged domain rule (``fcm-bench domain``'s table) and the jobs that use it.

The study itself runs in tests/test_bench.py (quick plan); here: the packaged full-size table is
complete and self-consistent, the rule's scaling with depth, and the paper scenes meet it.
"""
from __future__ import annotations

import csv

import pytest

from conftest import ROOT
from fcm_petsc.scene import domain_rule
from fcm_petsc.scene import load_scene


def test_packaged_rule_covers_every_plane_and_tolerance_and_keeps_its_claims():
    rows = domain_rule.rows()
    planes = sorted({r["plane"] for r in rows})
    assert planes == [4.0, 8.0, 16.0]
    for kind in ("plane", "layer"):
        for z in planes:
            for tol in (0.01, 0.001):
                found = [r for r in rows if (r["kind"], r["plane"], r["tolerance"]) == (kind, z, tol)]
                assert len(found) == 1, (kind, z, tol)
    for r in rows:
        if not r["reached"]:
            continue
        # the three measured errors added: the rule's bound, within the tolerance by selection
        assert r["bound"] <= r["tolerance"]
        if r["kind"] == "plane":
            # and the box solved afterwards met it against the best estimate of the answer
            assert r["verified"] <= r["tolerance"], r
            assert r["depth"] >= r["plane"]
    # both tolerances are reached on every plane, inside the layer and at layer bases (0.1 %
    # at z = 4, 8 since the spacing series has an h = 0.0625 level)
    assert all(r["reached"] for r in rows)


def test_boxes_scale_with_depth_beyond_the_measured_planes(tmp_path):
    table = tmp_path / "rule.csv"
    fields = ["kind", "plane", "tolerance", "reached", "width", "depth", "spacing", "bound",
              "width_over_z", "verified"]
    with open(table, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerow(dict(kind="plane", plane=4, tolerance=0.01, reached=True, width=24, depth=12,
                        spacing=0.5, bound=0.008, width_over_z=6, verified=0.007))
        w.writerow(dict(kind="plane", plane=16, tolerance=0.01, reached=True, width=96, depth=48,
                        spacing=0.5, bound=0.009, width_over_z=6, verified=0.008))
        w.writerow(dict(kind="layer", plane=16, tolerance=0.01, reached=True, width=128, depth=16,
                        spacing=0.5, bound=0.009, width_over_z=8))
        w.writerow(dict(kind="plane", plane=16, tolerance=0.001, reached=False))
    assert domain_rule.plane_box(3, 0.01, table).width == 24       # the shallowest plane >= 3
    assert domain_rule.plane_box(10, 0.01, table).width == 96      # the next measured one
    box = domain_rule.plane_box(200, 0.01, table)                  # scaled from z = 16
    assert (box.width, box.depth, box.spacing, box.plane) == (1200, 600, 0.5, 16)
    assert domain_rule.layer_box(100, 0.01, table).width == 800
    assert domain_rule.layer_box(4, 0.01, table).width == 128      # never below the measured box
    with pytest.raises(domain_rule.RuleNotMeasured, match="tolerance 0.001"):
        domain_rule.plane_box(8, 0.001, table)


def test_estimate_adds_the_measured_errors_and_refuses_boxes_smaller_than_measured():
    # 96 x 32 at h = 0.5 on z = 16 is a measured box of every series: width 96 -> 0.139 %,
    # depth 32 -> 0.0725 %, spacing 0.5 -> 0.367 % (docs/domain-rule.md); their sum exactly
    rows = {(r["series"], r["width"], r["depth"], r["spacing"]): r
            for r in domain_rule.rows(domain_rule.ERRORS_FILE)}
    expected = (rows[("width", 96.0, 128.0, 0.5)]["err_z16"]
                + rows[("depth", 256.0, 32.0, 0.5)]["err_z16"]
                + rows[("spacing", 64.0, 32.0, 0.5)]["err_z16"])
    assert domain_rule.estimate(96, 32, 0.5, 16) == pytest.approx(expected, rel=1e-12)
    # a larger box or a finer spacing never estimates a larger error
    assert domain_rule.estimate(128, 48, 0.25, 16) < domain_rule.estimate(96, 32, 0.5, 16)
    assert domain_rule.estimate(16, 32, 0.5, 16) == float("inf")        # narrower than measured
    assert domain_rule.estimate(96, 32, 2.0, 16) == float("inf")        # coarser than measured
    # the rule's own boxes are within their tolerance by the estimate as well
    for z in (4.0, 8.0, 16.0):
        box = domain_rule.plane_box(z, 0.01)
        assert domain_rule.estimate(box.width, box.depth, box.spacing, z) <= 0.01
        layer = domain_rule.layer_box(z, 0.01)
        assert domain_rule.estimate(layer.width, z, layer.spacing, z, base=True) <= 0.01


def test_paper_scenes_meet_the_rule_on_their_analysed_planes():
    # jobs/paper analyses the normal-load response down to z = 16 (Fig. 1); its
    # summary reports this bound
    for name in ("normal.toml",):           # (the rule is measured on the traction surface)
        sc = load_scene(ROOT / "jobs" / "scenes" / "paper" / name)
        bound = domain_rule.estimate(sc.domain.width, sc.domain.depth, sc.domain.spacing, 16.0)
        assert bound <= 0.01, (name, bound)
