"""
Building the offline reachability map (the paper's section III-C): sample, check, bin.

The arm's joint space is sampled on a grid, forward kinematics gives every configuration's
tool point, approach vector and manipulability, self-colliding configurations are removed
with coal (the build's share of :mod:`~bpo_ros.core.collision_split`), and configurations
are stored under a key: a cell of the arm mount frame and a bin of approach directions
(:mod:`~bpo_ros.core.reachability_format`).

Two choices differ from the paper, both for accuracy per byte:

- The map is symmetric about the first arm joint's axis (turning joint 1 turns the whole
  map), so joint 1 is not sampled: cells are (radial distance, height) rings about that
  axis, and a query recovers joint 1 exactly from the disc's azimuth. Sampling it (the
  paper's 20 values, 18 degrees apart) would leave gaps of up to 0.25 m at full reach.
- Instead of K-means clusters of a voxel's configurations by approach angle, each
  (cell, approach bin) keeps its best few configurations whose approach lies within the
  cone of that bin (the cone widened by the bin's own radius, so no configuration that
  can serve a query in the bin is missed).

The joint grid is evaluated in chunks, in worker processes if asked (each loads the robot
once); the result does not depend on the number of workers.
"""

from dataclasses import asdict, dataclass
import math
import multiprocessing
import time

from bpo_ros.core.collision_split import geometry_data, lowest_point, split_collisions
from bpo_ros.core.errors import ConfigurationError, RobotDescriptionError
from bpo_ros.core.kinematics import arm_chain, ArmChain, forward_kinematics, manipulability
from bpo_ros.core.reachability_format import content_hash, direction_bin, direction_bin_count
from bpo_ros.core.reachability_format import direction_bin_geometry, FORMAT_VERSION
from bpo_ros.core.reachability_format import key_table_size, MapOptions, MAX_KEY_TABLE
from bpo_ros.core.robot import load_robot, Robot
import numpy as np
import pinocchio as pin

#: Joint-grid configurations evaluated at once (one task of a worker).
_CHUNK = 32768


@dataclass(frozen=True)
class _Sampling:
    """Which arm joints the build samples, at which values."""

    values: list[np.ndarray]        # per sampled joint
    sampled: np.ndarray             # indices of sampled arm joints
    fixed: dict[int, float]         # arm joint index -> held value [rad or m]

    @property
    def count(self) -> int:
        return int(np.prod([len(v) for v in self.values]))

    def grid_indices(self, start: int, stop: int) -> np.ndarray:
        """Grid index of each sampled joint for flat indices start..stop, (N, s)."""
        return np.stack(np.unravel_index(np.arange(start, stop),
                                         [len(v) for v in self.values]), axis=1)

    def configurations(self, grid_index: np.ndarray, dof: int) -> np.ndarray:
        """Arm joint values [rad or m] of grid indices (N, s), (N, dof)."""
        q = np.zeros((len(grid_index), dof))
        for joint, value in self.fixed.items():
            q[:, joint] = value
        for column, joint in enumerate(self.sampled):
            q[:, joint] = self.values[column][grid_index[:, column]]
        return q


def _check_symmetric_first_joint(robot: Robot, chain: ArmChain):
    placement = chain.placements[0]
    if not (chain.revolute[0] and np.allclose(chain.axes[0], [0, 0, 1]) and
            np.allclose(placement[:2, 3], 0.0) and np.allclose(placement[:3, 2], [0, 0, 1])):
        raise RobotDescriptionError(
            f'{robot.description_path}: the reachability map needs the first arm joint '
            f'{robot.arm_joints[0]!r} to turn about the z axis of arm_mount_link '
            f'{robot.arm_mount_link!r} (choose the mount frame so that it does)')


def _last_joint_is_idle(chain: ArmChain) -> bool:
    """Tell whether the last joint moves neither the tool point nor the approach axis."""
    if not chain.revolute[-1]:
        return False
    axis = chain.axes[-1]
    tool_point = chain.last_T_tool[:3, 3]
    approach = chain.last_T_tool[:3, :3] @ chain.approach_axis
    return bool(np.linalg.norm(np.cross(axis, tool_point)) < 1e-9 and
                np.linalg.norm(np.cross(axis, approach)) < 1e-9)


def _sampling(robot: Robot, chain: ArmChain, samples: int) -> _Sampling:
    limits = robot.arm_joint_limits

    def held(joint: int) -> float:
        return float(np.clip(0.0, limits[joint, 0], limits[joint, 1]))

    fixed = {0: held(0)}
    if _last_joint_is_idle(chain):
        fixed[chain.dof - 1] = held(chain.dof - 1)
    sampled = np.array([j for j in range(chain.dof) if j not in fixed])
    values = []
    for joint in sampled:
        low, high = limits[joint]
        if chain.revolute[joint] and high - low >= 2.0 * math.pi - 1e-9:
            # A full turn: one period centred in the range, half a step in from its ends,
            # so that no sample sits on a joint limit (IK seeded there cannot move past it).
            centre = 0.5 * (low + high)
            values.append(centre - math.pi + 2.0 * math.pi * (np.arange(samples) + 0.5) / samples)
        else:
            values.append(np.linspace(low, high, samples))
    return _Sampling(values=values, sampled=sampled, fixed=fixed)


@dataclass
class _Samples:
    """Collision-free configurations of one chunk of the joint grid."""

    grid_index: np.ndarray     # index of each sampled joint's value in the grid
    q: np.ndarray
    radius: np.ndarray
    height: np.ndarray
    azimuth: np.ndarray
    approach: np.ndarray       # in the frame turned by -azimuth about z
    manipulability: np.ndarray
    lowest: np.ndarray


_worker_state: dict = {}


def _worker_init(description_path: str, samples: int, margin_m: float):
    robot = load_robot(description_path)
    chain = arm_chain(robot)
    split = split_collisions(robot)
    _worker_state.update(
        robot=robot, chain=chain, split=split, sampling=_sampling(robot, chain, samples),
        data=robot.model.createData(),
        geometry_data=geometry_data(split.build_model, margin_m))


def _evaluate_chunk(bounds: tuple[int, int]) -> _Samples:
    robot, chain, split = _worker_state['robot'], _worker_state['chain'], _worker_state['split']
    sampling = _worker_state['sampling']
    grid_index = sampling.grid_indices(bounds[0], bounds[1])
    q = sampling.configurations(grid_index, chain.dof)
    model, data, scratch = robot.model, _worker_state['data'], _worker_state['geometry_data']
    full = np.tile(robot.configuration(np.zeros(chain.dof), robot.lift_limits_m[0]),
                   (len(q), 1))
    full[:, robot.arm_q_indices] = q
    free = np.ones(len(q), dtype=bool)
    if len(split.build_model.collisionPairs):
        for i in range(len(q)):
            free[i] = not pin.computeCollisions(model, data, split.build_model, scratch,
                                                full[i], True)
    q, grid_index = q[free], grid_index[free]
    fk = forward_kinematics(chain, q, with_joint_poses=True)
    position = fk.tool_positions
    azimuth = np.arctan2(position[:, 1], position[:, 0])
    cos_a, sin_a = np.cos(azimuth), np.sin(azimuth)
    approach = np.stack([cos_a * fk.approach[:, 0] + sin_a * fk.approach[:, 1],
                         -sin_a * fk.approach[:, 0] + cos_a * fk.approach[:, 1],
                         fk.approach[:, 2]], axis=1)
    lowest = np.full(len(q), np.inf)
    for geometry_index, joint in split.arm_geometries:
        geometry = split.build_model.geometryObjects[geometry_index]
        poses = fk.joint_poses[:, joint] @ geometry.placement.homogeneous
        lowest = np.minimum(lowest, lowest_point(geometry.geometry, poses))
    return _Samples(grid_index=grid_index, q=q, radius=np.hypot(position[:, 0], position[:, 1]),
                    height=position[:, 2], azimuth=azimuth, approach=approach,
                    manipulability=manipulability(fk.jacobian), lowest=lowest)


def _progress(done: int, total: int, started: float, stream):
    if stream is None:
        return
    width = 30
    filled = int(width * done / max(total, 1))
    stream.write(f'\r[{"#" * filled}{"." * (width - filled)}] {100 * done / max(total, 1):5.1f} % '
                 f'{done}/{total} configurations, {time.monotonic() - started:6.1f} s')
    if done >= total:
        stream.write('\n')
    stream.flush()


def _top_k(keys: np.ndarray, scores: np.ndarray, k: int) -> np.ndarray:
    """Return the indices of the k best scores of each key, grouped by ascending key."""
    order = np.lexsort((-scores, keys))
    sorted_keys = keys[order]
    starts = np.flatnonzero(np.r_[True, sorted_keys[1:] != sorted_keys[:-1]])
    rank = np.arange(len(order)) - np.repeat(starts, np.diff(np.r_[starts, len(order)]))
    return order[rank < k]


def build_map(robot: Robot, options: MapOptions = MapOptions(), jobs: int = 1,
              progress=None) -> tuple[dict, dict]:
    """
    Build the map of ``robot``'s arm: its arrays and metadata (see ReachabilityMap.build).

    :param jobs: worker processes evaluating the joint grid (1 = this process).
    :param progress: a text stream for a progress bar (e.g. ``sys.stderr``), or None.
    """
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ConfigurationError(f'jobs = {jobs!r}; expected a whole number >= 1')
    started = time.monotonic()
    chain = arm_chain(robot)
    _check_symmetric_first_joint(robot, chain)
    sampling = _sampling(robot, chain, options.samples_per_joint)
    split = split_collisions(robot)
    total = sampling.count
    bounds = [(start, min(start + _CHUNK, total)) for start in range(0, total, _CHUNK)]
    chunks, done = [], 0
    _progress(0, total, started, progress)
    if jobs == 1:
        _worker_init(str(robot.description_path), options.samples_per_joint,
                     options.collision_margin_m)
        results = map(_evaluate_chunk, bounds)
        pool = None
    else:
        context = multiprocessing.get_context('spawn')
        pool = context.Pool(jobs, initializer=_worker_init,
                            initargs=(str(robot.description_path),
                                      options.samples_per_joint,
                                      options.collision_margin_m))
        results = pool.imap(_evaluate_chunk, bounds)
    try:
        for (start, stop), chunk in zip(bounds, results):
            chunks.append(chunk)
            done += stop - start
            _progress(done, total, started, progress)
    finally:
        if pool is not None:
            pool.close()
            pool.join()
        _worker_state.clear()
    samples = _Samples(**{name: np.concatenate([getattr(c, name) for c in chunks])
                          for name in _Samples.__dataclass_fields__})
    if progress is not None:
        progress.write(f'binning {len(samples.q)} collision-free configurations\n')
    arrays, cells = _bin_samples(options, sampling, samples)
    metadata = _metadata(robot, options, sampling, split, arrays, cells)
    metadata.update(sampled_configurations=total,
                    collision_free_configurations=int(len(samples.q)),
                    build_seconds=round(time.monotonic() - started, 3))
    metadata['content_hash'] = content_hash(arrays, metadata)
    return arrays, metadata


def _bin_samples(options: MapOptions, sampling: _Sampling,
                 samples: _Samples) -> tuple[dict, tuple[int, int, int]]:
    """
    Keep the best configurations of each (cell, approach bin): the arrays, the cells.

    (One function on purpose: cells, (configuration, bin) pairs and the stored arrays are
    three steps over the same index arrays, read top to bottom.)
    """
    resolution = options.resolution_m
    per_face = options.direction_bins_per_face
    bins = direction_bin_count(per_face)
    radial_cell = np.floor(samples.radius / resolution).astype(np.int64)
    height_cell = np.floor(samples.height / resolution).astype(np.int64)
    radial_cells = int(radial_cell.max()) + 1 if len(radial_cell) else 1
    lowest_height = int(height_cell.min()) if len(height_cell) else 0
    height_cells = int(height_cell.max()) - lowest_height + 1 if len(height_cell) else 1
    table = key_table_size(radial_cells, height_cells, per_face)
    if table > MAX_KEY_TABLE:
        raise ConfigurationError(
            f'reachability map options resolution_m = {resolution} and '
            f'direction_bins_per_face = {per_face} make a key table of {table} entries '
            f'({radial_cells} x {height_cells} cells x {bins} bins); at most {MAX_KEY_TABLE}: '
            'choose a coarser resolution_m or fewer direction_bins_per_face')
    cell = (height_cell - lowest_height) * radial_cells + radial_cell
    own_bin = direction_bin(samples.approach, per_face)
    k = options.configurations_per_bin
    # Keep the best k of each (cell, own bin) before spreading over the cone: a
    # configuration beaten k times in its own bin is beaten in every bin it reaches.
    kept = _top_k(cell * bins + own_bin, samples.manipulability, k)
    centres, radii = direction_bin_geometry(per_face)
    cone = math.radians(options.approach_cone_deg)
    reaches = np.cos(np.minimum(cone + radii, math.pi))
    serves_all = np.cos(np.maximum(cone - radii, 0.0))
    pair_config, pair_bin, pair_sure, pair_cosine = [], [], [], []
    for start in range(0, len(kept), _CHUNK):
        block = kept[start:start + _CHUNK]
        cosine = samples.approach[block] @ centres.T
        rows, columns = np.nonzero(cosine >= reaches)
        pair_config.append(block[rows])
        pair_bin.append(columns)
        pair_sure.append(cosine[rows, columns] >= serves_all[columns])
        pair_cosine.append(cosine[rows, columns])
    pair_config = np.concatenate(pair_config) if pair_config else np.empty(0, np.int64)
    pair_bin = np.concatenate(pair_bin) if pair_bin else np.empty(0, np.int64)
    pair_sure = np.concatenate(pair_sure) if pair_sure else np.empty(0, bool)
    pair_cosine = np.concatenate(pair_cosine) if pair_cosine else np.empty(0)
    pair_key = cell[pair_config] * bins + pair_bin
    # Configurations inside the cone of every direction of the bin come first, best
    # manipulability first: one of them answers any query in the bin. Those inside for
    # only part of the bin follow, closest to the bin's centre first: they are the
    # likeliest to pass a query's exact cone test.
    score = np.where(pair_sure, 10.0 + samples.manipulability[pair_config], pair_cosine)
    best = _top_k(pair_key, score, k)
    best_key, best_config = pair_key[best], pair_config[best]
    keys, first = np.unique(best_key, return_index=True)
    slot = np.arange(len(best_key)) - np.repeat(first, np.diff(np.r_[first, len(best_key)]))
    row = np.repeat(np.arange(len(keys)), np.diff(np.r_[first, len(best_key)]))
    used, compact = np.unique(best_config, return_inverse=True)
    candidates = np.full((len(keys), k), -1, dtype=np.int32)
    candidates[row, slot] = compact
    grid_sizes = [len(v) for v in sampling.values]
    arrays = {
        'keys': keys.astype(np.int32 if bins * (cell.max(initial=0) + 1) < 2 ** 31
                            else np.int64),
        'candidates': candidates,
        # Joint values are stored as indices into the sampled grid (exact, 1 byte each).
        'config_grid_index': samples.grid_index[used].astype(
            np.uint8 if max(grid_sizes) <= 256 else np.uint16),
        'config_azimuth': samples.azimuth[used].astype(np.float32),
        'config_approach': samples.approach[used].astype(np.float16),
        'config_manipulability': samples.manipulability[used].astype(np.float32),
        'config_lowest_m': samples.lowest[used].astype(np.float16),
    }
    return arrays, (radial_cells, height_cells, lowest_height)


def _metadata(robot: Robot, options: MapOptions, sampling: _Sampling, split, arrays: dict,
              cells: tuple[int, int, int]) -> dict:
    """Return the metadata of a built map: what it was built for and how (its hash: later)."""
    radial_cells, height_cells, lowest_height = cells
    return {
        'format_version': FORMAT_VERSION,
        'robot_name': robot.name,
        'robot_hash': robot.description_hash,
        'arm_mount_link': robot.arm_mount_link,
        'tool_link': robot.tool_link,
        'arm_joints': list(robot.arm_joints),
        'options': asdict(options),
        'sampled_joints': [robot.arm_joints[j] for j in sampling.sampled],
        'joint_grid': [v.tolist() for v in sampling.values],
        'held_joints': {robot.arm_joints[j]: v for j, v in sampling.fixed.items()},
        'symmetry': f'about the axis of {robot.arm_joints[0]} (not sampled; recovered '
                    'from the disc azimuth at query time)',
        'manipulability': 'sqrt(det(J J^T)), J: 6 x n geometric Jacobian of the tool '
                          'point in the mount frame (3 linear + 3 angular rows)',
        'joint_limits': robot.arm_joint_limits.tolist(),
        # None: no such geometry (JSON has no infinity).
        'stationary_top_m': _finite_or_none(split.stationary_top_m),
        'carried_top_m': _finite_or_none(split.carried_top_m),
        'lift_limits_m': list(robot.lift_limits_m),
        'radial_cells': radial_cells,
        'height_cells': height_cells,
        'lowest_height_cell': lowest_height,
        'sampled_configurations': None,
        'collision_free_configurations': None,
        'stored_configurations': int(len(arrays['config_azimuth'])),
        'keys': int(len(arrays['keys'])),
        'build_seconds': None,
        'built_at': time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime()),
        'content_hash': None,       # made last (build_map): it covers the metadata
    }


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None
