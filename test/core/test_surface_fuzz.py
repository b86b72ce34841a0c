"""
fit_slds on random small clouds, degenerate ones first (hypothesis, derandomised).

Every cloud either gives discs that keep the module's promises (centres on the cloud,
unit normals towards the hint, areas that add up, at most one disc per point) or is
refused with an InputError that says why: no other exception, whatever the cloud.
"""

import math

from bpo_ros.core.errors import InputError
from bpo_ros.core.surface import fit_slds, fixture_points, MAX_COORDINATE_M, SurfaceOptions
from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
import pytest

KINDS = ['identical', 'collinear', 'plane', 'tilted_plane', 'two_far_clusters', 'blob',
         'plane_and_speck', 'few']


@st.composite
def clouds(draw):
    kind = draw(st.sampled_from(KINDS))
    count = draw(st.integers(3, 500)) if kind != 'few' else draw(st.integers(0, 60))
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
    size = draw(st.sampled_from([0.05, 0.3, 1.0, 3.0]))
    if kind == 'identical':
        points = np.tile(rng.uniform(-1, 1, 3), (count, 1))
    elif kind == 'collinear':
        points = np.outer(rng.uniform(0, size, count), rng.normal(size=3))
    elif kind in ('plane', 'plane_and_speck', 'few'):
        points = np.column_stack([rng.uniform(0, size, count), rng.uniform(0, size, count),
                                  rng.normal(0, draw(st.sampled_from([0.0, 1e-4, 0.003])),
                                             count)])
        if kind == 'plane_and_speck':
            points[:3] = points[0] + draw(st.sampled_from([0.3, 5.0, 19.0, 500.0]))
    elif kind == 'tilted_plane':
        u, v = rng.uniform(0, size, (2, count))
        axes = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        points = np.column_stack([u, v, np.zeros(count)]) @ axes
    elif kind == 'two_far_clusters':
        half = count // 2
        points = np.column_stack([rng.uniform(0, size, count), rng.uniform(0, size, count),
                                  np.zeros(count)])
        points[half:] += draw(st.sampled_from([0.25, 2.0, 30.0, 5000.0]))
    else:
        points = rng.normal(0, size, (count, 3))
    # Far from the origin (up to the module's bound, and now and then beyond it).
    points = points + draw(st.sampled_from([0.0, 0.0, 1.0, -700.0, 9990.0, 2e4, 1e30]))
    if count and draw(st.integers(0, 4)) == 0:
        rows = rng.integers(0, count, draw(st.integers(1, count)))
        points[rows, rng.integers(0, 3, len(rows))] = draw(st.sampled_from(
            [math.nan, math.inf, -math.inf]))
    options = SurfaceOptions(disc_radius_m=draw(st.sampled_from([0.005, 0.02, 0.04, 0.1])),
                             min_points=draw(st.sampled_from([3, 10, 50])),
                             outlier_neighbours=draw(st.sampled_from([0, 4, 16])))
    return kind, points, options


OUTCOMES = []


@settings(max_examples=400, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(clouds())
def test_random_clouds_give_sound_discs_or_an_input_error(case):
    kind, points, options = case
    check_obstacles(points, options)
    try:
        discs = fit_slds(points, options)
    except InputError as error:
        assert len(str(error)) > 10 and len(str(error)) < 1000
        OUTCOMES.append((kind, 'refused'))
        finite = points[np.all(np.isfinite(points), axis=1)]
        if len(finite) and np.abs(finite).max() > MAX_COORDINATE_M:
            assert 'coordinates up to' in str(error)
        return
    OUTCOMES.append((kind, 'discs'))
    finite = points[np.all(np.isfinite(points), axis=1)]
    assert np.abs(finite).max() <= MAX_COORDINATE_M
    count = len(discs)
    assert 1 <= count <= len(finite)
    for array, shape in ((discs.centres, (count, 3)), (discs.normals, (count, 3)),
                         (discs.radii, (count,)), (discs.areas, (count,))):
        assert array.shape == shape and np.all(np.isfinite(array))
    # Each centre is snapped onto a point of the cloud.
    gaps = np.min(np.linalg.norm(discs.centres[:, None] - finite[None], axis=-1), axis=1)
    assert np.all(gaps <= 1e-9 * max(1.0, np.abs(finite).max()))
    assert np.allclose(np.linalg.norm(discs.normals, axis=1), 1.0)
    assert np.all(discs.normals @ np.asarray(options.normal_hint) >= -1e-12)
    assert np.all(discs.radii == options.disc_radius_m)
    assert np.all(discs.areas >= 0)
    assert math.isclose(discs.areas.sum(), count * discs.pitch_m ** 2, rel_tol=1e-9)
    assert kind not in ('identical', 'collinear')


def check_obstacles(points, options):
    """Check the obstacle points of the same cloud: finite points of it, or an InputError."""
    try:
        obstacles = fixture_points(points, options)
    except InputError as error:
        assert len(str(error)) > 10
        return
    assert obstacles.ndim == 2 and obstacles.shape[1] == 3 and len(obstacles) >= 3
    assert np.all(np.isfinite(obstacles)) and len(obstacles) <= len(points)
    assert np.abs(obstacles).max() <= MAX_COORDINATE_M


def test_the_fuzzing_reached_both_outcomes():
    if not OUTCOMES:
        pytest.skip('run with the fuzz test')
    outcomes = [o for _, o in OUTCOMES]
    assert outcomes.count('discs') >= 30 and outcomes.count('refused') >= 30, \
        {o: outcomes.count(o) for o in set(outcomes)}


@pytest.mark.parametrize('points', [np.zeros((0, 3)), np.zeros((10, 2)), np.zeros(9),
                                    np.array([['a', 'b', 'c']] * 60), np.zeros((2, 3, 3)),
                                    [[1, 2]], None])
def test_malformed_arrays_are_input_errors(points):
    with pytest.raises(InputError):
        fit_slds(points)
