"""fcm-post on Monte-Carlo files: read as continuum files are (responses, widths, force
balance), error bands, widths with standard errors, force distributions, and the comparison
with a continuum file of the same scene in units of the standard error."""
from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from mpi4py import MPI

import fcm_petsc
import postprocess as pp
from conftest import section_paths
from postprocess import montecarlo as pmc
from fcm_petsc.montecarlo.runner import run
from fcm_petsc.scene import parse_scene

SCENE = """[domain]
width = 2.0
depth = 1.0
spacing = 0.25
surface = "inflow"

[model]
effects = ["splitting"]
background = "zero"

[numerics]
scheme = "explicit"

[[loads]]
x = 1.0
force = 1.0
angle = 90.0
width = 0.25

[monte_carlo]
omega = 20
realisations = 6
seed = 12
steps = 2400
batches = 8
planes = [0.4, 0.65]
"""


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A subcritical splitting box: its Monte-Carlo file (the mean is the explicit scheme's
    solution exactly) and fcm-run's explicit and first-order files."""
    d = tmp_path_factory.mktemp("mcpost")
    scene = parse_scene(SCENE)
    run(scene, d / "mc.h5", comm=MPI.COMM_SELF, log=lambda line: None)
    fcm_petsc.run(scene, d / "explicit.h5", log=lambda line: None)
    fcm_petsc.run(parse_scene(SCENE.replace('"explicit"', '"first-order"')), d / "first.h5",
                  log=lambda line: None)
    return d


def test_a_monte_carlo_file_reads_as_a_continuum_file(files):
    out = pp.read_output(files / "mc.h5")
    assert out.solver["converged"] and out.solver["reason"] == "MONTE_CARLO_STATIONARY"
    profile = pp.horizontal_response(out, 0.5)
    assert np.all(np.isfinite(profile.response))
    assert pp.force_balance(out).normal.size == out.nz
    assert pmc.is_monte_carlo(files / "mc.h5") and not pmc.is_monte_carlo(files / "explicit.h5")
    with pytest.raises(pp.OutputFileError, match="not a Monte-Carlo file"):
        pmc.read_monte_carlo(files / "explicit.h5")


def test_against_the_scheme_it_obeys_the_differences_are_noise(files):
    """Against its own explicit solution the σ_zz differences are noise in units of the
    standard error: the largest |z| within the Šidák bound (false-failure rate 1e-3, a
    conservative bound since neighbouring nodes are positively correlated) and the box-mean
    difference within 4 of its standard errors (Student's t with R·B − 1 = 47 degrees of
    freedom: false-failure rate 2e-4).  χ²/dof is reported but not bounded: over 12 seeds it
    was 1.09 ± 0.57, the nodes being strongly correlated.  The first-order solution is far
    outside."""
    from fcm_petsc.montecarlo.stats import sidak_bound
    mc = pmc.read_monte_carlo(files / "mc.h5")
    same = pmc.compare(mc, pp.read_output(files / "explicit.h5"))
    other = pmc.compare(mc, pp.read_output(files / "first.h5"))
    n = int(np.isfinite(same.z).sum())
    bound = sidak_bound(n, mc.attrs["realisations"] * mc.attrs["batches"] - 1, 1e-3)
    assert same.max_z < bound
    assert abs(same.bias) < 4 * same.bias_se
    assert other.max_z > 5 * bound


def test_bands_widths_and_force_distributions(files):
    mc = pmc.read_monte_carlo(files / "mc.h5")
    band = pmc.response_band(mc, 0.5)
    assert band.se.shape == band.response.shape and np.all(band.se[band.response > 0] > 0)
    width, se = pmc.width_with_error(mc, 0.5)
    assert np.isfinite(width) and 0 < se < 0.1 * width
    cont = pp.read_output(files / "explicit.h5")
    exact = pp.profile_stats(*(lambda p: (p.coord, p.response))(pp.horizontal_response(cont, 0.5)),
                             pp.SAMPLES_PER_SPACING).fwhm
    assert abs(width - exact) < 4 * se             # 4 SE: false-failure rate 6e-5 if normal
    d = pmc.force_distribution(mc, 0)
    assert math.isclose(np.sum(d.density * np.diff(d.v)[0]), 1.0, rel_tol=1e-9)
    assert d.mean_count > 0 and d.variance > 0
    # chain numbers are close to Poisson: the variance of v = f/<f> is about 1/<N>
    assert 0.5 < d.variance * d.mean_count < 3.0


def test_fcm_post_draws_bands_and_compares(files, tmp_path):
    """fcm-post with a Monte-Carlo file and a continuum file of the same scene: exit 0, the
    Monte-Carlo part of summary.json, the band and force figures."""
    done = subprocess.run([sys.executable, "-m", "postprocess", files / "mc.h5",
                           files / "explicit.h5", "--out", tmp_path, "--depths", "0.3", "0.6"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    part = summary["monte_carlo"]
    assert "mc" in part["files"] and part["comparisons"][0]["continuum"] == "explicit"
    assert (tmp_path / "mc_bands.png").exists() and (tmp_path / "mc_forces.png").exists()
    assert "against explicit" in done.stdout
    from postprocess.reference import MONTE_CARLO_KEYS, MONTE_CARLO_OPAQUE
    written = section_paths(part, "monte_carlo", labelled={"monte_carlo.files"},
                            opaque=MONTE_CARLO_OPAQUE)
    documented = {k for k, _ in MONTE_CARLO_KEYS} | {"monte_carlo"}
    lists = {k + "[]" for k in documented}
    assert written - lists - {"monte_carlo.files.<label>"} == documented, \
        "the monte_carlo section and postprocess/reference.py's MONTE_CARLO_KEYS differ"
