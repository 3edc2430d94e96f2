"""Comparisons across files: superposition, the base of layers, sensitivity to the domain size."""
from __future__ import annotations

import math

import numpy as np
import pytest

from fcm_petsc.chains.geometry import ROW_FACTOR
from postprocess import FLAMANT_WIDTH_FACTOR, Load, domain_size_change, flamant_stress, layer_bases, read_output, superposition
from postprocess.synthetic import write_response

H = 0.25                          # lattice spacing (λ)
LOAD_A, LOAD_B = Load(12.0, 1.0, 90.0, 1.0), Load(18.0, 0.5, 75.0, 1.0)


def bump(load: Load, x, z):
    """A Gaussian response of the load's force, widening with depth."""
    s = 1.0 + 0.3 * z
    g = load.force * np.exp(-0.5 * ((x - load.x) / s) ** 2) / (math.sqrt(2 * math.pi) * s)
    fx, fz = load.direction
    return {"xx": 0 * x, "xz": fx * g, "zz": fz * g}


def field_sum(*parts):
    return {key: sum(part[key] for part in parts) for key in ("xx", "xz", "zz")}


def run(tmp_path, name, loads, response=None, width=30.0, depth=8.0):
    return read_output(write_response(tmp_path / f"{name}.h5", width=width, depth=depth, spacing=H,
                                      loads=loads, response=response))


@pytest.fixture
def singles(tmp_path):
    return [run(tmp_path, "a", [LOAD_A], lambda x, z: bump(LOAD_A, x, z)),
            run(tmp_path, "b", [LOAD_B], lambda x, z: bump(LOAD_B, x, z))]


@pytest.mark.parametrize("with_background_run", [True, False])
def test_superposition_of_a_linear_fixture_is_exact(tmp_path, singles, with_background_run):
    joint = run(tmp_path, "joint", [LOAD_A, LOAD_B],
                lambda x, z: field_sum(bump(LOAD_A, x, z), bump(LOAD_B, x, z)))
    background = run(tmp_path, "bg", []) if with_background_run else None
    checks = superposition(joint, singles, [1.0, 3.3, 6.0], background)
    assert [c.depth for c in checks] == [1.0, 3.3, 6.0]
    for check in checks:
        assert check.ratio < 1e-12                    # round-off of σ = Σ n n (1 + p) − 3
        assert np.abs(check.joint).max() > 0.1


def test_superposition_reports_the_size_of_a_nonlinear_part(tmp_path, singles):
    def extra(x, z):
        return 0.02 * np.exp(-0.5 * (x - 15.0) ** 2) * (1.0 + z)

    def joint_field(x, z):
        parts = field_sum(bump(LOAD_A, x, z), bump(LOAD_B, x, z))
        return {**parts, "zz": parts["zz"] + extra(x, z)}

    joint = run(tmp_path, "joint", [LOAD_A, LOAD_B], joint_field)
    row = 12
    depth = row * H * ROW_FACTOR
    check, = superposition(joint, singles, [depth])
    x = joint.x[row]
    # at a row depth the profile interpolates that row's nodes, so the maxima are the nodes' maxima
    expected = extra(x, depth).max() / joint_field(x, np.full_like(x, depth))["zz"].max()
    assert check.ratio == pytest.approx(expected, rel=1e-9)      # same numbers, round-off only
    np.testing.assert_allclose(check.difference, np.interp(check.coord, x, extra(x, depth)),
                               atol=1e-12)


def test_superposition_refuses_runs_on_other_lattices(tmp_path, singles):
    joint = run(tmp_path, "joint", [LOAD_A, LOAD_B], width=20.0)
    with pytest.raises(ValueError, match="differ in lattice"):
        superposition(joint, singles, [1.0])


def flamant_from_above(load: Load, offset: float = 1.0):
    def response(x, z):
        return flamant_stress(x, z + offset, load.x, load.force, load.angle)
    return response


def test_layer_bases_are_the_bottom_rows_in_order_of_depth(tmp_path):
    layers = []
    for depth in (12.0, 4.0, 8.0):
        load = Load(20.0, 1.0, 90.0, 0.0)
        layers.append(run(tmp_path, f"layer{depth:g}", [load], flamant_from_above(load),
                          width=40.0, depth=depth))
    series = layer_bases(layers)
    bottoms = sorted(o.bottom for o in layers)
    np.testing.assert_allclose(series.levels, bottoms)     # the same row depths: round-off
    for bottom, stats in zip(bottoms, series.stats):
        # 0.5 %: linear interpolation of the half-max crossings at spacing h/2
        assert stats.fwhm == pytest.approx(FLAMANT_WIDTH_FACTOR * (bottom + 1.0), rel=5e-3)
    assert series.fit.slope == pytest.approx(FLAMANT_WIDTH_FACTOR, rel=5e-3)
    assert series.elastic_fit.slope == pytest.approx(FLAMANT_WIDTH_FACTOR, rel=5e-3)


@pytest.mark.parametrize("scale", [1.0, 1.1])
def test_domain_size_change_is_aligned_on_the_load(tmp_path, scale):
    small_load, large_load = Load(10.0, 1.0, 90.0, 0.0), Load(20.0, 1.0, 90.0, 0.0)
    small = run(tmp_path, "small", [small_load], flamant_from_above(small_load), width=20.0, depth=6.0)
    large = run(tmp_path, "large", [large_load], flamant_from_above(Load(20.0, scale, 90.0, 0.0)),
                width=40.0, depth=12.0)
    for depth in (2.0, 4.5):
        change = domain_size_change(small, large, depth)
        relative = (scale - 1.0) / scale              # |a − b| / |b| with b = scale·a
        # the aligned grids share their nodes, so nothing but round-off separates the profiles
        assert change.relative_l2 == pytest.approx(relative, abs=1e-12)
        assert change.relative_max == pytest.approx(relative, abs=1e-12)
        assert change.depth == depth
