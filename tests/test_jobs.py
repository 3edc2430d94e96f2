"""The paper's response-function claims, held on small scenes, and the jobs/ scripts end to end.

Small versions of the jobs/paper experiments (spacing 0.5, a few tens of thousands of unknowns
each, isotropic background, traction surface): the normal load's bell (symmetric, single-peaked,
width linear in depth), the 60-degree load's asymmetry on planes normal to the force (one sign,
larger than its two-grid discretisation error), superposition (close pair versus far pair), and
jobs/depth_study, jobs/slurm/fcm.sbatch and jobs/paper's folder guard.  Measured numbers are
printed (pytest -s) and carried in the assert messages.
"""
from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import postprocess as pp
from conftest import MPI_ENV, ROOT, fcm_run, scene_text

JOBS = ROOT / "jobs"


def solve(directory: Path, name: str, expect: int = 0, nprocs: int = 1, **scene) -> pp.OutputFile:
    path = directory / f"{name}.toml"
    path.write_text(scene_text(**scene))
    result = fcm_run([path, "-o", directory / f"{name}.h5"], nprocs=nprocs)
    assert result.returncode == expect, result.stderr
    return pp.read_output(directory / f"{name}.h5")


def stats(profile: pp.Profile) -> pp.ProfileStats:
    return pp.profile_stats(profile.coord, profile.response, pp.SAMPLES_PER_SPACING)


def mirror_asymmetry(profile: pp.Profile, centre: float, reach: float) -> float:
    """max |f(c + s) − f(c − s)| over |s| ≤ reach, relative to max f."""
    s = profile.coord - centre
    keep = np.abs(s) <= min(reach, abs(s[0]), abs(s[-1]))
    mirrored = np.interp(-s[keep], s, profile.response)
    return float(np.max(np.abs(profile.response[keep] - mirrored)) / np.max(profile.response))


# --- normal load -----------------------------------------------------------------------------
# 60 x 16 λ, load at the centre: the walls are 30 λ away, so at the analysed depths z ≤ 9 the
# response at the walls stays below 5 % of the peak (it reaches 12 % at z = 10 in a 40-wide
# domain), and z ≤ 9 is in the upper 60 % of the depth.
NORMAL = dict(width=60.0, depth=16.0, spacing=0.5, loads=((30.0, 1.0, 90.0, 1.0),))
NORMAL_DEPTHS = [3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]


@pytest.fixture(scope="module")
def normal(tmp_path_factory):
    return solve(tmp_path_factory.mktemp("normal"), "normal", **NORMAL)


@pytest.fixture(scope="module")
def normal_periodic_linear(tmp_path_factory):
    # Periodic sides make the lattice mirror-symmetric about the load (open sides do not: odd
    # rows run from h/2 to width + h/2).  Linearised, because the nonlinear traction problem on
    # a periodic slab has no solution (load continuation stalls at 57 % of a force-1 load).
    # Force 0.1 keeps P_bg + p positive (force 1 would give min density -1.1: exit 3).
    return solve(tmp_path_factory.mktemp("periodic"), "periodic", width=40.0, depth=20.0,
                 spacing=0.5, lateral="periodic", linearize=True, loads=((20.0, 0.1, 90.0, 1.0),))


def test_normal_response_mirror_symmetric_to_solver_tolerance(normal_periodic_linear):
    out = normal_periodic_linear
    worst = max(mirror_asymmetry(pp.horizontal_response(out, z), 20.0, 20.0)
                for z in NORMAL_DEPTHS)
    print(f"\nperiodic linearised normal load: max mirror asymmetry / peak = {worst:.2e}")
    # KSP relative tolerance 1e-12 (linear defaults): the mirror images agree to round-off.
    assert worst < 1e-10, f"mirror asymmetry {worst:.3e} of the peak"


def test_normal_response_mirror_symmetric_near_the_load(normal):
    # Open sides: the lattice is not mirror-symmetric at the walls (odd rows shifted by h/2), so
    # the walls' small response differs left and right.  Within |x − x0| ≤ 2z of the load the
    # measured asymmetry is 3e-6 (z = 3) to 2e-4 (z = 9) of the peak; bound it at 1e-3.
    values = {z: mirror_asymmetry(pp.horizontal_response(normal, z), 30.0, 2 * z)
              for z in NORMAL_DEPTHS}
    print("\nopen sides, mirror asymmetry within 2z: "
          + ", ".join(f"z {z:g}: {a:.1e}" for z, a in values.items()))
    assert max(values.values()) < 1e-3, values


def test_normal_response_single_peaked_at_the_load(normal):
    for z in NORMAL_DEPTHS:
        p = pp.horizontal_response(normal, z)
        f = p.response
        m = int(np.argmax(f))
        # Everything above 5 % of the peak is one interval, rising to the peak, then falling.
        above = np.flatnonzero(f >= 0.05 * f[m])
        assert above[-1] - above[0] + 1 == above.size, f"z {z}: response above 5 % not contiguous"
        rise, fall = np.diff(f[above[0]:m + 1]), np.diff(f[m:above[-1] + 1])
        assert np.all(rise > 0) and np.all(fall < 0), f"z {z}: more than one peak"
        # The peak sits on the load (the lattice puts a node there; wall asymmetry ~1e-4).
        assert abs(stats(p).position - 30.0) < 0.01, f"z {z}: peak at {stats(p).position}"
        assert f[0] < 0.05 * f[m] and f[-1] < 0.05 * f[m], f"z {z}: walls not clear"


def test_normal_width_at_half_maximum_linear_in_depth(normal):
    series = pp.width_series([pp.horizontal_response(normal, z) for z in NORMAL_DEPTHS])
    fit = series.fit
    message = (f"FCM width at half max = {fit.slope:.4f} z {fit.intercept:+.4f} (R² {fit.r2:.5f}) "
               f"over z = {NORMAL_DEPTHS[0]:g}..{NORMAL_DEPTHS[-1]:g}; Flamant slope "
               f"{series.elastic_fit.slope:.4f} (exact {pp.FLAMANT_WIDTH_FACTOR:.4f})")
    print("\n" + message)
    # measured R² 0.99904 (slope 0.888): linear to well within the 0.5 % of 1 - R² allowed
    assert fit.r2 >= 0.995, message
    assert fit.slope > 0, message


# --- 60-degree load ----------------------------------------------------------------------------
# 48 x 24 λ, load at x = 16: the planes normal to the force at d ≤ 8 have their centres at depth
# ≤ 7 and their 5 %-windows clear of the walls and the bottom.  Two grids for the error.
TILTED = dict(width=48.0, depth=24.0, loads=((16.0, 1.0, 60.0, 1.0),))
TILT_DISTANCES = [2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]
TILT_DEPTHS = [1.0, 2.0, 4.0, 6.0, 8.0, 10.0]


@pytest.fixture(scope="module")
def tilted(tmp_path_factory):
    directory = tmp_path_factory.mktemp("tilted")
    return {h: solve(directory, f"tilted_{h:g}", spacing=h, **TILTED) for h in (0.5, 0.25)}


def _plane_asymmetry(tilted, measure):
    fine = [measure(stats(pp.force_plane_response(tilted[0.25], d))) for d in TILT_DISTANCES]
    coarse = [measure(stats(pp.force_plane_response(tilted[0.5], d))) for d in TILT_DISTANCES]
    return np.array(fine), np.abs(np.array(fine) - np.array(coarse))


def test_tilted_peak_moves_towards_plus_x_with_depth(tilted):
    positions = [stats(pp.horizontal_response(tilted[0.25], z)).position - 16.0
                 for z in TILT_DEPTHS]
    message = "peak x − x0 on horizontal planes: " + ", ".join(
        f"z {z:g}: {p:+.3f}" for z, p in zip(TILT_DEPTHS, positions))
    print("\n" + message)
    assert np.all(np.diff(positions) > 0), message
    # measured +0.44 at z = 1 to +3.14 at z = 10: the shift at z = 10 is several spacings
    # (h = 0.25), not a sub-node wobble of the peak fit
    assert positions[-1] > 1.0, message


def _report(name, values, errors):
    message = f"{name} on planes normal to the 60° force (h 0.25, error = |h 0.25 − h 0.5|): " + \
        ", ".join(f"d {d:g}: {v:+.4f} ± {e:.4f}" for d, v, e in zip(TILT_DISTANCES, values, errors))
    print("\n" + message)
    return message


def test_tilted_half_width_asymmetry_one_sign_beyond_its_error(tilted):
    values, errors = _plane_asymmetry(tilted, lambda s: s.left - s.right)
    message = _report("left − right half-width", values, errors)
    assert np.all(values > 0) or np.all(values < 0), message
    assert np.all(np.abs(values) > errors), message


@pytest.mark.xfail(strict=True, reason=(
    "measured: the skewness changes sign near d = 7 here (-0.279 at d 2, -0.0001 ± 0.0063 at d 7, "
    "+0.009 at d 8; near d = 11 in the 96 x 48 paper domain), and at the crossing it is not "
    "larger than its two-grid error; the left - right half-width asymmetry does hold"))
def test_tilted_skewness_one_sign_beyond_its_error(tilted):
    values, errors = _plane_asymmetry(tilted, lambda s: s.skewness)
    message = _report("skewness", values, errors)
    assert np.all(values > 0) or np.all(values < 0), message
    assert np.all(np.abs(values) > errors), message


# --- superposition ---------------------------------------------------------------------------
# The jobs/paper pairs (jobs/scenes/paper/pair_*.toml) in a shallower domain, 64 x 12 λ (16 in
# jobs/paper), spacing 0.5, force 0.1 per load (force 1 each gives negative densities at the top
# corners); close: 3 λ apart; far: 32 λ apart, 16 λ from the walls.  Depths 2..6: the far
# responses are separated by more than four widths at half maximum there.  Measured: close 3.2,
# 3.9, 3.3 %, far 0.34, 0.58, 0.76 % (64 x 16: close 3.1-4.6 %, far 0.7-1.5 %, 1.9 % at z = 8).
PAIR = dict(width=64.0, depth=12.0, spacing=0.5)
PAIR_LOADS = {"close": (30.5, 33.5), "far": (16.0, 48.0)}
PAIR_DEPTHS = [2.0, 4.0, 6.0]
FAR_TOLERANCE = 0.02   # max|joint − sum| / max|joint| for the far pair, at every analysed depth


def _pair_runs(directory, linearize, geometry=PAIR, loads=PAIR_LOADS):
    runs = {}
    for key, xs in loads.items():
        joint = solve(directory, f"{key}_joint", linearize=linearize,
                      loads=tuple((x, 0.1, 90.0, 1.0) for x in xs), **geometry)
        singles = [solve(directory, f"{key}_{n}", linearize=linearize,
                         loads=((x, 0.1, 90.0, 1.0),), **geometry) for n, x in enumerate(xs)]
        runs[key] = pp.superposition(joint, singles, PAIR_DEPTHS)
    return runs


@pytest.fixture(scope="module")
def pairs(tmp_path_factory):
    return _pair_runs(tmp_path_factory.mktemp("pairs"), linearize=False)


def test_superposition_close_pair_deviates_clearly_more_than_far_pair(pairs):
    close = [c.ratio for c in pairs["close"]]
    far = [c.ratio for c in pairs["far"]]
    message = "max|joint − sum| / max|joint|: " + ", ".join(
        f"z {z:g}: close {100 * a:.2f} %, far {100 * b:.2f} %" for z, a, b in zip(PAIR_DEPTHS,
                                                                                  close, far))
    print("\n" + message)
    # "Clearly": at least twice the far pair's deviation at every depth, and above 1 %.
    assert all(a > 2 * b for a, b in zip(close, far)), message
    assert min(close) > 0.01, message


def test_superposition_far_pair_within_tolerance(pairs):
    far = [c.ratio for c in pairs["far"]]
    message = f"far pair: max|joint − sum| / max|joint| = " + ", ".join(
        f"{100 * r:.2f} %" for r in far) + f" (tolerance {100 * FAR_TOLERANCE:g} %)"
    print("\n" + message)
    assert max(far) <= FAR_TOLERANCE, message


def test_superposition_exact_when_linearised(tmp_path):
    # Control: the linearised model is linear in the loads, so the same comparison must give
    # round-off; this is what makes the nonlinear deviations above a property of the model.
    runs = _pair_runs(tmp_path, linearize=True, geometry=dict(width=32.0, depth=8.0, spacing=0.5),
                      loads={"close": (14.5, 17.5), "far": (8.0, 24.0)})
    worst = max(c.ratio for checks in runs.values() for c in checks)
    # linear solves to ksp_rtol 1e-12: superposition holds to that times the condition
    # number (measured 7.7e-14 of the joint response)
    assert worst < 1e-9, f"linearised pairs deviate by {worst:.2e}"


# --- jobs/ scripts -----------------------------------------------------------------------------

def _script(*args, timeout=300, env=None):
    return subprocess.run([sys.executable, *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=dict(os.environ, **MPI_ENV, **(env or {})),
                          cwd=ROOT)


def test_depth_study_runs_end_to_end_and_writes_table_and_figure(tmp_path):
    out = tmp_path / "depth"
    r = _script(JOBS / "depth_study", "--depths", "2", "4", "--spacing", "0.5", "--out", out,
                "--np", "2")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "[2/2] H = 4" in r.stdout
    rows = list(csv.DictReader(open(out / "depth_study.csv")))
    assert [round(float(row["H"])) for row in rows] == [2, 4]
    # no --aspect: the domain rule's width for the base of a layer to 1 % (8 H at H = 4)
    from fcm_petsc.scene import domain_rule
    aspect = domain_rule.layer_box(4.0, 0.01).width / 4.0
    assert "the domain rule's for the base of a layer to 0.01" in r.stdout
    assert [float(row["width"]) for row in rows] == [2 * aspect, 4 * aspect]
    widths = [float(row["base_fwhm"]) for row in rows]
    peaks = [float(row["base_peak"]) for row in rows]
    assert 0 < widths[0] < widths[1] and peaks[0] > peaks[1] > 0, rows
    table = (out / "depth_study.md").read_text()
    assert "| H [λ] |" in table and "base width ∝ H^" in table and "| 4 | 3.897 |" in table
    assert (out / "depth_study.png").stat().st_size > 10_000
    # The cluster path: one sbatch per rung through the template, then a collecting job.
    r = _script(JOBS / "depth_study", "--depths", "25", "50", "--out", out, "--submit",
                "--dry-run", "--sbatch-args=--account=demo")
    assert r.returncode == 0, r.stderr
    lines = [line for line in r.stdout.splitlines() if line.startswith("sbatch")]
    assert len(lines) == 3 and all("--account=demo" in line for line in lines)
    assert all("fcm.sbatch" in line for line in lines[:2])
    assert "--dependency=afterany:" in lines[2] and "--collect-only" in lines[2]


def test_deep_response_sets_ladders_side_by_side_with_local_exponents(tmp_path):
    out = tmp_path / "deep"
    # ladders: both models at h = 0.5, 1 and 1.5 times the rule's width (6 H at H = 8), force
    # 0.5; 12,000 unknowns leave the 9 H ladders one rung each: left out
    r = _script(JOBS / "deep_response", "--depths", "4", "8", "--spacings", "0.5", "--widths",
                "1", "1.5", "--max-unknowns", "12000", "--load", "0.5", "--out", out)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "nonlinear_h0p5_w9_F0p5: left out" in r.stdout, r.stdout
    assert "linearised_h0p5_w9_F0p5: left out" in r.stdout
    rows = list(csv.DictReader(open(out / "deep_response.csv")))
    assert sorted({row["ladder"] for row in rows}) == ["linearised_h0p5_w6_F0p5",
                                                       "nonlinear_h0p5_w6_F0p5"]
    for row in rows:
        # peaks per unit force: p.H/F near Flamant's 2/pi (measured 0.69-1.0 for these
        # layers); the unnormalised p.H of force 0.5 would be half of that
        assert float(row["load"]) == 0.5
        assert 0.6 < float(row["base_peak_times_H"]) < 1.2, row
    for row in rows:
        first = float(row["H"]) < 5
        assert (row["exp_base_fwhm"] == "nan") == first
        if not first:        # the response widens and weakens with depth
            assert 0 < float(row["exp_base_fwhm"]) < 1.5 and -1.5 < float(row["exp_base_peak"]) < 0
    table = (out / "deep_response.md").read_text()
    assert "| 4 → 8 |" in table and "Flamant" in table
    assert (out / "deep_response.png").stat().st_size > 10_000


def test_sbatch_template_runs_with_mpirun_and_passes_exit_status(tmp_path):
    scene = tmp_path / "tiny.toml"
    scene.write_text(scene_text(width=6.0, depth=3.0, spacing=0.5, loads=((3.0, 0.5, 90.0, 1.0),)))
    env = {"FCM_LAUNCHER": "mpirun", "FCM_NTASKS": "2", "FCM_PYTHON": sys.executable}
    run = lambda *a: subprocess.run(["bash", str(JOBS / "slurm" / "fcm.sbatch"), *map(str, a)],
                                    capture_output=True, text=True, timeout=120, cwd=ROOT,
                                    env=dict(os.environ, **MPI_ENV, **env))
    r = run(scene, tmp_path / "tiny.h5", "-snes_rtol", "1e-9")
    assert r.returncode == 0, r.stdout + r.stderr
    assert pp.read_output(tmp_path / "tiny.h5").provenance["mpi_size"] == 2
    assert "snes_rtol 1e-9" in pp.read_output(tmp_path / "tiny.h5").provenance["petsc_options"]
    r = run(scene, tmp_path / "tiny.h5")        # exists, no FCM_OVERWRITE: fcm-run refuses
    assert r.returncode == 2 and "exists" in r.stderr, r.stdout + r.stderr
    r = run(scene)
    assert r.returncode == 2 and "usage" in r.stderr


def test_paper_script_refuses_a_folder_it_did_not_make(tmp_path):
    keep = tmp_path / "mine.txt"
    keep.write_text("user data")
    r = _script(JOBS / "paper", "--out", tmp_path, timeout=60)
    assert r.returncode != 0 and "not empty" in r.stderr + r.stdout
    assert keep.read_text() == "user data" and sorted(os.listdir(tmp_path)) == ["mine.txt"]
