"""The checks of a solution on a split lattice (fcm_petsc.chains.diagnostics) against the same
numbers computed serially, with numpy, from the gathered field."""
import numpy as np
import pytest

from collective import MPI_COMM, owned_part, split_lattice
from fcm_petsc.chains import geometry
from fcm_petsc.physics import model
from fcm_petsc.chains.diagnostics import NEGATIVE_TOLERANCE, check, first_zero, path_end

SHAPES = {"rows": (31, 12), "columns": (9, 41), "both": (20, 20)}
BACKGROUND = model.family_background("A", 0.5)      # σ_xz,bg ≠ 0: its subtraction shows
APPLIED = (0.3, 1.1)


def field_with_minimum(lattice, node, k, value, seed=4):
    """Densities in [0.5, 2] (the same on every rank) with ``value`` at chain ``k`` of
    global node ``node`` = (j, i), the field's unique minimum."""
    P = np.random.default_rng(seed).uniform(0.5, 2.0, (lattice.nz, lattice.nx, 6))
    P[node + (k,)] = value
    return P


def serial_diagnostics(lattice, P):
    """What check() should find, from the whole field on one rank."""
    x, z = geometry.node_coordinates(lattice.nz, lattice.nx, lattice.h)
    node, k = divmod(int(np.nanargmin(P)), 6)
    s, s_bg = model.stress(P), model.stress(BACKGROUND)
    return dict(min_density=np.nanmin(P), min_location=(x.flat[node], z.flat[node], k),
                max_density=np.nanmax(P),
                row_force_z=lattice.h * (s["zz"] - s_bg["zz"]).sum(axis=1),
                row_force_x=lattice.h * (s["xz"] - s_bg["xz"]).sum(axis=1))


def last_ranks_node(lattice):
    """A node in the middle of the last rank's block: the minimum is not on rank 0."""
    b = MPI_COMM.allgather(lattice.block)[-1]
    return ((b.ys + b.ye) // 2, (b.xs + b.xe) // 2)


@pytest.mark.parametrize("value", [0.1, -0.2], ids=["positive", "negative"])
def test_minimum_location_and_row_forces_equal_the_serial_ones(split, value):
    L = split_lattice(split, SHAPES, spacing=0.5)
    node = last_ranks_node(L)
    P = field_with_minimum(L, node, 3, value)
    d = check(L, owned_part(L, P), BACKGROUND, APPLIED)
    want = serial_diagnostics(L, P)
    assert d.finite and d.physical == (value > 0)
    # min and max are values of the field, passed through unchanged
    assert (d.min_density, d.max_density) == (want["min_density"], want["max_density"])
    assert d.min_location == want["min_location"], (d.min_location, node)
    # row sums over the ranks' pieces of a row, then the sum of the pieces: the order of
    # the additions differs from numpy's: a few ulps of row forces up to 30 (measured 3.6e-15)
    for name in ("row_force_z", "row_force_x"):
        assert np.allclose(getattr(d, name), want[name], rtol=0, atol=1e-13), name
    # the deviation is taken from the force the surface row transmits, the walls' share is
    # the surface row's force less the bottom row's
    fz, fx = want["row_force_z"], want["row_force_x"]
    deviation = max(np.max(np.abs(fz - fz[0])), np.max(np.abs(fx - fx[0])))
    assert d.force_balance_deviation == pytest.approx(deviation, abs=1e-13)
    assert d.surface_force == pytest.approx((fx[0], fz[0]), abs=1e-13)
    assert d.applied_force == APPLIED
    assert d.wall_force == pytest.approx((fx[0] - fx[-1], fz[0] - fz[-1]), abs=1e-13)


def test_a_nan_on_one_rank_is_seen_by_all(split):
    L = split_lattice(split, SHAPES, spacing=0.5)
    node = last_ranks_node(L)
    P = field_with_minimum(L, (0, 0), 2, 0.2)      # the minimum on rank 0 ...
    P[node + (1,)] = np.nan                       # ... a NaN on the last rank
    d = check(L, owned_part(L, P), BACKGROUND, APPLIED)
    assert not d.finite and not d.physical
    assert d.min_density == 0.2 and d.min_location == (0.0, 0.0, 2)
    assert d.max_density == np.nanmax(P)


def test_round_off_negatives_are_physical(split):
    """A density of -½ NEGATIVE_TOLERANCE × max P is round-off, not a negative density."""
    L = split_lattice(split, SHAPES, spacing=0.5)
    node = last_ranks_node(L) + (0,)
    P = field_with_minimum(L, node[:2], 0, 0.0)
    P[node] = -0.5 * NEGATIVE_TOLERANCE * P.max()
    assert check(L, owned_part(L, P), BACKGROUND, APPLIED).physical
    P[node] = -2.0 * NEGATIVE_TOLERANCE * P.max()
    assert not check(L, owned_part(L, P), BACKGROUND, APPLIED).physical


def test_path_end_names_the_density_that_reaches_zero_first(split):
    """Two converged states of a loading path, at 40 % and 50 % of the load: continued
    linearly, the density at the last rank's node (1 -> 0.5: zero at 60 %) vanishes before the
    one on rank 0 (1 -> 0.9: zero at 140 %), whatever the split."""
    L = split_lattice(split, SHAPES, spacing=0.5)
    node = last_ranks_node(L)
    before = np.random.default_rng(5).uniform(0.5, 2.0, (L.nz, L.nx, 6))
    last = before + 0.01                                  # the rest rises
    before[node + (2,)], last[node + (2,)] = 1.0, 0.5
    before[0, 0, 4], last[0, 0, 4] = 1.0, 0.9
    text = path_end(L, owned_part(L, before), owned_part(L, last), 0.4, 0.5)
    x, z = geometry.node_coordinates(L.nz, L.nx, L.h)
    assert f"chain 2 at x = {x[node]:.4g}, z = {z[node]:.4g}" in text, text
    assert "(0.5, -0.05 per 1 % of the load)" in text and "at about 60 % of the load" in text
    # nothing falls: the fastest change is named instead
    last = before + 0.01
    last[node + (1,)] += 0.5
    text = path_end(L, owned_part(L, before), owned_part(L, last), 0.4, 0.5)
    assert text.startswith("no density falls") and f"chain 1 at x = {x[node]:.4g}" in text


def test_first_zero_follows_the_density_that_vanishes_first(split):
    """Three converged states on a path that folds, λ = 0.6 - (d + 0.2)²: the density at the
    last rank's node falls 0.3, 0.2, 0.1 (zero at λ = 0.56 by the inverse quadratic, 0.58
    linearly), one on rank 0 falls more slowly (zero after 0.7 either way): every rank gets
    0.56, and 0.58 from the last two states."""
    L = split_lattice(split, SHAPES, spacing=0.5)
    node = last_ranks_node(L)
    d = np.array([0.3, 0.2, 0.1])
    fractions = list(0.6 - (d + 0.2) ** 2)
    base = np.random.default_rng(6).uniform(0.5, 2.0, (L.nz, L.nx, 6))
    states = []
    for i, value in enumerate(d):
        P = base + 0.01 * i                                 # the rest rises
        P[node + (2,)] = value
        P[0, 0, 4] = 1.0 - 0.5 * i * (fractions[1] - fractions[0])
        states.append(owned_part(L, P))
    assert first_zero(L, states, fractions) == pytest.approx(0.56, abs=1e-12)
    assert first_zero(L, states[1:], fractions[1:]) == pytest.approx(0.58, abs=1e-12)
