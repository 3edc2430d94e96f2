"""postprocess.constitutive: the large-scale relation σ = K J + L ∇J measured on solutions.

The lattice gradient (exact on polynomials of its order, observed order 2 and 4 on a smooth field),
the fits on synthetic files built from the derived relation itself (round-off), the batched
expansion against fcm_petsc.largescale, a small linearised periodic solve (the derived A, B to a
tolerance with its reason, the residual's fall with distance), a small nonlinear one (the local
uniform state U(J)), and fcm-post --constitutive.  Every tolerance says why it is what it is;
the file takes a few seconds.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import section_paths
from fcm_petsc.chains.geometry import node_coordinates
from fcm_petsc.largescale import expansion as lsx
from fcm_petsc.physics import model
from postprocess import Load, read_output, synthetic
from postprocess import constitutive as pc
from postprocess.cli import main as post_main

ROOT = Path(__file__).resolve().parents[1]
ISO = model.isotropic_background(1.0)
B05 = model.family_background("B", 0.5)
EPS = np.finfo(float).eps


# ---------------------------------------------------------------------------------------------
# the gradient on the triangular lattice
# ---------------------------------------------------------------------------------------------
def _poly(x, z, degree):
    """A generic polynomial of the given degree and its gradient (…, 2)."""
    c = [0.3, -0.7, 0.45, 0.2, -0.15, 0.05, 0.011, -0.007, 0.013, 0.004]
    f = c[0] + c[1] * x + c[2] * z
    fx, fz = np.full_like(x, c[1]), np.full_like(x, c[2])
    if degree >= 2:
        f = f + c[3] * x * x + c[4] * x * z + c[5] * z * z
        fx, fz = fx + 2 * c[3] * x + c[4] * z, fz + c[4] * x + 2 * c[5] * z
    if degree >= 3:
        f = f + c[6] * x ** 3 + c[7] * x * x * z + c[8] * x * z * z + c[9] * z ** 3
        fx = fx + 3 * c[6] * x * x + 2 * c[7] * x * z + c[8] * z * z
        fz = fz + c[7] * x * x + 2 * c[8] * x * z + 3 * c[9] * z * z
    return f, np.stack([fx, fz], axis=-1)


@pytest.mark.parametrize("order, degree", [(2, 1), (2, 2), (4, 3)])
def test_gradient_is_exact_on_polynomials_of_its_order(order, degree):
    """The six-neighbour plane fit is exact for quadratics (the odd moments of the six
    directions vanish), its Richardson combination for cubics; on an open lattice with shifted
    odd rows every node with all its neighbours gets it, the others NaN.  Tolerance: round-off
    of values O(10) divided by h (1e-12)."""
    nz, nx, h = 11, 13, 0.5
    x, z = node_coordinates(nz, nx, h)
    f, grad = _poly(x, z, degree)
    g = pc.lattice_gradient(f, h, periodic=False, order=order)
    g = np.moveaxis(g, 2, -1)
    ring = 1 if order == 2 else 2
    inner = g[ring:nz - ring, ring + 1:nx - ring - 1]
    assert np.all(np.isfinite(inner))
    np.testing.assert_allclose(inner, grad[ring:nz - ring, ring + 1:nx - ring - 1], atol=1e-12)
    assert np.all(np.isnan(g[0])) and np.all(np.isnan(g[-1]))          # surface and bottom rows
    assert np.all(np.isnan(g[:, 0])) and np.all(np.isnan(g[:, -1]))    # the sides


@pytest.mark.parametrize("order, expected", [(2, 2.0), (4, 4.0)])
def test_gradient_observed_order_on_a_smooth_periodic_field(order, expected):
    """Max error over the interior for h = 0.5, 0.25 (periodic in x, period 8): the observed
    order is 2 and 4 within 0.15 (the next terms are smaller by (κh)² ≈ 0.25 at h = 0.5)."""
    errors = []
    for h in (0.5, 0.25):
        nx = int(round(8.0 / h))
        nz = int(round(4.0 / (h * math.sqrt(3) / 2))) + 1
        x, z = node_coordinates(nz, nx, h)
        k = 2 * math.pi / 8.0
        f = np.sin(k * x) * np.cos(0.7 * z) + 0.3 * np.cos(2 * k * x + 0.4 * z)
        fx = k * np.cos(k * x) * np.cos(0.7 * z) - 0.6 * k * np.sin(2 * k * x + 0.4 * z)
        fz = -0.7 * np.sin(k * x) * np.sin(0.7 * z) - 0.12 * np.sin(2 * k * x + 0.4 * z)
        g = pc.lattice_gradient(f, h, periodic=True, order=order)
        ok = np.isfinite(g[:, :, 0])
        assert ok[3:-3].all()                                         # periodic: only rows miss
        errors.append(max(np.abs(g[:, :, 0] - fx)[ok].max(), np.abs(g[:, :, 1] - fz)[ok].max()))
    observed = math.log2(errors[0] / errors[1])
    assert abs(observed - expected) < 0.15, (errors, observed)


def test_gradient_leading_error_is_h2_over_8_grad_laplacian():
    """G_h − ∇f = (h²/8)∇Δf + O(h⁴): for f = sin(kx), (h²/8)(−k³ cos kx) to 1 % (the O(h⁴)
    remainder is (kh)²/…, below 1 % at kh = π/16)."""
    h, nx, nz = 0.25, 64, 9
    x, z = node_coordinates(nz, nx, h)
    k = 2 * math.pi / (nx * h)
    g = pc.lattice_gradient(np.sin(k * x), h, periodic=True, order=2)
    err = g[2:-2, :, 0] - k * np.cos(k * x[2:-2])
    pred = h * h / 8 * (-k ** 3) * np.cos(k * x[2:-2])
    np.testing.assert_allclose(err, pred, atol=0.01 * np.abs(pred).max())


# ---------------------------------------------------------------------------------------------
# the fits on fields built from the derived relation
# ---------------------------------------------------------------------------------------------
def _large_scale_file(tmp_path, background, name, linearize=True, lateral="open", scale=0.05):
    """A file whose densities are the first-order large-scale densities of a cubic current J:
    linearised, P̄ + V0 J + V1 ∇J (``reconstruct``); nonlinear, U(J) + V1(U(J)) ∇J.  J cubic, so
    the order-4 lattice gradient is exact and J, ∇J, σ on the file are those of the relation."""
    e = lsx.expansion(background)

    def current(x, z):
        xs, zs = (x - 12.0) / 8.0, z / 8.0
        f1, g1 = _poly(xs, zs, 3)
        f2, g2 = _poly(zs + 0.3, 0.5 * xs, 3)
        J = scale * np.stack([f1, f2 + 0.2 * f1], axis=-1)
        # gradJ[..., c, d] = ∂_c J_d (the chain rule of the scaled coordinates)
        d1 = np.stack([g1[..., 0] / 8.0, g1[..., 1] / 8.0], axis=-1)
        d2 = np.stack([0.5 * g2[..., 1] / 8.0, g2[..., 0] / 8.0], axis=-1)
        G = scale * np.stack([d1, d2 + 0.2 * d1], axis=-1)
        return J, G

    def perturbation(x, z):
        J, G = current(x, z)
        if linearize:
            return lsx.reconstruct(J, G, e)
        U = pc.uniform_states(J)
        _, V1, _ = pc.batched_expansion(U)
        return U + np.einsum("...ckd,...cd->...k", V1, G) - background

    path = synthetic.write_densities(
        tmp_path / f"{name}.h5", width=24.0, depth=12.0, spacing=0.5, perturbation=perturbation,
        background=background, lateral=lateral, linearize=linearize,
        loads=[Load(x=12.0, force=1.0, angle=90.0, width=1.0)])
    return read_output(path), e, current


def test_isotropic_fit_recovers_the_derived_constants_to_round_off(tmp_path):
    """Isotropic state: K = 0, L of the paper's form; the fit gives A = −1/8, B = 7/2 and the
    general fit L and K = 0, residuals at round-off (1e-10: LS over O(10³) equations of O(1)
    regressors with condition ≲ 10³)."""
    out, e, _ = _large_scale_file(tmp_path, ISO, "iso")
    c = pc.check(out, windows="bins", edges=[0.0, 6.0, 20.0], gradient_order=4, load_margin=0.0,
                 wall_margin=0.0)
    assert len(c.windows) == 2
    for w in c.windows:
        assert abs(w.iso.A / pc.ISOTROPIC_A - 1) < 1e-10 and abs(w.iso.B / pc.ISOTROPIC_B - 1) < 1e-10
        assert w.iso.residual < 1e-10 and w.theory_residual < 1e-10
        assert np.abs(w.general.K).max() < 1e-10
        np.testing.assert_allclose(w.general.L, e.L, atol=1e-10)
        assert w.general.residual < 1e-10


def test_general_fit_recovers_K_and_L_of_family_B_to_round_off(tmp_path):
    """Family B(0.5): all 18 constants (K and L symmetric in a, b) from a window of a field
    that is not a solution (so the gauge directions of L are probed as well); tolerance as above
    times the condition number of the design matrix (printed in the assertion)."""
    out, e, _ = _large_scale_file(tmp_path, B05, "B")
    c = pc.check(out, windows="bins", edges=[0.0, 30.0], gradient_order=4, load_margin=0.0,
                 wall_margin=0.0)
    fit = c.windows[0].general
    tol = 1e-13 * fit.condition * 10
    np.testing.assert_allclose(fit.K, e.K, atol=tol, err_msg=f"condition {fit.condition:.3g}")
    np.testing.assert_allclose(fit.L, e.L, atol=tol, err_msg=f"condition {fit.condition:.3g}")
    assert fit.residual < 1e-10 and c.windows[0].theory_residual < 1e-10
    # the gauge projection removes exactly the directions C·K
    C = np.random.default_rng(0).normal(size=(2, 2, 2))
    C = 0.5 * (C + C.transpose(1, 0, 2))
    dL = np.einsum("abe,ced->abcd", C, e.K)
    assert np.abs(pc.gauge_free(dL, e.K)).max() < 1e-14


def test_nonlinear_first_order_theory_is_exact_on_its_own_densities(tmp_path):
    """P = U(J) + V1(U(J))∇J (the nonlinear first-order densities) with J = N P exactly: the
    check's U1 residual (σ⁰(U(J)) + L(U(J))∇J, nothing fitted, L anisotropic) comes out at
    round-off, while the linear relation misses by O(1) (|J| ~ 0.5 here:
    σ⁰(U(J)) − σ̄ ≈ (|J|²δ + 2JJ)/24 is not a gradient term).  Tolerance 1e-9: the uniform
    states are Newton-converged to 1e-13 relative, and σ − σ̄ is O(10⁻²)."""
    out, _, current = _large_scale_file(tmp_path, ISO, "nl", linearize=False, scale=0.5)
    f = pc.fields(out, 4)
    J, _ = current(f.x, f.z)
    assert np.abs(f.J_total - J).max() < 1e-12                      # N V1 = 0
    c = pc.check(out, windows="bins", edges=[0.0, 30.0], gradient_order=4, load_margin=0.0,
                 wall_margin=0.0)
    lo = c.windows[0].local
    assert lo["first"] < 1e-9
    assert lo["lin"] > 0.3


def test_batched_expansion_is_the_expansion():
    """gradient_moduli / batched_expansion reproduce largescale.expansion state by state
    (round-off of 6 × 6 SVDs and inverses)."""
    J = np.array([[0.3, 0.7], [-1.2, 0.4], [0.0, 2.5]])
    U = pc.uniform_states(J)
    V0, V1, L = pc.batched_expansion(U)
    for n in range(len(J)):
        e = lsx.expansion(U[n])
        np.testing.assert_allclose(V0[n], e.V0, atol=1e-12)
        np.testing.assert_allclose(V1[n], e.V1, atol=1e-12)
        np.testing.assert_allclose(L[n], e.L, atol=1e-12)


def test_uniform_state_with_stress_inverts_the_uniform_stress():
    """The state carrying σ⁰(U(J)) − σ̄ is U(±J) (σ⁰ is even in J), misfit at round-off."""
    J = np.array([0.4, 0.9])
    target = pc.uniform_stress(J) - 3.0 * np.eye(2)
    Js, miss = pc.uniform_state_with_stress(target, np.array([0.3, 0.8]), 3.0 * np.eye(2))
    np.testing.assert_allclose(Js, J, atol=1e-8)
    assert miss < 1e-10


# ---------------------------------------------------------------------------------------------
# solutions
# ---------------------------------------------------------------------------------------------
def _fcm_run(tmp_path, text, name):
    scene = tmp_path / f"{name}.toml"
    scene.write_text(text)
    out = tmp_path / f"{name}.h5"
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-m", "fcm_petsc.app.cli", str(scene), "-o", str(out)],
                          capture_output=True, text=True, env=env, cwd=ROOT)
    # a linearised traction response is negative under the load (exit 3, file kept)
    assert proc.returncode in (0, 3), proc.stdout + proc.stderr
    return read_output(out)


SLAB = """
[domain]
width = 64.0
depth = 32.0
spacing = 0.5
lateral = "periodic"
[numerics]
scheme = "second-order"
[model]
linearize = true
[[loads]]
x = 32.0
force = 1.0
width = 1.0
"""


def test_linearised_slab_gives_the_derived_constants(tmp_path):
    """Periodic 64 × 32 at h = 0.5, linearised: one paper-form fit over every node ≥ 8 from the
    load and 4 from the bottom gives A = −1/8 and B = 7/2 to 5e-4 (measured 5.5e-5 and 6.2e-5,
    docs/constitutive-check.md: the fit absorbs the neglected third-order terms, ≈ 0.1 r⁻²
    relative, and the lattice's O(h²); the tolerance leaves a factor 8).  The residual of the
    derived relation falls like r⁻² (no second-order term for the inversion-symmetric state):
    the exponent between the annuli at r ≈ 5 and r ≈ 20 is within 0.5 of −2 (measured −2.25;
    the lattice's O(h²) part of the third-order coefficient and the bottom shift it)."""
    out = _fcm_run(tmp_path, SLAB, "slab")
    pooled = pc.check(out, windows="bins", edges=[8.0, 1e9], gradient_order=4, general=False)
    w = pooled.windows[0]
    assert abs(w.iso.A / pc.ISOTROPIC_A - 1) < 5e-4, w.iso.A
    assert abs(w.iso.B / pc.ISOTROPIC_B - 1) < 5e-4, w.iso.B
    assert w.theory_residual < 1e-3                                 # measured 1.5e-4
    c = pc.check(out, windows="bins", edges=[4.0, 5.66, 16.0, 22.63], gradient_order=4,
                 load_margin=4.0, general=False)
    near, far = c.windows[0], c.windows[-1]
    slope = math.log(far.theory_residual / near.theory_residual) / math.log(
        far.window.distance / near.window.distance)
    assert abs(slope + 2.0) < 0.5, slope


BOX = """
[domain]
width = 32.0
depth = 16.0
spacing = 0.5
[[loads]]
x = 16.0
force = 1.0
width = 1.0
"""


def test_nonlinear_box_needs_the_local_uniform_state(tmp_path):
    """Nonlinear, force 1 on 32 × 16 (h = 0.5), annuli r ≥ 4: the linear relation misses by
    O(1) (measured ≥ 0.65: the local state's own stress σ⁰(U(J)) − σ̄ is 60–75 % of σ − σ̄), its
    coefficient fitted beside the gradient term is 1 to 1 % (measured 0.997–1.003), and
    σ⁰(U(J)) + L(U(J))∇J with nothing fitted is good to 3 % (measured 1.3–1.8e-2 on this small
    box, whose walls are 4 λ from the annuli)."""
    out = _fcm_run(tmp_path, BOX, "box")
    c = pc.check(out, windows="bins", edges=pc.geometric_edges(4.0, 16.0), gradient_order=4,
                 load_margin=4.0, general=False)
    assert len(c.windows) >= 3
    for w in c.windows:
        lo = w.local
        assert lo["lin"] > 0.5
        assert abs(lo["fit_c"]["c"] - 1) < 0.01
        assert lo["first"] < 0.03
        assert abs(lo["fit"]["nu"] - 7 / 16) < 0.005                 # ν within 1 % of 7/16


def test_fcm_post_constitutive_writes_table_json_and_figure(tmp_path, capsys):
    """fcm-post --constitutive on a synthetic isotropic file: the table on stdout, the JSON
    section with the fitted constants, the map figure."""
    out, _, _ = _large_scale_file(tmp_path, ISO, "post")
    status = post_main([str(out.path), "--constitutive", "--out", str(tmp_path / "post-out")])
    assert status == 0
    printed = capsys.readouterr().out
    assert "constitutive relation, linearised" in printed
    summary = json.loads((tmp_path / "post-out" / "summary.json").read_text())
    section = summary["constitutive"]["post"]
    assert section["figure"] == "post_constitutive.png"
    assert (tmp_path / "post-out" / "post_constitutive.png").stat().st_size > 1000
    rows = section["bins"]["windows"]
    assert rows and all(abs(r["A"] + 0.125) < 1e-9 for r in rows)
    assert "post_constitutive.png" in summary["figures"]
    assert summary["analysis"]["constitutive"] is True
    assert _constitutive_paths(summary["constitutive"]) == _documented_constitutive_paths(), \
        "the constitutive section and postprocess/reference.py's CONSTITUTIVE_KEYS differ"


def _constitutive_paths(section: dict) -> set[str]:
    """The key paths of summary.json's constitutive section in docs/fcm-post.md's notation."""
    from postprocess.reference import CONSTITUTIVE_OPAQUE
    checks = {f"constitutive.<label>.{kind}": "<check>" for kind in ("bins", "squares")}
    return section_paths(section, "constitutive", labelled={"constitutive"}, aliases=checks,
                         opaque=CONSTITUTIVE_OPAQUE) - {"<check>", "<check>.windows[]",
                                                        "constitutive.<label>"}


def _documented_constitutive_paths() -> set[str]:
    """The documented paths a linearised file writes (all but ``local``, the nonlinear files')."""
    from postprocess.reference import CONSTITUTIVE_KEYS
    return {k for k, _ in CONSTITUTIVE_KEYS} - {"<check>.windows[].local"}


def test_jobs_constitutive_check_quick(tmp_path):
    """jobs/constitutive_check --quick end to end (three small solves and an exact slab): the
    tables and figures are written, and the exit status is 0."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, str(ROOT / "jobs" / "constitutive_check"), "--quick",
                           "--out", str(tmp_path / "cc")], capture_output=True, text=True,
                          env=env, cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    text = (tmp_path / "cc" / "constitutive_check.md").read_text()
    for heading in ("## Isotropic state, linearised", "## Family B(q = 0.5)",
                    "## Nonlinear, isotropic background, 32 × 16", "## Runs"):
        assert heading in text
    assert (tmp_path / "cc" / "constitutive_nl_box32_F1_h0.5.png").exists()
    json.loads((tmp_path / "cc" / "constitutive_check.json").read_text())
