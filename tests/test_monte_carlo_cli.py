"""fcm-mc as a user meets it: the [monte_carlo] table, what is refused before anything runs
(one line, exit 2), no stationary state (exit 3, nothing written), the options, the file's
contents, fcm-run reading the same scene, and the small statistics the checks use."""
from __future__ import annotations

import math
import os
import re
import subprocess
import sys
import tomllib

import h5py
import numpy as np
import pytest

from conftest import MPI_ENV, ROOT, fcm_run
from fcm_petsc.files import header
from fcm_petsc.montecarlo.realisation import halves_dof, halves_z
from fcm_petsc.montecarlo.stats import sidak_bound, t_central, t_quantile
from fcm_petsc.scene import SceneError, parse_scene, scene_from_dict
from fcm_petsc.scene.schema import MonteCarlo

SMALL = """[domain]
width = 2.0
depth = 1.0
spacing = 0.2
surface = "traction"

[model]
effects = ["splitting", "merging"]

[[loads]]
x = 1.0
force = 0.5
width = 0.5
"""
MC = "\n[monte_carlo]\nomega = 4\nrealisations = 2\nseed = 1\nsteps = 100\nbatches = 4\n"


def fcm_mc(args, cwd=None, nprocs=1) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "fcm_petsc.app.mc_cli", *map(str, args)]
    if nprocs > 1:
        cmd = ["mpirun", "-n", str(nprocs), *cmd]
    return subprocess.run(cmd, cwd=cwd, env=dict(os.environ, **MPI_ENV), capture_output=True,
                          text=True, timeout=300)


def one_error_line(done: subprocess.CompletedProcess, status: int, pattern: str) -> None:
    assert done.returncode == status, done.stderr
    lines = [line for line in done.stderr.splitlines() if line.startswith("fcm-mc:")]
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert re.search(pattern, lines[0]), lines[0]


@pytest.mark.parametrize("text, status, pattern", [
    (SMALL, 2, r"\[monte_carlo\]: fcm-mc needs this table"),
    (SMALL + MC + "omeg = 3\n", 2, r"omeg: unknown key \(did you mean omega\?\)"),
    (SMALL + MC.replace("steps = 100", "steps = 101"), 2, r"steps = 101: must be a multiple"),
    (SMALL.replace("spacing = 0.2", "spacing = 0.25") + MC, 2,
     r"spacing = 0.25: .*explicit scheme, unstable .* use spacing <= 0.2222"),
    (SMALL.replace("force = 0.5", "force = 3.0") + MC, 2,
     r"spacing = 0.2: the mean of the process grows .* unstable at this spacing"),
    (SMALL + "linearize = true\n" + MC, 2, "linearize"),
    (SMALL.replace("[model]\n", '[model]\nequations = "large-scale"\n') + MC, 2,
     r"equations = 'large-scale': fcm-mc samples the chains themselves"),
    (SMALL.replace('effects = ["splitting", "merging"]',
                   'effects = ["splitting"]\nbackground = "zero"') + MC, 2,
     r'surface = "traction": .* no process injects negative chains'),
    (SMALL.replace('effects = ["splitting", "merging"]',
                   'effects = ["splitting"]\nbackground = "zero"')
     .replace('surface = "traction"', 'surface = "inflow"')
     .replace("width = 2.0", "width = 4.0").replace("depth = 1.0", "depth = 2.0") + MC, 3,
     r"no stationary state: the mean of the process grows .*splitting alone multiplies"),
])
def test_refusals_are_one_line_and_write_nothing(tmp_path, text, status, pattern):
    """Each bad or unsampleable scene ends before any realisation with its status and one
    line naming the fix; no file, no partial file."""
    scene = tmp_path / "s.toml"
    scene.write_text(text)
    done = fcm_mc([scene, "-o", tmp_path / "out.h5"])
    one_error_line(done, status, pattern)
    assert not any(p.name.endswith(".h5") or ".partial" in p.name for p in tmp_path.iterdir())


def test_an_existing_output_is_kept_without_overwrite(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text(SMALL + MC)
    (tmp_path / "out.h5").write_text("not mine")
    one_error_line(fcm_mc([scene, "-o", tmp_path / "out.h5"]), 2, "exists; pass --overwrite")
    assert (tmp_path / "out.h5").read_text() == "not mine"


def test_options_replace_the_table_and_the_file_says_what_ran(tmp_path):
    """--omega gives a scene without [monte_carlo] one; the file is a complete output of the
    project's layout (header.check), records Ω, the seed and the realisations, and its stored
    scene holds the table as run."""
    scene = tmp_path / "s.toml"
    scene.write_text(SMALL)
    done = fcm_mc([scene, "-o", tmp_path / "o.h5", "--omega", "6", "--realisations", "3",
                   "--seed", "5"])
    assert done.returncode == 0, done.stderr
    assert "realisations done" in done.stdout and "left" in done.stdout
    with h5py.File(tmp_path / "o.h5", "r") as f:
        header.check(f)
        a = f["monte_carlo"].attrs
        assert (a["omega"], a["seed"], a["realisations"]) == (6.0, 5, 3)
        assert a["ledger_residual"] == 0 and bool(a["stationary"])
        stored = tomllib.loads(f.attrs["scene"])["monte_carlo"]
        assert stored["omega"] == 6.0 and stored["seed"] == 5
        assert f["P"].shape == f["monte_carlo/P_se"].shape
        assert np.all(f["monte_carlo/P_se"][()] > 0)
        assert f.attrs["complete"]
    assert (tmp_path / "o.json").exists() and (tmp_path / "o.xmf").exists()


def test_a_standard_error_target_stops_when_reached(tmp_path):
    """--standard-error: rounds of 4 realisations until the relative standard error of σ_zz
    below the load reaches the target (rank-count independent: the decision depends on the
    realisations only)."""
    scene = tmp_path / "s.toml"
    scene.write_text(SMALL + MC.replace("realisations = 2\n", "") + "planes = [0.5]\n")
    done = fcm_mc([scene, "-o", tmp_path / "o.h5", "--standard-error", "0.03"])
    assert done.returncode == 0, done.stderr
    with h5py.File(tmp_path / "o.h5", "r") as f:
        a = f["monte_carlo"].attrs
        assert a["standard_error_reached"] <= 0.03 and a["realisations"] % 4 == 0
        assert a["standard_error_target"] == 0.03


def test_fcm_run_reads_the_same_scene(tmp_path):
    """The table is fcm-mc's: fcm-run checks it, solves the scene as without it, and keeps it
    in the stored scene; the stored scene reads back equal."""
    scene = tmp_path / "s.toml"
    scene.write_text(SMALL + MC)
    assert fcm_run([scene, "-o", tmp_path / "c.h5"]).returncode == 0
    with h5py.File(tmp_path / "c.h5", "r") as f:
        stored, _ = header.read_scene(f.attrs["scene"])
    assert stored.monte_carlo == parse_scene(SMALL + MC).monte_carlo


def test_the_table_reads_back_and_the_docs_list_its_keys():
    """to_toml writes the table with every default, and it reads back equal; docs/scenes.md's
    [monte_carlo] rows name exactly the reader's keys and its defaults."""
    scene = parse_scene(SMALL + "\n[monte_carlo]\nomega = 2\n")
    assert parse_scene(scene.to_toml()) == scene
    mc = scene.monte_carlo
    assert (mc.realisations, mc.seed, mc.batches, mc.steps, mc.burn_in) == (8, 0, 10, "auto",
                                                                            "auto")
    assert mc.planes == tuple(round(f * (7 - 1) * 0.2 * math.sqrt(3) / 2, 6)
                              for f in (0.25, 0.5, 0.75))
    target = parse_scene(SMALL + "\n[monte_carlo]\nomega = 2\nstandard_error = 0.05\n")
    assert target.monte_carlo.realisations == 256
    rows = re.findall(r"^\| `\[monte_carlo\]` \| `([a-z_]+)` \| [^|]+ \| ([^|]+) \|",
                      (ROOT / "docs" / "scenes.md").read_text(), re.M)
    documented = {key: default.strip() for key, default in rows}
    assert set(documented) == set(MonteCarlo.__dataclass_fields__)
    assert documented["omega"] == "required"
    for key in ("realisations", "seed", "batches"):
        assert documented[key] == str(getattr(mc, key))
    for key in ("steps", "burn_in"):
        assert documented[key] == '`"auto"`'
    with pytest.raises(SceneError, match="omega: required key missing"):
        scene_from_dict({"domain": {"width": 2.0, "depth": 1.0, "spacing": 0.2},
                         "monte_carlo": {}})


# -- the statistics behind the checks ----------------------------------------------------------

def test_t_distribution_and_sidak_bounds():
    """Exact t tails against tabulated quantiles (t_9 and t_1 at 0.999 two-sided, t_2 at 0.95),
    and the Šidák bound of one test is the plain quantile."""
    assert abs(t_quantile(0.999, 9) - 4.780912585) < 1e-8
    assert abs(t_quantile(0.999, 1) - 636.6192488) < 1e-5
    assert abs(t_central(4.30265273, 2) - 0.95) < 1e-8
    assert abs(sidak_bound(1, 9, 1e-3) - 4.780912585) < 1e-8
    assert sidak_bound(100, 9, 1e-3) > sidak_bound(10, 9, 1e-3)


def test_halves_statistic_separates_stationary_from_drifting_series():
    """On stationary AR(1) series (correlation time 5 steps, batches of 50) the statistic
    exceeds the single-test bound for α = 0.01 in about 1 % of 400 series (here at most 3 %:
    binomial false-failure rate of this assertion below 1e-3); a drift of half the noise's spread
    over the run, or growth, is flagged."""
    rng = np.random.default_rng(8)
    steps, batch, phi = 4000, 50, math.exp(-1 / 5)
    bound = t_quantile(0.99, halves_dof(steps, batch))
    hits = 0
    for _ in range(400):
        e = rng.standard_normal(steps)
        x = np.empty(steps)
        x[0] = e[0]
        for t in range(1, steps):
            x[t] = phi * x[t - 1] + math.sqrt(1 - phi * phi) * e[t]
        hits += abs(halves_z(x, batch)) > bound
    assert hits <= 12
    t = np.arange(steps)
    assert abs(halves_z(rng.standard_normal(steps) + 0.5 * t / steps, batch)) > bound
    assert halves_z(np.exp(t / 400.0), batch) > 100
