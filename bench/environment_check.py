"""
The environment check (arm against the fixture's voxels) in the map query, timed.

On the L-shaped counter: every candidate placement within reach (footprint free) x every
disc, at the search lift, queried without the check, with the voxel dilation it replaced
(sampled segments looked up in a grid dilated by the widest link radius; kept here as the
reference) and with :class:`~bpo_ros.core.reachability.Occupancy` (a distance field of the
voxels, segments far from the fixture skipped). Medians of ``--repeats`` runs side by side,
and how many pairs the two checks answer differently.

    python bench/environment_check.py
    python bench/environment_check.py --scene washbasin --repeats 3
"""

import argparse
from functools import partial
import math
import statistics
import time

from bpo_ros.core.environment import Occupancy
from bpo_ros.core.kinematics import forward_kinematics
from bpo_ros.core.placements import candidate_placements, collision_free, default_region
from bpo_ros.core.placements import FloorFootprint
from bpo_ros.core.reachability import ReachabilityMap
from bpo_ros.core.reachability_format import default_map_path
from bpo_ros.core.robot import load_robot
from bpo_ros.core.scenes import SCENES
from bpo_ros.core.surface import fit_slds, fixture_points, SurfaceOptions
import numpy as np


class DilatedOccupancy(Occupancy):
    """The check as it was: every segment sampled, looked up in a dilated voxel grid."""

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


def _chain_per_pair(reachability_map, robot, config, q1, world_T_mount):
    """Skeletons as the query computed them before: forward kinematics for every pair."""
    skeleton = forward_kinematics(reachability_map._chain(robot),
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
    reach = reachability_map.radial_cells * reachability_map.resolution_m + \
        float(np.hypot(*robot.base_T_mount_at_zero_lift[:2, 3]))
    region = scene.placement_region or default_region(obstacles, reach)
    from bpo_ros.core.placements import PlacementOptions
    options = PlacementOptions(region=region)
    candidates = candidate_placements(region, options)
    fixture = FloorFootprint(obstacles, options.footprint_resolution_m, options.clearance_m)
    poses = candidates[collision_free(candidates, robot.footprint, fixture, [])]
    print(f'{arguments.scene}: {len(poses)} placements x {len(discs)} discs = '
          f'{len(poses) * len(discs)} pairs, lift {arguments.lift} m')
    checks = {'none': None, 'dilated grid (before)': DilatedOccupancy(obstacles),
              'distance field (after)': Occupancy(obstacles)}
    times = {name: [] for name in checks}
    # The check's own time (skeletons + voxel test), timed where it runs: the whole
    # query's time swings too much on a shared machine for a difference to mean much.
    own = {name: [] for name in checks}
    answers = {}
    for _ in range(arguments.repeats):
        for name, occupancy in checks.items():
            spent = [0.0]
            skeletons = partial(_chain_per_pair, reachability_map) \
                if isinstance(occupancy, DilatedOccupancy) else reachability_map._world_skeletons
            if occupancy is not None:
                occupancy = type(occupancy)(obstacles)      # nothing cached between runs
                occupancy.collides = _timed(occupancy.collides, spent)
                reachability_map._world_skeletons = _timed(skeletons, spent)
            started = time.perf_counter()
            answers[name] = reachability_map.query(
                robot, poses, discs.centres, discs.normals, arguments.lift,
                occupancy=occupancy).reachable
            times[name].append(time.perf_counter() - started)
            own[name].append(spent[0])
            reachability_map.__dict__.pop('_world_skeletons', None)
    for name, values in times.items():
        print(f'  {name:24s} query median {statistics.median(values):6.2f} s, the check '
              f'{statistics.median(own[name]):6.2f} s  reachable pairs '
              f'{int(answers[name].sum())}  query runs {[round(v, 2) for v in values]}')
    ratios = np.divide(own['dilated grid (before)'], own['distance field (after)'])
    differ = int((answers['dilated grid (before)'] != answers['distance field (after)']).sum())
    print(f'  the check: {statistics.median(ratios):.1f}x faster (median of per-run ratios '
          f'{[round(r, 1) for r in ratios]}); pairs answered differently: {differ} of '
          f'{int(answers["none"].sum())} reachable without the check')


def _timed(function, spent: list):
    """Wrap ``function`` to add its wall time to ``spent[0]``."""
    def timed(*args, **kwargs):
        started = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            spent[0] += time.perf_counter() - started
    return timed


if __name__ == '__main__':
    main()
