"""
The environment check (arm against the fixture's voxels) in the map query, timed.

On the L-shaped counter: every candidate placement within reach (footprint free) x every
disc, at the search lift, queried without the check and with it. Then the check alone, in
four versions side by side in one run, on the configurations the query without the check
chose:

- old: forward kinematics per pair, every segment sample looked up in a grid dilated by
  the widest link radius (the check before the distance field; kept here as reference);
- every sample: one skeleton per stored configuration turned about joint 1 (rotations as
  broadcast sums), every sample looked up in the distance field's blocked voxels (kept
  here as reference);
- numpy passes: the same skeletons, and only the samples of segment parts inside the
  grid's box that the distance field cannot prove clear, segment by segment over all
  pairs in numpy (the check before it was compiled; kept here as reference);
- now: :meth:`~bpo_ros.core.arm_reach.ArmReach.environment_collides`, compiled: each
  pair's skeleton placed and its segments looked at until the first blocked sample,
  halving runs of samples the distance field proves clear.

Beside the queries: :meth:`~bpo_ros.core.arm_reach.ArmReach.reaches` with the check (the
robust check's form: the reachable answer alone, in one compiled pass) against the query.

Medians of ``--repeats`` runs of CPU time (the queries, and the check: skeletons + voxel
test), the speed-up of now over each reference (median of per-run ratios), and how many
pairs each answers differently from now.

    python bench/environment_check.py
    python bench/environment_check.py --scene washbasin --repeats 3
"""

import argparse
import math
import statistics
import time

from bpo_ros.core.environment import Occupancy
from bpo_ros.core.kinematics import arm_chain, forward_kinematics
from bpo_ros.core.placements import candidate_placements, collision_free, default_region
from bpo_ros.core.placements import FloorFootprint, PlacementOptions
from bpo_ros.core.reachability import ArmReach, ReachabilityMap, world_T_base
from bpo_ros.core.reachability_format import default_map_path
from bpo_ros.core.robot import load_robot
from bpo_ros.core.scenes import SCENES
from bpo_ros.core.surface import fit_slds, fixture_points, SurfaceOptions
import numpy as np


class DilatedOccupancy(Occupancy):
    """The check as it was: every segment sampled, looked up in a dilated voxel grid."""

    def __init__(self, points: np.ndarray, resolution_m: float = 0.02):
        """Voxelise ``points`` as Occupancy does, and keep them (Occupancy keeps none)."""
        super().__init__(points, resolution_m)
        self.points = np.asarray(points, dtype=float)

    def collides(self, skeletons: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """(P,) bool: which skeletons (P, n + 1, 3) have a checked segment in the grid."""
        collides = np.zeros(len(skeletons), dtype=bool)
        checked = np.flatnonzero(radii > 0)
        if not len(checked) or not len(self.points) or not len(skeletons):
            return collides
        res = self.resolution_m
        radius = float(radii.max())
        steps = int(math.ceil(radius / res))
        offsets = np.array([(i, j, k) for i in range(-steps, steps + 1)
                            for j in range(-steps, steps + 1)
                            for k in range(-steps, steps + 1)
                            if (np.linalg.norm((i, j, k)) - math.sqrt(3)) * res <= radius])
        cells = np.unique(np.floor(self.points / res).astype(np.int64), axis=0)
        dilated = (cells[:, None, :] + offsets[None]).reshape(-1, 3)
        origin = dilated.min(axis=0)
        grid = np.zeros(dilated.max(axis=0) - origin + 1, dtype=bool)
        index = dilated - origin
        grid[index[:, 0], index[:, 1], index[:, 2]] = True
        flat_grid = grid.ravel()
        for k in checked:
            start, end = skeletons[:, k], skeletons[:, k + 1]
            length = float(np.max(np.linalg.norm(end - start, axis=-1)))
            count = max(2, int(math.ceil(length / res)) + 1)
            fractions = np.linspace(0.0, 1.0, count)
            samples = start[:, None] + fractions[None, :, None] * (end - start)[:, None]
            index = np.floor(samples.reshape(-1, 3) / res).astype(np.int64) - origin
            inside = np.all((index >= 0) & (index < grid.shape), axis=-1)
            hit = np.zeros(len(index), dtype=bool)
            hit[inside] = flat_grid[np.ravel_multi_index(index[inside].T, grid.shape)]
            collides |= hit.reshape(len(skeletons), -1).any(axis=1)
        return collides


class EverySample(Occupancy):
    """The distance-field check as it was: every sample of every segment looked up."""

    def collides(self, skeletons: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """(P,) bool: which skeletons (P, n + 1, 3) have a checked segment in the grid."""
        collides = np.zeros(len(skeletons), dtype=bool)
        checked = np.flatnonzero(radii > 0)
        if not len(checked) or not len(self._cells) or not len(skeletons):
            return collides
        origin, shape, _, blocked, _ = self._field(float(radii.max()))
        strides = (int(shape[1] * shape[2]), int(shape[2]), 1)
        voxels = (skeletons / np.float32(self.resolution_m) - origin.astype(np.float32)).astype(
            np.float32)
        for k in checked:
            rows = np.flatnonzero(~collides)
            if not len(rows):
                break
            start, end = voxels[rows, k], voxels[rows, k + 1]
            count = max(2, int(math.ceil(float(np.max(np.linalg.norm(end - start, axis=-1))))) + 1)
            fractions = np.linspace(0.0, 1.0, count, dtype=np.float32)[None]
            block = max(1, (1 << 20) // count)
            for first in range(0, len(rows), block):
                part = slice(first, first + block)
                index = 0
                for axis in range(3):
                    value = fractions * (end[part, axis] - start[part, axis])[:, None]
                    value += start[part, axis, None]
                    np.clip(value, 0.0, float(shape[axis] - 1), out=value)
                    index = index + value.astype(np.int32) * np.int32(strides[axis])
                collides[rows[part]] |= blocked.take(index).any(axis=1)
        return collides


#: Segments the numpy passes checked at once.
_NUMPY_SEGMENTS_PER_BLOCK = 1 << 16


class NumpyPasses(Occupancy):
    """
    The distance-field check in numpy passes, as it was before the compiled one (d35405c).

    Segment by segment over all skeletons: the parts the middle voxel cannot prove clear
    sampled as many times as the longest segment needs, every sample looked up.
    """

    def collides(self, skeletons: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """(P,) bool: which skeletons (P, n + 1, 3) have a checked segment in the grid."""
        points = np.moveaxis(np.asarray(skeletons, dtype=np.float32), 0, -1)
        collides = np.zeros(points.shape[-1], dtype=bool)
        checked = np.flatnonzero(radii > 0)
        if not len(checked) or not len(self._cells) or not len(collides):
            return collides
        field = self._field(float(radii.max()))
        origin = field[0].astype(np.float32)
        scale = np.float32(self.resolution_m)
        # Voxel coordinates relative to the grid, in float32 (a 20 m fixture at 5 mm is
        # 4000 voxels across, where float32 still resolves 1e-3 of a voxel); one
        # contiguous (3, P) array per skeleton point.
        voxels = {}
        for point in sorted(set(checked) | set(checked + 1)):
            voxels[point] = np.stack([(points[point, axis] / scale - origin[axis]).astype(
                np.float32) for axis in range(3)])
        for k in checked:
            rows = np.flatnonzero(~collides)
            if not len(rows):
                break
            everyone = len(rows) == len(collides)
            start = voxels[k] if everyone else voxels[k][:, rows]
            end = voxels[k + 1] if everyone else voxels[k + 1][:, rows]
            step = end - start
            # Samples one voxel apart at most along the longest segment, as many for all.
            longest = float(np.sqrt(np.max(step[0] ** 2 + step[1] ** 2 + step[2] ** 2)))
            count = max(2, int(math.ceil(longest)) + 1)
            fractions = np.linspace(0.0, 1.0, count, dtype=np.float32)
            for first in range(0, len(rows), _NUMPY_SEGMENTS_PER_BLOCK):
                part = slice(first, first + _NUMPY_SEGMENTS_PER_BLOCK)
                collides[rows[part]] = _numpy_segments_hit(start[:, part], step[:, part],
                                                           fractions, field)
        return collides


def _numpy_voxel_index(start: np.ndarray, step: np.ndarray, fraction: np.ndarray,
                       shape: np.ndarray) -> np.ndarray:
    """Flat voxel index of the points ``start + fraction * step`` (float32, (3, ...)), clamped."""
    index = 0
    strides = (int(shape[1] * shape[2]), int(shape[2]), 1)
    # One axis at a time: clamped to the grid, truncation is the floor.
    for axis in range(3):
        value = fraction * step[axis]
        value += start[axis]
        np.clip(value, 0.0, float(shape[axis] - 1), out=value)
        index = index + value.astype(np.int32) * np.int32(strides[axis])
    return index


def _numpy_inside(start: np.ndarray, step: np.ndarray, shape: np.ndarray) -> tuple:
    """
    Return the parameters (t0, t1) of ``start + t * step`` inside the grid's box, in [0, 1].

    t0 > t1: none. float32 and one axis at a time (the caller looks up a sample more at
    each end); a point on the box's faces may count as outside, being in a border voxel.
    """
    t0 = np.zeros(start.shape[1], dtype=np.float32)
    t1 = np.ones(start.shape[1], dtype=np.float32)
    with np.errstate(divide='ignore', invalid='ignore'):
        for axis in range(3):
            inverse = np.float32(1.0) / step[axis]
            to_low = -start[axis] * inverse
            to_high = (np.float32(shape[axis] - 1) - start[axis]) * inverse
            # fmin/fmax skip the NaN of a segment parallel to a face and on it.
            np.fmax(t0, np.fmin(to_low, to_high), out=t0)
            np.fmin(t1, np.fmax(to_low, to_high), out=t1)
    return t0, t1


def _numpy_segments_hit(start: np.ndarray, step: np.ndarray, fractions: np.ndarray,
                        field: tuple) -> np.ndarray:
    """
    Return which segments (R,) have a sample in a blocked voxel.

    Sample i of a segment is ``start + fractions[i] * step`` (each (3, R), in voxels of the
    grid), as the check has always taken them; only those that could be blocked are
    looked up (see :class:`Occupancy`).
    """
    _, shape, bound, blocked, clearance = field
    last = len(fractions) - 1
    t0, t1 = _numpy_inside(start, step, shape)
    length = np.sqrt(step[0] ** 2 + step[1] ** 2 + step[2] ** 2)
    # The middle of the inside part is at most half its length from each of its samples,
    # and each point at most half a voxel diagonal from its voxel's centre.
    inside = t0 <= t1
    with np.errstate(invalid='ignore'):     # inf - inf where no part is inside
        middle = np.where(inside, np.float32(0.5) * (t0 + t1), np.float32(0.0))
        half = np.where(inside, np.float32(0.5) * (t1 - t0) * length, np.float32(0.0))
    index = _numpy_voxel_index(start, step, middle, shape)
    near = inside & (clearance.take(index) <= np.float32(bound + math.sqrt(3.0) + 1e-3) + half)
    rows = np.flatnonzero(near)
    hit = np.zeros(start.shape[1], dtype=bool)
    if not len(rows):
        return hit
    # The samples of the inside part, and one more at each end (outside the box: clear)
    # against rounding; parts of similar length together, as wide as the widest.
    first = np.clip(np.floor(t0[rows] * last).astype(np.int64) - 1, 0, last)
    final = np.clip(np.ceil(t1[rows] * last).astype(np.int64) + 1, 0, last)
    width = np.ceil(np.log2(final - first + 1)).astype(np.int64)
    for group in np.unique(width):
        chosen = np.flatnonzero(width == group)
        sample = np.minimum(first[chosen, None] + np.arange(min(2 ** int(group), last + 1)),
                            final[chosen, None])
        row = rows[chosen]
        index = _numpy_voxel_index(start[:, row, None], step[:, row, None], fractions[sample],
                                   shape)
        hit[row[blocked.take(index).any(axis=1)]] = True
    return hit


def _turned_skeletons(reachability_map, robot, config, q1, world_T_mount):
    """Skeletons as the previous query computed them: rotations as broadcast sums."""
    chain = arm_chain(robot)
    unique, inverse = np.unique(config, return_inverse=True)
    held = float(reachability_map.metadata['held_joints'][robot.arm_joints[0]])
    reference = forward_kinematics(chain, reachability_map.joint_configurations(
        unique, np.full(len(unique), held))).skeleton
    axis = chain.placements[0][:3, :3] @ chain.axes[0]
    axis = axis / np.linalg.norm(axis)
    origin = chain.placements[0][:3, 3]
    cross = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]],
                      [-axis[1], axis[0], 0.0]])
    turn = np.asarray(q1, dtype=float) - held
    turned = np.eye(3) + np.sin(turn)[:, None, None] * cross + \
        (1.0 - np.cos(turn))[:, None, None] * (cross @ cross)
    world_R = world_T_mount[:, :3, :3]
    rotation = (world_R[:, :, :, None] * turned[:, None, :, :]).sum(axis=2)
    offset = world_T_mount[:, :3, 3] + world_R @ origin - rotation @ origin
    rotation, offset = rotation.astype(np.float32), offset.astype(np.float32)
    points = reference.astype(np.float32)[inverse]
    world = np.empty_like(points)
    for i in range(3):
        world[..., i] = points[..., 0] * rotation[:, None, i, 0] + \
            points[..., 1] * rotation[:, None, i, 1] + \
            points[..., 2] * rotation[:, None, i, 2] + offset[:, None, i]
    return world


def _chain_per_pair(reachability_map, robot, config, q1, world_T_mount):
    """Skeletons as the query computed them before: forward kinematics for every pair."""
    skeleton = forward_kinematics(arm_chain(robot),
                                  reachability_map.joint_configurations(config, q1)).skeleton
    return np.einsum('pij,psj->psi', world_T_mount[:, :3, :3], skeleton) + \
        world_T_mount[:, None, :3, 3]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--scene', default='l_counter', choices=sorted(SCENES))
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--lift', type=float, default=0.5, help='lift height [m]')
    arguments = parser.parse_args(argv)
    robot = load_robot()
    reachability_map = ReachabilityMap.load(default_map_path(robot), robot)
    scene = SCENES[arguments.scene]()
    surface = SurfaceOptions(exclusion_boxes=scene.exclusion_boxes)
    discs = fit_slds(scene.points, surface)
    obstacles = fixture_points(scene.points, surface)
    reach = reachability_map.reach_m + float(np.hypot(*robot.base_T_mount_at_zero_lift[:2, 3]))
    region = scene.placement_region or default_region(obstacles, reach)
    options = PlacementOptions(region=region)
    candidates = candidate_placements(region, options)
    fixture = FloorFootprint(obstacles, options.footprint_resolution_m, options.clearance_m)
    poses = candidates[collision_free(candidates, robot.footprint, fixture, [])]
    print(f'{arguments.scene}: {len(poses)} placements x {len(discs)} discs = '
          f'{len(poses) * len(discs)} pairs, lift {arguments.lift} m')
    arm_reach = ArmReach(robot, reachability_map)
    # The whole query, without the check and with it (the compiled query checks each
    # pair's candidates in turn, best first, until one is free); and reaches, the robust
    # check's form of it (whether a pair is reached, no ranking nor configuration kept).
    query_s = {'without the check': [], 'with the check': [], 'reaches, with it': []}
    reached = {}
    started = time.thread_time()
    arm_reach.query(poses[:1], discs.centres, discs.normals, arguments.lift,
                    occupancy=Occupancy(obstacles))
    print(f'  the compiled kernels loaded (or compiled, on a first run) in '
          f'{time.thread_time() - started:.2f} s (CPU)')
    for _ in range(arguments.repeats):
        for name in query_s:
            occupancy = None
            if name != 'without the check':
                occupancy = Occupancy(obstacles)
                occupancy.grid(arm_reach.chain.segment_radii)   # its field: not the query's
            started = time.thread_time()
            if name.startswith('reaches'):
                reached[name] = arm_reach.reaches(poses, discs.centres, discs.normals,
                                                  arguments.lift, occupancy=occupancy)
            else:
                reached[name] = arm_reach.query(poses, discs.centres, discs.normals,
                                                arguments.lift, occupancy=occupancy).reachable
            query_s[name].append(time.thread_time() - started)
    for name, values in query_s.items():
        print(f'  query {name:18s} median {statistics.median(values):6.2f} s (CPU)  runs '
              f'{[round(v, 2) for v in values]}')
    ratios = np.divide(query_s['with the check'], query_s['reaches, with it'])
    print(f'  reaches: {statistics.median(ratios):.2f}x faster than the query with the check '
          f'(median of per-run ratios), '
          f'{int((reached["reaches, with it"] != reached["with the check"]).sum())} pairs '
          'answered otherwise')
    # The check alone, on the configurations the query without it chose: each version
    # places the same skeletons and tests them against the same field.
    plain = arm_reach.query(poses, discs.centres, discs.normals, arguments.lift)
    base, disc = np.nonzero(plain.reachable)
    config, q1 = plain.config_index[base, disc], plain.first_joint_rad[base, disc]
    world_T_mount = world_T_base(poses) @ robot.base_T_mount(np.full(len(poses), arguments.lift))
    print(f'  the check alone on the {len(config)} pairs reached without it:')
    old, every, passes, now = ('old (per pair, dilated)', 'every sample', 'numpy passes',
                               'now (compiled)')
    checks = {old: (_chain_per_pair, DilatedOccupancy),
              every: (_turned_skeletons, EverySample), passes: (_turned_skeletons, NumpyPasses),
              now: None}
    # CPU time of this thread: wall times swing too much on a shared machine (other
    # processes) for a ratio to mean much.
    own = {name: [] for name in checks}
    answers = {}
    for _ in range(arguments.repeats):
        for name, check in checks.items():
            occupancy = (Occupancy if check is None else check[1])(obstacles)
            occupancy.grid(arm_reach.chain.segment_radii)   # its field: not the check's
            started = time.thread_time()
            if check is None:
                answers[name] = arm_reach.environment_collides(config, q1, world_T_mount, base,
                                                               occupancy)
            else:
                answers[name] = _reference_check(check[0], reachability_map, robot,
                                                 arm_reach.chain.segment_radii, config, q1,
                                                 world_T_mount, base, occupancy)
            own[name].append(time.thread_time() - started)
    for name, values in own.items():
        differ = int((answers[name] != answers[now]).sum())
        print(f'  {name:24s} median {statistics.median(values):6.3f} s (CPU), '
              f'{1e9 * statistics.median(values) / max(1, len(config)):5.0f} ns a pair; '
              f'{int(answers[name].sum())} collide ({differ} answered otherwise than now)  '
              f'runs {[round(v, 3) for v in values]}')
    for name in (old, every, passes):
        ratios = np.divide(own[name], own[now])
        print(f'  the check now: {statistics.median(ratios):.1f}x faster than {name} (median '
              f'of per-run ratios {[round(float(r), 1) for r in ratios]})')


def _reference_check(skeletons, reachability_map, robot, radii, config, q1, world_T_mount,
                     base_index, occupancy):
    """Check as a reference does: ``skeletons`` of the pairs, then ``occupancy.collides``."""
    return occupancy.collides(skeletons(reachability_map, robot, config, q1,
                                        world_T_mount[base_index]), radii)


if __name__ == '__main__':
    main()
