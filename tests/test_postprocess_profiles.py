"""Sampling responses on planes and measuring their shape, on synthetic files with known answers."""
from __future__ import annotations

import math

import numpy as np
import pytest

from fcm_petsc.chains.geometry import ROW_FACTOR
from fcm_petsc.physics.model import family_background
from postprocess import FLAMANT_WIDTH_FACTOR, SAMPLES_PER_SPACING, Load, fit_line, flamant_stress, force_balance, force_plane_response, horizontal_response, lattice_interpolate, profile_stats, read_output, width_series
from postprocess.synthetic import write_response

W, D, H = 40.0, 16.0, 0.25       # domain width, depth and lattice spacing of most fixtures (λ)
X0, OFFSET = 20.0, 1.0           # load position; Flamant fixtures put their source OFFSET behind it
HALF_MAX = math.sqrt(2.0 * math.log(2.0))  # half-width at half maximum of a Gaussian / its σ


def flamant_behind(load: Load, offset: float):
    """Flamant's field of ``load`` with its point moved ``offset`` back along the force line, so that
    the fixture is finite at the surface and its widths are ``FLAMANT_WIDTH_FACTOR·(level + offset)``."""
    fx, fz = load.direction

    def response(x, z):
        return flamant_stress(x + offset * fx, z + offset * fz, load.x, load.force, load.angle)
    return response


def two_sided_gaussian(left: float, right: float):
    """``σ_zz`` response with standard deviation ``left·(z+1)`` for x < X0 and ``right·(z+1)`` beyond."""
    def response(x, z):
        sigma = np.where(x < X0, left, right) * (z + 1.0)
        szz = np.exp(-0.5 * ((x - X0) / sigma) ** 2) / (z + 1.0)
        return {"xx": np.zeros_like(x), "xz": np.zeros_like(x), "zz": szz}
    return response


def write(tmp_path, name, **kwargs):
    kwargs = {"width": W, "depth": D, "spacing": H, **kwargs}
    return read_output(write_response(tmp_path / f"{name}.h5", **kwargs))


# ---------------------------------------------------------------- interpolation on the lattice

@pytest.mark.parametrize("j, i, periodic", [(2, 3, False), (3, 3, False), (2, 0, True), (3, 7, True)],
                         ids=["even row", "odd row", "periodic seam even", "periodic seam odd"])
def test_interpolation_of_a_hat_is_the_lattice_hat(j, i, periodic):
    """One node's hat function: 1/3 at the centroids of its six triangles, 1/2 at the midpoints of
    its six edges, 0 in the triangles beyond; a wrong choice of diagonal or row shift breaks this."""
    field = np.zeros((6, 8))
    field[j, i] = 1.0
    px, pz = (i + 0.5 * (j % 2)), j * ROW_FACTOR       # spacing 1
    centroids = np.radians(30.0 + 60.0 * np.arange(6))
    edges = np.radians(60.0 * np.arange(6))
    for angles, radius, value in ((centroids, 1 / math.sqrt(3), 1 / 3), (edges, 0.5, 0.5),
                                  (np.radians([90.0, 270.0]), 2 / math.sqrt(3), 0.0)):
        got = lattice_interpolate(field, px + radius * np.cos(angles), pz + radius * np.sin(angles),
                                  1.0, periodic)
        np.testing.assert_allclose(got, value, atol=1e-12)   # barycentric weights: round-off only


def test_interpolation_is_exact_for_affine_fields_and_nan_outside():
    rng = np.random.default_rng(1)
    nz, nx, h = 9, 12, 0.5
    j, i = np.mgrid[0:nz, 0:nx]
    x, z = (i + 0.5 * (j % 2)) * h, j * h * ROW_FACTOR
    field = 2.0 * x - 3.0 * z + 1.0
    qx, qz = rng.uniform(0.5, (nx - 1) * h, 200), rng.uniform(0.0, z.max(), 200)
    np.testing.assert_allclose(lattice_interpolate(field, qx, qz, h, False), 2 * qx - 3 * qz + 1,
                               atol=1e-12)                     # linear elements: round-off only
    assert np.isnan(lattice_interpolate(field, np.array([1.0, -0.2, 1.0]),
                                        np.array([-0.1, 1.0, z.max() + 0.1]), h, False)).all()


def test_horizontal_response_between_rows_is_exact_for_affine_fields(tmp_path):
    out = write(tmp_path, "affine", response=lambda x, z: {
        "xx": 0 * x, "xz": 0 * x, "zz": 0.1 * x + 0.2 * z})
    profile = horizontal_response(out, 5.3)            # between rows 24 and 25
    # linear in x within rows, then linear in depth: exact for affine fields up to round-off
    np.testing.assert_allclose(profile.response, 0.1 * profile.coord + 0.2 * 5.3, atol=1e-12)
    np.testing.assert_allclose(np.diff(profile.coord), H / 2)        # round-off of a linspace
    assert profile.coord[0] == H / 2 and profile.coord[-1] == W   # range both rows cover
    with pytest.raises(ValueError, match="outside the lattice"):
        horizontal_response(out, D + 1.0)


# ---------------------------------------------------------------- widths and Flamant

def test_flamant_width_grows_like_1_287_depth(tmp_path):
    load = Load(X0, 1.0, 90.0, 0.0)
    out = write(tmp_path, "flamant", loads=[load], response=flamant_behind(load, OFFSET))
    depths = [2.0, 4.0, 6.0, 8.0, 10.0, 12.0]
    series = width_series(horizontal_response(out, d) for d in depths)
    # 0.5 %: half-max crossings and rows are interpolated linearly, error O((h/width)²) < 1e-3 here
    assert series.fit.slope == pytest.approx(FLAMANT_WIDTH_FACTOR, rel=5e-3)
    # intercept: the slope's 0.5 % over depths up to 12 moves it by at most 0.06; seen 0.006
    assert series.fit.intercept == pytest.approx(FLAMANT_WIDTH_FACTOR * OFFSET, abs=0.03)
    assert series.fit.r2 > 0.9999                      # the exact widths lie on a line
    assert series.elastic_fit.slope == pytest.approx(FLAMANT_WIDTH_FACTOR, rel=5e-3)
    assert series.elastic_fit.intercept == pytest.approx(0.0, abs=0.03)
    for depth, stats in zip(depths, series.stats):
        assert stats.peak == pytest.approx(2.0 / (math.pi * (depth + OFFSET)), rel=5e-3)


def test_mirror_symmetric_profile_has_no_skew_and_equal_half_widths(tmp_path):
    load = Load(X0, 1.0, 90.0, 0.0)
    out = write(tmp_path, "flamant", loads=[load], response=flamant_behind(load, OFFSET))
    for depth in (2.0, 4.0, 6.0):
        stats = shape(horizontal_response(out, depth))
        # exact mirror symmetry of field and samples about X0: only round-off remains
        assert abs(stats.skewness) < 1e-9
        assert stats.left == pytest.approx(stats.right, abs=1e-9)
        assert stats.position == pytest.approx(X0, abs=1e-9)
        assert stats.skew_window[0] - X0 == pytest.approx(X0 - stats.skew_window[1], abs=1e-9)


@pytest.mark.parametrize("left, right", [(0.5, 0.8), (0.8, 0.5)])
def test_skewed_profile_has_the_sign_of_its_longer_tail(tmp_path, left, right):
    out = write(tmp_path, "skewed", response=two_sided_gaussian(left, right))
    for depth in (2.0, 5.0):
        stats = shape(horizontal_response(out, depth))
        # half-max crossings: 0.5 %, linear interpolation of smooth flanks sampled at h/2
        lo, hi = stats.position - stats.left, stats.position + stats.right
        assert lo == pytest.approx(X0 - HALF_MAX * left * (depth + 1), rel=5e-3)
        assert hi == pytest.approx(X0 + HALF_MAX * right * (depth + 1), rel=5e-3)
        # the parabola through a kinked peak leans to the wide side, by less than one spacing
        assert abs(stats.position - X0) < H
        assert np.sign(stats.right - stats.left) == np.sign(right - left)
        # a two-piece normal with σ ratio 1.6 has skewness 0.36; the 5 % window leaves well over 0.1
        assert np.sign(stats.skewness) == np.sign(right - left) and abs(stats.skewness) > 0.1


def test_shape_of_degenerate_profiles_is_nan_but_force_is_kept():
    coord = np.linspace(0.0, 4.0, 9)
    stats = profile_stats(coord, -np.ones(9))
    # the trapezoid of a constant is exact: round-off only
    assert math.isnan(stats.peak) and math.isnan(stats.fwhm) and stats.force == pytest.approx(-4.0)
    stats = profile_stats(coord, np.exp(-coord))       # never falls to half on the left
    # 5 %: a linear chord between samples 0.5 apart on exp(-x) crosses half near log 2 = 0.693
    assert math.isnan(stats.left) and stats.right == pytest.approx(math.log(2.0), rel=0.05)


def test_fit_line_ignores_missing_points():
    fit = fit_line([0.0, 1.0, 2.0, 3.0], [1.0, 3.0, float("nan"), 7.0])
    # points on a line: least squares recovers it to round-off
    assert (fit.slope, fit.intercept, fit.r2, fit.points) == pytest.approx((2.0, 1.0, 1.0, 3))
    assert math.isnan(fit_line([1.0], [2.0]).slope)


@pytest.mark.parametrize("angle", [60.0, 75.0, 100.0, 120.0])  # 60, 120: along n_5, n_4
def test_plane_normal_to_a_tilted_force(tmp_path, angle):
    load = Load(X0, 1.0, angle, 0.0)
    out = write(tmp_path, "tilted", loads=[load], response=flamant_behind(load, OFFSET))
    for distance in (3.3, 6.7, 9.1):                 # plane centres off the nodes
        profile = force_plane_response(out, distance)
        fx, fz = load.direction
        # on the plane, to round-off of the sample coordinates
        np.testing.assert_allclose((profile.x - X0) * fx + profile.z * fz, distance)
        np.testing.assert_allclose(profile.x - X0 - distance * fx, profile.coord * fz,
                                   atol=1e-12)                # geometry: round-off only
        model = shape(profile)
        elastic = profile_stats(profile.coord, profile.elastic, SAMPLES_PER_SPACING)
        level = distance + OFFSET
        # 1 %, and h/12 for the position: piecewise-linear interpolation on triangles of side
        # h = 0.25 across widths >= 20 h; seen 0.1 % and 0.006
        assert model.position == pytest.approx(0.0, abs=0.02)
        assert model.peak == pytest.approx(2.0 / (math.pi * level), rel=0.01)
        assert model.fwhm == pytest.approx(FLAMANT_WIDTH_FACTOR * level, rel=0.01)
        assert model.left == pytest.approx(model.right, rel=0.01)
        assert elastic.peak == pytest.approx(2.0 / (math.pi * distance), rel=0.01)
        assert elastic.fwhm == pytest.approx(FLAMANT_WIDTH_FACTOR * distance, rel=0.01)


# ---------------------------------------------------------------- force balance

def test_force_balance_equals_the_known_row_integrals(tmp_path):
    load = Load(X0, 1.5, 70.0, 1.0)
    normal, shear = load.force * load.direction[1], load.force * load.direction[0]

    def response(x, z):
        s = 1.0 + 0.1 * z
        gauss = np.exp(-0.5 * ((x - X0) / s) ** 2) / (math.sqrt(2 * math.pi) * s)
        return {"xx": 0 * x, "xz": shear * (1 + 0.02 * z) * gauss, "zz": normal * (1 - 0.01 * z) * gauss}

    # anisotropic background with σ_xz,bg ≠ 0, so that forgetting to subtract it shows
    out = write(tmp_path, "balance", loads=[load], response=response,
                background=family_background("A", 2.0))
    balance = force_balance(out)
    z = out.row_depths
    # F sin α, F cos α computed twice: round-off
    assert (balance.applied_normal, balance.applied_shear) == pytest.approx((normal, shear))
    # Gaussians of σ >= 4h, > 7σ clear of the sides: h·Σ equals the integral to round-off
    np.testing.assert_allclose(balance.normal, normal * (1 - 0.01 * z), atol=1e-10)
    np.testing.assert_allclose(balance.shear, shear * (1 + 0.02 * z), atol=1e-10)
    np.testing.assert_allclose(balance.normal_deviation, -0.01 * z * normal, atol=1e-10)
    np.testing.assert_allclose(balance.shear_deviation, 0.02 * z * shear, atol=1e-10)
    row = balance.nearest_row(5.0)
    assert z[row] == pytest.approx(5.0, abs=H * ROW_FACTOR / 2)      # nearest: half a row away
    profile = horizontal_response(out, z[row])
    # at a row depth the trapezoid of the interpolated row is h·Σ of its nodes; the trimmed end node
    # lies over 10σ out
    assert shape(profile).force == pytest.approx(balance.normal[row], abs=1e-10)


def test_periodic_profile_wraps_and_carries_the_row_force(tmp_path):
    width, centre = 10.0, 0.3                          # the bump straddles x = 0

    def response(x, z):
        szz = sum(np.exp(-0.5 * (x - centre - m * width) ** 2) for m in (-1, 0, 1))
        szz = szz / math.sqrt(2 * math.pi)
        return {"xx": 0 * x, "xz": 0 * x, "zz": szz}

    out = write(tmp_path, "periodic", width=width, depth=2.0, lateral="periodic", response=response)
    assert out.nx == 40
    depth = out.row_depths[3]
    profile = horizontal_response(out, depth)
    assert (profile.coord[0], profile.coord[-1]) == (0.0, width)
    stats = shape(profile)
    # one full period at a row depth: the trapezoid is exactly h·Σ of the row's nodes
    assert stats.force == pytest.approx(force_balance(out).normal[3], abs=1e-12)
    assert stats.force == pytest.approx(1.0, abs=1e-10)   # unit Gaussian, σ = 4h: Poisson summation
    assert stats.position == pytest.approx(centre, abs=0.01)  # parabola through nodes h apart
    # a horizontal "force plane" through the seam covers one period, not the wrapped line twice
    plane = force_plane_response(out, depth, Load(centre, 1.0, 90.0, 0.0))
    assert plane.coord[-1] - plane.coord[0] == pytest.approx(width)      # round-off
    # samples off the nodes: trapezoid of the piecewise-linear row, error O(h²) of a σ = 4h Gaussian
    assert profile_stats(plane.coord, plane.response).force == pytest.approx(1.0, abs=1e-3)


def shape(profile):
    return profile_stats(profile.coord, profile.response, SAMPLES_PER_SPACING)
