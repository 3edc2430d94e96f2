"""The peak counter (postprocess.peaks) on synthetic profiles with known peaks, and on every row of
a synthetic output file in the solver's layout."""
from __future__ import annotations

import numpy as np
import pytest

import postprocess as pp
from postprocess.peaks import local_maxima, prominences
from postprocess.synthetic import write_response

H = 0.5                                   # sample spacing of the synthetic profiles, λ
X = np.arange(-30.0, 30.0 + H / 2, H)


def gauss(x, centre, sigma, height=1.0):
    return height * np.exp(-0.5 * ((x - centre) / sigma) ** 2)


def test_one_gaussian_is_one_peak_at_its_centre_to_sub_sample_accuracy():
    centre, sigma = 1.37, 2.0             # centre between samples (1.0 and 1.5)
    peaks = pp.find_peaks(X, gauss(X, centre, sigma))
    assert peaks.count == 1
    # The parabola through three samples of a Gaussian: for h/σ = 1/4 its vertex misses the centre
    # by about 1e-3 λ (the quartic term); the nearest sample is 0.13 away.  0.01 = h/50.
    assert abs(peaks.positions[0] - centre) < 0.01, peaks.positions
    assert abs(peaks.heights[0] - 1.0) < 2e-3          # vertex height: error of the same order
    assert np.isnan(peaks.separation)
    assert peaks.centre == pytest.approx(peaks.positions[0])


def test_two_separated_gaussians_are_two_peaks_at_their_centres():
    sigma, left, right = 2.0, -6.2, 5.9   # 6σ apart: each tail shifts the other peak by < 1e-6
    peaks = pp.find_peaks(X, gauss(X, left, sigma) + gauss(X, right, sigma, 0.8))
    assert peaks.count == 2
    np.testing.assert_allclose(peaks.positions, [left, right], atol=0.01)   # as for one Gaussian
    assert peaks.separation == pytest.approx(right - left, abs=0.02)
    assert peaks.centre == pytest.approx((left + right) / 2, abs=0.01)
    # Both bumps stand almost fully clear: prominences are their heights (tails ~ e^-4.5 each).
    np.testing.assert_allclose(peaks.prominences, [1.0, 0.8], atol=0.02)


def test_two_merging_gaussians_are_one_peak_in_the_middle():
    # Two equal Gaussians a distance d apart sum to a single-humped curve for d ≤ 2σ.
    sigma, d = 2.0, 3.8
    f = gauss(X, -d / 2, sigma) + gauss(X, d / 2, sigma)
    peaks = pp.find_peaks(X, f)
    assert peaks.count == 1
    assert abs(peaks.positions[0]) < 1e-9    # symmetric samples: the vertex is the middle
    # Just beyond 2σ the dip is real but shallow (0.7 % of the maximum at d = 2.1σ), so whether
    # it counts depends on the fraction.  The two bumps are mirror images, equal to round-off:
    # one of them carries the dip as its prominence, not both their full height.
    d = 2.1 * sigma
    f = gauss(X, -d / 2, sigma) + gauss(X, d / 2, sigma)
    every = pp.find_peaks(X, f, fraction=0.0)
    dip = f.max() - f[np.argmin(np.abs(X))]
    assert every.count == 2 and 0.005 < dip / f.max() < 0.01
    assert sorted(every.prominences) == pytest.approx([dip, f.max()], rel=1e-12)
    assert pp.find_peaks(X, f, fraction=0.01).count == 1
    assert pp.find_peaks(X, f, fraction=0.001).count == 2


def test_prominence_is_height_above_the_higher_saddle():
    # A big bump (1.0) and a small one (0.3) with a dip to 0.1 between them: the small bump's
    # prominence is 0.3 - 0.1 = 0.2; the big one's is its height above the higher of the lowest
    # points on its two sides (0 on the left, 0.05 at the right end): 0.95.
    f = np.array([0.0, 0.5, 1.0, 0.5, 0.1, 0.2, 0.3, 0.2, 0.05])
    maxima = local_maxima(f)
    np.testing.assert_array_equal(maxima, [2, 6])
    np.testing.assert_allclose(prominences(f, maxima), [0.95, 0.2])
    s = np.arange(f.size, dtype=float)
    assert pp.find_peaks(s, f, fraction=0.19).count == 2
    assert pp.find_peaks(s, f, fraction=0.21).count == 1


def test_noise_below_the_fraction_is_not_a_peak():
    rng = np.random.default_rng(1)
    f = gauss(X, 0.3, 3.0) + 1e-3 * rng.standard_normal(X.size)    # noise 0.1 % of the peak
    assert pp.find_peaks(X, f, fraction=0.0).count > 10          # every wiggle is a local max
    # Noise of amplitude a makes wiggles of prominence up to a few a (here < 0.5 %).
    peaks = pp.find_peaks(X, f)
    assert peaks.count == 1 and abs(peaks.positions[0] - 0.3) < 0.1
    assert pp.PROMINENCE_FRACTION == 0.01


def test_plateau_counts_once_and_end_samples_never():
    f = np.array([0.0, 1.0, 2.0, 2.0, 2.0, 1.0, 0.0])
    np.testing.assert_array_equal(local_maxima(f), [3])
    assert pp.find_peaks(np.arange(7.0), np.arange(7.0)).count == 0          # maximum at an end
    assert pp.find_peaks(X, -gauss(X, 0.0, 2.0)).count == 0                  # nothing positive
    assert pp.find_peaks(X, np.full(X.size, np.nan)).count == 0


def test_separation_is_between_the_two_most_prominent_peaks():
    f = gauss(X, -8, 1.5) + gauss(X, 8, 1.5) + gauss(X, 20, 1.5, 0.1)
    peaks = pp.find_peaks(X, f)
    assert peaks.count == 3
    assert peaks.separation == pytest.approx(16.0, abs=0.02)
    assert peaks.centre == pytest.approx(0.0, abs=0.01)
    assert peaks.above(0.2).count == 2


def test_fraction_out_of_range_is_refused():
    with pytest.raises(ValueError, match="fraction"):
        pp.find_peaks(X, gauss(X, 0, 1), fraction=1.0)
    with pytest.raises(ValueError, match="fraction"):
        pp.find_peaks(X, gauss(X, 0, 1), fraction=0.2).above(0.1)
    with pytest.raises(ValueError, match="1-d"):
        pp.find_peaks(X[:-1], gauss(X, 0, 1))


def test_plane_peaks_on_every_row_of_an_output_file(tmp_path):
    # σ_zz response: two bells of standard deviation σ = 1.5 λ at x0 ± max(z − 4, 0).  Their sum
    # is single-humped while their distance 2(z − 4) ≤ 2σ (z ≤ 5.5) and double-humped below.
    centre, sigma, width, depth = 20.0, 1.5, 40.0, 12.0

    def half_separation(z):
        return np.maximum(z - 4.0, 0.0)

    def field(x, z):
        a = half_separation(z)
        zz = gauss(x, centre - a, sigma) + gauss(x, centre + a, sigma)
        return {"xx": np.zeros_like(x), "xz": np.zeros_like(x), "zz": zz}

    path = write_response(tmp_path / "two.h5", width=width, depth=depth, spacing=H,
                          loads=[pp.Load(centre, 1.0, 90.0, 1.0)], response=field)
    out = pp.read_output(path)
    rows = pp.plane_peaks(out)
    assert [r.depth for r in rows] == pytest.approx(out.row_depths)
    for r in rows:
        d = 2 * half_separation(r.depth)
        if d < 2 * sigma - 0.1:         # single-humped (d ≤ 2σ), off the borderline
            assert r.peaks.count == 1, (r.depth, r.peaks.positions)
            assert r.peaks.positions[0] == pytest.approx(centre, abs=0.01)
        elif d > 2.3 * sigma:           # dip deeper than 5 % of the maximum (1 % near 2.12σ)
            assert r.peaks.count == 2, (r.depth, r.peaks.positions)
            assert r.peaks.centre == pytest.approx(centre, abs=0.01)
        if d > 4 * sigma:               # each tail pulls the other bell's top by < 0.01 λ
            assert r.peaks.separation == pytest.approx(d, abs=0.03)
    # The window: only |x − load| ≤ reach is searched, so the far bell drops out at depth 12.
    deep = pp.plane_peaks(out, [12.0], reach=10.0)[0]
    assert deep.peaks.count == 2
    deep = pp.plane_peaks(out, [12.0], reach=6.0)[0]
    assert deep.peaks.count == 0          # both bells at 20 ± 8: only their flanks are inside
