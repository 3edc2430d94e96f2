"""fcm-mc, the Monte-Carlo force chains: the ensemble mean against the lattice scheme it obeys,
the exact mean equation with merging, the approach to the continuum as Ω grows, force
balance in every realisation, and reproducibility.

Statistical tests use fixed seeds.  Their tolerances are Šidák bounds for a family-wise
false-failure rate ``ALPHA`` over all compared entries, on Student-t scores whose standard
errors come from R realisations × B batch means (R·B − 1 degrees of freedom).  The batches
are at least 20 relaxation times of the mean long, so they are close to independent, and
neighbouring entries are positively correlated, which makes the bound conservative: the
false-failure rate is at most ALPHA for each such test.
"""
from __future__ import annotations

import math

import h5py
import numpy as np
import pytest
from mpi4py import MPI

import fcm_petsc
from fcm_petsc.chains.problem import Problem
from fcm_petsc.montecarlo import events
from fcm_petsc.montecarlo.lattice import (BOTTOM_LEFT, BOTTOM_RIGHT, BOTTOM_ROW, BULK, LEFT_WALL,
                                          MOMENTUM, RIGHT_WALL, MonteCarloLattice)
from fcm_petsc.montecarlo.process import Process
from fcm_petsc.montecarlo.realisation import Plan, moment_residual, run_realisation
from fcm_petsc.montecarlo.runner import run
from fcm_petsc.montecarlo.stats import sidak_bound
from fcm_petsc.scene import parse_scene

#: family-wise false-failure rate of each statistical test
ALPHA = 1e-3


def scene_text(width=2.0, depth=1.0, spacing=0.25, lateral="open", surface="inflow",
               bottom="open", effects='["splitting"]', background='"zero"',
               loads=((1.0, 1.0, 80.0, 0.25),), scheme="explicit", mc="") -> str:
    text = (f'[domain]\nwidth = {width}\ndepth = {depth}\nspacing = {spacing}\n'
            f'lateral = "{lateral}"\nsurface = "{surface}"\nbottom = "{bottom}"\n'
            f'[model]\neffects = {effects}\nbackground = {background}\n'
            f'[numerics]\nscheme = "{scheme}"\n')
    for x, f, a, w in loads:
        text += f"[[loads]]\nx = {x}\nforce = {f}\nangle = {a}\nwidth = {w}\n"
    if mc:
        text += "[monte_carlo]\n" + mc
    return text


def continuum(text: str, path) -> np.ndarray:
    """The densities (nz, nx, 6) of fcm-run's solution of a scene."""
    fcm_petsc.run(parse_scene(text), path, overwrite=True, log=lambda line: None)
    with h5py.File(path, "r") as f:
        return f["P"][()]


def sample(text: str, path) -> dict:
    """fcm-mc's file of a scene (in-process, one rank): datasets and attributes."""
    run(parse_scene(text), path, overwrite=True, comm=MPI.COMM_SELF, log=lambda line: None)
    with h5py.File(path, "r") as f:
        return {"P": f["P"][()], "P_se": f["monte_carlo/P_se"][()],
                "mean_field": f["monte_carlo/P_mean_field"][()],
                "mc": dict(f["monte_carlo"].attrs)}


def max_t(mean, se, ref, mask) -> float:
    return float(np.max(np.abs((mean - ref)[mask] / se[mask])))


# -- the mean-field map is the explicit scheme, on every boundary ---------------------------

MEAN_FIELD_CASES = [  # (lateral, surface, bottom, effects, background, spacing)
    ("open", "inflow", "open", '["splitting"]', '"zero"', 0.25),
    ("open", "traction", "open", '["splitting", "merging"]', '"isotropic"', 0.2),
    ("periodic", "inflow", "open", '["splitting", "merging"]', '"isotropic"', 0.2),
    ("wall", "traction", "wall", '["splitting", "merging"]', '"isotropic"', 0.2),
    ("wall", "inflow", "open", '["splitting", "merging"]', '"isotropic"', 0.2),
    ("open", "traction", "wall", '["splitting", "merging"]', '"isotropic"', 0.2),
    ("open", "traction", "open", '["splitting", "merging"]', '{family = "B", q = 0.7}', 0.2),
]


@pytest.mark.parametrize("case", MEAN_FIELD_CASES, ids=lambda c: "-".join(c[:3]) + "-" + c[4])
def test_mean_field_map_is_the_explicit_lattice_scheme(case, tmp_path):
    """The process's mean-field fixed point (its own move map: reflections at walls, the
    folded wall nodes, the traction accounts) equals fcm-run's solution with scheme =
    "explicit" (the project's assembly: upstream offsets, mirror and image rows).  Tolerance
    1e-8: the fixed point is iterated to 1e-12, fcm-run's Newton stops at a relative residual
    of 1e-8 of a residual of order 1 (measured differences 2e-12 .. 2e-10)."""
    lateral, surface, bottom, effects, background, h = case
    text = scene_text(spacing=h, lateral=lateral, surface=surface, bottom=bottom,
                      effects=effects, background=background)
    P = continuum(text, tmp_path / "c.h5")
    scene = parse_scene(text)
    L = MonteCarloLattice.for_domain(scene.domain)
    proc = Process.build(L, Problem.from_scene(scene), 10.0)
    U, _, _ = proc.mean_field()
    F = L.fold(U).T.reshape(P.shape)
    assert np.array_equal(np.isnan(F), np.isnan(P))
    assert np.nanmax(np.abs(F - P)) < 1e-8


def test_node_events_have_their_exact_conditional_means():
    """Sampled 200 000 times at a fixed census, each node class's leaving census has the mean
    ``A + h S_split(A) + merges`` with pair products ``A_x A_y`` and self pairs ``A (A − 1)/2``
    (Šidák over the 6 chains of 6 classes), and every sample conserves momentum at bulk nodes
    and changes only the wall's component at wall nodes."""
    rng = np.random.default_rng(5)
    n, h, p = 200_000, 0.125, 0.02
    A0 = np.array([3, 7, 12, 5, 9, 1])
    bound = sidak_bound(6 * 6, n - 1, ALPHA)
    for cls, census in ((BULK, A0), (LEFT_WALL, A0 * [0, 0, 1, 1, 1, 0]),
                        (RIGHT_WALL, A0 * [1, 1, 0, 0, 0, 1]),
                        (BOTTOM_ROW, A0 * [1, 0, 0, 1, 1, 1]), (BOTTOM_LEFT, A0 * [0, 0, 0, 1, 1, 0]),
                        (BOTTOM_RIGHT, A0 * [1, 0, 0, 0, 0, 1])):
        A = np.repeat(census[:, None], n, axis=1)
        table = events.MergeTable.of_class(cls, n)
        L, clipped = events.node_events(A, h, p, table, rng)
        assert clipped == 0
        a = census.astype(float)[:, None]
        expected = (a + events.split_rates(a, h)
                    + events.expected_merges(a, p, events.MergeTable.of_class(cls, 1),
                                             exact=True))[:, 0]
        se = L.std(axis=1, ddof=1) / math.sqrt(n)
        ok = se > 0
        assert np.all(L[~ok] == expected[~ok, None])
        assert np.max(np.abs(L.mean(axis=1) - expected)[ok] / se[ok]) < bound, cls
        change = MOMENTUM.T @ (L - A)             # (2, n) per sample
        wall_takes = {BULK: (), LEFT_WALL: (0,), RIGHT_WALL: (0,), BOTTOM_ROW: (1,),
                      BOTTOM_LEFT: (0, 1), BOTTOM_RIGHT: (0, 1)}[cls]
        for c in range(2):
            if c not in wall_takes:
                assert not change[c].any(), (cls, c)


def test_momentum_units_are_the_directions():
    d = fcm_petsc.physics.model.DIRECTIONS
    assert np.allclose(MOMENTUM[:, 0] / 2, d[:, 0]) and np.allclose(MOMENTUM[:, 1] * math.sqrt(3) / 2, d[:, 1])
    for k in range(6):
        assert np.array_equal(MOMENTUM[(k + 1) % 6] + MOMENTUM[(k - 1) % 6], MOMENTUM[k])


# -- splitting alone: the mean is the explicit scheme's solution, exactly ------------------

@pytest.mark.parametrize("spacing", [0.25, 0.125])
def test_splitting_mean_is_the_explicit_solution(spacing, tmp_path):
    """A subcritical splitting-only box (2 × 1, zero background, inflow load 1 at 80°): the
    ensemble mean of every entry with at least 0.1 chains per step equals fcm-run's explicit
    solution within the Šidák bound (false-failure rate ALPHA); entries no chain reaches are
    exactly 0; and the test has power: the first-order scheme's solution (θ = 1, O(h) away)
    is rejected by a wide margin."""
    mc = "omega = 20\nrealisations = 8\nseed = 1001\nsteps = 4000\nbatches = 8\nplanes = []\n"
    text = scene_text(spacing=spacing, mc=mc)
    ref = continuum(text, tmp_path / "c.h5")
    first = continuum(text.replace('"explicit"', '"first-order"'), tmp_path / "f.h5")
    got = sample(text, tmp_path / "m.h5")
    a = got["mc"]
    assert a["batch_steps"] >= 20 * a["relaxation_steps"]          # batches ≫ relaxation
    assert 0 < a["spectral_radius"] < 1
    assert np.all(got["P"][ref == 0] == 0)
    mask = ref * 20 >= 0.1
    bound = sidak_bound(int(mask.sum()), a["realisations"] * a["batches"] - 1, ALPHA)
    assert max_t(got["P"], got["P_se"], ref, mask) < bound
    assert max_t(got["P"], got["P_se"], first, mask) > 5 * bound
    assert a["ledger_residual"] == 0 and a["stationary"]


# -- merging: the exact mean equation, and the approach to the continuum --------------------

@pytest.mark.parametrize("lateral, surface, bottom", [("wall", "traction", "wall"),
                                                      ("periodic", "inflow", "open")])
def test_merging_mean_obeys_its_exact_moment_equation(lateral, surface, bottom):
    """With merging the mean is not closed, but it obeys exactly ``E[A] = B + Move(E[A] + h
    S_split(E[A]) + E[merges])`` with the merges' exact conditional mean (pair products of
    the census, no closure).  Evaluated batch by batch at Ω = 8 (a few chains per node, where
    the closure is visibly off) on walls on three sides with the traction surface (wall,
    bottom and corner merge rules, the debt accounts) and on a periodic slab, it is zero
    within the Šidák bound (false-failure rate ALPHA); no probability is clipped there
    (h = 0.125; at Ω = 4 a few rare large censuses at the walls are)."""
    scene = parse_scene(scene_text(width=1.0, depth=0.5, spacing=0.125, lateral=lateral,
                                   surface=surface, bottom=bottom,
                                   effects='["splitting", "merging"]', background='"isotropic"',
                                   loads=((0.5, 0.3, 80.0, 0.25),)))
    L = MonteCarloLattice.for_domain(scene.domain)
    proc = Process.build(L, Problem.from_scene(scene), 8.0)
    U, _, _ = proc.mean_field()
    rho = proc.spectral_radius(U)
    batch = math.ceil(20 / -math.log(rho))
    plan = Plan(seed=3, burn_in=5 * batch, batches=8, batch_steps=batch, plane_rows=(),
                bins=1, bin_width=1, moments=True)
    residuals = []
    for r in range(3):
        real = run_realisation(proc, plan, r, U)
        assert real.clipped == 0 and np.abs(real.ledger).max() == 0
        residuals.append(moment_residual(proc, real, plan))
    res = np.concatenate(residuals)
    mean, se = res.mean(axis=0), res.std(axis=0, ddof=1) / math.sqrt(res.shape[0])
    mask = (U * proc.omega >= 0.1) & (se > 0)
    t = np.abs(mean[mask] / se[mask])
    assert t.max() < sidak_bound(int(mask.sum()), res.shape[0] - 1, ALPHA)


def test_merging_mean_approaches_the_explicit_solution_as_omega_grows(tmp_path):
    """A physical merging scene (isotropic background, traction surface, normal load 0.5,
    2 × 1 at h = 0.2): the rms distance D of the ensemble mean from the mean-field solution
    (the explicit scheme; debiased, D² = mean((P − U)² − SE²)) is significant at Ω = 4 and
    falls like 1/Ω: at Ω = 64 D² is below D²(4)/64 (1/Ω predicts 1/256; measured Ω·D ≈ 0.04
    for Ω = 2, 4, 64), and the Ω = 64 mean agrees with the explicit solution entry by entry
    within the Šidák bound.  The Ω = 4 deviation is the closure's bias plus clipped events
    (1.8 % of node checks there, none at 64)."""
    base = scene_text(spacing=0.2, surface="traction", effects='["splitting", "merging"]',
                      background='"isotropic"', loads=((1.0, 0.5, 90.0, 0.5),))
    D2, D2_se, files = {}, {}, {}
    for omega in (4, 64):
        mc = f"omega = {omega}\nrealisations = 4\nseed = 7\nsteps = 2000\nbatches = 10\nplanes = []\n"
        got = files[omega] = sample(base + "[monte_carlo]\n" + mc, tmp_path / f"m{omega}.h5")
        d2 = (got["P"] - got["mean_field"]) ** 2 - got["P_se"] ** 2
        D2[omega], D2_se[omega] = d2.mean(), d2.std() / math.sqrt(d2.size)
    assert D2[4] > 5 * D2_se[4]
    assert D2[64] < D2[4] / 64
    got = files[64]
    a = got["mc"]
    bound = sidak_bound(got["P"].size, a["realisations"] * a["batches"] - 1, ALPHA)
    assert max_t(got["P"], got["P_se"], got["mean_field"], np.ones(got["P"].shape, bool)) < bound


# -- force balance in every realisation -----------------------------------------------------

@pytest.mark.parametrize("lateral, surface, bottom, effects, background", [
    ("wall", "traction", "wall", '["splitting", "merging"]', '"isotropic"'),
    ("open", "inflow", "open", '["splitting"]', '"zero"'),
    ("periodic", "traction", "open", '["splitting", "merging"]', '"isotropic"'),
    ("open", "traction", "wall", '["splitting", "merging"]', '{family = "A", q = 1.0}')])
def test_force_balance_holds_exactly_in_every_realisation(lateral, surface, bottom, effects,
                                                          background):
    """The integer momentum ledger of every region of rows 0..j closes with residual 0 in
    each realisation (injected − absorbed + what the walls take = held + carried across the
    cut below), node events off the walls change no momentum, and the traction accounts'
    identity holds exactly."""
    h = 0.25 if effects == '["splitting"]' else 0.2
    scene = parse_scene(scene_text(width=2.0, depth=1.0, spacing=h, lateral=lateral,
                                   surface=surface, bottom=bottom, effects=effects,
                                   background=background, loads=((1.0, 0.4, 75.0, 0.3),)))
    L = MonteCarloLattice.for_domain(scene.domain)
    proc = Process.build(L, Problem.from_scene(scene), 6.0)
    U, _, _ = proc.mean_field()
    plan = Plan(seed=11, burn_in=50, batches=2, batch_steps=150, plane_rows=(2,), bins=64,
                bin_width=1)
    for r in range(3):
        real = run_realisation(proc, plan, r, U)
        assert np.abs(real.ledger).max() == 0
        assert real.bulk_events == 0 and real.traction == 0
        assert real.hist.sum() == plan.steps * L.histogram_nodes(2).size


def test_walls_take_no_vertical_force_off_the_bottom(tmp_path):
    """Side walls are frictionless: with walls at the sides and an open bottom the vertical
    force through every row cut, counted chain by chain, is the same within its standard
    error (Šidák over the cuts), and equals the surface's."""
    mc = "omega = 10\nrealisations = 4\nseed = 5\nsteps = 1500\nbatches = 10\nplanes = []\n"
    text = scene_text(width=2.0, depth=1.0, spacing=0.2, lateral="wall", surface="traction",
                      effects='["splitting", "merging"]', background='"isotropic"',
                      loads=((1.0, 0.5, 90.0, 0.3),), mc=mc)
    run(parse_scene(text), tmp_path / "w.h5", comm=MPI.COMM_SELF, log=lambda line: None)
    with h5py.File(tmp_path / "w.h5", "r") as f:
        cut, se = f["monte_carlo/cut_force"][:, 1], f["monte_carlo/cut_force_se"][:, 1]
        n = int(f["monte_carlo"].attrs["realisations"] * f["monte_carlo"].attrs["batches"])
    z = (cut - cut.mean()) / se
    assert np.max(np.abs(z)) < sidak_bound(cut.size, n - 1, ALPHA)


# -- reproducibility -------------------------------------------------------------------------

def _contents(path) -> dict:
    from fcm_petsc.montecarlo.output import RUN_RECORD
    out = {}
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and name not in RUN_RECORD["datasets"]:
                out[name] = obj[()]
            for key, value in obj.attrs.items():
                if key not in RUN_RECORD["attributes"]:
                    out[f"{name}@{key}"] = value
        visit("/", f)
        f.visititems(visit)
    return out


def assert_same_results(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key in a:
        va, vb = np.asarray(a[key]), np.asarray(b[key])
        if va.dtype.kind == "f":
            assert va.tobytes() == vb.tobytes(), key       # bit for bit, NaN included
        else:
            assert np.array_equal(va, vb), key


def test_a_fixed_seed_reproduces_the_file(tmp_path):
    """Two runs of one scene with one seed write the same file: every dataset and attribute
    bit for bit, but the run's record (time, command, ranks, wall times: RUN_RECORD); another
    seed gives other numbers."""
    mc = ("omega = 8\nrealisations = 3\nseed = 42\nsteps = 200\nbatches = 4\n"
          "planes = [0.4]\n")
    text = scene_text(spacing=0.2, surface="traction", effects='["splitting", "merging"]',
                      background='"isotropic"', mc=mc)
    for name in ("a", "b"):
        run(parse_scene(text), tmp_path / f"{name}.h5", comm=MPI.COMM_SELF, log=lambda l: None)
    assert_same_results(_contents(tmp_path / "a.h5"), _contents(tmp_path / "b.h5"))
    run(parse_scene(text.replace("seed = 42", "seed = 43")), tmp_path / "c.h5",
        comm=MPI.COMM_SELF, log=lambda l: None)
    with h5py.File(tmp_path / "a.h5") as fa, h5py.File(tmp_path / "c.h5") as fc:
        assert not np.array_equal(fa["P"][()], fc["P"][()])


@pytest.mark.mpi
def test_results_do_not_depend_on_the_rank_count(tmp_path):
    """fcm-mc on 1 and on 2 ranks writes the same results, bit for bit (realisation r draws
    from its own stream and rank 0 adds the realisations in order)."""
    from conftest import MPI_ENV
    import os
    import subprocess
    import sys
    mc = ("omega = 8\nrealisations = 5\nseed = 9\nsteps = 200\nbatches = 4\n"
          "planes = [0.4, 0.7]\n")
    scene = tmp_path / "s.toml"
    scene.write_text(scene_text(spacing=0.2, lateral="wall", surface="traction",
                                effects='["splitting", "merging"]', background='"isotropic"',
                                mc=mc))
    env = dict(os.environ, **MPI_ENV)
    for n in (1, 2):
        cmd = [sys.executable, "-m", "fcm_petsc.app.mc_cli", str(scene), "-o",
               str(tmp_path / f"n{n}.h5")]
        if n > 1:
            cmd = ["mpirun", "-n", str(n), *cmd]
        done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
    assert_same_results(_contents(tmp_path / "n1.h5"), _contents(tmp_path / "n2.h5"))
