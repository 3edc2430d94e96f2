"""Hard cases: each converges to a physical solution with force balance, or stops with a
specific non-zero status and a message naming the problem.  Which one is part of the test.

Measured on 20 x 10 domains at spacing 0.5 (the outcomes, not timings, are asserted):
* traction surface: a normal load of force 10 (width 1) drives the free surface beside it to
  negative incoming densities (exit 3); at force 100 load continuation meets such a state on
  the way (at 10 % of the load) and stops there (exit 3, no file);
* inflow surface with the default (positive) scheme: forces 10, 100, 1000 converge,
  densities ≥ 0; the trapezoidal scheme turns negative at force 100 (h × loss rate ≫ 2
  under the load);
* backgrounds A and B with q = 2 (q > 1) are ill-posed with the traction surface (modes
  that carry no stress grow exponentially with depth; see fcm_petsc.verification.exact): continuation
  meets a negative state (below 1 % of the load for A).  With the inflow surface they are
  solved.
"""
import re

import h5py
import numpy as np
import pytest

from conftest import fcm_run
from fcm_petsc.physics import model

NORMAL = lambda x, f=1.0, w=1.0: (x, f, 90.0, w)   # noqa: E731


def outcome(write_scene, tmp_path, *args, nprocs=1, name="out", **scene):
    out = tmp_path / f"{name}.h5"
    r = fcm_run([write_scene(**scene), "-o", out, *args], nprocs=nprocs, timeout=900)
    attrs = None
    if out.exists():
        with h5py.File(out) as f:
            attrs = dict(f["solver"].attrs)
            attrs["row_force_z"] = f["solver/row_force_z"][...]
            attrs["row_force_x"] = f["solver/row_force_x"][...]
            attrs["P"] = f["P"][...]
    return r, attrs


# Row forces are conserved by the scheme up to a row sum of the residual the solver leaves
# (snes_atol 1e-12) and round-off; on the surface row the traction is imposed.  Measured on
# these scenes: <= 3e-12 on every row of periodic slabs and on surface rows; the bounds
# (1e-8 relative, 1e-9) leave three orders of magnitude.
SURFACE_FORCE = 1e-9


def assert_physical(r, a, force_z=None, force_x=0.0, tol=1e-8):
    assert r.returncode == 0, r.stderr
    assert a["converged"] and a["physical"] and a["finite"] and a["P"].min() >= 0.0
    if force_z is not None:   # periodic slab: every row carries the applied force
        assert np.max(np.abs(a["row_force_z"] - force_z)) < tol * max(1.0, force_z)
        assert np.max(np.abs(a["row_force_x"] - force_x)) < tol * max(1.0, force_z)


D = dict(width=20.0, depth=10.0, spacing=0.5)
POSITIVE = '[numerics]\nscheme = "positive"\n'
SECOND_ORDER = '[numerics]\nscheme = "second-order"\n'
#: The issue's strong-load scene: isotropic background, inflow surface, open sides.
STRONG = dict(width=32.0, depth=10.4, spacing=0.25, surface="inflow")


@pytest.mark.parametrize("force", [10.0, 100.0])
def test_strong_loads_converge_with_the_defaults(write_scene, tmp_path, force):
    """No [numerics] or [solver] keys: the default scheme limits θ under the load."""
    r, a = outcome(write_scene, tmp_path, loads=(NORMAL(16.0, force),), **STRONG)
    assert_physical(r, a)


@pytest.mark.mpi
def test_force_1000_converges_with_the_defaults_on_two_ranks(write_scene, tmp_path):
    """The second-order scheme ends this scene with density -1.26 at the bottom (exit 3)."""
    r, a = outcome(write_scene, tmp_path, loads=(NORMAL(16.0, 1000.0),), nprocs=2, **STRONG)
    assert_physical(r, a)
    assert a["min_density"] > 1e-3          # measured 0.0037, under the load


@pytest.mark.parametrize("force", [10.0, 100.0])
def test_strong_loads_with_inflow_surface_stay_positive(write_scene, tmp_path, force):
    r, a = outcome(write_scene, tmp_path, surface="inflow", lateral="periodic",
                   loads=(NORMAL(10.0, force),), extra=POSITIVE, **D)
    assert_physical(r, a)
    # The inflow surface prescribes densities, not force.  The scheme conserves the bond
    # fluxes between rows; node stresses differ from them by O(h (θ - ½) S), which the
    # positive scheme's limiting (θ > ½ under the load) makes visible: interior rows measured
    # within 0.4 % (force 10) and 1.1 % (force 100) of each other
    fz = a["row_force_z"][1:-1]
    assert np.max(np.abs(fz - fz[0])) < 0.02 * fz[0]


@pytest.mark.mpi
def test_force_1000_with_inflow_surface_on_two_ranks(write_scene, tmp_path):
    r, a = outcome(write_scene, tmp_path, surface="inflow", lateral="periodic",
                   loads=(NORMAL(10.0, 1000.0),), extra=POSITIVE, nprocs=2, **D)
    assert_physical(r, a)
    assert "load continuation" in r.stdout


def test_trapezoidal_scheme_goes_negative_under_a_strong_load(write_scene, tmp_path):
    r, a = outcome(write_scene, tmp_path, surface="inflow", loads=(NORMAL(10.0, 100.0),),
                   extra=SECOND_ORDER, **D)
    assert r.returncode == 3 and "negative chain density" in r.stderr
    assert not a["physical"] and a["min_density"] < 0


def test_strong_loads_under_traction_are_refused_with_a_reason(write_scene, tmp_path):
    r, a = outcome(write_scene, tmp_path, loads=(NORMAL(10.0, 10.0),), extra=POSITIVE, **D)
    assert r.returncode == 3 and "chain 4" in r.stderr and "z = 0" in r.stderr
    r, a = outcome(write_scene, tmp_path, loads=(NORMAL(10.0, 100.0),), extra=POSITIVE,
                   name="stalled", **D)
    # continuation reaches force 10 and finds the same negative incoming chain there
    assert r.returncode == 3 and a is None
    assert "no physical solution on the loading path: at 10 % of the load" in r.stderr
    assert "chain 4" in r.stderr and "z = 0" in r.stderr
    # the coarse trapezoidal path meets a negative state at 15 %: the fine lattice continues
    # it from 10 %, where its own state is already negative
    assert ("continuing the failed solve's loading path from its state at 10 % of the load "
            "(on the 21 × 13 lattice)") in r.stdout
    assert "at 10 % of the load (the state a failed solve's loading path left" in r.stdout


@pytest.mark.parametrize("width", [0.0, 0.1])
def test_point_and_sub_spacing_loads(write_scene, tmp_path, width):
    r, a = outcome(write_scene, tmp_path, lateral="periodic", loads=(NORMAL(10.0, 1.0, width),),
                   extra=SECOND_ORDER, **D)
    assert_physical(r, a, force_z=1.0)
    # The default scheme raises θ on the edges under the point load (h × loss rate > 2
    # there), where the node weights of the force sum no longer telescope: rows 1.. carry
    # 0.9937 (measured), the same to round-off in every row below the limited ones.
    r, a = outcome(write_scene, tmp_path, lateral="periodic", loads=(NORMAL(10.0, 1.0, width),),
                   name="positive", **D)
    assert_physical(r, a)
    fz = a["row_force_z"]
    assert abs(fz[0] - 1.0) < SURFACE_FORCE and abs(fz[1] - 1.0) < 0.01
    assert np.max(np.abs(fz[1:] - fz[1])) < 1e-8


@pytest.mark.parametrize("x, angle", [(1.5, 60.0), (18.5, 120.0), (10.0, 60.0), (10.0, 120.0)])
def test_loads_at_the_ends_of_the_cone_and_near_walls(write_scene, tmp_path, x, angle):
    r, a = outcome(write_scene, tmp_path, loads=((x, 1.0, angle, 1.0),), **D)
    assert_physical(r, a)
    # the surface row carries exactly the applied force (traction); walls take some below
    assert abs(a["row_force_x"][0] - np.cos(np.radians(angle))) < SURFACE_FORCE
    assert abs(a["row_force_z"][0] - np.sin(np.radians(angle))) < SURFACE_FORCE


@pytest.mark.parametrize("angle", [90.0, 60.0])
def test_periodic_slab_under_a_net_load(write_scene, tmp_path, angle):
    """Every row of a periodic slab carries the load, so far below it the field is the uniform
    state carrying σ_bg + F/W; the bottom injects that state's upward chains (the default
    ``boundary = "mean-load"``).  With the background's (``boundary = "background"``) the
    normal load stalls at 57 % of the load on this 40 x 20 slab (exit 3 after ~600 Newton
    steps, P5 < 0 at the free surface far from the load), the 60° load does not converge."""
    r, a = outcome(write_scene, tmp_path, lateral="periodic", width=40.0, depth=20.0,
                   spacing=0.5, loads=((20.0, 1.0, angle, 1.0),))
    F = (np.cos(np.radians(angle)), np.sin(np.radians(angle)))
    # the default scheme is not limited here (h r <= 1.9): round-off conservation
    assert_physical(r, a, force_z=F[1], force_x=F[0])
    with h5py.File(tmp_path / "out.h5") as f:
        carrying = f.attrs["inflow_state"]
    s = model.stress(carrying)
    assert s["zz"] == pytest.approx(3.0 + F[1] / 40.0, abs=1e-12)
    assert s["xz"] == pytest.approx(F[0] / 40.0, abs=1e-12)
    # the bottom row sits at that state (x-spread: 1e-4 measured)
    assert np.max(np.abs(a["P"][-1].mean(axis=0) - carrying)) < 1e-3


@pytest.mark.parametrize("background", ['{family = "A", q = 0.5}', '{family = "B", q = 0.5}'])
def test_anisotropic_backgrounds_below_one(write_scene, tmp_path, background):
    r, a = outcome(write_scene, tmp_path, background=background, lateral="periodic",
                   loads=(NORMAL(10.0),), extra=SECOND_ORDER, **D)
    assert_physical(r, a, force_z=1.0)
    # These backgrounds have loss rates up to 5.5 (A) and 5 (B): h r > 2 at h = 0.5, so the
    # default scheme limits θ everywhere and by how much varies with the response; the row
    # forces then drift with depth by up to 0.10 % (A) and 0.12 % (B) (measured)
    r, a = outcome(write_scene, tmp_path, background=background, lateral="periodic",
                   loads=(NORMAL(10.0),), name="positive", **D)
    assert_physical(r, a)
    assert np.max(np.abs(a["row_force_z"] - 1.0)) < 3e-3


@pytest.mark.parametrize("family", ["A", "B"])
def test_anisotropic_backgrounds_above_one(write_scene, tmp_path, family):
    bg = f'{{family = "{family}", q = 2.0}}'
    r, a = outcome(write_scene, tmp_path, background=bg, loads=(NORMAL(10.0),), **D)
    # continuation meets a negative incoming chain at the surface: A at the top corner at
    # 0.243 % of the load (it stalled at 0.234 % before the increments aimed past predicted
    # zeros), B beside the load at 8.5 %
    stalled = "load continuation stalled" in r.stderr
    negative = "no physical solution on the loading path" in r.stderr
    assert a is None and (r.returncode, stalled, negative) == (3, False, True), r.stderr
    r, a = outcome(write_scene, tmp_path, background=bg, surface="inflow",
                   loads=(NORMAL(10.0),), **D)
    assert_physical(r, a)


def increments(log: str) -> list[float]:
    """The load-fraction increments a log's continuation attempts tried, in order."""
    return [float(t) - float(d) for t, d in
            re.findall(r"load factor (\S+) \(last converged (\S+)\)", log)]


A2 = dict(background='{family = "A", q = 2.0}', loads=(NORMAL(10.0),), **D)
A2_END = "no physical solution on the loading path: at 0.243 % of the load"


def test_a_grid_sequencing_continuation_gives_up_sooner(write_scene, tmp_path):
    """Background A with q = 2, each solve starting from the background
    (-fcm_continuation_resume 0): on the coarse lattice the trapezoidal rule's path meets a
    negative state and the limited scheme's stalls, its continuation stopping once the
    increment would fall below -fcm_grid_sequence_min_step (0.01); the fine
    lattice's own continuation goes on below 0.01 to meet a negative state at 0.243 % of the
    load (chain 4 at the top corner)."""
    r, _ = outcome(write_scene, tmp_path, "-fcm_continuation_resume", "0", **A2)
    assert r.returncode == 3 and A2_END in r.stderr
    solves = r.stdout.split("grid sequencing: the coarse solve failed")
    assert len(solves) == 3          # both schemes' coarse solves failed (trapezoidal, limited)
    coarse = increments(solves[0]) + increments(solves[1].split("grid sequencing: solving")[1])
    fine = increments(solves[2])
    assert min(coarse) >= 0.01 and min(fine) < 0.01, (coarse, fine)


def test_the_limited_scheme_continues_the_trapezoidal_path(write_scene, tmp_path):
    """Background A with q = 2 with the defaults: the trapezoidal rule's fine path meets a
    negative state at 0.684 % of the load; the limited scheme starts from its last physical
    state (0.645 %), where Newton fails, and falls back to the background: it ends where it
    does when every solve starts from the background (the test above)."""
    r, _ = outcome(write_scene, tmp_path, **A2)
    assert r.returncode == 3 and A2_END in r.stderr
    assert r.stdout.count("grid sequencing: solving") == 1   # the limited scheme has none
    limited = r.stdout.split("positive scheme: the trapezoidal rule's solve is not the")[1]
    assert ("continuing the failed solve's loading path from its state at 0.645 % of the load "
            "(on the 41 × 24 lattice)") in limited
    assert ("Newton failed at 0.645 % of the load from the path's state: starting from the "
            "background") in limited


def test_small_merge_weight(write_scene, tmp_path):
    r, a = outcome(write_scene, tmp_path, extra="", loads=(NORMAL(10.0),), lateral="periodic",
                   **D, **{"effects": ("splitting", "merging")})
    assert_physical(r, a, force_z=1.0)
    text = (tmp_path / "scene.toml").read_text().replace("linearize = false",
                                                         "linearize = false\nmerge_weight = 0.1")
    (tmp_path / "scene.toml").write_text(text)
    r = fcm_run([tmp_path / "scene.toml", "-o", tmp_path / "phi.h5"])
    assert r.returncode == 0, r.stderr
    with h5py.File(tmp_path / "phi.h5") as f:
        # the isotropic background 1/φ: round-off
        assert np.allclose(f.attrs["background"], 10.0) and f["P"][...].min() > 0


@pytest.mark.parametrize("effects, size, spacing", [(("splitting",), (20.0, 10.0), 0.5),
                                                    (("splitting",), (20.0, 10.0), 0.25),
                                                    (("splitting", "merging"), (10.0, 5.0), 0.5)])
def test_zero_background_has_no_physical_state(write_scene, tmp_path, effects, size, spacing):
    """Nothing absorbs about the zero background, so the solver uses MUMPS LU from the start
    (the multigrid stopped at ksp_max_it on 20 x 10 at spacing 0.25) and says so."""
    r, a = outcome(write_scene, tmp_path, effects=effects, background='"zero"',
                   width=size[0], depth=size[1], spacing=spacing,
                   loads=(NORMAL(size[0] / 2, 0.5),))
    assert r.returncode == 3, r.stderr
    assert "negative chain density" in r.stderr and "x =" in r.stderr and "z =" in r.stderr
    assert "direct solve: the background does not absorb" in r.stdout
    assert not a["physical"] and a["P"].min() == a["min_density"]    # one of its values


def test_zero_background_with_merging_stops_at_the_first_negative_state(write_scene, tmp_path):
    """20 x 10 at spacing 0.25, force 0.5: Newton fails at the full load, load continuation
    solves 10 % of it, whose state is already negative (measured -0.046, chain 4 at x = 15,
    z = 0), and stops: the loading path leaves the physical states (exit 3, no file)."""
    r, a = outcome(write_scene, tmp_path, background='"zero"', width=20.0, depth=10.0,
                   spacing=0.25, loads=(NORMAL(10.0, 0.5),))
    assert r.returncode == 3 and a is None
    assert "no physical solution on the loading path: at 10 % of the load" in r.stderr
    assert "negative chain density" in r.stderr and "x =" in r.stderr
    # the trapezoidal attempt and then the positive scheme stop there, each on both lattices
    # of grid sequencing (spacing 0.5 and 0.25): measured 60 step lines in all, where the
    # multigrid and continuation down to 1e-4 took several hundred
    assert r.stdout.count("  step ") < 100
    assert "trapezoidal rule's solve is not the answer" in r.stdout


@pytest.mark.parametrize("loads", [(NORMAL(9.5), NORMAL(10.5)),
                                   tuple(NORMAL(1.0 + 2 * i, 0.3, 0.5) for i in range(10))])
def test_overlapping_and_many_loads(write_scene, tmp_path, loads):
    """(Open sides: on a periodic slab the mean load is carried by the uniform, κ = 0 part,
    which drifts linearly with depth along the uniform states; a mean load of 0.1 over depth
    10 drifts into the ill-posed q > 1 side and continuation stalls at 70 %.)"""
    r, a = outcome(write_scene, tmp_path, loads=loads, **D)
    assert_physical(r, a)
    assert abs(a["row_force_z"][0] - sum(f for _, f, _, _ in loads)) < SURFACE_FORCE


@pytest.mark.mpi
@pytest.mark.slow
def test_deep_domain_on_two_ranks(write_scene, tmp_path):
    """Depth 100, width 200, spacing 0.5: 558,192 unknowns.  (Depth 200 x 400, 2.2 M unknowns,
    took a third of the suite's time; it is measured in docs/hard-cases.md.)"""
    r, a = outcome(write_scene, tmp_path, width=200.0, depth=100.0, spacing=0.5,
                   loads=(NORMAL(100.0),), nprocs=2)
    assert_physical(r, a)
    assert a["unknowns"] > 500_000
    assert abs(a["row_force_z"][0] - 1.0) < SURFACE_FORCE


def test_a_step_norm_stop_at_a_large_residual_is_not_a_solution(write_scene, tmp_path):
    """PETSc's trust-region Newton stops with CONVERGED_SNORM_RELATIVE when its steps become
    small; on background B with q = 2 under traction, which has no solution here (the line
    search ends with exit 3), it stopped at |F| = 1.47 (from about 1.5) and the run reported
    exit 0.  Such a stop is a failure (fcm_petsc.solve.newton.SNORM_RESIDUAL_DROP)."""
    r, a = outcome(write_scene, tmp_path, "-snes_type", "newtontr", "-fcm_continuation_steps",
                   "0", background='{family = "B", q = 2.0}', loads=(NORMAL(10.0),), **D)
    assert r.returncode == 4 and a is None, r.stderr
    assert "CONVERGED_SNORM_RELATIVE at |F| = " in r.stderr and "not a solution" in r.stderr
