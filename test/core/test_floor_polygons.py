"""
Floor polygons against oracles that share no code with them.

- Inside: the winding number (angles summed), not the even-odd ray parity.
- Overlap: the area of one polygon clipped to the other, a convex one (Sutherland-Hodgman
  and the shoelace formula), not edge crossings and vertex parities.
- Self-crossing: every pair of edges intersected exactly, in rationals.
"""

from fractions import Fraction
import math

from bpo_ros.core import floor_polygons
from bpo_ros.core.errors import InputError
from bpo_ros.core.floor_polygons import check_keep_out_sizes, footprints_overlap
from bpo_ros.core.floor_polygons import MAX_KEEP_OUT_POLYGONS, MAX_KEEP_OUT_TOTAL_VERTICES
from bpo_ros.core.floor_polygons import MAX_KEEP_OUT_VERTICES, points_in_polygon
from bpo_ros.core.floor_polygons import polygons_overlap, transform_polygon, validate_keep_out
import numpy as np
import pytest


# --- the oracles ------------------------------------------------------------------------

def winding_number(point, polygon) -> int:
    """Count the turns of the polygon's boundary about ``point`` (0 outside a simple one)."""
    total = 0.0
    for a, b in zip(polygon, np.roll(polygon, -1, axis=0)):
        first = math.atan2(a[1] - point[1], a[0] - point[0])
        second = math.atan2(b[1] - point[1], b[0] - point[0])
        total += (second - first + math.pi) % (2 * math.pi) - math.pi
    return round(total / (2 * math.pi))


def shoelace_area(polygon) -> float:
    if len(polygon) < 3:
        return 0.0
    x, y = np.asarray(polygon, dtype=float).T
    return 0.5 * abs(float(np.sum(x * np.roll(y, -1) - y * np.roll(x, -1))))


def clip_to_convex(subject, convex):
    """Sutherland-Hodgman: ``subject`` (any simple polygon) clipped to a convex polygon."""
    convex = np.asarray(convex, dtype=float)
    x, y = convex.T
    if np.sum(x * np.roll(y, -1) - y * np.roll(x, -1)) < 0:
        convex = convex[::-1]                     # counter-clockwise: inside is on the left
    output = [tuple(p) for p in np.asarray(subject, dtype=float)]
    for a, b in zip(convex, np.roll(convex, -1, axis=0)):
        def side(p):
            return (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
        points, output = output, []
        for k, current in enumerate(points):
            previous = points[k - 1]
            s_now, s_before = side(current), side(previous)
            if (s_now >= 0) != (s_before >= 0):
                t = s_before / (s_before - s_now)
                output.append((previous[0] + t * (current[0] - previous[0]),
                               previous[1] + t * (current[1] - previous[1])))
            if s_now >= 0:
                output.append(current)
        if not output:
            break
    return output


def overlap_area(polygon, convex) -> float:
    return shoelace_area(clip_to_convex(polygon, convex))


def star_polygon(rng, centre, radius, count):
    """Make a simple polygon, concave in general: vertices at sorted angles, random radii."""
    angles = np.sort(rng.uniform(0, 2 * math.pi, count))
    radii = rng.uniform(0.3, 1.0, count) * radius
    return np.column_stack([centre[0] + radii * np.cos(angles),
                            centre[1] + radii * np.sin(angles)])


def convex_polygon(rng, centre, radius, count):
    """Return the convex hull (monotone chain) of random points about ``centre``."""
    points = sorted(map(tuple, rng.uniform(-radius, radius, (count, 2)) + centre))

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    lower, upper = [], []
    for p in points:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(points):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def segments_meet_exactly(a0, a1, b0, b1) -> bool:
    """Whether two closed segments share a point, in rationals (touching counts)."""
    a0, a1, b0, b1 = ([Fraction(float(c)) for c in p] for p in (a0, a1, b0, b1))

    def orient(p, q, r):
        value = (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])
        return (value > 0) - (value < 0)

    def on(p, q, r):                     # r on segment p-q, given the three are collinear
        return min(p[0], q[0]) <= r[0] <= max(p[0], q[0]) and \
            min(p[1], q[1]) <= r[1] <= max(p[1], q[1])
    o1, o2, o3, o4 = orient(a0, a1, b0), orient(a0, a1, b1), orient(b0, b1, a0), \
        orient(b0, b1, a1)
    if o1 != o2 and o3 != o4:
        return True
    return (o1 == 0 and on(a0, a1, b0)) or (o2 == 0 and on(a0, a1, b1)) or \
        (o3 == 0 and on(b0, b1, a0)) or (o4 == 0 and on(b0, b1, a1))


def first_self_crossing(polygon):
    """Return the first (i, j), i < j, of non-neighbouring edges that meet, or None."""
    count = len(polygon)
    for i in range(count):
        for j in range(i + 2, count):
            if i == 0 and j == count - 1:
                continue
            if segments_meet_exactly(polygon[i], polygon[(i + 1) % count],
                                     polygon[j], polygon[(j + 1) % count]):
                return i, j
    return None


def rotated(polygon, pose):
    """Turn the polygon by pose[2] and move it to pose[:2], one vertex at a time."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.array([[pose[0] + c * x - s * y, pose[1] + s * x + c * y] for x, y in polygon])


#: The reference robot's footprint, a 0.6 m x 0.5 m rectangle about its base frame.
RECTANGLE = np.array([[0.3, -0.25], [0.3, 0.25], [-0.3, 0.25], [-0.3, -0.25]])
#: Clipped areas below this [m^2] are neither clearly overlapping nor clearly apart.
AMBIGUOUS_AREA = 1e-9


# --- placing polygons -------------------------------------------------------------------

def test_transform_polygon_turns_counter_clockwise_then_moves():
    poses = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, math.pi / 2], [-0.5, 0.25, math.pi],
                      [0.3, -0.7, -math.pi / 2], [2.0, 1.0, 0.4]])
    placed = transform_polygon(RECTANGLE, poses)
    assert placed.shape == (5, 4, 2)
    for pose, outline in zip(poses, placed):
        assert np.allclose(outline, rotated(RECTANGLE, pose), atol=1e-15)
    # Turned a quarter left, the front-left corner (0.3, 0.25) is at (-0.25, 0.3).
    assert np.allclose(placed[1, 1], [1.0 - 0.25, 2.0 + 0.3])


def test_transform_polygon_of_many_vertices_and_no_poses():
    rng = np.random.default_rng(3)
    polygon = rng.uniform(-1, 1, (9, 2))
    poses = rng.uniform(-3, 3, (6, 3))
    placed = transform_polygon(polygon, poses)
    for pose, outline in zip(poses, placed):
        assert np.allclose(outline, rotated(polygon, pose), atol=1e-14)
    assert transform_polygon(polygon, np.zeros((0, 3))).shape == (0, 9, 2)


# --- inside -----------------------------------------------------------------------------

@pytest.mark.parametrize('seed', range(6))
def test_points_in_polygon_agree_with_the_winding_number(seed):
    rng = np.random.default_rng(seed)
    polygon = star_polygon(rng, (0.2, -0.1), 1.0, int(rng.integers(3, 14)))
    if seed == 0:
        polygon = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], dtype=float)
    points = rng.uniform(-1.2, 1.4, (400, 2))
    inside = points_in_polygon(points, polygon)
    assert inside.dtype == bool and inside.shape == (400,)
    expected = [winding_number(p, polygon) != 0 for p in points]
    assert inside.tolist() == expected
    assert 0 < sum(expected) < len(points)          # both answers are asked


def test_points_in_polygon_with_horizontal_and_vertical_edges():
    # An L of axis-aligned edges: horizontal edges (a zero division in the crossing's x)
    # are never crossed by the horizontal ray.
    polygon = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], dtype=float)
    points = np.array([[0.5, 0.5], [1.5, 0.5], [0.5, 1.5], [1.5, 1.5], [2.5, 0.5], [-0.5, 1.0],
                       [0.5, 2.5], [1.5, -0.5]])
    assert points_in_polygon(points, polygon).tolist() == \
        [True, True, True, False, False, False, False, False]
    assert points_in_polygon(points, polygon[::-1]).tolist() == \
        [True, True, True, False, False, False, False, False]


# --- overlap ----------------------------------------------------------------------------

def expected_overlap(footprint, polygon, footprint_is_convex):
    """Tell a positive area of their intersection (the oracle); None: too close to call."""
    area = overlap_area(polygon, footprint) if footprint_is_convex else \
        overlap_area(footprint, polygon)
    if 0 < area < AMBIGUOUS_AREA:
        return None
    return area > 0


def overlap_cases(seed, footprint_is_convex, count=300):
    """Footprints placed at random poses and one random polygon near them."""
    rng = np.random.default_rng(seed)
    if footprint_is_convex:
        footprint = RECTANGLE if seed % 2 == 0 else convex_polygon(rng, (0, 0), 0.4, 12)
        polygon = star_polygon(rng, rng.uniform(-0.5, 0.5, 2), rng.uniform(0.05, 1.2),
                               int(rng.integers(3, 16)))
    else:
        footprint = star_polygon(rng, (0, 0), 0.4, int(rng.integers(5, 12)))
        polygon = convex_polygon(rng, rng.uniform(-0.5, 0.5, 2), rng.uniform(0.05, 1.0), 10)
    poses = np.column_stack([rng.uniform(-1.8, 1.8, (count, 2)),
                             rng.uniform(-math.pi, math.pi, count)])
    footprints = transform_polygon(footprint, poses)
    expected = [expected_overlap(placed, polygon, footprint_is_convex) for placed in footprints]
    return footprints, polygon, expected


def assert_agrees(answer, expected):
    answer = list(answer)
    known = [k for k, e in enumerate(expected) if e is not None]
    assert len(known) > 0.97 * len(expected)
    assert [answer[k] for k in known] == [expected[k] for k in known]
    assert 0 < sum(expected[k] for k in known) < len(known)      # both answers are asked


@pytest.mark.parametrize('seed', range(8))
@pytest.mark.parametrize('footprint_is_convex', [True, False], ids=['convex', 'concave'])
def test_polygons_overlap_agrees_with_the_clipped_area(seed, footprint_is_convex):
    footprints, polygon, expected = overlap_cases(seed, footprint_is_convex)
    overlap = polygons_overlap(footprints, polygon)
    assert overlap.dtype == bool and overlap.shape == (len(footprints),)
    assert_agrees(overlap, expected)


def test_overlap_of_nested_and_apart_polygons():
    # Each inside the other (no edges cross): the vertex parities alone must tell.
    small = np.array([[-0.1, -0.1], [0.1, -0.1], [0.1, 0.1], [-0.1, 0.1]])
    large = np.array([[-2.0, -2.0], [2.0, -2.0], [2.0, 2.0], [-2.0, 2.0]])
    at = np.array([[0.0, 0.0, 0.3], [5.0, 0.0, 0.0]])
    assert polygons_overlap(transform_polygon(RECTANGLE, at), small).tolist() == [True, False]
    assert polygons_overlap(transform_polygon(RECTANGLE, at), large).tolist() == [True, False]
    # A cross: edges cross, no vertex of either is inside the other.
    bar = np.array([[-0.05, -1.0], [0.05, -1.0], [0.05, 1.0], [-0.05, 1.0]])
    assert polygons_overlap(transform_polygon(RECTANGLE, at[:1]), bar).tolist() == [True]
    # Apart, with overlapping bounding boxes: an L's notch holds the footprint.
    notch = np.array([[-1, -1], [1.5, -1], [1.5, -0.4], [-0.4, -0.4], [-0.4, 1.5], [-1, 1.5]])
    placed = transform_polygon(RECTANGLE, np.array([[0.5, 0.5, 0.0]]))
    assert polygons_overlap(placed, notch).tolist() == [False]
    assert overlap_area(notch, placed[0]) == 0.0


@pytest.mark.parametrize('seed', range(4))
def test_footprints_overlap_any_of_several_polygons(seed):
    rng = np.random.default_rng(100 + seed)
    polygons = [star_polygon(rng, rng.uniform(-1.5, 1.5, 2), rng.uniform(0.1, 0.6),
                             int(rng.integers(3, 12))) for _ in range(int(rng.integers(2, 6)))]
    poses = np.column_stack([rng.uniform(-2, 2, (400, 2)), rng.uniform(-math.pi, math.pi, 400)])
    footprints = transform_polygon(RECTANGLE, poses)
    each = [[expected_overlap(placed, polygon, True) for placed in footprints]
            for polygon in polygons]
    expected = [None if None in column else any(column) for column in zip(*each)]
    answer = footprints_overlap(footprints, polygons)
    assert_agrees(answer, expected)
    # The same as asking each polygon alone.
    alone = np.any([polygons_overlap(footprints, polygon) for polygon in polygons], axis=0)
    assert answer.tolist() == alone.tolist()


@pytest.mark.parametrize('elements', [1, 7, 50, 333])
def test_footprints_overlap_in_small_blocks_gives_the_same(monkeypatch, elements):
    rng = np.random.default_rng(7)
    polygons = [star_polygon(rng, rng.uniform(-1, 1, 2), 0.5, 9),
                convex_polygon(rng, rng.uniform(-1, 1, 2), 0.4, 8)]
    poses = np.column_stack([rng.uniform(-1.5, 1.5, (120, 2)), rng.uniform(-3, 3, 120)])
    footprints = transform_polygon(RECTANGLE, poses)
    whole = footprints_overlap(footprints, polygons)
    monkeypatch.setattr(floor_polygons, '_BLOCK_ELEMENTS', elements)
    assert footprints_overlap(footprints, polygons).tolist() == whole.tolist()
    assert 0 < whole.sum() < len(whole)


def test_each_of_several_polygons_is_looked_at_whole():
    # The last polygon inside a footprint (its vertices, not its edges, tell), the one
    # before it holding a footprint (a footprint vertex's parity over its own edges).
    far = np.array([[10.0, 10.0], [11.0, 10.0], [11.0, 11.0]])
    inner = np.array([[-0.05, -0.05], [0.05, -0.05], [0.0, 0.05]])
    around = np.array([[2.0, -1.0], [4.0, -1.0], [4.0, 1.0], [2.0, 1.0]])
    footprints = transform_polygon(RECTANGLE, np.array([[0.0, 0.0, 0.2], [3.0, 0.0, 1.0],
                                                        [6.0, 0.0, 0.0]]))
    for polygons in ([far, around, inner], [around, far, inner], [far, inner, around]):
        assert footprints_overlap(footprints, polygons).tolist() == [True, True, False]
    assert footprints_overlap(footprints, [far, far, inner]).tolist() == [True, False, False]
    assert footprints_overlap(footprints, [inner, far, far]).tolist() == [True, False, False]


def test_footprints_overlap_of_nothing():
    footprints = transform_polygon(RECTANGLE, np.zeros((3, 3)))
    assert footprints_overlap(footprints, []).tolist() == [False, False, False]
    assert footprints_overlap(footprints[:0], [RECTANGLE]).shape == (0,)


# --- keep-out checks --------------------------------------------------------------------

def square(size=1.0, x=0.0):
    return [[x, 0.0], [x + size, 0.0], [x + size, size], [x, size]]


def test_keep_out_sizes_at_and_over_their_bounds():
    check_keep_out_sizes([3] * MAX_KEEP_OUT_POLYGONS)
    check_keep_out_sizes([MAX_KEEP_OUT_VERTICES] * (MAX_KEEP_OUT_TOTAL_VERTICES //
                                                    MAX_KEEP_OUT_VERTICES))
    check_keep_out_sizes(iter([3, 4]))                         # any iterable of counts
    with pytest.raises(InputError) as error:
        check_keep_out_sizes([3] * (MAX_KEEP_OUT_POLYGONS + 1))
    assert str(error.value) == 'keep_out has 65 polygons; expected at most 64'
    with pytest.raises(InputError) as error:
        check_keep_out_sizes([3, 4, MAX_KEEP_OUT_VERTICES + 1])
    assert str(error.value) == 'keep-out polygon 2 has 257 vertices; expected at most 256'
    with pytest.raises(InputError) as error:
        check_keep_out_sizes([MAX_KEEP_OUT_VERTICES] * 4 + [1])
    assert str(error.value) == 'keep_out has 1025 vertices in all; expected at most 1024'


def test_keep_out_bounds_are_the_documented_ones():
    assert (MAX_KEEP_OUT_POLYGONS, MAX_KEEP_OUT_VERTICES, MAX_KEEP_OUT_TOTAL_VERTICES) == \
        (64, 256, 1024)


def test_validate_keep_out_returns_float_arrays_of_x_and_y():
    checked = validate_keep_out([square(), [[0, 0, 5], [1, 0, 5], [0, 1, 5]]])
    assert [c.shape for c in checked] == [(4, 2), (3, 2)]
    assert all(c.dtype == float for c in checked)
    assert checked[1].tolist() == [[0, 0], [1, 0], [0, 1]]
    # Only x and y are read: a third column may be anything.
    assert validate_keep_out([[[0, 0, np.nan], [1, 0, np.inf], [0, 1, 0]]])[0].tolist() == \
        [[0, 0], [1, 0], [0, 1]]
    assert validate_keep_out(None) == [] and validate_keep_out([]) == []
    # A polygon of exactly the most vertices is accepted.
    angles = np.linspace(0, 2 * math.pi, MAX_KEEP_OUT_VERTICES, endpoint=False)
    circle = np.column_stack([np.cos(angles), np.sin(angles)])
    assert validate_keep_out([circle])[0].shape == (MAX_KEEP_OUT_VERTICES, 2)


def test_validate_keep_out_drops_a_closing_vertex():
    closed = square() + [[0.0, 0.0]]
    assert validate_keep_out([closed])[0].tolist() == square()
    # A triangle given closed has 4 points: its 3 vertices are kept.
    assert validate_keep_out([[[0, 0], [1, 0], [0, 1], [0, 0]]])[0].tolist() == \
        [[0, 0], [1, 0], [0, 1]]
    # Three points whose last repeats the first are not a polygon: zero area, named.
    with pytest.raises(InputError, match=r'keep-out polygon 0 has zero area \(its 3 vertices'):
        validate_keep_out([[[0, 0], [1, 0], [0, 0]]])
    # A last vertex that does not repeat the first is kept.
    assert len(validate_keep_out([square() + [[0.0, 0.5]]])[0]) == 5


@pytest.mark.parametrize('polygon, message', [
    ([[0, 0], [1, 1]], r'keep-out polygon 1 has shape \(2, 2\); expected 3 or more \[x, y\] '
                       r'points'),
    ([[0], [1], [2]], r'keep-out polygon 1 has shape \(3, 1\)'),
    ([0, 1, 2], r'keep-out polygon 1 has shape \(3,\)'),
    (5, r'keep-out polygon 1 has shape \(\)'),
    ([['a', 'b'], ['c', 'd'], ['e', 'f']], 'keep-out polygon 1 is not numbers'),
    ([[0, 0], [1, 0, 2, 3], [0]], 'keep-out polygon 1 is not numbers'),
    ([[0, 0], [1, np.nan], [1, 1]], 'keep-out polygon 1 has a non-finite point'),
    ([[0, 0], [np.inf, 0], [1, 1]], 'keep-out polygon 1 has a non-finite point'),
    ([[0, 0], [1, 1], [2, 2]], r'keep-out polygon 1 has zero area \(its 3 vertices are on a '
                               r'line or repeated\)'),
    ([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, -0.5]],
     r'keep-out polygon 1 crosses itself \(edges 0 and 3\); expected a simple polygon'),
    ([[0, 0], [1, 1], [1, 0], [0, 1]], r'crosses itself \(edges 0 and 2\)'),
])
def test_validate_keep_out_names_the_bad_polygon(polygon, message):
    with pytest.raises(InputError, match=message):
        validate_keep_out([square(), polygon, square(x=5)])


def test_validate_keep_out_refuses_too_many_before_converting():
    with pytest.raises(InputError, match='keep_out has 65 polygons'):
        validate_keep_out([square()] * 65)
    with pytest.raises(InputError, match='keep-out polygon 0 has 257 vertices'):
        validate_keep_out([[[0, 0]] * 257])
    # Things without a length count as no vertices, then fail their shape check.
    with pytest.raises(InputError, match=r'keep-out polygon 0 has shape \(\)'):
        validate_keep_out([7.5])


def test_validate_keep_out_area_threshold():
    # A sliver of 2e-12 m^2 is a polygon; one of 5e-13 m^2 is not.
    assert len(validate_keep_out([[[0, 0], [1, 0], [0, 4e-12]]])) == 1
    with pytest.raises(InputError, match='zero area'):
        validate_keep_out([[[0, 0], [1, 0], [0, 1e-12]]])


@pytest.mark.parametrize('seed', range(12))
def test_self_crossing_agrees_with_exact_segment_tests(seed):
    rng = np.random.default_rng(seed)
    count = int(rng.integers(4, 11))
    # Random vertices: most such polygons cross themselves; star polygons do not.
    polygon = rng.uniform(0, 1, (count, 2)) if seed % 3 else star_polygon(rng, (0, 0), 1, count)
    expected = first_self_crossing(polygon)
    if expected is None:
        assert np.array_equal(validate_keep_out([polygon])[0], polygon)
    else:
        with pytest.raises(InputError, match=rf'crosses itself \(edges {expected[0]} and '
                                             rf'{expected[1]}\)'):
            validate_keep_out([polygon])


def test_self_crossing_where_edges_only_touch():
    # A vertex on a non-neighbouring edge (a figure of eight pinched at a point).
    pinched = [[0, 0], [2, 0], [1, 1], [2, 2.5], [-0.5, 2], [1, 1]]
    assert first_self_crossing(np.array(pinched, dtype=float)) == (1, 4)
    with pytest.raises(InputError, match=r'crosses itself \(edges 1 and 4\)'):
        validate_keep_out([pinched])
    # Neighbouring edges meet at their shared vertex, the last and first ones too.
    assert len(validate_keep_out([[[0, 0], [1, 0], [1, 1], [0, 1]]])) == 1
