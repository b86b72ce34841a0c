"""
The map query's compiled loops (numba), pair by pair.

- The map's key of each (base pose, disc) pair, and each pair's candidate configurations
  ranked: :func:`map_rows`, :func:`ranked_candidates` (:mod:`~bpo_ros.core.arm_reach`
  says what a query answers).
- The first candidate of each pair that is collision-free, best manipulability first:
  :func:`first_free_candidates`, which leaves the checks against the robot's base (coal,
  in Python) to its caller and checks the arm against the fixture itself.
- The arm's skeleton against the fixture's distance field
  (:class:`~bpo_ros.core.environment.Occupancy`): :func:`segment_blocked`.

Why compiled: numpy passes over (pair, slot), (pair, point) and (segment, sample) arrays
cost most of a query in temporaries and can stop nowhere, where a loop stops at a pair's
first free candidate and a segment's first blocked sample. All kernels are in this one
module: numba's cache knows a function's own file, not those of the functions it calls.
Helpers take scalars: an array argument or an array made per pair costs more than the
work. Kernels release the interpreter lock (queries may run on several threads).
"""

import math

import numba
import numpy as np

_JIT = {'nogil': True, 'cache': True, 'error_model': 'numpy'}


@numba.njit(**_JIT)
def _inside(start: float, step: float, high: float, t0: float, t1: float) -> tuple:
    """Narrow the parameters (t0, t1) of ``start + t * step`` to [0, high] on one axis."""
    if step == 0.0:
        return (t0, t1) if 0.0 < start < high else (1.0, 0.0)
    to_low, to_high = -start / step, (high - start) / step
    return max(t0, min(to_low, to_high)), min(t1, max(to_low, to_high))


@numba.njit(**_JIT)
def segment_blocked(x: float, y: float, z: float, end_x: float, end_y: float, end_z: float,
                    shape: tuple, certified: float, blocked: np.ndarray,
                    clearance: np.ndarray, runs: np.ndarray) -> bool:
    """
    Whether a sample of the segment (x, y, z) -> (end_x, end_y, end_z) is blocked.

    The coordinates are the grid's [voxels]. The segment's samples are ``ceil(length) + 1``
    (at least 2), evenly spaced: at most a voxel apart. Those outside the grid's box are
    not looked at (the border is clear). The others are halved into runs: a run is clear,
    unlooked at, when its middle sample's voxel is farther from every occupied voxel than
    ``certified`` plus the run's half length (the field is 1-Lipschitz, and so is the
    clamping to the grid), else its middle sample is looked up and its halves in turn.

    :param shape: the grid's (3,) cells, a tuple of ints.
    :param runs: scratch space, int64 (64, 2) (64 halvings: any segment's samples).
    """
    high_x, high_y, high_z = shape[0] - 1.0, shape[1] - 1.0, shape[2] - 1.0
    dx, dy, dz = end_x - x, end_y - y, end_z - z
    t0, t1 = _inside(x, dx, high_x, 0.0, 1.0)
    t0, t1 = _inside(y, dy, high_y, t0, t1)
    t0, t1 = _inside(z, dz, high_z, t0, t1)
    if t0 > t1:
        return False
    length = math.sqrt(dx * dx + dy * dy + dz * dz)
    last = max(1, int(math.ceil(length)))
    spacing = length / last
    # The samples of the inside part, and one more at each end against rounding.
    runs[0, 0] = min(max(int(math.floor(t0 * last)) - 1, 0), last)
    runs[0, 1] = min(max(int(math.ceil(t1 * last)) + 1, 0), last)
    pending = 1
    while pending:
        pending -= 1
        low, high = runs[pending, 0], runs[pending, 1]
        middle = (low + high) // 2
        fraction = middle / last
        # Clamped to the grid, truncation is the floor.
        i = int(min(max(x + fraction * dx, 0.0), high_x))
        j = int(min(max(y + fraction * dy, 0.0), high_y))
        k = int(min(max(z + fraction * dz, 0.0), high_z))
        voxel = (i * shape[1] + j) * shape[2] + k
        if clearance[voxel] > certified + spacing * max(middle - low, high - middle):
            continue
        if blocked[voxel]:
            return True
        if low < middle:
            runs[pending, 0], runs[pending, 1] = low, middle - 1
            pending += 1
        if middle < high:
            runs[pending, 0], runs[pending, 1] = middle + 1, high
            pending += 1
    return False


@numba.njit(**_JIT)
def skeletons_collide(skeletons, checked, voxel_m, origin_m, shape, certified, blocked,
                      clearance, collides):
    """Set ``collides[p]`` where a checked segment of skeleton p (world [m]) is blocked."""
    runs = np.empty((64, 2), dtype=np.int64)
    grid = (shape[0], shape[1], shape[2])
    points = np.empty((skeletons.shape[1], 3))
    for p in range(skeletons.shape[0]):
        for point in range(skeletons.shape[1]):
            for i in range(3):
                points[point, i] = (skeletons[p, point, i] - origin_m[i]) / voxel_m
        collides[p] = _points_blocked(points, checked, grid, certified, blocked, clearance,
                                      runs)


@numba.njit(inline='always', **_JIT)
def _points_blocked(points, checked, grid, certified, blocked, clearance, runs):
    """Whether a checked segment k (``points[k]`` -> ``points[k + 1]``, [voxels]) is blocked."""
    high_x, high_y, high_z = grid[0] - 1.0, grid[1] - 1.0, grid[2] - 1.0
    for k in checked:
        # Both ends past one face of the grid: nothing of the segment is inside (most of an
        # arm's segments are, over the fixture's box); compares here cost less than the call.
        x, y, z, end_x, end_y, end_z = points[k, 0], points[k, 1], points[k, 2], \
            points[k + 1, 0], points[k + 1, 1], points[k + 1, 2]
        if (x < 0.0 and end_x < 0.0) or (x > high_x and end_x > high_x) or \
                (y < 0.0 and end_y < 0.0) or (y > high_y and end_y > high_y) or \
                (z < 0.0 and end_z < 0.0) or (z > high_z and end_z > high_z):
            continue
        if segment_blocked(x, y, z, end_x, end_y, end_z, grid, certified, blocked, clearance,
                           runs):
            return True
    return False


@numba.njit(inline='always', **_JIT)
def _turned_mount(cosine, sine, mount, base, axis, origin, rotation, offset):
    """
    Set ``rotation`` (3, 3) and ``offset`` (3,): mount ``base`` of ``mount`` (N, 3, 4) turned.

    The turn, of cosine ``cosine`` and sine ``sine``, is about joint 1's unit axis ``axis``
    (through ``origin``, in the mount frame), by Rodrigues: R = cos I + sin K + (1 - cos)
    axis axis^T.
    """
    versine = 1.0 - cosine
    x, y, z = axis[0], axis[1], axis[2]
    r00, r01, r02 = (cosine + versine * x * x, versine * x * y - sine * z,
                     versine * x * z + sine * y)
    r10, r11, r12 = (versine * y * x + sine * z, cosine + versine * y * y,
                     versine * y * z - sine * x)
    r20, r21, r22 = (versine * z * x - sine * y, versine * z * y + sine * x,
                     cosine + versine * z * z)
    for i in range(3):
        m0, m1, m2 = mount[base, i, 0], mount[base, i, 1], mount[base, i, 2]
        rotation[i, 0] = m0 * r00 + m1 * r10 + m2 * r20
        rotation[i, 1] = m0 * r01 + m1 * r11 + m2 * r21
        rotation[i, 2] = m0 * r02 + m1 * r12 + m2 * r22
        offset[i] = mount[base, i, 3] + (m0 - rotation[i, 0]) * origin[0] + \
            (m1 - rotation[i, 1]) * origin[1] + (m2 - rotation[i, 2]) * origin[2]


@numba.njit(inline='always', **_JIT)
def _place(reference, u, rotation, offset, points, first, final, shift, scale):
    """Set ``points[first:final + 1]``: reference skeleton u placed, ``(p - shift) / scale``."""
    for k in range(first, final + 1):
        for i in range(3):
            points[k, i] = (offset[i] - shift[i] + rotation[i, 0] * reference[u, k, 0] +
                            rotation[i, 1] * reference[u, k, 1] +
                            rotation[i, 2] * reference[u, k, 2]) / scale


@numba.njit(**_JIT)
def place_skeletons(reference, inverse, turn, base_index, mount, axis, origin, skeletons):
    """
    Set ``skeletons[p]`` (n + 1, 3) [m]: pair p's reference skeleton placed in the world.

    Pair p's is ``reference[inverse[p]]`` (in the mount frame, at joint 1's held value),
    turned by ``turn[p]`` about joint 1's axis, on mount ``base_index[p]`` of ``mount``.
    """
    rotation, offset, zero = np.empty((3, 3)), np.empty(3), np.zeros(3)
    for p in range(len(inverse)):
        _turned_mount(math.cos(turn[p]), math.sin(turn[p]), mount, base_index[p], axis, origin,
                      rotation, offset)
        _place(reference, inverse[p], rotation, offset, skeletons[p], 0,
               reference.shape[1] - 1, zero, 1.0)


@numba.njit(inline='always', **_JIT)
def _placed_blocked(reference, u, cosine, sine, mounts, base, axis, origin, checked, voxel_m,
                    origin_m, grid, certified, blocked, clearance, rotation, offset, points,
                    runs):
    """
    Whether reference skeleton ``u``, turned (cosine, sine) on mount ``base``, is blocked.

    ``checked``: the segments checked, ascending, at least one. ``rotation``, ``offset``,
    ``points`` (n + 1, 3) and ``runs`` are scratch space.
    """
    _turned_mount(cosine, sine, mounts, base, axis, origin, rotation, offset)
    # ``checked`` ascends (np.flatnonzero): its ends, not min() and max(), which cost a
    # quarter of a pair's check here.
    _place(reference, u, rotation, offset, points, checked[0], checked[-1] + 1, origin_m,
           voxel_m)
    return _points_blocked(points, checked, grid, certified, blocked, clearance, runs)


@numba.njit(**_JIT)
def placed_skeletons_collide(reference, inverse, turn, base_index, mount, axis, origin, checked,
                             voxel_m, origin_m, shape, certified, blocked, clearance, collides):
    """Set ``collides[p]`` where pair p's placed skeleton (:func:`place_skeletons`) is blocked."""
    rotation, offset = np.empty((3, 3)), np.empty(3)
    points = np.empty((reference.shape[1], 3))
    runs = np.empty((64, 2), dtype=np.int64)
    grid = (shape[0], shape[1], shape[2])
    for p in range(len(inverse)):
        collides[p] = _placed_blocked(reference, inverse[p], math.cos(turn[p]),
                                      math.sin(turn[p]), mount, base_index[p], axis, origin,
                                      checked, voxel_m, origin_m, grid, certified, blocked,
                                      clearance, rotation, offset, points, runs)


# --- the map's key and candidates -------------------------------------------------------

#: Cells [cells] within which a point below a cell's lower face counts as on it.
_ON_FACE = 1e-9


@numba.njit(**_JIT)
def direction_bin(x: float, y: float, z: float, per_face: int) -> int:
    """Index of the cube-map bin of the unit direction (x, y, z)."""
    ax, ay, az = abs(x), abs(y), abs(z)
    # Face axis k, then the two other coordinates in cyclic order (k+1, k+2).
    if ax >= ay and ax >= az:
        axis, major, u, v = 0, x, y, z
    elif ay >= az:
        axis, major, u, v = 1, y, z, x
    else:
        axis, major, u, v = 2, z, x, y
    face = 2 * axis + (1 if major < 0 else 0)
    scale = 0.5 * per_face / abs(major)
    iu = int(min(max(math.floor((u + abs(major)) * scale), 0.0), per_face - 1.0))
    iv = int(min(max(math.floor((v + abs(major)) * scale), 0.0), per_face - 1.0))
    return (face * per_face + iu) * per_face + iv


@numba.njit(**_JIT)
def direction_bins(directions, per_face, bins):
    """Set ``bins[i]``: :func:`direction_bin` of ``directions[i]`` (P, 3)."""
    for i in range(directions.shape[0]):
        bins[i] = direction_bin(directions[i, 0], directions[i, 1], directions[i, 2], per_face)


@numba.njit(inline='always', **_JIT)
def _disc_in_mount(mounts, base, centres, normals, disc):
    """Disc ``disc``'s centre and inward normal in mount ``base``'s frame (six scalars)."""
    ox = centres[disc, 0] - mounts[base, 0, 3]
    oy = centres[disc, 1] - mounts[base, 1, 3]
    oz = centres[disc, 2] - mounts[base, 2, 3]
    nx, ny, nz = normals[disc, 0], normals[disc, 1], normals[disc, 2]
    px = ox * mounts[base, 0, 0] + oy * mounts[base, 1, 0] + oz * mounts[base, 2, 0]
    py = ox * mounts[base, 0, 1] + oy * mounts[base, 1, 1] + oz * mounts[base, 2, 1]
    pz = ox * mounts[base, 0, 2] + oy * mounts[base, 1, 2] + oz * mounts[base, 2, 2]
    ix = -(nx * mounts[base, 0, 0] + ny * mounts[base, 1, 0] + nz * mounts[base, 2, 0])
    iy = -(nx * mounts[base, 0, 1] + ny * mounts[base, 1, 1] + nz * mounts[base, 2, 1])
    iz = -(nx * mounts[base, 0, 2] + ny * mounts[base, 1, 2] + nz * mounts[base, 2, 2])
    return px, py, pz, ix, iy, iz


@numba.njit(inline='always', **_JIT)
def _pair_key(px, py, pz, ix, iy, iz, layout):
    """
    Return a disc's map key (-1: outside the cells), approach and azimuth's cosine and sine.

    The disc is in the mount frame. The approach is the inward normal turned by minus the
    disc's azimuth (the frame the map's approaches are stored in); on joint 1's axis (radius
    below 1e-9 m) the azimuth is taken as 0. ``layout``: resolution [m], lowest height
    cell, radial cells, height cells, bins per cell, bins per cube face.
    """
    resolution, lowest, radial_cells, height_cells, bins, per_face = layout
    radius = math.hypot(px, py)
    # A point on a cell's lower face, up to rounding, is in that cell (0.3 / 0.05 is
    # 5.999999999999999 in doubles).
    radial = math.floor(radius / resolution + _ON_FACE)
    height = math.floor(pz / resolution + _ON_FACE) - lowest
    if radial >= radial_cells or height < 0 or height >= height_cells:
        return -1, 0.0, 0.0, 0.0, 1.0, 0.0
    if radius < 1e-9:
        cos_a, sin_a = 1.0, 0.0
    else:
        cos_a, sin_a = px / radius, py / radius
    dx, dy = cos_a * ix + sin_a * iy, -sin_a * ix + cos_a * iy
    cell = int(height) * radial_cells + int(radial)
    return cell * bins + direction_bin(dx, dy, iz, per_face), dx, dy, iz, cos_a, sin_a


@numba.njit(**_JIT)
def map_rows(mounts, centres, normals, asked, all_asked, layout, row_of_key, rows):
    """
    Set ``rows[n, m]``: the map row of base n x disc m, -1 for none or not asked.

    :param mounts: world_T_mount per base pose, (N, 3, 4).
    :param asked: (N, M) bool, read unless ``all_asked``.
    """
    for base in range(mounts.shape[0]):
        for disc in range(centres.shape[0]):
            rows[base, disc] = -1
            if not all_asked and not asked[base, disc]:
                continue
            px, py, pz, ix, iy, iz = _disc_in_mount(mounts, base, centres, normals, disc)
            key = _pair_key(px, py, pz, ix, iy, iz, layout)[0]
            if 0 <= key < len(row_of_key):
                rows[base, disc] = row_of_key[key]


@numba.njit(inline='always', **_JIT)
def _candidate_turned(c, dx, dy, dz, turn, approach, azimuth, first_joint, cos_cone):
    """
    Return (kept, joint 1 [rad], approach cosine) of stored configuration ``c`` for a pair.

    ``(dx, dy, dz)``: the pair's approach in the map's frame, ``turn``: the disc's azimuth.
    Kept: within the cone and, turned to the azimuth (the map's symmetry), joint 1's limits.
    """
    along = approach[c, 0] * dx + approach[c, 1] * dy + approach[c, 2] * dz
    joint = _joint_one(c, turn, azimuth, first_joint)
    return not (along < cos_cone or joint > first_joint[2] + 1e-9), joint, along


@numba.njit(inline='always', **_JIT)
def _joint_one(c, turn, azimuth, first_joint):
    """Joint 1 [rad] turning stored configuration ``c`` to azimuth ``turn``, from its low limit."""
    held, low, _ = first_joint
    return low + (held + turn - azimuth[c] - low) % (2.0 * math.pi)


@numba.njit(inline='always', **_JIT)
def _turn_from_held(c, cos_turn, sin_turn, azimuth_cos_sin):
    """
    Cosine and sine of joint 1's turn from its held value for configuration ``c``.

    The turn is the disc's azimuth (cosine, sine) less the configuration's
    (``azimuth_cos_sin[c]``), up to whole turns: two products each, where ``math.cos`` and
    ``math.sin`` of :func:`_joint_one` were a third of the robust check's time.
    """
    cos_c, sin_c = azimuth_cos_sin[c, 0], azimuth_cos_sin[c, 1]
    return cos_turn * cos_c + sin_turn * sin_c, sin_turn * cos_c - cos_turn * sin_c


@numba.njit(**_JIT)
def ranked_candidates(pairs, discs, rows, mounts, centres, normals, layout, candidates,
                      approach, azimuth, azimuth_cos_sin, manipulability, first_joint, cos_cone,
                      config, q1, turned, cosine, count):
    """
    Rank each pair's candidate configurations: those within the cone and joint 1's limits.

    Pair p is ``pairs[p]`` = base x ``discs`` + disc, with map row ``rows.flat[pairs[p]]``.
    Its candidates' stored configuration, joint 1 [rad], the cosine and sine of joint 1's
    turn from its held value (:func:`_turn_from_held`) and the approach cosine are set in
    ``config[p, :count[p]]``, ``q1``, ``turned[p, :count[p]]`` (P, width, 2) and
    ``cosine``, best manipulability first (ties: the map's order). Joint 1 turns the stored
    configuration to the disc's azimuth (the map's symmetry): ``first_joint`` holds its
    held value and its limits.
    """
    width = candidates.shape[1]
    for p in range(len(pairs)):
        base, disc = pairs[p] // discs, pairs[p] % discs
        px, py, pz, ix, iy, iz = _disc_in_mount(mounts, base, centres, normals, disc)
        _, dx, dy, dz, cos_turn, sin_turn = _pair_key(px, py, pz, ix, iy, iz, layout)
        turn = math.atan2(py, px)
        row = rows[base, disc]
        kept = 0
        for slot in range(width):
            c = candidates[row, slot]
            if c < 0:
                continue
            kept_here, joint, along = _candidate_turned(c, dx, dy, dz, turn, approach, azimuth,
                                                        first_joint, cos_cone)
            if not kept_here:
                continue
            # Insertion after every candidate at least as manipulable: a stable ranking.
            at = kept
            while at > 0 and manipulability[config[p, at - 1]] < manipulability[c]:
                config[p, at], q1[p, at], cosine[p, at] = \
                    config[p, at - 1], q1[p, at - 1], cosine[p, at - 1]
                turned[p, at, 0], turned[p, at, 1] = turned[p, at - 1, 0], turned[p, at - 1, 1]
                at -= 1
            config[p, at], q1[p, at], cosine[p, at] = c, joint, along
            turned[p, at, 0], turned[p, at, 1] = _turn_from_held(c, cos_turn, sin_turn,
                                                                 azimuth_cos_sin)
            kept += 1
        count[p] = kept


#: :func:`reached_pairs`' answer of a pair: no candidate is free; one is; only candidates
#: it could not check are left (the robot's base, or a skeleton not cached).
PAIR_UNREACHED, PAIR_REACHED, PAIR_UNDECIDED = 0, 1, 2


@numba.njit(**_JIT)
def reached_pairs(mounts, centres, normals, asked, layout, row_of_key, candidates, approach,
                  azimuth, azimuth_cos_sin, first_joint, cos_cone, lowest_m, base_top,
                  check_environment,
                  skeleton_slot, reference, axis, origin, checked, voxel_m, origin_m, shape,
                  certified, blocked, clearance, answer):
    """
    Set ``answer[n, m]`` of each asked pair: whether some candidate is free, in the map's order.

    A pair is reached iff one of its candidates passes the cone, joint 1's limits, the
    robot's base and the fixture (:func:`map_rows`, :func:`ranked_candidates` and
    :func:`first_free_candidates` in one pass): the order the candidates are tried in
    changes which one is found, not whether one is, so no ranking is needed where only the
    answer is (the robust check's perturbed poses). It stops at the first free candidate.
    A candidate reaching below ``base_top[n]`` (coal's check, in Python) or whose skeleton
    is not in ``reference`` (``skeleton_slot[c]`` below 0 or past it) is left: a pair with
    no free candidate but such ones is :data:`PAIR_UNDECIDED`, for the full query.
    """
    # Limits a whole turn apart keep every turn (joint 1 is then not needed).
    whole_turn = first_joint[2] - first_joint[1] >= 2.0 * math.pi
    rotation, offset = np.empty((3, 3)), np.empty(3)
    points = np.empty((reference.shape[1], 3))
    runs = np.empty((64, 2), dtype=np.int64)
    grid = (shape[0], shape[1], shape[2])
    cached = reference.shape[0]
    for base in range(mounts.shape[0]):
        top = base_top[base]
        for disc in range(centres.shape[0]):
            answer[base, disc] = PAIR_UNREACHED
            if not asked[base, disc]:
                continue
            px, py, pz, ix, iy, iz = _disc_in_mount(mounts, base, centres, normals, disc)
            key, dx, dy, dz, cos_turn, sin_turn = _pair_key(px, py, pz, ix, iy, iz, layout)
            if key < 0 or key >= len(row_of_key) or row_of_key[key] < 0:
                continue
            row = row_of_key[key]
            turn = 0.0 if whole_turn else math.atan2(py, px)
            left = False
            for slot in range(candidates.shape[1]):
                c = candidates[row, slot]
                if c < 0:
                    continue
                # _candidate_turned's test, its joint 1 only where the limits need it.
                if approach[c, 0] * dx + approach[c, 1] * dy + approach[c, 2] * dz < \
                        cos_cone or not whole_turn and \
                        _joint_one(c, turn, azimuth, first_joint) > first_joint[2] + 1e-9:
                    continue
                if lowest_m[c] <= top:
                    left = True
                    continue
                if check_environment:
                    u = skeleton_slot[c]
                    if u < 0 or u >= cached:
                        left = True
                        continue
                    cosine, sine = _turn_from_held(c, cos_turn, sin_turn, azimuth_cos_sin)
                    if _placed_blocked(reference, u, cosine, sine, mounts, base, axis, origin,
                                       checked, voxel_m, origin_m, grid, certified, blocked,
                                       clearance, rotation, offset, points, runs):
                        continue
                answer[base, disc] = PAIR_REACHED
                break
            if left and answer[base, disc] != PAIR_REACHED:
                answer[base, disc] = PAIR_UNDECIDED


#: :func:`first_free_candidates`' record of a candidate's check against the robot's base.
BASE_UNCHECKED, BASE_FREE, BASE_COLLIDES = 0, 1, 2


@numba.njit(**_JIT)
def first_free_candidates(todo, start, config, turned, count, base_of, base_state, base_top,
                          lowest_m, check_environment, reference, inverse, mounts, axis,
                          origin, checked, voxel_m, origin_m, shape, certified, blocked,
                          clearance, accepted, pending):
    """
    Find the first collision-free ranked candidate of the pairs ``todo``, from ``start``.

    A candidate reaching below its base's ``base_top`` [m] must be checked against the
    robot's base: where ``base_state`` does not know yet, the pair stops there and
    ``pending[p]`` names the rank (the caller checks it with coal, then calls again from
    it). Otherwise its skeleton (``reference[inverse[p, rank]]``, turned by joint 1's turn
    from its held value, ``turned[p, rank]`` (cosine, sine: :func:`ranked_candidates`), on
    mount ``base_of[p]``) is checked against the fixture's field if
    ``check_environment``. ``accepted[p]``: the rank of the first free candidate, or -1.
    """
    rotation, offset = np.empty((3, 3)), np.empty(3)
    points = np.empty((reference.shape[1], 3))
    runs = np.empty((64, 2), dtype=np.int64)
    grid = (shape[0], shape[1], shape[2])
    for t in range(len(todo)):
        p = todo[t]
        pending[p] = -1
        rank = start[p]
        while rank < count[p]:
            c = config[p, rank]
            state = base_state[p, rank]
            if state == BASE_UNCHECKED and lowest_m[c] <= base_top[base_of[p]]:
                pending[p] = rank
                break
            if state == BASE_COLLIDES:
                rank += 1
                continue
            if check_environment and _placed_blocked(
                    reference, inverse[p, rank], turned[p, rank, 0], turned[p, rank, 1], mounts,
                    base_of[p], axis, origin, checked, voxel_m, origin_m, grid, certified,
                    blocked, clearance, rotation, offset, points, runs):
                rank += 1
                continue
            accepted[p] = rank
            break
