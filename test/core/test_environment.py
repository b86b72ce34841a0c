"""
The fixture's voxels (Occupancy): its refusals, its fields per link radius, its grids.

The grid is what it hands the compiled checks; its collision answers against a dilated
grid and coal are test_reachability's occupancy tests.
"""

from bpo_ros.core.environment import MAX_OCCUPANCY_CELLS, Occupancy
from bpo_ros.core.errors import InputError
import numpy as np
import pytest


def test_the_voxels_are_two_centimetres_unless_asked():
    assert Occupancy(np.zeros((1, 3))).resolution_m == 0.02
    assert Occupancy(np.zeros((1, 3)), 0.05).resolution_m == 0.05


@pytest.mark.parametrize('resolution', [0.0, -0.02, float('nan')])
def test_a_resolution_that_is_not_positive_is_named(resolution):
    with pytest.raises(InputError) as raised:
        Occupancy(np.zeros((2, 3)), resolution)
    assert str(raised.value) == f'occupancy resolution_m = {resolution}; expected > 0'


def test_bad_points_are_named_as_the_occupancy_points():
    with pytest.raises(InputError, match=r'^occupancy points has shape \(4, 2\); expected N x 3$'):
        Occupancy(np.zeros((4, 2)))
    with pytest.raises(InputError, match=r'^occupancy points has a non-finite value nan'):
        Occupancy(np.array([[0.0, 0.0, np.nan]]))


def test_the_voxel_box_is_counted_cell_by_cell_and_named_with_its_extent():
    # Points at voxel centres 200 x 100 x 1000 voxels apart (at 1 cm, away from the
    # origin by different amounts on each axis): a box of exactly the most cells.
    low = (np.array([500, 700, 300]) + 0.5) * 0.01
    corner = np.array([low, low + np.array([199, 99, 999]) * 0.01])
    assert 200 * 100 * 1000 == MAX_OCCUPANCY_CELLS
    Occupancy(corner, 0.01)
    # One voxel more along y: 20.2 million cells, refused with the box's size.
    with pytest.raises(InputError) as raised:
        Occupancy(corner + [[0.0, 0.0, 0.0], [0.0, 0.01, 0.0]], 0.01)
    assert str(raised.value) == (
        'the occupancy voxels span 2.00 x 1.01 x 10.00 m: 2.02e+07 cells of 0.01 m; expected '
        'at most 2e+07: cut the cloud (surface.region_of_interest) or raise '
        'planning.occupancy_resolution_m')
    # Kilometres apart on every axis: more cells than an int64 holds, still refused.
    with pytest.raises(InputError, match=r'span 100000\.02 x 100000\.02 x 100000\.02 m: '
                                         r'1\.25e\+20 cells'):
        Occupancy(np.array([[0.0, 0.0, 0.0], [1e5, 1e5, 1e5]]))


def test_a_long_fixture_is_padded_on_each_axis_by_its_own_extent():
    # 6 m x 0.3 m x 0.3 m at 2 cm: a few hundred thousand cells, though a cube of its
    # longest side would be more than the bound.
    points = np.array([[0.0, 0.0, 0.8], [6.0, 0.3, 1.1]])
    grid = Occupancy(points).grid(np.array([0.05]))
    shape = grid[3]
    assert shape.prod() < MAX_OCCUPANCY_CELLS < shape.max() ** 3
    assert shape.tolist() == [301 + 2 * 6, 16 + 2 * 6, 16 + 2 * 6]


def test_each_link_radius_gets_its_own_field():
    occupancy = Occupancy(np.array([[0.5, 0.0, 0.8]]))
    narrow, wide = occupancy.grid(np.array([0.03])), occupancy.grid(np.array([0.05, 0.0]))
    # The bound: the radius in voxels plus a voxel diagonal; certified: another diagonal
    # and a rounding slack.
    assert narrow[4] == pytest.approx(1.5 + 2.0 * 3.0 ** 0.5 + 1e-3, abs=1e-12)
    assert wide[4] == pytest.approx(2.5 + 2.0 * 3.0 ** 0.5 + 1e-3, abs=1e-12)
    assert narrow[5].sum() < wide[5].sum()
    # The widest radius of each call decides; asked again, the same field.
    assert occupancy.grid(np.array([0.0, 0.03]))[5] is narrow[5]
    # Only the segments with a radius are checked.
    assert wide[0].tolist() == [0]


def test_no_grid_without_a_checked_segment_or_an_occupied_voxel():
    occupancy = Occupancy(np.array([[0.5, 0.0, 0.8]]))
    assert occupancy.grid(np.zeros(3)) is None
    assert Occupancy(np.zeros((0, 3))).grid(np.array([0.05])) is None
    assert not Occupancy(np.zeros((0, 3))).collides(np.zeros((2, 2, 3)), np.array([0.05])).any()


def test_integer_skeletons_are_checked_as_coordinates():
    # A skeleton through the voxel at (1, 0, 1) m and one 2 m away, given in whole metres.
    occupancy = Occupancy(np.array([[1.0, 0.0, 1.0]]))
    skeletons = np.array([[[0, 0, 1], [2, 0, 1]], [[0, 2, 1], [2, 2, 1]]])
    assert occupancy.collides(skeletons, np.array([0.05])).tolist() == [True, False]
    assert occupancy.collides(skeletons.astype(float), [0.05]).tolist() == [True, False]


def test_segments_crossing_or_skirting_each_face_of_the_grid():
    # One occupied voxel: the grid is a box padded around it, and a segment of radius r
    # collides iff it passes within about r of the voxel (exact distances, no field).
    fixture = np.array([0.5, 0.2, 0.8])
    occupancy, radius = Occupancy(fixture[None]), 0.05
    far, clear = 2.0, radius + 0.06       # past every face; off the voxel by r + 3 voxels
    skeletons, expected = [], []
    for axis in range(3):
        along = np.eye(3)[axis]
        for side in (-1.0, 1.0):
            # From the fixture out through a face, and lying across the grid through it
            # (both ends past the box on that axis, inside it on the others): colliding.
            skeletons += [[fixture, fixture + side * far * along],
                          [fixture - far * along, fixture + far * along]]
            expected += [True, True]
            # Past a face on one axis only, and skirting the voxel: clear.
            offset = np.eye(3)[(axis + 1) % 3] * side * clear
            skeletons += [[fixture + offset - far * along, fixture + offset + far * along],
                          [fixture + side * far * along, fixture + side * 2 * far * along]]
            expected += [False, False]
    got = occupancy.collides(np.array(skeletons), np.array([radius]))
    assert got.tolist() == expected
